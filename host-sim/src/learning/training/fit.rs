//! Fitting one network: the standardisation of its data, Adam on the L1
//! loss (plus the forward model's monotonicity penalty) with cosine step
//! decay, and the parameters of the best validation epoch kept.

use infeat::mlp::{MlpError, Standardisation};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::config::{TrainConfig, TrainError};
use super::network::{Network, IN, PARAMS};

/// The standardisation of a set of inputs and targets: means and standard
/// deviations, a degenerate (constant) column scaled by 1.
fn standardisation_of(
    inputs: &[[f64; IN]],
    targets: &[f64],
) -> Result<Standardisation<f64, IN>, MlpError> {
    let stats = |values: &mut dyn Iterator<Item = f64>| {
        let (mut n, mut sum, mut sum2) = (0.0, 0.0, 0.0);
        for v in values {
            n += 1.0;
            sum += v;
            sum2 += v * v;
        }
        let mean = if n > 0.0 { sum / n } else { 0.0 };
        let var = if n > 0.0 {
            (sum2 / n - mean * mean).max(0.0)
        } else {
            0.0
        };
        let std = var.sqrt();
        let std = if std > 1e-9 * mean.abs().max(1.0) {
            std
        } else {
            1.0
        };
        (mean, std)
    };
    let cols: [(f64, f64); IN] = std::array::from_fn(|i| stats(&mut inputs.iter().map(|x| x[i])));
    let (out_mean, out_std) = stats(&mut targets.iter().copied());
    Standardisation::new(cols.map(|c| c.0), cols.map(|c| c.1), out_mean, out_std)
}

/// Adam state over the flat parameters.
#[derive(Debug)]
struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
}

impl Adam {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;
    const EPS: f64 = 1e-8;

    fn new() -> Self {
        Self {
            m: vec![0.0; PARAMS],
            v: vec![0.0; PARAMS],
            t: 0,
        }
    }

    fn step(&mut self, params: &mut [f64], grad: &[f64], lr: f64) {
        self.t = self.t.saturating_add(1);
        let c1 = 1.0 - Self::BETA1.powi(self.t);
        let c2 = 1.0 - Self::BETA2.powi(self.t);
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grad)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            *m = Self::BETA1 * *m + (1.0 - Self::BETA1) * g;
            *v = Self::BETA2 * *v + (1.0 - Self::BETA2) * g * g;
            *p -= lr * (*m / c1) / ((*v / c2).sqrt() + Self::EPS);
        }
    }
}

/// Inputs and targets of one regression, split into training and
/// validation.
#[derive(Debug, Clone)]
pub(super) struct Split {
    train_x: Vec<[f64; IN]>,
    train_y: Vec<f64>,
    val_x: Vec<[f64; IN]>,
    val_y: Vec<f64>,
}

impl Split {
    pub(super) fn new(x: &[[f64; IN]], y: &[f64], is_validation: &[bool]) -> Self {
        let mut s = Self {
            train_x: Vec::new(),
            train_y: Vec::new(),
            val_x: Vec::new(),
            val_y: Vec::new(),
        };
        for ((xi, &yi), &val) in x.iter().zip(y).zip(is_validation) {
            if val {
                s.val_x.push(*xi);
                s.val_y.push(yi);
            } else {
                s.train_x.push(*xi);
                s.train_y.push(yi);
            }
        }
        s
    }
}

/// Mean absolute error of `net` on `(x, y)` in raw units.
fn mean_abs_error(net: &Network, x: &[[f64; IN]], y: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let sum: f64 = x
        .iter()
        .zip(y)
        .map(|(xi, yi)| (net.predict(xi) - yi).abs())
        .sum();
    sum / x.len() as f64
}

/// Training and validation loss after one epoch of [`train_network`]
/// (mean absolute errors in the target's units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochLosses {
    /// Mean training loss over the epoch (while the weights moved).
    pub train: f64,
    /// Validation loss after the epoch.
    pub validation: f64,
}

/// One network trained by [`train_network`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedNetwork {
    /// The parameters of the epoch with the lowest validation loss.
    pub network: Network,
    /// The network before the first step: the He-uniform initialisation
    /// (zero biases) and the training split's standardisation, for a
    /// reference trainer to start from.
    pub initial: Network,
    /// The epoch whose parameters [`network`](Self::network) holds, from 1.
    pub best_epoch: usize,
    /// The validation loss of [`network`](Self::network) (the lowest of
    /// the history's).
    pub validation_loss: f64,
    /// One entry per epoch.
    pub history: Vec<EpochLosses>,
}

/// Trains one network as [`train_channel`](super::train_channel) trains a
/// forward model, on a given split of `(input, target)` pairs in SI units:
/// the training split's standardisation, `config.epochs` epochs of Adam on the L1 loss in
/// batches of `config.batch_size` with cosine step decay from
/// `config.learning_rate` to `config.final_learning_rate`, the
/// monotonicity penalty on the third input when `config.monotone_weight`
/// is positive, and the parameters of the epoch with the lowest validation
/// loss kept. Initialisation and batch order come from `config.seed`;
/// `inverse_epochs`, `validation_fraction` and `parallel` are not used. A
/// non-finite pair is reported by its index in `train` followed by
/// `validation`.
///
/// This is the trainer's core on its own, for comparing it with a
/// reference implementation (`tests/tests/end_to_end/trainer_reference.rs`).
pub fn train_network(
    train: &[([f64; 3], f64)],
    validation: &[([f64; 3], f64)],
    config: &TrainConfig,
) -> Result<TrainedNetwork, TrainError> {
    config.check()?;
    if train.is_empty() || validation.is_empty() {
        return Err(TrainError::TooFewSamples {
            got: train.len().min(validation.len()),
            needed: 1,
        });
    }
    if let Some(i) = train
        .iter()
        .chain(validation)
        .position(|(x, y)| !(x.iter().all(|v| v.is_finite()) && y.is_finite()))
    {
        return Err(TrainError::NonFiniteSample(i));
    }
    let split = Split {
        train_x: train.iter().map(|p| p.0).collect(),
        train_y: train.iter().map(|p| p.1).collect(),
        val_x: validation.iter().map(|p| p.0).collect(),
        val_y: validation.iter().map(|p| p.1).collect(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut history = Vec::with_capacity(config.epochs);
    let fitted = fit(
        &split,
        config.epochs,
        config,
        true,
        &mut rng,
        |_, tl, vl| {
            history.push(EpochLosses {
                train: tl,
                validation: vl,
            })
        },
    )
    .map_err(|_| TrainError::NetworkDiverged)?;
    Ok(TrainedNetwork {
        network: fitted.best,
        initial: fitted.initial,
        best_epoch: fitted.best_epoch,
        validation_loss: fitted.validation_loss,
        history,
    })
}

/// What [`fit`] returns.
#[derive(Debug)]
pub(super) struct Fitted {
    pub(super) initial: Network,
    pub(super) best: Network,
    pub(super) best_epoch: usize,
    pub(super) validation_loss: f64,
}

/// Trains one network by Adam on the L1 loss with cosine step decay and
/// keeps the parameters of the best validation epoch.
pub(super) fn fit(
    split: &Split,
    epochs: usize,
    config: &TrainConfig,
    monotone: bool,
    rng: &mut ChaCha8Rng,
    mut on_epoch: impl FnMut(usize, f64, f64),
) -> Result<Fitted, f64> {
    let scaling = standardisation_of(&split.train_x, &split.train_y).map_err(|_| f64::NAN)?;
    let mut net = Network::initial(scaling, rng);
    let initial = net.clone();
    let z: Vec<[f64; IN]> = split.train_x.iter().map(|x| net.standardise(x)).collect();
    let (out_mean, out_std) = (scaling.out_mean(), scaling.out_std());
    let t: Vec<f64> = split
        .train_y
        .iter()
        .map(|y| (y - out_mean) / out_std)
        .collect();

    let n = z.len();
    let batch = config.batch_size.min(n).max(1);
    let steps_per_epoch = n.div_ceil(batch);
    let total_steps = (steps_per_epoch * epochs).max(1) as f64;
    let mut order: Vec<usize> = (0..n).collect();
    let mut grad = vec![0.0; PARAMS];
    let mut adam = Adam::new();
    let mut best = (f64::INFINITY, net.clone(), 0);
    let mut step = 0usize;
    // The monotonicity penalty probes the whole command range seen in
    // training, not only the commands logged at each state.
    let (u_lo, u_hi) = z
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), zi| {
            (lo.min(zi[2]), hi.max(zi[2]))
        });
    let monotone = monotone && config.monotone_weight > 0.0 && u_lo < u_hi;
    for epoch in 1..=epochs {
        order.shuffle(rng);
        let mut loss_sum = 0.0;
        for chunk in order.chunks(batch) {
            grad.fill(0.0);
            let weight = 1.0 / chunk.len() as f64;
            for &i in chunk {
                if let (Some(zi), Some(&ti)) = (z.get(i), t.get(i)) {
                    loss_sum += net.backprop(zi, ti, weight, &mut grad);
                    if monotone {
                        let probe = [zi[0], zi[1], rng.random_range(u_lo..=u_hi)];
                        net.backprop_slope_penalty(
                            &probe,
                            config.monotone_margin,
                            weight * config.monotone_weight,
                            &mut grad,
                        );
                    }
                }
            }
            let progress = step as f64 / total_steps;
            let lr = config.final_learning_rate
                + 0.5
                    * (config.learning_rate - config.final_learning_rate)
                    * (1.0 + (std::f64::consts::PI * progress).cos());
            adam.step(&mut net.params[..], &grad, lr);
            step += 1;
        }
        let train_loss = out_std * loss_sum / n as f64;
        let validation_loss = mean_abs_error(&net, &split.val_x, &split.val_y);
        if !(train_loss.is_finite() && validation_loss.is_finite()) {
            return Err(train_loss);
        }
        on_epoch(epoch, train_loss, validation_loss);
        if validation_loss < best.0 {
            best = (validation_loss, net.clone(), epoch);
        }
    }
    Ok(Fitted {
        initial,
        best: best.1,
        best_epoch: best.2,
        validation_loss: best.0,
    })
}

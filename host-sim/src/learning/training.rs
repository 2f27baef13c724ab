//! Offline training of the learned input-feature pairs (paper Sec. III-A1,
//! III-A2 and IV-A) and their accuracy figures (Sec. IV-B).
//!
//! Per channel (speed, turn rate):
//!
//! 1. **Forward model** `f`: inputs `(v, ω, u)`, target the measured rate
//!    `ξ'` (finite differences, [`crate::world::dataset`]); L1 loss; a random 20 %
//!    of the samples held out for validation; the parameters of the epoch
//!    with the lowest validation loss are kept.
//! 2. **Inverse model** `f⁻¹`: trained on the noise-free data set `D^f` that
//!    `f` generates on the same samples, inputs `(v, ω, ξ'^f = f(v, ω, u))`,
//!    target `u`, same split and loss.
//!
//! Both are the paper's network, 3 inputs → 3 × 20 ReLU → 1 output.
//!
//! The forward model carries one addition to the paper's recipe, a
//! **monotonicity penalty**: per training sample, `max(0, m − ∂f/∂u)` at the
//! sample's state and a random command from the training range (weight and
//! margin `m` in [`TrainConfig`]). The paper assumes `f` invertible in `u`,
//! and the core's inversion ([`infeat::input_feature`]) brackets the command
//! between the limits, which is exact only for a monotone `f`. Without the
//! penalty an L1 fit wobbles where the actuator saturates and `f` is nearly
//! flat: on the default data nearly every held-out state had a dip somewhere
//! in the command range, and 1–2 % of the logged features could not be
//! inverted (the command saturated at a limit, residual up to 0.24 m/s²);
//! with it 26 of 5000 states had a dip and all but one of the 10 000 logged
//! features inverted (that one to 4e-5 rad/s²), with the forward and
//! round-trip errors essentially unchanged. The
//! standardisation (means and standard deviations of the training split's
//! inputs and target) is part of the model, so the exported
//! [`FeatureMlp`] takes raw SI values; its parameters are written in exactly
//! the core's order (PyTorch `nn.Linear` order, see [`infeat::mlp`]).
//!
//! # Why a hand-written trainer
//!
//! The network has 941 parameters, and the trainer is checked against a
//! reference: its gradients against finite differences (the L1 loss's and
//! the monotonicity penalty's, every parameter; tests below), and the same
//! network trained on the same data by candle (candle-core + candle-nn 0.9,
//! CPU, f64) in `tests/tests/trainer_reference.rs`. There, on 8000
//! training and 1999 validation samples of the speed channel (the default
//! vehicle with the quiet estimator), the demo's settings and the
//! penalty off, the validation L1 loss is 0.07379 m/s² for this trainer
//! and 0.07138 m/s² for candle (ratio 1.034; over four seeds each
//! 0.0730–0.0738 against 0.0714–0.0731, and candle started from this
//! trainer's initialisation reached 0.0729–0.0740, so the gap is the
//! initialisation scheme), against 0.2464 m/s² for predicting the training
//! mean. It trained in 0.56 s, candle in 3.7 s (test profile, both
//! libraries at opt-level 3, on the shared two-core machine at a load
//! average of about 6): candle pays a tensor allocation per operation,
//! which for batches of 32 × 20 values costs more than the arithmetic.
//!
//! Building candle is no longer the obstacle it was with 0.11, but not
//! free either: a clean `cargo build -p infeat-tests --tests` (dev
//! profile, which has candle as a dev-dependency) took 14 min 55 s of wall
//! time (12.5 min of user CPU) on that machine with other builds running
//! (load average about 4.5); in cargo's `--timings` report candle-core
//! took 320 s, candle-nn 54 s, and the 55 units only candle needs (the
//! `gemm` crates, `safetensors`, `zip`, …) 600 s of the 1712 s summed over
//! all units. So candle stays a test-only dependency, and the trainer
//! stays a direct `f64` forward/backward pass over fixed-size layers with
//! Adam: a few hundred lines, the monotonicity penalty's gradient (a
//! derivative of the slope `∂f/∂u`, which candle would have to
//! differentiate a second time) as one more reverse pass, and the very
//! parameter layout the core uses, so the exported model reproduces the
//! trainer's predictions to rounding (≤ 1e-12).
//!
//! # Accuracy (Sec. IV-B)
//!
//! [`ChannelAccuracy`] holds the 50th/75th/95th percentiles of
//! `|f(v, ω, u) − ξ'|` (forward, against the measured rate),
//! `|f⁻¹(v, ω, ξ'^f) − u|` (inverse, against the true command; the raw
//! network, without the core's Newton refinement) and
//! `|f(v, ω, f⁻¹(v, ω, ξ'^f)) − ξ'^f|` (round trip), computed with the
//! exported core networks, the ones the robot runs.
//!
//! # Initial online models
//!
//! The online model's initial values are the batch Bayesian linear
//! regression of `ξ'` on `φ = [ξ'^f, ξ]` over the training data (eq. 10 and
//! 19): [`TrainedChannel::blr_samples`] gives those `(φ, ξ')` pairs for the
//! learned pair and for the identity pair (`φ = [u, ξ]`, the "BLR"
//! baseline), and [`TrainedChannel::initial_blr`] feeds them to
//! [`RecursiveBlr::from_batch`].
//!
//! # Example
//!
//! ```
//! use infeat::Channel;
//! use infeat_sim::dataset::{generate, GenerateConfig};
//! use infeat_sim::plant::Terrain;
//! use infeat_sim::training::{train, TrainConfig};
//!
//! let log = generate(&Terrain::training(), &GenerateConfig { samples: 400, ..Default::default() })?;
//! let config = TrainConfig { epochs: 3, inverse_epochs: 3, ..TrainConfig::default() };
//! let models = train(&log, &config, &|_report| {})?;
//!
//! let accuracy = models.accuracy();
//! assert!(accuracy.speed.forward.p50 > 0.0);
//! let pair = models.channel(Channel::Speed).learned_feature();
//! # let _ = pair;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt;

use infeat::blr::{BlrError, Forgetting, NigPrior, RecursiveBlr};
use infeat::input_feature::{LearnedFeature, Refinement};
use infeat::mlp::{FeatureMlp, MlpError, Standardisation};
use infeat::Channel;
use nalgebra::SVector;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::world::dataset::{ChannelData, ChannelSample, Log};
use crate::world::stats::{self, interpolated_quantile};

/// Inputs of every network.
const IN: usize = 3;
/// Units per hidden layer.
const H: usize = 20;
/// Parameters of one network (941).
pub const PARAMS: usize = FeatureMlp::<f64>::PARAMS;

// Offsets of the blocks in the core's flat parameter order.
const W1: usize = 0;
const B1: usize = W1 + H * IN;
const W2: usize = B1 + H;
const B2: usize = W2 + H * H;
const W3: usize = B2 + H;
const B3: usize = W3 + H * H;
const W4: usize = B3 + H;
const B4: usize = W4 + H;
const _: () = assert!(B4 + 1 == PARAMS);

/// Settings of [`train`] and [`train_channel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Passes over the training split for each forward model.
    pub epochs: usize,
    /// Passes for each inverse model. More than the forward model gets: its
    /// targets are noise-free, so it keeps improving long after the forward
    /// model has reached the noise floor, and the round trip
    /// `f(f⁻¹(ξ'^f))` is only as good as this fit.
    pub inverse_epochs: usize,
    /// Samples per Adam step.
    pub batch_size: usize,
    /// Initial Adam step size.
    pub learning_rate: f64,
    /// Step size reached at the last step (cosine decay in between).
    pub final_learning_rate: f64,
    /// Share of the samples held out for validation, in `(0, 0.9]`.
    pub validation_fraction: f64,
    /// Weight of the forward model's monotonicity penalty (0 disables it):
    /// per sample, `weight · max(0, margin − ∂f/∂u)` in standardised units
    /// at the sample's state and a random command from the training range.
    pub monotone_weight: f64,
    /// Smallest slope `∂f/∂u` (standardised units) the penalty accepts.
    pub monotone_margin: f64,
    /// Seed of the split, the initialisation and the batch order.
    pub seed: u64,
    /// Train the two channels on two threads (results are the same).
    pub parallel: bool,
}

impl Default for TrainConfig {
    /// Trains both channels' pairs on the default 25 042 samples with about
    /// 12 s of CPU time in a release build: 6 s on two free cores.
    fn default() -> Self {
        Self {
            epochs: 60,
            inverse_epochs: 200,
            batch_size: 32,
            learning_rate: 3e-3,
            final_learning_rate: 3e-5,
            validation_fraction: 0.2,
            monotone_weight: 1.0,
            monotone_margin: 0.01,
            seed: 1,
            parallel: true,
        }
    }
}

impl TrainConfig {
    fn check(&self) -> Result<(), TrainError> {
        if self.epochs == 0 || self.inverse_epochs == 0 {
            return Err(TrainError::InvalidConfig("epochs must be at least 1"));
        }
        if self.batch_size == 0 {
            return Err(TrainError::InvalidConfig("batch_size must be at least 1"));
        }
        let lr_ok = |x: f64| x.is_finite() && x > 0.0;
        if !(lr_ok(self.learning_rate) && lr_ok(self.final_learning_rate)) {
            return Err(TrainError::InvalidConfig(
                "learning rates must be finite and positive",
            ));
        }
        if !(self.monotone_weight.is_finite()
            && self.monotone_weight >= 0.0
            && self.monotone_margin.is_finite())
        {
            return Err(TrainError::InvalidConfig(
                "monotone_weight must be finite and non-negative, monotone_margin finite",
            ));
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction <= 0.9) {
            return Err(TrainError::InvalidConfig(
                "validation_fraction must be in (0, 0.9]",
            ));
        }
        Ok(())
    }
}

/// Why training failed.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainError {
    /// A setting is out of range.
    InvalidConfig(&'static str),
    /// Fewer samples than a training and a validation split need.
    TooFewSamples {
        /// Samples given.
        got: usize,
        /// Samples needed.
        needed: usize,
    },
    /// A sample's input or target is not finite (index into the channel's
    /// samples).
    NonFiniteSample(usize),
    /// The loss became non-finite.
    Diverged {
        /// Which channel.
        channel: Channel,
        /// Which network.
        role: NetworkRole,
    },
    /// The loss of [`train_network`]'s network became non-finite.
    NetworkDiverged,
    /// The trained parameters did not make a core model.
    Export(MlpError),
    /// A training thread panicked.
    WorkerPanicked,
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidConfig(what) => write!(f, "invalid training setting: {what}"),
            Self::TooFewSamples { got, needed } => {
                write!(
                    f,
                    "too few training samples: {got} (need at least {needed})"
                )
            }
            Self::NonFiniteSample(i) => write!(f, "training sample {i} is not finite"),
            Self::Diverged { channel, role } => {
                write!(f, "training diverged ({channel:?} channel, {role} model)")
            }
            Self::NetworkDiverged => write!(f, "training diverged"),
            Self::Export(e) => write!(f, "exporting the trained network failed: {e}"),
            Self::WorkerPanicked => write!(f, "a training thread panicked"),
        }
    }
}

impl std::error::Error for TrainError {}

impl From<MlpError> for TrainError {
    fn from(e: MlpError) -> Self {
        Self::Export(e)
    }
}

pub use infeat::model_file::NetworkRole;

/// Progress after one epoch, for a progress display; losses are mean
/// absolute errors in the target's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochReport {
    /// Which channel.
    pub channel: Channel,
    /// Which network.
    pub role: NetworkRole,
    /// Epoch just finished, from 1.
    pub epoch: usize,
    /// Epochs in total.
    pub epochs: usize,
    /// Mean training loss over the epoch (while the weights moved).
    pub train_loss: f64,
    /// Validation loss after the epoch.
    pub validation_loss: f64,
}

/// The progress callback: called once per epoch, possibly from two threads.
pub type Progress<'a> = &'a (dyn Fn(&EpochReport) + Sync);

/// One network as the trainer holds it: the flat parameters in the core's
/// order and the standardisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    params: Box<[f64; PARAMS]>,
    scaling: Standardisation<f64, IN>,
}

/// Post-activations of the three hidden layers of one forward pass.
#[derive(Debug, Clone, Copy)]
struct Activations {
    a1: [f64; H],
    a2: [f64; H],
    a3: [f64; H],
}

impl Activations {
    const ZERO: Self = Self {
        a1: [0.0; H],
        a2: [0.0; H],
        a3: [0.0; H],
    };
}

/// `out = relu(W x + b)` (or without ReLU), `W` row-major `[O][I]`.
#[inline(always)]
fn dense<const I: usize, const O: usize>(
    w: &[f64],
    b: &[f64],
    x: &[f64; I],
    out: &mut [f64; O],
    relu: bool,
) {
    for ((o, row), &bias) in out.iter_mut().zip(w.chunks_exact(I)).zip(b) {
        let mut s = bias;
        for (wi, xi) in row.iter().zip(x) {
            s += wi * xi;
        }
        *o = if relu && s < 0.0 { 0.0 } else { s };
    }
}

/// Adds the layer's parameter gradient for output adjoint `delta` and
/// input `x`.
#[inline(always)]
fn accumulate<const I: usize, const O: usize>(
    gw: &mut [f64],
    gb: &mut [f64],
    delta: &[f64; O],
    x: &[f64; I],
) {
    for ((row, g), &d) in gw.chunks_exact_mut(I).zip(gb.iter_mut()).zip(delta) {
        *g += d;
        for (gwi, xi) in row.iter_mut().zip(x) {
            *gwi += d * xi;
        }
    }
}

/// The adjoint of the layer's input, `Wᵀ delta`, masked by the ReLU of the
/// layer below (its post-activation `below`, zero where inactive).
#[inline(always)]
fn pull_back<const I: usize, const O: usize>(
    w: &[f64],
    delta: &[f64; O],
    below: &[f64; I],
) -> [f64; I] {
    let mut adj = [0.0; I];
    for (row, &d) in w.chunks_exact(I).zip(delta) {
        for (a, wi) in adj.iter_mut().zip(row) {
            *a += wi * d;
        }
    }
    for (a, &h) in adj.iter_mut().zip(below) {
        if h <= 0.0 {
            *a = 0.0;
        }
    }
    adj
}

impl Network {
    /// He-uniform weights, zero biases.
    fn initial(scaling: Standardisation<f64, IN>, rng: &mut ChaCha8Rng) -> Self {
        let mut params = Box::new([0.0; PARAMS]);
        for (start, end, fan_in) in [(W1, B1, IN), (W2, B2, H), (W3, B3, H), (W4, B4, H)] {
            let bound = (6.0 / fan_in as f64).sqrt();
            for p in params.get_mut(start..end).into_iter().flatten() {
                *p = rng.random_range(-bound..bound);
            }
        }
        Self { params, scaling }
    }

    /// A network from parameters in the core's order.
    pub fn from_params(
        params: &[f64],
        scaling: Standardisation<f64, IN>,
    ) -> Result<Self, MlpError> {
        let params: Box<[f64; PARAMS]> =
            params
                .to_vec()
                .into_boxed_slice()
                .try_into()
                .map_err(|p: Box<[f64]>| MlpError::WrongLength {
                    expected: PARAMS,
                    got: p.len(),
                })?;
        if let Some(index) = params.iter().position(|p| !p.is_finite()) {
            return Err(MlpError::NonFinite { index });
        }
        Ok(Self { params, scaling })
    }

    /// The parameters in the core's order (see [`infeat::mlp`]).
    pub fn params(&self) -> &[f64] {
        &self.params[..]
    }

    /// The standardisation.
    pub fn scaling(&self) -> &Standardisation<f64, IN> {
        &self.scaling
    }

    fn standardise(&self, x: &[f64; IN]) -> [f64; IN] {
        let (m, s) = (self.scaling.in_mean(), self.scaling.in_std());
        std::array::from_fn(|i| (x[i] - m[i]) / s[i])
    }

    /// Output in standardised units, keeping the activations.
    #[inline(always)]
    fn pass(&self, z: &[f64; IN], act: &mut Activations) -> f64 {
        let p = &self.params[..];
        dense(&p[W1..B1], &p[B1..W2], z, &mut act.a1, true);
        dense(&p[W2..B2], &p[B2..W3], &act.a1, &mut act.a2, true);
        dense(&p[W3..B3], &p[B3..W4], &act.a2, &mut act.a3, true);
        let mut y = [0.0; 1];
        dense(&p[W4..B4], &p[B4..], &act.a3, &mut y, false);
        y[0]
    }

    /// The trainer's own prediction at the raw input `x`.
    pub fn predict(&self, x: &[f64; IN]) -> f64 {
        let mut act = Activations::ZERO;
        let y = self.pass(&self.standardise(x), &mut act);
        self.scaling.out_mean() + self.scaling.out_std() * y
    }

    /// The core model with these parameters and this standardisation.
    pub fn to_feature_mlp(&self) -> Result<FeatureMlp<f64>, MlpError> {
        FeatureMlp::from_params(self.params(), self.scaling)
    }

    /// Adds the gradient of `|y − target| · weight` (standardised units) at
    /// `z` to `grad` and returns `|y − target|`.
    fn backprop(&self, z: &[f64; IN], target: f64, weight: f64, grad: &mut [f64]) -> f64 {
        let mut act = Activations::ZERO;
        let err = self.pass(z, &mut act) - target;
        let dy = if err > 0.0 {
            weight
        } else if err < 0.0 {
            -weight
        } else {
            0.0
        };
        let p = &self.params[..];
        let (g123, g4) = grad.split_at_mut(W4);
        let (gw4, gb4) = g4.split_at_mut(H);
        accumulate(gw4, gb4, &[dy], &act.a3);
        let d3 = pull_back(&p[W4..B4], &[dy], &act.a3);
        let (g12, g3) = g123.split_at_mut(W3);
        let (gw3, gb3) = g3.split_at_mut(H * H);
        accumulate(gw3, gb3, &d3, &act.a2);
        let d2 = pull_back(&p[W3..B3], &d3, &act.a2);
        let (g1, g2) = g12.split_at_mut(W2);
        let (gw2, gb2) = g2.split_at_mut(H * H);
        accumulate(gw2, gb2, &d2, &act.a1);
        let d1 = pull_back(&p[W2..B2], &d2, &act.a1);
        let (gw1, gb1) = g1.split_at_mut(H * IN);
        accumulate(gw1, gb1, &d1, z);
        err.abs()
    }
}

impl Network {
    /// The slope `s = ∂y/∂z_u` (standardised units) at `z` and, when
    /// `s < margin`, adds the gradient of `weight · (margin − s)` to `grad`.
    ///
    /// With the ReLU masks of the pass fixed, `s = w4ᵀ D3 W3 D2 W2 D1 W1[:, u]`
    /// is multilinear in the weights and independent of the biases, so its
    /// parameter gradient is one more reverse pass over the forward
    /// tangents `t_k` (the activations' derivatives along `z_u`).
    fn backprop_slope_penalty(
        &self,
        z: &[f64; IN],
        margin: f64,
        weight: f64,
        grad: &mut [f64],
    ) -> f64 {
        let mut act = Activations::ZERO;
        self.pass(z, &mut act);
        let p = &self.params[..];
        let mask = |t: &mut [f64; H], a: &[f64; H]| {
            for (ti, &ai) in t.iter_mut().zip(a) {
                if ai <= 0.0 {
                    *ti = 0.0;
                }
            }
        };
        let mut t1: [f64; H] =
            std::array::from_fn(|j| p.get(W1 + j * IN + 2).copied().unwrap_or(0.0));
        mask(&mut t1, &act.a1);
        let mut t2 = [0.0; H];
        dense(&p[W2..B2], &[0.0; H], &t1, &mut t2, false);
        mask(&mut t2, &act.a2);
        let mut t3 = [0.0; H];
        dense(&p[W3..B3], &[0.0; H], &t2, &mut t3, false);
        mask(&mut t3, &act.a3);
        let slope: f64 = p[W4..B4].iter().zip(&t3).map(|(w, t)| w * t).sum();
        if slope >= margin {
            return slope;
        }
        let ds = -weight;
        let mut no_bias = [0.0; H];
        for (g, t) in grad[W4..B4].iter_mut().zip(&t3) {
            *g += ds * t;
        }
        let l3 = pull_back(&p[W4..B4], &[ds], &act.a3);
        accumulate(&mut grad[W3..B3], &mut no_bias, &l3, &t2);
        let l2 = pull_back(&p[W3..B3], &l3, &act.a2);
        accumulate(&mut grad[W2..B2], &mut no_bias, &l2, &t1);
        let l1 = pull_back(&p[W2..B2], &l2, &act.a1);
        for (row, l) in grad[W1..B1].chunks_exact_mut(IN).zip(&l1) {
            if let Some(g) = row.get_mut(2) {
                *g += l;
            }
        }
        slope
    }
}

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
struct Split {
    train_x: Vec<[f64; IN]>,
    train_y: Vec<f64>,
    val_x: Vec<[f64; IN]>,
    val_y: Vec<f64>,
}

impl Split {
    fn new(x: &[[f64; IN]], y: &[f64], is_validation: &[bool]) -> Self {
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

/// Trains one network as [`train_channel`] trains a forward model, on a
/// given split of `(input, target)` pairs in SI units: the training split's
/// standardisation, `config.epochs` epochs of Adam on the L1 loss in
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
/// reference implementation (`tests/tests/trainer_reference.rs`).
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
struct Fitted {
    initial: Network,
    best: Network,
    best_epoch: usize,
    validation_loss: f64,
}

/// Trains one network by Adam on the L1 loss with cosine step decay and
/// keeps the parameters of the best validation epoch.
fn fit(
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

/// The 50th, 75th and 95th percentiles of a set of absolute errors.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl Percentiles {
    /// Percentiles of `|e|` over `errors` (linear interpolation between
    /// order statistics, as numpy's default); all zero for no errors, NaN
    /// errors sort last.
    pub fn of_abs(errors: impl IntoIterator<Item = f64>) -> Self {
        let mut e: Vec<f64> = errors.into_iter().map(f64::abs).collect();
        e.sort_by(f64::total_cmp);
        let at = |q: f64| -> f64 { interpolated_quantile(&e, q).unwrap_or(0.0) };
        Self {
            p50: at(0.5),
            p75: at(0.75),
            p95: at(0.95),
        }
    }
}

/// The paper's Sec. IV-B accuracy figures of one channel's pair, in the
/// channel's units (m/s² and m/s for speed, rad/s² and rad/s for turn rate).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ChannelAccuracy {
    /// Samples evaluated.
    pub samples: usize,
    /// `|f(v, ω, u) − ξ'|` against the measured rate.
    pub forward: Percentiles,
    /// `|f⁻¹(v, ω, ξ'^f) − u|` against the true command.
    pub inverse: Percentiles,
    /// `|f(v, ω, f⁻¹(v, ω, ξ'^f)) − ξ'^f|`.
    pub round_trip: Percentiles,
    /// `|ξ' − median(ξ')|`: the best constant predictor, for scale.
    pub constant_predictor: Percentiles,
}

/// Both channels' accuracy (the `model_accuracy` of `summary.json`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ModelAccuracy {
    /// Speed channel.
    pub speed: ChannelAccuracy,
    /// Turn-rate channel.
    pub turn_rate: ChannelAccuracy,
}

/// The median (0 for no values).
fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    stats::median(&mut values)
}

/// The accuracy of a forward/inverse pair on `samples`.
pub fn evaluate_pair(
    forward: &FeatureMlp<f64>,
    inverse: &FeatureMlp<f64>,
    samples: &[ChannelSample],
) -> ChannelAccuracy {
    let mut fwd = Vec::with_capacity(samples.len());
    let mut inv = Vec::with_capacity(samples.len());
    let mut round = Vec::with_capacity(samples.len());
    for s in samples {
        let feature = forward.forward(&s.inputs());
        let command = inverse.forward(&[s.v, s.omega, feature]);
        fwd.push(feature - s.rate);
        inv.push(command - s.command);
        round.push(forward.forward(&[s.v, s.omega, command]) - feature);
    }
    let centre = median(samples.iter().map(|s| s.rate).collect());
    ChannelAccuracy {
        samples: samples.len(),
        forward: Percentiles::of_abs(fwd),
        inverse: Percentiles::of_abs(inv),
        round_trip: Percentiles::of_abs(round),
        constant_predictor: Percentiles::of_abs(samples.iter().map(|s| s.rate - centre)),
    }
}

/// Which input-feature pair a regression refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PairKind {
    /// Feature = command (the "BLR" baseline).
    Identity,
    /// The learned forward network.
    Learned,
}

/// The `(φ, ξ')` pairs with `φ = [u, ξ]` of the identity pair (eq. 19 with
/// `ξ'^f = u`).
pub fn identity_blr_samples(data: &ChannelData) -> Vec<([f64; 2], f64)> {
    data.samples
        .iter()
        .map(|s| ([s.command, s.own(data.channel)], s.rate))
        .collect()
}

/// One channel's trained pair.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedChannel {
    /// Which channel.
    pub channel: Channel,
    /// The forward network as trained.
    pub forward: Network,
    /// The inverse network as trained.
    pub inverse: Network,
    /// The forward network as the core runs it.
    pub forward_mlp: FeatureMlp<f64>,
    /// The inverse network as the core runs it.
    pub inverse_mlp: FeatureMlp<f64>,
    /// Accuracy on the validation split.
    pub accuracy: ChannelAccuracy,
    /// One report per epoch, forward then inverse.
    pub history: Vec<EpochReport>,
}

impl TrainedChannel {
    /// The pair as the core's input-feature model (default refinement).
    pub fn learned_feature(&self) -> LearnedFeature<f64> {
        LearnedFeature::new(
            self.forward_mlp.clone(),
            self.inverse_mlp.clone(),
            Refinement::default(),
        )
    }

    /// The pair's accuracy on other data of this channel.
    pub fn evaluate(&self, data: &ChannelData) -> ChannelAccuracy {
        evaluate_pair(&self.forward_mlp, &self.inverse_mlp, &data.samples)
    }

    /// The `(φ, ξ')` pairs of the batch regression that gives the online
    /// model's initial values: `φ = [f(v, ω, u), ξ]` for
    /// [`PairKind::Learned`], `φ = [u, ξ]` for [`PairKind::Identity`].
    pub fn blr_samples(&self, data: &ChannelData, kind: PairKind) -> Vec<([f64; 2], f64)> {
        match kind {
            PairKind::Identity => identity_blr_samples(data),
            PairKind::Learned => data
                .samples
                .iter()
                .map(|s| {
                    (
                        [self.forward_mlp.forward(&s.inputs()), s.own(data.channel)],
                        s.rate,
                    )
                })
                .collect(),
        }
    }

    /// The online model fitted to `data` by batch Bayesian linear
    /// regression from `prior` (paper Sec. III-A3: the initial values come
    /// from the training data); `forgetting` applies to later updates.
    pub fn initial_blr(
        &self,
        data: &ChannelData,
        kind: PairKind,
        prior: NigPrior<f64, 2>,
        forgetting: Forgetting<f64>,
    ) -> Result<RecursiveBlr<f64, 2>, BlrError> {
        let samples = self.blr_samples(data, kind);
        RecursiveBlr::from_batch(
            prior,
            forgetting,
            samples
                .into_iter()
                .map(|([a, b], y)| (SVector::<f64, 2>::new(a, b), y)),
        )
    }
}

/// Smallest number of samples [`train_channel`] accepts.
pub const MIN_SAMPLES: usize = 20;

/// Trains one channel's forward model and then its inverse on the data set
/// the forward model generates (see the [module docs](self)).
pub fn train_channel(
    data: &ChannelData,
    config: &TrainConfig,
    progress: Progress<'_>,
) -> Result<TrainedChannel, TrainError> {
    config.check()?;
    let n = data.samples.len();
    if n < MIN_SAMPLES {
        return Err(TrainError::TooFewSamples {
            got: n,
            needed: MIN_SAMPLES,
        });
    }
    if let Some(i) = data
        .samples
        .iter()
        .position(|s| !(s.inputs().iter().all(|x| x.is_finite()) && s.rate.is_finite()))
    {
        return Err(TrainError::NonFiniteSample(i));
    }
    let channel = data.channel;
    let mut rng = ChaCha8Rng::seed_from_u64(
        config
            .seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(channel.index() as u64 + 1),
    );

    let n_val = ((n as f64 * config.validation_fraction).round() as usize).clamp(1, n - 1);
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng);
    let mut is_validation = vec![false; n];
    for &i in order.iter().take(n_val) {
        if let Some(v) = is_validation.get_mut(i) {
            *v = true;
        }
    }

    let mut history = Vec::with_capacity(config.epochs + config.inverse_epochs);
    let mut report = |role, epochs, epoch, train_loss, validation_loss| {
        let r = EpochReport {
            channel,
            role,
            epoch,
            epochs,
            train_loss,
            validation_loss,
        };
        progress(&r);
        history.push(r);
    };

    let x: Vec<[f64; IN]> = data.samples.iter().map(ChannelSample::inputs).collect();
    let y: Vec<f64> = data.samples.iter().map(|s| s.rate).collect();
    let forward = fit(
        &Split::new(&x, &y, &is_validation),
        config.epochs,
        config,
        true,
        &mut rng,
        |e, tl, vl| report(NetworkRole::Forward, config.epochs, e, tl, vl),
    )
    .map_err(|_| TrainError::Diverged {
        channel,
        role: NetworkRole::Forward,
    })?
    .best;
    let forward_mlp = forward.to_feature_mlp()?;

    // D^f: the forward model's noise-free features on the same samples.
    let xf: Vec<[f64; IN]> = data
        .samples
        .iter()
        .map(|s| [s.v, s.omega, forward_mlp.forward(&s.inputs())])
        .collect();
    let u: Vec<f64> = data.samples.iter().map(|s| s.command).collect();
    let inverse = fit(
        &Split::new(&xf, &u, &is_validation),
        config.inverse_epochs,
        config,
        false,
        &mut rng,
        |e, tl, vl| report(NetworkRole::Inverse, config.inverse_epochs, e, tl, vl),
    )
    .map_err(|_| TrainError::Diverged {
        channel,
        role: NetworkRole::Inverse,
    })?
    .best;
    let inverse_mlp = inverse.to_feature_mlp()?;

    let validation: Vec<ChannelSample> = data
        .samples
        .iter()
        .zip(&is_validation)
        .filter_map(|(s, &v)| v.then_some(*s))
        .collect();
    let accuracy = evaluate_pair(&forward_mlp, &inverse_mlp, &validation);
    Ok(TrainedChannel {
        channel,
        forward,
        inverse,
        forward_mlp,
        inverse_mlp,
        accuracy,
        history,
    })
}

/// Both channels' trained pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedModels {
    /// Speed channel.
    pub speed: TrainedChannel,
    /// Turn-rate channel.
    pub turn_rate: TrainedChannel,
}

impl TrainedModels {
    /// One channel's pair.
    pub fn channel(&self, channel: Channel) -> &TrainedChannel {
        match channel {
            Channel::Speed => &self.speed,
            Channel::TurnRate => &self.turn_rate,
        }
    }

    /// Accuracy on the validation splits.
    pub fn accuracy(&self) -> ModelAccuracy {
        ModelAccuracy {
            speed: self.speed.accuracy,
            turn_rate: self.turn_rate.accuracy,
        }
    }

    /// Accuracy on every transition of another log (e.g. held-out runs).
    pub fn evaluate(&self, log: &Log) -> ModelAccuracy {
        let transitions = log.transitions();
        let on = |c: Channel| {
            self.channel(c)
                .evaluate(&ChannelData::from_transitions(&transitions, c))
        };
        ModelAccuracy {
            speed: on(Channel::Speed),
            turn_rate: on(Channel::TurnRate),
        }
    }
}

/// Trains both channels' pairs on every transition of `log` (on two threads
/// when `config.parallel`; the result does not depend on it).
pub fn train(
    log: &Log,
    config: &TrainConfig,
    progress: Progress<'_>,
) -> Result<TrainedModels, TrainError> {
    config.check()?;
    let transitions = log.transitions();
    let speed = ChannelData::from_transitions(&transitions, Channel::Speed);
    let turn = ChannelData::from_transitions(&transitions, Channel::TurnRate);
    let (speed, turn_rate) = if config.parallel {
        std::thread::scope(|s| {
            let worker = s.spawn(|| train_channel(&turn, config, progress));
            let speed = train_channel(&speed, config, progress);
            let turn = worker.join().map_err(|_| TrainError::WorkerPanicked);
            (speed, turn.and_then(|t| t))
        })
    } else {
        (
            train_channel(&speed, config, progress),
            train_channel(&turn, config, progress),
        )
    };
    Ok(TrainedModels {
        speed: speed?,
        turn_rate: turn_rate?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_network(seed: u64) -> Network {
        let scaling = Standardisation::new([0.3, -0.1, 0.5], [0.7, 0.4, 0.6], 0.2, 1.5)
            .expect("valid scaling");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut net = Network::initial(scaling, &mut rng);
        for b in [B1..W2, B2..W3, B3..W4, B4..PARAMS] {
            for p in net.params.get_mut(b).into_iter().flatten() {
                *p = rng.random_range(-0.3..0.3);
            }
        }
        net
    }

    /// The parameter blocks, for reporting and coverage.
    const BLOCKS: [(&str, std::ops::Range<usize>); 8] = [
        ("W1", W1..B1),
        ("b1", B1..W2),
        ("W2", W2..B2),
        ("b2", B2..W3),
        ("W3", W3..B3),
        ("b3", B3..W4),
        ("w4", W4..B4),
        ("b4", B4..PARAMS),
    ];

    /// Inputs (standardised units) at which the gradients are checked.
    const PROBES: [[f64; IN]; 3] = [[0.4, -1.1, 0.8], [-0.7, 0.3, -0.2], [1.2, 0.9, 1.5]];

    /// The smallest `|pre-activation|` of the hidden units at `z`: a
    /// central difference with step `h` is exact (up to rounding) only if no
    /// ReLU changes side, which a step of `h` in one parameter cannot do
    /// when this is much larger than `h` times the largest activation.
    fn min_abs_preactivation(net: &Network, z: &[f64; IN]) -> f64 {
        let p = &net.params[..];
        let mut pre1 = [0.0; H];
        dense(&p[W1..B1], &p[B1..W2], z, &mut pre1, false);
        let a1 = pre1.map(|x| x.max(0.0));
        let mut pre2 = [0.0; H];
        dense(&p[W2..B2], &p[B2..W3], &a1, &mut pre2, false);
        let a2 = pre2.map(|x| x.max(0.0));
        let mut pre3 = [0.0; H];
        dense(&p[W3..B3], &p[B3..W4], &a2, &mut pre3, false);
        pre1.iter()
            .chain(&pre2)
            .chain(&pre3)
            .fold(f64::INFINITY, |m, x| m.min(x.abs()))
    }

    /// Finite-difference step of both gradient tests.
    const H_STEP: f64 = 1e-6;

    /// `|numeric − analytic| ≤ 1e-7 · |analytic| + 1e-8`. With the ReLU
    /// masks fixed the output is linear in any single parameter (each
    /// appears once in the chain of layers), and so is the slope `∂y/∂z_u`
    /// (it is multilinear in the weights and does not depend on the
    /// biases), so a central difference is exact but for rounding: about
    /// `ε·|y|/h ≈ 1e-16 · 3 / 1e-6 ≈ 3e-10` here. The bound is 30 times
    /// that, while a wrong index, a missed ReLU mask or a factor error
    /// shows as an error of the size of the entry itself (entries of
    /// interest are 1e-3 to 1).
    fn close(numeric: f64, analytic: f64) -> bool {
        (numeric - analytic).abs() <= 1e-7 * analytic.abs() + 1e-8
    }

    /// In every block, at least half of the entries that can have a
    /// gradient (`expected`) had a sizeable one at some probe, so the
    /// tolerance above is tested against non-trivial values everywhere.
    fn assert_every_block_covered(nonzero: &[bool], expected: impl Fn(usize) -> bool) {
        for (name, range) in BLOCKS {
            let candidates: Vec<usize> = range.filter(|&i| expected(i)).collect();
            let covered = candidates
                .iter()
                .filter(|&&i| nonzero.get(i).copied().unwrap_or(false))
                .count();
            assert!(
                covered * 2 >= candidates.len(),
                "block {name}: only {covered} of {} entries had a gradient above 1e-3",
                candidates.len()
            );
        }
    }

    /// The L1 loss's gradient, every one of the 941 parameters at three
    /// inputs, with the error on either side of the target.
    #[test]
    fn gradient_matches_finite_differences() {
        let net = test_network(5);
        let weight = 0.37;
        let mut nonzero = vec![false; PARAMS];
        for z in PROBES {
            assert!(
                min_abs_preactivation(&net, &z) > 1e-3,
                "probe {z:?} near a kink"
            );
            let mut act = Activations::ZERO;
            let y = net.pass(&z, &mut act);
            // Target above and below the output: both signs of the error.
            for target in [y - 2.0, y + 1.5] {
                let loss = |n: &Network| {
                    let mut act = Activations::ZERO;
                    weight * (n.pass(&z, &mut act) - target).abs()
                };
                let mut grad = vec![0.0; PARAMS];
                let err = net.backprop(&z, target, weight, &mut grad);
                assert!((err - (y - target).abs()).abs() < 1e-12);
                for i in 0..PARAMS {
                    let mut plus = net.clone();
                    plus.params[i] += H_STEP;
                    let mut minus = net.clone();
                    minus.params[i] -= H_STEP;
                    let numeric = (loss(&plus) - loss(&minus)) / (2.0 * H_STEP);
                    assert!(
                        close(numeric, grad[i]),
                        "param {i}: numeric {numeric}, analytic {}",
                        grad[i]
                    );
                    nonzero[i] |= grad[i].abs() > 1e-3;
                }
            }
        }
        assert_every_block_covered(&nonzero, |_| true);
    }

    /// The monotonicity penalty: its slope against a finite difference in
    /// the command input, and its parameter gradient (of
    /// `weight · (margin − slope)` while active) against finite
    /// differences of that slope, every parameter at three inputs; an
    /// inactive penalty adds nothing.
    #[test]
    fn slope_penalty_gradient_matches_finite_differences() {
        let net = test_network(11);
        let weight = 0.6;
        let mut nonzero = vec![false; PARAMS];
        let slope_of = |n: &Network, z: &[f64; IN]| {
            let mut scratch = vec![0.0; PARAMS];
            // margin −∞: never active, so only the slope is computed.
            n.backprop_slope_penalty(z, f64::NEG_INFINITY, weight, &mut scratch)
        };
        for z in PROBES {
            assert!(
                min_abs_preactivation(&net, &z) > 1e-3,
                "probe {z:?} near a kink"
            );
            let slope = slope_of(&net, &z);
            let output_at = |u: f64| {
                let mut act = Activations::ZERO;
                net.pass(&[z[0], z[1], u], &mut act)
            };
            let numeric_slope =
                (output_at(z[2] + H_STEP) - output_at(z[2] - H_STEP)) / (2.0 * H_STEP);
            assert!(
                close(numeric_slope, slope),
                "slope at {z:?}: numeric {numeric_slope}, analytic {slope}"
            );

            // Inactive (slope above the margin): the gradient is untouched.
            let mut grad = vec![0.0; PARAMS];
            let returned = net.backprop_slope_penalty(&z, slope - 1.0, weight, &mut grad);
            assert_eq!(returned, slope);
            assert!(grad.iter().all(|&g| g == 0.0));

            // Active: the gradient of weight · (margin − slope).
            let margin = slope + 1.0;
            let returned = net.backprop_slope_penalty(&z, margin, weight, &mut grad);
            assert_eq!(returned, slope);
            for i in 0..PARAMS {
                let mut plus = net.clone();
                plus.params[i] += H_STEP;
                let mut minus = net.clone();
                minus.params[i] -= H_STEP;
                let penalty = |n: &Network| weight * (margin - slope_of(n, &z));
                let numeric = (penalty(&plus) - penalty(&minus)) / (2.0 * H_STEP);
                assert!(
                    close(numeric, grad[i]),
                    "param {i}: numeric {numeric}, analytic {}",
                    grad[i]
                );
                nonzero[i] |= grad[i].abs() > 1e-3;
            }
        }
        // The slope depends neither on the biases nor on the first layer's
        // weights of the other two inputs: their gradient is zero (checked
        // above against the finite differences), so they are not required
        // to be covered.
        let is_bias = |i: usize| {
            BLOCKS
                .iter()
                .any(|(n, r)| n.starts_with('b') && r.contains(&i))
        };
        let is_other_w1_input = |i: usize| (W1..B1).contains(&i) && (i - W1) % IN != 2;
        assert_every_block_covered(&nonzero, |i| !is_bias(i) && !is_other_w1_input(i));
    }

    #[test]
    fn export_reproduces_the_trainers_predictions() {
        let net = test_network(9);
        let mlp = net.to_feature_mlp().expect("exports");
        for k in 0..50 {
            let x = [
                k as f64 * 0.07 - 1.0,
                (k as f64 * 0.3).sin(),
                1.6 - k as f64 * 0.04,
            ];
            assert!((net.predict(&x) - mlp.forward(&x)).abs() <= 1e-12);
        }
    }

    #[test]
    fn percentiles_interpolate() {
        let p = Percentiles::of_abs((0..=100).map(|i| -(i as f64)));
        assert_eq!((p.p50, p.p75, p.p95), (50.0, 75.0, 95.0));
        assert_eq!(Percentiles::of_abs([]), Percentiles::default());
    }
}

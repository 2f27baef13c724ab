//! Training the input-feature pairs: per channel the forward model, the
//! noise-free data set `D^f` it generates on the same samples, and the
//! inverse model trained on that; then both channels, on two threads.

use infeat::input_feature::{LearnedFeature, Refinement};
use infeat::mlp::FeatureMlp;
use infeat::Channel;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::accuracy::{evaluate_pair, ChannelAccuracy, ModelAccuracy};
use super::config::{EpochReport, NetworkRole, Progress, TrainConfig, TrainError};
use super::fit::{fit, Split};
use super::network::{Network, IN};
use crate::world::dataset::{ChannelData, ChannelSample, Log};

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
}

/// Smallest number of samples [`train_channel`] accepts.
pub const MIN_SAMPLES: usize = 20;

/// Trains one channel's forward model and then its inverse on the data set
/// the forward model generates (see the [module docs](super)).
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

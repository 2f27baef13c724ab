//! The trainer's settings, its errors and its per-epoch progress reports.

use std::fmt;

use infeat::mlp::MlpError;
use infeat::Channel;
use serde::{Deserialize, Serialize};

pub use infeat::model_file::NetworkRole;

/// Settings of [`train`](super::train) and
/// [`train_channel`](super::train_channel).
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
    pub(super) fn check(&self) -> Result<(), TrainError> {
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
    /// The loss of [`train_network`](super::train_network)'s network became
    /// non-finite.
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

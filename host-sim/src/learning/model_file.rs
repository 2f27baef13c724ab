//! The trained-model file on the host: reading and writing files, and
//! building one from trained models. The format — both channels' networks,
//! the command limits and each pair's initial online models, versioned and
//! checksummed — is the core's ([`infeat::model_file`], documented byte by
//! byte there), so that what `infeat-sim train` writes is exactly what the
//! node reads.
//!
//! # Example
//!
//! ```
//! use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
//! use infeat::mlp::{FeatureMlp, Standardisation};
//! use infeat::model_file::OnlineRecord;
//! use infeat::{Channel, Interval};
//! use infeat_sim::learning::model_file::{file_len, ChannelModel, ModelFile, ScalarKind};
//! use nalgebra::{Matrix2, Vector2};
//!
//! let net = FeatureMlp::from_params(&[0.01; 941], Standardisation::identity())?;
//! let channel = |lo, hi| ChannelModel {
//!     forward: net.clone(),
//!     inverse: net.clone(),
//!     limits: Interval::new(lo, hi).unwrap(),
//! };
//! let prior = NigPrior { mean: Vector2::new(1.0, 0.0), covariance: Matrix2::identity(), a: 2.0, b: 0.1 };
//! let online = OnlineRecord::of(&RecursiveBlr::new(prior, Forgetting::default())?);
//! let file = ModelFile {
//!     scalar: ScalarKind::F32,
//!     speed: channel(-0.5, 1.6),
//!     turn_rate: channel(-1.0, 1.0),
//!     identity_online: [online; 2],
//!     learned_online: [online; 2],
//! };
//! let bytes = file.to_bytes()?;
//! assert_eq!(bytes.len(), file_len(ScalarKind::F32));
//! assert_eq!(ModelFile::from_bytes(&bytes)?.channel(Channel::Speed).limits.hi, 1.6f32 as f64);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt;
use std::io;
use std::path::Path;

use infeat::blr::RecursiveBlr;
use infeat::input_feature::{LearnedFeature, Refinement};
use infeat::model_file::{self as format, ChannelRecord, OnlineRecord};
pub use infeat::model_file::{file_len, ModelFileError as FormatError, ScalarKind, VERSION};
use infeat::{Channel, Interval};

use crate::learning::model_set::ModelSet;
use crate::world::dataset::channel_limits;

/// A model file's learned pairs and command limits, speed then turn rate.
type PairsAndLimits = ([LearnedFeature<f64>; 2], [Interval<f64>; 2]);

/// One channel's pair and command limits.
pub type ChannelModel = ChannelRecord<f64>;

/// Why a model file could not be written or read.
#[derive(Debug)]
pub enum ModelFileError {
    /// Reading or writing the file failed.
    Io(io::Error),
    /// The bytes are not a valid model file (see [`FormatError`]).
    Format(FormatError),
    /// The command limits the models were trained for are invalid.
    InvalidLimits,
}

impl fmt::Display for ModelFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "model file I/O failed: {e}"),
            Self::Format(e) => write!(f, "{e}"),
            Self::InvalidLimits => f.write_str("invalid command limits"),
        }
    }
}

impl std::error::Error for ModelFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::Format(e) => Some(e),
            Self::InvalidLimits => None,
        }
    }
}

impl From<io::Error> for ModelFileError {
    fn from(e: io::Error) -> Self {
        Self::Io(e)
    }
}

impl From<FormatError> for ModelFileError {
    fn from(e: FormatError) -> Self {
        Self::Format(e)
    }
}

/// The contents of a model file (values held in `f64`; an `f32` file holds
/// them rounded to `f32`).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile {
    /// Precision the file stores.
    pub scalar: ScalarKind,
    /// Speed channel.
    pub speed: ChannelModel,
    /// Turn-rate channel.
    pub turn_rate: ChannelModel,
    /// The identity pair's initial online models, speed then turn rate.
    pub identity_online: [OnlineRecord<f64>; 2],
    /// The learned pair's initial online models, speed then turn rate.
    pub learned_online: [OnlineRecord<f64>; 2],
}

impl ModelFile {
    /// The file for a model set: its learned pairs, command limits and both
    /// pair kinds' initial online models.
    pub fn from_models(models: &ModelSet, scalar: ScalarKind) -> Result<Self, ModelFileError> {
        let channel = |c: Channel| -> Result<ChannelModel, ModelFileError> {
            let pair = &models.learned[c.index()];
            Ok(ChannelModel {
                forward: pair.forward().clone(),
                inverse: pair.inverse().clone(),
                limits: channel_limits(&models.limits, c).ok_or(ModelFileError::InvalidLimits)?,
            })
        };
        Ok(Self {
            scalar,
            speed: channel(Channel::Speed)?,
            turn_rate: channel(Channel::TurnRate)?,
            identity_online: models.identity_online.each_ref().map(OnlineRecord::of),
            learned_online: models.learned_online.each_ref().map(OnlineRecord::of),
        })
    }

    /// One channel's model.
    pub fn channel(&self, channel: Channel) -> &ChannelModel {
        match channel {
            Channel::Speed => &self.speed,
            Channel::TurnRate => &self.turn_rate,
        }
    }

    /// The core's view of the same contents.
    pub fn to_format(&self) -> format::ModelFile<f64> {
        format::ModelFile {
            scalar: self.scalar,
            channels: [self.speed.clone(), self.turn_rate.clone()],
            identity: self.identity_online,
            learned: self.learned_online,
        }
    }

    /// Encodes the file (see [`infeat::model_file`]); fails when a value
    /// does not survive the file's precision (e.g. overflows `f32`).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelFileError> {
        let mut out = vec![0u8; file_len(self.scalar)];
        let n = self.to_format().encode(&mut out)?;
        out.truncate(n);
        Ok(out)
    }

    /// Decodes and checks a file (see [`infeat::model_file`]).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelFileError> {
        let f = format::ModelFile::<f64>::decode(bytes)?;
        let [speed, turn_rate] = f.channels;
        Ok(Self {
            scalar: f.scalar,
            speed,
            turn_rate,
            identity_online: f.identity,
            learned_online: f.learned,
        })
    }

    /// Writes the file (created or truncated).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelFileError> {
        std::fs::write(path, self.to_bytes()?)?;
        Ok(())
    }

    /// Reads and checks a file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelFileError> {
        Self::from_bytes(&std::fs::read(path)?)
    }
}

/// A model set is read from a model file here, beside the file's format,
/// so that the model set knows nothing of files.
impl ModelSet {
    /// Everything a model file holds: the learned pairs, the command limits
    /// and both pair kinds' initial online models (no log needed).
    pub fn from_model_file(file: &ModelFile) -> anyhow::Result<Self> {
        let (learned, limits) = Self::pairs_of(file)?;
        let blr = |r: &OnlineRecord<f64>| {
            r.blr()
                .map_err(|e| anyhow::anyhow!("model file, initial online model: {e}"))
        };
        let pair = |rs: &[OnlineRecord<f64>; 2]| -> anyhow::Result<[RecursiveBlr<f64, 2>; 2]> {
            Ok([blr(&rs[0])?, blr(&rs[1])?])
        };
        Ok(Self {
            learned,
            identity_online: pair(&file.identity_online)?,
            learned_online: pair(&file.learned_online)?,
            limits,
        })
    }

    /// A model file's learned pairs (speed, turn rate) and command limits.
    pub fn pairs_of(file: &ModelFile) -> anyhow::Result<PairsAndLimits> {
        let pair = |ch| {
            file.channel(ch)
                .learned_feature::<f64>(Refinement::default())
                .map_err(|e| anyhow::anyhow!("model file, {ch:?} channel: {e}"))
        };
        let limits = [
            file.channel(Channel::Speed).limits,
            file.channel(Channel::TurnRate).limits,
        ];
        Ok(([pair(Channel::Speed)?, pair(Channel::TurnRate)?], limits))
    }
}

//! The trained-model file: both channels' forward and inverse input-feature
//! networks and command limits in one versioned, checksummed binary (DESIGN.md
//! "Interfaces": the file the host loads and the node accepts over the
//! protocol, so a robot gets new models without reflashing).
//!
//! # Format, version 1
//!
//! All integers and floats little-endian; a *scalar* is an IEEE-754 `f32`
//! or `f64` as the header says.
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 4 | magic `IFM1` (`49 46 4D 31`) |
//! | 4 | 2 | format version, `u16` = 1 |
//! | 6 | 1 | scalar kind: 1 = `f32`, 2 = `f64` |
//! | 7 | 1 | channels = 2 |
//! | 8 | 1 | network inputs = 3 |
//! | 9 | 1 | hidden width = 20 |
//! | 10 | 1 | inner hidden layers = 2 (so 3 hidden layers) |
//! | 11 | 1 | reserved = 0 |
//! | 12 | … | channel record for speed, then for turn rate |
//! | end − 4 | 4 | CRC-32/ISO-HDLC (zlib's CRC) of every byte before it, `u32` |
//!
//! A channel record is: channel id `u8` (0 = speed, 1 = turn rate), three
//! reserved zero bytes, the command limits `lo, hi` (2 scalars), then the
//! forward network `f(v, ω, u)` and the inverse network `f⁻¹(v, ω, ξ'^f)`,
//! each as `in_mean[3], in_std[3], out_mean, out_std` followed by its 941
//! parameters in the core's order ([`infeat::mlp`]): 949 scalars per
//! network, 1900 per channel. A version-1 file is therefore exactly
//! 15 224 bytes in `f32` and 30 424 bytes in `f64`.
//!
//! # Checks
//!
//! [`ModelFile::from_bytes`] checks, in this order, and reports the first
//! failure: the length reaches the header and checksum, the magic, the
//! version, the scalar kind, the shape, the exact length, the CRC, the
//! reserved bytes and channel ids, and finally every value (finite; limits
//! ordered; standard deviations positive). [`ModelFile::to_bytes`] decodes
//! what it encoded before returning it, so everything it writes loads.
//!
//! # Example
//!
//! ```
//! use infeat::mlp::{FeatureMlp, Standardisation};
//! use infeat::{Channel, Interval};
//! use infeat_sim::model_file::{ChannelModel, ModelFile, ScalarKind};
//!
//! let net = FeatureMlp::from_params(&[0.01; 941], Standardisation::identity())?;
//! let channel = |lo, hi| ChannelModel {
//!     forward: net.clone(),
//!     inverse: net.clone(),
//!     limits: Interval::new(lo, hi).unwrap(),
//! };
//! let file = ModelFile { scalar: ScalarKind::F32, speed: channel(-0.5, 1.6), turn_rate: channel(-1.0, 1.0) };
//! let bytes = file.to_bytes()?;
//! assert_eq!(bytes.len(), 15_224);
//! assert_eq!(ModelFile::from_bytes(&bytes)?.channel(Channel::Speed).limits.hi, 1.6f32 as f64);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt;
use std::io;
use std::path::Path;

use crc::{Crc, CRC_32_ISO_HDLC};
use infeat::input_feature::{LearnedFeature, Refinement};
use infeat::mlp::{FeatureMlp, MlpError, Standardisation};
use infeat::{Channel, Interval, Scalar};

use crate::dataset::CommandLimits;
use crate::training::{NetworkRole, TrainedModels, PARAMS};

/// The file's magic bytes.
pub const MAGIC: [u8; 4] = *b"IFM1";
/// The format version this code reads and writes.
pub const VERSION: u16 = 1;
/// Header bytes before the first channel record.
pub const HEADER_LEN: usize = 12;
/// Trailing checksum bytes.
pub const CRC_LEN: usize = 4;

const CHANNELS: u8 = 2;
const INPUTS: u8 = 3;
const WIDTH: u8 = 20;
const INNER: u8 = 2;
/// Scalars per network: standardisation (8) and parameters.
const NETWORK_SCALARS: usize = 8 + PARAMS;
/// Scalars per channel record: limits and two networks.
const CHANNEL_SCALARS: usize = 2 + 2 * NETWORK_SCALARS;
/// Bytes of a channel record before its scalars.
const CHANNEL_PREFIX: usize = 4;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// The scalar type the values are stored in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ScalarKind {
    /// IEEE-754 single precision (what the MCU runs).
    F32 = 1,
    /// IEEE-754 double precision.
    F64 = 2,
}

impl ScalarKind {
    /// Bytes per scalar.
    pub const fn size(self) -> usize {
        match self {
            ScalarKind::F32 => 4,
            ScalarKind::F64 => 8,
        }
    }

    fn from_code(code: u8) -> Option<Self> {
        match code {
            1 => Some(ScalarKind::F32),
            2 => Some(ScalarKind::F64),
            _ => None,
        }
    }
}

/// The exact length of a version-1 file with `scalar` values.
pub const fn file_len(scalar: ScalarKind) -> usize {
    HEADER_LEN + 2 * (CHANNEL_PREFIX + CHANNEL_SCALARS * scalar.size()) + CRC_LEN
}

/// Why a model file could not be written or read.
#[derive(Debug)]
pub enum ModelFileError {
    /// Reading or writing the file failed.
    Io(io::Error),
    /// Shorter than a header and a checksum.
    TooShort {
        /// Bytes given.
        len: usize,
    },
    /// The first four bytes are not `IFM1`.
    BadMagic([u8; 4]),
    /// A format version this code does not read.
    UnsupportedVersion(u16),
    /// The scalar-kind byte is neither 1 (`f32`) nor 2 (`f64`).
    UnknownScalarKind(u8),
    /// Networks or channel count of another shape than 2 channels of
    /// 3 → 3 × 20 → 1.
    UnsupportedShape {
        /// Channels in the file.
        channels: u8,
        /// Network inputs.
        inputs: u8,
        /// Hidden width.
        width: u8,
        /// Inner hidden layers.
        inner: u8,
    },
    /// The length does not match the header.
    WrongLength {
        /// Length the header implies.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The checksum does not match: the file is corrupt.
    CrcMismatch {
        /// Checksum stored in the file.
        stored: u32,
        /// Checksum of the contents.
        computed: u32,
    },
    /// A reserved byte is not zero, or a channel record has the wrong id.
    BadChannelRecord {
        /// Record position (0 = speed, 1 = turn rate).
        index: usize,
    },
    /// A command limit is not finite, or `lo > hi`.
    InvalidLimits(Channel),
    /// A network's values do not make a valid model (non-finite parameter,
    /// invalid standardisation).
    InvalidNetwork {
        /// Which channel.
        channel: Channel,
        /// Which network.
        role: NetworkRole,
        /// What is wrong.
        error: MlpError,
    },
}

impl fmt::Display for ModelFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "model file I/O failed: {e}"),
            Self::TooShort { len } => write!(f, "model file too short ({len} bytes)"),
            Self::BadMagic(m) => write!(f, "not a model file (magic {m:02x?}, expected \"IFM1\")"),
            Self::UnsupportedVersion(v) => {
                write!(
                    f,
                    "model file version {v} not supported (this build reads {VERSION})"
                )
            }
            Self::UnknownScalarKind(k) => write!(f, "unknown scalar kind {k} in model file"),
            Self::UnsupportedShape {
                channels,
                inputs,
                width,
                inner,
            } => write!(
                f,
                "unsupported model shape: {channels} channels, {inputs} inputs, width {width}, \
                 {inner} inner layers (expected 2, 3, 20, 2)"
            ),
            Self::WrongLength { expected, got } => {
                write!(
                    f,
                    "model file is {got} bytes, its header implies {expected}"
                )
            }
            Self::CrcMismatch { stored, computed } => write!(
                f,
                "model file corrupt: CRC {computed:08x} does not match stored {stored:08x}"
            ),
            Self::BadChannelRecord { index } => {
                write!(f, "model file channel record {index} malformed")
            }
            Self::InvalidLimits(c) => write!(f, "invalid command limits for the {c:?} channel"),
            Self::InvalidNetwork {
                channel,
                role,
                error,
            } => write!(
                f,
                "invalid {role} network for the {channel:?} channel: {error}"
            ),
        }
    }
}

impl std::error::Error for ModelFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::InvalidNetwork { error, .. } => Some(error),
            _ => None,
        }
    }
}

impl From<io::Error> for ModelFileError {
    fn from(e: io::Error) -> Self {
        Self::Io(e)
    }
}

/// One channel's pair and command limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelModel {
    /// `f(v, ω, u)`.
    pub forward: FeatureMlp<f64>,
    /// `f⁻¹(v, ω, ξ'^f)`.
    pub inverse: FeatureMlp<f64>,
    /// Commands the robot accepts on this channel.
    pub limits: Interval<f64>,
}

impl ChannelModel {
    /// The pair as the core's input-feature model in scalar `T`.
    pub fn learned_feature<T: Scalar>(
        &self,
        refinement: Refinement<T>,
    ) -> Result<LearnedFeature<T>, MlpError> {
        Ok(LearnedFeature::new(
            self.forward.cast()?,
            self.inverse.cast()?,
            refinement,
        ))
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
}

impl ModelFile {
    /// The file for trained models and the command limits they were trained
    /// for.
    pub fn from_trained(
        models: &TrainedModels,
        limits: &CommandLimits,
        scalar: ScalarKind,
    ) -> Result<Self, ModelFileError> {
        let channel = |c: Channel| -> Result<ChannelModel, ModelFileError> {
            let trained = models.channel(c);
            Ok(ChannelModel {
                forward: trained.forward_mlp.clone(),
                inverse: trained.inverse_mlp.clone(),
                limits: limits.interval(c).ok_or(ModelFileError::InvalidLimits(c))?,
            })
        };
        Ok(Self {
            scalar,
            speed: channel(Channel::Speed)?,
            turn_rate: channel(Channel::TurnRate)?,
        })
    }

    /// One channel's model.
    pub fn channel(&self, channel: Channel) -> &ChannelModel {
        match channel {
            Channel::Speed => &self.speed,
            Channel::TurnRate => &self.turn_rate,
        }
    }

    /// Encodes the file (see the [module docs](self)); fails when a value
    /// does not survive the file's precision (e.g. overflows `f32`).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ModelFileError> {
        let mut out = Vec::with_capacity(file_len(self.scalar));
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&[self.scalar as u8, CHANNELS, INPUTS, WIDTH, INNER, 0]);
        for channel in Channel::ALL {
            let model = self.channel(channel);
            out.extend_from_slice(&[channel.index() as u8, 0, 0, 0]);
            let mut put = |x: f64| match self.scalar {
                ScalarKind::F32 => out.extend_from_slice(&(x as f32).to_le_bytes()),
                ScalarKind::F64 => out.extend_from_slice(&x.to_le_bytes()),
            };
            put(model.limits.lo);
            put(model.limits.hi);
            for net in [&model.forward, &model.inverse] {
                let s = net.scaling();
                s.in_mean().iter().for_each(|&x| put(x));
                s.in_std().iter().for_each(|&x| put(x));
                put(s.out_mean());
                put(s.out_std());
                let mut params = vec![0.0; PARAMS];
                // Cannot fail: the buffer has exactly PARAMS slots.
                if net.write_params(&mut params).is_ok() {
                    params.iter().for_each(|&x| put(x));
                }
            }
        }
        let crc = CRC32.checksum(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        // Everything written must load (catches f32 overflow, and keeps the
        // writer and the reader in step).
        Self::from_bytes(&out)?;
        Ok(out)
    }

    /// Decodes and checks a file (see the [module docs](self)).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ModelFileError> {
        let len = bytes.len();
        let (Some(header), true) = (bytes.get(..HEADER_LEN), len >= HEADER_LEN + CRC_LEN) else {
            return Err(ModelFileError::TooShort { len });
        };
        let [m0, m1, m2, m3, v0, v1, kind, channels, inputs, width, inner, reserved] = header
        else {
            return Err(ModelFileError::TooShort { len });
        };
        let magic = [*m0, *m1, *m2, *m3];
        if magic != MAGIC {
            return Err(ModelFileError::BadMagic(magic));
        }
        let version = u16::from_le_bytes([*v0, *v1]);
        if version != VERSION {
            return Err(ModelFileError::UnsupportedVersion(version));
        }
        let scalar =
            ScalarKind::from_code(*kind).ok_or(ModelFileError::UnknownScalarKind(*kind))?;
        if (*channels, *inputs, *width, *inner) != (CHANNELS, INPUTS, WIDTH, INNER) {
            return Err(ModelFileError::UnsupportedShape {
                channels: *channels,
                inputs: *inputs,
                width: *width,
                inner: *inner,
            });
        }
        let expected = file_len(scalar);
        if len != expected {
            return Err(ModelFileError::WrongLength { expected, got: len });
        }
        let (body, crc_bytes) = bytes.split_at(len - CRC_LEN);
        let stored = match crc_bytes {
            [a, b, c, d] => u32::from_le_bytes([*a, *b, *c, *d]),
            _ => return Err(ModelFileError::TooShort { len }),
        };
        let computed = CRC32.checksum(body);
        if stored != computed {
            return Err(ModelFileError::CrcMismatch { stored, computed });
        }
        if *reserved != 0 {
            return Err(ModelFileError::BadChannelRecord { index: 0 });
        }

        let mut reader = Reader {
            bytes: body,
            pos: HEADER_LEN,
            scalar,
        };
        let mut decode_channel = |index: usize, channel: Channel| {
            let prefix = reader.take(CHANNEL_PREFIX);
            if prefix != Some(&[channel.index() as u8, 0, 0, 0][..]) {
                return Err(ModelFileError::BadChannelRecord { index });
            }
            let lo = reader.scalar();
            let hi = reader.scalar();
            let limits = Interval::new(lo, hi).ok_or(ModelFileError::InvalidLimits(channel))?;
            let mut network = |role| {
                let invalid = |error| ModelFileError::InvalidNetwork {
                    channel,
                    role,
                    error,
                };
                let in_mean = [reader.scalar(), reader.scalar(), reader.scalar()];
                let in_std = [reader.scalar(), reader.scalar(), reader.scalar()];
                let (out_mean, out_std) = (reader.scalar(), reader.scalar());
                let scaling =
                    Standardisation::new(in_mean, in_std, out_mean, out_std).map_err(invalid)?;
                let params: Vec<f64> = (0..PARAMS).map(|_| reader.scalar()).collect();
                FeatureMlp::from_params(&params, scaling).map_err(invalid)
            };
            let forward = network(NetworkRole::Forward)?;
            let inverse = network(NetworkRole::Inverse)?;
            Ok(ChannelModel {
                forward,
                inverse,
                limits,
            })
        };
        let speed = decode_channel(0, Channel::Speed)?;
        let turn_rate = decode_channel(1, Channel::TurnRate)?;
        Ok(Self {
            scalar,
            speed,
            turn_rate,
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

/// A cursor over the checked body. The length was checked against the
/// header before any value is read, so reads never run short; were one to,
/// it would yield NaN, which the value checks then reject.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    scalar: ScalarKind,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let end = self.pos.checked_add(n)?;
        let slice = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(slice)
    }

    fn scalar(&mut self) -> f64 {
        match self.scalar {
            ScalarKind::F32 => self
                .take(4)
                .and_then(|b| b.try_into().ok())
                .map_or(f64::NAN, |b: [u8; 4]| f32::from_le_bytes(b) as f64),
            ScalarKind::F64 => self
                .take(8)
                .and_then(|b| b.try_into().ok())
                .map_or(f64::NAN, f64::from_le_bytes),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(scalar: ScalarKind) -> ModelFile {
        let params: Vec<f64> = (0..PARAMS)
            .map(|i| ((i * 37 % 101) as f64 - 50.0) / 170.0)
            .collect();
        let scaling =
            Standardisation::new([0.5, 0.0, 0.6], [0.4, 0.3, 0.7], 0.1, 0.8).expect("valid");
        let net = FeatureMlp::from_params(&params, scaling).expect("valid");
        let limits = Interval::new(-0.5, 1.6).expect("valid");
        let model = ChannelModel {
            forward: net.clone(),
            inverse: net,
            limits,
        };
        ModelFile {
            scalar,
            speed: model.clone(),
            turn_rate: model,
        }
    }

    #[test]
    fn lengths_match_the_documented_sizes() {
        assert_eq!(file_len(ScalarKind::F32), 15_224);
        assert_eq!(file_len(ScalarKind::F64), 30_424);
        let bytes = sample(ScalarKind::F64).to_bytes().expect("encodes");
        assert_eq!(bytes.len(), 30_424);
        assert_eq!(&bytes[..4], b"IFM1");
    }

    #[test]
    fn f64_round_trip_is_exact() {
        let file = sample(ScalarKind::F64);
        let back = ModelFile::from_bytes(&file.to_bytes().expect("encodes")).expect("decodes");
        assert_eq!(back, file);
    }

    #[test]
    fn version_and_shape_are_checked_before_the_crc() {
        let mut bytes = sample(ScalarKind::F32).to_bytes().expect("encodes");
        bytes[4] = 2;
        assert!(matches!(
            ModelFile::from_bytes(&bytes),
            Err(ModelFileError::UnsupportedVersion(2))
        ));
        bytes[4] = 1;
        bytes[9] = 16;
        assert!(matches!(
            ModelFile::from_bytes(&bytes),
            Err(ModelFileError::UnsupportedShape { width: 16, .. })
        ));
    }
}

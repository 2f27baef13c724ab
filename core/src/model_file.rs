//! The trained-model file: both channels' forward and inverse input-feature
//! networks, the command limits, and each pair's initial online models —
//! everything a robot needs, in one versioned, checksummed binary that the
//! host writes (`infeat-sim train`), the firmware bakes in and the node
//! accepts over the protocol. Parsed and written here, without allocation,
//! so that host and device read the very same format.
//!
//! # Format, version 2
//!
//! All integers and floats little-endian; a *scalar* is an IEEE-754 `f32`
//! or `f64` as the header says.
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 4 | magic `IFM1` (`49 46 4D 31`) |
//! | 4 | 2 | format version, `u16` = 2 |
//! | 6 | 1 | scalar kind: 1 = `f32`, 2 = `f64` |
//! | 7 | 1 | channels = 2 |
//! | 8 | 1 | network inputs = 3 |
//! | 9 | 1 | hidden width = 20 |
//! | 10 | 1 | inner hidden layers = 2 (so 3 hidden layers) |
//! | 11 | 1 | reserved = 0 |
//! | 12 | … | channel record for speed, then for turn rate |
//! | … | … | online record: identity speed, identity turn rate, learned speed, learned turn rate |
//! | end − 4 | 4 | CRC-32/ISO-HDLC (zlib's CRC) of every byte before it, `u32` |
//!
//! A *channel record* is: channel id `u8` (0 = speed, 1 = turn rate), three
//! reserved zero bytes, the command limits `lo, hi` (2 scalars), then the
//! forward network `f(v, ω, u)` and the inverse network `f⁻¹(v, ω, ξ'^f)`,
//! each as `in_mean[3], in_std[3], out_mean, out_std` followed by its 941
//! parameters in the core's order ([`crate::mlp`]): 1 900 scalars.
//!
//! An *online record* is the initial Normal-Inverse-Gamma model of one
//! channel of one pair (regressor `[ξ'^f, ξ]`): pair `u8` (0 = identity,
//! 1 = learned), channel `u8`, two reserved zero bytes, then 12 scalars:
//! the mean `m[2]`, the covariance factor `P00, P01, P11`, the shape `a`, the
//! scale `b`, the forgetting factors `λ_w, λ_σ`, and the guards
//! `max_variance[2], min_b` ([`crate::blr`]).
//!
//! A version-2 file is therefore exactly 15 432 bytes in `f32` and 30 824
//! bytes in `f64`. Version 1 (networks only) is refused with
//! [`ModelFileError::UnsupportedVersion`].
//!
//! # Checks
//!
//! [`ModelFile::decode`] checks, in this order, and reports the first
//! failure: the length reaches the header and checksum, the magic, the
//! version, the scalar kind, the shape, the exact length, the CRC, the
//! reserved bytes and record ids, and finally every value (finite; limits
//! ordered; standard deviations positive; a valid prior, forgetting and
//! guards). Nothing panics on any input.

use nalgebra::{Matrix2, Vector2};

use crate::blr::{BlrError, Forgetting, Guards, NigPrior, RecursiveBlr};
use crate::candidate::{CandidateModel, CandidateSlots};
use crate::checksum::crc32;
use crate::input_feature::{FeatureModel, IdentityFeature, LearnedFeature, Refinement};
use crate::mlp::{FeatureMlp, MlpError, Standardisation};
use crate::scalar::zeros;
use crate::{Channel, Interval, Scalar};

/// The file's magic bytes.
pub const MAGIC: [u8; 4] = *b"IFM1";
/// The format version this code reads and writes.
pub const VERSION: u16 = 2;
/// Header bytes before the first channel record.
pub const HEADER_LEN: usize = 12;
/// Trailing checksum bytes.
pub const CRC_LEN: usize = 4;

const CHANNELS: u8 = 2;
const INPUTS: u8 = 3;
const WIDTH: u8 = 20;
const INNER: u8 = 2;
/// Parameters per network.
pub const PARAMS: usize = FeatureMlp::<f32>::PARAMS;
const NETWORK_SCALARS: usize = 8 + PARAMS;
const CHANNEL_SCALARS: usize = 2 + 2 * NETWORK_SCALARS;
const RECORD_PREFIX: usize = 4;
const ONLINE_SCALARS: usize = 12;
const ONLINE_RECORDS: usize = 4;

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

/// The exact length of a version-2 file with `scalar` values.
pub const fn file_len(scalar: ScalarKind) -> usize {
    HEADER_LEN
        + 2 * (RECORD_PREFIX + CHANNEL_SCALARS * scalar.size())
        + ONLINE_RECORDS * (RECORD_PREFIX + ONLINE_SCALARS * scalar.size())
        + CRC_LEN
}

/// Which network of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum NetworkRole {
    /// `f(v, ω, u) → ξ'^f`.
    Forward,
    /// `f⁻¹(v, ω, ξ'^f) → u`.
    Inverse,
}

impl core::fmt::Display for NetworkRole {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            NetworkRole::Forward => "forward",
            NetworkRole::Inverse => "inverse",
        })
    }
}

/// Which pair an online model belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairKind {
    /// The identity pair (the paper's BLR).
    Identity,
    /// The learned pair.
    Learned,
}

/// Why a model file could not be read or written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelFileError {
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
    /// A reserved byte is not zero, or a record has the wrong id.
    BadRecord {
        /// Record position (channel records 0–1, then online records 2–5).
        index: usize,
    },
    /// A command limit is not finite, or `lo > hi`.
    InvalidLimits(Channel),
    /// A network's values do not make a valid model.
    InvalidNetwork {
        /// Which channel.
        channel: Channel,
        /// Which network.
        role: NetworkRole,
        /// What is wrong.
        error: MlpError,
    },
    /// An online model's values do not make a valid model.
    InvalidOnlineModel {
        /// Which pair.
        pair: PairKind,
        /// Which channel.
        channel: Channel,
        /// What is wrong.
        error: BlrError,
    },
    /// The output buffer is shorter than [`file_len`].
    BufferTooSmall,
    /// A value does not survive the file's precision (e.g. overflows `f32`).
    NotRepresentable,
}

impl core::fmt::Display for ModelFileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::TooShort { len } => write!(f, "model file too short ({len} bytes)"),
            Self::BadMagic(m) => write!(f, "not a model file (magic {m:02x?}, expected \"IFM1\")"),
            Self::UnsupportedVersion(1) => write!(
                f,
                "model file version 1 is no longer read: it lacks the initial online models; \
                 retrain with `infeat-sim train` to write version {VERSION}"
            ),
            Self::UnsupportedVersion(v) => write!(
                f,
                "model file version {v} not supported (this build reads {VERSION})"
            ),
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
            Self::WrongLength { expected, got } => write!(
                f,
                "model file is {got} bytes, its header implies {expected}"
            ),
            Self::CrcMismatch { stored, computed } => write!(
                f,
                "model file corrupt: CRC {computed:08x} does not match stored {stored:08x}"
            ),
            Self::BadRecord { index } => write!(f, "model file record {index} malformed"),
            Self::InvalidLimits(c) => write!(f, "invalid command limits for the {c:?} channel"),
            Self::InvalidNetwork {
                channel,
                role,
                error,
            } => write!(
                f,
                "invalid {role} network for the {channel:?} channel: {error}"
            ),
            Self::InvalidOnlineModel {
                pair,
                channel,
                error,
            } => write!(
                f,
                "invalid initial online model of the {pair:?} pair, {channel:?} channel: {error}"
            ),
            Self::BufferTooSmall => f.write_str("output buffer shorter than the model file"),
            Self::NotRepresentable => {
                f.write_str("a value does not fit the model file's precision")
            }
        }
    }
}

impl core::error::Error for ModelFileError {}

/// One channel's pair and command limits.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelRecord<T: Scalar> {
    /// `f(v, ω, u)`.
    pub forward: FeatureMlp<T>,
    /// `f⁻¹(v, ω, ξ'^f)`.
    pub inverse: FeatureMlp<T>,
    /// Commands the robot accepts on this channel.
    pub limits: Interval<T>,
}

impl<T: Scalar> ChannelRecord<T> {
    /// The pair as the core's input-feature model in scalar `U`.
    pub fn learned_feature<U: Scalar>(
        &self,
        refinement: Refinement<U>,
    ) -> Result<LearnedFeature<U>, MlpError> {
        Ok(LearnedFeature::new(
            self.forward.cast()?,
            self.inverse.cast()?,
            refinement,
        ))
    }
}

/// One channel's initial online model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineRecord<T: Scalar> {
    /// The NIG model to start from.
    pub prior: NigPrior<T, 2>,
    /// Its forgetting.
    pub forgetting: Forgetting<T>,
    /// Its guards.
    pub guards: Guards<T, 2>,
}

impl<T: Scalar> OnlineRecord<T> {
    /// The record of an online model.
    pub fn of(blr: &RecursiveBlr<T, 2>) -> Self {
        OnlineRecord {
            prior: blr.posterior(),
            forgetting: blr.forgetting(),
            guards: *blr.guards(),
        }
    }

    /// The online model it describes.
    pub fn blr(&self) -> Result<RecursiveBlr<T, 2>, BlrError> {
        RecursiveBlr::new(self.prior, self.forgetting)?.with_guards(self.guards)
    }
}

/// The contents of a model file in scalar `T` (an `f32` file read as `f64`
/// holds its values exactly).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile<T: Scalar> {
    /// Precision the file stores.
    pub scalar: ScalarKind,
    /// Speed, then turn rate.
    pub channels: [ChannelRecord<T>; 2],
    /// The identity pair's online models, speed then turn rate.
    pub identity: [OnlineRecord<T>; 2],
    /// The learned pair's online models, speed then turn rate.
    pub learned: [OnlineRecord<T>; 2],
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

    fn scalar<T: Scalar>(&mut self) -> T {
        let v = match self.scalar {
            ScalarKind::F32 => self
                .take(4)
                .and_then(|b| b.try_into().ok())
                .map_or(f64::NAN, |b: [u8; 4]| f64::from(f32::from_le_bytes(b))),
            ScalarKind::F64 => self
                .take(8)
                .and_then(|b| b.try_into().ok())
                .map_or(f64::NAN, f64::from_le_bytes),
        };
        T::of(v)
    }
}

struct Writer<'a> {
    out: &'a mut [u8],
    pos: usize,
    scalar: ScalarKind,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) -> Result<(), ModelFileError> {
        let end = self.pos + b.len();
        self.out
            .get_mut(self.pos..end)
            .ok_or(ModelFileError::BufferTooSmall)?
            .copy_from_slice(b);
        self.pos = end;
        Ok(())
    }

    fn scalar<T: Scalar>(&mut self, x: T) -> Result<(), ModelFileError> {
        let x = x.to_f64();
        match self.scalar {
            ScalarKind::F32 => {
                let y = x as f32;
                if x.is_finite() && !y.is_finite() {
                    return Err(ModelFileError::NotRepresentable);
                }
                self.bytes(&y.to_le_bytes())
            }
            ScalarKind::F64 => self.bytes(&x.to_le_bytes()),
        }
    }
}

impl<T: Scalar> ModelFile<T> {
    /// One channel's pair and limits.
    pub fn channel(&self, channel: Channel) -> &ChannelRecord<T> {
        &self.channels[channel.index()]
    }

    /// The command limits, speed then turn rate.
    pub fn command_limits(&self) -> [Interval<T>; 2] {
        [self.channels[0].limits, self.channels[1].limits]
    }

    /// The identity candidate (the paper's BLR), learning online.
    pub fn identity_candidate(&self) -> Result<CandidateModel<T>, BlrError> {
        let id = FeatureModel::Identity(IdentityFeature);
        Ok(CandidateModel {
            features: [id.clone(), id],
            online: [self.identity[0].blr()?, self.identity[1].blr()?],
            adapt: true,
        })
    }

    /// The learned candidate, adapting (BLR-DNN) or frozen (DNN).
    pub fn learned_candidate(
        &self,
        adapt: bool,
        refinement: Refinement<T>,
    ) -> Result<CandidateModel<T>, BlrError> {
        let pair = |c: &ChannelRecord<T>| {
            FeatureModel::Learned(LearnedFeature::new(
                c.forward.clone(),
                c.inverse.clone(),
                refinement,
            ))
        };
        Ok(CandidateModel {
            features: [pair(&self.channels[0]), pair(&self.channels[1])],
            online: [self.learned[0].blr()?, self.learned[1].blr()?],
            adapt,
        })
    }

    /// `M` candidates for a controller: one, the learned pair adapting
    /// online (the paper's BLR-DNN); two, the identity pair and the learned
    /// pair, both adapting (the paper's MM, in that order). `None` for other
    /// counts.
    pub fn candidates<const M: usize>(&self) -> Option<Result<[CandidateModel<T>; M], BlrError>> {
        let mut out = core::array::from_fn(|_| CandidateModel::zeroed());
        Some(self.candidates_into(&mut out)?.map(|()| out))
    }

    /// [`ModelFile::candidates`] written into `out` in place (an array of
    /// candidates or a controller's [`CandidatePool`]): each network goes
    /// straight into its slot, so no array of candidates passes through
    /// the stack (what a microcontroller's boot and its model uploads
    /// need: two `f32` candidates are 30 kB). On error `out` is unchanged;
    /// `None` unless `out` has one or two slots and room for a learned
    /// pair.
    ///
    /// [`CandidatePool`]: crate::candidate::CandidatePool
    pub fn candidates_into<S: CandidateSlots<T>>(
        &self,
        out: &mut S,
    ) -> Option<Result<(), BlrError>> {
        let slots = fillable(out)?;
        // Everything that can fail first, so that an error changes nothing.
        let online = |r: &[OnlineRecord<T>; 2]| -> Result<[RecursiveBlr<T, 2>; 2], BlrError> {
            Ok([r[0].blr()?, r[1].blr()?])
        };
        let (identity, learned) = match (online(&self.identity), online(&self.learned)) {
            (Ok(i), Ok(l)) => (i, l),
            (Err(e), _) | (_, Err(e)) => return Some(Err(e)),
        };
        for i in 0..slots {
            let is_learned = !(slots == 2 && i == 0);
            out.prepare(i, is_learned);
            if is_learned {
                for (ch, c) in Channel::ALL.into_iter().zip(&self.channels) {
                    if let Some(pair) = out.network(i, ch) {
                        *pair = LearnedFeature::new(
                            c.forward.clone(),
                            c.inverse.clone(),
                            Refinement::default(),
                        );
                    }
                }
            }
            if let Some(slot) = out.online(i) {
                *slot = if is_learned {
                    learned.clone()
                } else {
                    identity.clone()
                };
            }
        }
        Some(Ok(()))
    }

    /// Writes the file into `out` (at least [`file_len`] bytes); returns its
    /// length. Everything written decodes: the result is checked.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, ModelFileError> {
        let mut w = Writer {
            out,
            pos: 0,
            scalar: self.scalar,
        };
        w.bytes(&MAGIC)?;
        w.bytes(&VERSION.to_le_bytes())?;
        w.bytes(&[self.scalar as u8, CHANNELS, INPUTS, WIDTH, INNER, 0])?;
        let mut params = [T::ZERO; PARAMS];
        for (i, c) in self.channels.iter().enumerate() {
            w.bytes(&[i as u8, 0, 0, 0])?;
            w.scalar(c.limits.lo)?;
            w.scalar(c.limits.hi)?;
            for net in [&c.forward, &c.inverse] {
                let s = net.scaling();
                for &x in s.in_mean().iter().chain(s.in_std()) {
                    w.scalar(x)?;
                }
                w.scalar(s.out_mean())?;
                w.scalar(s.out_std())?;
                net.write_params(&mut params)
                    .map_err(|_| ModelFileError::NotRepresentable)?;
                for &x in &params {
                    w.scalar(x)?;
                }
            }
        }
        for (pair, records) in [(0u8, &self.identity), (1u8, &self.learned)] {
            for (c, r) in records.iter().enumerate() {
                w.bytes(&[pair, c as u8, 0, 0])?;
                let p = &r.prior;
                for x in [
                    p.mean[0],
                    p.mean[1],
                    p.covariance[(0, 0)],
                    p.covariance[(0, 1)],
                    p.covariance[(1, 1)],
                    p.a,
                    p.b,
                    r.forgetting.weights,
                    r.forgetting.noise,
                    r.guards.max_variance[0],
                    r.guards.max_variance[1],
                    r.guards.min_b,
                ] {
                    w.scalar(x)?;
                }
            }
        }
        let len = w.pos;
        let crc = crc32(&w.out[..len]);
        w.bytes(&crc.to_le_bytes())?;
        let n = w.pos;
        Self::decode(&w.out[..n])?;
        Ok(n)
    }

    /// Reads and checks a file (see the [module docs](self)).
    pub fn decode(bytes: &[u8]) -> Result<Self, ModelFileError> {
        let mut file = Self::empty();
        file.decode_into(bytes)?;
        Ok(file)
    }

    /// A placeholder, not a usable file: zero networks with identity
    /// standardisation, limits `[0, 0]` and zero online models. The target
    /// of [`ModelFile::decode_into`]; `const`, so that a `static` can hold
    /// it.
    pub const fn empty() -> Self {
        const fn channel<T: Scalar>() -> ChannelRecord<T> {
            ChannelRecord {
                forward: FeatureMlp::zeroed(Standardisation::identity()),
                inverse: FeatureMlp::zeroed(Standardisation::identity()),
                limits: Interval {
                    lo: T::ZERO,
                    hi: T::ZERO,
                },
            }
        }
        const fn online<T: Scalar>() -> OnlineRecord<T> {
            OnlineRecord {
                prior: NigPrior {
                    mean: zeros(),
                    covariance: zeros(),
                    a: T::ONE,
                    b: T::ONE,
                },
                forgetting: Forgetting {
                    weights: T::ONE,
                    noise: T::ONE,
                },
                guards: Guards {
                    max_variance: zeros(),
                    min_b: T::ZERO,
                },
            }
        }
        ModelFile {
            scalar: ScalarKind::F32,
            channels: [channel(), channel()],
            identity: [online(), online()],
            learned: [online(), online()],
        }
    }

    /// [`ModelFile::decode`] into `self`, in place: a microcontroller's
    /// boot decodes its baked file without a second file (15 kB in `f32`)
    /// and the networks' temporaries passing through the stack. The records
    /// are read twice, first only to check every value, then to write them,
    /// so that on error `self` is unchanged.
    pub fn decode_into(&mut self, bytes: &[u8]) -> Result<(), ModelFileError> {
        let (scalar, body) = Self::checked_body(bytes)?;
        Self::read_records(scalar, body, None::<&mut Self>)?;
        self.scalar = scalar;
        Self::read_records(scalar, body, Some(self)).map(|_| ())
    }

    /// Checks a file (as [`ModelFile::decode`] does) without keeping it;
    /// its command limits, speed then turn rate.
    pub fn check(bytes: &[u8]) -> Result<[Interval<T>; 2], ModelFileError> {
        let (scalar, body) = Self::checked_body(bytes)?;
        Self::read_records(scalar, body, None::<&mut Self>)
    }

    /// [`ModelFile::decode`] and [`ModelFile::candidates_into`] in one,
    /// streamed: each value goes from `bytes` straight into its candidate
    /// slot, so that neither a decoded file (15 kB in `f32`) nor a network
    /// passes through the stack — a microcontroller's boot and its model
    /// uploads. The file is checked whole first: on error `out` is
    /// unchanged. The command limits, speed then turn rate; `None` unless
    /// `out` has one or two slots and room for a learned pair.
    pub fn decode_candidates_into<S: CandidateSlots<T>>(
        bytes: &[u8],
        out: &mut S,
    ) -> Option<Result<[Interval<T>; 2], ModelFileError>> {
        let slots = fillable(out)?;
        let (scalar, body) = match Self::checked_body(bytes) {
            Ok(b) => b,
            Err(e) => return Some(Err(e)),
        };
        if let Err(e) = Self::read_records(scalar, body, None::<&mut Self>) {
            return Some(Err(e));
        }
        // The identity slot's features and the learned slot's pairs set up,
        // so that the networks can be read into their places.
        for i in 0..slots {
            out.prepare(i, i + 1 == slots);
        }
        let mut sink = CandidateSink { out, slots };
        Some(Self::read_records(scalar, body, Some(&mut sink)))
    }

    /// The header and CRC checks: the precision and the checked body.
    fn checked_body(bytes: &[u8]) -> Result<(ScalarKind, &[u8]), ModelFileError> {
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
        let computed = crc32(body);
        if stored != computed {
            return Err(ModelFileError::CrcMismatch { stored, computed });
        }
        if *reserved != 0 {
            return Err(ModelFileError::BadRecord { index: 0 });
        }
        Ok((scalar, body))
    }

    /// Reads the records of a checked body; with `out`, writes them there.
    fn read_records(
        scalar: ScalarKind,
        body: &[u8],
        mut out: Option<&mut impl Sink<T>>,
    ) -> Result<[Interval<T>; 2], ModelFileError> {
        let mut r = Reader {
            bytes: body,
            pos: HEADER_LEN,
            scalar,
        };
        let mut limits = [Interval {
            lo: T::ZERO,
            hi: T::ZERO,
        }; 2];
        for channel in [Channel::Speed, Channel::TurnRate] {
            limits[channel.index()] = Self::channel_record(&mut r, channel, out.as_deref_mut())?;
        }
        let online = [
            (2, PairKind::Identity, Channel::Speed),
            (3, PairKind::Identity, Channel::TurnRate),
            (4, PairKind::Learned, Channel::Speed),
            (5, PairKind::Learned, Channel::TurnRate),
        ];
        for (index, pair, channel) in online {
            let record = Self::online_record(&mut r, index, pair, channel)?;
            if let Some(sink) = out.as_deref_mut() {
                sink.online(pair, channel, record);
            }
        }
        Ok(limits)
    }

    fn online_record(
        r: &mut Reader<'_>,
        index: usize,
        pair: PairKind,
        channel: Channel,
    ) -> Result<OnlineRecord<T>, ModelFileError> {
        let id = [
            match pair {
                PairKind::Identity => 0,
                PairKind::Learned => 1,
            },
            channel.index() as u8,
            0,
            0,
        ];
        if r.take(RECORD_PREFIX) != Some(&id[..]) {
            return Err(ModelFileError::BadRecord { index });
        }
        let mut v = [T::ZERO; ONLINE_SCALARS];
        for x in &mut v {
            *x = r.scalar();
        }
        let record = OnlineRecord {
            prior: NigPrior {
                mean: Vector2::new(v[0], v[1]),
                covariance: Matrix2::new(v[2], v[3], v[3], v[4]),
                a: v[5],
                b: v[6],
            },
            forgetting: Forgetting {
                weights: v[7],
                noise: v[8],
            },
            guards: Guards {
                max_variance: Vector2::new(v[9], v[10]),
                min_b: v[11],
            },
        };
        record
            .blr()
            .map_err(|error| ModelFileError::InvalidOnlineModel {
                pair,
                channel,
                error,
            })?;
        Ok(record)
    }

    /// One channel's record, checked; with `out`, written there. Its
    /// command limits.
    fn channel_record(
        r: &mut Reader<'_>,
        channel: Channel,
        mut out: Option<&mut impl Sink<T>>,
    ) -> Result<Interval<T>, ModelFileError> {
        let index = channel.index();
        if r.take(RECORD_PREFIX) != Some(&[index as u8, 0, 0, 0][..]) {
            return Err(ModelFileError::BadRecord { index });
        }
        let lo = r.scalar();
        let hi = r.scalar();
        let limits = Interval::new(lo, hi).ok_or(ModelFileError::InvalidLimits(channel))?;
        for role in [NetworkRole::Forward, NetworkRole::Inverse] {
            let invalid = |error| ModelFileError::InvalidNetwork {
                channel,
                role,
                error,
            };
            let in_mean = [r.scalar(), r.scalar(), r.scalar()];
            let in_std = [r.scalar(), r.scalar(), r.scalar()];
            let (out_mean, out_std) = (r.scalar(), r.scalar());
            let scaling =
                Standardisation::new(in_mean, in_std, out_mean, out_std).map_err(invalid)?;
            match out
                .as_deref_mut()
                .and_then(|sink| sink.network(channel, role))
            {
                // The writing pass: the values go straight into the
                // network (the checking pass has seen every one finite).
                Some(net) => {
                    net.load_each(|| r.scalar());
                    net.set_scaling(scaling);
                }
                // The check `FeatureMlp::from_params` makes, with its error.
                None => {
                    for index in 0..PARAMS {
                        if !r.scalar::<T>().finite() {
                            return Err(invalid(MlpError::NonFinite { index }));
                        }
                    }
                }
            }
        }
        if let Some(sink) = out {
            sink.limits(channel, limits);
        }
        Ok(limits)
    }
}

/// Where the writing pass of a checked file puts its records.
trait Sink<T: Scalar> {
    /// The network `role` of `channel`'s pair (`None`: not kept).
    fn network(&mut self, channel: Channel, role: NetworkRole) -> Option<&mut FeatureMlp<T>>;
    /// `channel`'s command limits.
    fn limits(&mut self, channel: Channel, limits: Interval<T>);
    /// The initial online model of `pair` on `channel`.
    fn online(&mut self, pair: PairKind, channel: Channel, record: OnlineRecord<T>);
}

impl<T: Scalar> Sink<T> for ModelFile<T> {
    fn network(&mut self, channel: Channel, role: NetworkRole) -> Option<&mut FeatureMlp<T>> {
        let rec = &mut self.channels[channel.index()];
        Some(match role {
            NetworkRole::Forward => &mut rec.forward,
            NetworkRole::Inverse => &mut rec.inverse,
        })
    }

    fn limits(&mut self, channel: Channel, limits: Interval<T>) {
        self.channels[channel.index()].limits = limits;
    }

    fn online(&mut self, pair: PairKind, channel: Channel, record: OnlineRecord<T>) {
        let slots = match pair {
            PairKind::Identity => &mut self.identity,
            PairKind::Learned => &mut self.learned,
        };
        slots[channel.index()] = record;
    }
}

/// The slots of `out` when a model file fills them (one or two, with room
/// for the learned pair).
fn fillable<T: Scalar, S: CandidateSlots<T>>(out: &S) -> Option<usize> {
    let slots = out.slots();
    ((slots == 1 || slots == 2) && out.learned_capacity() >= 1).then_some(slots)
}

/// A controller's candidate slots as [`ModelFile::candidates_into`] fills
/// them: with two, the identity pair first and the learned pair second;
/// with one, the learned pair.
struct CandidateSink<'a, S> {
    out: &'a mut S,
    /// 1 or 2.
    slots: usize,
}

impl<S> CandidateSink<'_, S> {
    /// The learned slot.
    fn learned(&self) -> usize {
        self.slots - 1
    }
}

impl<T: Scalar, S: CandidateSlots<T>> Sink<T> for CandidateSink<'_, S> {
    fn network(&mut self, channel: Channel, role: NetworkRole) -> Option<&mut FeatureMlp<T>> {
        let (forward, inverse) = self.out.network(self.learned(), channel)?.networks_mut();
        Some(match role {
            NetworkRole::Forward => forward,
            NetworkRole::Inverse => inverse,
        })
    }

    fn limits(&mut self, _channel: Channel, _limits: Interval<T>) {}

    fn online(&mut self, pair: PairKind, channel: Channel, record: OnlineRecord<T>) {
        let slot = match pair {
            PairKind::Identity if self.slots == 2 => 0,
            PairKind::Identity => return,
            PairKind::Learned => self.learned(),
        };
        // The checking pass has built this model once already.
        if let (Some(online), Ok(blr)) = (self.out.online(slot), record.blr()) {
            if let Some(online) = online.get_mut(channel.index()) {
                *online = blr;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset::MODEL_FILE;

    fn same(a: &CandidateModel<f32>, b: &CandidateModel<f32>) -> bool {
        a.features == b.features && a.online == b.online && a.adapt == b.adapt
    }

    #[test]
    fn streamed_candidates_are_the_decoded_files() {
        let file = ModelFile::<f32>::decode(MODEL_FILE).expect("the preset file decodes");
        let want: [CandidateModel<f32>; 2] = file.candidates().expect("two").expect("valid");
        let mut got: [CandidateModel<f32>; 2] = core::array::from_fn(|_| CandidateModel::zeroed());
        let limits = ModelFile::<f32>::decode_candidates_into(MODEL_FILE, &mut got)
            .expect("two")
            .expect("valid");
        assert_eq!(limits, file.command_limits());
        assert!(same(&got[0], &want[0]) && same(&got[1], &want[1]));
        // Again into slots that hold models already (a model upload).
        let limits = ModelFile::<f32>::decode_candidates_into(MODEL_FILE, &mut got);
        assert!(matches!(limits, Some(Ok(_))));
        assert!(same(&got[0], &want[0]) && same(&got[1], &want[1]));
        let mut one = [CandidateModel::zeroed()];
        let _ = ModelFile::<f32>::decode_candidates_into(MODEL_FILE, &mut one);
        let [want_one]: [CandidateModel<f32>; 1] = file.candidates().expect("one").expect("ok");
        assert!(same(&one[0], &want_one));
    }

    #[test]
    fn a_bad_file_leaves_the_slots_as_they_were() {
        let mut got: [CandidateModel<f32>; 2] = core::array::from_fn(|_| CandidateModel::zeroed());
        let _ = ModelFile::<f32>::decode_candidates_into(MODEL_FILE, &mut got);
        let before = got.clone();
        let mut bad = [0u8; file_len(ScalarKind::F32)];
        bad.copy_from_slice(MODEL_FILE);
        // A NaN parameter in the last network, with a CRC that matches.
        let at = HEADER_LEN + 2 * (RECORD_PREFIX + CHANNEL_SCALARS * 4) - 8;
        bad[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let n = bad.len() - CRC_LEN;
        let crc = crc32(&bad[..n]);
        bad[n..].copy_from_slice(&crc.to_le_bytes());
        let err = ModelFile::<f32>::decode_candidates_into(&bad, &mut got).expect("two");
        assert!(matches!(err, Err(ModelFileError::InvalidNetwork { .. })));
        assert_eq!(ModelFile::<f32>::check(&bad).err(), err.err());
        assert!(same(&got[0], &before[0]) && same(&got[1], &before[1]));
        assert!(
            ModelFile::<f32>::decode_candidates_into(&bad[..100], &mut got)
                .expect("two")
                .is_err()
        );
        assert!(same(&got[1], &before[1]));
    }
}

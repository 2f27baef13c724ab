//! The node's description, its answer to a describe request (`0x50`): who
//! it is (`0x86`: versions, the model file in use and its command limits,
//! its capacities) and how it is set (`0x87`, twice: the configuration in
//! use and the one it booted with). What a host reads before it configures
//! or uploads anything, instead of guessing.

use super::config::NodeConfig;
use super::wire::{Reader, WireError, Writer};

/// Bits of [`Identity::flags`].
pub mod identity_flags {
    /// A path was uploaded: a start is accepted.
    pub const PATH: u8 = 0b0000_0001;
    /// The node has an upload key: uploads and configurations go
    /// authenticated.
    pub const KEYED: u8 = 0b0000_0010;
    /// The node is configured (it has models and a configuration).
    pub const CONFIGURED: u8 = 0b0000_0100;
}

/// Who the node is and what it holds (`0x86`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identity {
    /// [`super::PROTOCOL_VERSION`].
    pub protocol_version: u8,
    /// The firmware's version: major, minor, patch.
    pub firmware_version: [u8; 3],
    /// The model file format version the node reads.
    pub model_format: u16,
    /// The model file in use: the CRC-32 in its last four bytes (0: not
    /// known).
    pub model_crc: u32,
    /// The model file's speed command limits `[lo, hi]`, m/s: a
    /// configuration's must lie within them.
    pub speed_limits: [f32; 2],
    /// The model file's turn-rate command limits `[lo, hi]`, rad/s.
    pub turn_rate_limits: [f32; 2],
    /// Most waypoints of a path.
    pub max_waypoints: u16,
    /// Most bytes of an upload.
    pub max_upload: u32,
    /// Candidate models.
    pub candidates: u8,
    /// The SMPC's horizon, samples.
    pub horizon: u16,
    /// The sample time, s.
    pub sample_time: f32,
    /// The largest `latency_samples` a configuration may set.
    pub max_latency: u8,
    /// [`identity_flags`].
    pub flags: u8,
    /// The node's mode (0 stop, 1 start, 2 hold).
    pub mode: u8,
}

impl Identity {
    /// Bytes of its payload.
    pub const LEN: usize = 42;

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, WireError> {
        Ok(Identity {
            protocol_version: r.u8()?,
            firmware_version: [r.u8()?, r.u8()?, r.u8()?],
            model_format: r.u16()?,
            model_crc: r.u32()?,
            speed_limits: r.f32s()?,
            turn_rate_limits: r.f32s()?,
            max_waypoints: r.u16()?,
            max_upload: r.u32()?,
            candidates: r.u8()?,
            horizon: r.u16()?,
            sample_time: r.f32()?,
            max_latency: r.u8()?,
            flags: r.u8()?,
            mode: r.u8()?,
        })
    }

    pub(super) fn write(&self, w: &mut Writer<'_>) -> Result<(), WireError> {
        w.u8(self.protocol_version)?;
        w.bytes(&self.firmware_version)?;
        w.u16(self.model_format)?;
        w.u32(self.model_crc)?;
        w.f32s(&self.speed_limits)?;
        w.f32s(&self.turn_rate_limits)?;
        w.u16(self.max_waypoints)?;
        w.u32(self.max_upload)?;
        w.u8(self.candidates)?;
        w.u16(self.horizon)?;
        w.f32(self.sample_time)?;
        w.u8(self.max_latency)?;
        w.u8(self.flags)?;
        w.u8(self.mode)
    }
}

/// Which configuration a [`ConfigReport`] carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigWhich {
    /// The configuration in use.
    Current,
    /// The one the node booted with (its command limits those of the
    /// model file in use): the defaults.
    Boot,
}

/// A configuration the node reports (`0x87`): the configuration
/// message's payload, after which one it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfigReport {
    /// Which one.
    pub which: ConfigWhich,
    /// The configuration.
    pub config: NodeConfig,
}

impl ConfigReport {
    /// Bytes of its payload.
    pub const LEN: usize = 1 + NodeConfig::LEN;

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, WireError> {
        let which = match r.u8()? {
            0 => ConfigWhich::Current,
            1 => ConfigWhich::Boot,
            _ => return Err(WireError::BadValue("which")),
        };
        Ok(ConfigReport {
            which,
            config: NodeConfig::read(r)?,
        })
    }

    pub(super) fn write(&self, w: &mut Writer<'_>) -> Result<(), WireError> {
        w.u8(match self.which {
            ConfigWhich::Current => 0,
            ConfigWhich::Boot => 1,
        })?;
        self.config.write(w)
    }
}

//! The configuration message's payload (`0x20`, and a configuration
//! upload's content): what a host may set at run time, in one fixed
//! little-endian layout of [`NodeConfig::LEN`] bytes. The node's
//! description (`0x87`) carries the same layout back.

use super::wire::{Reader, WireError, Writer};

/// Which variant of the method the node runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Keep the candidates' adaptation as it is.
    AsBuilt,
    /// No online learning: the offline networks alone (the paper's DNN).
    Fixed,
    /// Every candidate's online models learn (BLR-DNN, MM).
    Adaptive,
}

impl Variant {
    /// The byte on the wire.
    pub fn code(self) -> u8 {
        match self {
            Variant::AsBuilt => 0,
            Variant::Fixed => 1,
            Variant::Adaptive => 2,
        }
    }

    /// The variant of a byte on the wire.
    pub fn from_code(c: u8) -> Result<Self, WireError> {
        match c {
            0 => Ok(Variant::AsBuilt),
            1 => Ok(Variant::Fixed),
            2 => Ok(Variant::Adaptive),
            _ => Err(WireError::BadValue("variant")),
        }
    }
}

/// Run-time configuration: limits, weights, noise, latency, variant. The
/// node validates it as a whole and applies all of it or nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// `[lo, hi]` of the speed command, m/s.
    pub speed_limits: [f32; 2],
    /// `[lo, hi]` of the turn-rate command, rad/s.
    pub turn_rate_limits: [f32; 2],
    /// Largest change of `[v_cmd, ω_cmd]` per sample.
    pub command_step: [f32; 2],
    /// Deceleration of the controlled stop, `[m/s², rad/s²]`.
    pub stop_rate: [f32; 2],
    /// The SMPC's cost weights: contouring, lag, heading, speed, turn rate,
    /// acceleration `[v, ω]`, jerk `[v, ω]`, terminal.
    pub weights: [f32; 10],
    /// Standard deviations of the estimates' `[x, y, θ, v, ω]`: the noise
    /// the SMPC plans with.
    pub measurement_std: [f32; 5],
    /// The online models learn each transition clipped to this many
    /// predictive standard deviations (0: unclipped).
    pub innovation_clip: f32,
    /// Strength of the online models' stabilised forgetting, `[0, 1]`.
    pub anchor_strength: f32,
    /// Repeated measurements that count as a frozen sensor.
    pub stale_after: u8,
    /// Samples without a state estimate before the watchdog stops.
    pub watchdog_samples: u8,
    /// The variant.
    pub variant: Variant,
    /// Samples between a command's arrival at the host and its acting on
    /// the robot (the drive's command latency).
    pub latency_samples: u8,
}

impl NodeConfig {
    /// Bytes of its payload (and of a configuration upload).
    pub const LEN: usize = 104;

    /// All zero: an unconfigured node's (it does not validate).
    pub const ZERO: Self = NodeConfig {
        speed_limits: [0.0; 2],
        turn_rate_limits: [0.0; 2],
        command_step: [0.0; 2],
        stop_rate: [0.0; 2],
        weights: [0.0; 10],
        measurement_std: [0.0; 5],
        innovation_clip: 0.0,
        anchor_strength: 0.0,
        stale_after: 0,
        watchdog_samples: 0,
        variant: Variant::AsBuilt,
        latency_samples: 0,
    };

    /// Parses exactly [`NodeConfig::LEN`] bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = Reader::new(bytes);
        let c = Self::read(&mut r)?;
        r.finish()?;
        Ok(c)
    }

    /// Writes the payload into `out`; returns its length
    /// ([`NodeConfig::LEN`]).
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, WireError> {
        let mut w = Writer::new(out);
        self.write(&mut w)?;
        Ok(w.len())
    }

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, WireError> {
        Ok(NodeConfig {
            speed_limits: r.f32s()?,
            turn_rate_limits: r.f32s()?,
            command_step: r.f32s()?,
            stop_rate: r.f32s()?,
            weights: r.f32s()?,
            measurement_std: r.f32s()?,
            innovation_clip: r.f32()?,
            anchor_strength: r.f32()?,
            stale_after: r.u8()?,
            watchdog_samples: r.u8()?,
            variant: Variant::from_code(r.u8()?)?,
            latency_samples: r.u8()?,
        })
    }

    pub(super) fn write(&self, w: &mut Writer<'_>) -> Result<(), WireError> {
        w.f32s(&self.speed_limits)?;
        w.f32s(&self.turn_rate_limits)?;
        w.f32s(&self.command_step)?;
        w.f32s(&self.stop_rate)?;
        w.f32s(&self.weights)?;
        w.f32s(&self.measurement_std)?;
        w.f32(self.innovation_clip)?;
        w.f32(self.anchor_strength)?;
        w.u8(self.stale_after)?;
        w.u8(self.watchdog_samples)?;
        w.u8(self.variant.code())?;
        w.u8(self.latency_samples)
    }
}

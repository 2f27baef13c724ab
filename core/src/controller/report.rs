//! What a step hands back: the command, how it was made and what the
//! controller saw on the way, for the vehicle, logs and diagnostics.

use crate::model_selection::Switch;
use crate::smpc::{SmpcError, SmpcInfo};
use crate::Scalar;

/// The command sent to the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command<T> {
    /// Speed command, m/s.
    pub v: T,
    /// Turn-rate command, rad/s.
    pub omega: T,
}

/// How the command of a step was made: which plan it came from, and how
/// old that plan is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepMode {
    /// From this sample's SMPC plan (age 0).
    Optimal,
    /// From step `n` of the plan made `n` samples ago (the SMPC failed or
    /// the measurement was missing; see [`StepReport::measurement`] and
    /// [`StepReport::smpc_error`]).
    Fallback(u8),
    /// Ramping down to a stop: no usable plan left.
    Stopping,
    /// The end of the path is reached: stopped there.
    Finished,
}

/// What the controller made of a sample's measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeasurementStatus {
    /// Finite and fresh: used.
    Valid,
    /// Not finite: treated as missing.
    NotFinite,
    /// Equal to the previous measurement for this many samples in a row
    /// (at least [`ControllerConfig::stale_after`]): treated as missing.
    ///
    /// [`ControllerConfig::stale_after`]: crate::controller::ControllerConfig::stale_after
    Stale(u8),
}

impl MeasurementStatus {
    /// Whether the measurement was used.
    pub fn is_valid(&self) -> bool {
        *self == MeasurementStatus::Valid
    }
}

/// Everything a step did, for logs and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport<T> {
    /// The command to apply now (always within the limits).
    pub command: Command<T>,
    /// How it was made.
    pub mode: StepMode,
    /// Whether the measurement was used.
    pub measurement: MeasurementStatus,
    /// Index of the active candidate after this step's selection.
    pub active: usize,
    /// A model switch made at this step.
    pub switched: Option<Switch<T>>,
    /// The SMPC's report, when it ran.
    pub smpc: Option<SmpcInfo<T>>,
    /// Why the SMPC did not give a plan, when it failed.
    pub smpc_error: Option<SmpcError>,
    /// The planned first features `[a_v, a_ω]` that the command realises.
    pub features: [T; 2],
    /// Inverse residuals `f(f⁻¹(a)) − a` per channel.
    pub inversion_residual: [T; 2],
    /// Path progress, m.
    pub progress: T,
    /// Signed lateral error, m.
    pub lateral_error: T,
    /// The active candidate's log predictive density of the last
    /// transition (0 on the first step).
    pub log_likelihood: T,
}

impl<T: Scalar> StepReport<T> {
    /// A step's report before anything is decided: stopping, no solve.
    pub(super) fn start(measurement: MeasurementStatus, active: usize, progress: T) -> Self {
        StepReport {
            command: Command::default(),
            mode: StepMode::Stopping,
            measurement,
            active,
            switched: None,
            smpc: None,
            smpc_error: None,
            features: [T::ZERO; 2],
            inversion_residual: [T::ZERO; 2],
            progress,
            lateral_error: T::ZERO,
            log_likelihood: T::ZERO,
        }
    }
}

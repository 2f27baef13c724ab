//! The controller's configuration, the choices it offers and its checks.

use crate::blr::BlrError;
use crate::candidate::{CandidateModel, CandidatePool};
use crate::dynamics::StateCovariance;
use crate::model_file::ModelFile;
use crate::model_selection::SelectorConfig;
use crate::smpc::{SmpcConfig, SmpcError};
use crate::{Interval, Scalar};

/// Configuration of the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig<T, const M: usize> {
    /// The SMPC (its `dt` is the sample time).
    pub smpc: SmpcConfig<T>,
    /// Limits of `[v_cmd, ω_cmd]`. They hold zero (the controlled stop's
    /// command), and a change of them ([`Controller::set_config`], a model
    /// file) must hold the last command, so that the next command can keep
    /// both them and `command_step`.
    ///
    /// [`Controller::set_config`]: crate::controller::Controller::set_config
    pub command_limits: [Interval<T>; 2],
    /// Online model selection.
    pub selection: SelectorConfig<T, M>,
    /// Standard deviations of the measured `[x, y, θ, v, ω]`.
    pub measurement_std: [T; 5],
    /// Rates at which a controlled stop ramps `[v_cmd, ω_cmd]` to zero, per s.
    /// `stop_rate · dt` must not exceed `command_step`.
    pub stop_rate: [T; 2],
    /// Largest change of `[v_cmd, ω_cmd]` from one sample to the next: the
    /// documented per-sample limit every command meets (`> 0`). Before the
    /// first command, the measured `[v, ω]` (clamped into the limits) stands
    /// for the last command.
    pub command_step: [T; 2],
    /// A finite measurement equal to the previous one for this many samples
    /// in a row counts as missing (`≥ 1`).
    pub stale_after: u8,
    /// The online models learn each transition's rate clipped to this many
    /// predictive standard deviations of their prediction (`0`: unclipped).
    /// A localisation outlier then moves the weights no more than a
    /// `clip`-σ sample, while a lasting change of the dynamics still moves
    /// them, at a bounded rate, every sample.
    pub innovation_clip: T,
    /// Gain `∈ [0, 1]` of each candidate's velocity estimate, the fixed-gain
    /// filter on its own online model whose one-step prediction the
    /// regressors of the next transition are evaluated at, so that they
    /// carry none of the measurement noise the target carries: a noisy
    /// regressor biases the weights (docs/DECISIONS.md). It applies to
    /// state-dependent features ([`FeatureModel::depends_on_state`]); the
    /// identity pair learns at the measurement. `0`: every pair at the
    /// measurement, the paper's formulation.
    ///
    /// [`FeatureModel::depends_on_state`]: crate::input_feature::FeatureModel::depends_on_state
    pub estimate_gain: T,
    /// A velocity measurement farther than this many measurement standard
    /// deviations (`measurement_std`) from a candidate's velocity estimate's
    /// prediction is an outlier for it: neither the transition into it nor
    /// the one out of it is learned, and the estimate keeps its prediction
    /// (`0`: no gate).
    pub outlier_gate: T,
    /// Samples between sending a command and its taking effect (at most
    /// [`MAX_COMMAND_LATENCY`]): the online models learn the transition
    /// over each interval from the command that acted over it, the one sent
    /// this many samples before, not from the one sent at its start.
    pub command_latency: u8,
    /// Strength `ρ ∈ [0, 1]` of stabilised forgetting: each adapting
    /// candidate's online models are anchored at their posterior
    /// ([`RecursiveBlr::anchor_at_posterior`]) when the models are loaded
    /// (or the strength is changed by `set_config`), so forgetting pulls
    /// their weights back towards it where the data do not hold them (`0`:
    /// plain forgetting).
    ///
    /// [`RecursiveBlr::anchor_at_posterior`]: crate::blr::RecursiveBlr::anchor_at_posterior
    pub anchor_strength: T,
    /// What the SMPC starts from after a model switch.
    pub switch_handover: SwitchHandover,
    /// Where the SMPC's feature bounds come from.
    pub feature_bounds: FeatureBounds,
}

/// What the SMPC starts from after a model switch: the old plan's features
/// belong to the old model, so they cannot be the new model's guess as
/// they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum SwitchHandover {
    /// Carry the motion across: the old plan becomes the new model's guess
    /// with the same predicted accelerations (each stage's feature solved
    /// from `w_new · [ξ'^f, ξ] = w_old · [ξ'^f_old, ξ]`), and the jerk term
    /// starts from the last transition's rate as the new model explains it.
    #[default]
    Carry,
    /// The paper's implementation (Sec. V-A): forget the plan and assume
    /// zero acceleration and jerk at the switch. The first plan after a
    /// switch then starts from holding the velocity and its jerk term pulls
    /// the first acceleration towards zero, which the paper observed as a
    /// dip in speed.
    AssumeRest,
}

/// Where the SMPC's feature bounds come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum FeatureBounds {
    /// The features the active pair reaches with commands in each stage's
    /// window around the last command, within the limits (see the
    /// [controller's docs](crate::controller)): a plan never asks for a
    /// command the robot does not accept.
    #[default]
    CommandAware,
    /// No bound from the commands: the paper's formulation, where only the
    /// states are constrained (eq. 15–16). A plan may ask for features no
    /// command in the limits reaches; the inverse then saturates at a limit
    /// and the robot falls behind the plan. Kept to measure what the
    /// command-aware bounds are worth.
    Unbounded,
}

/// The half-width of the feature box under [`FeatureBounds::Unbounded`]:
/// far beyond any feature a ground robot reaches (in the feature's units:
/// m/s or rad/s for the identity pair, whose feature is the command; a
/// learned pair's are its training target's, m/s² or rad/s²), finite so
/// that the QP's bounds stay numbers.
pub const UNBOUNDED_FEATURE: f64 = 1e3;

/// The largest [`ControllerConfig::command_latency`].
pub const MAX_COMMAND_LATENCY: usize = 8;

impl<T: Scalar, const M: usize> ControllerConfig<T, M> {
    /// All zero: the configuration of an unconfigured controller (it does
    /// not validate).
    pub(super) const fn zeroed() -> Self {
        ControllerConfig {
            smpc: SmpcConfig::zeroed(),
            command_limits: [Interval::ZERO; 2],
            selection: SelectorConfig::zeroed(),
            measurement_std: [T::ZERO; 5],
            stop_rate: [T::ZERO; 2],
            command_step: [T::ZERO; 2],
            stale_after: 0,
            innovation_clip: T::ZERO,
            estimate_gain: T::ZERO,
            outlier_gate: T::ZERO,
            command_latency: 0,
            anchor_strength: T::ZERO,
            switch_handover: SwitchHandover::Carry,
            feature_bounds: FeatureBounds::CommandAware,
        }
    }

    /// Checks the fields the SMPC and the selector do not check themselves.
    pub fn validate(&self) -> Result<(), ControllerError> {
        let config = self;
        for l in &config.command_limits {
            if Interval::new(l.lo, l.hi).is_none() {
                return Err(ControllerError::InvalidConfig(
                    "command limits must be finite intervals",
                ));
            }
            // The controlled stop commands zero.
            if !l.contains(T::ZERO) {
                return Err(ControllerError::InvalidConfig(
                    "command limits must hold zero (the controlled stop's command)",
                ));
            }
        }
        if !config
            .measurement_std
            .iter()
            .all(|s| s.finite() && *s >= T::ZERO)
        {
            return Err(ControllerError::InvalidConfig(
                "measurement std must be finite and >= 0",
            ));
        }
        if !(config.anchor_strength.finite()
            && config.anchor_strength >= T::ZERO
            && config.anchor_strength <= T::ONE)
        {
            return Err(ControllerError::InvalidConfig(
                "anchor strength must be in [0, 1]",
            ));
        }
        if usize::from(config.command_latency) > MAX_COMMAND_LATENCY {
            return Err(ControllerError::InvalidConfig(
                "command latency above the maximum",
            ));
        }
        if !(config.innovation_clip.finite() && config.innovation_clip >= T::ZERO) {
            return Err(ControllerError::InvalidConfig(
                "innovation clip must be finite and >= 0",
            ));
        }
        if !(config.estimate_gain >= T::ZERO && config.estimate_gain <= T::ONE) {
            return Err(ControllerError::InvalidConfig(
                "estimate gain must be in [0, 1]",
            ));
        }
        if !(config.outlier_gate.finite() && config.outlier_gate >= T::ZERO) {
            return Err(ControllerError::InvalidConfig(
                "outlier gate must be finite and >= 0",
            ));
        }
        if !config.stop_rate.iter().all(|s| s.finite() && *s > T::ZERO) {
            return Err(ControllerError::InvalidConfig(
                "stop rates must be finite and > 0",
            ));
        }
        if !config
            .command_step
            .iter()
            .all(|s| s.finite() && *s > T::ZERO)
        {
            return Err(ControllerError::InvalidConfig(
                "command steps must be finite and > 0",
            ));
        }
        let dt = config.smpc.dt;
        if config
            .stop_rate
            .iter()
            .zip(&config.command_step)
            .any(|(&rate, &step)| rate * dt > step)
        {
            return Err(ControllerError::InvalidConfig(
                "the stop ramp (stop_rate * dt) must not exceed command_step",
            ));
        }
        if config.stale_after == 0 {
            return Err(ControllerError::InvalidConfig("stale_after must be >= 1"));
        }
        Ok(())
    }

    /// The covariance of a measured state: `measurement_std²` on the
    /// diagonal.
    pub(super) fn measurement_covariance(&self) -> StateCovariance<T> {
        let mut cov = StateCovariance::<T>::zeros();
        for (i, s) in self.measurement_std.iter().enumerate() {
            cov[(i, i)] = *s * *s;
        }
        cov
    }
}

/// Why a controller could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerError {
    /// A model file's online models are invalid.
    Models(BlrError),
    /// The SMPC configuration is invalid.
    Smpc(SmpcError),
    /// The selection configuration is invalid.
    Selection,
    /// A command limit or noise figure is not finite or out of range.
    InvalidConfig(&'static str),
}

impl core::fmt::Display for ControllerError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ControllerError::Smpc(e) => write!(f, "{e}"),
            ControllerError::Models(e) => write!(f, "the model file's online models: {e}"),
            ControllerError::Selection => f.write_str("invalid model-selection configuration"),
            ControllerError::InvalidConfig(why) => {
                write!(f, "invalid controller configuration: {why}")
            }
        }
    }
}

impl core::error::Error for ControllerError {}

/// A model file that does not decode, as a configuration error.
pub(super) const UNDECODABLE: ControllerError =
    ControllerError::InvalidConfig("the model file does not decode");

/// A model file fills one or two candidates, one of them learned.
pub(super) const FILE_DOES_NOT_FIT: ControllerError = ControllerError::InvalidConfig(
    "a model file fills one or two candidates, with room for one learned",
);

/// A model file's candidates from its bytes into `slots` (all or nothing).
pub(super) fn load_candidate_bytes<T: Scalar, const M: usize, const L: usize>(
    bytes: &[u8],
    slots: &mut CandidatePool<T, M, L>,
) -> Result<(), ControllerError> {
    match ModelFile::decode_candidates_into(bytes, slots) {
        Some(Ok(_)) => Ok(()),
        Some(Err(_)) => Err(UNDECODABLE),
        None => Err(FILE_DOES_NOT_FIT),
    }
}

/// A model file's candidates into `slots` (all or nothing).
pub(super) fn load_candidates<T: Scalar, const M: usize, const L: usize>(
    file: &ModelFile<T>,
    slots: &mut CandidatePool<T, M, L>,
) -> Result<(), ControllerError> {
    match file.candidates_into(slots) {
        Some(Ok(())) => Ok(()),
        Some(Err(e)) => Err(ControllerError::Models(e)),
        None => Err(FILE_DOES_NOT_FIT),
    }
}

/// Candidates by value into `slots` (all or nothing).
pub(super) fn put_candidates<T: Scalar, const M: usize, const L: usize>(
    slots: &mut CandidatePool<T, M, L>,
    candidates: [CandidateModel<T>; M],
) -> Result<(), ControllerError> {
    if slots.set(candidates) {
        Ok(())
    } else {
        Err(ControllerError::InvalidConfig(
            "more learned candidates than the controller has room for",
        ))
    }
}

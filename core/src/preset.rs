//! The reference robot: the controller configuration and the model file
//! the firmware example ships with. The host simulator's default plant (its
//! skid-steer drive and its measurement noise) matches it, so that a
//! simulated run and a firmware run can be compared; every crate names the
//! same numbers here.
//!
//! One place for the stop ramp, the per-sample command step, the
//! stale-measurement count and the baked model file ([`MODEL_FILE`]). On a
//! robot of yours, start from [`config`] and set what you measured.

use crate::controller::{ControllerConfig, FeatureBounds, SwitchHandover};
use crate::model_file::ModelFile;
use crate::model_selection::{Aggregate, Evidence, SelectorConfig};
use crate::smpc::SmpcConfig;
use crate::{Interval, Scalar};

/// The reference robot's model file (`presets/models.ifm` in this crate;
/// `f32`, version 2): trained by `infeat-sim train --scalar f32` on 25 042
/// samples of the training terrain. The firmware example bakes it in and
/// the host simulator's HIL runs the same; an upload replaces it at run
/// time.
pub const MODEL_FILE: &[u8] = include_bytes!("../presets/models.ifm");

/// Standard deviations of `[x, y, θ, v, ω]` of a stereo visual-odometry
/// estimator (1 cm, 0.3°, 2 cm/s, 0.02 rad/s): the reference robot's
/// measurement noise.
pub const MEASUREMENT_STD: [f64; 5] = [0.01, 0.01, 0.005, 0.02, 0.02];

/// Samples of command latency of the reference robot's skid-steer drive:
/// one. On a robot of yours, set its measured latency.
pub const COMMAND_LATENCY: u8 = 1;

/// Predictive standard deviations the online models' targets are clipped
/// to ([`ControllerConfig::innovation_clip`]): the clip keeps the visual
/// odometry's outliers from throwing the models off across a terrain
/// change (the measurements behind 3σ: docs/DECISIONS.md).
pub const INNOVATION_CLIP: f64 = 3.0;

/// Gain of the learner's velocity estimate
/// ([`ControllerConfig::estimate_gain`]): the online models' regressors are
/// evaluated at its prediction, not at the noisy measurement, so that
/// adapting does not bias the weights (the measurements behind 0.3:
/// docs/DECISIONS.md).
pub const ESTIMATE_GAIN: f64 = 0.3;

/// Measurement standard deviations beyond which a velocity measurement is
/// an outlier the online models do not learn from
/// ([`ControllerConfig::outlier_gate`]): the visual odometry's outliers are
/// 6 σ.
pub const OUTLIER_GATE: f64 = 5.0;

/// The selection's dead band in nats ([`SelectorConfig::threshold`] is
/// `e^margin − 1`): the evidence of two pairs that predict alike differs
/// by a few nats from noise alone; a terrain change moves it by 7–10
/// within 2 s (docs/DECISIONS.md).
pub const SELECTION_MARGIN: f64 = 4.0;

/// The discount of older samples' evidence per sample
/// ([`SelectorConfig::evidence_discount`]): a memory of 50 samples (5 s).
pub const SELECTION_EVIDENCE_DISCOUNT: f64 = 0.98;

/// The most one sample can tell against a candidate in the selection
/// ([`SelectorConfig::influence_cap`]), nats.
pub const SELECTION_INFLUENCE_CAP: f64 = 1.5;

/// Samples per block of the posterior's own evidence
/// ([`SelectorConfig::posterior_block`]): the posterior weighs the last 4
/// to 5 s, the stretch over which a pair that has predicted best over 2 s
/// windows for 3 s has shown it.
pub const SELECTION_POSTERIOR_BLOCK: u16 = 10;

/// The selection the reference robot runs: the paper's period, the
/// summed evidence of each candidate's reference (offline-fitted) online
/// models ([`Aggregate::Sum`], [`Evidence::Reference`]) discounted by
/// [`SELECTION_EVIDENCE_DISCOUNT`] per sample, each sample's say capped at
/// [`SELECTION_INFLUENCE_CAP`], and a dead band of [`SELECTION_MARGIN`];
/// the posterior it reports is that of the last 4–5 s of uncapped
/// reference densities, every sample ([`SELECTION_POSTERIOR_BLOCK`]). Adapting candidates come to predict alike, and
/// one sample's density is dominated by the measurement noise, so the
/// paper's median of the adapting models' densities could not tell the
/// pairs apart (docs/DECISIONS.md).
pub fn selection<T: Scalar, const M: usize>() -> SelectorConfig<T, M> {
    SelectorConfig {
        threshold: crate::scalar::exp(T::of(SELECTION_MARGIN)) - T::ONE,
        aggregate: Aggregate::Sum,
        evidence: Evidence::Reference,
        influence_cap: T::of(SELECTION_INFLUENCE_CAP),
        evidence_discount: T::of(SELECTION_EVIDENCE_DISCOUNT),
        posterior_block: SELECTION_POSTERIOR_BLOCK,
        ..SelectorConfig::default()
    }
}

/// Strength of the online models' stabilised forgetting
/// ([`ControllerConfig::anchor_strength`]): off. No strength measured both
/// holds the weakly excited weights lap after lap and keeps adaptation
/// from hurting across a terrain change, so none is imposed
/// (docs/DECISIONS.md).
pub const ANCHOR_STRENGTH: f64 = 0.0;

/// The QP work one sample may spend on the firmware
/// ([`SmpcConfig::work_budget`], [`firmware_config`]), in units of about
/// one instruction of the reference chip's Cortex-M4F. The rest of a step
/// has taken at most 2.0 M instructions (the test course and the fault
/// scenarios), and the QPs pass the budget by about one iteration, so a
/// step stays within 8 M instructions: 60 ms of the 100 ms period at
/// 168 MHz. On the test course no sample reaches it; where it binds, a
/// sample has fewer passes (the measurements: docs/DECISIONS.md).
pub const QP_WORK_BUDGET: u32 = 5_500_000;

/// The configuration for `M` candidates with these command limits and
/// measurement noise: the default SMPC (no work budget), [`selection`],
/// a stop at 1 m/s² and 2 rad/s², steps of at most 0.2 m/s and 0.4 rad/s
/// per sample, a frozen sensor noticed after 3 repeats, [`COMMAND_LATENCY`],
/// [`INNOVATION_CLIP`], [`ESTIMATE_GAIN`], [`OUTLIER_GATE`] and
/// [`ANCHOR_STRENGTH`].
pub fn config<T: Scalar, const M: usize>(
    command_limits: [Interval<T>; 2],
    measurement_std: [T; 5],
) -> ControllerConfig<T, M> {
    let f = T::of;
    ControllerConfig {
        smpc: SmpcConfig::default(),
        command_limits,
        selection: selection(),
        measurement_std,
        stop_rate: [f(1.0), f(2.0)],
        command_step: [f(0.2), f(0.4)],
        stale_after: 3,
        innovation_clip: f(INNOVATION_CLIP),
        estimate_gain: f(ESTIMATE_GAIN),
        outlier_gate: f(OUTLIER_GATE),
        command_latency: COMMAND_LATENCY,
        anchor_strength: f(ANCHOR_STRENGTH),
        switch_handover: SwitchHandover::Carry,
        feature_bounds: FeatureBounds::CommandAware,
    }
}

/// [`config`] with the chip's deadline, [`QP_WORK_BUDGET`]: what the
/// firmware and its host twins run. A host run without a deadline (the
/// simulator's closed loop) takes [`config`].
pub fn firmware_config<T: Scalar, const M: usize>(
    command_limits: [Interval<T>; 2],
    measurement_std: [T; 5],
) -> ControllerConfig<T, M> {
    let mut c = config(command_limits, measurement_std);
    c.smpc.work_budget = QP_WORK_BUDGET;
    c
}

/// [`firmware_config`] with a model file's command limits and
/// [`MEASUREMENT_STD`]: what the firmware runs.
pub fn config_for<T: Scalar, const M: usize>(file: &ModelFile<T>) -> ControllerConfig<T, M> {
    firmware_config(file.command_limits(), MEASUREMENT_STD.map(T::of))
}

//! The per-sample controller: the whole of the paper's Fig. 2 in one call.
//!
//! [`Controller::step`] runs, once per sample and in this order:
//!
//! 1. **online model update** — the transition observed since the last
//!    sample, `ξ' ≈ (ξ_k − ξ_{k−1})/dt`, is scored by every candidate's
//!    predictive density and then learned by every candidate that adapts
//!    (all candidates adapt, active or not: Sec. III-B);
//! 2. **model selection** — every `period` samples the posterior over the
//!    candidates is evaluated (eq. 17) and the active model may switch;
//! 3. **SMPC** over the active model's input features ([`crate::smpc`]);
//! 4. **inverse** — the first planned feature of each channel becomes a
//!    command through the active model's inverse input-feature model;
//! 5. **command limits** — the command is clamped into the limits and
//!    into the per-sample step limit `command_step` around the last command.
//!
//! The paper's four variants are configurations of it:
//!
//! | variant | candidates |
//! | --- | --- |
//! | BLR | one: identity pair, adapting |
//! | DNN | one: learned pair, frozen (`adapt = false`) |
//! | BLR-DNN | one: learned pair, adapting |
//! | MM | two: identity and learned pairs, both adapting, selected online |
//!
//! It always returns a command within the limits that differs from the last
//! one by at most `command_step` per channel. The SMPC knows that window:
//! the feature bounds of stage `i` are the features reachable with commands
//! within `(i + 1)·command_step` of the last command (and the limits),
//! evaluated at each SMPC pass's linearisation point — the velocity the
//! guess predicts for the stage — since a learned feature's reachable
//! interval moves with the speed (two forward passes per stage, channel and
//! pass for a learned pair; nothing for the identity pair).
//!
//! # Fallback chain
//!
//! A measurement is *missing* when it is not finite, or when it repeats the
//! previous one exactly for `stale_after` samples in a row (a frozen sensor
//! or estimator: real measurements are never identical to the bit). When
//! the measurement is missing or the SMPC fails, the plan ages by one sample
//! and the command comes from the step of the previous plan that belongs to
//! now ([`StepMode::Fallback`] with the plan's age); once the plan no longer
//! reaches the present (age `H`), the command ramps from the last command to
//! zero at `stop_rate` ([`StepMode::Stopping`]). A missing measurement is
//! never learned from, and the first transition after it is skipped.

use nalgebra::SVector;

use crate::blr::{BlrError, Predictive, RecursiveBlr};
use crate::dynamics::{ChannelLinear, StateCovariance, Unicycle};
use crate::input_feature::{FeatureModel, IdentityFeature, InputFeatureModel, Inversion};
use crate::model_file::ModelFile;
use crate::model_selection::{ModelSelector, SelectorConfig, Switch};
use crate::path::{Path, PathError};
use crate::qp::DenseQp;
use crate::smpc::{Plan, Smpc, SmpcConfig, SmpcError, SmpcInfo, SmpcInput, StageBounds};
use crate::{Channel, Interval, Scalar, State, Twist};

/// One candidate model: an input-feature model pair per channel with its
/// own online model per channel.
#[derive(Debug, Clone)]
pub struct CandidateModel<T: Scalar> {
    /// Speed and turn-rate input-feature model pairs.
    pub features: [FeatureModel<T>; 2],
    /// Speed and turn-rate online models (regressor `[ξ'^f, ξ]`).
    pub online: [RecursiveBlr<T, 2>; 2],
    /// Whether the online models learn (`false`: the paper's DNN variant).
    pub adapt: bool,
}

impl<T: Scalar> CandidateModel<T> {
    /// No model (identity features, zero online models); the blank state of
    /// an unconfigured controller.
    pub(crate) const fn zeroed() -> Self {
        CandidateModel {
            features: [
                FeatureModel::Identity(IdentityFeature),
                FeatureModel::Identity(IdentityFeature),
            ],
            online: [RecursiveBlr::zeroed(), RecursiveBlr::zeroed()],
            adapt: false,
        }
    }
}

/// Configuration of the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig<T, const M: usize> {
    /// The SMPC (its `dt` is the sample time).
    pub smpc: SmpcConfig<T>,
    /// Limits of `[v_cmd, ω_cmd]`. They hold zero (the controlled stop's
    /// command), and a change of them ([`Controller::set_config`], a model
    /// file) must hold the last command, so that the next command can keep
    /// both them and `command_step`.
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
    /// [module docs](self)): a plan never asks for a command the robot
    /// does not accept.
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
}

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

/// The commands allowed `samples` samples from now: the limits, within
/// `samples · step` of the last command (none known: the limits).
fn command_window<T: Scalar>(
    limits: &Interval<T>,
    step: T,
    last: Option<T>,
    samples: usize,
) -> Interval<T> {
    let Some(last) = last else {
        return *limits;
    };
    let reach = step * T::of(samples as f64);
    // `last` lies within the limits, so the window is never empty.
    Interval {
        lo: limits.lo.max(last - reach),
        hi: limits.hi.min(last + reach),
    }
}

/// The SMPC's feature bounds: at stage `i`, the features the active
/// candidate reaches with commands in the stage's window (`(i + 1)` command
/// steps around the last command, within the limits) at the velocity the
/// stage starts from.
#[derive(Debug)]
struct CommandWindows<'a, T: Scalar> {
    features: &'a [FeatureModel<T>; 2],
    limits: [Interval<T>; 2],
    step: [T; 2],
    last: Option<[T; 2]>,
}

impl<T: Scalar> StageBounds<T> for CommandWindows<'_, T> {
    fn bounds(&self, stage: usize, xi: &Twist<T>) -> [Interval<T>; 2] {
        core::array::from_fn(|c| {
            let window = command_window(
                &self.limits[c],
                self.step[c],
                self.last.map(|l| l[c]),
                stage + 1,
            );
            self.features[c].reachable(xi, &window)
        })
    }
}

#[derive(Debug, Clone, Copy)]
struct Previous<T> {
    twist: Twist<T>,
    command: [T; 2],
}

/// The per-sample controller with `M` candidate models, a selection window
/// of `W` samples, an SMPC of horizon `H` (`Z = 2H`, `C = 3H`) and a path of
/// up to `P` waypoints.
#[derive(Debug, Clone)]
pub struct Controller<
    T: Scalar,
    const M: usize,
    const W: usize,
    const H: usize,
    const Z: usize,
    const C: usize,
    const P: usize,
> {
    config: ControllerConfig<T, M>,
    candidates: [CandidateModel<T>; M],
    selector: ModelSelector<T, M, W>,
    smpc: Smpc<T, H, Z, C>,
    path: Path<T, P>,
    /// The last usable measurement and the command applied after it: the
    /// start of the transition the online models learn next.
    previous: Option<Previous<T>>,
    /// The last command sent, whatever the measurement was.
    last_command: Option<[T; 2]>,
    /// The commands sent, newest first (`sent[0]` is `last_command`), as
    /// far back as the latency reaches; zero before the first.
    sent: [[T; 2]; MAX_COMMAND_LATENCY + 1],
    /// The last finite measurement and how many samples in a row repeated it.
    last_measured: Option<State<T>>,
    repeats: u8,
    previous_rate: [T; 2],
    progress: T,
    finished: bool,
    /// `false` only for [`Controller::unconfigured`] until
    /// [`Controller::configure`].
    configured: bool,
}

/// The paper's sizes: horizon 30, a 2 s selection window at 10 Hz, paths of
/// up to 256 waypoints.
pub type PaperController<T, const M: usize> = Controller<T, M, 20, 30, 60, 90, 256>;

/// Bytes of a [`PaperController`] with two candidates (the MM variant) in
/// `f32`, the microcontroller build: every byte of its state and
/// workspace — SMPC matrices, QP factors, both candidates' networks and
/// online models, the selector's window, the path. Nothing else is needed
/// at run time; keep it in one `static`. (Checked against a budget by the
/// test suite.)
pub const PAPER_CONTROLLER_F32_BYTES: usize = core::mem::size_of::<PaperController<f32, 2>>();

/// [`PAPER_CONTROLLER_F32_BYTES`] for the `f64` host build.
pub const PAPER_CONTROLLER_F64_BYTES: usize = core::mem::size_of::<PaperController<f64, 2>>();

/// A model file's candidates into `slots` (all or nothing).
fn load_candidates<T: Scalar, const M: usize>(
    file: &ModelFile<T>,
    slots: &mut [CandidateModel<T>; M],
) -> Result<(), ControllerError> {
    match file.candidates_into(slots) {
        Some(Ok(())) => Ok(()),
        Some(Err(e)) => Err(ControllerError::Models(e)),
        None => Err(ControllerError::InvalidConfig(
            "a model file fills one or two candidates",
        )),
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

impl<
        T: Scalar,
        const M: usize,
        const W: usize,
        const H: usize,
        const Z: usize,
        const C: usize,
        const P: usize,
    > Controller<T, M, W, H, Z, C, P>
{
    /// A controller following `path` with the given candidates.
    pub fn new(
        config: ControllerConfig<T, M>,
        candidates: [CandidateModel<T>; M],
        path: Path<T, P>,
    ) -> Result<Self, ControllerError> {
        let mut controller = Self::unconfigured();
        controller.configure(config, candidates, path)?;
        Ok(controller)
    }

    /// A controller with no configuration, models or path yet, built in a
    /// `const` context so that it can be a `static`'s initial value: on a
    /// microcontroller the whole controller then sits in `.bss` and
    /// [`Controller::configure`] fills it in place, with no copy of it
    /// through the stack. Until then every step is the controlled stop from
    /// rest (a zero command) reporting
    /// `SmpcError::InvalidConfig("not configured")`.
    ///
    /// ```
    /// use infeat::controller::PaperController;
    ///
    /// static mut CONTROLLER: PaperController<f32, 2> = PaperController::unconfigured();
    /// ```
    pub const fn unconfigured() -> Self {
        Self {
            config: ControllerConfig {
                smpc: SmpcConfig::zeroed(),
                command_limits: [Interval::ZERO; 2],
                selection: SelectorConfig::zeroed(),
                measurement_std: [T::ZERO; 5],
                stop_rate: [T::ZERO; 2],
                command_step: [T::ZERO; 2],
                stale_after: 0,
                innovation_clip: T::ZERO,
                command_latency: 0,
                anchor_strength: T::ZERO,
                switch_handover: SwitchHandover::Carry,
                feature_bounds: FeatureBounds::CommandAware,
            },
            candidates: [const { CandidateModel::zeroed() }; M],
            selector: ModelSelector::zeroed(),
            smpc: Smpc::zeroed(),
            path: Path::empty(),
            previous: None,
            last_command: None,
            sent: [[T::ZERO; 2]; MAX_COMMAND_LATENCY + 1],
            last_measured: None,
            repeats: 0,
            previous_rate: [T::ZERO; 2],
            progress: T::ZERO,
            finished: false,
            configured: false,
        }
    }

    /// Gives the controller its configuration, candidates and path, in
    /// place, and starts it afresh as [`Controller::new`] would (no plan,
    /// nothing learned across, the path from its start). On error nothing
    /// changes.
    pub fn configure(
        &mut self,
        config: ControllerConfig<T, M>,
        candidates: [CandidateModel<T>; M],
        path: Path<T, P>,
    ) -> Result<(), ControllerError> {
        self.configure_with(config, path, |slots| {
            *slots = candidates;
            Ok(())
        })
    }

    /// [`Controller::configure`] with the candidates of a model file
    /// ([`ModelFile::candidates`]), written in place: neither they nor the
    /// controller pass through the stack. `config` is used as given (take
    /// its command limits from the file, as
    /// [`crate::node::preset::config_for`] does).
    pub fn configure_from_file(
        &mut self,
        config: ControllerConfig<T, M>,
        file: &ModelFile<T>,
        path: Path<T, P>,
    ) -> Result<(), ControllerError> {
        self.configure_with(config, path, |slots| load_candidates(file, slots))
    }

    /// The body of the two `configure`s: `fill` puts the candidates in
    /// (all or, on error, nothing) once everything else is checked.
    fn configure_with(
        &mut self,
        config: ControllerConfig<T, M>,
        path: Path<T, P>,
        fill: impl FnOnce(&mut [CandidateModel<T>; M]) -> Result<(), ControllerError>,
    ) -> Result<(), ControllerError> {
        config.validate()?;
        config.smpc.validate().map_err(ControllerError::Smpc)?;
        let selector =
            ModelSelector::new(config.selection).map_err(|_| ControllerError::Selection)?;
        fill(&mut self.candidates)?;
        anchor(&mut self.candidates, config.anchor_strength);
        self.smpc
            .set_config(config.smpc)
            .map_err(ControllerError::Smpc)?;
        self.config = config;
        self.selector = selector;
        self.path = path;
        self.previous = None;
        self.last_command = None;
        self.sent = [[T::ZERO; 2]; MAX_COMMAND_LATENCY + 1];
        self.last_measured = None;
        self.repeats = 0;
        self.previous_rate = [T::ZERO; 2];
        self.progress = T::ZERO;
        self.finished = false;
        self.configured = true;
        Ok(())
    }

    /// `false` for an [`unconfigured`](Controller::unconfigured) controller
    /// until [`configure`](Controller::configure) succeeds.
    pub fn is_configured(&self) -> bool {
        self.configured
    }

    /// The step of an unconfigured controller: a zero command, reported.
    fn not_configured(&self) -> StepReport<T> {
        let mut report = self.report_start(MeasurementStatus::NotFinite);
        report.smpc_error = Some(SmpcError::InvalidConfig("not configured"));
        report
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig<T, M> {
        &self.config
    }

    /// Replaces the configuration, all of it or (on error) nothing. The
    /// plan is forgotten; a changed selection configuration restarts the
    /// selection.
    pub fn set_config(&mut self, config: ControllerConfig<T, M>) -> Result<(), ControllerError> {
        config.validate()?;
        self.check_limits_hold_last(&config.command_limits)?;
        config.smpc.validate().map_err(ControllerError::Smpc)?;
        if config.selection != self.config.selection {
            self.selector =
                ModelSelector::new(config.selection).map_err(|_| ControllerError::Selection)?;
        }
        self.smpc
            .set_config(config.smpc)
            .map_err(ControllerError::Smpc)?;
        if config.anchor_strength != self.config.anchor_strength {
            // Anchored afresh, at the posterior the models hold now.
            anchor(&mut self.candidates, config.anchor_strength);
        }
        if config.command_latency != self.config.command_latency {
            // The remembered transition's command belongs to the old
            // latency.
            self.previous = None;
        }
        self.config = config;
        Ok(())
    }

    /// Replaces the candidate models and the command limits (e.g. from an
    /// uploaded model file), all or (on error) nothing; the selection
    /// restarts and the plan is forgotten.
    pub fn set_models(
        &mut self,
        candidates: [CandidateModel<T>; M],
        command_limits: [Interval<T>; 2],
    ) -> Result<(), ControllerError> {
        self.set_models_with(command_limits, |slots| {
            *slots = candidates;
            Ok(())
        })
    }

    /// [`Controller::set_models`] with a model file's candidates and
    /// command limits, written in place (see
    /// [`Controller::configure_from_file`]); what a model upload does.
    pub fn load_models(&mut self, file: &ModelFile<T>) -> Result<(), ControllerError> {
        self.set_models_with(file.command_limits(), |slots| load_candidates(file, slots))
    }

    fn set_models_with(
        &mut self,
        command_limits: [Interval<T>; 2],
        fill: impl FnOnce(&mut [CandidateModel<T>; M]) -> Result<(), ControllerError>,
    ) -> Result<(), ControllerError> {
        let mut config = self.config;
        config.command_limits = command_limits;
        config.validate()?;
        self.check_limits_hold_last(&config.command_limits)?;
        let selector =
            ModelSelector::new(config.selection).map_err(|_| ControllerError::Selection)?;
        fill(&mut self.candidates)?;
        anchor(&mut self.candidates, config.anchor_strength);
        self.selector = selector;
        self.config = config;
        self.previous = None;
        self.smpc.reset();
        Ok(())
    }

    /// New limits must hold the last command: the next command must lie
    /// both within them and within `command_step` of the last, which an
    /// interval leaving the last command outside may not allow. Narrow the
    /// limits as the robot slows, or stop first (the stop ramp ends at
    /// zero, which every valid limits hold).
    fn check_limits_hold_last(&self, limits: &[Interval<T>; 2]) -> Result<(), ControllerError> {
        match self.last_command {
            Some(last) if !(limits[0].contains(last[0]) && limits[1].contains(last[1])) => Err(
                ControllerError::InvalidConfig("command limits must hold the last command"),
            ),
            _ => Ok(()),
        }
    }

    /// Turns the online learning of every candidate on or off.
    pub fn set_adaptation(&mut self, adapt: bool) {
        for c in &mut self.candidates {
            c.adapt = adapt;
        }
    }

    /// Follows `path` from its start: progress and plan are reset.
    pub fn set_path(&mut self, path: Path<T, P>) {
        self.path = path;
        self.restart();
    }

    /// [`Controller::set_path`] with the path through `waypoints`, built in
    /// place ([`Path::rebuild`]); on error nothing changes.
    pub fn set_path_through(&mut self, waypoints: &[[T; 2]]) -> Result<(), PathError> {
        self.path.rebuild(waypoints)?;
        self.restart();
        Ok(())
    }

    /// Starts the path again from its beginning.
    pub fn restart(&mut self) {
        self.progress = T::ZERO;
        self.finished = false;
        self.smpc.reset();
    }

    /// One sample of the controlled stop, whatever the plan: the last
    /// command ramps towards zero at `stop_rate` (for a stop or hold the
    /// operator asked for, or a watchdog). `measured` is learned from like
    /// any measurement when it is usable; the plan is aged, and a later
    /// [`Controller::step`] plans afresh.
    pub fn stop_step(&mut self, measured: Option<&State<T>>) -> StepReport<T> {
        if !self.configured {
            return self.not_configured();
        }
        let status = measured.map_or(MeasurementStatus::NotFinite, |m| self.freshness(m));
        let usable = if status == MeasurementStatus::Valid {
            measured
        } else {
            None
        };
        let mut report = self.report_start(status);
        self.smpc.reset();
        self.stop(usable, &mut report);
        report
    }

    /// The candidates, with their current online models.
    pub fn candidates(&self) -> &[CandidateModel<T>; M] {
        &self.candidates
    }

    /// Index of the active candidate.
    pub fn active(&self) -> usize {
        self.selector.active()
    }

    /// The model selector (posterior probabilities).
    pub fn selector(&self) -> &ModelSelector<T, M, W> {
        &self.selector
    }

    /// The path being followed.
    pub fn path(&self) -> &Path<T, P> {
        &self.path
    }

    /// The last SMPC plan.
    pub fn plan(&self) -> Option<&Plan<T, H>> {
        self.smpc.plan()
    }

    /// Path progress at the last step, m.
    pub fn progress(&self) -> T {
        self.progress
    }

    /// Runs one sample on the measured state and returns the command.
    pub fn step(&mut self, measured: &State<T>) -> StepReport<T> {
        self.step_observed(measured, |_| {})
    }

    /// [`Controller::step`], showing each of the SMPC's QPs to `on_qp`
    /// before it is solved (see [`Smpc::solve_observed`]).
    pub fn step_observed(
        &mut self,
        measured: &State<T>,
        on_qp: impl FnMut(&DenseQp<T, Z, C>),
    ) -> StepReport<T> {
        if !self.configured {
            return self.not_configured();
        }
        let dt = self.config.smpc.dt;
        let status = self.freshness(measured);
        let mut report = self.report_start(status);
        if report.measurement != MeasurementStatus::Valid {
            report.smpc_error = Some(SmpcError::InvalidInput);
            // Nothing is learned across the gap.
            self.previous = None;
            self.smpc.skip_sample();
            self.fallback(None, &mut report);
            return report;
        }

        // 1–2: learn the last transition, then select.
        let mut assume_rest = false;
        if let Some(prev) = self.previous {
            let rate = [
                (measured.twist.v - prev.twist.v) / dt,
                (measured.twist.omega - prev.twist.omega) / dt,
            ];
            let mut loglik = [T::ZERO; M];
            let mut regressors = [[SVector::<T, 2>::zeros(); 2]; M];
            for (j, cand) in self.candidates.iter_mut().enumerate() {
                for ch in Channel::ALL {
                    let c = ch.index();
                    let xi_c = prev.twist.get(ch);
                    let f = cand.features[c].feature(&prev.twist, prev.command[c]);
                    let phi = SVector::<T, 2>::new(f, xi_c);
                    regressors[j][c] = phi;
                    // One prediction serves the likelihood and the clip.
                    let predictive = cand.online[c].predict(&phi);
                    loglik[j] += predictive.log_density(rate[c]);
                    if cand.adapt {
                        let y = clip_innovation(&predictive, rate[c], self.config.innovation_clip);
                        // A rejected (non-finite) sample leaves the model as it was.
                        let _ = cand.online[c].update(&phi, y);
                    }
                }
            }
            report.log_likelihood = loglik[self.selector.active()];
            if let Some(sw) = self.selector.observe(&loglik) {
                report.switched = Some(sw);
                // The old plan's features belong to the other model.
                match self.config.switch_handover {
                    SwitchHandover::Carry => self.carry_plan(sw.from, sw.to),
                    SwitchHandover::AssumeRest => {
                        self.smpc.reset();
                        assume_rest = true;
                    }
                }
            }
            // The first jerk term starts from the last transition's rate as
            // the (now active) online model explains it, not from the raw
            // finite difference: 2 cm/s of speed noise at 10 Hz is ~0.3 m/s²
            // on `Δv/dt`, which the jerk weight would otherwise chase from
            // sample to sample.
            let active = self.selector.active();
            for c in 0..2 {
                let w = self.candidates[active].online[c].weights();
                let estimate = w.dot(&regressors[active][c]);
                self.previous_rate[c] = if estimate.finite() { estimate } else { rate[c] };
            }
        }
        report.active = self.selector.active();

        let proj = self.path.project(
            [measured.pose.x, measured.pose.y],
            self.progress,
            self.config.smpc.progress_window,
        );
        self.progress = proj.s;
        report.progress = proj.s;
        report.lateral_error = proj.contouring;
        let at_end = self.path.length() - proj.s < T::of(0.05) || self.finished;
        if at_end && measured.twist.v.abs() < T::of(0.05) {
            self.finished = true;
        }
        if self.finished {
            report.mode = StepMode::Finished;
            self.stop(Some(measured), &mut report);
            return report;
        }

        // 3: SMPC over the active model's features, from where the commands
        // already on their way leave the robot when this one takes effect.
        let (start, mut start_rate, start_covariance) = self.through_latency(measured);
        if assume_rest {
            start_rate = [T::ZERO; 2];
        }
        let cand = &self.candidates[self.selector.active()];
        let windows = CommandWindows {
            features: &cand.features,
            limits: self.config.command_limits,
            step: self.config.command_step,
            last: self.last_command_or(Some(measured)),
        };
        let (feature_bounds, stage_bounds) = match self.config.feature_bounds {
            FeatureBounds::CommandAware => (
                windows.bounds(0, &start.twist),
                Some(&windows as &dyn StageBounds<T>),
            ),
            FeatureBounds::Unbounded => {
                let wide = T::of(UNBOUNDED_FEATURE);
                (
                    [Interval {
                        lo: -wide,
                        hi: wide,
                    }; 2],
                    None,
                )
            }
        };
        let input = SmpcInput {
            state: start,
            covariance: start_covariance,
            previous_rate: start_rate,
            channels: [&cand.online[0], &cand.online[1]],
            feature_bounds,
            stage_bounds,
            progress: self.progress,
        };
        match self.smpc.solve_observed(&self.path, &input, on_qp) {
            Ok(info) => {
                report.smpc = Some(info);
                report.mode = StepMode::Optimal;
                self.command_from_plan(Some(measured), &start.twist, 0, &mut report);
            }
            Err(e) => {
                report.smpc_error = Some(e);
                self.fallback(Some(measured), &mut report);
            }
        }
        report
    }

    /// [`SwitchHandover::Carry`] from candidate `from` to `to`: the plan
    /// in the new candidate's features, with the same predicted rates
    /// under both candidates' current online models.
    fn carry_plan(&mut self, from: usize, to: usize) {
        let linear = |j: usize| {
            self.candidates.get(j).map(|cand| {
                core::array::from_fn(|c: usize| {
                    ChannelLinear::from_weights(cand.online[c].weights())
                })
            })
        };
        match (linear(from), linear(to)) {
            (Some(old), Some(new)) => {
                // On failure the plan is forgotten (as by `reset`); the
                // jerk term still starts from the carried rate.
                let _ = self.smpc.carry_plan(old, new);
            }
            _ => self.smpc.reset(),
        }
    }

    /// `measured` carried through the [`ControllerConfig::command_latency`]
    /// commands already sent but not yet acting, oldest first, with the
    /// active model (the SMPC's own [`Unicycle`] model: its mean, and the
    /// covariance grown by each step's predictive variance), and the last
    /// of those samples' rates: where the robot will be, how sure that is,
    /// and how it will be accelerating, when the next command takes effect.
    /// With no latency, `measured`, the measurement covariance and the last
    /// transition's rate.
    fn through_latency(&self, measured: &State<T>) -> (State<T>, [T; 2], StateCovariance<T>) {
        let d = usize::from(self.config.command_latency).min(MAX_COMMAND_LATENCY);
        let cand = &self.candidates[self.selector.active()];
        let model = Unicycle {
            dt: self.config.smpc.dt,
            channels: core::array::from_fn(|c: usize| {
                ChannelLinear::from_weights(cand.online[c].weights())
            }),
        };
        let measured_only = (*measured, self.previous_rate, self.measurement_covariance());
        let (mut state, mut rate, mut covariance) = measured_only;
        for pending in self.sent[..d].iter().rev() {
            let a =
                core::array::from_fn(|c: usize| cand.features[c].feature(&state.twist, pending[c]));
            let next = model.step(&state, a);
            if !(next.twist.v.finite() && next.twist.omega.finite() && next.pose.x.finite()) {
                return measured_only;
            }
            let noise = core::array::from_fn(|c: usize| {
                let phi = SVector::<T, 2>::new(a[c], state.twist.get(Channel::ALL[c]));
                cand.online[c].predict(&phi).variance
            });
            model.propagate_covariance(&state, &mut covariance, noise);
            rate = core::array::from_fn(|c: usize| {
                model.channels[c].rate(state.twist.get(Channel::ALL[c]), a[c])
            });
            state = next;
        }
        if !covariance.iter().all(|x| x.finite()) {
            return measured_only;
        }
        (state, rate, covariance)
    }

    /// Whether `measured` is usable: finite, and not the same as the last
    /// finite measurement for `stale_after` samples in a row.
    fn freshness(&mut self, measured: &State<T>) -> MeasurementStatus {
        if !measured.is_finite() {
            return MeasurementStatus::NotFinite;
        }
        if self.last_measured == Some(*measured) {
            self.repeats = self.repeats.saturating_add(1);
        } else {
            self.repeats = 0;
            self.last_measured = Some(*measured);
        }
        if self.repeats >= self.config.stale_after {
            MeasurementStatus::Stale(self.repeats)
        } else {
            MeasurementStatus::Valid
        }
    }

    /// The last command, or before the first one the measured velocity
    /// standing in for it (`None` without either).
    fn last_command_or(&self, measured: Option<&State<T>>) -> Option<[T; 2]> {
        let limits = &self.config.command_limits;
        self.last_command.or_else(|| {
            measured.map(|m| [limits[0].clamp(m.twist.v), limits[1].clamp(m.twist.omega)])
        })
    }

    fn measurement_covariance(&self) -> StateCovariance<T> {
        let mut cov = StateCovariance::<T>::zeros();
        for (i, s) in self.config.measurement_std.iter().enumerate() {
            cov[(i, i)] = *s * *s;
        }
        cov
    }

    /// Inverts the plan's feature at `index` into the command, at the
    /// velocity `xi` (measured, or predicted when the measurement is missing).
    fn command_from_plan(
        &mut self,
        measured: Option<&State<T>>,
        xi: &Twist<T>,
        index: usize,
        report: &mut StepReport<T>,
    ) {
        let Some(plan) = self.smpc.plan() else {
            self.stop(measured, report);
            return;
        };
        let cand = &self.candidates[self.selector.active()];
        let mut cmd = [T::ZERO; 2];
        // Channels 0 (speed) and 1 (turn rate), enumerated so that the
        // optimiser can bound the index.
        for (c, slot) in cmd.iter_mut().enumerate() {
            let a = plan.features[c][index.min(H - 1)];
            let inv: Inversion<T> = cand.features[c].command(xi, a, &self.config.command_limits[c]);
            *slot = self.config.command_limits[c].clamp(inv.command);
            report.features[c] = a;
            report.inversion_residual[c] = inv.residual;
        }
        self.apply(measured, cmd, report);
    }

    /// The step of the previous plan that belongs to now, while the plan
    /// reaches the present (the SMPC has aged it already), then a controlled
    /// stop. `measured` is `None` when the measurement is missing.
    fn fallback(&mut self, measured: Option<&State<T>>, report: &mut StepReport<T>) {
        let age = self.smpc.plan_age();
        let predicted = match self.smpc.plan() {
            Some(plan) if age >= 1 => plan.states.get(usize::from(age) - 1).map(|s| s.twist),
            _ => None,
        };
        if let Some(predicted) = predicted {
            // A missing measurement tells nothing of the velocity: invert at
            // the velocity the plan predicted for now. With latency the
            // command acts later, at the velocity the plan predicted for
            // then, not at the one measured now.
            let xi = match measured {
                Some(m) if self.config.command_latency == 0 => m.twist,
                _ => predicted,
            };
            report.mode = StepMode::Fallback(age);
            self.command_from_plan(measured, &xi, usize::from(age), report);
        } else {
            report.mode = StepMode::Stopping;
            self.stop(measured, report);
        }
    }

    /// Ramps the last command towards zero at `stop_rate`.
    fn stop(&mut self, measured: Option<&State<T>>, report: &mut StepReport<T>) {
        let dt = self.config.smpc.dt;
        let last = self.last_command.unwrap_or([T::ZERO; 2]);
        let mut cmd = [T::ZERO; 2];
        for c in 0..2 {
            let step = self.config.stop_rate[c] * dt;
            let x = last[c];
            cmd[c] = if x > step {
                x - step
            } else if x < -step {
                x + step
            } else {
                T::ZERO
            };
        }
        self.apply(measured, cmd, report);
    }

    /// A step's report before anything is decided: stopping, no solve.
    fn report_start(&self, measurement: MeasurementStatus) -> StepReport<T> {
        StepReport {
            command: Command::default(),
            mode: StepMode::Stopping,
            measurement,
            active: self.selector.active(),
            switched: None,
            smpc: None,
            smpc_error: None,
            features: [T::ZERO; 2],
            inversion_residual: [T::ZERO; 2],
            progress: self.progress,
            lateral_error: T::ZERO,
            log_likelihood: T::ZERO,
        }
    }

    /// Sends `cmd`: a NaN component becomes the stop ramp's value, then each
    /// is clamped into the limits and within `command_step` of the last
    /// command. The transition from a usable measurement is remembered for
    /// learning.
    fn apply(&mut self, measured: Option<&State<T>>, cmd: [T; 2], report: &mut StepReport<T>) {
        let last = self.last_command_or(measured);
        let dt = self.config.smpc.dt;
        let mut out = [T::ZERO; 2];
        for c in 0..2 {
            let x = if cmd[c].finite() {
                cmd[c]
            } else {
                // Towards zero at the stop rate: the safe value.
                let l = last.map_or(T::ZERO, |l| l[c]);
                let step = self.config.stop_rate[c] * dt;
                l - l.max(-step).min(step)
            };
            out[c] = command_window(
                &self.config.command_limits[c],
                self.config.command_step[c],
                last.map(|l| l[c]),
                1,
            )
            .clamp(x);
        }
        report.command = Command {
            v: out[0],
            omega: out[1],
        };
        self.last_command = Some(out);
        self.sent.rotate_right(1);
        self.sent[0] = out;
        // The command that acts over the coming interval.
        let acting = self.sent[usize::from(self.config.command_latency).min(MAX_COMMAND_LATENCY)];
        self.previous = measured.map(|m| Previous {
            twist: m.twist,
            command: acting,
        });
    }
}

/// `y` clipped to `clip` predictive standard deviations around the
/// prediction `p` (`y` itself for `clip = 0` or a prediction that is not
/// finite).
fn clip_innovation<T: Scalar>(p: &Predictive<T>, y: T, clip: T) -> T {
    if clip <= T::ZERO {
        return y;
    }
    let bound = clip * crate::scalar::sqrt(p.variance);
    if !(p.mean.finite() && bound.finite()) {
        return y;
    }
    y.max(p.mean - bound).min(p.mean + bound)
}

/// Anchors every adapting candidate's online models at their posterior
/// with `strength`. A model whose `P` cannot be inverted stays unanchored:
/// it still learns, with plain forgetting.
fn anchor<T: Scalar, const M: usize>(candidates: &mut [CandidateModel<T>; M], strength: T) {
    for cand in candidates.iter_mut().filter(|c| c.adapt) {
        for online in &mut cand.online {
            let _ = online.anchor_at_posterior(strength);
        }
    }
}

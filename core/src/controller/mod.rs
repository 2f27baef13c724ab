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

mod command;
mod config;
mod estimate;
mod fallback;
mod latency;
mod learning;
mod report;

pub use self::config::{
    ControllerConfig, ControllerError, FeatureBounds, SwitchHandover, MAX_COMMAND_LATENCY,
    UNBOUNDED_FEATURE,
};
pub use self::report::{Command, MeasurementStatus, StepMode, StepReport};
pub use crate::candidate::{
    CandidateModel, CandidatePool, CandidateRef, CandidateSlots, FeatureRef,
};

use self::command::{CommandLog, CommandWindows};
use self::config::{
    load_candidate_bytes, load_candidates, put_candidates, FILE_DOES_NOT_FIT, UNDECODABLE,
};
use self::estimate::Estimate;
use self::learning::{anchor, LearnSettings, Previous};
use crate::blr::NigPrior;
use crate::model_file::ModelFile;
use crate::model_selection::{Evidence, ModelSelector};
use crate::path::{Path, PathError};
use crate::qp::DenseQp;
use crate::smpc::{Plan, Smpc, SmpcError, SmpcInput};
use crate::{Interval, Scalar, State, Twist};

/// The per-sample controller with `M` candidate models, a selection window
/// of `W` samples, an SMPC of horizon `H` (`Z = 2H`, `C = 3H`), a path of
/// up to `P` waypoints and room for the networks of `L` learned candidates
/// (by default all `M`; an identity candidate needs none, so the
/// firmware's MM holds one: [`CandidatePool`]).
#[derive(Debug, Clone)]
pub struct Controller<
    T: Scalar,
    const M: usize,
    const W: usize,
    const H: usize,
    const Z: usize,
    const C: usize,
    const P: usize,
    const L: usize = M,
> {
    config: ControllerConfig<T, M>,
    candidates: CandidatePool<T, M, L>,
    selector: ModelSelector<T, M, W>,
    smpc: Smpc<T, H, Z, C>,
    path: Path<T, P>,
    /// The start of the transition the online models learn next.
    previous: Option<Previous<T>>,
    /// Each candidate's velocity estimate, where its next transition's
    /// regressors are evaluated.
    estimates: [Estimate<T>; M],
    /// Each candidate's online models as loaded, which the selection can
    /// score it with ([`Evidence::Reference`]): only their posteriors, all
    /// that the predictive density reads.
    references: [[NigPrior<T, 2>; 2]; M],
    /// The last transition's log-likelihood under each candidate's
    /// adapting and reference models.
    last_log_likelihoods: [[T; M]; 2],
    /// The commands sent, whatever the measurement was.
    commands: CommandLog<T>,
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
/// up to 256 waypoints; room for `L` learned candidates' networks (all `M`
/// unless given).
pub type PaperController<T, const M: usize, const L: usize = M> =
    Controller<T, M, 20, 30, 60, 90, 256, L>;

/// Bytes of a [`PaperController`] with two candidates of which one is
/// learned (the MM variant) in `f32`, the microcontroller build: every
/// byte of its state and workspace — SMPC matrices, QP factors, the
/// learned candidate's networks, both candidates' online models, the
/// selector's window, the path. Nothing else is needed
/// at run time; keep it in one `static`. (Checked against a budget by the
/// test suite.)
pub const PAPER_CONTROLLER_F32_BYTES: usize = core::mem::size_of::<PaperController<f32, 2, 1>>();

/// [`PAPER_CONTROLLER_F32_BYTES`] for the `f64` host build.
pub const PAPER_CONTROLLER_F64_BYTES: usize = core::mem::size_of::<PaperController<f64, 2, 1>>();

impl<
        T: Scalar,
        const M: usize,
        const W: usize,
        const H: usize,
        const Z: usize,
        const C: usize,
        const P: usize,
        const L: usize,
    > Controller<T, M, W, H, Z, C, P, L>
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
    /// static mut CONTROLLER: PaperController<f32, 2, 1> = PaperController::unconfigured();
    /// ```
    pub const fn unconfigured() -> Self {
        Self {
            config: ControllerConfig::zeroed(),
            candidates: CandidatePool::zeroed(),
            selector: ModelSelector::zeroed(),
            smpc: Smpc::zeroed(),
            path: Path::empty(),
            previous: None,
            estimates: [Estimate::ZERO; M],
            references: [const { [const { NigPrior::zeroed() }; 2] }; M],
            last_log_likelihoods: [[T::ZERO; M]; 2],
            commands: CommandLog::new(),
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
        self.configure_with(config, path, |slots| put_candidates(slots, candidates))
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

    /// [`Controller::configure_from_file`] from the file's bytes and the
    /// path's waypoints, streamed ([`ModelFile::decode_candidates_into`],
    /// [`Path::rebuild`]): neither a decoded file nor a path passes through
    /// the stack (a microcontroller's boot). `config` makes the
    /// configuration from the file's command limits (as
    /// [`crate::node::preset::config_for`] does). On error nothing changes.
    pub fn configure_from_model_bytes(
        &mut self,
        config: impl FnOnce([Interval<T>; 2]) -> ControllerConfig<T, M>,
        bytes: &[u8],
        waypoints: &[[T; 2]],
    ) -> Result<(), ControllerError> {
        let config = config(ModelFile::<T>::check(bytes).map_err(|_| UNDECODABLE)?);
        let selector = self.checked(&config)?;
        if !((M == 1 || M == 2) && L >= 1) {
            return Err(FILE_DOES_NOT_FIT);
        }
        self.path
            .rebuild(waypoints)
            .map_err(|_| ControllerError::InvalidConfig("the path does not build"))?;
        // Checked whole above: this fills every slot.
        load_candidate_bytes(bytes, &mut self.candidates)?;
        self.start_configured(config, selector)
    }

    /// The body of the two `configure`s: `fill` puts the candidates in
    /// (all or, on error, nothing) once everything else is checked.
    fn configure_with(
        &mut self,
        config: ControllerConfig<T, M>,
        path: Path<T, P>,
        fill: impl FnOnce(&mut CandidatePool<T, M, L>) -> Result<(), ControllerError>,
    ) -> Result<(), ControllerError> {
        let selector = self.checked(&config)?;
        fill(&mut self.candidates)?;
        self.path = path;
        self.start_configured(config, selector)
    }

    /// The configuration's checks, and its selector.
    fn checked(
        &self,
        config: &ControllerConfig<T, M>,
    ) -> Result<ModelSelector<T, M, W>, ControllerError> {
        config.validate()?;
        config.smpc.validate().map_err(ControllerError::Smpc)?;
        ModelSelector::new(config.selection).map_err(|_| ControllerError::Selection)
    }

    /// The rest of a configuration once the candidates and the path are in.
    fn start_configured(
        &mut self,
        config: ControllerConfig<T, M>,
        selector: ModelSelector<T, M, W>,
    ) -> Result<(), ControllerError> {
        anchor(&mut self.candidates, config.anchor_strength);
        self.smpc
            .set_config(config.smpc)
            .map_err(ControllerError::Smpc)?;
        self.config = config;
        self.selector = selector;
        self.keep_references();
        self.previous = None;
        self.commands = CommandLog::new();
        self.last_measured = None;
        self.repeats = 0;
        self.previous_rate = [T::ZERO; 2];
        self.progress = T::ZERO;
        self.finished = false;
        self.configured = true;
        Ok(())
    }

    /// Keeps the candidates' online models as loaded, the selection's
    /// reference.
    fn keep_references(&mut self) {
        for (r, c) in self.references.iter_mut().zip(self.candidates.refs()) {
            for (r, online) in r.iter_mut().zip(c.online.iter()) {
                *r = online.posterior();
            }
        }
    }

    /// `false` for an [`unconfigured`](Controller::unconfigured) controller
    /// until [`configure`](Controller::configure) succeeds.
    pub fn is_configured(&self) -> bool {
        self.configured
    }

    /// The step of an unconfigured controller: a zero command, reported.
    fn not_configured(&self) -> StepReport<T> {
        let mut report =
            StepReport::start(MeasurementStatus::NotFinite, self.active(), self.progress);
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
        self.commands.check_limits(&config.command_limits)?;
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
        self.set_models_with(command_limits, |slots| put_candidates(slots, candidates))
    }

    /// [`Controller::set_models`] with a model file's candidates and
    /// command limits, written in place (see
    /// [`Controller::configure_from_file`]); what a model upload does.
    pub fn load_models(&mut self, file: &ModelFile<T>) -> Result<(), ControllerError> {
        self.set_models_with(file.command_limits(), |slots| load_candidates(file, slots))
    }

    /// [`Controller::load_models`] from the file's bytes, streamed into
    /// the candidates (see [`Controller::configure_from_model_bytes`]).
    pub fn load_models_from_bytes(&mut self, bytes: &[u8]) -> Result<(), ControllerError> {
        let limits = ModelFile::<T>::check(bytes).map_err(|_| UNDECODABLE)?;
        self.set_models_with(limits, |slots| load_candidate_bytes(bytes, slots))
    }

    fn set_models_with(
        &mut self,
        command_limits: [Interval<T>; 2],
        fill: impl FnOnce(&mut CandidatePool<T, M, L>) -> Result<(), ControllerError>,
    ) -> Result<(), ControllerError> {
        let mut config = self.config;
        config.command_limits = command_limits;
        config.validate()?;
        self.commands.check_limits(&config.command_limits)?;
        let selector =
            ModelSelector::new(config.selection).map_err(|_| ControllerError::Selection)?;
        fill(&mut self.candidates)?;
        anchor(&mut self.candidates, config.anchor_strength);
        self.selector = selector;
        self.keep_references();
        self.config = config;
        self.previous = None;
        self.smpc.reset();
        Ok(())
    }

    /// Turns the online learning of every candidate on or off.
    pub fn set_adaptation(&mut self, adapt: bool) {
        self.candidates.set_adaptation(adapt);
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

    /// [`Controller::set_path_through`] with waypoints read as they are
    /// needed ([`Path::rebuild_from`]: a path upload's bytes).
    pub fn set_path_from(
        &mut self,
        waypoints: impl ExactSizeIterator<Item = [T; 2]> + Clone,
    ) -> Result<(), PathError> {
        self.path.rebuild_from(waypoints)?;
        self.restart();
        Ok(())
    }

    /// Readies a start after a stop, a hold or a watchdog's stop: the plan
    /// (and its age), the selection's window and the transition the online
    /// models would learn next are forgotten, so that nothing is learned
    /// across the pause, and the jerk term starts from rest, where the stop
    /// left the robot; the online models, the posterior, the active
    /// candidate and the path progress are kept.
    pub fn resume(&mut self) {
        self.previous = None;
        self.previous_rate = [T::ZERO; 2];
        self.smpc.reset();
        self.selector.clear_window();
    }

    /// Starts the path again from its beginning.
    pub fn restart(&mut self) {
        self.progress = T::ZERO;
        self.finished = false;
        self.smpc.reset();
    }

    /// One sample of the controlled stop, whatever the plan: the last
    /// command ramps towards zero at `stop_rate` (for a stop or hold the
    /// operator asked for, or a watchdog). Nothing is learned while stopped:
    /// a standing robot's transitions show nothing of how it drives, and
    /// forgetting over them would wash out what the last lap taught, so the
    /// online models, their velocity estimates and the selection stay as
    /// they are, and the first [`Controller::step`] after the stop learns
    /// nothing across it. `measured` still counts for the frozen-sensor
    /// test; the plan is aged, and a later [`Controller::step`] plans
    /// afresh.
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
        let mut report = StepReport::start(status, self.active(), self.progress);
        self.smpc.reset();
        self.stop(usable, &mut report);
        self.previous = None;
        report
    }

    /// The candidates, with their current online models (views of the
    /// pool: [`CandidateRef::to_model`] copies one out).
    pub fn candidates(&self) -> [CandidateRef<'_, T>; M] {
        self.candidates.refs()
    }

    /// Candidate `i`, with its current online models.
    pub fn candidate(&self, i: usize) -> Option<CandidateRef<'_, T>> {
        self.candidates.get(i)
    }

    /// Index of the active candidate.
    pub fn active(&self) -> usize {
        self.selector.active()
    }

    /// The model selector (posterior probabilities).
    pub fn selector(&self) -> &ModelSelector<T, M, W> {
        &self.selector
    }

    /// The last transition's one-step log predictive density under each
    /// candidate: `[adapting, reference]` (see [`Evidence`]); what the
    /// selection weighed follows from its configuration.
    pub fn last_log_likelihoods(&self) -> &[[T; M]; 2] {
        &self.last_log_likelihoods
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
        let status = self.freshness(measured);
        let mut report = StepReport::start(status, self.active(), self.progress);
        if !report.measurement.is_valid() {
            self.measurement_missing(&mut report);
            return report;
        }
        let assume_rest = self.learn_and_select(measured, &mut report);
        self.follow_path(measured, &mut report);
        if self.finished {
            report.mode = StepMode::Finished;
            self.stop(Some(measured), &mut report);
            return report;
        }
        self.plan_and_command(measured, assume_rest, on_qp, &mut report);
        report
    }

    /// No usable measurement: nothing is learned across the gap, and the
    /// aged plan or the stop gives the command.
    fn measurement_missing(&mut self, report: &mut StepReport<T>) {
        report.smpc_error = Some(SmpcError::InvalidInput);
        self.previous = None;
        self.smpc.skip_sample();
        self.fallback(None, report);
    }

    /// Steps 1–2: learn the last transition, then select. Returns whether
    /// the SMPC is to assume rest ([`SwitchHandover::AssumeRest`] after a
    /// switch).
    fn learn_and_select(&mut self, measured: &State<T>, report: &mut StepReport<T>) -> bool {
        let mut assume_rest = false;
        if let Some(prev) = self.previous {
            let config = &self.config;
            let settings = LearnSettings {
                dt: config.smpc.dt,
                innovation_clip: config.innovation_clip,
                estimate_gain: config.estimate_gain,
                outlier_gate: config.outlier_gate,
                velocity_std: [config.measurement_std[3], config.measurement_std[4]],
            };
            let transition = learning::learn(
                &mut self.candidates,
                &mut self.estimates,
                &prev,
                measured,
                &settings,
            );
            report.log_likelihood = transition.log_likelihood[self.selector.active()];
            let reference = self.reference_log_likelihoods(&transition);
            self.last_log_likelihoods = [transition.log_likelihood, reference];
            let evidence = match self.config.selection.evidence {
                Evidence::Adapting => transition.log_likelihood,
                Evidence::Reference => reference,
                Evidence::Both => {
                    core::array::from_fn(|j| transition.log_likelihood[j] + reference[j])
                }
            };
            if let Some(sw) = self.selector.observe(&evidence) {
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
            // the (now active) online model explains it.
            let active = self.selector.active();
            self.previous_rate = learning::explained_rate(
                &self.candidates.view(active),
                &transition.regressors[active],
                &transition.rate,
            );
        } else {
            // Nothing to learn across a gap or from the first sample: the
            // estimates start afresh here.
            self.estimates = [Estimate::at(&measured.twist); M];
        }
        report.active = self.selector.active();
        assume_rest
    }

    /// The transition's log predictive density under each candidate's
    /// reference models, at the measured state as eq. 17 scores.
    fn reference_log_likelihoods(&self, transition: &learning::Transition<T, M>) -> [T; M] {
        core::array::from_fn(|j| {
            let (Some(models), Some(phis)) = (
                self.references.get(j),
                transition.measured_regressors.get(j),
            ) else {
                return T::ZERO;
            };
            models
                .iter()
                .zip(phis.iter())
                .zip(transition.rate.iter())
                .fold(T::ZERO, |acc, ((m, phi), &y)| {
                    acc + m.log_predictive(phi, y)
                })
        })
    }

    /// The progress along the path, and whether its end is reached (and the
    /// robot slow enough there to finish).
    fn follow_path(&mut self, measured: &State<T>, report: &mut StepReport<T>) {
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
    }

    /// Steps 3–5: the SMPC over the active model's features, from where the
    /// commands already on their way leave the robot when this one takes
    /// effect, and its first step as the command (the fallback when it
    /// fails).
    fn plan_and_command(
        &mut self,
        measured: &State<T>,
        assume_rest: bool,
        on_qp: impl FnMut(&DenseQp<T, Z, C>),
        report: &mut StepReport<T>,
    ) {
        let cand = self.candidates.view(self.selector.active());
        let measured_only = (
            *measured,
            self.previous_rate,
            self.config.measurement_covariance(),
        );
        let pending = self.commands.pending(self.config.command_latency);
        let (start, mut start_rate, start_covariance) =
            latency::through_latency(&cand, self.config.smpc.dt, pending, measured_only);
        if assume_rest {
            start_rate = [T::ZERO; 2];
        }
        let last = self
            .commands
            .last_or(Some(measured), &self.config.command_limits);
        let windows = CommandWindows::new(&cand.features, &self.config, last);
        let (feature_bounds, stage_bounds) =
            windows.for_smpc(self.config.feature_bounds, &start.twist);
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
                self.command_from_plan(Some(measured), &start.twist, 0, report);
            }
            Err(e) => {
                report.smpc_error = Some(e);
                self.fallback(Some(measured), report);
            }
        }
    }

    /// [`SwitchHandover::Carry`] from candidate `from` to `to`: the plan
    /// in the new candidate's features, with the same predicted rates
    /// under both candidates' current online models.
    fn carry_plan(&mut self, from: usize, to: usize) {
        let linear = |j: usize| self.candidates.get(j).map(|c| learning::channel_models(&c));
        match (linear(from), linear(to)) {
            (Some(old), Some(new)) => {
                // On failure the plan is forgotten (as by `reset`); the
                // jerk term still starts from the carried rate.
                let _ = self.smpc.carry_plan(old, new);
            }
            _ => self.smpc.reset(),
        }
    }

    /// Whether `measured` is usable: finite and not frozen.
    fn freshness(&mut self, measured: &State<T>) -> MeasurementStatus {
        let stale_after = self.config.stale_after;
        fallback::freshness(
            measured,
            &mut self.last_measured,
            &mut self.repeats,
            stale_after,
        )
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
        let cand = self.candidates.view(self.selector.active());
        let limits = &self.config.command_limits;
        let cmd = command::invert(plan, index, &cand.features, xi, limits, report);
        self.apply(measured, cmd, report);
    }

    /// The step of the previous plan that belongs to now, while the plan
    /// reaches the present (the SMPC has aged it already), then a controlled
    /// stop. `measured` is `None` when the measurement is missing.
    fn fallback(&mut self, measured: Option<&State<T>>, report: &mut StepReport<T>) {
        let age = self.smpc.plan_age();
        let latency = self.config.command_latency;
        match fallback::fallback_velocity(self.smpc.plan(), age, measured, latency) {
            Some(xi) => {
                report.mode = StepMode::Fallback(age);
                self.command_from_plan(measured, &xi, usize::from(age), report);
            }
            None => {
                report.mode = StepMode::Stopping;
                self.stop(measured, report);
            }
        }
    }

    /// Ramps the last command towards zero at `stop_rate`.
    fn stop(&mut self, measured: Option<&State<T>>, report: &mut StepReport<T>) {
        let cmd = fallback::stop_ramp(
            self.commands.last(),
            &self.config.stop_rate,
            self.config.smpc.dt,
        );
        self.apply(measured, cmd, report);
    }

    /// Sends `cmd`, limited ([`CommandLog::limit`]). The transition from a
    /// usable measurement is remembered for learning.
    fn apply(&mut self, measured: Option<&State<T>>, cmd: [T; 2], report: &mut StepReport<T>) {
        let out = self.commands.limit(measured, cmd, &self.config);
        report.command = Command {
            v: out[0],
            omega: out[1],
        };
        // The command that acts over the coming interval.
        let acting = self.commands.send(out, self.config.command_latency);
        self.previous = measured.map(|m| Previous {
            twist: m.twist,
            command: acting,
        });
    }
}

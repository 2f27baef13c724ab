//! One sample's solve, and the controller's construction and configuration.
//! A sample runs the re-linearisation passes: each condenses a QP about the
//! guess, solves it and backtracks on the true cost before moving the guess.
//! The passes after the first keep the first pass's Hessian and refresh it
//! only when their QP does not settle within [`KEPT_HESSIAN_ITERATIONS`],
//! or within the work of the first pass's setup, past which a fresh
//! solve would have cost no more.
//! A work budget, where the configuration gives one, can end the sample
//! early (the module docs of [`crate::smpc`]).

use super::bounds::BoundsCall;
use super::config::{SmpcConfig, SmpcError};
use super::interface::{input_is_finite, SmpcInput};
use super::workspace::{Rollout, Smpc};
use crate::chance::StdTightening;
use crate::dynamics::{ChannelLinear, Unicycle};
use crate::path::Path;
use crate::qp::{Activity, DenseQp, QpSettings, QpStatus};
use crate::Scalar;

/// How one sample's optimisation went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmpcInfo<T> {
    /// Status of the last QP solved.
    pub qp_status: QpStatus,
    /// QP iterations over all passes.
    pub qp_iterations: u32,
    /// Passes whose QP was solved.
    pub passes: u8,
    /// Passes whose step the line search accepted.
    pub accepted: u8,
    /// Bit `k` set: pass `k`'s QP found its warm-started working set (the
    /// last sample's, shifted, for pass 0; the pass before's after it)
    /// already optimal, one active-set iteration per proximal round.
    /// Passes from the ninth (index 8) on are not recorded.
    pub warm_start_held: u8,
    /// Later passes whose QP did not settle within
    /// [`KEPT_HESSIAN_ITERATIONS`] on the sample's kept Hessian and was
    /// solved again on a fresh one.
    pub hessian_refreshes: u8,
    /// The work of the sample's QPs, in the units
    /// [`SmpcConfig::work_budget`] counts.
    pub qp_work: u32,
    /// The sample's work budget ran out: the QP then solving stopped at
    /// its dual iterate, clamped into the feature bounds, and no pass
    /// followed it.
    pub budget_spent: bool,
    /// True cost (merit) of the warm start.
    pub merit_initial: T,
    /// True cost (merit) of the returned plan, under the uncertainty
    /// propagated along it. Each accepted step lowered the cost under the
    /// uncertainty of its pass; since the tightening then moves with the
    /// plan, this may differ from `merit_initial` either way.
    pub merit_final: T,
    /// Largest predicted violation of a tightened constraint along the plan.
    pub max_violation: T,
}

/// Active-set iterations a later pass's QP gets with the first pass's
/// Hessian before the pass re-linearises the Hessian as well. Most such
/// solves need one to three; where the first pass's guess was poor they
/// can take up to 180, which the cap turns into one fresh solve. That solve
/// is warm started from what the capped one was warm started with, so the
/// capped solve's own work is thrown away and a short cap wastes least
/// (docs/DECISIONS.md has the measurements).
pub const KEPT_HESSIAN_ITERATIONS: u16 = 4;

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    /// A controller with the given configuration (validated) and no plan.
    pub fn new(config: SmpcConfig<T>) -> Result<Self, SmpcError> {
        let mut smpc = Self::zeroed();
        smpc.set_config(config)?;
        Ok(smpc)
    }

    /// The configuration.
    pub fn config(&self) -> &SmpcConfig<T> {
        &self.config
    }

    /// Replaces the configuration (validated; on error nothing changes)
    /// and forgets the plan, which the old weights and limits made.
    pub fn set_config(&mut self, config: SmpcConfig<T>) -> Result<(), SmpcError> {
        config.validate()?;
        self.config = config;
        self.tightening = StdTightening::new(config.limits.epsilon);
        self.gaussian_tightening = self.tightening.at(T::MAX).unwrap_or(T::ZERO);
        // The speed and turn-rate rows, exact in the features: where the
        // guess's speed runs below its floor along a stretch of stages
        // (the stop at a course's end), they enter together.
        self.qp.set_bulk_rows(H..3 * H);
        self.reset();
        // No uncertainty from the old configuration's last solve (what
        // `Smpc::true_cost` tightens with before the next one).
        self.sigma = [[T::ZERO; H]; 3];
        self.variance = [[T::ZERO; H]; 2];
        self.quantile = T::ZERO;
        Ok(())
    }

    /// Solves one sample: re-linearises `relinearisations` times about the
    /// shifted previous plan (or a plan holding the current velocities) and
    /// returns how it went; the plan is then in [`Smpc::plan`].
    ///
    /// A pass counts only if its QP is solved: `Optimal`, or stopped at the
    /// iteration cap with an iterate that meets every hard constraint (the
    /// feature bounds) within the QP's primal tolerance. If the first pass
    /// fails, the sample fails ([`SmpcError::Solver`]) and the previous
    /// plan is kept, one sample older; a later pass's failure keeps the
    /// plan of the passes before it.
    pub fn solve<const P: usize>(
        &mut self,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
    ) -> Result<SmpcInfo<T>, SmpcError> {
        self.solve_observed(path, input, |_| {})
    }

    /// [`Smpc::solve`], showing each QP to `on_qp` just before it is solved
    /// (data and warm start loaded): one per pass, and a second for a pass
    /// whose QP on the kept Hessian was capped and is solved again on a
    /// fresh one (see the module docs). How the benchmark records the
    /// SMPC's own QPs. Costs nothing when the closure does nothing.
    pub fn solve_observed<const P: usize>(
        &mut self,
        path: &Path<T, P>,
        input: &SmpcInput<'_, T>,
        mut on_qp: impl FnMut(&DenseQp<T, Z, C>),
    ) -> Result<SmpcInfo<T>, SmpcError> {
        if !input_is_finite(input) {
            self.skip_sample();
            return Err(SmpcError::InvalidInput);
        }
        let dt = self.config.dt;
        let w = [input.channels[0].weights(), input.channels[1].weights()];
        let model = Unicycle {
            dt,
            channels: [
                ChannelLinear::from_weights(w[0]),
                ChannelLinear::from_weights(w[1]),
            ],
        };
        self.quantile = self.quantile_for(input);
        self.build_fixed(&model);
        self.initial_guess(&model, input);

        let mut info = SmpcInfo {
            qp_status: QpStatus::Optimal,
            qp_iterations: 0,
            passes: 0,
            accepted: 0,
            warm_start_held: 0,
            hessian_refreshes: 0,
            qp_work: 0,
            budget_spent: false,
            merit_initial: T::ZERO,
            merit_final: T::ZERO,
            max_violation: T::ZERO,
        };
        let mut merit = T::ZERO;
        let mut budget = Budget {
            left: self.config.work_budget,
            setup: 0,
        };
        // Whether the last evaluation of the bounds moved the guess.
        let mut clamped = false;
        // The work of pass 0's QP before its first iteration (its
        // factorisation and rebuild): what a kept-Hessian solve may spend.
        let mut first_setup = u32::MAX;
        for pass in 0..self.config.relinearisations {
            // The guess rollout is current: either fresh (pass 0) or the
            // accepted candidate of the previous pass.
            if pass == 0 {
                let z = self.z;
                let mut r = Rollout::default();
                self.rollout(&model, path, input, &z, &mut r);
                self.guess = r;
                clamped = self.update_bounds(&model, path, input, BoundsCall::First);
                self.propagate_uncertainty(&model, input);
                merit = self.merit(&self.guess, input);
                info.merit_initial = merit;
            }
            // The Hessian is the first pass's, kept (with its factor) by
            // the passes after it: see the module docs.
            let first = pass == 0;
            // Once a pass of this sample needed a fresh Hessian, its guess is
            // moving too far for a kept one: the passes after it take a
            // fresh one at once rather than spend the cap first.
            let fresh = first || info.hessian_refreshes > 0;
            if fresh && !first {
                self.fixed_hessian();
            }
            self.build_qp(&model, input, fresh);
            on_qp(&self.qp);
            let qi = if fresh {
                let qi = self.qp.solve(&budget.settings(&self.config.qp));
                budget.spend(&mut info, &self.qp);
                if first {
                    first_setup = self.qp.setup_work();
                }
                qi
            } else {
                let settings = self.config.qp;
                let within = budget.settings(&settings);
                let capped = QpSettings {
                    max_iterations: settings.max_iterations.min(KEPT_HESSIAN_ITERATIONS),
                    // Past the first pass's setup, a fresh solve would have
                    // cost no more.
                    max_work: within.max_work.min(first_setup),
                    ..within
                };
                let kept = self.qp.solve_same_hessian(&capped);
                budget.spend(&mut info, &self.qp);
                let capped_out = kept.status == QpStatus::IterationLimit
                    && settings.max_iterations > capped.max_iterations;
                if capped_out && !budget.affords_another() {
                    // No fresh solve fits: the capped one's iterate, judged
                    // as a spent budget's is.
                    info.budget_spent = true;
                    kept
                } else if capped_out {
                    // The first pass's curvature is too far from this
                    // one's: re-linearise the Hessian too.
                    info.qp_iterations += u32::from(kept.iterations);
                    info.hessian_refreshes += 1;
                    self.fixed_hessian();
                    self.build_qp(&model, input, true);
                    // What the capped solve added answered the kept
                    // Hessian, and its lateral rows are re-linearised now:
                    // neither is a guess for the fresh Hessian's solution.
                    // The bounds and the speed and turn-rate rows (exact in
                    // the features) it was warm started with and kept are.
                    self.qp.drop_last_entries();
                    self.qp
                        .working_set_mut()
                        .rows
                        .iter_mut()
                        .take(H)
                        .for_each(|a| *a = Activity::Inactive);
                    on_qp(&self.qp);
                    let qi = self.qp.solve(&budget.settings(&settings));
                    budget.spend(&mut info, &self.qp);
                    qi
                } else {
                    kept
                }
            };
            info.budget_spent |= budget.left == 0;
            info.qp_status = qi.status;
            info.qp_iterations += u32::from(qi.iterations);
            if qi.status == QpStatus::Optimal && qi.iterations == qi.proximal_rounds && pass < 8 {
                info.warm_start_held |= 1 << pass;
            }
            let usable = match qi.status {
                QpStatus::Optimal => self.qp.solution().iter().all(|x| x.finite()),
                // The dual iterate is primal feasible only by chance.
                QpStatus::IterationLimit => {
                    if info.budget_spent {
                        // Stopped by the budget, not by the iteration cap:
                        // the line search judges the iterate, inside the
                        // bounds.
                        self.qp.clamp_to_bounds();
                    }
                    self.qp.hard_violation() <= self.config.qp.primal_tolerance
                }
                QpStatus::Infeasible | QpStatus::NumericalFailure => false,
            };
            if !usable {
                if pass == 0 {
                    // Nothing of this sample is usable: keep the old plan,
                    // aged, and let the caller fall back on it.
                    self.skip_sample();
                    return Err(SmpcError::Solver(qi.status));
                }
                break;
            }
            info.passes += 1;
            // Backtracking on the true cost: plain Gauss–Newton steps can
            // overshoot where the kinematics bend.
            let mut t = T::ONE;
            let mut accepted = false;
            for _ in 0..4 {
                // The trial in the QP's dead working-set columns, not on
                // the stack.
                let (step, trial) = self.qp.solution_and_vector_scratch();
                for k in 0..Z {
                    trial[k] = self.z[k] + t * step[k];
                }
                let trial = self.qp.vector_scratch();
                let mut cand = Rollout::default();
                self.rollout(&model, path, input, trial, &mut cand);
                let m = self.merit(&cand, input);
                if m <= merit {
                    for (z, &x) in self.z.iter_mut().zip(trial.iter()) {
                        *z = x;
                    }
                    self.guess = cand;
                    merit = m;
                    accepted = true;
                    break;
                }
                t *= T::of(0.5);
            }
            if !accepted {
                break;
            }
            info.accepted += 1;
            // A spent budget makes this pass the sample's last, and so does
            // one that would not pay for another QP: the bounds are then
            // evaluated as for the last pass, which no QP follows.
            if pass + 1 < self.config.relinearisations && !budget.affords_another() {
                info.budget_spent = true;
            }
            let last = pass + 1 == self.config.relinearisations || info.budget_spent;
            let call = if last && !clamped {
                BoundsCall::Last { t }
            } else {
                BoundsCall::Again
            };
            clamped = self.update_bounds(&model, path, input, call);
            self.propagate_uncertainty(&model, input);
            // The tightening moved with the plan: the next pass's trials are
            // compared with the accepted plan's cost under the same
            // uncertainty, not the one it was accepted under.
            merit = self.merit(&self.guess, input);
            if info.budget_spent {
                break;
            }
        }
        info.merit_final = merit;
        info.max_violation = self.max_violation(&self.guess);
        self.store_plan();
        Ok(info)
    }
}

/// What a sample's work budget leaves, and the costliest setup of a QP
/// it has paid for: another QP starts only where what is left would pay
/// for such a setup twice, once for itself and once for iterations. A
/// QP's factorisation and warm-start rebuild come before its first check
/// of the cap (a saturated plan's rebuild of 58 members is about 1.4 M
/// units), so one started on the budget's last units would pass it by all
/// of that and bring nothing back.
struct Budget {
    left: u32,
    setup: u32,
}

impl Budget {
    /// The QP settings with the work cap lowered to what is left.
    fn settings<T: Scalar>(&self, settings: &QpSettings<T>) -> QpSettings<T> {
        QpSettings {
            max_work: settings.max_work.min(self.left),
            ..*settings
        }
    }

    /// Books the work of the QP just solved.
    fn spend<T, const N: usize, const M: usize>(
        &mut self,
        info: &mut SmpcInfo<T>,
        qp: &DenseQp<T, N, M>,
    ) where
        T: Scalar,
    {
        info.qp_work = info.qp_work.saturating_add(qp.work());
        self.left = self.left.saturating_sub(qp.work());
        self.setup = self.setup.max(qp.setup_work());
    }

    /// Whether what is left pays for another QP's setup and as much again.
    fn affords_another(&self) -> bool {
        self.left > 0 && self.left / 2 >= self.setup
    }
}

//! The dual active-set loop: on the current working set, step the
//! multipliers towards the subproblem's `λ*` and drop the member that blocks
//! the step; at a stationary point, add the most violated constraint, or
//! stop when there is none.

use super::degenerate::SwapMemory;
use super::settings::QpSettings;
use super::types::{Activity, Entering, Side, Stop};
use super::working_set::{Exit, Push};
use super::workspace::DenseQp;
use crate::scalar::{fmax, Scalar};

/// How often the active-set loop lets set-aside constraints compete again
/// when one of them is found violated at a stationary point.
const MAX_READMISSIONS: u8 = 2;

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// The active-set iterations from the current working set and
    /// multipliers.
    pub(super) fn active_set(&mut self, settings: &QpSettings<T>, iterations: &mut u16) -> Stop {
        let mut entering: Option<Entering<T>> = None;
        let mut last_swap: SwapMemory = None;
        let mut fresh = true;
        let mut readmissions = 0u8;
        let dual_tol = settings.dual_tolerance;
        // Until the first constraint enters, every multiplier is still the
        // zero the warm start gave it: see the bulk removal below.
        let k0 = self.members();
        let mut warm_phase = k0 > 0 && self.lam.iter().take(k0).all(|&l| l == T::ZERO);
        loop {
            if *iterations >= settings.max_iterations {
                // The multipliers are feasible, so x is a meaningful iterate.
                self.primal_from_dual();
                return Stop::Limit;
            }
            *iterations += 1;
            if let Some(mut enter) = entering.take() {
                match self.push(enter.id, enter.side, enter.lam, settings.pivot_tolerance) {
                    // Only a swap straight back counts as one; anything else
                    // in between clears the memory.
                    Push::Added if fresh => last_swap = None,
                    Push::Added => {}
                    Push::Dependent => match self.null_step(
                        &mut enter,
                        settings.infeasibility_tolerance,
                        settings.dual_tolerance,
                        &mut last_swap,
                        settings.primal_tolerance,
                    ) {
                        Ok(true) => {
                            entering = Some(enter);
                            fresh = false;
                            continue;
                        }
                        Ok(false) => continue,
                        Err(stop) => {
                            self.primal_from_dual();
                            return stop;
                        }
                    },
                }
            }
            // λ* of the equality-constrained dual subproblem on W.
            let k = self.members();
            self.subproblem_multipliers(settings);
            if warm_phase && self.drop_rejected_guesses(dual_tol) {
                // A step of length zero, as the ratio test below would take
                // once per member: the multipliers stay zero, hence feasible.
                last_swap = None;
                continue;
            }
            // Longest step towards λ* that keeps every multiplier in its box.
            let mut t_best = T::ONE;
            let mut blocker: Option<(usize, Exit)> = None;
            for i in 0..k {
                let ls = self.lam_star[i];
                if !ls.finite() {
                    self.primal_from_dual();
                    return Stop::Failure;
                }
                if self.w_side[i] == Side::Equal {
                    continue;
                }
                let l = self.lam[i];
                let rho = self.price(self.w_id[i]);
                if ls < -dual_tol {
                    let t = l / (l - ls);
                    if t < t_best {
                        t_best = t;
                        blocker = Some((i, Exit::Inactive));
                    }
                } else if rho > T::ZERO && ls > rho + dual_tol {
                    let t = (rho - l) / (ls - l);
                    if t < t_best {
                        t_best = t;
                        blocker = Some((i, Exit::Penalised));
                    }
                }
            }
            // `p < k ≤ N`: the filter only shows the optimiser so.
            match blocker.filter(|&(p, _)| p < N) {
                Some((p, exit)) => {
                    let t = fmax(t_best, T::ZERO);
                    for i in 0..k {
                        let l = self.lam[i];
                        self.lam[i] = l + t * (self.lam_star[i] - l);
                    }
                    if exit == Exit::Inactive {
                        self.lam[p] = T::ZERO;
                    }
                    self.remove(p, exit);
                    last_swap = None;
                }
                None => {
                    self.lam.as_mut_slice()[..k].copy_from_slice(&self.lam_star.as_slice()[..k]);
                    self.primal_from_dual();
                    if !self.x.iter().take(self.n).all(|v| v.finite()) {
                        return Stop::Failure;
                    }
                    let mut next = self.most_violated(settings.primal_tolerance);
                    if next.is_none() {
                        let stop = self.check_skipped(settings.infeasibility_tolerance);
                        if matches!(stop, Stop::SetAsideViolated) && readmissions < MAX_READMISSIONS
                        {
                            // A constraint set aside as rounding noise is
                            // violated at this stationary point after all
                            // (in proximal rounds `x` moves on after it was
                            // set aside): let every set-aside constraint
                            // compete again before giving up.
                            readmissions += 1;
                            self.clear_set_aside();
                            next = self.most_violated(settings.primal_tolerance);
                        }
                        if next.is_none() {
                            return stop;
                        }
                    }
                    match next {
                        None => return Stop::Failure,
                        Some(enter) => {
                            if enter.dir < T::ZERO {
                                // Leaves the penalised set before entering W.
                                self.set_activity(enter.id, Activity::Inactive);
                                self.refresh_linear_term();
                            }
                            self.count_entry(enter.id);
                            entering = Some(enter);
                            fresh = true;
                            warm_phase = false;
                        }
                    }
                }
            }
        }
    }

    /// While every multiplier is zero (a warm start before its first
    /// entering constraint), removes at once every member whose `λ*` is
    /// below `-dual_tol`: the ratio test would block at `t = 0` on each of
    /// them and remove them one iteration at a time, each solving the
    /// subproblem again. A wrong warm start (a sample whose plan changed its
    /// mind) then costs one iteration instead of one per wrong guess.
    /// `true` if any was removed.
    fn drop_rejected_guesses(&mut self, dual_tol: T) -> bool {
        let mut dropped = false;
        for i in (0..self.members()).rev() {
            if self.w_side[i] != Side::Equal && self.lam_star[i] < -dual_tol {
                self.remove(i, Exit::Inactive);
                dropped = true;
            }
        }
        dropped
    }
}

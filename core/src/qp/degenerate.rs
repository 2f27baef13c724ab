//! Degenerate vertices: the dual step along the null direction when an
//! entering constraint depends on the working set (a Harris two-pass ratio
//! test), and the constraints set aside as rounding noise for the rest of
//! the solve, checked once more at the end.

use super::types::{Activity, Entering, Side, Stop};
use super::working_set::{Exit, Push};
use super::workspace::{unbounded, DenseQp};
use crate::scalar::{fmax, fmin, Scalar};

/// The last null-step swap: (entered, removed) as (id, side).
pub(super) type SwapMemory = Option<((usize, Side), (usize, Side))>;

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// Dual step along the null direction when `enter` is dependent on the
    /// working set (`tmp2` holds `z`). Returns `Ok(true)` if `enter` is still
    /// waiting to enter, `Ok(false)` if it reached a bound itself.
    pub(super) fn null_step(
        &mut self,
        enter: &mut Entering<T>,
        infeasibility_tolerance: T,
        dual_tolerance: T,
        last_swap: &mut SwapMemory,
        primal_tolerance: T,
    ) -> Result<bool, Stop> {
        let k = self.members();
        // A barely violated constraint that depends on the working set and
        // keeps coming back sits on a degenerate vertex: acting on it only
        // trades one rounding error for another, and such trades can cycle
        // through any number of rows. "Barely" is ten times the primal
        // tolerance, and after six entries (a cycle) what the end accepts
        // of a set-aside constraint (`infeasibility_tolerance`): the hunt's
        // seed 7742219847195622137 cycled forever on a row violated by
        // 1.9e-9 that entered with a multiplier of 7e6 and left on the next
        // step. (Applied from the third entry, the wider threshold cost
        // f32 accuracy at the SMPC's sizes.)
        let entries = self.entries(enter.id);
        let barely = if entries >= 6 {
            infeasibility_tolerance.max(T::of(10.0) * primal_tolerance)
        } else {
            T::of(10.0) * primal_tolerance
        };
        if entries >= 3 && enter.viol <= barely {
            self.skip(enter);
            *last_swap = None;
            return Ok(false);
        }
        // Ratio test in two passes (Harris): the longest step that keeps
        // every multiplier within its box relaxed by the dual tolerance,
        // then, among the members that block within it, the one with the
        // steepest change, which keeps degenerate steps well conditioned.
        let mut t_relaxed = T::MAX;
        for i in 0..k {
            if self.w_side[i] == Side::Equal {
                continue;
            }
            let dl = -enter.dir * self.tmp2[i];
            let rho = self.price(self.w_id[i]);
            if dl < -T::EPSILON {
                t_relaxed = fmin(t_relaxed, (self.lam[i] + dual_tolerance) / -dl);
            } else if rho > T::ZERO && dl > T::EPSILON {
                t_relaxed = fmin(t_relaxed, (rho - self.lam[i] + dual_tolerance) / dl);
            }
        }
        let mut t_best = T::MAX;
        let mut steepest = T::ZERO;
        let mut blocker: Option<(usize, Exit)> = None;
        for i in 0..k {
            if self.w_side[i] == Side::Equal {
                continue;
            }
            let dl = -enter.dir * self.tmp2[i];
            let rho = self.price(self.w_id[i]);
            let (t, exit) = if dl < -T::EPSILON {
                (self.lam[i] / -dl, Exit::Inactive)
            } else if rho > T::ZERO && dl > T::EPSILON {
                ((rho - self.lam[i]) / dl, Exit::Penalised)
            } else {
                continue;
            };
            if t <= t_relaxed && dl.abs() > steepest {
                steepest = dl.abs();
                t_best = t;
                blocker = Some((i, exit));
            }
        }
        let rho_j = self.price(enter.id);
        // A hard constraint entering from zero has no limit of its own.
        let own_limit = if enter.dir < T::ZERO {
            Some(enter.lam)
        } else if rho_j > T::ZERO {
            Some(rho_j - enter.lam)
        } else {
            None
        };
        let own_blocks = matches!(own_limit, Some(l) if l <= t_best);
        if let (true, Some(l)) = (own_blocks, own_limit) {
            t_best = l;
        }
        // A violation that does not stand out from the rounding noise on the
        // terms the ray sums (about ε Σ |z_k| scale_k) proves nothing, and
        // a zero-length step on it is how degenerate vertices cycle, above
        // all in f32: such a constraint is left out for the rest of the
        // solve (`check_skipped` looks at it again at the end).
        let unblocked = blocker.is_none() && !own_blocks;
        // Swapping straight back what the previous null step swapped is a
        // pair of (nearly) parallel rows trading places on rounding noise.
        let swap_back = match (blocker, *last_swap) {
            (Some((i, _)), Some((entered, removed))) => {
                !own_blocks
                    && removed == (enter.id, enter.side)
                    && self.w_id.get(i).copied().zip(self.w_side.get(i).copied()) == Some(entered)
            }
            _ => false,
        };
        if swap_back {
            self.skip(enter);
            *last_swap = None;
            return Ok(false);
        }
        if unblocked || t_best <= T::EPSILON {
            let own_scale = self.scale_of(enter.id, enter.side);
            let mut terms = own_scale;
            for i in 0..k {
                terms += self.tmp2[i].abs() * self.scale_of(self.w_id[i], self.w_side[i]);
            }
            if enter.viol * own_scale <= infeasibility_tolerance * terms {
                self.skip(enter);
                return Ok(false);
            }
            if unblocked {
                // A ray proves infeasibility only if the row truly depends
                // on the working set. One that passed the dependence test
                // only by its threshold (squared residual `ε^(3/4)` of its
                // norm, far above rounding) enters as independent instead:
                // the hunt's seed 11090439122519501238, a feasible problem
                // with an `H` of eigenvalues down to 3e-6, was called
                // infeasible on such a row.
                let exact = T::of(64.0) * T::EPSILON;
                if self.dependence_residual > exact
                    && matches!(
                        self.push(enter.id, enter.side, enter.lam, T::ZERO),
                        Push::Added
                    )
                {
                    *last_swap = None;
                    return Ok(false);
                }
                return Err(Stop::Infeasible);
            }
        }
        let t = fmax(t_best, T::ZERO);
        if !t.finite() {
            return Err(Stop::Failure);
        }
        for i in 0..k {
            let dl = -enter.dir * self.tmp2[i];
            self.lam[i] += t * dl;
        }
        enter.lam += enter.dir * t;
        if own_blocks {
            *last_swap = None;
            if enter.dir > T::ZERO {
                // Reached its price: penalised from now on.
                let a = if enter.side == Side::Lower {
                    Activity::PenalisedLower
                } else {
                    Activity::PenalisedUpper
                };
                self.set_activity(enter.id, a);
                self.refresh_linear_term();
            } else {
                self.set_activity(enter.id, Activity::Inactive);
            }
            return Ok(false);
        }
        // `i < k ≤ N`: the filter only shows the optimiser so.
        if let Some((i, exit)) = blocker.filter(|&(i, _)| i < N) {
            if exit == Exit::Inactive {
                if let Some(l) = self.lam.get_mut(i) {
                    *l = T::ZERO;
                }
            }
            *last_swap = Some(((enter.id, enter.side), (self.w_id[i], self.w_side[i])));
            self.remove(i, exit);
        }
        Ok(true)
    }

    /// Leaves `enter` out for the rest of the solve (`check_skipped` looks at
    /// it again at the end).
    pub(super) fn skip(&mut self, enter: &Entering<T>) {
        self.set_aside = true;
        let skipped = if enter.id < N {
            self.skip_bounds.get_mut(enter.id)
        } else {
            self.skip_rows.get_mut(enter.id - N)
        };
        if let Some(s) = skipped {
            *s = true;
        }
        if enter.dir < T::ZERO {
            // Back to paying the price it paid before.
            let a = if enter.side == Side::Lower {
                Activity::PenalisedLower
            } else {
                Activity::PenalisedUpper
            };
            self.set_activity(enter.id, a);
            self.refresh_linear_term();
        }
    }

    /// Lets every set-aside constraint compete again.
    pub(super) fn clear_set_aside(&mut self) {
        self.skip_bounds = [false; N];
        self.skip_rows = [false; M];
        self.set_aside = false;
    }

    /// How often constraint `id` was picked to enter in this solve.
    fn entries(&self, id: usize) -> u8 {
        if id < N {
            self.entry_bounds[id]
        } else {
            self.entry_rows.get(id - N).copied().unwrap_or(0)
        }
    }

    pub(super) fn count_entry(&mut self, id: usize) {
        let c = if id < N {
            self.entry_bounds.get_mut(id)
        } else {
            self.entry_rows.get_mut(id - N)
        };
        if let Some(c) = c {
            *c = c.saturating_add(1);
        }
    }

    /// `Optimal` unless a constraint left out as noise ended up violated by
    /// more than the infeasibility tolerance.
    pub(super) fn check_skipped(&self, tol: T) -> Stop {
        for i in 0..self.dims().0 {
            if self.skip_bounds[i] {
                let (lo, hi, x) = (self.lb[i], self.ub[i], self.x[i]);
                let viol = fmax(lo - x, x - hi);
                if viol > tol * fmax(fmax(T::ONE, lo.abs()), hi.abs()) {
                    return Stop::SetAsideViolated;
                }
            }
        }
        for j in 0..self.dims().1 {
            if self.skip_rows[j] && self.soft[j] == T::ZERO {
                let r = self.ax[j];
                let mut viol = T::ZERO;
                if !unbounded(self.bl[j]) {
                    viol = fmax(viol, self.bl[j] - r);
                }
                if !unbounded(self.bu[j]) {
                    viol = fmax(viol, r - self.bu[j]);
                }
                if viol > tol * self.scale_row[j] {
                    return Stop::SetAsideViolated;
                }
            }
        }
        Stop::Optimal
    }
}

//! The dual active-set loop: on the current working set, step the
//! multipliers towards the subproblem's `λ*` and drop the member that blocks
//! the step; at a stationary point, add the most violated constraint (and
//! with it the bounds violated nearly as much), or stop when there is none;
//! an entry the subproblem contradicts takes the dependent step.

use super::degenerate::SwapMemory;
use super::linalg::{self, col};
use super::settings::QpSettings;
use super::types::{Activity, Entering, Side, Stop};
use super::working_set::{Exit, Push};
use super::workspace::{cost, unbounded, DenseQp};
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
        // The other violated bounds enter with the next constraint (see
        // `push_violated_bounds`), and until the first step is taken the
        // guesses among them that the subproblem rejects leave together.
        let mut bulk_next = false;
        let mut force_dependent = false;
        let mut bulk_primary: Option<Entering<T>> = None;
        loop {
            if *iterations >= settings.max_iterations || self.spent >= settings.max_work {
                // The multipliers are feasible, so x is a meaningful iterate.
                self.primal_from_dual();
                return Stop::Limit;
            }
            *iterations += 1;
            self.charge(cost::ITERATION, 1);
            let mut solved = false;
            let bulk = core::mem::take(&mut bulk_next);
            if let Some(mut enter) = entering.take() {
                // A contradicted entry comes back to take the dependent
                // step: a pivot tolerance of 1 makes every row test
                // dependent (its residual is at most its norm) and leaves
                // `z` for the step.
                let forced = core::mem::take(&mut force_dependent);
                let tol = if forced {
                    T::ONE
                } else {
                    settings.pivot_tolerance
                };
                let dependent = match self.push(enter.id, enter.side, enter.lam, tol) {
                    Push::Added => {
                        // Only a swap straight back counts as one; anything
                        // else in between clears the memory.
                        if fresh || bulk {
                            last_swap = None;
                        }
                        if bulk && self.push_violated_bounds(settings, enter.id, enter.viol) {
                            bulk_primary = Some(enter);
                            false
                        } else {
                            solved = true;
                            match self.entry_contradicted(&enter, settings, true) {
                                Contradiction::None => false,
                                Contradiction::Dependent => {
                                    force_dependent = true;
                                    entering = Some(enter);
                                    continue;
                                }
                                Contradiction::SetAside => {
                                    last_swap = None;
                                    continue;
                                }
                            }
                        }
                    }
                    Push::Dependent => {
                        if forced {
                            // Its residual is rounding: no proof that it is
                            // independent.
                            self.dependence_residual = T::ZERO;
                        }
                        true
                    }
                };
                if dependent {
                    match self.null_step(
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
                    }
                }
            }
            // λ* of the equality-constrained dual subproblem on W.
            let k = self.members();
            if !solved {
                self.subproblem_multipliers(settings);
            }
            if let Some(primary) = bulk_primary.take() {
                if self.drop_rejected(dual_tol, Some(primary.id)) {
                    bulk_primary = Some(primary);
                    last_swap = None;
                    continue;
                }
                // With every bound that came with it rejected, the entering
                // constraint is alone again, and its multiplier must move
                // the way its violation asks (see `entry_contradicted`).
                match self.entry_contradicted(&primary, settings, false) {
                    Contradiction::None => {}
                    Contradiction::Dependent => {
                        force_dependent = true;
                        entering = Some(primary);
                        continue;
                    }
                    Contradiction::SetAside => {
                        last_swap = None;
                        continue;
                    }
                }
            }
            if warm_phase && self.drop_rejected(dual_tol, None) {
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
                    if next.is_none() && self.polish_members(settings.primal_tolerance) {
                        // The polished `x` moved by rounding only, but that
                        // may be enough to show a constraint outside `W`.
                        next = self.most_violated(settings.primal_tolerance);
                    }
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
                            bulk_next = true;
                            entering = Some(enter);
                            fresh = true;
                            warm_phase = false;
                        }
                    }
                }
            }
        }
    }

    /// Removes at once every member whose multiplier is still zero and
    /// whose `λ*` is below `-dual_tol`, but `keep`: the ratio test would
    /// block at `t = 0` on each of them and remove them one iteration at a
    /// time, each solving the subproblem again. Used while the multipliers
    /// are those of a guess: a warm start before its first entering
    /// constraint (all zero), and the bounds entered together with a
    /// constraint before the first step. A wrong warm start (a sample whose
    /// plan changed its mind) then costs one iteration instead of one per
    /// wrong guess. The multipliers stay as they are, hence feasible, and
    /// `x` with them. `true` if any was removed.
    fn drop_rejected(&mut self, dual_tol: T, keep: Option<usize>) -> bool {
        let mut dropped = false;
        for i in (0..self.members()).rev() {
            if self.w_side[i] != Side::Equal
                && self.lam[i] == T::ZERO
                && self.lam_star[i] < -dual_tol
                && Some(self.w_id[i]) != keep
            {
                self.remove(i, Exit::Inactive);
                dropped = true;
            }
        }
        dropped
    }
}

/// What the subproblem says of a constraint that just entered.
enum Contradiction {
    /// Its multiplier moves the way its violation asks.
    None,
    /// The wrong way: it depends on the working set to the rounding of
    /// the factors; take the dependent step instead.
    Dependent,
    /// The wrong way, and it is hard: set aside (checked at the end).
    SetAside,
}

/// A bound enters together with the constraint a stationary point picks
/// only if its relative violation is at least this share of that one's.
const BULK_SHARE: f64 = 0.1;

/// Polishing steps at most per stationary point (each about one iteration's
/// cost); one is enough on the SMPC's problems, the second covers a step
/// that itself lost digits.
const POLISH_STEPS: u8 = 2;

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// `λ*` on the working set with `enter` just appended as its last
    /// member (solved here if `solve`), and whether it contradicts the
    /// entry. In exact arithmetic the
    /// entering multiplier moves the way the violation asks: the other
    /// members sit at their optimum, so the subproblem's step in it has the
    /// sign of minus its gradient. A step the other way means a pivot of the
    /// appended factor row made of rounding (the row passed the dependence
    /// test only by its threshold): left as it is, the ratio test removes it
    /// again at once, with nothing changed, and the next stationary point
    /// picks it again, forever (seen in `f32` on a soft row entering a
    /// vertex of 56 bounds, `λ* = -3e7`). Such a row is undone and takes
    /// the dependent (null-direction) step, which handles nearly dependent
    /// rows; a hard one is set aside.
    fn entry_contradicted(
        &mut self,
        enter: &Entering<T>,
        settings: &QpSettings<T>,
        solve: bool,
    ) -> Contradiction {
        if solve {
            self.subproblem_multipliers(settings);
        }
        let Some(last) = self.members().checked_sub(1) else {
            return Contradiction::None;
        };
        let (Some(&id), Some(&side), Some(&ls)) = (
            self.w_id.get(last),
            self.w_side.get(last),
            self.lam_star.get(last),
        ) else {
            return Contradiction::None;
        };
        if id != enter.id || side == Side::Equal {
            return Contradiction::None;
        }
        let tol = settings.dual_tolerance;
        let wrong = if enter.dir > T::ZERO {
            ls < enter.lam - tol
        } else {
            ls > enter.lam + tol
        };
        if !wrong {
            return Contradiction::None;
        }
        self.remove(last, Exit::Inactive);
        if self.price(enter.id) == T::ZERO {
            self.skip(enter);
            return Contradiction::SetAside;
        }
        Contradiction::Dependent
    }

    /// Appends every simple bound outside the working set that `x`
    /// violates by at least [`BULK_SHARE`] of `primary_viol` (relative, as
    /// [`Self::most_violated`] measures), and every such row of those the
    /// caller lets in with them ([`DenseQp::set_bulk_rows`]), but
    /// `primary`, which has just entered. A dual active-set iteration adds
    /// one constraint, so a stationary point far from the solution (a cold
    /// start, or a guess whose plan changed its mind: 25–60 bounds to enter
    /// on the saturated SMPC) costs one iteration per bound; they enter
    /// together instead.
    /// The step towards the subproblem's `λ*` from the current multipliers
    /// (the new ones zero) still descends the dual, strictly so while one
    /// violated member is left, and the new members the subproblem rejects
    /// leave together before it is taken ([`Self::drop_rejected`], keeping
    /// `primary`, whose entry alone is progress). `true` if any entered.
    fn push_violated_bounds(
        &mut self,
        settings: &QpSettings<T>,
        primary: usize,
        primary_viol: T,
    ) -> bool {
        let n = self.dims().0;
        let tol = settings.primal_tolerance;
        // Barely violated ones mostly turn out satisfied once the larger
        // violations are met, and each wrong guess costs an appended row
        // and its removal: on the test course, admitting every violated
        // bound made the slow steps slower.
        let least = fmax(tol, T::of(BULK_SHARE) * primary_viol);
        let mut any = false;
        for i in 0..n {
            // Each entry is a row's append: the work cap stops them too.
            if self.spent >= settings.max_work {
                break;
            }
            if i == primary || self.ws.bounds[i] != Activity::Inactive || self.skip_bounds[i] {
                continue;
            }
            let (xi, lo, hi) = (self.x[i], self.lb[i], self.ub[i]);
            let below = (lo - xi) / fmax(T::ONE, lo.abs());
            let above = (xi - hi) / fmax(T::ONE, hi.abs());
            let side = if !unbounded(lo) && below > least {
                Side::Lower
            } else if !unbounded(hi) && above > least {
                Side::Upper
            } else {
                continue;
            };
            if let Push::Added = self.push(i, side, T::ZERO, settings.pivot_tolerance) {
                self.count_entry(i);
                any = true;
            }
        }
        // The rows the caller lets enter with the bounds, by the same rule
        // (relative as `most_violated` measures them).
        let (first, end) = (
            usize::from(self.bulk_rows.start),
            usize::from(self.bulk_rows.end),
        );
        for j in first..end.min(self.dims().1) {
            if self.spent >= settings.max_work {
                break;
            }
            let id = N + j;
            if id == primary || self.ws.rows[j] != Activity::Inactive || self.skip_rows[j] {
                continue;
            }
            let (r, lo, hi) = (self.ax[j], self.bl[j], self.bu[j]);
            let sc = self.scale_row[j];
            let side = if !unbounded(lo) && (lo - r) / sc > least {
                Side::Lower
            } else if !unbounded(hi) && (r - hi) / sc > least {
                Side::Upper
            } else {
                continue;
            };
            if let Push::Added = self.push(id, side, T::ZERO, settings.pivot_tolerance) {
                self.count_entry(id);
                any = true;
            }
        }
        any
    }

    /// The members' residuals `r_k = c_kᵀ x − e_k` at the current `x`, in
    /// `work2`; returns whether one exceeds `tol` times its scale.
    fn members_residual(&mut self, tol: T) -> bool {
        let n = self.dims().0;
        let mut off = false;
        for k in 0..self.members() {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let value = if id < n {
                self.x[id]
            } else {
                self.ax.get(id - N).copied().unwrap_or(T::ZERO)
            };
            let r = side.sign::<T>() * value - self.rhs(id, side);
            self.work2[k] = r;
            off |= r.abs() > tol * self.scale_of(id, side);
        }
        off
    }

    /// Where `x = -L⁻ᵀ(v + M_Wᵀλ)` lost digits to cancellation (a large
    /// `g` against an ill-conditioned `L`, in `f32`), moves `x` back onto
    /// the working set's constraints: `M_W M_Wᵀ δ = r` for the members'
    /// true residuals `r`, then `λ += δ` and `x −= L⁻ᵀ M_Wᵀ δ`, a step of
    /// the size of `r` whose own rounding is that much smaller. Solving for
    /// `x` afresh from `λ + δ` would repeat the cancellation. `true` if it
    /// moved `x`.
    fn polish_members(&mut self, tol: T) -> bool {
        let (n, rows) = self.dims();
        let k = self.members();
        let mut moved = false;
        for _ in 0..POLISH_STEPS {
            if k == 0 || !self.members_residual(tol) {
                break;
            }
            moved = true;
            linalg::unit_forward_t(self.factors.as_slice(), self.work2.as_mut_slice(), k, N);
            for i in 0..k {
                self.work2[i] /= self.diag[i];
            }
            linalg::unit_backward_t(self.factors.as_slice(), self.work2.as_mut_slice(), k, N);
            let u = &mut self.tmp.as_mut_slice()[..n];
            u.fill(T::ZERO);
            for i in 0..k {
                linalg::axpy(self.work2[i], col(self.wm.as_slice(), N, i, n), u);
                self.lam[i] += self.work2[i];
            }
            linalg::backward(self.factors.as_slice(), self.tmp.as_mut_slice(), n, N);
            let ax = &mut self.ax.as_mut_slice()[..rows];
            for c in 0..n {
                let dx = self.tmp[c];
                self.x[c] -= dx;
                if dx == T::ZERO {
                    continue;
                }
                let (lo, hi) = (usize::from(self.col_lo[c]), usize::from(self.col_hi[c]));
                let column = col(self.a.as_slice(), M, c, rows);
                if let (Some(a), Some(y)) = (column.get(lo..hi), ax.get_mut(lo..hi)) {
                    linalg::axpy(-dx, a, y);
                }
            }
        }
        moved
    }
}

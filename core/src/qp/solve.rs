//! The entry points: [`DenseQp::solve`] and [`DenseQp::solve_same_hessian`]
//! run the phases in order (check the data, factor, build the working set,
//! the proximal and active-set loops, the final checks), and the results
//! they leave are read here.

use nalgebra::SVector;

use super::linalg::{self, col, is_nan};
use super::settings::QpSettings;
use super::types::{Activity, QpInfo, QpStatus, Side, Stop};
use super::workspace::{unbounded, DenseQp};
use crate::scalar::{fmax, Scalar};

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// Solves the problem. Never panics; see [`QpStatus`] for the outcomes.
    pub fn solve(&mut self, settings: &QpSettings<T>) -> QpInfo<T> {
        self.solve_factoring(settings, true)
    }

    /// [`solve`](Self::solve) for a caller that has changed `g`, `A`, and
    /// the bounds since the last solve but not `H` (nor `n`): the Cholesky
    /// factor of `H`, a third to a half of a solve at the SMPC's sizes, is
    /// kept. Where there is no factor to keep (the last factorisation
    /// failed, or the size changed) it factors, as `solve` does. Changing
    /// `H` and calling this solves with the old `H`: the caller's contract
    /// (the reported objective is evaluated with the `H` given, though).
    /// The factor keeps its proximal weight too: where the last solve
    /// regularised (a semidefinite `H`, or the check of an infeasibility
    /// proof on `H + δI`), this one runs proximal rounds from that weight,
    /// which reach the same solution as a fresh solve's.
    pub fn solve_same_hessian(&mut self, settings: &QpSettings<T>) -> QpInfo<T> {
        self.solve_factoring(settings, !self.hessian_factored)
    }

    fn solve_factoring(&mut self, settings: &QpSettings<T>, refactor: bool) -> QpInfo<T> {
        let mut info = QpInfo {
            status: QpStatus::NumericalFailure,
            iterations: 0,
            objective: T::of(f64::NAN),
            active: 0,
            proximal_rounds: 0,
        };
        if !settings.warm_start {
            self.clear_warm_start();
        }
        self.wlen = 0;
        self.spent = 0;
        self.setup_spent = 0;
        self.clear_set_aside();
        self.entry_bounds = [0; N];
        self.entry_rows = [0; M];
        if let Err(status) = self.check_data() {
            info.status = status;
            self.clear_outputs();
            if status == QpStatus::NumericalFailure {
                self.clear_warm_start();
            }
            return info;
        }
        let ready = if refactor {
            self.factor(settings, false)
        } else {
            self.measure_rows()
        };
        if !ready {
            self.clear_outputs();
            self.clear_warm_start();
            return info;
        }
        self.bound_z.fill(T::ZERO);
        let built = self.build_working_set(settings);
        self.setup_spent = self.spent;
        let mut stop = match built {
            Ok(()) => self.proximal_loop(settings, &mut info),
            Err(stop) => stop,
        };
        // A dual ray is a proof of infeasibility only as far as `M = C L⁻ᵀ`
        // can be trusted: with a nearly singular `H` that passed the pivot
        // test (pivots down to 1e-11 relative, built up from rounding) its
        // rows are huge and a ray appears on a feasible problem. So an
        // unregularised `Infeasible` is checked once more on `H + δI`, whose
        // proximal rounds solve the same problem; only the infeasible path
        // pays for it.
        if matches!(stop, Stop::Infeasible)
            && self.prox == T::ZERO
            && info.iterations < settings.max_iterations
            && self.factor(settings, true)
        {
            self.wlen = 0;
            self.clear_warm_start();
            self.clear_set_aside();
            self.entry_bounds = [0; N];
            self.entry_rows = [0; M];
            self.bound_z.fill(T::ZERO);
            stop = match self.build_working_set(settings) {
                Ok(()) => self.proximal_loop(settings, &mut info),
                Err(stop) => stop,
            };
        }
        // The loop checks the constraints outside the working set; the
        // members it takes as met. Where `|g|` dwarfs the bounds, `x =
        // -L⁻ᵀ(v + Mᵀλ)` cancels terms of size `|g|` and a member can end
        // far outside (a bound at 1e12 with `g = -1e24` came out 5.6e7
        // beyond it, the f64 rounding of 1e24): that is no `Optimal`.
        if matches!(stop, Stop::Optimal) && self.members_violated(settings.infeasibility_tolerance)
        {
            stop = Stop::Failure;
        }
        info.status = match stop {
            Stop::Optimal => QpStatus::Optimal,
            Stop::Limit => QpStatus::IterationLimit,
            Stop::Infeasible => QpStatus::Infeasible,
            Stop::Failure | Stop::SetAsideViolated => QpStatus::NumericalFailure,
        };
        self.finish(&mut info);
        info
    }

    fn clear_outputs(&mut self) {
        self.x.fill(T::ZERO);
        self.ax.fill(T::ZERO);
        self.row_y.fill(T::ZERO);
        self.bound_z.fill(T::ZERO);
    }

    /// Multipliers, objective and working-set record of the final iterate.
    fn finish(&mut self, info: &mut QpInfo<T>) {
        let (n, rows) = self.dims();
        self.row_y.fill(T::ZERO);
        self.bound_z.fill(T::ZERO);
        for k in 0..self.members() {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let y = side.sign::<T>() * self.lam[k];
            if id < N {
                self.bound_z[id] = y;
            } else if let Some(r) = self.row_y.get_mut(id - N) {
                *r = y;
            }
            if side == Side::Equal && self.lam[k] < T::ZERO {
                self.set_activity(id, Activity::Lower);
            }
        }
        let mut obj = T::ZERO;
        for j in 0..rows {
            match self.ws.rows[j] {
                Activity::PenalisedUpper => self.row_y[j] = self.soft[j],
                Activity::PenalisedLower => self.row_y[j] = -self.soft[j],
                _ => {}
            }
            let rho = self.soft[j];
            if rho > T::ZERO {
                let r = self.ax[j];
                let mut viol = T::ZERO;
                if !unbounded(self.bu[j]) {
                    viol = fmax(viol, r - self.bu[j]);
                }
                if !unbounded(self.bl[j]) {
                    viol = fmax(viol, self.bl[j] - r);
                }
                obj += rho * viol;
            }
        }
        // ½ xᵀHx + gᵀx with the full H as given.
        for c in 0..n {
            let hx = linalg::dot(col(self.h.as_slice(), N, c, n), &self.x.as_slice()[..n]);
            obj += self.x[c] * (T::of(0.5) * hx + self.g[c]);
        }
        info.active = u16::try_from(self.wlen).unwrap_or(u16::MAX);
        info.objective = obj;
        if !obj.finite() && info.status != QpStatus::NumericalFailure {
            info.status = QpStatus::NumericalFailure;
        }
        if info.status == QpStatus::NumericalFailure {
            self.clear_warm_start();
        }
    }

    /// The last solution `x` (entries past `n` are zero).
    pub fn solution(&self) -> &SVector<T, N> {
        &self.x
    }

    /// Multipliers `y` of the general rows, signed so that
    /// `H x + g + Aᵀ y + z = 0`: `y_j > 0` at the upper bound, `< 0` at the
    /// lower one, `|y_j| = ρ_j` for a violated soft row.
    pub fn row_multipliers(&self) -> &SVector<T, M> {
        &self.row_y
    }

    /// Multipliers `z` of the simple bounds, with the sign convention of
    /// [`row_multipliers`](Self::row_multipliers).
    pub fn bound_multipliers(&self) -> &SVector<T, N> {
        &self.bound_z
    }

    /// `A x` at the last solution (entries past `rows` are zero).
    pub fn row_values(&self) -> &SVector<T, M> {
        &self.ax
    }

    /// Moves the last solution into the simple bounds, and `A x` with it.
    /// A solve stopped at a cap leaves the dual iterate, which may lie
    /// outside them; clamped, it meets every bound, and a caller whose
    /// rows are all soft can use it as a step (the SMPC does, behind its
    /// line search, when a sample's work budget runs out).
    pub fn clamp_to_bounds(&mut self) {
        let n = self.dims().0;
        for i in 0..n {
            self.x[i] = fmax(self.lb[i], self.x[i].min(self.ub[i]));
        }
        self.product_ax();
    }

    /// The work the last solve did, in the units [`QpSettings::max_work`]
    /// counts.
    pub fn work(&self) -> u32 {
        self.spent
    }

    /// What of [`Self::work`] came before the first active-set iteration
    /// (the factorisation, or the rows' norms where the factor was kept,
    /// and the warm start's rebuild): the least a solve of a problem like
    /// the last one costs before it can stop at a cap.
    pub fn setup_work(&self) -> u32 {
        self.setup_spent
    }

    /// The largest violation of a hard constraint (simple bound, or row with
    /// `soft = 0`) by the last solution, each relative to `max(1, |bound|)`
    /// like `primal_tolerance`; NaN data or solution gives `T::MAX`. A solve
    /// that ends at [`QpStatus::IterationLimit`] leaves the dual iterate's
    /// `x`, which is primal feasible only by chance: check it with this
    /// before using it.
    pub fn hard_violation(&self) -> T {
        let mut worst = T::ZERO;
        let mut note = |v: T, lo: T, hi: T| {
            let above = if unbounded(hi) {
                T::ZERO
            } else {
                (v - hi) / fmax(T::ONE, hi.abs())
            };
            let below = if unbounded(lo) {
                T::ZERO
            } else {
                (lo - v) / fmax(T::ONE, lo.abs())
            };
            let e = fmax(above, below);
            worst = if is_nan(e) { T::MAX } else { fmax(worst, e) };
        };
        for i in 0..self.dims().0 {
            note(self.x[i], self.lb[i], self.ub[i]);
        }
        for j in 0..self.dims().1 {
            if self.soft[j] == T::ZERO {
                note(self.ax[j], self.bl[j], self.bu[j]);
            }
        }
        worst
    }
}

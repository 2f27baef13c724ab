//! The factors and the solves with them: the Cholesky factor of `H` (or
//! `H + δI`), the working set's `L D Lᵀ` grown by one row when a constraint
//! enters and shrunk by one when it leaves, and through them the linear term
//! `v = L⁻¹ g`, the subproblem's multipliers `λ*` and the primal `x`.

use super::linalg::{self, col};
use super::settings::QpSettings;
use super::types::{Activity, Side};
use super::workspace::{cost, DenseQp};
use crate::scalar::{fmax, fmin, sqrt, Scalar};

/// Refinement steps on each working-set solve in proximal rounds, whose
/// factor `H + δI` has a condition of about `1/δ`: with one step the
/// hunt's rank-1 Hessians (`semidefinite_regressions_of_the_hunt`) ended
/// 2e-8 outside an active row.
const REFINEMENT_STEPS_PROXIMAL: u8 = 3;

/// Refinement steps on each working-set solve once a constraint is set
/// aside. A set-aside row depends on the working set, `c_j = Σ z_k c_k`, so
/// its residual is the members' residuals summed with weights `|z_k|`,
/// which reach 1e4 at a vertex with many more tight rows than variables:
/// the hunt's seed 8677720997684969625 (n = 42, 218 rows) left the members
/// at 5e-11 unrefined (pivots within the `pivots_spread` test) and a
/// set-aside row 4.1e-8 outside, beyond `infeasibility_tolerance`.
const REFINEMENT_STEPS_DEGENERATE: u8 = 2;

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// Cholesky factor of `H` (or `H + δI`: when `H` fails the pivot test,
    /// or always with `regularise`), row norms. `false` on NaN data, a
    /// singular `H` without regularisation, or `regularise` with
    /// `regularization = 0`.
    pub(super) fn factor(&mut self, settings: &QpSettings<T>, regularise: bool) -> bool {
        self.factor_with(settings, regularise, settings.regularization)
    }

    /// [`Self::factor`] with the proximal weight `relative · max(1, max H_ii)`.
    pub(super) fn factor_with(
        &mut self,
        settings: &QpSettings<T>,
        regularise: bool,
        relative: T,
    ) -> bool {
        self.hessian_factored = self.factor_hessian(settings, regularise, relative);
        self.hessian_factored && self.measure_rows()
    }

    /// The Cholesky factor of [`Self::factor_with`], without the rows.
    fn factor_hessian(&mut self, settings: &QpSettings<T>, regularise: bool, relative: T) -> bool {
        let n = self.dims().0;
        let mut max_diag = T::ZERO;
        for i in 0..n {
            let d = self.h[(i, i)];
            if !d.finite() {
                return false;
            }
            max_diag = fmax(max_diag, d.abs());
        }
        let scale = fmax(max_diag, T::ONE);
        self.charge(cost::FACTOR, n * n * n / 6);
        // An `H` this close to singular still factors, but its condition
        // (beyond 1e8 in f64) leaves too few digits for the working-set
        // solves: a sweep's rank-3 `H` of size 4 factored with a last pivot
        // of 6.6e-11 (rounding) and came out a wrong `Optimal` (objective
        // −0.825 against −0.879), and the hunt's seed 1735451139347857330
        // (a last pivot of 8e-12) cycled to the cap with `x ≈ 1e14`. It is
        // treated as semidefinite. In `f32` the pivot tolerance (7e-6)
        // already bounds the condition by 1.5e5.
        let pivot_min = settings
            .pivot_tolerance
            .max(sqrt(T::EPSILON).min(T::of(1e-8)))
            * scale;
        self.prox = T::ZERO;
        if regularise
            || linalg::cholesky(
                self.h.as_slice(),
                self.factors.as_mut_slice(),
                n,
                N,
                T::ZERO,
                pivot_min,
            )
            .is_err()
        {
            let delta = relative * scale;
            if !linalg::above(delta, T::ZERO) || !delta.finite() {
                return false;
            }
            // A NaN anywhere in the lower triangle also lands here and fails again.
            if linalg::cholesky(
                self.h.as_slice(),
                self.factors.as_mut_slice(),
                n,
                N,
                delta,
                pivot_min.min(delta * T::of(0.5)),
            )
            .is_err()
            {
                return false;
            }
            self.prox = delta;
            self.prox_relative = relative;
        }
        true
    }

    /// `geff = glin + Σ_penalised σ ρ a_j`, `v = L⁻¹ geff`, and the members'
    /// `d_k`. `glin` is `g`, or `g − δ x_prev` in proximal rounds (`x_prev`
    /// is held in `bound_z` during a solve). `geff` is built in `v`.
    pub(super) fn refresh_linear_term(&mut self) {
        let (n, rows) = self.dims();
        self.v.fill(T::ZERO);
        for i in 0..n {
            self.v[i] = self.g[i] - self.prox * self.bound_z[i];
        }
        for j in 0..rows {
            let sigma = match self.ws.rows[j] {
                Activity::PenalisedUpper => T::ONE,
                Activity::PenalisedLower => -T::ONE,
                _ => continue,
            };
            let w = sigma * self.soft[j];
            for c in 0..n {
                self.v[c] += w * self.a[(j, c)];
            }
        }
        linalg::forward(self.factors.as_slice(), self.v.as_mut_slice(), n, N, 0);
        let k = self.members();
        self.charge(cost::PRIMAL, n * (n / 2 + k));
        let v = &self.v.as_slice()[..n];
        linalg::dot_columns(self.wm.as_slice(), N, k, n, v, self.dw.as_mut_slice());
        for i in 0..k {
            self.dw[i] = self.rhs(self.w_id[i], self.w_side[i]) + self.dw[i];
        }
    }

    /// `tmp = L⁻¹ c` for constraint (id, side). Returns the index of the first
    /// possibly nonzero entry.
    fn constraint_row(&mut self, id: usize, side: Side) {
        let n = self.dims().0;
        let sigma: T = side.sign();
        let t = self.tmp.as_mut_slice();
        t.fill(T::ZERO);
        let start = if id < N {
            t[id] = sigma;
            id
        } else {
            let j = id - N;
            let a = self.a.as_slice();
            for (c, tc) in t.iter_mut().enumerate().take(n) {
                *tc = sigma * a.get(c * M + j).copied().unwrap_or(T::ZERO);
            }
            0
        };
        linalg::forward(self.factors.as_slice(), t, n, N, start);
        let rest = n.saturating_sub(start);
        self.charge(cost::APPEND, rest * rest / 2);
    }

    /// The row constraint (id, side) would add to the working set's
    /// `L D Lᵀ`: leaves `tmp = m = L⁻¹ c` and `tmp2 = l`, and returns the
    /// new pivot for [`Self::append_factor_row`]. `None` when the constraint
    /// is linearly dependent on the working set; `tmp2` then holds `z` with
    /// `M_W Mᵀ_W z = M_W m`.
    pub(super) fn factor_row(&mut self, id: usize, side: Side, pivot_tol: T) -> Option<T> {
        let (n, k) = (self.dims().0, self.members());
        self.constraint_row(id, side);
        self.charge(cost::APPEND, n + k * (n + k / 2));
        let m = &self.tmp.as_slice()[..n];
        let kjj = linalg::dot(m, m);
        // tmp2 = M_W m, then the forward solve gives l' = D l.
        linalg::dot_columns(self.wm.as_slice(), N, k, n, m, self.tmp2.as_mut_slice());
        linalg::unit_forward_t(self.factors.as_slice(), self.tmp2.as_mut_slice(), k, N);
        let mut d_new = kjj;
        for i in 0..k {
            let lp = self.tmp2[i];
            let l = lp / self.diag[i];
            d_new -= l * lp;
            self.tmp2[i] = l;
        }
        let dependent =
            k >= n || !linalg::above(d_new, pivot_tol * kjj) || !linalg::above(kjj, T::ZERO);
        self.dependence_residual = if k >= n || !linalg::above(kjj, T::ZERO) {
            T::ZERO
        } else {
            d_new / kjj
        };
        if dependent {
            self.charge(cost::APPEND, k * k / 2);
            linalg::unit_backward_t(self.factors.as_slice(), self.tmp2.as_mut_slice(), k, N);
            return None;
        }
        Some(d_new)
    }

    /// Stores the row [`Self::factor_row`] left as member `k`: `m` in
    /// column `k` of `wm`, `l` in column `k` of the factor's upper triangle,
    /// the pivot `d_new` in `diag`.
    pub(super) fn append_factor_row(&mut self, k: usize, d_new: T) {
        let n = self.dims().0;
        let m = &self.tmp.as_slice()[..n];
        if let Some(dst) = self.wm.as_mut_slice().get_mut(k * N..k * N + n) {
            dst.copy_from_slice(m);
        }
        if let Some(dst) = self.factors.as_mut_slice().get_mut(k * N..k * N + k) {
            dst.copy_from_slice(&self.tmp2.as_slice()[..k]);
        }
        self.diag[k] = d_new;
    }

    /// Deletes member `p` of the `k` from the working set's `L D Lᵀ` and
    /// moves the columns of `wm` after it down one.
    pub(super) fn delete_factor_row(&mut self, p: usize, k: usize) {
        self.charge(cost::DELETE, k.saturating_sub(p) * k);
        linalg::ldl_delete(
            self.factors.as_mut_slice(),
            self.diag.as_mut_slice(),
            k,
            p,
            N,
            self.work.as_mut_slice(),
            self.work2.as_mut_slice(),
        );
        // Columns p + 1..k move down one.
        if let Some(span) = self.wm.as_mut_slice().get_mut(p * N..k * N) {
            if N <= span.len() {
                span.copy_within(N.., 0);
            }
        }
    }

    /// `λ*` of the equality-constrained dual subproblem on the working set,
    /// `M_W M_Wᵀ λ* = -d`, and the refinement steps its conditioning needs.
    pub(super) fn subproblem_multipliers(&mut self, settings: &QpSettings<T>) {
        let k = self.members();
        self.charge(cost::SOLVE, k * k);
        for i in 0..k {
            self.lam_star[i] = -self.dw[i];
        }
        linalg::unit_forward_t(self.factors.as_slice(), self.lam_star.as_mut_slice(), k, N);
        for i in 0..k {
            self.lam_star[i] /= self.diag[i];
        }
        linalg::unit_backward_t(self.factors.as_slice(), self.lam_star.as_mut_slice(), k, N);
        // H + δI with a small δ is ill-conditioned, hence M_W too; and a
        // working set whose pivots spread widely has lost the digits that
        // `x` needs (the error of λ* grows with the pivot spread, which
        // estimates the condition of M_W M_Wᵀ), so it is refined even in
        // f64. The check is O(|W|); well-conditioned sets skip the step.
        let steps = if self.prox > T::ZERO {
            settings.refinement_steps.max(REFINEMENT_STEPS_PROXIMAL)
        } else if self.set_aside {
            settings.refinement_steps.max(REFINEMENT_STEPS_DEGENERATE)
        } else if self.pivots_spread(k) {
            settings.refinement_steps.max(1)
        } else {
            settings.refinement_steps
        };
        for _ in 0..steps {
            self.refine_lam_star();
        }
    }

    /// Whether the pivots `D` of the working set's `L D Lᵀ` spread by more
    /// than `ε^(-1/4)`. The spread is a lower estimate of the condition of
    /// `M_W M_Wᵀ`, and an unrefined `λ*` (hence `x`) carries an error of about
    /// that condition times `ε`: beyond this spread that error passes
    /// `ε^(3/4)` (f64 ≈ 2e-12), the accuracy the tolerances assume. Measured
    /// on the counterexample of the warm-start property test
    /// (`warm_start_regression_seed_6572697040831511955`): unrefined, cold and
    /// warm solves on the same working set differed by 1.7e-8 in `x` and
    /// 6e-8 relative in the objective; refined, by 4e-12.
    fn pivots_spread(&self, k: usize) -> bool {
        let (mut lo, mut hi) = (T::MAX, T::ZERO);
        for d in self.diag.iter().take(k) {
            let d = d.abs();
            lo = fmin(lo, d);
            hi = fmax(hi, d);
        }
        k > 0 && lo < hi * sqrt(sqrt(T::EPSILON))
    }

    /// One step of iterative refinement of `λ*`: the residual
    /// `-d - M_W (M_Wᵀ λ*)` is formed from the rows of `M_W` themselves, so
    /// it does not inherit the squared conditioning of `M_W M_Wᵀ`; it is
    /// also the violation of the working-set constraints at the resulting `x`.
    fn refine_lam_star(&mut self) {
        let (n, k) = (self.dims().0, self.members());
        self.charge(cost::SOLVE, k * (2 * n + k));
        let u = &mut self.work.as_mut_slice()[..n];
        u.fill(T::ZERO);
        linalg::axpy_columns(self.lam_star.as_slice(), self.wm.as_slice(), N, k, n, u);
        let u = &self.work.as_slice()[..n];
        linalg::dot_columns(self.wm.as_slice(), N, k, n, u, self.work2.as_mut_slice());
        for i in 0..k {
            self.work2[i] = -self.dw[i] - self.work2[i];
        }
        linalg::unit_forward_t(self.factors.as_slice(), self.work2.as_mut_slice(), k, N);
        for i in 0..k {
            self.work2[i] /= self.diag[i];
        }
        linalg::unit_backward_t(self.factors.as_slice(), self.work2.as_mut_slice(), k, N);
        for i in 0..k {
            self.lam_star[i] += self.work2[i];
        }
    }

    /// `x = -L⁻ᵀ (v + M_Wᵀ λ)` and `A x`.
    pub(super) fn primal_from_dual(&mut self) {
        let n = self.dims().0;
        let members = self.members();
        self.charge(cost::PRIMAL, n * (n / 2 + members));
        let t = &mut self.tmp.as_mut_slice()[..n];
        t.copy_from_slice(&self.v.as_slice()[..n]);
        linalg::axpy_columns(self.lam.as_slice(), self.wm.as_slice(), N, members, n, t);
        linalg::backward(self.factors.as_slice(), self.tmp.as_mut_slice(), n, N);
        for i in 0..n {
            self.x[i] = -self.tmp[i];
        }
        self.product_ax();
    }

    /// `A x`, over each column's nonzero span.
    pub(super) fn product_ax(&mut self) {
        let (n, rows) = self.dims();
        let ax = &mut self.ax.as_mut_slice()[..rows];
        ax.fill(T::ZERO);
        let mut profile = 0;
        for c in 0..n {
            let xc = self.x[c];
            let (lo, hi) = (usize::from(self.col_lo[c]), usize::from(self.col_hi[c]));
            if xc == T::ZERO {
                continue;
            }
            profile += hi.saturating_sub(lo);
            let column = col(self.a.as_slice(), M, c, rows);
            if let (Some(x), Some(y)) = (column.get(lo..hi), ax.get_mut(lo..hi)) {
                linalg::axpy(xc, x, y);
            }
        }
        self.charge(cost::PRIMAL, profile);
    }
}

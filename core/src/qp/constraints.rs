//! The constraints by id (simple bound `i` is `i`, row `j` is `N + j`):
//! their data checked and measured, their bounds, scales and prices looked
//! up, their activity recorded, and their violations at `x` found.

use nalgebra::SVector;

use super::linalg::{col, is_nan};
use super::types::{Activity, Entering, QpStatus, Side};
use super::workspace::{cost, unbounded, DenseQp};
use crate::scalar::{fmax, Scalar};

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// Rejects NaN, infinite and inconsistent data before anything is
    /// touched. `H`, `g` and `A` are checked where they are first read
    /// (factorisation, row norms, objective).
    pub(super) fn check_data(&self) -> Result<(), QpStatus> {
        let mut infeasible = false;
        for i in 0..self.dims().0 {
            let (l, u) = (self.lb[i], self.ub[i]);
            if is_nan(l) || is_nan(u) {
                return Err(QpStatus::NumericalFailure);
            }
            infeasible |= l > u || l >= T::MAX || u <= -T::MAX;
        }
        for j in 0..self.dims().1 {
            let (l, u, r) = (self.bl[j], self.bu[j], self.soft[j]);
            if is_nan(l) || is_nan(u) || !r.finite() || r < T::ZERO {
                return Err(QpStatus::NumericalFailure);
            }
            infeasible |= l > u || l >= T::MAX || u <= -T::MAX;
        }
        if infeasible {
            Err(QpStatus::Infeasible)
        } else {
            Ok(())
        }
    }

    /// Row norms and the scales violations are compared with. `false` on
    /// a row that is not finite.
    pub(super) fn measure_rows(&mut self) -> bool {
        let (n, rows) = self.dims();
        // Each column's nonzero span, then the norms over the spans, column
        // by column so the loop runs down contiguous memory. A NaN or an
        // infinity counts as nonzero, so the norm still catches it.
        let a = self.a.as_slice();
        let nrm = &mut self.scale_row.as_mut_slice()[..rows];
        nrm.fill(T::ZERO);
        for c in 0..n {
            let column = col(a, M, c, rows);
            let lo = column.iter().position(|&v| v != T::ZERO).unwrap_or(0);
            let hi = column
                .iter()
                .rposition(|&v| v != T::ZERO)
                .map_or(lo, |j| j + 1);
            // `hi ≤ rows ≤ M ≤ u16::MAX` (`ROWS_FIT`).
            self.col_lo[c] = lo as u16;
            self.col_hi[c] = hi as u16;
            if let (Some(span), Some(dst)) = (column.get(lo..hi), nrm.get_mut(lo..hi)) {
                for (s, &v) in dst.iter_mut().zip(span) {
                    *s += v * v;
                }
            }
        }
        self.charge(cost::FACTOR, n * rows);
        let tiny = T::EPSILON * T::EPSILON;
        for j in 0..rows {
            let s = crate::scalar::sqrt(self.scale_row[j]);
            if !s.finite() {
                return false;
            }
            self.row_y[j] = T::ONE / fmax(s, tiny);
            // Violations are compared with tol · max(1, |bound|, ‖row‖).
            let mut b = fmax(T::ONE, s);
            if !unbounded(self.bl[j]) {
                b = fmax(b, self.bl[j].abs());
            }
            if !unbounded(self.bu[j]) {
                b = fmax(b, self.bu[j].abs());
            }
            self.scale_row[j] = b;
        }
        true
    }

    pub(super) fn is_equality_row(&self, j: usize) -> bool {
        matches!(
            (self.bl.get(j), self.bu.get(j), self.soft.get(j)),
            (Some(l), Some(u), Some(r)) if l == u && *r == T::ZERO
        )
    }

    /// The bound `e` of member (id, side) written as `cᵀx ≤ e`.
    pub(super) fn rhs(&self, id: usize, side: Side) -> T {
        if id < N {
            match side {
                Side::Lower => -self.lb[id],
                Side::Upper | Side::Equal => self.ub[id],
            }
        } else {
            // Row ids are below `N + M`; a stray one reads 0.
            let row = |v: &SVector<T, M>| v.get(id - N).copied().unwrap_or(T::ZERO);
            match side {
                Side::Lower => -row(&self.bl),
                Side::Upper | Side::Equal => row(&self.bu),
            }
        }
    }

    /// The scale violations of constraint (id, side) are measured against.
    pub(super) fn scale_of(&self, id: usize, side: Side) -> T {
        if id < N {
            let b = if side == Side::Lower {
                self.lb[id]
            } else {
                self.ub[id]
            };
            fmax(T::ONE, b.abs())
        } else {
            self.scale_row.get(id - N).copied().unwrap_or(T::ONE)
        }
    }

    pub(super) fn price(&self, id: usize) -> T {
        if id < N {
            T::ZERO
        } else {
            self.soft.get(id - N).copied().unwrap_or(T::ZERO)
        }
    }

    pub(super) fn set_activity(&mut self, id: usize, a: Activity) {
        if id < N {
            self.ws.bounds[id] = a;
        } else if let Some(r) = self.ws.rows.get_mut(id - N) {
            *r = a;
        }
    }

    /// The most violated constraint outside the working set (or penalised
    /// soft row paying for nothing), by distance `violation / ‖row‖`.
    pub(super) fn most_violated(&self, tol: T) -> Option<Entering<T>> {
        let mut best: Option<Entering<T>> = None;
        let mut best_measure = T::ZERO;
        for i in 0..self.dims().0 {
            if self.ws.bounds[i] != Activity::Inactive || self.skip_bounds[i] {
                continue;
            }
            let xi = self.x[i];
            let (lo, hi) = (self.lb[i], self.ub[i]);
            // The scale only of a violated bound: most are met.
            let (viol, side, sc) = if !unbounded(lo) && lo - xi > T::ZERO {
                (lo - xi, Side::Lower, fmax(T::ONE, lo.abs()))
            } else if !unbounded(hi) && xi - hi > T::ZERO {
                (xi - hi, Side::Upper, fmax(T::ONE, hi.abs()))
            } else {
                continue;
            };
            if viol > tol * sc && viol > best_measure {
                best_measure = viol;
                best = Some(Entering {
                    id: i,
                    side,
                    lam: T::ZERO,
                    dir: T::ONE,
                    viol: viol / sc,
                });
            }
        }
        for j in 0..self.dims().1 {
            if self.skip_rows[j] {
                continue;
            }
            let r = self.ax[j];
            let (lo, hi) = (self.bl[j], self.bu[j]);
            let (viol, side, lam, dir) = match self.ws.rows[j] {
                Activity::Inactive => {
                    if !unbounded(lo) && lo - r > T::ZERO {
                        (lo - r, Side::Lower, T::ZERO, T::ONE)
                    } else if !unbounded(hi) && r - hi > T::ZERO {
                        (r - hi, Side::Upper, T::ZERO, T::ONE)
                    } else {
                        continue;
                    }
                }
                // Paying the full price while strictly satisfied: the
                // multiplier should come down from ρ.
                Activity::PenalisedLower => (r - lo, Side::Lower, self.soft[j], -T::ONE),
                Activity::PenalisedUpper => (hi - r, Side::Upper, self.soft[j], -T::ONE),
                Activity::Lower | Activity::Upper => continue,
            };
            if viol > tol * self.scale_row[j] {
                let measure = viol * self.row_y[j];
                if measure > best_measure {
                    best_measure = measure;
                    best = Some(Entering {
                        id: N + j,
                        side,
                        lam,
                        dir,
                        viol: viol / self.scale_row[j],
                    });
                }
            }
        }
        best
    }

    /// Whether a hard member of the working set is violated by more than
    /// `tol` times its scale (relative like the other tolerances) at the
    /// current `x` and `A x`.
    pub(super) fn members_violated(&self, tol: T) -> bool {
        let (n, rows) = self.dims();
        (0..self.members()).any(|k| {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let value = if id < n {
                self.x[id]
            } else if id >= N && id - N < rows {
                if self.soft[id - N] > T::ZERO {
                    return false;
                }
                self.ax[id - N]
            } else {
                return false;
            };
            let bound = match side {
                Side::Lower => -self.rhs(id, side),
                Side::Upper | Side::Equal => self.rhs(id, side),
            };
            let excess = match side {
                Side::Lower => bound - value,
                Side::Upper => value - bound,
                Side::Equal => (value - bound).abs(),
            };
            // NaN compares false: such an `x` fails elsewhere.
            excess > tol * self.scale_of(id, side)
        })
    }
}

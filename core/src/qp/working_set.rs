//! The working set's bookkeeping: a constraint added (its factor row
//! appended, its multiplier and `d_k` recorded) or removed (to inactive or
//! to penalised), and the set built at the start of a solve from the
//! equalities and the warm-start guess.

use super::linalg;
use super::settings::QpSettings;
use super::types::{Activity, Side, Stop};
use super::workspace::{unbounded, DenseQp};
use crate::scalar::Scalar;

/// Where a member leaving the working set goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Exit {
    /// Multiplier reached zero.
    Inactive,
    /// Soft multiplier reached its price.
    Penalised,
}

/// What [`DenseQp::push`] did with a constraint.
pub(super) enum Push {
    Added,
    /// Linearly dependent on the working set; `tmp2` holds `z` with
    /// `M_W Mᵀ_W z = M_W m_j`.
    Dependent,
}

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// Tries to append constraint (id, side) with multiplier `lam0` to the
    /// working set.
    pub(super) fn push(&mut self, id: usize, side: Side, lam0: T, pivot_tol: T) -> Push {
        let (n, k) = (self.dims().0, self.members());
        let Some(d_new) = self.factor_row(id, side, pivot_tol) else {
            return Push::Dependent;
        };
        let dk =
            self.rhs(id, side) + linalg::dot(&self.tmp.as_slice()[..n], &self.v.as_slice()[..n]);
        self.append_factor_row(k, d_new);
        self.w_id[k] = id;
        self.w_side[k] = side;
        self.lam[k] = lam0;
        self.dw[k] = dk;
        self.wlen = k + 1;
        self.set_activity(
            id,
            match side {
                Side::Lower => Activity::Lower,
                Side::Upper | Side::Equal => Activity::Upper,
            },
        );
        Push::Added
    }

    /// Removes member `p`; its multiplier has reached zero (`Exit::Inactive`)
    /// or its price (`Exit::Penalised`).
    pub(super) fn remove(&mut self, p: usize, exit: Exit) {
        let k = self.members();
        if p >= k {
            return;
        }
        let (id, side) = (self.w_id[p], self.w_side[p]);
        self.delete_factor_row(p, k);
        for i in p..k - 1 {
            self.w_id[i] = self.w_id[i + 1];
            self.w_side[i] = self.w_side[i + 1];
            self.lam[i] = self.lam[i + 1];
            self.dw[i] = self.dw[i + 1];
        }
        self.wlen = k - 1;
        match exit {
            Exit::Inactive => self.set_activity(id, Activity::Inactive),
            Exit::Penalised => {
                self.set_activity(
                    id,
                    if side == Side::Lower {
                        Activity::PenalisedLower
                    } else {
                        Activity::PenalisedUpper
                    },
                );
                self.refresh_linear_term();
            }
        }
    }

    /// Puts equalities, then the warm-start guess, into the working set.
    pub(super) fn build_working_set(&mut self, settings: &QpSettings<T>) -> Result<(), Stop> {
        let (n, rows) = self.dims();
        let tol = settings.pivot_tolerance;
        // Penalised guesses first: they only shift the linear term.
        for j in 0..rows {
            let keep = self.soft[j] > T::ZERO
                && match self.ws.rows[j] {
                    Activity::PenalisedLower => !unbounded(self.bl[j]),
                    Activity::PenalisedUpper => !unbounded(self.bu[j]),
                    _ => false,
                };
            if !keep
                && matches!(
                    self.ws.rows[j],
                    Activity::PenalisedLower | Activity::PenalisedUpper
                )
            {
                self.ws.rows[j] = Activity::Inactive;
            }
        }
        for i in n..N {
            self.ws.bounds[i] = Activity::Inactive;
        }
        for j in rows..M {
            self.ws.rows[j] = Activity::Inactive;
        }
        self.refresh_linear_term();
        // Equalities, so that none is dropped as dependent on a guessed row.
        for i in 0..n {
            if self.lb[i] == self.ub[i] {
                self.ws.bounds[i] = Activity::Inactive;
                let _ = self.push(i, Side::Equal, T::ZERO, tol);
            }
        }
        for j in 0..rows {
            if self.is_equality_row(j) {
                self.ws.rows[j] = Activity::Inactive;
                let _ = self.push(N + j, Side::Equal, T::ZERO, tol);
            }
        }
        if !settings.warm_start {
            return Ok(());
        }
        for i in 0..n {
            if self.lb[i] == self.ub[i] {
                continue;
            }
            let side = match self.ws.bounds[i] {
                Activity::Lower if !unbounded(self.lb[i]) => Some(Side::Lower),
                Activity::Upper if !unbounded(self.ub[i]) => Some(Side::Upper),
                _ => None,
            };
            self.ws.bounds[i] = Activity::Inactive;
            if let Some(side) = side {
                let _ = self.push(i, side, T::ZERO, tol);
            }
        }
        for j in 0..rows {
            if self.is_equality_row(j) {
                continue;
            }
            let side = match self.ws.rows[j] {
                Activity::Lower if !unbounded(self.bl[j]) => Some(Side::Lower),
                Activity::Upper if !unbounded(self.bu[j]) => Some(Side::Upper),
                Activity::PenalisedLower | Activity::PenalisedUpper => continue,
                _ => None,
            };
            self.ws.rows[j] = Activity::Inactive;
            if let Some(side) = side {
                let _ = self.push(N + j, side, T::ZERO, tol);
            }
        }
        Ok(())
    }
}

//! The proximal outer loop for a semidefinite `H`: the active-set loop
//! repeated on `H + δI` with the linear term shifted by `δ x_prev` until `x`
//! stops moving, `δ` lowered where the rounds converge slowly.

use super::settings::QpSettings;
use super::types::{Activity, QpInfo, Side, Stop};
use super::workspace::DenseQp;
use crate::scalar::{fmax, powf, Scalar};

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// Runs the active-set loop, repeated as proximal-point rounds when `H`
    /// needed regularising.
    ///
    /// On a fixed working set a round contracts the error by `δ / (μ + δ)`
    /// along an eigenvector of curvature `μ`: directions of zero curvature
    /// pinned by constraints settle at once, but a small nonzero `μ` (an `H`
    /// with eigenvalues `1, 1e-5, 0`) needs thousands of rounds at `δ = 1e-3`.
    /// So when a round has not halved the step, `δ` drops tenfold (not below
    /// `ε^(1/3)`, where the rounds lose the digits the tolerances need) and
    /// the working set is rebuilt on the new factor.
    pub(super) fn proximal_loop(&mut self, settings: &QpSettings<T>, info: &mut QpInfo<T>) -> Stop {
        let n = self.dims().0;
        let floor = powf(T::EPSILON, T::of(1.0 / 3.0)).min(settings.regularization);
        let mut last_step = T::MAX;
        loop {
            info.proximal_rounds = info.proximal_rounds.saturating_add(1);
            let stop = self.active_set(settings, &mut info.iterations);
            // A set-aside constraint found violated ends the solve only at
            // the fixed point: before it, the next round moves `x` on (the
            // hunt's seed 7573761496629228533 stopped in round one, 2.2e-8
            // outside a row, on a vertex whose multipliers were 6e5).
            if self.prox == T::ZERO || !matches!(stop, Stop::Optimal | Stop::SetAsideViolated) {
                return stop;
            }
            let mut step = T::ZERO;
            let mut size = T::ONE;
            for i in 0..n {
                step = fmax(step, (self.x[i] - self.bound_z[i]).abs());
                size = fmax(size, self.g[i].abs());
            }
            // The stationarity residual of the original problem is δ·(x − x_prev).
            if self.prox * step <= settings.primal_tolerance * size {
                return stop;
            }
            if info.iterations >= settings.max_iterations || self.spent >= settings.max_work {
                return Stop::Limit;
            }
            self.bound_z.copy_from(&self.x);
            let slow = step > T::of(0.5) * last_step;
            last_step = step;
            let lower = self.prox_relative * T::of(0.1);
            if slow && lower >= floor && self.rebuild_with(settings, lower) {
                continue;
            }
            self.refresh_linear_term();
            // The multipliers stay feasible; the next round restarts from them.
        }
    }

    /// Refactors with the relative proximal weight `relative` and rebuilds
    /// the current working set on it (multipliers from zero, which is dual
    /// feasible). `false`, with nothing changed, if the factor fails.
    fn rebuild_with(&mut self, settings: &QpSettings<T>, relative: T) -> bool {
        let (prox, prox_relative) = (self.prox, self.prox_relative);
        if !self.factor_with(settings, true, relative) {
            // The old factor was overwritten: restore it.
            let restored = self.factor_with(settings, true, prox_relative);
            debug_assert!(restored && self.prox == prox);
            return false;
        }
        for k in 0..self.members() {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let a = match side {
                Side::Upper => Activity::Upper,
                Side::Lower | Side::Equal => Activity::Lower,
            };
            self.set_activity(id, a);
        }
        self.wlen = 0;
        let warm = QpSettings {
            warm_start: true,
            ..*settings
        };
        self.build_working_set(&warm).is_ok()
    }
}

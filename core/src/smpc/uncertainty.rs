//! Uncertainty along the guess and the chance constraints' tightening: the
//! state covariance propagated jointly with the channels' weights, and the
//! margin `q·σ` that each tightened bound keeps, with `q` from
//! [`crate::chance`].

use super::interface::SmpcInput;
use super::workspace::Smpc;
use crate::chance::tightening;
use crate::dynamics::{JointCovariance, Unicycle};
use crate::scalar::{cos, fmax, sin, sqrt};
use crate::Scalar;

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    /// Covariance along the guess: lateral, speed and turn-rate standard
    /// deviations after each step.
    ///
    /// The state is propagated jointly with both channels' weights
    /// ([`Unicycle::propagate_joint`]): an error in `w` persists over the
    /// horizon, so its effect accumulates coherently instead of entering
    /// each step as fresh noise. The weights start uncorrelated with the
    /// measured state, with the NIG posterior's marginal covariance
    /// `b/(a − 1)·P`; the per-step noise is `b/(a − 1)` alone.
    pub(super) fn propagate_uncertainty(&mut self, model: &Unicycle<T>, input: &SmpcInput<'_, T>) {
        let [cv, cw] = input.channels;
        // On the stack, not in the controller: it lives for this call only.
        let mut joint = JointCovariance::new(
            input.covariance,
            &cv.weight_covariance(),
            &cw.weight_covariance(),
        );
        let mut noise = [T::ZERO; 2];
        for (n, ch) in noise.iter_mut().zip(input.channels) {
            let var = ch.noise_variance();
            *n = if var.finite() && var > T::ZERO {
                var
            } else {
                T::ZERO
            };
        }
        let mut prev = input.state;
        for i in 0..H {
            let a = [self.z[i], self.z[H + i]];
            model.propagate_joint(&prev, a, &mut joint, noise);
            let cov = &joint.state;
            let psi = self.guess.path_heading[i];
            let (nx, ny) = (-sin(psi), cos(psi));
            let lat =
                nx * nx * cov[(0, 0)] + T::of(2.0) * nx * ny * cov[(0, 1)] + ny * ny * cov[(1, 1)];
            self.sigma[0][i] = sqrt(fmax(lat, T::ZERO));
            self.sigma[1][i] = sqrt(fmax(cov[(3, 3)], T::ZERO));
            self.sigma[2][i] = sqrt(fmax(cov[(4, 4)], T::ZERO));
            self.variance[0][i] = cov[(3, 3)];
            self.variance[1][i] = cov[(4, 4)];
            prev = self.guess.states[i];
        }
    }

    /// Tightened bounds `[lo, hi]` of constraint family `k` at step `i`: the
    /// margin is the standard deviation `σ` times the multiplier of
    /// [`quantile_for`](Self::quantile_for), which is per standard deviation
    /// (not the Student-t quantile itself, which is per scale).
    // Inlined: the line search prices 90 bounds a trial through it.
    #[inline(always)]
    pub(super) fn tightened(&self, k: usize, i: usize) -> (T, T) {
        let l = &self.config.limits;
        // `k < 3` and `i < H` at both callers; a stray index reads σ = 0.
        let sigma = self.sigma.get(k).and_then(|s| s.get(i)).copied();
        let m = self.quantile * sigma.unwrap_or(T::ZERO);
        let (lo, hi) = match k {
            0 => (-l.lateral + m, l.lateral - m),
            1 => (l.speed.lo + m, l.speed.hi - m),
            _ => (l.turn_rate.lo + m, l.turn_rate.hi - m),
        };
        if lo <= hi {
            (lo, hi)
        } else {
            let mid = (lo + hi) * T::of(0.5);
            (mid, mid)
        }
    }

    /// The tightening margin of this sample per standard deviation `σ`.
    ///
    /// `σ` comes from covariance propagation with the predictive
    /// *variances*, while the Student-t quantile `t_{1−ε,ν}` is in units of
    /// the t's *scale*; per standard deviation the margin is
    /// `k(ε, ν) = t_{1−ε,ν}·√((ν − 2)/ν)` ([`crate::chance::std_tightening`]),
    /// exact for the noise of one channel (`ν = 2a`, all steps sharing its
    /// `σ²`). `σ` also sums the other channel and the Gaussian initial state
    /// covariance, and `k` is not monotone in `ν` (at `ε = 0.05` heavier tails
    /// give a *smaller* `k`), so the largest of both channels' `k` and the
    /// Gaussian `z_{1−ε}` is used: exact when the source with the largest
    /// `k` dominates `σ`, conservative otherwise (at `ε = 0.05` the Gaussian
    /// `1.645` always wins, above every channel's `k`).
    ///
    /// What depends on `ε` alone (the Gaussian `k` and the quantiles that
    /// bracket the t's) was computed with the configuration
    /// ([`StdTightening`](crate::chance::StdTightening)); the same bits as
    /// [`std_tightening`](crate::chance::std_tightening) each time.
    pub(super) fn quantile_for(&mut self, input: &SmpcInput<'_, T>) -> T {
        let epsilon = self.config.limits.epsilon;
        let nu = input.channels.map(|channel| channel.a() + channel.a());
        // The same `ε` and `ν` give the same multiplier: a channel whose
        // noise forgetting has settled keeps its `ν` to the bit from sample
        // to sample, and the quantile's software `f64` is then skipped.
        let key = [epsilon, nu[0], nu[1]];
        if let Some((memo, k)) = self.quantile_memo {
            if memo == key {
                return k;
            }
        }
        let mut k = self.gaussian_tightening;
        for nu in nu {
            // A `RecursiveBlr` keeps a > 1 (ν > 2), so the multiplier always
            // exists; the fallback (the per-scale quantile, an overestimate
            // per standard deviation) is unreachable.
            let kc = self
                .tightening
                .at(nu)
                .unwrap_or_else(|| tightening(epsilon, nu));
            k = fmax(k, kc);
        }
        self.quantile_memo = Some((key, k));
        k
    }
}

//! The posterior predictive distribution (Student-t) and its log density,
//! the per-sample likelihood the model selection works with.

use nalgebra::{SMatrix, SVector};

use crate::scalar::{self, Scalar};

/// Above this `a` the log-gamma ratio of the Student-t density is evaluated by
/// its asymptotic series: `lgamma(a+½) − lgamma(a)` loses about
/// `a·ln(a)·ε` to cancellation (a whole unit in `f32` at `a ≈ 10⁶`), while the
/// series truncated after five terms is below `10⁻¹⁶` relative from here on.
const LGAMMA_SERIES_FROM: f64 = 20.0;

/// Posterior predictive distribution of `y` at some features `φ`: Student-t
/// with `dof = 2a`, location `mean = φᵀm` and `scale2 = (b/a)(1 + φᵀPφ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predictive<T> {
    /// Predictive mean (and location) `φᵀm`.
    pub mean: T,
    /// Predictive variance `b/(a − 1)·(1 + φᵀPφ) = scale2·ν/(ν − 2)`.
    /// A [`RecursiveBlr`] keeps `a > 1` (`ν > 2`, see [`NigPrior::validate`]
    /// and [`Forgetting::validate`]), so the Student-t always has this finite
    /// variance; it saturates at `T::MAX` only where `b/(a − 1)` overflows.
    ///
    /// [`RecursiveBlr`]: crate::blr::RecursiveBlr
    /// [`NigPrior::validate`]: crate::blr::NigPrior::validate
    /// [`Forgetting::validate`]: crate::blr::Forgetting::validate
    pub variance: T,
    /// Squared scale of the Student-t, `(b/a)(1 + φᵀPφ)`.
    pub scale2: T,
    /// Degrees of freedom `ν = 2a`.
    pub dof: T,
}

impl<T: Scalar> Predictive<T> {
    /// The predictive of the NIG posterior `(m, P, a, b)` at features `phi`:
    /// the one formula both [`RecursiveBlr::predict`] and
    /// [`NigPrior::predict`] evaluate (non-finite `phi` gives non-finite
    /// fields).
    ///
    /// [`RecursiveBlr::predict`]: crate::blr::RecursiveBlr::predict
    /// [`NigPrior::predict`]: crate::blr::NigPrior::predict
    pub(crate) fn of_posterior<const D: usize>(
        mean: &SVector<T, D>,
        covariance: &SMatrix<T, D, D>,
        a: T,
        b: T,
        phi: &SVector<T, D>,
    ) -> Self {
        let quadratic = phi.dot(&(covariance * phi));
        let spread = T::ONE + quadratic;
        let noise_variance = (b / (a - T::ONE)).min(T::MAX);
        Predictive {
            mean: phi.dot(mean),
            variance: (noise_variance * spread).min(T::MAX),
            scale2: b / a * spread,
            dof: a + a,
        }
    }

    /// Log density of the Student-t at `y`:
    /// `lnΓ((ν+1)/2) − lnΓ(ν/2) − ½ ln(νπ·scale2) − ((ν+1)/2)·ln(1 + (y−mean)²/(ν·scale2))`.
    ///
    /// The log-gamma ratio uses its asymptotic series for large `ν`, so the
    /// value stays accurate in `f32` after millions of samples. A non-finite
    /// `y` gives a non-finite result.
    pub fn log_density(&self, y: T) -> T {
        let half = T::of(0.5);
        let half_dof = self.dof * half;
        let nu_scale2 = self.dof * self.scale2;
        let z = y - self.mean;
        ln_gamma_ratio_half(half_dof)
            - half * (scalar::ln(T::pi()) + scalar::ln(nu_scale2))
            - (half_dof + half) * scalar::ln_1p(z * z / nu_scale2)
    }
}

/// `ln Γ(a + ½) − ln Γ(a)` for `a > 0`, by its asymptotic series
/// `½ ln a − 1/(8a) + 1/(192a³) − 1/(640a⁵) + 17/(14336a⁷) − 31/(18432a⁹)`
/// for large `a`, where the direct difference cancels.
pub(crate) fn ln_gamma_ratio_half<T: Scalar>(a: T) -> T {
    let half = T::of(0.5);
    if a < T::of(LGAMMA_SERIES_FROM) {
        return scalar::lgamma(a + half) - scalar::lgamma(a);
    }
    let u = T::ONE / a;
    let u2 = u * u;
    let inner = T::of(17.0 / 14336.0) - u2 * T::of(31.0 / 18432.0);
    let inner = T::of(1.0 / 640.0) - u2 * inner;
    let inner = T::of(1.0 / 192.0) - u2 * inner;
    let inner = T::of(1.0 / 8.0) - u2 * inner;
    half * scalar::ln(a) - u * inner
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lgamma_series_meets_the_direct_difference_at_the_switch() {
        for &a in &[20.0f64, 25.0, 60.0, 400.0] {
            let direct = scalar::lgamma(a + 0.5) - scalar::lgamma(a);
            // The direct difference itself is only good to a few ulps of lgamma(a).
            let tolerance = 8.0 * f64::EPSILON * scalar::lgamma(a + 0.5);
            assert!(
                (ln_gamma_ratio_half(a) - direct).abs() < tolerance,
                "a = {a}"
            );
        }
        let just_below = 20.0 * (1.0 - f64::EPSILON);
        let jump = ln_gamma_ratio_half(20.0) - ln_gamma_ratio_half(just_below);
        assert!(jump.abs() < 1e-13);
    }

    #[test]
    fn a_posterior_predicts_as_its_model_bit_for_bit() {
        use crate::blr::{Forgetting, NigPrior, RecursiveBlr};
        let prior = NigPrior::isotropic(SVector::<f32, 2>::from([0.3, -1.2]), 2.0, 3.0, 0.5)
            .expect("a valid prior");
        let mut model = RecursiveBlr::new(prior, Forgetting::none()).expect("a model");
        for k in 0..20u8 {
            let x = f32::from(k) * 0.1;
            let _ = model.update(&SVector::<f32, 2>::from([x, 1.0 - x]), 0.7 * x - 0.2);
        }
        let snapshot = model.posterior();
        for k in 0..10u8 {
            let phi = SVector::<f32, 2>::from([f32::from(k) * 0.3 - 1.0, 0.5]);
            let y = f32::from(k) * 0.05;
            assert_eq!(snapshot.predict(&phi), model.predict(&phi));
            assert_eq!(
                snapshot.log_predictive(&phi, y).to_bits(),
                model.log_predictive(&phi, y).to_bits()
            );
        }
    }
}

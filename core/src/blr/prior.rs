//! The Normal-Inverse-Gamma prior (and posterior) over the weights and the
//! noise variance, and its validation.

use nalgebra::{SMatrix, SVector};

use super::error::BlrError;
use super::positive_definite::{is_positive_definite, symmetrised};
use super::predictive::Predictive;
use crate::Scalar;

/// Normal-Inverse-Gamma distribution of `(w, σ²)`: `w | σ² ~ N(mean, σ²·covariance)`,
/// `σ² ~ IG(a, b)`. Used as the prior, and equally to hand a posterior over
/// ([`RecursiveBlr::posterior`]). A valid one has `a > 1`, so that its
/// predictive Student-t has a finite variance ([`validate`](Self::validate)).
///
/// [`RecursiveBlr::posterior`]: crate::blr::RecursiveBlr::posterior
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NigPrior<T: Scalar, const D: usize> {
    /// Mean `m0` of the weights.
    pub mean: SVector<T, D>,
    /// Covariance factor `P0` of the weights (in units of `σ²`); symmetric
    /// positive definite.
    pub covariance: SMatrix<T, D, D>,
    /// Inverse-gamma shape `a0 > 1` (so that `ν = 2a > 2`, see
    /// [`validate`](Self::validate)).
    pub a: T,
    /// Inverse-gamma scale `b0 > 0`.
    pub b: T,
}

impl<T: Scalar, const D: usize> NigPrior<T, D> {
    /// All zero: no distribution at all (a blank slot, replaced before any
    /// use).
    pub(crate) const fn zeroed() -> Self {
        NigPrior {
            mean: crate::scalar::zeros(),
            covariance: crate::scalar::zeros(),
            a: T::ZERO,
            b: T::ZERO,
        }
    }

    /// The posterior predictive distribution of `y` at features `phi`, as
    /// [`RecursiveBlr::predict`] gives it for a model in this state (the
    /// same formula, bit for bit).
    ///
    /// [`RecursiveBlr::predict`]: crate::blr::RecursiveBlr::predict
    pub fn predict(&self, phi: &SVector<T, D>) -> Predictive<T> {
        Predictive::of_posterior(&self.mean, &self.covariance, self.a, self.b, phi)
    }

    /// Log posterior-predictive density of `y` at `phi`, as
    /// [`RecursiveBlr::log_predictive`] gives it for a model in this state.
    ///
    /// [`RecursiveBlr::log_predictive`]: crate::blr::RecursiveBlr::log_predictive
    pub fn log_predictive(&self, phi: &SVector<T, D>, y: T) -> T {
        self.predict(phi).log_density(y)
    }

    /// A prior with covariance factor `variance · I`, validated.
    pub fn isotropic(mean: SVector<T, D>, variance: T, a: T, b: T) -> Result<Self, BlrError> {
        let prior = Self {
            mean,
            covariance: SMatrix::<T, D, D>::identity() * variance,
            a,
            b,
        };
        prior.validate()?;
        Ok(prior)
    }

    /// Checks that every entry is finite, `P0` is symmetric (to a few ulps)
    /// and positive definite with a margin (every `LDLᵀ` pivot above
    /// `D·ε·P0ⱼⱼ`, i.e. a condition the scalar type can hold), `b > 0` and
    /// `a > 1`.
    ///
    /// Why `a > 1` and not just `a > 0`: the predictive distribution is a
    /// Student-t with `ν = 2a`, whose variance `scale²·ν/(ν − 2)` is finite
    /// only for `a > 1`. The SMPC propagates these variances to tighten its
    /// chance constraints; with `a ≤ 1` there is no variance to propagate
    /// and every tightened constraint would collapse. A model is therefore
    /// never built with `a ≤ 1` ([`BlrError::PriorShapeAtMostOne`]; `a ≤ 0`
    /// stays [`BlrError::PriorShapeNotPositive`]), and the update keeps
    /// `a > 1` ([`Forgetting::validate`]).
    ///
    /// [`Forgetting::validate`]: crate::blr::Forgetting::validate
    pub fn validate(&self) -> Result<(), BlrError> {
        let all_finite = self.mean.iter().all(|x| x.finite())
            && self.covariance.iter().all(|x| x.finite())
            && self.a.finite()
            && self.b.finite();
        if !all_finite {
            return Err(BlrError::PriorNotFinite);
        }
        if !(self.a > T::ZERO && self.b > T::ZERO) {
            return Err(BlrError::PriorShapeNotPositive);
        }
        // `a` is finite here, so this comparison is total.
        if self.a <= T::ONE {
            return Err(BlrError::PriorShapeAtMostOne);
        }
        let tol = T::EPSILON * T::of(8.0);
        for i in 0..D {
            for j in (i + 1)..D {
                let (upper, lower) = (self.covariance[(i, j)], self.covariance[(j, i)]);
                let scale = upper.abs().max(lower.abs());
                if (upper - lower).abs() > tol * scale {
                    return Err(BlrError::PriorNotSymmetric);
                }
            }
        }
        if !is_positive_definite(&symmetrised(&self.covariance)) {
            return Err(BlrError::PriorNotPositiveDefinite);
        }
        Ok(())
    }
}

//! The batch fit: the exact posterior of a set of samples from the normal
//! equations, how the initial online models are fitted to training data
//! (paper Sec. III-A3), and the reference the recursion is tested against.

use nalgebra::{Cholesky, SVector};

use super::error::BlrError;
use super::forgetting::{Anchor, Forgetting};
use super::guards::{GuardActivity, Guards};
use super::positive_definite::{is_positive_definite, symmetrised};
use super::prior::NigPrior;
use super::recursive::RecursiveBlr;
use crate::Scalar;

impl<T: Scalar, const D: usize> RecursiveBlr<T, D> {
    /// The posterior after `samples`, computed the batch way from the normal
    /// equations, independently of [`update`](Self::update):
    ///
    /// ```text
    /// Λ = P0⁻¹ + Σ φφᵀ,   m = Λ⁻¹(P0⁻¹m0 + Σ φy),   P = Λ⁻¹,
    /// a = a0 + n/2,       b = b0 + ½(Σ y² + m0ᵀP0⁻¹m0 − mᵀΛm)
    /// ```
    ///
    /// (Cholesky factorisations of `P0` and `Λ`). Every sample counts equally;
    /// `forgetting` only applies to later updates. This is how the initial
    /// values are fitted to training data (Sec. III-A3). The last bracket is
    /// analytically `Σ(y − φᵀm)² + (m − m0)ᵀP0⁻¹(m − m0) ≥ 0` but computed by
    /// cancellation, so fit in `f64` and [`cast`](Self::cast) for the device;
    /// a negative rounding result counts as `0` and `b` respects
    /// [`Guards::min_b`].
    pub fn from_batch<I>(
        prior: NigPrior<T, D>,
        forgetting: Forgetting<T>,
        samples: I,
    ) -> Result<Self, BlrError>
    where
        I: IntoIterator<Item = (SVector<T, D>, T)>,
    {
        prior.validate()?;
        forgetting.validate()?;
        let guards = Guards::for_prior(&prior);
        let prior_precision = Cholesky::new(symmetrised(&prior.covariance))
            .ok_or(BlrError::PriorNotPositiveDefinite)?
            .inverse();
        let mut precision = symmetrised(&prior_precision);
        let mut rhs = precision * prior.mean;
        let prior_quadratic = prior.mean.dot(&rhs);
        let mut sum_y2 = T::ZERO;
        let mut count: u64 = 0;
        for (phi, y) in samples {
            if !(y.finite() && phi.iter().all(|x| x.finite())) {
                return Err(BlrError::NonFiniteSample);
            }
            precision.ger(T::ONE, &phi, &phi, T::ONE);
            rhs.axpy(y, &phi, T::ONE);
            sum_y2 += y * y;
            count = count.saturating_add(1);
        }
        if count == 0 {
            return Err(BlrError::EmptyBatch);
        }
        if !(precision.iter().all(|x| x.finite()) && rhs.iter().all(|x| x.finite())) {
            return Err(BlrError::Overflow);
        }
        let factor = Cholesky::new(precision).ok_or(BlrError::DegenerateBatch)?;
        let mean = factor.solve(&rhs);
        let covariance = symmetrised(&factor.inverse());
        let a = prior.a + T::of(count as f64) * T::of(0.5);
        let residual = (sum_y2 + prior_quadratic - mean.dot(&rhs)).max(T::ZERO);
        let b = (prior.b + T::of(0.5) * residual).max(guards.min_b);
        let all_finite = mean.iter().all(|x| x.finite())
            && covariance.iter().all(|x| x.finite())
            && a.finite()
            && b.finite();
        if !all_finite {
            return Err(BlrError::Overflow);
        }
        if !is_positive_definite(&covariance) {
            return Err(BlrError::DegenerateBatch);
        }
        Ok(Self {
            mean,
            covariance,
            a,
            b,
            forgetting,
            inv_lambda_w: T::ONE / forgetting.weights,
            guards,
            activity: GuardActivity::default(),
            anchor: Anchor::NONE,
        })
    }
}

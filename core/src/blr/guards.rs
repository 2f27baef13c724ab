//! The bounds that keep the recursive update well defined forever, and the
//! counts of how often each acted (module docs of [`crate::blr`],
//! "Guards").

use nalgebra::SVector;

use super::error::BlrError;
use super::prior::NigPrior;
use crate::Scalar;

/// Bounds that keep the recursive update well defined forever (see the module
/// docs, "Guards").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guards<T: Scalar, const D: usize> {
    /// Forgetting inflates `Pᵢᵢ` only up to `max_variance[i]` (never deflates).
    pub max_variance: SVector<T, D>,
    /// Floor on the inverse-gamma scale `b`.
    pub min_b: T,
}

impl<T: Scalar, const D: usize> Guards<T, D> {
    /// The defaults for a prior: `max_variance[i] = max(P0ᵢᵢ, 1)`,
    /// `min_b = ε·b0`.
    ///
    /// The cap is the prior variance when the prior is vague (forgetting never
    /// makes the model more uncertain than knowing nothing), but at least `1`:
    /// a prior that is itself a tight posterior from training data must still
    /// leave room for the steady-state `P ≈ (1 − λ_w)·E[φφᵀ]⁻¹` that tracking
    /// needs. `1` assumes features scaled to order one; set other bounds with
    /// [`RecursiveBlr::with_guards`] otherwise.
    ///
    /// [`RecursiveBlr::with_guards`]: crate::blr::RecursiveBlr::with_guards
    pub fn for_prior(prior: &NigPrior<T, D>) -> Self {
        Self {
            max_variance: SVector::from_fn(|i, _| prior.covariance[(i, i)].max(T::ONE)),
            min_b: (T::EPSILON * prior.b).max(T::EPSILON * T::EPSILON),
        }
    }

    /// Checks that every bound is finite and strictly positive.
    pub fn validate(&self) -> Result<(), BlrError> {
        let ok = |x: T| x.finite() && x > T::ZERO;
        if self.max_variance.iter().all(|&x| ok(x)) && ok(self.min_b) {
            Ok(())
        } else {
            Err(BlrError::InvalidGuards)
        }
    }
}

/// How often each guard has acted since construction (saturating counts).
/// All zero means every update so far was the plain recursion of the module
/// docs (the exact weighted posterior when `λ_w = λ_σ`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GuardActivity {
    /// Updates where some `Pᵢᵢ` was held at its cap instead of inflated by `1/λ_w`.
    pub inflation_capped: u64,
    /// Updates where `P` needed the diagonal jitter to stay positive definite.
    pub covariance_repaired: u64,
    /// Updates where `b` was raised to its floor.
    pub noise_floored: u64,
}

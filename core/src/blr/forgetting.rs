//! How the model forgets: the exponential factors, their inflation of the
//! covariance (bounded by guard 1), and stabilised forgetting towards an
//! anchor (module docs of [`crate::blr`], "Exponential forgetting").

use nalgebra::{SMatrix, SVector};

use super::error::BlrError;
use super::positive_definite::symmetrised;
use crate::scalar::{self, Scalar};

/// Exponential forgetting factors (`1` = no forgetting): `λ_w` in `(0, 1]`,
/// `λ_σ` in `(½, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Forgetting<T> {
    /// `λ_w`: before each update `P ← P/λ_w` (bounded by [`Guards`]).
    ///
    /// [`Guards`]: crate::blr::Guards
    pub weights: T,
    /// `λ_σ`: before each update `(a, b) ← (λ_σ a, λ_σ b)`; with the update's
    /// `a ← a + ½`, `a` then settles at `1/(2(1 − λ_σ))` (`∞` for `λ_σ = 1`).
    pub noise: T,
}

impl<T: Scalar> Forgetting<T> {
    /// No forgetting: every sample counts equally (the exact batch posterior).
    pub fn none() -> Self {
        Self {
            weights: T::ONE,
            noise: T::ONE,
        }
    }

    /// Checks that both factors are finite, `λ_w` in `(0, 1]` and `λ_σ` in
    /// `(½, 1]`.
    ///
    /// Why `λ_σ > ½`: each update maps `a ↦ λ_σ·a + ½`, whose fixed point
    /// `1/(2(1 − λ_σ))` is above 1 exactly when `λ_σ > ½`. Then `a > 1`
    /// implies `λ_σ·a + ½ > λ_σ + ½ > 1`, so a model that starts with
    /// `a > 1` ([`NigPrior::validate`]) keeps `a > 1` after any sequence of
    /// updates, and its predictive variance stays finite. This survives
    /// rounding too: with `a ≥ 1 + u` and `λ_σ ≥ ½ + u/2` (`u` the spacing
    /// of the scalar type just above 1, so these are the closest
    /// representable values), the exact product is `λ_σ·a ≥ ½ + u`, a
    /// representable number, so the correctly rounded product is at least
    /// `½ + u` and the rounded sum at least `1 + u`.
    ///
    /// [`NigPrior::validate`]: crate::blr::NigPrior::validate
    pub fn validate(&self) -> Result<(), BlrError> {
        let ok = |l: T, lo: T| l.finite() && l > lo && l <= T::ONE;
        if ok(self.weights, T::ZERO) && ok(self.noise, T::of(0.5)) {
            Ok(())
        } else {
            Err(BlrError::InvalidForgetting)
        }
    }
}

impl<T: Scalar> Forgetting<T> {
    /// All zero (invalid; the blank state of an unconfigured controller).
    pub(crate) const fn zeroed() -> Self {
        Forgetting {
            weights: T::ZERO,
            noise: T::ZERO,
        }
    }
}

impl<T: Scalar> Default for Forgetting<T> {
    /// `λ_w = 0.99`, `λ_σ = 0.995`: memories of about 100 and 200 samples
    /// (10 s and 20 s at the paper's 10 Hz), fast enough to follow a terrain
    /// change "within seconds" while `σ²` moves more slowly than `w`.
    fn default() -> Self {
        Self {
            weights: T::of(0.99),
            noise: T::of(0.995),
        }
    }
}

/// Forgetting's inflation of `P` by `inv = 1/λ_w` (guard 1), each `Pᵢᵢ`
/// only up to its cap `max_variance[i]`. Returns whether a cap held some
/// coordinate back.
pub(super) fn inflate<T: Scalar, const D: usize>(
    inv: T,
    max_variance: &SVector<T, D>,
    covariance: &mut SMatrix<T, D, D>,
) -> bool {
    if inv == T::ONE {
        return false;
    }
    let mut factors = SVector::<T, D>::repeat(inv);
    let mut capped = false;
    for i in 0..D {
        let (variance, cap) = (covariance[(i, i)], max_variance[i]);
        if variance * inv > cap {
            capped = true;
            factors[i] = (cap / variance).max(T::ONE).min(inv);
        }
    }
    if !capped {
        *covariance *= inv;
        return false;
    }
    factors.apply(|f| *f = scalar::sqrt(*f));
    for j in 0..D {
        for i in 0..D {
            covariance[(i, j)] *= factors[i] * factors[j];
        }
    }
    true
}

/// Where stabilised forgetting pulls the weights back to
/// ([`RecursiveBlr::anchor_at_posterior`]): the anchor's information
/// `ρ P_a⁻¹` and information mean `ρ P_a⁻¹ m_a`, or nothing.
///
/// [`RecursiveBlr::anchor_at_posterior`]: crate::blr::RecursiveBlr::anchor_at_posterior
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Anchor<T: Scalar, const D: usize> {
    pub(super) active: bool,
    pub(super) information: SMatrix<T, D, D>,
    pub(super) information_mean: SVector<T, D>,
}

impl<T: Scalar, const D: usize> Anchor<T, D> {
    pub(super) const NONE: Self = Self {
        active: false,
        information: crate::scalar::zeros(),
        information_mean: crate::scalar::zeros(),
    };

    /// The anchor at a posterior `(mean, covariance)` with strength `ρ`
    /// (validated by the caller, not zero): `ρ P⁻¹` and `ρ P⁻¹ m`.
    pub(super) fn at(
        covariance: &SMatrix<T, D, D>,
        mean: &SVector<T, D>,
        strength: T,
    ) -> Result<Self, BlrError> {
        let information = covariance.try_inverse().ok_or(BlrError::Overflow)? * strength;
        if !information.iter().all(|x| x.finite()) {
            return Err(BlrError::Overflow);
        }
        Ok(Anchor {
            active: true,
            information_mean: information * *mean,
            information,
        })
    }

    /// Stabilised forgetting (Kulhavý and Zarrop) with factor `λ_w`
    /// (`lambda`): in information form,
    /// `Λ ← λ_w Λ + (1 − λ_w) Λ_a` and `Λm ← λ_w Λm + (1 − λ_w) Λ_a m_a`, so
    /// that without data the weights relax to the anchor's and `P` to
    /// `P_a/ρ` instead of growing without bound.
    pub(super) fn forget(
        &self,
        lambda: T,
        covariance: &mut SMatrix<T, D, D>,
        mean: &mut SVector<T, D>,
    ) -> Result<(), BlrError> {
        let keep = T::ONE - lambda;
        let information = covariance.try_inverse().ok_or(BlrError::Overflow)?;
        let blended = information * lambda + self.information * keep;
        let blended_mean = information * *mean * lambda + self.information_mean * keep;
        let forgotten = blended.try_inverse().ok_or(BlrError::Overflow)?;
        *covariance = symmetrised(&forgotten);
        *mean = *covariance * blended_mean;
        Ok(())
    }
}

//! Why a BLR operation was refused.

use core::fmt;

/// Why a BLR operation was refused. Whatever the error, the model's state is
/// unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlrError {
    /// A sample's features or target were NaN or infinite.
    NonFiniteSample,
    /// A prior entry (mean, covariance, `a` or `b`) was NaN or infinite.
    PriorNotFinite,
    /// The prior covariance factor `P0` was not symmetric.
    PriorNotSymmetric,
    /// The prior covariance factor `P0` was not positive definite.
    PriorNotPositiveDefinite,
    /// The prior's `a` or `b` was not strictly positive.
    PriorShapeNotPositive,
    /// The prior's `a` was positive but not above 1: the predictive
    /// Student-t (`ν = 2a ≤ 2`) would have no finite variance, which the
    /// chance constraints need (see [`NigPrior::validate`]).
    ///
    /// [`NigPrior::validate`]: crate::blr::NigPrior::validate
    PriorShapeAtMostOne,
    /// A forgetting factor was not finite, `λ_w` outside `(0, 1]` or `λ_σ`
    /// outside `(½, 1]` (see [`Forgetting::validate`]).
    ///
    /// [`Forgetting::validate`]: crate::blr::Forgetting::validate
    InvalidForgetting,
    /// A guard bound was not finite and strictly positive.
    InvalidGuards,
    /// [`RecursiveBlr::from_batch`] got no samples.
    ///
    /// [`RecursiveBlr::from_batch`]: crate::blr::RecursiveBlr::from_batch
    EmptyBatch,
    /// The batch normal equations could not be solved (the precision matrix
    /// was not numerically positive definite).
    DegenerateBatch,
    /// The update would have left `P` not positive definite even after the
    /// bounded diagonal repair: the sample carries more information than the
    /// scalar type can represent next to the current covariance.
    IllConditioned,
    /// The update (or a conversion) would have produced a non-finite value.
    Overflow,
}

impl fmt::Display for BlrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self {
            Self::NonFiniteSample => "sample features or target not finite",
            Self::PriorNotFinite => "prior not finite",
            Self::PriorNotSymmetric => "prior covariance factor not symmetric",
            Self::PriorNotPositiveDefinite => "prior covariance factor not positive definite",
            Self::PriorShapeNotPositive => "prior a or b not strictly positive",
            Self::PriorShapeAtMostOne => "prior a not above 1 (no finite predictive variance)",
            Self::InvalidForgetting => "forgetting factor outside (0, 1] (noise: (1/2, 1])",
            Self::InvalidGuards => "guard bounds not finite and positive",
            Self::EmptyBatch => "batch has no samples",
            Self::DegenerateBatch => "batch precision matrix not positive definite",
            Self::IllConditioned => "update would leave the covariance not positive definite",
            Self::Overflow => "result would not be finite",
        };
        f.write_str(what)
    }
}

impl core::error::Error for BlrError {}

//! Recursive Bayesian linear regression: the online model of paper
//! Sec. III-A3, eq. (10).
//!
//! Each channel of the robot's unknown dynamics is linear in its weights,
//!
//! ```text
//! y = φᵀ w + η,    η ~ N(0, σ²),    φ = [ξ'ᶠ, φ(s, ξ)ᵀ]ᵀ,
//! ```
//!
//! with both `w` and `σ²` unknown (σ² "unknown and slowly changing", Sec. II).
//! [`RecursiveBlr`] keeps the conjugate Normal-Inverse-Gamma posterior
//!
//! ```text
//! w | σ² ~ N(m, σ² P),    σ² ~ IG(a, b)
//! ```
//!
//! and updates it one sample at a time in `O(D²)` with no allocation, which is
//! what lets the robot adapt `w` and `σ²` to new terrain from its live stream.
//!
//! # Update (Bayes, eq. 10)
//!
//! For a sample `(φ, y)`: `e = y − φᵀm`, `s = 1 + φᵀPφ`, `k = Pφ/s`, then
//! `m ← m + k e`, `P ← P − s k kᵀ`, `a ← a + ½`, `b ← b + e²/(2s)`.
//! `s` is the predictive variance in units of `σ²`, so `e²/s` is the
//! standardised innovation. Without forgetting ([`Forgetting::none`]) this is
//! the exact posterior: it reproduces [`RecursiveBlr::from_batch`] on the
//! same samples.
//!
//! # Exponential forgetting
//!
//! Before each update `P ← P/λ_w` and `(a, b) ← (λ_σ a, λ_σ b)`
//! ([`Forgetting`]). The factors are separate because `σ²` drifts more
//! slowly than `w`; the defaults (`λ_w = 0.99`, `λ_σ = 0.995`) remember about
//! 10 s and 20 s of data at 10 Hz. What the state is after `n` samples
//! (guards inactive), from the recursions `P⁻¹ ← λ_w P⁻¹ + φφᵀ`,
//! `P⁻¹m ← λ_w P⁻¹m + φy`, `a ← λ_σ a + ½`, `b ← λ_σ b + e²/(2s)`:
//!
//! * `(m, P)` is exactly the Gaussian part of the posterior with sample `i`
//!   weighted by `λ_w^(n−i)` and the prior precision by `λ_w^n`:
//!   `P⁻¹ = λ_wⁿ P0⁻¹ + Σ λ_w^(n−i) φᵢφᵢᵀ`, `m` the minimiser of
//!   `Σ λ_w^(n−i) (yᵢ − φᵢᵀw)² + λ_wⁿ (w − m0)ᵀP0⁻¹(w − m0)`.
//! * `a = λ_σⁿ a0 + ½ Σ λ_σ^(n−i)` and
//!   `b = λ_σⁿ b0 + ½ Σ λ_σ^(n−i) eᵢ²/sᵢ`, where `eᵢ = yᵢ − φᵢᵀmᵢ₋₁` and
//!   `sᵢ = 1 + φᵢᵀ(Pᵢ₋₁/λ_w)φᵢ` are the one-step-ahead prediction errors of
//!   that `λ_w`-weighted fit: `σ²` is estimated from the `λ_σ`-discounted
//!   standardised innovations.
//!
//! When `λ_w = λ_σ = λ` the innovation sum equals the weighted residual sum
//! `Σ λ^(n−i)(yᵢ − φᵢᵀm)² + λⁿ(m − m0)ᵀP0⁻¹(m − m0)` (the usual
//! prediction-error decomposition), and the state is the exact posterior
//! under the weights `λ^(n−i)` (an effective memory of `1/(1 − λ)`
//! samples). When `λ_w ≠ λ_σ` the two parts weight the data differently:
//! the result is not the posterior of any one weighting of the samples, but
//! a `λ_w`-weighted conditional Gaussian for `w` combined with a
//! `λ_σ`-discounted inverse-gamma for `σ²`.
//!
//! # Guards (why and when they act)
//!
//! Forgetting without excitation (for example `φ = 0` while the robot stands,
//! or a constant `φ` while it cruises) inflates `P` by `1/λ_w` per sample in
//! every direction the data does not inform: covariance wind-up, which
//! overflows `f32` within minutes and ruins the conditioning long before. The
//! update therefore carries three guards ([`Guards`]), each of which only ever
//! makes `P` larger in the positive semi-definite order or holds it, so `P`
//! stays symmetric positive definite:
//!
//! 1. **Bounded inflation.** Forgetting inflates diagonal entry `i` of `P` only
//!    while it stays within [`Guards::max_variance`]`[i]`: the inflation is the
//!    congruence `P ← S P S` with `S = diag(√fᵢ)`, `fᵢ = min(1/λ_w, max(1,
//!    capᵢ/Pᵢᵢ))`. A congruence with a positive diagonal keeps `P` positive
//!    definite exactly, and coordinates below their cap keep forgetting at the
//!    full rate. Downdates never increase the diagonal, so every `Pᵢᵢ` stays at
//!    most `max(capᵢ, Pᵢᵢ at construction)` forever (up to guard 2's jitter of
//!    a few ulps of `tr P`), and with it every entry, `|Pᵢⱼ| ≤ √(PᵢᵢPⱼⱼ)`.
//! 2. **Symmetric downdate and a positive-definiteness check.** Only the upper
//!    triangle of the downdate is computed and mirrored, so `P` is exactly
//!    symmetric. The result must then pass an `LDLᵀ` factorisation with every
//!    pivot above `D·ε·Pⱼⱼ`. When rounding has eaten the margin (information in
//!    one direction beyond what the precision can hold), a jitter
//!    `δ = D·ε·tr(P)` is added to the diagonal, growing ×4 per attempt, at most
//!    [`MAX_REPAIRS`] times; if that still fails the sample is rejected with
//!    [`BlrError::IllConditioned`] and the state is left unchanged.
//! 3. **Noise floor.** `b ≥` [`Guards::min_b`] `> 0`, so forgetting with
//!    perfect data cannot drive `σ²` to zero or `b` to underflow.
//!
//! With the guards inactive — every `Pᵢᵢ/λ_w` within its cap, no repair
//! needed, `b` above its floor — the state is the one described under
//! "Exponential forgetting" (the exact weighted posterior when
//! `λ_w = λ_σ`); [`RecursiveBlr::guard_activity`] counts how
//! often each guard acted. A sample whose update would be non-finite is
//! rejected ([`BlrError::Overflow`]) without changing the state.
//!
//! # Predictive distribution
//!
//! At features `φ` the posterior predictive of `y` is Student-t with
//! `ν = 2a` degrees of freedom, location `φᵀm` and scale² `(b/a)(1 + φᵀPφ)`
//! ([`Predictive`]); its log density ([`RecursiveBlr::log_predictive`]) is the
//! per-sample likelihood the model selection of eq. (17) works with.
//!
//! # Example
//!
//! ```
//! use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
//! use nalgebra::Vector2;
//!
//! // y = 0.8 φ₁ + 0.1 φ₂ (+ noise), a vague prior on w.
//! let prior = NigPrior::isotropic(Vector2::zeros(), 10.0, 2.0, 0.02)?;
//! let mut blr = RecursiveBlr::new(prior, Forgetting::default())?;
//! for i in 0..200 {
//!     let t = i as f64 * 0.1;
//!     let phi = Vector2::new(t.sin(), 1.0);
//!     let y = 0.8 * phi[0] + 0.1 + 0.01 * (7.0 * t).cos();
//!     blr.update(&phi, y)?;
//! }
//! assert!((blr.weights()[0] - 0.8).abs() < 0.02);
//! let p = blr.predict(&Vector2::new(0.5, 1.0));
//! assert!((p.mean - 0.5).abs() < 0.02 && p.variance > 0.0);
//! # Ok::<(), infeat::blr::BlrError>(())
//! ```

use core::fmt;

use nalgebra::{Cholesky, SMatrix, SVector};

use crate::scalar::{self, Scalar};

/// How many times a covariance that lost positive definiteness to rounding is
/// repaired with a growing diagonal jitter before the sample is rejected.
pub const MAX_REPAIRS: u32 = 6;

/// Above this `a` the log-gamma ratio of the Student-t density is evaluated by
/// its asymptotic series: `lgamma(a+½) − lgamma(a)` loses about
/// `a·ln(a)·ε` to cancellation (a whole unit in `f32` at `a ≈ 10⁶`), while the
/// series truncated after five terms is below `10⁻¹⁶` relative from here on.
const LGAMMA_SERIES_FROM: f64 = 20.0;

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
    PriorShapeAtMostOne,
    /// A forgetting factor was not finite, `λ_w` outside `(0, 1]` or `λ_σ`
    /// outside `(½, 1]` (see [`Forgetting::validate`]).
    InvalidForgetting,
    /// A guard bound was not finite and strictly positive.
    InvalidGuards,
    /// [`RecursiveBlr::from_batch`] got no samples.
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

/// Normal-Inverse-Gamma distribution of `(w, σ²)`: `w | σ² ~ N(mean, σ²·covariance)`,
/// `σ² ~ IG(a, b)`. Used as the prior, and equally to hand a posterior over
/// ([`RecursiveBlr::posterior`]). A valid one has `a > 1`, so that its
/// predictive Student-t has a finite variance ([`validate`](Self::validate)).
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

/// Exponential forgetting factors (`1` = no forgetting): `λ_w` in `(0, 1]`,
/// `λ_σ` in `(½, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Forgetting<T> {
    /// `λ_w`: before each update `P ← P/λ_w` (bounded by [`Guards`]).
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
    pub variance: T,
    /// Squared scale of the Student-t, `(b/a)(1 + φᵀPφ)`.
    pub scale2: T,
    /// Degrees of freedom `ν = 2a`.
    pub dof: T,
}

impl<T: Scalar> Predictive<T> {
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

/// Recursive Bayesian linear regression with a Normal-Inverse-Gamma posterior
/// over `D` weights and the noise variance (see the module docs).
///
/// Invariant: `a > 1` from construction on and after every update, so the
/// predictive distribution always has a finite variance, which the SMPC's
/// chance constraints propagate. Construction refuses `a ≤ 1`
/// ([`NigPrior::validate`]) and a noise forgetting `λ_σ ≤ ½`, the factors
/// under which the update could drive `a` to 1 or below
/// ([`Forgetting::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RecursiveBlr<T: Scalar, const D: usize> {
    mean: SVector<T, D>,
    covariance: SMatrix<T, D, D>,
    a: T,
    b: T,
    forgetting: Forgetting<T>,
    inv_lambda_w: T,
    guards: Guards<T, D>,
    activity: GuardActivity,
    anchor: Anchor<T, D>,
}

/// Where stabilised forgetting pulls the weights back to
/// ([`RecursiveBlr::anchor_at_posterior`]): the anchor's information
/// `ρ P_a⁻¹` and information mean `ρ P_a⁻¹ m_a`, or nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Anchor<T: Scalar, const D: usize> {
    active: bool,
    information: SMatrix<T, D, D>,
    information_mean: SVector<T, D>,
}

impl<T: Scalar, const D: usize> Anchor<T, D> {
    const NONE: Self = Self {
        active: false,
        information: crate::scalar::zeros(),
        information_mean: crate::scalar::zeros(),
    };
}

impl<T: Scalar, const D: usize> RecursiveBlr<T, D> {
    /// All zero: no model at all (the blank state of an unconfigured
    /// controller, replaced before any use).
    pub(crate) const fn zeroed() -> Self {
        RecursiveBlr {
            mean: crate::scalar::zeros(),
            covariance: crate::scalar::zeros(),
            a: T::ZERO,
            b: T::ZERO,
            forgetting: Forgetting::zeroed(),
            inv_lambda_w: T::ZERO,
            guards: Guards {
                max_variance: crate::scalar::zeros(),
                min_b: T::ZERO,
            },
            activity: GuardActivity {
                inflation_capped: 0,
                covariance_repaired: 0,
                noise_floored: 0,
            },
            anchor: Anchor::NONE,
        }
    }
}

impl<T: Scalar, const D: usize> RecursiveBlr<T, D> {
    /// Starts from a prior (or any NIG posterior) with [`Guards::for_prior`].
    ///
    /// `P0` is stored symmetrised (its upper triangle mirrored).
    pub fn new(prior: NigPrior<T, D>, forgetting: Forgetting<T>) -> Result<Self, BlrError> {
        prior.validate()?;
        forgetting.validate()?;
        let guards = Guards::for_prior(&prior);
        Ok(Self {
            mean: prior.mean,
            covariance: symmetrised(&prior.covariance),
            a: prior.a,
            b: prior.b,
            forgetting,
            inv_lambda_w: T::ONE / forgetting.weights,
            guards,
            activity: GuardActivity::default(),
            anchor: Anchor::NONE,
        })
    }

    /// Replaces the guards (validated); the state is untouched.
    pub fn with_guards(mut self, guards: Guards<T, D>) -> Result<Self, BlrError> {
        guards.validate()?;
        self.guards = guards;
        Ok(self)
    }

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

    /// Absorbs one sample `(φ, y)`: forgetting, then the rank-one posterior
    /// update (module docs), then the guards. `a` stays above 1
    /// ([`Forgetting::validate`]).
    ///
    /// A non-finite `φ` or `y` is rejected with [`BlrError::NonFiniteSample`];
    /// an update that would overflow or could not keep `P` positive definite is
    /// rejected too. On any error the state is unchanged, bit for bit.
    pub fn update(&mut self, phi: &SVector<T, D>, y: T) -> Result<(), BlrError> {
        if !(y.finite() && phi.iter().all(|x| x.finite())) {
            return Err(BlrError::NonFiniteSample);
        }
        let mut covariance = self.covariance;
        let mut prior_mean = self.mean;
        // Anchored forgetting, or the plain inflation where there is no
        // anchor or its inversions fail (a `P` too ill-conditioned to
        // invert in this precision): the model keeps learning either way.
        let anchored = self.anchor.active
            && self
                .forget_towards_anchor(&mut covariance, &mut prior_mean)
                .is_ok();
        let capped = !anchored && self.inflate(&mut covariance);
        let a = self.forgetting.noise * self.a + T::of(0.5);
        let b_forgotten = self.forgetting.noise * self.b;

        let gain_unscaled = covariance * phi; // Pφ
        let innovation_variance = T::ONE + phi.dot(&gain_unscaled); // s
        let innovation = y - phi.dot(&prior_mean); // e
        let gain = gain_unscaled / innovation_variance; // k
        let mean = prior_mean + gain * innovation;
        // P − s k kᵀ = P − (Pφ) kᵀ, upper triangle mirrored so P stays exactly symmetric.
        for j in 0..D {
            for i in 0..=j {
                let value = covariance[(i, j)] - gain_unscaled[i] * gain[j];
                covariance[(i, j)] = value;
                covariance[(j, i)] = value;
            }
        }
        let mut b =
            b_forgotten + innovation * innovation / (innovation_variance + innovation_variance);
        let floored = b < self.guards.min_b;
        if floored {
            b = self.guards.min_b;
        }
        let all_finite = innovation_variance.finite()
            && a.finite()
            && b.finite()
            && mean.iter().all(|x| x.finite())
            && covariance.iter().all(|x| x.finite());
        if !all_finite {
            return Err(BlrError::Overflow);
        }
        let repaired = repair_positive_definite(&mut covariance)?;

        self.mean = mean;
        self.covariance = covariance;
        self.a = a;
        self.b = b;
        let bump = |count: &mut u64, happened: bool| {
            if happened {
                *count = count.saturating_add(1);
            }
        };
        bump(&mut self.activity.inflation_capped, capped);
        bump(&mut self.activity.covariance_repaired, repaired);
        bump(&mut self.activity.noise_floored, floored);
        Ok(())
    }

    /// Stabilised forgetting (Kulhavý and Zarrop): in information form,
    /// `Λ ← λ_w Λ + (1 − λ_w) Λ_a` and `Λm ← λ_w Λm + (1 − λ_w) Λ_a m_a`, so
    /// that without data the weights relax to the anchor's and `P` to
    /// `P_a/ρ` instead of growing without bound.
    fn forget_towards_anchor(
        &self,
        covariance: &mut SMatrix<T, D, D>,
        mean: &mut SVector<T, D>,
    ) -> Result<(), BlrError> {
        let lambda = self.forgetting.weights;
        let keep = T::ONE - lambda;
        let information = covariance.try_inverse().ok_or(BlrError::Overflow)?;
        let blended = information * lambda + self.anchor.information * keep;
        let blended_mean = information * *mean * lambda + self.anchor.information_mean * keep;
        let forgotten = blended.try_inverse().ok_or(BlrError::Overflow)?;
        *covariance = symmetrised(&forgotten);
        *mean = *covariance * blended_mean;
        Ok(())
    }

    /// Anchors stabilised forgetting at the current posterior with strength
    /// `ρ ∈ (0, 1]`: from the next update on, forgetting pulls the weights
    /// back towards today's mean with `ρ` times today's information, instead
    /// of only inflating `P`, so that weights a stretch without excitation
    /// cannot move drift back to where the data put them. `ρ = 0` removes
    /// the anchor.
    ///
    /// # Errors
    /// [`BlrError::InvalidForgetting`] unless `ρ ∈ [0, 1]`;
    /// [`BlrError::Overflow`] if `P` cannot be inverted.
    pub fn anchor_at_posterior(&mut self, strength: T) -> Result<(), BlrError> {
        if !(strength.finite() && strength >= T::ZERO && strength <= T::ONE) {
            return Err(BlrError::InvalidForgetting);
        }
        if strength == T::ZERO {
            self.anchor = Anchor::NONE;
            return Ok(());
        }
        let information = self.covariance.try_inverse().ok_or(BlrError::Overflow)? * strength;
        if !information.iter().all(|x| x.finite()) {
            return Err(BlrError::Overflow);
        }
        self.anchor = Anchor {
            active: true,
            information_mean: information * self.mean,
            information,
        };
        Ok(())
    }

    /// Whether forgetting is anchored ([`RecursiveBlr::anchor_at_posterior`]).
    pub fn is_anchored(&self) -> bool {
        self.anchor.active
    }

    /// Forgetting's inflation of `P` (guard 1). Returns whether a cap held
    /// some coordinate back.
    fn inflate(&self, covariance: &mut SMatrix<T, D, D>) -> bool {
        let inv = self.inv_lambda_w;
        if inv == T::ONE {
            return false;
        }
        let mut factors = SVector::<T, D>::repeat(inv);
        let mut capped = false;
        for i in 0..D {
            let (variance, cap) = (covariance[(i, i)], self.guards.max_variance[i]);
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

    /// The posterior predictive distribution of `y` at features `phi`
    /// (non-finite `phi` gives non-finite fields).
    pub fn predict(&self, phi: &SVector<T, D>) -> Predictive<T> {
        let quadratic = phi.dot(&(self.covariance * phi));
        let spread = T::ONE + quadratic;
        Predictive {
            mean: phi.dot(&self.mean),
            variance: (self.noise_variance() * spread).min(T::MAX),
            scale2: self.b / self.a * spread,
            dof: self.a + self.a,
        }
    }

    /// Log posterior-predictive density of `y` at `phi` (Student-t; see
    /// [`Predictive::log_density`]): the per-sample log-likelihood for online
    /// model selection.
    pub fn log_predictive(&self, phi: &SVector<T, D>, y: T) -> T {
        self.predict(phi).log_density(y)
    }

    /// Posterior mean `m` of the weights.
    pub fn weights(&self) -> &SVector<T, D> {
        &self.mean
    }

    /// Posterior mean of `σ²`, `b/(a − 1)`, which exists because `a > 1`
    /// always holds (see [`NigPrior::validate`]); saturates at `T::MAX` where
    /// it overflows.
    pub fn noise_variance(&self) -> T {
        (self.b / (self.a - T::ONE)).min(T::MAX)
    }

    /// Covariance factor `P` (the weights' covariance in units of `σ²`).
    pub fn covariance_factor(&self) -> &SMatrix<T, D, D> {
        &self.covariance
    }

    /// Marginal posterior covariance of the weights, `E[σ²]·P = b/(a − 1)·P`
    /// (entries saturate at `±T::MAX` where they overflow).
    pub fn weight_covariance(&self) -> SMatrix<T, D, D> {
        let sigma2 = self.noise_variance();
        self.covariance
            .map(|p| (p * sigma2).max(-T::MAX).min(T::MAX))
    }

    /// Inverse-gamma shape `a`.
    pub fn a(&self) -> T {
        self.a
    }

    /// Inverse-gamma scale `b`.
    pub fn b(&self) -> T {
        self.b
    }

    /// The current state as a Normal-Inverse-Gamma distribution (for example
    /// to store it, or to use it as the prior of another model).
    pub fn posterior(&self) -> NigPrior<T, D> {
        NigPrior {
            mean: self.mean,
            covariance: self.covariance,
            a: self.a,
            b: self.b,
        }
    }

    /// The forgetting factors in use.
    pub fn forgetting(&self) -> Forgetting<T> {
        self.forgetting
    }

    /// Changes the forgetting factors from the next update on (validated;
    /// unchanged on error).
    pub fn set_forgetting(&mut self, forgetting: Forgetting<T>) -> Result<(), BlrError> {
        forgetting.validate()?;
        self.forgetting = forgetting;
        self.inv_lambda_w = T::ONE / forgetting.weights;
        Ok(())
    }

    /// The guards in use.
    pub fn guards(&self) -> &Guards<T, D> {
        &self.guards
    }

    /// How often each guard has acted.
    pub fn guard_activity(&self) -> GuardActivity {
        self.activity
    }

    /// The same model in another scalar type (typically fitted in `f64` on
    /// the host, run in `f32` on the device). The result is re-validated in
    /// `U`: [`BlrError::Overflow`] if a value does not fit, an invalid-prior
    /// error if `P` is no longer positive definite after rounding (or `a`
    /// rounds to 1, [`BlrError::PriorShapeAtMostOne`]; likewise
    /// [`BlrError::InvalidForgetting`] for a `λ_σ` that rounds to ½). A `min_b`
    /// that underflows in `U` becomes `U::EPSILON·b`.
    pub fn cast<U: Scalar>(&self) -> Result<RecursiveBlr<U, D>, BlrError> {
        let to = |x: T| U::of(x.to_f64());
        let posterior = NigPrior {
            mean: self.mean.map(to),
            covariance: self.covariance.map(to),
            a: to(self.a),
            b: to(self.b),
        };
        if posterior.validate() == Err(BlrError::PriorNotFinite) {
            return Err(BlrError::Overflow);
        }
        let forgetting = Forgetting {
            weights: to(self.forgetting.weights),
            noise: to(self.forgetting.noise),
        };
        let mut min_b = to(self.guards.min_b);
        if !(min_b.finite() && min_b > U::ZERO) {
            min_b = U::EPSILON * posterior.b;
        }
        let guards = Guards {
            max_variance: self.guards.max_variance.map(to),
            min_b,
        };
        let mut converted = RecursiveBlr::new(posterior, forgetting)?.with_guards(guards)?;
        converted.activity = self.activity;
        converted.anchor = Anchor {
            active: self.anchor.active,
            information: self.anchor.information.map(to),
            information_mean: self.anchor.information_mean.map(to),
        };
        Ok(converted)
    }
}

/// `M` with its upper triangle mirrored onto the lower one.
fn symmetrised<T: Scalar, const D: usize>(m: &SMatrix<T, D, D>) -> SMatrix<T, D, D> {
    SMatrix::from_fn(|i, j| if i <= j { m[(i, j)] } else { m[(j, i)] })
}

/// `LDLᵀ` test (no square roots) that a symmetric `P` is positive definite
/// with a margin: every pivot above `D·ε·Pⱼⱼ`. Hand-written because it runs in
/// every update, where a full Cholesky factor would be wasted work.
fn is_positive_definite<T: Scalar, const D: usize>(p: &SMatrix<T, D, D>) -> bool {
    let margin = T::EPSILON * T::of(D as f64);
    // Column j of `work` holds L (below the diagonal) and the pivot d_j.
    let mut work = *p;
    for j in 0..D {
        let mut pivot = work[(j, j)];
        for k in 0..j {
            pivot -= work[(j, k)] * work[(j, k)] * work[(k, k)];
        }
        if !(pivot.finite() && pivot > margin * p[(j, j)]) {
            return false;
        }
        work[(j, j)] = pivot;
        for i in (j + 1)..D {
            let mut entry = work[(i, j)];
            for k in 0..j {
                entry -= work[(i, k)] * work[(j, k)] * work[(k, k)];
            }
            work[(i, j)] = entry / pivot;
        }
    }
    true
}

/// Guard 2: checks `P` and, if rounding has cost it positive definiteness,
/// adds a growing diagonal jitter (bounded attempts). Returns whether a repair
/// was needed; `Err` leaves `covariance` in an unspecified state, which the
/// caller discards.
fn repair_positive_definite<T: Scalar, const D: usize>(
    covariance: &mut SMatrix<T, D, D>,
) -> Result<bool, BlrError> {
    if is_positive_definite(covariance) {
        return Ok(false);
    }
    let trace = covariance.trace();
    if !(trace.finite() && trace > T::ZERO) {
        return Err(BlrError::IllConditioned);
    }
    let mut jitter = trace * T::EPSILON * T::of(D as f64);
    for _ in 0..MAX_REPAIRS {
        for i in 0..D {
            covariance[(i, i)] += jitter;
        }
        if is_positive_definite(covariance) {
            return Ok(true);
        }
        jitter *= T::of(4.0);
    }
    Err(BlrError::IllConditioned)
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
    fn positive_definite_check_rejects_indefinite_and_accepts_spd() {
        let spd = nalgebra::Matrix2::new(2.0f64, 1.0, 1.0, 2.0);
        let indefinite = nalgebra::Matrix2::new(1.0f64, 2.0, 2.0, 1.0);
        assert!(is_positive_definite(&spd));
        assert!(!is_positive_definite(&indefinite));
        assert!(!is_positive_definite(&nalgebra::Matrix2::<f64>::zeros()));
    }
}

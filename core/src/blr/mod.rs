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

// The prior, the guards and the forgetting factors are below the model;
// the positive-definiteness check is below them all. The model's update
// and queries are `recursive`, its batch fit `batch`.
mod batch;
mod error;
mod forgetting;
mod guards;
mod positive_definite;
mod predictive;
mod prior;
mod recursive;

pub use error::BlrError;
pub use forgetting::Forgetting;
pub use guards::{GuardActivity, Guards};
pub use positive_definite::MAX_REPAIRS;
pub(crate) use predictive::ln_gamma_ratio_half;
pub use predictive::Predictive;
pub use prior::NigPrior;
pub use recursive::RecursiveBlr;

//! Chance-constraint tightening (paper eq. 15–16): a constraint `x ≤ x̄` on
//! a predicted quantity with mean `μ` holds with probability at least
//! `1 − ε` when `μ ≤ x̄ − q`, `q` the `1 − ε` quantile of `x − μ`.
//!
//! # Which distribution, and a quantile of what
//!
//! The online model's predictive distribution is a Student-t with `ν = 2a`
//! degrees of freedom and squared *scale* `(b/a)(1 + φᵀPφ)`; its variance
//! is `scale²·ν/(ν − 2)` ([`crate::blr::Predictive`]). Right after start-up
//! (few samples, small `ν`) its tails are heavier than a Gaussian's and a
//! Gaussian quantile would be overconfident, so the tightening uses the
//! Student-t quantile `t_{1−ε,ν}` ([`tightening`]).
//!
//! That quantile is in units of the t's **scale**, not of its standard
//! deviation: `x − μ = scale·T` with `T` standard Student-t, so the margin
//! is `t_{1−ε,ν}·scale`. The SMPC propagates *variances* (covariance
//! propagation needs second moments), so what it holds is a standard
//! deviation `σ = scale·√(ν/(ν − 2))`, and the margin in units of `σ` is
//!
//! ```text
//! k(ε, ν) = t_{1−ε,ν}·√((ν − 2)/ν)        (ν > 2)
//! ```
//!
//! ([`std_tightening`]). Multiplying `σ` by `t_{1−ε,ν}` itself would
//! overstate the margin by `√(ν/(ν − 2))` (29 % at `ν = 5`). For `ν ≤ 2` the
//! t has no standard deviation, which is why the online model keeps `a > 1`
//! ([`crate::blr::NigPrior::validate`]).
//!
//! Within one channel the noise of every future step shares the same
//! unknown `σ²`, so a linear combination of them is again Student-t with
//! the same `ν` and `k(ε, ν)` is exact for it. Where quantities of different
//! tails add up (the two channels with their own `ν`, a Gaussian initial
//! state covariance), the SMPC takes the largest of the components' `k`,
//! the Gaussian `z_{1−ε}` included (see `Smpc::quantile_for`): conservative
//! as long as the multiplier of a sum lies between its components' (a
//! heuristic, not a theorem; `tests/tests/properties/chance.rs` checks it by Monte
//! Carlo for a Gaussian plus a `t₅` of equal variance). Note that
//! `k` is not monotone in `ν`: at `ε = 0.05` it is below the Gaussian
//! `1.645` for every `ν` (heavy tails put the mass far out but inflate the
//! variance more), at `ε = 0.01` it is above `2.326` for small `ν`.
//!
//! # Accuracy
//!
//! The Gaussian quantile uses Acklam's rational approximation refined by one
//! Halley step (relative error below 1e-12 in `f64`).
//!
//! The Student-t quantile ([`student_t_quantile_status`]) is computed in
//! `f64` and only then rounded to `T`:
//!
//! * `ν = 1` and `ν = 2` in closed form, `cot(π(1 − p))` and
//!   `(2p − 1)/√(2p(1 − p))`;
//! * `ν > 10⁴` by the Cornish–Fisher expansion to `ν⁻⁴`
//!   (Abramowitz–Stegun 26.7.5), whose error falls like `ν⁻⁵` (measured
//!   below `1e-13` relative there, see below);
//! * any other `ν` from the starting value of Hill (1970, Algorithm 396),
//!   refined by safeguarded Halley iterations on the upper tail
//!   `Q(t) = ½ I_{ν/(ν+t²)}(ν/2, ½)`, the regularised incomplete beta
//!   function evaluated by its continued fraction (modified Lentz, at most
//!   [`MAX_BETA_TERMS`] terms). The iterate is kept inside a bracket that
//!   starts as `[z_p, cot(π(1 − p))]` (the Gaussian and the Cauchy quantile,
//!   between which every `t_{p,ν}` with `ν ≥ 1` lies) and is bisected
//!   whenever a Halley step leaves it; at most [`MAX_QUANTILE_ITERATIONS`]
//!   iterations. Should the continued fraction or the iteration not
//!   converge, the upper end of the bracket is returned, which is never
//!   below the true quantile, and the status says so.
//!
//! Measured in `f64` against `mpmath` references (40-digit arithmetic, the
//! root of the regularised incomplete beta function): on 642 points, a grid
//! of 22 `ν` from 1 to 10⁵ (integer and not) times 11 `p` from `0.5 + 10⁻⁶`
//! to `1 − 10⁻⁹` plus 400 random `(ν, p)` with `ν` log-uniform in
//! `[1, 10⁵]` and `1 − p` log-uniform in `[10⁻⁹, ½]`, and at the mirrored
//! `1 − p`, the largest relative error is `8.4e-14` and the fallback never
//! acted. In `f32` the result is the `f64` one rounded (within `6e-8`
//! relative). `tests/tests/properties/chance.rs` guards this with tabulated values,
//! 24 of these references (to `1e-12`) and a round trip through a CDF the
//! test integrates itself. A call costs about 2–5 µs on a desktop CPU; it
//! is all `f64`, which a Cortex-M4F emulates in software, so it is much
//! slower there. The SMPC calls it at most once per channel and sample
//! (not at all while both channels' `ν` stay the bits they were the sample
//! before: it keeps the last multiplier) through a
//! [`StdTightening`], which keeps what depends on `ε` alone (the Gaussian
//! and Cauchy quantiles bracketing the iteration, the Gaussian multiplier
//! itself) from its configuration on; within a call the `ln Γ` ratios of
//! `ν` are evaluated once, not at every step of the iteration.
//!
//! Non-integer `ν < 1` is clamped to `1` (conservative: the quantile falls
//! with `ν`); a NaN `ν` gives the Cauchy quantile for the same reason.

use crate::blr::ln_gamma_ratio_half;
use crate::scalar::{exp, ln, sqrt};
use crate::Scalar;

/// Terms of the incomplete-beta continued fraction before it counts as not
/// converged. It needs `O(√ν)` terms where it converges slowest, at the
/// largest `ν` it is used for (`10⁴`); the cap was never reached on the
/// measurement points of the module docs.
pub const MAX_BETA_TERMS: u32 = 2000;

/// Safeguarded Halley iterations of the Student-t quantile before it gives
/// up. Hill's start is good to about three digits and Halley's method
/// converges cubically, so a handful suffice; the rest is room for
/// bisection steps should a Halley step leave the bracket.
pub const MAX_QUANTILE_ITERATIONS: u32 = 60;

/// Above this `ν` the Student-t quantile is the Cornish–Fisher expansion.
const NU_EXPANSION: f64 = 1e4;

/// The standard normal CDF `Φ(x)`, via `erfc` from libm-equivalent series.
fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / core::f64::consts::SQRT_2)
}

/// `Φ⁻¹(p)` for `p` in `(0, 1)`; `±∞`-free: `p` is clamped to
/// `[1e-15, 1 − 1e-15]`.
pub fn gaussian_quantile<T: Scalar>(p: T) -> T {
    T::of(gaussian_quantile_f64(p.to_f64()))
}

fn gaussian_quantile_f64(p: f64) -> f64 {
    // Acklam's coefficients.
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-03,
        3.224671290700398e-01,
        2.445134137142996e+00,
        3.754408661907416e+00,
    ];
    let p = if p.is_nan() {
        0.5
    } else {
        p.clamp(1e-15, 1.0 - 1e-15)
    };
    let low = 0.02425;
    let x = if p < low {
        let q = sqrt(-2.0 * ln(p));
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = sqrt(-2.0 * ln(1.0 - p));
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    // One Halley step on Φ(x) − p brings the 1e-9 approximation to full
    // precision; near the median as `½·erf(x/√2) − (p − ½)` (`p − ½` exact
    // there), since `Φ(x) − p` would cancel to an absolute 1e-16.
    let e = if (0.25..=0.75).contains(&p) {
        0.5 * libm::erf(x / core::f64::consts::SQRT_2) - (p - 0.5)
    } else {
        normal_cdf(x) - p
    };
    let u = e * sqrt(2.0 * core::f64::consts::PI) * exp(x * x / 2.0);
    x - u / (1.0 + x * u / 2.0)
}

/// How [`student_t_quantile_status`] obtained its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QuantileStatus {
    /// Closed form (`ν = 1`, `ν = 2`, `p = ½`) or the Gaussian limit.
    Exact,
    /// The Cornish–Fisher expansion, for `ν` above `10⁴`.
    Expansion,
    /// The Halley iteration converged (to a relative step of `1e-15`).
    Converged,
    /// The continued fraction or the iteration did not converge; the value
    /// is the upper end of the bracket, at least the true quantile.
    Conservative,
}

/// The `p` quantile of a Student-t distribution with `nu` degrees of freedom
/// (module docs: `nu` clamped to at least 1, `nu = ∞` gives the Gaussian
/// quantile, `p` clamped to `[1e-15, 1 − 1e-15]`).
pub fn student_t_quantile<T: Scalar>(p: T, nu: T) -> T {
    student_t_quantile_status(p, nu).0
}

/// [`student_t_quantile`] with the way it was computed.
pub fn student_t_quantile_status<T: Scalar>(p: T, nu: T) -> (T, QuantileStatus) {
    let (q, status) = student_t_quantile_f64(p.to_f64(), nu.to_f64());
    (T::of(q), status)
}

fn student_t_quantile_f64(p: f64, nu: f64) -> (f64, QuantileStatus) {
    student_t_quantile_with(&Tails::new(p), nu)
}

/// What a Student-t quantile at `p` needs of `p` alone: the clamped `p`,
/// its smaller tail `alpha` with the sign to restore, and the Gaussian and
/// Cauchy quantiles that bracket every `t_{p,ν}` (the SMPC's `p` is fixed by
/// its `ε`, so it computes them once: in software `f64` they cost as much
/// as the quantile's own iteration).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tails {
    p: f64,
    alpha: f64,
    sign: f64,
    /// `Φ⁻¹(p)`, the quantile for `ν ≥ 10¹²`.
    gaussian_p: f64,
    /// `Φ⁻¹(alpha)`.
    gaussian_alpha: f64,
    /// `cot(π·alpha)`.
    cauchy: f64,
}

impl Tails {
    fn new(p: f64) -> Self {
        let p = if p.is_nan() {
            0.5
        } else {
            p.clamp(1e-15, 1.0 - 1e-15)
        };
        // Work with the smaller tail `alpha`, exact for p ≥ ½ (Sterbenz), and
        // restore the sign at the end: the t is symmetric.
        let (alpha, sign) = if p >= 0.5 { (1.0 - p, 1.0) } else { (p, -1.0) };
        Tails {
            p,
            alpha,
            sign,
            gaussian_p: gaussian_quantile_f64(p),
            gaussian_alpha: gaussian_quantile_f64(alpha),
            cauchy: cauchy_upper_quantile(alpha),
        }
    }

    /// All zero: what a `static` controller holds before its configuration.
    const fn zeroed() -> Self {
        Tails {
            p: 0.0,
            alpha: 0.0,
            sign: 0.0,
            gaussian_p: 0.0,
            gaussian_alpha: 0.0,
            cauchy: 0.0,
        }
    }
}

fn student_t_quantile_with(tails: &Tails, nu: f64) -> (f64, QuantileStatus) {
    let (alpha, sign) = (tails.alpha, tails.sign);
    if nu >= 1e12 {
        return (tails.gaussian_p, QuantileStatus::Exact);
    }
    if alpha == 0.5 {
        return (0.0, QuantileStatus::Exact);
    }
    let nu = if nu.is_nan() { 1.0 } else { nu.max(1.0) };
    let (q, status) = if nu == 1.0 {
        (tails.cauchy, QuantileStatus::Exact)
    } else if nu == 2.0 {
        let q = (1.0 - 2.0 * alpha) / sqrt(2.0 * alpha * (1.0 - alpha));
        (q, QuantileStatus::Exact)
    } else if nu > NU_EXPANSION {
        (
            cornish_fisher(-tails.gaussian_alpha, nu),
            QuantileStatus::Expansion,
        )
    } else {
        refined_quantile(alpha, nu, tails)
    };
    (sign * q, status)
}

/// `t` with `P(T > t) = alpha` for the Cauchy distribution (`ν = 1`),
/// `tan(π(½ − alpha)) = cot(π·alpha)`: the tangent near the median (where
/// `½ − alpha` is exact), the cotangent in the tail (where `tan` near `½π`
/// would lose digits).
fn cauchy_upper_quantile(alpha: f64) -> f64 {
    if alpha >= 0.25 {
        libm::tan(core::f64::consts::PI * (0.5 - alpha))
    } else {
        1.0 / libm::tan(core::f64::consts::PI * alpha)
    }
}

/// Cornish–Fisher expansion `t = z + g1/ν + g2/ν² + g3/ν³ + g4/ν⁴`
/// (Abramowitz–Stegun 26.7.5).
fn cornish_fisher(z: f64, n: f64) -> f64 {
    let z2 = z * z;
    let g1 = (z2 + 1.0) * z / 4.0;
    let g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
    let g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
    let g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
    z + (g1 + (g2 + (g3 + g4 / n) / n) / n) / n
}

/// Hill (1970), Algorithm 396: an approximation of `t` with `P(T > t) =
/// alpha` for `ν ≥ 1`, good to a few digits, as the iteration's start.
fn hill_start(alpha: f64, n: f64, gaussian_alpha: f64) -> f64 {
    // Hill works with the two-sided probability.
    let p2 = 2.0 * alpha;
    let a = 1.0 / (n - 0.5);
    let b = 48.0 / (a * a);
    let mut c = ((20700.0 * a / b - 98.0) * a - 16.0) * a + 96.36;
    let d = ((94.5 / (b + c) - 3.0) / b + 1.0) * sqrt(a * core::f64::consts::FRAC_PI_2) * n;
    let y = libm::pow(d * p2, 2.0 / n);
    let y = if y > 0.05 + a {
        // Expansion about the normal.
        let x = gaussian_alpha;
        let x2 = x * x;
        if n < 5.0 {
            c += 0.3 * (n - 4.5) * (x + 0.6);
        }
        c += (((0.05 * d * x - 5.0) * x - 7.0) * x - 2.0) * x + b;
        let y = (((((0.4 * x2 + 6.3) * x2 + 36.0) * x2 + 94.5) / c - x2 - 3.0) / b + 1.0) * x;
        libm::expm1(a * y * y)
    } else {
        // Far tail.
        ((1.0 / (((n + 6.0) / (n * y) - 0.089 * d - 0.822) * (n + 2.0) * 3.0) + 0.5 / (n + 4.0))
            * y
            - 1.0)
            * (n + 1.0)
            / (n + 2.0)
            + 1.0 / y
    };
    sqrt(n * y)
}

/// Continued fraction of the regularised incomplete beta function
/// (Numerical Recipes' `betacf`, modified Lentz); `None` if it has not
/// converged after [`MAX_BETA_TERMS`] terms.
fn beta_continued_fraction(a: f64, b: f64, x: f64) -> Option<f64> {
    const TINY: f64 = 1e-300;
    let guard = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / guard(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..=MAX_BETA_TERMS {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() <= 1e-16 {
            return Some(h);
        }
    }
    None
}

/// The two halves of `P(T > 0)` at `t ≥ 0`: `(P(T > t), P(0 < T ≤ t))`,
/// both to about 1e-15 relative (the smaller one is computed directly, the
/// other as its complement to ½). `P(T > t) = ½ I_x(ν/2, ½)` with
/// `x = ν/(ν + t²)`, and `P(0 < T ≤ t) = ½ I_{1−x}(½, ν/2)`. `None` if the
/// continued fraction did not converge.
fn tail_split(t: f64, n: f64, per_nu: &PerNu) -> Option<(f64, f64)> {
    let (a, b) = (0.5 * n, 0.5);
    // ln x and ln(1 − x), each without cancellation (`a·ln x` is large
    // for large ν, so ln x needs full relative precision).
    let ln_x = -libm::log1p(t * t / n);
    let ln_1mx = 2.0 * ln(t) - ln(n + t * t);
    let front = exp(a * ln_x + b * ln_1mx - per_nu.ln_beta_half);
    let x = exp(ln_x);
    if x < (a + 1.0) / (a + b + 2.0) {
        let upper = 0.5 * front * beta_continued_fraction(a, b, x)? / a;
        Some((upper, 0.5 - upper))
    } else {
        let central = 0.5 * front * beta_continued_fraction(b, a, exp(ln_1mx))? / b;
        Some((0.5 - central, central))
    }
}

/// `ln B(a, ½) = ln Γ(½) − (ln Γ(a + ½) − ln Γ(a))`, the difference by the
/// series that avoids its cancellation for large `a`.
fn ln_beta_half(a: f64) -> f64 {
    0.5 * ln(core::f64::consts::PI) - ln_gamma_ratio_half(a)
}

/// What the iteration's tail and density need of `ν` alone, computed once
/// per quantile: in software `f64` each `ln Γ` ratio is two `lgamma`s.
struct PerNu {
    /// `ln B(ν/2, ½)`.
    ln_beta_half: f64,
    /// The log of the density's normalising constant.
    ln_norm: f64,
}

impl PerNu {
    fn new(n: f64) -> Self {
        PerNu {
            ln_beta_half: ln_beta_half(0.5 * n),
            ln_norm: ln_gamma_ratio_half(0.5 * n) - 0.5 * ln(n * core::f64::consts::PI),
        }
    }
}

/// The Student-t density at `t`.
fn density(t: f64, n: f64, per_nu: &PerNu) -> f64 {
    exp(per_nu.ln_norm - 0.5 * (n + 1.0) * libm::log1p(t * t / n))
}

/// `t > 0` with `P(T > t) = alpha` (`alpha < ½`, `1 < ν ≤ 10⁴`): Hill's
/// start, then safeguarded Halley steps (module docs).
fn refined_quantile(alpha: f64, n: f64, tails: &Tails) -> (f64, QuantileStatus) {
    // Every t quantile with ν ≥ 1 lies between the Gaussian and the Cauchy one.
    let mut lo = -tails.gaussian_alpha;
    let mut hi = tails.cauchy;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return (hi.max(lo), QuantileStatus::Conservative);
    }
    let start = hill_start(alpha, n, tails.gaussian_alpha);
    let mut t = if start.is_finite() && start > lo && start < hi {
        start
    } else {
        0.5 * (lo + hi)
    };
    // Near the median the target is `P(0 < T ≤ t) = ½ − alpha` (exact for
    // alpha ≥ ¼), which keeps the relative accuracy `P(T > t) − alpha` loses
    // to cancellation there.
    let central_target = 0.5 - alpha;
    let per_nu = PerNu::new(n);
    for _ in 0..MAX_QUANTILE_ITERATIONS {
        let Some((upper, central)) = tail_split(t, n, &per_nu) else {
            break;
        };
        // Positive while t is below the quantile.
        let excess = if alpha < 0.25 {
            upper - alpha
        } else {
            central_target - central
        };
        if excess == 0.0 {
            return (t, QuantileStatus::Converged);
        }
        if excess > 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        // Halley on Q(t) − α, written as Newton's step times its correction.
        let step = excess / density(t, n, &per_nu);
        let mut next = t + step * (1.0 + step * t * (n + 1.0) / (2.0 * (t * t + n)));
        if !(next.is_finite() && next > lo && next < hi) {
            // Bisect, geometrically while the bracket spans decades.
            next = if hi > 4.0 * lo {
                sqrt(lo * hi)
            } else {
                0.5 * (lo + hi)
            };
        }
        if (next - t).abs() <= 1e-15 * t {
            return (next, QuantileStatus::Converged);
        }
        t = next;
    }
    (hi, QuantileStatus::Conservative)
}

/// The margin `q` for a one-sided constraint violated with probability at
/// most `epsilon` (clamped to `[1e-9, 0.5]`), for `nu` degrees of freedom:
/// `t_{1−ε,ν}`, in units of the Student-t's **scale** (module docs).
pub fn tightening<T: Scalar>(epsilon: T, nu: T) -> T {
    student_t_quantile(T::of(1.0 - clamp_epsilon(epsilon)), nu)
}

/// The margin in units of the **standard deviation** of a Student-t with
/// `nu` degrees of freedom, violated with probability at most `epsilon`
/// (clamped as in [`tightening`]): `t_{1−ε,ν}·√((ν − 2)/ν)`, the Gaussian
/// quantile for `ν = ∞`.
///
/// `None` for `ν ≤ 2` or NaN, where the t has no finite standard deviation
/// and no multiple of one is a quantile.
pub fn std_tightening<T: Scalar>(epsilon: T, nu: T) -> Option<T> {
    StdTightening::new(epsilon).at(nu)
}

/// [`std_tightening`] at one `epsilon` for many `ν`: what depends on
/// `epsilon` alone is computed once, by [`StdTightening::new`]; each
/// [`StdTightening::at`] gives the same bits as `std_tightening(epsilon, ν)`.
/// The SMPC keeps one per configuration and asks it for both channels'
/// `ν` every sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StdTightening {
    tails: Tails,
}

impl StdTightening {
    /// The tightening at `epsilon` (clamped as in [`tightening`]).
    pub fn new<T: Scalar>(epsilon: T) -> Self {
        StdTightening {
            tails: Tails::new(1.0 - clamp_epsilon(epsilon)),
        }
    }

    /// A placeholder that a `static` can hold before any `epsilon` is
    /// known; [`StdTightening::at`] on it gives `0` for every `ν > 2`.
    pub const fn zeroed() -> Self {
        StdTightening {
            tails: Tails::zeroed(),
        }
    }

    /// `std_tightening(epsilon, nu)`.
    pub fn at<T: Scalar>(&self, nu: T) -> Option<T> {
        let n = nu.to_f64();
        if n.is_nan() || n <= 2.0 {
            return None;
        }
        let (t, _) = student_t_quantile_with(&self.tails, n);
        let scale_per_std = if n >= 1e12 { 1.0 } else { sqrt((n - 2.0) / n) };
        Some(T::of(t * scale_per_std))
    }
}

fn clamp_epsilon<T: Scalar>(epsilon: T) -> f64 {
    if epsilon.finite() {
        epsilon.to_f64().clamp(1e-9, 0.5)
    } else {
        0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_quantile_inverts_the_cdf() {
        for &p in &[
            1e-10,
            1e-4,
            0.01,
            0.05,
            0.3,
            0.5,
            0.8,
            0.95,
            0.999,
            1.0 - 1e-9,
        ] {
            let x: f64 = gaussian_quantile(p);
            assert!((normal_cdf(x) - p).abs() < 1e-12 * p.max(1e-3), "p={p}");
        }
        assert!((gaussian_quantile(0.95f64) - 1.6448536269514722).abs() < 1e-12);
    }

    #[test]
    fn student_t_quantile_matches_tables() {
        // Reference values from standard t tables (two decimals of the 0.95 quantile).
        let cases = [(5.0, 2.015), (10.0, 1.812), (30.0, 1.697), (120.0, 1.658)];
        for (nu, t) in cases {
            let q: f64 = student_t_quantile(0.95, nu);
            assert!((q - t).abs() < 2e-3, "nu={nu}: {q} vs {t}");
        }
        let q: f64 = student_t_quantile(0.99, 10.0);
        assert!((q - 2.764).abs() < 2e-3, "{q}");
        assert!(student_t_quantile(0.95f64, 1e20) == gaussian_quantile(0.95));
    }

    #[test]
    fn tails_split_the_half_and_match_closed_forms() {
        for t in [1e-3, 0.5, 2.0, 40.0, 1e5] {
            // ν = 1: P(T > t) = atan(1/t)/π; ν = 2: ½(1 − t/√(2 + t²)) =
            // 1/(r(r + t)), r = √(2 + t²).
            let (upper, central) = tail_split(t, 1.0, &PerNu::new(1.0)).expect("converges");
            let cauchy = libm::atan(1.0 / t) / core::f64::consts::PI;
            assert!(((upper - cauchy) / cauchy).abs() < 1e-13, "t = {t}");
            assert!((upper + central - 0.5).abs() < 1e-16);
            let (upper, _) = tail_split(t, 2.0, &PerNu::new(2.0)).expect("converges");
            let r = sqrt(2.0 + t * t);
            let two = 1.0 / (r * (r + t));
            assert!(((upper - two) / two).abs() < 1e-13, "t = {t}");
        }
        // The density integrates what the tail loses: Q(t) − Q(t + h) ≈ h f(t + h/2).
        let (t, h, n) = (1.7, 1e-5, 6.5);
        let q0 = tail_split(t, n, &PerNu::new(n)).expect("converges").0;
        let q1 = tail_split(t + h, n, &PerNu::new(n)).expect("converges").0;
        assert!(((q0 - q1) / (h * density(t + 0.5 * h, n, &PerNu::new(n))) - 1.0).abs() < 1e-8);
    }

    /// The cached tails give `std_tightening`'s bits in both scalars, across
    /// the SMPC's `ε` and every branch of `ν` (closed forms, iteration,
    /// expansion, Gaussian).
    #[test]
    fn cached_tightening_gives_the_same_bits() {
        for eps in [1e-9, 1e-3, 0.01, 0.05, 0.2, 0.5, 0.7] {
            let cache = StdTightening::new(eps);
            let cache32 = StdTightening::new(eps as f32);
            for nu in [
                f64::NAN,
                1.0,
                2.0,
                2.0001,
                2.5,
                3.0,
                7.3,
                41.0,
                999.5,
                1e4,
                1.5e4,
                1e11,
                1e12,
                f64::MAX,
            ] {
                let want = std_tightening(eps, nu);
                let got = cache.at(nu);
                assert_eq!(
                    got.map(f64::to_bits),
                    want.map(f64::to_bits),
                    "ε {eps} ν {nu}"
                );
                let want = std_tightening(eps as f32, nu as f32);
                let got = cache32.at(nu as f32);
                assert_eq!(
                    got.map(f32::to_bits),
                    want.map(f32::to_bits),
                    "ε {eps} ν {nu}"
                );
            }
        }
        assert_eq!(StdTightening::zeroed().at(5.0f32), Some(0.0));
    }

    #[test]
    fn hill_start_is_within_its_few_digits() {
        for (nu, p, t) in [
            (3.0, 0.95, 2.353363),
            (3.0, 0.99, 4.540703),
            (5.0, 0.95, 2.015048),
        ] {
            let q = hill_start(1.0 - p, nu, gaussian_quantile_f64(1.0 - p));
            assert!(((q - t) / t).abs() < 1e-3, "ν = {nu}, p = {p}: {q}");
        }
    }
}

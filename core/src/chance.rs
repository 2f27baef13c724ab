//! Chance-constraint tightening (paper eq. 15–16): a constraint on a
//! Gaussian-propagated quantity with standard deviation `σ` holds with
//! probability at least `1 − ε` when its mean keeps a margin `q·σ` from the
//! bound, `q` the `1 − ε` quantile.
//!
//! Which distribution: the online model's predictive distribution is a
//! Student-t with `ν = 2a` degrees of freedom, so right after start-up (few
//! samples, small `ν`) its tails are heavier than a Gaussian's and a
//! Gaussian quantile would be overconfident. We therefore tighten with the
//! Student-t quantile for the smallest `ν` of the two channels, which tends
//! to the Gaussian one as data accumulate (with forgetting `λ`, `ν` settles
//! near `1/(1 − λ)`, e.g. 200). The multi-step prediction is a sum of such
//! terms pushed through the linearised kinematics; approximating it by a
//! Student-t with the one-step `ν` is conservative, since summing
//! independent t terms only thins the tails.
//!
//! The Gaussian quantile uses Acklam's rational approximation refined by one
//! Halley step (relative error below 1e-12 in f64); the Student-t quantile
//! uses the Cornish–Fisher expansion of Hill (1970, Algorithm 396), with
//! its terms to `ν⁻⁴`, accurate to about 1e-4 for `ν ≥ 3` and conservative
//! below (the function is clamped to `ν ≥ 1`).

use crate::scalar::{exp, ln, sqrt};
use crate::Scalar;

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
    // One Halley step on Φ(x) − p brings the 1e-9 approximation to full precision.
    let e = normal_cdf(x) - p;
    let u = e * sqrt(2.0 * core::f64::consts::PI) * exp(x * x / 2.0);
    x - u / (1.0 + x * u / 2.0)
}

/// The `p` quantile of a Student-t distribution with `nu` degrees of freedom
/// (`nu` clamped to at least 1; `nu = ∞` gives the Gaussian quantile).
pub fn student_t_quantile<T: Scalar>(p: T, nu: T) -> T {
    let z = gaussian_quantile_f64(p.to_f64());
    let nu = nu.to_f64();
    if nu.is_nan() || nu >= 1e12 {
        return T::of(z);
    }
    let n = nu.max(1.0);
    let z2 = z * z;
    // Hill's expansion t = z + g1/ν + g2/ν² + g3/ν³ + g4/ν⁴.
    let g1 = (z2 + 1.0) * z / 4.0;
    let g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0;
    let g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0;
    let g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0;
    T::of(z + g1 / n + g2 / (n * n) + g3 / (n * n * n) + g4 / (n * n * n * n))
}

/// The margin `q` for a one-sided constraint violated with probability at
/// most `epsilon` (clamped to `[1e-9, 0.5]`), for `nu` degrees of freedom.
pub fn tightening<T: Scalar>(epsilon: T, nu: T) -> T {
    let e = if epsilon.finite() {
        epsilon.to_f64().clamp(1e-9, 0.5)
    } else {
        0.5
    };
    student_t_quantile(T::of(1.0 - e), nu)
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
}

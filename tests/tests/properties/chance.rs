//! Chance-constraint tightening (`infeat::chance`, and its use by the SMPC)
//! against independent references: tabulated Student-t quantiles, a
//! Student-t CDF integrated here with Simpson's rule, Monte Carlo draws of
//! Student-t variables, and the SMPC's plan sampled under the online
//! model's own Normal-Inverse-Gamma uncertainty.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::chance::{
    gaussian_quantile, std_tightening, student_t_quantile, student_t_quantile_status, tightening,
    QuantileStatus,
};
use infeat::dynamics::ChannelLinear;
use infeat::path::{Path, SpeedProfile};
use infeat::scalar::lgamma;
use infeat::smpc::{Smpc30, SmpcConfig};
use infeat_tests::fixtures::{straight_input, TRUE_V, TRUE_W};
use infeat_tests::Rng;
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;

/// Student-t quantiles from printed tables (7 significant digits).
const TABLE: [(f64, f64, f64); 9] = [
    (1.0, 0.95, 6.313752),
    (1.0, 0.99, 31.820516),
    (2.0, 0.95, 2.919986),
    (2.0, 0.99, 6.964557),
    (3.0, 0.95, 2.353363),
    (3.0, 0.99, 4.540703),
    (5.0, 0.95, 2.015048),
    (10.0, 0.99, 2.763769),
    (30.0, 0.975, 2.042272),
];

/// `t_{p,ν}` to 22 digits, computed offline with `mpmath` (40-digit
/// arithmetic, root of the regularised incomplete beta function) for the
/// `f64` values of `p`: non-integer `ν`, far tails, and `ν` on both sides of
/// the switch to the Cornish–Fisher expansion at `10⁴`. The digits are kept
/// as mpmath printed them (more than an `f64` holds).
#[allow(clippy::excessive_precision)]
const MPMATH: [(f64, f64, f64); 24] = [
    (1.0, 0.99999, 31830.98860805195530506),
    (1.0, 0.999999999, 318309895.186209310277),
    (1.25, 0.6, 0.3104149637472837195136),
    (1.25, 0.99, 16.79511416020164890429),
    (1.25, 0.99999, 4225.205528118196288499),
    (1.25, 0.999999999, 6696499.792055892931611),
    (2.5, 0.6, 0.2814595127485475917525),
    (2.5, 0.95, 2.558218614135935458588),
    (2.5, 0.999999999, 3489.583434846852267654),
    (3.7, 0.95, 2.182493803914601173153),
    (3.7, 0.99, 3.920507819208548843742),
    (3.7, 0.999999999, 334.2256731372960992563),
    (17.3, 0.6, 0.2572770773779654554405),
    (17.3, 0.99999, 5.797495724118685991249),
    (17.3, 0.999999999, 11.32330014167133414764),
    (200.5, 0.95, 1.652488923514028225834),
    (200.5, 0.99, 2.345089866475986765723),
    (200.5, 0.999999999, 6.285598839625030512303),
    (9999.0, 0.6, 0.2533538441198358785567),
    (9999.0, 0.99, 2.326720875975390475991),
    (9999.0, 0.999999999, 6.003356007893414912779),
    (20000.0, 0.6, 0.2533504732640626216222),
    (20000.0, 0.99, 2.326534342053273597559),
    (20000.0, 0.999999999, 6.000580134090646254175),
];

fn relative_error(x: f64, reference: f64) -> f64 {
    ((x - reference) / reference).abs()
}

#[test]
fn student_t_quantile_matches_tables() {
    for (nu, p, t) in TABLE {
        let q: f64 = student_t_quantile(p, nu);
        // The table's rounding is 5e-7 absolute at most.
        assert!(
            (q - t).abs() <= 5e-7 + 1e-9 * t,
            "ν = {nu}, p = {p}: {q} vs table {t}"
        );
        // Symmetry: the lower quantile is the negated upper one.
        let lower: f64 = student_t_quantile(1.0 - p, nu);
        assert!(relative_error(-lower, q) < 1e-12, "ν = {nu}: {lower}");
        let q32: f32 = student_t_quantile(p as f32, nu as f32);
        assert!(
            relative_error(f64::from(q32), t) < 1e-6,
            "f32, ν = {nu}, p = {p}: {q32} vs {t}"
        );
    }
}

#[test]
fn student_t_quantile_matches_high_precision_references() {
    let mut worst: f64 = 0.0;
    for (nu, p, t) in MPMATH {
        let (q, status): (f64, _) = student_t_quantile_status(p, nu);
        assert_ne!(status, QuantileStatus::Conservative, "ν = {nu}, p = {p}");
        worst = worst.max(relative_error(q, t));
        assert!(
            relative_error(q, t) < 1e-12,
            "ν = {nu}, p = {p}: {q} vs {t} ({:.2e}, {status:?})",
            relative_error(q, t)
        );
    }
    eprintln!("largest relative error against mpmath: {worst:.2e}");
}

#[test]
fn closed_forms_expansion_and_limits() {
    // ν = 1: tan(π(p − ½)); ν = 2: (2p − 1)/√(2p(1 − p)).
    for p in [0.5 + 1e-9, 0.6, 0.9, 0.975, 0.999, 1.0 - 1e-9] {
        let cauchy = (std::f64::consts::PI * (p - 0.5)).tan();
        let (q, status): (f64, _) = student_t_quantile_status(p, 1.0);
        assert_eq!(status, QuantileStatus::Exact);
        assert!(relative_error(q, cauchy) < 1e-7, "p = {p}: {q} vs {cauchy}");
        let two = (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt();
        let q2: f64 = student_t_quantile(p, 2.0);
        assert!(relative_error(q2, two) < 1e-12, "p = {p}: {q2} vs {two}");
    }
    assert_eq!(student_t_quantile(0.5f64, 7.0), 0.0);
    assert_eq!(
        student_t_quantile_status(0.99f64, 5e4).1,
        QuantileStatus::Expansion
    );
    assert_eq!(
        student_t_quantile_status(0.99f64, 50.0).1,
        QuantileStatus::Converged
    );
    let z: f64 = gaussian_quantile(0.95);
    assert!(relative_error(student_t_quantile(0.95, f64::INFINITY), z) < 1e-15);
    // ν below 1 and NaN are treated as the heaviest tail allowed: Cauchy.
    let cauchy: f64 = student_t_quantile(0.95, 1.0);
    assert_eq!(student_t_quantile(0.95f64, 0.3), cauchy);
    assert_eq!(student_t_quantile(0.95f64, f64::NAN), cauchy);
    // The quantile falls with ν at every p.
    for p in [0.6, 0.95, 0.999999] {
        let mut last = f64::INFINITY;
        for nu in [1.0, 1.5, 2.0, 2.5, 4.0, 9.5, 60.0, 9999.0, 1e4 + 1.0, 1e6] {
            let q: f64 = student_t_quantile(p, nu);
            assert!(q < last, "p = {p}, ν = {nu}: {q} ≥ {last}");
            last = q;
        }
        assert!(last > gaussian_quantile(p));
    }
}

/// `P(T > t)` for `t > 0` and `P(0 < T ≤ t)`, integrated here with
/// composite Simpson's rule after substitutions that make the integrands
/// smooth and bounded: `x = √ν tan θ` turns the density into
/// `c·cos^(ν−1) θ`, `c = Γ((ν+1)/2)/(√π Γ(ν/2))`; the upper tail in
/// `φ = π/2 − θ` is `c ∫₀^φₜ sin^(ν−1) φ dφ`, and `u = φ^ν` removes the
/// `φ^(ν−1)` behaviour at 0 for small `ν`: `c ∫₀^(φₜ^ν) (sin φ/φ)^(ν−1)/ν du`.
fn simpson_tails(t: f64, nu: f64) -> (f64, f64) {
    simpson_tails_with(t, nu, 4000)
}

/// [`simpson_tails`] with `n` panels.
fn simpson_tails_with(t: f64, nu: f64, n: usize) -> (f64, f64) {
    let c = (lgamma((nu + 1.0) / 2.0) - lgamma(nu / 2.0)).exp() / std::f64::consts::PI.sqrt();
    let simpson = |f: &dyn Fn(f64) -> f64, hi: f64, n: usize| {
        let h = hi / n as f64;
        let mut sum = f(0.0) + f(hi);
        for i in 1..n {
            sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        sum * h / 3.0
    };
    let theta = (t / nu.sqrt()).atan();
    let central = c * simpson(&|th: f64| th.cos().powf(nu - 1.0), theta, n);
    let phi_t = (nu.sqrt() / t).atan();
    let tail_integrand = |u: f64| {
        let phi = u.powf(1.0 / nu);
        let sinc = if phi > 0.0 { phi.sin() / phi } else { 1.0 };
        sinc.powf(nu - 1.0) / nu
    };
    let upper = if nu < 4.0 {
        c * simpson(&tail_integrand, phi_t.powf(nu), n)
    } else {
        // φ^(ν−1) is smooth enough at 0 and u = φ^ν would stretch the range.
        c * simpson(&|phi: f64| phi.sin().powf(nu - 1.0), phi_t, n)
    };
    (upper, central)
}

#[test]
fn simpson_reference_reproduces_known_tails() {
    // Cauchy: P(T > t) = atan(1/t)/π; ν = 2: P(T > t) = ½(1 − t/√(2 + t²)).
    for t in [0.1, 1.0, 6.0, 300.0] {
        let (upper, central) = simpson_tails(t, 1.0);
        assert!(relative_error(upper, (1.0 / t).atan() / std::f64::consts::PI) < 1e-12);
        assert!((upper + central - 0.5).abs() < 1e-12);
        let (upper2, _) = simpson_tails(t, 2.0);
        let r = (2.0 + t * t).sqrt();
        let exact2 = 1.0 / (r * (r + t)); // ½(1 − t/r) without cancellation
        assert!(relative_error(upper2, exact2) < 1e-9, "t = {t}");
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(64))]

    /// The quantile, put through the CDF integrated above, returns `p`: the
    /// residual converted to a relative error of the quantile (residual
    /// divided by `t·f(t)`) stays below 1e-8, for non-integer `ν` too —
    /// plus the reference's own error where it is larger, estimated as the
    /// change from 4000 to 8000 panels (for `ν` between 2 and 4 the tail's
    /// integrand is not smooth at 0 and Simpson converges slowly: at
    /// ν = 3.35, p = 0.911 the integrator implied 1.7e-8 while the quantile
    /// is exact to 6e-16 against 40-digit mpmath).
    #[test]
    fn quantile_inverts_an_independently_integrated_cdf(
        nu in 1.0..300.0f64,
        log_tail in -9.0..-0.31f64,
    ) {
        let alpha = 10f64.powf(log_tail);
        let p = 1.0 - alpha;
        let t: f64 = student_t_quantile(p, nu);
        prop_assert!(t > 0.0 && t.is_finite());
        let (upper, central) = simpson_tails_with(t, nu, 8000);
        let (upper_coarse, central_coarse) = simpson_tails(t, nu);
        let c = (lgamma((nu + 1.0) / 2.0) - lgamma(nu / 2.0)).exp() / (nu * std::f64::consts::PI).sqrt();
        let density = c * (1.0 + t * t / nu).powf(-(nu + 1.0) / 2.0);
        let (residual, reference_error) = if alpha < 0.25 {
            (upper - (1.0 - p), (upper - upper_coarse).abs())
        } else {
            ((p - 0.5) - central, (central - central_coarse).abs())
        };
        let implied = residual.abs() / (t * density);
        let allowed = 1e-8 + 2.0 * reference_error / (t * density);
        prop_assert!(implied < allowed,
            "ν = {nu}, p = {p}: t = {t}, implied relative error {implied:.2e} (allowed {allowed:.2e})");
    }
}

#[test]
fn std_tightening_is_the_quantile_per_standard_deviation() {
    // ν = 5, ε = 0.05: t_0.95,5·scale = 2.015048·√(3/5)·std.
    let k: f64 = std_tightening(0.05, 5.0).expect("ν > 2");
    assert!((k - 2.015048 * (3.0f64 / 5.0).sqrt()).abs() < 1e-6, "{k}");
    let k32: f32 = std_tightening(0.05f32, 5.0).expect("ν > 2");
    assert!((f64::from(k32) - k).abs() < 1e-6);
    for (nu, eps) in [(3.0, 0.01), (10.0, 0.01), (7.5, 0.2), (200.0, 0.05)] {
        let k: f64 = std_tightening(eps, nu).expect("ν > 2");
        let t: f64 = tightening(eps, nu);
        assert!(relative_error(k, t * ((nu - 2.0) / nu).sqrt()) < 1e-14);
    }
    let k_inf: f64 = std_tightening(0.05, f64::INFINITY).expect("Gaussian");
    assert!(relative_error(k_inf, gaussian_quantile(0.95)) < 1e-15);
    // No finite standard deviation, no multiplier.
    assert_eq!(std_tightening(0.05f64, 2.0), None);
    assert_eq!(std_tightening(0.05f64, 1.5), None);
    assert_eq!(std_tightening(0.05f64, f64::NAN), None);
}

/// A standard Student-t draw with integer `nu`: `Z/√(χ²_ν/ν)`.
fn student_t_draw(rng: &mut Rng, nu: usize) -> f64 {
    let chi2: f64 = (0..nu).map(|_| rng.normal().powi(2)).sum();
    rng.normal() / (chi2 / nu as f64).sqrt()
}

/// A Student-t variable with a given standard deviation exceeds its mean by
/// `std_tightening·std` with probability ε (Monte Carlo, 4-sigma band).
#[test]
fn margin_per_std_is_exceeded_with_probability_epsilon() {
    let mut rng = Rng::new(11);
    let n = 200_000;
    for (nu, eps) in [(5usize, 0.05), (5, 0.01), (3, 0.05), (3, 0.01)] {
        let nu_f = nu as f64;
        let scale = 0.7;
        let std = scale * (nu_f / (nu_f - 2.0)).sqrt();
        let margin = std_tightening(eps, nu_f).expect("ν > 2") * std;
        let hits = (0..n)
            .filter(|_| scale * student_t_draw(&mut rng, nu) > margin)
            .count();
        let rate = hits as f64 / n as f64;
        let band = 4.0 * (eps * (1.0 - eps) / n as f64).sqrt();
        assert!(
            (rate - eps).abs() < band,
            "ν = {nu}, ε = {eps}: rate {rate} (band {band})"
        );
    }
}

/// The SMPC's rule for a spread made of sources with different tails (the
/// largest multiplier among them, the Gaussian included) stays within ε for
/// a Gaussian plus a t of equal variance.
#[test]
fn largest_multiplier_is_conservative_for_a_gaussian_plus_t_sum() {
    let mut rng = Rng::new(12);
    let n = 200_000;
    let nu = 5usize;
    let t_std = (5.0f64 / 3.0).sqrt();
    for eps in [0.05, 0.01] {
        let k = std_tightening(eps, nu as f64)
            .expect("ν > 2")
            .max(gaussian_quantile(1.0 - eps));
        // Unit-variance Gaussian plus unit-variance t: σ = √2.
        let margin = k * 2f64.sqrt();
        let hits = (0..n)
            .filter(|_| rng.normal() + student_t_draw(&mut rng, nu) / t_std > margin)
            .count();
        let rate = hits as f64 / n as f64;
        let band = 4.0 * (eps * (1.0 - eps) / n as f64).sqrt();
        assert!(rate < eps + band, "ε = {eps}: rate {rate}");
    }
}

/// An online model that knows its weights (tiny covariance factor) but is
/// unsure of its noise: `a = 2.5` (ν = 5), `E[σ²] = noise_var`.
fn model(w: [f64; 2], a: f64, noise_var: f64) -> RecursiveBlr<f64, 2> {
    let prior = NigPrior {
        mean: Vector2::new(w[0], w[1]),
        covariance: Matrix2::identity() * 1e-8,
        a,
        b: noise_var * (a - 1.0),
    };
    RecursiveBlr::new(prior, Forgetting::none()).expect("valid prior")
}

/// With a speed reference above the speed limit, the plan rides the
/// tightened bound. Under the online model's own uncertainty (σ² drawn from
/// its inverse-gamma once per run, then Gaussian noise with that σ² at every
/// step, so each step's speed is Student-t with ν = 2a), the worst step
/// violates the limit with probability ε, not less: the margin is
/// `t_{1−ε,ν}·scale`, not `t_{1−ε,ν}·std`. On the speed channel alone (zero
/// initial covariance, a near-Gaussian turn-rate channel) the t's multiplier
/// is the largest at ε = 0.01, so the margin per standard deviation is
/// exactly `t_0.99,5·√(3/5)`.
#[test]
fn smpc_speed_margin_is_the_student_t_quantile_times_the_scale() {
    let (a, noise_var, eps) = (2.5, 0.5, 0.01);
    let blr_v = model(TRUE_V, a, noise_var);
    let blr_w = model(TRUE_W, 1e4, 1e-4);
    let mut cfg = SmpcConfig::<f64> {
        speed_profile: SpeedProfile::new(3.0, 10.0, 1.0).expect("valid profile"),
        ..SmpcConfig::default()
    };
    cfg.limits.epsilon = eps;
    let v_max = cfg.limits.speed.hi;
    let path = Path::<f64, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let mut smpc = Smpc30::<f64>::new(cfg).expect("config");
    smpc.solve(&path, &straight_input([&blr_v, &blr_w], 1.0, 0.0))
        .expect("solved");
    let plan = *smpc.plan().expect("plan");
    let (alpha, beta) = ChannelLinear::new(TRUE_V[0], TRUE_V[1]).discrete(0.1);

    // The margin the plan keeps, per predicted standard deviation, where the
    // bound binds (the smallest over the horizon).
    let mut v = 1.0;
    let mut k_min = f64::INFINITY;
    for i in 0..30 {
        v = alpha * v + beta * plan.features[0][i];
        k_min = k_min.min((v_max - v) / plan.variance[0][i].sqrt());
    }
    let expected = 3.364930 * (3.0f64 / 5.0).sqrt(); // t_0.99,5 = 3.364930
    assert!(
        (k_min - expected).abs() < 0.02 * expected,
        "margin {k_min}·σ, expected t_0.99,5·√(3/5) = {expected}"
    );

    let n = 40_000;
    let mut violations = [0usize; 30];
    let mut rng = Rng::new(5);
    let b = blr_v.b();
    for _ in 0..n {
        // σ² ~ IG(a, b) = b / Gamma(a, 1), Gamma(2.5, 1) = χ²₅/2.
        let chi2: f64 = (0..5).map(|_| rng.normal().powi(2)).sum();
        let sigma = (2.0 * b / chi2).sqrt();
        let mut v = 1.0;
        for (i, count) in violations.iter_mut().enumerate() {
            v = alpha * v + beta * plan.features[0][i] + 0.1 * sigma * rng.normal();
            if v > v_max {
                *count += 1;
            }
        }
    }
    let worst = violations
        .iter()
        .map(|&c| c as f64 / n as f64)
        .fold(0.0, f64::max);
    let band = 4.0 * (eps * (1.0 - eps) / n as f64).sqrt();
    eprintln!("margin {k_min:.4}·σ (expected {expected:.4}), worst-step violation rate {worst}");
    assert!(
        (worst - eps).abs() < band + 0.1 * eps,
        "worst-step violation rate {worst}, ε = {eps}"
    );
}

//! Recursive Bayesian linear regression (`infeat::blr`) against independent
//! batch references, Student-t densities computed here, and long runs that
//! exercise the numerical guards.

use infeat::blr::{BlrError, Forgetting, GuardActivity, Guards, NigPrior, RecursiveBlr};
use infeat::scalar::lgamma;
use infeat_tests::Rng;
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use proptest::prelude::*;

/// `|x − y| ≤ tol·max(1, |y|)`.
fn close(x: f64, y: f64, tol: f64) -> bool {
    (x - y).abs() <= tol * y.abs().max(1.0)
}

fn assert_close(x: f64, y: f64, tol: f64, what: &str) {
    assert!(close(x, y, tol), "{what}: {x} vs {y} (tol {tol})");
}

/// Exponentially weighted batch posterior, computed here from its definition:
/// prior precision and prior quadratic scaled by `λⁿ`, sample `i` weighted by
/// `λ^(n−i)` (`λ = 1` is the plain batch posterior).
struct WeightedBatch {
    mean: Vector3<f64>,
    covariance: Matrix3<f64>,
    a: f64,
    b: f64,
}

fn weighted_batch(
    prior: &NigPrior<f64, 3>,
    samples: &[(Vector3<f64>, f64)],
    lambda: f64,
) -> WeightedBatch {
    let n = samples.len();
    let scale = lambda.powi(n as i32);
    let prior_precision = prior.covariance.try_inverse().expect("prior invertible");
    let mut precision = prior_precision * scale;
    let mut rhs = prior_precision * prior.mean * scale;
    let mut a = prior.a * scale;
    let mut b = (prior.b + 0.5 * prior.mean.dot(&(prior_precision * prior.mean))) * scale;
    for (i, (phi, y)) in samples.iter().enumerate() {
        let weight = lambda.powi((n - 1 - i) as i32);
        precision += phi * phi.transpose() * weight;
        rhs += phi * *y * weight;
        a += 0.5 * weight;
        b += 0.5 * y * y * weight;
    }
    let covariance = precision.try_inverse().expect("posterior invertible");
    let mean = covariance * rhs;
    b -= 0.5 * mean.dot(&(precision * mean));
    WeightedBatch {
        mean,
        covariance,
        a,
        b,
    }
}

/// Independent Student-t log density with `ν` dof, location `mu`, scale² `s2`.
fn student_t_log_pdf(y: f64, nu: f64, mu: f64, s2: f64) -> f64 {
    let z2 = (y - mu) * (y - mu);
    lgamma((nu + 1.0) / 2.0)
        - lgamma(nu / 2.0)
        - 0.5 * (nu * std::f64::consts::PI * s2).ln()
        - (nu + 1.0) / 2.0 * (1.0 + z2 / (nu * s2)).ln()
}

prop_compose! {
    fn prior3()(
        mean in prop::array::uniform3(-2.0..2.0f64),
        root in prop::array::uniform9(-1.0..1.0f64),
        a in 1.000001..5.0f64,
        b in 0.1..5.0f64,
    ) -> NigPrior<f64, 3> {
        let l = Matrix3::from_row_slice(&root);
        NigPrior {
            mean: Vector3::from(mean),
            covariance: l * l.transpose() + Matrix3::identity() * 0.2,
            a,
            b,
        }
    }
}

prop_compose! {
    fn data3(max_len: usize)(
        weights in prop::array::uniform3(-2.0..2.0f64),
        rows in prop::collection::vec(
            (prop::array::uniform3(-3.0..3.0f64), -0.5..0.5f64), 1..max_len),
    ) -> Vec<(Vector3<f64>, f64)> {
        let w = Vector3::from(weights);
        rows.into_iter()
            .map(|(phi, noise)| { let phi = Vector3::from(phi); (phi, phi.dot(&w) + noise) })
            .collect()
    }
}

fn run_recursive(
    prior: NigPrior<f64, 3>,
    forgetting: Forgetting<f64>,
    guards: Option<Guards<f64, 3>>,
    samples: &[(Vector3<f64>, f64)],
) -> RecursiveBlr<f64, 3> {
    let mut blr = RecursiveBlr::new(prior, forgetting).expect("valid prior");
    if let Some(guards) = guards {
        blr = blr.with_guards(guards).expect("valid guards");
    }
    for (phi, y) in samples {
        blr.update(phi, *y).expect("finite sample");
    }
    blr
}

fn assert_state_close(blr: &RecursiveBlr<f64, 3>, reference: &WeightedBatch, tol: f64) {
    for i in 0..3 {
        assert_close(blr.weights()[i], reference.mean[i], tol, "m");
        for j in 0..3 {
            assert_close(
                blr.covariance_factor()[(i, j)],
                reference.covariance[(i, j)],
                tol,
                "P",
            );
        }
    }
    assert_close(blr.a(), reference.a, tol, "a");
    assert_close(blr.b(), reference.b, tol, "b");
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(96))]

    #[test]
    fn recursive_equals_batch_without_forgetting(
        prior in prior3(),
        samples in data3(40),
        query in prop::array::uniform3(-3.0..3.0f64),
        y_query in -5.0..5.0f64,
    ) {
        let recursive = run_recursive(prior, Forgetting::none(), None, &samples);
        let batch = RecursiveBlr::from_batch(prior, Forgetting::none(), samples.iter().copied())
            .expect("batch fit");
        let reference = WeightedBatch {
            mean: *batch.weights(),
            covariance: *batch.covariance_factor(),
            a: batch.a(),
            b: batch.b(),
        };
        assert_state_close(&recursive, &reference, 1e-9);
        // The batch formula itself against the definition computed here.
        assert_state_close(&batch, &weighted_batch(&prior, &samples, 1.0), 1e-9);

        let query = Vector3::from(query);
        let (p, q) = (recursive.predict(&query), batch.predict(&query));
        assert_close(p.mean, q.mean, 1e-9, "predictive mean");
        assert_close(p.variance, q.variance, 1e-9, "predictive variance");
        assert_close(p.scale2, q.scale2, 1e-9, "predictive scale2");
        assert_close(p.dof, q.dof, 1e-9, "predictive dof");
        assert_close(
            recursive.log_predictive(&query, y_query),
            batch.log_predictive(&query, y_query),
            1e-9,
            "log predictive",
        );
        prop_assert_eq!(recursive.guard_activity(), GuardActivity::default());
    }

    #[test]
    fn recursive_with_forgetting_equals_weighted_batch(
        prior in prior3(),
        samples in data3(40),
        lambda in 0.8..1.0f64,
    ) {
        let forgetting = Forgetting { weights: lambda, noise: lambda };
        // Bounds far out of reach, so the update must be the exact posterior.
        let inactive = Guards { max_variance: SVector::repeat(1e300), min_b: 1e-300 };
        let recursive = run_recursive(prior, forgetting, Some(inactive), &samples);
        prop_assert_eq!(recursive.guard_activity(), GuardActivity::default());
        assert_state_close(&recursive, &weighted_batch(&prior, &samples, lambda), 1e-9);
    }

    #[test]
    fn log_predictive_is_the_student_t_log_density(
        prior in prior3(),
        samples in data3(30),
        query in prop::array::uniform3(-3.0..3.0f64),
        y in -10.0..10.0f64,
    ) {
        let blr = RecursiveBlr::from_batch(prior, Forgetting::default(), samples.iter().copied())
            .expect("batch fit");
        let phi = Vector3::from(query);
        let (a, b, p) = (blr.a(), blr.b(), blr.covariance_factor());
        let spread = 1.0 + phi.dot(&(p * phi));
        let (nu, mu, s2) = (2.0 * a, phi.dot(blr.weights()), b / a * spread);
        let expected = student_t_log_pdf(y, nu, mu, s2);
        assert_close(blr.log_predictive(&phi, y), expected, 1e-9, "log density");

        let predictive = blr.predict(&phi);
        assert_close(predictive.mean, mu, 1e-12, "mean");
        assert_close(predictive.scale2, s2, 1e-12, "scale2");
        assert_close(predictive.dof, nu, 1e-12, "dof");
        prop_assert!(a > 1.0);
        assert_close(predictive.variance, b / (a - 1.0) * spread, 1e-12, "variance");
        assert_close(predictive.variance, s2 * nu / (nu - 2.0), 1e-12, "t variance");
        assert_close(blr.noise_variance(), b / (a - 1.0), 1e-12, "noise variance");
    }

    #[test]
    fn non_finite_samples_leave_the_state_bit_for_bit(
        prior in prior3(),
        samples in data3(20),
        slot in 0usize..4,
        bad in prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
    ) {
        let mut blr = run_recursive(prior, Forgetting::default(), None, &samples);
        let before = state_bits(&blr);
        let (mut phi, mut y) = (Vector3::new(0.5, -0.25, 1.0), 0.3);
        if slot < 3 { phi[slot] = bad } else { y = bad }
        prop_assert_eq!(blr.update(&phi, y), Err(BlrError::NonFiniteSample));
        prop_assert_eq!(state_bits(&blr), before);
    }
}

/// Every bit of the observable state.
fn state_bits<const D: usize>(blr: &RecursiveBlr<f64, D>) -> Vec<u64> {
    let mut bits: Vec<u64> = blr.weights().iter().map(|x| x.to_bits()).collect();
    bits.extend(blr.covariance_factor().iter().map(|x| x.to_bits()));
    bits.extend([blr.a().to_bits(), blr.b().to_bits()]);
    let activity = blr.guard_activity();
    bits.extend([
        activity.inflation_capped,
        activity.covariance_repaired,
        activity.noise_floored,
    ]);
    bits
}

#[test]
fn overflowing_samples_are_rejected_without_changing_state() {
    let prior = NigPrior::isotropic(Vector2::zeros(), 1.0, 2.0, 0.1).expect("prior");
    let mut blr = RecursiveBlr::new(prior, Forgetting::default()).expect("blr");
    blr.update(&Vector2::new(0.3, 1.0), 0.2).expect("sample");
    let before = state_bits(&blr);
    // φᵀPφ overflows.
    assert_eq!(
        blr.update(&Vector2::new(1e200, 1e200), 1.0),
        Err(BlrError::Overflow)
    );
    // e² overflows.
    assert_eq!(
        blr.update(&Vector2::new(0.0, 0.0), 1e300),
        Err(BlrError::Overflow)
    );
    assert_eq!(state_bits(&blr), before);

    let mut small: RecursiveBlr<f32, 2> = blr.cast().expect("cast");
    let before = small.clone();
    assert!(small.update(&Vector2::new(1e30, 1e30), 1.0).is_err());
    assert!(small.update(&Vector2::new(0.0, 1.0), 1e30).is_err());
    assert_eq!(small, before);
}

#[test]
fn bad_priors_forgetting_and_guards_are_rejected() {
    let good = NigPrior::<f64, 2> {
        mean: Vector2::new(0.1, 0.2),
        covariance: Matrix2::new(1.0, 0.2, 0.2, 0.5),
        a: 2.0,
        b: 0.5,
    };
    let none = Forgetting::none();
    assert!(RecursiveBlr::new(good, none).is_ok());
    let cases: [(NigPrior<f64, 2>, BlrError); 11] = [
        (
            NigPrior {
                mean: Vector2::new(f64::NAN, 0.0),
                ..good
            },
            BlrError::PriorNotFinite,
        ),
        (
            NigPrior {
                covariance: Matrix2::new(1.0, f64::INFINITY, f64::INFINITY, 1.0),
                ..good
            },
            BlrError::PriorNotFinite,
        ),
        (
            NigPrior {
                a: f64::NAN,
                ..good
            },
            BlrError::PriorNotFinite,
        ),
        (
            NigPrior {
                covariance: Matrix2::new(1.0, 0.2, 0.3, 0.5),
                ..good
            },
            BlrError::PriorNotSymmetric,
        ),
        (
            NigPrior {
                covariance: Matrix2::new(1.0, 2.0, 2.0, 1.0),
                ..good
            },
            BlrError::PriorNotPositiveDefinite,
        ),
        (
            NigPrior {
                covariance: Matrix2::zeros(),
                ..good
            },
            BlrError::PriorNotPositiveDefinite,
        ),
        (NigPrior { a: 0.0, ..good }, BlrError::PriorShapeNotPositive),
        (NigPrior { a: 1.0, ..good }, BlrError::PriorShapeAtMostOne),
        (NigPrior { a: 0.5, ..good }, BlrError::PriorShapeAtMostOne),
        (
            NigPrior {
                a: 1.0 - f64::EPSILON,
                ..good
            },
            BlrError::PriorShapeAtMostOne,
        ),
        (
            NigPrior { b: -1.0, ..good },
            BlrError::PriorShapeNotPositive,
        ),
    ];
    for (prior, error) in cases {
        assert_eq!(
            RecursiveBlr::new(prior, none).err(),
            Some(error),
            "{prior:?}"
        );
        let samples = [(Vector2::new(1.0, 0.0), 1.0)];
        assert_eq!(
            RecursiveBlr::from_batch(prior, none, samples).err(),
            Some(error),
            "{prior:?}"
        );
    }
    for (weights, noise) in [
        (0.0, 1.0),
        (1.0, 1.5),
        (f64::NAN, 1.0),
        (0.9, -0.1),
        (0.9, 0.5),
        (0.9, 0.3),
    ] {
        let forgetting = Forgetting { weights, noise };
        assert_eq!(
            RecursiveBlr::new(good, forgetting).err(),
            Some(BlrError::InvalidForgetting)
        );
        let mut blr = RecursiveBlr::new(good, none).expect("blr");
        assert_eq!(
            blr.set_forgetting(forgetting),
            Err(BlrError::InvalidForgetting)
        );
        assert_eq!(blr.forgetting(), none);
    }
    let blr = RecursiveBlr::new(good, none).expect("blr");
    for guards in [
        Guards {
            max_variance: Vector2::new(1.0, 0.0),
            min_b: 1e-9,
        },
        Guards {
            max_variance: Vector2::new(1.0, f64::INFINITY),
            min_b: 1e-9,
        },
        Guards {
            max_variance: Vector2::new(1.0, 1.0),
            min_b: 0.0,
        },
    ] {
        assert_eq!(
            blr.clone().with_guards(guards).err(),
            Some(BlrError::InvalidGuards)
        );
    }
}

#[test]
fn from_batch_rejects_empty_and_non_finite_batches() {
    let prior = NigPrior::isotropic(Vector2::zeros(), 1.0, 2.0, 0.1).expect("prior");
    let none = Forgetting::none();
    let empty: [(Vector2<f64>, f64); 0] = [];
    assert_eq!(
        RecursiveBlr::from_batch(prior, none, empty).err(),
        Some(BlrError::EmptyBatch)
    );
    let nan_phi = [
        (Vector2::new(1.0, 0.0), 1.0),
        (Vector2::new(f64::NAN, 0.0), 1.0),
    ];
    assert_eq!(
        RecursiveBlr::from_batch(prior, none, nan_phi).err(),
        Some(BlrError::NonFiniteSample)
    );
    let inf_y = [(Vector2::new(1.0, 0.0), f64::INFINITY)];
    assert_eq!(
        RecursiveBlr::from_batch(prior, none, inf_y).err(),
        Some(BlrError::NonFiniteSample)
    );
    let huge = [(Vector2::new(1e200, 1e200), 1.0)];
    assert_eq!(
        RecursiveBlr::from_batch(prior, none, huge).err(),
        Some(BlrError::Overflow)
    );
}

/// The same moderate stream in f32 and f64, both started from a model fitted
/// in f64 and cast, as on the device.
#[test]
fn f32_agrees_with_f64() {
    let prior = NigPrior::isotropic(Vector2::new(0.5, 0.0), 4.0, 2.0, 0.05).expect("prior");
    let mut rng = Rng::new(7);
    let mut stream = |n: usize| -> Vec<(Vector2<f64>, f64)> {
        (0..n)
            .map(|_| {
                let phi = Vector2::new(rng.symmetric() * 2.0, 1.0 + 0.5 * rng.symmetric());
                (phi, 0.9 * phi[0] - 0.3 * phi[1] + 0.05 * rng.symmetric())
            })
            .collect()
    };
    let training = stream(500);
    let mut wide =
        RecursiveBlr::from_batch(prior, Forgetting::default(), training).expect("batch fit");
    let mut narrow: RecursiveBlr<f32, 2> = wide.cast().expect("cast");
    for (phi, y) in stream(2000) {
        wide.update(&phi, y).expect("f64 update");
        narrow
            .update(&phi.cast::<f32>(), y as f32)
            .expect("f32 update");
    }
    for i in 0..2 {
        assert_close(narrow.weights()[i] as f64, wide.weights()[i], 1e-4, "m");
        for j in 0..2 {
            let scale = wide.covariance_factor().abs().max();
            let diff = narrow.covariance_factor()[(i, j)] as f64 - wide.covariance_factor()[(i, j)];
            assert!(diff.abs() <= 1e-3 * scale, "P[{i},{j}] differs by {diff}");
        }
    }
    assert_close(narrow.a() as f64, wide.a(), 1e-5, "a");
    assert_close(narrow.b() as f64 / wide.b(), 1.0, 1e-3, "b");
    for (phi, y) in [
        (Vector2::new(0.4, 1.0), 0.1),
        (Vector2::new(-1.5, 0.7), -1.7),
    ] {
        let lp64 = wide.log_predictive(&phi, y);
        let lp32 = narrow.log_predictive(&phi.cast::<f32>(), y as f32) as f64;
        assert_close(lp32, lp64, 1e-3, "log predictive");
        let (p64, p32) = (wide.predict(&phi), narrow.predict(&phi.cast::<f32>()));
        assert_close(p32.variance as f64 / p64.variance, 1.0, 1e-3, "variance");
    }
}

/// For large `a` the Student-t is nearly Gaussian; the log-gamma ratio must
/// not cancel away in f32.
#[test]
fn log_predictive_stays_accurate_for_large_a() {
    let a = 1.0e6;
    let sigma2 = 0.04;
    let prior = NigPrior::<f64, 2> {
        mean: Vector2::new(1.0, -0.5),
        covariance: Matrix2::new(1e-4, 0.0, 0.0, 2e-4),
        a,
        b: a * sigma2,
    };
    let wide = RecursiveBlr::new(prior, Forgetting::none()).expect("blr");
    let narrow: RecursiveBlr<f32, 2> = wide.cast().expect("cast");
    let phi = Vector2::new(0.7, 1.2);
    let predictive = wide.predict(&phi);
    for z in [-3.0, -1.0, 0.0, 0.5, 2.0] {
        let y = predictive.mean + z * predictive.scale2.sqrt();
        let gaussian = -0.5 * (2.0 * std::f64::consts::PI * predictive.scale2).ln() - 0.5 * z * z;
        let lp64 = wide.log_predictive(&phi, y);
        assert!(
            (lp64 - gaussian).abs() < 1e-5,
            "z = {z}: {lp64} vs {gaussian}"
        );
        let lp32 = narrow.log_predictive(&phi.cast::<f32>(), y as f32) as f64;
        assert!(
            (lp32 - lp64).abs() < 1e-4,
            "z = {z}: f32 {lp32} vs f64 {lp64}"
        );
    }
}

/// The density integrates to one and its second moment is `variance`
/// (trapezoid rule, here, independent of the closed forms).
#[test]
fn predictive_density_integrates_to_one_with_the_stated_variance() {
    let prior = NigPrior::<f64, 2> {
        mean: Vector2::new(0.2, 0.1),
        covariance: Matrix2::new(0.5, 0.1, 0.1, 0.3),
        a: 5.0,
        b: 0.8,
    };
    let blr = RecursiveBlr::new(prior, Forgetting::none()).expect("blr");
    let phi = Vector2::new(1.0, -2.0);
    let p = blr.predict(&phi);
    let half_width = 400.0 * p.scale2.sqrt();
    let steps = 400_000;
    let h = 2.0 * half_width / steps as f64;
    let (mut mass, mut second) = (0.0, 0.0);
    for i in 0..=steps {
        let y = p.mean - half_width + h * i as f64;
        let weight = if i == 0 || i == steps { 0.5 } else { 1.0 };
        let density = blr.log_predictive(&phi, y).exp();
        mass += weight * density * h;
        second += weight * density * (y - p.mean).powi(2) * h;
    }
    assert!((mass - 1.0).abs() < 1e-6, "mass {mass}");
    assert!(
        (second / p.variance - 1.0).abs() < 1e-4,
        "E[z²] {second} vs {}",
        p.variance
    );
}

/// A model without a finite predictive variance (`a ≤ 1`, `ν ≤ 2`) is never
/// built: not from a prior, not as a batch fit, not by a cast whose rounding
/// brings `a` to 1; and a `λ_σ ≤ ½`, whose fixed point `1/(2(1 − λ_σ)) ≤ 1`
/// would take `a` there, is refused too.
#[test]
fn models_without_a_finite_predictive_variance_are_never_built() {
    assert_eq!(
        NigPrior::isotropic(Vector2::<f64>::zeros(), 1.0, 0.8, 0.5).err(),
        Some(BlrError::PriorShapeAtMostOne)
    );
    assert_eq!(
        NigPrior::isotropic(Vector2::<f64>::zeros(), 1.0, 1.0, 0.5).err(),
        Some(BlrError::PriorShapeAtMostOne)
    );
    let prior = NigPrior::isotropic(Vector2::<f64>::zeros(), 1.0, 1.0 + 1e-12, 0.5).expect("a > 1");
    let blr = RecursiveBlr::new(prior, Forgetting::none()).expect("blr");
    let p = blr.predict(&Vector2::new(1.0, 1.0));
    assert!(p.variance.is_finite() && p.variance > 0.0);
    // 1 + 1e-12 is 1 in f32.
    assert_eq!(blr.cast::<f32>().err(), Some(BlrError::PriorShapeAtMostOne));
    let one = NigPrior { a: 1.0, ..prior };
    let samples = [(Vector2::new(1.0, 0.0), 1.0)];
    assert_eq!(
        RecursiveBlr::from_batch(one, Forgetting::none(), samples).err(),
        Some(BlrError::PriorShapeAtMostOne)
    );
    let half = Forgetting {
        weights: 0.99,
        noise: 0.5,
    };
    assert_eq!(
        RecursiveBlr::new(prior, half).err(),
        Some(BlrError::InvalidForgetting)
    );
    let mut blr = blr;
    assert_eq!(blr.set_forgetting(half), Err(BlrError::InvalidForgetting));
}

/// The rounding argument of `Forgetting::validate` at its edge: the
/// smallest admissible `λ_σ` and the smallest `a > 1`, then many updates
/// that bring no information about σ² (e = 0), in f64 and f32.
fn shape_stays_above_one_at_the_edge<T: infeat::Scalar>() {
    let just_above_half = T::of(0.5) + T::EPSILON * T::of(0.5);
    let prior = NigPrior::isotropic(
        SVector::<T, 2>::zeros(),
        T::ONE,
        T::ONE + T::EPSILON,
        T::of(0.1),
    )
    .expect("a > 1");
    let forgetting = Forgetting {
        weights: T::ONE,
        noise: just_above_half,
    };
    let mut blr = RecursiveBlr::new(prior, forgetting).expect("λ_σ > ½");
    for _ in 0..1000 {
        blr.update(&SVector::<T, 2>::zeros(), T::ZERO)
            .expect("update");
        assert!(blr.a() > T::ONE, "a = {}", blr.a().to_f64());
        assert!(blr.noise_variance().finite());
    }
}

#[test]
fn shape_stays_above_one_at_the_edge_f64() {
    shape_stays_above_one_at_the_edge::<f64>();
}

#[test]
fn shape_stays_above_one_at_the_edge_f32() {
    shape_stays_above_one_at_the_edge::<f32>();
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(64))]

    /// Whatever model is accepted (any `a` above 1, any forgetting that
    /// validates) stays at `a > 1` with a finite predictive variance through
    /// any sequence of samples, rejected ones included, in f64 and f32.
    #[test]
    fn no_sequence_of_updates_brings_a_to_one(
        a_excess in prop::sample::select(vec![1e-15, 1e-7, 1e-3, 0.2, 3.0]),
        weights in 0.3..=1.0f64,
        noise in 0.0..=1.0f64,
        rows in prop::collection::vec(
            (prop::array::uniform2(-1e3..1e3f64), prop::sample::select(vec![0.0, 1e-3, 1.0, 1e6])), 1..300),
    ) {
        let prior = NigPrior {
            mean: Vector2::zeros(),
            covariance: Matrix2::identity(),
            a: 1.0 + a_excess,
            b: 0.1,
        };
        let forgetting = Forgetting { weights, noise };
        let Ok(mut blr) = RecursiveBlr::new(prior, forgetting) else {
            // Only a λ_σ at or below ½ may be refused here.
            prop_assert!(noise <= 0.5);
            return Ok(());
        };
        let mut small: Option<RecursiveBlr<f32, 2>> = blr.cast().ok();
        for (phi, y) in rows {
            let phi = Vector2::from(phi);
            let _ = blr.update(&phi, y);
            prop_assert!(blr.a() > 1.0, "a = {}", blr.a());
            let v = blr.predict(&phi).variance;
            prop_assert!(v.is_finite() && v > 0.0, "variance {}", v);
            if let Some(small) = small.as_mut() {
                let phi32 = phi.map(|x| x as f32);
                let _ = small.update(&phi32, y as f32);
                prop_assert!(small.a() > 1.0, "f32 a = {}", small.a());
                prop_assert!(small.predict(&phi32).variance > 0.0);
            }
        }
    }

    /// With separate factors the state is what the module docs say: `(m, P)`
    /// the `λ_w`-weighted Gaussian posterior, `a = λ_σⁿa0 + ½Σλ_σ^(n−i)` and
    /// `b = λ_σⁿb0 + ½Σλ_σ^(n−i)eᵢ²/sᵢ` with the one-step prediction errors
    /// of that weighted fit (computed here from weighted batches).
    #[test]
    fn separate_forgetting_factors_give_the_documented_state(
        prior in prior3(),
        samples in data3(30),
        lambda_w in 0.8..1.0f64,
        lambda_s in 0.8..1.0f64,
    ) {
        let forgetting = Forgetting { weights: lambda_w, noise: lambda_s };
        let inactive = Guards { max_variance: SVector::repeat(1e300), min_b: 1e-300 };
        let recursive = run_recursive(prior, forgetting, Some(inactive), &samples);
        prop_assert_eq!(recursive.guard_activity(), GuardActivity::default());
        let n = samples.len();
        let mut a = prior.a * lambda_s.powi(n as i32);
        let mut b = prior.b * lambda_s.powi(n as i32);
        for (i, (phi, y)) in samples.iter().enumerate() {
            // The λ_w-weighted fit of the first i samples (its m and P do
            // not depend on the noise factor).
            let before = weighted_batch(&prior, &samples[..i], lambda_w);
            let e = y - phi.dot(&before.mean);
            let s = 1.0 + phi.dot(&(before.covariance * phi)) / lambda_w;
            let weight = lambda_s.powi((n - 1 - i) as i32);
            a += 0.5 * weight;
            b += 0.5 * weight * e * e / s;
        }
        let fit = weighted_batch(&prior, &samples, lambda_w);
        let reference = WeightedBatch { a, b, ..fit };
        assert_state_close(&recursive, &reference, 1e-8);
    }
}

#[test]
fn forgetting_without_excitation_stops_at_the_variance_cap() {
    let prior = NigPrior::isotropic(Vector2::zeros(), 0.01, 2.0, 0.1).expect("prior");
    let mut blr = RecursiveBlr::new(prior, Forgetting::default()).expect("blr");
    let cap = blr.guards().max_variance;
    assert_eq!(cap, Vector2::new(1.0, 1.0));
    // Long enough for λ_σⁿ·b0 to fall below the floor ε·b0.
    for _ in 0..20_000 {
        blr.update(&Vector2::zeros(), 0.0).expect("sample");
    }
    let p = blr.covariance_factor();
    for i in 0..2 {
        assert!(p[(i, i)] <= cap[i] * (1.0 + 1e-12) && p[(i, i)] > 0.99 * cap[i]);
    }
    assert!(blr.guard_activity().inflation_capped > 0);
    // σ² forgets too, but b stays at or above its floor.
    assert!(blr.b() >= blr.guards().min_b && blr.b() > 0.0);
    assert!(blr.guard_activity().noise_floored > 0);
}

/// Stabilised forgetting against its information form written out here:
/// `Λ ← λΛ + (1 − λ)ρΛ_a`, `η ← λη + (1 − λ)ρΛ_a m_a`, then `Λ += φφᵀ`,
/// `η += φy`; the recursive model must hold `P = Λ⁻¹` and `m = Λ⁻¹η`
/// after every sample of a random stream, and without excitation relax to
/// the anchor: `m → m_a`, `P → P_a/ρ`.
#[test]
fn anchored_forgetting_matches_its_information_form_and_relaxes_to_the_anchor() {
    let prior = NigPrior {
        mean: Vector2::new(1.2, -0.4),
        covariance: Matrix2::new(0.02, 0.005, 0.005, 0.03),
        a: 20.0,
        b: 2.0,
    };
    let forgetting = Forgetting {
        weights: 0.98,
        noise: 0.995,
    };
    let rho = 0.3;
    let mut blr = RecursiveBlr::new(prior, forgetting).expect("blr");
    assert!(!blr.is_anchored());
    blr.anchor_at_posterior(rho).expect("anchored");
    assert!(blr.is_anchored());
    let anchor_info = prior.covariance.try_inverse().expect("invertible") * rho;
    let anchor_eta = anchor_info * prior.mean;
    let mut info = prior.covariance.try_inverse().expect("invertible");
    let mut eta = info * prior.mean;
    let mut rng = Rng::new(17);
    for k in 0..400 {
        let phi = Vector2::new(rng.range(-1.0, 1.0), rng.range(-0.5, 0.5));
        let y = 0.7 * phi[0] - 1.1 * phi[1] + 0.1 * rng.normal();
        blr.update(&phi, y).expect("sample");
        info = info * forgetting.weights + anchor_info * (1.0 - forgetting.weights);
        eta = eta * forgetting.weights + anchor_eta * (1.0 - forgetting.weights);
        info += phi * phi.transpose();
        eta += phi * y;
        let p = info.try_inverse().expect("invertible");
        let m = p * eta;
        for i in 0..2 {
            assert_close(blr.weights()[i], m[i], 1e-9, &format!("mean {i} at {k}"));
            for j in 0..2 {
                assert_close(
                    blr.covariance_factor()[(i, j)],
                    p[(i, j)],
                    1e-9,
                    &format!("P at {k}"),
                );
            }
        }
    }
    // The data moved the weights towards (0.7, −1.1); without excitation
    // they go back to the anchor's, and P to P_a/ρ.
    assert!((blr.weights()[0] - prior.mean[0]).abs() > 0.2);
    for _ in 0..3000 {
        blr.update(&Vector2::zeros(), 0.0).expect("sample");
    }
    for i in 0..2 {
        assert_close(blr.weights()[i], prior.mean[i], 1e-9, "relaxed mean");
        for j in 0..2 {
            assert_close(
                blr.covariance_factor()[(i, j)],
                prior.covariance[(i, j)] / rho,
                1e-9,
                "relaxed P",
            );
        }
    }
    // Plain forgetting keeps the weights where the data left them.
    let mut plain = RecursiveBlr::new(prior, forgetting).expect("blr");
    for _ in 0..50 {
        plain.update(&Vector2::new(1.0, 0.0), 0.0).expect("sample");
    }
    let moved = plain.weights()[0];
    for _ in 0..3000 {
        plain.update(&Vector2::zeros(), 0.0).expect("sample");
    }
    assert_close(
        plain.weights()[0],
        moved,
        1e-12,
        "plain forgetting keeps the weights",
    );
    // Strength outside [0, 1] is refused; 0 removes the anchor; a cast keeps it.
    assert_eq!(
        blr.anchor_at_posterior(1.5),
        Err(BlrError::InvalidForgetting)
    );
    assert!(blr.cast::<f32>().expect("cast").is_anchored());
    blr.anchor_at_posterior(0.0).expect("removed");
    assert!(!blr.is_anchored());
}

#[test]
fn cast_round_trips_and_reports_overflow() {
    let prior = NigPrior {
        mean: Vector2::new(0.25, -1.5),
        covariance: Matrix2::new(0.5, 0.125, 0.125, 0.75),
        a: 3.0,
        b: 0.5,
    };
    // Values exact in f32, so the round trip is exact.
    let forgetting = Forgetting {
        weights: 0.96875,
        noise: 0.9921875,
    };
    let blr = RecursiveBlr::new(prior, forgetting).expect("blr");
    let narrow: RecursiveBlr<f32, 2> = blr.cast().expect("cast");
    let back: RecursiveBlr<f64, 2> = narrow.cast().expect("cast back");
    assert_eq!(back, blr);
    let huge = NigPrior {
        mean: Vector2::new(1e300, 0.0),
        ..prior
    };
    let blr = RecursiveBlr::new(huge, Forgetting::default()).expect("blr");
    assert_eq!(blr.cast::<f32>().err(), Some(BlrError::Overflow));
}

/// Invariants checked along the long runs: exactly symmetric, positive
/// definite (Cholesky here), every entry bounded by the caps, a and b
/// positive and finite, the mean finite and bounded.
fn check_invariants<T: infeat::Scalar>(blr: &RecursiveBlr<T, 2>, context: &str) {
    let p: SMatrix<f64, 2, 2> = blr.covariance_factor().map(|x| x.to_f64());
    assert_eq!(p[(0, 1)], p[(1, 0)], "{context}: P not symmetric");
    assert!(
        p.cholesky().is_some(),
        "{context}: P not positive definite: {p}"
    );
    for i in 0..2 {
        let cap = blr.guards().max_variance[i].to_f64();
        assert!(
            p[(i, i)] <= cap * 1.001,
            "{context}: P[{i}{i}] = {} above cap",
            p[(i, i)]
        );
    }
    let (a, b) = (blr.a().to_f64(), blr.b().to_f64());
    assert!(
        a.is_finite() && a > 0.0 && b.is_finite() && b > 0.0,
        "{context}: a {a}, b {b}"
    );
    assert!(b >= blr.guards().min_b.to_f64(), "{context}: b below floor");
    assert!(
        blr.weights().iter().all(|w| w.to_f64().abs() < 1e3),
        "{context}: mean {:?}",
        blr.weights()
    );
}

/// 10⁶ updates through the cases that break naive recursive least squares:
/// rich excitation, none at all (φ = 0) under forgetting, a constant φ with
/// and without forgetting; then the model must still recover the true weights.
fn million_updates<T: infeat::Scalar>() {
    let true_weights = [0.7, -0.2];
    let prior = NigPrior::isotropic(
        SVector::<T, 2>::zeros(),
        T::of(1.0),
        T::of(2.0),
        T::of(0.01),
    )
    .expect("prior");
    let mut blr = RecursiveBlr::new(prior, Forgetting::default()).expect("blr");
    let mut rng = Rng::new(42);
    let phase_length = 250_000;
    let phases: [(&str, Forgetting<T>); 4] = [
        ("random excitation", Forgetting::default()),
        ("no excitation", Forgetting::default()),
        ("constant excitation", Forgetting::default()),
        ("constant excitation, no forgetting", Forgetting::none()),
    ];
    for (phase, (name, forgetting)) in phases.iter().enumerate() {
        blr.set_forgetting(*forgetting).expect("forgetting");
        for n in 0..phase_length {
            let phi = match phase {
                0 => [rng.symmetric(), rng.symmetric()],
                1 => [0.0, 0.0],
                _ => [1.0, 0.3],
            };
            let y = true_weights[0] * phi[0] + true_weights[1] * phi[1] + 0.05 * rng.symmetric();
            let phi = SVector::<T, 2>::new(T::of(phi[0]), T::of(phi[1]));
            blr.update(&phi, T::of(y)).expect("finite sample accepted");
            if n % 1000 == 999 {
                check_invariants(&blr, name);
            }
        }
    }
    blr.set_forgetting(Forgetting::default())
        .expect("forgetting");
    for _ in 0..2_000 {
        let phi = [rng.symmetric(), rng.symmetric()];
        let y = true_weights[0] * phi[0] + true_weights[1] * phi[1] + 0.05 * rng.symmetric();
        blr.update(
            &SVector::<T, 2>::new(T::of(phi[0]), T::of(phi[1])),
            T::of(y),
        )
        .expect("finite sample accepted");
    }
    check_invariants(&blr, "recovery");
    for (estimate, truth) in blr.weights().iter().zip(true_weights) {
        assert!(
            (estimate.to_f64() - truth).abs() < 0.02,
            "{estimate} vs {truth}"
        );
    }
    let activity = blr.guard_activity();
    assert!(activity.inflation_capped > 0, "{activity:?}");
}

#[test]
fn million_updates_stay_positive_definite_and_bounded_f64() {
    million_updates::<f64>();
}

#[test]
fn million_updates_stay_positive_definite_and_bounded_f32() {
    million_updates::<f32>();
}

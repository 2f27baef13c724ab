//! Property tests of `infeat::input_feature`: the refined inverse of a learned
//! pair on forward networks built monotone in `u` (no training needed), the
//! identity pair, and invalid input.

use infeat::input_feature::{
    FeatureModel, IdentityFeature, InputFeatureModel, Inversion, InversionStatus, LearnedFeature,
    Refinement,
};
use infeat::mlp::{FeatureMlp, Standardisation};
use infeat::{Interval, Twist};
use infeat_tests::Rng;
use proptest::prelude::*;

const WIDTH: usize = 20;

/// A forward network monotone in its third input `u`: every weight on a path
/// from `u` to the output has one sign (ReLU is non-decreasing), and unit 0 of
/// each hidden layer is always active (bias 20 ≫ |standardised input|) and
/// carries `u` straight through, so the map is strictly monotone. The other
/// units switch on and off, so `f` has kinks in `u`, `v` and `ω`.
fn monotone_forward(seed: u64, increasing: bool) -> FeatureMlp<f64> {
    let mut rng = Rng::new(seed);
    let mut p = Vec::with_capacity(941);
    for r in 0..WIDTH {
        if r == 0 {
            p.extend([0.0, 0.0, 1.0]);
        } else {
            p.extend([rng.symmetric(), rng.symmetric(), 1.5 * rng.uniform()]);
        }
    }
    p.extend((0..WIDTH).map(|r| if r == 0 { 20.0 } else { rng.symmetric() }));
    for _ in 0..2 {
        for r in 0..WIDTH {
            for c in 0..WIDTH {
                p.push(if r == 0 {
                    f64::from(u8::from(c == 0))
                } else {
                    0.4 * rng.uniform()
                });
            }
        }
        p.extend((0..WIDTH).map(|r| if r == 0 { 0.0 } else { 2.0 * rng.symmetric() }));
    }
    let sign = if increasing { 1.0 } else { -1.0 };
    p.extend((0..WIDTH).map(|c| {
        sign * if c == 0 {
            0.05 + 0.3 * rng.uniform()
        } else {
            0.3 * rng.uniform()
        }
    }));
    p.push(rng.symmetric());
    let scaling = Standardisation::new(
        [
            0.3 * rng.symmetric(),
            0.2 * rng.symmetric(),
            0.3 * rng.symmetric(),
        ],
        [
            0.5 + rng.uniform(),
            0.3 + rng.uniform(),
            0.5 + 1.5 * rng.uniform(),
        ],
        rng.symmetric(),
        0.3 + 1.5 * rng.uniform(),
    )
    .expect("valid scaling");
    FeatureMlp::from_params(&p, scaling).expect("finite params")
}

/// An unrelated random network: a poor initial guess for the inverse.
fn random_inverse(seed: u64) -> FeatureMlp<f64> {
    let mut rng = Rng::new(seed ^ 0xA5A5_A5A5);
    let p: Vec<f64> = (0..941).map(|_| 0.4 * rng.symmetric()).collect();
    FeatureMlp::from_params(&p, Standardisation::identity()).expect("finite params")
}

/// A secant inverse: the straight line through `(f(0, lo), lo)` and
/// `(f(0, hi), hi)` at the state ξ = 0, built from one always-active unit.
/// Exact only where `f` is affine: a realistic rough guess.
fn secant_inverse(forward: &FeatureMlp<f64>, limits: &Interval<f64>) -> FeatureMlp<f64> {
    let f_lo = forward.forward(&[0.0, 0.0, limits.lo]);
    let f_hi = forward.forward(&[0.0, 0.0, limits.hi]);
    let k = (limits.hi - limits.lo) / (f_hi - f_lo);
    let offset = 1e3; // keeps the pass-through units active for any feature in range
    let mut p = vec![0.0; 941];
    p[2] = 1.0; // first layer, unit 0, input 2 (the feature)
    p[60] = offset; // first layer bias of unit 0
    p[80] = 1.0; // inner layer 0, unit 0 <- unit 0
    p[500] = 1.0; // inner layer 1, unit 0 <- unit 0
    p[920] = k; // output weight of unit 0
    p[940] = limits.lo - k * (f_lo + offset);
    FeatureMlp::from_params(&p, Standardisation::identity()).expect("finite params")
}

fn learned(seed: u64, increasing: bool, refinement: Refinement<f64>) -> LearnedFeature<f64> {
    LearnedFeature::new(
        monotone_forward(seed, increasing),
        random_inverse(seed),
        refinement,
    )
}

fn refinement(max_iterations: u8) -> Refinement<f64> {
    Refinement::new(max_iterations, Refinement::<f64>::default_tolerance()).expect("valid")
}

fn tolerance_at<T: infeat::Scalar>(r: &Refinement<T>, a: T) -> T {
    r.tolerance() * a.abs().max(T::ONE)
}

/// Properties every inversion with valid input satisfies.
fn check_contract<M: InputFeatureModel<f64>>(
    m: &M,
    xi: &Twist<f64>,
    a: f64,
    limits: &Interval<f64>,
    inv: &Inversion<f64>,
) -> Result<(), TestCaseError> {
    prop_assert!(
        limits.contains(inv.command),
        "{:?} outside {:?}",
        inv,
        limits
    );
    prop_assert_eq!(
        inv.residual.to_bits(),
        (m.feature(xi, inv.command) - a).to_bits()
    );
    if inv.saturated {
        prop_assert!(inv.command == limits.lo || inv.command == limits.hi);
        prop_assert_eq!(inv.status, InversionStatus::Saturated);
    }
    Ok(())
}

fn state() -> impl Strategy<Value = Twist<f64>> {
    (-1.0f64..2.5, -1.0f64..1.0).prop_map(|(v, omega)| Twist { v, omega })
}

fn limits() -> impl Strategy<Value = Interval<f64>> {
    (0.05f64..3.0, 0.05f64..3.0).prop_map(|(a, b)| Interval::new(-a, b).expect("ordered"))
}

#[test]
fn refinement_settings_are_validated() {
    let d = Refinement::<f64>::default();
    assert_eq!(d.max_iterations(), 8);
    assert_eq!(d.tolerance(), 4096.0 * f64::EPSILON);
    assert_eq!(
        Refinement::<f32>::default().tolerance(),
        4096.0 * f32::EPSILON
    );
    for bad in [0.0, -1e-9, f64::NAN, f64::INFINITY] {
        assert_eq!(Refinement::new(8, bad), None);
    }
    assert!(Refinement::new(0, 1e-6).is_some());
}

#[test]
fn identity_pair_is_clamping() {
    let m = IdentityFeature;
    let xi = Twist {
        v: 0.5,
        omega: -0.2,
    };
    let lim = Interval::new(-1.0, 2.0).expect("ordered");
    assert_eq!(InputFeatureModel::<f64>::feature(&m, &xi, 0.3), 0.3);
    assert_eq!(m.feature_and_slope(&xi, -7.0), (-7.0, 1.0));
    assert_eq!(m.reachable(&xi, &lim), lim);
    let inside = m.command(&xi, 1.25, &lim);
    assert_eq!(
        inside,
        Inversion {
            command: 1.25,
            residual: 0.0,
            iterations: 0,
            saturated: false,
            status: InversionStatus::Converged
        }
    );
    let above = m.command(&xi, 3.0, &lim);
    assert_eq!(
        (above.command, above.residual, above.saturated),
        (2.0, -1.0, true)
    );
    assert_eq!(above.status, InversionStatus::Saturated);
    let below = m.command(&xi, -1.5, &lim);
    assert_eq!(
        (below.command, below.residual, below.saturated),
        (-1.0, 0.5, true)
    );
    // At a limit exactly: reachable, not saturated.
    assert_eq!(m.command(&xi, 2.0, &lim).status, InversionStatus::Converged);
}

#[test]
fn invalid_input_gives_the_safe_command() {
    let learned = learned(11, true, Refinement::default());
    let models: [FeatureModel<f64>; 2] = [IdentityFeature.into(), learned.into()];
    let good_xi = Twist { v: 1.0, omega: 0.1 };
    let positive = Interval::new(0.5, 2.0).expect("ordered");
    let straddling = Interval::new(-1.0, 2.0).expect("ordered");
    let bad_limits = [
        Interval { lo: 1.0, hi: -1.0 },
        Interval {
            lo: f64::NAN,
            hi: 1.0,
        },
        Interval {
            lo: -1.0,
            hi: f64::INFINITY,
        },
    ];
    for m in &models {
        for a in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let inv = m.command(&good_xi, a, &straddling);
            assert_eq!(
                (inv.command, inv.status),
                (0.0, InversionStatus::InvalidInput)
            );
            let inv = m.command(&good_xi, a, &positive);
            assert_eq!(
                (inv.command, inv.status),
                (0.5, InversionStatus::InvalidInput)
            );
            assert!(!inv.saturated);
        }
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for xi in [Twist { v: bad, omega: 0.0 }, Twist { v: 0.0, omega: bad }] {
                let inv = m.command(&xi, 0.3, &positive);
                assert_eq!(
                    (inv.command, inv.status),
                    (0.5, InversionStatus::InvalidInput)
                );
                assert_eq!(m.reachable(&xi, &positive), Interval { lo: 0.0, hi: 0.0 });
            }
        }
        for lim in &bad_limits {
            let inv = m.command(&good_xi, 0.3, lim);
            assert_eq!(
                (inv.command, inv.status),
                (0.0, InversionStatus::InvalidInput)
            );
            assert_eq!(m.reachable(&good_xi, lim), Interval { lo: 0.0, hi: 0.0 });
        }
    }
}

#[test]
fn overflowing_forward_model_is_reported() {
    let huge =
        FeatureMlp::from_params(&[1e300f64; 941], Standardisation::identity()).expect("finite");
    let m = LearnedFeature::new(huge, random_inverse(1), Refinement::default());
    let xi = Twist { v: 1.0, omega: 1.0 };
    let lim = Interval::new(0.5, 2.0).expect("ordered");
    let inv = m.command(&xi, 0.0, &lim);
    assert_eq!(
        (inv.command, inv.status),
        (0.5, InversionStatus::ModelNotFinite)
    );
    assert_eq!(m.reachable(&xi, &lim), Interval { lo: 0.0, hi: 0.0 });
}

#[test]
fn zero_iterations_returns_the_clamped_network_guess() {
    let m = learned(5, true, refinement(0));
    let xi = Twist { v: 0.4, omega: 0.0 };
    let lim = Interval::new(-2.0, 2.0).expect("ordered");
    let r = m.reachable(&xi, &lim);
    let a = 0.5 * (r.lo + r.hi);
    let inv = m.command(&xi, a, &lim);
    assert_eq!(inv.iterations, 0);
    let guess = lim.clamp(m.raw_inverse(&xi, a));
    let ends_and_guess = [lim.lo, lim.hi, guess];
    assert!(ends_and_guess.contains(&inv.command));
    let best = ends_and_guess
        .iter()
        .map(|&u| (m.feature(&xi, u) - a).abs())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(inv.residual.abs(), best);
}

#[test]
fn default_refinement_converges_from_a_secant_guess() {
    // Typical use: a learned inverse close to right, the default 8 steps.
    let mut converged = 0;
    let mut iterations = 0u32;
    let cases = 300u64;
    let mut rng = Rng::new(99);
    for seed in 0..cases {
        let forward = monotone_forward(seed, seed % 2 == 0);
        let lim =
            Interval::new(-0.2 - 2.0 * rng.uniform(), 0.2 + 2.0 * rng.uniform()).expect("ordered");
        let inverse = secant_inverse(&forward, &lim);
        let m = LearnedFeature::new(forward, inverse, Refinement::default());
        let xi = Twist {
            v: 0.5 * rng.symmetric(),
            omega: 0.3 * rng.symmetric(),
        };
        let r = m.reachable(&xi, &lim);
        let a = r.lo + rng.uniform() * (r.hi - r.lo);
        let inv = m.command(&xi, a, &lim);
        assert!(lim.contains(inv.command));
        assert!(inv.iterations <= 8);
        assert!(!inv.saturated);
        if inv.status == InversionStatus::Converged {
            assert!(inv.residual.abs() <= tolerance_at(m.refinement(), a));
            converged += 1;
        } else {
            assert_eq!(inv.status, InversionStatus::NotConverged);
        }
        iterations += u32::from(inv.iterations);
    }
    let mean_iterations = f64::from(iterations) / cases as f64;
    assert!(
        converged as f64 >= 0.98 * cases as f64,
        "converged {converged}/{cases}"
    );
    assert!(mean_iterations <= 4.0, "mean iterations {mean_iterations}");
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    #[test]
    fn round_trip_inside_the_reachable_set(
        seed in any::<u64>(), increasing in any::<bool>(), xi in state(), lim in limits(), t in 0.0f64..=1.0,
    ) {
        // A poor (random) initial guess and a generous cap: the bracketed
        // iteration must still reach the tolerance.
        let m = learned(seed, increasing, refinement(64));
        let r = m.reachable(&xi, &lim);
        let (f_lo, f_hi) = (m.feature(&xi, lim.lo), m.feature(&xi, lim.hi));
        prop_assert_eq!(r, Interval { lo: f_lo.min(f_hi), hi: f_lo.max(f_hi) });
        let strictly_monotone = if increasing { f_hi > f_lo } else { f_hi < f_lo };
        prop_assert!(strictly_monotone);
        let a = r.lo + t * (r.hi - r.lo);
        let inv = m.command(&xi, a, &lim);
        check_contract(&m, &xi, a, &lim, &inv)?;
        prop_assert_eq!(inv.status, InversionStatus::Converged, "{:?}", inv);
        prop_assert!(!inv.saturated);
        prop_assert!(inv.residual.abs() <= tolerance_at(m.refinement(), a));
    }

    #[test]
    fn unreachable_features_saturate_at_the_right_limit(
        seed in any::<u64>(), increasing in any::<bool>(), xi in state(), lim in limits(),
        gap in 1e-6f64..1e3, above in any::<bool>(),
    ) {
        let m = learned(seed, increasing, Refinement::default());
        let r = m.reachable(&xi, &lim);
        let a = if above { r.hi + gap } else { r.lo - gap };
        let inv = m.command(&xi, a, &lim);
        check_contract(&m, &xi, a, &lim, &inv)?;
        prop_assert!(inv.saturated);
        prop_assert_eq!(inv.iterations, 0);
        let expected = if above == increasing { lim.hi } else { lim.lo };
        prop_assert_eq!(inv.command, expected);
        // f(limit) is the end of the reachable set nearer to `a`.
        let sign_ok = if above { inv.residual < 0.0 } else { inv.residual > 0.0 };
        prop_assert!(sign_ok);
    }

    #[test]
    fn command_is_always_within_the_limits(
        seed in any::<u64>(), increasing in any::<bool>(),
        v in -50.0f64..50.0, omega in -20.0f64..20.0,
        lo in -1e3f64..1e3, width in 0.0f64..1e3,
        a in prop_oneof![-1e6f64..1e6, -10.0f64..10.0],
        max_iterations in 0u8..20,
    ) {
        let xi = Twist { v, omega };
        let lim = Interval::new(lo, lo + width).expect("ordered");
        let m = learned(seed, increasing, refinement(max_iterations));
        let inv = m.command(&xi, a, &lim);
        check_contract(&m, &xi, a, &lim, &inv)?;
        prop_assert!(inv.iterations <= max_iterations);
        prop_assert!(inv.status != InversionStatus::InvalidInput && inv.status != InversionStatus::ModelNotFinite);
        // Never worse than the two limits or the clamped network guess.
        let candidates = [lim.lo, lim.hi, lim.clamp(m.raw_inverse(&xi, a))];
        let best = candidates.iter().map(|&u| (m.feature(&xi, u) - a).abs()).fold(f64::INFINITY, f64::min);
        prop_assert!(inv.residual.abs() <= best);
        if inv.status == InversionStatus::Converged {
            prop_assert!(inv.residual.abs() <= tolerance_at(m.refinement(), a));
        }
    }

    #[test]
    fn feature_slope_is_the_networks_gradient(seed in any::<u64>(), xi in state(), u in -3.0f64..3.0) {
        let m = learned(seed, true, Refinement::default());
        let (f, slope) = m.feature_and_slope(&xi, u);
        let (y, grad) = m.forward().forward_with_gradient(&[xi.v, xi.omega, u]);
        prop_assert_eq!((f, slope), (y, grad[2]));
        prop_assert_eq!(f, m.feature(&xi, u));
        // Unit 0's pass-through path makes the map strictly increasing.
        prop_assert!(slope > 0.0);
    }

    #[test]
    fn reachable_set_holds_every_feature_of_a_monotone_map(
        seed in any::<u64>(), increasing in any::<bool>(), xi in state(), lim in limits(), t in 0.0f64..=1.0,
    ) {
        let m = learned(seed, increasing, Refinement::default());
        let r = m.reachable(&xi, &lim);
        prop_assert!(r.lo <= r.hi);
        prop_assert!(r.contains(m.feature(&xi, lim.lo + t * (lim.hi - lim.lo))));
    }

    #[test]
    fn enum_delegates_to_the_pair(seed in any::<u64>(), xi in state(), lim in limits(), a in -5.0f64..5.0) {
        let l = learned(seed, true, Refinement::default());
        let e = FeatureModel::Learned(l.clone());
        prop_assert_eq!(e.command(&xi, a, &lim), l.command(&xi, a, &lim));
        prop_assert_eq!(e.reachable(&xi, &lim), l.reachable(&xi, &lim));
        prop_assert_eq!(e.feature_and_slope(&xi, a), l.feature_and_slope(&xi, a));
        let id = FeatureModel::<f64>::Identity(IdentityFeature);
        prop_assert_eq!(id.command(&xi, a, &lim), IdentityFeature.command(&xi, a, &lim));
        prop_assert_eq!(id.feature(&xi, a), a);
        let inv = id.command(&xi, a, &lim);
        check_contract(&id, &xi, a, &lim, &inv)?;
        prop_assert_eq!(inv.saturated, !lim.contains(a));
    }

    #[test]
    fn f32_pair_round_trips_to_its_own_tolerance(
        seed in any::<u64>(), increasing in any::<bool>(), xi in state(), lim in limits(), t in 0.0f64..=1.0,
    ) {
        let r32 = Refinement::<f32>::new(32, Refinement::<f32>::default_tolerance()).expect("valid");
        let m64 = learned(seed, increasing, Refinement::default());
        let m = FeatureModel::Learned(m64).cast::<f32>(r32).expect("moderate weights fit f32");
        let xi = Twist { v: xi.v as f32, omega: xi.omega as f32 };
        let lim = Interval::new(lim.lo as f32, lim.hi as f32).expect("ordered");
        let r = m.reachable(&xi, &lim);
        let a = r.lo + t as f32 * (r.hi - r.lo);
        let inv = m.command(&xi, a, &lim);
        prop_assert!(lim.contains(inv.command));
        prop_assert_eq!(inv.status, InversionStatus::Converged, "{:?}", inv);
        prop_assert!(inv.residual.abs() <= tolerance_at(&r32, a));
    }
}

//! The controller's fallback chain and command safety: failed solves age
//! the plan and end in a controlled stop, missing and frozen measurements
//! are noticed, every command change stays within the per-sample limit, and
//! the SMPC's feature bounds follow a learned feature's reachable set along
//! the horizon.

use infeat::controller::{CandidateModel, MeasurementStatus, StepMode, StepReport};
use infeat::input_feature::{
    FeatureModel, IdentityFeature, InputFeatureModel, LearnedFeature, Refinement,
};
use infeat::mlp::{FeatureMlp, Standardisation};
use infeat::qp::QpStatus;
use infeat::smpc::SmpcError;
use infeat::{Interval, Pose, State, Twist};
use infeat_tests::fixtures::{
    config, controller, frozen, identity_candidate, line, plant, Ctrl, COMMAND_STEP, DT, STOP_RATE,
    TRUE_W,
};
use infeat_tests::Rng;

/// Drives the identity controller along the line for `samples` samples on
/// a slightly noisy plant (noise keeps consecutive measurements distinct, as
/// a real estimator's are) and returns it with the last true state.
fn cruising(samples: usize) -> (Box<Ctrl>, State<f64>, StepReport<f64>) {
    let mut ctrl = controller();
    let m = plant();
    let mut rng = Rng::new(11);
    let mut s = State::default();
    let mut last = None;
    for _ in 0..samples {
        let r = ctrl.step(&s);
        assert_eq!(r.mode, StepMode::Optimal, "{:?}", r.smpc_error);
        s = m.step(&s, [r.command.v, r.command.omega]);
        s.twist.v += 1e-4 * rng.normal();
        last = Some(r);
    }
    (ctrl, s, last.expect("at least one sample"))
}

/// Asserts that every command of `chain` differs from the one before it
/// (starting with `before`) by at most `limit` per channel.
fn assert_steps_within(before: [f64; 2], chain: &[StepReport<f64>], limit: [f64; 2]) {
    let mut last = before;
    for (k, r) in chain.iter().enumerate() {
        let now = [r.command.v, r.command.omega];
        for c in 0..2 {
            assert!(
                (now[c] - last[c]).abs() <= limit[c] + 1e-12,
                "sample {k} ({:?}): channel {c} stepped {} -> {} (limit {})",
                r.mode,
                last[c],
                now[c],
                limit[c]
            );
        }
        last = now;
    }
}

/// 5 s of NaN measurements while cruising at about 1.2 m/s: the command
/// follows the aged plan for 2.9 s, then ramps from the last command to
/// zero at `stop_rate` (1 m/s² here), never jumping. (The controller used to restart the ramp from zero after a
/// non-finite measurement: the speed command fell by the whole cruise speed
/// in one sample, which a `|v| ≤ |last v|` check does not notice.)
#[test]
fn nan_measurements_ramp_the_command_down_from_the_last_one() {
    let (mut ctrl, s, last) = cruising(60);
    let cruise = [last.command.v, last.command.omega];
    assert!(cruise[0] > 0.8, "not cruising: {cruise:?}");
    let bad = State {
        pose: Pose {
            x: f64::NAN,
            ..s.pose
        },
        twist: s.twist,
    };
    let chain: Vec<_> = (0..50).map(|_| ctrl.step(&bad)).collect();
    for r in &chain {
        assert_eq!(r.measurement, MeasurementStatus::NotFinite);
    }
    let stop_step = [STOP_RATE[0] * DT, STOP_RATE[1] * DT];
    assert_steps_within(cruise, &chain, stop_step);
    // The plan is used while it reaches the present, one sample older each
    // time, then the stop ramps down.
    for (k, r) in chain.iter().enumerate().take(29) {
        assert_eq!(r.mode, StepMode::Fallback(k as u8 + 1));
    }
    assert!(chain[29..].iter().all(|r| r.mode == StepMode::Stopping));
    let end = chain.last().expect("chain").command;
    assert_eq!((end.v, end.omega), (0.0, 0.0), "not stopped after 5 s");
}

/// A solver that fails at every sample (here: a finite but absurd
/// position, 1e200 m off, that overflows the QP's data) is reported as a
/// failure, ages the plan one sample at a time and ends in the controlled
/// stop. (The SMPC used to store the shifted old plan and return `Ok`, so
/// the controller reported `Optimal` with a fresh plan age and replayed the
/// stale plan forever.)
#[test]
fn a_persistent_solver_failure_ages_the_plan_and_ends_in_a_stop() {
    let (mut ctrl, s, last) = cruising(60);
    let mut chain = Vec::new();
    for k in 0..45 {
        // Distinct values, so that the measurement is not also stale.
        let far = State {
            pose: Pose {
                y: 1e200 * (1.0 + 1e-3 * k as f64),
                ..s.pose
            },
            twist: s.twist,
        };
        chain.push(ctrl.step(&far));
    }
    for (k, r) in chain.iter().enumerate() {
        assert_eq!(r.measurement, MeasurementStatus::Valid);
        assert!(
            matches!(r.smpc_error, Some(SmpcError::Solver(_))),
            "sample {k}: {:?}",
            r.smpc_error
        );
        assert!(r.smpc.is_none());
        if k < 29 {
            assert_eq!(r.mode, StepMode::Fallback(k as u8 + 1), "sample {k}");
        } else {
            assert_eq!(r.mode, StepMode::Stopping, "sample {k}");
        }
    }
    let stop_step = [STOP_RATE[0] * DT, STOP_RATE[1] * DT];
    assert_steps_within([last.command.v, last.command.omega], &chain, stop_step);
    let end = chain.last().expect("chain").command;
    assert_eq!((end.v, end.omega), (0.0, 0.0));
    // A sane measurement brings the optimiser back.
    let mut fresh = s;
    fresh.twist.v = 0.0;
    assert_eq!(ctrl.step(&fresh).mode, StepMode::Optimal);
}

/// A frozen sensor — the same measurement, to the bit, for 4 s — is noticed
/// after `stale_after` repeats and treated as missing: fallback, then the
/// controlled stop. (It used to be optimised on forever.)
#[test]
fn a_frozen_sensor_counts_as_missing_after_stale_after_repeats() {
    let (mut ctrl, s, last) = cruising(60);
    let chain: Vec<_> = (0..40).map(|_| ctrl.step(&s)).collect();
    // The first sample is new and the next two repeat it: still used. The
    // third repeat (`stale_after = 3`) is missing.
    for r in &chain[..3] {
        assert_eq!(r.measurement, MeasurementStatus::Valid);
        assert_eq!(r.mode, StepMode::Optimal);
    }
    for (k, r) in chain.iter().enumerate().skip(3) {
        assert_eq!(r.measurement, MeasurementStatus::Stale(k as u8));
        assert!(matches!(r.mode, StepMode::Fallback(_) | StepMode::Stopping));
    }
    assert_eq!(chain[3].mode, StepMode::Fallback(1));
    assert_eq!(chain.last().expect("chain").mode, StepMode::Stopping);
    assert_steps_within([last.command.v, last.command.omega], &chain, COMMAND_STEP);
    // The sensor comes back: optimised again.
    let mut moved = s;
    moved.pose.x += 0.01;
    let r = ctrl.step(&moved);
    assert_eq!(r.measurement, MeasurementStatus::Valid);
    assert_eq!(r.mode, StepMode::Optimal);
}

/// From standstill on a course that asks for 1.2 m/s, no command ever
/// changes by more than `command_step` per sample, and the SMPC plans with
/// that limit (its first planned feature is realised without clipping).
#[test]
fn every_command_step_is_within_the_per_sample_limit() {
    let mut ctrl = controller();
    let m = plant();
    let mut rng = Rng::new(3);
    let mut s = State {
        pose: Pose {
            x: 0.0,
            y: 0.4,
            theta: 0.3,
        },
        twist: Twist::default(),
    };
    let mut chain = Vec::new();
    for _ in 0..80 {
        let r = ctrl.step(&s);
        assert_eq!(r.mode, StepMode::Optimal);
        // The identity inverse realises the planned feature exactly unless
        // the step limit had to clip it.
        assert!(r.inversion_residual.iter().all(|e| e.abs() < 1e-9), "{r:?}");
        s = m.step(&s, [r.command.v, r.command.omega]);
        s.twist.v += 0.02 * rng.normal();
        s.twist.omega += 0.02 * rng.normal();
        chain.push(r);
    }
    assert_steps_within([0.0, 0.0], &chain, COMMAND_STEP);
    let v_max = chain.iter().map(|r| r.command.v).fold(0.0, f64::max);
    assert!(v_max > 1.0, "never got going: {v_max}");
}

/// NaN has no nearest point in an interval: it maps to the point nearest to
/// zero, never to an end (full reverse or a full turn).
#[test]
fn interval_clamp_maps_nan_to_the_safe_value() {
    let around_zero = Interval { lo: -0.5, hi: 2.0 };
    assert_eq!(around_zero.clamp(f64::NAN), 0.0);
    let positive = Interval { lo: 0.2, hi: 2.0 };
    assert_eq!(positive.clamp(f64::NAN), 0.2);
    let negative = Interval { lo: -2.0, hi: -0.3 };
    assert_eq!(negative.clamp(f32::NAN as f64), -0.3);
    assert_eq!(
        Interval {
            lo: -1.0f32,
            hi: 1.0
        }
        .clamp(f32::NAN),
        0.0
    );
    // Ordinary values are unchanged in behaviour.
    assert_eq!(around_zero.clamp(3.0), 2.0);
    assert_eq!(around_zero.clamp(-3.0), -0.5);
    assert_eq!(around_zero.clamp(1.0), 1.0);
    assert_eq!(around_zero.clamp(f64::INFINITY), 2.0);
    assert_eq!(around_zero.clamp(f64::NEG_INFINITY), -0.5);
}

/// An exact network for `f(v, ω, u) = u − 2v` (or its inverse
/// `u = a + 2v`, `inverse = true`): one always-active unit carries the
/// affine map through the ReLU layers.
fn affine_net(inverse: bool) -> FeatureMlp<f64> {
    let offset = 1e3;
    let mut p = vec![0.0; 941];
    p[0] = if inverse { 2.0 } else { -2.0 }; // first layer, unit 0, input v
    p[2] = 1.0; // input u (or the feature)
    p[60] = offset; // bias of unit 0: always active
    p[80] = 1.0; // inner layer 0, unit 0 <- unit 0
    p[500] = 1.0; // inner layer 1, unit 0 <- unit 0
    p[920] = 1.0; // output weight of unit 0
    p[940] = -offset;
    FeatureMlp::from_params(&p, Standardisation::identity()).expect("finite params")
}

/// A learned speed feature `f = u − 2v` whose reachable interval moves
/// down by 2 per m/s of speed: accelerating from rest, the features a plan
/// may use at its later stages are not those reachable at the measured
/// speed. Every planned feature must be realisable at the speed the plan
/// itself predicts for its stage: inverting it there needs no command
/// beyond the limits (the inversion residual is that of an unsaturated
/// solve). With the interval taken at the measured speed for all stages,
/// the plan's later stages asked for features up to 2·Δv beyond reach; with
/// it taken at the previous plan's predictions only, successive plans
/// alternated between too loose and too tight bounds (0.4 beyond reach).
#[test]
fn stage_bounds_follow_the_learned_features_reachable_set() {
    let learned = LearnedFeature::new(affine_net(false), affine_net(true), Refinement::default());
    let speed = FeatureModel::Learned(learned.clone());
    let cand = CandidateModel {
        // v' = 1·f + 0·v = u − 2v: steady speed u/2.
        features: [speed, FeatureModel::Identity(IdentityFeature)],
        online: [frozen([1.0, 0.0]), frozen(TRUE_W)],
        adapt: false,
    };
    let mut cfg = config();
    // Holding the course's 1.2 m/s would take u = 2.4, beyond the limit:
    // the plan presses against the top of the reachable set, which at
    // 1 m/s is 2 below where it is at rest.
    cfg.command_limits[0] = Interval { lo: -0.5, hi: 2.0 };
    cfg.command_step = [1.0, 0.4];
    let mut ctrl = Box::new(Ctrl::new(cfg, [cand], line()).expect("ctrl"));
    let plant = |s: &State<f64>, u: [f64; 2]| {
        let mut n = *s;
        n.twist.v += DT * (u[0] - 2.0 * s.twist.v);
        n.twist.omega += DT * (TRUE_W[0] * u[1] + TRUE_W[1] * s.twist.omega);
        n.pose.theta += DT * s.twist.omega;
        n.pose.x += DT * s.twist.v * s.pose.theta.cos();
        n.pose.y += DT * s.twist.v * s.pose.theta.sin();
        n
    };
    let mut s = State::default();
    let mut worst: f64 = 0.0;
    for _ in 0..25 {
        let r = ctrl.step(&s);
        assert_eq!(r.mode, StepMode::Optimal, "{:?}", r.smpc_error);
        let plan = ctrl.plan().expect("plan");
        // Stage i is applied from the state after stage i − 1.
        for i in 1..30 {
            let xi = plan.states[i - 1].twist;
            let a = plan.features[0][i];
            let inv = learned.command(&xi, a, &cfg.command_limits[0]);
            worst = worst.max(inv.residual.abs());
        }
        s = plant(&s, [r.command.v, r.command.omega]);
    }
    // The SMPC re-evaluates the bounds at each pass's guess and keeps the
    // plan within them: the residual is rounding (measured 6e-14; with the
    // bounds taken at the measured speed for all stages it was 0.40).
    assert!(
        worst <= 1e-9,
        "planned features beyond reach by up to {worst}"
    );
}

/// An SMPC pass whose QP stops at the iteration cap is used only if its
/// iterate meets the feature bounds: with caps below the iterations a cold
/// solve needs, every plan returned keeps its features within the bounds.
#[test]
fn capped_qp_iterates_are_used_only_within_the_feature_bounds() {
    let (mut checked, mut used_capped, mut rejected) = (0, 0, 0);
    for cap in [3u16, 8, 15, 25] {
        let mut cfg = config();
        cfg.smpc.qp.max_iterations = cap;
        let mut ctrl = Box::new(Ctrl::new(cfg, [identity_candidate()], line()).expect("ctrl"));
        let m = plant();
        let mut s = State {
            pose: Pose {
                x: 0.0,
                y: 0.8,
                theta: -0.5,
            },
            twist: Twist { v: 0.3, omega: 0.5 },
        };
        for _ in 0..60 {
            let r = ctrl.step(&s);
            let last = [r.command.v, r.command.omega];
            rejected +=
                usize::from(r.smpc_error == Some(SmpcError::Solver(QpStatus::IterationLimit)));
            if let (StepMode::Optimal, Some(info)) = (r.mode, r.smpc) {
                assert!(matches!(
                    info.qp_status,
                    QpStatus::Optimal | QpStatus::IterationLimit
                ));
                used_capped += usize::from(info.qp_status == QpStatus::IterationLimit);
                let plan = ctrl.plan().expect("plan");
                for c in 0..2 {
                    let lim = cfg.command_limits[c];
                    for i in 0..30 {
                        // Identity features: the bound of stage i is the
                        // command window `(i + 1)·step` around the command
                        // before this one, within the limits.
                        let a = plan.features[c][i];
                        assert!(
                            lim.lo - 1e-9 <= a && a <= lim.hi + 1e-9,
                            "cap {cap}: feature {a} outside {lim:?}"
                        );
                    }
                }
                checked += 1;
            }
            s = m.step(&s, last);
        }
    }
    assert!(checked > 20, "too few plans checked: {checked}");
    // The caps bite: capped first passes outside the bounds were rejected.
    assert!(rejected > 10, "caps never hit: {rejected}");
    eprintln!("{checked} plans checked, {rejected} capped solves rejected, {used_capped} used");
}

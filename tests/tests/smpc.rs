//! The SMPC and the controller in closed loop on an exact model: path
//! following, constraint satisfaction, chance-constraint tightening against
//! Monte Carlo, the line search's monotone cost and f32/f64 agreement.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, Controller, ControllerConfig, StepMode};
use infeat::dynamics::{ChannelLinear, StateCovariance, Unicycle};
use infeat::input_feature::{FeatureModel, IdentityFeature};
use infeat::model_selection::SelectorConfig;
use infeat::path::Path;
use infeat::smpc::{Smpc30, SmpcConfig, SmpcInput};
use infeat::{Interval, Pose, Scalar, State, Twist};
use infeat_tests::Rng;
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

const W_V: [f64; 2] = [2.0, -2.0];
const W_W: [f64; 2] = [3.0, -3.0];

/// An online model that already knows the weights (tiny covariance) and the
/// noise variance (large `a`, so the Student-t is all but Gaussian).
fn known_model<T: Scalar>(w: [f64; 2], noise_var: f64) -> RecursiveBlr<T, 2> {
    let prior = NigPrior {
        mean: SVector::<T, 2>::new(T::of(w[0]), T::of(w[1])),
        covariance: SMatrix::<T, 2, 2>::identity() * T::of(1e-8),
        a: T::of(1e4),
        b: T::of(1e4 * noise_var),
    };
    RecursiveBlr::new(prior, Forgetting::none()).expect("valid prior")
}

fn exact_candidate<T: Scalar>() -> CandidateModel<T> {
    CandidateModel {
        features: [
            FeatureModel::Identity(IdentityFeature),
            FeatureModel::Identity(IdentityFeature),
        ],
        online: [known_model(W_V, 1e-6), known_model(W_W, 1e-6)],
        adapt: false,
    }
}

fn controller_config<T: Scalar>() -> ControllerConfig<T, 1> {
    ControllerConfig {
        smpc: SmpcConfig::default(),
        command_limits: [
            Interval {
                lo: T::of(-0.5),
                hi: T::of(2.0),
            },
            Interval {
                lo: T::of(-1.2),
                hi: T::of(1.2),
            },
        ],
        selection: SelectorConfig::default(),
        measurement_std: [
            T::of(0.01),
            T::of(0.01),
            T::of(0.005),
            T::of(0.01),
            T::of(0.01),
        ],
        stop_rate: [T::of(1.0), T::of(2.0)],
    }
}

fn plant<T: Scalar>() -> Unicycle<T> {
    Unicycle {
        dt: T::of(0.1),
        channels: [
            ChannelLinear::new(T::of(W_V[0]), T::of(W_V[1])),
            ChannelLinear::new(T::of(W_W[0]), T::of(W_W[1])),
        ],
    }
}

struct Run {
    lateral: Vec<f64>,
    speed: Vec<f64>,
    finished: bool,
}

fn closed_loop(waypoints: &[[f64; 2]], start: State<f64>, steps: usize) -> Run {
    let path = Path::<f64, 256>::new(waypoints).expect("valid path");
    let cfg = controller_config::<f64>();
    let limits = cfg.smpc.limits;
    let mut ctrl = Controller::<f64, 1, 20, 30, 60, 90, 256>::new(cfg, [exact_candidate()], path)
        .expect("valid controller");
    let model = plant::<f64>();
    let mut s = start;
    let mut run = Run {
        lateral: Vec::new(),
        speed: Vec::new(),
        finished: false,
    };
    for _ in 0..steps {
        let r = ctrl.step(&s);
        assert!(
            cfg.command_limits[0].contains(r.command.v)
                && cfg.command_limits[1].contains(r.command.omega)
        );
        run.lateral.push(r.lateral_error);
        run.speed.push(s.twist.v);
        if r.mode == StepMode::Finished {
            run.finished = true;
            break;
        }
        assert_eq!(r.mode, StepMode::Optimal, "SMPC failed: {:?}", r.smpc_error);
        s = model.step(&s, [r.command.v, r.command.omega]);
    }
    assert!(
        run.speed.iter().all(|&v| v <= limits.speed.hi + 1e-6),
        "speed limit violated"
    );
    assert!(
        run.lateral.iter().all(|&e| e.abs() <= limits.lateral),
        "lateral limit violated"
    );
    run
}

fn start_at(x: f64, y: f64, theta: f64) -> State<f64> {
    State {
        pose: Pose { x, y, theta },
        twist: Twist::default(),
    }
}

#[test]
fn follows_a_straight_line_from_an_offset() {
    let run = closed_loop(&[[0.0, 0.0], [40.0, 0.0]], start_at(0.0, 0.4, 0.0), 400);
    let settled = &run.lateral[60..];
    assert!(
        settled.iter().all(|e| e.abs() < 0.03),
        "lateral error after 6 s: max {}",
        settled.iter().fold(0.0f64, |a, e| a.max(e.abs()))
    );
    assert!(run.finished, "did not reach the end of the path");
}

#[test]
fn follows_a_circle() {
    let r = 6.0;
    let pts: Vec<[f64; 2]> = (0..=150)
        .map(|i| {
            let a = -std::f64::consts::FRAC_PI_2 + 1.5 * std::f64::consts::PI * i as f64 / 150.0;
            [r * a.cos(), r + r * a.sin()]
        })
        .collect();
    let run = closed_loop(&pts, start_at(0.0, 0.0, 0.0), 600);
    let settled = &run.lateral[50..run.lateral.len().saturating_sub(20)];
    let max = settled.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    assert!(max < 0.05, "lateral error on the circle: max {max}");
    assert!(run.finished);
}

#[test]
fn follows_an_s_curve() {
    let pts: Vec<[f64; 2]> = (0..=200)
        .map(|i| {
            let x = 40.0 * i as f64 / 200.0;
            [x, 2.0 * (x / 5.0).sin()]
        })
        .collect();
    let run = closed_loop(&pts, start_at(0.0, 0.0, 0.38), 700);
    let settled = &run.lateral[30..run.lateral.len().saturating_sub(20)];
    let max = settled.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    assert!(max < 0.08, "lateral error on the S-curve: max {max}");
    assert!(run.finished);
}

fn straight_input<'a, T: Scalar>(
    channels: [&'a RecursiveBlr<T, 2>; 2],
    v0: f64,
    y0: f64,
) -> SmpcInput<'a, T> {
    SmpcInput {
        state: State {
            pose: Pose {
                x: T::ZERO,
                y: T::of(y0),
                theta: T::ZERO,
            },
            twist: Twist {
                v: T::of(v0),
                omega: T::ZERO,
            },
        },
        covariance: StateCovariance::<T>::zeros(),
        previous_rate: [T::ZERO; 2],
        channels,
        feature_bounds: [
            Interval {
                lo: T::of(-10.0),
                hi: T::of(10.0),
            },
            Interval {
                lo: T::of(-10.0),
                hi: T::of(10.0),
            },
        ],
        progress: T::ZERO,
    }
}

/// With a speed reference above the speed limit the plan rides the
/// tightened bound; sampling the true linear Gaussian speed dynamics under
/// the planned features violates the limit at no step more often than ε.
#[test]
fn tightened_speed_constraint_holds_with_probability_one_minus_epsilon() {
    let noise_var = 0.5;
    let blr_v = known_model::<f64>(W_V, noise_var);
    let blr_w = known_model::<f64>(W_W, 1e-4);
    let cfg = SmpcConfig::<f64> {
        speed_profile: infeat::path::SpeedProfile::new(3.0, 10.0, 1.0).expect("valid profile"),
        ..SmpcConfig::default()
    };
    let eps = cfg.limits.epsilon;
    let v_max = cfg.limits.speed.hi;
    let path = Path::<f64, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let mut smpc = Smpc30::<f64>::new(cfg).expect("config");
    let input = straight_input([&blr_v, &blr_w], 1.0, 0.0);
    smpc.solve(&path, &input).expect("solved");
    let plan = *smpc.plan().expect("plan");
    let (alpha, beta) = ChannelLinear::new(W_V[0], W_V[1]).discrete(0.1);
    let n = 20_000;
    let mut violations = [0usize; 30];
    let mut rng = Rng::new(3);
    for _ in 0..n {
        let mut v = 1.0;
        for (i, count) in violations.iter_mut().enumerate() {
            v = alpha * v + beta * plan.features[0][i] + 0.1 * noise_var.sqrt() * rng.normal();
            if v > v_max {
                *count += 1;
            }
        }
    }
    let tol = 4.0 * (eps * (1.0 - eps) / n as f64).sqrt();
    let worst = violations
        .iter()
        .map(|&c| c as f64 / n as f64)
        .fold(0.0, f64::max);
    assert!(worst <= eps + tol, "violation rate {worst} > ε = {eps}");
    // The constraint is really active somewhere: the plan is not trivially safe.
    assert!(
        worst > eps / 2.0,
        "the speed constraint never came close to binding ({worst})"
    );
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(24))]

    /// The plan after the re-linearisations never costs more (true
    /// nonlinear cost, exact penalty included) than its warm start.
    #[test]
    fn relinearisation_never_raises_the_true_cost(y0 in -0.6f64..0.6, v0 in 0.0f64..1.5, theta in -0.8f64..0.8) {
        let blr_v = known_model::<f64>(W_V, 0.01);
        let blr_w = known_model::<f64>(W_W, 0.01);
        let pts: Vec<[f64; 2]> = (0..=100).map(|i| { let x = 0.3 * i as f64; [x, (x / 4.0).sin()] }).collect();
        let path = Path::<f64, 128>::new(&pts).expect("path");
        let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
        let mut input = straight_input([&blr_v, &blr_w], v0, y0);
        input.state.pose.theta = theta;
        for _ in 0..2 {
            let info = smpc.solve(&path, &input).expect("solved");
            prop_assert!(info.merit_final <= info.merit_initial * (1.0 + 1e-12), "{} > {}", info.merit_final, info.merit_initial);
        }
    }
}

#[test]
fn f32_and_f64_plans_agree() {
    let pts: Vec<[f64; 2]> = (0..=100)
        .map(|i| {
            let x = 0.3 * i as f64;
            [x, (x / 4.0).sin()]
        })
        .collect();
    let pts32: Vec<[f32; 2]> = pts.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
    let blr64 = [known_model::<f64>(W_V, 0.01), known_model::<f64>(W_W, 0.01)];
    let blr32 = [known_model::<f32>(W_V, 0.01), known_model::<f32>(W_W, 0.01)];
    let mut s64 = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let mut s32 = Smpc30::<f32>::new(SmpcConfig::default()).expect("config");
    let p64 = Path::<f64, 128>::new(&pts).expect("path");
    let p32 = Path::<f32, 128>::new(&pts32).expect("path");
    let i64_ = straight_input([&blr64[0], &blr64[1]], 0.8, 0.3);
    let i32_ = straight_input([&blr32[0], &blr32[1]], 0.8, 0.3);
    s64.solve(&p64, &i64_).expect("f64 solved");
    s32.solve(&p32, &i32_).expect("f32 solved");
    let (a, b) = (s64.plan().expect("plan"), s32.plan().expect("plan"));
    for c in 0..2 {
        for i in 0..30 {
            let (x, y) = (a.features[c][i], f64::from(b.features[c][i]));
            assert!(
                (x - y).abs() <= 2e-3 * (1.0 + x.abs()),
                "channel {c} step {i}: f64 {x} vs f32 {y}"
            );
        }
    }
}

/// A draw from `Gamma(shape, 1)` (Marsaglia & Tsang; `shape ≥ 1`).
fn gamma(rng: &mut Rng, shape: f64) -> f64 {
    let d = shape - 1.0 / 3.0;
    let c = 1.0 / (9.0 * d).sqrt();
    loop {
        let x = rng.normal();
        let v = (1.0 + c * x).powi(3);
        if v > 0.0 && rng.uniform().max(1e-300).ln() < 0.5 * x * x + d - d * v + d * v.ln() {
            return d * v;
        }
    }
}

/// A speed channel whose weights are uncertain (`b/(a−1)·P` = 0.2² on
/// each), as after a model change, and a well-known turn-rate channel.
fn uncertain_speed_model(p_scale: f64) -> RecursiveBlr<f64, 2> {
    let (a, sigma2) = (50.0, 0.01);
    let prior = NigPrior {
        mean: SVector::<f64, 2>::new(W_V[0], W_V[1]),
        covariance: SMatrix::<f64, 2, 2>::new(1.0, -0.3, -0.3, 1.0) * p_scale,
        a,
        b: sigma2 * (a - 1.0),
    };
    RecursiveBlr::new(prior, Forgetting::none()).expect("valid prior")
}

/// The speed variance the old propagation predicted: the one-step
/// predictive variance `b/(a−1)·(1 + φᵀPφ)` as fresh noise at every step.
fn independent_noise_variance(
    blr: &RecursiveBlr<f64, 2>,
    v0: f64,
    plan: &infeat::smpc::Plan<f64, 30>,
) -> [f64; 30] {
    let (alpha, _) = ChannelLinear::from_weights(blr.weights()).discrete(0.1);
    let mut out = [0.0; 30];
    let (mut var, mut v) = (0.0, v0);
    for i in 0..30 {
        let phi = SVector::<f64, 2>::new(plan.features[0][i], v);
        var = alpha * alpha * var + 0.01 * blr.predict(&phi).variance;
        out[i] = var;
        v = plan.states[i].twist.v;
    }
    out
}

/// The weights of a channel are uncertain but fixed over the horizon: the
/// planned speed variance must match Monte Carlo draws of the NIG posterior
/// `(σ², w)` and of the noise, simulated along the plan's features, at
/// short and long horizons. Weight errors persist, so the spread at step 30
/// is several times what independent per-step noise predicts.
#[test]
fn predicted_speed_variance_matches_monte_carlo_of_the_weight_posterior() {
    let blr_v = uncertain_speed_model(0.04 / 0.01);
    let blr_w = known_model::<f64>(W_W, 1e-4);
    let path = Path::<f64, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let v0 = 0.5;
    let input = straight_input([&blr_v, &blr_w], v0, 0.0);
    smpc.solve(&path, &input).expect("solved");
    let plan = *smpc.plan().expect("plan");

    let post = blr_v.posterior();
    let chol = post.covariance.cholesky().expect("P is positive definite");
    let n = 20_000;
    let mut rng = Rng::new(17);
    let (mut sum, mut sum2) = ([0.0f64; 30], [0.0f64; 30]);
    for _ in 0..n {
        let sigma2 = post.b / gamma(&mut rng, post.a);
        let w = post.mean
            + chol.l() * SVector::<f64, 2>::new(rng.normal(), rng.normal()) * sigma2.sqrt();
        let mut v = v0;
        for i in 0..30 {
            let rate = w[0] * plan.features[0][i] + w[1] * v + sigma2.sqrt() * rng.normal();
            v += 0.1 * rate;
            sum[i] += v;
            sum2[i] += v * v;
        }
    }
    let old = independent_noise_variance(&blr_v, v0, &plan);
    for stage in [1usize, 10, 30] {
        let i = stage - 1;
        let mean = sum[i] / n as f64;
        let mc = (sum2[i] / n as f64 - mean * mean) * n as f64 / (n - 1) as f64;
        let predicted = plan.variance[0][i];
        // Sampling error of a variance is about sqrt(2/n) ≈ 1 % (4σ: 4 %);
        // linearising in w (relative spread 0.1) adds a few per cent at most.
        let rel = (predicted - mc).abs() / mc;
        assert!(
            rel < 0.08,
            "stage {stage}: predicted var v {predicted:.3e}, Monte Carlo {mc:.3e} (old model {:.3e})",
            old[i]
        );
        if stage == 30 {
            // The test tells the models apart: fresh noise per step is far off.
            assert!(
                old[i] < 0.5 * mc,
                "stage 30: independent-noise {:.3e} vs MC {mc:.3e}",
                old[i]
            );
        }
    }
}

/// With a vanishing weight covariance the joint propagation is the old
/// independent-noise one (the `φᵀPφ` part of the noise vanishes with it).
#[test]
fn predicted_speed_variance_without_weight_uncertainty_is_the_noise_only_one() {
    let blr_v = uncertain_speed_model(1e-9);
    let blr_w = known_model::<f64>(W_W, 1e-4);
    let path = Path::<f64, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let input = straight_input([&blr_v, &blr_w], 0.5, 0.0);
    smpc.solve(&path, &input).expect("solved");
    let plan = *smpc.plan().expect("plan");
    let old = independent_noise_variance(&blr_v, 0.5, &plan);
    for i in 0..30 {
        let new = plan.variance[0][i];
        assert!(
            (new - old[i]).abs() <= 1e-6 * old[i],
            "step {}: {new:e} vs {:e}",
            i + 1,
            old[i]
        );
    }
}

//! The SMPC and the controller in closed loop on an exact model: path
//! following, constraint satisfaction, chance-constraint tightening against
//! Monte Carlo, the QP's gradient and Hessian against finite differences of
//! the true cost, the predicted variance against Monte Carlo of the weight
//! posterior, and f32/f64 agreement.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, Controller, StepMode};
use infeat::dynamics::{ChannelLinear, Unicycle};
use infeat::path::Path;
use infeat::smpc::{Smpc30, SmpcConfig, SmpcInput};
use infeat::{Interval, Pose, Scalar, State, Twist};
use infeat_tests::fixtures::{config, identity_pair, plant, straight_input, TRUE_V, TRUE_W};
use infeat_tests::Rng;
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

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
    identity_pair(
        [known_model(TRUE_V, 1e-6), known_model(TRUE_W, 1e-6)],
        false,
    )
}

struct Run {
    lateral: Vec<f64>,
    speed: Vec<f64>,
    finished: bool,
}

fn closed_loop(waypoints: &[[f64; 2]], start: State<f64>, steps: usize) -> Run {
    let path = Path::<f64, 256>::new(waypoints).expect("valid path");
    let cfg = config::<1>();
    let limits = cfg.smpc.limits;
    let mut ctrl = Controller::<f64, 1, 20, 30, 60, 90, 256>::new(cfg, [exact_candidate()], path)
        .expect("valid controller");
    let model = plant();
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

/// A sine-shaped course, 30 m long: curvature varies along it.
fn sine_points() -> Vec<[f64; 2]> {
    (0..=100)
        .map(|i| {
            let x = 0.3 * i as f64;
            [x, (x / 4.0).sin()]
        })
        .collect()
}

fn sine_path() -> Path<f64, 128> {
    Path::new(&sine_points()).expect("path")
}

/// 0.3 m off the sine course at 0.8 m/s, turning, with a previous rate.
fn sine_input<'a>(channels: [&'a RecursiveBlr<f64, 2>; 2]) -> SmpcInput<'a, f64> {
    let mut input = straight_input(channels, 0.8, 0.3);
    input.state.pose.theta = 0.2;
    input.state.twist.omega = 0.1;
    input.previous_rate = [0.3, -0.2];
    input
}

/// With a speed reference above the speed limit the plan rides the
/// tightened bound; sampling the true linear Gaussian speed dynamics under
/// the planned features violates the limit at no step more often than ε.
#[test]
fn tightened_speed_constraint_holds_with_probability_one_minus_epsilon() {
    let noise_var = 0.5;
    let blr_v = known_model::<f64>(TRUE_V, noise_var);
    let blr_w = known_model::<f64>(TRUE_W, 1e-4);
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
    let (alpha, beta) = ChannelLinear::new(TRUE_V[0], TRUE_V[1]).discrete(0.1);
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

/// One pass's QP as [`Smpc::solve_observed`] shows it: the linearisation
/// point `z̄` (from the step bounds, `lb = lo − z̄`), gradient and Hessian.
struct Pass {
    z: SVector<f64, 60>,
    g: SVector<f64, 60>,
    h: SMatrix<f64, 60, 60>,
}

fn observed_passes<const P: usize>(
    smpc: &mut Smpc30<f64>,
    path: &Path<f64, P>,
    input: &SmpcInput<'_, f64>,
) -> Vec<Pass> {
    let lo = [input.feature_bounds[0].lo, input.feature_bounds[1].lo];
    let mut passes = Vec::new();
    smpc.solve_observed(path, input, |qp| {
        passes.push(Pass {
            z: SVector::from_fn(|k, _| lo[k / 30] - qp.lb[k]),
            g: qp.g,
            h: qp.h,
        })
    })
    .expect("solved");
    passes
}

/// Rounding error of one evaluation of the smooth cost `f`. Every term is
/// `½ w r²` of a residual computed to a few ulps; the channel residuals are
/// differences of speeds, so their terms carry `O(ε f)`, while the path
/// errors and the heading error are differences of quantities up to `p_max`
/// (metres, radians), so `δr ≲ 8 ε p_max` and `Σ w |r| δr ≤ 8 ε p_max
/// √(2 f w_path)` (Cauchy–Schwarz), `w_path` the summed weights of those
/// terms over the horizon. A factor 4 on top for the sums.
fn cost_rounding(f: f64, p_max: f64, cfg: &SmpcConfig<f64>) -> f64 {
    let w = cfg.weights;
    let w_path = (w.contouring + w.lag + w.heading) * (29.0 + w.terminal);
    32.0 * f64::EPSILON * (f + p_max * (2.0 * f * w_path).sqrt())
}

/// A polygon circumscribed about the circle through the Euler positions of
/// the unicycle holding speed `v` and turn rate `ω` from `pose` (a straight
/// line for `ω = 0`): each Euler position, the robot's included, is the
/// midpoint of its own segment and the path is tangent there. So along the
/// plan that holds the velocities every contouring and lag error is zero,
/// no planned position is near a vertex (where the path heading jumps), and
/// the speed and turn-rate references are the same at every planned point.
fn tangent_polygon(
    pose: Pose<f64>,
    v: f64,
    omega: f64,
    back: usize,
    ahead: usize,
) -> Vec<[f64; 2]> {
    let dt = 0.1;
    let half = 0.5 * dt * omega;
    let reach = 0.5 * dt * v / half.cos();
    let (mut x, mut y, mut th) = (pose.x, pose.y, pose.theta);
    for _ in 0..back {
        th -= dt * omega;
        x -= dt * v * th.cos();
        y -= dt * v * th.sin();
    }
    let mut pts = Vec::new();
    for _ in 0..back + ahead {
        // The chord leaves an Euler point at θ, half a turn ahead of the
        // tangent there; the vertex is where the tangents of two neighbours meet.
        let psi = th - half;
        pts.push([x + reach * psi.cos(), y + reach * psi.sin()]);
        x += dt * v * th.cos();
        y += dt * v * th.sin();
        th += dt * omega;
    }
    pts
}

/// A random arc (or line) case: the path, the channel models and the input.
struct ArcCase {
    path: Path<f64, 256>,
    p_max: f64,
    blr: [RecursiveBlr<f64, 2>; 2],
    state: State<f64>,
    progress: f64,
    previous_rate: [f64; 2],
}

impl ArcCase {
    /// Curvature `kappa` at speed `v` from heading `heading`; the robot
    /// starts `offset = [lateral, heading, speed, turn rate]` off the
    /// velocity-holding plan on the path.
    fn new(
        kappa: f64,
        v: f64,
        heading: f64,
        w: [f64; 4],
        offset: [f64; 4],
        previous_rate: [f64; 2],
    ) -> Self {
        let omega = kappa * v;
        let pose = Pose {
            x: 1.0,
            y: -2.0,
            theta: heading,
        };
        // The horizon, the progress window and the 1.44 m the speed
        // reference brakes over before the end, with room to spare.
        let ahead = 31 + (6.0 / (0.1 * v)).ceil() as usize;
        let pts = tangent_polygon(pose, v, omega, 10, ahead);
        let p_max = pts.iter().map(|p| p[0].hypot(p[1])).fold(4.0, f64::max);
        let path = Path::<f64, 256>::new(&pts).expect("path");
        let progress = path.project_range([pose.x, pose.y], 0.0, path.length()).s;
        let (s, c) = heading.sin_cos();
        let state = State {
            pose: Pose {
                x: pose.x - s * offset[0],
                y: pose.y + c * offset[0],
                theta: heading + offset[1],
            },
            twist: Twist {
                v: v + offset[2],
                omega: omega + offset[3],
            },
        };
        Self {
            path,
            p_max,
            blr: [
                known_model([w[0], w[1]], 0.01),
                known_model([w[2], w[3]], 0.01),
            ],
            state,
            progress,
            previous_rate,
        }
    }

    fn input(&self) -> SmpcInput<'_, f64> {
        let mut input = straight_input([&self.blr[0], &self.blr[1]], 0.0, 0.0);
        input.state = self.state;
        input.progress = self.progress;
        input.previous_rate = self.previous_rate;
        input
    }
}

/// Central differences of the smooth part of the true cost at `z`, step `h`.
fn fd_gradient<const P: usize>(
    smpc: &Smpc30<f64>,
    path: &Path<f64, P>,
    input: &SmpcInput<'_, f64>,
    z: &SVector<f64, 60>,
    h: f64,
) -> SVector<f64, 60> {
    SVector::from_fn(|k, _| {
        let (mut a, mut b) = (*z, *z);
        a[k] += h;
        b[k] -= h;
        (smpc.true_cost(path, input, &a).cost - smpc.true_cost(path, input, &b).cost) / (2.0 * h)
    })
}

/// Checks every pass's gradient against central differences; the
/// tolerance is the rounding of two evaluations over `2h` plus the
/// truncation `h²/6·f'''`, bounded by `h²·(1 + |H|)` (the residuals'
/// third derivatives are of the order of their second, `dt`-scaled).
///
/// The true cost is only piecewise smooth: a planned position's projection
/// onto the polyline stays at a vertex while the position crosses the
/// wedge outside it, so the progress, and the heading reference that moves
/// with it, has a kink there. A central difference that straddles such a
/// kink measures the mean of two one-sided slopes (the random-seed hunt's
/// seed 8875661681224860724: a kink 2.5e-6 from the third pass's point,
/// slope jump 1.8e-3, gone with the heading weight zero). Such a straddle
/// fails the central test; the QP's gradient must then match the
/// second-order one-sided difference of a side without the kink, at this
/// `h` or a smaller one (down to 1e-7).
fn check_gradients<const P: usize>(
    cfg: SmpcConfig<f64>,
    path: &Path<f64, P>,
    input: &SmpcInput<'_, f64>,
    p_max: f64,
) -> Result<(), String> {
    let mut smpc = Smpc30::<f64>::new(cfg).expect("config");
    let passes = observed_passes(&mut smpc, path, input);
    if passes.is_empty() {
        return Err("no QP was built".into());
    }
    for (p, pass) in passes.iter().enumerate() {
        let f0 = smpc.true_cost(path, input, &pass.z).cost;
        let rounding = 2.0 * cost_rounding(f0, p_max, &cfg);
        let at = |k: usize, d: f64| {
            let mut x = pass.z;
            x[k] += d;
            smpc.true_cost(path, input, &x).cost
        };
        for k in 0..60 {
            let curvature = 1.0 + pass.h.amax();
            let mut last = String::new();
            let ok = [1e-5, 1e-6, 1e-7].iter().any(|&h| {
                let (fp, fm) = (at(k, h), at(k, -h));
                let central = (fp - fm) / (2.0 * h);
                if (pass.g[k] - central).abs() <= rounding / (2.0 * h) + h * h * curvature {
                    return true;
                }
                // Second-order one-sided differences: exact to O(h²) where
                // the cost is smooth on that side alone.
                let right = (-3.0 * f0 + 4.0 * fp - at(k, 2.0 * h)) / (2.0 * h);
                let left = (3.0 * f0 - 4.0 * fm + at(k, -2.0 * h)) / (2.0 * h);
                let tol = 8.0 * rounding / (2.0 * h) + 4.0 * h * h * curvature;
                last = format!(
                    "central {central} right {right} left {left} at h {h:.0e} (tol {tol:.3e})"
                );
                (pass.g[k] - right).abs() <= tol || (pass.g[k] - left).abs() <= tol
            });
            if !ok {
                return Err(format!(
                    "pass {p}: g[{k}] = {} vs {last}, |g| {:.3e}",
                    pass.g[k],
                    pass.g.amax()
                ));
            }
        }
    }
    Ok(())
}

/// The hunt's counterexample: see `check_gradients`.
#[test]
fn qp_gradient_regression_seed_8875661681224860724() {
    let case = ArcCase::new(
        -0.12326156409008021,
        0.9076702461466368,
        0.0,
        [1.0, -1.0, 1.5, -1.5],
        [
            0.25824504697393,
            -0.17941208736507225,
            -0.17622234050676827,
            0.18007066917405554,
        ],
        [-0.1821416723888478, 0.29247114101289545],
    );
    let mut cfg = SmpcConfig::default();
    cfg.weights.turn_rate = 0.0;
    check_gradients(cfg, &case.path, &case.input(), case.p_max)
        .expect("QP gradient = true gradient");
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(24))]

    /// Each pass's QP is the Gauss–Newton model of the true cost about its
    /// linearisation point, so its gradient is the true cost's gradient at
    /// `δ = 0`: checked by central differences of the smooth part of
    /// `Smpc::true_cost` (the ℓ1 penalty is not in the QP's `g`: the soft
    /// rows price it) at every pass, default weights, on random arcs and
    /// straight lines, from random states off the path, with random models.
    /// The turn-rate weight is zero: the QP holds the turn-rate reference
    /// `v_ref·κ(s)` fixed at the guess, and where the plan's progress moves it
    /// (the random-seed hunt found such a plan on an arc,
    /// `qp_gradient_gap_regression_on_an_arc`) the gradient differs by that
    /// documented Gauss–Newton simplification, bounded in
    /// `qp_gradient_gap_from_the_moving_turn_rate_reference_is_bounded`.
    #[test]
    fn qp_gradient_is_the_true_cost_gradient(
        kappa in -0.4f64..0.4, v in 0.5f64..1.2, heading in -3.1f64..3.1,
        w in (1.0f64..3.0, -3.0f64..-1.0, 1.5f64..4.0, -4.0f64..-1.5),
        offset in (-0.4f64..0.4, -0.3f64..0.3, -0.3f64..0.3, -0.2f64..0.2),
        previous_rate in prop::array::uniform2(-0.5f64..0.5),
    ) {
        let case = ArcCase::new(kappa, v, heading, [w.0, w.1, w.2, w.3],
            [offset.0, offset.1, offset.2, offset.3], previous_rate);
        let mut cfg = SmpcConfig::default();
        cfg.weights.turn_rate = 0.0;
        let r = check_gradients(cfg, &case.path, &case.input(), case.p_max);
        prop_assert!(r.is_ok(), "{}", r.err().unwrap_or_default());
    }

    /// The QP's Hessian is the Gauss–Newton Hessian `Σ w ∇r ∇rᵀ`. At the
    /// first pass on a path built through the plan that holds the
    /// velocities, every position residual is zero and all the others are
    /// linear in `z`, so there the true cost's Hessian *is* `Σ w ∇r ∇rᵀ`,
    /// and its second differences must give every entry of the QP's `H`.
    /// The heading and turn-rate weights are zero here. Their references
    /// move with the progress along the polyline's smoothed curvature, so at
    /// this point their residuals are small but not zero, and the true
    /// Hessian carries their second-order terms, which a Gauss–Newton
    /// Hessian leaves out by design (measured 8e-5 to 5e-4 on |H| of 15 to
    /// 30, unchanged when h is halved); the QP also holds the turn-rate
    /// reference fixed, see
    /// `qp_gradient_gap_from_the_moving_turn_rate_reference_is_bounded`.
    /// Their gradients, heading included, are checked exactly above.
    #[test]
    fn qp_hessian_is_the_gauss_newton_hessian_of_the_true_cost(
        kappa in -0.4f64..0.4, v in 0.5f64..1.2, heading in -3.1f64..3.1,
        w in (1.0f64..3.0, -3.0f64..-1.0, 1.5f64..4.0, -4.0f64..-1.5),
        previous_rate in prop::array::uniform2(-0.5f64..0.5),
    ) {
        let case = ArcCase::new(kappa, v, heading, [w.0, w.1, w.2, w.3], [0.0; 4], previous_rate);
        let input = case.input();
        let mut cfg = SmpcConfig::<f64>::default();
        cfg.weights.turn_rate = 0.0;
        cfg.weights.heading = 0.0;
        let mut smpc = Smpc30::<f64>::new(cfg).expect("config");
        let passes = observed_passes(&mut smpc, &case.path, &input);
        let pass = &passes[0];
        let z = pass.z;
        let f = |dz: [(usize, f64); 2]| {
            let mut x = z;
            for (k, d) in dz {
                x[k] += d;
            }
            smpc.true_cost(&case.path, &input, &x).cost
        };
        let h = 1e-3;
        // Four evaluations' rounding over 4h², and the truncation bounded
        // as for the gradient.
        let tol = 4.0 * cost_rounding(f([(0, 0.0); 2]), case.p_max, &cfg) / (4.0 * h * h)
            + h * h * (1.0 + pass.h.amax());
        for j in 0..60 {
            for k in j..60 {
                let fd = (f([(j, h), (k, h)]) - f([(j, h), (k, -h)]) - f([(j, -h), (k, h)])
                    + f([(j, -h), (k, -h)]))
                    / (4.0 * h * h);
                let d = (fd - pass.h[(j, k)]).abs();
                prop_assert!(d <= tol, "H[{j},{k}] = {} vs fd {fd} (|Δ| {d:.3e} > tol {tol:.3e}, |H| {:.3e})",
                    pass.h[(j, k)], pass.h.amax());
            }
        }
    }
}

/// The largest difference between the QP's gradient and central
/// differences of the true cost over the passes of one sample, per unit of
/// the turn-rate weight `w_ω` (the term the QP leaves out is proportional
/// to it).
fn gradient_gap<const P: usize>(path: &Path<f64, P>, input: &SmpcInput<'_, f64>) -> f64 {
    let config = SmpcConfig::default();
    let mut smpc = Smpc30::<f64>::new(config).expect("config");
    let passes = observed_passes(&mut smpc, path, input);
    assert!(!passes.is_empty(), "no QP was built");
    let mut gap = 0.0_f64;
    for pass in &passes {
        let fd = fd_gradient(&smpc, path, input, &pass.z, 1e-5);
        for k in 0..60 {
            gap = gap.max((pass.g[k] - fd[k]).abs());
        }
    }
    eprintln!(
        "gradient gap {gap:.3e} at w_ω = {}",
        config.weights.turn_rate
    );
    gap / config.weights.turn_rate
}

/// On a path whose curvature varies, the turn-rate reference `v_ref·κ(s)`
/// moves with the projected progress `s(z)`: the true cost's gradient has
/// the term `−w_ω (ω − ω_ref)·v_ref κ'(s)·∂s/∂z`, which the QP, holding the
/// references at the guess (a Gauss–Newton simplification, documented in
/// the SMPC), leaves out; the speed reference adds a like term where it
/// moves. The gap is bounded per unit of `w_ω`: measured 6.3e-3 at the
/// tuned `w_ω = 1.2` on this sine path (5.3e-3 per unit), 1.2e-3 at the
/// first guess `w_ω = 0.2` (6e-3 per unit); asserted ≤ 0.025 per unit (the
/// first guesses' bound of 5e-3).
#[test]
fn qp_gradient_gap_from_the_moving_turn_rate_reference_is_bounded() {
    let blr_v = known_model::<f64>(TRUE_V, 0.01);
    let blr_w = known_model::<f64>(TRUE_W, 0.01);
    let path = sine_path();
    let input = sine_input([&blr_v, &blr_w]);
    let gap = gradient_gap(&path, &input);
    assert!(gap <= 0.025, "gradient gap per unit of w_ω {gap:.3e}");
}

/// The random-seed hunt's counterexample to the gradient property with the
/// turn-rate term on (an arc of curvature 0.35 1/m entered 0.18 m off the
/// path and 0.25 m/s fast): with the first-guess weights the third pass's
/// gradient differed by 1.3e-3 (6.5e-3 per unit of `w_ω`); with the tuned
/// defaults by 2.7e-8; within the same bound per unit of `w_ω`; with the
/// turn-rate weight zero it is exact.
#[test]
fn qp_gradient_gap_regression_on_an_arc() {
    let case = ArcCase::new(
        0.34551397517712046,
        0.7369043933157787,
        0.0,
        [1.0, -1.0, 1.5, -1.5],
        [
            0.1765467747234587,
            0.03987118805990368,
            0.25460735921203304,
            -0.0036254115805213617,
        ],
        [-0.3901832136603426, 0.3909927387620967],
    );
    let gap = gradient_gap(&case.path, &case.input());
    assert!(gap <= 0.025, "gradient gap per unit of w_ω {gap:.3e}");
    let mut cfg = SmpcConfig::default();
    cfg.weights.turn_rate = 0.0;
    let exact = check_gradients(cfg, &case.path, &case.input(), case.p_max);
    assert!(exact.is_ok(), "{}", exact.err().unwrap_or_default());
}

/// The same on the varying-curvature path without the turn-rate term: the
/// rest of the cost (positions, heading, speed, acceleration, jerk) has
/// the exact gradient there too.
#[test]
fn qp_gradient_without_the_turn_rate_term_is_exact_on_a_path_of_varying_curvature() {
    let blr_v = known_model::<f64>(TRUE_V, 0.01);
    let blr_w = known_model::<f64>(TRUE_W, 0.01);
    let path = sine_path();
    let input = sine_input([&blr_v, &blr_w]);
    let mut cfg = SmpcConfig::default();
    cfg.weights.turn_rate = 0.0;
    let r = check_gradients(cfg, &path, &input, 32.0);
    assert!(r.is_ok(), "{}", r.err().unwrap_or_default());
}

#[test]
fn f32_and_f64_plans_agree() {
    let pts = sine_points();
    let pts32: Vec<[f32; 2]> = pts.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
    let blr64 = [
        known_model::<f64>(TRUE_V, 0.01),
        known_model::<f64>(TRUE_W, 0.01),
    ];
    let blr32 = [
        known_model::<f32>(TRUE_V, 0.01),
        known_model::<f32>(TRUE_W, 0.01),
    ];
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
        mean: SVector::<f64, 2>::new(TRUE_V[0], TRUE_V[1]),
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
    for (i, out) in out.iter_mut().enumerate() {
        let phi = SVector::<f64, 2>::new(plan.features[0][i], v);
        var = alpha * alpha * var + 0.01 * blr.predict(&phi).variance;
        *out = var;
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
    let blr_w = known_model::<f64>(TRUE_W, 1e-4);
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
    let blr_w = known_model::<f64>(TRUE_W, 1e-4);
    let path = Path::<f64, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let input = straight_input([&blr_v, &blr_w], 0.5, 0.0);
    smpc.solve(&path, &input).expect("solved");
    let plan = *smpc.plan().expect("plan");
    let old = independent_noise_variance(&blr_v, 0.5, &plan);
    for (i, (&new, &old)) in plan.variance[0].iter().zip(&old).enumerate() {
        assert!(
            (new - old).abs() <= 1e-6 * old,
            "step {}: {new:e} vs {old:e}",
            i + 1
        );
    }
}

/// The joint propagation in `f32` (the MCU build) gives the `f64` variances
/// to single precision when the weights are uncertain.
#[test]
fn predicted_variance_agrees_in_f32_and_f64() {
    let blr64 = [
        uncertain_speed_model(0.04 / 0.01),
        known_model::<f64>(TRUE_W, 1e-4),
    ];
    let blr32 = [
        blr64[0].cast::<f32>().expect("cast"),
        blr64[1].cast::<f32>().expect("cast"),
    ];
    let p64 = Path::<f64, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let p32 = Path::<f32, 8>::new(&[[0.0, 0.0], [200.0, 0.0]]).expect("path");
    let mut s64 = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let mut s32 = Smpc30::<f32>::new(SmpcConfig::default()).expect("config");
    s64.solve(&p64, &straight_input([&blr64[0], &blr64[1]], 0.5, 0.0))
        .expect("f64 solved");
    s32.solve(&p32, &straight_input([&blr32[0], &blr32[1]], 0.5, 0.0))
        .expect("f32 solved");
    let (a, b) = (s64.plan().expect("plan"), s32.plan().expect("plan"));
    for c in 0..2 {
        for i in 0..30 {
            let (x, y) = (a.variance[c][i], f64::from(b.variance[c][i]));
            assert!(
                (x - y).abs() <= 1e-3 * x,
                "channel {c} step {i}: f64 {x:e} vs f32 {y:e}"
            );
        }
    }
}

/// The reported final merit is the true merit of the returned plan under
/// the uncertainty propagated along it, the one `Smpc::true_cost` prices
/// with: each pass compares its trials with a cost of the same kind. (The
/// line search used to keep the accepted trial's merit, computed under the
/// previous pass's tightening, so where a soft constraint was violated the
/// next pass compared unlike costs.) Cases start far off the path so that
/// tightened lateral constraints are violated and the penalty, which moves
/// with the tightening, is not zero.
#[test]
fn the_final_merit_is_the_plans_merit_under_its_own_uncertainty() {
    let blr_v = known_model::<f64>(TRUE_V, 0.05);
    let blr_w = known_model::<f64>(TRUE_W, 0.05);
    let path = sine_path();
    let mut with_penalty = 0;
    for (k, y0) in [0.2, 0.5, 0.8, 1.1, -0.9, -1.3].into_iter().enumerate() {
        let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
        let mut input = straight_input([&blr_v, &blr_w], 0.6 + 0.1 * k as f64, y0);
        input.state.pose.theta = 0.3 * y0;
        let info = smpc.solve(&path, &input).expect("solved");
        let plan = smpc.plan().expect("plan");
        let mut z = SVector::<f64, 60>::zeros();
        for c in 0..2 {
            for i in 0..30 {
                z[c * 30 + i] = plan.features[c][i];
            }
        }
        let priced = smpc.true_cost(&path, &input, &z);
        with_penalty += usize::from(priced.penalty > 0.0);
        assert!(
            (priced.merit() - info.merit_final).abs() <= 1e-9 * priced.merit().abs().max(1.0),
            "y0 {y0}: reported {} vs the plan's {} (penalty {})",
            info.merit_final,
            priced.merit(),
            priced.penalty
        );
    }
    assert!(
        with_penalty >= 2,
        "too few cases with a violated constraint: {with_penalty}"
    );
}

/// A plan carried to another model's features moves the robot as before:
/// stepping each carried stage with the new model from the old plan's
/// state before it gives the old plan's state after it (velocities; stage
/// 0 starts from the plan's own start, which the plan does not keep).
#[test]
fn a_carried_plan_keeps_its_motion_under_the_new_model() {
    let blr = [
        known_model::<f64>(TRUE_V, 0.01),
        known_model::<f64>(TRUE_W, 0.01),
    ];
    let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let path = sine_path();
    smpc.solve(&path, &sine_input([&blr[0], &blr[1]]))
        .expect("solved");
    let old = *smpc.plan().expect("a plan");
    let from = [TRUE_V, TRUE_W].map(|w| ChannelLinear::new(w[0], w[1]));
    let to = [ChannelLinear::new(0.7, -0.4), ChannelLinear::new(5.0, -2.5)];
    assert!(smpc.carry_plan(from, to));
    let carried = smpc.plan().expect("the plan is kept");
    let model = Unicycle {
        dt: SmpcConfig::<f64>::default().dt,
        channels: to,
    };
    for i in 1..30 {
        let next = model.step(
            &old.states[i - 1],
            [carried.features[0][i], carried.features[1][i]],
        );
        for (got, want) in [
            (next.twist.v, old.states[i].twist.v),
            (next.twist.omega, old.states[i].twist.omega),
        ] {
            assert!((got - want).abs() < 1e-9, "stage {i}: {got} vs {want}");
        }
    }
    // One sample on, where the old plan said the robot would be, the
    // carried plan is the new model's first guess: a better one than
    // holding the velocity, which a forgotten plan starts from.
    let new_blr = [
        known_model::<f64>([0.7, -0.4], 0.01),
        known_model::<f64>([5.0, -2.5], 0.01),
    ];
    let mut input = sine_input([&new_blr[0], &new_blr[1]]);
    input.state = old.states[0];
    input.progress = old.progress[0];
    let mut cold = smpc.clone();
    cold.reset();
    let warm_info = smpc
        .solve(&path, &input)
        .expect("solved from the carried plan");
    let cold_info = cold.solve(&path, &input).expect("solved from holding");
    assert!(
        warm_info.merit_initial < 0.5 * cold_info.merit_initial,
        "carried guess {} against holding {}",
        warm_info.merit_initial,
        cold_info.merit_initial
    );

    // A model whose feature does nothing cannot take the plan: forgotten.
    let dead = [ChannelLinear::new(0.0, -1.0), ChannelLinear::new(5.0, -2.5)];
    assert!(!smpc.carry_plan(to, dead));
    assert!(smpc.plan().is_none());
}

/// A sample's work budget acts only where it runs out. With room to spare
/// (twice what an unbudgeted sample's QPs did, so that what is left always
/// pays for another QP as costly as any of them) the plan is the
/// unbudgeted one to the bit. With a third of that, the sample stops where
/// the budget runs out (or what is left would not pay for another QP),
/// does less work, reports so, and its plan still meets the feature
/// bounds: a capped QP's iterate is clamped into them before the line
/// search judges it. Bounds of ±1.5, starting off the path, hold the plan
/// at its bounds at the start.
#[test]
fn a_spent_work_budget_ends_the_sample_inside_the_feature_bounds() {
    let blr_v = known_model::<f64>(TRUE_V, 0.05);
    let blr_w = known_model::<f64>(TRUE_W, 0.05);
    let path = sine_path();
    let limit = 1.5;
    let mut cut_short = 0;
    for (k, y0) in [0.5, 1.1, -0.9, -1.3].into_iter().enumerate() {
        let mut input = straight_input([&blr_v, &blr_w], 0.6 + 0.1 * k as f64, y0);
        input.state.pose.theta = 0.3 * y0;
        input.feature_bounds = [Interval {
            lo: -limit,
            hi: limit,
        }; 2];
        let solve = |budget: u32| {
            let config = SmpcConfig {
                work_budget: budget,
                ..SmpcConfig::default()
            };
            let mut smpc = Smpc30::<f64>::new(config).expect("config");
            let info = smpc.solve(&path, &input).expect("solved");
            (info, *smpc.plan().expect("a plan"))
        };
        let (free, free_plan) = solve(u32::MAX);
        assert!(!free.budget_spent && free.qp_work > 0, "y0 {y0}");
        let at_limit = (0..2)
            .flat_map(|c| free_plan.features[c])
            .filter(|f| f.abs() > limit - 1e-6)
            .count();
        assert!(at_limit > 0, "y0 {y0}: no feature at its bound");
        let (roomy, roomy_plan) = solve(2 * free.qp_work);
        assert_eq!(roomy, free, "y0 {y0}");
        assert_eq!(roomy_plan.features, free_plan.features, "y0 {y0}");
        let budget = free.qp_work / 3;
        let (tight, tight_plan) = solve(budget);
        assert!(tight.budget_spent, "y0 {y0}");
        assert!(tight.qp_work < free.qp_work, "y0 {y0}");
        assert!(tight.merit_final.is_finite(), "y0 {y0}");
        for c in 0..2 {
            for (i, f) in tight_plan.features[c].iter().enumerate() {
                assert!(
                    f.abs() <= limit + 1e-9,
                    "y0 {y0}: channel {c} stage {i}: {f}"
                );
            }
        }
        cut_short += usize::from(tight.passes < free.passes);
    }
    assert!(cut_short >= 2, "only {cut_short} samples lost a pass");
}

//! The condensed QP against the true cost it models and against the dense
//! products its recursions stand for.

use nalgebra::{Matrix2, SMatrix, SVector};

use crate::blr::{Forgetting, NigPrior, RecursiveBlr};
use crate::dynamics::{ChannelLinear, StateCovariance, Unicycle};
use crate::path::Path;
use crate::scalar::wrap_angle;
use crate::smpc::config::{CostWeights, SmpcConfig};
use crate::smpc::interface::SmpcInput;
use crate::smpc::workspace::{Rollout, Smpc30};
use crate::{Interval, State};

/// A channel model with a tight prior at weights `(w0, w1)`.
fn channel(w0: f64, w1: f64) -> RecursiveBlr<f64, 2> {
    let prior = NigPrior {
        mean: SVector::<f64, 2>::new(w0, w1),
        covariance: Matrix2::identity() * 1e-4,
        a: 50.0,
        b: 0.5,
    };
    RecursiveBlr::new(prior, Forgetting::none()).expect("prior")
}

/// The condensed QP's position terms are the Gauss–Newton model of the
/// true cost's position terms and nothing else: with the speed,
/// turn-rate, acceleration and jerk weights zero (and limits too wide
/// to matter), leaving the contouring, lag and heading terms (the
/// heading reference moves with the projection), the QP gradient equals
/// the finite-difference gradient of the merit, and where the Gauss–Newton
/// model is exact the QP Hessian equals the merit's finite-difference
/// Hessian entry by entry: everywhere on a zero-residual guess (driving
/// straight along a straight path), and in the speed block when the
/// plan overshoots the end of the path (the lag error there is linear in
/// the speed features). A QP term without a counterpart in the true cost
/// (a lag stiffness `w_l t tᵀ` where the planned positions are projected,
/// so that the lag error stays zero) shows up in the speed block of the
/// first case; a true term missing from the QP (no lag term where the
/// projection is pinned to the end) in the third.
#[test]
fn qp_position_terms_are_the_true_position_cost() {
    let (bv, bw) = (channel(1.7, -1.3), channel(2.6, -2.9));
    let mut config = SmpcConfig::<f64>::default();
    config.weights = CostWeights {
        speed: 0.0,
        turn_rate: 0.0,
        accel: [0.0; 2],
        jerk: [0.0; 2],
        ..config.weights
    };
    config.limits.lateral = 100.0;
    config.limits.speed = Interval {
        lo: -50.0,
        hi: 50.0,
    };
    config.limits.turn_rate = Interval {
        lo: -50.0,
        hi: 50.0,
    };
    let model = Unicycle {
        dt: config.dt,
        channels: [
            ChannelLinear::from_weights(bv.weights()),
            ChannelLinear::from_weights(bw.weights()),
        ],
    };
    let state = |x: f64, y: f64, theta: f64, omega: f64| State {
        pose: crate::Pose { x, y, theta },
        twist: crate::Twist { v: 0.8, omega },
    };
    let input = |state: State<f64>, progress: f64| SmpcInput {
        state,
        covariance: StateCovariance::zeros(),
        previous_rate: [0.0; 2],
        channels: [&bv, &bw],
        feature_bounds: [
            Interval { lo: -3.0, hi: 3.0 },
            Interval { lo: -3.0, hi: 3.0 },
        ],
        stage_bounds: None,
        progress,
    };
    // Case 1: on a straight path, on it and aligned, no turning.
    let straight = Path::<f64, 64>::new(&[[0.0, 0.0], [60.0, 0.0]]).expect("path");
    // Case 2: a straight into a 16-chord half circle of radius 4 (the
    // demo course's bends), starting 0.25 m inside and turning.
    let mut pts = vec![[-3.0, 0.0], [0.0, 0.0]];
    for k in 1..=16 {
        let a = -core::f64::consts::FRAC_PI_2 + core::f64::consts::PI * k as f64 / 16.0;
        pts.push([4.0 * a.cos(), 4.0 + 4.0 * a.sin()]);
    }
    let bend = Path::<f64, 64>::new(&pts).expect("path");
    // Case 3: a straight path that ends 1.2 m ahead, well inside the
    // horizon.
    let short = Path::<f64, 64>::new(&[[0.0, 0.0], [2.2, 0.0]]).expect("path");
    let cases = [
        (&straight, input(state(1.0, 0.0, 0.0, 0.0), 1.0), 0.0, 60),
        (&bend, input(state(0.5, 0.25, 0.15, 0.15), 3.5), 0.12, 0),
        (&short, input(state(1.0, 0.0, 0.0, 0.0), 1.0), 0.0, 30),
    ];
    for (case, (path, input, turn, hessian_block)) in cases.into_iter().enumerate() {
        let mut smpc = Smpc30::<f64>::new(config).expect("config");
        smpc.build_fixed(&model);
        for i in 0..30 {
            smpc.z[i] = 0.5 + 0.2 * (0.7 * i as f64).sin();
            smpc.z[30 + i] = turn * (1.0 + 0.5 * (0.3 * i as f64).cos());
        }
        let z0 = smpc.z;
        let mut guess = Rollout::default();
        smpc.rollout(&model, path, &input, &z0, &mut guess);
        smpc.guess = guess;
        smpc.build_qp(&model, &input, true);
        let merit = |z: &SVector<f64, 60>| {
            let mut r = Rollout::default();
            smpc.rollout(&model, path, &input, z, &mut r);
            smpc.merit(&r, &input)
        };
        let at = |dz: &[(usize, f64)]| {
            let mut z = z0;
            for &(k, d) in dz {
                z[k] += d;
            }
            merit(&z)
        };
        // Gradient by central differences.
        let h = 1e-6;
        let g = smpc.qp.g;
        let scale = g.amax();
        for k in 0..60 {
            let fd = (at(&[(k, h)]) - at(&[(k, -h)])) / (2.0 * h);
            assert!(
                (fd - g[k]).abs() <= 1e-6 * scale + 1e-9,
                "case {case}: gradient {k}: QP {} vs true {fd}",
                g[k]
            );
        }
        assert!(
            scale > 0.0 || case == 0,
            "case {case}: no gradient to compare"
        );
        if case == 2 {
            // The plan does run past the end, not just up to it.
            let end = smpc.guess.states[29].pose.x;
            assert!(end > 2.7, "case {case}: the plan ends at x = {end}");
            assert!(smpc.guess.lag[29] > 0.5);
        }
        let h = 1e-3;
        let qh = smpc.qp.h;
        let scale = qh.amax();
        assert!(
            hessian_block == 0 || scale > 0.0,
            "case {case}: empty Hessian"
        );
        let mut worst = (0.0, 0, 0);
        for j in 0..hessian_block {
            for k in 0..=j {
                let fd = (at(&[(j, h), (k, h)]) - at(&[(j, h), (k, -h)]) - at(&[(j, -h), (k, h)])
                    + at(&[(j, -h), (k, -h)]))
                    / (4.0 * h * h);
                let d = (fd - qh[(j, k)]).abs();
                if d > worst.0 {
                    worst = (d, j, k);
                }
            }
        }
        let (d, j, k) = worst;
        assert!(
            d <= 1e-6 * scale,
            "case {case}: Hessian ({j}, {k}): QP {} vs true {} (scale {scale})",
            qh[(j, k)],
            qh[(j, k)] - d
        );
    }
}

/// The structured position Hessian and gradient equal the dense
/// `Σ w·JᵀJ` and `Σ w·ē·J` formed from the position Jacobian rows.
#[test]
fn structured_position_terms_equal_the_dense_gram() {
    let (bv, bw) = (channel(1.7, -1.3), channel(2.6, -2.9));
    let pts: [[f64; 2]; 5] = [[0.0, 0.0], [3.0, 1.0], [5.0, 4.0], [4.0, 8.0], [0.0, 10.0]];
    let path = Path::<f64, 8>::new(&pts).expect("path");
    let mut smpc = Smpc30::<f64>::new(SmpcConfig::default()).expect("config");
    let input = SmpcInput {
        state: State {
            pose: crate::Pose {
                x: 0.2,
                y: -0.3,
                theta: 0.4,
            },
            twist: crate::Twist { v: 0.9, omega: 0.2 },
        },
        covariance: StateCovariance::zeros(),
        previous_rate: [0.1, -0.2],
        channels: [&bv, &bw],
        feature_bounds: [
            Interval { lo: -3.0, hi: 3.0 },
            Interval { lo: -3.0, hi: 3.0 },
        ],
        stage_bounds: None,
        progress: 0.0,
    };
    smpc.solve(&path, &input).expect("solved");
    let model = Unicycle {
        dt: 0.1,
        channels: [
            ChannelLinear::from_weights(bv.weights()),
            ChannelLinear::from_weights(bw.weights()),
        ],
    };
    smpc.build_fixed(&model);
    let fixed = smpc.qp.h;
    smpc.build_qp(&model, &input, true);
    let w = smpc.config.weights;
    let mut h = fixed;
    // The position Jacobians, by the kinematics' chain rule along the
    // guess: ∂p_{i+1} = ∂p_i + dt (c_i ∂v_i, s_i ∂v_i) + dt v_i (−s_i, c_i) ∂θ_i.
    let (mut px, mut py) = (
        SMatrix::<f64, 30, 60>::zeros(),
        SMatrix::<f64, 30, 60>::zeros(),
    );
    for r in 0..29 {
        let st = smpc.guess.states[r];
        let (c, s, v) = (st.pose.theta.cos(), st.pose.theta.sin(), st.twist.v);
        for j in 0..30 {
            let (dv, dth) = (smpc.gv.at(r, j), smpc.gth.at(r, j));
            px[(r + 1, j)] = px[(r, j)] + 0.1 * c * dv;
            py[(r + 1, j)] = py[(r, j)] + 0.1 * s * dv;
            px[(r + 1, 30 + j)] = px[(r, 30 + j)] - 0.1 * v * s * dth;
            py[(r + 1, 30 + j)] = py[(r, 30 + j)] + 0.1 * v * c * dth;
        }
    }
    let mut g = SVector::<f64, 60>::zeros();
    for r in 0..30 {
        let [nx, ny] = smpc.guess.normal[r];
        let wt = if r == 29 { w.terminal } else { 1.0 };
        let [gx, gy] = smpc.guess.lag_gradient[r];
        let [hx, hy] = smpc.guess.heading_gradient[r];
        let jc: SVector<f64, 60> = (px.row(r) * nx + py.row(r) * ny).transpose();
        let jl: SVector<f64, 60> = (px.row(r) * gx + py.row(r) * gy).transpose();
        let jh: SVector<f64, 60> = (px.row(r) * hx + py.row(r) * hy).transpose();
        // The QP's lateral rows are the contouring rows.
        let row: SVector<f64, 60> = smpc.qp.a.row(r).transpose();
        assert!(
            (row - jc).amax() <= 1e-12 * jc.amax().max(1.0),
            "lateral row {r}"
        );
        let st = smpc.guess.states[r];
        let eh = wrap_angle(st.pose.theta - smpc.guess.path_heading[r]);
        h += jc * jc.transpose() * (w.contouring * wt)
            + jl * jl.transpose() * (w.lag * wt)
            + jh * jh.transpose() * (w.heading * wt);
        g += jc * (w.contouring * wt * smpc.guess.contouring[r])
            + jl * (w.lag * wt * smpc.guess.lag[r])
            - jh * (w.heading * wt * eh);
    }
    let scale = h.amax();
    let dh = (h - smpc.qp.h).amax();
    assert!(
        dh <= 1e-12 * scale,
        "Hessian differs by {dh} (scale {scale})"
    );
    // The QP gradient also holds the channel terms; compare the position part alone.
    let mut g_struct = SVector::<f64, 60>::zeros();
    core::mem::swap(&mut g_struct, &mut smpc.qp.g);
    smpc.qp.g.fill(0.0);
    let h_keep = smpc.qp.h;
    // B_l's columns, as `build_qp` hands them over.
    let dt = smpc.config.dt;
    let (mut bv, mut bt) = ([[0.0; 2]; 30], [[0.0; 2]; 30]);
    for k in 0..29 {
        let st = smpc.guess.states[k];
        let (c, s, v) = (
            crate::scalar::cos(st.pose.theta),
            crate::scalar::sin(st.pose.theta),
            st.twist.v,
        );
        bv[k] = [dt * c, dt * s];
        bt[k] = [-dt * v * s, dt * v * c];
    }
    smpc.add_position_terms(true, &bv, &bt);
    let dg = (smpc.qp.g - g).amax();
    assert!(dg <= 1e-12 * g.amax().max(1.0), "gradient differs by {dg}");
    assert!(g_struct.iter().all(|x| x.is_finite()) && h_keep.iter().all(|x| x.is_finite()));

    // The fixed block against the residual Jacobians written out: speed
    // and turn-rate tracking √w·G, acceleration w_f·e_r + w_ξ·G_{r−1},
    // jerk as its difference over dt, and heading √w·G_θ.
    let mut dense = SMatrix::<f64, 60, 60>::zeros();
    let ch = [model.channels[0], model.channels[1]];
    for c in 0..2 {
        let g = if c == 0 { smpc.gv } else { smpc.gw };
        let w_track = if c == 0 { w.speed } else { w.turn_rate };
        let mut acc_prev = SVector::<f64, 60>::zeros();
        for r in 0..30 {
            let wt = if r == 29 { w.terminal } else { 1.0 };
            let mut track = SVector::<f64, 60>::zeros();
            let mut acc = SVector::<f64, 60>::zeros();
            acc[c * 30 + r] = ch[c].w_feature;
            for j in 0..30 {
                track[c * 30 + j] = g.at(r, j);
                if r > 0 {
                    acc[c * 30 + j] += ch[c].w_state * g.at(r - 1, j);
                }
            }
            let jerk = (acc - acc_prev) / 0.1;
            dense += track * track.transpose() * (w_track * wt)
                + acc * acc.transpose() * w.accel[c]
                + jerk * jerk.transpose() * w.jerk[c];
            acc_prev = acc;
        }
    }
    for r in 0..30 {
        let wt = if r == 29 { w.terminal } else { 1.0 };
        let mut head = SVector::<f64, 60>::zeros();
        for j in 0..30 {
            head[30 + j] = smpc.gth.at(r, j);
        }
        dense += head * head.transpose() * (w.heading * wt);
    }
    // The fixed terms fill the channels' diagonal blocks alone: the
    // others are zero in the dense reference too.
    let dfix = (dense - fixed).amax();
    assert!(
        dfix <= 1e-11 * dense.amax(),
        "fixed Hessian differs by {dfix} (scale {})",
        dense.amax()
    );
}

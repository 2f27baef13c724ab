//! The SMPC's prediction model: Jacobians against finite differences, the
//! joint state–weight propagation against the augmented dense product, and
//! the propagated covariance against Monte Carlo on the linearised model.

use infeat::dynamics::{
    state_from_vector, state_vector, ChannelLinear, JointCovariance, StateCovariance, STATE_DIM,
    WEIGHT_DIM,
};
use infeat::{Pose, State, Twist};
use infeat_tests::fixtures::{plant, unicycle};
use infeat_tests::Rng;
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

fn state(x: [f64; 5]) -> State<f64> {
    State {
        pose: Pose {
            x: x[0],
            y: x[1],
            theta: x[2],
        },
        twist: Twist {
            v: x[3],
            omega: x[4],
        },
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(200))]

    #[test]
    fn state_jacobian_matches_central_differences(
        x in prop::array::uniform5(-3.0f64..3.0),
        a in prop::array::uniform2(-2.0f64..2.0),
        wf in 0.2f64..4.0, ws in -4.0f64..0.0,
    ) {
        let m = unicycle([wf, ws], [wf * 1.5, ws * 1.5]);
        let s = state(x);
        let j = m.state_jacobian(&s);
        let h = 1e-6;
        for k in 0..STATE_DIM {
            let mut p = state_vector(&s);
            let mut q = p;
            p[k] += h;
            q[k] -= h;
            let fp = state_vector(&m.step(&state_from_vector(&p), a));
            let fq = state_vector(&m.step(&state_from_vector(&q), a));
            for r in 0..STATE_DIM {
                let fd = (fp[r] - fq[r]) / (2.0 * h);
                prop_assert!((fd - j[(r, k)]).abs() < 1e-7, "J[{r},{k}] = {} vs fd {fd}", j[(r, k)]);
            }
        }
        let jf = m.feature_jacobian();
        for k in 0..2 {
            let mut ap = a;
            let mut aq = a;
            ap[k] += h;
            aq[k] -= h;
            let fp = state_vector(&m.step(&s, ap));
            let fq = state_vector(&m.step(&s, aq));
            for r in 0..STATE_DIM {
                let fd = (fp[r] - fq[r]) / (2.0 * h);
                prop_assert!((fd - jf[(r, k)]).abs() < 1e-7);
            }
        }
    }
}

/// A random symmetric positive definite 9×9 joint covariance and its blocks.
fn joint_from(l: &[f64]) -> (SMatrix<f64, 9, 9>, JointCovariance<f64>) {
    let f = SMatrix::<f64, 9, 9>::from_fn(|r, c| if c <= r { l[r * 9 + c] } else { 0.0 });
    let full = f * f.transpose() + SMatrix::<f64, 9, 9>::identity() * 0.01;
    let joint = JointCovariance {
        state: full.fixed_view::<5, 5>(0, 0).into_owned(),
        state_weights: full.fixed_view::<5, 4>(0, 5).into_owned(),
        weights: full.fixed_view::<4, 4>(5, 5).into_owned(),
    };
    (full, joint)
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(200))]

    /// `dt·φᵀ` per channel against central differences of the step in the
    /// weights.
    #[test]
    fn weight_jacobian_matches_central_differences(
        x in prop::array::uniform5(-3.0f64..3.0),
        a in prop::array::uniform2(-2.0f64..2.0),
        w in prop::array::uniform4(-4.0f64..4.0),
    ) {
        let s = state(x);
        let m = unicycle([w[0], w[1]], [w[2], w[3]]);
        let j = m.weight_jacobian(&s, a);
        let h = 1e-6;
        for k in 0..WEIGHT_DIM {
            let (mut wp, mut wq) = (w, w);
            wp[k] += h;
            wq[k] -= h;
            let fp = state_vector(&unicycle([wp[0], wp[1]], [wp[2], wp[3]]).step(&s, a));
            let fq = state_vector(&unicycle([wq[0], wq[1]], [wq[2], wq[3]]).step(&s, a));
            for r in 0..STATE_DIM {
                let fd = (fp[r] - fq[r]) / (2.0 * h);
                prop_assert!((fd - j[(r, k)]).abs() < 1e-8, "B[{r},{k}] = {} vs fd {fd}", j[(r, k)]);
            }
        }
    }

    /// The blocked joint propagation equals `Ā Σ Āᵀ + Q` for the augmented
    /// `Ā = [[A, B], [0, I]]`, formed densely.
    #[test]
    fn joint_propagation_equals_the_augmented_dense_product(
        x in prop::array::uniform5(-3.0f64..3.0),
        a in prop::array::uniform2(-2.0f64..2.0),
        wf in 0.2f64..4.0, ws in -4.0f64..0.0,
        l in prop::collection::vec(-1.0f64..1.0, 81),
        noise in prop::array::uniform2(0.0f64..0.5),
    ) {
        let m = unicycle([wf, ws], [wf * 1.5, ws * 1.5]);
        let s = state(x);
        let (full, mut joint) = joint_from(&l);
        let mut abar = SMatrix::<f64, 9, 9>::identity();
        abar.fixed_view_mut::<5, 5>(0, 0).copy_from(&m.state_jacobian(&s));
        abar.fixed_view_mut::<5, 4>(0, 5).copy_from(&m.weight_jacobian(&s, a));
        let mut dense = abar * full * abar.transpose();
        dense[(3, 3)] += 0.01 * noise[0];
        dense[(4, 4)] += 0.01 * noise[1];
        m.propagate_joint(&s, a, &mut joint, noise);
        let scale = dense.amax();
        let blocks = [
            (joint.state - dense.fixed_view::<5, 5>(0, 0)).amax(),
            (joint.state_weights - dense.fixed_view::<5, 4>(0, 5)).amax(),
            (joint.weights - dense.fixed_view::<4, 4>(5, 5)).amax(),
        ];
        for (name, d) in ["state", "cross", "weights"].iter().zip(blocks) {
            prop_assert!(d <= 1e-13 * scale, "{name} block differs by {d} (scale {scale})");
        }
        prop_assert!((joint.state - joint.state.transpose()).amax() == 0.0, "state block not symmetric");
    }

    /// With no weight uncertainty (and so no cross covariance) the joint
    /// propagation is the state-only one, `A Σ Aᵀ + Q`.
    #[test]
    fn joint_propagation_without_weight_uncertainty_is_the_state_propagation(
        x in prop::array::uniform5(-3.0f64..3.0),
        a in prop::array::uniform2(-2.0f64..2.0),
        l in prop::collection::vec(-1.0f64..1.0, 81),
        noise in prop::array::uniform2(0.0f64..0.5),
    ) {
        let m = plant();
        let s = state(x);
        let (_, j0) = joint_from(&l);
        let zero = SMatrix::<f64, 2, 2>::zeros();
        let mut joint = JointCovariance::new(j0.state, &zero, &zero);
        let mut cov = j0.state;
        for _ in 0..30 {
            m.propagate_joint(&s, a, &mut joint, noise);
            m.propagate_covariance(&s, &mut cov, noise);
        }
        prop_assert!((joint.state - cov).amax() <= 1e-13 * cov.amax());
        prop_assert!(joint.state_weights.amax() == 0.0);
    }
}

/// Σ after 20 steps by the model's propagation equals the sample covariance
/// of states pushed through the same linearised steps with the same noise.
#[test]
fn propagated_covariance_matches_monte_carlo() {
    let m = plant();
    let mut nominal = state([0.0, 0.0, 0.3, 1.0, 0.2]);
    let noise = [0.04, 0.09];
    let mut cov =
        StateCovariance::<f64>::from_diagonal(&SVector::from([0.01, 0.02, 0.005, 0.01, 0.004]));
    let steps = 20;
    let mut jacobians = Vec::new();
    for _ in 0..steps {
        jacobians.push(m.state_jacobian(&nominal));
        m.propagate_covariance(&nominal, &mut cov, noise);
        nominal = m.step(&nominal, [1.0, 0.2]);
    }
    let mut rng = Rng::new(11);
    let n = 40_000;
    let mut sum = SVector::<f64, 5>::zeros();
    let mut outer = StateCovariance::<f64>::zeros();
    let init_std = [
        0.01f64.sqrt(),
        0.02f64.sqrt(),
        0.005f64.sqrt(),
        0.01f64.sqrt(),
        0.004f64.sqrt(),
    ];
    for _ in 0..n {
        let mut d = SVector::<f64, 5>::from_fn(|i, _| init_std[i] * rng.normal());
        for j in &jacobians {
            d = j * d;
            d[3] += 0.1 * noise[0].sqrt() * rng.normal();
            d[4] += 0.1 * noise[1].sqrt() * rng.normal();
        }
        sum += d;
        outer += d * d.transpose();
    }
    let mean = sum / n as f64;
    let sample = outer / n as f64 - mean * mean.transpose();
    for r in 0..5 {
        for c in 0..5 {
            let scale = (cov[(r, r)] * cov[(c, c)]).sqrt();
            // Sampling error of a covariance entry is about scale·sqrt(2/n) ≈ 0.007·scale.
            assert!(
                (sample[(r, c)] - cov[(r, c)]).abs() < 0.03 * scale,
                "Σ[{r},{c}]: MC {} vs {}",
                sample[(r, c)],
                cov[(r, c)]
            );
        }
    }
}

#[test]
fn channel_discretisation_and_holding_feature() {
    let ch = ChannelLinear::<f64>::new(2.0, -2.0);
    let (alpha, beta) = ch.discrete(0.1);
    assert!((alpha - 0.8).abs() < 1e-15 && (beta - 0.2).abs() < 1e-15);
    let hold = ch.holding_feature(1.3).expect("feature weight is not zero");
    assert!(ch.rate(1.3, hold).abs() < 1e-15);
    assert!(ChannelLinear::<f64>::new(0.0, -1.0)
        .holding_feature(1.0)
        .is_none());
}

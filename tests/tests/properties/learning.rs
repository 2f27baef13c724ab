//! The online learning against measurement noise: a noisy regressor must
//! not bias the weights, an outlier must not move them, a stopped
//! stretch must leave them as they were, and a direction the data hardly
//! excite must not drift under the preset's forgetting.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, Controller, ControllerConfig};
use infeat::input_feature::{FeatureModel, LearnedFeature, Refinement};
use infeat::mlp::{FeatureMlp, Standardisation};
use infeat::path::Path;
use infeat::{Pose, State, Twist};
use infeat_tests::fixtures::{config, plant};
use infeat_tests::Rng;
use nalgebra::{SMatrix, SVector};

type Ctrl = Controller<f64, 1, 20, 30, 60, 90, 256>;

/// Measurement noise of the speed and turn rate, as the reference robot's
/// visual odometry has it.
const VELOCITY_STD: f64 = 0.02;

/// An adapting online model that starts at `w` from a weak prior and
/// never forgets, so that what it ends at is what the data say.
fn adapting(w: [f64; 2]) -> RecursiveBlr<f64, 2> {
    let prior = NigPrior {
        mean: SVector::from(w),
        covariance: SMatrix::identity() * 10.0,
        a: 2.0,
        b: 0.1,
    };
    RecursiveBlr::new(prior, Forgetting::none()).expect("valid prior")
}

/// An exact network for the affine map `w · [v, ω, x]` (`x` the command,
/// or the feature for an inverse): one always-active unit carries it
/// through the ReLU layers.
fn affine_net(w: [f64; 3]) -> FeatureMlp<f64> {
    let offset = 1e3;
    let mut p = vec![0.0; 941];
    p[..3].copy_from_slice(&w); // first layer, unit 0
    p[60] = offset; // its bias: always active
    p[80] = 1.0; // inner layer 0, unit 0 <- unit 0
    p[500] = 1.0; // inner layer 1, unit 0 <- unit 0
    p[920] = 1.0; // output weight of unit 0
    p[940] = -offset;
    FeatureMlp::from_params(&p, Standardisation::identity()).expect("finite params")
}

/// Learned features that depend on the state, `f_v = u − v/2` and
/// `f_ω = u − ω/2`, exact with their inverses.
fn learned_pair() -> [FeatureModel<f64>; 2] {
    let pair = |fwd: [f64; 3], inv: [f64; 3]| {
        FeatureModel::Learned(LearnedFeature::new(
            affine_net(fwd),
            affine_net(inv),
            Refinement::default(),
        ))
    };
    [
        pair([-0.5, 0.0, 1.0], [0.5, 0.0, 1.0]),
        pair([0.0, -0.5, 1.0], [0.0, 0.5, 1.0]),
    ]
}

/// The fixture plant's channels in those features: `v' = 2u − 2v =
/// 2 f_v − v` and `ω' = 3u − 3ω = 3 f_ω − 1.5 ω`.
const TRUTH: [[f64; 2]; 2] = [[2.0, -1.0], [3.0, -1.5]];

/// The learned pair, adapting, starting at the true weights.
fn true_and_adapting() -> [CandidateModel<f64>; 1] {
    [CandidateModel {
        features: learned_pair(),
        online: [adapting(TRUTH[0]), adapting(TRUTH[1])],
        adapt: true,
    }]
}

/// The tests' configuration with the reference robot's velocity noise and
/// the velocity estimate set to `gain` (`0`: regressors at the measurement)
/// and the outlier gate to `gate`.
fn learning_config(gain: f64, gate: f64) -> ControllerConfig<f64, 1> {
    let mut c = config::<1>();
    c.measurement_std[3] = VELOCITY_STD;
    c.measurement_std[4] = VELOCITY_STD;
    c.estimate_gain = gain;
    c.outlier_gate = gate;
    // Each command acts one sample after it is sent, as on the reference
    // robot: the command that acts over a transition was then computed
    // before its start was measured, so it holds none of that noise.
    c.command_latency = 1;
    c
}

/// A zigzag of 20 m legs, so that speed and turn rate keep changing.
fn zigzag() -> Path<f64, 256> {
    Path::new(&[
        [0.0, 0.0],
        [20.0, 0.0],
        [20.0, 20.0],
        [40.0, 20.0],
        [40.0, 0.0],
        [60.0, 0.0],
    ])
    .expect("path")
}

/// Drives `ctrl` on the fixture's linear plant, each command acting one
/// sample after it is sent, for `steps` samples from rest, each measurement's velocity with Gaussian noise of
/// [`VELOCITY_STD`] (seeded by `seed`); `outlier_at` adds a 10 σ error to
/// that sample's measured speed. Calls `after(k, ctrl)` after each step.
fn drive(
    ctrl: &mut Ctrl,
    steps: usize,
    seed: u64,
    outlier_at: Option<usize>,
    mut after: impl FnMut(usize, &Ctrl),
) -> State<f64> {
    let m = plant();
    let mut rng = Rng::new(seed);
    let mut truth = State {
        pose: Pose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        },
        twist: Twist::default(),
    };
    let mut acting = [0.0; 2];
    for k in 0..steps {
        let mut measured = truth;
        measured.twist.v += VELOCITY_STD * rng.normal();
        measured.twist.omega += VELOCITY_STD * rng.normal();
        if outlier_at == Some(k) {
            measured.twist.v += 10.0 * VELOCITY_STD;
        }
        let r = ctrl.step(&measured);
        after(k, ctrl);
        truth = m.step(&truth, acting);
        acting = [r.command.v, r.command.omega];
    }
    truth
}

/// How far the learned weights of both channels end from the plant's,
/// the largest of the four.
fn weight_error(ctrl: &Ctrl) -> f64 {
    let online = &ctrl.candidates()[0].online;
    let truth = TRUTH;
    (0..2)
        .flat_map(|c| (0..2).map(move |i| (c, i)))
        .map(|(c, i)| (online[c].weights()[i] - truth[c][i]).abs())
        .fold(0.0, f64::max)
}

/// Regressors at the measurement carry its noise, which the target carries
/// too (as `−n/dt`), and a state-dependent feature carries it a second
/// time: least squares then pulls the weights off the plant's along the
/// weakly excited direction of the nearly collinear `[f, v]`. Evaluated at
/// the velocity estimate's prediction, the same stream leaves them at most
/// half as far off, and within 0.08 of the truth.
#[test]
fn noisy_regressors_do_not_bias_the_weights() {
    let mut errors = Vec::new();
    for seed in [3, 4, 5] {
        let mut at_measurement =
            Ctrl::new(learning_config(0.0, 0.0), true_and_adapting(), zigzag()).expect("ctrl");
        let mut at_estimate =
            Ctrl::new(learning_config(0.3, 0.0), true_and_adapting(), zigzag()).expect("ctrl");
        drive(&mut at_measurement, 800, seed, None, |_, _| {});
        drive(&mut at_estimate, 800, seed, None, |_, _| {});
        errors.push((weight_error(&at_measurement), weight_error(&at_estimate)));
    }
    for &(measured, estimated) in &errors {
        assert!(
            estimated < 0.5 * measured,
            "weights off by {estimated:.3} from the estimate, {measured:.3} from the measurement: {errors:?}"
        );
        assert!(
            estimated < 0.08,
            "weights off by {estimated:.3}: {errors:?}"
        );
    }
}

/// A 10 σ speed outlier is gated: neither the transition into it nor the
/// one out of it is learned, so the speed model after them is the one
/// before them, to the bit; the turn-rate model learns on.
#[test]
fn an_outlier_leaves_the_weights_as_they_were() {
    let mut ctrl =
        Ctrl::new(learning_config(0.3, 5.0), true_and_adapting(), zigzag()).expect("ctrl");
    let at = 120;
    let mut before = None;
    let mut after = None;
    let mut turn_before = None;
    let mut turn_after = None;
    drive(&mut ctrl, at + 2, 6, Some(at), |k, c| {
        let online = &c.candidates()[0].online;
        if k == at - 1 {
            before = Some(online[0].clone());
            turn_before = Some(online[1].clone());
        }
        if k == at + 1 {
            after = Some(online[0].clone());
            turn_after = Some(online[1].clone());
        }
    });
    assert_eq!(before, after, "the speed model moved on the outlier");
    assert_ne!(
        turn_before, turn_after,
        "the turn-rate model stopped learning"
    );
}

/// Without the gate, the same outlier does move the speed model: the gate
/// is what holds it.
#[test]
fn without_the_gate_the_outlier_is_learned() {
    let mut ctrl =
        Ctrl::new(learning_config(0.3, 0.0), true_and_adapting(), zigzag()).expect("ctrl");
    let at = 120;
    let mut before = None;
    let mut after = None;
    drive(&mut ctrl, at + 2, 6, Some(at), |k, c| {
        if k == at - 1 {
            before = Some(c.candidates()[0].online[0].clone());
        }
        if k == at + 1 {
            after = Some(c.candidates()[0].online[0].clone());
        }
    });
    assert_ne!(before, after);
}

/// Estimates streamed while stopped teach the online models nothing: after
/// 10 s of a standing, noisy robot and a start, the models are the ones the
/// drive ended with, to the bit, so the next lap's predictions are the last
/// lap's.
#[test]
fn a_stopped_stretch_leaves_the_models_unchanged() {
    let mut ctrl =
        Ctrl::new(learning_config(0.3, 5.0), true_and_adapting(), zigzag()).expect("ctrl");
    drive(&mut ctrl, 150, 7, None, |_, _| {});
    // Brought to a stand by the stop ramp, then held.
    let mut rng = Rng::new(8);
    let mut standing = State::default();
    for _ in 0..100 {
        standing.twist.v = VELOCITY_STD * rng.normal();
        standing.twist.omega = VELOCITY_STD * rng.normal();
        ctrl.stop_step(Some(&standing));
    }
    let before = ctrl.candidates()[0].online.clone();
    let posterior_before: Vec<f64> = ctrl.selector().posterior().to_vec();
    // The start: the first step learns nothing across the stop.
    ctrl.step(&standing);
    assert_eq!(*ctrl.candidates()[0].online, before);
    assert_eq!(ctrl.selector().posterior().to_vec(), posterior_before);
    // And the stop itself changed nothing the drive had learned.
    let mut reference =
        Ctrl::new(learning_config(0.3, 5.0), true_and_adapting(), zigzag()).expect("ctrl");
    drive(&mut reference, 150, 7, None, |_, _| {});
    assert_eq!(*reference.candidates()[0].online, before);
}

/// The online models' forgetting factor (`infeat-sim`'s
/// `online_forgetting`): a memory of 200 samples.
const ONLINE_LAMBDA: f64 = 0.995;

/// The weak direction of regressors `[f, ω]` with `ω ≈ 0.8 f`: moving the
/// weights along it hardly changes a prediction.
const WEAK: [f64; 2] = [0.8, -1.0];

/// An offline fit at `m0` that saw the weak direction excited (`ω = 0.8 f`
/// plus 0.3 of spread), tempered to the online memory (200 samples), and
/// an online model starting from it with the online forgetting, anchored
/// with `strength` (`0`: plain exponential forgetting).
fn offline_fit(m0: [f64; 2], strength: f64) -> RecursiveBlr<f64, 2> {
    let mut rng = Rng::new(41);
    let mut information = SMatrix::<f64, 2, 2>::zeros();
    for _ in 0..200 {
        let f = rng.range(-1.0, 1.0);
        let phi = SVector::from([f, 0.8 * f + 0.3 * rng.normal()]);
        information += phi * phi.transpose();
    }
    let prior = NigPrior {
        mean: SVector::from(m0),
        covariance: information.try_inverse().expect("excited fit"),
        a: 20.0,
        b: 20.0 * VELOCITY_STD * VELOCITY_STD,
    };
    let forgetting = Forgetting {
        weights: ONLINE_LAMBDA,
        noise: ONLINE_LAMBDA,
    };
    let mut blr = RecursiveBlr::new(prior, forgetting).expect("valid prior");
    blr.anchor_at_posterior(strength).expect("anchored");
    blr
}

/// Feeds `n` nearly collinear samples (`ω = 0.8 f` plus 0.02 of spread,
/// as in the laps' turn-rate channel) whose targets follow `w` with the
/// reference robot's velocity noise.
fn feed(blr: &mut RecursiveBlr<f64, 2>, w: [f64; 2], n: usize, seed: u64) {
    let mut rng = Rng::new(seed);
    for _ in 0..n {
        let f = rng.range(-1.0, 1.0);
        let phi = SVector::from([f, 0.8 * f + 0.02 * rng.normal()]);
        let y = phi.dot(&SVector::from(w)) + VELOCITY_STD * rng.normal();
        blr.update(&phi, y).expect("sample");
    }
}

/// The strength of stabilised forgetting measured on the laps
/// (docs/DECISIONS.md; the preset's is [`infeat::preset::ANCHOR_STRENGTH`]).
const ANCHOR_STRENGTH: f64 = 0.1;

/// The drift the Rapier laps showed, and stabilised forgetting holding
/// it: data that barely excite the weak direction but lean along it (their
/// weights 1.2 along it from the offline fit's) pull a plainly forgetting
/// model there over ten laps' worth of samples, since nothing restores
/// what the data no longer pin down. Anchored at the offline fit with
/// [`ANCHOR_STRENGTH`], the model stays near the fit, and still follows a
/// change the data do show.
#[test]
fn stabilised_forgetting_holds_a_weakly_excited_direction() {
    let m0 = [1.11, -0.72];
    let leaning = [m0[0] + 1.2 * WEAK[0], m0[1] + 1.2 * WEAK[1]];
    let drift = |blr: &RecursiveBlr<f64, 2>| {
        let w = blr.weights();
        (w[0] - m0[0]).abs().max((w[1] - m0[1]).abs())
    };

    let mut plain = offline_fit(m0, 0.0);
    let mut anchored = offline_fit(m0, ANCHOR_STRENGTH);
    feed(&mut plain, leaning, 8000, 5);
    feed(&mut anchored, leaning, 8000, 5);
    // Plain forgetting: the turn-rate weight slides most of the way along.
    assert!(
        plain.weights()[1] < m0[1] - 0.8,
        "plain forgetting drifted only to {:?}",
        plain.weights()
    );
    // Anchored: within 0.15 of the offline fit in every weight.
    assert!(
        drift(&anchored) < 0.15,
        "anchored drifted to {:?}",
        anchored.weights()
    );
    // Both still predict what the data show (their predictions agree along
    // the excited direction).
    let typical = SVector::from([1.0, 0.8]);
    let shown = typical.dot(&SVector::from(leaning));
    for blr in [&plain, &anchored] {
        assert!((blr.predict(&typical).mean - shown).abs() < 0.05);
    }

    // A change the data show (a terrain that gives 0.7 of the drive) is
    // followed: after 1000 samples the anchored model's prediction has
    // gone at least 80 % of the way.
    let mut follows = offline_fit(m0, ANCHOR_STRENGTH);
    let weaker = [0.7 * m0[0], 0.7 * m0[1]];
    feed(&mut follows, weaker, 1000, 9);
    let (old, new) = (
        typical.dot(&SVector::from(m0)),
        typical.dot(&SVector::from(weaker)),
    );
    let predicted = follows.predict(&typical).mean;
    assert!(
        (predicted - new).abs() < 0.2 * (old - new).abs(),
        "predicts {predicted} for {new} (was {old})"
    );
}

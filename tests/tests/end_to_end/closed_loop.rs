//! The real controller in closed loop on the simulator's plant when the
//! plant is *not* the SMPC's model: model mismatch, command latency and
//! measurement noise.
//!
//! The SMPC tests (`properties/smpc.rs`) close the loop on a plant identical to the
//! controller's internal model. Here the controller is the one the demo
//! runs (`infeat_sim::running::closed_loop::run`, the paper's BLR variant:
//! the identity input-feature pair with its online model started from the
//! batch fit to training-terrain data, tempered as in the demo), driving the
//! nonlinear host-sim plant in its premise model (`Vehicle::premise`:
//! actuator saturation, dead band, Coulomb and viscous drag, channel
//! coupling, process noise) around a short course: a
//! 6 m straight, a left half circle of 2.5 m radius, a 6 m straight back
//! (about 20 m), from rest to a stop at its end.
//!
//! The figures in the tests' docs were measured with the SMPC's first-guess
//! weights unless they say otherwise; the bounds hold with those and with
//! the tuned defaults (`cargo test -p infeat-tests --test end_to_end
//! closed_loop -- --nocapture` prints today's figures).
//!
//! Every test states its bounds in its doc with the values measured when
//! the bounds were chosen (plant seed, debug profile of the test suite; the
//! runs are deterministic, so the margins cover other platforms' floating
//! point and modest changes of the controller, not chance). The
//! state-constraint figures are the summary's: a violation is a sample at
//! which the true `|e_c|` exceeds the SMPC's lateral limit (0.75 m) or `v`,
//! `ω` leave its speed or turn-rate limits.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::CandidateModel;
use infeat::smpc::SmpcConfig;
use infeat::{Channel, Interval};
use infeat_sim::learning::model_set::temper;
use infeat_sim::learning::training::identity_blr_samples;
use infeat_sim::running::closed_loop::{run, RunConfig, StepRecord};
use infeat_sim::running::metrics::{analyse, RunSummary};
use infeat_sim::world::dataset::{
    channel_limits, generate, ChannelData, GenerateConfig, DEFAULT_COMMAND_LIMITS,
};
use infeat_sim::world::plant::{MeasurementNoise, Terrain, Vehicle};
use infeat_tests::fixtures::identity_pair;
use nalgebra::{Matrix2, Vector2};

/// The short test course (see the module docs).
fn short_course() -> Vec<[f64; 2]> {
    let (len, r) = (6.0, 2.5);
    let mut pts = vec![[0.0, 0.0], [len, 0.0]];
    for k in 1..=12 {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(k) / 12.0;
        pts.push([len + r * a.cos(), r + r * a.sin()]);
    }
    pts.push([0.0, 2.0 * r]);
    pts
}

/// The identity candidate (the paper's BLR) with its online models fitted
/// to 3000 samples of the training terrain and tempered to the default
/// forgetting's memory, as [`infeat_sim::learning::model_set::ModelSet`] fits them
/// (same weak prior).
fn blr_candidate(adapt: bool) -> CandidateModel<f64> {
    let log = generate(
        &Terrain::training(),
        &GenerateConfig {
            samples: 3000,
            seed: 11,
            vehicle: Vehicle::premise(),
            measurement_noise: MeasurementNoise::quiet(),
            ..GenerateConfig::default()
        },
    )
    .expect("training data");
    let prior = NigPrior {
        mean: Vector2::new(1.0, 0.0),
        covariance: Matrix2::identity() * 10.0,
        a: 2.0,
        b: 0.1,
    };
    let forgetting = Forgetting::default();
    let transitions = log.transitions();
    let online = Channel::ALL.map(|ch| {
        let samples = identity_blr_samples(&ChannelData::from_transitions(&transitions, ch));
        let n = samples.len();
        let batch = RecursiveBlr::from_batch(
            prior,
            forgetting,
            samples
                .into_iter()
                .map(|([u, xi], y)| (Vector2::new(u, xi), y)),
        )
        .expect("batch fit");
        temper(&batch, n, forgetting).expect("tempered")
    });
    identity_pair(online, adapt)
}

fn limits() -> [Interval<f64>; 2] {
    let l = DEFAULT_COMMAND_LIMITS;
    [
        channel_limits(&l, Channel::Speed).expect("speed limits"),
        channel_limits(&l, Channel::TurnRate).expect("turn-rate limits"),
    ]
}

/// One closed-loop run of `candidate` on `terrain`, scored as the demo
/// scores its runs.
fn drive(
    candidate: CandidateModel<f64>,
    terrain: Terrain,
    noise: MeasurementNoise,
    latency_samples: usize,
    told: bool,
    seed: u64,
) -> (Vec<StepRecord>, RunSummary) {
    let course = short_course();
    let cfg = RunConfig {
        vehicle: Vehicle {
            latency_samples,
            ..Vehicle::premise()
        },
        terrain,
        terrain_changes: Vec::new(),
        noise,
        course: course.clone(),
        max_steps: 600,
        seed,
        weights: SmpcConfig::default().weights,
        told_latency: (!told).then_some(0),
        switch_handover: Default::default(),
        feature_bounds: Default::default(),
        speed_profile: None,
    };
    let (records, _) = run::<f64, 1>(&[candidate], limits(), &cfg).expect("runs");
    let summary = analyse("BLR", &records, &course, &SmpcConfig::default())
        .expect("scored")
        .summary;
    eprintln!(
        "latency {latency_samples} (told: {told}) {} seed {seed}: completed {} in {:.1} s, lateral RMS {:.4} m, max {:.4} m, violations {}, \
         max Δv_cmd {:.3} m/s, max Δω_cmd {:.3} rad/s, M-RMSE v {:.4}",
        cfg.terrain.name,
        summary.completed,
        summary.time_s,
        summary.lateral_rms_m,
        summary.lateral_max_m,
        summary.constraint_violations,
        summary.max_command_step_v,
        summary.max_command_step_omega,
        summary.m_rmse_v
    );
    for (name, f) in [
        (
            "v_cmd",
            (|r: &StepRecord| r.report.command.v) as fn(&StepRecord) -> f64,
        ),
        ("ω_cmd", |r: &StepRecord| r.report.command.omega),
    ] {
        if let Some((k, d)) = records
            .windows(2)
            .enumerate()
            .map(|(k, w)| (k + 1, (f(&w[1]) - f(&w[0])).abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
        {
            eprintln!(
                "  largest {name} step {d:.3} at sample {k} of {} ({:?} after {:?}); {name} around it: {:?}",
                records.len(),
                records[k].report.mode,
                records[k - 1].report.mode,
                records[k.saturating_sub(3)..(k + 3).min(records.len())]
                    .iter()
                    .map(|r| (f(r) * 1000.0).round() / 1000.0)
                    .collect::<Vec<_>>()
            );
        }
    }
    (records, summary)
}

/// The training terrain with weaker drive and more drag than the data the
/// online models were fitted on: the speed channel's gain 1.0 → 0.7 and
/// drag 0.3 → 0.5 /s, the turn-rate channel's gain 1.0 → 0.7 and drag
/// 0.4 → 0.6 /s (everything else, process noise included, as on the
/// training terrain).
fn sluggish() -> Terrain {
    let mut t = Terrain::training();
    t.name = "sluggish".into();
    t.speed.gain = 0.7;
    t.speed.drag = 0.5;
    t.turn_rate.gain = 0.7;
    t.turn_rate.drag = 0.6;
    t
}

/// Plant seeds every test runs (process and sensor noise).
const SEEDS: [u64; 4] = [1, 2, 3, 4];

/// Runs `candidate` on `terrain` with every seed of [`SEEDS`] and checks
/// each run against the bounds: the course completed within the step
/// limit (60 s), lateral RMS ≤ `lateral_rms` m, max lateral ≤
/// `lateral_max` m, at most `violations` samples with a state constraint
/// violated.
fn assert_bounds(
    candidate: &CandidateModel<f64>,
    terrain: &Terrain,
    noise: MeasurementNoise,
    latency_samples: usize,
    told: bool,
    [lateral_rms, lateral_max]: [f64; 2],
    violations: usize,
) {
    for seed in SEEDS {
        let (_, s) = drive(
            candidate.clone(),
            terrain.clone(),
            noise,
            latency_samples,
            told,
            seed,
        );
        assert!(s.completed, "seed {seed}: did not finish the course: {s:?}");
        assert!(
            s.lateral_rms_m <= lateral_rms,
            "seed {seed}: lateral RMS {} > {lateral_rms}: {s:?}",
            s.lateral_rms_m
        );
        assert!(
            s.lateral_max_m <= lateral_max,
            "seed {seed}: max lateral {} > {lateral_max}: {s:?}",
            s.lateral_max_m
        );
        assert!(
            s.constraint_violations <= violations,
            "seed {seed}: {} constraint violations > {violations}: {s:?}",
            s.constraint_violations
        );
    }
}

/// Model mismatch, frozen model: the online models keep the training
/// terrain's weights while the plant is [`sluggish`] (a 30 % weaker drive
/// and more drag in both channels), so the mismatch lasts the whole run.
///
/// Bounds, per seed: completes the course, lateral RMS ≤ 0.06 m, max
/// lateral ≤ 0.15 m, no constraint violation. Measured over plant seeds
/// 1–10: lateral RMS 0.028–0.032 m, max 0.063–0.074 m, no violation, in
/// 24.8–26.2 s (21.1–22.7 s with adaptation) — the bounds leave about 2×
/// margin.
#[test]
fn mismatched_plant_frozen_model() {
    assert_bounds(
        &blr_candidate(false),
        &sluggish(),
        MeasurementNoise::none(),
        0,
        true,
        [0.06, 0.15],
        0,
    );
}

/// Model mismatch with online adaptation (the BLR variant as the demo runs
/// it) on the [`sluggish`] plant.
///
/// Bounds, per seed: completes the course, lateral RMS ≤ 0.06 m, max
/// lateral ≤ 0.15 m, no constraint violation. Measured over plant seeds
/// 1–10: lateral RMS 0.027–0.031 m, max 0.062–0.079 m, no violation — about
/// 2× margin.
#[test]
fn mismatched_plant_adapting_model() {
    assert_bounds(
        &blr_candidate(true),
        &sluggish(),
        MeasurementNoise::none(),
        0,
        true,
        [0.06, 0.15],
        0,
    );
}

/// One sample of command latency the controller is *not* told of, with
/// the online model frozen, on the training terrain (the terrain the
/// models were fitted on, so the delay is the only departure besides the
/// plant's nonlinearity).
///
/// Bounds, per seed: completes the course, lateral RMS ≤ 0.07 m, max
/// lateral ≤ 0.2 m, no constraint violation. Measured over plant seeds
/// 1–10: lateral RMS 0.030–0.038 m, max 0.080–0.102 m, no violation — about
/// 2× margin. Not asserted, and a finding: the commands alternate from
/// sample to sample (a period-2 oscillation; the largest step per run
/// 0.38–1.08 m/s in `v_cmd` and 0.29–0.89 rad/s in `ω_cmd`, against
/// 0.46–0.52 m/s and 0.10–0.19 rad/s without the delay, same seeds). For
/// comparison, without the delay the same model gives lateral RMS
/// 0.038–0.044 m and max 0.096–0.113 m.
#[test]
fn one_sample_of_untold_command_latency_frozen_model() {
    assert_bounds(
        &blr_candidate(false),
        &Terrain::training(),
        MeasurementNoise::none(),
        1,
        false,
        [0.07, 0.2],
        0,
    );
}

/// One sample of command latency the controller is *not* told of, with
/// online adaptation (the BLR variant), with the same bounds as the frozen
/// model's test.
///
/// A finding, measured before the controller limited each command step
/// (`command_step`, 0.2 m/s and 0.4 rad/s per sample here), when this test
/// failed: the controller's online models learn every
/// transition as if the command of the same sample had caused it; with the
/// delay they learn a smaller command gain (the turn-rate channel's
/// `w_feature` fell from 1.48 to 0.02–1.35 by the end of the runs, the
/// speed channel's from 1.52 to 0.22–0.93), and the commands end in
/// limit-to-limit chatter (`v_cmd` steps of 2.1 m/s, `ω_cmd` of 2.0 rad/s,
/// the whole command range). Measured over
/// plant seeds 1–10: seed 9 does not finish in 60 s (max lateral 0.87 m,
/// 406 violated samples), seed 3 reaches 0.95 m, seeds 1, 3, 6 and 9 have
/// 100–406 violated samples; the other six stay within lateral RMS 0.047 m,
/// max 0.105 m, with 0–1 violations. With the step limit the chatter
/// cannot build up and seeds 1–4 meet the bounds; the models still learn
/// the delayed response as an immediate one; told the latency, they do not
/// (the tests below).
#[test]
fn one_sample_of_untold_command_latency_adapting_model() {
    assert_bounds(
        &blr_candidate(true),
        &Terrain::training(),
        MeasurementNoise::none(),
        1,
        false,
        [0.07, 0.2],
        0,
    );
}

/// One sample of command latency the controller is told of
/// (`ControllerConfig::command_latency`): it learns each transition from
/// the command that acted over it and plans from where the command in
/// flight leads. Frozen model; the same bounds as when it is not told.
/// Measured with the tuned weights over seeds 1–4, both models: lateral RMS
/// 1.56–1.62 cm, largest `ω_cmd` step 0.15–0.24 rad/s; not told, 1.25–1.33
/// cm but the largest `ω_cmd` step at the 0.4 rad/s step limit (the
/// period-2 chatter the untold tests describe).
#[test]
fn one_sample_of_told_command_latency_frozen_model() {
    assert_bounds(
        &blr_candidate(false),
        &Terrain::training(),
        MeasurementNoise::none(),
        1,
        true,
        [0.07, 0.2],
        0,
    );
}

/// The same, with online adaptation (the BLR variant).
#[test]
fn one_sample_of_told_command_latency_adapting_model() {
    assert_bounds(
        &blr_candidate(true),
        &Terrain::training(),
        MeasurementNoise::none(),
        1,
        true,
        [0.07, 0.2],
        0,
    );
}

/// Measurement noise of 2 cm/s on speed, 0.02 rad/s on turn rate and 1 cm
/// on position (heading at the default 0.002 rad), on the training terrain,
/// the BLR variant as the demo runs it (the controller's measurement
/// standard deviations are set to the same figures).
///
/// Bounds, per seed: completes the course, lateral RMS ≤ 0.07 m, max
/// lateral ≤ 0.2 m, no constraint violation. Measured over plant seeds
/// 1–10: lateral RMS 0.034–0.039 m, max 0.083–0.106 m, no violation — about
/// 2× margin. Not asserted, and a finding: the largest command step per run
/// was 0.37–0.65 m/s in `v_cmd` and 0.26–0.33 rad/s in `ω_cmd`, against
/// 0.45–0.52 m/s and 0.09–0.14 rad/s with exact sensors (same seeds).
#[test]
fn noisy_measurements() {
    let noise = MeasurementNoise {
        position: 0.01,
        heading: 0.002,
        speed: 0.02,
        turn_rate: 0.02,
        ..MeasurementNoise::none()
    };
    assert_bounds(
        &blr_candidate(true),
        &Terrain::training(),
        noise,
        0,
        true,
        [0.07, 0.2],
        0,
    );
}

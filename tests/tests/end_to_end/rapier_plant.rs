//! The controller in closed loop on the second plant, the Rapier
//! rigid-body robot of `scenarios/rapier.toml`, with online models fitted
//! to that plant's own log: the plant file passes through data generation
//! and the closed loop as it does for the other drives.
//!
//! The controller is the paper's BLR variant (the identity pair, its
//! online models started from the batch fit to 3000 samples on the plant's
//! training terrain, tempered, adapting) on a 20 m course of two 6 m
//! straights and a half circle of 2.5 m radius, on the plant's test
//! terrain, with its default sensing noise and the latency told.

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::smpc::SmpcConfig;
use infeat::{Channel, Interval};
use infeat_sim::learning::model_set::temper;
use infeat_sim::learning::training::identity_blr_samples;
use infeat_sim::running::closed_loop::{run, RunConfig};
use infeat_sim::running::metrics::analyse;
use infeat_sim::world::dataset::{
    channel_limits, generate, ChannelData, GenerateConfig, DEFAULT_COMMAND_LIMITS,
};
use infeat_sim::world::plant::{DriveModel, PlantConfig};
use infeat_tests::fixtures::identity_pair;
use nalgebra::{Matrix2, Vector2};

fn plant() -> PlantConfig {
    PlantConfig::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/rapier.toml"
    ))
    .expect("scenarios/rapier.toml loads")
}

/// Bounds: completes the course, lateral RMS ≤ 0.03 m, max ≤ 0.1 m, no
/// constraint violation. Measured (plant seed 3, deterministic): 18.8 s,
/// lateral RMS 0.011 m, max 0.029 m; the bounds leave about 3× margin.
#[test]
fn blr_laps_the_rapier_robot_on_a_model_from_its_own_log() {
    let plant = plant();
    assert_eq!(plant.vehicle.model, DriveModel::Rapier);
    let log = generate(
        &plant.terrains.training,
        &GenerateConfig::on_plant(&plant, 3000, 11),
    )
    .expect("training data")
    .with_latency(plant.vehicle.latency_samples)
    .expect("latency");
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

    let (len, r) = (6.0, 2.5);
    let mut course = vec![[0.0, 0.0], [len, 0.0]];
    for k in 1..=12 {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(k) / 12.0;
        course.push([len + r * a.cos(), r + r * a.sin()]);
    }
    course.push([0.0, 2.0 * r]);
    let cfg = RunConfig {
        vehicle: plant.vehicle,
        terrain: plant.terrains.test.clone(),
        terrain_changes: Vec::new(),
        noise: plant.sensing,
        course: course.clone(),
        max_steps: 600,
        seed: 3,
        weights: SmpcConfig::default().weights,
        told_latency: None,
        switch_handover: Default::default(),
        feature_bounds: Default::default(),
        speed_profile: None,
    };
    let l = DEFAULT_COMMAND_LIMITS;
    let limits: [Interval<f64>; 2] = [
        channel_limits(&l, Channel::Speed).expect("speed limits"),
        channel_limits(&l, Channel::TurnRate).expect("turn-rate limits"),
    ];
    let (records, _) = run::<f64, 1>(&[identity_pair(online, true)], limits, &cfg).expect("runs");
    let s = analyse("BLR", &records, &course, &SmpcConfig::default())
        .expect("scored")
        .summary;
    eprintln!(
        "rapier plant, BLR: completed {} in {:.1} s, lateral RMS {:.4} m, max {:.4} m, violations {}",
        s.completed, s.time_s, s.lateral_rms_m, s.lateral_max_m, s.constraint_violations
    );
    assert!(s.completed, "did not finish the course: {s:?}");
    assert!(s.lateral_rms_m <= 0.03, "{s:?}");
    assert!(s.lateral_max_m <= 0.1, "{s:?}");
    assert_eq!(s.constraint_violations, 0, "{s:?}");
}

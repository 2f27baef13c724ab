use super::super::{MeasurementNoise, Plant, PlantConfig, Terrain, TerrainChange};
use infeat::{Pose, State, Twist};

/// The shipped plant file.
fn config() -> PlantConfig {
    PlantConfig::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/rapier.toml"
    ))
    .expect("scenarios/rapier.toml loads")
}

fn quiet(mut t: Terrain) -> Terrain {
    t.ground.roughness = [0.0, 0.0];
    t
}

fn plant(terrain: Terrain, seed: u64) -> Plant {
    Plant::checked(
        config().vehicle,
        terrain,
        State::default(),
        MeasurementNoise::none(),
        seed,
    )
    .expect("valid plant")
}

/// The state after holding `cmd` for `samples` samples of 0.1 s.
fn hold(p: &mut Plant, cmd: Twist<f64>, samples: usize) -> State<f64> {
    for _ in 0..samples {
        p.step(cmd, 0.1);
    }
    p.state()
}

#[test]
fn the_shipped_file_is_the_rapier_drive_and_round_trips() {
    let c = config();
    assert_eq!(c.vehicle.model, super::super::DriveModel::Rapier);
    let text = c.to_toml().expect("serialises");
    assert!(text.contains("model = \"rapier\""), "{text}");
    assert_eq!(PlantConfig::from_toml_str(&text).expect("parses"), c);
    // Its low-friction terrain is distinctly low.
    let t = &c.terrains;
    assert!(t.snow.ground.traction <= 0.5 * t.training.ground.traction.min(t.test.ground.traction));
}

#[test]
fn rapier_robot_drives_straight_near_the_command() {
    let terrain = quiet(config().terrains.test);
    let mut p = plant(terrain, 1);
    let s = hold(&mut p, Twist { v: 1.0, omega: 0.0 }, 50);
    assert!(s.twist.v > 0.9 && s.twist.v < 1.0, "{s:?}");
    assert!(
        s.twist.omega.abs() < 1e-3 && s.pose.y.abs() < 0.01 && s.pose.theta.abs() < 0.01,
        "{s:?}"
    );
    // About 1 m/s for 5 s after a second's acceleration.
    assert!(s.pose.x > 4.0 && s.pose.x < 5.0, "{s:?}");
    assert!((p.travelled() - s.pose.x).abs() < 0.01);
    // The wheels roll with the ground.
    assert!(
        p.tracks().iter().all(|w| (w - s.twist.v).abs() < 0.02),
        "{:?}",
        p.tracks()
    );
}

#[test]
fn rapier_robot_turns_short_of_the_command_and_symmetrically() {
    let terrain = quiet(config().terrains.test);
    let turn = |omega: f64| hold(&mut plant(terrain.clone(), 1), Twist { v: 0.8, omega }, 40);
    let (left, right) = (turn(0.8), turn(-0.8));
    assert!(left.twist.omega > 0.3 && left.twist.omega < 0.8, "{left:?}");
    assert!(
        (left.twist.omega + right.twist.omega).abs() < 1e-3,
        "{left:?} {right:?}"
    );
    assert!(
        (left.pose.y + right.pose.y).abs() < 1e-2,
        "{left:?} {right:?}"
    );
    // A small command hardly turns it: the wheels' sideways scrub holds it.
    let small = turn(0.2);
    assert!(small.twist.omega < 0.25 * 0.2, "{small:?}");
}

#[test]
fn rapier_runs_are_a_function_of_the_seed() {
    let run = |seed: u64| {
        let mut p = Plant::checked(
            config().vehicle,
            config().terrains.training,
            State::default(),
            MeasurementNoise::default(),
            seed,
        )
        .expect("valid");
        (0..30)
            .map(|k| {
                p.step(
                    Twist {
                        v: 1.0,
                        omega: if k < 15 { 0.6 } else { -0.6 },
                    },
                    0.1,
                );
                p.measure()
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(4), run(4));
    let bits = |r: &[State<f64>]| -> Vec<u64> {
        r.iter()
            .flat_map(|s| [s.pose.x, s.pose.y, s.pose.theta, s.twist.v, s.twist.omega])
            .map(f64::to_bits)
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&run(5)));
}

#[test]
fn lower_friction_slips_more_under_hard_acceleration() {
    let c = config();
    // Track speed over ground speed after 0.5 s of the full speed command.
    let slip = |t: Terrain| {
        let mut p = plant(quiet(t), 1);
        let s = hold(&mut p, Twist { v: 1.6, omega: 0.0 }, 5);
        (p.tracks()[0] - s.twist.v, s.twist.v)
    };
    let (grip, grip_v) = slip(c.terrains.test);
    let (snow, snow_v) = slip(c.terrains.snow);
    assert!(
        snow > 0.1 && snow > 5.0 * grip,
        "slip {snow} against {grip}"
    );
    assert!(snow_v < grip_v, "speed {snow_v} against {grip_v}");
}

#[test]
fn a_terrain_change_changes_the_response_mid_run() {
    let c = config();
    let run = |changes: &[TerrainChange]| {
        let mut p = plant(quiet(c.terrains.test.clone()), 1)
            .with_terrain_changes(changes)
            .expect("valid changes");
        let s = hold(&mut p, Twist { v: 1.0, omega: 0.6 }, 60);
        (s, p.terrain().name.clone())
    };
    let (same, name) = run(&[]);
    assert_eq!(name, "test");
    let (changed, name) = run(&[TerrainChange {
        at_m: 2.0,
        terrain: quiet(c.terrains.snow.clone()),
    }]);
    assert_eq!(name, "snow");
    // On snow the scrub resists less: the robot turns faster.
    assert!(
        changed.twist.omega > same.twist.omega + 0.05,
        "{changed:?} against {same:?}"
    );
}

#[test]
fn placing_the_robot_sets_its_state_and_a_clone_drives_on_alike() {
    let mut p = plant(quiet(config().terrains.test), 1);
    let at = State {
        pose: Pose {
            x: 3.0,
            y: -2.0,
            theta: 7.0,
        },
        twist: Twist { v: 0.8, omega: 0.2 },
    };
    p.set_state(at);
    let s = p.state();
    assert!(
        (s.pose.x - 3.0).abs() < 1e-9 && (s.pose.theta - 7.0).abs() < 1e-9,
        "{s:?}"
    );
    let cmd = Twist { v: 0.8, omega: 0.6 };
    let after = hold(&mut p, cmd, 1);
    // Rolling on: it moved about 8 cm along its heading, its heading kept
    // unwrapped.
    assert!((after.pose.theta - 7.0).abs() < 0.1, "{after:?}");
    let moved = (after.pose.x - 3.0).hypot(after.pose.y + 2.0);
    assert!((moved - 0.08).abs() < 0.01, "{after:?}");
    let mut twin = p.clone();
    let (a, b) = (hold(&mut p, cmd, 20), hold(&mut twin, cmd, 20));
    assert!(
        (a.pose.x - b.pose.x).abs() < 1e-9 && (a.twist.omega - b.twist.omega).abs() < 1e-9,
        "{a:?} {b:?}"
    );
}

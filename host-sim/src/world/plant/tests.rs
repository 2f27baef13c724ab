use super::*;
use nalgebra::{Matrix4, Vector4};

fn quiet(mut t: Terrain) -> Terrain {
    t.ground.roughness = [0.0, 0.0];
    t.speed.noise_std = 0.0;
    t.turn_rate.noise_std = 0.0;
    t
}

/// The skid-steer steady state `[v, ω, w_l, w_r]` under a held command,
/// solved by Newton's method from the force and moment balances written
/// out here (independently of [`Vehicle::rates`]), from `start` or from
/// the command.
fn steady_state_from(
    vehicle: &Vehicle,
    g: &Ground,
    cmd: Twist<f64>,
    start: Option<[f64; 4]>,
) -> [f64; 4] {
    let h = vehicle.track_width / 2.0;
    let residual = |x: &Vector4<f64>| -> Vector4<f64> {
        let (v, w, wl, wr) = (x[0], x[1], x[2], x[3]);
        let traction = |track: f64, ground: f64| {
            g.traction * 9.81 / 2.0 * ((track - ground) / g.slip_speed).tanh()
        };
        let torque = |track: f64, target: f64| {
            let t = vehicle.torque_limit;
            t * (vehicle.loop_gain * (target - track) / t).tanh()
        };
        let (fl, fr) = (traction(wl, v - h * w), traction(wr, v + h * w));
        Vector4::new(
            torque(wl, cmd.v - h * cmd.omega) - fl,
            torque(wr, cmd.v + h * cmd.omega) - fr,
            fl + fr - (g.rolling + g.scrub * w.abs()) * (v / 0.05).tanh() - g.viscous * v,
            (fr - fl) * h
                - g.skid_moment
                    * (1.0 + g.skid_speed_gain * v.abs())
                    * (w / g.skid_smoothing).tanh(),
        )
    };
    let mut x = start.map_or(
        Vector4::new(cmd.v, 0.5 * cmd.omega, cmd.v, cmd.v),
        Vector4::from,
    );
    for _ in 0..100 {
        let r = residual(&x);
        let mut jac = Matrix4::zeros();
        for j in 0..4 {
            let mut xp = x;
            xp[j] += 1e-7;
            jac.set_column(j, &((residual(&xp) - r) / 1e-7));
        }
        let Some(dx) = jac.lu().solve(&-r) else {
            break;
        };
        // Backtracking: the tanh curves make full steps overshoot.
        let mut step = 1.0;
        while step > 1e-6 && residual(&(x + dx * step)).norm() >= r.norm() {
            step *= 0.5;
        }
        x += dx * step;
        if (dx * step).norm() < 1e-13 {
            break;
        }
    }
    assert!(residual(&x).norm() < 1e-9, "steady state not found: {x}");
    [x[0], x[1], x[2], x[3]]
}

fn steady_state(vehicle: &Vehicle, g: &Ground, cmd: Twist<f64>) -> [f64; 4] {
    steady_state_from(vehicle, g, cmd, None)
}

/// The plant's state after holding `cmd` for 30 s without noise.
fn settle(vehicle: Vehicle, terrain: Terrain, cmd: Twist<f64>) -> [f64; 4] {
    let mut p = Plant::new(
        vehicle,
        quiet(terrain),
        State::default(),
        MeasurementNoise::none(),
        0,
    );
    for _ in 0..300 {
        p.step(cmd, 0.1);
    }
    let (s, [wl, wr]) = (p.state(), p.tracks());
    [s.twist.v, s.twist.omega, wl, wr]
}

#[test]
fn skid_steer_settles_at_the_balance_of_forces_and_moments() {
    let vehicle = Vehicle::default();
    for terrain in [Terrain::training(), Terrain::test(), Terrain::snow()] {
        for &(v, omega) in &[(1.0, 0.0), (1.0, 0.4), (0.5, 0.8), (1.2, -0.6), (0.3, 0.4)] {
            let cmd = Twist { v, omega };
            let sim = settle(vehicle, terrain.clone(), cmd);
            let ss = steady_state_from(&vehicle, &terrain.ground, cmd, Some(sim));
            assert!(
                sim.iter().zip(&ss).all(|(a, b)| (a - b).abs() < 1e-6),
                "{} {cmd:?}: simulated {sim:?}, balance {ss:?}",
                terrain.name,
            );
        }
    }
}

#[test]
fn skid_steer_turns_short_of_the_command_more_so_at_speed_and_on_pavement() {
    let vehicle = Vehicle::default();
    let ratio = |terrain: &Terrain, v: f64, omega: f64| {
        steady_state(&vehicle, &terrain.ground, Twist { v, omega })[1] / omega
    };
    let (pavement, sand) = (Terrain::test(), Terrain::training());
    // Commanding 0.4 rad/s gives well under half of it on pavement at 1 m/s.
    let r = ratio(&pavement, 1.0, 0.4);
    assert!(r > 0.1 && r < 0.45, "pavement ratio at 0.4 rad/s: {r}");
    // The ratio grows with the command, falls with speed and differs by
    // terrain.
    assert!(ratio(&pavement, 1.0, 0.8) > r + 0.2);
    assert!(ratio(&pavement, 0.3, 0.4) > r + 0.02);
    assert!((ratio(&sand, 1.0, 0.4) - r).abs() > 0.02);
    // Linearised loss of differential: ω_cmd − ω ≈ 2M/B² (1/K + 2 s₀/(μg))
    // while the loops are far from their torque limit (raised here) and the
    // traction from its peak.
    let vehicle = Vehicle {
        torque_limit: 20.0,
        ..vehicle
    };
    let g = &pavement.ground;
    let (v, omega) = (0.3, 0.6);
    let ss = steady_state(&vehicle, g, Twist { v, omega });
    let m = g.skid_moment * (1.0 + g.skid_speed_gain * ss[0].abs());
    let b = vehicle.track_width;
    let loss =
        2.0 * m / (b * b) * (1.0 / vehicle.loop_gain + 2.0 * g.slip_speed / (g.traction * 9.81));
    assert!(
        ((omega - ss[1]) - loss).abs() < 0.03 * loss,
        "loss {} against the linearised {loss}",
        omega - ss[1]
    );
}

#[test]
fn skid_steer_speed_gain_is_below_one_and_falls_in_turns_and_on_sand() {
    let vehicle = Vehicle::default();
    let gain = |terrain: &Terrain, omega: f64| {
        steady_state(&vehicle, &terrain.ground, Twist { v: 1.0, omega })[0]
    };
    let (pavement, sand) = (Terrain::test(), Terrain::training());
    let straight = gain(&pavement, 0.0);
    assert!(straight < 0.99 && straight > 0.9, "pavement: {straight}");
    assert!(gain(&pavement, 0.8) < straight - 0.02);
    assert!(gain(&sand, 0.0) < straight - 0.02);
    // Straight on: the speed lost is the resistance's share of the loop and
    // the slip, side by side: (c_r + b v)/2 per track.
    let g = &sand.ground;
    let v = gain(&sand, 0.0);
    let f = (g.rolling * (v / 0.05).tanh() + g.viscous * v) / 2.0;
    let t = vehicle.torque_limit;
    let lost = t / vehicle.loop_gain * (f / t).atanh()
        + g.slip_speed * (f / (g.traction * 9.81 / 2.0)).atanh();
    assert!(
        (1.0 - v - lost).abs() < 1e-9,
        "lost {} against {lost}",
        1.0 - v
    );
}

#[test]
fn tracks_slip_on_snow_under_hard_acceleration() {
    let vehicle = Vehicle {
        torque_limit: 1.5,
        ..Vehicle::default()
    };
    let slip = |terrain: Terrain| {
        let mut p = Plant::new(
            vehicle,
            quiet(terrain),
            State::default(),
            MeasurementNoise::none(),
            0,
        );
        let mut worst: f64 = 0.0;
        for _ in 0..10 {
            p.step(Twist { v: 1.5, omega: 0.0 }, 0.1);
            worst = worst.max(p.tracks()[0] - p.state().twist.v);
        }
        worst
    };
    let (snow, pavement) = (slip(Terrain::snow()), slip(Terrain::test()));
    assert!(
        snow > 0.15 && pavement < 0.05,
        "snow {snow}, pavement {pavement}"
    );
}

#[test]
fn latency_delays_the_command_by_exactly_its_samples() {
    let commands: Vec<Twist<f64>> = (0..40)
        .map(|k| Twist {
            v: 0.8 + 0.3 * (k as f64 * 0.3).sin(),
            omega: 0.5 * (k as f64 * 0.2).cos(),
        })
        .collect();
    for latency in 0..4 {
        let vehicle = Vehicle {
            latency_samples: latency,
            ..Vehicle::default()
        };
        let run = |vehicle: Vehicle, shift: usize| {
            let mut p = Plant::new(
                vehicle,
                Terrain::test(),
                State::default(),
                MeasurementNoise::default(),
                9,
            );
            let mut out = Vec::new();
            for k in 0..commands.len() {
                let cmd = if k >= shift {
                    commands[k - shift]
                } else {
                    Twist::default()
                };
                out.push((p.step(cmd, 0.1), p.applied(), p.measure()));
            }
            out
        };
        let delayed = run(vehicle, 0);
        let shifted = run(
            Vehicle {
                latency_samples: 0,
                ..vehicle
            },
            latency,
        );
        assert_eq!(
            format!("{delayed:?}"),
            format!("{shifted:?}"),
            "latency {latency}"
        );
        if latency > 0 {
            assert_eq!(delayed[latency - 1].1, Twist::default());
            assert_eq!(delayed[latency].1, commands[0]);
        }
    }
}

#[test]
fn terrain_changes_at_the_distance_driven() {
    let changes = [
        TerrainChange {
            at_m: 5.0,
            terrain: Terrain::snow(),
        },
        TerrainChange {
            at_m: 9.0,
            terrain: Terrain::training(),
        },
    ];
    let mut p = Plant::new(
        Vehicle::default(),
        Terrain::test(),
        State::default(),
        MeasurementNoise::none(),
        1,
    )
    .with_terrain_changes(&changes)
    .expect("valid changes");
    let mut seen = Vec::new();
    for _ in 0..200 {
        let before = p.travelled();
        p.step(Twist { v: 1.0, omega: 0.0 }, 0.1);
        let name = p.terrain().name.clone();
        if seen.last() != Some(&name) {
            seen.push(name.clone());
            if name != "test" {
                let at = changes
                    .iter()
                    .find(|c| c.terrain.name == name)
                    .map(|c| c.at_m);
                let at = at.expect("a scheduled terrain");
                assert!(
                    before < at && p.travelled() >= at,
                    "{name}: {before} .. {}",
                    p.travelled()
                );
            }
        }
    }
    assert_eq!(seen, ["test", "snow", "training"]);
    // Straight on, the odometer is the distance along x.
    assert!((p.travelled() - p.state().pose.x).abs() < 1e-3);
    let backwards = [
        TerrainChange {
            at_m: 5.0,
            terrain: Terrain::snow(),
        },
        TerrainChange {
            at_m: 2.0,
            terrain: Terrain::snow(),
        },
    ];
    let p = Plant::new(
        Vehicle::default(),
        Terrain::test(),
        State::default(),
        MeasurementNoise::none(),
        1,
    );
    assert_eq!(
        p.with_terrain_changes(&backwards).map(|_| ()),
        Err(PlantError::InvalidTerrainChanges)
    );
}

#[test]
fn the_estimate_has_its_noise_outliers_and_dropouts() {
    let noise = MeasurementNoise::default();
    let mut p = Plant::new(
        Vehicle::default(),
        Terrain::test(),
        State::default(),
        noise,
        3,
    );
    let n = 200_000;
    let (mut missing, mut outliers, mut sum2) = (0usize, 0usize, 0.0);
    let mut normal = 0usize;
    for _ in 0..n {
        let m = p.measure();
        if !m.twist.v.is_finite() {
            missing += 1;
            continue;
        }
        let z = m.twist.v / noise.speed;
        if (z.abs() - noise.outlier_scale).abs() < 1e-9 {
            outliers += 1;
        } else {
            sum2 += m.twist.v * m.twist.v;
            normal += 1;
        }
    }
    let share = |k: usize| k as f64 / n as f64;
    let dropout_share = noise.dropout_probability * noise.dropout_samples as f64;
    assert!(
        (share(missing) - dropout_share).abs() < 0.3 * dropout_share,
        "{}",
        share(missing)
    );
    assert!((share(outliers) - noise.outlier_probability).abs() < 0.3 * noise.outlier_probability);
    let std = (sum2 / normal as f64).sqrt();
    assert!(
        (std - noise.speed).abs() < 0.02 * noise.speed,
        "speed std {std}"
    );
}

#[test]
fn premise_actuator_is_increasing_in_the_command() {
    for terrain in Terrain::PRESETS.iter().filter_map(|n| Terrain::preset(n)) {
        for channel in infeat::Channel::ALL {
            let dyn_ = terrain.channel(channel);
            for &(own, other) in &[(0.0, 0.0), (0.8, -0.4), (-0.3, 0.9)] {
                let mut last = f64::NEG_INFINITY;
                for i in 0..=200 {
                    let u = -1.5 + 3.5 * i as f64 / 200.0;
                    let a = dyn_.actuator(channel, own, other, u);
                    assert!(
                        a > last,
                        "{} {channel:?} not increasing at u = {u}",
                        terrain.name
                    );
                    last = a;
                }
            }
        }
    }
}

#[test]
fn same_seed_same_run_other_seed_other_run() {
    for vehicle in [Vehicle::default(), Vehicle::premise()] {
        let run = |seed| {
            let mut p = Plant::new(
                vehicle,
                Terrain::training(),
                State::default(),
                MeasurementNoise::default(),
                seed,
            );
            (0..20)
                .map(|_| {
                    p.step(Twist { v: 1.0, omega: 0.3 }, 0.1);
                    format!("{:?}", p.measure())
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }
}

#[test]
fn premise_straight_run_settles_below_the_command() {
    let mut p = Plant::new(
        Vehicle::premise(),
        quiet(Terrain::training()),
        State::default(),
        MeasurementNoise::none(),
        0,
    );
    for _ in 0..200 {
        p.step(Twist { v: 1.0, omega: 0.0 }, 0.1);
    }
    let s = p.state();
    assert!(s.twist.v > 0.7 && s.twist.v < 1.0, "v = {}", s.twist.v);
    assert_eq!(s.pose.y, 0.0);
    assert!((s.pose.x - 20.0 * s.twist.v).abs() < 2.0);
}

#[test]
fn invalid_parameters_are_rejected() {
    let mut t = Terrain::training();
    t.speed.deadband = 0.0;
    assert!(t.validate().is_err());
    let mut t = Terrain::test();
    t.ground.traction = -1.0;
    assert!(t.validate().is_err());
    let n = MeasurementNoise {
        speed: f64::NAN,
        ..MeasurementNoise::default()
    };
    assert_eq!(
        Plant::checked(Vehicle::default(), Terrain::test(), State::default(), n, 0).map(|_| ()),
        Err(PlantError::InvalidMeasurementNoise)
    );
    let v = Vehicle {
        loop_gain: 0.0,
        ..Vehicle::default()
    };
    assert!(Plant::checked(
        v,
        Terrain::test(),
        State::default(),
        MeasurementNoise::none(),
        0
    )
    .is_err());
}

#[test]
fn the_default_file_round_trips_and_bad_files_name_the_key() {
    let text = PlantConfig::default().to_toml().expect("serialises");
    assert_eq!(
        PlantConfig::from_toml_str(&text).expect("parses"),
        PlantConfig::default()
    );
    assert_eq!(
        PlantConfig::from_toml_str("").expect("empty"),
        PlantConfig::default()
    );
    let cases = [
        ("[vehicle]\nlatency = 1\n", "vehicle.latency"),
        (
            "[terrains.test.ground]\ntraction = \"high\"\n",
            "terrains.test.ground.traction",
        ),
        ("[sensing]\nspeed = -0.1\n", "measurement noise"),
        ("[terrains.mud]\nname = \"mud\"\n", "terrains.mud"),
        (
            "[terrains.snow.ground]\nroughness = [0.1]\n",
            "terrains.snow.ground.roughness",
        ),
        ("[vehicle]\nmodel = \"hovercraft\"\n", "hovercraft"),
        ("vehicle = 3\n", "vehicle"),
        ("[vehicle\n", "TOML"),
    ];
    for (text, key) in cases {
        let e = format!("{:#}", PlantConfig::from_toml_str(text).expect_err(text));
        assert!(e.contains(key), "{text:?}: {e}");
    }
    let c =
        PlantConfig::from_toml_str("[vehicle]\nloop_gain = 4\n").expect("an integer for a float");
    assert_eq!(c.vehicle.loop_gain, 4.0);
}

use super::super::{DriveModel, MeasurementNoise, Plant, Terrain, Vehicle};
use infeat::{State, Twist};

fn vehicle() -> Vehicle {
    Vehicle {
        model: DriveModel::Rapier,
        substeps: 10,
        ..Vehicle::default()
    }
}

fn quiet(mut t: Terrain) -> Terrain {
    t.ground.roughness = [0.0, 0.0];
    t
}

#[test]
#[ignore]
fn explore() {
    let v = std::env::var("VEH").ok();
    let mut veh = vehicle();
    if let Some(s) = v {
        let f: Vec<f64> = s.split(',').map(|x| x.parse().unwrap()).collect();
        veh.loop_gain = f[0];
        veh.torque_limit = f[1];
        veh.rapier.wheelbase = f[2];
        veh.track_width = f[3];
        if f.len() > 4 {
            veh.rapier.wheel_radius = f[4];
        }
    }
    if let Ok(n) = std::env::var("SUB") {
        veh.substeps = n.parse().unwrap();
    }
    if std::env::var("SKID").is_ok() {
        veh.model = DriveModel::SkidSteer;
        veh.substeps = 20;
    }
    for (name, mu) in [("0.8", 0.8), ("0.5", 0.5), ("0.2", 0.2)] {
        let mut t = quiet(Terrain::test());
        if veh.model == DriveModel::SkidSteer {
            t = quiet(match name {
                "0.9" => Terrain::test(),
                "0.6" => Terrain::training(),
                _ => Terrain::snow(),
            });
        } else {
            t.ground.traction = mu;
        }
        for &(v, w) in &[(1.0, 0.0), (1.2, 0.3), (1.2, 0.6), (1.2, 1.0), (0.3, 1.0)] {
            let mut p = Plant::new(
                veh,
                t.clone(),
                State::default(),
                MeasurementNoise::none(),
                0,
            );
            let start = std::time::Instant::now();
            let mut tr = vec![];
            for k in 0..200 {
                let s = p.step(Twist { v, omega: w }, 0.1);
                if k < 20 && k % 4 == 0 {
                    tr.push(format!("{:.2}", s.twist.v));
                }
            }
            let s = p.state();
            println!("mu {name} cmd ({v},{w}): v {:.3} w {:.3} tracks {:.3?} z? {:.3?}  rise {}  {:.0} us/sample", s.twist.v, s.twist.omega, p.tracks(), (s.pose.x, s.pose.y), tr.join(" "), start.elapsed().as_secs_f64()*1e6/200.0);
        }
    }
}

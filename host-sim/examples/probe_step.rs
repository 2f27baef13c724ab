use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, Controller, ControllerConfig};
use infeat::dynamics::{ChannelLinear, Unicycle};
use infeat::input_feature::{FeatureModel, IdentityFeature};
use infeat::model_selection::SelectorConfig;
use infeat::path::Path;
use infeat::smpc::SmpcConfig;
use infeat::{Interval, Pose, State, Twist};
use nalgebra::{SMatrix, SVector};
fn km(w: [f64; 2]) -> RecursiveBlr<f64, 2> {
    RecursiveBlr::new(
        NigPrior {
            mean: SVector::from(w),
            covariance: SMatrix::identity() * 1e-2,
            a: 10.0,
            b: 1e-2,
        },
        Forgetting {
            weights: 0.99,
            noise: 0.995,
        },
    )
    .unwrap()
}
fn main() {
    let pts: Vec<[f64; 2]> = (0..=250)
        .map(|i| {
            let x = 200.0 * i as f64 / 250.0;
            [x, 2.0 * (x / 5.0).sin()]
        })
        .collect();
    let path = Path::<f64, 256>::new(&pts).unwrap();
    let cfg = ControllerConfig {
        smpc: SmpcConfig::default(),
        command_limits: [
            Interval { lo: -0.5, hi: 2.0 },
            Interval { lo: -1.2, hi: 1.2 },
        ],
        selection: SelectorConfig::default(),
        measurement_std: [0.01, 0.01, 0.005, 0.01, 0.01],
        stop_rate: [1.0, 2.0],
    };
    let cand = || CandidateModel {
        features: [
            FeatureModel::Identity(IdentityFeature),
            FeatureModel::Identity(IdentityFeature),
        ],
        online: [km([2.0, -2.0]), km([3.0, -3.0])],
        adapt: true,
    };
    let mut c = Box::new(
        Controller::<f64, 2, 20, 30, 60, 90, 256>::new(cfg, [cand(), cand()], path).unwrap(),
    );
    let m = Unicycle {
        dt: 0.1,
        channels: [ChannelLinear::new(2.0, -2.0), ChannelLinear::new(3.0, -3.0)],
    };
    let mut s = State {
        pose: Pose {
            x: 0.0,
            y: 0.5,
            theta: 0.0,
        },
        twist: Twist::default(),
    };
    let mut times = Vec::new();
    let mut iters = Vec::new();
    for _ in 0..std::env::var("STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1500)
    {
        let t = std::time::Instant::now();
        let r = c.step(&s);
        let us = t.elapsed().as_secs_f64() * 1e6;
        times.push(us);
        if us > 1000.0 {
            eprintln!(
                "slow step {} us={us:.0} mode={:?} info={:?} s={:.2}",
                times.len(),
                r.mode,
                r.smpc,
                r.progress
            );
        }
        if let Some(i) = r.smpc {
            iters.push(i.qp_iterations);
        }
        if r.mode == infeat::controller::StepMode::Finished {
            break;
        }
        s = m.step(&s, [r.command.v, r.command.omega]);
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = times.len();
    eprintln!(
        "steps {n} p50 {:.1} p99 {:.1} max {:.1} us; qp iters mean {:.2}",
        times[n / 2],
        times[n * 99 / 100],
        times[n - 1],
        iters.iter().sum::<u32>() as f64 / iters.len() as f64
    );
}

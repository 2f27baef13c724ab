//! Adaptation must never hurt: with the online model exactly right at the
//! start, noisy visual-odometry measurements (outliers and dropouts
//! included) and a sample of command latency, the adapting model's
//! one-step prediction error is never much worse than the frozen model's.
//!
//! The plant is the premise drive made linear (a `tanh` far below its
//! bend, no dead band, Coulomb friction or coupling), so that the identity
//! pair with weights `[k A/s, −(k A/s + b)]` is the true model to within
//! 1e-5. The controller (the simulator's, told the latency) drives the test
//! course with that model adapting; every transition is then predicted by
//! the frozen true model and by the model as adapted up to the sample
//! before (out of sample), from the command that acted over it.

use infeat::blr::{NigPrior, RecursiveBlr};
use infeat::controller::CandidateModel;
use infeat::{Channel, Interval};
use infeat_sim::learning::model_set::online_forgetting;
use infeat_sim::running::closed_loop::{run, RunConfig, StepRecord};
use infeat_sim::running::metrics::analyse;
use infeat_sim::world::course::test_course;
use infeat_sim::world::dataset::{channel_limits, DEFAULT_COMMAND_LIMITS};
use infeat_sim::world::plant::{ChannelDynamics, MeasurementNoise, Terrain, Vehicle};
use infeat_tests::fixtures::identity_pair;
use nalgebra::{Matrix2, Vector2};

/// `ξ' = g·(u − ξ) − b·ξ + η` per channel: `gain` 1, `A/s = g`.
fn linear(g: f64, drag: f64) -> ChannelDynamics {
    ChannelDynamics {
        gain: 1.0,
        saturation: 100.0 * g,
        error_scale: 100.0,
        deadband: 1e-6,
        gain_droop: 0.0,
        coulomb: 0.0,
        coulomb_smoothing: 0.05,
        coupling: 0.0,
        drag,
        noise_std: 0.05,
    }
}

const GAINS: [(f64, f64); 2] = [(2.0, 0.2), (3.0, 0.3)];

fn truth(c: usize) -> Vector2<f64> {
    let (g, b) = GAINS[c];
    Vector2::new(g, -(g + b))
}

fn candidate(adapt: bool) -> CandidateModel<f64> {
    let online = [0, 1].map(|c| {
        let prior = NigPrior {
            mean: truth(c),
            covariance: Matrix2::identity() * 0.01,
            a: 50.0,
            b: 50.0 * 0.1,
        };
        RecursiveBlr::new(prior, online_forgetting()).expect("model")
    });
    identity_pair(online, adapt)
}

/// Squared one-step errors `(frozen, adapted)` of channel `c` over the
/// records, each transition `k → k+1` predicted from the command sent at
/// `k − 1` (one sample of latency); transitions touching a lost
/// measurement are skipped.
fn errors(records: &[StepRecord], c: usize, dt: f64) -> Vec<(f64, f64)> {
    let ch = Channel::ALL[c];
    let mut out = Vec::new();
    for k in 1..records.len().saturating_sub(1) {
        let (a, b) = (&records[k], &records[k + 1]);
        let (xa, xb) = (a.measured.twist.get(ch), b.measured.twist.get(ch));
        let u = records[k - 1].report.command.get_channel(c);
        let w = records[k - 1].online[c];
        if !(xa.is_finite() && xb.is_finite() && w[0].is_finite()) {
            continue;
        }
        let y = (xb - xa) / dt;
        let phi = Vector2::new(u, xa);
        let frozen = y - truth(c).dot(&phi);
        let adapted = y - Vector2::new(w[0], w[1]).dot(&phi);
        out.push((frozen * frozen, adapted * adapted));
    }
    out
}

trait CommandChannel {
    fn get_channel(&self, c: usize) -> f64;
}

impl CommandChannel for infeat::controller::Command<f64> {
    fn get_channel(&self, c: usize) -> f64 {
        if c == 0 {
            self.v
        } else {
            self.omega
        }
    }
}

/// Bounds: over a whole lap the adapted model's RMS one-step error is at
/// most 2 % above the frozen true model's, and over every 20 s window at
/// most 5 % above, in both channels, for each of three plant seeds.
/// Measured when chosen (`cargo test -p infeat-tests --test end_to_end
/// adaptation -- --nocapture`): whole laps −0.16 % to −0.04 %, the worst
/// window +0.05 %. The bounds
/// catch noise-chasing: with forgetting λ_w = 0.9 (a memory of 10 samples)
/// instead of the simulator's 0.995, seed 2's speed channel has a window
/// 13.6 % worse.
#[test]
fn adapting_a_right_model_never_makes_its_predictions_much_worse() {
    let terrain = Terrain {
        name: "linear".into(),
        speed: linear(GAINS[0].0, GAINS[0].1),
        turn_rate: linear(GAINS[1].0, GAINS[1].1),
        ..Terrain::test()
    };
    let l = DEFAULT_COMMAND_LIMITS;
    let limits: [Interval<f64>; 2] = [
        channel_limits(&l, Channel::Speed).expect("speed"),
        channel_limits(&l, Channel::TurnRate).expect("turn rate"),
    ];
    let dt = 0.1;
    for seed in [1, 2, 3] {
        let cfg = RunConfig {
            vehicle: Vehicle {
                latency_samples: 1,
                ..Vehicle::premise()
            },
            terrain: terrain.clone(),
            terrain_changes: Vec::new(),
            noise: MeasurementNoise::default(),
            course: test_course(),
            max_steps: 1200,
            seed,
            weights: infeat::smpc::SmpcConfig::default().weights,
            told_latency: None,
            switch_handover: Default::default(),
            feature_bounds: Default::default(),
            speed_profile: None,
        };
        let (records, _) = run::<f64, 1>(&[candidate(true)], limits, &cfg).expect("runs");
        let summary = analyse(
            "BLR",
            &records,
            &cfg.course,
            &infeat::smpc::SmpcConfig::default(),
        )
        .expect("scored")
        .summary;
        assert!(summary.completed, "seed {seed}: {summary:?}");
        for c in 0..2 {
            let e = errors(&records, c, dt);
            assert!(e.len() > 500, "seed {seed}: {} transitions", e.len());
            let rms = |f: &dyn Fn(&(f64, f64)) -> f64, part: &[(f64, f64)]| {
                (part.iter().map(f).sum::<f64>() / part.len() as f64).sqrt()
            };
            let (frozen, adapted) = (rms(&|x| x.0, &e), rms(&|x| x.1, &e));
            let worst_window = e
                .chunks(200)
                .filter(|w| w.len() >= 100)
                .map(|w| rms(&|x| x.1, w) / rms(&|x| x.0, w))
                .fold(0.0, f64::max);
            eprintln!(
                "seed {seed} channel {c}: one-step RMS frozen {frozen:.4}, adapted {adapted:.4} ({:+.2} %), worst 20 s window {:+.2} %",
                100.0 * (adapted / frozen - 1.0),
                100.0 * (worst_window - 1.0)
            );
            assert!(
                adapted <= 1.02 * frozen,
                "seed {seed} channel {c}: {adapted} against {frozen}"
            );
            assert!(
                worst_window <= 1.05,
                "seed {seed} channel {c}: a window {worst_window}× worse"
            );
        }
    }
}

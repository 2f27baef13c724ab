//! The hand-written trainer ([`infeat_sim::learning::training`]) against a reference
//! implementation: the same network trained on the same data by candle
//! (`candle-nn` 0.9 on the CPU) reaches the same validation loss within
//! 5 %.
//!
//! **Pinned.** candle's side is a pinned result,
//! `trainer_reference/candle.json`, made by its own command (candle is a
//! large build the test gate does not pay for):
//!
//! ```text
//! cargo run -p infeat-tests --features candle-reference --example trainer_reference
//! ```
//!
//! The test re-runs the hand-written trainer and compares it with the pinned
//! losses. It fails, naming the command above, once the pinned result could
//! be stale: when a source it was made from has changed (the trainer, its
//! configuration, the network, the recipe: `common::SOURCES`, each file's
//! SHA-256 in the pinned file), when the data differ from the pinned data's
//! fingerprint, when `Cargo.lock` holds another candle, or when the
//! hand-written trainer no longer reaches the losses it reached when the
//! result was made.
//!
//! **Data.** As the simulator makes them (`GenerateConfig::on_plant`,
//! [`Log::with_latency`](infeat_sim::world::dataset::Log::with_latency), as
//! `demo::train_on_plant` does): 10 000 samples of random excitation on the
//! training terrain with the default vehicle (skid-steer, one sample of
//! command latency, the commands aligned back to the transitions they acted
//! over), but the quiet estimator (`MeasurementNoise::quiet`) instead of
//! the default visual odometry, as in `sim_training.rs`: the visual
//! odometry's finite-difference targets carry about 0.3 m/s² of noise, so
//! any reasonable fit lands on the same noise floor and the comparison
//! would say little (measured with this test on the default sensing:
//! hand-written 0.2223 m/s², candle 0.2203, the training mean 0.3612). The speed channel's forward model, inputs
//! `(v, ω, u)`, target the measured acceleration; a seeded random 20 % of the
//! samples is the validation split, the rest the training split, the same
//! for both trainers.
//!
//! **Recipe**, the same on both sides: 3 → 20 → 20 → 20 → 1 with ReLU; the
//! inputs and the target standardised by the training split's means and
//! (population) standard deviations; L1 loss, mean over the batch; Adam
//! with β = (0.9, 0.999), ε = 1e-8 (candle: `AdamW` with weight decay 0,
//! which is Adam); the demo's settings (`jobs::train_config`): batches of
//! 32, a fresh shuffle every epoch, 60 epochs, the step size set before
//! every step on the same cosine from 3e-3 to 3e-5; after every epoch the
//! validation loss (mean absolute error in m/s² on the validation split)
//! and the lowest one kept. The monotonicity penalty is off in both
//! (`monotone_weight` 0): in candle it would need the gradient of a
//! gradient (the slope `∂f/∂u` differentiated by the parameters), which is
//! a different comparison; its gradient is checked against finite
//! differences in `training.rs` instead.
//!
//! **Initialisation.** Each side its own: the hand-written trainer its
//! He-uniform weights with zero biases, candle the scheme of
//! `candle_nn::linear` (Kaiming-normal weights, biases uniform in
//! `±1/√fan_in`), drawn from this test's seeded generator because candle's
//! CPU generator cannot be seeded. That is the honest comparison (same
//! architecture and data, independent implementations), and measuring
//! showed it is not too seed-dependent: over four seeds each, the
//! hand-written trainer reached 0.0730–0.0738 m/s², candle 0.0714–0.0731;
//! started from the hand-written trainer's initial parameters candle
//! reached 0.0729–0.0740, so the ≈ 2 % that candle is ahead comes from
//! its initialisation, not from the training.
//!
//! Deterministic: fixed seeds, and candle's small CPU matrix products run
//! in a fixed order (two runs give the same losses to the last digit).

mod common;

use infeat_sim::learning::training::{train_network, TrainedNetwork};

use common::{Outcome, Pinned};

/// The two validation losses may differ by this factor at most.
const AGREEMENT: f64 = 1.05;

/// Both must be at most this share of the training-mean predictor's loss.
const FAR_BELOW_TRIVIAL: f64 = 0.5;

/// The hand-written trainer is deterministic: it must reach the pinned
/// losses but for the last bits the pinned file's decimal text may round.
const SAME_AS_PINNED: f64 = 1e-12;

fn pinned() -> Pinned {
    let path = common::root().join(common::PINNED);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; make it with `{}`", path.display(), common::REMAKE));
    serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; re-make it with `{}`",
            path.display(),
            common::REMAKE
        )
    })
}

/// The pinned result is the one these sources and data would give: no
/// source it was made from has changed since, nor the data, nor candle.
#[test]
fn the_pinned_reference_is_not_stale() {
    let pinned = pinned();
    let remake = common::REMAKE;
    let now = common::source_hashes();
    for file in &now {
        match pinned.sources.iter().find(|p| p.path == file.path) {
            Some(p) => assert_eq!(
                p.sha256, file.sha256,
                "{} has changed since the trainer reference was made: re-make it with `{remake}` and commit {}",
                file.path,
                common::PINNED
            ),
            None => panic!(
                "{} is new since the trainer reference was made: re-make it with `{remake}`",
                file.path
            ),
        }
    }
    for p in &pinned.sources {
        assert!(
            now.iter().any(|f| f.path == p.path),
            "{} is gone since the trainer reference was made: re-make it with `{remake}`",
            p.path
        );
    }
    assert_eq!(
        pinned.candle,
        common::candle_version(),
        "Cargo.lock holds another candle-core than the trainer reference was made with: re-make it with `{remake}`"
    );
    let (train, validation) = common::dataset();
    assert_eq!(
        pinned.data_sha256,
        common::data_sha256(&train, &validation),
        "the data differ from those the trainer reference was made from: re-make it with `{remake}`"
    );
    assert_eq!(
        pinned.seeds.iter().map(|s| s.seed).collect::<Vec<_>>(),
        common::SEEDS,
        "the pinned seeds are not the test's: re-make it with `{remake}`"
    );
}

/// The hand-written trainer on `seed`, with the checks that need no
/// reference: the training split's standardisation, and a reported loss
/// that is the kept network's.
fn hand_written(seed: u64, train: &[common::Pair], validation: &[common::Pair]) -> TrainedNetwork {
    let config = common::config(seed);
    assert_eq!((config.epochs, config.batch_size), (60, 32));
    let hand = train_network(train, validation, &config).expect("hand-written trainer");
    let s = hand.network.scaling();
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    for k in 0..3 {
        let (mean, std) = common::mean_std(&train.iter().map(|p| p.0[k]).collect::<Vec<_>>());
        assert!(same(s.in_mean()[k], mean) && same(s.in_std()[k], std));
    }
    let (out_mean, out_std) = common::mean_std(&train.iter().map(|p| p.1).collect::<Vec<_>>());
    assert!(same(s.out_mean(), out_mean) && same(s.out_std(), out_std));
    let loss = common::mae(validation, |_, x| hand.network.predict(x));
    assert!((loss - hand.validation_loss).abs() <= 1e-12 * loss);
    hand
}

/// On every seed the hand-written trainer is within 5 % of candle from
/// its own initialisation and of candle from the hand-written trainer's
/// initial parameters, and both are far below the training mean.
#[test]
fn hand_written_trainer_matches_candle_on_every_seed() {
    let pinned = pinned();
    let (train, validation) = common::dataset();
    assert!(train.len() > 7000 && validation.len() > 1800);
    let trivial = common::trivial_loss(&train, &validation);
    assert!((trivial - pinned.trivial_loss).abs() <= SAME_AS_PINNED * trivial);
    for seed in common::SEEDS {
        let reference = pinned
            .seeds
            .iter()
            .find(|s| s.seed == seed)
            .unwrap_or_else(|| panic!("no pinned seed {seed}: re-make with `{}`", common::REMAKE));
        let hand = hand_written(seed, &train, &validation);
        eprintln!(
            "seed {seed}: validation MAE (m/s²) hand-written {:.5} (epoch {}), pinned candle {:.5} (epoch {}), candle from the hand-written initialisation {:.5}; training mean {trivial:.5}",
            hand.validation_loss,
            hand.best_epoch,
            reference.candle.validation_loss,
            reference.candle.best_epoch,
            reference.candle_from_same_start.validation_loss,
        );
        let pinned_hand = reference.hand_written;
        assert!(
            (hand.validation_loss - pinned_hand.validation_loss).abs()
                <= SAME_AS_PINNED * pinned_hand.validation_loss
                && hand.best_epoch == pinned_hand.best_epoch,
            "seed {seed}: the hand-written trainer reaches {} (epoch {}), {} (epoch {}) when the reference was made: \
             its behaviour has changed, re-make the reference with `{}`",
            hand.validation_loss,
            hand.best_epoch,
            pinned_hand.validation_loss,
            pinned_hand.best_epoch,
            common::REMAKE
        );
        for (
            what,
            Outcome {
                validation_loss: reference,
                ..
            },
        ) in [
            ("candle", reference.candle),
            (
                "candle from the same initialisation",
                reference.candle_from_same_start,
            ),
        ] {
            let ratio = hand.validation_loss / reference;
            assert!(
                (1.0 / AGREEMENT..=AGREEMENT).contains(&ratio),
                "seed {seed}: hand-written {} against {what} {reference}: ratio {ratio}",
                hand.validation_loss
            );
            assert!(
                reference <= FAR_BELOW_TRIVIAL * trivial,
                "seed {seed}: {what}: validation loss {reference} not well below the training mean's {trivial}"
            );
        }
        assert!(
            hand.validation_loss <= FAR_BELOW_TRIVIAL * trivial,
            "seed {seed}: hand-written: validation loss {} not well below the training mean's {trivial}",
            hand.validation_loss
        );
    }
}

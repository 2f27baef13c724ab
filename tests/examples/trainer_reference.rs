//! Re-makes the trainer-reference test's pinned result: the network the
//! hand-written trainer fits, trained on the same data by candle
//! (`candle-nn` on the CPU), on every seed, from candle's own
//! initialisation and from the hand-written trainer's initial parameters.
//!
//! ```text
//! cargo run -p infeat-tests --features candle-reference --example trainer_reference
//! ```
//!
//! It writes `tests/tests/end_to_end/trainer_reference/candle.json` with
//! the hashes of the sources and the data it was made from; the test
//! checks the hand-written trainer against it and fails once those have
//! changed. candle is only built for this command (the feature), so the
//! test gate does not pay for it. The recipe, the same on both sides, is
//! in the test's module docs.

use std::process::ExitCode;
use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use candle_nn::{AdamW, Linear, Module, Optimizer, ParamsAdamW};
use infeat_sim::learning::training::{train_network, TrainConfig};
use infeat_tests::Rng;

#[path = "../tests/end_to_end/trainer_reference/common.rs"]
mod common;

use common::{Outcome, Pair, Pinned, SeedResult};

/// `(fan_in, fan_out)` of the four layers.
const LAYERS: [(usize, usize); 4] = [(3, 20), (20, 20), (20, 20), (20, 1)];

/// The reference trainer: candle-nn with the recipe of the test's module
/// docs, from `initial` (parameters in the core's order, PyTorch's
/// `nn.Linear` layout) or else from `candle_nn::linear`'s initialisation
/// drawn from `seed`, which also orders the batches.
fn train_with_candle(
    train: &[Pair],
    validation: &[Pair],
    config: &TrainConfig,
    seed: u64,
    initial: Option<&[f64]>,
) -> candle_core::Result<Outcome> {
    let dev = Device::Cpu;
    let mut rng = Rng::new(seed);
    let stats: [(f64, f64); 3] = std::array::from_fn(|k| {
        common::mean_std(&train.iter().map(|p| p.0[k]).collect::<Vec<_>>())
    });
    let (out_mean, out_std) = common::mean_std(&train.iter().map(|p| p.1).collect::<Vec<_>>());
    let inputs = |pairs: &[Pair]| {
        let z: Vec<f64> = pairs
            .iter()
            .flat_map(|p| std::array::from_fn::<f64, 3, _>(|k| (p.0[k] - stats[k].0) / stats[k].1))
            .collect();
        Tensor::from_vec(z, (pairs.len(), 3), &dev)
    };
    let train_x = inputs(train)?;
    let train_t = Tensor::from_vec(
        train
            .iter()
            .map(|p| (p.1 - out_mean) / out_std)
            .collect::<Vec<_>>(),
        (train.len(), 1),
        &dev,
    )?;
    let val_x = inputs(validation)?;

    let mut vars = Vec::new();
    let mut layers = Vec::new();
    let mut offset = 0;
    for (fan_in, fan_out) in LAYERS {
        let (w, b): (Vec<f64>, Vec<f64>) = match initial {
            Some(p) => {
                let (w, rest) = p
                    .get(offset..)
                    .unwrap_or_default()
                    .split_at_checked(fan_in * fan_out)
                    .expect("enough parameters");
                let b = rest.get(..fan_out).expect("enough parameters");
                (w.to_vec(), b.to_vec())
            }
            None => {
                // candle_nn::linear's initialisation, from the seeded generator.
                let std = (2.0 / fan_in as f64).sqrt();
                let bound = 1.0 / (fan_in as f64).sqrt();
                let w = (0..fan_in * fan_out).map(|_| std * rng.normal()).collect();
                let b = (0..fan_out).map(|_| rng.range(-bound, bound)).collect();
                (w, b)
            }
        };
        offset += fan_in * fan_out + fan_out;
        let w = Var::from_tensor(&Tensor::from_vec(w, (fan_out, fan_in), &dev)?)?;
        let b = Var::from_tensor(&Tensor::from_vec(b, fan_out, &dev)?)?;
        layers.push(Linear::new(
            w.as_tensor().clone(),
            Some(b.as_tensor().clone()),
        ));
        vars.extend([w, b]);
    }
    let forward = |x: &Tensor| -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for (k, layer) in layers.iter().enumerate() {
            h = layer.forward(&h)?;
            if k + 1 < layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    };
    let mut adam = AdamW::new(
        vars,
        ParamsAdamW {
            lr: config.learning_rate,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        },
    )?;

    let n = train.len();
    let batch = config.batch_size.min(n);
    let total_steps = (n.div_ceil(batch) * config.epochs) as f64;
    let mut order: Vec<u32> = (0..n).map(|i| i as u32).collect();
    let mut step = 0usize;
    let mut best = Outcome {
        validation_loss: f64::INFINITY,
        best_epoch: 0,
    };
    for epoch in 1..=config.epochs {
        common::shuffle(&mut rng, &mut order);
        for chunk in order.chunks(batch) {
            let index = Tensor::new(chunk, &dev)?;
            let x = train_x.index_select(&index, 0)?;
            let t = train_t.index_select(&index, 0)?;
            let loss = (forward(&x)? - t)?.abs()?.mean_all()?;
            let progress = step as f64 / total_steps;
            adam.set_learning_rate(
                config.final_learning_rate
                    + 0.5
                        * (config.learning_rate - config.final_learning_rate)
                        * (1.0 + (std::f64::consts::PI * progress).cos()),
            );
            adam.backward_step(&loss)?;
            step += 1;
        }
        let out = forward(&val_x)?.flatten_all()?.to_vec1::<f64>()?;
        let loss = common::mae(validation, |i, _| {
            out_mean + out_std * out.get(i).copied().unwrap_or(f64::NAN)
        });
        if loss < best.validation_loss {
            best = Outcome {
                validation_loss: loss,
                best_epoch: epoch,
            };
        }
    }
    Ok(best)
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("trainer_reference: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let (train, validation) = common::dataset();
    let trivial = common::trivial_loss(&train, &validation);
    eprintln!(
        "{} training / {} validation pairs; the training mean's validation MAE {trivial:.5} m/s²",
        train.len(),
        validation.len()
    );
    let mut seeds = Vec::new();
    for seed in common::SEEDS {
        let config = common::config(seed);
        let started = Instant::now();
        let hand = train_network(&train, &validation, &config)?;
        let hand_time = started.elapsed();
        let started = Instant::now();
        let candle = train_with_candle(&train, &validation, &config, seed, None)?;
        let candle_time = started.elapsed();
        let same = train_with_candle(
            &train,
            &validation,
            &config,
            seed,
            Some(hand.initial.params()),
        )?;
        eprintln!(
            "seed {seed}: validation MAE (m/s²) hand-written {:.5} (epoch {}, {hand_time:.2?}), candle {:.5} (epoch {}, {candle_time:.2?}), candle from the hand-written initialisation {:.5} (epoch {})",
            hand.validation_loss,
            hand.best_epoch,
            candle.validation_loss,
            candle.best_epoch,
            same.validation_loss,
            same.best_epoch,
        );
        seeds.push(SeedResult {
            seed,
            hand_written: Outcome {
                validation_loss: hand.validation_loss,
                best_epoch: hand.best_epoch,
            },
            candle,
            candle_from_same_start: same,
        });
    }
    let pinned = Pinned {
        remake: common::REMAKE.to_string(),
        candle: common::candle_version(),
        sources: common::source_hashes(),
        data_sha256: common::data_sha256(&train, &validation),
        trivial_loss: trivial,
        seeds,
    };
    let path = common::root().join(common::PINNED);
    std::fs::write(&path, serde_json::to_string_pretty(&pinned)? + "\n")?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

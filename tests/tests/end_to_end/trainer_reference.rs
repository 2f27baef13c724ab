//! The hand-written trainer ([`infeat_sim::learning::training`]) against a reference
//! implementation: the same network trained on the same data by candle
//! (`candle-nn` 0.9 on the CPU) reaches the same validation loss within
//! 5 %.
//!
//! **Data.** As the simulator makes them ([`GenerateConfig::on_plant`],
//! [`Log::with_latency`](infeat_sim::world::dataset::Log::with_latency), as
//! `demo::train_on_plant` does): 10 000 samples of random excitation on the
//! training terrain with the default vehicle (skid-steer, one sample of
//! command latency, the commands aligned back to the transitions they acted
//! over), but the quiet estimator ([`MeasurementNoise::quiet`]) instead of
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
//! which is Adam); the demo's settings ([`jobs::train_config`]): batches of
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

use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use candle_nn::{AdamW, Linear, Module, Optimizer, ParamsAdamW};
use infeat::Channel;
use infeat_sim::learning::jobs;
use infeat_sim::learning::training::{train_network, TrainConfig};
use infeat_sim::world::dataset::{generate, ChannelData, GenerateConfig};
use infeat_sim::world::plant::{MeasurementNoise, PlantConfig};
use infeat_tests::Rng;

/// One `(input, target)` pair in SI units.
type Pair = ([f64; 3], f64);

/// Samples generated on the plant (the log has about as many transitions).
const SAMPLES: usize = 10_000;

/// The two validation losses may differ by this factor at most.
const AGREEMENT: f64 = 1.05;

/// Both must be at most this share of the training-mean predictor's loss.
const FAR_BELOW_TRIVIAL: f64 = 0.5;

/// Fisher–Yates with the suite's seeded generator, for the split and
/// candle's batch order.
fn shuffle<T>(rng: &mut Rng, v: &mut [T]) {
    for i in (1..v.len()).rev() {
        let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
        v.swap(i, j);
    }
}

/// The speed channel's forward-model pairs, split into training and
/// validation (see the module docs).
fn dataset() -> (Vec<Pair>, Vec<Pair>) {
    let plant = PlantConfig {
        sensing: MeasurementNoise::quiet(),
        ..PlantConfig::default()
    };
    let gen = GenerateConfig::on_plant(&plant, SAMPLES, 1);
    let log = generate(&plant.terrains.training, &gen)
        .expect("generates")
        .with_latency(plant.vehicle.latency_samples)
        .expect("aligns to the latency");
    let data = ChannelData::from_log(&log, Channel::Speed);
    let mut pairs: Vec<Pair> = data.samples.iter().map(|s| (s.inputs(), s.rate)).collect();
    shuffle(&mut Rng::new(7), &mut pairs);
    let train = pairs.split_off(pairs.len() / 5);
    (train, pairs)
}

/// Mean and population standard deviation.
fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Mean absolute error of `predict` on `pairs`.
fn mae(pairs: &[Pair], predict: impl Fn(usize, &[f64; 3]) -> f64) -> f64 {
    let sum: f64 = pairs
        .iter()
        .enumerate()
        .map(|(i, (x, y))| (predict(i, x) - y).abs())
        .sum();
    sum / pairs.len() as f64
}

/// `(fan_in, fan_out)` of the four layers.
const LAYERS: [(usize, usize); 4] = [(3, 20), (20, 20), (20, 20), (20, 1)];

/// What the candle trainer reports.
#[derive(Debug)]
struct CandleResult {
    /// The lowest validation loss (mean absolute error, m/s²).
    validation_loss: f64,
    /// Its epoch, from 1.
    best_epoch: usize,
    /// The standardisation used: input means and deviations, target mean
    /// and deviation.
    scaling: ([f64; 3], [f64; 3], f64, f64),
}

/// The reference trainer: candle-nn with the recipe of the module docs,
/// from `initial` (parameters in the core's order, PyTorch's `nn.Linear`
/// layout) or else from `candle_nn::linear`'s initialisation drawn from
/// `seed`, which also orders the batches.
fn train_with_candle(
    train: &[Pair],
    validation: &[Pair],
    config: &TrainConfig,
    seed: u64,
    initial: Option<&[f64]>,
) -> candle_core::Result<CandleResult> {
    let dev = Device::Cpu;
    let mut rng = Rng::new(seed);
    let stats: [(f64, f64); 3] =
        std::array::from_fn(|k| mean_std(&train.iter().map(|p| p.0[k]).collect::<Vec<_>>()));
    let (out_mean, out_std) = mean_std(&train.iter().map(|p| p.1).collect::<Vec<_>>());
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
    let mut best = (f64::INFINITY, 0);
    for epoch in 1..=config.epochs {
        shuffle(&mut rng, &mut order);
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
        let loss = mae(validation, |i, _| {
            out_mean + out_std * out.get(i).copied().unwrap_or(f64::NAN)
        });
        if loss < best.0 {
            best = (loss, epoch);
        }
    }
    Ok(CandleResult {
        validation_loss: best.0,
        best_epoch: best.1,
        scaling: (stats.map(|s| s.0), stats.map(|s| s.1), out_mean, out_std),
    })
}

#[test]
fn hand_written_trainer_matches_candle() {
    let (train, validation) = dataset();
    assert!(train.len() > 7000 && validation.len() > 1800);
    let config = TrainConfig {
        monotone_weight: 0.0,
        ..jobs::train_config(None, 1)
    };
    assert_eq!((config.epochs, config.batch_size), (60, 32));

    let started = Instant::now();
    let hand = train_network(&train, &validation, &config).expect("hand-written trainer");
    let hand_time = started.elapsed();
    let started = Instant::now();
    let candle = train_with_candle(&train, &validation, &config, 1, None).expect("candle trainer");
    let candle_time = started.elapsed();

    // The same standardisation on both sides.
    let s = hand.network.scaling();
    let (in_mean, in_std, out_mean, out_std) = candle.scaling;
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    assert!((0..3).all(|k| same(s.in_mean()[k], in_mean[k]) && same(s.in_std()[k], in_std[k])));
    assert!(same(s.out_mean(), out_mean) && same(s.out_std(), out_std));
    // The reported loss is the kept network's, on the validation split.
    let hand_loss = mae(&validation, |_, x| hand.network.predict(x));
    assert!((hand_loss - hand.validation_loss).abs() <= 1e-12 * hand_loss);

    let train_mean = mean_std(&train.iter().map(|p| p.1).collect::<Vec<_>>()).0;
    let trivial = mae(&validation, |_, _| train_mean);
    let ratio = hand.validation_loss / candle.validation_loss;
    eprintln!(
        "{} training / {} validation pairs; validation MAE (m/s²): hand-written {:.5} (epoch {}, {:.2?}), candle {:.5} (epoch {}, {:.2?}), ratio {ratio:.4}; training mean {trivial:.5}",
        train.len(),
        validation.len(),
        hand.validation_loss,
        hand.best_epoch,
        hand_time,
        candle.validation_loss,
        candle.best_epoch,
        candle_time,
    );
    assert!(
        (1.0 / AGREEMENT..=AGREEMENT).contains(&ratio),
        "validation losses differ by more than 5 %: hand-written {}, candle {}",
        hand.validation_loss,
        candle.validation_loss
    );
    for (who, loss) in [
        ("hand-written", hand.validation_loss),
        ("candle", candle.validation_loss),
    ] {
        assert!(
            loss <= FAR_BELOW_TRIVIAL * trivial,
            "{who}: validation loss {loss} not well below the training mean's {trivial}"
        );
    }
}

/// The agreement is no accident of one seed: on four seeds the
/// hand-written trainer is within 5 % of candle from its own
/// initialisation and of candle from the hand-written trainer's initial
/// parameters (about 25 s in the dev profile; `--nocapture` prints the
/// seed dependence quoted in the module docs).
#[test]
fn the_agreement_holds_on_every_seed() {
    let (train, validation) = dataset();
    for seed in 1..=4 {
        let config = TrainConfig {
            monotone_weight: 0.0,
            ..jobs::train_config(None, seed)
        };
        let hand = train_network(&train, &validation, &config).expect("hand-written trainer");
        let own = train_with_candle(&train, &validation, &config, seed, None).expect("candle");
        let same = train_with_candle(
            &train,
            &validation,
            &config,
            seed,
            Some(hand.initial.params()),
        )
        .expect("candle");
        eprintln!(
            "seed {seed}: hand-written {:.5}, candle {:.5}, candle from the hand-written initialisation {:.5}",
            hand.validation_loss, own.validation_loss, same.validation_loss
        );
        for (what, reference) in [
            ("candle", own.validation_loss),
            ("candle from the same initialisation", same.validation_loss),
        ] {
            let ratio = hand.validation_loss / reference;
            assert!(
                (1.0 / AGREEMENT..=AGREEMENT).contains(&ratio),
                "seed {seed}: hand-written {} against {what} {reference}: ratio {ratio}",
                hand.validation_loss
            );
        }
    }
}

//! What the trainer-reference test and the command that re-makes its
//! pinned result share: the data both trainers see, the seeds and the
//! configuration, the pinned file's format, and the fingerprints that tie
//! the pinned result to the sources and the data it was made from.

use std::path::{Path, PathBuf};

use infeat::Channel;
use infeat_sim::learning::jobs;
use infeat_sim::learning::training::TrainConfig;
use infeat_sim::world::dataset::{generate, ChannelData, GenerateConfig};
use infeat_sim::world::plant::{MeasurementNoise, PlantConfig};
use infeat_tests::Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// One `(input, target)` pair in SI units.
pub type Pair = ([f64; 3], f64);

/// Samples generated on the plant (the log has about as many transitions).
pub const SAMPLES: usize = 10_000;

/// The seeds both trainers run (each seeds the initialisation and the
/// batch order).
pub const SEEDS: [u64; 4] = [1, 2, 3, 4];

/// The command that re-makes the pinned result, from the workspace root.
pub const REMAKE: &str =
    "cargo run -p infeat-tests --features candle-reference --example trainer_reference";

/// The pinned result, relative to the workspace root.
pub const PINNED: &str = "tests/tests/end_to_end/trainer_reference/candle.json";

/// The sources the pinned result was made from, relative to the workspace
/// root (a path ending in `/` is every file below it): the hand-written
/// trainer, its configuration, the network it fits, the reference recipe
/// and its generator. Any change to one of them fails the test until the
/// result is re-made. The data are covered by their own fingerprint
/// ([`data_sha256`]), so a change to the simulator that leaves them as
/// they are does not call for a re-make.
pub const SOURCES: &[&str] = &[
    "host-sim/src/learning/training/",
    "host-sim/src/learning/jobs.rs",
    "core/src/mlp.rs",
    "core/src/mlp/",
    "tests/src/lib.rs",
    "tests/tests/end_to_end/trainer_reference/common.rs",
    "tests/examples/trainer_reference.rs",
];

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// Fisher–Yates with the suite's seeded generator, for the split and
/// candle's batch order.
pub fn shuffle<T>(rng: &mut Rng, v: &mut [T]) {
    for i in (1..v.len()).rev() {
        let j = ((rng.uniform() * (i + 1) as f64) as usize).min(i);
        v.swap(i, j);
    }
}

/// The speed channel's forward-model pairs, split into training and
/// validation (the test's module docs say why these).
pub fn dataset() -> (Vec<Pair>, Vec<Pair>) {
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

/// The demo's training settings for `seed`, without the monotonicity
/// penalty (in candle it would need the gradient of a gradient).
pub fn config(seed: u64) -> TrainConfig {
    TrainConfig {
        monotone_weight: 0.0,
        ..jobs::train_config(None, seed)
    }
}

/// Mean and population standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Mean absolute error of `predict` on `pairs`.
pub fn mae(pairs: &[Pair], predict: impl Fn(usize, &[f64; 3]) -> f64) -> f64 {
    let sum: f64 = pairs
        .iter()
        .enumerate()
        .map(|(i, (x, y))| (predict(i, x) - y).abs())
        .sum();
    sum / pairs.len() as f64
}

/// The training-mean predictor's validation loss: the trivial baseline.
pub fn trivial_loss(train: &[Pair], validation: &[Pair]) -> f64 {
    let train_mean = mean_std(&train.iter().map(|p| p.1).collect::<Vec<_>>()).0;
    mae(validation, |_, _| train_mean)
}

/// SHA-256 of the pairs' bits (training split, then validation), in hex.
pub fn data_sha256(train: &[Pair], validation: &[Pair]) -> String {
    let mut h = Sha256::new();
    for (x, y) in train.iter().chain(validation) {
        for v in x.iter().chain([y]) {
            h.update(v.to_bits().to_le_bytes());
        }
    }
    hex(&h.finalize())
}

/// Every file of [`SOURCES`] with the SHA-256 of its text, sorted by
/// path. Line endings are hashed as `\n`, so a checkout that converts
/// them hashes alike.
pub fn source_hashes() -> Vec<SourceHash> {
    let root = root();
    let mut files = Vec::new();
    for entry in SOURCES {
        let path = root.join(entry);
        if entry.ends_with('/') {
            collect_files(&path, &mut files);
        } else {
            files.push(path);
        }
    }
    let mut hashes: Vec<SourceHash> = files
        .iter()
        .map(|file| {
            let text = std::fs::read_to_string(file)
                .unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
            SourceHash {
                path: file
                    .strip_prefix(&root)
                    .expect("below the root")
                    .to_string_lossy()
                    .replace('\\', "/"),
                sha256: hex(&Sha256::digest(text.replace("\r\n", "\n"))),
            }
        })
        .collect();
    hashes.sort_by(|a, b| a.path.cmp(&b.path));
    hashes
}

fn collect_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries =
        std::fs::read_dir(dir).unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            collect_files(&path, out);
        } else {
            out.push(path);
        }
    }
}

/// The version of `candle-core` in the workspace's `Cargo.lock`.
pub fn candle_version() -> String {
    let lock = std::fs::read_to_string(root().join("Cargo.lock")).expect("Cargo.lock");
    let mut lines = lock.lines();
    while let Some(line) = lines.next() {
        if line == "name = \"candle-core\"" {
            if let Some(v) = lines
                .next()
                .and_then(|l| l.strip_prefix("version = \""))
                .and_then(|l| l.strip_suffix('"'))
            {
                return v.to_string();
            }
        }
    }
    panic!("Cargo.lock has no candle-core")
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The pinned result: what the reference trainer reached on every seed,
/// and what it was made from.
#[derive(Debug, Serialize, Deserialize)]
pub struct Pinned {
    /// The command that made it ([`REMAKE`]).
    pub remake: String,
    /// The `candle-core` version it was made with.
    pub candle: String,
    /// The sources it was made from ([`source_hashes`]).
    pub sources: Vec<SourceHash>,
    /// The data it was made from ([`data_sha256`]).
    pub data_sha256: String,
    /// The training-mean predictor's validation loss (m/s²).
    pub trivial_loss: f64,
    /// One entry per seed of [`SEEDS`].
    pub seeds: Vec<SeedResult>,
}

/// A source file and its hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceHash {
    /// Relative to the workspace root, `/`-separated.
    pub path: String,
    /// SHA-256 of the text, in hex.
    pub sha256: String,
}

/// Both trainers on one seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SeedResult {
    /// The seed.
    pub seed: u64,
    /// The hand-written trainer when the result was made.
    pub hand_written: Outcome,
    /// candle from its own initialisation (`candle_nn::linear`'s scheme).
    pub candle: Outcome,
    /// candle from the hand-written trainer's initial parameters.
    pub candle_from_same_start: Outcome,
}

/// The lowest validation loss of a training run and its epoch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Mean absolute error on the validation split (m/s²).
    pub validation_loss: f64,
    /// The epoch it was reached in, from 1.
    pub best_epoch: usize,
}

//! The demo's first two stages: the data on the training terrain (and a
//! held-out log from another seed), and the four networks trained on it
//! or loaded from a model file, scored on the held-out log (Sec. IV-B).

use std::time::Instant;

use anyhow::Context;

use crate::learning::jobs::{
    file_accuracy, generate_with_progress, print_accuracy, train_config, train_with_progress,
};
use crate::learning::model_file::{ModelFile, ScalarKind};
use crate::learning::model_set::ModelSet;
use crate::learning::training::{EpochReport, ModelAccuracy};
use crate::world::dataset::{generate, GenerateConfig, Log};

use super::config::DemoConfig;

/// The demo's data: the training log and the held-out log, each with the
/// settings it was generated with.
#[derive(Debug, Clone)]
pub struct Data {
    /// How the training log was generated.
    pub gen: GenerateConfig,
    /// The training log, each transition with the command that acted over
    /// it (the drive's latency back).
    pub log: Log,
    /// How the held-out log was generated.
    pub held_out_cfg: GenerateConfig,
    /// The held-out log, on the same terrain.
    pub held_out: Log,
}

/// The demo's stage 1: the training data on the training terrain, and a
/// held-out log from another seed.
pub fn data_stage(config: &DemoConfig) -> anyhow::Result<Data> {
    let gen = GenerateConfig::on_plant(&config.plant, config.samples, config.seed);
    eprintln!(
        "demo: generating {} training samples on the training terrain (seed {})",
        gen.samples, gen.seed
    );
    let training_terrain = &config.plant.terrains.training;
    // The networks and the initial online models learn each transition
    // from the command that acted over it (the drive's latency back).
    let latency = config.plant.vehicle.latency_samples;
    let log = generate_with_progress("demo", training_terrain, &gen)?.with_latency(latency)?;
    let held_out_cfg = GenerateConfig {
        samples: (config.samples / 5).max(200),
        seed: config.seed.wrapping_add(1_000_003),
        ..gen.clone()
    };
    let held_out = generate(training_terrain, &held_out_cfg)?.with_latency(latency)?;
    Ok(Data {
        gen,
        log,
        held_out_cfg,
        held_out,
    })
}

/// The four networks and what the report says of them.
#[derive(Debug, Clone)]
pub struct Networks {
    /// The networks as the model file `models.ifm` holds them.
    pub file: ModelFile,
    /// The networks with their initial online models.
    pub models: ModelSet,
    /// Accuracy on the training's validation split (trained here only).
    pub validation: Option<ModelAccuracy>,
    /// Every epoch of the four networks (trained here only).
    pub history: Vec<EpochReport>,
    /// Where the networks came from, for the report.
    pub model_source: String,
    /// Wall time of the training or loading, s.
    pub train_s: f64,
    /// Accuracy on the held-out log.
    pub accuracy: ModelAccuracy,
}

/// The demo's stage 2: trains the four networks on `data`'s log (or loads
/// the model file `config.models`) and scores them on its held-out log.
pub fn networks_stage(config: &DemoConfig, data: &Data) -> anyhow::Result<Networks> {
    let Data {
        gen,
        log,
        held_out_cfg,
        held_out,
    } = data;
    let t_train = Instant::now();
    let tc = train_config(config.epochs, config.seed);
    let (file, models, validation, history, model_source) = match &config.models {
        Some(path) => {
            eprintln!("demo: loading the networks from {}", path.display());
            let file = ModelFile::load(path)
                .with_context(|| format!("loading the model file {}", path.display()))?;
            let models = ModelSet::from_model_file(&file)?;
            (
                file,
                models,
                None,
                Vec::new(),
                format!("loaded from `{}`", path.display()),
            )
        }
        None => {
            eprintln!(
                "demo: training the four networks ({} forward + {} inverse epochs per channel, batch {}, two threads)",
                tc.epochs, tc.inverse_epochs, tc.batch_size
            );
            let trained = train_with_progress("demo", log, &tc)?;
            // The initial online models are fitted to the training log
            // (Sec. V) and travel in the model file.
            let models = ModelSet::new(
                trained.clone(),
                log,
                gen.limits,
                crate::learning::model_set::online_forgetting(),
            )?;
            let file = ModelFile::from_models(&models, ScalarKind::F64)?;
            let history: Vec<EpochReport> = trained
                .speed
                .history
                .iter()
                .chain(&trained.turn_rate.history)
                .copied()
                .collect();
            let src = format!(
                "trained here: {} forward and {} inverse epochs per channel, batch {}, Adam {} → {}, 20 % validation split, seed {}",
                tc.epochs, tc.inverse_epochs, tc.batch_size, tc.learning_rate, tc.final_learning_rate, tc.seed
            );
            (file, models, Some(trained.accuracy()), history, src)
        }
    };
    let train_s = t_train.elapsed().as_secs_f64();
    let accuracy = file_accuracy(&file, held_out);
    if let Some(v) = &validation {
        print_accuracy("demo: accuracy on the validation split", v);
    }
    print_accuracy(
        &format!(
            "demo: accuracy on {} held-out samples (training terrain, seed {})",
            held_out.len().saturating_sub(1),
            held_out_cfg.seed
        ),
        &accuracy,
    );
    Ok(Networks {
        file,
        models,
        validation,
        history,
        model_source,
        train_s,
        accuracy,
    })
}

//! The demo's settings: what `infeat-sim demo`'s flags set.

use std::path::PathBuf;

use infeat::smpc::SmpcConfig;

use crate::world::dataset::GenerateConfig;
use crate::world::plant::PlantConfig;

/// Settings of the demo ([`super::run_stages`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DemoConfig {
    /// Output directory.
    pub out: PathBuf,
    /// Training samples (the paper's 25 042 by default).
    pub samples: usize,
    /// Seed of the data, the training and the closed-loop runs.
    pub seed: u64,
    /// Forward-model epochs (`None`:
    /// [`crate::learning::training::TrainConfig::default`]); the inverse
    /// models get the default's ratio of epochs, 10/3 as many.
    pub epochs: Option<usize>,
    /// Use this model file instead of training.
    pub models: Option<PathBuf>,
    /// Step limit of each closed-loop run (10 Hz).
    pub max_steps: usize,
    /// Plant seeds each variant is run with (at least 1): the first run is
    /// the one logged, plotted and in `summary.json`; `report.md` sums up
    /// all of them.
    pub repeats: usize,
    /// Also run BLR, BLR-DNN and MM from the untempered batch posterior
    /// (see [`crate::learning::model_set::temper`]) and report the difference.
    pub ablation: bool,
    /// The simulated robot ([`PlantConfig::default`]: the realistic one).
    pub plant: PlantConfig,
    /// The SMPC's cost weights (the runs are scored with the default ones
    /// either way).
    pub weights: infeat::smpc::CostWeights<f64>,
}

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            out: PathBuf::from("out/demo"),
            samples: GenerateConfig::default().samples,
            seed: 1,
            epochs: None,
            models: None,
            max_steps: 3000,
            repeats: 10,
            ablation: true,
            plant: PlantConfig::default(),
            weights: SmpcConfig::<f64>::default().weights,
        }
    }
}

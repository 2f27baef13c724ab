//! The demo's adaptation checks: does the online adaptation (BLR-DNN) help
//! or hurt against the frozen learned model (DNN), where the learned model
//! is right (the training terrain), where it is not (the test terrain) and
//! across a terrain change mid-course?

use serde::Serialize;

use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{RunConfig, Variant};
use crate::running::metrics::{analyse, RunSummary};
use crate::world::plant::{PlantConfig, TerrainChange};
use crate::world::progress::Progress;

/// "No worse" on the training terrain: within this share of DNN, in the
/// means and on [`SEED_SHARE`] of the seeds.
pub const NO_WORSE_TOLERANCE: f64 = 0.02;

/// The share of the plant seeds on which BLR-DNN must meet a scenario's
/// expectation, each seed on its own (8 of 10): a mean alone can hide an
/// adaptation that hurts on a third of the runs.
pub const SEED_SHARE: f64 = 0.8;

/// What a scenario asks of BLR-DNN against DNN.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Expectation {
    /// Lateral RMS and cumulative cost within [`NO_WORSE_TOLERANCE`] of
    /// DNN's, in the means over the seeds and on [`SEED_SHARE`] of them.
    NoWorse,
    /// Lower lateral RMS and lower cumulative cost than DNN's, both on the
    /// same seed, on [`SEED_SHARE`] of the seeds.
    Better,
}

/// One scenario's DNN and BLR-DNN runs over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdaptationCheck {
    /// What was driven.
    pub scenario: String,
    /// What BLR-DNN must do.
    pub expectation: Expectation,
    /// DNN's runs, one per seed.
    pub dnn: Vec<RunSummary>,
    /// BLR-DNN's runs, the same seeds.
    pub blr_dnn: Vec<RunSummary>,
}

/// The mean of `f` over `runs`.
pub fn mean(runs: &[RunSummary], f: fn(&RunSummary) -> f64) -> f64 {
    runs.iter().map(f).sum::<f64>() / runs.len().max(1) as f64
}

impl AdaptationCheck {
    /// BLR-DNN's mean over DNN's mean of lateral RMS and of cumulative cost.
    pub fn ratios(&self) -> [f64; 2] {
        let r = |f: fn(&RunSummary) -> f64| mean(&self.blr_dnn, f) / mean(&self.dnn, f);
        [r(|s| s.lateral_rms_m), r(|s| s.cumulative_cost)]
    }

    /// Whether the expectation holds: on enough seeds (and, for
    /// [`Expectation::NoWorse`], in the means), with every BLR-DNN lap
    /// completed.
    pub fn met(&self) -> bool {
        if !self.blr_dnn.iter().all(|r| r.completed) {
            return false;
        }
        let enough = self.seeds_meeting() as f64 >= SEED_SHARE * self.dnn.len() as f64 - 1e-9;
        match self.expectation {
            Expectation::NoWorse => {
                let [rms, cost] = self.ratios();
                enough && rms <= 1.0 + NO_WORSE_TOLERANCE && cost <= 1.0 + NO_WORSE_TOLERANCE
            }
            Expectation::Better => enough,
        }
    }

    /// Seeds on which BLR-DNN meets the expectation in both lateral RMS and
    /// cumulative cost.
    pub fn seeds_meeting(&self) -> usize {
        let bound = match self.expectation {
            Expectation::NoWorse => 1.0 + NO_WORSE_TOLERANCE,
            Expectation::Better => 1.0,
        };
        let within = |b: f64, d: f64| match self.expectation {
            Expectation::NoWorse => b <= bound * d,
            Expectation::Better => b < d,
        };
        self.dnn
            .iter()
            .zip(&self.blr_dnn)
            .filter(|(d, b)| {
                within(b.lateral_rms_m, d.lateral_rms_m)
                    && within(b.cumulative_cost, d.cumulative_cost)
            })
            .count()
    }
}

/// Runs DNN and BLR-DNN on `cfg` over `seeds` plant seeds from `cfg.seed`.
pub fn check(
    scenario: &str,
    expectation: Expectation,
    models: &ModelSet,
    cfg: &RunConfig,
    seeds: usize,
    progress: &Progress,
) -> anyhow::Result<AdaptationCheck> {
    let limits = models.command_limits::<f64>()?;
    let smpc = infeat::smpc::SmpcConfig::<f64>::default();
    let mut runs = [Vec::new(), Vec::new()];
    for i in 0..seeds.max(1) as u64 {
        let cfg = RunConfig {
            seed: cfg.seed.wrapping_add(i),
            ..cfg.clone()
        };
        for (v, out) in [Variant::Dnn, Variant::BlrDnn]
            .into_iter()
            .zip(runs.iter_mut())
        {
            let (records, _) = crate::running::closed_loop::run_variant(models, v, limits, &cfg)?;
            let s = analyse(v.name(), &records, &cfg.course, &smpc)?.summary;
            progress.inc(|| {
                format!(
                    "{scenario}: {} (plant seed {}) lateral RMS {:.3} m, cumulative cost {:.1}",
                    s.variant, cfg.seed, s.lateral_rms_m, s.cumulative_cost
                )
            });
            out.push(s);
        }
    }
    let [dnn, blr_dnn] = runs;
    Ok(AdaptationCheck {
        scenario: scenario.to_owned(),
        expectation,
        dnn,
        blr_dnn,
    })
}

/// The demo's adaptation checks: DNN and BLR-DNN where the learned model
/// is right (`plant`'s training terrain), on the test terrain (the
/// headline runs `per_seed` of `run_cfg`) and across a change from the
/// training terrain to snow halfway round the course of `course_length` m.
pub fn checks_stage(
    models: &ModelSet,
    run_cfg: &RunConfig,
    plant: &PlantConfig,
    course_length: f64,
    per_seed: &[Vec<RunSummary>],
    seeds: usize,
    progress: &Progress,
) -> anyhow::Result<Vec<AdaptationCheck>> {
    let training = &plant.terrains.training;
    let on_training = RunConfig {
        terrain: training.clone(),
        ..run_cfg.clone()
    };
    let changing = RunConfig {
        terrain: training.clone(),
        terrain_changes: vec![TerrainChange {
            at_m: 0.5 * course_length,
            terrain: plant.terrains.snow.clone(),
        }],
        ..run_cfg.clone()
    };
    let pick = |v: Variant| -> Vec<RunSummary> {
        per_seed
            .iter()
            .filter_map(|row| row.iter().find(|r| r.variant == v.name()).cloned())
            .collect()
    };
    Ok(vec![
        check(
            "training terrain (the learned model is right)",
            Expectation::NoWorse,
            models,
            &on_training,
            seeds,
            progress,
        )?,
        AdaptationCheck {
            scenario: "test terrain".into(),
            expectation: Expectation::Better,
            dnn: pick(Variant::Dnn),
            blr_dnn: pick(Variant::BlrDnn),
        },
        check(
            &format!("training → snow at {:.0} m", 0.5 * course_length),
            Expectation::Better,
            models,
            &changing,
            seeds,
            progress,
        )?,
    ])
}

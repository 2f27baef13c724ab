//! The paper's four variants on the test course (Sec. V): BLR, DNN,
//! BLR-DNN and MM over the plant seeds, the first seed's runs kept whole,
//! and the ablation of BLR, BLR-DNN and MM started from the untempered
//! batch posterior.

use std::time::Instant;

use infeat::blr::Forgetting;
use infeat::smpc::SmpcConfig;
use infeat::Interval;

use crate::learning::model_file::ModelFile;
use crate::learning::model_set::{InitialConfidence, ModelSet};
use crate::running::closed_loop::{run_variant, RunConfig, StepRecord, Variant};
use crate::running::metrics::{analyse, RunAnalysis, RunSummary};
use crate::world::dataset::Log;
use crate::world::progress::Progress;

/// One variant's headline run.
#[derive(Debug, Clone)]
pub struct VariantRun {
    /// Which variant.
    pub variant: Variant,
    /// Every step, up to the finish (the runner stops there).
    pub records: Vec<StepRecord>,
    /// Names of its candidate models.
    pub candidates: Vec<&'static str>,
    /// Its analysis (samples aligned with `records`).
    pub analysis: RunAnalysis,
}

/// What [`variant_runs`] drove.
#[derive(Debug, Clone)]
pub struct VariantRuns {
    /// The first seed's runs, whole (logged and plotted).
    pub runs: Vec<VariantRun>,
    /// Every seed's summaries, one per variant.
    pub per_seed: Vec<Vec<RunSummary>>,
    /// Every seed's mean speeds on the straights, one per variant.
    pub straight: Vec<Vec<f64>>,
}

/// Every variant's runs on `run_cfg`'s course over `seeds` plant seeds from
/// `run_cfg.seed`.
pub fn variant_runs(
    models: &ModelSet,
    limits: [Interval<f64>; 2],
    run_cfg: &RunConfig,
    smpc: &SmpcConfig<f64>,
    seeds: usize,
    progress: &Progress,
) -> anyhow::Result<VariantRuns> {
    let cap = smpc.speed_profile.v_max();
    let mut runs: Vec<VariantRun> = Vec::new();
    for v in Variant::ALL {
        let t0 = Instant::now();
        let (records, names) = run_variant(models, v, limits, run_cfg)?;
        let analysis = analyse(v.name(), &records, &run_cfg.course, smpc)?;
        let s = &analysis.summary;
        progress.inc(|| {
            format!(
                "{} (plant seed {}) {} in {:.1} s of robot time ({} steps, {:.2} s wall): lateral RMS {:.3} m, mean step cost {:.3}",
                v.name(),
                run_cfg.seed,
                if s.completed { "finished" } else { "did NOT finish" },
                s.time_s,
                analysis.samples.len(),
                t0.elapsed().as_secs_f64(),
                s.lateral_rms_m,
                s.step_cost_mean
            )
        });
        runs.push(VariantRun {
            variant: v,
            records,
            candidates: names,
            analysis,
        });
    }
    let mut per_seed = vec![runs
        .iter()
        .map(|r| r.analysis.summary.clone())
        .collect::<Vec<_>>()];
    let mut straight = vec![runs
        .iter()
        .map(|r| straight_speed(&r.records, &r.analysis, cap))
        .collect::<Vec<_>>()];
    for r in 1..seeds {
        let cfg = RunConfig {
            seed: run_cfg.seed.wrapping_add(r as u64),
            ..run_cfg.clone()
        };
        let mut row = Vec::new();
        let mut speeds = Vec::new();
        for v in Variant::ALL {
            let (records, _) = run_variant(models, v, limits, &cfg)?;
            let analysis = analyse(v.name(), &records, &run_cfg.course, smpc)?;
            speeds.push(straight_speed(&records, &analysis, cap));
            let s = analysis.summary;
            progress.inc(|| {
                format!(
                    "{} (plant seed {}): cumulative cost {:.1}",
                    s.variant, cfg.seed, s.cumulative_cost
                )
            });
            row.push(s);
        }
        per_seed.push(row);
        straight.push(speeds);
    }
    Ok(VariantRuns {
        runs,
        per_seed,
        straight,
    })
}

/// The initial online models of the ablation: the untempered batch
/// posterior of `file`'s learned pairs on the training `log`.
pub fn batch_posterior(
    file: &ModelFile,
    log: &Log,
    forgetting: Forgetting<f64>,
) -> anyhow::Result<ModelSet> {
    let (pairs, file_limits) = ModelSet::pairs_of(file)?;
    ModelSet::with_confidence(
        pairs,
        log,
        file_limits,
        forgetting,
        InitialConfidence::Batch,
    )
}

/// The ablation: each of `ablated` on `run_cfg` (the headline seed) from
/// `batch_models` ([`batch_posterior`]).
pub fn ablation_runs(
    batch_models: &ModelSet,
    ablated: &[Variant],
    limits: [Interval<f64>; 2],
    run_cfg: &RunConfig,
    smpc: &SmpcConfig<f64>,
    progress: &Progress,
) -> anyhow::Result<Vec<RunSummary>> {
    let mut ablation = Vec::new();
    for &v in ablated {
        let (records, _) = run_variant(batch_models, v, limits, run_cfg)?;
        let s = analyse(v.name(), &records, &run_cfg.course, smpc)?.summary;
        progress.inc(|| {
            format!(
                "{} from the untempered batch posterior: cumulative cost {:.1}",
                s.variant, s.cumulative_cost
            )
        });
        ablation.push(s);
    }
    Ok(ablation)
}

/// Mean true speed of a run where the course's speed reference is at its
/// cap `cap` (the straights); NaN without such a sample.
pub fn straight_speed(records: &[StepRecord], analysis: &RunAnalysis, cap: f64) -> f64 {
    let v: Vec<f64> = records
        .iter()
        .zip(&analysis.samples)
        .filter(|(_, s)| s.speed_ref >= cap - 1e-9)
        .map(|(r, _)| r.state.twist.v)
        .collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

//! The demo's saturation stage: a course and a speed reference that drive
//! the commands to their limits (hairpins of 2.5 m radius, the speed
//! reference raised to the speed command's limit, on pavement, where the
//! skid resists turning most), run with the command-aware feature bounds
//! ([`FeatureBounds::CommandAware`]) and without them
//! ([`FeatureBounds::Unbounded`], the paper's formulation, which bounds
//! only the states).

use infeat::controller::FeatureBounds;
use infeat::path::SpeedProfile;
use infeat::Interval;
use serde::Serialize;

use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{RunConfig, StepRecord, Variant};
use crate::running::metrics::{analyse, RunSummary};
use crate::world::course::saturation_course;
use crate::world::plant::PlantConfig;
use crate::world::progress::Progress;

/// The stage's speed reference: the speed command's limit on the
/// straights, 1.2 m/s² of lateral acceleration in the bends, 0.8 m/s²
/// braking ahead of them.
pub fn speed_profile() -> anyhow::Result<SpeedProfile<f64>> {
    SpeedProfile::new(1.6, 1.2, 0.8).map_err(|e| anyhow::anyhow!("speed profile: {e}"))
}

/// The stage's run: the saturation course on the test terrain with the
/// raised speed reference.
pub fn saturation_run(base: &RunConfig, plant: &PlantConfig) -> anyhow::Result<RunConfig> {
    Ok(RunConfig {
        terrain: plant.terrains.test.clone(),
        terrain_changes: Vec::new(),
        course: saturation_course(),
        speed_profile: Some(speed_profile()?),
        ..base.clone()
    })
}

/// How hard one run pressed against the command limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Saturation {
    /// Share of steps with a command at a limit, per channel (speed, turn
    /// rate).
    pub at_limit: [f64; 2],
    /// Share of steps whose planned feature the inverse could not reach
    /// within the command limits (a residual above 1 % of the feature's
    /// scale), per channel. The per-sample step limit, applied after the
    /// inverse, is not counted here: `at_limit` and the commands show it.
    pub unreached: [f64; 2],
}

/// [`Saturation`] of `records` against `limits`.
pub fn saturation(records: &[StepRecord], limits: &[Interval<f64>; 2]) -> Saturation {
    let n = records.len().max(1) as f64;
    let share =
        |f: &dyn Fn(&StepRecord) -> bool| records.iter().filter(|r| f(r)).count() as f64 / n;
    let command = |r: &StepRecord, c: usize| [r.report.command.v, r.report.command.omega][c];
    let at = |c: usize| {
        share(&|r| {
            let u = command(r, c);
            (u - limits[c].lo).abs() < 1e-9 || (u - limits[c].hi).abs() < 1e-9
        })
    };
    let unreached = |c: usize| {
        share(&|r| {
            r.report.inversion_residual[c].abs() > 0.01 * r.report.features[c].abs().max(1.0)
        })
    };
    Saturation {
        at_limit: [at(0), at(1)],
        unreached: [unreached(0), unreached(1)],
    }
}

/// One run of the stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SaturationRun {
    /// `"BLR"` or `"BLR-DNN"`.
    pub variant: String,
    /// `true`: command-aware feature bounds.
    pub command_aware: bool,
    /// The plant seed.
    pub seed: u64,
    /// Its figures.
    pub summary: RunSummary,
    /// How hard it pressed against the limits.
    pub saturation: Saturation,
}

/// Runs BLR and BLR-DNN with and without the command-aware bounds over
/// `seeds` plant seeds from `base.seed`.
pub fn run_stage(
    models: &ModelSet,
    base: &RunConfig,
    plant: &PlantConfig,
    seeds: usize,
) -> anyhow::Result<Vec<SaturationRun>> {
    let cfg = saturation_run(base, plant)?;
    let limits = models.command_limits::<f64>()?;
    let scoring = cfg.scoring();
    let cases = [Variant::Blr, Variant::BlrDnn]
        .into_iter()
        .flat_map(|v| [FeatureBounds::CommandAware, FeatureBounds::Unbounded].map(|b| (v, b)));
    let progress = Progress::new("demo: saturation", (4 * seeds.max(1)) as u64);
    let mut out = Vec::new();
    for (v, bounds) in cases {
        for i in 0..seeds.max(1) as u64 {
            let run_cfg = RunConfig {
                seed: cfg.seed.wrapping_add(i),
                feature_bounds: bounds,
                ..cfg.clone()
            };
            let (records, _) =
                crate::running::closed_loop::run_variant(models, v, limits, &run_cfg)?;
            let summary = analyse(v.name(), &records, &run_cfg.course, &scoring)?.summary;
            let saturation = saturation(&records, &limits);
            progress.inc(|| {
                format!(
                    "{} {:?} (plant seed {}): lateral RMS {:.3} m, {:.0} % of ω commands at a limit",
                    v.name(),
                    bounds,
                    run_cfg.seed,
                    summary.lateral_rms_m,
                    100.0 * saturation.at_limit[1]
                )
            });
            out.push(SaturationRun {
                variant: v.name().to_owned(),
                command_aware: bounds == FeatureBounds::CommandAware,
                seed: run_cfg.seed,
                summary,
                saturation,
            });
        }
    }
    Ok(out)
}

/// What the saturation stage measured, and on what.
#[derive(Debug, Clone)]
pub struct SaturationStage {
    /// Every run (`saturation.json`).
    pub runs: Vec<SaturationRun>,
    /// The stage's run ([`saturation_run`]), first seed.
    pub cfg: RunConfig,
}

/// The demo's saturation stage: [`run_stage`] and the run it drove.
pub fn saturation_stage(
    models: &ModelSet,
    run_cfg: &RunConfig,
    plant: &PlantConfig,
    seeds: usize,
) -> anyhow::Result<SaturationStage> {
    Ok(SaturationStage {
        runs: run_stage(models, run_cfg, plant, seeds)?,
        cfg: saturation_run(run_cfg, plant)?,
    })
}

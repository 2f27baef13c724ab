//! BLR-DNN against pure pursuit on each of the plant's terrains, fair in
//! time: the anchor stage ([`super::anchors`]) repeated on the training
//! terrain and on snow, with the test terrain's sweep reused. A learned,
//! adapting model must pay for itself where the drive differs most from a
//! geometric follower's assumption, so the low-friction terrain's target is
//! tighter ([`LOW_FRICTION_RATIO`]) than the others' ([`TERRAIN_RATIO`]).

use serde::Serialize;

use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{run_variant, RunConfig, Variant};
use crate::running::metrics::{analyse, RunSummary};
use crate::running::pure_pursuit::{best_within, sweep, PurePursuit, SettingSummary};
use crate::world::plant::PlantConfig;
use crate::world::progress::Progress;

/// On every terrain but the low-friction one, BLR-DNN's lateral RMS must
/// be at most this share of the best pure pursuit that laps as fast.
pub const TERRAIN_RATIO: f64 = 1.0;
/// On the low-friction terrain (the plant's snow), this share.
pub const LOW_FRICTION_RATIO: f64 = 0.7;

/// BLR-DNN against pure pursuit on one terrain, means over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainAnchor {
    /// The terrain's name.
    pub terrain: String,
    /// Whether it is the plant's low-friction terrain.
    pub low_friction: bool,
    /// The target on the ratio.
    pub target_ratio: f64,
    /// BLR-DNN's laps completed, of `laps`.
    pub completed: usize,
    /// Seeds run.
    pub laps: usize,
    /// BLR-DNN's mean lap time, s.
    pub time_s: f64,
    /// BLR-DNN's mean lateral RMS, m.
    pub lateral_rms_m: f64,
    /// BLR-DNN's lateral RMS per seed, m.
    pub per_seed_rms_m: Vec<f64>,
    /// The most accurate pure pursuit that completed every lap at a mean
    /// lap time of at most `time_s`.
    pub best_pure_pursuit: Option<SettingSummary>,
    /// `lateral_rms_m` over the pure pursuit's (NaN without one).
    pub ratio: f64,
    /// Every BLR-DNN lap completed and the ratio within the target (or no
    /// pure pursuit laps as fast): the verdict.
    pub met: bool,
}

impl TerrainAnchor {
    /// The comparison of BLR-DNN's `runs` against the pure-pursuit `sweep`
    /// on one terrain.
    pub fn of(
        terrain: &str,
        low_friction: bool,
        runs: &[RunSummary],
        sweep: &[SettingSummary],
    ) -> Self {
        let n = runs.len().max(1) as f64;
        let time_s = runs.iter().map(|r| r.time_s).sum::<f64>() / n;
        let lateral_rms_m = runs.iter().map(|r| r.lateral_rms_m).sum::<f64>() / n;
        let completed = runs.iter().filter(|r| r.completed).count();
        let best = best_within(sweep, time_s).cloned();
        let target_ratio = if low_friction {
            LOW_FRICTION_RATIO
        } else {
            TERRAIN_RATIO
        };
        let ratio = best
            .as_ref()
            .map_or(f64::NAN, |b| lateral_rms_m / b.lateral_rms_m);
        let met = completed == runs.len() && (best.is_none() || ratio <= target_ratio);
        Self {
            terrain: terrain.to_owned(),
            low_friction,
            target_ratio,
            completed,
            laps: runs.len(),
            time_s,
            lateral_rms_m,
            per_seed_rms_m: runs.iter().map(|r| r.lateral_rms_m).collect(),
            best_pure_pursuit: best,
            ratio,
            met,
        }
    }
}

/// BLR-DNN's runs on the terrains besides the test terrain's, given: the
/// training terrain's (`training_runs`, the adaptation check's) and the
/// test terrain's (`test_runs` against `test_sweep`); snow is driven here.
/// Each terrain but the test one gets its own pure-pursuit sweep on the
/// same course and seeds.
#[allow(clippy::too_many_arguments)]
pub fn terrain_anchors_stage(
    models: &ModelSet,
    run_cfg: &RunConfig,
    plant: &PlantConfig,
    seeds: usize,
    training_runs: &[RunSummary],
    test_runs: &[RunSummary],
    test_sweep: &[SettingSummary],
    progress: &Progress,
) -> anyhow::Result<Vec<TerrainAnchor>> {
    let limits = models.command_limits::<f64>()?;
    let smpc = infeat::smpc::SmpcConfig::<f64>::default();
    let on = |terrain: &crate::world::plant::Terrain| RunConfig {
        terrain: terrain.clone(),
        terrain_changes: Vec::new(),
        ..run_cfg.clone()
    };
    let snow_cfg = on(&plant.terrains.snow);
    let mut snow_runs = Vec::new();
    for i in 0..seeds.max(1) as u64 {
        let cfg = RunConfig {
            seed: snow_cfg.seed.wrapping_add(i),
            ..snow_cfg.clone()
        };
        let (records, _) = run_variant(models, Variant::BlrDnn, limits, &cfg)?;
        let s = analyse(Variant::BlrDnn.name(), &records, &cfg.course, &smpc)?.summary;
        progress.inc(|| {
            format!(
                "{}: BLR-DNN (plant seed {}) lateral RMS {:.3} m",
                plant.terrains.snow.name, cfg.seed, s.lateral_rms_m
            )
        });
        snow_runs.push(s);
    }
    let training_sweep = sweep(&on(&plant.terrains.training), seeds, &PurePursuit::limits())?;
    progress.inc(|| format!("{}: pure pursuit swept", plant.terrains.training.name));
    let snow_sweep = sweep(&snow_cfg, seeds, &PurePursuit::limits())?;
    progress.inc(|| format!("{}: pure pursuit swept", plant.terrains.snow.name));
    Ok(vec![
        TerrainAnchor::of(
            &plant.terrains.training.name,
            false,
            training_runs,
            &training_sweep,
        ),
        TerrainAnchor::of(&plant.terrains.test.name, false, test_runs, test_sweep),
        TerrainAnchor::of(&plant.terrains.snow.name, true, &snow_runs, &snow_sweep),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(time_s: f64, rms: f64) -> RunSummary {
        let nan = f64::NAN;
        RunSummary {
            variant: "BLR-DNN".into(),
            completed: true,
            time_s,
            lateral_rms_m: rms,
            lateral_p95_m: nan,
            lateral_max_m: nan,
            step_cost_mean: nan,
            cumulative_cost: nan,
            constraint_violations: 0,
            m_rmse_v: nan,
            m_rmsz_v: nan,
            m_rmse_omega: nan,
            m_rmsz_omega: nan,
            step_time_p50_us: nan,
            step_time_p95_us: nan,
            step_time_max_us: nan,
            max_command_step_v: nan,
            max_command_step_omega: nan,
        }
    }

    fn setting(time_s: f64, rms: f64) -> SettingSummary {
        SettingSummary {
            setting: PurePursuit {
                lookahead: 1.0,
                speed: 1.0,
            },
            completed: 1,
            laps: 1,
            time_s,
            lateral_rms_m: rms,
            lateral_max_m: rms,
            straight_speed: 1.0,
        }
    }

    #[test]
    fn the_low_friction_target_is_tighter_and_only_as_fast_counts() {
        let sweep = [setting(80.0, 0.05), setting(100.0, 0.01)];
        let runs = [run(85.0, 0.04), run(85.0, 0.04)];
        let dry = TerrainAnchor::of("test", false, &runs, &sweep);
        assert_eq!(
            dry.best_pure_pursuit
                .as_ref()
                .expect("a pure pursuit as fast")
                .time_s,
            80.0
        );
        assert!((dry.ratio - 0.8).abs() < 1e-12);
        assert!(dry.met);
        let snow = TerrainAnchor::of("snow", true, &runs, &sweep);
        assert!(!snow.met);
    }
}

//! The demo's anchor stage: pure pursuit swept over lookahead and speed on
//! the test course, its front of lateral RMS against lap time, and each
//! SMPC variant against every setting that laps at least as fast
//! ([`crate::running::pure_pursuit`]).

use serde::Serialize;

use crate::running::closed_loop::RunConfig;
use crate::running::metrics::RunSummary;
use crate::running::pure_pursuit::{best_within, front, sweep, PurePursuit, SettingSummary};

/// BLR-DNN's lateral RMS must be at most this share of the best pure
/// pursuit that laps at least as fast.
pub const TARGET_RATIO: f64 = 0.7;
/// The straights' mean speed must be within this share of the reference.
pub const STRAIGHT_SPEED_TOLERANCE: f64 = 0.03;

/// One SMPC variant against the pure-pursuit settings that lap at least as
/// fast, means over the plant seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FairComparison {
    /// `"BLR"`, `"DNN"`, `"BLR-DNN"` or `"MM"`.
    pub variant: String,
    /// Laps the variant completed, of `laps`.
    pub completed: usize,
    /// Seeds run.
    pub laps: usize,
    /// Mean lap time, s.
    pub time_s: f64,
    /// Mean lateral RMS, m.
    pub lateral_rms_m: f64,
    /// Mean true speed on the straights, m/s.
    pub straight_speed: f64,
    /// The most accurate pure pursuit at a mean lap time of at most
    /// `time_s`, if any completed every lap that fast.
    pub best_pure_pursuit: Option<SettingSummary>,
    /// `lateral_rms_m` over the pure pursuit's.
    pub ratio: f64,
}

/// What the anchor stage measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AnchorOutcome {
    /// Every setting of the sweep.
    pub sweep: Vec<SettingSummary>,
    /// The sweep's front of lateral RMS against lap time.
    pub front: Vec<SettingSummary>,
    /// Each variant against the front.
    pub comparisons: Vec<FairComparison>,
    /// The course's speed reference on the straights, m/s.
    pub reference_speed: f64,
    /// BLR-DNN against pure pursuit on each of the plant's terrains
    /// ([`super::terrain_anchors`]).
    pub terrains: Vec<super::terrain_anchors::TerrainAnchor>,
}

/// Sweeps pure pursuit on `cfg` over `seeds` plant seeds and sets every
/// variant of `per_seed` (summaries per seed, per variant) with its
/// straight speeds `straight[seed][variant]` against it.
pub fn anchor_stage(
    cfg: &RunConfig,
    seeds: usize,
    per_seed: &[Vec<RunSummary>],
    straight: &[Vec<f64>],
    reference_speed: f64,
) -> anyhow::Result<AnchorOutcome> {
    let sweep = sweep(cfg, seeds, &PurePursuit::limits())?;
    let front = front(&sweep);
    let variants = per_seed.first().map_or(0, Vec::len);
    let comparisons = (0..variants)
        .map(|v| {
            let runs: Vec<&RunSummary> = per_seed.iter().filter_map(|row| row.get(v)).collect();
            let n = runs.len().max(1) as f64;
            let time_s = runs.iter().map(|r| r.time_s).sum::<f64>() / n;
            let lateral_rms_m = runs.iter().map(|r| r.lateral_rms_m).sum::<f64>() / n;
            let speeds: Vec<f64> = straight
                .iter()
                .filter_map(|row| row.get(v).copied())
                .collect();
            let best = best_within(&sweep, time_s).cloned();
            FairComparison {
                variant: runs.first().map_or_else(String::new, |r| r.variant.clone()),
                completed: runs.iter().filter(|r| r.completed).count(),
                laps: runs.len(),
                time_s,
                lateral_rms_m,
                straight_speed: speeds.iter().sum::<f64>() / speeds.len().max(1) as f64,
                ratio: best
                    .as_ref()
                    .map_or(f64::NAN, |b| lateral_rms_m / b.lateral_rms_m),
                best_pure_pursuit: best,
            }
        })
        .collect();
    Ok(AnchorOutcome {
        sweep,
        front,
        comparisons,
        reference_speed,
        terrains: Vec::new(),
    })
}

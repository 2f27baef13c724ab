//! The selection's figures and their verdicts: in the three-terrain run,
//! whether the terrain's own pair is active once the selection has had
//! time to see the change, how often it switches, and whether the
//! posterior names the pair that predicts best; on the single-terrain test
//! course, whether MM does as well as the better of its two candidates.
//!
//! "Predicts best" is the lowest mean one-step negative log predictive
//! density over the last [`BEST_WINDOW`] samples, judged on the densities
//! the selection weighs (its [`Evidence`]) and, beside it, on the adapting
//! models' (eq. 17's).

use infeat::model_selection::Evidence;
use serde::Serialize;

use crate::running::closed_loop::{RunConfig, StepRecord};
use crate::running::metrics::RunSummary;

use super::terrains::crossing;

/// Seconds after a terrain change before its own pair must be active.
pub const SETTLE_S: f64 = 5.0;
/// The share of the samples from [`SETTLE_S`] after a change to the next
/// on which the terrain's own pair must be active.
pub const OWN_PAIR_SHARE: f64 = 0.8;
/// The share of the seeds on which [`OWN_PAIR_SHARE`] must hold for every
/// change (4 of 5, 8 of 10).
pub const SEED_SHARE: f64 = 0.8;
/// Switches a run may make beyond one per terrain change.
pub const EXTRA_SWITCHES: usize = 2;
/// How long one candidate must have predicted best before its posterior
/// must be at least [`BEST_POSTERIOR`], s.
pub const BEST_FOR_S: f64 = 3.0;
/// The posterior the candidate that has predicted best for [`BEST_FOR_S`]
/// must have.
pub const BEST_POSTERIOR: f64 = 0.8;
/// Samples over which "predicts best" is judged: the paper's selection
/// window (2 s at 10 Hz).
pub const BEST_WINDOW: usize = 20;
/// How far MM's means may lie above its better candidate's.
pub const MM_TOLERANCE: f64 = 0.05;

/// The share of one terrain change's settled samples on which the
/// terrain's own pair was active.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OwnPairShare {
    /// The terrain entered.
    pub terrain: String,
    /// Samples from [`SETTLE_S`] after the change to the next change (or
    /// the end of the run).
    pub samples: usize,
    /// The share of them with the terrain's own pair active (NaN without
    /// samples).
    pub share: f64,
}

/// One run's selection figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SelectionFigures {
    /// Per terrain change.
    pub own_pair: Vec<OwnPairShare>,
    /// Switches in the run.
    pub switches: usize,
    /// The switches allowed: terrain changes + [`EXTRA_SWITCHES`].
    pub switches_allowed: usize,
    /// The densities the selection weighed.
    pub evidence: Evidence,
    /// "Predicts best" on the densities the selection weighed: what the
    /// verdict rests on.
    pub settled: Settled,
    /// "Predicts best" on the adapting models' densities (the same as
    /// `settled` when the selection weighs those).
    pub adapting: Settled,
}

/// Whether the posterior names the candidate that has predicted best for
/// [`BEST_FOR_S`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settled {
    /// Samples on which one candidate had predicted best for at least
    /// [`BEST_FOR_S`].
    pub samples: usize,
    /// The share of them on which its posterior was at least
    /// [`BEST_POSTERIOR`] (NaN without such samples).
    pub share: f64,
    /// The lowest posterior of the best predictor on those samples (NaN
    /// without such samples).
    pub min_posterior: f64,
    /// Samples on which the active candidate's mean one-step log density
    /// over the window was below another's: the share of the run spent on
    /// a candidate that recently predicted worse (NaN without windows).
    pub active_not_best_share: f64,
}

impl SelectionFigures {
    /// Whether the terrain's own pair was active on [`OWN_PAIR_SHARE`] of
    /// the settled samples after every change.
    pub fn own_pair_met(&self) -> bool {
        self.own_pair.iter().all(|o| o.share >= OWN_PAIR_SHARE)
    }

    /// Whether the run switched at most [`SelectionFigures::switches_allowed`]
    /// times.
    pub fn switches_met(&self) -> bool {
        self.switches <= self.switches_allowed
    }

    /// Whether the best predictor's posterior was at least
    /// [`BEST_POSTERIOR`] on every sample it had been best for
    /// [`BEST_FOR_S`] (met when no candidate was best that long).
    pub fn posterior_met(&self) -> bool {
        self.settled.samples == 0 || self.settled.share >= 1.0
    }

    /// The lowest own-pair share over the changes.
    pub fn own_pair_min(&self) -> f64 {
        self.own_pair
            .iter()
            .map(|o| o.share)
            .fold(f64::INFINITY, f64::min)
    }
}

/// The selection figures of one run over `cfg`'s course with candidates
/// `names` (a terrain's own pair is the candidate named after it).
pub fn figures(
    records: &[StepRecord],
    cfg: &RunConfig,
    names: &[String],
    evidence: Evidence,
) -> SelectionFigures {
    let end = records.last().map_or(0.0, |r| r.t + 1e-9);
    let crossed = |at_m: f64| crossing(records, at_m).map(|r| r.t);
    let own_pair = cfg
        .terrain_changes
        .iter()
        .enumerate()
        .map(|(k, change)| {
            let from = crossed(change.at_m).map_or(f64::INFINITY, |t| t + SETTLE_S);
            let until = cfg
                .terrain_changes
                .get(k + 1)
                .and_then(|next| crossed(next.at_m))
                .unwrap_or(end);
            let own = names.iter().position(|n| *n == change.terrain.name);
            let settled: Vec<&StepRecord> = records
                .iter()
                .filter(|r| r.t >= from && r.t < until)
                .collect();
            let on_own = settled
                .iter()
                .filter(|r| Some(r.report.active) == own)
                .count();
            OwnPairShare {
                terrain: change.terrain.name.clone(),
                samples: settled.len(),
                share: share(on_own, settled.len()),
            }
        })
        .collect();
    let switches = records
        .iter()
        .filter(|r| r.report.switched.is_some())
        .count();
    let weighed = settled(records, |r| match evidence {
        Evidence::Adapting => r.log_likelihoods.clone(),
        Evidence::Reference => r.reference_log_likelihoods.clone(),
        Evidence::Both => r
            .log_likelihoods
            .iter()
            .zip(&r.reference_log_likelihoods)
            .map(|(a, b)| a + b)
            .collect(),
    });
    let adapting = settled(records, |r| r.log_likelihoods.clone());
    SelectionFigures {
        own_pair,
        switches,
        switches_allowed: cfg.terrain_changes.len() + EXTRA_SWITCHES,
        evidence,
        settled: weighed,
        adapting,
    }
}

/// [`Settled`] with "predicts best" judged on the densities `of` each
/// record.
fn settled(records: &[StepRecord], of: impl Fn(&StepRecord) -> Vec<f64>) -> Settled {
    let best = best_predictor(records, of);
    let mut settled = 0;
    let mut high = 0;
    let mut low_p = f64::INFINITY;
    let mut windows = 0;
    let mut not_best = 0;
    for (r, b) in records.iter().zip(&best) {
        let Some(b) = b else { continue };
        windows += 1;
        if b.active_worse {
            not_best += 1;
        }
        if r.t - b.since + 1e-9 >= BEST_FOR_S {
            settled += 1;
            let p = r.posterior.get(b.index).copied().unwrap_or(f64::NAN);
            if p >= BEST_POSTERIOR {
                high += 1;
            }
            low_p = low_p.min(p);
        }
    }
    Settled {
        samples: settled,
        share: share(high, settled),
        min_posterior: if settled == 0 { f64::NAN } else { low_p },
        active_not_best_share: share(not_best, windows),
    }
}

fn share(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        f64::NAN
    } else {
        part as f64 / whole as f64
    }
}

/// The best predictor at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Best {
    /// Its index.
    index: usize,
    /// Since when it has been best, s.
    since: f64,
    /// Whether the active candidate's mean log density was lower than the
    /// best's.
    active_worse: bool,
}

/// Per record, the candidate with the highest mean one-step log density
/// over the last [`BEST_WINDOW`] observed samples (`None` until the window
/// is full), and since when it has been so.
fn best_predictor(
    records: &[StepRecord],
    of: impl Fn(&StepRecord) -> Vec<f64>,
) -> Vec<Option<Best>> {
    let mut window: std::collections::VecDeque<Vec<f64>> = std::collections::VecDeque::new();
    let mut current: Option<Best> = None;
    records
        .iter()
        .map(|r| {
            let densities = of(r);
            if !densities.is_empty() {
                window.push_back(densities);
                if window.len() > BEST_WINDOW {
                    window.pop_front();
                }
            }
            if window.len() < BEST_WINDOW {
                return None;
            }
            let m = window.front().map_or(0, |l| l.len());
            let sums: Vec<f64> = (0..m)
                .map(|j| {
                    window
                        .iter()
                        .map(|l| l.get(j).copied().unwrap_or(0.0))
                        .sum()
                })
                .collect();
            let index = (0..m).fold(0, |b, j| if sums[j] > sums[b] { j } else { b });
            let since = match current {
                Some(c) if c.index == index => c.since,
                _ => r.t,
            };
            let active = sums.get(r.report.active).copied().unwrap_or(f64::NAN);
            let b = Best {
                index,
                since,
                active_worse: active < sums[index],
            };
            current = Some(b);
            Some(b)
        })
        .collect()
}

/// The verdicts over the seeds of the three-terrain run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainVerdicts {
    /// Seeds.
    pub seeds: usize,
    /// Seeds with the own pair active on enough settled samples after
    /// every change.
    pub own_pair_seeds: usize,
    /// The seeds that must be: [`SEED_SHARE`] of them.
    pub own_pair_needed: usize,
    /// Seeds within the switches allowed.
    pub switches_seeds: usize,
    /// Seeds on which the best predictor's posterior held.
    pub posterior_seeds: usize,
    /// Own pair active on enough seeds.
    pub own_pair_met: bool,
    /// Every run within the switches allowed.
    pub switches_met: bool,
    /// The best predictor's posterior held on every seed.
    pub posterior_met: bool,
}

/// The verdicts of `per_seed` (one run per seed).
pub fn terrain_verdicts(per_seed: &[&SelectionFigures]) -> TerrainVerdicts {
    let n = per_seed.len();
    let count = |f: fn(&SelectionFigures) -> bool| per_seed.iter().filter(|s| f(s)).count();
    let own = count(SelectionFigures::own_pair_met);
    let needed = (SEED_SHARE * n as f64 - 1e-9).ceil() as usize;
    let switches = count(SelectionFigures::switches_met);
    let posterior = count(SelectionFigures::posterior_met);
    TerrainVerdicts {
        seeds: n,
        own_pair_seeds: own,
        own_pair_needed: needed,
        switches_seeds: switches,
        posterior_seeds: posterior,
        own_pair_met: n > 0 && own >= needed,
        switches_met: n > 0 && switches == n,
        posterior_met: n > 0 && posterior == n,
    }
}

/// MM on the single-terrain test course against the better of its
/// candidates, BLR and BLR-DNN, per figure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MmAgainstCandidates {
    /// Seeds.
    pub seeds: usize,
    /// MM's mean lateral RMS, m.
    pub mm_lateral_rms_m: f64,
    /// The lower of BLR's and BLR-DNN's mean lateral RMS, m.
    pub best_lateral_rms_m: f64,
    /// Which candidate that is.
    pub best_lateral_variant: String,
    /// MM's mean cumulative cost.
    pub mm_cumulative_cost: f64,
    /// The lower of BLR's and BLR-DNN's mean cumulative cost.
    pub best_cumulative_cost: f64,
    /// Which candidate that is.
    pub best_cost_variant: String,
    /// Per seed, MM's lateral RMS over the better candidate's mean's
    /// variant's on that seed.
    pub lateral_ratio_per_seed: Vec<f64>,
    /// Per seed, likewise for the cumulative cost.
    pub cost_ratio_per_seed: Vec<f64>,
    /// Both means within [`MM_TOLERANCE`] of the better candidate's.
    pub met: bool,
}

impl MmAgainstCandidates {
    /// MM's mean over the better candidate's: lateral RMS, cumulative cost.
    pub fn ratios(&self) -> [f64; 2] {
        [
            self.mm_lateral_rms_m / self.best_lateral_rms_m,
            self.mm_cumulative_cost / self.best_cumulative_cost,
        ]
    }
}

/// [`MmAgainstCandidates`] from the variants' per-seed summaries (each row
/// BLR, DNN, BLR-DNN, MM by name).
pub fn mm_against_candidates(per_seed: &[Vec<RunSummary>]) -> Option<MmAgainstCandidates> {
    let of = |name: &str| -> Option<Vec<&RunSummary>> {
        per_seed
            .iter()
            .map(|row| row.iter().find(|s| s.variant == name))
            .collect()
    };
    let (blr, blr_dnn, mm) = (of("BLR")?, of("BLR-DNN")?, of("MM")?);
    let n = mm.len();
    if n == 0 {
        return None;
    }
    let mean = |runs: &[&RunSummary], f: fn(&RunSummary) -> f64| {
        runs.iter().map(|s| f(s)).sum::<f64>() / n as f64
    };
    let better = |f: fn(&RunSummary) -> f64| {
        let (a, b) = (mean(&blr, f), mean(&blr_dnn, f));
        if a < b {
            (a, "BLR", &blr)
        } else {
            (b, "BLR-DNN", &blr_dnn)
        }
    };
    let rms = |s: &RunSummary| s.lateral_rms_m;
    let cost = |s: &RunSummary| s.cumulative_cost;
    let (best_rms, rms_name, rms_runs) = better(rms);
    let (best_cost, cost_name, cost_runs) = better(cost);
    let per_seed_ratio = |runs: &[&RunSummary], f: fn(&RunSummary) -> f64| {
        mm.iter().zip(runs).map(|(m, c)| f(m) / f(c)).collect()
    };
    let (mm_rms, mm_cost) = (mean(&mm, rms), mean(&mm, cost));
    Some(MmAgainstCandidates {
        seeds: n,
        mm_lateral_rms_m: mm_rms,
        best_lateral_rms_m: best_rms,
        best_lateral_variant: rms_name.to_owned(),
        mm_cumulative_cost: mm_cost,
        best_cumulative_cost: best_cost,
        best_cost_variant: cost_name.to_owned(),
        lateral_ratio_per_seed: per_seed_ratio(rms_runs, rms),
        cost_ratio_per_seed: per_seed_ratio(cost_runs, cost),
        met: mm.iter().all(|s| s.completed)
            && mm_rms <= (1.0 + MM_TOLERANCE) * best_rms
            && mm_cost <= (1.0 + MM_TOLERANCE) * best_cost,
    })
}

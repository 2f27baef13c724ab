//! The `qp` section of `bench.json` and the table printed beside it:
//! medians, tails and iterations over the set, each solver's largest
//! objective gap to Clarabel's reference, and DAQP's figures per family.
//! Where the peers were not built, their columns are `null` and
//! `peers_not_built` says why.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use anyhow::Context;
use serde::Serialize;

use super::data::{NV, REPEATS};
use super::solve::{PeerRuns, Run};
use crate::experiments::bench::daqp::Family;
use crate::world::stats::median;

/// What the table and `bench.json` say in place of the peers' columns
/// when infeat-sim was built without them.
pub const PEERS_NOT_BUILT: &str =
    "not built: infeat-sim was built without its `peers` feature (Clarabel, OSQP)";

/// The `qp` section of `bench.json`. The peers' columns are `None` (`null`)
/// where the peers were not built.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// QPs in the set.
    pub problems: usize,
    /// Ours cold, median µs.
    pub infeat_us_p50: f64,
    /// Ours warm started along the sequence, median µs.
    pub infeat_warm_us_p50: f64,
    /// Clarabel (cold, no warm start), median µs.
    pub clarabel_us_p50: Option<f64>,
    /// OSQP warm started along the sequence, median µs (its best case).
    pub osqp_us_p50: Option<f64>,
    /// OSQP cold (setup + solve), median µs.
    pub osqp_cold_us_p50: Option<f64>,
    /// Ours warm / the fastest peer (any mode).
    pub ratio_vs_best_peer: Option<f64>,
    /// Ours cold / the fastest peer.
    pub ratio_cold_vs_best_peer: Option<f64>,
    /// Largest relative gap of our objective to Clarabel run to 1e-10.
    pub max_rel_objective_gap: Option<f64>,
    /// Same for Clarabel at 1e-6.
    pub clarabel_max_rel_objective_gap: Option<f64>,
    /// Same for OSQP (warm) at 1e-6.
    pub osqp_max_rel_objective_gap: Option<f64>,
    /// Iterations (median, mean, max): ours cold, ours warm, Clarabel, OSQP warm, OSQP cold.
    pub iterations: BTreeMap<String, (f64, f64, u32)>,
    /// Ours warm, 95th percentile and maximum µs.
    pub infeat_warm_us_p95_max: (f64, f64),
    /// Ours cold, 95th percentile and maximum µs.
    pub infeat_us_p95_max: (f64, f64),
    /// QPs where the warm start took more iterations than the cold one.
    pub warm_more_iterations_than_cold: usize,
    /// Active constraints at the solutions (median, max).
    pub active_constraints: (f64, usize),
    /// Problems a solver did not report solved.
    pub failures: BTreeMap<String, usize>,
    /// Per family, against DAQP (`None` where DAQP is not installed).
    pub daqp: Option<Vec<Family>>,
    /// [`PEERS_NOT_BUILT`] where the peers were not built (absent where
    /// they were).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peers_not_built: Option<String>,
}

impl Summary {
    /// The figures of our `cold` and `warm` runs and the `peers`' (where
    /// built) on a set of `problems` QPs with `active` constraints at our
    /// solutions; `daqp` is left to the caller.
    pub(super) fn new(
        problems: usize,
        cold: &Run,
        warm: &Run,
        peers: Option<&PeerRuns>,
        active: &[usize],
    ) -> Self {
        let best_peer = peers.map(|p| {
            p50(&p.clarabel)
                .min(p50(&p.osqp_warm))
                .min(p50(&p.osqp_cold))
        });
        let mut active_f: Vec<f64> = active.iter().map(|&c| c as f64).collect();
        let mut iterations = vec![
            ("infeat_cold", stats_u32(&cold.iterations)),
            ("infeat_warm", stats_u32(&warm.iterations)),
        ];
        let mut failures = vec![
            ("infeat_cold", cold.failures),
            ("infeat_warm", warm.failures),
        ];
        if let Some(p) = peers {
            iterations.extend([
                ("clarabel", stats_u32(&p.clarabel.iterations)),
                ("osqp_warm", stats_u32(&p.osqp_warm.iterations)),
                ("osqp_cold", stats_u32(&p.osqp_cold.iterations)),
            ]);
            failures.extend([
                ("clarabel", p.clarabel.failures),
                ("clarabel_reference", p.reference.failures),
                ("osqp_warm", p.osqp_warm.failures),
                ("osqp_cold", p.osqp_cold.failures),
            ]);
        }
        Summary {
            problems,
            infeat_us_p50: p50(cold),
            infeat_warm_us_p50: p50(warm),
            clarabel_us_p50: peers.map(|p| p50(&p.clarabel)),
            osqp_us_p50: peers.map(|p| p50(&p.osqp_warm)),
            osqp_cold_us_p50: peers.map(|p| p50(&p.osqp_cold)),
            ratio_vs_best_peer: best_peer.map(|b| p50(warm) / b),
            ratio_cold_vs_best_peer: best_peer.map(|b| p50(cold) / b),
            max_rel_objective_gap: peers
                .map(|p| max_gap(warm, &p.reference).max(max_gap(cold, &p.reference))),
            clarabel_max_rel_objective_gap: peers.map(|p| max_gap(&p.clarabel, &p.reference)),
            osqp_max_rel_objective_gap: peers.map(|p| max_gap(&p.osqp_warm, &p.reference)),
            iterations: iterations
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            infeat_warm_us_p95_max: tail(&warm.us),
            infeat_us_p95_max: tail(&cold.us),
            warm_more_iterations_than_cold: warm
                .iterations
                .iter()
                .zip(&cold.iterations)
                .filter(|(w, c)| w > c)
                .count(),
            active_constraints: (
                median(&mut active_f),
                active.iter().copied().max().unwrap_or(0),
            ),
            failures: failures
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            daqp: None,
            peers_not_built: peers.is_none().then(|| PEERS_NOT_BUILT.to_owned()),
        }
    }

    /// Prints the solvers' table, our tails and the failures.
    pub(super) fn print(&self, cold: &Run, warm: &Run, peers: Option<&PeerRuns>) {
        println!(
            "QP benchmark: {} problems, n = {NV}, median over the set, {REPEATS} runs per QP",
            self.problems
        );
        println!(
            "{:<26} {:>12} {:>10} {:>10} {:>14}",
            "solver", "p50 [µs]", "iters p50", "iters max", "max rel gap"
        );
        let line = |name: &str, r: &Run| {
            let (ip50, _, imax) = stats_u32(&r.iterations);
            match peers {
                Some(p) => println!(
                    "{:<26} {:>12.1} {:>10.0} {:>10} {:>14.2e}",
                    name,
                    p50(r),
                    ip50,
                    imax,
                    max_gap(r, &p.reference)
                ),
                None => println!(
                    "{:<26} {:>12.1} {:>10.0} {:>10} {:>14}",
                    name,
                    p50(r),
                    ip50,
                    imax,
                    "no reference"
                ),
            }
        };
        line("infeat cold", cold);
        line("infeat warm", warm);
        let (active_p50, active_max) = self.active_constraints;
        match (peers, self.ratio_vs_best_peer, self.ratio_cold_vs_best_peer) {
            (Some(p), Some(ratio), Some(ratio_cold)) => {
                line("clarabel (1e-6)", &p.clarabel);
                line("osqp warm (1e-6, polish)", &p.osqp_warm);
                line("osqp cold (1e-6, polish)", &p.osqp_cold);
                println!(
                    "ratio ours warm / best peer = {:.4}   (cold: {:.4});   active constraints p50 {} max {}",
                    ratio, ratio_cold, active_p50, active_max
                );
            }
            _ => {
                println!("{:<26} {PEERS_NOT_BUILT}", "clarabel, osqp");
                println!(
                    "ratio ours / best peer: no peers;   active constraints p50 {} max {}",
                    active_p50, active_max
                );
            }
        }
        println!(
            "infeat warm p95 {:.1} µs, max {:.1} µs; cold p95 {:.1} µs, max {:.1} µs; warm needed more iterations than cold on {} of {}",
            self.infeat_warm_us_p95_max.0,
            self.infeat_warm_us_p95_max.1,
            self.infeat_us_p95_max.0,
            self.infeat_us_p95_max.1,
            self.warm_more_iterations_than_cold,
            self.problems
        );
        println!("failures: {:?}", self.failures);
    }

    /// Prints DAQP's figures per family, where DAQP ran.
    pub(super) fn print_daqp(&self) {
        let Some(families) = &self.daqp else {
            return;
        };
        println!(
            "{:<18} {:>14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>11} {:>11}",
            "family vs DAQP",
            "form",
            "ours p50",
            "ours p95",
            "DAQP p50",
            "DAQP p95",
            "ratio",
            "warm ratio",
            "max gap"
        );
        for f in families {
            let form = format!("native {}/{}", f.native_soft_problems, f.problems);
            println!(
                "{:<18} {:>14} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.3} {:>11.3} {:>11.1e}",
                f.family,
                form,
                f.infeat_us.p50,
                f.infeat_us.p95,
                f.daqp_us.p50,
                f.daqp_us.p95,
                f.ratio_vs_daqp,
                f.warm_ratio_vs_daqp,
                f.max_rel_objective_gap
            );
        }
    }

    /// Sets the `qp` section of `out/bench.json`, keeping the others (a
    /// file that is no JSON object is started afresh).
    pub(super) fn write(&self, out: &Path) -> anyhow::Result<()> {
        let bench_path = out.join("bench.json");
        let mut root: serde_json::Value = fs::read_to_string(&bench_path)
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .filter(|v: &serde_json::Value| v.is_object())
            .unwrap_or_else(|| serde_json::json!({}));
        root["qp"] = serde_json::to_value(self)?;
        fs::write(&bench_path, serde_json::to_string_pretty(&root)?)
            .with_context(|| format!("writing {}", bench_path.display()))?;
        Ok(())
    }
}

/// Median time of a run, µs.
fn p50(r: &Run) -> f64 {
    median(&mut r.us.clone())
}

/// The largest relative gap of `r`'s objectives to `reference`'s.
fn max_gap(r: &Run, reference: &Run) -> f64 {
    r.objective
        .iter()
        .zip(&reference.objective)
        .map(|(a, b)| rel_gap(*a, *b))
        .fold(0.0f64, f64::max)
}

/// 95th percentile and maximum.
fn tail(v: &[f64]) -> (f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let k = ((s.len() as f64 * 0.95).ceil() as usize).clamp(1, s.len().max(1)) - 1;
    (
        s.get(k).copied().unwrap_or(f64::NAN),
        s.last().copied().unwrap_or(f64::NAN),
    )
}

/// `|a − b| / |b|`, the divisor kept above 1e-9.
fn rel_gap(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-9)
}

/// Median, mean and maximum.
fn stats_u32(v: &[u32]) -> (f64, f64, u32) {
    let mut f: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
    let mean = f.iter().sum::<f64>() / f.len().max(1) as f64;
    let max = v.iter().copied().max().unwrap_or(0);
    (median(&mut f), mean, max)
}

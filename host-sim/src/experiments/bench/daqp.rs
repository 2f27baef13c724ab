//! DAQP, the dual active-set solver a control engineer would compare a
//! small dense MPC solver with, on the QPs `bench qp` exports: through
//! `scripts/daqp_bench.py` (the Python package `daqp`), whose times are
//! DAQP's own C-level setup and solve times.
//!
//! DAQP gets each problem in two forms (see the script): with one slack per
//! ℓ1 soft row (exactly the benchmark's problem; the slacks make `H`
//! singular, so DAQP regularises proximally) and with the rows as DAQP's
//! own soft constraints (a quadratic price on violation: the same problem
//! only where no soft row is violated at the optimum). Each problem is
//! compared in the native form where that reaches the reference objective
//! to 1e-6 ([`SAME_PROBLEM_GAP`]: it is then the benchmark's problem, and
//! the form a DAQP user would pick), else in the slack form;
//! [`Family::native_soft_problems`] counts the first kind. On the SMPC's
//! QPs the slack form is 20 times slower than the native one (93 against 2
//! iterations at the median), so comparing a whole family in it because of
//! one problem with a violated soft row would flatter infeat.

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

use crate::world::stats::nearest_rank;

/// The script, relative to the workspace root.
pub const SCRIPT: &str = "scripts/daqp_bench.py";

/// The relative objective gap within which DAQP's native soft form counts
/// as the benchmark's problem.
pub const SAME_PROBLEM_GAP: f64 = 1e-6;

/// One solve as the script reports it.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Solve {
    /// DAQP's exit flag (1: optimal).
    pub exitflag: i32,
    /// Objective including the constant `c0` (`None`: not finite, a
    /// failed solve).
    pub objective: Option<f64>,
    /// Setup (factorisation) and solve, median µs.
    pub us: f64,
    /// The active-set iterations alone, median µs.
    pub solve_us: f64,
    /// Iterations.
    pub iterations: u32,
}

/// The script's results for one problem.
#[derive(Debug, Clone, Deserialize)]
pub struct Entry {
    /// The problem's name (`family/…`).
    pub name: String,
    /// Slack form, cold.
    pub slack_cold: Solve,
    /// Slack form, warm started.
    pub slack_warm: Solve,
    /// Native soft form, cold.
    pub native_soft_cold: Solve,
    /// Native soft form, warm started.
    pub native_soft_warm: Solve,
}

/// Why DAQP cannot run here, if it cannot.
pub fn missing() -> Option<String> {
    match Command::new("python3")
        .args(["-c", "import daqp, numpy"])
        .output()
    {
        Ok(o) if o.status.success() => None,
        Ok(_) => Some(
            "the Python packages daqp and numpy are not installed (pip install daqp numpy)".into(),
        ),
        Err(_) => Some("python3 not found".into()),
    }
}

/// Runs the script on the exported problems in `dir` (`NNN.json`), in
/// file order, with `repeats` timed runs each.
pub fn solve_exported(root: &Path, dir: &Path, repeats: usize) -> anyhow::Result<Vec<Entry>> {
    let script = root.join(SCRIPT);
    let out = Command::new("python3")
        .arg(&script)
        .arg(dir)
        .arg(repeats.to_string())
        .output()
        .with_context(|| format!("running {}", script.display()))?;
    if !out.status.success() {
        bail!(
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    serde_json::from_slice(&out.stdout).with_context(|| format!("{}'s output", script.display()))
}

/// p50, p95 and max of a set of times (µs).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Spread {
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// Of `xs` (NaN for none).
    pub fn of(xs: &[f64]) -> Self {
        let mut v = xs.to_vec();
        Spread {
            p50: nearest_rank(&mut v, 0.5),
            p95: nearest_rank(&mut v, 0.95),
            max: nearest_rank(&mut v, 1.0),
        }
    }
}

/// One family's comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Family {
    /// The family (`smpc`, `double_integrator`).
    pub family: String,
    /// Its problems.
    pub problems: usize,
    /// The form DAQP is compared in: `native_soft` (every problem),
    /// `slack` (none in the native form) or `mixed`.
    pub form: &'static str,
    /// Problems compared in DAQP's native soft form (the same problem
    /// there); the others in the slack form.
    pub native_soft_problems: usize,
    /// infeat cold, µs.
    pub infeat_us: Spread,
    /// infeat warm started along the sequence, µs.
    pub infeat_warm_us: Spread,
    /// DAQP cold (setup and solve), µs.
    pub daqp_us: Spread,
    /// DAQP warm started from the previous solution, µs.
    pub daqp_warm_us: Spread,
    /// DAQP's active-set iterations alone (no setup), cold, µs.
    pub daqp_solve_only_us: Spread,
    /// infeat cold p50 / DAQP cold p50.
    pub ratio_vs_daqp: f64,
    /// infeat warm p50 / DAQP warm p50.
    pub warm_ratio_vs_daqp: f64,
    /// Largest relative objective gap of DAQP (the form used for each
    /// problem, cold) to the reference.
    pub max_rel_objective_gap: f64,
    /// The same in the slack form on every problem.
    pub slack_max_rel_objective_gap: f64,
    /// The same in the native soft form on every problem (above 1e-6
    /// where a soft row is violated at the optimum).
    pub native_soft_max_rel_objective_gap: f64,
    /// Problems DAQP did not solve to optimality (exit flag ≠ 1) in the
    /// form used, cold.
    pub failures: usize,
    /// The same, warm started.
    pub warm_failures: usize,
}

/// Per family (the name's part before `/`), infeat's times against
/// DAQP's; `reference` is the objective each problem is measured against,
/// `infeat` and `infeat_warm` infeat's times, all in the entries' order.
pub fn compare(
    entries: &[Entry],
    reference: &[f64],
    infeat: &[f64],
    infeat_warm: &[f64],
) -> Vec<Family> {
    let rel_gap = |a: f64, b: f64| (a - b).abs() / b.abs().max(1.0);
    let mut families: Vec<String> = Vec::new();
    for e in entries {
        let f = family_of(&e.name);
        if !families.iter().any(|x| x == f) {
            families.push(f.to_owned());
        }
    }
    families
        .into_iter()
        .map(|family| {
            let idx: Vec<usize> = (0..entries.len())
                .filter(|&i| family_of(&entries[i].name) == family)
                .collect();
            // A missing or non-finite objective is an infinite gap, never
            // a zero one.
            let gap_of = |i: usize, pick: Pick| match pick(&entries[i]).objective {
                Some(o) if o.is_finite() && reference[i].is_finite() => {
                    let g = rel_gap(o, reference[i]);
                    if g.is_nan() {
                        f64::INFINITY
                    } else {
                        g
                    }
                }
                _ => f64::INFINITY,
            };
            let max_gap = |pick: Pick| idx.iter().map(|&i| gap_of(i, pick)).fold(0.0, f64::max);
            // Per problem: the native form where it is the same problem.
            const NATIVE: (Pick, Pick) = (|e| &e.native_soft_cold, |e| &e.native_soft_warm);
            const SLACK: (Pick, Pick) = (|e| &e.slack_cold, |e| &e.slack_warm);
            let same: Vec<bool> = idx
                .iter()
                .map(|&i| gap_of(i, NATIVE.0) <= SAME_PROBLEM_GAP)
                .collect();
            let forms: Vec<(Pick, Pick)> = same
                .iter()
                .map(|&native| if native { NATIVE } else { SLACK })
                .collect();
            let native = same.iter().filter(|&&n| n).count();
            let times = |warm: bool, solve_only: bool| {
                let v: Vec<f64> = idx
                    .iter()
                    .zip(&forms)
                    .map(|(&i, &(cold, warm_pick))| {
                        let pick = if warm { warm_pick } else { cold };
                        let s = pick(&entries[i]);
                        if solve_only {
                            s.solve_us
                        } else {
                            s.us
                        }
                    })
                    .collect();
                Spread::of(&v)
            };
            let ours = |t: &[f64]| Spread::of(&idx.iter().map(|&i| t[i]).collect::<Vec<_>>());
            let (infeat_us, infeat_warm_us) = (ours(infeat), ours(infeat_warm));
            let (daqp_us, daqp_warm_us) = (times(false, false), times(true, false));
            let failed = |warm: bool| {
                idx.iter()
                    .zip(&forms)
                    .filter(|(&i, &(cold, warm_pick))| {
                        let pick = if warm { warm_pick } else { cold };
                        pick(&entries[i]).exitflag != 1
                    })
                    .count()
            };
            Family {
                problems: idx.len(),
                form: match native {
                    0 => "slack",
                    n if n == idx.len() => "native_soft",
                    _ => "mixed",
                },
                native_soft_problems: native,
                ratio_vs_daqp: infeat_us.p50 / daqp_us.p50,
                warm_ratio_vs_daqp: infeat_warm_us.p50 / daqp_warm_us.p50,
                infeat_us,
                infeat_warm_us,
                daqp_us,
                daqp_warm_us,
                daqp_solve_only_us: times(false, true),
                max_rel_objective_gap: idx
                    .iter()
                    .zip(&forms)
                    .map(|(&i, &(cold, _))| gap_of(i, cold))
                    .fold(0.0, f64::max),
                slack_max_rel_objective_gap: max_gap(|e| &e.slack_cold),
                native_soft_max_rel_objective_gap: max_gap(|e| &e.native_soft_cold),
                failures: failed(false),
                warm_failures: failed(true),
                family,
            }
        })
        .collect()
}

/// One of an [`Entry`]'s solves.
type Pick = fn(&Entry) -> &Solve;

fn family_of(name: &str) -> &str {
    name.split('/').next().unwrap_or(name)
}

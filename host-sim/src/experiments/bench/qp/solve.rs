//! Our solver on the set, and the timing every solver is measured with:
//! loading a [`QpData`], shifting a warm start by one stage, cold and warm
//! runs along the sequence, and the active constraints at the solutions.

use std::time::Instant;

use infeat::qp::{Activity, QpSettings, QpStatus, WorkingSet};
use serde::Serialize;

use super::data::{QpData, Solver, INPUTS, MAXROWS, NV, REPEATS};
use crate::world::stats::median;

/// Median of up to [`REPEATS`] timed runs; runs stop early once 50 ms
/// have been spent, so slow peers are timed fewer times (at least once).
pub(super) fn time_us<R>(mut f: impl FnMut() -> R) -> (f64, R) {
    let mut times = Vec::with_capacity(REPEATS);
    let mut last = None;
    let mut spent = 0.0;
    for _ in 0..REPEATS {
        let t = Instant::now();
        let r = f();
        let us = t.elapsed().as_secs_f64() * 1e6;
        times.push(us);
        spent += us;
        last = Some(r);
        if spent > 50_000.0 {
            break;
        }
    }
    // REPEATS > 0, so `last` is set.
    (median(&mut times), last.expect("REPEATS > 0"))
}

/// Per-QP results of one solver.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Run {
    /// Median time (µs).
    pub us: Vec<f64>,
    /// Iterations.
    pub iterations: Vec<u32>,
    /// Objective including `c0`.
    pub objective: Vec<f64>,
    /// Problems the solver did not report solved.
    pub failures: usize,
}

/// The peers' runs on the set (see the `peers` feature).
#[derive(Debug, Clone)]
pub struct PeerRuns {
    /// Clarabel to 1e-10, untimed: the objectives every gap is measured
    /// against.
    pub reference: Run,
    /// Clarabel at the peers' tolerance, cold.
    pub clarabel: Run,
    /// OSQP warm started along the sequence.
    pub osqp_warm: Run,
    /// OSQP set up and solved cold.
    pub osqp_cold: Run,
}

/// Loads `q` into the solver.
pub fn load(q: &QpData, qp: &mut Solver) -> anyhow::Result<()> {
    qp.set_dims(q.n, q.m).map_err(|e| anyhow::anyhow!("{e}"))?;
    for i in 0..q.n {
        for j in 0..q.n {
            qp.h[(i, j)] = q.h[i][j];
        }
        qp.g[i] = q.g[i];
        qp.lb[i] = q.lb[i];
        qp.ub[i] = q.ub[i];
    }
    for r in 0..q.m {
        for c in 0..q.n {
            qp.a[(r, c)] = q.a[r][c];
        }
        qp.bl[r] = q.bl[r];
        qp.bu[r] = q.bu[r];
        qp.soft[r] = q.soft[r];
    }
    Ok(())
}

/// The working set moved one stage along the horizon (last stage repeated).
pub fn shift_working_set(
    ws: &WorkingSet<NV, MAXROWS>,
    m: usize,
    rows_per_stage: usize,
) -> WorkingSet<NV, MAXROWS> {
    let mut out = *ws;
    for i in 0..NV {
        let src = (i + INPUTS).min(NV - INPUTS + i % INPUTS);
        out.bounds[i] = ws.bounds[src];
    }
    for j in 0..m {
        let src = if j + rows_per_stage < m {
            j + rows_per_stage
        } else {
            j
        };
        out.rows[j] = ws.rows[src];
    }
    out
}

/// Ours, cold (`warm = false`) or warm started along the sequence.
pub(super) fn run_ours(set: &[QpData], warm: bool) -> anyhow::Result<Run> {
    let mut qp: Box<Solver> = Box::default();
    let settings = QpSettings {
        warm_start: warm,
        ..QpSettings::default()
    };
    let mut run = Run::default();
    let mut prev_ws: Option<WorkingSet<NV, MAXROWS>> = None;
    for d in set {
        load(d, &mut qp)?;
        let start = match (&prev_ws, d.shift) {
            (Some(ws), true) => shift_working_set(ws, d.m, d.rows_per_stage),
            (Some(ws), false) => *ws,
            (None, _) => WorkingSet::new(),
        };
        let (us, info) = time_us(|| {
            qp.set_working_set(&start);
            qp.solve(&settings)
        });
        run.failures += usize::from(info.status != QpStatus::Optimal);
        run.us.push(us);
        run.iterations.push(u32::from(info.iterations));
        run.objective.push(info.objective + d.c0);
        prev_ws = Some(*qp.working_set());
    }
    Ok(run)
}

/// Counts of active constraints in our solutions, for the report.
pub(super) fn active_counts(set: &[QpData]) -> anyhow::Result<Vec<usize>> {
    let mut qp: Box<Solver> = Box::default();
    let mut out = Vec::new();
    for d in set {
        load(d, &mut qp)?;
        qp.solve(&QpSettings {
            warm_start: false,
            ..QpSettings::default()
        });
        let ws = qp.working_set();
        let c = ws.bounds[..d.n]
            .iter()
            .chain(&ws.rows[..d.m])
            .filter(|a| **a != Activity::Inactive)
            .count();
        out.push(c);
    }
    Ok(out)
}

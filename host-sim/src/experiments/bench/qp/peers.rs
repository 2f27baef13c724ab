//! The peers, Clarabel and OSQP, on the same QPs: each QP rewritten with
//! one slack variable per soft row (exact ℓ1 penalty), as a user of those
//! solvers would write it, converted to each solver's format outside the
//! timed region, and solved cold (Clarabel, OSQP) or warm started along
//! the sequence (OSQP). Built with the `peers` feature.

// Matrix code indexes several arrays with one loop variable; iterator
// chains would hide the algebra.
#![allow(clippy::needless_range_loop)]

use std::collections::BTreeMap;

use anyhow::Context;
use clarabel::algebra::CscMatrix as ClCsc;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::data::{QpData, INPUTS, PEER_TOLERANCE};
use super::solve::{time_us, PeerRuns, Run};

/// `(P, q, A, b, cones)` for Clarabel.
type ClarabelData = (
    ClCsc<f64>,
    Vec<f64>,
    ClCsc<f64>,
    Vec<f64>,
    Vec<SupportedConeT<f64>>,
);

/// A QP with slack variables in OSQP's form `l ≤ C z ≤ u`, dense.
#[derive(Debug, Clone)]
pub struct PeerForm {
    /// Variables (`n` + soft rows).
    pub nz: usize,
    /// Upper triangle of P, column-major dense `nz × nz`.
    pub p: Vec<f64>,
    /// Linear term.
    pub q: Vec<f64>,
    /// Constraint rows (dense, row-major `rows × nz`).
    pub c: Vec<Vec<f64>>,
    /// Lower bounds.
    pub l: Vec<f64>,
    /// Upper bounds.
    pub u: Vec<f64>,
    /// For shifting warm starts: the row (resp. variable) one stage later.
    pub row_shift: Vec<usize>,
    /// Same for variables.
    pub var_shift: Vec<usize>,
}

impl PeerForm {
    /// Rewrites `q` with slacks: soft row j gives `a x + s ≥ bl`, `a x − s ≤ bu`, `s ≥ 0`.
    pub fn new(d: &QpData) -> Self {
        let n = d.n;
        let soft: Vec<usize> = (0..d.m).filter(|&j| d.soft[j] > 0.0).collect();
        let mut slack_of = vec![usize::MAX; d.m];
        for (k, &j) in soft.iter().enumerate() {
            slack_of[j] = n + k;
        }
        let nz = n + soft.len();
        let mut p = vec![0.0; nz * nz];
        for c in 0..n {
            for r in 0..=c {
                p[c * nz + r] = d.h[r][c];
            }
        }
        let mut q = d.g.clone();
        q.extend(soft.iter().map(|&j| d.soft[j]));
        // Row tags (kind, index) to find each row's successor one stage later.
        let mut c = Vec::new();
        let (mut l, mut u) = (Vec::new(), Vec::new());
        let mut tags = Vec::new();
        for j in 0..d.m {
            let mut row = d.a[j].clone();
            row.resize(nz, 0.0);
            let s = slack_of[j];
            if s == usize::MAX {
                c.push(row);
                l.push(d.bl[j]);
                u.push(d.bu[j]);
                tags.push((0, j));
            } else {
                let mut lo = row.clone();
                lo[s] = 1.0;
                c.push(lo);
                l.push(d.bl[j]);
                u.push(f64::INFINITY);
                tags.push((1, j));
                let mut hi = row;
                hi[s] = -1.0;
                c.push(hi);
                l.push(f64::NEG_INFINITY);
                u.push(d.bu[j]);
                tags.push((2, j));
                let mut pos = vec![0.0; nz];
                pos[s] = 1.0;
                c.push(pos);
                l.push(0.0);
                u.push(f64::INFINITY);
                tags.push((3, j));
            }
        }
        for i in 0..n {
            let mut row = vec![0.0; nz];
            row[i] = 1.0;
            c.push(row);
            l.push(d.lb[i]);
            u.push(d.ub[i]);
            tags.push((4, i));
        }
        let index: BTreeMap<(u8, usize), usize> =
            tags.iter().enumerate().map(|(r, &t)| (t, r)).collect();
        let row_shift = tags
            .iter()
            .enumerate()
            .map(|(r, &(kind, idx))| {
                let step = if kind == 4 { INPUTS } else { d.rows_per_stage };
                index.get(&(kind, idx + step)).copied().unwrap_or(r)
            })
            .collect();
        let mut var_shift: Vec<usize> = (0..n)
            .map(|i| if i + INPUTS < n { i + INPUTS } else { i })
            .collect();
        for &j in &soft {
            let next = j + d.rows_per_stage;
            var_shift.push(if next < d.m && slack_of[next] != usize::MAX {
                slack_of[next]
            } else {
                slack_of[j]
            });
        }
        PeerForm {
            nz,
            p,
            q,
            c,
            l,
            u,
            row_shift,
            var_shift,
        }
    }

    /// OSQP's matrices (dense patterns, so LTV updates keep the structure).
    fn osqp_mats(&self) -> (osqp::CscMatrix<'static>, osqp::CscMatrix<'static>) {
        let nz = self.nz;
        let p = osqp::CscMatrix::from_column_iter_dense(nz, nz, self.p.iter().copied())
            .into_upper_tri();
        let rows = self.c.len();
        let a = osqp::CscMatrix::from_column_iter_dense(
            rows,
            nz,
            (0..nz)
                .flat_map(|col| (0..rows).map(move |r| (r, col)))
                .map(|(r, col)| self.c[r][col]),
        );
        (p, a)
    }

    /// Clarabel's form: `C z + s = b`, s in (zero, nonnegative) cones.
    fn clarabel(&self) -> ClarabelData {
        let nz = self.nz;
        let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
        for c in 0..nz {
            for r in 0..=c {
                let v = self.p[c * nz + r];
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let p = ClCsc::new(nz, nz, colptr, rowval, nzval);
        let mut eq = Vec::new();
        let mut le = Vec::new();
        for (r, row) in self.c.iter().enumerate() {
            let (lo, hi) = (self.l[r], self.u[r]);
            if lo == hi {
                eq.push((row.clone(), hi));
                continue;
            }
            if hi.is_finite() {
                le.push((row.clone(), hi));
            }
            if lo.is_finite() {
                le.push((row.iter().map(|v| -v).collect::<Vec<f64>>(), -lo));
            }
        }
        let all: Vec<&(Vec<f64>, f64)> = eq.iter().chain(le.iter()).collect();
        let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
        for c in 0..nz {
            for (r, row) in all.iter().enumerate() {
                if row.0[c] != 0.0 {
                    rowval.push(r);
                    nzval.push(row.0[c]);
                }
            }
            colptr.push(rowval.len());
        }
        let a = ClCsc::new(all.len(), nz, colptr, rowval, nzval);
        let b = all.iter().map(|r| r.1).collect();
        let mut cones = Vec::new();
        if !eq.is_empty() {
            cones.push(SupportedConeT::ZeroConeT(eq.len()));
        }
        if !le.is_empty() {
            cones.push(SupportedConeT::NonnegativeConeT(le.len()));
        }
        (p, self.q.clone(), a, b, cones)
    }
}

/// Clarabel to 1e-10 on the set, untimed: the reference objectives.
pub(super) fn reference(forms: &[PeerForm], set: &[QpData]) -> Run {
    run_clarabel(forms, set, 1e-10, false)
}

/// The peers' timed runs on the set beside `reference`, `lap` told as
/// each is done.
pub(super) fn timed(
    forms: &[PeerForm],
    set: &[QpData],
    reference: Run,
    lap: &dyn Fn(&str),
) -> anyhow::Result<PeerRuns> {
    let clarabel = run_clarabel(forms, set, PEER_TOLERANCE, true);
    lap("Clarabel");
    let osqp_warm = run_osqp_warm(forms, set)?;
    lap("OSQP warm");
    let osqp_cold = run_osqp_cold(forms, set)?;
    lap("OSQP cold");
    Ok(PeerRuns {
        reference,
        clarabel,
        osqp_warm,
        osqp_cold,
    })
}

fn clarabel_settings(tol: f64) -> clarabel::solver::DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .max_iter(200)
        .build()
        .expect("valid Clarabel settings")
}

fn run_clarabel(forms: &[PeerForm], set: &[QpData], tol: f64, timed: bool) -> Run {
    let mut run = Run::default();
    for (f, d) in forms.iter().zip(set) {
        let (p, q, a, b, cones) = f.clarabel();
        let solve = || {
            let mut s = DefaultSolver::new(&p, &q, &a, &b, &cones, clarabel_settings(tol)).ok()?;
            s.solve();
            Some((s.solution.status, s.solution.obj_val, s.solution.iterations))
        };
        let (us, out) = if timed {
            time_us(solve)
        } else {
            (f64::NAN, solve())
        };
        match out {
            Some((SolverStatus::Solved, obj, it)) => {
                run.objective.push(obj + d.c0);
                run.iterations.push(it);
            }
            Some((_, obj, it)) => {
                run.failures += 1;
                run.objective.push(obj + d.c0);
                run.iterations.push(it);
            }
            None => {
                run.failures += 1;
                run.objective.push(f64::NAN);
                run.iterations.push(0);
            }
        }
        run.us.push(us);
    }
    run
}

fn osqp_settings() -> osqp::Settings {
    osqp::Settings::default()
        .verbose(false)
        .eps_abs(PEER_TOLERANCE)
        .eps_rel(PEER_TOLERANCE)
        .max_iter(20_000)
        .polish(true)
}

fn osqp_result(status: osqp::Status<'_>) -> (bool, f64, u32, Vec<f64>, Vec<f64>) {
    let it = status.iter();
    match status {
        osqp::Status::Solved(s) => (true, s.obj_val(), it, s.x().to_vec(), s.y().to_vec()),
        osqp::Status::SolvedInaccurate(s) | osqp::Status::MaxIterationsReached(s) => {
            (false, s.obj_val(), it, s.x().to_vec(), s.y().to_vec())
        }
        _ => (false, f64::NAN, it, Vec::new(), Vec::new()),
    }
}

fn run_osqp_cold(forms: &[PeerForm], set: &[QpData]) -> anyhow::Result<Run> {
    let mut run = Run::default();
    for (f, d) in forms.iter().zip(set) {
        let (p, a) = f.osqp_mats();
        let (us, out) = time_us(|| -> anyhow::Result<_> {
            let mut prob = osqp::Problem::new(&p, &f.q, &a, &f.l, &f.u, &osqp_settings())
                .map_err(|e| anyhow::anyhow!("OSQP setup: {e:?}"))?;
            Ok(osqp_result(prob.solve()))
        });
        let (ok, obj, it, _, _) = out?;
        run.failures += usize::from(!ok);
        run.us.push(us);
        run.iterations.push(it);
        run.objective.push(obj + d.c0);
    }
    Ok(run)
}

/// OSQP kept alive along the sequence: data updated in place (matrices only
/// when they changed), primal and dual warm started from the previous
/// solution, shifted like ours.
fn run_osqp_warm(forms: &[PeerForm], set: &[QpData]) -> anyhow::Result<Run> {
    let mut run = Run::default();
    let mut prob: Option<osqp::Problem> = None;
    let mut prev: Option<(Vec<f64>, Vec<f64>)> = None;
    for (i, (f, d)) in forms.iter().zip(set).enumerate() {
        let (p, a) = f.osqp_mats();
        let same_shape = i > 0 && forms[i - 1].nz == f.nz && forms[i - 1].c.len() == f.c.len();
        if !same_shape || prob.is_none() {
            prob = Some(
                osqp::Problem::new(&p, &f.q, &a, &f.l, &f.u, &osqp_settings())
                    .map_err(|e| anyhow::anyhow!("OSQP setup: {e:?}"))?,
            );
            prev = None;
        }
        let pr = prob.as_mut().context("OSQP problem")?;
        let mats_changed = i == 0 || forms[i - 1].p != f.p || forms[i - 1].c != f.c;
        let warm = prev.as_ref().map(|(x, y)| {
            if d.shift {
                (
                    f.var_shift.iter().map(|&k| x[k]).collect::<Vec<f64>>(),
                    f.row_shift.iter().map(|&k| y[k]).collect::<Vec<f64>>(),
                )
            } else {
                (x.clone(), y.clone())
            }
        });
        let (us, out) = time_us(|| {
            pr.update_lin_cost(&f.q);
            pr.update_bounds(&f.l, &f.u);
            if mats_changed && i > 0 {
                pr.update_P_A(&p, &a);
            }
            if let Some((x, y)) = &warm {
                pr.warm_start(x, y);
            }
            osqp_result(pr.solve())
        });
        let (ok, obj, it, x, y) = out;
        run.failures += usize::from(!ok);
        run.us.push(us);
        run.iterations.push(it);
        run.objective.push(obj + d.c0);
        prev = if x.is_empty() { None } else { Some((x, y)) };
    }
    Ok(run)
}

/// Clarabel's objectives on the set at tolerance `tol` (for the criterion
/// bench; `NaN` where setup failed).
pub fn clarabel_objectives(forms: &[PeerForm], tol: f64) -> Vec<f64> {
    forms
        .iter()
        .map(|f| {
            let (p, q, a, b, cones) = f.clarabel();
            match DefaultSolver::new(&p, &q, &a, &b, &cones, clarabel_settings(tol)) {
                Ok(mut s) => {
                    s.solve();
                    s.solution.obj_val
                }
                Err(_) => f64::NAN,
            }
        })
        .collect()
}

/// OSQP's objectives on the set, set up and solved cold (for the criterion
/// bench; `NaN` where it failed).
pub fn osqp_cold_objectives(forms: &[PeerForm]) -> Vec<f64> {
    forms
        .iter()
        .map(|f| {
            let (p, a) = f.osqp_mats();
            match osqp::Problem::new(&p, &f.q, &a, &f.l, &f.u, &osqp_settings()) {
                Ok(mut prob) => osqp_result(prob.solve()).1,
                Err(_) => f64::NAN,
            }
        })
        .collect()
}

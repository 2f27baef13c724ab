//! `infeat-sim bench qp`: the core's dense QP solver against Clarabel and
//! OSQP on the same MPC-like QPs, in one process.
//!
//! The QP set is recorded from two closed-loop runs with horizon 30 and two
//! inputs per stage (60 variables):
//!
//! * **the SMPC's own QPs**: the core's [`infeat::controller::Controller`]
//!   (the paper's BLR variant: identity features, online model fitted to a
//!   training log) driving the simulated robot on the test terrain around
//!   the 82 m test course; every one of its three passes per sample is
//!   recorded just before it is solved (90 rows: lateral, speed and
//!   turn-rate chance constraints, all soft; feature bounds);
//! * a planar double integrator tracking a circle, kept because its optimum
//!   has many more active constraints than the SMPC's: input bounds, hard
//!   input-rate rows, soft speed and position-corridor rows (180 rows).
//!
//! (Before the SMPC existed, a synthetic condensed unicycle stood in for the
//! first family; it is still here, unused by `run`, as [`unicycle`].)
//!
//! Every solver gets every QP in the same form; the soft rows (exact ℓ1
//! penalty) become one slack variable per row for Clarabel and OSQP, which
//! is how a user of those solvers would write them. Warm starts follow the
//! sequence: each QP starts from the previous QP's solution, shifted by one
//! stage when the horizon moved. Timings are the median of
//! [`REPEATS`] runs per QP; the figures in `bench.json` are medians over the
//! set. Problem data is converted to each solver's format outside the
//! timed region.

// Matrix code indexes several arrays with one loop variable; iterator
// chains would hide the algebra.
#![allow(clippy::needless_range_loop)]

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use clarabel::algebra::CscMatrix as ClCsc;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use infeat::qp::{Activity, DenseQp, QpSettings, QpStatus, WorkingSet};
use serde::Serialize;

use crate::world::stats::median;

/// Stages of the horizon.
pub const HORIZON: usize = 30;
/// Inputs (decision variables) per stage.
pub const INPUTS: usize = 2;
/// Variables of every QP in the set.
pub const NV: usize = HORIZON * INPUTS;
/// Row capacity of the solver used here.
pub const MAXROWS: usize = 240;
/// Timed runs per QP and solver (fewer for runs over 50 ms); the median is kept.
pub const REPEATS: usize = 5;
/// Accuracy asked of the peers.
pub const PEER_TOLERANCE: f64 = 1e-6;

/// The solver type of the benchmark.
pub type Solver = DenseQp<f64, NV, MAXROWS>;

/// One QP of the set, dense and row-major, with what the warm starts need.
#[derive(Debug, Clone, Serialize)]
pub struct QpData {
    /// Which closed loop and step it comes from.
    pub name: String,
    /// Variables.
    pub n: usize,
    /// General rows.
    pub m: usize,
    /// Hessian, row-major `n × n`.
    #[serde(rename = "H")]
    pub h: Vec<Vec<f64>>,
    /// Linear term.
    pub g: Vec<f64>,
    /// Constant term of the objective (not seen by the solvers; it makes
    /// objectives comparable in relative terms).
    pub c0: f64,
    /// Rows, row-major `m × n`.
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    /// Row lower bounds.
    pub bl: Vec<f64>,
    /// Row upper bounds.
    pub bu: Vec<f64>,
    /// Variable lower bounds.
    pub lb: Vec<f64>,
    /// Variable upper bounds.
    pub ub: Vec<f64>,
    /// Per-row ℓ1 price, 0 = hard: minimise `½xᵀHx + gᵀx + Σ soft_j ·
    /// dist(a_j x, [bl_j, bu_j])`.
    pub soft: Vec<f64>,
    /// Rows per stage (rows are stage-major, like the variables).
    pub rows_per_stage: usize,
    /// The warm start from the previous QP must be shifted by one stage.
    pub shift: bool,
    /// Our solution.
    pub x: Vec<f64>,
    /// Our objective including `c0`.
    pub objective: f64,
    /// Our cold solve of this problem, median µs (set by the benchmark).
    pub infeat_us: f64,
    /// Our warm-started solve, median µs (set by the benchmark).
    pub infeat_warm_us: f64,
}

// ---------------------------------------------------------------------------
// Building condensed MPC QPs.

/// An affine function `cᵀx + d` of the decision variables.
#[derive(Debug, Clone)]
struct Expr {
    c: Vec<f64>,
    d: f64,
}

impl Expr {
    fn constant(d: f64) -> Self {
        Expr {
            c: vec![0.0; NV],
            d,
        }
    }
    fn var(i: usize) -> Self {
        let mut e = Expr::constant(0.0);
        e.c[i] = 1.0;
        e
    }
    fn sub(&self, o: &Expr) -> Expr {
        Expr {
            c: self.c.iter().zip(&o.c).map(|(a, b)| a - b).collect(),
            d: self.d - o.d,
        }
    }
    fn scale(&self, s: f64) -> Expr {
        Expr {
            c: self.c.iter().map(|a| a * s).collect(),
            d: self.d * s,
        }
    }
    fn add(&self, o: &Expr) -> Expr {
        self.sub(&o.scale(-1.0))
    }
}

/// Accumulates `Σ w (e − target)²` and rows into a QP.
struct Builder {
    h: Vec<f64>,
    g: Vec<f64>,
    c0: f64,
    rows: Vec<(Vec<f64>, f64, f64, f64)>,
    lb: Vec<f64>,
    ub: Vec<f64>,
}

impl Builder {
    fn new() -> Self {
        Builder {
            h: vec![0.0; NV * NV],
            g: vec![0.0; NV],
            c0: 0.0,
            rows: Vec::new(),
            lb: vec![f64::NEG_INFINITY; NV],
            ub: vec![f64::INFINITY; NV],
        }
    }
    /// `w (e − target)²` = ½ xᵀ(2w c cᵀ)x + 2w (d − target) cᵀx + w (d − target)².
    fn square(&mut self, e: &Expr, target: f64, w: f64) {
        let r = e.d - target;
        let nz: Vec<usize> = (0..NV).filter(|&i| e.c[i] != 0.0).collect();
        for &i in &nz {
            for &j in &nz {
                self.h[i * NV + j] += 2.0 * w * e.c[i] * e.c[j];
            }
            self.g[i] += 2.0 * w * r * e.c[i];
        }
        self.c0 += w * r * r;
    }
    fn row(&mut self, e: &Expr, lo: f64, hi: f64, soft: f64) {
        self.rows.push((e.c.clone(), lo - e.d, hi - e.d, soft));
    }
    fn finish(self, name: String, rows_per_stage: usize, shift: bool) -> QpData {
        let m = self.rows.len();
        QpData {
            name,
            n: NV,
            m,
            h: self.h.chunks(NV).map(|r| r.to_vec()).collect(),
            g: self.g,
            c0: self.c0,
            a: self.rows.iter().map(|r| r.0.clone()).collect(),
            bl: self.rows.iter().map(|r| r.1).collect(),
            bu: self.rows.iter().map(|r| r.2).collect(),
            lb: self.lb,
            ub: self.ub,
            soft: self.rows.iter().map(|r| r.3).collect(),
            rows_per_stage,
            shift,
            x: Vec::new(),
            objective: f64::NAN,
            infeat_us: f64::NAN,
            infeat_warm_us: f64::NAN,
        }
    }
}

/// State trajectory of a linear(ised) system as affine functions of the
/// inputs: `s_k = s_nom_k + G_k (u − u_nom)`, from per-stage Jacobians.
fn condense(
    a: &[Vec<Vec<f64>>],
    b: &[Vec<Vec<f64>>],
    s_nom: &[Vec<f64>],
    u_nom: &[f64],
) -> Vec<Vec<Expr>> {
    let ns = s_nom[0].len();
    let mut states: Vec<Vec<Expr>> = Vec::with_capacity(HORIZON + 1);
    // δs_0 = 0.
    let mut ds: Vec<Expr> = (0..ns).map(|_| Expr::constant(0.0)).collect();
    let du = |k: usize, c: usize| {
        let mut e = Expr::var(k * INPUTS + c);
        e.d = -u_nom[k * INPUTS + c];
        e
    };
    for k in 0..=HORIZON {
        states.push(
            (0..ns)
                .map(|i| {
                    let mut e = ds[i].clone();
                    e.d += s_nom[k][i];
                    e
                })
                .collect(),
        );
        if k == HORIZON {
            break;
        }
        let next: Vec<Expr> = (0..ns)
            .map(|i| {
                let mut e = Expr::constant(0.0);
                for j in 0..ns {
                    if a[k][i][j] != 0.0 {
                        e = e.add(&ds[j].scale(a[k][i][j]));
                    }
                }
                for c in 0..INPUTS {
                    if b[k][i][c] != 0.0 {
                        e = e.add(&du(k, c).scale(b[k][i][c]));
                    }
                }
                e
            })
            .collect();
        ds = next;
    }
    states
}

/// Deterministic noise for the plants.
struct Rng(u64);
impl Rng {
    fn normal(&mut self) -> f64 {
        let mut u = || {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (u1, u2) = (u().max(1e-300), u());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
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

/// Closed loop of a planar double integrator tracking a circle.
fn double_integrator(steps: usize, qp: &mut Solver, out: &mut Vec<QpData>) -> anyhow::Result<()> {
    let dt = 0.1;
    let (radius, omega) = (2.0, 0.5);
    let reference = |t: f64| {
        let (s, c) = (omega * t).sin_cos();
        [
            radius * c,
            radius * s,
            -radius * omega * s,
            radius * omega * c,
        ]
    };
    let mut s = vec![radius + 0.6, -0.4, 0.0, 0.0];
    let mut u_prev = [0.0; 2];
    let mut rng = Rng(7);
    let settings = QpSettings::default();
    let am = vec![
        vec![1.0, 0.0, dt, 0.0],
        vec![0.0, 1.0, 0.0, dt],
        vec![0.0, 0.0, 1.0, 0.0],
        vec![0.0, 0.0, 0.0, 1.0],
    ];
    let bm = vec![
        vec![0.5 * dt * dt, 0.0],
        vec![0.0, 0.5 * dt * dt],
        vec![dt, 0.0],
        vec![0.0, dt],
    ];
    for step in 0..steps {
        let t0 = step as f64 * dt;
        // Linear model: the nominal trajectory is the free response.
        let mut s_nom = vec![s.clone()];
        for k in 0..HORIZON {
            let p = &s_nom[k];
            let next: Vec<f64> = (0..4)
                .map(|i| (0..4).map(|j| am[i][j] * p[j]).sum())
                .collect();
            s_nom.push(next);
        }
        let u_nom = vec![0.0; NV];
        let states = condense(
            &vec![am.clone(); HORIZON],
            &vec![bm.clone(); HORIZON],
            &s_nom,
            &u_nom,
        );
        let mut b = Builder::new();
        for k in 0..HORIZON {
            let r = reference(t0 + (k + 1) as f64 * dt);
            let st = &states[k + 1];
            for i in 0..2 {
                b.square(&st[i], r[i], 10.0);
                b.square(&st[2 + i], r[2 + i], 1.0);
            }
            for c in 0..2 {
                let u = Expr::var(k * INPUTS + c);
                b.square(&u, 0.0, 0.1);
                let prev = if k == 0 {
                    Expr::constant(u_prev[c])
                } else {
                    Expr::var((k - 1) * INPUTS + c)
                };
                b.square(&u.sub(&prev), 0.0, 1.0);
            }
            // Stage rows: speed (soft), corridor (soft), input rate (hard).
            for i in 0..2 {
                b.row(&st[2 + i], -0.9, 0.9, 20.0);
            }
            for i in 0..2 {
                b.row(&st[i], r[i] - 0.25, r[i] + 0.25, 20.0);
            }
            for c in 0..2 {
                let u = Expr::var(k * INPUTS + c);
                let prev = if k == 0 {
                    Expr::constant(u_prev[c])
                } else {
                    Expr::var((k - 1) * INPUTS + c)
                };
                b.row(&u.sub(&prev), -0.3, 0.3, 0.0);
            }
        }
        b.lb.iter_mut().for_each(|v| *v = -1.0);
        b.ub.iter_mut().for_each(|v| *v = 1.0);
        let mut q = b.finish(format!("double_integrator/{step:03}"), 6, step > 0);
        if step > 0 {
            let ws = shift_working_set(qp.working_set(), q.m, q.rows_per_stage);
            qp.set_working_set(&ws);
        }
        load(&q, qp)?;
        let info = qp.solve(&settings);
        anyhow::ensure!(
            info.status == QpStatus::Optimal,
            "{}: {:?}",
            q.name,
            info.status
        );
        q.x = qp.solution().iter().copied().collect();
        q.objective = info.objective + q.c0;
        let u = [q.x[0], q.x[1]];
        let next: Vec<f64> = (0..4)
            .map(|i| {
                (0..4).map(|j| am[i][j] * s[j]).sum::<f64>()
                    + (0..2).map(|c| bm[i][c] * u[c]).sum::<f64>()
                    + 0.002 * rng.normal()
            })
            .collect();
        s = next;
        u_prev = u;
        out.push(q);
    }
    Ok(())
}

/// Unicycle with first-order lags from the input features to speed and
/// turn rate: `s = [x, y, θ, v, ω]`, `u = [f_v, f_ω]`.
fn unicycle_step(s: &[f64], u: &[f64], dt: f64) -> Vec<f64> {
    let (tv, tw) = (0.3, 0.2);
    vec![
        s[0] + dt * s[3] * s[2].cos(),
        s[1] + dt * s[3] * s[2].sin(),
        s[2] + dt * s[4],
        s[3] + dt / tv * (u[0] - s[3]),
        s[4] + dt / tw * (u[1] - s[4]),
    ]
}

fn unicycle_jacobians(s: &[f64], dt: f64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (tv, tw) = (0.3, 0.2);
    let (sn, cs) = s[2].sin_cos();
    let a = vec![
        vec![1.0, 0.0, -dt * s[3] * sn, dt * cs, 0.0],
        vec![0.0, 1.0, dt * s[3] * cs, dt * sn, 0.0],
        vec![0.0, 0.0, 1.0, 0.0, dt],
        vec![0.0, 0.0, 0.0, 1.0 - dt / tv, 0.0],
        vec![0.0, 0.0, 0.0, 0.0, 1.0 - dt / tw],
    ];
    let b = vec![
        vec![0.0, 0.0],
        vec![0.0, 0.0],
        vec![0.0, 0.0],
        vec![dt / tv, 0.0],
        vec![0.0, dt / tw],
    ];
    (a, b)
}

/// Closed loop of the unicycle on `y = 1.5 sin(x / 3)`, three
/// re-linearisations per sample like the paper's SMPC.
/// The synthetic stand-in for the SMPC's QPs used before the SMPC existed.
pub fn unicycle(steps: usize, qp: &mut Solver, out: &mut Vec<QpData>) -> anyhow::Result<()> {
    let dt = 0.1;
    let v_ref = 1.2;
    // The path point, unit tangent and heading at arc-length-ish parameter p (x coordinate).
    let path = |px: f64| {
        let y = 1.5 * (px / 3.0).sin();
        let dy = 0.5 * (px / 3.0).cos();
        let nrm = (1.0 + dy * dy).sqrt();
        ([px, y], [1.0 / nrm, dy / nrm], dy.atan())
    };
    let mut s = vec![0.0, -0.3, 0.0, 0.0, 0.0];
    let mut u_guess = vec![0.0; NV];
    let mut rng = Rng(11);
    let settings = QpSettings::default();
    let mut progress = 0.0f64;
    for step in 0..steps {
        for relin in 0..3 {
            // Nominal rollout of the current guess.
            let mut s_nom = vec![s.clone()];
            for k in 0..HORIZON {
                let next = unicycle_step(&s_nom[k], &u_guess[k * INPUTS..(k + 1) * INPUTS], dt);
                s_nom.push(next);
            }
            let (mut am, mut bm) = (Vec::new(), Vec::new());
            for k in 0..HORIZON {
                let (a, b) = unicycle_jacobians(&s_nom[k], dt);
                am.push(a);
                bm.push(b);
            }
            let states = condense(&am, &bm, &s_nom, &u_guess);
            let mut b = Builder::new();
            for k in 0..HORIZON {
                let st = &states[k + 1];
                let (r, tan, heading) = path(progress + (k + 1) as f64 * dt * v_ref);
                let ex = st[0].sub(&Expr::constant(r[0]));
                let ey = st[1].sub(&Expr::constant(r[1]));
                let lateral = ey.scale(tan[0]).sub(&ex.scale(tan[1]));
                let lag = ex.scale(tan[0]).add(&ey.scale(tan[1]));
                b.square(&lateral, 0.0, 20.0);
                b.square(&lag, 0.0, 2.0);
                b.square(&st[2], heading, 1.0);
                b.square(&st[3], v_ref, 1.0);
                b.square(&st[4], 0.0, 0.05);
                // Acceleration and jerk of ξ = (v, ω) by finite differences.
                let prev = &states[k];
                for i in 3..5 {
                    let acc = st[i].sub(&prev[i]).scale(1.0 / dt);
                    b.square(&acc, 0.0, 0.05);
                    if k > 0 {
                        let pp = &states[k - 1];
                        let jerk = st[i]
                            .sub(&prev[i].scale(2.0))
                            .add(&pp[i])
                            .scale(1.0 / (dt * dt));
                        b.square(&jerk, 0.0, 0.0005);
                    }
                }
                // Stage rows: lateral error (soft), speed, turn rate, accelerations (hard).
                b.row(&lateral, -0.15, 0.15, 50.0);
                b.row(&st[3], 0.0, 1.0, 0.0);
                b.row(&st[4], -0.25, 0.25, 0.0);
                b.row(&st[3].sub(&prev[3]), -0.06, 0.06, 0.0);
                b.row(&st[4].sub(&prev[4]), -0.08, 0.08, 0.0);
            }
            b.lb.iter_mut().for_each(|v| *v = -2.0);
            b.ub.iter_mut().for_each(|v| *v = 2.0);
            let mut q = b.finish(
                format!("unicycle/{step:03}.{relin}"),
                5,
                relin == 0 && step > 0,
            );
            if q.shift {
                let ws = shift_working_set(qp.working_set(), q.m, q.rows_per_stage);
                qp.set_working_set(&ws);
            }
            load(&q, qp)?;
            let info = qp.solve(&settings);
            anyhow::ensure!(
                info.status == QpStatus::Optimal,
                "{}: {:?}",
                q.name,
                info.status
            );
            q.x = qp.solution().iter().copied().collect();
            q.objective = info.objective + q.c0;
            u_guess.clone_from(&q.x);
            out.push(q);
        }
        let u = [u_guess[0], u_guess[1]];
        s = unicycle_step(&s, &u, dt);
        s[3] += 0.002 * rng.normal();
        s[4] += 0.002 * rng.normal();
        progress += dt * s[3].max(0.0) * s[2].cos().max(0.0);
        // Shift the guess by one stage for the next sample.
        u_guess.rotate_left(INPUTS);
        let last = NV - INPUTS;
        u_guess.copy_within(last - INPUTS..last, last);
    }
    Ok(())
}

/// The QP set: `steps` samples of each closed loop, every QP the SMPC
/// solves, named `smpc/STEP.K` in the order solved: one per pass, three
/// passes per sample, and one more wherever a later pass's QP on the kept
/// Hessian was capped and solved again on a fresh one (K then reaches 3).
pub fn problem_set(steps: usize) -> anyhow::Result<Vec<QpData>> {
    let mut qp: Box<Solver> = Box::default();
    let mut out = Vec::new();
    smpc_closed_loop(steps, &mut out)?;
    double_integrator(steps, &mut qp, &mut out)?;
    Ok(out)
}

/// The SMPC's own QPs from `steps` samples of the BLR variant on the test
/// course. The controller warm-starts each pass from the previous one
/// (shifting the working set with the horizon between samples); the set
/// is marked unshifted, so the benchmark's warm runs — ours and OSQP's —
/// start every QP from the previous QP's solution as it is.
fn smpc_closed_loop(steps: usize, out: &mut Vec<QpData>) -> anyhow::Result<()> {
    use crate::learning::training::identity_blr_samples;
    use crate::running::closed_loop::controller_config;
    use crate::world::course::test_course;
    use crate::world::dataset::{generate, ChannelData, GenerateConfig};
    use crate::world::plant::{MeasurementNoise, Plant, Terrain, Vehicle};
    use infeat::blr::{NigPrior, RecursiveBlr};
    use infeat::controller::{CandidateModel, PaperController};
    use infeat::input_feature::{FeatureModel, IdentityFeature};
    use infeat::path::Path as Course;
    use infeat::{Channel, Pose, State, Twist};
    use nalgebra::{Matrix2, Vector2};

    let gen = GenerateConfig {
        samples: 5000,
        ..GenerateConfig::default()
    };
    let log = generate(&Terrain::training(), &gen)?;
    let prior = NigPrior {
        mean: Vector2::new(1.0, 0.0),
        covariance: Matrix2::identity() * 10.0,
        a: 2.0,
        b: 0.1,
    };
    let mut online = Vec::new();
    for ch in Channel::ALL {
        let samples = identity_blr_samples(&ChannelData::from_log(&log, ch));
        online.push(RecursiveBlr::from_batch(
            prior,
            crate::learning::model_set::online_forgetting(),
            samples
                .into_iter()
                .map(|([a, b], y)| (Vector2::new(a, b), y)),
        )?);
    }
    let id = FeatureModel::Identity(IdentityFeature);
    let candidate = CandidateModel {
        features: [id.clone(), id],
        online: [online[0].clone(), online[1].clone()],
        adapt: true,
    };
    let limits = [
        gen.limits
            .interval(Channel::Speed)
            .context("speed limits")?,
        gen.limits
            .interval(Channel::TurnRate)
            .context("turn-rate limits")?,
    ];
    let noise = MeasurementNoise::default();
    let course = test_course();
    let path = Course::new(&course).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    let config = controller_config::<f64, 1>(limits, &noise, Vehicle::default().latency_samples);
    let dt = config.smpc.dt;
    let mut ctrl = Box::new(
        PaperController::<f64, 1>::new(config, [candidate], path)
            .map_err(|e| anyhow::anyhow!("{e}"))?,
    );
    let start = State {
        pose: Pose {
            x: course[0][0],
            y: course[0][1],
            theta: 0.0,
        },
        twist: Twist::default(),
    };
    let mut plant = Plant::checked(Vehicle::default(), Terrain::test(), start, noise, 11)?;
    for step in 0..steps {
        let measured = plant.measure();
        let mut solved = 0usize;
        let report = ctrl.step_observed(&measured, |qp| {
            out.push(record(qp, format!("smpc/{step:03}.{solved}")));
            solved += 1;
        });
        plant.step(
            Twist {
                v: report.command.v,
                omega: report.command.omega,
            },
            dt,
        );
    }
    Ok(())
}

/// One of the SMPC's QPs as it stands before its solve, solved again here
/// for the reference solution.
fn record(qp: &DenseQp<f64, 60, 90>, name: String) -> QpData {
    let (n, m) = (qp.n(), qp.rows());
    let mut copy: Box<DenseQp<f64, 60, 90>> = Box::new(qp.clone());
    let info = copy.solve(&QpSettings::default());
    QpData {
        name,
        n,
        m,
        h: (0..n)
            .map(|i| (0..n).map(|j| qp.h[(i, j)]).collect())
            .collect(),
        g: (0..n).map(|i| qp.g[i]).collect(),
        c0: 0.0,
        a: (0..m)
            .map(|r| (0..n).map(|c| qp.a[(r, c)]).collect())
            .collect(),
        bl: (0..m).map(|r| qp.bl[r]).collect(),
        bu: (0..m).map(|r| qp.bu[r]).collect(),
        lb: (0..n).map(|i| qp.lb[i]).collect(),
        ub: (0..n).map(|i| qp.ub[i]).collect(),
        soft: (0..m).map(|r| qp.soft[r]).collect(),
        // Rows are family-major (lateral, speed, turn rate), not stage-major;
        // the set is marked unshifted, so this only labels the data.
        rows_per_stage: 3,
        shift: false,
        x: copy.solution().iter().take(n).copied().collect(),
        objective: info.objective,
        infeat_us: f64::NAN,
        infeat_warm_us: f64::NAN,
    }
}

// ---------------------------------------------------------------------------
// The peers' form: variables z = (x, s), one slack per soft row.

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

// ---------------------------------------------------------------------------
// Running and timing.

/// Median of up to [`REPEATS`] timed runs; runs stop early once 50 ms
/// have been spent, so slow peers are timed fewer times (at least once).
fn time_us<R>(mut f: impl FnMut() -> R) -> (f64, R) {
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

/// Ours, cold (`warm = false`) or warm started along the sequence.
fn run_ours(set: &[QpData], warm: bool) -> anyhow::Result<Run> {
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

/// Counts of active constraints in our solutions, for the report.
fn active_counts(set: &[QpData]) -> anyhow::Result<Vec<usize>> {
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

fn rel_gap(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-9)
}

fn stats_u32(v: &[u32]) -> (f64, f64, u32) {
    let mut f: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
    let mean = f.iter().sum::<f64>() / f.len().max(1) as f64;
    let max = v.iter().copied().max().unwrap_or(0);
    (median(&mut f), mean, max)
}

/// The `qp` section of `bench.json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// QPs in the set.
    pub problems: usize,
    /// Ours cold, median µs.
    pub infeat_us_p50: f64,
    /// Ours warm started along the sequence, median µs.
    pub infeat_warm_us_p50: f64,
    /// Clarabel (cold, no warm start), median µs.
    pub clarabel_us_p50: f64,
    /// OSQP warm started along the sequence, median µs (its best case).
    pub osqp_us_p50: f64,
    /// OSQP cold (setup + solve), median µs.
    pub osqp_cold_us_p50: f64,
    /// Ours warm / the fastest peer (any mode).
    pub ratio_vs_best_peer: f64,
    /// Ours cold / the fastest peer.
    pub ratio_cold_vs_best_peer: f64,
    /// Largest relative gap of our objective to Clarabel run to 1e-10.
    pub max_rel_objective_gap: f64,
    /// Same for Clarabel at 1e-6.
    pub clarabel_max_rel_objective_gap: f64,
    /// Same for OSQP (warm) at 1e-6.
    pub osqp_max_rel_objective_gap: f64,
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
    pub daqp: Option<Vec<super::daqp::Family>>,
}

/// DAQP on the exported problems in `dir` (see [`super::daqp`]), against
/// our objectives and times in `set`; `None` with the reason printed where
/// DAQP is not installed (an error under `CI=true`).
fn against_daqp(dir: &Path, set: &[QpData]) -> anyhow::Result<Option<Vec<super::daqp::Family>>> {
    use super::daqp;
    if let Some(why) = daqp::missing() {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            anyhow::bail!("{why} (required in CI)");
        }
        eprintln!("  DAQP skipped: {why}");
        return Ok(None);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let entries = daqp::solve_exported(&root, dir, REPEATS)?;
    if entries.len() != set.len() {
        anyhow::bail!(
            "{} returned {} problems for {}",
            daqp::SCRIPT,
            entries.len(),
            set.len()
        );
    }
    let column = |f: fn(&QpData) -> f64| set.iter().map(f).collect::<Vec<_>>();
    Ok(Some(daqp::compare(
        &entries,
        &column(|d| d.objective),
        &column(|d| d.infeat_us),
        &column(|d| d.infeat_warm_us),
    )))
}

/// Runs the QP benchmark and writes `out/bench.json` (its `qp` section) and
/// `out/qp/NNN.json`.
///
/// `INFEAT_QP_BENCH_STEPS` (default 100) sets the samples per closed loop.
pub fn run(out: &Path) -> anyhow::Result<()> {
    let steps = std::env::var("INFEAT_QP_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    run_with(out, steps)
}

/// [`run`] with `steps` samples of each closed loop.
pub fn run_with(out: &Path, steps: usize) -> anyhow::Result<()> {
    let t = Instant::now();
    let mut set = problem_set(steps)?;
    eprintln!("  QP set recorded in {:.1} s", t.elapsed().as_secs_f64());
    let forms: Vec<PeerForm> = set.iter().map(PeerForm::new).collect();
    eprintln!(
        "{} QPs: {} variables, {}–{} rows",
        set.len(),
        NV,
        set.iter().map(|d| d.m).min().unwrap_or(0),
        set.iter().map(|d| d.m).max().unwrap_or(0)
    );

    let clock = Instant::now();
    let lap = |what: &str| eprintln!("  {what} done at {:.1} s", clock.elapsed().as_secs_f64());
    let reference = run_clarabel(&forms, &set, 1e-10, false);
    lap("Clarabel reference (1e-10)");
    let ours_cold = run_ours(&set, false)?;
    let ours_warm = run_ours(&set, true)?;
    lap("infeat");
    let clarabel = run_clarabel(&forms, &set, PEER_TOLERANCE, true);
    lap("Clarabel");
    let osqp_warm = run_osqp_warm(&forms, &set)?;
    lap("OSQP warm");
    let osqp_cold = run_osqp_cold(&forms, &set)?;
    lap("OSQP cold");

    let gap = |r: &Run| {
        r.objective
            .iter()
            .zip(&reference.objective)
            .map(|(a, b)| rel_gap(*a, *b))
            .fold(0.0f64, f64::max)
    };
    let p50 = |r: &Run| median(&mut r.us.clone());
    let best_peer = p50(&clarabel).min(p50(&osqp_warm)).min(p50(&osqp_cold));
    let active = active_counts(&set)?;
    let mut active_f: Vec<f64> = active.iter().map(|&c| c as f64).collect();
    let summary = Summary {
        problems: set.len(),
        infeat_us_p50: p50(&ours_cold),
        infeat_warm_us_p50: p50(&ours_warm),
        clarabel_us_p50: p50(&clarabel),
        osqp_us_p50: p50(&osqp_warm),
        osqp_cold_us_p50: p50(&osqp_cold),
        ratio_vs_best_peer: p50(&ours_warm) / best_peer,
        ratio_cold_vs_best_peer: p50(&ours_cold) / best_peer,
        max_rel_objective_gap: gap(&ours_warm).max(gap(&ours_cold)),
        clarabel_max_rel_objective_gap: gap(&clarabel),
        osqp_max_rel_objective_gap: gap(&osqp_warm),
        iterations: [
            ("infeat_cold", stats_u32(&ours_cold.iterations)),
            ("infeat_warm", stats_u32(&ours_warm.iterations)),
            ("clarabel", stats_u32(&clarabel.iterations)),
            ("osqp_warm", stats_u32(&osqp_warm.iterations)),
            ("osqp_cold", stats_u32(&osqp_cold.iterations)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
        infeat_warm_us_p95_max: tail(&ours_warm.us),
        infeat_us_p95_max: tail(&ours_cold.us),
        warm_more_iterations_than_cold: ours_warm
            .iterations
            .iter()
            .zip(&ours_cold.iterations)
            .filter(|(w, c)| w > c)
            .count(),
        active_constraints: (
            median(&mut active_f),
            active.iter().copied().max().unwrap_or(0),
        ),
        failures: [
            ("infeat_cold", ours_cold.failures),
            ("infeat_warm", ours_warm.failures),
            ("clarabel", clarabel.failures),
            ("clarabel_reference", reference.failures),
            ("osqp_warm", osqp_warm.failures),
            ("osqp_cold", osqp_cold.failures),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
        daqp: None,
    };
    let mut summary = summary;

    println!(
        "QP benchmark: {} problems, n = {NV}, median over the set, {REPEATS} runs per QP",
        summary.problems
    );
    println!(
        "{:<26} {:>12} {:>10} {:>10} {:>14}",
        "solver", "p50 [µs]", "iters p50", "iters max", "max rel gap"
    );
    let line = |name: &str, r: &Run| {
        let (ip50, _, imax) = stats_u32(&r.iterations);
        println!(
            "{:<26} {:>12.1} {:>10.0} {:>10} {:>14.2e}",
            name,
            p50(r),
            ip50,
            imax,
            gap(r)
        );
    };
    line("infeat cold", &ours_cold);
    line("infeat warm", &ours_warm);
    line("clarabel (1e-6)", &clarabel);
    line("osqp warm (1e-6, polish)", &osqp_warm);
    line("osqp cold (1e-6, polish)", &osqp_cold);
    println!(
        "ratio ours warm / best peer = {:.4}   (cold: {:.4});   active constraints p50 {} max {}",
        summary.ratio_vs_best_peer,
        summary.ratio_cold_vs_best_peer,
        summary.active_constraints.0,
        summary.active_constraints.1
    );
    println!(
        "infeat warm p95 {:.1} µs, max {:.1} µs; cold p95 {:.1} µs, max {:.1} µs; warm needed more iterations than cold on {} of {}",
        summary.infeat_warm_us_p95_max.0,
        summary.infeat_warm_us_p95_max.1,
        summary.infeat_us_p95_max.0,
        summary.infeat_us_p95_max.1,
        summary.warm_more_iterations_than_cold,
        summary.problems
    );
    println!("failures: {:?}", summary.failures);

    fs::create_dir_all(out.join("qp")).with_context(|| format!("creating {}", out.display()))?;
    for (i, d) in set.iter_mut().enumerate() {
        d.infeat_us = ours_cold.us[i];
        d.infeat_warm_us = ours_warm.us[i];
    }
    for (i, d) in set.iter().enumerate() {
        let path = out.join("qp").join(format!("{i:03}.json"));
        fs::write(&path, serde_json::to_string(d)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    summary.daqp = against_daqp(&out.join("qp"), &set)?;
    if let Some(families) = &summary.daqp {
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
    let bench_path = out.join("bench.json");
    let mut root: serde_json::Value = fs::read_to_string(&bench_path)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .filter(|v: &serde_json::Value| v.is_object())
        .unwrap_or_else(|| serde_json::json!({}));
    root["qp"] = serde_json::to_value(&summary)?;
    fs::write(&bench_path, serde_json::to_string_pretty(&root)?)
        .with_context(|| format!("writing {}", bench_path.display()))?;
    println!(
        "wrote {} and {}/qp/000..{:03}.json",
        bench_path.display(),
        out.display(),
        set.len().saturating_sub(1)
    );
    Ok(())
}

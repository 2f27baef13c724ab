//! The QP set's two families, each recorded from a closed loop: the SMPC's
//! own QPs and a planar double integrator's.

// Matrix code indexes several arrays with one loop variable; iterator
// chains would hide the algebra.
#![allow(clippy::needless_range_loop)]

use anyhow::Context;
use infeat::blr::{NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, PaperController};
use infeat::input_feature::{FeatureModel, IdentityFeature};
use infeat::path::Path as Course;
use infeat::qp::{DenseQp, QpSettings, QpStatus};
use infeat::{Channel, Pose, State, Twist};
use nalgebra::{Matrix2, Vector2};

use super::condense::{condense, Builder, Expr};
use super::data::{QpData, Solver, HORIZON, INPUTS, NV};
use super::solve::{load, shift_working_set};
use crate::learning::training::identity_blr_samples;
use crate::running::closed_loop::controller_config;
use crate::world::course::test_course;
use crate::world::dataset::{channel_limits, generate, ChannelData, GenerateConfig};
use crate::world::plant::{MeasurementNoise, Plant, Terrain, Vehicle};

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
        channel_limits(&gen.limits, Channel::Speed).context("speed limits")?,
        channel_limits(&gen.limits, Channel::TurnRate).context("turn-rate limits")?,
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

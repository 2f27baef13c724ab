//! `infeat-sim bench controller`: the per-sample cost of the whole
//! controller (BLR update, model selection, SMPC with 3 re-linearisations,
//! inverse) in a closed-loop run of the paper's MM variant with two
//! candidate models, in `f64` and `f32`, over at least 10 000 steps.
//!
//! The learned share (`learned_us`) replays each step's network work — the
//! learned candidate's feature of the last command, the active pair's
//! reachable interval and refined inverse — alone and timed, to set beside
//! the paper's 4.1–6.5 ms for the same part.

use std::path::Path;

use infeat::controller::PaperController;
use infeat::Scalar;
use serde_json::json;

use super::write_section;
use crate::learning::model_set::ModelSet;
use crate::learning::training::{train, EpochReport, TrainConfig};
use crate::running::closed_loop::{run, RunConfig};
use crate::world::course::test_course;
use crate::world::dataset::{generate, GenerateConfig};
use crate::world::plant::{PlantConfig, Terrain};
use crate::world::stats::nearest_rank;

/// Steps measured per scalar type.
pub const MIN_STEPS: usize = 10_000;

/// Trains the models, runs the closed loop in both scalars and writes the
/// `controller` (f64) and `controller_f32` sections of `DIR/bench.json`.
pub fn run_bench(out: &Path) -> anyhow::Result<()> {
    let gen = GenerateConfig::default();
    eprintln!(
        "bench controller: generating {} training samples on the training terrain",
        gen.samples
    );
    let log = generate(&Terrain::training(), &gen)?;
    let tc = TrainConfig::default();
    eprintln!(
        "bench controller: training the input-feature pairs ({} + {} epochs per channel)",
        tc.epochs, tc.inverse_epochs
    );
    let progress = |r: &EpochReport| {
        if r.epoch % 50 == 0 || r.epoch == r.epochs {
            eprintln!(
                "  {:?} {} epoch {}/{}: train L1 {:.4}, validation L1 {:.4}",
                r.channel, r.role, r.epoch, r.epochs, r.train_loss, r.validation_loss
            );
        }
    };
    let trained = train(&log, &tc, &progress)?;
    let models = ModelSet::new(
        trained,
        &log,
        gen.limits,
        crate::learning::model_set::online_forgetting(),
    )?;
    let limits = models.command_limits::<f64>()?;
    let candidates = [models.identity_candidate(), models.learned_candidate(true)];
    let plant = PlantConfig::default();
    let cfg = RunConfig::on(&plant, plant.terrains.test.clone(), test_course(), 3000, 7);

    let f64_section = measure::<f64>(&candidates, limits, &cfg, "f64")?;
    let f32_section = measure::<f32>(&candidates, limits, &cfg, "f32")?;
    println!(
        "{:<8} {:>10} {:>10} {:>10} {:>14} {:>12} {:>11} {:>18}",
        "scalar",
        "p50 µs",
        "p99 µs",
        "max µs",
        "learned p50",
        "state bytes",
        "warm held",
        "load before/after"
    );
    let num = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    for s in [&f64_section, &f32_section] {
        println!(
            "{:<8} {:>10.1} {:>10.1} {:>10.1} {:>14.2} {:>12} {:>4.0} %/{:>3.0} % {:>8.2}/{:.2}",
            s["scalar"].as_str().unwrap_or("?"),
            num(s, "step_us_p50"),
            num(s, "step_us_p99"),
            num(s, "step_us_max"),
            num(s, "learned_us_p50"),
            s["state_bytes"].as_u64().unwrap_or(0),
            100.0 * num(s, "warm_start_held_first_pass"),
            100.0 * num(s, "warm_start_held_later_passes"),
            s["load_average_before"][0].as_f64().unwrap_or(f64::NAN),
            s["load_average_after"][0].as_f64().unwrap_or(f64::NAN),
        );
    }
    write_section(out, "controller", f64_section)?;
    write_section(out, "controller_f32", f32_section)?;
    eprintln!(
        "bench controller: wrote {}",
        out.join("bench.json").display()
    );
    Ok(())
}

/// The machine's 1, 5 and 15 minute load averages (`/proc/loadavg`), to
/// read beside the times; `null` where there is no such file.
fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|x| x.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

fn measure<T: Scalar>(
    candidates: &[infeat::controller::CandidateModel<f64>; 2],
    limits: [infeat::Interval<f64>; 2],
    cfg: &RunConfig,
    scalar: &str,
) -> anyhow::Result<serde_json::Value> {
    let mut cands = candidates.clone();
    let mut step_us = Vec::new();
    let mut learned_us = Vec::new();
    let (mut laps, mut optimal, mut switches, mut qp_iterations) = (0usize, 0usize, 0usize, 0u64);
    // [held, solved] for pass 0 (warm from the last sample, shifted) and
    // the passes after it (warm from the pass before).
    let (mut first_pass, mut later_passes) = ([0u64; 2], [0u64; 2]);
    let mut refreshes = 0u64;
    // Samples whose QP work budget ran out, and the largest QP work.
    let (mut budget_spent, mut qp_work_max) = (0usize, 0u32);
    let load_before = load_average();
    while step_us.len() < MIN_STEPS {
        let lap_cfg = RunConfig {
            seed: cfg.seed + laps as u64,
            ..cfg.clone()
        };
        let (log, adapted) = run::<T, 2>(&cands, limits, &lap_cfg)?;
        cands = adapted;
        laps += 1;
        for r in &log {
            step_us.push(r.step_us);
            learned_us.push(r.learned_us);
            optimal += usize::from(r.report.mode == infeat::controller::StepMode::Optimal);
            switches += usize::from(r.report.switched.is_some());
            qp_iterations += r.report.smpc.map_or(0, |i| u64::from(i.qp_iterations));
            if let Some(i) = r.report.smpc {
                refreshes += u64::from(i.hessian_refreshes);
                budget_spent += usize::from(i.budget_spent);
                qp_work_max = qp_work_max.max(i.qp_work);
                for pass in 0..i.passes.min(8) {
                    let held = u64::from(i.warm_start_held >> pass & 1);
                    let tally = if pass == 0 {
                        &mut first_pass
                    } else {
                        &mut later_passes
                    };
                    tally[0] += held;
                    tally[1] += 1;
                }
            }
        }
        eprintln!(
            "bench controller ({scalar}): lap {laps}, {} steps so far",
            step_us.len()
        );
    }
    let n = step_us.len();
    let share = |t: [u64; 2]| t[0] as f64 / t[1].max(1) as f64;
    Ok(json!({
        "load_average_before": load_before,
        "load_average_after": load_average(),
        "warm_start_held_first_pass": share(first_pass),
        "warm_start_held_later_passes": share(later_passes),
        "hessian_refreshes_per_later_pass": share([refreshes, later_passes[1]]),
        "horizon": crate::running::closed_loop::HORIZON,
        "relinearisations": infeat::smpc::SmpcConfig::<T>::default().relinearisations,
        "steps": n,
        "laps": laps,
        "optimal_steps": optimal,
        "model_switches": switches,
        "qp_iterations_mean": qp_iterations as f64 / n as f64,
        "qp_work_max": qp_work_max,
        "budget_spent_steps": budget_spent,
        "step_us_p50": nearest_rank(&mut step_us, 0.50),
        "step_us_p99": nearest_rank(&mut step_us, 0.99),
        "step_us_max": nearest_rank(&mut step_us, 1.0),
        "learned_us_p50": nearest_rank(&mut learned_us, 0.50),
        "state_bytes": core::mem::size_of::<PaperController<T, 2>>(),
        "scalar": scalar,
    }))
}

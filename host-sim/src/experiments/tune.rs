//! `infeat-sim tune`: the SMPC's cost weights searched on a scenario, so
//! that nobody has to hand-tune an MPC.
//!
//! The search is a small CMA-ES (Hansen, *The CMA Evolution Strategy: A
//! Tutorial*, 2016: weighted recombination, cumulative step-size adaptation,
//! rank-one and rank-μ covariance updates) over the logarithms of six
//! factors on the first-guess weights [`BASE`] — contouring, heading, speed
//! (with turn rate), acceleration, jerk (both channels each) and terminal —
//! within `e^±4`, starting from the first guesses, so that a tune does not
//! depend on what the defaults are today. A sample outside the box is
//! driven at its projection onto the box, with a penalty of `10⁻³` per
//! squared unit outside, and enters the search's updates where it was drawn. Written here rather than taken from the `cmaes` crate (0.2.2),
//! which would bring a second nalgebra (0.33), rand (0.8), statrs and rayon
//! into the build for a six-dimensional search; this one draws from the
//! simulator's seeded ChaCha8 generator, so a tune is a deterministic
//! function of its seed.
//!
//! Every candidate drives every seed of the scenario (the same seeds for
//! all: common random numbers, so that differences are the weights'); its
//! objective is `mean lateral RMS (m) + time_weight · mean lap time (s)`,
//! plus one metre per lap not completed and a centimetre per sample with a
//! state constraint violated. The report lists every evaluation, the front
//! of lateral RMS against lap time among the completed ones, and the best.

use nalgebra::{SMatrix, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use infeat::smpc::CostWeights;

use crate::running::scenario::Prepared;
use crate::world::progress::Progress;

/// Dimensions of the search.
pub const DIM: usize = 6;
/// Names of the searched factors, in order.
pub const FACTORS: [&str; DIM] = [
    "contouring",
    "heading",
    "speed",
    "accel",
    "jerk",
    "terminal",
];
/// Bound on each log factor.
pub const LOG_BOUND: f64 = 4.0;

/// The weights the search scales: the SMPC's first guesses, before any tune.
pub const BASE: CostWeights<f64> = CostWeights {
    contouring: 20.0,
    lag: 2.0,
    heading: 2.0,
    speed: 2.0,
    turn_rate: 0.2,
    accel: [0.5, 0.5],
    jerk: [0.02, 0.02],
    terminal: 5.0,
};

/// Settings of a tune.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TuneConfig {
    /// Generations of the search.
    pub generations: usize,
    /// Candidates per generation (`0`: CMA-ES's default, `4 + ⌊3 ln n⌋` = 9).
    pub population: usize,
    /// Initial step size in log factors.
    pub sigma: f64,
    /// Metres of lateral RMS one second of lap time is worth.
    pub time_weight: f64,
    /// Seed of the search.
    pub seed: u64,
}

impl Default for TuneConfig {
    /// 8 generations of 9 (72 evaluations), σ₀ = 0.7, 1 mm per 2 s.
    fn default() -> Self {
        Self {
            generations: 8,
            population: 0,
            sigma: 0.7,
            time_weight: 0.0005,
            seed: 1,
        }
    }
}

/// The log factors of `w` on [`BASE`] (of the contouring, heading, speed,
/// first acceleration, first jerk and terminal weights).
pub fn factors_of(w: &CostWeights<f64>) -> [f64; DIM] {
    let d = BASE;
    [
        (w.contouring / d.contouring).ln(),
        (w.heading / d.heading).ln(),
        (w.speed / d.speed).ln(),
        (w.accel[0] / d.accel[0]).ln(),
        (w.jerk[0] / d.jerk[0]).ln(),
        (w.terminal / d.terminal).ln(),
    ]
}

/// One evaluated candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// Generation (0 for the defaults).
    pub generation: usize,
    /// The log factors on [`BASE`] driven (within the box).
    pub log_factors: [f64; DIM],
    /// The weights driven.
    pub weights: CostWeights<f64>,
    /// Laps completed, of the scenario's seeds.
    pub completed: usize,
    /// Seeds driven.
    pub laps: usize,
    /// Mean lateral RMS, m.
    pub lateral_rms_m: f64,
    /// Mean lap time, s.
    pub time_s: f64,
    /// Samples with a state constraint violated, summed over the laps.
    pub violations: usize,
    /// The objective (lower is better).
    pub objective: f64,
}

/// What a tune found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneOutcome {
    /// The settings.
    pub config: TuneConfig,
    /// The default weights' evaluation.
    pub default: Evaluation,
    /// The best evaluation (the defaults if nothing beat them).
    pub best: Evaluation,
    /// Every evaluation, in order.
    pub evaluations: Vec<Evaluation>,
    /// The completed evaluations that no other beats in both lateral RMS
    /// and lap time, by lap time.
    pub front: Vec<Evaluation>,
}

/// [`BASE`] scaled by `e^x` per factor.
pub fn weights_of(x: &[f64; DIM]) -> CostWeights<f64> {
    let d = BASE;
    let f = x.map(f64::exp);
    CostWeights {
        contouring: d.contouring * f[0],
        lag: d.lag,
        heading: d.heading * f[1],
        speed: d.speed * f[2],
        turn_rate: d.turn_rate * f[2],
        accel: d.accel.map(|a| a * f[3]),
        jerk: d.jerk.map(|j| j * f[4]),
        terminal: d.terminal * f[5],
    }
}

fn evaluate(
    prepared: &Prepared,
    config: &TuneConfig,
    generation: usize,
    weights: CostWeights<f64>,
    x: [f64; DIM],
    penalty: f64,
) -> anyhow::Result<Evaluation> {
    let runs = prepared.drive(&weights)?;
    let n = runs.len().max(1) as f64;
    let completed = runs.iter().filter(|r| r.completed).count();
    let violations = runs.iter().map(|r| r.constraint_violations).sum();
    let lateral_rms_m = runs.iter().map(|r| r.lateral_rms_m).sum::<f64>() / n;
    let time_s = runs.iter().map(|r| r.time_s).sum::<f64>() / n;
    let objective = lateral_rms_m
        + config.time_weight * time_s
        + (runs.len() - completed) as f64
        + 0.01 * violations as f64
        + penalty;
    Ok(Evaluation {
        generation,
        log_factors: x,
        weights,
        completed,
        laps: runs.len(),
        lateral_rms_m,
        time_s,
        violations,
        objective: if objective.is_finite() {
            objective
        } else {
            f64::INFINITY
        },
    })
}

/// Evaluates `xs` on two threads, in order.
fn evaluate_all(
    prepared: &Prepared,
    config: &TuneConfig,
    generation: usize,
    xs: &[[f64; DIM]],
    progress: &Progress,
) -> anyhow::Result<Vec<Evaluation>> {
    let half = xs.len().div_ceil(2);
    let run = |chunk: &[[f64; DIM]]| -> anyhow::Result<Vec<Evaluation>> {
        chunk
            .iter()
            .map(|x| {
                let inside: [f64; DIM] =
                    std::array::from_fn(|i| x[i].clamp(-LOG_BOUND, LOG_BOUND));
                let outside: f64 = x.iter().zip(&inside).map(|(a, b)| (a - b) * (a - b)).sum();
                let e = evaluate(
                    prepared,
                    config,
                    generation,
                    weights_of(&inside),
                    inside,
                    1e-3 * outside,
                )?;
                progress.inc(|| {
                    format!(
                        "generation {generation}: objective {:.5} (lateral RMS {:.4} m, lap {:.1} s, {}/{} laps)",
                        e.objective, e.lateral_rms_m, e.time_s, e.completed, e.laps
                    )
                });
                Ok(e)
            })
            .collect()
    };
    let (a, b) = xs.split_at(half.min(xs.len()));
    let (first, second) = std::thread::scope(|s| {
        let h = s.spawn(|| run(b));
        (run(a), h.join())
    });
    let mut out = first?;
    out.extend(second.map_err(|_| anyhow::anyhow!("a tuning thread panicked"))??);
    Ok(out)
}

/// Searches the weights on `prepared` (see the [module docs](self)).
pub fn tune(prepared: &Prepared, config: &TuneConfig) -> anyhow::Result<TuneOutcome> {
    let n = DIM as f64;
    let lambda = if config.population == 0 {
        4 + (3.0 * n.ln()).floor() as usize
    } else {
        config.population.max(2)
    };
    let mu = lambda / 2;
    let raw: Vec<f64> = (0..mu)
        .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - ((i + 1) as f64).ln())
        .collect();
    let total: f64 = raw.iter().sum();
    let w: Vec<f64> = raw.iter().map(|r| r / total).collect();
    let mu_eff = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
    let c_sigma = (mu_eff + 2.0) / (n + mu_eff + 5.0);
    let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (n + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
    let c_c = (4.0 + mu_eff / n) / (n + 4.0 + 2.0 * mu_eff / n);
    let c_1 = 2.0 / ((n + 1.3).powi(2) + mu_eff);
    let c_mu = (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((n + 2.0).powi(2) + mu_eff));
    let chi_n = n.sqrt() * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n));

    let progress = Progress::new("tune", (1 + config.generations * lambda) as u64);
    let defaults = infeat::smpc::SmpcConfig::<f64>::default().weights;
    let default = evaluate(prepared, config, 0, defaults, factors_of(&defaults), 0.0)?;
    progress.inc(|| format!("the defaults: objective {:.5}", default.objective));
    let mut evaluations = vec![default.clone()];
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut mean = SVector::<f64, DIM>::zeros();
    let mut sigma = config.sigma;
    let mut cov = SMatrix::<f64, DIM, DIM>::identity();
    let (mut p_sigma, mut p_c) = (SVector::<f64, DIM>::zeros(), SVector::<f64, DIM>::zeros());
    for g in 1..=config.generations {
        let eig = cov.symmetric_eigen();
        let d = eig.eigenvalues.map(|e| e.max(1e-20).sqrt());
        let b = eig.eigenvectors;
        let inv_sqrt = b * SMatrix::from_diagonal(&d.map(|x| 1.0 / x)) * b.transpose();
        let xs: Vec<SVector<f64, DIM>> = (0..lambda)
            .map(|_| {
                let z = SVector::<f64, DIM>::from_fn(|_, _| StandardNormal.sample(&mut rng));
                mean + (b * d.component_mul(&z)) * sigma
            })
            .collect();
        let drawn: Vec<[f64; DIM]> = xs.iter().map(|x| std::array::from_fn(|i| x[i])).collect();
        let gen = evaluate_all(prepared, config, g, &drawn, &progress)?;
        evaluations.extend(gen.iter().cloned());
        // Ranked by objective; the updates use the points as drawn.
        let mut order: Vec<usize> = (0..gen.len()).collect();
        order.sort_by(|&a, &b| gen[a].objective.total_cmp(&gen[b].objective));
        let ranked: Vec<SVector<f64, DIM>> = order.iter().map(|&i| xs[i]).collect();
        let old = mean;
        mean = SVector::zeros();
        for (wi, x) in w.iter().zip(&ranked) {
            mean += x * *wi;
        }
        let y_w = (mean - old) / sigma;
        p_sigma = p_sigma * (1.0 - c_sigma)
            + inv_sqrt * y_w * (c_sigma * (2.0 - c_sigma) * mu_eff).sqrt();
        let norm = p_sigma.norm() / (1.0 - (1.0 - c_sigma).powi(2 * g as i32)).sqrt();
        let h_sigma = if norm < (1.4 + 2.0 / (n + 1.0)) * chi_n {
            1.0
        } else {
            0.0
        };
        p_c = p_c * (1.0 - c_c) + y_w * (h_sigma * (c_c * (2.0 - c_c) * mu_eff).sqrt());
        let mut rank_mu = SMatrix::<f64, DIM, DIM>::zeros();
        for (wi, x) in w.iter().zip(&ranked) {
            let y = (x - old) / sigma;
            rank_mu += y * y.transpose() * *wi;
        }
        cov = cov * (1.0 - c_1 - c_mu)
            + (p_c * p_c.transpose() + cov * ((1.0 - h_sigma) * c_c * (2.0 - c_c))) * c_1
            + rank_mu * c_mu;
        cov = (cov + cov.transpose()) * 0.5;
        sigma *= ((c_sigma / d_sigma) * (p_sigma.norm() / chi_n - 1.0)).exp();
    }
    let best = evaluations
        .iter()
        .min_by(|a, b| a.objective.total_cmp(&b.objective))
        .cloned()
        .unwrap_or_else(|| default.clone());
    let front = front(&evaluations);
    Ok(TuneOutcome {
        config: *config,
        default,
        best,
        evaluations,
        front,
    })
}

/// The completed evaluations no other completed one beats in both lateral
/// RMS and lap time, by lap time.
pub fn front(evaluations: &[Evaluation]) -> Vec<Evaluation> {
    let done: Vec<Evaluation> = evaluations
        .iter()
        .filter(|e| e.completed == e.laps)
        .cloned()
        .collect();
    crate::running::metrics::time_accuracy_front(&done, |e| (e.time_s, e.lateral_rms_m))
}

/// The tune's report as Markdown.
pub fn report(outcome: &TuneOutcome, scenario: &str) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "# infeat tune: {scenario}\n\nCMA-ES over the log factors of {} on the first-guess weights (within e^±{}), {} generations, seed {}; objective = mean lateral RMS + {} · mean lap time (+1 per lap not completed, +0.01 per violated sample), the same plant seeds for every candidate.\n\n",
        FACTORS.join(", "),
        LOG_BOUND,
        outcome.config.generations,
        outcome.config.seed,
        outcome.config.time_weight
    );
    let row = |s: &mut String, what: &str, e: &Evaluation| {
        let _ = writeln!(
            s,
            "| {what} | {} | {:.5} | {:.4} | {:.1} | {}/{} | {} |",
            e.generation,
            e.objective,
            e.lateral_rms_m,
            e.time_s,
            e.completed,
            e.laps,
            e.log_factors
                .iter()
                .map(|x| format!("{:.2}", x.exp()))
                .collect::<Vec<_>>()
                .join(" · ")
        );
    };
    s.push_str("| | generation | objective | lateral RMS (m) | lap time (s) | laps | factors on the first guesses (contouring · heading · speed · accel · jerk · terminal) |\n|---|---|---|---|---|---|---|\n");
    row(&mut s, "defaults", &outcome.default);
    row(&mut s, "best", &outcome.best);
    let _ = writeln!(
        s,
        "\nThe best is {:.1} % {} than the defaults in the objective.\n\n## Front of lateral RMS against lap time\n",
        100.0 * (outcome.best.objective - outcome.default.objective).abs() / outcome.default.objective,
        if outcome.best.objective < outcome.default.objective { "lower" } else { "no lower" }
    );
    s.push_str("| | generation | objective | lateral RMS (m) | lap time (s) | laps | factors |\n|---|---|---|---|---|---|---|\n");
    for e in &outcome.front {
        row(&mut s, "", e);
    }
    s
}

/// `infeat-sim tune --scenario FILE --out DIR`: tunes and writes
/// `DIR/weights.toml` (the best weights, which `run`, `demo` and `node`
/// take with `--weights`), `DIR/tune.json` (every evaluation) and
/// `DIR/report.md`.
pub fn tune_job(
    scenario: &std::path::Path,
    out: &std::path::Path,
    config: &TuneConfig,
) -> anyhow::Result<()> {
    use anyhow::Context;
    let s = crate::running::scenario::Scenario::load(scenario)?;
    eprintln!(
        "tune: preparing {} ({}, {} seeds)",
        s.name,
        s.variant,
        s.seeds.len()
    );
    let prepared = s.prepare()?;
    let outcome = tune(&prepared, config)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let write = |name: &str, text: String| -> anyhow::Result<()> {
        let p = out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    write(
        "weights.toml",
        format!(
            "# SMPC cost weights from `infeat-sim tune` on the scenario {:?}:\n# objective {:.5} against {:.5} with the defaults.\n{}",
            s.name,
            outcome.best.objective,
            outcome.default.objective,
            crate::running::scenario::WeightsFile::to_toml(&outcome.best.weights)?
        ),
    )?;
    write("tune.json", serde_json::to_string_pretty(&outcome)?)?;
    let report = report(&outcome, &s.name);
    write("report.md", report.clone())?;
    print!("{report}");
    println!("tune: wrote {}", out.join("weights.toml").display());
    Ok(())
}

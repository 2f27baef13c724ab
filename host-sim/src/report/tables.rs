//! The Markdown of `report.md`: accuracy and comparison tables, the paper's
//! findings checked on a run, the comparison over seeds, and the report
//! that puts them together.

use std::fmt::Write as _;

use crate::learning::training::{ModelAccuracy, Percentiles};

use super::format_value;
use crate::running::metrics::RunSummary;

/// The paper's Sec. IV-B percentiles (50/75/95), speed then turn rate:
/// forward, inverse, round trip.
pub const PAPER_ACCURACY: [[[f64; 3]; 3]; 2] = [
    [
        [0.074, 0.14, 0.29],
        [0.014, 0.017, 0.045],
        [0.007, 0.017, 0.036],
    ],
    [
        [0.064, 0.12, 0.23],
        [0.003, 0.005, 0.011],
        [0.003, 0.006, 0.011],
    ],
];

fn pct(p: &Percentiles) -> String {
    format!("{:.4} / {:.4} / {:.4}", p.p50, p.p75, p.p95)
}

fn pct3(p: &[f64; 3]) -> String {
    format!("{} / {} / {}", p[0], p[1], p[2])
}

/// A Markdown table of accuracy beside the paper's numbers.
pub fn accuracy_table(accuracy: &ModelAccuracy) -> String {
    let mut s = String::from(
        "| channel | error | this run: p50 / p75 / p95 | paper: p50 / p75 / p95 | unit |\n| --- | --- | --- | --- | --- |\n",
    );
    for (ci, (name, ch, units)) in [
        ("speed", &accuracy.speed, ["m/s²", "m/s", "m/s²"]),
        (
            "turn rate",
            &accuracy.turn_rate,
            ["rad/s²", "rad/s", "rad/s²"],
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let rows = [
            ("forward: f(v, ω, u) against ξ'", &ch.forward),
            ("inverse: f⁻¹(v, ω, ξ'^f) against u", &ch.inverse),
            (
                "round trip: f(v, ω, f⁻¹(v, ω, ξ'^f)) against ξ'^f",
                &ch.round_trip,
            ),
        ];
        for (k, (label, p)) in rows.into_iter().enumerate() {
            let _ = writeln!(
                s,
                "| {name} | {label} | {} | {} | {} |",
                pct(p),
                pct3(&PAPER_ACCURACY[ci][k]),
                units[k]
            );
        }
        let _ = writeln!(
            s,
            "| {name} | for scale: the best constant, median(ξ') against ξ' | {} | – | {} |",
            pct(&ch.constant_predictor),
            units[0]
        );
    }
    s
}

fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "n/a".into()
    }
}

/// A Markdown table of every summary field per run, labelled by variant.
pub fn comparison_table(runs: &[RunSummary]) -> String {
    let labelled: Vec<(String, &RunSummary)> =
        runs.iter().map(|r| (r.variant.clone(), r)).collect();
    labelled_table("variant", &labelled)
}

/// A Markdown table of every summary field per run, the first column
/// (headed `first`) holding each run's label.
pub fn labelled_table(first: &str, runs: &[(String, &RunSummary)]) -> String {
    let mut s = format!(
        "| {first} | completed | time (s) | lateral RMS (m) | lateral p95 (m) | lateral max (m) | step cost mean | cumulative cost | violations | M-RMSE v (m/s) | M-RMSZ v | M-RMSE ω (rad/s) | M-RMSZ ω | step p50 (µs) | step p95 (µs) | step max (µs) | max Δv_cmd (m/s) | max Δω_cmd (rad/s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (label, r) in runs {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            label,
            if r.completed { "yes" } else { "no" },
            num(r.time_s, 1),
            num(r.lateral_rms_m, 3),
            num(r.lateral_p95_m, 3),
            num(r.lateral_max_m, 3),
            num(r.step_cost_mean, 3),
            num(r.cumulative_cost, 1),
            r.constraint_violations,
            num(r.m_rmse_v, 4),
            num(r.m_rmsz_v, 2),
            num(r.m_rmse_omega, 4),
            num(r.m_rmsz_omega, 2),
            num(r.step_time_p50_us, 0),
            num(r.step_time_p95_us, 0),
            num(r.step_time_max_us, 0),
            num(r.max_command_step_v, 3),
            num(r.max_command_step_omega, 3),
        );
    }
    s
}

/// A named figure of a run.
type Metric = (&'static str, fn(&RunSummary) -> f64);

/// The paper's qualitative findings checked on `runs`, one Markdown bullet
/// per finding with the numbers behind it.
pub fn findings(runs: &[RunSummary], mm_learned_share: Option<f64>) -> String {
    let get = |name: &str| runs.iter().find(|r| r.variant == name);
    let mut s = String::new();
    let metrics: [Metric; 3] = [
        ("lateral RMS", |r| r.lateral_rms_m),
        ("mean step cost", |r| r.step_cost_mean),
        ("cumulative cost", |r| r.cumulative_cost),
    ];
    let compare = |better: &RunSummary, worse: &RunSummary| -> (bool, String) {
        let mut all = true;
        let parts: Vec<String> = metrics
            .iter()
            .map(|(name, f)| {
                let (a, b) = (f(better), f(worse));
                let ok = a < b;
                all &= ok;
                format!(
                    "{name} {} vs {} ({:+.0} %)",
                    format_value(a),
                    format_value(b),
                    100.0 * (a - b) / b
                )
            })
            .collect();
        (all, parts.join(", "))
    };
    let verdict = |ok: bool| if ok { "**holds**" } else { "**does not hold**" };
    if let Some(blr) = get("BLR") {
        for name in ["DNN", "BLR-DNN", "MM"] {
            if let Some(r) = get(name) {
                let (ok, text) = compare(r, blr);
                let _ = writeln!(
                    s,
                    "* Learned feature beats BLR — {name} vs BLR: {} on all three metrics; {text}.",
                    verdict(ok)
                );
            }
        }
    }
    if let (Some(bd), Some(d)) = (get("BLR-DNN"), get("DNN")) {
        let (ok, text) = compare(bd, d);
        let _ = writeln!(
            s,
            "* Online adaptation helps — BLR-DNN vs DNN: {} on all three metrics; {text}.",
            verdict(ok)
        );
    }
    if let (Some(mm), Some(bd)) = (get("MM"), get("BLR-DNN")) {
        let rel = |f: fn(&RunSummary) -> f64| 100.0 * (f(mm) - f(bd)) / f(bd);
        let close = rel(|r| r.cumulative_cost).abs() <= 15.0;
        let share = mm_learned_share
            .map(|p| {
                format!(
                    " MM had BLR-DNN active for {:.0} % of its samples.",
                    100.0 * p
                )
            })
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "* MM close to BLR-DNN (cumulative cost within ±15 %): {}; MM vs BLR-DNN: lateral RMS {:+.0} %, mean step cost {:+.0} %, cumulative cost {:+.0} %, time {:+.0} %.{share}",
            verdict(close),
            rel(|r| r.lateral_rms_m),
            rel(|r| r.step_cost_mean),
            rel(|r| r.cumulative_cost),
            rel(|r| r.time_s),
        );
    }
    if let (Some(bd), Some(blr)) = (get("BLR-DNN"), get("BLR")) {
        let ok = bd.m_rmse_v < blr.m_rmse_v && bd.m_rmsz_v < blr.m_rmsz_v;
        let _ = writeln!(
            s,
            "* Better speed predictions with the learned feature (Fig. 6) — BLR-DNN vs BLR: {}; M-RMSE v {} vs {} m/s, M-RMSZ v {} vs {}.",
            verdict(ok),
            num(bd.m_rmse_v, 4),
            num(blr.m_rmse_v, 4),
            num(bd.m_rmsz_v, 2),
            num(blr.m_rmsz_v, 2),
        );
    }
    s
}

/// Mean and range of one figure over seeds, as `mean (min–max)`.
fn spread(values: &[f64], digits: usize) -> String {
    let finite: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if finite.is_empty() {
        return "n/a".into();
    }
    let mean = finite.iter().sum::<f64>() / finite.len() as f64;
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    format!("{mean:.digits$} ({lo:.digits$}–{hi:.digits$})")
}

/// The comparison over several plant seeds: `per_seed[s]` holds every
/// variant's summary of seed `s`. A table of means and ranges, and in how
/// many seeds each of the paper's comparisons holds.
pub fn seeds_section(per_seed: &[Vec<RunSummary>]) -> String {
    let n = per_seed.len();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| variant | completed | time (s) | lateral RMS (m) | lateral max (m) | step cost mean | cumulative cost | violations | M-RMSE v (m/s) | M-RMSZ v | max Δv_cmd (m/s) | max Δω_cmd (rad/s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let variants: Vec<String> = per_seed
        .first()
        .map(|r| r.iter().map(|x| x.variant.clone()).collect())
        .unwrap_or_default();
    for v in &variants {
        let of: Vec<&RunSummary> = per_seed
            .iter()
            .filter_map(|runs| runs.iter().find(|r| &r.variant == v))
            .collect();
        let col = |f: fn(&RunSummary) -> f64, d: usize| {
            spread(&of.iter().map(|r| f(r)).collect::<Vec<_>>(), d)
        };
        let _ = writeln!(
            s,
            "| {v} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            of.iter().filter(|r| r.completed).count(),
            of.len(),
            col(|r| r.time_s, 1),
            col(|r| r.lateral_rms_m, 3),
            col(|r| r.lateral_max_m, 3),
            col(|r| r.step_cost_mean, 3),
            col(|r| r.cumulative_cost, 1),
            col(|r| r.constraint_violations as f64, 1),
            col(|r| r.m_rmse_v, 4),
            col(|r| r.m_rmsz_v, 2),
            col(|r| r.max_command_step_v, 3),
            col(|r| r.max_command_step_omega, 3),
        );
    }
    let count = |pred: &dyn Fn(&[RunSummary]) -> Option<bool>| {
        per_seed
            .iter()
            .filter(|runs| pred(runs) == Some(true))
            .count()
    };
    let get = |runs: &[RunSummary], name: &str| runs.iter().find(|r| r.variant == name).cloned();
    let better = |a: &str, b: &str| {
        let (a, b) = (a.to_owned(), b.to_owned());
        move |runs: &[RunSummary]| {
            let (x, y) = (get(runs, &a)?, get(runs, &b)?);
            Some(
                x.lateral_rms_m < y.lateral_rms_m
                    && x.step_cost_mean < y.step_cost_mean
                    && x.cumulative_cost < y.cumulative_cost,
            )
        }
    };
    let _ = writeln!(
        s,
        "\nIn how many of the {n} seeds each comparison holds (\"beats\" = lower lateral RMS, mean step cost and cumulative cost, all three):\n"
    );
    for (a, b) in [
        ("DNN", "BLR"),
        ("BLR-DNN", "BLR"),
        ("MM", "BLR"),
        ("BLR-DNN", "DNN"),
    ] {
        let _ = writeln!(s, "* {a} beats {b}: {}/{n}", count(&better(a, b)));
    }
    let close = |runs: &[RunSummary]| {
        let (m, b) = (get(runs, "MM")?, get(runs, "BLR-DNN")?);
        Some(((m.cumulative_cost - b.cumulative_cost) / b.cumulative_cost).abs() <= 0.15)
    };
    let _ = writeln!(
        s,
        "* MM's cumulative cost within ±15 % of BLR-DNN's: {}/{n}",
        count(&close)
    );
    s
}

/// Everything `report.md` says.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    /// Further sections after the closed-loop comparison: title and
    /// Markdown body.
    pub sections: Vec<(String, String)>,
    /// What was run, as Markdown bullets.
    pub setup: Vec<String>,
    /// Accuracy on held-out data (the summary's).
    pub held_out: &'a ModelAccuracy,
    /// Accuracy on the training's validation split, when trained here.
    pub validation: Option<&'a ModelAccuracy>,
    /// The runs' summaries.
    pub runs: &'a [RunSummary],
    /// Share of MM's samples with the learned candidate active.
    pub mm_learned_share: Option<f64>,
    /// Every variant's summary per plant seed (the first is the headline
    /// run); shown when there is more than one seed.
    pub per_seed: &'a [Vec<RunSummary>],
    /// Further observations, as Markdown paragraphs.
    pub notes: Vec<String>,
    /// Files written, relative to the report.
    pub files: Vec<(String, String)>,
}

/// `report.md`.
pub fn report_markdown(input: &ReportInput<'_>) -> String {
    let mut s = String::from("# infeat demo: learned input features in closed loop\n\n");
    s.push_str(
        "This reproduces, on the simulated robot of `infeat-sim`, the pipeline of the paper's \
         Sec. IV–V: training data on the training terrain (the Mars Dome's sand and gravel), the \
         four input-feature networks, their accuracy (Sec. IV-B), and the closed-loop comparison \
         of BLR, DNN, BLR-DNN and MM on an 82 m course on the test terrain (the paved parking \
         lot, Sec. V-A). The plant is a simulation, not the Grizzly: numbers are comparable to \
         the paper's in kind, not in value.\n\n## What was run\n\n",
    );
    for line in &input.setup {
        let _ = writeln!(s, "* {line}");
    }
    s.push_str("\n## Input-feature model accuracy (Sec. IV-B)\n\n");
    s.push_str(
        "Percentiles of the absolute error on held-out data (a separate log on the training \
         terrain, not used for training) with the exported networks the controller runs; the \
         inverse is the raw network, without the controller's Newton refinement. The paper's \
         numbers are from eight runs of the real robot in the Mars Dome.\n\n",
    );
    s.push_str(&accuracy_table(input.held_out));
    if let Some(v) = input.validation {
        s.push_str("\nOn the training's 20 % validation split:\n\n");
        s.push_str(&accuracy_table(v));
    }
    s.push_str("\n## Closed-loop comparison (Sec. V)\n\n");
    s.push_str(&comparison_table(input.runs));
    s.push_str(
        "\n### Definitions\n\n\
         * All figures use the **true** state of the simulated robot at each sample from the \
         start up to the sample at which the controller reports the course finished (or the \
         step limit), projected onto the course (nearest point, searched forward from the \
         previous sample's progress).\n\
         * **completed**: the controller reported the end of the course reached and the robot \
         stopped (`StepMode::Finished`) within the step limit; **time** is that sample's time.\n\
         * **lateral**: the signed distance to the course; RMS, nearest-rank 95th percentile \
         and maximum of its magnitude.\n\
         * **step cost**: the SMPC's stage cost of eq. 24–25 with the weights of \
         `SmpcConfig::default().weights`, on the true state against the course reference: \
         `½ (w_c e_c² + w_θ e_θ² + w_v (v − v_ref)² + w_ω (ω − v_ref κ)² + Σ (r_a ξ'² + r_j ξ''²))`, \
         with the heading error against the course's continuous reference heading, the course's speed reference and \
         curvature at the projection, and acceleration and jerk of `v` and `ω` by backward \
         finite differences. The lag term is zero for the nearest point (but past the end of the \
         course) and the terminal weight does not apply per sample. **cumulative cost** is the sum over the run, so a slower \
         run pays for its extra samples.\n\
         * **violations**: samples at which `|e_c|` exceeds the SMPC's lateral limit or `v`, `ω` \
         leave its speed or turn-rate limits.\n\
         * **M-RMSE / M-RMSZ** (eq. 26): at each sample `k` with a fresh SMPC plan, the plan's \
         predicted mean `i = 1…H` samples ahead against the *measured* value at `k + i`, root \
         mean square over `i`; M-RMSZ divides each error by the plan's predicted standard \
         deviation (1 = calibrated, above 1 = overconfident). Only `k + i` within the run \
         count. The table gives the mean over `k`; `multi_step.svg` shows them over time.\n\
         * **step time**: wall time of one `Controller::step` (BLR update, selection, SMPC with \
         3 re-linearisations, inverse) in `f64` on this host, nearest-rank percentiles.\n\
         * **max Δv_cmd / Δω_cmd**: the largest change of the speed and turn-rate command \
         between two consecutive samples (0.1 s apart) over the run, `max_k |v_cmd[k] − \
         v_cmd[k−1]|` (m/s) and likewise for `ω_cmd` (rad/s).\n\n",
    );
    if input.per_seed.len() > 1 {
        let _ = write!(
            s,
            "### Over {} plant seeds\n\nThe same comparison with the plant's process and sensor noise drawn from {} seeds (the first is the run above; the paper shows three runs per variant): mean (min–max).\n\n",
            input.per_seed.len(),
            input.per_seed.len()
        );
        s.push_str(&seeds_section(input.per_seed));
        s.push('\n');
    }
    for (title, body) in &input.sections {
        let _ = write!(s, "## {title}\n\n{body}\n");
    }
    s.push_str("## Does it reproduce the paper's findings?\n\nOn the headline run:\n\n");
    s.push_str(&findings(input.runs, input.mm_learned_share));
    for n in &input.notes {
        let _ = write!(s, "\n{n}\n");
    }
    s.push_str("\n## Files\n\n");
    for (f, what) in &input.files {
        let _ = writeln!(s, "* [`{f}`]({f}): {what}");
    }
    s
}

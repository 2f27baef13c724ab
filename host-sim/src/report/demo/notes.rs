//! The report's notes under the comparison of the four variants: the
//! samples without a fresh plan, the speed on the straights, the ablation
//! of the initial online models and the caveats. Every claim is decided
//! by the numbers it is given.

use std::fmt::Write as _;

use infeat::blr::Forgetting;
use infeat::controller::StepMode;
use infeat::smpc::SmpcConfig;

use crate::experiments::demo::{DemoConfig, DemoResults, SpeedNoteInput, StraightSpeed};
use crate::running::closed_loop::Variant;
use crate::running::metrics::RunSummary;
use crate::world::plant::{DriveModel, Terrain};

/// The notes of `report.md`, in order: the samples without a fresh plan
/// and MM's switches, the speed note, the ablation note (with the
/// ablation), the caveats.
pub fn notes(results: &DemoResults, config: &DemoConfig) -> Vec<String> {
    let runs = &results.variants.runs;
    let mm = runs.iter().find(|r| r.variant == Variant::Mm);
    let mm_switches = mm.map_or(0, |r| {
        r.records
            .iter()
            .filter(|x| x.report.switched.is_some())
            .count()
    });
    let non_optimal: Vec<String> = runs
        .iter()
        .map(|r| {
            let bad = r
                .records
                .iter()
                .filter(|x| !matches!(x.report.mode, StepMode::Optimal | StepMode::Finished))
                .count();
            format!("{} {bad}/{}", r.variant.name(), r.records.len())
        })
        .collect();
    let summaries: Vec<RunSummary> = runs.iter().map(|r| r.analysis.summary.clone()).collect();
    let mut notes = vec![format!(
        "Samples whose command did not come from a fresh SMPC plan (fallback or stopping): {}. MM switched model {mm_switches} times.",
        non_optimal.join(", ")
    )];
    notes.push(speed_note(&results.speed));
    if !results.ablation.is_empty() {
        notes.push(ablation_note(
            &summaries,
            &results.ablation,
            results.gen.samples,
            results.forgetting,
        ));
    }
    notes.push(format!(
        "Caveats: a simulated plant, one course, {} plant seed(s); the simulated test terrain differs \
         from the training terrain by construction ({}), which is what the online adaptation has to \
         absorb, besides the drive's latency and unmodelled dynamics; the controller weights are \
         {}, the same for every variant (every run is scored with the default weights).",
        results.variants.per_seed.len(),
        terrain_contrast_for(
            config.plant.vehicle.model,
            &config.plant.terrains.training,
            &results.run_cfg.terrain
        ),
        if config.weights == SmpcConfig::<f64>::default().weights {
            "the defaults of `SmpcConfig`, tuned for BLR-DNN on `scenarios/tuning.toml` (another \
             course, other seeds) and for no other variant"
        } else {
            "those of the `--weights` file"
        }
    ));
    notes
}

/// The note on speed: how fast each variant drove the straights, which was
/// fastest, which overspeeds, and — when DNN ran — whether its frozen model
/// explains its speed. Every claim is decided by the numbers of `input`.
pub fn speed_note(input: &SpeedNoteInput) -> String {
    let cap = input.reference;
    let tol = input.overspeed_tolerance;
    let pct = |v: f64| 100.0 * (v - cap) / cap;
    let mut s = format!(
        "Speed on the straights (where the course's speed reference is at its cap of {cap} m/s), \
         mean / max of the true speed: {} m/s.",
        input
            .runs
            .iter()
            .map(|r| format!("{} {:.2} / {:.2}", r.variant, r.mean, r.max))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let finite: Vec<&StraightSpeed> = input.runs.iter().filter(|r| r.mean.is_finite()).collect();
    let fastest = finite
        .iter()
        .copied()
        .max_by(|a, b| a.mean.total_cmp(&b.mean));
    let Some(fastest) = fastest else {
        s.push_str(" No run reached a straight, so there is nothing to compare.");
        return s;
    };
    let _ = write!(
        s,
        " Fastest on the straights: {} ({:.2} m/s, {:+.0} % against the reference).",
        fastest.variant,
        fastest.mean,
        pct(fastest.mean)
    );
    let over: Vec<&StraightSpeed> = finite
        .iter()
        .copied()
        .filter(|r| r.mean > cap * (1.0 + tol))
        .collect();
    let peaks: Vec<&StraightSpeed> = finite
        .iter()
        .copied()
        .filter(|r| r.mean <= cap * (1.0 + tol) && r.max > cap * (1.0 + tol))
        .collect();
    let list = |v: &[&StraightSpeed], f: fn(&StraightSpeed) -> f64| {
        v.iter()
            .map(|r| format!("{} {:+.0} %", r.variant, pct(f(r))))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if over.is_empty() {
        let _ = write!(
            s,
            " No variant's mean speed exceeds the reference by more than {:.0} %.",
            100.0 * tol
        );
    } else {
        let _ = write!(
            s,
            " Overspeeding by more than {:.0} % on average: {}.",
            100.0 * tol,
            list(&over, |r| r.mean)
        );
    }
    if !peaks.is_empty() {
        let _ = write!(
            s,
            " Peak speed more than {:.0} % above the reference, though not on average: {}.",
            100.0 * tol,
            list(&peaks, |r| r.max)
        );
    } else if over.is_empty() {
        s.push_str(" No peak exceeds it by that much either.");
    }
    let Some(f) = input.frozen else {
        return s;
    };
    let dnn = finite.iter().find(|r| r.variant == Variant::Dnn.name());
    let _ = write!(
        s,
        " At DNN's {:.2} m/s with full command ({} m/s) the learned forward model gives the \
         feature {:.2} m/s² and DNN's frozen online model predicts {:+.2} m/s²; the true mean \
         acceleration there is {:+.2} m/s² on the training terrain and {:+.2} m/s² on the test \
         terrain.",
        f.speed, f.command, f.feature, f.frozen_prediction, f.training_truth, f.test_truth
    );
    let gap = f.frozen_prediction - f.test_truth;
    let at_limit = dnn.map_or(f64::NAN, |d| d.command_at_limit);
    let dnn_over = dnn.is_some_and(|d| d.mean > cap * (1.0 + tol));
    if gap.abs() <= input.agreement_tolerance {
        s.push_str(&format!(
            " The frozen model agrees with the test terrain there (within {} m/s²), so model \
             error does not explain DNN's speed",
            input.agreement_tolerance
        ));
        s.push_str(if dnn_over {
            "; its overspeed has another cause."
        } else {
            "."
        });
    } else if gap < 0.0 {
        s.push_str(&format!(
            " The frozen model under-predicts the test terrain's acceleration there by {:.2} m/s²",
            -gap
        ));
        if f.frozen_prediction < 0.0 && f.test_truth > 0.0 {
            s.push_str(" — it expects a deceleration where the test terrain accelerates");
        }
        s.push_str(&format!(
            "; DNN's speed command was at its limit for {:.0} % of its straight samples.",
            100.0 * at_limit
        ));
        if dnn_over && at_limit >= 0.5 {
            s.push_str(
                " That is consistent with DNN's overspeed: a model that expects less \
                 acceleration than the terrain gives asks for more command than holding the \
                 reference needs.",
            );
        } else if dnn_over {
            s.push_str(
                " DNN overspeeds, but with its command mostly below the limit, so the \
                 under-prediction at full command is not the whole story.",
            );
        } else {
            s.push_str(&format!(
                " Yet DNN does not overspeed by more than {:.0} % on average, so the \
                 under-prediction did not show as overspeed in this run.",
                100.0 * tol
            ));
        }
    } else {
        s.push_str(&format!(
            " The frozen model over-predicts the test terrain's acceleration there by {gap:.2} \
             m/s²; DNN's speed command was at its limit for {:.0} % of its straight samples{}.",
            100.0 * at_limit,
            if dnn_over {
                ", and it overspeeds all the same: the over-prediction does not explain that"
            } else {
                ""
            }
        ));
    }
    if let (Some(d), Some(worst)) = (
        dnn,
        finite
            .iter()
            .filter(|r| r.m_rmse_v.is_finite())
            .max_by(|a, b| a.m_rmse_v.total_cmp(&b.m_rmse_v)),
    ) {
        if worst.variant == d.variant {
            s.push_str(&format!(
                " DNN has the largest M-RMSE v of the runs ({:.4} m/s).",
                d.m_rmse_v
            ));
        } else {
            s.push_str(&format!(
                " DNN's M-RMSE v ({:.4} m/s) is not the largest: {} has {:.4} m/s.",
                d.m_rmse_v, worst.variant, worst.m_rmse_v
            ));
        }
    }
    for (name, q) in &input.adapted {
        let (e_adapted, e_frozen) = ((q - f.test_truth).abs(), gap.abs());
        s.push_str(&format!(
            " After its run, {name}'s adapted online model predicts {q:+.2} m/s² at the same \
             point: {}.",
            if e_adapted + 1e-9 < e_frozen {
                format!(
                    "closer to the test terrain than the frozen model ({e_adapted:.2} vs \
                     {e_frozen:.2} m/s² off), so its adaptation learned part of the difference"
                )
            } else {
                format!(
                    "no closer to the test terrain than the frozen model ({e_adapted:.2} vs \
                     {e_frozen:.2} m/s² off), so its adaptation did not learn the difference there"
                )
            }
        ));
    }
    s
}

/// The headline runs (`tempered`) beside the same variants started from
/// the untempered batch posterior (`batch`) of `samples` training samples,
/// with the online models' `forgetting`. The memories and the catch-up time
/// are computed from `samples` and `forgetting` (see
/// [`crate::learning::model_set::temper`]); the closing sentence from the table.
pub fn ablation_note(
    tempered: &[RunSummary],
    batch: &[RunSummary],
    samples: usize,
    forgetting: Forgetting<f64>,
) -> String {
    let memory = |l: f64| 1.0 / (1.0 - l);
    let (mem_w, mem_s) = (memory(forgetting.weights), memory(forgetting.noise));
    let mut s = String::new();
    let excess = samples as f64 / mem_w;
    if forgetting.weights >= 1.0 {
        s.push_str(
            "Initial online models: without forgetting (λ_w = 1) the tempered and the batch \
             posterior are the same. ",
        );
    } else if excess > 1.0 {
        let catch_up = excess.ln() * mem_w;
        let _ = write!(
            s,
            "Initial online models: the batch fit to all {samples} training samples is as \
             certain as {samples} samples make it, and with the forgetting λ_w = {} it takes \
             some {catch_up:.0} samples ({:.0} s at 10 Hz) before new data move it \
             (`closed_loop::temper`). The demo therefore starts every online model from the \
             batch mean with its confidence cut to the forgetting's memory (about {mem_w:.0} \
             samples for the weights, {mem_s:.0} for the noise, λ_σ = {}). ",
            forgetting.weights,
            catch_up * 0.1,
            forgetting.noise
        );
    } else {
        let _ = write!(
            s,
            "Initial online models: {samples} training samples are no more than the \
             forgetting's memory of about {mem_w:.0} samples (λ_w = {}), so tempering leaves \
             the batch posterior's weights as they are (it caps only the noise shape, at a \
             memory of {mem_s:.0} samples). ",
            forgetting.weights
        );
    }
    s.push_str(
        "The same headline seed with the untempered batch posterior:\n\n\
         | variant | initial model | lateral RMS (m) | step cost mean | cumulative cost | M-RMSE v (m/s) | M-RMSZ v |\n|---|---|---|---|---|---|---|\n",
    );
    let mut lower = Vec::new();
    let mut pairs = 0;
    for b in batch {
        if let Some(t) = tempered.iter().find(|t| t.variant == b.variant) {
            pairs += 1;
            if t.cumulative_cost < b.cumulative_cost {
                lower.push(format!(
                    "{} {:+.0} %",
                    t.variant,
                    100.0 * (t.cumulative_cost - b.cumulative_cost) / b.cumulative_cost
                ));
            }
            for (label, r) in [("tempered (used)", t), ("batch", b)] {
                let _ = writeln!(
                    s,
                    "| {} | {label} | {:.3} | {:.3} | {:.1} | {:.4} | {:.2} |",
                    r.variant,
                    r.lateral_rms_m,
                    r.step_cost_mean,
                    r.cumulative_cost,
                    r.m_rmse_v,
                    r.m_rmsz_v
                );
            }
        }
    }
    let _ = write!(
        s,
        "\nThe tempered start has the lower cumulative cost for {} of {pairs} variants{}.",
        lower.len(),
        if lower.is_empty() {
            String::new()
        } else {
            format!(" ({})", lower.join(", "))
        }
    );
    s
}

/// [`terrain_contrast`] for the premise model, the ground's parameters
/// for the skid-steer drive (those that the Rapier drive uses, for it).
pub fn terrain_contrast_for(model: DriveModel, from: &Terrain, to: &Terrain) -> String {
    if model == DriveModel::Premise {
        return terrain_contrast(from, to);
    }
    let (f, t) = (&from.ground, &to.ground);
    // The last field: a curve of the skid-steer drive that the Rapier
    // drive's contacts make instead.
    let parts: Vec<String> = [
        ("traction", f.traction, t.traction, false),
        ("slip speed (m/s)", f.slip_speed, t.slip_speed, true),
        ("rolling resistance (m/s²)", f.rolling, t.rolling, false),
        ("viscous resistance (1/s)", f.viscous, t.viscous, false),
        ("scrub drag of turning", f.scrub, t.scrub, true),
        (
            "skid resistance to turning (m²/s²)",
            f.skid_moment,
            t.skid_moment,
            true,
        ),
    ]
    .into_iter()
    .filter(|&(_, a, b, curve)| (a - b).abs() > 1e-12 && !(curve && model == DriveModel::Rapier))
    .map(|(what, a, b, _)| format!("{} {what}: {a} → {b}", if b > a { "more" } else { "less" }))
    .collect();
    if parts.is_empty() {
        "no difference in the ground".into()
    } else {
        parts.join(", ")
    }
}

/// How the terrain `to` differs from `from`, parameter by parameter, in
/// words decided by the numbers: the speed channel's gain and traction
/// limit (grip), its Coulomb and viscous drag (rolling resistance), the
/// turn-rate channel's Coulomb term (skid resistance to turning) and gain.
pub fn terrain_contrast(from: &Terrain, to: &Terrain) -> String {
    let cmp = |what: &str, a: f64, b: f64, more: &str, less: &str| -> Option<String> {
        if (a - b).abs() <= 1e-12 {
            None
        } else {
            Some(format!(
                "{} {what}: {a} → {b}",
                if b > a { more } else { less }
            ))
        }
    };
    let (fs, ts) = (&from.speed, &to.speed);
    let (fw, tw) = (&from.turn_rate, &to.turn_rate);
    let parts: Vec<String> = [
        cmp("speed gain", fs.gain, ts.gain, "more", "less"),
        cmp(
            "traction limit",
            fs.saturation,
            ts.saturation,
            "a higher",
            "a lower",
        ),
        cmp(
            "rolling resistance (Coulomb)",
            fs.coulomb,
            ts.coulomb,
            "more",
            "less",
        ),
        cmp("speed drag", fs.drag, ts.drag, "more", "less"),
        cmp(
            "skid resistance to turning (Coulomb)",
            fw.coulomb,
            tw.coulomb,
            "more",
            "less",
        ),
        cmp("turning gain", fw.gain, tw.gain, "more", "less"),
        cmp("turn-rate drag", fw.drag, tw.drag, "more", "less"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if parts.is_empty() {
        "no difference in gain, traction, resistance or drag".into()
    } else {
        parts.join(", ")
    }
}

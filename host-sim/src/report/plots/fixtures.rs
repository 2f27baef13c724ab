//! Test fixtures of the figures' tests: records and analyses of made-up
//! runs, and a check that an SVG document is whole and shows given texts.

use infeat::controller::{Command, MeasurementStatus, StepMode, StepReport};
use infeat::{Pose, State, Twist};

use crate::running::closed_loop::StepRecord;
use crate::running::metrics::{RunAnalysis, RunSummary, SampleMetrics};

/// A record at `t` on a circle of radius 5 m, with MM's `active`
/// candidate and `posterior`.
pub(super) fn record(t: f64, active: usize, posterior: Vec<f64>) -> StepRecord {
    let state = State {
        pose: Pose {
            x: 5.0 * (0.1 * t).cos(),
            y: 5.0 * (0.1 * t).sin(),
            theta: 0.1 * t,
        },
        twist: Twist {
            v: 0.5 + 0.01 * t,
            omega: 0.1,
        },
    };
    StepRecord {
        t,
        state,
        measured: state,
        report: StepReport {
            command: Command { v: 0.5, omega: 0.1 },
            mode: StepMode::Optimal,
            measurement: MeasurementStatus::Valid,
            active,
            switched: None,
            smpc: None,
            smpc_error: None,
            features: [0.0; 2],
            inversion_residual: [0.0; 2],
            progress: 0.5 * t,
            lateral_error: 0.0,
            log_likelihood: 0.0,
        },
        step_us: 100.0,
        learned_us: 10.0,
        plan_offset: 0,
        log_likelihoods: Vec::new(),
        reference_log_likelihoods: Vec::new(),
        travelled: 0.5 * t,
        predicted_v: None,
        predicted_omega: None,
        predicted_poses: None,
        posterior,
        online: [[0.0; 3]; 2],
    }
}

pub(super) fn summary(variant: &str, scale: f64) -> RunSummary {
    RunSummary {
        variant: variant.into(),
        completed: true,
        time_s: 60.0 * scale,
        lateral_rms_m: 0.02 * scale,
        lateral_p95_m: 0.04 * scale,
        lateral_max_m: 0.06 * scale,
        step_cost_mean: 0.3 * scale,
        cumulative_cost: 180.0 * scale,
        constraint_violations: 0,
        m_rmse_v: 0.01 * scale,
        // An undefined figure must show as "n/a", not break the panel.
        m_rmsz_v: f64::NAN,
        m_rmse_omega: 0.02 * scale,
        m_rmsz_omega: 1.1 * scale,
        step_time_p50_us: 900.0 * scale,
        step_time_p95_us: 1200.0 * scale,
        step_time_max_us: 2000.0 * scale,
        max_command_step_v: 0.05,
        max_command_step_omega: 0.1,
    }
}

/// A run of `n` records with `candidates` candidates, switching from the
/// first to the last at a third of the way and back at two thirds, and
/// per-sample figures with a gap (NaN) in the middle.
pub(super) fn run(variant: &str, n: usize, candidates: usize) -> (Vec<StepRecord>, RunAnalysis) {
    let records: Vec<StepRecord> = (0..n)
        .map(|k| {
            let t = 0.1 * k as f64;
            let active = if (n / 3..2 * n / 3).contains(&k) {
                candidates - 1
            } else {
                0
            };
            let mut posterior = vec![0.1 / candidates as f64; candidates];
            posterior[active] = 1.0 - 0.1 * (candidates - 1) as f64 / candidates as f64;
            record(t, active, posterior)
        })
        .collect();
    let samples = (0..n)
        .map(|k| {
            let gap = k == n / 2;
            let e = if gap {
                f64::NAN
            } else {
                0.01 * (k as f64).sin()
            };
            SampleMetrics {
                progress: 0.05 * k as f64,
                lateral: e,
                heading: 0.0,
                speed_ref: 0.6,
                cost: 0.1,
                violation: false,
                multi_step_v: (!gap).then_some((0.01, 0.9)),
                multi_step_omega: (!gap).then_some((0.02, 1.2)),
            }
        })
        .collect();
    let analysis = RunAnalysis {
        summary: summary(variant, 1.0),
        samples,
    };
    (records, analysis)
}

/// The text of every `<text>` element of an SVG document.
pub(super) fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim().to_owned())
        })
        .collect()
}

/// `s` as the SVG backend writes text.
pub(super) fn escaped(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// Asserts `svg` is a whole SVG document whose text includes each of
/// `expected` (titles, axis labels, legend labels).
pub(super) fn check(svg: &str, expected: &[&str]) {
    assert!(svg.starts_with("<svg"), "{}", &svg[..80.min(svg.len())]);
    assert!(svg.trim_end().ends_with("</svg>"));
    assert!(!svg.contains("could not be drawn"), "{svg}");
    let texts = texts(svg);
    for e in expected {
        let e = escaped(e);
        assert!(texts.contains(&e), "no text {e:?} in {texts:?}");
    }
}

pub(super) const CANDIDATES: [&str; 4] = ["BLR", "BLR-DNN", "DNN", "BLR & DNN <tempered>"];

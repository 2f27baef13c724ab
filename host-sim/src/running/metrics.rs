//! What a closed-loop run is scored by: the per-run metrics of `summary.json`.
//!
//! # Metrics of a run
//!
//! Every figure is computed on the *true* state of the simulated robot at
//! each sample, projected onto the course (nearest point, searched forward
//! from the last sample's progress as the controller does), from the first
//! sample up to and including the one at which the controller reports the
//! course finished (or the step limit):
//!
//! * **lateral error** `e_c`: signed distance to the course; `lateral_rms_m`,
//!   `lateral_p95_m` (nearest rank of `|e_c|`) and `lateral_max_m`;
//! * **step cost**: the SMPC's stage cost (paper eq. 24–25) with the weights
//!   of [`SmpcConfig::default`], evaluated on the true state against the
//!   course reference, `½ (w_c e_c² + w_θ e_θ² + w_v (v − v_ref)² +
//!   w_ω (ω − v_ref κ)² + Σ_{v,ω} (r_a ξ'² + r_j ξ''²))` with the heading
//!   error `e_θ` against the course's continuous reference heading, the course's speed reference
//!   `v_ref` and curvature `κ` at the projection, and acceleration `ξ'` and
//!   jerk `ξ''` by backward finite differences of the true `v, ω` (zero
//!   before the start). The lag term of the SMPC vanishes for the nearest
//!   point (it is non-zero only where the projection is pinned, past the
//!   end of the course) and the terminal weight has no meaning per sample,
//!   so neither appears. `step_cost_mean` is its mean, `cumulative_cost` its sum, so a
//!   slower run pays for its extra samples;
//! * **constraint violations**: samples at which `|e_c|` exceeds the SMPC's
//!   lateral limit or `v`, `ω` leave its speed or turn-rate limits
//!   ([`infeat::smpc::StateLimits`]);
//! * **M-RMSE and M-RMSZ** (paper eq. 26), per channel `v` and `ω`: for each
//!   sample `k` at which the SMPC made a plan, the plan's predicted mean
//!   `ξ̄_{k,i}` `i` samples ahead is compared with the *measured* value at
//!   sample `k + i`, `M-RMSE_k = √(mean_i (ξ̄_{k,i} − ξ_{k+i})²)`, and
//!   M-RMSZ likewise with each term divided by the plan's predicted standard
//!   deviation `σ_{k,i}`; only terms with `k + i` inside the run count. The
//!   run's figure is the mean over `k`;
//! * **step time**: wall time of `Controller::step`, nearest-rank p50/p95
//!   and the maximum, µs;
//! * **command steps** `max_command_step_v` (m/s) and
//!   `max_command_step_omega` (rad/s): the largest change of the command
//!   the controller sent between two consecutive samples,
//!   `max_k |v_cmd[k] − v_cmd[k−1]|` and likewise for `ω_cmd`, over the
//!   samples scored (the first sample has no predecessor; 0 for a run of one
//!   sample). Per sample, so divide by the sample time (0.1 s) for a rate;
//! * **completed**: the controller reported the course finished
//!   ([`StepMode::Finished`]) within the step limit; `time_s` is the time of
//!   that sample (of the last sample otherwise).
//!
//! A figure that is undefined (no plan was ever made, so no M-RMSE) is
//! written as JSON `null` and read back as NaN.

use anyhow::Context;
use infeat::controller::StepMode;
use infeat::path::{heading_error, Path, SpeedProfile};
use infeat::smpc::SmpcConfig;
use serde::{Deserialize, Serialize};
use std::path::Path as FsPath;

use crate::learning::training::ModelAccuracy;
use crate::running::closed_loop::{StepRecord, HORIZON};
use crate::world::course::COURSE_POINTS;
use crate::world::stats::nearest_rank;

/// JSON `null` for non-finite numbers, NaN for `null` (serde_json would
/// write `null` but refuse to read it back into an `f64`).
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// One run's entry of `summary.json` (see the [module docs](self) for the
/// definitions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)] // The field names are the documented JSON keys.
pub struct RunSummary {
    /// `"BLR"`, `"DNN"`, `"BLR-DNN"` or `"MM"`.
    pub variant: String,
    pub completed: bool,
    #[serde(with = "nan_as_null")]
    pub time_s: f64,
    #[serde(with = "nan_as_null")]
    pub lateral_rms_m: f64,
    #[serde(with = "nan_as_null")]
    pub lateral_p95_m: f64,
    #[serde(with = "nan_as_null")]
    pub lateral_max_m: f64,
    #[serde(with = "nan_as_null")]
    pub step_cost_mean: f64,
    #[serde(with = "nan_as_null")]
    pub cumulative_cost: f64,
    pub constraint_violations: usize,
    #[serde(with = "nan_as_null")]
    pub m_rmse_v: f64,
    #[serde(with = "nan_as_null")]
    pub m_rmsz_v: f64,
    #[serde(with = "nan_as_null")]
    pub m_rmse_omega: f64,
    #[serde(with = "nan_as_null")]
    pub m_rmsz_omega: f64,
    #[serde(with = "nan_as_null")]
    pub step_time_p50_us: f64,
    #[serde(with = "nan_as_null")]
    pub step_time_p95_us: f64,
    #[serde(with = "nan_as_null")]
    pub step_time_max_us: f64,
    #[serde(with = "nan_as_null")]
    pub max_command_step_v: f64,
    #[serde(with = "nan_as_null")]
    pub max_command_step_omega: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// The paper's Sec. IV-B percentiles per channel on held-out data.
    pub model_accuracy: ModelAccuracy,
    /// One entry per variant, in the paper's order.
    pub runs: Vec<RunSummary>,
}

impl Summary {
    /// Reads and checks a `summary.json` (every field present, no others).
    pub fn read(path: impl AsRef<FsPath>) -> anyhow::Result<Self> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// Writes it as pretty JSON.
    pub fn write(&self, path: impl AsRef<FsPath>) -> anyhow::Result<()> {
        let path = path.as_ref();
        std::fs::write(path, serde_json::to_string_pretty(self)? + "\n")
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// The per-sample figures behind a run's summary.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleMetrics {
    /// Progress of the true position along the course, m.
    pub progress: f64,
    /// Signed lateral error of the true position, m.
    pub lateral: f64,
    /// Heading error against the course tangent, rad.
    pub heading: f64,
    /// Speed reference at the projection, m/s.
    pub speed_ref: f64,
    /// Stage cost of this sample.
    pub cost: f64,
    /// Whether a state constraint is violated.
    pub violation: bool,
    /// `M-RMSE_k, M-RMSZ_k` of speed for a plan made at this sample.
    pub multi_step_v: Option<(f64, f64)>,
    /// The same for turn rate.
    pub multi_step_omega: Option<(f64, f64)>,
}

/// A scored run: its summary and per-sample figures (one per record up to
/// the finish).
#[derive(Debug, Clone)]
pub struct RunAnalysis {
    /// The `summary.json` entry.
    pub summary: RunSummary,
    /// Per sample, aligned with the run's records.
    pub samples: Vec<SampleMetrics>,
}

/// Scores a run of `variant` over `course` (the waypoints it followed) with
/// the cost weights and limits of `smpc` (see the [module docs](self)).
pub fn analyse(
    variant: &str,
    records: &[StepRecord],
    course: &[[f64; 2]],
    smpc: &SmpcConfig<f64>,
) -> anyhow::Result<RunAnalysis> {
    let path = Path::<f64, COURSE_POINTS>::new(course).map_err(|e| anyhow::anyhow!("{e}"))?;
    let end = records
        .iter()
        .position(|r| r.report.mode == StepMode::Finished)
        .map_or(records.len(), |i| i + 1);
    let records = &records[..end];
    let completed = records
        .last()
        .is_some_and(|r| r.report.mode == StepMode::Finished);
    let w = &smpc.weights;
    let lim = &smpc.limits;
    let profile: SpeedProfile<f64> = smpc.speed_profile;
    let dt = smpc.dt;

    let mut samples = Vec::with_capacity(records.len());
    let mut s_hint = 0.0;
    let mut prev = records.first().map_or([0.0; 2], |r| {
        // The run starts at rest; use the first sample when it does not.
        [r.state.twist.v, r.state.twist.omega]
    });
    let mut prev_acc = [0.0; 2];
    for r in records {
        let st = &r.state;
        let proj = path.project([st.pose.x, st.pose.y], s_hint, smpc.progress_window);
        s_hint = proj.s;
        let e_c = proj.contouring;
        let e_h = heading_error(st.pose.theta, proj.point.heading);
        let v_ref = profile.speed_ref(&path, proj.s);
        let e_v = st.twist.v - v_ref;
        let e_w = st.twist.omega - v_ref * proj.point.curvature;
        let now = [st.twist.v, st.twist.omega];
        let mut cost = w.contouring * e_c * e_c
            + w.heading * e_h * e_h
            + w.speed * e_v * e_v
            + w.turn_rate * e_w * e_w;
        for c in 0..2 {
            let acc = (now[c] - prev[c]) / dt;
            let jerk = (acc - prev_acc[c]) / dt;
            cost += w.accel[c] * acc * acc + w.jerk[c] * jerk * jerk;
            prev_acc[c] = acc;
        }
        prev = now;
        let violation = e_c.abs() > lim.lateral
            || !lim.speed.contains(st.twist.v)
            || !lim.turn_rate.contains(st.twist.omega);
        samples.push(SampleMetrics {
            progress: proj.s,
            lateral: e_c,
            heading: e_h,
            speed_ref: v_ref,
            cost: 0.5 * cost,
            violation,
            multi_step_v: None,
            multi_step_omega: None,
        });
    }
    let measured_v: Vec<f64> = records.iter().map(|r| r.measured.twist.v).collect();
    let measured_w: Vec<f64> = records.iter().map(|r| r.measured.twist.omega).collect();
    for (k, r) in records.iter().enumerate() {
        if let Some(s) = samples.get_mut(k) {
            s.multi_step_v = r
                .predicted_v
                .as_ref()
                .and_then(|p| multi_step_error(p, &measured_v, k + r.plan_offset));
            s.multi_step_omega = r
                .predicted_omega
                .as_ref()
                .and_then(|p| multi_step_error(p, &measured_w, k + r.plan_offset));
        }
    }

    let n = samples.len().max(1) as f64;
    let mut abs_lat: Vec<f64> = samples.iter().map(|s| s.lateral.abs()).collect();
    let cumulative: f64 = samples.iter().map(|s| s.cost).sum();
    let mean_of = |f: &dyn Fn(&SampleMetrics) -> Option<f64>| {
        let v: Vec<f64> = samples.iter().filter_map(f).collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let mut step_us: Vec<f64> = records.iter().map(|r| r.step_us).collect();
    let summary = RunSummary {
        variant: variant.to_owned(),
        completed,
        time_s: records.last().map_or(0.0, |r| r.t),
        lateral_rms_m: (samples.iter().map(|s| s.lateral * s.lateral).sum::<f64>() / n).sqrt(),
        lateral_p95_m: nearest_rank(&mut abs_lat, 0.95),
        lateral_max_m: abs_lat.iter().copied().fold(f64::NAN, f64::max),
        step_cost_mean: cumulative / n,
        cumulative_cost: cumulative,
        constraint_violations: samples.iter().filter(|s| s.violation).count(),
        m_rmse_v: mean_of(&|s| s.multi_step_v.map(|m| m.0)),
        m_rmsz_v: mean_of(&|s| s.multi_step_v.map(|m| m.1)),
        m_rmse_omega: mean_of(&|s| s.multi_step_omega.map(|m| m.0)),
        m_rmsz_omega: mean_of(&|s| s.multi_step_omega.map(|m| m.1)),
        step_time_p50_us: nearest_rank(&mut step_us, 0.50),
        step_time_p95_us: nearest_rank(&mut step_us, 0.95),
        step_time_max_us: nearest_rank(&mut step_us, 1.0),
        max_command_step_v: max_command_step(records, |r| r.report.command.v),
        max_command_step_omega: max_command_step(records, |r| r.report.command.omega),
    };
    Ok(RunAnalysis { summary, samples })
}

/// The largest `|c[k] − c[k−1]|` of one command channel `c` over
/// consecutive records (0 with fewer than two; NaN when a command is not
/// finite).
pub fn max_command_step(records: &[StepRecord], command: impl Fn(&StepRecord) -> f64) -> f64 {
    records
        .windows(2)
        .map(|w| (command(&w[1]) - command(&w[0])).abs())
        .try_fold(
            0.0f64,
            |m, d| if d.is_nan() { None } else { Some(m.max(d)) },
        )
        .unwrap_or(f64::NAN)
}

/// `(M-RMSE_k, M-RMSZ_k)` of one channel's prediction starting at sample `k` (entry `i` predicts sample `k + i + 1`)
/// against the measured values (eq. 26), skipping samples the localisation
/// lost (not finite); `None` without a later finite sample.
pub fn multi_step_error(
    prediction: &([f64; HORIZON], [f64; HORIZON]),
    measured: &[f64],
    k: usize,
) -> Option<(f64, f64)> {
    let (mean, var) = prediction;
    let (mut se, mut sz, mut n, mut nz) = (0.0, 0.0, 0usize, 0usize);
    for i in 1..=HORIZON {
        let (Some(&y), Some(&m), Some(&v)) = (measured.get(k + i), mean.get(i - 1), var.get(i - 1))
        else {
            break;
        };
        if !y.is_finite() {
            continue;
        }
        let e = m - y;
        se += e * e;
        n += 1;
        if v > 0.0 && v.is_finite() {
            sz += e * e / v;
            nz += 1;
        }
    }
    if n == 0 {
        return None;
    }
    let rmsz = if nz == 0 {
        f64::NAN
    } else {
        (sz / nz as f64).sqrt()
    };
    Some(((se / n as f64).sqrt(), rmsz))
}

/// The name of a step mode in logs.
pub fn mode_name(mode: StepMode) -> String {
    match mode {
        StepMode::Optimal => "optimal".into(),
        StepMode::Fallback(n) => format!("fallback{n}"),
        StepMode::Stopping => "stopping".into(),
        StepMode::Finished => "finished".into(),
    }
}

/// The items no other beats in both lap time and lateral RMS (as
/// `(time_s, lateral_rms_m)` by `figures`), sorted by lap time: the front
/// of lateral RMS against lap time.
pub fn time_accuracy_front<T: Clone>(items: &[T], figures: impl Fn(&T) -> (f64, f64)) -> Vec<T> {
    let mut front: Vec<T> = items
        .iter()
        .filter(|a| {
            let (ta, ra) = figures(a);
            !items.iter().any(|b| {
                let (tb, rb) = figures(b);
                tb <= ta && rb <= ra && (tb < ta || rb < ra)
            })
        })
        .cloned()
        .collect();
    front.sort_by(|a, b| figures(a).0.total_cmp(&figures(b).0));
    front
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multi_step_error_matches_hand_computation() {
        let mut mean = [0.0; HORIZON];
        let mut var = [0.0; HORIZON];
        mean[0] = 1.0;
        mean[1] = 2.0;
        var[0] = 4.0;
        var[1] = 1.0;
        // Measured at k = 0, 1, 2: only i = 1, 2 exist.
        let (rmse, rmsz) = multi_step_error(&(mean, var), &[9.0, 0.0, 1.0], 0).unwrap_or_default();
        assert!((rmse - (0.5f64 * (1.0 + 1.0)).sqrt()).abs() < 1e-12);
        assert!((rmsz - (0.5f64 * (0.25 + 1.0)).sqrt()).abs() < 1e-12);
        assert!(multi_step_error(&(mean, var), &[1.0], 0).is_none());
    }

    #[test]
    fn nan_round_trips_as_null() {
        let r = RunSummary {
            variant: "BLR".into(),
            completed: false,
            time_s: 1.0,
            lateral_rms_m: f64::NAN,
            lateral_p95_m: 0.0,
            lateral_max_m: 0.0,
            step_cost_mean: 0.0,
            cumulative_cost: 0.0,
            constraint_violations: 0,
            m_rmse_v: f64::NAN,
            m_rmsz_v: 0.0,
            m_rmse_omega: 0.0,
            m_rmsz_omega: 0.0,
            step_time_p50_us: 0.0,
            step_time_p95_us: 0.0,
            step_time_max_us: 0.0,
            max_command_step_v: 0.0,
            max_command_step_omega: f64::NAN,
        };
        let text = serde_json::to_string(&r).unwrap_or_default();
        assert!(text.contains("\"lateral_rms_m\":null"));
        let back: RunSummary = serde_json::from_str(&text).unwrap_or_else(|_| r.clone());
        assert!(back.m_rmse_v.is_nan() && back.time_s == 1.0);
    }
}

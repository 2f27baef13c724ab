//! What a closed-loop run is scored by, and the demo's outputs: per-run
//! metrics, `summary.json`, per-step CSV logs, SVG plots and `report.md`.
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

use std::fmt::Write as _;
use std::path::Path as FsPath;

use anyhow::Context;
use infeat::controller::StepMode;
use infeat::path::{heading_error, Path, SpeedProfile};
use infeat::smpc::SmpcConfig;
use serde::{Deserialize, Serialize};

use crate::bench::percentile;
use crate::closed_loop::{StepRecord, COURSE_POINTS, HORIZON};
use crate::training::{EpochReport, ModelAccuracy, NetworkRole, Percentiles};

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
        lateral_p95_m: percentile(&mut abs_lat, 0.95),
        lateral_max_m: abs_lat.iter().copied().fold(f64::NAN, f64::max),
        step_cost_mean: cumulative / n,
        cumulative_cost: cumulative,
        constraint_violations: samples.iter().filter(|s| s.violation).count(),
        m_rmse_v: mean_of(&|s| s.multi_step_v.map(|m| m.0)),
        m_rmsz_v: mean_of(&|s| s.multi_step_v.map(|m| m.1)),
        m_rmse_omega: mean_of(&|s| s.multi_step_omega.map(|m| m.0)),
        m_rmsz_omega: mean_of(&|s| s.multi_step_omega.map(|m| m.1)),
        step_time_p50_us: percentile(&mut step_us, 0.50),
        step_time_p95_us: percentile(&mut step_us, 0.95),
        step_time_max_us: percentile(&mut step_us, 1.0),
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

/// Writes one run's per-step log: `candidates` names the variant's
/// candidate models (the `active` index's names and the posterior columns).
pub fn write_run_csv(
    path: &FsPath,
    records: &[StepRecord],
    analysis: &RunAnalysis,
    candidates: &[&str],
) -> anyhow::Result<()> {
    let mut out = String::new();
    out.push_str(
        "t,x,y,theta,v,omega,x_meas,y_meas,theta_meas,v_meas,omega_meas,v_cmd,omega_cmd,\
         feature_v,feature_omega,lateral_error,lateral_error_meas,heading_error,progress,\
         speed_ref,step_cost,active,active_model,mode,step_us,learned_us",
    );
    for name in candidates {
        let _ = write!(out, ",posterior_{name}");
    }
    out.push('\n');
    for (r, s) in records.iter().zip(&analysis.samples) {
        let (st, m, rep) = (&r.state, &r.measured, &r.report);
        let _ = write!(
            out,
            "{:.3},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},\
             {:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.6},{},{},{},{:.1},{:.2}",
            r.t,
            st.pose.x,
            st.pose.y,
            st.pose.theta,
            st.twist.v,
            st.twist.omega,
            m.pose.x,
            m.pose.y,
            m.pose.theta,
            m.twist.v,
            m.twist.omega,
            rep.command.v,
            rep.command.omega,
            rep.features[0],
            rep.features[1],
            s.lateral,
            rep.lateral_error,
            s.heading,
            s.progress,
            s.speed_ref,
            s.cost,
            rep.active,
            candidates.get(rep.active).copied().unwrap_or("?"),
            mode_name(rep.mode),
            r.step_us,
            r.learned_us,
        );
        for j in 0..candidates.len() {
            let _ = write!(
                out,
                ",{:.6}",
                r.posterior.get(j).copied().unwrap_or(f64::NAN)
            );
        }
        out.push('\n');
    }
    std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
}

// ---------------------------------------------------------------------------
// SVG plots
// ---------------------------------------------------------------------------

/// Colour of a variant in every plot.
pub fn variant_colour(variant: &str) -> &'static str {
    match variant {
        "BLR" => "#d62728",
        "DNN" => "#9467bd",
        "BLR-DNN" => "#1f77b4",
        "MM" => "#2ca02c",
        _ => "#7f7f7f",
    }
}

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Stroke colour.
    pub colour: String,
    /// Points `[x, y]`; a non-finite point breaks the line.
    pub points: Vec<[f64; 2]>,
    /// Dashed stroke.
    pub dashed: bool,
    /// Stroke width, px.
    pub width: f64,
}

impl Series {
    /// A solid 1.5 px line.
    pub fn new(label: impl Into<String>, colour: impl Into<String>, points: Vec<[f64; 2]>) -> Self {
        Self {
            label: label.into(),
            colour: colour.into(),
            points,
            dashed: false,
            width: 1.5,
        }
    }
}

/// A line chart: axes with ticks, lines, horizontal reference lines and
/// shaded horizontal bands, a legend.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Horizontal lines `(y, colour, label)`.
    pub hlines: Vec<(f64, String, String)>,
    /// Shaded bands `(y_lo, y_hi, colour, label)`.
    pub bands: Vec<(f64, f64, String, String)>,
    /// Fixed y range (otherwise from the data).
    pub y_range: Option<(f64, f64)>,
    /// Same scale on both axes (trajectories).
    pub equal_aspect: bool,
    /// Where the legend sits inside the plot.
    pub legend: LegendPosition,
}

/// Where a chart's legend sits inside the plot area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPosition {
    /// Top right corner.
    #[default]
    TopRight,
    /// Middle of the plot (the empty inside of a loop).
    Centre,
    /// Bottom middle.
    BottomCentre,
}

const PANEL_W: f64 = 640.0;
const PANEL_H: f64 = 360.0;
const MARGIN_L: f64 = 64.0;
const MARGIN_R: f64 = 16.0;
const MARGIN_T: f64 = 32.0;
const MARGIN_B: f64 = 46.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Tick positions covering `[lo, hi]` at a 1-2-5 step.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return vec![lo];
    }
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn tick_label(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{x:.0e}")
    } else if a >= 10.0 || (x - x.round()).abs() < 1e-9 {
        format!("{x:.0}")
    } else if a >= 1.0 {
        format!("{x:.1}")
    } else {
        let s = format!("{x:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

fn padded(lo: f64, hi: f64, pad: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let d = lo.abs().max(1.0) * 0.1;
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * pad;
    (lo - d, hi + d)
}

impl Chart {
    fn data_range(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in self.series.iter().flat_map(|s| &s.points) {
            if p[0].is_finite() && p[1].is_finite() {
                x0 = x0.min(p[0]);
                x1 = x1.max(p[0]);
                y0 = y0.min(p[1]);
                y1 = y1.max(p[1]);
            }
        }
        for (y, ..) in &self.hlines {
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
        let x = padded(x0, x1, 0.02);
        let y = match self.y_range {
            Some(r) => r,
            None => padded(y0, y1, 0.05),
        };
        (x, y)
    }

    /// The chart as an `<svg>` element of `PANEL_W × PANEL_H` at `(ox, oy)`.
    fn render(&self, ox: f64, oy: f64) -> String {
        let ((mut x0, mut x1), (mut y0, mut y1)) = self.data_range();
        let pw = PANEL_W - MARGIN_L - MARGIN_R;
        let ph = PANEL_H - MARGIN_T - MARGIN_B;
        if self.equal_aspect {
            let sx = pw / (x1 - x0);
            let sy = ph / (y1 - y0);
            if sx > sy {
                let c = 0.5 * (x0 + x1);
                let half = 0.5 * pw / sy;
                (x0, x1) = (c - half, c + half);
            } else {
                let c = 0.5 * (y0 + y1);
                let half = 0.5 * ph / sx;
                (y0, y1) = (c - half, c + half);
            }
        }
        let px = |x: f64| MARGIN_L + (x - x0) / (x1 - x0) * pw;
        let py = |y: f64| MARGIN_T + (y1 - y) / (y1 - y0) * ph;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg x="{ox}" y="{oy}" width="{PANEL_W}" height="{PANEL_H}" viewBox="0 0 {PANEL_W} {PANEL_H}">"#
        );
        let _ = writeln!(
            s,
            r#"<rect x="0" y="0" width="{PANEL_W}" height="{PANEL_H}" fill="white"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="20" font-size="15" text-anchor="middle" font-weight="bold">{}</text>"#,
            MARGIN_L + pw / 2.0,
            esc(&self.title)
        );
        let _ = writeln!(
            s,
            r#"<defs><clipPath id="clip{ox}_{oy}"><rect x="{MARGIN_L}" y="{MARGIN_T}" width="{pw}" height="{ph}"/></clipPath></defs>"#
        );
        for (lo, hi, colour, _) in &self.bands {
            let (a, b) = (py(hi.min(y1)), py(lo.max(y0)));
            if b > a {
                let _ = writeln!(
                    s,
                    r#"<rect x="{MARGIN_L}" y="{a:.2}" width="{pw}" height="{:.2}" fill="{colour}" opacity="0.5"/>"#,
                    b - a
                );
            }
        }
        // Grid and ticks.
        for t in ticks(x0, x1) {
            let x = px(t);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.2}" y1="{MARGIN_T}" x2="{x:.2}" y2="{:.2}" stroke="#e0e0e0"/><text x="{x:.2}" y="{:.2}" font-size="11" text-anchor="middle">{}</text>"##,
                MARGIN_T + ph,
                MARGIN_T + ph + 15.0,
                tick_label(t)
            );
        }
        for t in ticks(y0, y1) {
            let y = py(t);
            let _ = writeln!(
                s,
                r##"<line x1="{MARGIN_L}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e0e0e0"/><text x="{:.2}" y="{:.2}" font-size="11" text-anchor="end">{}</text>"##,
                MARGIN_L + pw,
                MARGIN_L - 5.0,
                y + 4.0,
                tick_label(t)
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{MARGIN_L}" y="{MARGIN_T}" width="{pw}" height="{ph}" fill="none" stroke="black"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"#,
            MARGIN_L + pw / 2.0,
            PANEL_H - 8.0,
            esc(&self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text x="14" y="{:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 14 {:.1})">{}</text>"#,
            MARGIN_T + ph / 2.0,
            MARGIN_T + ph / 2.0,
            esc(&self.y_label)
        );
        let _ = writeln!(s, r#"<g clip-path="url(#clip{ox}_{oy})">"#);
        for (y, colour, _) in &self.hlines {
            let _ = writeln!(
                s,
                r#"<line x1="{MARGIN_L}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{colour}" stroke-dasharray="6 4"/>"#,
                py(*y),
                MARGIN_L + pw,
                py(*y)
            );
        }
        for series in &self.series {
            let dash = if series.dashed {
                r#" stroke-dasharray="5 3""#
            } else {
                ""
            };
            let mut run: Vec<String> = Vec::new();
            let flush = |run: &mut Vec<String>, s: &mut String| {
                if run.len() > 1 {
                    let _ = writeln!(
                        s,
                        r#"<polyline fill="none" stroke="{}" stroke-width="{}"{dash} points="{}"/>"#,
                        series.colour,
                        series.width,
                        run.join(" ")
                    );
                }
                run.clear();
            };
            for p in &series.points {
                if p[0].is_finite() && p[1].is_finite() {
                    run.push(format!("{:.2},{:.2}", px(p[0]), py(p[1])));
                } else {
                    flush(&mut run, &mut s);
                }
            }
            flush(&mut run, &mut s);
        }
        s.push_str("</g>\n");
        // Legend.
        let mut entries: Vec<(String, String, bool)> = self
            .series
            .iter()
            .filter(|x| !x.label.is_empty())
            .map(|x| (x.label.clone(), x.colour.clone(), false))
            .collect();
        entries.extend(
            self.hlines
                .iter()
                .filter(|h| !h.2.is_empty())
                .map(|h| (h.2.clone(), h.1.clone(), false)),
        );
        entries.extend(
            self.bands
                .iter()
                .filter(|b| !b.3.is_empty())
                .map(|b| (b.3.clone(), b.2.clone(), true)),
        );
        if !entries.is_empty() {
            let lw = 12.0
                + 7.0
                    * entries
                        .iter()
                        .map(|e| e.0.chars().count())
                        .max()
                        .unwrap_or(0) as f64
                + 28.0;
            let lh = 8.0 + 16.0 * entries.len() as f64;
            let (lx, ly) = match self.legend {
                LegendPosition::TopRight => (MARGIN_L + pw - lw - 6.0, MARGIN_T + 6.0),
                LegendPosition::Centre => (MARGIN_L + (pw - lw) / 2.0, MARGIN_T + (ph - lh) / 2.0),
                LegendPosition::BottomCentre => {
                    (MARGIN_L + (pw - lw) / 2.0, MARGIN_T + ph - lh - 6.0)
                }
            };
            let _ = writeln!(
                s,
                r##"<rect x="{lx:.1}" y="{ly:.1}" width="{lw:.1}" height="{lh:.1}" fill="white" opacity="0.85" stroke="#999"/>"##
            );
            for (i, (label, colour, band)) in entries.iter().enumerate() {
                let y = ly + 14.0 + 16.0 * i as f64;
                if *band {
                    let _ = writeln!(
                        s,
                        r#"<rect x="{:.1}" y="{:.1}" width="20" height="8" fill="{colour}" opacity="0.5"/>"#,
                        lx + 6.0,
                        y - 7.0
                    );
                } else {
                    let _ = writeln!(
                        s,
                        r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="2.5"/>"#,
                        lx + 6.0,
                        y - 3.0,
                        lx + 26.0,
                        y - 3.0
                    );
                }
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{y:.1}" font-size="11">{}</text>"#,
                    lx + 32.0,
                    esc(label)
                );
            }
        }
        s.push_str("</svg>\n");
        s
    }
}

/// Bars of one figure per variant.
#[derive(Debug, Clone)]
pub struct BarPanel {
    /// Title (the figure and its unit).
    pub title: String,
    /// `(variant, value)` bars.
    pub bars: Vec<(String, f64)>,
}

impl BarPanel {
    fn render(&self, ox: f64, oy: f64, w: f64, h: f64) -> String {
        let (ml, mr, mt, mb) = (56.0, 10.0, 30.0, 36.0);
        let pw = w - ml - mr;
        let ph = h - mt - mb;
        let top = self
            .bars
            .iter()
            .map(|b| b.1)
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
        let top = if top > 0.0 { top * 1.15 } else { 1.0 };
        let py = |v: f64| mt + ph * (1.0 - v / top);
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg x="{ox}" y="{oy}" width="{w}" height="{h}" viewBox="0 0 {w} {h}"><rect width="{w}" height="{h}" fill="white"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="18" font-size="13" text-anchor="middle" font-weight="bold">{}</text>"#,
            ml + pw / 2.0,
            esc(&self.title)
        );
        for t in ticks(0.0, top) {
            let y = py(t);
            let _ = writeln!(
                s,
                r##"<line x1="{ml}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e0e0e0"/><text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{}</text>"##,
                ml + pw,
                ml - 4.0,
                y + 3.5,
                tick_label(t)
            );
        }
        let n = self.bars.len().max(1) as f64;
        let slot = pw / n;
        for (i, (label, v)) in self.bars.iter().enumerate() {
            let x = ml + slot * (i as f64 + 0.2);
            let bw = slot * 0.6;
            if v.is_finite() {
                let y = py(v.max(0.0));
                let _ = writeln!(
                    s,
                    r#"<rect x="{x:.2}" y="{y:.2}" width="{bw:.2}" height="{:.2}" fill="{}"/><text x="{:.2}" y="{:.2}" font-size="10" text-anchor="middle">{}</text>"#,
                    mt + ph - y,
                    variant_colour(label),
                    x + bw / 2.0,
                    y - 3.0,
                    format_value(*v)
                );
            } else {
                let _ = writeln!(
                    s,
                    r#"<text x="{:.2}" y="{:.2}" font-size="10" text-anchor="middle">n/a</text>"#,
                    x + bw / 2.0,
                    mt + ph - 3.0
                );
            }
            let _ = writeln!(
                s,
                r#"<text x="{:.2}" y="{:.2}" font-size="11" text-anchor="middle">{}</text>"#,
                x + bw / 2.0,
                mt + ph + 15.0,
                esc(label)
            );
        }
        let _ = writeln!(
            s,
            r#"<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="black"/></svg>"#
        );
        s
    }
}

fn format_value(v: f64) -> String {
    let a = v.abs();
    if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.1 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn document(width: f64, height: f64, body: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\" font-family=\"Helvetica, Arial, sans-serif\">\n{body}</svg>\n"
    )
}

/// Charts on a grid of `columns`, as an SVG document.
pub fn chart_grid(charts: &[Chart], columns: usize) -> String {
    let columns = columns.max(1);
    let rows = charts.len().div_ceil(columns).max(1);
    let mut body = String::new();
    for (i, c) in charts.iter().enumerate() {
        let (col, row) = (i % columns, i / columns);
        body.push_str(&c.render(col as f64 * PANEL_W, row as f64 * PANEL_H));
    }
    document(columns as f64 * PANEL_W, rows as f64 * PANEL_H, &body)
}

/// Bar panels on one row of `columns`, as an SVG document.
pub fn bar_grid(panels: &[BarPanel], columns: usize) -> String {
    let (w, h) = (300.0, 250.0);
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let mut body = String::new();
    for (i, p) in panels.iter().enumerate() {
        let (col, row) = (i % columns, i / columns);
        body.push_str(&p.render(col as f64 * w, row as f64 * h, w, h));
    }
    document(columns as f64 * w, rows as f64 * h, &body)
}

/// One run's records with its analysis, for plotting.
#[derive(Debug, Clone, Copy)]
pub struct PlotRun<'a> {
    /// Variant name.
    pub variant: &'a str,
    /// The run's records.
    pub records: &'a [StepRecord],
    /// Its analysis (samples aligned with `records`).
    pub analysis: &'a RunAnalysis,
    /// Names of its candidates.
    pub candidates: &'a [&'a str],
}

/// The four trajectories over the course (true positions).
pub fn trajectories_svg(runs: &[PlotRun<'_>], course: &[[f64; 2]]) -> String {
    let mut series = vec![Series {
        dashed: true,
        width: 3.0,
        ..Series::new("course", "#bbbbbb", course.to_vec())
    }];
    for r in runs {
        series.push(Series::new(
            r.variant,
            variant_colour(r.variant),
            r.records
                .iter()
                .take(r.analysis.samples.len())
                .map(|x| [x.state.pose.x, x.state.pose.y])
                .collect(),
        ));
    }
    let chart = Chart {
        title: "Trajectories on the test course (test terrain)".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series,
        equal_aspect: true,
        legend: LegendPosition::Centre,
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
}

fn time_series(
    runs: &[PlotRun<'_>],
    f: impl Fn(&StepRecord, &SampleMetrics) -> f64,
) -> Vec<Series> {
    runs.iter()
        .map(|r| {
            Series::new(
                r.variant,
                variant_colour(r.variant),
                r.records
                    .iter()
                    .zip(&r.analysis.samples)
                    .map(|(x, s)| [x.t, f(x, s)])
                    .collect(),
            )
        })
        .collect()
}

/// Lateral error against time per variant, with the SMPC's limit.
pub fn lateral_svg(runs: &[PlotRun<'_>], limit: f64) -> String {
    let chart = Chart {
        title: "Lateral error (true position)".into(),
        x_label: "time (s)".into(),
        y_label: "lateral error (m)".into(),
        series: time_series(runs, |_, s| s.lateral),
        hlines: vec![
            (limit, "#555555".into(), format!("limit ±{limit} m")),
            (-limit, "#555555".into(), String::new()),
        ],
        legend: LegendPosition::BottomCentre,
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
}

/// Speed against time per variant, with the course's speed reference of
/// the first run.
pub fn speed_svg(runs: &[PlotRun<'_>]) -> String {
    let mut series = time_series(runs, |x, _| x.state.twist.v);
    if let Some(r) = runs.first() {
        series.push(Series {
            dashed: true,
            ..Series::new(
                format!("v_ref ({})", r.variant),
                "#444444",
                r.records
                    .iter()
                    .zip(&r.analysis.samples)
                    .map(|(x, s)| [x.t, s.speed_ref])
                    .collect(),
            )
        });
    }
    let turn = Chart {
        title: "Turn rate".into(),
        x_label: "time (s)".into(),
        y_label: "ω (rad/s)".into(),
        series: time_series(runs, |x, _| x.state.twist.omega),
        legend: LegendPosition::Centre,
        ..Chart::default()
    };
    let speed = Chart {
        title: "Speed".into(),
        x_label: "time (s)".into(),
        y_label: "v (m/s)".into(),
        series,
        legend: LegendPosition::BottomCentre,
        ..Chart::default()
    };
    chart_grid(&[speed, turn], 1)
}

/// MM's posterior of each candidate against time (like the paper's Fig. 7),
/// the dead band of the switching rule shaded for two candidates.
pub fn posterior_svg(run: &PlotRun<'_>, threshold: f64) -> String {
    let colours = ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e"];
    let mut series = Vec::new();
    for (j, name) in run.candidates.iter().enumerate() {
        series.push(Series::new(
            format!("p({name})"),
            colours[j % colours.len()],
            run.records
                .iter()
                .map(|x| [x.t, x.posterior.get(j).copied().unwrap_or(f64::NAN)])
                .collect(),
        ));
    }
    let active_label = format!("active model (0 = {})", run.candidates.join(", 1 = "));
    series.push(Series {
        dashed: true,
        width: 1.0,
        ..Series::new(
            active_label,
            "#000000",
            run.records
                .iter()
                .map(|x| [x.t, x.report.active as f64])
                .collect(),
        )
    });
    let bands = if run.candidates.len() == 2 {
        // No switch while p_best < (1 + threshold)·p_active: p within
        // [1/(2 + threshold), (1 + threshold)/(2 + threshold)].
        let lo = 1.0 / (2.0 + threshold);
        vec![(lo, 1.0 - lo, "#c8c8c8".to_owned(), "dead band".to_owned())]
    } else {
        Vec::new()
    };
    let chart = Chart {
        title: format!("{}: model posterior (eq. 17)", run.variant),
        x_label: "time (s)".into(),
        y_label: "probability".into(),
        series,
        bands,
        // Headroom above 1 for the legend.
        y_range: Some((-0.05, 1.45)),
        ..Chart::default()
    };
    chart_grid(&[chart], 1)
}

/// M-RMSE and M-RMSZ against time per variant for speed and turn rate
/// (like the paper's Fig. 6).
pub fn multi_step_svg(runs: &[PlotRun<'_>]) -> String {
    let pick = |f: fn(&SampleMetrics) -> Option<(f64, f64)>, z: bool| {
        time_series(runs, move |_, s| {
            f(s).map_or(f64::NAN, |m| if z { m.1 } else { m.0 })
        })
    };
    let charts = [
        Chart {
            title: "M-RMSE, speed".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSE v (m/s)".into(),
            series: pick(|s| s.multi_step_v, false),
            ..Chart::default()
        },
        Chart {
            title: "M-RMSZ, speed".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSZ v".into(),
            series: pick(|s| s.multi_step_v, true),
            hlines: vec![(1.0, "#555555".into(), "calibrated (1)".into())],
            ..Chart::default()
        },
        Chart {
            title: "M-RMSE, turn rate".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSE ω (rad/s)".into(),
            series: pick(|s| s.multi_step_omega, false),
            ..Chart::default()
        },
        Chart {
            title: "M-RMSZ, turn rate".into(),
            x_label: "time (s)".into(),
            y_label: "M-RMSZ ω".into(),
            series: pick(|s| s.multi_step_omega, true),
            hlines: vec![(1.0, "#555555".into(), "calibrated (1)".into())],
            ..Chart::default()
        },
    ];
    chart_grid(&charts, 2)
}

/// Bars of the headline figures per variant (like the paper's Fig. 5 and
/// the means of Fig. 6).
pub fn metrics_svg(runs: &[RunSummary]) -> String {
    let panel = |title: &str, f: fn(&RunSummary) -> f64| BarPanel {
        title: title.into(),
        bars: runs.iter().map(|r| (r.variant.clone(), f(r))).collect(),
    };
    bar_grid(
        &[
            panel("lateral RMS (m)", |r| r.lateral_rms_m),
            panel("lateral p95 (m)", |r| r.lateral_p95_m),
            panel("mean step cost", |r| r.step_cost_mean),
            panel("cumulative cost", |r| r.cumulative_cost),
            panel("time (s)", |r| r.time_s),
            panel("M-RMSE v (m/s)", |r| r.m_rmse_v),
            panel("M-RMSZ v", |r| r.m_rmsz_v),
            panel("M-RMSE ω (rad/s)", |r| r.m_rmse_omega),
            panel("M-RMSZ ω", |r| r.m_rmsz_omega),
            panel("step time p50 (µs)", |r| r.step_time_p50_us),
        ],
        5,
    )
}

/// Training and validation loss per epoch of the four networks.
pub fn training_svg(history: &[EpochReport]) -> String {
    let mut charts = Vec::new();
    for role in [NetworkRole::Forward, NetworkRole::Inverse] {
        for ch in infeat::Channel::ALL {
            let of = |f: fn(&EpochReport) -> f64| -> Vec<[f64; 2]> {
                history
                    .iter()
                    .filter(|r| r.role == role && r.channel == ch)
                    .map(|r| [r.epoch as f64, f(r)])
                    .collect()
            };
            let unit = match (role, ch) {
                (NetworkRole::Forward, infeat::Channel::Speed) => "m/s²",
                (NetworkRole::Forward, infeat::Channel::TurnRate) => "rad/s²",
                (NetworkRole::Inverse, infeat::Channel::Speed) => "m/s",
                (NetworkRole::Inverse, infeat::Channel::TurnRate) => "rad/s",
            };
            let channel = match ch {
                infeat::Channel::Speed => "speed",
                infeat::Channel::TurnRate => "turn rate",
            };
            charts.push(Chart {
                title: format!("{role} model, {channel} channel"),
                x_label: "epoch".into(),
                y_label: format!("mean |error| ({unit})"),
                series: vec![
                    Series::new("training split", "#1f77b4", of(|r| r.train_loss)),
                    Series::new("validation split", "#ff7f0e", of(|r| r.validation_loss)),
                ],
                ..Chart::default()
            });
        }
    }
    chart_grid(&charts, 2)
}

// ---------------------------------------------------------------------------
// report.md
// ---------------------------------------------------------------------------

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(-0.73, 2.4);
        assert!(t.len() >= 3);
        assert!(t.iter().all(|x| (-0.73..=2.4).contains(x)));
        assert_eq!(ticks(1.0, 1.0), vec![1.0]);
    }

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

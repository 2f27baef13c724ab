//! What every figure draws from: a run's records with its analysis, the
//! colour of its variant, and a per-sample figure against time.

use crate::report::charts::Series;
use crate::running::closed_loop::StepRecord;
use crate::running::metrics::{RunAnalysis, SampleMetrics};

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

/// One series per run: `f` of each record and its sample against time.
pub(super) fn time_series(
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

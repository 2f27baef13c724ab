//! The accuracy figures of a forward/inverse pair (paper Sec. IV-B):
//! percentiles of the forward, inverse and round-trip errors, computed with
//! the exported core networks, the ones the robot runs.

use infeat::mlp::FeatureMlp;
use serde::{Deserialize, Serialize};

use crate::world::dataset::ChannelSample;
use crate::world::stats::{self, interpolated_quantile};

/// The 50th, 75th and 95th percentiles of a set of absolute errors.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl Percentiles {
    /// Percentiles of `|e|` over `errors` (linear interpolation between
    /// order statistics, as numpy's default); all zero for no errors, NaN
    /// errors sort last.
    pub fn of_abs(errors: impl IntoIterator<Item = f64>) -> Self {
        let mut e: Vec<f64> = errors.into_iter().map(f64::abs).collect();
        e.sort_by(f64::total_cmp);
        let at = |q: f64| -> f64 { interpolated_quantile(&e, q).unwrap_or(0.0) };
        Self {
            p50: at(0.5),
            p75: at(0.75),
            p95: at(0.95),
        }
    }
}

/// The paper's Sec. IV-B accuracy figures of one channel's pair, in the
/// channel's units (m/s² and m/s for speed, rad/s² and rad/s for turn rate).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ChannelAccuracy {
    /// Samples evaluated.
    pub samples: usize,
    /// `|f(v, ω, u) − ξ'|` against the measured rate.
    pub forward: Percentiles,
    /// `|f⁻¹(v, ω, ξ'^f) − u|` against the true command.
    pub inverse: Percentiles,
    /// `|f(v, ω, f⁻¹(v, ω, ξ'^f)) − ξ'^f|`.
    pub round_trip: Percentiles,
    /// `|ξ' − median(ξ')|`: the best constant predictor, for scale.
    pub constant_predictor: Percentiles,
}

/// Both channels' accuracy (the `model_accuracy` of `summary.json`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ModelAccuracy {
    /// Speed channel.
    pub speed: ChannelAccuracy,
    /// Turn-rate channel.
    pub turn_rate: ChannelAccuracy,
}

/// The median (0 for no values).
fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    stats::median(&mut values)
}

/// The accuracy of a forward/inverse pair on `samples`.
pub fn evaluate_pair(
    forward: &FeatureMlp<f64>,
    inverse: &FeatureMlp<f64>,
    samples: &[ChannelSample],
) -> ChannelAccuracy {
    let mut fwd = Vec::with_capacity(samples.len());
    let mut inv = Vec::with_capacity(samples.len());
    let mut round = Vec::with_capacity(samples.len());
    for s in samples {
        let feature = forward.forward(&s.inputs());
        let command = inverse.forward(&[s.v, s.omega, feature]);
        fwd.push(feature - s.rate);
        inv.push(command - s.command);
        round.push(forward.forward(&[s.v, s.omega, command]) - feature);
    }
    let centre = median(samples.iter().map(|s| s.rate).collect());
    ChannelAccuracy {
        samples: samples.len(),
        forward: Percentiles::of_abs(fwd),
        inverse: Percentiles::of_abs(inv),
        round_trip: Percentiles::of_abs(round),
        constant_predictor: Percentiles::of_abs(samples.iter().map(|s| s.rate - centre)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate() {
        let p = Percentiles::of_abs((0..=100).map(|i| -(i as f64)));
        assert_eq!((p.p50, p.p75, p.p95), (50.0, 75.0, 95.0));
        assert_eq!(Percentiles::of_abs([]), Percentiles::default());
    }
}

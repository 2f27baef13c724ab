//! The order statistics every layer reports with, each named for its method
//! so that a figure says how it was computed.
//!
//! ```
//! use infeat_sim::world::stats::{interpolated_quantile, median, nearest_rank};
//! let mut xs = [4.0, 1.0, 3.0, 2.0];
//! assert_eq!(nearest_rank(&mut xs, 0.5), 3.0); // rank round(0.5 · 3) = 2 of 0..=3
//! assert_eq!(median(&mut xs), 2.5); // the two middle values averaged
//! assert_eq!(interpolated_quantile(&xs, 0.5), Some(2.5)); // xs is sorted now
//! ```

/// The `q` quantile (0..=1) of `xs` by nearest rank: the element at rank
/// `round(q (n − 1))` of the sorted values; sorts `xs`. NaN for an empty
/// slice. Step times, instruction counts and the benchmark's figures use it.
pub fn nearest_rank(xs: &mut [f64], q: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    let idx = ((xs.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    xs[idx.min(xs.len() - 1)]
}

/// The `q` quantile (0..=1) of the already sorted `sorted` by linear
/// interpolation between order statistics (numpy's default); `None` for an
/// empty slice. The paper's accuracy percentiles use it.
pub fn interpolated_quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    match (sorted.get(lo), sorted.get(hi)) {
        (Some(&a), Some(&b)) => Some(a + (pos - lo as f64) * (b - a)),
        _ => None,
    }
}

/// The median of `xs`, the two middle values averaged for an even count;
/// sorts `xs`. NaN for an empty slice.
pub fn median(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    let k = xs.len();
    if k % 2 == 1 {
        xs[k / 2]
    } else {
        0.5 * (xs[k / 2 - 1] + xs[k / 2])
    }
}

//! The reference path and the contouring errors the SMPC follows it with
//! (paper Sec. III-A4, ref. \[36\]: contouring control).
//!
//! The paper leaves the path-reference terms out of its cost (eqs. 24–25) and
//! refers to contouring control for them. This module supplies them:
//!
//! * [`Path`]: a polyline through up to `N` waypoints, parametrised by arc
//!   length `s`, with a unit tangent per segment, a curvature estimate per
//!   vertex and a continuous reference heading ([`Path::point_at`]).
//! * The approximate contouring and lag errors of model predictive
//!   contouring control (Lam, Manzie & Good; Liniger et al.) and their
//!   gradients, the linearisation the SMPC needs ([`Path::errors_at`]):
//!
//!   `e_c = n(s)ᵀ (p − r(s))`, `e_l = t(s)ᵀ (p − r(s))`,
//!
//!   with `r(s)` the path point, `t(s)` the unit tangent of the segment
//!   holding `s` and `n(s)` the *left* normal (`t` turned by +90°). So `e_c > 0` when the robot is left of the
//!   path and `e_l > 0` when it is ahead of `r(s)`. (Liniger et al. use the
//!   opposite signs for both; only the sign convention differs.)
//! * A projection that stays local to the last progress ([`Path::project`]),
//!   so that a hairpin or a self-crossing path never makes the progress jump
//!   to another leg that happens to pass nearer.
//! * A speed reference ([`SpeedProfile`]) from a speed cap, a lateral
//!   acceleration limit and a braking deceleration.
//!
//! ## Curvature and reference heading
//!
//! Each interior vertex `i` spreads its signed turning angle `Δφ_i` (positive
//! for left turns) over a hat function: zero at `s_i − b_i`, peak `κ_i` at
//! the vertex, zero again at `s_i + a_i`, with the reaches `b_i`, `a_i` the
//! lengths `ℓ_{i−1}`, `ℓ_i` of the two adjacent segments, each capped at
//! four times the other one, and the peak `κ_i = Δφ_i / ((b_i + a_i) / 2)`
//! so that the hat integrates to `Δφ_i`. The curvature `κ(s)` is the sum of
//! the hats (the two end vertices have none: the path is straight beyond its
//! ends), and the **reference heading** is its integral,
//!
//! `ψ(s) = ψ_0 + ∫_0^s κ ds`,
//!
//! with `ψ_0` the first segment's direction. So the reference heading is
//! continuous along the whole path, `dψ/ds = κ` holds exactly, and
//! `ψ` equals each segment's direction where no hat reaches (beyond four
//! neighbour lengths along a straight next to short chords) and returns to
//! it past every vertex. Uncapped (neighbouring lengths within a factor 4,
//! any even sampling of a curve) the hats of the two vertices of a segment
//! cover it and `κ` is linear between the vertex values
//! `κ_i = Δφ_i / ((ℓ_{i−1} + ℓ_i) / 2)`: on a polygon inscribed in a circle
//! of radius `R` this is `1/R` to second order in the segment length, even
//! for uneven spacing; the reference heading at a vertex is the
//! length-weighted mean of the two segment directions, the circle's tangent
//! there to the same order, and with even spacing it is the chord direction
//! at each segment's midpoint. `∫ κ ds` over the path equals the total
//! turning angle exactly.
//!
//! The reference heading is what the SMPC's heading error and turn-rate
//! reference `v_ref·κ` (its time derivative along the path) are taken
//! against. The contouring and lag errors, by contrast, are measured against
//! the polyline itself, along the direction of the segment holding `s`
//! ([`Projection::normal`]). Before, the heading was that segment direction
//! too: constant along a segment and jumping by the full turning angle at
//! each vertex (11.25° at the vertices of the demo course's 16-chord half
//! circles), a jump every plan that crossed a vertex saw in its heading cost
//! while its turn-rate reference `v_ref·κ` was smooth.
//!
//! ## Panic contract
//!
//! [`Path::new`] validates its input (count, finiteness, overflow) and is the
//! only fallible step. After that, no query panics on any input: a progress
//! `s` outside `[0, length]` (or NaN) is clamped into it (NaN to 0), a NaN or
//! negative window is an empty one, and a non-finite query point gives
//! non-finite errors but a valid progress. Every loop runs over at most `N`
//! segments.
//!
//! ```
//! use infeat::path::{Path, PathError, SpeedProfile};
//!
//! // An L-shaped path: 10 m east, then 10 m north.
//! let path: Path<f64, 8> = Path::new(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])?;
//! assert!((path.length() - 20.0).abs() < 1e-12);
//!
//! // The robot is half a metre left of the first leg; last progress 3.5 m.
//! let proj = path.project([4.0, 0.5], 3.5, 2.0);
//! assert!((proj.s - 4.0).abs() < 1e-12);
//! assert!((proj.contouring - 0.5).abs() < 1e-12);
//! assert!(proj.lag.abs() < 1e-12);
//!
//! // Linearised errors at a progress along the SMPC horizon.
//! let e = path.errors_at([4.0, 0.5], 3.0);
//! assert!((e.contouring - 0.5).abs() < 1e-12);
//! assert!((e.lag - 1.0).abs() < 1e-12); // one metre ahead of r(3)
//! assert_eq!(e.d_lag_dp, [1.0, 0.0]);
//!
//! // 1.5 m/s at most, 0.5 m/s² sideways, brake at 0.5 m/s² to stop at the end.
//! let speed = SpeedProfile::new(1.5, 0.5, 0.5)?;
//! assert!((speed.speed_ref(&path, 5.0) - 1.5).abs() < 1e-12);
//! assert_eq!(speed.speed_ref(&path, path.length()), 0.0);
//! # Ok::<(), PathError>(())
//! ```

use crate::scalar::{atan2, cos, fmax, fmin, sin, sqrt, wrap_angle};
use crate::Scalar;
use heapless::Vec;

/// Why a [`Path`] or a [`SpeedProfile`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathError {
    /// Fewer than two waypoints were given.
    TooFewPoints,
    /// More waypoints were given than the path's capacity `N`.
    TooManyPoints,
    /// A waypoint is NaN or infinite, or a segment length overflows.
    NonFinite,
    /// Fewer than two distinct points remain after dropping duplicates.
    Degenerate,
    /// A speed-profile parameter is not finite and positive.
    InvalidParameter,
}

impl core::fmt::Display for PathError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            PathError::TooFewPoints => "a path needs at least two waypoints",
            PathError::TooManyPoints => "more waypoints than the path's capacity",
            PathError::NonFinite => "a waypoint or segment length is not finite",
            PathError::Degenerate => "fewer than two distinct waypoints",
            PathError::InvalidParameter => "speed-profile parameters must be finite and positive",
        })
    }
}

impl core::error::Error for PathError {}

/// A point of the path at progress `s`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathPoint<T> {
    /// East, m.
    pub x: T,
    /// North, m.
    pub y: T,
    /// Reference heading, rad, in `(−π, π]`, from the x axis
    /// counter-clockwise: continuous along the path with derivative
    /// `curvature` (see the [module docs](self)); near a vertex it differs
    /// from the direction of the segment holding the point.
    pub heading: T,
    /// Signed curvature, 1/m (positive turning left).
    pub curvature: T,
    /// Arc length from the start, m.
    pub s: T,
}

impl<T: Scalar> PathPoint<T> {
    /// Unit tangent of the reference heading, `[cos heading, sin heading]`.
    #[inline]
    pub fn tangent(&self) -> [T; 2] {
        [cos(self.heading), sin(self.heading)]
    }

    /// Unit left normal of the reference heading, `[−sin heading, cos heading]`.
    #[inline]
    pub fn normal(&self) -> [T; 2] {
        [-sin(self.heading), cos(self.heading)]
    }
}

/// The contouring and lag errors at a given progress, with their
/// linearisation.
///
/// With `t` the unit tangent, `n` the left normal and `r` the path point at
/// `s`: `e_c = nᵀ(p − r)`, `e_l = tᵀ(p − r)`. The derivatives with respect to
/// `s` are those of a smooth curve with the path's interpolated curvature `κ`
/// (`t' = κ n`, `n' = −κ t`): `∂e_c/∂s = −κ e_l`, `∂e_l/∂s = κ e_c − 1`.
/// Along one segment of the polyline itself `t` is constant; the smooth-curve
/// form is what a dense polyline approximates and what keeps the
/// linearisation informed about the bend ahead.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContouringErrors<T> {
    /// `e_c`, m: signed lateral error, left of the path positive.
    pub contouring: T,
    /// `e_l`, m: along-tangent error, ahead of `r(s)` positive.
    pub lag: T,
    /// `∂e_c/∂p = n`.
    pub d_contouring_dp: [T; 2],
    /// `∂e_l/∂p = t`.
    pub d_lag_dp: [T; 2],
    /// `∂e_c/∂s = −κ e_l` (smooth-curve form).
    pub d_contouring_ds: T,
    /// `∂e_l/∂s = κ e_c − 1` (smooth-curve form).
    pub d_lag_ds: T,
}

/// The nearest path point to a query point within a progress window
/// ([`Path::project`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Projection<T> {
    /// Progress of the nearest point, m.
    pub s: T,
    /// The nearest point.
    pub point: PathPoint<T>,
    /// Contouring error at `s` (left positive), m.
    pub contouring: T,
    /// Lag error at `s`, m: zero unless the nearest point is an end of the
    /// window or of the path.
    pub lag: T,
    /// `∂e_c/∂p`: the left normal of the segment the contouring error is
    /// measured against. Within a vertex's reach it differs a little from
    /// the normal of `point.heading`, the smoothed reference heading.
    pub normal: [T; 2],
    /// `∂e_l/∂p` with the progress `s` following `p` as the projection
    /// does: zero where the nearest point lies inside a segment (moving
    /// `p` moves `s` along and `e_l` stays zero), the segment's tangent
    /// where it is pinned to a vertex (outside a bend), to an end of the
    /// path or to an end of the search window (`s` stays put and `e_l`
    /// measures the overshoot).
    pub d_lag_dp: [T; 2],
    /// `∂s/∂p` likewise: the segment's tangent where the nearest point lies
    /// inside a segment, zero where it is pinned. With it the reference
    /// heading at the projection moves as `∂ψ/∂p = κ ∂s/∂p`.
    pub d_progress_dp: [T; 2],
    /// Euclidean distance from the query point to `point`, m.
    pub distance: T,
}

impl<T: Scalar> Projection<T> {
    /// Heading error of a robot heading `theta` against the reference
    /// heading at the projection, wrapped to `(−π, π]`.
    #[inline]
    pub fn heading_error(&self, theta: T) -> T {
        heading_error(theta, self.point.heading)
    }
}

/// `theta − path_heading` wrapped to `(−π, π]`.
#[inline]
pub fn heading_error<T: Scalar>(theta: T, path_heading: T) -> T {
    wrap_angle(theta - path_heading)
}

/// One straight piece of the polyline, as the lookups use it. A path
/// stores less of it ([`Stored`]) and makes the rest from the neighbours
/// ([`Path::segment`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Segment<T> {
    start: [T; 2],
    /// Unit vector from `start` to the next vertex.
    tangent: [T; 2],
    /// Direction of `tangent`, rad.
    heading: T,
    /// Arc length at `start`.
    s0: T,
    length: T,
    /// Curvature at `start` and at the next vertex.
    k0: T,
    k1: T,
    /// How far the start vertex's curvature reaches into this segment, and
    /// how far back from its end the next vertex's does (both in
    /// `(0, length]`; see [`REACH_RATIO`]).
    r0: T,
    r1: T,
}

/// What a path keeps of a [`Segment`]: 6 scalars of its 11. The tangent
/// is the chord to the next vertex over `length` (as it was computed
/// first), `k1` the next segment's `k0`, and the reaches the lengths
/// capped by the neighbours' ([`REACH_RATIO`]): all recomputed exactly.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Stored<T> {
    start: [T; 2],
    heading: T,
    s0: T,
    length: T,
    /// Curvature at `start`.
    k0: T,
}

/// How far a vertex's curvature reaches into an adjacent segment, in
/// lengths of the segment on the vertex's other side: at most the whole
/// adjacent segment, and at most this many times the other one. Even
/// samplings of a curve (neighbouring lengths within a factor 4) are not
/// affected; a straight next to a short chord keeps its own direction
/// beyond four chord lengths from the corner.
const REACH_RATIO: f64 = 4.0;

impl<T: Scalar> Segment<T> {
    fn point(&self, u: T) -> PathPoint<T> {
        let u = if u >= self.length {
            self.length
        } else if u > T::ZERO {
            u
        } else {
            T::ZERO
        };
        // The hats of the two vertices: the start vertex's falls from k0 to
        // zero over r0, the next vertex's rises from zero to k1 over the
        // last r1. The heading integrates them: the chord direction minus
        // what is left of the start vertex's turn, plus what has begun of
        // the next vertex's.
        let before = fmax(self.r0 - u, T::ZERO);
        let after = fmax(u - (self.length - self.r1), T::ZERO);
        let curvature = self.k0 * (before / self.r0) + self.k1 * (after / self.r1);
        let half = T::of(0.5);
        let heading = wrap_angle(
            self.heading - self.k0 * (before * before / self.r0) * half
                + self.k1 * (after * after / self.r1) * half,
        );
        PathPoint {
            x: self.start[0] + self.tangent[0] * u,
            y: self.start[1] + self.tangent[1] * u,
            heading,
            curvature,
            s: self.s0 + u,
        }
    }
}

/// `√(dx² + dy²)` without overflow for large finite components.
fn hypot<T: Scalar>(dx: T, dy: T) -> T {
    let scale = dx.abs().max(dy.abs());
    if scale > T::ZERO {
        let (a, b) = (dx / scale, dy / scale);
        scale * sqrt(a * a + b * b)
    } else {
        T::ZERO
    }
}

/// The straight segments through `waypoints` (finite, at least two), each
/// with the waypoint it ends at: consecutive waypoints closer together than
/// a few rounding errors of their coordinates are merged, keeping the
/// first; a length or arc length that overflows is `NonFinite`. Curvature
/// is left at zero.
fn pieces<T: Scalar>(
    mut waypoints: impl Iterator<Item = [T; 2]>,
) -> impl Iterator<Item = Result<(Segment<T>, [T; 2]), PathError>> {
    let merge_tol = T::of(8.0) * T::EPSILON;
    let mut last = waypoints.next().unwrap_or_default();
    let mut s = T::ZERO;
    waypoints.filter_map(move |w| {
        let (dx, dy) = (w[0] - last[0], w[1] - last[1]);
        let length = hypot(dx, dy);
        if !length.finite() {
            return Some(Err(PathError::NonFinite));
        }
        let magnitude = last[0]
            .abs()
            .max(last[1].abs())
            .max(w[0].abs())
            .max(w[1].abs());
        if length <= merge_tol * (T::ONE + magnitude) {
            return None;
        }
        let segment = Segment {
            start: last,
            tangent: [dx / length, dy / length],
            heading: atan2(dy, dx),
            s0: s,
            length,
            k0: T::ZERO,
            k1: T::ZERO,
            r0: length,
            r1: length,
        };
        s += length;
        if !s.finite() {
            return Some(Err(PathError::NonFinite));
        }
        last = w;
        Some(Ok((segment, w)))
    })
}

/// An arc-length-parametrised polyline through up to `N` waypoints.
///
/// See the [module docs](self) for the curvature scheme and the panic
/// contract. Stored inline: about `6 N` scalars.
#[derive(Debug, Clone)]
pub struct Path<T: Scalar, const N: usize> {
    /// Never empty once built (only [`Path::empty`] is); `segments.len() + 1`
    /// vertices.
    segments: Vec<Stored<T>, N>,
    /// The last vertex.
    end: [T; 2],
    length: T,
}

impl<T: Scalar, const N: usize> Path<T, N> {
    /// No path at all (length 0, every projection at the origin): the
    /// path of an unconfigured controller, all zero bits so that a
    /// `static` holding it stays in `.bss`. [`Path::new`] never makes one.
    pub(crate) const fn empty() -> Self {
        Path {
            segments: Vec::new(),
            end: [T::ZERO; 2],
            length: T::ZERO,
        }
    }

    /// Builds the path through `waypoints` in order.
    ///
    /// Consecutive waypoints closer together than a few rounding errors of
    /// their coordinates (`8 ε (1 + max |coordinate|)`) are merged, keeping
    /// the first, since such a segment has no reliable direction.
    ///
    /// # Errors
    /// [`PathError::TooFewPoints`] for fewer than 2 waypoints,
    /// [`PathError::TooManyPoints`] for more than `N` (counted before
    /// merging), [`PathError::NonFinite`] for a NaN or infinite coordinate or
    /// an overflowing length, [`PathError::Degenerate`] when fewer than 2
    /// distinct points remain.
    pub fn new(waypoints: &[[T; 2]]) -> Result<Self, PathError> {
        let mut path = Self::empty();
        path.rebuild(waypoints)?;
        Ok(path)
    }

    /// [`Path::new`] in place: the path through `waypoints` replaces this
    /// one, with no path passing through the stack (a node's path upload on
    /// a microcontroller). On error the path is unchanged.
    pub fn rebuild(&mut self, waypoints: &[[T; 2]]) -> Result<(), PathError> {
        self.rebuild_from(waypoints.iter().copied())
    }

    /// [`Path::rebuild`] through waypoints read as they are needed (the
    /// bytes of a path upload: [`crate::protocol::path_waypoints`]), so
    /// that none is copied out first. They are read three times.
    pub fn rebuild_from(
        &mut self,
        waypoints: impl ExactSizeIterator<Item = [T; 2]> + Clone,
    ) -> Result<(), PathError> {
        if waypoints.len() < 2 {
            return Err(PathError::TooFewPoints);
        }
        if waypoints.len() > N {
            return Err(PathError::TooManyPoints);
        }
        if waypoints.clone().any(|w| !(w[0].finite() && w[1].finite())) {
            return Err(PathError::NonFinite);
        }
        // Every error first, so that one leaves the path as it was; the
        // segments are then computed again, into place.
        let mut count = 0usize;
        for piece in pieces(waypoints.clone()) {
            piece?;
            count += 1;
        }
        if count == 0 {
            return Err(PathError::Degenerate);
        }
        self.segments.clear();
        // Both set by the first of the (at least one) pieces.
        let (mut end, mut length) = ([T::ZERO; 2], T::ZERO);
        // Interior vertex i joins segments i-1 and i. Its hat reaches
        // `back` into segment i-1 and `ahead` into segment i and integrates
        // to the turning angle.
        let ratio = T::of(REACH_RATIO);
        let mut previous: Option<Segment<T>> = None;
        for (b, to) in pieces(waypoints).flatten() {
            let k0 = previous.map_or(T::ZERO, |a| {
                let cross = a.tangent[0] * b.tangent[1] - a.tangent[1] * b.tangent[0];
                let dot = a.tangent[0] * b.tangent[0] + a.tangent[1] * b.tangent[1];
                let turn = atan2(cross, dot);
                let back = a.length.min(ratio * b.length);
                let ahead = b.length.min(ratio * a.length);
                turn / ((back + ahead) * T::of(0.5))
            });
            // Room was checked: at most `N − 1` segments.
            let _ = self.segments.push(Stored {
                start: b.start,
                heading: b.heading,
                s0: b.s0,
                length: b.length,
                k0,
            });
            end = to;
            length = b.s0 + b.length;
            previous = Some(b);
        }
        self.end = end;
        self.length = length;
        Ok(())
    }

    /// Total arc length, m.
    #[inline]
    pub fn length(&self) -> T {
        self.length
    }

    /// Number of vertices kept after merging duplicates (at least 2).
    #[inline]
    pub fn vertex_count(&self) -> usize {
        self.segments.len() + 1
    }

    /// The `i`-th kept vertex with its progress, vertex curvature and the
    /// reference heading there (between the two segments' directions; the
    /// segment's own at the two ends). `None` past the end.
    pub fn vertex(&self, i: usize) -> Option<PathPoint<T>> {
        let n = self.segments.len();
        if i < n {
            return Some(self.segment(i).point(T::ZERO));
        }
        (n > 0 && i == n).then(|| {
            let last = self.segment(n - 1);
            let mut point = last.point(last.length);
            [point.x, point.y] = self.end;
            point.s = self.length;
            point
        })
    }

    /// `s` clamped to `[0, length]`; NaN gives 0.
    #[inline]
    pub fn clamp_progress(&self, s: T) -> T {
        if s >= self.length {
            self.length
        } else if s > T::ZERO {
            s
        } else {
            T::ZERO
        }
    }

    /// Index of the segment holding progress `s` (already clamped); a vertex
    /// belongs to its outgoing segment, the end to the last segment.
    fn segment_index(&self, s: T) -> usize {
        self.segments
            .partition_point(|seg| seg.s0 <= s)
            .saturating_sub(1)
            .min(self.segments.len().saturating_sub(1))
    }

    /// Segment `i` (the last one past the end; a zero one for
    /// [`Path::empty`]), made whole from what is stored of it and of its
    /// neighbours: the very values a build computes.
    fn segment(&self, i: usize) -> Segment<T> {
        let segments = self.segments.as_slice();
        let i = i.min(segments.len().saturating_sub(1));
        let Some(seg) = segments.get(i) else {
            return Segment::default();
        };
        let before = i.checked_sub(1).and_then(|j| segments.get(j));
        let after = segments.get(i + 1);
        // The lengths are finite and positive: `min` without its NaN
        // handling (a call into libm on the microcontroller).
        let reach = |other: &Stored<T>| {
            let capped = T::of(REACH_RATIO) * other.length;
            if capped < seg.length {
                capped
            } else {
                seg.length
            }
        };
        Segment {
            start: seg.start,
            tangent: self.tangent(i, seg),
            heading: seg.heading,
            s0: seg.s0,
            length: seg.length,
            k0: seg.k0,
            k1: after.map_or(T::ZERO, |n| n.k0),
            r0: before.map_or(seg.length, reach),
            r1: after.map_or(seg.length, reach),
        }
    }

    /// The unit tangent of segment `i` (`seg`): the chord to the next
    /// vertex over its length, as [`pieces`] computed it.
    #[inline]
    fn tangent(&self, i: usize, seg: &Stored<T>) -> [T; 2] {
        let to = self.segments.get(i + 1).map_or(self.end, |n| n.start);
        [
            (to[0] - seg.start[0]) / seg.length,
            (to[1] - seg.start[1]) / seg.length,
        ]
    }

    /// The path point at progress `s`, clamped to `[0, length]`.
    pub fn point_at(&self, s: T) -> PathPoint<T> {
        let s = self.clamp_progress(s);
        self.point_on(&self.segment(self.segment_index(s)), s)
    }

    /// The point at the clamped progress `s` of `seg`, the segment holding it.
    fn point_on(&self, seg: &Segment<T>, s: T) -> PathPoint<T> {
        let u = if s >= self.length {
            seg.length
        } else {
            fmin(fmax(s - seg.s0, T::ZERO), seg.length)
        };
        let mut point = seg.point(u);
        point.s = s;
        if s >= self.length {
            // Exactly the last waypoint, not `start + t·length` rounded.
            [point.x, point.y] = self.end;
        }
        point
    }

    /// Contouring and lag errors of `p` against the path point at `s`
    /// (clamped to `[0, length]`), with their gradients; see
    /// [`ContouringErrors`]. Past an end the lag error measures the overshoot.
    pub fn errors_at(&self, p: [T; 2], s: T) -> ContouringErrors<T> {
        let s = self.clamp_progress(s);
        let seg = self.segment(self.segment_index(s));
        Self::errors_against(p, &self.point_on(&seg, s), seg.tangent)
    }

    /// The errors of `p` against the path point `r` on a segment of tangent `t`.
    fn errors_against(p: [T; 2], r: &PathPoint<T>, t: [T; 2]) -> ContouringErrors<T> {
        let n = [-t[1], t[0]];
        let d = [p[0] - r.x, p[1] - r.y];
        let contouring = n[0] * d[0] + n[1] * d[1];
        let lag = t[0] * d[0] + t[1] * d[1];
        ContouringErrors {
            contouring,
            lag,
            d_contouring_dp: n,
            d_lag_dp: t,
            d_contouring_ds: -r.curvature * lag,
            d_lag_ds: r.curvature * contouring - T::ONE,
        }
    }

    /// Projects `p` onto the path near the last progress `s_hint`.
    ///
    /// Searches only the progress range `[s_hint − window/4, s_hint + window]`
    /// (clamped to the path) and returns the nearest path point in it. The
    /// quarter window behind lets the progress step back a little (noise, a
    /// small overshoot) without ever reaching a leg that is far behind along
    /// the path. Choose `window` larger than the distance the robot can
    /// travel between two calls and smaller than the along-path distance
    /// between two parts of the path that come close to each other (the two
    /// legs of a hairpin, the two branches at a self-crossing): then the
    /// progress stays on the leg it was on.
    ///
    /// Being the nearest point of a polyline, the progress of a point `o` off
    /// the path on the inside of a bend can run up to `|o| sin φ` ahead just
    /// before a vertex turning by φ and as far behind just after it; the
    /// quarter window behind absorbs that.
    ///
    /// `s_hint` is clamped (NaN to 0); a NaN or negative `window` searches
    /// only the point at `s_hint`; an infinite one searches the whole path.
    /// A non-finite `p` gives the path point at `s_hint` with non-finite
    /// errors.
    pub fn project(&self, p: [T; 2], s_hint: T, window: T) -> Projection<T> {
        let (mut projection, _) = self.nearest(p, s_hint, window, None);
        projection.distance = hypot(p[0] - projection.point.x, p[1] - projection.point.y);
        projection
    }

    /// [`Path::project`] without the distance (left zero), with the index
    /// of the segment holding the projection: what the SMPC's rollout needs
    /// (with [`SpeedProfile::speed_ref_near`]) at every stage of every
    /// trial, where a square root and the lookups again are a few percent
    /// of the microcontroller's step.
    ///
    /// `near`, if given, is a segment near the search range's start (the
    /// previous stage's projection): the range's segments are then stepped
    /// to from it, the same indices as the binary search finds.
    pub(crate) fn nearest(
        &self,
        p: [T; 2],
        s_hint: T,
        window: T,
        near: Option<usize>,
    ) -> (Projection<T>, usize) {
        let hint = self.clamp_progress(s_hint);
        let ahead = if window > T::ZERO { window } else { T::ZERO };
        let behind = ahead * T::of(0.25);
        if !(p[0].finite() && p[1].finite()) {
            return self.nearest_at(p, hint, true);
        }
        self.nearest_near(p, hint - behind, hint + ahead, near)
    }

    /// The nearest path point to `p` with progress in `[s_lo, s_hi]` (each
    /// clamped to the path; an inverted range is the single point `s_lo`).
    /// With `s_lo = 0`, `s_hi = length` this is the global nearest point.
    pub fn project_range(&self, p: [T; 2], s_lo: T, s_hi: T) -> Projection<T> {
        let (mut projection, _) = self.nearest_near(p, s_lo, s_hi, None);
        projection.distance = hypot(p[0] - projection.point.x, p[1] - projection.point.y);
        projection
    }

    /// [`Path::project_range`] as [`Path::nearest`] gives it.
    /// `near`: see [`Path::nearest`].
    fn nearest_near(
        &self,
        p: [T; 2],
        s_lo: T,
        s_hi: T,
        near: Option<usize>,
    ) -> (Projection<T>, usize) {
        let lo = self.clamp_progress(s_lo);
        let hi = fmax(self.clamp_progress(s_hi), lo);
        let first = match near {
            Some(i) => self.segment_index_near(lo, i),
            None => self.segment_index(lo),
        };
        let last = self.segment_index_near(hi, first);

        let mut best_s = lo;
        let mut best_i = first;
        let mut best_pinned = true;
        let mut best_d2: Option<T> = None;
        let segments = self.segments.as_slice();
        for (i, seg) in segments.iter().enumerate().take(last + 1).skip(first) {
            let tangent = self.tangent(i, seg);
            let u_lo = fmax(lo - seg.s0, T::ZERO);
            let u_hi = fmax(fmin(hi - seg.s0, seg.length), u_lo);
            let along = tangent[0] * (p[0] - seg.start[0]) + tangent[1] * (p[1] - seg.start[1]);
            // A NaN `along` falls through to `u_lo`.
            let (u, pinned) = if along >= u_hi {
                (u_hi, true)
            } else if along > u_lo {
                (along, false)
            } else {
                (u_lo, true)
            };
            let fx = seg.start[0] + tangent[0] * u - p[0];
            let fy = seg.start[1] + tangent[1] * u - p[1];
            let d2 = fx * fx + fy * fy;
            if best_d2.is_none_or(|b| d2 < b) {
                best_d2 = Some(d2);
                best_s = seg.s0 + u;
                best_i = i;
                best_pinned = pinned;
            }
        }
        let s = self.clamp_progress(fmin(fmax(best_s, lo), hi));
        let index = self.segment_index_near(s, best_i);
        self.nearest_at_index(p, s, index, best_pinned)
    }

    /// [`Path::segment_index`] found by stepping from segment `near`: the
    /// same index (the segments' starts increase), a step or none from the
    /// projection's own segment instead of a binary search.
    fn segment_index_near(&self, s: T, near: usize) -> usize {
        let segments = self.segments.as_slice();
        let last = segments.len().saturating_sub(1);
        let mut i = near.min(last);
        while i > 0 && segments.get(i).is_some_and(|seg| seg.s0 > s) {
            i -= 1;
        }
        while i < last && segments.get(i + 1).is_some_and(|seg| seg.s0 <= s) {
            i += 1;
        }
        i
    }

    /// The projection of `p` at progress `s` (clamped), without the
    /// distance, and the index of the segment holding it.
    fn nearest_at(&self, p: [T; 2], s: T, pinned: bool) -> (Projection<T>, usize) {
        // One segment lookup for the point and its errors.
        let s = self.clamp_progress(s);
        self.nearest_at_index(p, s, self.segment_index(s), pinned)
    }

    /// [`Path::nearest_at`] at a clamped `s` in segment `index`.
    fn nearest_at_index(
        &self,
        p: [T; 2],
        s: T,
        index: usize,
        pinned: bool,
    ) -> (Projection<T>, usize) {
        let seg = self.segment(index);
        let point = self.point_on(&seg, s);
        let e = Self::errors_against(p, &point, seg.tangent);
        let projection = Projection {
            s: point.s,
            point,
            contouring: e.contouring,
            lag: e.lag,
            normal: e.d_contouring_dp,
            d_lag_dp: if pinned { e.d_lag_dp } else { [T::ZERO; 2] },
            d_progress_dp: if pinned { [T::ZERO; 2] } else { e.d_lag_dp },
            distance: T::ZERO,
        };
        (projection, index)
    }

    /// The last vertex of the path.
    #[inline]
    pub fn end_point(&self) -> [T; 2] {
        self.end
    }

    /// The first vertex of the path.
    #[inline]
    pub fn start_point(&self) -> [T; 2] {
        self.segment(0).start
    }
}

/// A speed reference along a [`Path`]: a cap, a lateral-acceleration limit in
/// bends and braking to a stop at the end.
///
/// ```text
/// v_ref(s)² = min( v_max²,
///                  a_lat_max / |κ(s)|,                          bend here
///                  min_{vertices j ahead} a_lat_max/|κ_j| + 2·decel·(s_j − s),  brake for bends ahead
///                  2·decel·(L − s) )                            stop at the end
/// ```
///
/// The third term, capped at `v_max²`, is the braking look-ahead: the
/// reference never asks for more speed than lets the robot slow down, at
/// `decel`, to the bend limit of any vertex ahead. Between two vertices
/// `|κ|` never exceeds the larger of theirs, but it can still rise faster
/// than braking at `decel` follows (the vertex terms bound the speed
/// exactly at the vertices). The scan ahead
/// stops once `2·decel·(s_j − s) ≥ v_max²`, and never exceeds `N` vertices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedProfile<T> {
    v_max: T,
    a_lat_max: T,
    decel: T,
}

impl<T: Scalar> Default for SpeedProfile<T> {
    /// 1.2 m/s, 0.6 m/s² lateral, 0.5 m/s² braking: a walking-pace ground
    /// robot of the Grizzly's size.
    fn default() -> Self {
        Self {
            v_max: T::of(1.2),
            a_lat_max: T::of(0.6),
            decel: T::of(0.5),
        }
    }
}

impl<T: Scalar> SpeedProfile<T> {
    /// All zero (the blank state of an unconfigured controller).
    pub(crate) const fn zeroed() -> Self {
        SpeedProfile {
            v_max: T::ZERO,
            a_lat_max: T::ZERO,
            decel: T::ZERO,
        }
    }

    /// `v_max` (m/s), `a_lat_max` (m/s²) and braking `decel` (m/s²).
    ///
    /// # Errors
    /// [`PathError::InvalidParameter`] unless all three are finite and
    /// positive.
    pub fn new(v_max: T, a_lat_max: T, decel: T) -> Result<Self, PathError> {
        let ok = |x: T| x.finite() && x > T::ZERO;
        if ok(v_max) && ok(a_lat_max) && ok(decel) {
            Ok(Self {
                v_max,
                a_lat_max,
                decel,
            })
        } else {
            Err(PathError::InvalidParameter)
        }
    }

    /// Speed cap, m/s.
    #[inline]
    pub fn v_max(&self) -> T {
        self.v_max
    }

    /// Lateral-acceleration limit, m/s².
    #[inline]
    pub fn a_lat_max(&self) -> T {
        self.a_lat_max
    }

    /// Braking deceleration, m/s².
    #[inline]
    pub fn decel(&self) -> T {
        self.decel
    }

    /// `min(v_max, √(a_lat_max / |κ|))`, m/s; `v_max` on a straight.
    pub fn bend_limit(&self, curvature: T) -> T {
        sqrt(self.bend_limit_sq(curvature))
    }

    fn bend_limit_sq(&self, curvature: T) -> T {
        let v2 = self.v_max * self.v_max;
        let k = curvature.abs();
        // Written without a division so that κ = 0 needs no special case.
        if k * v2 <= self.a_lat_max {
            v2
        } else if k.finite() {
            self.a_lat_max / k
        } else {
            T::ZERO
        }
    }

    /// The reference speed at progress `s` (clamped to the path), m/s; see
    /// the type docs. Zero at the end of the path.
    pub fn speed_ref<const N: usize>(&self, path: &Path<T, N>, s: T) -> T {
        let s = path.clamp_progress(s);
        let index = path.segment_index(s);
        let curvature = path.point_on(&path.segment(index), s).curvature;
        self.speed_ref_near(path, s, curvature, index)
    }

    /// [`SpeedProfile::speed_ref`] at a progress `s` already clamped, with
    /// the curvature there and the index of the segment holding it, as a
    /// [`Path::nearest`] projection gives them: the same bits without
    /// looking them up again.
    pub(crate) fn speed_ref_near<const N: usize>(
        &self,
        path: &Path<T, N>,
        s: T,
        curvature: T,
        index: usize,
    ) -> T {
        let two_decel = self.decel + self.decel;
        let v2_max = self.v_max * self.v_max;
        let mut v2 = self
            .bend_limit_sq(curvature)
            .min(two_decel * (path.length() - s));
        let segments = path.segments.as_slice();
        for (j, seg) in segments.iter().enumerate().skip(index) {
            let s_next = seg.s0 + seg.length;
            let braking = two_decel * (s_next - s);
            if braking >= v2_max {
                break;
            }
            if s_next > s {
                // The curvature at the segment's end vertex.
                let k1 = segments.get(j + 1).map_or(T::ZERO, |n| n.k0);
                v2 = fmin(v2, self.bend_limit_sq(k1) + braking);
            }
        }
        sqrt(fmax(v2, T::ZERO))
    }
}

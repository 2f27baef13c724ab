//! Reference path, projection, contouring errors and speed reference
//! (`infeat::path`).

use core::f64::consts::PI;
use infeat::path::{heading_error, Path, PathError, SpeedProfile};
use proptest::prelude::*;

const CAP: usize = 512;
type P = Path<f64, CAP>;

fn arc(cx: f64, cy: f64, r: f64, a0: f64, a1: f64, n: usize) -> Vec<[f64; 2]> {
    (0..=n)
        .map(|i| {
            let a = a0 + (a1 - a0) * i as f64 / n as f64;
            [cx + r * a.cos(), cy + r * a.sin()]
        })
        .collect()
}

/// Leg 1 east along y = 0, a left half-turn of radius 0.5, leg 2 west along
/// y = 1: the legs, `leg` long, are 1 m apart.
fn hairpin(leg: f64) -> Vec<[f64; 2]> {
    let mut pts = vec![[0.0, 0.0]];
    pts.extend(arc(leg, 0.5, 0.5, -PI / 2.0, PI / 2.0, 40));
    pts.push([0.0, 1.0]);
    pts
}

/// `x = 5 cos t, y = 2.5 sin 2t`, t ∈ [0, 2π]: crosses itself at the origin
/// at t = π/2 (heading south-west) and t = 3π/2 (heading south-east), a
/// quarter and three quarters of the way along.
fn figure_eight(n: usize) -> Vec<[f64; 2]> {
    (0..=n)
        .map(|i| {
            let t = 2.0 * PI * i as f64 / n as f64;
            [5.0 * t.cos(), 2.5 * (2.0 * t).sin()]
        })
        .collect()
}

/// Independent nearest point over every segment: (distance, s).
fn brute_nearest(pts: &[[f64; 2]], p: [f64; 2]) -> (f64, f64) {
    let mut best = (f64::INFINITY, 0.0);
    let mut s0 = 0.0;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = d[0] * d[0] + d[1] * d[1];
        let len = len2.sqrt();
        let u = (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
        let f = [a[0] + u * d[0], a[1] + u * d[1]];
        let dist = ((p[0] - f[0]).powi(2) + (p[1] - f[1]).powi(2)).sqrt();
        if dist < best.0 {
            best = (dist, s0 + u * len);
        }
        s0 += len;
    }
    best
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

// ---------------------------------------------------------------- geometry

#[test]
fn straight_line() {
    let path = P::new(&[[1.0, 1.0], [4.0, 5.0]]).unwrap();
    assert!(close(path.length(), 5.0, 1e-12));
    let q = path.point_at(2.5);
    assert!(close(q.x, 2.5, 1e-12) && close(q.y, 3.0, 1e-12));
    assert!(close(q.heading, 4f64.atan2(3.0), 1e-12));
    assert_eq!(q.curvature, 0.0);
    // Clamping at both ends and for NaN.
    assert_eq!(path.point_at(-3.0).s, 0.0);
    assert_eq!(path.point_at(f64::NAN).s, 0.0);
    let end = path.point_at(99.0);
    assert_eq!(end.s, path.length());
    assert!(close(end.x, 4.0, 1e-12) && close(end.y, 5.0, 1e-12));
    let t = q.tangent();
    assert!(close(t[0], 0.6, 1e-12) && close(t[1], 0.8, 1e-12));
    let n = q.normal();
    assert!(close(n[0], -0.8, 1e-12) && close(n[1], 0.6, 1e-12));
}

#[test]
fn contouring_sign_is_left_positive() {
    let east = P::new(&[[0.0, 0.0], [10.0, 0.0]]).unwrap();
    let west = P::new(&[[10.0, 0.0], [0.0, 0.0]]).unwrap();
    let p = [3.0, 0.7];
    assert!(close(east.project(p, 3.0, 2.0).contouring, 0.7, 1e-12));
    assert!(close(west.project(p, 7.0, 2.0).contouring, -0.7, 1e-12));
    // Inside a counter-clockwise circle is left of it.
    let ccw = P::new(&arc(0.0, 0.0, 2.0, 0.0, PI, 100)).unwrap();
    let inside = ccw.project([0.0, 1.5], ccw.length() / 2.0, 1.0);
    assert!(inside.contouring > 0.49 && inside.contouring < 0.5);
    let cw = P::new(&arc(0.0, 0.0, 2.0, PI, 0.0, 100)).unwrap();
    let inside = cw.project([0.0, 1.5], cw.length() / 2.0, 1.0);
    assert!(inside.contouring < -0.49 && inside.contouring > -0.5);
    // Lag: positive ahead of r(s).
    let e = east.errors_at([5.0, -1.0], 4.0);
    assert!(close(e.lag, 1.0, 1e-12) && close(e.contouring, -1.0, 1e-12));
}

#[test]
fn circle_curvature_is_one_over_radius() {
    let r = 2.0;
    for (a0, a1, sign) in [(0.0, 1.9 * PI, 1.0), (0.0, -1.9 * PI, -1.0)] {
        let path = P::new(&arc(0.0, 0.0, r, a0, a1, 300)).unwrap();
        assert!(close(path.length(), 1.9 * PI * r, 1e-3));
        for i in 1..path.vertex_count() - 1 {
            let v = path.vertex(i).unwrap();
            assert!(close(v.curvature, sign / r, 1e-4 / r), "{}", v.curvature);
        }
        // Interpolated between interior vertices, away from the two ends.
        let h = path.length() / 1000.0;
        for k in 10..990 {
            let q = path.point_at(k as f64 * h);
            assert!(close(q.curvature, sign / r, 1e-4 / r));
        }
        // The ends are straight by convention.
        assert_eq!(path.vertex(0).unwrap().curvature, 0.0);
        assert_eq!(path.point_at(path.length()).curvature, 0.0);
    }
}

#[test]
fn s_curve_curvature_changes_sign() {
    // Left quarter turn then right quarter turn, radius 3.
    let mut pts = arc(0.0, 3.0, 3.0, -PI / 2.0, 0.0, 60);
    let right = arc(6.0, 3.0, 3.0, PI, PI / 2.0, 60);
    pts.extend_from_slice(&right[1..]);
    let path = P::new(&pts).unwrap();
    let quarter = PI * 3.0 / 2.0;
    assert!(close(path.length(), 2.0 * quarter, 1e-3));
    let first = path.point_at(quarter * 0.5);
    let second = path.point_at(quarter * 1.5);
    assert!(close(first.curvature, 1.0 / 3.0, 1e-4));
    assert!(close(second.curvature, -1.0 / 3.0, 1e-4));
    assert!(close(first.heading, PI / 4.0, 0.03));
    assert!(close(second.heading, PI / 4.0, 0.03));
    // Heading continuous-ish: adjacent samples never jump more than one vertex turn.
    let h = path.length() / 500.0;
    for k in 0..500 {
        let a = path.point_at(k as f64 * h).heading;
        let b = path.point_at((k + 1) as f64 * h).heading;
        assert!(heading_error(b, a).abs() < 0.03);
    }
}

#[test]
fn duplicates_are_merged() {
    let path = P::new(&[[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]]).unwrap();
    assert_eq!(path.vertex_count(), 3);
    assert!(close(path.length(), 3.0, 1e-12));
    assert!(path.vertex(3).is_none());
    let corner = path.vertex(1).unwrap();
    // Quarter left turn over a mean segment length of 1.5.
    assert!(close(corner.curvature, (PI / 2.0) / 1.5, 1e-12));
    assert_eq!(path.start_point(), [0.0, 0.0]);
    assert_eq!(path.end_point(), [1.0, 2.0]);
}

#[test]
fn bad_inputs_are_errors() {
    assert_eq!(P::new(&[]).unwrap_err(), PathError::TooFewPoints);
    assert_eq!(P::new(&[[0.0, 0.0]]).unwrap_err(), PathError::TooFewPoints);
    assert_eq!(
        P::new(&[[0.0, 0.0], [f64::NAN, 1.0]]).unwrap_err(),
        PathError::NonFinite
    );
    assert_eq!(
        P::new(&[[0.0, f64::INFINITY], [1.0, 1.0]]).unwrap_err(),
        PathError::NonFinite
    );
    assert_eq!(
        P::new(&[[-f64::MAX, 0.0], [f64::MAX, 0.0]]).unwrap_err(),
        PathError::NonFinite
    );
    assert_eq!(
        P::new(&[[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]).unwrap_err(),
        PathError::Degenerate
    );
    let pts: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 0.0]).collect();
    assert_eq!(
        Path::<f64, 4>::new(&pts).unwrap_err(),
        PathError::TooManyPoints
    );
    assert!(Path::<f64, 5>::new(&pts).is_ok());
    assert_eq!(
        Path::<f64, 0>::new(&pts[..2]).unwrap_err(),
        PathError::TooManyPoints
    );
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_eq!(
            SpeedProfile::new(bad, 1.0, 1.0).unwrap_err(),
            PathError::InvalidParameter
        );
        assert!(SpeedProfile::new(1.0, bad, 1.0).is_err());
        assert!(SpeedProfile::new(1.0, 1.0, bad).is_err());
    }
    assert!(!PathError::Degenerate.to_string().is_empty());
}

#[test]
fn f32_agrees_with_f64() {
    let pts = figure_eight(200);
    let pts32: Vec<[f32; 2]> = pts.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
    let p64 = P::new(&pts).unwrap();
    let p32 = Path::<f32, CAP>::new(&pts32).unwrap();
    assert!(close(p32.length() as f64, p64.length(), 1e-4));
    for k in 0..100 {
        let s = p64.length() * k as f64 / 100.0;
        let (a, b) = (p64.point_at(s), p32.point_at(s as f32));
        assert!(close(a.x, b.x as f64, 1e-4) && close(a.y, b.y as f64, 1e-4));
        assert!(heading_error(a.heading, b.heading as f64).abs() < 1e-4);
        assert!(close(
            a.curvature,
            b.curvature as f64,
            1e-2 * (1.0 + a.curvature.abs())
        ));
        let q = [a.x + 0.1, a.y - 0.2];
        let (j, k32) = (
            p64.project(q, s, 1.0),
            p32.project([q[0] as f32, q[1] as f32], s as f32, 1.0),
        );
        assert!(close(j.distance, k32.distance as f64, 1e-4));
    }
}

// ------------------------------------------------------------- projection

#[test]
fn hairpin_projection_stays_on_its_leg() {
    let path = P::new(&hairpin(10.0)).unwrap();
    let leg2_start = path.length() - 10.0;
    // Nearer to leg 2 (0.2 m) than to leg 1 (0.8 m).
    let p = [5.0, 0.8];
    let global = path.project_range(p, 0.0, path.length());
    assert!(global.s > leg2_start, "global nearest is on leg 2");
    assert!(close(global.distance, 0.2, 1e-12));
    let local = path.project(p, 4.8, 2.0);
    assert!(close(local.s, 5.0, 1e-12));
    assert!(close(local.contouring, 0.8, 1e-12));
    assert!(close(local.point.heading, 0.0, 1e-12));
    // And the other way round: hint on leg 2, point nearer to leg 1.
    let p = [5.0, 0.2];
    let s2 = leg2_start + 5.0;
    let local = path.project(p, s2 + 0.3, 2.0);
    assert!(close(local.s, s2, 1e-9));
    assert!(close(local.contouring, 0.8, 1e-9)); // leg 2 heads west: left is south
    assert!(close(local.heading_error(PI), 0.0, 1e-9));
}

#[test]
fn figure_eight_crossing_keeps_the_branch() {
    let path = P::new(&figure_eight(400)).unwrap();
    let l = path.length();
    // The crossings are at a quarter and three quarters of the length by symmetry.
    let (s1, s2) = (0.25 * l, 0.75 * l);
    let c1 = path.point_at(s1);
    let c2 = path.point_at(s2);
    assert!(c1.x.abs() < 1e-2 && c1.y.abs() < 1e-2 && c2.x.abs() < 1e-2);
    let t2 = c2.tangent();
    // 0.3 m along branch 2 past the crossing, 0.05 m off it: nearer to branch 2.
    let p = [0.3 * t2[0] + 0.05 * t2[1], 0.3 * t2[1] - 0.05 * t2[0]];
    let global = path.project_range(p, 0.0, l);
    assert!((global.s - s2).abs() < 1.0, "global nearest is on branch 2");
    let local = path.project(p, s1 - 0.2, 2.0);
    assert!((local.s - s1).abs() < 1.0, "stays on branch 1: {}", local.s);
    assert!(heading_error(local.point.heading, c1.heading).abs() < 0.3);
    assert!(local.distance > global.distance);
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    #[test]
    fn figure_eight_local_projection_stays_in_window(
        along in -1.0f64..1.0,
        off in -0.3f64..0.3,
        hint_back in 0.0f64..0.3,
    ) {
        let path = P::new(&figure_eight(300)).unwrap();
        let l = path.length();
        let s1 = 0.25 * l;
        let c2 = path.point_at(0.75 * l);
        let t2 = c2.tangent();
        let p = [along * t2[0] + off * t2[1], along * t2[1] - off * t2[0]];
        let hint = s1 - hint_back;
        let window = 2.0;
        let local = path.project(p, hint, window);
        prop_assert!(local.s >= hint - window / 4.0 - 1e-12);
        prop_assert!(local.s <= hint + window + 1e-12);
        // On branch 1, far from branch 2's progress.
        prop_assert!((local.s - 0.75 * l).abs() > 5.0);
    }

    /// On an x-monotone path with slopes of at most 0.8, every path point
    /// within `d` of `p` lies within `2 √(1 + 0.8²) d` of arc length of the
    /// foot of the perpendicular, so a local window around the foot finds the
    /// global nearest point.
    #[test]
    fn local_projection_equals_global_nearest(
        ys in prop::collection::vec(-0.8f64..0.8, 2..40),
        frac in 0.0f64..1.0,
        off in -0.3f64..0.3,
        hint_err in -0.2f64..0.2,
    ) {
        let mut y = 0.0;
        let pts: Vec<[f64; 2]> = ys
            .iter()
            .enumerate()
            .map(|(i, dy)| {
                y += dy;
                [i as f64, y]
            })
            .collect();
        let path = P::new(&pts).unwrap();
        let s_star = frac * path.length();
        let foot = path.point_at(s_star);
        let n = foot.normal();
        let p = [foot.x + off * n[0], foot.y + off * n[1]];
        let local = path.project(p, s_star + hint_err, 8.0);
        let (d_ref, _) = brute_nearest(&pts, p);
        prop_assert!((local.distance - d_ref).abs() <= 1e-9, "{} vs {}", local.distance, d_ref);
        let q = path.point_at(local.s);
        let d_q = ((p[0] - q.x).powi(2) + (p[1] - q.y).powi(2)).sqrt();
        prop_assert!((d_q - d_ref).abs() <= 1e-9);
        let global = path.project_range(p, f64::NEG_INFINITY, f64::INFINITY);
        prop_assert!((global.distance - d_ref).abs() <= 1e-9);
        // The foot of the perpendicular is within |off|.
        prop_assert!(local.distance <= off.abs() + 1e-9);
    }

    /// Walking along the path with the hint updated, the progress never goes
    /// back. On the path exactly; with a lateral offset `o` inside a bend, the
    /// nearest point of a polyline jumps to the next segment just before a
    /// vertex (up to `|o| sin φ` ahead, φ the vertex's turn) and back to the
    /// previous one just after it (up to `|o| sin φ` behind), so allow that.
    #[test]
    fn progress_is_monotone_walking_along(
        offset in -0.3f64..0.3,
        noise in prop::collection::vec(-1.0f64..1.0, 200),
    ) {
        let mut pts = arc(0.0, 3.0, 3.0, -PI / 2.0, 0.0, 60);
        let right = arc(6.0, 3.0, 3.0, PI, PI / 2.0, 60);
        pts.extend_from_slice(&right[1..]);
        let path = P::new(&pts).unwrap();
        let turn = (PI / 2.0) / 60.0;
        let step = path.length() / 200.0;
        let (mut s_on, mut s_off) = (0.0, 0.0);
        for (k, eps) in noise.iter().enumerate() {
            let s = (k as f64 + 0.5 + 0.3 * eps) * step;
            let r = path.point_at(s);
            let on = path.project([r.x, r.y], s_on, 0.5);
            prop_assert!(on.s >= s_on - 1e-9, "on-path progress went back");
            prop_assert!((on.s - s).abs() < 1e-9);
            s_on = on.s;
            let n = r.normal();
            let off = path.project([r.x + offset * n[0], r.y + offset * n[1]], s_off, 0.5);
            let jump = offset.abs() * turn.sin();
            prop_assert!(off.s >= s_off - 2.0 * jump - 1e-5, "{} after {}", off.s, s_off);
            prop_assert!((off.s - s).abs() <= jump + 1e-5, "{} at {}", off.s, s);
            s_off = off.s;
        }
    }

    /// Contouring and lag errors are linear in p: exact gradients; their
    /// s-derivatives match finite differences on a dense circle.
    #[test]
    fn error_gradients_match_finite_differences(
        px in -4.0f64..4.0,
        py in -4.0f64..4.0,
        segment in 50usize..450,
    ) {
        let r = 2.0;
        let path = P::new(&arc(0.0, 0.0, r, 0.0, 1.8 * PI, 500)).unwrap();
        let l = path.length() / 500.0;
        // Mid-segment, and steps of whole segments: the staircase of the
        // polyline's errors is sampled where it meets its smooth curve.
        let s = (segment as f64 + 0.5) * l;
        let p = [px, py];
        let e = path.errors_at(p, s);
        let h = 1e-4;
        for axis in 0..2 {
            let mut hi = p;
            let mut lo = p;
            hi[axis] += h;
            lo[axis] -= h;
            let (a, b) = (path.errors_at(hi, s), path.errors_at(lo, s));
            prop_assert!(((a.contouring - b.contouring) / (2.0 * h) - e.d_contouring_dp[axis]).abs() < 1e-8);
            prop_assert!(((a.lag - b.lag) / (2.0 * h) - e.d_lag_dp[axis]).abs() < 1e-8);
        }
        let n = e.d_contouring_dp;
        let t = e.d_lag_dp;
        prop_assert!((n[0] * n[0] + n[1] * n[1] - 1.0).abs() < 1e-12);
        prop_assert!((n[0] * t[0] + n[1] * t[1]).abs() < 1e-12);
        prop_assert!((t[0] * n[1] - t[1] * n[0] - 1.0).abs() < 1e-12, "n is t turned left");
        let hs = 2.0 * l;
        let (a, b) = (path.errors_at(p, s + hs), path.errors_at(p, s - hs));
        let scale = 1.0 + e.contouring.abs() + e.lag.abs();
        prop_assert!(((a.contouring - b.contouring) / (2.0 * hs) - e.d_contouring_ds).abs() < 2e-3 * scale);
        prop_assert!(((a.lag - b.lag) / (2.0 * hs) - e.d_lag_ds).abs() < 2e-3 * scale);
    }

    /// Curvature on unevenly sampled circles stays near 1/R, and ∫κ ds over
    /// the path equals the total turning angle.
    #[test]
    fn curvature_on_uneven_circle_and_total_turning(
        gaps in prop::collection::vec(0.5f64..1.5, 50..150),
        r in 0.5f64..10.0,
    ) {
        let total: f64 = gaps.iter().sum();
        let mut a = 0.0;
        let mut pts = vec![[r, 0.0]];
        for g in &gaps {
            a += 1.5 * PI * g / total;
            pts.push([r * a.cos(), r * a.sin()]);
        }
        let path = P::new(&pts).unwrap();
        let max_gap = gaps.iter().cloned().fold(0.0, f64::max) * 1.5 * PI / total;
        for i in 1..path.vertex_count() - 1 {
            let k = path.vertex(i).unwrap().curvature * r;
            // Second order in the angular step, even for uneven steps.
            prop_assert!((k - 1.0).abs() < 0.05 * max_gap * max_gap + 1e-12, "{}", k);
        }
        // Trapezoid rule is exact for piecewise-linear κ when the vertices are nodes.
        let mut integral = 0.0;
        for i in 0..path.vertex_count() - 1 {
            let (a, b) = (path.vertex(i).unwrap(), path.vertex(i + 1).unwrap());
            integral += 0.5 * (a.curvature + b.curvature) * (b.s - a.s);
        }
        let turning = path.vertex(path.vertex_count() - 1).unwrap().heading - path.vertex(0).unwrap().heading;
        prop_assert!((heading_error(integral, turning)).abs() < 1e-9);
    }

    /// No input makes any query panic, and progress stays in [0, L].
    #[test]
    fn arbitrary_inputs_never_panic(
        raw in prop::collection::vec(prop::array::uniform2(prop_oneof![
            4 => -1e3f64..1e3,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(0.0),
            1 => Just(f64::MAX),
        ]), 0..12),
        q in prop::array::uniform2(prop_oneof![-1e4f64..1e4, Just(f64::NAN), Just(f64::NEG_INFINITY)]),
        s in prop_oneof![-1e4f64..1e4, Just(f64::NAN), Just(f64::INFINITY)],
        w in prop_oneof![-10.0f64..10.0, Just(f64::NAN), Just(f64::INFINITY)],
    ) {
        let Ok(path) = Path::<f64, 10>::new(&raw) else { return Ok(()); };
        prop_assert!(path.length() > 0.0 && path.length().is_finite());
        let l = path.length();
        let pr = path.project(q, s, w);
        prop_assert!(pr.s >= 0.0 && pr.s <= l);
        let pr = path.project_range(q, w, s);
        prop_assert!(pr.s >= 0.0 && pr.s <= l);
        let pt = path.point_at(s);
        prop_assert!(pt.s >= 0.0 && pt.s <= l && pt.x.is_finite() && pt.curvature.is_finite());
        let _ = path.errors_at(q, s);
        let v = SpeedProfile::new(2.0, 1.0, 0.5).unwrap().speed_ref(&path, s);
        prop_assert!((0.0..=2.0).contains(&v));
    }
}

// ------------------------------------------------------------------ speed

#[test]
fn speed_reference_limits() {
    let profile = SpeedProfile::new(2.0, 0.5, 0.25).unwrap();
    assert_eq!(profile.v_max(), 2.0);
    assert_eq!(profile.a_lat_max(), 0.5);
    assert_eq!(profile.decel(), 0.25);
    assert_eq!(profile.bend_limit(0.0), 2.0);
    assert!(close(profile.bend_limit(2.0), 0.5, 1e-12));
    assert_eq!(profile.bend_limit(f64::INFINITY), 0.0);

    // Straight 100 m: v_max far from the end, then the braking parabola.
    let line = P::new(&[[0.0, 0.0], [100.0, 0.0]]).unwrap();
    assert_eq!(profile.speed_ref(&line, 10.0), 2.0);
    assert_eq!(profile.speed_ref(&line, 100.0), 0.0);
    assert_eq!(profile.speed_ref(&line, 1e9), 0.0);
    assert!(close(
        profile.speed_ref(&line, 98.0),
        (2.0f64 * 0.25 * 2.0).sqrt(),
        1e-12
    ));

    // Long circle of radius 2: √(a R) = 1 m/s in the middle.
    let circle = P::new(&arc(0.0, 0.0, 2.0, 0.0, 1.9 * PI, 300)).unwrap();
    let v = profile.speed_ref(&circle, circle.length() / 2.0);
    assert!(close(v, 1.0, 1e-3), "{v}");
}

#[test]
fn speed_brakes_ahead_of_a_corner() {
    // 20 m straight into a half-turn of radius 0.5: √(a R) = 0.5 m/s in it.
    let path = P::new(&hairpin(20.0)).unwrap();
    let profile = SpeedProfile::new(2.0, 0.5, 0.25).unwrap();
    let in_turn = profile.speed_ref(&path, 20.4);
    assert!(close(in_turn, 0.5, 1e-3), "{in_turn}");
    // 4 m before the turn the straight has no curvature to speak of, yet the
    // reference is already braking for the turn: v² = v_turn² + 2 d Δs.
    let v = profile.speed_ref(&path, 16.0);
    assert!(profile.bend_limit(path.point_at(16.0).curvature) == 2.0);
    assert!(close(v * v, 0.25 + 2.0 * 0.25 * 4.0, 0.05), "{v}");
    assert_eq!(profile.speed_ref(&path, 10.0), 2.0);
    let l = path.length();
    for k in 0..=1000 {
        let s = l * k as f64 / 1000.0;
        let v = profile.speed_ref(&path, s);
        assert!(v <= 2.0 + 1e-12);
        assert!(v <= profile.bend_limit(path.point_at(s).curvature) + 1e-12);
        assert!(v * v <= 2.0 * 0.25 * (l - s) + 1e-12);
        if s < 20.0 {
            assert!(v * v <= 0.25 * (1.0 + 1e-3) + 2.0 * 0.25 * (20.1 - s));
        }
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    #[test]
    fn speed_reference_respects_every_bound(
        ys in prop::collection::vec(-2.0f64..2.0, 2..30),
        v_max in 0.1f64..5.0,
        a_lat in 0.1f64..3.0,
        decel in 0.1f64..3.0,
        frac in 0.0f64..1.0,
    ) {
        let pts: Vec<[f64; 2]> = ys.iter().enumerate().map(|(i, y)| [i as f64, *y]).collect();
        let path = P::new(&pts).unwrap();
        let profile = SpeedProfile::new(v_max, a_lat, decel).unwrap();
        let s = frac * path.length();
        let v = profile.speed_ref(&path, s);
        let k = path.point_at(s).curvature.abs();
        prop_assert!(v >= 0.0 && v <= v_max + 1e-12);
        prop_assert!(v * v * k <= a_lat * (1.0 + 1e-9));
        prop_assert!(v * v <= 2.0 * decel * (path.length() - s) + 1e-9);
        for j in 0..path.vertex_count() {
            let vj = path.vertex(j).unwrap();
            if vj.s > s {
                let lim = profile.bend_limit(vj.curvature);
                prop_assert!(v * v <= lim * lim + 2.0 * decel * (vj.s - s) + 1e-9);
            }
        }
    }
}

// ------------------------------------------------------ reference heading

/// The demo course's shape: straights of 14.35 m, 28.7 m and 14.35 m joined
/// by two half circles of radius 4, each of 16 chords.
fn stadium() -> Vec<[f64; 2]> {
    let (half, r) = (14.35, 4.0);
    let mut pts = vec![[0.0, 0.0]];
    pts.extend(arc(half, r, r, -PI / 2.0, PI / 2.0, 16));
    pts.extend(arc(-half, r, r, PI / 2.0, 1.5 * PI, 16));
    pts.push([0.0, 0.0]);
    pts
}

/// Along polyline circles the reference heading at the projection is
/// continuous in arc length: between neighbouring samples `Δs` apart it
/// moves by at most `max|κ|·Δs`, so its jump across a vertex vanishes with
/// the step, where the segment direction jumps by the whole turning angle.
#[test]
fn reference_heading_is_continuous_across_vertices() {
    for (r, n) in [(4.0, 16), (4.0, 32), (1.0, 100)] {
        let path = P::new(&arc(0.0, 0.0, r, 0.0, 1.5 * PI, n)).unwrap();
        let kmax = (0..path.vertex_count())
            .map(|i| path.vertex(i).unwrap().curvature.abs())
            .fold(0.0, f64::max);
        assert!(close(kmax * r, 1.0, 1e-2), "κ_max·R = {}", kmax * r);
        for i in 1..path.vertex_count() - 1 {
            let sv = path.vertex(i).unwrap().s;
            for delta in [1e-2, 1e-4, 1e-6] {
                let (a, b) = (sv - delta, sv + delta);
                let (pa, pb) = (path.point_at(a), path.point_at(b));
                // On the path the projection is the point itself.
                let qa = path.project([pa.x, pa.y], a - 0.05, 0.5);
                let qb = path.project([pb.x, pb.y], b - 0.05, 0.5);
                assert!(close(qa.s, a, 1e-9) && close(qb.s, b, 1e-9));
                let jump = heading_error(qb.point.heading, qa.point.heading).abs();
                assert!(
                    jump <= kmax * 2.0 * delta * (1.0 + 1e-9) + 1e-12,
                    "R {r}, n {n}, vertex {i}, δ {delta}: heading jumps {jump}"
                );
                assert!(heading_error(qa.point.heading, pa.heading).abs() < 1e-8);
            }
        }
        // And everywhere along the path, not only at the vertices.
        let steps = 20 * n;
        let ds = path.length() / steps as f64;
        for k in 0..steps {
            let (a, b) = (
                path.point_at(k as f64 * ds),
                path.point_at((k + 1) as f64 * ds),
            );
            let step = heading_error(b.heading, a.heading).abs();
            assert!(step <= kmax * ds * (1.0 + 1e-9) + 1e-12, "step {k}: {step}");
        }
    }
}

/// On the course, the reference heading equals the straights' own
/// direction (and the curvature is zero) beyond four chord lengths from the
/// bends; in the bends it is the circle's tangent at each vertex and the
/// chord's own direction at each chord's midpoint, away from the ends of
/// the half circles.
#[test]
fn reference_heading_is_the_segment_direction_on_long_straights() {
    let path = P::new(&stadium()).unwrap();
    let chord = 8.0 * (PI / 32.0).sin();
    let bend = 16.0 * chord;
    assert!(close(path.length(), 57.4 + 2.0 * bend, 1e-9));
    // (start, length, direction, whether a bend follows)
    let straights = [
        (0.0, 14.35, 0.0, true),
        (14.35 + bend, 28.7, PI, true),
        (2.0 * bend + 43.05, 14.35, 0.0, false),
    ];
    for (s0, len, dir, bend_follows) in straights {
        let (lo, hi) = (s0 + 4.0 * chord, s0 + len - 4.0 * chord);
        for k in 0..=200 {
            let s = lo + (hi - lo) * k as f64 / 200.0;
            let p = path.point_at(s);
            assert!(
                heading_error(p.heading, dir).abs() < 1e-12,
                "s {s}: {}",
                p.heading
            );
            assert!(p.curvature.abs() < 1e-12, "s {s}: κ {}", p.curvature);
        }
        // Closer to the bend the reference already turns, continuously.
        if bend_follows {
            let near = path.point_at(s0 + len - 0.5 * chord);
            assert!(heading_error(near.heading, dir) > 1e-3);
        }
    }
    // The first half circle: vertices 1..=17, centre (14.35, 4), counter-clockwise.
    for i in 3..=15 {
        let v = path.vertex(i).unwrap();
        let polar = (v.y - 4.0).atan2(v.x - 14.35);
        assert!(
            heading_error(v.heading, polar + PI / 2.0).abs() < 1e-12,
            "vertex {i}"
        );
        assert!(close(v.curvature * 4.0, 1.0, 1e-2));
        let next = path.vertex(i + 1).unwrap();
        let mid = path.point_at(0.5 * (v.s + next.s));
        let chord_dir = (next.y - v.y).atan2(next.x - v.x);
        assert!(
            heading_error(mid.heading, chord_dir).abs() < 1e-12,
            "chord {i}"
        );
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(128))]

    /// The reported curvature is the derivative of the reference heading on
    /// any polyline, unevenly spaced or not: between neighbouring samples
    /// the heading moves by the trapezoid integral of the curvature (exact
    /// where κ is linear, within `Δs²·max|κ'|` across a kink of it).
    #[test]
    fn curvature_is_the_derivative_of_the_reference_heading(
        pts in prop::collection::vec((0.2f64..3.0, -2.0f64..2.0), 2..25),
    ) {
        let mut x = 0.0;
        let pts: Vec<[f64; 2]> = pts.iter().map(|&(gap, y)| { x += gap; [x, y] }).collect();
        let path = P::new(&pts).unwrap();
        let kmax = (0..path.vertex_count())
            .map(|i| path.vertex(i).unwrap().curvature.abs())
            .fold(0.0, f64::max);
        let steps = 20_000;
        let ds = path.length() / steps as f64;
        let tol = 1e-10 + ds * ds * kmax / 0.2;
        let mut prev = path.point_at(0.0);
        let mut total = 0.0;
        for k in 1..=steps {
            let p = path.point_at(k as f64 * ds);
            let turned = heading_error(p.heading, prev.heading);
            let integral = 0.5 * (p.curvature + prev.curvature) * (p.s - prev.s);
            prop_assert!((turned - integral).abs() <= tol, "s {}: turned {turned}, ∫κ {integral}", p.s);
            total += turned;
            prev = p;
        }
        // From the first segment's direction to the last one's.
        let (first, last) = (path.vertex(0).unwrap(), path.vertex(path.vertex_count() - 1).unwrap());
        let (a, b) = (pts[0], pts[1]);
        prop_assert!(heading_error(first.heading, (b[1] - a[1]).atan2(b[0] - a[0])).abs() < 1e-12);
        prop_assert!(heading_error(last.heading, first.heading + total).abs() < 1e-9);
    }
}

/// The projection's gradients are those of the projection itself, with the
/// progress following the point: inside a segment `∂s/∂p = t` and the lag
/// error stays zero; past the end, and at a vertex outside a bend, `s` is
/// pinned and `∂e_l/∂p = t`. `∂e_c/∂p` is the segment normal in both.
#[test]
fn projection_gradients_follow_the_projection() {
    let path = P::new(&stadium()).unwrap();
    let end = path.length();
    let h = 1e-6;
    // (point, progress hint, pinned?)
    let first_bend = path.vertex(5).unwrap();
    let polar = (first_bend.y - 4.0).atan2(first_bend.x - 14.35);
    let outside = [14.35 + 4.3 * polar.cos(), 4.0 + 4.3 * polar.sin()];
    let cases = [
        ([5.0, 0.3], 4.9, false),
        (
            [14.35 + 3.8 * 0.3f64.cos(), 4.0 + 3.8 * 0.3f64.sin()],
            21.5,
            false,
        ),
        ([2.0, -0.2], end - 0.5, true),
        (outside, first_bend.s - 0.1, true),
    ];
    for (p, hint, pinned) in cases {
        let q = path.project(p, hint, 1.0);
        assert_eq!(q.lag.abs() > 1e-9, pinned, "{p:?}: lag {}", q.lag);
        for axis in 0..2 {
            let (mut hi, mut lo) = (p, p);
            hi[axis] += h;
            lo[axis] -= h;
            let (a, b) = (path.project(hi, hint, 1.0), path.project(lo, hint, 1.0));
            let fd = |x: f64, y: f64| (x - y) / (2.0 * h);
            assert!(close(fd(a.s, b.s), q.d_progress_dp[axis], 1e-6), "{p:?} ∂s");
            assert!(
                close(fd(a.lag, b.lag), q.d_lag_dp[axis], 1e-6),
                "{p:?} ∂e_l"
            );
            assert!(
                close(fd(a.contouring, b.contouring), q.normal[axis], 1e-6),
                "{p:?} ∂e_c"
            );
        }
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(128))]

    /// Rebuilding in place over another path leaves nothing of the old one:
    /// the result is the path a fresh `Path::new` builds (whose geometry
    /// the tests above check); and a refused rebuild (too few points, a
    /// NaN, all points the same) leaves the old path exactly as it was.
    #[test]
    fn rebuilding_in_place_is_new_and_errors_change_nothing(
        points in prop::collection::vec((-50.0f64..50.0, -50.0f64..50.0), 2..40),
        other in prop::collection::vec((-50.0f64..50.0, -50.0f64..50.0), 2..40),
        how in 0usize..3,
    ) {
        let w: Vec<[f64; 2]> = points.iter().map(|&(x, y)| [x, y]).collect();
        let v: Vec<[f64; 2]> = other.iter().map(|&(x, y)| [x, y]).collect();
        let mut p = Path::<f64, 64>::new(&v).expect("path");
        p.rebuild(&w).expect("rebuilds");
        let fresh = Path::<f64, 64>::new(&w).expect("path");
        prop_assert_eq!(format!("{p:?}"), format!("{fresh:?}"));
        let bad: Vec<[f64; 2]> = match how {
            0 => vec![w[0]],
            1 => {
                let mut b = v.clone();
                let mid = b.len() / 2;
                b[mid][1] = f64::NAN;
                b
            }
            _ => vec![v[0]; 5],
        };
        prop_assert!(p.rebuild(&bad).is_err());
        prop_assert_eq!(format!("{p:?}"), format!("{fresh:?}"));
    }
}

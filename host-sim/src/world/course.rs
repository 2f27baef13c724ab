//! The courses the experiments drive: the paper-sized test course, the
//! tuning stadium and the saturation hairpins, with the path capacity
//! every controller of the simulator is built for.

use infeat::path::Path;
use infeat::{Pose, State, Twist};

/// The length of `course` as the controller's path measures it (0 for a
/// course the path does not take).
pub fn course_length(course: &[[f64; 2]]) -> f64 {
    Path::<f64, COURSE_POINTS>::new(course).map_or(0.0, |p| p.length())
}

/// Where a run on `course` starts: at rest on its first waypoint, heading
/// towards the second (the origin, heading along x, for a course too short
/// to say).
pub fn course_start(course: &[[f64; 2]]) -> State<f64> {
    let start = course.first().copied().unwrap_or([0.0, 0.0]);
    let heading = match course.get(1) {
        Some(p) => (p[1] - start[1]).atan2(p[0] - start[0]),
        None => 0.0,
    };
    State {
        pose: Pose {
            x: start[0],
            y: start[1],
            theta: heading,
        },
        twist: Twist::default(),
    }
}

/// The paper's test course: an 82 m loop — two 28.7 m straights joined by
/// two half circles of 4 m radius — driven once, counter-clockwise, from
/// the middle of the first straight.
pub fn test_course() -> Vec<[f64; 2]> {
    let (half, r) = (14.35, 4.0);
    let mut pts = vec![[0.0, 0.0], [half, 0.0]];
    let arc = |cx: f64, cy: f64, from: f64, pts: &mut Vec<[f64; 2]>| {
        for k in 1..=16 {
            let a = from + std::f64::consts::PI * k as f64 / 16.0;
            pts.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
    };
    arc(half, r, -std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([-half, 2.0 * r]);
    arc(-half, r, std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([0.0, 0.0]);
    pts
}

/// A course for tuning, unlike the test course: a 71 m stadium — two 20 m
/// straights joined by two half circles of 5 m radius — driven once,
/// counter-clockwise, from the start of the first straight.
pub fn tuning_course() -> Vec<[f64; 2]> {
    stadium(20.0, 5.0)
}

/// Two straights of `length` joined by half circles of radius `r`, from
/// the start of the first straight, counter-clockwise, not closed.
fn stadium(length: f64, r: f64) -> Vec<[f64; 2]> {
    let mut pts = vec![[0.0, 0.0], [length, 0.0]];
    let arc = |cx: f64, cy: f64, from: f64, pts: &mut Vec<[f64; 2]>| {
        for k in 1..=16 {
            let a = from + std::f64::consts::PI * k as f64 / 16.0;
            pts.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
    };
    arc(length, r, -std::f64::consts::FRAC_PI_2, &mut pts);
    pts.push([0.0, 2.0 * r]);
    arc(0.0, r, std::f64::consts::FRAC_PI_2, &mut pts);
    pts
}

/// A course that drives the commands to their limits: a 76 m stadium of
/// two 30 m straights joined by hairpins of 2.5 m radius, driven once,
/// counter-clockwise, from the start of the first straight. With the
/// speed reference raised to the speed limit, the straights ask for the
/// top speed command and the hairpins for turn rates near the turn-rate
/// limit, more on a terrain that slips.
pub fn saturation_course() -> Vec<[f64; 2]> {
    stadium(30.0, 2.5)
}

/// Waypoint capacity of a course.
pub const COURSE_POINTS: usize = 256;

//! QPs captured from the SMPC where the solver once went wrong, solved
//! again: each pins the cause it had by the iterations it takes now.

use infeat::qp::{Activity, DenseQp, QpSettings, QpStatus};

/// The firmware's QP sizes: 60 features, 90 rows.
type ChipQp = DenseQp<f32, 60, 90>;

/// A QP in the text form of `tests/src/fixtures/qp_*.txt`: `n rows`; the
/// lower triangle of `H`, a row per line; `g`; each row of `A` as the
/// first and last column of its nonzero span and the entries between;
/// `bl`, `bu`, `soft`, `lb`, `ub`; the warm-start activity of the bounds
/// and of the rows (`.` inactive, `L`/`U` at the lower/upper bound,
/// `l`/`u` penalised below/above). Every number is the hex of its `f32`
/// bits, so the QP is the one the controller built, bit for bit.
fn parse(text: &str) -> Box<ChipQp> {
    let mut lines = text.lines();
    let mut next = || lines.next().expect("a complete fixture");
    let float = |s: &str| f32::from_bits(u32::from_str_radix(s, 16).expect("hex bits"));
    let floats = |l: &str| l.split_whitespace().map(float).collect::<Vec<f32>>();
    let dims: Vec<usize> = next()
        .split_whitespace()
        .map(|s| s.parse().expect("a size"))
        .collect();
    let (n, rows) = (dims[0], dims[1]);
    let mut qp = Box::new(ChipQp::new());
    qp.set_dims(n, rows).expect("the firmware's sizes");
    for i in 0..n {
        for (j, v) in floats(next()).into_iter().enumerate() {
            qp.h[(i, j)] = v;
            qp.h[(j, i)] = v;
        }
    }
    for (i, v) in floats(next()).into_iter().enumerate() {
        qp.g[i] = v;
    }
    for j in 0..rows {
        let fields: Vec<&str> = next().split_whitespace().collect();
        let lo: usize = fields[0].parse().expect("a column");
        for (c, s) in fields[2..].iter().enumerate() {
            qp.a[(j, lo + c)] = float(s);
        }
    }
    for target in [&mut qp.bl, &mut qp.bu, &mut qp.soft] {
        for (j, v) in floats(next()).into_iter().enumerate() {
            target[j] = v;
        }
    }
    for target in [&mut qp.lb, &mut qp.ub] {
        for (i, v) in floats(next()).into_iter().enumerate() {
            target[i] = v;
        }
    }
    let activity = |c: char| match c {
        'L' => Activity::Lower,
        'U' => Activity::Upper,
        'l' => Activity::PenalisedLower,
        'u' => Activity::PenalisedUpper,
        _ => Activity::Inactive,
    };
    let bounds: Vec<Activity> = next().chars().map(activity).collect();
    let row_activity: Vec<Activity> = next().chars().map(activity).collect();
    let ws = qp.working_set_mut();
    ws.bounds[..n].copy_from_slice(&bounds);
    ws.rows[..rows].copy_from_slice(&row_activity);
    qp
}

/// The weak-motors fault scenario (torque cut to 40 %), sample 575, the
/// second pass's QP on a fresh Hessian, warm started with 56 bounds: 60
/// features, 90 soft rows, 57 constraints active at the solution, most
/// features at their limits. In `f32` a lateral row nearly dependent on
/// the bounds entered with a multiplier of the wrong sign (−2e7), left
/// again at once with nothing changed, and was picked again at the next
/// stationary point: the solve cycled to the 1000-iteration cap (151 M
/// instructions on the chip). Now such an entry takes the dependent step,
/// and the violated bounds enter together.
#[test]
fn qp_weak_motors_sample_converges_instead_of_cycling() {
    let fixture = include_str!("../../src/fixtures/qp_weak_motors.txt");
    let settings = QpSettings::<f32>::default();
    let mut warm = parse(fixture);
    let info = warm.solve(&settings);
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    // 150 measured; the cap (1000) before.
    assert!(info.iterations <= 200, "{info:?}");
    assert!(warm.hard_violation() <= settings.primal_tolerance);
    let mut cold = parse(fixture);
    let cold_info = cold.solve(&QpSettings {
        warm_start: false,
        ..settings
    });
    assert_eq!(cold_info.status, QpStatus::Optimal, "{cold_info:?}");
    assert!(cold_info.iterations <= 250, "{cold_info:?}");
    // Warm and cold reach the same minimum.
    let gap = (info.objective - cold_info.objective).abs();
    assert!(
        gap <= 1e-4 * info.objective.abs().max(1.0),
        "{} against {}",
        info.objective,
        cold_info.objective
    );
}

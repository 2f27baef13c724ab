//! Numeric robustness beyond the nominal cases of the module tests: the
//! online model over 10⁶ updates with heavy outliers and non-finite
//! samples, the QP on near-infeasible, degenerate and badly scaled
//! problems, the networks far outside their training range, and the
//! controller at the edges of `f32` (huge and subnormal states, command
//! limits near `f32::MAX`, a tiny sample time).
//!
//! What each is held to is the contract its module documents: the BLR's
//! (`update` rejects a non-finite sample and leaves the state unchanged;
//! `P` stays symmetric positive definite), the QP's (a status, never
//! garbage: `x` finite whatever the status, KKT at `Optimal`), the MLP's
//! (its module docs, "Inputs outside the training range"), the
//! controller's (a finite command within the limits, or a configuration
//! refused).

use infeat::blr::{BlrError, Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{Controller, PaperController, StepReport};
use infeat::mlp::{FeatureMlp, Standardisation};
use infeat::model_file::ModelFile;
use infeat::node::preset;
use infeat::path::Path;
use infeat::qp::{DenseQp, QpInfo, QpSettings, QpStatus};
use infeat::{Interval, Pose, Scalar, State, Twist};
use infeat_sim::wire::hil::FIRMWARE_MODELS;
use infeat_tests::Rng;
use nalgebra::{SMatrix, SVector};

// ---------------------------------------------------------------------------
// BLR: 10⁶ updates, 1 in 100 an outlier at 1e3 σ, 1 in 500 non-finite.

/// Symmetric, positive definite (Cholesky and the smallest eigenvalue),
/// weights and noise variance finite and bounded.
fn check_blr<T: Scalar>(blr: &RecursiveBlr<T, 2>, at: usize) {
    let p = blr.covariance_factor().map(|x| x.to_f64());
    assert_eq!(p, p.transpose(), "update {at}: P not exactly symmetric");
    assert!(
        p.cholesky().is_some(),
        "update {at}: P has no Cholesky factor: {p}"
    );
    // Eigenvalues of the symmetric 2 × 2 in closed form.
    let (tr, det) = (p[(0, 0)] + p[(1, 1)], p.determinant());
    let min_eig = 0.5 * (tr - (tr * tr - 4.0 * det).max(0.0).sqrt());
    assert!(min_eig > 0.0, "update {at}: smallest eigenvalue {min_eig}");
    assert!(tr.is_finite() && tr < 1e12, "update {at}: tr P = {tr}");
    for w in blr.weights().iter() {
        let w = w.to_f64();
        assert!(w.is_finite() && w.abs() < 1e3, "update {at}: weight {w}");
    }
    let s2 = blr.noise_variance().to_f64();
    assert!(
        s2.is_finite() && s2 > 0.0 && s2 < 1e9,
        "update {at}: noise variance {s2}"
    );
}

fn blr_with_outliers<T: Scalar>() {
    const UPDATES: usize = 1_000_000;
    let truth = [0.7, -0.2];
    let sigma = 0.05;
    let prior = NigPrior::isotropic(
        SVector::<T, 2>::zeros(),
        T::of(1.0),
        T::of(2.0),
        T::of(0.01),
    )
    .expect("prior");
    let mut blr = RecursiveBlr::new(prior, Forgetting::default()).expect("blr");
    let mut rng = Rng::new(7);
    let (mut outliers, mut rejected) = (0usize, 0usize);
    for n in 0..UPDATES {
        let phi = [rng.symmetric(), rng.symmetric()];
        let mut y = truth[0] * phi[0] + truth[1] * phi[1] + sigma * rng.normal();
        let mut phi = SVector::<T, 2>::new(T::of(phi[0]), T::of(phi[1]));
        let draw = rng.next_u64() % 1000;
        if draw < 10 {
            // 1 in 100: 1e3 σ off, either sign.
            y += if draw % 2 == 0 {
                1e3 * sigma
            } else {
                -1e3 * sigma
            };
            outliers += 1;
        }
        let non_finite = match draw {
            10 => Some(0),
            11 => Some(1),
            _ => None,
        };
        if let Some(kind) = non_finite {
            let before = blr.clone();
            let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][n % 3];
            let result = if kind == 0 {
                blr.update(&phi, T::of(bad))
            } else {
                phi[n % 2] = T::of(bad);
                blr.update(&phi, T::of(y))
            };
            assert_eq!(result, Err(BlrError::NonFiniteSample), "update {n}");
            // Unchanged, bit for bit (NaN-free state, so `==` is exact).
            assert_eq!(blr.weights(), before.weights(), "update {n}");
            assert_eq!(blr.covariance_factor(), before.covariance_factor());
            assert_eq!((blr.a(), blr.b()), (before.a(), before.b()));
            rejected += 1;
        } else {
            blr.update(&phi, T::of(y))
                .unwrap_or_else(|e| panic!("update {n}: finite sample refused: {e:?}"));
        }
        if n % 10_000 == 9_999 {
            check_blr(&blr, n);
        }
    }
    assert!(
        outliers > 9_000 && rejected > 1_500,
        "{outliers} {rejected}"
    );
    // Clean data again: the outliers leave no lasting damage.
    for _ in 0..2_000 {
        let phi = [rng.symmetric(), rng.symmetric()];
        let y = truth[0] * phi[0] + truth[1] * phi[1] + sigma * rng.normal();
        blr.update(
            &SVector::<T, 2>::new(T::of(phi[0]), T::of(phi[1])),
            T::of(y),
        )
        .expect("clean sample");
    }
    check_blr(&blr, UPDATES);
    for (w, t) in blr.weights().iter().zip(truth) {
        assert!((w.to_f64() - t).abs() < 0.05, "recovered {w} vs {t}");
    }
}

#[test]
fn blr_million_updates_with_outliers_and_non_finite_samples_f64() {
    blr_with_outliers::<f64>();
}

#[test]
fn blr_million_updates_with_outliers_and_non_finite_samples_f32() {
    blr_with_outliers::<f32>();
}

// ---------------------------------------------------------------------------
// QP: a status, never garbage.

type Qp = DenseQp<f64, 4, 8>;

/// The solution is finite whatever the status; at `Optimal` the KKT
/// conditions hold: primal feasibility (to `tol_primal`, relative like the
/// solver's), stationarity `H x + g + Aᵀ y + z = 0` (relative to the
/// terms' size), the multipliers' signs and complementarity.
fn check_qp<const N: usize, const M: usize>(
    qp: &DenseQp<f64, N, M>,
    info: &QpInfo<f64>,
    tol_primal: f64,
    what: &str,
) {
    let (n, rows) = (qp.n(), qp.rows());
    let x = qp.solution();
    assert!(
        x.iter().all(|v| v.is_finite()),
        "{what}: {:?} with x = {x:?}",
        info.status
    );
    if info.status != QpStatus::Optimal {
        return;
    }
    assert!(info.objective.is_finite(), "{what}: objective");
    let viol = qp.hard_violation();
    assert!(viol <= tol_primal, "{what}: hard violation {viol:e}");
    let (y, z) = (qp.row_multipliers(), qp.bound_multipliers());
    let mut worst = 0.0f64;
    for i in 0..n {
        let mut r = qp.g[i];
        let mut size = qp.g[i].abs();
        for k in 0..n {
            r += qp.h[(i, k)] * x[k];
            size = size.max((qp.h[(i, k)] * x[k]).abs());
        }
        for j in 0..rows {
            r += qp.a[(j, i)] * y[j];
            size = size.max((qp.a[(j, i)] * y[j]).abs());
        }
        r += z[i];
        size = size.max(z[i].abs()).max(1.0);
        worst = worst.max(r.abs() / size);
    }
    assert!(worst < 1e-6, "{what}: stationarity residual {worst:e}");
    let scale = |b: f64| 1.0f64.max(b.abs());
    for i in 0..n {
        // z > 0 only at the upper bound, z < 0 only at the lower one.
        if z[i] > 1e-9 * scale(z[i]) {
            assert!(
                (x[i] - qp.ub[i]).abs() <= 1e-6 * scale(qp.ub[i]),
                "{what}: z[{i}] = {} off the upper bound",
                z[i]
            );
        } else if z[i] < -1e-9 * scale(z[i]) {
            assert!(
                (x[i] - qp.lb[i]).abs() <= 1e-6 * scale(qp.lb[i]),
                "{what}: z[{i}] = {} off the lower bound",
                z[i]
            );
        }
    }
    let ax = qp.row_values();
    for j in 0..rows {
        if qp.soft[j] > 0.0 {
            continue;
        }
        if y[j] > 1e-9 * scale(y[j]) {
            assert!(
                (ax[j] - qp.bu[j]).abs() <= 1e-6 * scale(qp.bu[j]),
                "{what}: row {j}"
            );
        } else if y[j] < -1e-9 * scale(y[j]) {
            assert!(
                (ax[j] - qp.bl[j]).abs() <= 1e-6 * scale(qp.bl[j]),
                "{what}: row {j}"
            );
        }
    }
}

/// `min ½|x|² + gᵀx` over `n` variables in `[-10, 10]`, no rows yet.
fn base_qp(n: usize, rows: usize, g: &[f64]) -> Box<Qp> {
    let mut qp = Box::new(Qp::new());
    qp.set_dims(n, rows).expect("dims");
    qp.h = SMatrix::identity();
    for (i, &gi) in g.iter().enumerate() {
        qp.g[i] = gi;
    }
    qp.lb.fill(-10.0);
    qp.ub.fill(10.0);
    qp
}

fn set_row(qp: &mut Qp, j: usize, row: &[f64], lo: f64, hi: f64) {
    for (c, &a) in row.iter().enumerate() {
        qp.a[(j, c)] = a;
    }
    qp.bl[j] = lo;
    qp.bu[j] = hi;
}

fn infeasibility_tolerance() -> f64 {
    QpSettings::<f64>::default().infeasibility_tolerance
}

#[test]
fn qp_rows_contradicting_by_1e_minus_9() {
    // x0 + x1 ≤ 1 and x0 + x1 ≥ 1 + 1e-9, pulled towards (2, 2): the
    // contradiction is below the infeasibility tolerance (√ε ≈ 1.5e-8),
    // so the solver may call it rounding noise, but then only within it.
    for (lo, hi, how) in [
        (1.0 + 1e-9, f64::INFINITY, "two rows"),
        (1.0 + 1e-9, 1.0 + 1e-9, "an equality against an inequality"),
    ] {
        let mut qp = base_qp(2, 2, &[-2.0, -2.0]);
        set_row(&mut qp, 0, &[1.0, 1.0], f64::NEG_INFINITY, 1.0);
        set_row(&mut qp, 1, &[1.0, 1.0], lo, hi);
        let info = qp.solve(&QpSettings::default());
        assert!(
            matches!(
                info.status,
                QpStatus::Optimal | QpStatus::Infeasible | QpStatus::NumericalFailure
            ),
            "{how}: {info:?}"
        );
        check_qp(&qp, &info, infeasibility_tolerance(), how);
    }
    // By 1e-3 it is a real contradiction.
    let mut qp = base_qp(2, 2, &[-2.0, -2.0]);
    set_row(&mut qp, 0, &[1.0, 1.0], f64::NEG_INFINITY, 1.0);
    set_row(&mut qp, 1, &[1.0, 1.0], 1.001, f64::INFINITY);
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Infeasible);
    check_qp(&qp, &info, 0.0, "1e-3 contradiction");
    // Bounds contradicting by 1e-9 are caught before any iteration.
    let mut qp = base_qp(2, 0, &[0.0, 0.0]);
    qp.lb[0] = 1.0 + 1e-9;
    qp.ub[0] = 1.0;
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Infeasible);
    check_qp(&qp, &info, 0.0, "bounds");
}

#[test]
fn qp_duplicate_rows_active_at_the_optimum() {
    // The same row four times (and once scaled by 3), all active at the
    // optimum of min ½|x|² − 2 x0 − 2 x1: x = (0.5, 0.5).
    let mut qp = base_qp(2, 5, &[-2.0, -2.0]);
    for j in 0..4 {
        set_row(&mut qp, j, &[1.0, 1.0], f64::NEG_INFINITY, 1.0);
    }
    set_row(&mut qp, 4, &[3.0, 3.0], f64::NEG_INFINITY, 3.0);
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    check_qp(&qp, &info, 1e-9, "duplicate rows");
    assert!((qp.solution()[0] - 0.5).abs() < 1e-9);
    // Warm from its own working set: the same.
    let again = qp.solve(&QpSettings::default());
    assert_eq!(again.status, QpStatus::Optimal);
    check_qp(&qp, &again, 1e-9, "duplicate rows, warm");
}

#[test]
fn qp_linearly_dependent_equalities() {
    // x0 + x1 = 1, 2 x0 + 2 x1 = 2, x0 − x1 = 0, x0 − x1 + (x0 + x1) = 1:
    // four equalities of rank 2 in three variables.
    let mut qp = base_qp(3, 4, &[1.0, -1.0, 0.5]);
    set_row(&mut qp, 0, &[1.0, 1.0, 0.0], 1.0, 1.0);
    set_row(&mut qp, 1, &[2.0, 2.0, 0.0], 2.0, 2.0);
    set_row(&mut qp, 2, &[1.0, -1.0, 0.0], 0.0, 0.0);
    set_row(&mut qp, 3, &[2.0, 0.0, 0.0], 1.0, 1.0);
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    check_qp(&qp, &info, 1e-9, "dependent equalities");
    assert!((qp.solution()[0] - 0.5).abs() < 1e-9 && (qp.solution()[2] + 0.5).abs() < 1e-9);
    // Inconsistent by 1e-9 and by 1e-3: a status, and the 1e-3 one infeasible.
    for (eps, strict) in [(1e-9, false), (1e-3, true)] {
        qp.bl[1] = 2.0 + eps;
        qp.bu[1] = 2.0 + eps;
        let info = qp.solve(&QpSettings::default());
        if strict {
            assert_eq!(info.status, QpStatus::Infeasible, "{eps}: {info:?}");
        }
        check_qp(
            &qp,
            &info,
            infeasibility_tolerance(),
            "inconsistent equalities",
        );
    }
}

#[test]
fn qp_zero_curvature_directions() {
    // H = diag(1, 0, 0): x1 is pinned by its bound, x2 by a row.
    let mut qp = base_qp(3, 1, &[-1.0, 1.0, -1.0]);
    qp.h[(1, 1)] = 0.0;
    qp.h[(2, 2)] = 0.0;
    set_row(&mut qp, 0, &[0.0, 0.0, 1.0], f64::NEG_INFINITY, 2.0);
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    check_qp(&qp, &info, 1e-9, "semidefinite");
    let x = qp.solution();
    assert!((x[0] - 1.0).abs() < 1e-6 && (x[1] + 10.0).abs() < 1e-6 && (x[2] - 2.0).abs() < 1e-6);
    // H = 0: a linear program over the box.
    let mut qp = base_qp(2, 0, &[1.0, -2.0]);
    qp.h = SMatrix::zeros();
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    check_qp(&qp, &info, 1e-9, "linear program");
    // Unbounded below along a zero-curvature direction (no bound on x1):
    // documented to end at the iteration cap, with a finite iterate.
    let mut qp = base_qp(2, 0, &[0.0, -1.0]);
    qp.h[(1, 1)] = 0.0;
    qp.lb[1] = f64::NEG_INFINITY;
    qp.ub[1] = f64::INFINITY;
    let info = qp.solve(&QpSettings {
        max_iterations: 200,
        ..QpSettings::default()
    });
    assert_ne!(info.status, QpStatus::Optimal, "{info:?}");
    check_qp(&qp, &info, 0.0, "unbounded");
    // Without regularisation a singular H is a numerical failure.
    let mut qp = base_qp(2, 0, &[0.0, -1.0]);
    qp.h[(1, 1)] = 0.0;
    let info = qp.solve(&QpSettings {
        regularization: 0.0,
        ..QpSettings::default()
    });
    assert_eq!(info.status, QpStatus::NumericalFailure);
    check_qp(&qp, &info, 0.0, "no regularisation");
}

#[test]
fn qp_huge_and_tiny_scaling() {
    for s in [1e-12, 1e-6, 1.0, 1e6, 1e12] {
        // The box-and-row problem of the module docs, with H and g scaled
        // by s (same solution), then the rows and their bounds by s.
        for scale_rows in [false, true] {
            let r = if scale_rows { s } else { 1.0 };
            let mut qp = base_qp(2, 2, &[-s, -s]);
            qp.h = SMatrix::identity() * s;
            set_row(&mut qp, 0, &[r, r], f64::NEG_INFINITY, r);
            set_row(&mut qp, 1, &[r, -r], -0.25 * r, 0.25 * r);
            let info = qp.solve(&QpSettings::default());
            let what = format!("s = {s:e}, rows scaled {scale_rows}");
            check_qp(&qp, &info, 1e-8, &what);
            assert_eq!(info.status, QpStatus::Optimal, "{what}: {info:?}");
            let x = qp.solution();
            // The tolerances are relative to max(1, |g|, |bound|) and the
            // pivot test to max(1, max H_ii): an objective scaled by 1e-12
            // has a Hessian below the pivot floor (it counts as zero, and
            // proximal rounds run) and a gradient below the stationarity
            // tolerance, so any feasible point is optimal to tolerance.
            // From 1e-6 on the objective is resolved.
            if s >= 1e-6 {
                assert!(
                    (x[0] - 0.5).abs() < 1e-6 && (x[1] - 0.5).abs() < 1e-6,
                    "{what}: x = {x:?}"
                );
            }
        }
        // A bound at 1e12 against a minimiser at 1e12 s. Regression: with
        // s = 1e12 the dual's `x = -L⁻ᵀ(v + Mᵀλ)` cancels terms of 1e24
        // and the bound came out 5.6e7 (f64 rounding of 1e24) outside, yet
        // `Optimal`; a member of the working set violated beyond
        // `infeasibility_tolerance` is now a `NumericalFailure`.
        let mut qp = base_qp(1, 0, &[-1e12 * s]);
        qp.h[(0, 0)] = 1.0;
        qp.lb[0] = -1e12;
        qp.ub[0] = 1e12;
        let info = qp.solve(&QpSettings::default());
        let what = format!("huge bounds, s = {s:e}: {info:?}, x = {}", qp.solution()[0]);
        check_qp(&qp, &info, 1e-8, &what);
        if s <= 1.0 {
            assert_eq!(info.status, QpStatus::Optimal, "{what}");
        } else {
            assert!(
                matches!(info.status, QpStatus::Optimal | QpStatus::NumericalFailure),
                "{what}"
            );
        }
    }
    // Rows spanning 24 orders of magnitude in one problem.
    let mut qp = base_qp(3, 3, &[-1.0, -1.0, -1.0]);
    set_row(&mut qp, 0, &[1e12, 0.0, 0.0], f64::NEG_INFINITY, 0.5e12);
    set_row(&mut qp, 1, &[0.0, 1e-12, 0.0], f64::NEG_INFINITY, 0.25e-12);
    set_row(&mut qp, 2, &[1.0, 1.0, 1.0], f64::NEG_INFINITY, 1.5);
    let info = qp.solve(&QpSettings::default());
    check_qp(&qp, &info, 1e-8, "mixed scales");
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
}

#[test]
fn qp_f32_degenerate_problems_return_a_status_never_garbage() {
    // The duplicate-row and dependent-equality problems in f32.
    let mut qp = Box::new(DenseQp::<f32, 3, 6>::new());
    qp.set_dims(3, 6).expect("dims");
    qp.h = SMatrix::identity();
    qp.g = SVector::from([-2.0, -2.0, 1e-30]);
    qp.lb.fill(-10.0);
    qp.ub.fill(10.0);
    for j in 0..4 {
        qp.a[(j, 0)] = 1.0;
        qp.a[(j, 1)] = 1.0;
        qp.bl[j] = f32::NEG_INFINITY;
        qp.bu[j] = 1.0;
    }
    qp.a[(4, 2)] = 1e20;
    qp.bl[4] = 1e10;
    qp.bu[4] = 1e10;
    qp.a[(5, 2)] = 2e20;
    qp.bl[5] = 2e10;
    qp.bu[5] = 2e10;
    let info = qp.solve(&QpSettings::default());
    assert!(qp.solution().iter().all(|v| v.is_finite()), "{info:?}");
    if info.status == QpStatus::Optimal {
        assert!(qp.hard_violation() < 1e-3, "{}", qp.hard_violation());
    }
    // Overflowing data (H·x beyond f32::MAX) is refused or solved, never NaN.
    qp.h = SMatrix::identity() * 3e38;
    let info = qp.solve(&QpSettings::default());
    assert!(qp.solution().iter().all(|v| v.is_finite()), "{info:?}");
}

// ---------------------------------------------------------------------------
// MLP: the policy of its module docs ("Inputs outside the training range").

fn random_net(seed: u64) -> FeatureMlp<f64> {
    let mut rng = Rng::new(seed);
    let params: Vec<f64> = (0..FeatureMlp::<f64>::PARAMS)
        .map(|_| 0.4 * rng.symmetric())
        .collect();
    let scaling =
        Standardisation::new([1.0, 0.0, 0.3], [0.5, 0.4, 0.6], 0.1, 0.8).expect("scaling");
    FeatureMlp::from_params(&params, scaling).expect("params")
}

#[test]
fn mlp_extrapolates_linearly_outside_the_training_range() {
    for seed in 0..8 {
        let net = random_net(seed);
        let mut rng = Rng::new(100 + seed);
        for _ in 0..20 {
            let d = [rng.symmetric(), rng.symmetric(), rng.symmetric()];
            let at = |t: f64| net.forward(&d.map(|x| x * t));
            // Far out along a ray (beyond its last ReLU crossing), one
            // linear piece: equal increments.
            for t in [1e6, 1e9, 1e12] {
                let (f1, f2, f3) = (at(t), at(2.0 * t), at(3.0 * t));
                let second = (f3 - 2.0 * f2 + f1).abs();
                assert!(
                    second <= 1e-9 * f3.abs().max(1.0),
                    "seed {seed}, t {t:e}: {second:e}"
                );
            }
            // f32 at 1e30: finite, on the same line as f64 there.
            let device = net.cast::<f32>().expect("cast");
            let x32 = d.map(|x| (x * 1e30) as f32);
            let y32 = device.forward(&x32);
            let y64 = net.forward(&x32.map(f64::from));
            assert!(y32.is_finite(), "seed {seed}: f32 at 1e30 gave {y32}");
            assert!(
                (f64::from(y32) - y64).abs() <= 1e-3 * y64.abs().max(1.0),
                "seed {seed}: {y32} vs {y64}"
            );
            // And its gradient is the slope of that piece.
            let (_, g) = device.forward_with_gradient(&x32);
            assert!(g.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn mlp_tiny_inputs_are_the_origin_to_rounding() {
    let net = random_net(3);
    let device = net.cast::<f32>().expect("cast");
    let y0 = device.forward(&[0.0; 3]);
    for tiny in [1e-30f32, -1e-30, 1e-38, 1e-45, f32::MIN_POSITIVE / 8.0] {
        let y = device.forward(&[tiny; 3]);
        assert!(y.is_finite());
        assert!(
            (y - y0).abs() <= 1e-6 * y0.abs().max(1.0),
            "{tiny:e}: {y} vs {y0}"
        );
    }
}

#[test]
fn mlp_non_finite_inputs_follow_the_documented_policy() {
    let device = random_net(5).cast::<f32>().expect("cast");
    for i in 0..3 {
        let mut x = [0.5f32, 0.1, 0.2];
        x[i] = f32::NAN;
        assert!(device.forward(&x).is_nan(), "NaN in input {i}");
        assert!(device.forward_with_gradient(&x).0.is_nan());
        // An infinite input, or one that overflows a layer: unspecified
        // (finite, infinite or NaN), never a panic.
        for big in [f32::INFINITY, f32::NEG_INFINITY, f32::MAX] {
            x[i] = big;
            let _ = device.forward(&x);
            let _ = device.forward_with_gradient(&x);
        }
    }
}

// ---------------------------------------------------------------------------
// Controller and SMPC at the edges of f32: the firmware's controller.

fn firmware_controller() -> Box<PaperController<f32, 2, 1>> {
    let file = ModelFile::<f32>::decode(FIRMWARE_MODELS).expect("models.ifm");
    let path = Path::new(&[[0.0f32, 0.0], [100.0, 0.0]]).expect("path");
    let mut ctrl = Box::new(PaperController::<f32, 2, 1>::unconfigured());
    ctrl.configure_from_file(preset::config_for(&file), &file, path)
        .expect("configured");
    ctrl
}

fn state(x: f32, y: f32, theta: f32, v: f32, omega: f32) -> State<f32> {
    State {
        pose: Pose { x, y, theta },
        twist: Twist { v, omega },
    }
}

/// A finite command within the limits and within `command_step` of the
/// one before (`last`, which it then becomes), whatever the step made of it.
fn assert_command_ok<
    const M: usize,
    const W: usize,
    const H: usize,
    const Z: usize,
    const C: usize,
    const P: usize,
    const L: usize,
>(
    ctrl: &Controller<f32, M, W, H, Z, C, P, L>,
    r: &StepReport<f32>,
    last: &mut Option<[f32; 2]>,
    what: &str,
) {
    let limits = ctrl.config().command_limits;
    let step = ctrl.config().command_step;
    let u = [r.command.v, r.command.omega];
    if let Some(l) = *last {
        for c in 0..2 {
            // The window is `last ± step`, rounded once each way.
            let slack = f32::EPSILON * (l[c].abs() + step[c]);
            assert!(
                (u[c] - l[c]).abs() <= step[c] + slack,
                "{what}: channel {c} moved {} -> {} beyond the step {}",
                l[c],
                u[c],
                step[c]
            );
        }
    }
    *last = Some(u);
    for (c, (u, lim)) in [r.command.v, r.command.omega]
        .iter()
        .zip(limits)
        .enumerate()
    {
        assert!(
            u.is_finite(),
            "{what}: channel {c} command {u} ({:?})",
            r.mode
        );
        assert!(
            lim.lo <= *u && *u <= lim.hi,
            "{what}: channel {c} command {u} outside [{}, {}]",
            lim.lo,
            lim.hi
        );
    }
}

#[test]
fn controller_huge_and_subnormal_states_give_commands_within_limits() {
    let mut ctrl = firmware_controller();
    let cases = [
        ("at rest", state(0.0, 0.0, 0.0, 0.0, 0.0)),
        ("x = 1e30", state(1e30, 0.0, 0.0, 0.5, 0.0)),
        ("y = -1e30", state(1.0, -1e30, 0.0, 0.5, 0.0)),
        ("v = 1e30", state(1.0, 0.0, 0.0, 1e30, 0.0)),
        ("omega = -1e30", state(1.0, 0.0, 0.0, 0.5, -1e30)),
        ("theta = 1e30", state(1.0, 0.0, 1e30, 0.5, 0.1)),
        ("f32::MAX speed", state(1.0, 0.0, 0.0, f32::MAX, 0.0)),
        ("subnormal", state(1e-40, -1e-42, 1e-45, 1e-39, -1e-44)),
        ("nominal", state(2.0, 0.1, 0.05, 0.8, 0.1)),
        ("subnormal twist", state(2.5, 0.1, 0.05, 1e-41, 1e-41)),
        ("NaN", state(f32::NAN, 0.0, 0.0, 0.5, 0.0)),
        ("infinite", state(3.0, 0.0, 0.0, f32::INFINITY, 0.0)),
        ("nominal again", state(3.0, 0.1, 0.05, 0.8, 0.1)),
    ];
    let mut last = None;
    for (what, s) in cases {
        let r = ctrl.step(&s);
        assert_command_ok(&ctrl, &r, &mut last, what);
    }
    // A run of huge measurements, then back: still within limits.
    for k in 0..5 {
        let r = ctrl.step(&state(1e30, 1e30, 1e30, 1e30, 1e30 * (k as f32 - 2.0)));
        assert_command_ok(&ctrl, &r, &mut last, "huge run");
    }
    for k in 0..5 {
        let r = ctrl.step(&state(3.0 + 0.1 * k as f32, 0.1, 0.0, 0.8, 0.0));
        assert_command_ok(&ctrl, &r, &mut last, "recovery");
    }
}

#[test]
fn controller_extreme_configurations_are_taken_and_stay_safe() {
    let base = firmware_controller();
    // Every case is a valid configuration (each is taken, measured), and
    // the controller stays safe under it: finite commands within the limits
    // and the step.
    let run = |config: infeat::controller::ControllerConfig<f32, 2>, what: &str| {
        let mut ctrl = firmware_controller();
        match ctrl.set_config(config) {
            Err(e) => panic!("{what}: refused ({e:?}), expected taken"),
            Ok(()) => {
                let mut last = None;
                for k in 0..4 {
                    let s = state(0.5 * k as f32, 0.0, 0.0, 0.5, 0.0);
                    let r = ctrl.step(&s);
                    assert_command_ok(&ctrl, &r, &mut last, what);
                }
                let r = ctrl.step(&state(1e30, 0.0, 0.0, 1e30, 0.0));
                assert_command_ok(&ctrl, &r, &mut last, what);
            }
        }
    };
    let nominal = *base.config();
    // Command limits near f32::MAX.
    let mut c = nominal;
    c.command_limits = [
        Interval {
            lo: -f32::MAX,
            hi: f32::MAX,
        },
        Interval {
            lo: -f32::MAX / 2.0,
            hi: f32::MAX / 2.0,
        },
    ];
    run(c, "limits at f32::MAX");
    let mut c = nominal;
    c.command_limits = [Interval {
        lo: -1e30,
        hi: 1e30,
    }; 2];
    c.command_step = [1e30; 2];
    run(c, "limits and steps at 1e30");
    // A tiny (and a subnormal) sample time.
    for dt in [1e-6f32, 1e-20, 1e-40] {
        let mut c = nominal;
        c.smpc.dt = dt;
        run(c, &format!("dt = {dt:e}"));
    }
    // Subnormal command steps and stop rates.
    let mut c = nominal;
    c.command_step = [1e-40; 2];
    c.stop_rate = [1e-41; 2];
    run(c, "subnormal steps");
}

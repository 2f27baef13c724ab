//! Unit tests of the kernels and small hand-checked QPs (the property tests
//! against Clarabel are in `tests/tests/properties/qp.rs`).

use super::linalg;
use super::*;
use crate::test_rng::XorShift;

/// `LDLᵀ` of a symmetric positive definite `k × k` matrix (row-major `a`)
/// in the transposed storage of the working-set factor.
fn ldl(a: &[f64], k: usize, ld: usize, lt: &mut [f64], d: &mut [f64]) {
    for i in 0..k {
        for j in 0..i {
            let mut s = a[i * k + j];
            for t in 0..j {
                s -= lt[i * ld + t] * lt[j * ld + t] * d[t];
            }
            lt[i * ld + j] = s / d[j];
        }
        let mut s = a[i * k + i];
        for t in 0..i {
            s -= lt[i * ld + t] * lt[i * ld + t] * d[t];
        }
        d[i] = s;
    }
}

#[test]
fn ldl_delete_matches_refactoring() {
    const K: usize = 6;
    // A = B Bᵀ + I for a fixed B.
    let mut b = [0.0; K * K];
    for (i, v) in b.iter_mut().enumerate() {
        *v = ((i * 37 % 11) as f64 - 5.0) / 3.0;
    }
    let mut a = [0.0; K * K];
    for i in 0..K {
        for j in 0..K {
            let mut s = if i == j { 1.0 } else { 0.0 };
            for t in 0..K {
                s += b[i * K + t] * b[j * K + t];
            }
            a[i * K + j] = s;
        }
    }
    for p in 0..K {
        let mut lt = [0.0; K * K];
        let mut d = [0.0; K];
        ldl(&a, K, K, &mut lt, &mut d);
        let (mut z, mut beta) = ([0.0; K], [0.0; K]);
        linalg::ldl_delete(&mut lt, &mut d, K, p, K, &mut z, &mut beta);
        let keep: [usize; K - 1] = core::array::from_fn(|i| if i < p { i } else { i + 1 });
        let mut a2 = [0.0; (K - 1) * (K - 1)];
        for (r, &i) in keep.iter().enumerate() {
            for (c, &j) in keep.iter().enumerate() {
                a2[r * (K - 1) + c] = a[i * K + j];
            }
        }
        let mut lt2 = [0.0; K * K];
        let mut d2 = [0.0; K];
        ldl(&a2, K - 1, K, &mut lt2, &mut d2);
        for i in 0..K - 1 {
            assert!(
                (d[i] - d2[i]).abs() < 1e-10 * d2[i].abs().max(1.0),
                "p={p} d[{i}]"
            );
            for j in 0..i {
                assert!(
                    (lt[i * K + j] - lt2[i * K + j]).abs() < 1e-10,
                    "p={p} L[{i}][{j}]"
                );
            }
        }
    }
}

#[test]
fn cholesky_solves_round_trip() {
    const N: usize = 5;
    let n = 4;
    let mut h = [0.0f64; N * N];
    for i in 0..n {
        for j in 0..n {
            h[j * N + i] = if i == j {
                4.0
            } else {
                1.0 / (1.0 + (i + j) as f64)
            };
        }
    }
    let mut l = [0.0; N * N];
    linalg::cholesky(&h, &mut l, n, N, 0.0, 1e-12).expect("positive definite");
    let b = [1.0, -2.0, 0.5, 3.0, 0.0];
    let mut x = b;
    linalg::forward(&l, &mut x, n, N, 0);
    linalg::backward(&l, &mut x, n, N);
    for i in 0..n {
        let hx: f64 = (0..n).map(|j| h[j * N + i] * x[j]).sum();
        assert!((hx - b[i]).abs() < 1e-12);
    }
}

fn small_problem() -> DenseQp<f64, 3, 4> {
    let mut qp = DenseQp::<f64, 3, 4>::new();
    qp.set_dims(3, 2).expect("within capacity");
    qp.h = nalgebra::Matrix3::new(2.0, 0.5, 0.0, 0.5, 1.0, 0.2, 0.0, 0.2, 3.0);
    qp.g = nalgebra::Vector3::new(-4.0, -3.0, 1.0);
    qp.a[(0, 0)] = 1.0;
    qp.a[(0, 1)] = 1.0;
    qp.a[(1, 2)] = 1.0;
    qp.bl[0] = -1.0;
    qp.bu[0] = 1.0;
    qp.bl[1] = 0.0;
    qp.bu[1] = 0.0;
    qp.lb.fill(-10.0);
    qp.ub.fill(0.8);
    qp
}

#[test]
fn small_problem_meets_kkt_and_warm_start_is_one_iteration() {
    let mut qp = small_problem();
    let cold = qp.solve(&QpSettings {
        warm_start: false,
        ..QpSettings::default()
    });
    assert_eq!(cold.status, QpStatus::Optimal);
    let x = *qp.solution();
    // Stationarity: H x + g + Aᵀ y + z = 0.
    let r = qp.h * x + qp.g + qp.a.transpose() * qp.row_multipliers() + qp.bound_multipliers();
    assert!(r.amax() < 1e-12, "{r}");
    assert!((x[0] + x[1] - 1.0).abs() < 1e-12);
    assert!(x[2].abs() < 1e-14);
    let warm = qp.solve(&QpSettings::default());
    assert_eq!(warm.status, QpStatus::Optimal);
    assert_eq!(warm.iterations, 1);
    assert!(warm.iterations <= cold.iterations);
    assert!((qp.solution() - x).amax() < 1e-14);
}

#[test]
fn nan_and_bad_sizes_never_panic() {
    let mut qp = small_problem();
    assert_eq!(qp.set_dims(4, 1), Err(QpError::DimensionTooLarge));
    assert_eq!(qp.set_dims(0, 1), Err(QpError::NoVariables));
    assert_eq!(qp.n(), 3);
    qp.h[(0, 2)] = f64::NAN;
    assert_eq!(
        qp.solve(&QpSettings::default()).status,
        QpStatus::NumericalFailure
    );
    let mut qp = small_problem();
    qp.a[(1, 1)] = f64::INFINITY;
    assert_eq!(
        qp.solve(&QpSettings::default()).status,
        QpStatus::NumericalFailure
    );
    let mut qp = small_problem();
    qp.lb[1] = 1.0;
    assert_eq!(
        qp.solve(&QpSettings::default()).status,
        QpStatus::Infeasible
    );
}

#[test]
fn soft_row_pays_its_price() {
    // min ½x² s.t. x ≥ 1 soft at ρ = 0.5: the penalty is cheaper than
    // meeting the row once x's marginal cost exceeds 0.5, so x = 0.5.
    let mut qp = DenseQp::<f32, 1, 1>::new();
    qp.h[(0, 0)] = 1.0;
    qp.a[(0, 0)] = 1.0;
    qp.bl[0] = 1.0;
    qp.soft[0] = 0.5;
    let info = qp.solve(&QpSettings::default());
    assert_eq!(info.status, QpStatus::Optimal);
    assert!((qp.solution()[0] - 0.5).abs() < 1e-6);
    assert!((qp.row_multipliers()[0] + 0.5).abs() < 1e-6);
    assert!((info.objective - (0.125 + 0.25)).abs() < 1e-6);
    assert_eq!(qp.working_set().rows[0], Activity::PenalisedLower);
}

/// Deterministic pseudo-random values in `[-1, 1)`, a fifth of them exact
/// zeros (of either sign), so the kernels' zero skips are exercised.
fn values(seed: u64, len: usize) -> Vec<f32> {
    let mut rng = XorShift::new(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    (0..len)
        .map(|_| {
            let s = rng.next_u64();
            match s % 10 {
                0 => 0.0,
                1 => -0.0,
                _ => (s >> 40) as f32 / (1u64 << 23) as f32 - 1.0,
            }
        })
        .collect()
}

/// The forward solve one column at a time, as the paired kernel must
/// reproduce it.
fn forward_by_columns(l: &[f32], y: &mut [f32], n: usize, ld: usize, start: usize) {
    for j in start..n {
        y[j] /= l[j * ld + j];
        if y[j] != 0.0 {
            let a = -y[j];
            for i in j + 1..n {
                y[i] += a * l[j * ld + i];
            }
        }
    }
}

/// The right-looking Cholesky factor one pair of columns at a time (each
/// pair pivoted, then `y -= f0·a + f1·b` on every column after it), as the
/// blocked kernel must reproduce it.
fn cholesky_by_pairs(h: &[f32], l: &mut [f32], n: usize, ld: usize, shift: f32) {
    for j in 0..n {
        for i in j..n {
            l[j * ld + i] = h[j * ld + i];
        }
        l[j * ld + j] += shift;
    }
    let pivot = |l: &mut [f32], k: usize| {
        let s = libm::sqrtf(l[k * ld + k]);
        l[k * ld + k] = s;
        let inv = 1.0 / s;
        for i in k + 1..n {
            l[k * ld + i] *= inv;
        }
    };
    let mut k = 0;
    while k < n {
        pivot(l, k);
        if k + 1 == n {
            break;
        }
        let f = l[k * ld + k + 1];
        for i in k + 1..n {
            l[(k + 1) * ld + i] += -f * l[k * ld + i];
        }
        pivot(l, k + 1);
        for j in k + 2..n {
            let (f0, f1) = (l[k * ld + j], l[(k + 1) * ld + j]);
            for i in j..n {
                l[j * ld + i] -= f0 * l[k * ld + i] + f1 * l[(k + 1) * ld + i];
            }
        }
        k += 2;
    }
}

#[test]
fn the_blocked_cholesky_is_the_pairwise_one_to_the_bit() {
    const LD: usize = 14;
    for n in 0..=LD {
        // H = B Bᵀ + n I: positive definite, its pivots well away from 0.
        let b = values(n as u64 + 500, LD * LD);
        let mut h = vec![0.0f32; LD * LD];
        for j in 0..n {
            for i in 0..n {
                h[j * LD + i] = (0..n).map(|m| b[m * LD + i] * b[m * LD + j]).sum::<f32>();
            }
            h[j * LD + j] += n as f32;
        }
        let shift = 0.25;
        let mut want = vec![0.0f32; LD * LD];
        cholesky_by_pairs(&h, &mut want, n, LD, shift);
        let mut got = vec![0.0f32; LD * LD];
        linalg::cholesky(&h, &mut got, n, LD, shift, 1e-12).expect("positive definite");
        for j in 0..n {
            for i in j..n {
                assert_eq!(
                    got[j * LD + i].to_bits(),
                    want[j * LD + i].to_bits(),
                    "n = {n}, L[{i}][{j}]"
                );
            }
        }
    }
}

#[test]
fn paired_kernels_are_the_column_loops_to_the_bit() {
    const LD: usize = 13;
    for n in 0..=LD {
        for start in 0..=n {
            let seed = (n * 31 + start) as u64;
            let mut l = values(seed, LD * LD);
            for j in 0..n {
                // Pivots away from zero, as a Cholesky factor has them.
                l[j * LD + j] = 0.5 + l[j * LD + j].abs();
            }
            // Zeros past `start` too (`extra` of them), so that the first
            // unknowns of a block of four are zero and the block falls back
            // to its pairs, which skip them.
            for extra in 0..4 {
                let mut y = values(seed + 1000, LD);
                y[..(start + extra).min(n)].fill(0.0);
                let mut want = y.clone();
                forward_by_columns(&l, &mut want, n, LD, start);
                linalg::forward(&l, &mut y, n, LD, start);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&y[..n]),
                    bits(&want[..n]),
                    "forward n = {n}, start = {start}, zeros after it {extra}"
                );
            }
        }
        for k in 0..=LD {
            let cols = values(n as u64 + 77, LD * LD);
            let w = values(k as u64 + 99, LD);
            let mut want = values(5, LD);
            let mut got = want.clone();
            for c in 0..k {
                linalg::axpy(w[c], &cols[c * LD..c * LD + n], &mut want[..n]);
            }
            linalg::axpy_columns(&w, &cols, LD, k, n, &mut got[..n]);
            let b = &want[..n];
            let mut dots = vec![0.0; k];
            linalg::dot_columns(&cols, LD, k, n, b, &mut dots);
            for (c, d) in dots.iter().enumerate() {
                let one = linalg::dot(&cols[c * LD..c * LD + n], b);
                assert_eq!(d.to_bits(), one.to_bits(), "dot_columns n = {n}, k = {k}");
            }
            assert_eq!(
                got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "axpy_columns n = {n}, k = {k}"
            );
        }
    }
}

#[test]
fn dropping_the_last_entries_leaves_the_warm_start_members() {
    let mut qp = small_problem();
    assert_eq!(qp.solve(&QpSettings::default()).status, QpStatus::Optimal);
    let before = *qp.working_set();
    assert_eq!(before.rows[0], Activity::Upper, "x₀ + x₁ ≤ 1 is active");
    assert_eq!(before.bounds[0], Activity::Inactive);
    // A tighter bound on x₀ enters on the warm solve; the row stays.
    qp.ub[0] = 0.2;
    assert_eq!(qp.solve(&QpSettings::default()).status, QpStatus::Optimal);
    let after = *qp.working_set();
    assert_eq!(after.bounds[0], Activity::Upper);
    assert_eq!(after.rows[0], Activity::Upper);
    qp.drop_last_entries();
    let dropped = *qp.working_set();
    assert_eq!(
        dropped.bounds[0],
        Activity::Inactive,
        "it entered in the last solve"
    );
    assert_eq!(dropped.rows[0], Activity::Upper, "it was warm started with");
    assert_eq!(dropped.bounds[1..], after.bounds[1..]);
}

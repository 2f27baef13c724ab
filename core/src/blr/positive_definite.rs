//! The covariance's positive definiteness: the check every update and every
//! prior passes (an `LDLᵀ` with a margin), and guard 2's bounded repair of
//! what rounding cost it.

use nalgebra::SMatrix;

use super::error::BlrError;
use crate::Scalar;

/// How many times a covariance that lost positive definiteness to rounding is
/// repaired with a growing diagonal jitter before the sample is rejected.
pub const MAX_REPAIRS: u32 = 6;

/// `M` with its upper triangle mirrored onto the lower one.
pub(super) fn symmetrised<T: Scalar, const D: usize>(m: &SMatrix<T, D, D>) -> SMatrix<T, D, D> {
    SMatrix::from_fn(|i, j| if i <= j { m[(i, j)] } else { m[(j, i)] })
}

/// `LDLᵀ` test (no square roots) that a symmetric `P` is positive definite
/// with a margin: every pivot above `D·ε·Pⱼⱼ`. Hand-written because it runs in
/// every update, where a full Cholesky factor would be wasted work.
pub(super) fn is_positive_definite<T: Scalar, const D: usize>(p: &SMatrix<T, D, D>) -> bool {
    let margin = T::EPSILON * T::of(D as f64);
    // Column j of `work` holds L (below the diagonal) and the pivot d_j.
    let mut work = *p;
    for j in 0..D {
        let mut pivot = work[(j, j)];
        for k in 0..j {
            pivot -= work[(j, k)] * work[(j, k)] * work[(k, k)];
        }
        if !(pivot.finite() && pivot > margin * p[(j, j)]) {
            return false;
        }
        work[(j, j)] = pivot;
        for i in (j + 1)..D {
            let mut entry = work[(i, j)];
            for k in 0..j {
                entry -= work[(i, k)] * work[(j, k)] * work[(k, k)];
            }
            work[(i, j)] = entry / pivot;
        }
    }
    true
}

/// Guard 2: checks `P` and, if rounding has cost it positive definiteness,
/// adds a growing diagonal jitter (bounded attempts). Returns whether a repair
/// was needed; `Err` leaves `covariance` in an unspecified state, which the
/// caller discards.
pub(super) fn repair_positive_definite<T: Scalar, const D: usize>(
    covariance: &mut SMatrix<T, D, D>,
) -> Result<bool, BlrError> {
    if is_positive_definite(covariance) {
        return Ok(false);
    }
    let trace = covariance.trace();
    if !(trace.finite() && trace > T::ZERO) {
        return Err(BlrError::IllConditioned);
    }
    let mut jitter = trace * T::EPSILON * T::of(D as f64);
    for _ in 0..MAX_REPAIRS {
        for i in 0..D {
            covariance[(i, i)] += jitter;
        }
        if is_positive_definite(covariance) {
            return Ok(true);
        }
        jitter *= T::of(4.0);
    }
    Err(BlrError::IllConditioned)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_definite_check_rejects_indefinite_and_accepts_spd() {
        let spd = nalgebra::Matrix2::new(2.0f64, 1.0, 1.0, 2.0);
        let indefinite = nalgebra::Matrix2::new(1.0f64, 2.0, 2.0, 1.0);
        assert!(is_positive_definite(&spd));
        assert!(!is_positive_definite(&indefinite));
        assert!(!is_positive_definite(&nalgebra::Matrix2::<f64>::zeros()));
    }
}

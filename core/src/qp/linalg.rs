//! Hand-written dense kernels of the QP solver.
//!
//! They work on the column-major storage of nalgebra's `SMatrix` with a
//! *runtime* order `n ≤ N` (the leading dimension stays the capacity `N`), so
//! one workspace serves every problem size up to its capacity without
//! allocating. nalgebra's own `Cholesky` and solves work on the full static
//! size and would either factor the unused padding or need dynamic views that
//! allocate; the kernels here touch only the leading `n × n` block and update
//! factorisations in place, which is what the active-set method needs.
//!
//! Every routine walks contiguous columns (axpy or dot form) so the compiler
//! can vectorise it. Dot products keep four partial sums: float addition is
//! not reassociated by the compiler, and one running sum would serialise on
//! the adder's latency. The summation order is fixed, so results are
//! deterministic.
//!
//! Panic contract: callers pass `n ≤ ld` and slices of length at least
//! `ld · n`; all slicing below stays inside those bounds.

use crate::scalar::{sqrt, Scalar};

/// `a > b`, and `false` when either is NaN.
#[inline]
pub(crate) fn above<T: PartialOrd>(a: T, b: T) -> bool {
    matches!(a.partial_cmp(&b), Some(core::cmp::Ordering::Greater))
}

/// `Σ a_i b_i` over the common length.
#[inline]
pub(crate) fn dot<T: Scalar>(a: &[T], b: &[T]) -> T {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut s = [T::ZERO; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let mut tail = T::ZERO;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += *x * *y;
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// `y += alpha · x` over the common length.
#[inline]
pub(crate) fn axpy<T: Scalar>(alpha: T, x: &[T], y: &mut [T]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * *xi;
    }
}

/// Cholesky factor `H = L Lᵀ` of the leading `n × n` block of `h`, read from
/// its lower triangle, with `shift` added to the diagonal. Writes the lower
/// triangle of `l` (the strict upper triangle is not touched and not read
/// later). Fails when a pivot is not above `pivot_min` (or is NaN).
pub(crate) fn cholesky<T: Scalar>(
    h: &[T],
    l: &mut [T],
    n: usize,
    ld: usize,
    shift: T,
    pivot_min: T,
) -> Result<(), ()> {
    for j in 0..n {
        let col = j * ld;
        l[col + j..col + n].copy_from_slice(&h[col + j..col + n]);
        l[col + j] += shift;
    }
    // Right-looking, two columns at a time: the trailing update then reads
    // and writes each target column once per pair instead of once per
    // column, which is what bounds this loop (memory traffic, not flops).
    let mut k = 0;
    while k < n {
        pivot_column(l, k, n, ld, pivot_min)?;
        if k + 1 == n {
            break;
        }
        // Column k+1 first takes column k's update alone, then pivots.
        let (ck, ck1) = (k * ld, (k + 1) * ld);
        {
            let (left, right) = l.split_at_mut(ck1);
            let f = left[ck + k + 1];
            axpy(-f, &left[ck + k + 1..ck + n], &mut right[k + 1..n]);
        }
        pivot_column(l, k + 1, n, ld, pivot_min)?;
        for j in k + 2..n {
            let cj = j * ld;
            let (left, right) = l.split_at_mut(cj);
            let (f0, f1) = (left[ck + j], left[ck1 + j]);
            let (c0, c1) = (&left[ck + j..ck + n], &left[ck1 + j..ck1 + n]);
            for ((y, &a), &b) in right[j..n].iter_mut().zip(c0).zip(c1) {
                *y -= f0 * a + f1 * b;
            }
        }
        k += 2;
    }
    Ok(())
}

/// Takes the square root of pivot `k` (already updated by every earlier
/// column) and scales the rest of column `k` by it.
#[inline(always)]
fn pivot_column<T: Scalar>(
    l: &mut [T],
    k: usize,
    n: usize,
    ld: usize,
    pivot_min: T,
) -> Result<(), ()> {
    let ck = k * ld;
    let d = l[ck + k];
    if !above(d, pivot_min) {
        return Err(());
    }
    let s = sqrt(d);
    l[ck + k] = s;
    let inv = T::ONE / s;
    for v in &mut l[ck + k + 1..ck + n] {
        *v *= inv;
    }
    Ok(())
}

/// Solves `L y = b` in place (`y` holds `b` on entry) for the lower factor of
/// [`cholesky`]; entries of `b` before `start` must be zero and are skipped.
pub(crate) fn forward<T: Scalar>(l: &[T], y: &mut [T], n: usize, ld: usize, start: usize) {
    for j in start..n {
        let cj = j * ld;
        let yj = y[j] / l[cj + j];
        y[j] = yj;
        if yj != T::ZERO {
            axpy(-yj, &l[cj + j + 1..cj + n], &mut y[j + 1..n]);
        }
    }
}

/// Solves `Lᵀ x = b` in place (`x` holds `b` on entry).
pub(crate) fn backward<T: Scalar>(l: &[T], x: &mut [T], n: usize, ld: usize) {
    for j in (0..n).rev() {
        let cj = j * ld;
        let s = dot(&l[cj + j + 1..cj + n], &x[j + 1..n]);
        x[j] = (x[j] - s) / l[cj + j];
    }
}

/// Forward substitution with the unit lower factor of the working-set
/// `LDLᵀ`, stored transposed: column `i` of `lt` holds row `i` of `L`
/// (entries `0..i`). Solves `L y = b` in place for the first `k` entries.
pub(crate) fn unit_forward_t<T: Scalar>(lt: &[T], y: &mut [T], k: usize, ld: usize) {
    for i in 1..k {
        let ci = i * ld;
        let s = dot(&lt[ci..ci + i], &y[..i]);
        y[i] -= s;
    }
}

/// Back substitution `Lᵀ x = b` in place with the same transposed storage:
/// column `t` of `lt` is column `t` of `Lᵀ`, so the update is an axpy.
pub(crate) fn unit_backward_t<T: Scalar>(lt: &[T], x: &mut [T], k: usize, ld: usize) {
    for t in (1..k).rev() {
        let ct = t * ld;
        let xt = x[t];
        if xt != T::ZERO {
            axpy(-xt, &lt[ct..ct + t], &mut x[..t]);
        }
    }
}

/// Deletes row and column `p` from the `k × k` factorisation `L D Lᵀ`
/// (transposed storage) and restores a factorisation of the remaining
/// matrix with a rank-one update of the trailing block (Gill, Golub, Murray
/// and Saunders' method C1, arranged row by row so it walks the stored
/// columns). `z` and `beta` need `k - p - 1` entries each.
pub(crate) fn ldl_delete<T: Scalar>(
    lt: &mut [T],
    diag: &mut [T],
    k: usize,
    p: usize,
    ld: usize,
    z: &mut [T],
    beta: &mut [T],
) {
    if p >= k {
        return;
    }
    let tail = k - 1 - p;
    // Column p of L below the diagonal sits in row p of the stored transpose.
    for (r, zr) in (p + 1..k).zip(z.iter_mut()) {
        *zr = lt[r * ld + p];
    }
    let mut alpha = diag[p];
    // Close the gap: stored column c (> p) loses entry p and moves to c - 1.
    for c in p + 1..k {
        let src = c * ld;
        let dst = (c - 1) * ld;
        for i in 0..p {
            lt[dst + i] = lt[src + i];
        }
        for i in p..c - 1 {
            lt[dst + i] = lt[src + i + 1];
        }
        diag[c - 1] = diag[c];
    }
    // Rank-one update of the trailing block with alpha · z zᵀ.
    for r in 0..tail {
        let row = p + r;
        let cr = row * ld;
        let mut zr = z[r];
        for j in 0..r {
            let e = &mut lt[cr + p + j];
            zr -= z[j] * *e;
            *e += beta[j] * zr;
        }
        // z[r] now becomes the pivot value of this row for later rows.
        z[r] = zr;
        let d_old = diag[row];
        let d_new = d_old + alpha * zr * zr;
        beta[r] = zr * alpha / d_new;
        alpha = d_old * alpha / d_new;
        diag[row] = d_new;
    }
}

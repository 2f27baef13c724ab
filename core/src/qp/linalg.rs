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

/// `true` when `x` is NaN.
#[inline]
pub(crate) fn is_nan<T: Scalar>(x: T) -> bool {
    x.partial_cmp(&x).is_none()
}

/// The leading `n` entries of column `k` of column-major storage with
/// leading dimension `ld`; empty outside `s` (the callers keep `k < N` and
/// `n ≤ N`, so that never happens: it is what keeps panics out).
#[inline]
pub(crate) fn col<T>(s: &[T], ld: usize, k: usize, n: usize) -> &[T] {
    s.get(k * ld..k * ld + n).unwrap_or_default()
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
    let len = x.len().min(y.len());
    let (x, y) = (&x[..len], &mut y[..len]);
    // Four at a time: each entry is its own sum, so the values are those
    // of a plain loop, with a quarter of its loop overhead (and the loads
    // and stores in blocks).
    let mut cy = y.chunks_exact_mut(4);
    let mut cx = x.chunks_exact(4);
    for (yq, xq) in (&mut cy).zip(&mut cx) {
        if let ([y0, y1, y2, y3], [x0, x1, x2, x3]) = (yq, xq) {
            *y0 += alpha * *x0;
            *y1 += alpha * *x1;
            *y2 += alpha * *x2;
            *y3 += alpha * *x3;
        }
    }
    for (yi, xi) in cy.into_remainder().iter_mut().zip(cx.remainder()) {
        *yi += alpha * *xi;
    }
}

/// Cholesky factor `H = L Lᵀ` of the leading `n × n` block of `h`, read from
/// its lower triangle, with `shift` added to the diagonal. Writes the lower
/// triangle of `l` (the strict upper triangle is not touched and not read
/// later). Fails when a pivot is not above `pivot_min` (or is NaN), and when
/// the slices are shorter than the contract.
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
        let (Some(dst), Some(src)) = (l.get_mut(col + j..col + n), h.get(col + j..col + n)) else {
            return Err(());
        };
        dst.copy_from_slice(src);
        if let Some(d) = dst.first_mut() {
            *d += shift;
        }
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
            let (left, right) = l.split_at_mut_checked(ck1).ok_or(())?;
            let (Some(&f), Some(src), Some(dst)) = (
                left.get(ck + k + 1),
                left.get(ck + k + 1..ck + n),
                right.get_mut(k + 1..n),
            ) else {
                return Err(());
            };
            axpy(-f, src, dst);
        }
        pivot_column(l, k + 1, n, ld, pivot_min)?;
        for j in k + 2..n {
            let cj = j * ld;
            let (left, right) = l.split_at_mut_checked(cj).ok_or(())?;
            let (Some(&f0), Some(&f1), Some(c0), Some(c1), Some(dst)) = (
                left.get(ck + j),
                left.get(ck1 + j),
                left.get(ck + j..ck + n),
                left.get(ck1 + j..ck1 + n),
                right.get_mut(j..n),
            ) else {
                return Err(());
            };
            for ((y, &a), &b) in dst.iter_mut().zip(c0).zip(c1) {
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
    // The pivot and the rest of its column, one slice.
    let Some((pivot, rest)) = l.get_mut(ck + k..ck + n).and_then(|c| c.split_first_mut()) else {
        return Err(());
    };
    let d = *pivot;
    if !above(d, pivot_min) {
        return Err(());
    }
    let s = sqrt(d);
    *pivot = s;
    let inv = T::ONE / s;
    for v in rest {
        *v *= inv;
    }
    Ok(())
}

/// Solves `L y = b` in place (`y` holds `b` on entry) for the lower factor of
/// [`cholesky`]; entries of `b` before `start` must be zero and are skipped.
/// (Slices shorter than the contract end the solve early.)
pub(crate) fn forward<T: Scalar>(l: &[T], y: &mut [T], n: usize, ld: usize, start: usize) {
    for j in start..n {
        let cj = j * ld;
        let (Some(&d), Some(col), Some((yj, rest))) = (
            l.get(cj + j),
            l.get(cj + j + 1..cj + n),
            y.get_mut(j..n).and_then(|t| t.split_first_mut()),
        ) else {
            return;
        };
        *yj /= d;
        if *yj != T::ZERO {
            axpy(-*yj, col, rest);
        }
    }
}

/// Solves `Lᵀ x = b` in place (`x` holds `b` on entry). (Slices shorter
/// than the contract end the solve early.)
pub(crate) fn backward<T: Scalar>(l: &[T], x: &mut [T], n: usize, ld: usize) {
    for j in (0..n).rev() {
        let cj = j * ld;
        let (Some(&d), Some(col), Some((xj, rest))) = (
            l.get(cj + j),
            l.get(cj + j + 1..cj + n),
            x.get_mut(j..n).and_then(|t| t.split_first_mut()),
        ) else {
            return;
        };
        let s = dot(col, rest);
        *xj = (*xj - s) / d;
    }
}

/// Forward substitution with the unit lower factor of the working-set
/// `LDLᵀ`, stored transposed: column `i` of `lt` holds row `i` of `L`
/// (entries `0..i`). Solves `L y = b` in place for the first `k` entries.
/// (Slices shorter than the contract end the solve early.)
pub(crate) fn unit_forward_t<T: Scalar>(lt: &[T], y: &mut [T], k: usize, ld: usize) {
    for i in 1..k {
        let ci = i * ld;
        let (Some(col), Some((done, rest))) = (
            lt.get(ci..ci + i),
            y.get_mut(..k).map(|t| t.split_at_mut(i.min(k))),
        ) else {
            return;
        };
        let Some(yi) = rest.first_mut() else {
            return;
        };
        *yi -= dot(col, done);
    }
}

/// Back substitution `Lᵀ x = b` in place with the same transposed storage:
/// column `t` of `lt` is column `t` of `Lᵀ`, so the update is an axpy.
/// (Slices shorter than the contract end the solve early.)
pub(crate) fn unit_backward_t<T: Scalar>(lt: &[T], x: &mut [T], k: usize, ld: usize) {
    for t in (1..k).rev() {
        let ct = t * ld;
        let (Some(col), Some((head, rest))) = (
            lt.get(ct..ct + t),
            x.get_mut(..k).map(|v| v.split_at_mut(t.min(k))),
        ) else {
            return;
        };
        let Some(&xt) = rest.first() else {
            return;
        };
        if xt != T::ZERO {
            axpy(-xt, col, head);
        }
    }
}

/// Deletes row and column `p` from the `k × k` factorisation `L D Lᵀ`
/// (transposed storage) and restores a factorisation of the remaining
/// matrix with a rank-one update of the trailing block (Gill, Golub, Murray
/// and Saunders' method C1, arranged row by row so it walks the stored
/// columns). `z` and `beta` need `k - p - 1` entries each. (Slices shorter
/// than the contract end the update early.)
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
        let Some(&v) = lt.get(r * ld + p) else {
            return;
        };
        *zr = v;
    }
    let Some(&alpha0) = diag.get(p) else {
        return;
    };
    let mut alpha = alpha0;
    // Close the gap: stored column c (> p) loses entry p and moves to c - 1.
    for c in p + 1..k {
        let src = c * ld;
        let dst = (c - 1) * ld;
        // Entries 0..p stay, p + 1..c move down one; `dst + c - 1 ≤ src`.
        let Some(span) = lt.get_mut(dst..src + c) else {
            return;
        };
        let (to, from) = span.split_at_mut(ld.min(span.len()));
        for (t, f) in to.iter_mut().zip(from.iter()).take(p) {
            *t = *f;
        }
        for (t, f) in to.iter_mut().zip(from.iter().skip(1)).take(c - 1).skip(p) {
            *t = *f;
        }
        let Some(&d) = diag.get(c) else {
            return;
        };
        if let Some(slot) = diag.get_mut(c - 1) {
            *slot = d;
        }
    }
    // Rank-one update of the trailing block with alpha · z zᵀ.
    for r in 0..tail {
        let row = p + r;
        let cr = row * ld;
        let (Some(row_entries), Some((zs, z_rest)), Some(b)) = (
            lt.get_mut(cr + p..cr + p + r),
            z.get_mut(..tail).map(|v| v.split_at_mut(r.min(tail))),
            beta.get(..r),
        ) else {
            return;
        };
        let Some(z_r) = z_rest.first_mut() else {
            return;
        };
        let mut zr = *z_r;
        for ((e, &zj), &bj) in row_entries.iter_mut().zip(zs.iter()).zip(b) {
            zr -= zj * *e;
            *e += bj * zr;
        }
        // z[r] now becomes the pivot value of this row for later rows.
        *z_r = zr;
        let (Some(&d_old), Some(b_r)) = (diag.get(row), beta.get_mut(r)) else {
            return;
        };
        let d_new = d_old + alpha * zr * zr;
        *b_r = zr * alpha / d_new;
        alpha = d_old * alpha / d_new;
        if let Some(slot) = diag.get_mut(row) {
            *slot = d_new;
        }
    }
}

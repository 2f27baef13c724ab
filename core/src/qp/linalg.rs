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

/// [`dot`]`(a0, b)` and [`dot`]`(a1, b)` in one pass over `b`, each with
/// its own four partial sums in `dot`'s order, so both are `dot`'s to the
/// bit.
#[inline]
pub(crate) fn dot2<T: Scalar>(a0: &[T], a1: &[T], b: &[T]) -> (T, T) {
    if a0.len() != a1.len() {
        return (dot(a0, b), dot(a1, b));
    }
    let len = a0.len().min(b.len());
    let (a0, a1, b) = (&a0[..len], &a1[..len], &b[..len]);
    let mut s = [T::ZERO; 4];
    let mut t = [T::ZERO; 4];
    let mut c0 = a0.chunks_exact(4);
    let mut c1 = a1.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for ((x, w), y) in (&mut c0).zip(&mut c1).zip(&mut cb) {
        if let ([x0, x1, x2, x3], [w0, w1, w2, w3], [y0, y1, y2, y3]) = (x, w, y) {
            s[0] += *x0 * *y0;
            t[0] += *w0 * *y0;
            s[1] += *x1 * *y1;
            t[1] += *w1 * *y1;
            s[2] += *x2 * *y2;
            t[2] += *w2 * *y2;
            s[3] += *x3 * *y3;
            t[3] += *w3 * *y3;
        }
    }
    let (mut tail0, mut tail1) = (T::ZERO, T::ZERO);
    for ((x, w), y) in c0
        .remainder()
        .iter()
        .zip(c1.remainder())
        .zip(cb.remainder())
    {
        tail0 += *x * *y;
        tail1 += *w * *y;
    }
    (
        (s[0] + s[1]) + (s[2] + s[3]) + tail0,
        (t[0] + t[1]) + (t[2] + t[3]) + tail1,
    )
}

/// `out_i = dot(col_i, b)` for the first `k` columns of column-major
/// storage with leading dimension `ld` (their leading `n` entries), two
/// columns a pass over `b` ([`dot2`]), each [`dot`]'s to the bit.
pub(crate) fn dot_columns<T: Scalar>(
    cols: &[T],
    ld: usize,
    k: usize,
    n: usize,
    b: &[T],
    out: &mut [T],
) {
    let out = out.get_mut(..k).unwrap_or_default();
    let mut pairs = out.chunks_exact_mut(2);
    let mut c = 0;
    for p in &mut pairs {
        if let [o0, o1] = p {
            (*o0, *o1) = dot2(col(cols, ld, c, n), col(cols, ld, c + 1, n), b);
        }
        c += 2;
    }
    if let [o] = pairs.into_remainder() {
        *o = dot(col(cols, ld, c, n), b);
    }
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

/// `y = (y + alpha · x) + beta · z` over the common length: two
/// [`axpy`]s in one pass over `y`, each entry summed in the order the two
/// would sum it, so the result is theirs to the bit.
#[inline]
pub(crate) fn axpy2<T: Scalar>(alpha: T, x: &[T], beta: T, z: &[T], y: &mut [T]) {
    let len = x.len().min(y.len()).min(z.len());
    let (x, z, y) = (&x[..len], &z[..len], &mut y[..len]);
    let mut cy = y.chunks_exact_mut(4);
    let mut cx = x.chunks_exact(4);
    let mut cz = z.chunks_exact(4);
    for ((yq, xq), zq) in (&mut cy).zip(&mut cx).zip(&mut cz) {
        if let ([y0, y1, y2, y3], [x0, x1, x2, x3], [z0, z1, z2, z3]) = (yq, xq, zq) {
            *y0 = (*y0 + alpha * *x0) + beta * *z0;
            *y1 = (*y1 + alpha * *x1) + beta * *z1;
            *y2 = (*y2 + alpha * *x2) + beta * *z2;
            *y3 = (*y3 + alpha * *x3) + beta * *z3;
        }
    }
    for ((yi, xi), zi) in cy
        .into_remainder()
        .iter_mut()
        .zip(cx.remainder())
        .zip(cz.remainder())
    {
        *yi = (*yi + alpha * *xi) + beta * *zi;
    }
}

/// `y += Σ_k w_k · col_k` for the first `k` columns of column-major
/// storage with leading dimension `ld` (their leading `n` entries), in the
/// order of `k`: the [`axpy`] of each column in turn, to the bit, two
/// columns a pass.
pub(crate) fn axpy_columns<T: Scalar>(
    w: &[T],
    cols: &[T],
    ld: usize,
    k: usize,
    n: usize,
    y: &mut [T],
) {
    let w = w.get(..k).unwrap_or_default();
    let mut pairs = w.chunks_exact(2);
    let mut c = 0;
    for p in &mut pairs {
        if let [a, b] = p {
            axpy2(*a, col(cols, ld, c, n), *b, col(cols, ld, c + 1, n), y);
        }
        c += 2;
    }
    if let [a] = pairs.remainder() {
        axpy(*a, col(cols, ld, c, n), y);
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
    // Right-looking, in pairs of columns: a pair's trailing update is
    // `y -= f0·a + f1·b`, one pass over each target column for two source
    // columns, since memory traffic, not flops, bounds this loop. Where two
    // pairs fit, the second is factored first (it needs only the first's
    // update) and the columns after both take the two pairs' updates in
    // one pass, in the order the pairs would give them, so the factor is
    // the pairwise one to the bit with half the passes.
    let mut k = 0;
    while k < n {
        if !pivot_pair(l, k, n, ld, pivot_min)? {
            break;
        }
        if k + 3 < n {
            pair_update(l, k, k + 2, n, ld)?;
            pair_update(l, k, k + 3, n, ld)?;
            pivot_pair(l, k + 2, n, ld, pivot_min)?;
            for j in k + 4..n {
                quad_update(l, k, j, n, ld)?;
            }
            k += 4;
        } else {
            for j in k + 2..n {
                pair_update(l, k, j, n, ld)?;
            }
            k += 2;
        }
    }
    Ok(())
}

/// Pivots column `k` and, where there is one, column `k + 1` after it has
/// taken column `k`'s update. `false` when column `k` was the last.
#[inline(always)]
fn pivot_pair<T: Scalar>(
    l: &mut [T],
    k: usize,
    n: usize,
    ld: usize,
    pivot_min: T,
) -> Result<bool, ()> {
    pivot_column(l, k, n, ld, pivot_min)?;
    if k + 1 == n {
        return Ok(false);
    }
    let (ck, ck1) = (k * ld, (k + 1) * ld);
    let (left, right) = l.split_at_mut_checked(ck1).ok_or(())?;
    let (Some(&f), Some(src), Some(dst)) = (
        left.get(ck + k + 1),
        left.get(ck + k + 1..ck + n),
        right.get_mut(k + 1..n),
    ) else {
        return Err(());
    };
    axpy(-f, src, dst);
    pivot_column(l, k + 1, n, ld, pivot_min)?;
    Ok(true)
}

/// Column `j` (rows `j..n`) takes the update of the factored pair `k`,
/// `k + 1`: `y -= f0·a + f1·b`.
#[inline(always)]
fn pair_update<T: Scalar>(l: &mut [T], k: usize, j: usize, n: usize, ld: usize) -> Result<(), ()> {
    let (ck, ck1, cj) = (k * ld, (k + 1) * ld, j * ld);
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
    Ok(())
}

/// Column `j` (rows `j..n`) takes the updates of the factored pairs `k`,
/// `k + 1` and `k + 2`, `k + 3`, in that order, in one pass.
#[inline(always)]
fn quad_update<T: Scalar>(l: &mut [T], k: usize, j: usize, n: usize, ld: usize) -> Result<(), ()> {
    let c = [k * ld, (k + 1) * ld, (k + 2) * ld, (k + 3) * ld];
    let cj = j * ld;
    let (left, right) = l.split_at_mut_checked(cj).ok_or(())?;
    let f = |i: usize| left.get(c[i] + j).copied();
    let s = |i: usize| left.get(c[i] + j..c[i] + n);
    let (Some(f0), Some(f1), Some(f2), Some(f3)) = (f(0), f(1), f(2), f(3)) else {
        return Err(());
    };
    let (Some(s0), Some(s1), Some(s2), Some(s3), Some(dst)) =
        (s(0), s(1), s(2), s(3), right.get_mut(j..n))
    else {
        return Err(());
    };
    for ((((y, &a), &b), &c), &d) in dst.iter_mut().zip(s0).zip(s1).zip(s2).zip(s3) {
        *y = (*y - (f0 * a + f1 * b)) - (f2 * c + f3 * d);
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
///
/// Four columns at a time where four remain ([`forward_quad`]), else two
/// ([`forward_pair`]): the entries below a block take its columns'
/// updates in one pass, in the order one column at a time gives them, so
/// the result is that of the plain column loop to the bit with a quarter
/// of its traffic on `y`. A column whose `y_j` is zero is skipped, as the
/// plain loop does.
pub(crate) fn forward<T: Scalar>(l: &[T], y: &mut [T], n: usize, ld: usize, start: usize) {
    let mut j = start;
    while j < n {
        let done = if j + 4 <= n {
            forward_quad(l, y, j, n, ld)
        } else {
            forward_pair(l, y, j, n, ld)
        };
        match done {
            Some(k) => j += k,
            None => return,
        }
    }
}

/// `y += (−a)·x`, then `+= (−b)·z`, each term skipped where its factor is
/// zero: what the plain column loop does for two columns, to the bit.
#[inline(always)]
fn pair_terms<T: Scalar>(a: T, x: &[T], b: T, z: &[T], y: &mut [T]) {
    match (a != T::ZERO, b != T::ZERO) {
        (true, true) => axpy2(-a, x, -b, z, y),
        (true, false) => axpy(-a, x, y),
        (false, true) => axpy(-b, z, y),
        (false, false) => {}
    }
}

/// [`forward`]'s columns `j` and `j + 1`: the two unknowns, then the rows
/// below take both updates in one pass. Returns the columns done (`None`:
/// a slice too short, or `j` the last column, which needs no update).
#[inline(always)]
fn forward_pair<T: Scalar>(l: &[T], y: &mut [T], j: usize, n: usize, ld: usize) -> Option<usize> {
    let cj = j * ld;
    let (d, col, (yj, rest)) = (
        *l.get(cj + j)?,
        l.get(cj + j + 1..cj + n)?,
        y.get_mut(j..n)?.split_first_mut()?,
    );
    *yj /= d;
    let a = *yj;
    // Column j + 1: its own entry takes column j's update first.
    let c1 = (j + 1) * ld;
    let ((&below, col_rest), (y1, rest1), d1, col1) = (
        col.split_first()?,
        rest.split_first_mut()?,
        *l.get(c1 + j + 1)?,
        l.get(c1 + j + 2..c1 + n)?,
    );
    if a != T::ZERO {
        *y1 += -a * below;
    }
    *y1 /= d1;
    pair_terms(a, col_rest, *y1, col1, rest1);
    Some(2)
}

/// [`forward`]'s columns `j..j + 4` (`j + 4 ≤ n`): the four unknowns, each
/// after the updates of the ones before it, then the rows below take the
/// four updates in one pass. Each entry takes them in column order, so
/// the values are [`forward_pair`]'s twice over; where a factor is zero
/// the block falls back to its two pairs' passes, which skip it.
#[inline(always)]
fn forward_quad<T: Scalar>(l: &[T], y: &mut [T], j: usize, n: usize, ld: usize) -> Option<usize> {
    let at = |c: usize, r: usize| l.get(c * ld + r).copied();
    let below = |c: usize| l.get(c * ld + j + 4..c * ld + n);
    let (head, tail) = y.get_mut(j..n)?.split_at_mut_checked(4)?;
    let [y0, y1, y2, y3] = head else {
        return None;
    };
    *y0 /= at(j, j)?;
    let a = *y0;
    if a != T::ZERO {
        *y1 += -a * at(j, j + 1)?;
    }
    *y1 /= at(j + 1, j + 1)?;
    let b = *y1;
    // The first pair's updates of the second pair's entries, as
    // `forward_pair`'s pass gives them.
    let mut second = [*y2, *y3];
    pair_terms(
        a,
        &[at(j, j + 2)?, at(j, j + 3)?],
        b,
        &[at(j + 1, j + 2)?, at(j + 1, j + 3)?],
        &mut second,
    );
    let [mut u2, mut u3] = second;
    u2 /= at(j + 2, j + 2)?;
    let c = u2;
    if c != T::ZERO {
        u3 += -c * at(j + 2, j + 3)?;
    }
    u3 /= at(j + 3, j + 3)?;
    let e = u3;
    (*y2, *y3) = (u2, u3);
    let (s0, s1, s2, s3) = (below(j)?, below(j + 1)?, below(j + 2)?, below(j + 3)?);
    if a != T::ZERO && b != T::ZERO && c != T::ZERO && e != T::ZERO {
        let (na, nb, nc, ne) = (-a, -b, -c, -e);
        for ((((yr, &p), &q), &r), &s) in tail.iter_mut().zip(s0).zip(s1).zip(s2).zip(s3) {
            *yr = (((*yr + na * p) + nb * q) + nc * r) + ne * s;
        }
    } else {
        pair_terms(a, s0, b, s1, tail);
        pair_terms(c, s2, e, s3, tail);
    }
    Some(4)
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

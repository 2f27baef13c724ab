//! The horizon's causal maps and the recursions that apply them. A
//! channel's features act on its states through a time-invariant filter
//! along the horizon, so the condensing keeps `H` coefficients per map and
//! applies them by `O(H²)` recursions instead of dense `H × H` products.

use nalgebra::SMatrixViewMut;

use crate::Scalar;

/// A causal `H × H` map: lower-triangular Toeplitz, entry `(r, j)` is
/// `c[r − j]` for `j ≤ r` and zero above the diagonal. The SMPC's maps from
/// a channel's features to its states (and headings) are of this kind — a
/// time-invariant filter along the horizon — so `H` numbers stand for the
/// `H²` of a dense matrix (three of them were 10.8 kB of the `f32`
/// controller).
#[derive(Debug, Clone, Copy)]
pub(super) struct Causal<T, const H: usize> {
    pub(super) c: [T; H],
}

impl<T: Scalar, const H: usize> Causal<T, H> {
    pub(super) const fn zeroed() -> Self {
        Causal { c: [T::ZERO; H] }
    }

    /// Entry `(r, j)`.
    #[inline]
    pub(super) fn at(&self, r: usize, j: usize) -> T {
        if j <= r {
            self.c[r - j]
        } else {
            T::ZERO
        }
    }

    /// `out += alpha · Gᵀ x` (`out` and `x` of length `H`).
    pub(super) fn add_transpose_times(&self, alpha: T, x: &[T], out: &mut [T]) {
        let x = x.get(..H).unwrap_or(x);
        let n = out.len().min(H);
        let (out, _) = out.split_at_mut(n);
        // Row r = j + t of column j holds c[t]: column j's dot is
        // Σ_t c[t] x[j + t] in ascending t, on slices (`skip` and `take`
        // adapters cost the microcontroller a dozen instructions a term).
        // Four columns at a time share each c[t]: each keeps its own sum in
        // the same order, and the three longer ones add their last terms
        // after the shared run, so the values are a plain loop's.
        let mut quads = out.chunks_exact_mut(4);
        let mut j = 0;
        for oq in &mut quads {
            let xs = x.get(j..).unwrap_or_default();
            let (mut d0, mut d1, mut d2, mut d3) = (T::ZERO, T::ZERO, T::ZERO, T::ZERO);
            // The run all four columns share: t < H - j - 3.
            let run = xs.len().saturating_sub(3);
            let cs = self.c.get(..run).unwrap_or_default();
            for (&ct, w) in cs.iter().zip(xs.windows(4)) {
                if let [x0, x1, x2, x3] = *w {
                    d0 += ct * x0;
                    d1 += ct * x1;
                    d2 += ct * x2;
                    d3 += ct * x3;
                }
            }
            // Column j + q has 3 − q terms past the run: t = run.. with x[j + q + t].
            let tail_c = self.c.get(run..).unwrap_or_default();
            let fin = |d: T, q: usize| {
                let mut d = d;
                for (&ct, &xr) in tail_c.iter().zip(xs.get(run + q..).unwrap_or_default()) {
                    d += ct * xr;
                }
                d
            };
            if let [o0, o1, o2, o3] = oq {
                *o0 += alpha * fin(d0, 0);
                *o1 += alpha * fin(d1, 1);
                *o2 += alpha * fin(d2, 2);
                *o3 += alpha * fin(d3, 3);
            }
            j += 4;
        }
        for (k, o) in quads.into_remainder().iter_mut().enumerate() {
            let mut dot = T::ZERO;
            for (&ct, &xr) in self.c.iter().zip(x.get(j + k..).unwrap_or_default()) {
                dot += ct * xr;
            }
            *o += alpha * dot;
        }
    }
}

/// `x ← x·G` for the geometric filter `G[k][j] = α^{k−j} β` (`j ≤ k`),
/// the map from one channel's features to its states: a backward
/// recursion over columns instead of a matrix product.
pub(super) fn right_geometric<T: Scalar, const H: usize>(x: &mut [T], alpha: T, beta: T) {
    // Rows in blocks of ten, each block's ten running sums in registers
    // over all the columns (at `opt-level = "s"` a loop over an array of
    // sums keeps them in memory: two loads and stores an entry more); each
    // entry is its own recursion, so the values are a plain loop's.
    let mut r0 = 0;
    while r0 + 10 <= H {
        let z = T::ZERO;
        let [mut a0, mut a1, mut a2, mut a3, mut a4, mut a5, mut a6, mut a7, mut a8, mut a9] =
            [z; 10];
        for col in x.chunks_exact_mut(H).rev() {
            let block = col
                .get_mut(r0..r0 + 10)
                .and_then(|b| <&mut [T; 10]>::try_from(b).ok());
            if let Some([c0, c1, c2, c3, c4, c5, c6, c7, c8, c9]) = block {
                a0 = a0 * alpha + *c0;
                *c0 = beta * a0;
                a1 = a1 * alpha + *c1;
                *c1 = beta * a1;
                a2 = a2 * alpha + *c2;
                *c2 = beta * a2;
                a3 = a3 * alpha + *c3;
                *c3 = beta * a3;
                a4 = a4 * alpha + *c4;
                *c4 = beta * a4;
                a5 = a5 * alpha + *c5;
                *c5 = beta * a5;
                a6 = a6 * alpha + *c6;
                *c6 = beta * a6;
                a7 = a7 * alpha + *c7;
                *c7 = beta * a7;
                a8 = a8 * alpha + *c8;
                *c8 = beta * a8;
                a9 = a9 * alpha + *c9;
                *c9 = beta * a9;
            }
        }
        r0 += 10;
    }
    // The rows left over, one at a time.
    for r in r0..H {
        let mut a = T::ZERO;
        for col in x.chunks_exact_mut(H).rev() {
            if let Some(c) = col.get_mut(r) {
                a = a * alpha + *c;
                *c = beta * a;
            }
        }
    }
}

/// `x ← x·L` for the strict running sum `L[k][q] = 1` (`q < k`): column `q`
/// becomes the sum of the columns after it.
pub(super) fn right_strict_suffix<T: Scalar, const H: usize>(x: &mut [T]) {
    // Blocks of ten rows with their sums in registers, as in
    // `right_geometric`.
    let mut r0 = 0;
    while r0 + 10 <= H {
        let z = T::ZERO;
        let [mut a0, mut a1, mut a2, mut a3, mut a4, mut a5, mut a6, mut a7, mut a8, mut a9] =
            [z; 10];
        for col in x.chunks_exact_mut(H).rev() {
            let block = col
                .get_mut(r0..r0 + 10)
                .and_then(|b| <&mut [T; 10]>::try_from(b).ok());
            if let Some([c0, c1, c2, c3, c4, c5, c6, c7, c8, c9]) = block {
                let old = [*c0, *c1, *c2, *c3, *c4, *c5, *c6, *c7, *c8, *c9];
                [*c0, *c1, *c2, *c3, *c4, *c5, *c6, *c7, *c8, *c9] =
                    [a0, a1, a2, a3, a4, a5, a6, a7, a8, a9];
                a0 += old[0];
                a1 += old[1];
                a2 += old[2];
                a3 += old[3];
                a4 += old[4];
                a5 += old[5];
                a6 += old[6];
                a7 += old[7];
                a8 += old[8];
                a9 += old[9];
            }
        }
        r0 += 10;
    }
    for r in r0..H {
        let mut a = T::ZERO;
        for col in x.chunks_exact_mut(H).rev() {
            if let Some(c) = col.get_mut(r) {
                let old = *c;
                *c = a;
                a += old;
            }
        }
    }
}

/// `x += w·d dᵀ` for a sparse row `d` given as `(index, value)` pairs;
/// indices outside `x` (the measured state before the horizon) are dropped.
pub(super) fn add_sparse_outer<T: Scalar, const H: usize>(x: &mut [T], w: T, d: &[(usize, T)]) {
    for &(i, di) in d {
        for &(j, dj) in d {
            if i < H && j < H {
                if let Some(e) = x.get_mut(j * H + i) {
                    *e += w * di * dj;
                }
            }
        }
    }
}

/// An `H × H` block (column-major, as the QP's scratch holds it) as a
/// matrix, for indexing and the in-place transpose.
pub(super) fn block<T: Scalar, const H: usize>(x: &mut [T]) -> SMatrixViewMut<'_, T, H, H> {
    SMatrixViewMut::<T, H, H>::from_slice(x)
}

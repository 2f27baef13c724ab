//! The passes' kernels for the Cortex-M4F at `opt-level = "s"`, where no
//! loop is unrolled: a layer's sums kept in registers, the units the ReLU
//! zeroes skipped, each sum in the order nalgebra's `gemv` and `dot` add
//! its terms, so that the values are theirs to the bit.

use crate::Scalar;
use nalgebra::SVector;

/// `acc + W x` for the columns `cols` of `W` (`acc` the bias, or the sums
/// of the columns before): every output's sum in `gemv`'s order (bias,
/// then column 0, 1, …) so that the values are those of a plain loop; with `relu_input`
/// the input is the previous layer's pre-activation and the sums are those
/// of `W relu(x) + b`, the columns of the units that the ReLU zeroes
/// skipped: their terms are `w · 0`, which leave every sum unchanged (up
/// to the sign of a sum that is exactly zero), and in a trained network
/// about half the units are off. ReLU is "not positive → 0" rather than
/// `max`, so that NaN propagates: a NaN unit is not skipped.
/// These layers are where the SMPC's command-aware bounds spend their
/// time (two forward passes per stage, channel and re-linearisation).
#[inline(always)]
pub(super) fn affine<T: Scalar, const O: usize>(
    mut acc: [T; O],
    cols: &[[T; O]],
    x: &[T],
    relu_input: bool,
) -> [T; O] {
    if let Ok(wide) = <&mut [T; WIDE]>::try_from(acc.as_mut_slice()) {
        // The paper's width, with every sum a local that stays in a
        // register: see [`WIDE`].
        let [mut a0, mut a1, mut a2, mut a3, mut a4, mut a5, mut a6, mut a7, mut a8, mut a9, mut a10, mut a11, mut a12, mut a13, mut a14, mut a15, mut a16, mut a17, mut a18, mut a19] =
            *wide;
        // Walked as slices: at `opt-level = "s"` a zipped or indexed loop
        // re-derives its end every column (six instructions).
        let (mut xs, mut cs): (&[T], &[[T; O]]) = (x, cols);
        while let ([xj, x_rest @ ..], [col, c_rest @ ..]) = (xs, cs) {
            (xs, cs) = (x_rest, c_rest);
            let xj = *xj;
            if relu_input && xj <= T::ZERO {
                continue;
            }
            if let Ok(
                &[w0, w1, w2, w3, w4, w5, w6, w7, w8, w9, w10, w11, w12, w13, w14, w15, w16, w17, w18, w19],
            ) = <&[T; WIDE]>::try_from(col.as_slice())
            {
                a0 += w0 * xj;
                a1 += w1 * xj;
                a2 += w2 * xj;
                a3 += w3 * xj;
                a4 += w4 * xj;
                a5 += w5 * xj;
                a6 += w6 * xj;
                a7 += w7 * xj;
                a8 += w8 * xj;
                a9 += w9 * xj;
                a10 += w10 * xj;
                a11 += w11 * xj;
                a12 += w12 * xj;
                a13 += w13 * xj;
                a14 += w14 * xj;
                a15 += w15 * xj;
                a16 += w16 * xj;
                a17 += w17 * xj;
                a18 += w18 * xj;
                a19 += w19 * xj;
            }
        }
        *wide = [
            a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16, a17, a18,
            a19,
        ];
        return acc;
    }
    for (col, &xj) in cols.iter().zip(x) {
        if relu_input && xj <= T::ZERO {
            continue;
        }
        for (a, &wij) in acc.iter_mut().zip(col) {
            *a += wij * xj;
        }
    }
    acc
}

/// The width whose layers [`affine`] sums with every sum in a register
/// (the paper's networks): the Cortex-M4F's 32 single-precision registers
/// hold its 20 sums, the input and the weights in flight, so each weight
/// is loaded once and each sum stored once. At `opt-level = "s"` the
/// compiler does not unroll the plain loop that does this for other
/// widths, and keeps those sums in memory.
const WIDE: usize = 20;

/// `w · relu(a)` summed as nalgebra's `dot` sums it (eight partial sums
/// over the first multiple of eight, combined pairwise, then the rest in
/// order), so the value is the same to the bit, with the terms of the
/// units the ReLU zeroes skipped as in [`affine`]. Vectors of two to four
/// take nalgebra's own special cases.
#[inline(always)]
pub(super) fn dot_relu<T: Scalar, const N: usize>(w: &SVector<T, N>, a: &[T; N]) -> T {
    if (2..=4).contains(&N) {
        return w.dot(&SVector::from(relu(*a)));
    }
    let term = |s: T, wi: T, ai: T| if ai <= T::ZERO { s } else { s + wi * ai };
    let w = &w.data.0[0];
    let mut s = [T::ZERO; 8];
    let mut ws = w.chunks_exact(8);
    let mut chunks = ws.by_ref().zip(a.chunks_exact(8));
    for (wc, ac) in &mut chunks {
        if let (&[w0, w1, w2, w3, w4, w5, w6, w7], &[a0, a1, a2, a3, a4, a5, a6, a7]) = (wc, ac) {
            s = [
                term(s[0], w0, a0),
                term(s[1], w1, a1),
                term(s[2], w2, a2),
                term(s[3], w3, a3),
                term(s[4], w4, a4),
                term(s[5], w5, a5),
                term(s[6], w6, a6),
                term(s[7], w7, a7),
            ];
        }
    }
    let mut res = T::ZERO;
    res += s[0] + s[4];
    res += s[1] + s[5];
    res += s[2] + s[6];
    res += s[3] + s[7];
    let done = N / 8 * 8;
    for (&wi, &ai) in ws.remainder().iter().zip(a.iter().skip(done)) {
        res = term(res, wi, ai);
    }
    res
}

/// `Σ |a_i| b_i`.
pub(super) fn abs_dot<T: Scalar, const N: usize>(a: &[T; N], b: &[T; N]) -> T {
    a.iter()
        .zip(b)
        .fold(T::ZERO, |s, (&ai, &bi)| s + ai.abs() * bi)
}

/// ReLU as "negative → 0" rather than `max`, so that NaN propagates.
#[inline(always)]
fn relu<T: Scalar, const N: usize>(mut a: [T; N]) -> [T; N] {
    for ai in &mut a {
        if *ai < T::ZERO {
            *ai = T::ZERO;
        }
    }
    a
}

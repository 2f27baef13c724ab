//! The fixed-size multilayer perceptron behind the forward and inverse
//! input-feature models (paper Sec. III-A1/A2, eq. 9 and 20–23).
//!
//! The paper parametrises every model `f_v`, `f_ω`, `f_v⁻¹`, `f_ω⁻¹` as a fully
//! connected network with three hidden layers of 20 ReLU units and one linear
//! output: [`FeatureMlp`], 941 parameters each (3764 for the four).
//!
//! [`Mlp<T, IN, WIDTH, INNER>`](Mlp) is that network with its sizes as const
//! generics: `IN` inputs, a first layer `IN → WIDTH` (ReLU), `INNER` layers
//! `WIDTH → WIDTH` (ReLU) and a linear output layer `WIDTH → 1`, so it has
//! `INNER + 1` hidden layers. Input standardisation and output
//! de-standardisation ([`Standardisation`]) are part of the model:
//!
//! ```text
//! forward(x) = out_mean + out_std · net((x − in_mean) / in_std)
//! ```
//!
//! so a model trained on standardised data is used on raw SI values.
//!
//! It is written by hand rather than taken from an ML crate because it must be
//! fixed-size, allocation-free and `no_std`, and run on a Cortex-M4F (in `f32`)
//! as well as on the host (in `f64`): the weights live inline in the struct
//! (a `static` on the MCU), a forward pass needs two `WIDTH`-vectors of stack
//! and the gradient pass additionally one `bool` per hidden unit.
//!
//! # Parameter order
//!
//! [`Mlp::from_params`], [`Mlp::load_params`] and [`Mlp::write_params`] use one
//! flat slice of [`Mlp::PARAMS`] values, the order in which PyTorch's
//! `torch.cat([p.flatten() for p in model.parameters()])` lists an
//! `nn.Sequential` of `nn.Linear` layers: layer by layer from the input,
//! and for each layer first its weight matrix **row-major `[out][in]`**
//! (`nn.Linear.weight`, element `(o, i)` at offset `o · in + i`), then its bias
//! (`out` values):
//!
//! | block | shape | count |
//! | --- | --- | --- |
//! | first layer weight | `[WIDTH][IN]` | `WIDTH · IN` |
//! | first layer bias | `[WIDTH]` | `WIDTH` |
//! | inner layer `k` weight, `k = 0..INNER` | `[WIDTH][WIDTH]` | `WIDTH²` |
//! | inner layer `k` bias | `[WIDTH]` | `WIDTH` |
//! | output weight | `[1][WIDTH]` | `WIDTH` |
//! | output bias | `[1]` | `1` |
//!
//! The standardisation is not part of the slice; it is given separately.
//!
//! # Gradient
//!
//! [`Mlp::forward_with_gradient`] returns the analytic Jacobian of the output
//! with respect to the raw (unstandardised) inputs, by a reverse pass through
//! the ReLU masks of the forward pass. At a pre-activation of exactly zero the
//! ReLU is taken to have derivative **0** (the unit counts as inactive), the
//! usual convention of PyTorch and the choice that keeps the mask equal to
//! "output > 0".
//!
//! # Panics and non-finite values
//!
//! Nothing here panics. Construction rejects non-finite parameters and invalid
//! standardisation, so a constructed model only holds finite values.
//!
//! # Inputs outside the training range
//!
//! The forward pass neither checks nor clamps its input; the policy is what
//! the arithmetic gives, and it is this (`tests/tests/properties/robustness.rs` holds
//! the network to it in `f64` and `f32`):
//!
//! * **Finite inputs far from the training data** are extrapolated
//!   linearly. The network is piecewise affine; beyond the last ReLU
//!   crossing along a ray it is one affine piece, so the output grows at
//!   most linearly with the input and its gradient is that piece's slope.
//!   Nothing saturates: keeping the inputs where the model is trusted is
//!   the caller's part (with its default command-aware feature bounds the
//!   controller plans only features the command limits reach, and
//!   [`crate::input_feature::LearnedFeature`] inverts only within the
//!   limits). In `f32`, inputs up to `1e30` give finite
//!   outputs with the paper's network sizes and weights of order one.
//! * **Tiny inputs** (down to subnormals) are the origin up to rounding.
//! * **A finite input large enough to overflow a layer** (near `T::MAX`,
//!   after standardisation and the weights' sums) gives an unspecified
//!   non-finite or finite output: `±∞`, or NaN where `+∞` and `−∞` meet in
//!   a sum. It is never a panic.
//! * **NaN in any input gives NaN** (the value and the gradient pass's
//!   value): the ReLU is "negative → 0", not `max`, so NaN propagates, and
//!   `0 · NaN` is NaN.
//! * **An infinite input** gives an unspecified output (finite where the
//!   ReLUs cut every infinite pre-activation off, otherwise `±∞` or NaN).
//!
//! Callers that take untrusted inputs check them first and check the
//! output's finiteness (as [`crate::input_feature::LearnedFeature`] does: a
//! non-finite feature fails the inversion to the safe command).
//!
//! # Example
//!
//! ```
//! use infeat::mlp::{FeatureMlp, Standardisation};
//!
//! // A network whose every parameter is 0.01, on standardised inputs.
//! let params = [0.01f64; FeatureMlp::<f64>::PARAMS];
//! assert_eq!(params.len(), 941);
//! let scaling = Standardisation::new([0.0, 0.0, 0.5], [1.0, 1.0, 0.5], 0.0, 2.0)?;
//! let net = FeatureMlp::from_params(&params, scaling)?;
//!
//! let (y, dy_dx) = net.forward_with_gradient(&[1.0, 0.1, 0.8]);
//! assert_eq!(y, net.forward(&[1.0, 0.1, 0.8]));
//! assert!(dy_dx[2] > 0.0);
//!
//! // The same model on the microcontroller's scalar.
//! let device = net.cast::<f32>()?;
//! assert!((device.forward(&[1.0, 0.1, 0.8]) as f64 - y).abs() < 1e-5);
//! # Ok::<(), infeat::mlp::MlpError>(())
//! ```

mod kernels;

use self::kernels::{abs_dot, affine, dot_relu};
use crate::scalar::zeros;
use crate::Scalar;
use core::fmt;
use nalgebra::{SMatrix, SVector};

/// The paper's network: 3 inputs → 3 × 20 ReLU → 1 output, 941 parameters.
pub type FeatureMlp<T> = Mlp<T, 3, 20, 2>;

/// Why a model could not be built, loaded or written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MlpError {
    /// The parameter slice does not hold exactly [`Mlp::PARAMS`] values.
    WrongLength {
        /// [`Mlp::PARAMS`] of the model.
        expected: usize,
        /// Length of the slice given.
        got: usize,
    },
    /// The parameter at this offset (in the documented order) is NaN or
    /// infinite (for [`Mlp::cast`]: not representable in the target type).
    NonFinite {
        /// Offset into the flat parameter order.
        index: usize,
    },
    /// A mean or standard deviation is non-finite, or a standard deviation
    /// is not positive.
    InvalidStandardisation,
}

impl fmt::Display for MlpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MlpError::WrongLength { expected, got } => {
                write!(f, "expected {expected} MLP parameters, got {got}")
            }
            MlpError::NonFinite { index } => write!(f, "MLP parameter {index} is not finite"),
            MlpError::InvalidStandardisation => write!(
                f,
                "MLP standardisation must be finite with positive standard deviations"
            ),
        }
    }
}

impl core::error::Error for MlpError {}

/// Per-input standardisation and output de-standardisation baked into an
/// [`Mlp`]: the network sees `(x − in_mean) / in_std` and its raw output `y`
/// becomes `out_mean + out_std · y`.
///
/// Always valid: every value finite and every standard deviation `> 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Standardisation<T, const IN: usize> {
    in_mean: [T; IN],
    in_std: [T; IN],
    out_mean: T,
    out_std: T,
}

impl<T: Scalar, const IN: usize> Standardisation<T, IN> {
    /// Checked constructor: [`MlpError::InvalidStandardisation`] unless every
    /// value is finite and every standard deviation is positive.
    pub fn new(
        in_mean: [T; IN],
        in_std: [T; IN],
        out_mean: T,
        out_std: T,
    ) -> Result<Self, MlpError> {
        let means_ok = in_mean.iter().all(|m| m.finite()) && out_mean.finite();
        let stds_ok = in_std
            .iter()
            .chain(core::iter::once(&out_std))
            .all(|&s| s.finite() && s > T::ZERO);
        if means_ok && stds_ok {
            Ok(Self {
                in_mean,
                in_std,
                out_mean,
                out_std,
            })
        } else {
            Err(MlpError::InvalidStandardisation)
        }
    }

    /// No scaling: zero means, unit standard deviations.
    pub const fn identity() -> Self {
        Self {
            in_mean: [T::ZERO; IN],
            in_std: [T::ONE; IN],
            out_mean: T::ZERO,
            out_std: T::ONE,
        }
    }

    /// All zero bits, not a valid standardisation: a blank that a `static`
    /// keeps in `.bss` until a model file overwrites it.
    pub(crate) const fn zeroed() -> Self {
        Self {
            in_mean: [T::ZERO; IN],
            in_std: [T::ZERO; IN],
            out_mean: T::ZERO,
            out_std: T::ZERO,
        }
    }

    /// Per-input means.
    #[inline]
    pub fn in_mean(&self) -> &[T; IN] {
        &self.in_mean
    }

    /// Per-input standard deviations (all `> 0`).
    #[inline]
    pub fn in_std(&self) -> &[T; IN] {
        &self.in_std
    }

    /// Output mean.
    #[inline]
    pub fn out_mean(&self) -> T {
        self.out_mean
    }

    /// Output standard deviation (`> 0`).
    #[inline]
    pub fn out_std(&self) -> T {
        self.out_std
    }

    /// The same scaling in another scalar type; fails when a value does not
    /// survive the conversion (overflow to infinity, a standard deviation
    /// that underflows to zero).
    pub fn cast<U: Scalar>(&self) -> Result<Standardisation<U, IN>, MlpError> {
        let conv = |x: T| U::of(x.to_f64());
        Standardisation::new(
            self.in_mean.map(conv),
            self.in_std.map(conv),
            conv(self.out_mean),
            conv(self.out_std),
        )
    }

    #[inline]
    fn standardise(&self, x: &[T; IN]) -> SVector<T, IN> {
        SVector::from_fn(
            |i, _| match (x.get(i), self.in_mean.get(i), self.in_std.get(i)) {
                (Some(&xi), Some(&m), Some(&s)) => (xi - m) / s,
                // Unreachable: `from_fn` only yields `i < IN`.
                _ => T::ZERO,
            },
        )
    }
}

/// A fixed-size MLP: `IN` inputs → `IN→WIDTH` ReLU → `INNER` × (`WIDTH→WIDTH`
/// ReLU) → linear `WIDTH→1`, with standardisation baked in. See the
/// [module docs](self) for the parameter order and the gradient convention.
///
/// Holds only finite parameters and a valid [`Standardisation`].
// `repr(C)`: the layers in the order a pass reads them, so that the first
// layer's weights lie within a load's reach (1 KiB on Thumb-2) of the
// model's address and need no address arithmetic of their own.
#[derive(Debug, Clone, PartialEq)]
#[repr(C)]
pub struct Mlp<T: Scalar, const IN: usize, const WIDTH: usize, const INNER: usize> {
    w_first: SMatrix<T, WIDTH, IN>,
    b_first: SVector<T, WIDTH>,
    w_inner: [SMatrix<T, WIDTH, WIDTH>; INNER],
    b_inner: [SVector<T, WIDTH>; INNER],
    /// The output layer's single weight row, stored as a column.
    w_out: SVector<T, WIDTH>,
    b_out: T,
    scaling: Standardisation<T, IN>,
}

impl<T: Scalar, const IN: usize, const WIDTH: usize, const INNER: usize> Mlp<T, IN, WIDTH, INNER> {
    /// Number of parameters (weights and biases, not the standardisation).
    pub const PARAMS: usize = WIDTH * IN + WIDTH + INNER * (WIDTH * WIDTH + WIDTH) + WIDTH + 1;

    /// All parameters zero, with `scaling`.
    pub(crate) const fn zeroed(scaling: Standardisation<T, IN>) -> Self {
        Self {
            w_first: zeros(),
            b_first: zeros(),
            w_inner: [zeros(); INNER],
            b_inner: [zeros(); INNER],
            w_out: zeros(),
            b_out: T::ZERO,
            scaling,
        }
    }

    /// Builds a model from [`Self::PARAMS`] values in the documented order.
    ///
    /// Errors: [`MlpError::WrongLength`] for a slice of another length,
    /// [`MlpError::NonFinite`] for the first NaN or infinite value.
    pub fn from_params(params: &[T], scaling: Standardisation<T, IN>) -> Result<Self, MlpError> {
        let mut model = Self::zeroed(scaling);
        model.load_params(params)?;
        Ok(model)
    }

    /// Replaces the parameters in place (e.g. of a model in a `static`,
    /// without a second copy on the stack), keeping the standardisation.
    /// On error the model is unchanged.
    pub fn load_params(&mut self, params: &[T]) -> Result<(), MlpError> {
        check_params(params, Self::PARAMS)?;
        let mut values = params.iter();
        self.visit_mut(|slot| {
            if let Some(&p) = values.next() {
                *slot = p;
            }
        });
        Ok(())
    }

    /// Replaces the parameters in place with `next()`'s values in the
    /// documented order, unchecked: for a reader that has checked them
    /// (a model file's second pass), so that no parameter array passes
    /// through the stack.
    pub(crate) fn load_each(&mut self, mut next: impl FnMut() -> T) {
        self.visit_mut(|slot| *slot = next());
    }

    /// Writes the parameters in the documented order (the inverse of
    /// [`Self::from_params`]); [`MlpError::WrongLength`] unless `out` holds
    /// exactly [`Self::PARAMS`] values, leaving `out` untouched.
    pub fn write_params(&self, out: &mut [T]) -> Result<(), MlpError> {
        if out.len() != Self::PARAMS {
            return Err(MlpError::WrongLength {
                expected: Self::PARAMS,
                got: out.len(),
            });
        }
        let mut slots = out.iter_mut();
        self.visit(|p| {
            if let Some(slot) = slots.next() {
                *slot = p;
            }
        });
        Ok(())
    }

    /// The input/output standardisation.
    #[inline]
    pub fn scaling(&self) -> &Standardisation<T, IN> {
        &self.scaling
    }

    /// Replaces the standardisation (validated by its constructor).
    #[inline]
    pub fn set_scaling(&mut self, scaling: Standardisation<T, IN>) {
        self.scaling = scaling;
    }

    /// The same model in another scalar type (typically an `f64`-trained
    /// model for an `f32` device), each value rounded to nearest. Fails with
    /// [`MlpError::NonFinite`] or [`MlpError::InvalidStandardisation`] when a
    /// value overflows (or a standard deviation underflows) in `U`.
    pub fn cast<U: Scalar>(&self) -> Result<Mlp<U, IN, WIDTH, INNER>, MlpError> {
        let conv = |x: T| U::of(x.to_f64());
        let model = Mlp {
            w_first: self.w_first.map(conv),
            b_first: self.b_first.map(conv),
            w_inner: self.w_inner.each_ref().map(|w| w.map(conv)),
            b_inner: self.b_inner.each_ref().map(|b| b.map(conv)),
            w_out: self.w_out.map(conv),
            b_out: conv(self.b_out),
            scaling: self.scaling.cast()?,
        };
        let mut index = 0usize;
        let mut first_bad = None;
        model.visit(|p| {
            if first_bad.is_none() && !p.finite() {
                first_bad = Some(index);
            }
            index += 1;
        });
        match first_bad {
            Some(index) => Err(MlpError::NonFinite { index }),
            None => Ok(model),
        }
    }

    /// A Lipschitz constant of the output in each raw input: for inputs
    /// `x`, `x'` that differ only in input `k`, `|f(x') − f(x)| ≤ L_k ·
    /// |x'_k − x_k|`, and in general `|f(x') − f(x)| ≤ Σ_k L_k |x'_k − x_k|`.
    /// The product of the layers' absolute weights (each ReLU passes at most
    /// its input's change), so it holds everywhere and is loose where few
    /// units are on. Rounded as computed: a caller that certifies with it
    /// keeps a margin.
    pub fn input_lipschitz(&self) -> [T; IN] {
        let mut r = self.w_out.data.0[0].map(|w| w.abs());
        for w in self.w_inner.iter().rev() {
            r = w.data.0.each_ref().map(|col| abs_dot(col, &r));
        }
        let out_std = self.scaling.out_std;
        let mut l = self.w_first.data.0.each_ref().map(|col| abs_dot(col, &r));
        for (lk, &s) in l.iter_mut().zip(self.scaling.in_std.iter()) {
            *lk = out_std * *lk / s;
        }
        l
    }

    /// The model's output at the raw input `x`.
    #[inline]
    pub fn forward(&self, x: &[T; IN]) -> T {
        self.pass(x, |_, _| {})
    }

    /// The output and its gradient with respect to the raw inputs `x`
    /// (reverse pass through the ReLU masks; derivative 0 at a
    /// pre-activation of exactly 0). The value is bit-identical to
    /// [`Self::forward`].
    pub fn forward_with_gradient(&self, x: &[T; IN]) -> (T, [T; IN]) {
        let mut mask_first = [false; WIDTH];
        let mut mask_inner = [[false; WIDTH]; INNER];
        let y = self.pass(x, |layer, h| {
            let mask = match layer.checked_sub(1) {
                None => Some(&mut mask_first),
                Some(k) => mask_inner.get_mut(k),
            };
            if let Some(mask) = mask {
                for (m, &ai) in mask.iter_mut().zip(h.iter()) {
                    *m = ai > T::ZERO;
                }
            }
        });

        // Adjoint of the last hidden layer's output, pulled back layer by layer.
        let mut adj = self.w_out;
        let mut tmp = SVector::<T, WIDTH>::zeros();
        for (w, mask) in self.w_inner.iter().zip(mask_inner.iter()).rev() {
            apply_mask(&mut adj, mask);
            tmp.gemv_tr(T::ONE, w, &adj, T::ZERO);
            core::mem::swap(&mut adj, &mut tmp);
        }
        apply_mask(&mut adj, &mask_first);
        let mut adj_z = SVector::<T, IN>::zeros();
        adj_z.gemv_tr(T::ONE, &self.w_first, &adj, T::ZERO);

        let out_std = self.scaling.out_std;
        let mut grad = [T::ZERO; IN];
        for ((g, &a), &s) in grad
            .iter_mut()
            .zip(adj_z.iter())
            .zip(self.scaling.in_std.iter())
        {
            *g = out_std * a / s;
        }
        (y, grad)
    }

    /// The outputs at `x` with its last input replaced by each of `last`,
    /// each bit-identical to [`Self::forward`] there, for about the cost of
    /// 1.9 passes: the other inputs' standardisation and first-layer terms
    /// are shared (a feature's values at both ends of a command interval).
    pub fn forward_pair(&self, x: &[T; IN], last: [T; 2]) -> [T; 2] {
        let z = self.scaling.standardise(x);
        let split = (self.w_first.data.0.split_last())
            .zip(z.as_slice().split_last())
            .zip(self.scaling.in_mean.last().zip(self.scaling.in_std.last()));
        let Some((((last_col, cols), (_, zs)), (&m, &s))) = split else {
            // No inputs: the output does not depend on them.
            return last.map(|_| self.forward(x));
        };
        let shared = affine(self.b_first.data.0[0], cols, zs, false);
        last.map(|u| {
            let a = affine(
                shared,
                core::slice::from_ref(last_col),
                &[(u - m) / s],
                false,
            );
            self.finish(a, |_, _| {})
        })
    }

    /// The forward pass; `on_layer(k, a)` sees the pre-activation of
    /// hidden layer `k` (0 = first). Shared by all passes so they compute
    /// the same value bit for bit.
    #[inline(always)]
    fn pass(&self, x: &[T; IN], on_layer: impl FnMut(usize, &[T; WIDTH])) -> T {
        let z = self.scaling.standardise(x);
        let a = affine(
            self.b_first.data.0[0],
            &self.w_first.data.0,
            z.as_slice(),
            false,
        );
        self.finish(a, on_layer)
    }

    /// The pass on from the first layer's pre-activations `a`.
    #[inline(always)]
    fn finish(&self, mut a: [T; WIDTH], mut on_layer: impl FnMut(usize, &[T; WIDTH])) -> T {
        on_layer(0, &a);
        for (k, (w, b)) in self.w_inner.iter().zip(self.b_inner.iter()).enumerate() {
            a = affine(b.data.0[0], &w.data.0, &a, true);
            on_layer(k + 1, &a);
        }
        let y = dot_relu(&self.w_out, &a) + self.b_out;
        self.scaling.out_mean + self.scaling.out_std * y
    }

    /// Calls `f` on every parameter in the documented order.
    fn visit(&self, mut f: impl FnMut(T)) {
        visit_layer(&self.w_first, &self.b_first, &mut f);
        for (w, b) in self.w_inner.iter().zip(self.b_inner.iter()) {
            visit_layer(w, b, &mut f);
        }
        self.w_out.iter().for_each(|&p| f(p));
        f(self.b_out);
    }

    /// Calls `f` on every parameter slot in the documented order.
    fn visit_mut(&mut self, mut f: impl FnMut(&mut T)) {
        visit_layer_mut(&mut self.w_first, &mut self.b_first, &mut f);
        for (w, b) in self.w_inner.iter_mut().zip(self.b_inner.iter_mut()) {
            visit_layer_mut(w, b, &mut f);
        }
        self.w_out.iter_mut().for_each(&mut f);
        f(&mut self.b_out);
    }
}

fn check_params<T: Scalar>(params: &[T], expected: usize) -> Result<(), MlpError> {
    if params.len() != expected {
        return Err(MlpError::WrongLength {
            expected,
            got: params.len(),
        });
    }
    match params.iter().position(|p| !p.finite()) {
        Some(index) => Err(MlpError::NonFinite { index }),
        None => Ok(()),
    }
}

/// Row-major weights (PyTorch order; nalgebra stores column-major), then bias.
fn visit_layer<T: Scalar, const O: usize, const I: usize>(
    w: &SMatrix<T, O, I>,
    b: &SVector<T, O>,
    f: &mut impl FnMut(T),
) {
    for row in w.row_iter() {
        row.iter().for_each(|&p| f(p));
    }
    b.iter().for_each(|&p| f(p));
}

fn visit_layer_mut<T: Scalar, const O: usize, const I: usize>(
    w: &mut SMatrix<T, O, I>,
    b: &mut SVector<T, O>,
    f: &mut impl FnMut(&mut T),
) {
    for mut row in w.row_iter_mut() {
        row.iter_mut().for_each(&mut *f);
    }
    b.iter_mut().for_each(f);
}

#[inline(always)]
fn apply_mask<T: Scalar, const N: usize>(adj: &mut SVector<T, N>, mask: &[bool; N]) {
    for (a, &active) in adj.iter_mut().zip(mask.iter()) {
        if !active {
            *a = T::ZERO;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::XorShift;

    #[test]
    fn feature_mlp_has_the_papers_parameter_count() {
        assert_eq!(FeatureMlp::<f64>::PARAMS, 941);
        assert_eq!(Mlp::<f32, 1, 1, 0>::PARAMS, 4);
    }

    /// The pair shares the first layer's terms of the inputs before the
    /// last, and gives each output to the bit as a pass of its own does
    /// (random networks in both scalars, inputs with half the units off).
    #[test]
    fn a_pair_is_two_passes_to_the_bit() {
        let mut rng = XorShift::new(0x2545_f491_4f6c_dd1du64);
        let mut next = move || rng.signed_unit();
        for _ in 0..20 {
            let params: [f64; 941] = core::array::from_fn(|_| next());
            let scaling =
                Standardisation::new([0.1, -0.2, 0.3], [1.5, 0.7, 2.0], 0.4, 1.3).expect("valid");
            let net = FeatureMlp::from_params(&params, scaling).expect("finite");
            let device = net.cast::<f32>().expect("fits");
            for _ in 0..20 {
                let x = [next() * 2.0, next(), next() * 3.0];
                let last = [next() * 3.0, next() * 3.0];
                let pair = net.forward_pair(&x, last);
                for (k, &u) in last.iter().enumerate() {
                    let one = net.forward(&[x[0], x[1], u]);
                    assert_eq!(pair[k].to_bits(), one.to_bits());
                }
                let xf = x.map(|v| v as f32);
                let lf = last.map(|v| v as f32);
                let pair = device.forward_pair(&xf, lf);
                for (k, &u) in lf.iter().enumerate() {
                    let one = device.forward(&[xf[0], xf[1], u]);
                    assert_eq!(pair[k].to_bits(), one.to_bits());
                }
            }
        }
    }

    /// The pass as nalgebra writes it: `gemv` layers, a ReLU pass, `dot`.
    fn reference<T: Scalar>(net: &FeatureMlp<T>, x: &[T; 3]) -> T {
        let relu = |v: SVector<T, 20>| v.map(|a| if a < T::ZERO { T::ZERO } else { a });
        let z = net.scaling.standardise(x);
        let mut h = net.b_first;
        h.gemv(T::ONE, &net.w_first, &z, T::ONE);
        let mut h = relu(h);
        for (w, b) in net.w_inner.iter().zip(&net.b_inner) {
            let mut next = *b;
            next.gemv(T::ONE, w, &h, T::ONE);
            h = relu(next);
        }
        let y = net.w_out.dot(&h) + net.b_out;
        net.scaling.out_mean + net.scaling.out_std * y
    }

    /// Skipping the units the ReLU zeroes and keeping the sums in
    /// registers change no value (`==`: up to the sign of a zero).
    #[test]
    fn a_pass_is_nalgebras_pass() {
        let mut rng = XorShift::new(0x9e37_79b9_7f4a_7c15u64);
        let mut next = move || rng.signed_unit();
        for _ in 0..20 {
            let params: [f64; 941] = core::array::from_fn(|_| next());
            let net =
                FeatureMlp::from_params(&params, Standardisation::identity()).expect("finite");
            let device = net.cast::<f32>().expect("fits");
            for _ in 0..50 {
                let x = [next() * 2.0, next(), next() * 3.0];
                assert_eq!(net.forward(&x), reference(&net, &x));
                let xf = x.map(|v| v as f32);
                assert_eq!(device.forward(&xf), reference(&device, &xf));
            }
        }
    }

    #[test]
    fn single_unit_network_matches_hand_computation() {
        // y = 3 · relu(2 x − 1) + 0.5
        let net =
            Mlp::<f64, 1, 1, 0>::from_params(&[2.0, -1.0, 3.0, 0.5], Standardisation::identity())
                .expect("valid params");
        assert_eq!(net.forward(&[1.0]), 3.5);
        assert_eq!(net.forward(&[0.0]), 0.5);
        assert_eq!(net.forward_with_gradient(&[1.0]), (3.5, [6.0]));
        // Exactly at the kink the unit counts as inactive.
        assert_eq!(net.forward_with_gradient(&[0.5]), (0.5, [0.0]));
    }
}

//! The scalar type the core computes in, and the one place its transcendental
//! functions come from.
//!
//! Everything in the core is generic over [`Scalar`], implemented for `f32`
//! (the microcontroller build: a Cortex-M4F has a single-precision FPU and
//! emulates `f64` in software) and `f64` (the host).
//!
//! Why a trait of our own on top of nalgebra's `RealField`: when `std` is
//! linked, `f32::sin` and friends resolve to the platform's libm, whereas a
//! `no_std` build uses the `libm` crate. The two can differ in the last bits,
//! so host tests would quietly check other numbers than the device computes.
//! The free functions in this module always call the `libm` crate, on every
//! target, and the rest of the core calls only them. Square roots and
//! absolute values are exact in IEEE 754 and come from wherever is handy.

use core::fmt::{Debug, Display};
use nalgebra::RealField;

/// A real scalar the core computes in: `f32` or `f64`.
///
/// Use the free functions of [`crate::scalar`] ([`sqrt`], [`exp`], [`ln`], ...)
/// for transcendental math, never the inherent `f32`/`f64` methods.
pub trait Scalar:
    RealField + Copy + Default + Debug + Display + PartialOrd + Send + Sync + 'static
{
    /// Machine epsilon of the type.
    const EPSILON: Self;
    /// Largest finite value of the type.
    const MAX: Self;
    /// Most negative finite value of the type (`-MAX`).
    const MIN: Self;
    /// `0`
    const ZERO: Self;
    /// `1`
    const ONE: Self;

    /// Converts from `f64`, rounding to the nearest representable value.
    fn of(x: f64) -> Self;
    /// Converts to `f64` (exact for both implementations).
    fn to_f64(self) -> f64;
    /// `true` unless the value is NaN or infinite.
    fn finite(self) -> bool;

    #[doc(hidden)]
    fn libm_sqrt(self) -> Self;
    #[doc(hidden)]
    fn libm_exp(self) -> Self;
    #[doc(hidden)]
    fn libm_ln(self) -> Self;
    #[doc(hidden)]
    fn libm_ln_1p(self) -> Self;
    #[doc(hidden)]
    fn libm_sin(self) -> Self;
    #[doc(hidden)]
    fn libm_cos(self) -> Self;
    #[doc(hidden)]
    fn libm_atan2(self, x: Self) -> Self;
    #[doc(hidden)]
    fn libm_lgamma(self) -> Self;
    #[doc(hidden)]
    fn libm_powf(self, e: Self) -> Self;
}

macro_rules! impl_scalar {
    ($t:ty, $sqrt:ident, $exp:ident, $ln:ident, $ln1p:ident, $sin:path, $cos:path, $atan2:ident, $lgamma:ident, $pow:ident) => {
        impl Scalar for $t {
            const EPSILON: Self = <$t>::EPSILON;
            const MAX: Self = <$t>::MAX;
            const MIN: Self = <$t>::MIN;
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline]
            fn of(x: f64) -> Self {
                x as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn finite(self) -> bool {
                self.is_finite()
            }
            #[inline]
            fn libm_sqrt(self) -> Self {
                libm::$sqrt(self)
            }
            #[inline]
            fn libm_exp(self) -> Self {
                libm::$exp(self)
            }
            #[inline]
            fn libm_ln(self) -> Self {
                libm::$ln(self)
            }
            #[inline]
            fn libm_ln_1p(self) -> Self {
                libm::$ln1p(self)
            }
            #[inline]
            fn libm_sin(self) -> Self {
                $sin(self)
            }
            #[inline]
            fn libm_cos(self) -> Self {
                $cos(self)
            }
            #[inline]
            fn libm_atan2(self, x: Self) -> Self {
                libm::$atan2(self, x)
            }
            #[inline]
            fn libm_lgamma(self) -> Self {
                libm::$lgamma(self)
            }
            #[inline]
            fn libm_powf(self, e: Self) -> Self {
                libm::$pow(self, e)
            }
        }
    };
}

impl_scalar!(
    f32,
    sqrtf,
    expf,
    logf,
    log1pf,
    trig_f32::sin,
    trig_f32::cos,
    atan2f,
    lgammaf,
    powf
);

/// `libm`'s `sinf` and `cosf` evaluate their polynomials in `f64`, which a
/// Cortex-M4F (single-precision FPU) runs in software: a quarter of the
/// firmware's step. These are Cephes' single-precision kernels (range
/// reduction by π/4 in three parts, degree-7 sine and degree-8 cosine
/// polynomials), all in `f32`, within 2 ulp of the true value; beyond
/// `|x| = 8192` the reduction loses digits, and `libm` takes over.
mod trig_f32 {
    const FOUR_OVER_PI: f32 = 1.273_239_5;
    const DP1: f32 = 0.785_156_25;
    const DP2: f32 = 2.418_756_5e-4;
    const DP3: f32 = 3.774_895e-8;
    const LOSSTH: f32 = 8192.0;

    /// The reduced argument `z` of `|x|` and its octant `j` (0–7, even).
    #[inline]
    fn reduce(ax: f32) -> (f32, u32) {
        let mut j = (FOUR_OVER_PI * ax) as u32;
        j += j & 1;
        let y = j as f32;
        (((ax - y * DP1) - y * DP2) - y * DP3, j & 7)
    }

    #[inline]
    fn sin_poly(z: f32) -> f32 {
        let zz = z * z;
        ((-1.951_529_6e-4 * zz + 8.332_161e-3) * zz - 1.666_665_5e-1) * zz * z + z
    }

    #[inline]
    fn cos_poly(z: f32) -> f32 {
        let zz = z * z;
        ((2.443_315_7e-5 * zz - 1.388_731_6e-3) * zz + 4.166_664_6e-2) * zz * zz - 0.5 * zz + 1.0
    }

    pub(super) fn sin(x: f32) -> f32 {
        let ax = x.abs();
        if ax.is_nan() || ax > LOSSTH {
            return libm::sinf(x);
        }
        let (z, mut j) = reduce(ax);
        let mut negative = x < 0.0;
        if j > 3 {
            negative = !negative;
            j -= 4;
        }
        let y = if j == 1 || j == 2 {
            cos_poly(z)
        } else {
            sin_poly(z)
        };
        if negative {
            -y
        } else {
            y
        }
    }

    pub(super) fn cos(x: f32) -> f32 {
        let ax = x.abs();
        if ax.is_nan() || ax > LOSSTH {
            return libm::cosf(x);
        }
        let (z, mut j) = reduce(ax);
        let mut negative = false;
        if j > 3 {
            negative = !negative;
            j -= 4;
        }
        if j > 1 {
            negative = !negative;
        }
        let y = if j == 1 || j == 2 {
            sin_poly(z)
        } else {
            cos_poly(z)
        };
        if negative {
            -y
        } else {
            y
        }
    }
}
impl_scalar!(
    f64,
    sqrt,
    exp,
    log,
    log1p,
    libm::sin,
    libm::cos,
    atan2,
    lgamma,
    pow
);

/// The larger of `a` and `b`, with IEEE `fmax`'s rule for NaN (a NaN
/// operand gives the other one), as `f32::max` and `f64::max` do. Written as
/// comparisons because the Cortex-M4F's FPU has no `VMAXNM`: there
/// `f32::max` is a call to the soft-float `fmaxf`, three comparisons' worth
/// of instructions many times over, and the QP's inner loops take thousands
/// of maxima per sample.
#[inline(always)]
pub fn fmax<T: Scalar>(a: T, b: T) -> T {
    // `a != a`: `a` is NaN.
    #[allow(clippy::eq_op)]
    let a_nan = a != a;
    if a < b || a_nan {
        b
    } else {
        a
    }
}

/// The smaller of `a` and `b`, NaN as in [`fmax`].
#[inline(always)]
pub fn fmin<T: Scalar>(a: T, b: T) -> T {
    #[allow(clippy::eq_op)]
    let a_nan = a != a;
    if b < a || a_nan {
        b
    } else {
        a
    }
}

/// Square root (`NaN` for negative input).
#[inline]
pub fn sqrt<T: Scalar>(x: T) -> T {
    x.libm_sqrt()
}
/// `e^x`.
#[inline]
pub fn exp<T: Scalar>(x: T) -> T {
    x.libm_exp()
}
/// Natural logarithm.
#[inline]
pub fn ln<T: Scalar>(x: T) -> T {
    x.libm_ln()
}
/// `ln(1 + x)`, accurate for small `x`.
#[inline]
pub fn ln_1p<T: Scalar>(x: T) -> T {
    x.libm_ln_1p()
}
/// Sine.
#[inline]
pub fn sin<T: Scalar>(x: T) -> T {
    x.libm_sin()
}
/// Cosine.
#[inline]
pub fn cos<T: Scalar>(x: T) -> T {
    x.libm_cos()
}
/// Four-quadrant arctangent of `y / x`.
#[inline]
pub fn atan2<T: Scalar>(y: T, x: T) -> T {
    y.libm_atan2(x)
}
/// `ln |Γ(x)|`.
#[inline]
pub fn lgamma<T: Scalar>(x: T) -> T {
    x.libm_lgamma()
}
/// `x^e`.
#[inline]
pub fn powf<T: Scalar>(x: T, e: T) -> T {
    x.libm_powf(e)
}

/// Wraps an angle to `(-π, π]`.
///
/// The SMPC wraps differences of two wrapped angles (a heading against the
/// path's), which lie within a turn or so of the range: those are returned
/// as they are or moved by one `2π`, exactly, where `atan2(sin a, cos a)`
/// rounds three times and cost a tenth of the controller's instructions
/// per step (it was called about 700 times per step). Anything further out
/// takes that general form, moved to `π` where it rounds to `−π`; NaN stays
/// NaN.
#[inline]
pub fn wrap_angle<T: Scalar>(a: T) -> T {
    let pi = T::of(core::f64::consts::PI);
    let two_pi = T::of(core::f64::consts::TAU);
    let w = if a > pi {
        a - two_pi
    } else if a <= -pi {
        a + two_pi
    } else {
        return a;
    };
    if w > -pi && w <= pi {
        return w;
    }
    let r = atan2(sin(a), cos(a));
    if r <= -pi {
        r + two_pi
    } else {
        r
    }
}

/// An `R × C` matrix of `value`, in a `const` context (the blank state of
/// the big structs, which a `static` holds in `.bss` without a copy through
/// the stack).
pub(crate) const fn filled<T: Scalar, const R: usize, const C: usize>(
    value: T,
) -> nalgebra::SMatrix<T, R, C> {
    nalgebra::SMatrix::from_array_storage(nalgebra::ArrayStorage([[value; R]; C]))
}

/// [`filled`] with zeros.
pub(crate) const fn zeros<T: Scalar, const R: usize, const C: usize>() -> nalgebra::SMatrix<T, R, C>
{
    filled(T::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `fmax` and `fmin` give what `f32::max` / `f32::min` give, NaN
    /// operands included (bit for bit, signed zeros aside).
    #[test]
    fn fmax_and_fmin_match_the_inherent_methods() {
        let values = [
            f32::NAN,
            f32::NEG_INFINITY,
            -3.5,
            -1.0,
            -0.0,
            0.0,
            1e-30,
            2.0,
            f32::MAX,
            f32::INFINITY,
        ];
        for &a in &values {
            for &b in &values {
                let same = |x: f32, y: f32| x.to_bits() == y.to_bits() || (x == 0.0 && y == 0.0);
                assert!(same(fmax(a, b), a.max(b)), "fmax({a}, {b})");
                assert!(same(fmin(a, b), a.min(b)), "fmin({a}, {b})");
                assert!(same(fmax(a as f64, b as f64) as f32, a.max(b)));
            }
        }
    }

    /// The `f32` sine and cosine within 2 ulp (2 · 2⁻²³ relative) of the
    /// true value, and near the zeros within what `f32`'s reduction keeps
    /// (1e-14 · |x| absolute), over ±8192 and at the octant edges; `libm`
    /// beyond.
    #[test]
    fn f32_sine_and_cosine_are_within_two_ulp() {
        let check = |x: f32| {
            for (got, want) in [(sin(x), libm::sin(x as f64)), (cos(x), libm::cos(x as f64))] {
                let tol = 2.0 * f32::EPSILON as f64 * want.abs() + 1e-14 * (1.0 + x.abs() as f64);
                assert!(
                    (got as f64 - want).abs() <= tol,
                    "{x}: {got} against {want}"
                );
            }
        };
        let mut x = -8192.0f32;
        while x <= 8192.0 {
            check(x);
            x += 0.0173;
        }
        for k in -64..=64 {
            let edge = k as f32 * core::f32::consts::FRAC_PI_4;
            for d in [-2e-7f32, 0.0, 2e-7] {
                check(edge + d);
            }
        }
        for x in [1e-30f32, -1e-30, 1e-8, 0.0, -0.0] {
            check(x);
        }
        assert_eq!(sin(1e6f32), libm::sinf(1e6));
        assert!(sin(f32::NAN).is_nan() && cos(f32::INFINITY).is_nan());
    }

    #[test]
    fn f32_and_f64_agree_on_the_routed_functions() {
        for &x in &[0.1f64, 0.5, 1.0, 2.5, 7.0] {
            assert!((exp(x as f32) as f64 - exp(x)).abs() <= 1e-6 * exp(x));
            assert!((ln(x as f32) as f64 - ln(x)).abs() <= 1e-6);
            assert!((lgamma(x as f32) as f64 - lgamma(x)).abs() <= 1e-5);
            assert!((atan2(x as f32, 1.0) as f64 - atan2(x, 1.0)).abs() <= 1e-6);
        }
        assert!((wrap_angle(3.0 * core::f64::consts::PI) - core::f64::consts::PI).abs() < 1e-12);
    }

    /// The fast paths against the general form, over several turns either
    /// way and at the ends of the range.
    #[test]
    fn wrapping_matches_the_general_form() {
        use core::f64::consts::PI;
        let general = |a: f64| atan2(sin(a), cos(a));
        for k in -4000..=4000 {
            let a = k as f64 * 0.0025 * PI;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            let d = (w - general(a)).abs();
            // Equal but where both sit at ±π, the same angle.
            assert!(
                d <= 1e-12 || (d - 2.0 * PI).abs() <= 1e-12,
                "{a}: {w} vs {}",
                general(a)
            );
            let w32 = wrap_angle(a as f32);
            let d32 = (w32 as f64 - w).abs();
            assert!(
                d32 <= 2e-5 || (d32 - 2.0 * PI).abs() <= 2e-5,
                "f32 {a}: {w32} vs {w}"
            );
        }
        // Far out, `atan2(sin a, cos a)` rounds to −π here.
        assert_eq!(wrap_angle(29.0 * PI), PI);
        for k in [-1001, -161, -29, 29, 161, 1001] {
            let (w, w32) = (wrap_angle(k as f64 * PI), wrap_angle(k as f32 * PI as f32));
            assert!(w > -PI && w <= PI, "{k}π -> {w}");
            assert!(w32 > -PI as f32 && w32 <= PI as f32, "{k}π -> {w32}");
        }
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert_eq!(wrap_angle(0.5), 0.5);
        assert!(wrap_angle(f64::NAN).is_nan());
        assert!(wrap_angle(f64::INFINITY).is_nan());
    }
}

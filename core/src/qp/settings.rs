//! [`QpSettings`]: the solver's iteration and work caps, tolerances and switches,
//! with defaults that scale with the scalar's machine epsilon.

use crate::scalar::{powf, Scalar};

/// Settings of [`DenseQp::solve`](crate::qp::DenseQp::solve). The defaults scale with the scalar's
/// machine epsilon `ε`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSettings<T> {
    /// Cap on active-set iterations (each adds or removes one constraint).
    pub max_iterations: u16,
    /// Cap on the solve's work, in units of its kernels' multiply–adds,
    /// counted from their sizes as they run and weighted so that a unit is
    /// about one instruction of the firmware's Cortex-M4F (not timed: a
    /// solve stops at the same iterate on every machine; read it back with
    /// [`DenseQp::work`](crate::qp::DenseQp::work)). Checked before each
    /// active-set iteration, so a solve may pass it by one iteration's
    /// work. Reached, the solve stops as at `max_iterations`:
    /// [`QpStatus::IterationLimit`](crate::qp::QpStatus::IterationLimit).
    /// Default `u32::MAX`: no cap.
    pub max_work: u32,
    /// Largest accepted constraint violation, relative to
    /// `max(1, |bound|, ‖row‖)`. Default `ε^(2/3)` (f64 ≈ 4e-11, f32 ≈ 2e-5).
    pub primal_tolerance: T,
    /// Largest accepted wrong-sign multiplier. Default `ε^(3/4)`.
    pub dual_tolerance: T,
    /// A constraint counts as linearly dependent on the working set when the
    /// squared sine of its angle to their span is below this. `H` counts as
    /// semidefinite (proximal rounds) when a Cholesky pivot falls below
    /// `max(this, min(√ε, 1e-8)) · max(1, max H_ii)`: an `H` of condition
    /// beyond 1e8 leaves too few digits for the working-set solves in `f64`.
    /// Default `ε^(3/4)` (f64 ≈ 2e-12, f32 ≈ 7e-6).
    pub pivot_tolerance: T,
    /// A dual ray proves infeasibility only if the constraint it adds is
    /// violated by more than this (relative, like `primal_tolerance`);
    /// shallower rays are rounding noise at degenerate vertices.
    /// Default `√ε` (f64 ≈ 1.5e-8, f32 ≈ 3.5e-4).
    pub infeasibility_tolerance: T,
    /// Proximal weight `δ` relative to `max(1, max H_ii)` used only when `H`
    /// is not numerically positive definite; `0` turns that off. Default
    /// `max(1e-3, ε^(1/3))` (f64 1e-3, f32 ≈ 5e-3): the rounds' solves lose
    /// about `log10(1/δ)` digits, and where they converge slowly (small
    /// nonzero curvature) the solver lowers `δ` tenfold at a time, down to
    /// `ε^(1/3)`.
    pub regularization: T,
    /// Iterative-refinement steps on each working-set solve. They cost
    /// `2 n |W|` flops each and matter where `M_W M_Wᵀ`, whose condition
    /// number is the square of the constraints', is solved in `f32`.
    /// Default 1 in `f32`, 0 in `f64`; whatever the setting, at least one
    /// step is taken on a working set whose pivots spread by more than
    /// `ε^(-1/4)`, and three in proximal rounds.
    pub refinement_steps: u8,
    /// Start from the working set of the previous solve (or the one set with
    /// [`DenseQp::set_working_set`](crate::qp::DenseQp::set_working_set)). Default `true`.
    pub warm_start: bool,
}

impl<T: Scalar> QpSettings<T> {
    /// All zero: the blank state of an unconfigured controller (never
    /// solved with).
    pub(crate) const fn zeroed() -> Self {
        QpSettings {
            max_iterations: 0,
            max_work: 0,
            primal_tolerance: T::ZERO,
            dual_tolerance: T::ZERO,
            pivot_tolerance: T::ZERO,
            infeasibility_tolerance: T::ZERO,
            regularization: T::ZERO,
            refinement_steps: 0,
            warm_start: false,
        }
    }
}

impl<T: Scalar> Default for QpSettings<T> {
    fn default() -> Self {
        QpSettings {
            max_iterations: 1000,
            max_work: u32::MAX,
            primal_tolerance: powf(T::EPSILON, T::of(2.0 / 3.0)),
            dual_tolerance: powf(T::EPSILON, T::of(0.75)),
            pivot_tolerance: powf(T::EPSILON, T::of(0.75)),
            infeasibility_tolerance: powf(T::EPSILON, T::of(0.5)),
            regularization: T::of(1e-3).max(powf(T::EPSILON, T::of(1.0 / 3.0))),
            refinement_steps: if T::EPSILON > T::of(1e-10) { 1 } else { 0 },
            warm_start: true,
        }
    }
}

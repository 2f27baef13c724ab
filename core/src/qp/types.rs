//! The solver's types: why it stopped ([`QpStatus`]), what it reports
//! ([`QpInfo`]), why it refused sizes ([`QpError`]), the working set a caller
//! reads and warm starts from ([`WorkingSet`]), and the vocabulary the phases
//! of a solve pass between them.

use core::fmt;

use crate::scalar::Scalar;

/// Why [`DenseQp::set_dims`](crate::qp::DenseQp::set_dims) refused the sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpError {
    /// `n` exceeds the capacity `N`, or `rows` exceeds `M`.
    DimensionTooLarge,
    /// `n` is zero.
    NoVariables,
}

impl fmt::Display for QpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            QpError::DimensionTooLarge => f.write_str("QP size exceeds the workspace capacity"),
            QpError::NoVariables => f.write_str("QP needs at least one variable"),
        }
    }
}

impl core::error::Error for QpError {}

/// Why [`DenseQp::solve`](crate::qp::DenseQp::solve) stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// The KKT conditions hold within the tolerances.
    Optimal,
    /// `max_iterations` was reached; the solution is the last iterate
    /// (dual feasible, possibly primal infeasible).
    IterationLimit,
    /// The hard constraints cannot all be met (a dual ray was found, or
    /// `lb > ub`, `bl > bu`).
    Infeasible,
    /// NaN or infinite data, `H` not positive definite with regularisation
    /// switched off, a negative soft price, or a breakdown in the arithmetic.
    NumericalFailure,
}

impl fmt::Display for QpStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            QpStatus::Optimal => "optimal",
            QpStatus::IterationLimit => "iteration limit",
            QpStatus::Infeasible => "infeasible",
            QpStatus::NumericalFailure => "numerical failure",
        })
    }
}

/// What [`DenseQp::solve`](crate::qp::DenseQp::solve) reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpInfo<T> {
    /// Why it stopped.
    pub status: QpStatus,
    /// Active-set iterations used (the rebuild of a warm start is not
    /// counted; it costs one appended factor row per constraint).
    pub iterations: u16,
    /// `½ xᵀHx + gᵀx` plus the soft rows' penalties at the returned `x`
    /// (NaN when no iterate exists).
    pub objective: T,
    /// Constraints in the working set at the end (including equalities).
    pub active: u16,
    /// Proximal-point rounds (1 when `H` is positive definite).
    pub proximal_rounds: u16,
}

/// The state of one constraint in a working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Activity {
    /// Not in the working set.
    #[default]
    Inactive,
    /// Held at its lower bound (`lb_i` or `bl_j`).
    Lower,
    /// Held at its upper bound (`ub_i` or `bu_j`).
    Upper,
    /// Soft row below `bl_j`, paying the full price `ρ_j`.
    PenalisedLower,
    /// Soft row above `bu_j`, paying the full price `ρ_j`.
    PenalisedUpper,
}

/// A working set: the state of every simple bound and general row. After a
/// solve it describes the solution; before one (with `warm_start`) it is the
/// guess to start from. Entries past the current sizes are ignored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorkingSet<const N: usize, const M: usize> {
    /// Simple bounds `lb_i ≤ x_i ≤ ub_i`.
    pub bounds: [Activity; N],
    /// General rows `bl_j ≤ a_jᵀ x ≤ bu_j`.
    pub rows: [Activity; M],
}

impl<const N: usize, const M: usize> WorkingSet<N, M> {
    /// Everything inactive (a cold start).
    pub const fn new() -> Self {
        WorkingSet {
            bounds: [Activity::Inactive; N],
            rows: [Activity::Inactive; M],
        }
    }
}

impl<const N: usize, const M: usize> Default for WorkingSet<N, M> {
    fn default() -> Self {
        Self::new()
    }
}

/// Which side of a constraint a working-set member holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Side {
    Lower,
    Upper,
    /// A hard equality: multiplier of free sign, never removed.
    Equal,
}

impl Side {
    pub(super) fn sign<T: Scalar>(self) -> T {
        match self {
            Side::Lower => -T::ONE,
            Side::Upper | Side::Equal => T::ONE,
        }
    }
}

/// A constraint about to enter the working set.
#[derive(Debug, Clone, Copy)]
pub(super) struct Entering<T> {
    pub(super) id: usize,
    pub(super) side: Side,
    /// Current multiplier (0 when entering from inactive, ρ from penalised).
    pub(super) lam: T,
    /// `+1`: the multiplier grows from 0; `-1`: it shrinks from ρ.
    pub(super) dir: T,
    /// Its violation relative to the constraint's scale.
    pub(super) viol: T,
}

/// Outcome of the active-set loop.
pub(super) enum Stop {
    Optimal,
    Limit,
    Infeasible,
    Failure,
    /// Stationary, but a constraint set aside as rounding noise is violated
    /// beyond `infeasibility_tolerance` (a `NumericalFailure` unless a
    /// further proximal round moves `x` on).
    SetAsideViolated,
}

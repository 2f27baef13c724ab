//! The dense QP solver the SMPC is built on.
//!
//! The SMPC of the paper (Sec. III-A4, problem (3)–(8) with the cost (24)–(25))
//! is condensed into a dense convex QP in the input features over the
//! horizon, solved three times per sample (once per re-linearisation):
//!
//! ```text
//! minimise    ½ xᵀ H x + gᵀ x + Σ_j ρ_j · dist(a_jᵀ x, [bl_j, bu_j])
//! subject to  lb ≤ x ≤ ub                (simple bounds, hard)
//!             bl_j ≤ a_jᵀ x ≤ bu_j       (general rows with ρ_j = 0, hard)
//! ```
//!
//! Rows with `ρ_j > 0` are *soft*: they may be violated at the price `ρ_j`
//! per unit (an exact ℓ1 penalty: for `ρ_j` above the row's multiplier the
//! solution is the hard one whenever that is feasible), so the SMPC's state
//! constraints can never make its QP infeasible.
//!
//! # Algorithm: dual active set with recursive `LDLᵀ` updates
//!
//! With `H = L Lᵀ` and every active constraint written as `c_kᵀ x ≤ e_k`,
//! the dual of the problem is the bound-constrained QP
//!
//! ```text
//! minimise ½ λᵀ M Mᵀ λ + dᵀ λ,   M = C L⁻ᵀ,  d = e + M L⁻¹ g,   0 ≤ λ_k (≤ ρ_k if soft)
//! ```
//!
//! and `x = -L⁻ᵀ (L⁻¹ g + Mᵀ λ)`. A primal active-set method on that dual
//! (the method of DAQP, Arnström, Bemporad and Axehill, IEEE TAC 2022, itself
//! a form of Goldfarb and Idnani's dual method) is the strongest known choice
//! for this use:
//!
//! * it needs no feasible starting point: `λ = 0` (the unconstrained
//!   minimiser) is always dual feasible, and infeasibility shows up as an
//!   unbounded dual ray, which gives a clean `Infeasible` status;
//! * every iteration is `O(n·(n + m))`: the working-set matrix `M_W M_Wᵀ`
//!   (at most `n × n`) is kept as `L D Lᵀ` and updated by one appended row
//!   when a constraint enters and by a rank-one update when one leaves, never
//!   refactored;
//! * the ℓ1-soft rows cost nothing extra: their conjugate is the box
//!   `0 ≤ λ ≤ ρ` on the dual, so a soft row whose multiplier reaches `ρ` leaves
//!   the working set and only shifts the linear term (`g + ρ c`) — the number
//!   of variables stays `n`, where slack variables would add up to `m`;
//! * a working set from the previous solve (the receding horizon and the
//!   re-linearisations change the problem only a little) is a direct warm
//!   start: it is rebuilt by appending rows, then typically one or two
//!   iterations confirm it;
//! * it terminates in a finite number of exact steps and is deterministic:
//!   ties are always broken by the lowest constraint index.
//!
//! Unlike DAQP we do not form `M = C L⁻ᵀ` for all `m` constraints up front
//! (`m n² / 2` flops, the largest single cost at these sizes): the rows of
//! `M` are computed only for constraints that enter the working set, and the
//! constraint values come from `A x` (`m n` flops) at each stationary point.
//! Simple bounds are handled natively: their rows of `M` are triangular solves
//! that start at the bound's index and their values are the entries of `x`.
//! Hard equality rows (`bl = bu`) and fixed variables (`lb = ub`) stay in the
//! working set with a free-sign multiplier.
//!
//! When adding a constraint would make the working set linearly dependent
//! (duplicate rows, more than `n` active constraints), the dual step runs
//! along the null direction of `M_W Mᵀ_W` until a multiplier reaches its
//! bound and that constraint leaves; if no multiplier blocks the ray, the
//! primal problem is infeasible.
//!
//! Only semidefinite `H`: when the Cholesky factorisation finds a pivot at
//! or below `max(pivot_tolerance, min(√ε, 1e-8)) · max(1, max H_ii)`, the solver runs
//! proximal-point iterations (as DAQP does): it factors `H + δ I` and solves
//! `min ½ xᵀ(H + δI)x + (g − δ x_prev)ᵀ x` repeatedly, warm started, until
//! `x` stops moving; the fixed point solves the original QP. Rounds that
//! converge slowly (curvature well below `δ`) lower `δ` and refactor. An
//! unblocked dual ray proves infeasibility only on a row that depends on
//! the working set to rounding; one that passed the dependence test only by
//! its threshold enters as independent instead. A problem that
//! is unbounded below along a direction of zero curvature never settles and
//! ends at `IterationLimit`. With `regularization = 0` a singular `H` is a
//! `NumericalFailure`.
//!
//! # Accuracy, degeneracy and `f32`
//!
//! `M_W M_Wᵀ` has the squared condition number of the active constraints.
//! In `f32` every working-set solve is therefore followed by one step of
//! iterative refinement whose residual is formed from the rows of `M_W`
//! (setting `refinement_steps`; also used in proximal rounds). In `f64`
//! the step is taken only where the working set's `L D Lᵀ` pivots spread
//! by more than `ε^(-1/4)` (nearly dependent active constraints, multipliers
//! far above the objective): there an unrefined solve lost up to 1e-8 in
//! `x`, and a cold and a warm solve on the same working set disagreed by
//! that much. Degenerate vertices (duplicate rows, more tight
//! constraints than variables) are handled by a Harris two-pass ratio test
//! in the dependent-constraint step, and by not acting on violations that do
//! not stand out from the rounding noise of the dual ray (`ε Σ |z_k|` times
//! the constraints' scales, against `infeasibility_tolerance`) or that would
//! only swap two parallel rows straight back: such a constraint is set aside
//! for the rest of the solve and checked once more at the end. A set-aside
//! row is a combination of the working set's rows and inherits their
//! residuals times its coefficients, so from the first one on every
//! working-set solve is refined twice. If it is then
//! violated beyond `infeasibility_tolerance` the status is
//! `NumericalFailure` rather than a wrong `Optimal`. In `f64` the property
//! tests meet the KKT conditions to 1e-8 on such problems; in `f32`, with
//! data that is itself rounded to 6e-8, a vertex with more active
//! constraints than variables or multipliers far above the objective can
//! come out `IterationLimit`, `NumericalFailure`, or even `Infeasible`; on
//! well-conditioned problems `f32` matches `f64` to 1e-3.
//!
//! # Cost
//!
//! Per iteration `O(n (n + rows))`: one triangular solve for an entering
//! row, `|W|` dot products for its factor row, `A x` and one back
//! substitution at each stationary point. Setup is one Cholesky
//! (`n³/6`) plus the row norms; a warm start appends each guessed
//! constraint (`≈ n²/2 + |W| n` each), which is where a warm solve spends
//! about half its time. Rows whose leading entries are zero are cheaper to
//! append (the solve skips them), so ordering the SMPC's variables with the
//! last stage first (a stage-`k` row then has its nonzeros at the end)
//! makes appending it cost about `(2k + 2)²/2` instead of `n²/2`.
//! On the host (`infeat-sim bench qp`, 400 condensed MPC QPs with `n = 60`
//! and 90–180 rows) a warm-started solve takes a median of about 20 µs and
//! one iteration, a cold one about 25 µs and 3. DAQP's C code takes about
//! 125 µs on the same SMPC problems, 5 µs of it in its iterations: its
//! setup forms `M = C L⁻ᵀ` for every row, which is what building `M` row by
//! row as constraints enter saves.
//!
//! # Data, sizes and memory
//!
//! The capacities `N` (variables) and `M` (general rows) are const generics;
//! [`DenseQp::set_dims`] picks the sizes actually used, `n ≤ N` and
//! `rows ≤ M`. All data and the whole workspace (Cholesky factor, working-set
//! rows and their `LDLᵀ`, multipliers) live inside [`DenseQp`], which the
//! caller owns: on a microcontroller a `static`, on the host a `Box`. Nothing
//! allocates and nothing big is put on the stack. For `N = 60`, `M = 240` in
//! `f64` the struct is about 224 kB (`f32`: half).
//!
//! The dense kernels (Cholesky, triangular solves, the `LDLᵀ` append and
//! delete) are hand-written in the private `linalg` module because they must
//! work on the leading block of fixed-size storage and update factors in
//! place; nalgebra's decompositions would factor the full capacity.
//!
//! `H` must be symmetric; its lower triangle is factored and the whole matrix
//! is used for the reported objective. Bounds equal to `±T::MAX` or infinite
//! mean "no bound". The solver never panics: NaN or infinite data gives
//! [`QpStatus::NumericalFailure`], inconsistent bounds (`lb > ub`,
//! `bl > bu`) give [`QpStatus::Infeasible`].
//!
//! # Example
//!
//! ```
//! use infeat::qp::{DenseQp, QpSettings, QpStatus};
//! // minimise ½|x|² - x₀ - x₁  subject to  x₀ + x₁ ≤ 1,  0 ≤ x ≤ 10
//! let mut qp = DenseQp::<f64, 2, 1>::new();
//! qp.set_dims(2, 1).unwrap();
//! qp.h = nalgebra::Matrix2::identity();
//! qp.g = nalgebra::Vector2::new(-1.0, -1.0);
//! qp.a[(0, 0)] = 1.0;
//! qp.a[(0, 1)] = 1.0;
//! qp.bl[0] = f64::NEG_INFINITY;
//! qp.bu[0] = 1.0;
//! qp.lb.fill(0.0);
//! qp.ub.fill(10.0);
//! let info = qp.solve(&QpSettings::default());
//! assert_eq!(info.status, QpStatus::Optimal);
//! assert!((qp.solution()[0] - 0.5).abs() < 1e-12);
//! assert!((qp.row_multipliers()[0] - 0.5).abs() < 1e-12);
//! ```

mod linalg;

use core::fmt;

use nalgebra::{SMatrix, SVector};

use crate::scalar::{filled, powf, sqrt, zeros, Scalar};

/// Why [`DenseQp::set_dims`] refused the sizes.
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

/// Why [`DenseQp::solve`] stopped.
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

/// Settings of [`DenseQp::solve`]. The defaults scale with the scalar's
/// machine epsilon `ε`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSettings<T> {
    /// Cap on active-set iterations (each adds or removes one constraint).
    pub max_iterations: u16,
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
    /// about `log10(1/δ)` digits (at the old `ε^(1/3)` ≈ 6e-6 in f64, KKT
    /// residuals reached 7e-8), and where they converge slowly (small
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
    /// [`DenseQp::set_working_set`]). Default `true`.
    pub warm_start: bool,
}

impl<T: Scalar> QpSettings<T> {
    /// All zero: the blank state of an unconfigured controller (never
    /// solved with).
    pub(crate) const fn zeroed() -> Self {
        QpSettings {
            max_iterations: 0,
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

/// What [`DenseQp::solve`] reports.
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
enum Side {
    Lower,
    Upper,
    /// A hard equality: multiplier of free sign, never removed.
    Equal,
}

impl Side {
    fn sign<T: Scalar>(self) -> T {
        match self {
            Side::Lower => -T::ONE,
            Side::Upper | Side::Equal => T::ONE,
        }
    }
}

/// The last null-step swap: (entered, removed) as (id, side).
type SwapMemory = Option<((usize, Side), (usize, Side))>;

/// Where a member leaving the working set goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Exit {
    /// Multiplier reached zero.
    Inactive,
    /// Soft multiplier reached its price.
    Penalised,
}

/// A constraint about to enter the working set.
#[derive(Debug, Clone, Copy)]
struct Entering<T> {
    id: usize,
    side: Side,
    /// Current multiplier (0 when entering from inactive, ρ from penalised).
    lam: T,
    /// `+1`: the multiplier grows from 0; `-1`: it shrinks from ρ.
    dir: T,
    /// Its violation relative to the constraint's scale.
    viol: T,
}

enum Push {
    Added,
    /// Linearly dependent on the working set; `tmp2` holds `z` with
    /// `M_W Mᵀ_W z = M_W m_j`.
    Dependent,
}

/// How often the active-set loop lets set-aside constraints compete again
/// when one of them is found violated at a stationary point.
const MAX_READMISSIONS: u8 = 2;

/// Refinement steps on each working-set solve in proximal rounds, whose
/// factor `H + δI` has a condition of about `1/δ`: with one step the
/// hunt's rank-1 Hessians (`semidefinite_regressions_of_the_hunt`) ended
/// 2e-8 outside an active row.
const REFINEMENT_STEPS_PROXIMAL: u8 = 3;

/// Refinement steps on each working-set solve once a constraint is set
/// aside. A set-aside row depends on the working set, `c_j = Σ z_k c_k`, so
/// its residual is the members' residuals summed with weights `|z_k|`,
/// which reach 1e4 at a vertex with many more tight rows than variables:
/// the hunt's seed 8677720997684969625 (n = 42, 218 rows) left the members
/// at 5e-11 unrefined (pivots within the `pivots_spread` test) and a
/// set-aside row 4.1e-8 outside, beyond `infeasibility_tolerance`.
const REFINEMENT_STEPS_DEGENERATE: u8 = 2;

/// Outcome of the active-set loop.
enum Stop {
    Optimal,
    Limit,
    Infeasible,
    Failure,
    /// Stationary, but a constraint set aside as rounding noise is violated
    /// beyond `infeasibility_tolerance` (a `NumericalFailure` unless a
    /// further proximal round moves `x` on).
    SetAsideViolated,
}

/// A dense convex QP of at most `N` variables and `M` general rows, with its
/// solver workspace. See the [module docs](self) for the problem and method.
///
/// Fill the public data (only the leading `n × n`, `rows × n` blocks are
/// read), call [`solve`](Self::solve), read [`solution`](Self::solution).
/// Constraint ids in the working set: simple bound `i` is `i`, row `j` is
/// `N + j`.
#[derive(Debug, Clone)]
pub struct DenseQp<T: Scalar, const N: usize, const M: usize> {
    /// Hessian `H` (symmetric, positive definite; see the module docs for
    /// semidefinite ones).
    pub h: SMatrix<T, N, N>,
    /// Linear term `g`.
    pub g: SVector<T, N>,
    /// General rows `A` (only the first `rows` are used).
    pub a: SMatrix<T, M, N>,
    /// Lower row bounds (`-∞` or `-T::MAX`: none).
    pub bl: SVector<T, M>,
    /// Upper row bounds (`+∞` or `T::MAX`: none).
    pub bu: SVector<T, M>,
    /// Lower simple bounds (hard).
    pub lb: SVector<T, N>,
    /// Upper simple bounds (hard).
    pub ub: SVector<T, N>,
    /// Per-row price: `0` = hard row, `ρ > 0` = soft row with penalty
    /// `ρ · violation`.
    pub soft: SVector<T, M>,

    n: usize,
    rows: usize,
    /// Both triangular factors in one square, since their triangles are
    /// disjoint: on and below the diagonal the Cholesky factor `L` of `H`
    /// (or `H + δI`); strictly above it the unit lower factor of
    /// `M_W Mᵀ_W`, transposed (column `k` holds row `k` of that factor,
    /// entries `0..k`). `linalg`'s kernels read and write only their own
    /// triangle. (One `N × N` less: 14 kB of the `f32` controller.)
    factors: SMatrix<T, N, N>,
    /// Column k: `m_k = L⁻¹ c_k` of working-set member k.
    wm: SMatrix<T, N, N>,
    diag: SVector<T, N>,
    lam: SVector<T, N>,
    lam_star: SVector<T, N>,
    /// `d_k = e_k + m_kᵀ v` per member.
    dw: SVector<T, N>,
    w_id: [usize; N],
    w_side: [Side; N],
    wlen: usize,
    /// `g` shifted by the penalised soft rows (and the proximal term).
    geff: SVector<T, N>,
    /// `L⁻¹ geff`.
    v: SVector<T, N>,
    x: SVector<T, N>,
    x_prev: SVector<T, N>,
    prox: T,
    /// Squared residual of the last row `push` tested, relative to its
    /// squared norm (`0` when it could not be tested).
    dependence_residual: T,
    /// `prox / max(1, max H_ii)`.
    prox_relative: T,
    /// `factors` holds the Cholesky factor of `h + prox·I` for the current
    /// `n`: set by a successful factorisation, cleared by a failed one and
    /// by a change of size. [`DenseQp::solve_same_hessian`] reuses it.
    hessian_factored: bool,
    tmp: SVector<T, N>,
    tmp2: SVector<T, N>,
    work: SVector<T, N>,
    work2: SVector<T, N>,
    ax: SVector<T, M>,
    inv_norm: SVector<T, M>,
    scale_row: SVector<T, M>,
    row_y: SVector<T, M>,
    bound_z: SVector<T, N>,
    ws: WorkingSet<N, M>,
    /// Constraints whose only infeasibility proof was below the noise floor.
    skip_bounds: [bool; N],
    skip_rows: [bool; M],
    /// Whether any constraint is set aside (the vertex is degenerate).
    set_aside: bool,
    /// Times each constraint was picked to enter in this solve.
    entry_bounds: [u8; N],
    entry_rows: [u8; M],
}

impl<T: Scalar, const N: usize, const M: usize> Default for DenseQp<T, N, M> {
    fn default() -> Self {
        Self::new()
    }
}

#[inline]
fn is_nan<T: Scalar>(x: T) -> bool {
    x.partial_cmp(&x).is_none()
}

/// `true` when `b` stands for "no bound" on that side.
#[inline]
fn unbounded<T: Scalar>(b: T) -> bool {
    b >= T::MAX || b <= -T::MAX
}

/// The leading `n` entries of column `k` of column-major storage with
/// leading dimension `ld`; empty outside `s` (the callers keep `k < N` and
/// `n ≤ N`, so that never happens: it is what keeps panics out).
#[inline]
fn col<T>(s: &[T], ld: usize, k: usize, n: usize) -> &[T] {
    s.get(k * ld..k * ld + n).unwrap_or_default()
}

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// A problem of full size `N × M` with all data zero, bounds infinite and
    /// an empty working set.
    pub const fn new() -> Self {
        Self::blank([T::MIN, T::MAX], N, M)
    }

    /// All zero bits, bounds included, and no size: the blank QP of an
    /// unconfigured controller, which a `static` keeps in `.bss` (the SMPC
    /// sets the sizes and every bound before each solve).
    pub(crate) const fn zeroed() -> Self {
        Self::blank([T::ZERO; 2], 0, 0)
    }

    /// Zero data, every bound `[lo, hi]`, sizes `n × rows`, an empty
    /// working set.
    const fn blank([lo, hi]: [T; 2], n: usize, rows: usize) -> Self {
        DenseQp {
            h: zeros(),
            g: zeros(),
            a: zeros(),
            bl: filled(lo),
            bu: filled(hi),
            lb: filled(lo),
            ub: filled(hi),
            soft: zeros(),
            n,
            rows,
            factors: zeros(),
            wm: zeros(),
            diag: zeros(),
            lam: zeros(),
            lam_star: zeros(),
            dw: zeros(),
            w_id: [0; N],
            w_side: [Side::Lower; N],
            wlen: 0,
            geff: zeros(),
            v: zeros(),
            x: zeros(),
            x_prev: zeros(),
            prox: T::ZERO,
            dependence_residual: T::ZERO,
            prox_relative: T::ZERO,
            hessian_factored: false,
            tmp: zeros(),
            tmp2: zeros(),
            work: zeros(),
            work2: zeros(),
            ax: zeros(),
            inv_norm: zeros(),
            scale_row: zeros(),
            row_y: zeros(),
            bound_z: zeros(),
            ws: WorkingSet::new(),
            skip_bounds: [false; N],
            skip_rows: [false; M],
            set_aside: false,
            entry_bounds: [0; N],
            entry_rows: [0; M],
        }
    }

    /// `(n, rows)`, which [`Self::set_dims`] keeps within `(N, M)`: the
    /// `min` shows the optimiser so, and every loop up to them indexes
    /// the fixed-size storage without a bounds check that could panic.
    #[inline]
    fn dims(&self) -> (usize, usize) {
        (self.n.min(N), self.rows.min(M))
    }

    /// Members of the working set, at most `N` (`push` refuses more than
    /// `n`), for the same reason as [`Self::dims`].
    #[inline]
    fn members(&self) -> usize {
        self.wlen.min(N)
    }

    /// Uses the leading `n` variables and `rows` general rows. Changing the
    /// sizes clears the warm start. Sizes beyond the capacity are refused and
    /// leave the problem unchanged.
    pub fn set_dims(&mut self, n: usize, rows: usize) -> Result<(), QpError> {
        if n > N || rows > M {
            return Err(QpError::DimensionTooLarge);
        }
        if n == 0 {
            return Err(QpError::NoVariables);
        }
        if n != self.n || rows != self.rows {
            self.clear_warm_start();
        }
        if n != self.n {
            self.hessian_factored = false;
        }
        self.n = n;
        self.rows = rows;
        Ok(())
    }

    /// Number of variables in use.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of general rows in use.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The last solution `x` (entries past `n` are zero).
    pub fn solution(&self) -> &SVector<T, N> {
        &self.x
    }

    /// Multipliers `y` of the general rows, signed so that
    /// `H x + g + Aᵀ y + z = 0`: `y_j > 0` at the upper bound, `< 0` at the
    /// lower one, `|y_j| = ρ_j` for a violated soft row.
    pub fn row_multipliers(&self) -> &SVector<T, M> {
        &self.row_y
    }

    /// Multipliers `z` of the simple bounds, with the sign convention of
    /// [`row_multipliers`](Self::row_multipliers).
    pub fn bound_multipliers(&self) -> &SVector<T, N> {
        &self.bound_z
    }

    /// `A x` at the last solution (entries past `rows` are zero).
    pub fn row_values(&self) -> &SVector<T, M> {
        &self.ax
    }

    /// The largest violation of a hard constraint (simple bound, or row with
    /// `soft = 0`) by the last solution, each relative to `max(1, |bound|)`
    /// like `primal_tolerance`; NaN data or solution gives `T::MAX`. A solve
    /// that ends at [`QpStatus::IterationLimit`] leaves the dual iterate's
    /// `x`, which is primal feasible only by chance: check it with this
    /// before using it.
    pub fn hard_violation(&self) -> T {
        let mut worst = T::ZERO;
        let mut note = |v: T, lo: T, hi: T| {
            let above = if unbounded(hi) {
                T::ZERO
            } else {
                (v - hi) / T::ONE.max(hi.abs())
            };
            let below = if unbounded(lo) {
                T::ZERO
            } else {
                (lo - v) / T::ONE.max(lo.abs())
            };
            let e = above.max(below);
            worst = if is_nan(e) { T::MAX } else { worst.max(e) };
        };
        for i in 0..self.dims().0 {
            note(self.x[i], self.lb[i], self.ub[i]);
        }
        for j in 0..self.dims().1 {
            if self.soft[j] == T::ZERO {
                note(self.ax[j], self.bl[j], self.bu[j]);
            }
        }
        worst
    }

    /// Forgets the working set: the next solve starts cold.
    pub fn clear_warm_start(&mut self) {
        self.ws = WorkingSet::new();
    }

    /// The working set after the last solve (the next warm start).
    pub fn working_set(&self) -> &WorkingSet<N, M> {
        &self.ws
    }

    /// The working set, for a caller that shifts it along the horizon.
    pub fn working_set_mut(&mut self) -> &mut WorkingSet<N, M> {
        &mut self.ws
    }

    /// Replaces the warm-start guess. Entries that make no sense for the data
    /// at solve time (a penalised hard row, a side without a bound, dependent
    /// constraints) are dropped then.
    pub fn set_working_set(&mut self, ws: &WorkingSet<N, M>) {
        self.ws = *ws;
    }

    /// Solves the problem. Never panics; see [`QpStatus`] for the outcomes.
    pub fn solve(&mut self, settings: &QpSettings<T>) -> QpInfo<T> {
        self.solve_factoring(settings, true)
    }

    /// [`solve`](Self::solve) for a caller that has changed `g`, `A`, and
    /// the bounds since the last solve but not `H` (nor `n`): the Cholesky
    /// factor of `H`, a third to a half of a solve at the SMPC's sizes, is
    /// kept. Where there is no factor to keep (the last factorisation
    /// failed, or the size changed) it factors, as `solve` does. Changing
    /// `H` and calling this solves with the old `H`: the caller's contract
    /// (the reported objective is evaluated with the `H` given, though).
    /// The factor keeps its proximal weight too: where the last solve
    /// regularised (a semidefinite `H`, or the check of an infeasibility
    /// proof on `H + δI`), this one runs proximal rounds from that weight,
    /// which reach the same solution as a fresh solve's.
    pub fn solve_same_hessian(&mut self, settings: &QpSettings<T>) -> QpInfo<T> {
        self.solve_factoring(settings, !self.hessian_factored)
    }

    fn solve_factoring(&mut self, settings: &QpSettings<T>, refactor: bool) -> QpInfo<T> {
        let mut info = QpInfo {
            status: QpStatus::NumericalFailure,
            iterations: 0,
            objective: T::of(f64::NAN),
            active: 0,
            proximal_rounds: 0,
        };
        if !settings.warm_start {
            self.clear_warm_start();
        }
        self.wlen = 0;
        self.clear_set_aside();
        self.entry_bounds = [0; N];
        self.entry_rows = [0; M];
        if let Err(status) = self.check_data() {
            info.status = status;
            self.clear_outputs();
            if status == QpStatus::NumericalFailure {
                self.clear_warm_start();
            }
            return info;
        }
        let ready = if refactor {
            self.factor(settings, false)
        } else {
            self.measure_rows()
        };
        if !ready {
            self.clear_outputs();
            self.clear_warm_start();
            return info;
        }
        self.x_prev.fill(T::ZERO);
        let mut stop = match self.build_working_set(settings) {
            Ok(()) => self.proximal_loop(settings, &mut info),
            Err(stop) => stop,
        };
        // A dual ray is a proof of infeasibility only as far as `M = C L⁻ᵀ`
        // can be trusted: with a nearly singular `H` that passed the pivot
        // test (pivots down to 1e-11 relative, built up from rounding) its
        // rows are huge and a ray appears on a feasible problem. So an
        // unregularised `Infeasible` is checked once more on `H + δI`, whose
        // proximal rounds solve the same problem; only the infeasible path
        // pays for it.
        if matches!(stop, Stop::Infeasible)
            && self.prox == T::ZERO
            && info.iterations < settings.max_iterations
            && self.factor(settings, true)
        {
            self.wlen = 0;
            self.clear_warm_start();
            self.clear_set_aside();
            self.entry_bounds = [0; N];
            self.entry_rows = [0; M];
            self.x_prev.fill(T::ZERO);
            stop = match self.build_working_set(settings) {
                Ok(()) => self.proximal_loop(settings, &mut info),
                Err(stop) => stop,
            };
        }
        // The loop checks the constraints outside the working set; the
        // members it takes as met. Where `|g|` dwarfs the bounds, `x =
        // -L⁻ᵀ(v + Mᵀλ)` cancels terms of size `|g|` and a member can end
        // far outside (a bound at 1e12 with `g = -1e24` came out 5.6e7
        // beyond it, the f64 rounding of 1e24): that is no `Optimal`.
        if matches!(stop, Stop::Optimal) && self.members_violated(settings.infeasibility_tolerance)
        {
            stop = Stop::Failure;
        }
        info.status = match stop {
            Stop::Optimal => QpStatus::Optimal,
            Stop::Limit => QpStatus::IterationLimit,
            Stop::Infeasible => QpStatus::Infeasible,
            Stop::Failure | Stop::SetAsideViolated => QpStatus::NumericalFailure,
        };
        self.finish(&mut info);
        info
    }

    fn clear_outputs(&mut self) {
        self.x.fill(T::ZERO);
        self.ax.fill(T::ZERO);
        self.row_y.fill(T::ZERO);
        self.bound_z.fill(T::ZERO);
    }

    /// Rejects NaN, infinite and inconsistent data before anything is
    /// touched. `H`, `g` and `A` are checked where they are first read
    /// (factorisation, row norms, objective).
    fn check_data(&self) -> Result<(), QpStatus> {
        let mut infeasible = false;
        for i in 0..self.dims().0 {
            let (l, u) = (self.lb[i], self.ub[i]);
            if is_nan(l) || is_nan(u) {
                return Err(QpStatus::NumericalFailure);
            }
            infeasible |= l > u || l >= T::MAX || u <= -T::MAX;
        }
        for j in 0..self.dims().1 {
            let (l, u, r) = (self.bl[j], self.bu[j], self.soft[j]);
            if is_nan(l) || is_nan(u) || !r.finite() || r < T::ZERO {
                return Err(QpStatus::NumericalFailure);
            }
            infeasible |= l > u || l >= T::MAX || u <= -T::MAX;
        }
        if infeasible {
            Err(QpStatus::Infeasible)
        } else {
            Ok(())
        }
    }

    /// Cholesky factor of `H` (or `H + δI`: when `H` fails the pivot test,
    /// or always with `regularise`), row norms. `false` on NaN data, a
    /// singular `H` without regularisation, or `regularise` with
    /// `regularization = 0`.
    fn factor(&mut self, settings: &QpSettings<T>, regularise: bool) -> bool {
        self.factor_with(settings, regularise, settings.regularization)
    }

    /// [`Self::factor`] with the proximal weight `relative · max(1, max H_ii)`.
    fn factor_with(&mut self, settings: &QpSettings<T>, regularise: bool, relative: T) -> bool {
        self.hessian_factored = self.factor_hessian(settings, regularise, relative);
        self.hessian_factored && self.measure_rows()
    }

    /// The Cholesky factor of [`Self::factor_with`], without the rows.
    fn factor_hessian(&mut self, settings: &QpSettings<T>, regularise: bool, relative: T) -> bool {
        let n = self.dims().0;
        let mut max_diag = T::ZERO;
        for i in 0..n {
            let d = self.h[(i, i)];
            if !d.finite() {
                return false;
            }
            max_diag = max_diag.max(d.abs());
        }
        let scale = max_diag.max(T::ONE);
        // An `H` this close to singular still factors, but its condition
        // (beyond 1e8 in f64) leaves too few digits for the working-set
        // solves: a sweep's rank-3 `H` of size 4 factored with a last pivot
        // of 6.6e-11 (rounding) and came out a wrong `Optimal` (objective
        // −0.825 against −0.879), and the hunt's seed 1735451139347857330
        // (a last pivot of 8e-12) cycled to the cap with `x ≈ 1e14`. It is
        // treated as semidefinite. In `f32` the pivot tolerance (7e-6)
        // already bounds the condition by 1.5e5.
        let pivot_min = settings
            .pivot_tolerance
            .max(sqrt(T::EPSILON).min(T::of(1e-8)))
            * scale;
        self.prox = T::ZERO;
        if regularise
            || linalg::cholesky(
                self.h.as_slice(),
                self.factors.as_mut_slice(),
                n,
                N,
                T::ZERO,
                pivot_min,
            )
            .is_err()
        {
            let delta = relative * scale;
            if !linalg::above(delta, T::ZERO) || !delta.finite() {
                return false;
            }
            // A NaN anywhere in the lower triangle also lands here and fails again.
            if linalg::cholesky(
                self.h.as_slice(),
                self.factors.as_mut_slice(),
                n,
                N,
                delta,
                pivot_min.min(delta * T::of(0.5)),
            )
            .is_err()
            {
                return false;
            }
            self.prox = delta;
            self.prox_relative = relative;
        }
        true
    }

    /// Row norms and the scales violations are compared with. `false` on
    /// a row that is not finite.
    fn measure_rows(&mut self) -> bool {
        let (n, rows) = self.dims();
        // Row norms, column by column so the loop runs down contiguous memory.
        let nrm = &mut self.scale_row.as_mut_slice()[..rows];
        nrm.fill(T::ZERO);
        for c in 0..n {
            for (s, &a) in nrm.iter_mut().zip(col(self.a.as_slice(), M, c, rows)) {
                *s += a * a;
            }
        }
        let tiny = T::EPSILON * T::EPSILON;
        for j in 0..rows {
            let s = crate::scalar::sqrt(self.scale_row[j]);
            if !s.finite() {
                return false;
            }
            self.inv_norm[j] = T::ONE / s.max(tiny);
            // Violations are compared with tol · max(1, |bound|, ‖row‖).
            let mut b = T::ONE.max(s);
            if !unbounded(self.bl[j]) {
                b = b.max(self.bl[j].abs());
            }
            if !unbounded(self.bu[j]) {
                b = b.max(self.bu[j].abs());
            }
            self.scale_row[j] = b;
        }
        true
    }

    fn is_equality_row(&self, j: usize) -> bool {
        matches!(
            (self.bl.get(j), self.bu.get(j), self.soft.get(j)),
            (Some(l), Some(u), Some(r)) if l == u && *r == T::ZERO
        )
    }

    /// The bound `e` of member (id, side) written as `cᵀx ≤ e`.
    fn rhs(&self, id: usize, side: Side) -> T {
        if id < N {
            match side {
                Side::Lower => -self.lb[id],
                Side::Upper | Side::Equal => self.ub[id],
            }
        } else {
            // Row ids are below `N + M`; a stray one reads 0.
            let row = |v: &SVector<T, M>| v.get(id - N).copied().unwrap_or(T::ZERO);
            match side {
                Side::Lower => -row(&self.bl),
                Side::Upper | Side::Equal => row(&self.bu),
            }
        }
    }

    /// The scale violations of constraint (id, side) are measured against.
    fn scale_of(&self, id: usize, side: Side) -> T {
        if id < N {
            let b = if side == Side::Lower {
                self.lb[id]
            } else {
                self.ub[id]
            };
            T::ONE.max(b.abs())
        } else {
            self.scale_row.get(id - N).copied().unwrap_or(T::ONE)
        }
    }

    fn price(&self, id: usize) -> T {
        if id < N {
            T::ZERO
        } else {
            self.soft.get(id - N).copied().unwrap_or(T::ZERO)
        }
    }

    fn set_activity(&mut self, id: usize, a: Activity) {
        if id < N {
            self.ws.bounds[id] = a;
        } else if let Some(r) = self.ws.rows.get_mut(id - N) {
            *r = a;
        }
    }

    /// `geff = glin + Σ_penalised σ ρ a_j`, `v = L⁻¹ geff`, and the members'
    /// `d_k`. `glin` is `g`, or `g − δ x_prev` in proximal rounds.
    fn refresh_linear_term(&mut self) {
        let (n, rows) = self.dims();
        for i in 0..n {
            self.geff[i] = self.g[i] - self.prox * self.x_prev[i];
        }
        for j in 0..rows {
            let sigma = match self.ws.rows[j] {
                Activity::PenalisedUpper => T::ONE,
                Activity::PenalisedLower => -T::ONE,
                _ => continue,
            };
            let w = sigma * self.soft[j];
            for c in 0..n {
                self.geff[c] += w * self.a[(j, c)];
            }
        }
        self.v.copy_from(&self.geff);
        linalg::forward(self.factors.as_slice(), self.v.as_mut_slice(), n, N, 0);
        for k in 0..self.members() {
            let m = col(self.wm.as_slice(), N, k, n);
            self.dw[k] =
                self.rhs(self.w_id[k], self.w_side[k]) + linalg::dot(m, &self.v.as_slice()[..n]);
        }
    }

    /// `tmp = L⁻¹ c` for constraint (id, side). Returns the index of the first
    /// possibly nonzero entry.
    fn constraint_row(&mut self, id: usize, side: Side) {
        let n = self.dims().0;
        let sigma: T = side.sign();
        let t = self.tmp.as_mut_slice();
        t.fill(T::ZERO);
        let start = if id < N {
            t[id] = sigma;
            id
        } else {
            let j = id - N;
            let a = self.a.as_slice();
            for (c, tc) in t.iter_mut().enumerate().take(n) {
                *tc = sigma * a.get(c * M + j).copied().unwrap_or(T::ZERO);
            }
            0
        };
        linalg::forward(self.factors.as_slice(), t, n, N, start);
    }

    /// Tries to append constraint (id, side) with multiplier `lam0` to the
    /// working set.
    fn push(&mut self, id: usize, side: Side, lam0: T, pivot_tol: T) -> Push {
        let (n, k) = (self.dims().0, self.members());
        self.constraint_row(id, side);
        let m = &self.tmp.as_slice()[..n];
        let kjj = linalg::dot(m, m);
        // tmp2 = M_W m, then the forward solve gives l' = D l.
        for i in 0..k {
            self.tmp2[i] = linalg::dot(col(self.wm.as_slice(), N, i, n), m);
        }
        linalg::unit_forward_t(self.factors.as_slice(), self.tmp2.as_mut_slice(), k, N);
        let mut d_new = kjj;
        for i in 0..k {
            let lp = self.tmp2[i];
            let l = lp / self.diag[i];
            d_new -= l * lp;
            self.tmp2[i] = l;
        }
        let dependent =
            k >= n || !linalg::above(d_new, pivot_tol * kjj) || !linalg::above(kjj, T::ZERO);
        self.dependence_residual = if k >= n || !linalg::above(kjj, T::ZERO) {
            T::ZERO
        } else {
            d_new / kjj
        };
        if dependent {
            linalg::unit_backward_t(self.factors.as_slice(), self.tmp2.as_mut_slice(), k, N);
            return Push::Dependent;
        }
        let dk = self.rhs(id, side) + linalg::dot(m, &self.v.as_slice()[..n]);
        if let Some(dst) = self.wm.as_mut_slice().get_mut(k * N..k * N + n) {
            dst.copy_from_slice(m);
        }
        if let Some(dst) = self.factors.as_mut_slice().get_mut(k * N..k * N + k) {
            dst.copy_from_slice(&self.tmp2.as_slice()[..k]);
        }
        self.diag[k] = d_new;
        self.w_id[k] = id;
        self.w_side[k] = side;
        self.lam[k] = lam0;
        self.dw[k] = dk;
        self.wlen = k + 1;
        self.set_activity(
            id,
            match side {
                Side::Lower => Activity::Lower,
                Side::Upper | Side::Equal => Activity::Upper,
            },
        );
        Push::Added
    }

    /// Removes member `p`; its multiplier has reached zero (`Exit::Inactive`)
    /// or its price (`Exit::Penalised`).
    fn remove(&mut self, p: usize, exit: Exit) {
        let k = self.members();
        if p >= k {
            return;
        }
        let (id, side) = (self.w_id[p], self.w_side[p]);
        linalg::ldl_delete(
            self.factors.as_mut_slice(),
            self.diag.as_mut_slice(),
            k,
            p,
            N,
            self.work.as_mut_slice(),
            self.work2.as_mut_slice(),
        );
        // Columns p + 1..k move down one.
        if let Some(span) = self.wm.as_mut_slice().get_mut(p * N..k * N) {
            if N <= span.len() {
                span.copy_within(N.., 0);
            }
        }
        for i in p..k - 1 {
            self.w_id[i] = self.w_id[i + 1];
            self.w_side[i] = self.w_side[i + 1];
            self.lam[i] = self.lam[i + 1];
            self.dw[i] = self.dw[i + 1];
        }
        self.wlen = k - 1;
        match exit {
            Exit::Inactive => self.set_activity(id, Activity::Inactive),
            Exit::Penalised => {
                self.set_activity(
                    id,
                    if side == Side::Lower {
                        Activity::PenalisedLower
                    } else {
                        Activity::PenalisedUpper
                    },
                );
                self.refresh_linear_term();
            }
        }
    }

    /// Puts equalities, then the warm-start guess, into the working set.
    fn build_working_set(&mut self, settings: &QpSettings<T>) -> Result<(), Stop> {
        let (n, rows) = self.dims();
        let tol = settings.pivot_tolerance;
        // Penalised guesses first: they only shift the linear term.
        for j in 0..rows {
            let keep = self.soft[j] > T::ZERO
                && match self.ws.rows[j] {
                    Activity::PenalisedLower => !unbounded(self.bl[j]),
                    Activity::PenalisedUpper => !unbounded(self.bu[j]),
                    _ => false,
                };
            if !keep
                && matches!(
                    self.ws.rows[j],
                    Activity::PenalisedLower | Activity::PenalisedUpper
                )
            {
                self.ws.rows[j] = Activity::Inactive;
            }
        }
        for i in n..N {
            self.ws.bounds[i] = Activity::Inactive;
        }
        for j in rows..M {
            self.ws.rows[j] = Activity::Inactive;
        }
        self.refresh_linear_term();
        // Equalities, so that none is dropped as dependent on a guessed row.
        for i in 0..n {
            if self.lb[i] == self.ub[i] {
                self.ws.bounds[i] = Activity::Inactive;
                let _ = self.push(i, Side::Equal, T::ZERO, tol);
            }
        }
        for j in 0..rows {
            if self.is_equality_row(j) {
                self.ws.rows[j] = Activity::Inactive;
                let _ = self.push(N + j, Side::Equal, T::ZERO, tol);
            }
        }
        if !settings.warm_start {
            return Ok(());
        }
        for i in 0..n {
            if self.lb[i] == self.ub[i] {
                continue;
            }
            let side = match self.ws.bounds[i] {
                Activity::Lower if !unbounded(self.lb[i]) => Some(Side::Lower),
                Activity::Upper if !unbounded(self.ub[i]) => Some(Side::Upper),
                _ => None,
            };
            self.ws.bounds[i] = Activity::Inactive;
            if let Some(side) = side {
                let _ = self.push(i, side, T::ZERO, tol);
            }
        }
        for j in 0..rows {
            if self.is_equality_row(j) {
                continue;
            }
            let side = match self.ws.rows[j] {
                Activity::Lower if !unbounded(self.bl[j]) => Some(Side::Lower),
                Activity::Upper if !unbounded(self.bu[j]) => Some(Side::Upper),
                Activity::PenalisedLower | Activity::PenalisedUpper => continue,
                _ => None,
            };
            self.ws.rows[j] = Activity::Inactive;
            if let Some(side) = side {
                let _ = self.push(N + j, side, T::ZERO, tol);
            }
        }
        Ok(())
    }

    /// Runs the active-set loop, repeated as proximal-point rounds when `H`
    /// needed regularising.
    ///
    /// On a fixed working set a round contracts the error by `δ / (μ + δ)`
    /// along an eigenvector of curvature `μ`: directions of zero curvature
    /// pinned by constraints settle at once, but a small nonzero `μ` (an `H`
    /// with eigenvalues `1, 1e-5, 0`) needs thousands of rounds at `δ = 1e-3`.
    /// So when a round has not halved the step, `δ` drops tenfold (not below
    /// `ε^(1/3)`, where the rounds lose the digits the tolerances need) and
    /// the working set is rebuilt on the new factor.
    fn proximal_loop(&mut self, settings: &QpSettings<T>, info: &mut QpInfo<T>) -> Stop {
        let n = self.dims().0;
        let floor = powf(T::EPSILON, T::of(1.0 / 3.0)).min(settings.regularization);
        let mut last_step = T::MAX;
        loop {
            info.proximal_rounds = info.proximal_rounds.saturating_add(1);
            let stop = self.active_set(settings, &mut info.iterations);
            // A set-aside constraint found violated ends the solve only at
            // the fixed point: before it, the next round moves `x` on (the
            // hunt's seed 7573761496629228533 stopped in round one, 2.2e-8
            // outside a row, on a vertex whose multipliers were 6e5).
            if self.prox == T::ZERO || !matches!(stop, Stop::Optimal | Stop::SetAsideViolated) {
                return stop;
            }
            let mut step = T::ZERO;
            let mut size = T::ONE;
            for i in 0..n {
                step = step.max((self.x[i] - self.x_prev[i]).abs());
                size = size.max(self.g[i].abs());
            }
            // The stationarity residual of the original problem is δ·(x − x_prev).
            if self.prox * step <= settings.primal_tolerance * size {
                return stop;
            }
            if info.iterations >= settings.max_iterations {
                return Stop::Limit;
            }
            self.x_prev.copy_from(&self.x);
            let slow = step > T::of(0.5) * last_step;
            last_step = step;
            let lower = self.prox_relative * T::of(0.1);
            if slow && lower >= floor && self.rebuild_with(settings, lower) {
                continue;
            }
            self.refresh_linear_term();
            // The multipliers stay feasible; the next round restarts from them.
        }
    }

    /// Refactors with the relative proximal weight `relative` and rebuilds
    /// the current working set on it (multipliers from zero, which is dual
    /// feasible). `false`, with nothing changed, if the factor fails.
    fn rebuild_with(&mut self, settings: &QpSettings<T>, relative: T) -> bool {
        let (prox, prox_relative) = (self.prox, self.prox_relative);
        if !self.factor_with(settings, true, relative) {
            // The old factor was overwritten: restore it.
            let restored = self.factor_with(settings, true, prox_relative);
            debug_assert!(restored && self.prox == prox);
            return false;
        }
        for k in 0..self.members() {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let a = match side {
                Side::Upper => Activity::Upper,
                Side::Lower | Side::Equal => Activity::Lower,
            };
            self.set_activity(id, a);
        }
        self.wlen = 0;
        let warm = QpSettings {
            warm_start: true,
            ..*settings
        };
        self.build_working_set(&warm).is_ok()
    }

    /// Whether the pivots `D` of the working set's `L D Lᵀ` spread by more
    /// than `ε^(-1/4)`. The spread is a lower estimate of the condition of
    /// `M_W M_Wᵀ`, and an unrefined `λ*` (hence `x`) carries an error of about
    /// that condition times `ε`: beyond this spread that error passes
    /// `ε^(3/4)` (f64 ≈ 2e-12), the accuracy the tolerances assume. Measured
    /// on the counterexample of the warm-start property test
    /// (`warm_start_regression_seed_6572697040831511955`): unrefined, cold and
    /// warm solves on the same working set differed by 1.7e-8 in `x` and
    /// 6e-8 relative in the objective; refined, by 4e-12.
    fn pivots_spread(&self, k: usize) -> bool {
        let (mut lo, mut hi) = (T::MAX, T::ZERO);
        for d in self.diag.iter().take(k) {
            let d = d.abs();
            lo = lo.min(d);
            hi = hi.max(d);
        }
        k > 0 && lo < hi * sqrt(sqrt(T::EPSILON))
    }

    /// One step of iterative refinement of `λ*`: the residual
    /// `-d - M_W (M_Wᵀ λ*)` is formed from the rows of `M_W` themselves, so
    /// it does not inherit the squared conditioning of `M_W M_Wᵀ`; it is
    /// also the violation of the working-set constraints at the resulting `x`.
    fn refine_lam_star(&mut self) {
        let (n, k) = (self.dims().0, self.members());
        let u = &mut self.work.as_mut_slice()[..n];
        u.fill(T::ZERO);
        for i in 0..k {
            linalg::axpy(self.lam_star[i], col(self.wm.as_slice(), N, i, n), u);
        }
        for i in 0..k {
            let m = col(self.wm.as_slice(), N, i, n);
            self.work2[i] = -self.dw[i] - linalg::dot(m, &self.work.as_slice()[..n]);
        }
        linalg::unit_forward_t(self.factors.as_slice(), self.work2.as_mut_slice(), k, N);
        for i in 0..k {
            self.work2[i] /= self.diag[i];
        }
        linalg::unit_backward_t(self.factors.as_slice(), self.work2.as_mut_slice(), k, N);
        for i in 0..k {
            self.lam_star[i] += self.work2[i];
        }
    }

    /// `x = -L⁻ᵀ (v + M_Wᵀ λ)` and `A x`.
    fn primal_from_dual(&mut self) {
        let (n, rows) = self.dims();
        let members = self.members();
        let t = &mut self.tmp.as_mut_slice()[..n];
        t.copy_from_slice(&self.v.as_slice()[..n]);
        for k in 0..members {
            linalg::axpy(self.lam[k], col(self.wm.as_slice(), N, k, n), t);
        }
        linalg::backward(self.factors.as_slice(), self.tmp.as_mut_slice(), n, N);
        for i in 0..n {
            self.x[i] = -self.tmp[i];
        }
        let ax = &mut self.ax.as_mut_slice()[..rows];
        ax.fill(T::ZERO);
        for c in 0..n {
            let xc = self.x[c];
            if xc != T::ZERO {
                linalg::axpy(xc, col(self.a.as_slice(), M, c, rows), ax);
            }
        }
    }

    /// The most violated constraint outside the working set (or penalised
    /// soft row paying for nothing), by distance `violation / ‖row‖`.
    fn most_violated(&self, tol: T) -> Option<Entering<T>> {
        let mut best: Option<Entering<T>> = None;
        let mut best_measure = T::ZERO;
        for i in 0..self.dims().0 {
            if self.ws.bounds[i] != Activity::Inactive || self.skip_bounds[i] {
                continue;
            }
            let xi = self.x[i];
            let (lo, hi) = (self.lb[i], self.ub[i]);
            let scale_lo = T::ONE.max(lo.abs());
            let scale_hi = T::ONE.max(hi.abs());
            let (viol, side, sc) = if !unbounded(lo) && lo - xi > T::ZERO {
                (lo - xi, Side::Lower, scale_lo)
            } else if !unbounded(hi) && xi - hi > T::ZERO {
                (xi - hi, Side::Upper, scale_hi)
            } else {
                continue;
            };
            if viol > tol * sc && viol > best_measure {
                best_measure = viol;
                best = Some(Entering {
                    id: i,
                    side,
                    lam: T::ZERO,
                    dir: T::ONE,
                    viol: viol / sc,
                });
            }
        }
        for j in 0..self.dims().1 {
            if self.skip_rows[j] {
                continue;
            }
            let r = self.ax[j];
            let (lo, hi) = (self.bl[j], self.bu[j]);
            let (viol, side, lam, dir) = match self.ws.rows[j] {
                Activity::Inactive => {
                    if !unbounded(lo) && lo - r > T::ZERO {
                        (lo - r, Side::Lower, T::ZERO, T::ONE)
                    } else if !unbounded(hi) && r - hi > T::ZERO {
                        (r - hi, Side::Upper, T::ZERO, T::ONE)
                    } else {
                        continue;
                    }
                }
                // Paying the full price while strictly satisfied: the
                // multiplier should come down from ρ.
                Activity::PenalisedLower => (r - lo, Side::Lower, self.soft[j], -T::ONE),
                Activity::PenalisedUpper => (hi - r, Side::Upper, self.soft[j], -T::ONE),
                Activity::Lower | Activity::Upper => continue,
            };
            if viol > tol * self.scale_row[j] {
                let measure = viol * self.inv_norm[j];
                if measure > best_measure {
                    best_measure = measure;
                    best = Some(Entering {
                        id: N + j,
                        side,
                        lam,
                        dir,
                        viol: viol / self.scale_row[j],
                    });
                }
            }
        }
        best
    }

    /// Whether a hard member of the working set is violated by more than
    /// `tol` times its scale (relative like the other tolerances) at the
    /// current `x` and `A x`.
    fn members_violated(&self, tol: T) -> bool {
        let (n, rows) = self.dims();
        (0..self.members()).any(|k| {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let value = if id < n {
                self.x[id]
            } else if id >= N && id - N < rows {
                if self.soft[id - N] > T::ZERO {
                    return false;
                }
                self.ax[id - N]
            } else {
                return false;
            };
            let bound = match side {
                Side::Lower => -self.rhs(id, side),
                Side::Upper | Side::Equal => self.rhs(id, side),
            };
            let excess = match side {
                Side::Lower => bound - value,
                Side::Upper => value - bound,
                Side::Equal => (value - bound).abs(),
            };
            // NaN compares false: such an `x` fails elsewhere.
            excess > tol * self.scale_of(id, side)
        })
    }

    /// Lets every set-aside constraint compete again.
    fn clear_set_aside(&mut self) {
        self.skip_bounds = [false; N];
        self.skip_rows = [false; M];
        self.set_aside = false;
    }

    /// How often constraint `id` was picked to enter in this solve.
    fn entries(&self, id: usize) -> u8 {
        if id < N {
            self.entry_bounds[id]
        } else {
            self.entry_rows.get(id - N).copied().unwrap_or(0)
        }
    }

    fn count_entry(&mut self, id: usize) {
        let c = if id < N {
            self.entry_bounds.get_mut(id)
        } else {
            self.entry_rows.get_mut(id - N)
        };
        if let Some(c) = c {
            *c = c.saturating_add(1);
        }
    }

    /// Leaves `enter` out for the rest of the solve (`check_skipped` looks at
    /// it again at the end).
    fn skip(&mut self, enter: &Entering<T>) {
        self.set_aside = true;
        let skipped = if enter.id < N {
            self.skip_bounds.get_mut(enter.id)
        } else {
            self.skip_rows.get_mut(enter.id - N)
        };
        if let Some(s) = skipped {
            *s = true;
        }
        if enter.dir < T::ZERO {
            // Back to paying the price it paid before.
            let a = if enter.side == Side::Lower {
                Activity::PenalisedLower
            } else {
                Activity::PenalisedUpper
            };
            self.set_activity(enter.id, a);
            self.refresh_linear_term();
        }
    }

    /// `Optimal` unless a constraint left out as noise ended up violated by
    /// more than the infeasibility tolerance.
    fn check_skipped(&self, tol: T) -> Stop {
        for i in 0..self.dims().0 {
            if self.skip_bounds[i] {
                let (lo, hi, x) = (self.lb[i], self.ub[i], self.x[i]);
                let viol = (lo - x).max(x - hi);
                if viol > tol * T::ONE.max(lo.abs()).max(hi.abs()) {
                    return Stop::SetAsideViolated;
                }
            }
        }
        for j in 0..self.dims().1 {
            if self.skip_rows[j] && self.soft[j] == T::ZERO {
                let r = self.ax[j];
                let mut viol = T::ZERO;
                if !unbounded(self.bl[j]) {
                    viol = viol.max(self.bl[j] - r);
                }
                if !unbounded(self.bu[j]) {
                    viol = viol.max(r - self.bu[j]);
                }
                if viol > tol * self.scale_row[j] {
                    return Stop::SetAsideViolated;
                }
            }
        }
        Stop::Optimal
    }

    /// Dual step along the null direction when `enter` is dependent on the
    /// working set (`tmp2` holds `z`). Returns `Ok(true)` if `enter` is still
    /// waiting to enter, `Ok(false)` if it reached a bound itself.
    fn null_step(
        &mut self,
        enter: &mut Entering<T>,
        infeasibility_tolerance: T,
        dual_tolerance: T,
        last_swap: &mut SwapMemory,
        primal_tolerance: T,
    ) -> Result<bool, Stop> {
        let k = self.members();
        // A barely violated constraint that depends on the working set and
        // keeps coming back sits on a degenerate vertex: acting on it only
        // trades one rounding error for another, and such trades can cycle
        // through any number of rows. "Barely" is ten times the primal
        // tolerance, and after six entries (a cycle) what the end accepts
        // of a set-aside constraint (`infeasibility_tolerance`): the hunt's
        // seed 7742219847195622137 cycled forever on a row violated by
        // 1.9e-9 that entered with a multiplier of 7e6 and left on the next
        // step. (Applied from the third entry, the wider threshold cost
        // f32 accuracy at the SMPC's sizes.)
        let entries = self.entries(enter.id);
        let barely = if entries >= 6 {
            infeasibility_tolerance.max(T::of(10.0) * primal_tolerance)
        } else {
            T::of(10.0) * primal_tolerance
        };
        if entries >= 3 && enter.viol <= barely {
            self.skip(enter);
            *last_swap = None;
            return Ok(false);
        }
        // Ratio test in two passes (Harris): the longest step that keeps
        // every multiplier within its box relaxed by the dual tolerance,
        // then, among the members that block within it, the one with the
        // steepest change, which keeps degenerate steps well conditioned.
        let mut t_relaxed = T::MAX;
        for i in 0..k {
            if self.w_side[i] == Side::Equal {
                continue;
            }
            let dl = -enter.dir * self.tmp2[i];
            let rho = self.price(self.w_id[i]);
            if dl < -T::EPSILON {
                t_relaxed = t_relaxed.min((self.lam[i] + dual_tolerance) / -dl);
            } else if rho > T::ZERO && dl > T::EPSILON {
                t_relaxed = t_relaxed.min((rho - self.lam[i] + dual_tolerance) / dl);
            }
        }
        let mut t_best = T::MAX;
        let mut steepest = T::ZERO;
        let mut blocker: Option<(usize, Exit)> = None;
        for i in 0..k {
            if self.w_side[i] == Side::Equal {
                continue;
            }
            let dl = -enter.dir * self.tmp2[i];
            let rho = self.price(self.w_id[i]);
            let (t, exit) = if dl < -T::EPSILON {
                (self.lam[i] / -dl, Exit::Inactive)
            } else if rho > T::ZERO && dl > T::EPSILON {
                ((rho - self.lam[i]) / dl, Exit::Penalised)
            } else {
                continue;
            };
            if t <= t_relaxed && dl.abs() > steepest {
                steepest = dl.abs();
                t_best = t;
                blocker = Some((i, exit));
            }
        }
        let rho_j = self.price(enter.id);
        // A hard constraint entering from zero has no limit of its own.
        let own_limit = if enter.dir < T::ZERO {
            Some(enter.lam)
        } else if rho_j > T::ZERO {
            Some(rho_j - enter.lam)
        } else {
            None
        };
        let own_blocks = matches!(own_limit, Some(l) if l <= t_best);
        if let (true, Some(l)) = (own_blocks, own_limit) {
            t_best = l;
        }
        // A violation that does not stand out from the rounding noise on the
        // terms the ray sums (about ε Σ |z_k| scale_k) proves nothing, and
        // a zero-length step on it is how degenerate vertices cycle, above
        // all in f32: such a constraint is left out for the rest of the
        // solve (`check_skipped` looks at it again at the end).
        let unblocked = blocker.is_none() && !own_blocks;
        // Swapping straight back what the previous null step swapped is a
        // pair of (nearly) parallel rows trading places on rounding noise.
        let swap_back = match (blocker, *last_swap) {
            (Some((i, _)), Some((entered, removed))) => {
                !own_blocks
                    && removed == (enter.id, enter.side)
                    && self.w_id.get(i).copied().zip(self.w_side.get(i).copied()) == Some(entered)
            }
            _ => false,
        };
        if swap_back {
            self.skip(enter);
            *last_swap = None;
            return Ok(false);
        }
        if unblocked || t_best <= T::EPSILON {
            let own_scale = self.scale_of(enter.id, enter.side);
            let mut terms = own_scale;
            for i in 0..k {
                terms += self.tmp2[i].abs() * self.scale_of(self.w_id[i], self.w_side[i]);
            }
            if enter.viol * own_scale <= infeasibility_tolerance * terms {
                self.skip(enter);
                return Ok(false);
            }
            if unblocked {
                // A ray proves infeasibility only if the row truly depends
                // on the working set. One that passed the dependence test
                // only by its threshold (squared residual `ε^(3/4)` of its
                // norm, far above rounding) enters as independent instead:
                // the hunt's seed 11090439122519501238, a feasible problem
                // with an `H` of eigenvalues down to 3e-6, was called
                // infeasible on such a row.
                let exact = T::of(64.0) * T::EPSILON;
                if self.dependence_residual > exact
                    && matches!(
                        self.push(enter.id, enter.side, enter.lam, T::ZERO),
                        Push::Added
                    )
                {
                    *last_swap = None;
                    return Ok(false);
                }
                return Err(Stop::Infeasible);
            }
        }
        let t = t_best.max(T::ZERO);
        if !t.finite() {
            return Err(Stop::Failure);
        }
        for i in 0..k {
            let dl = -enter.dir * self.tmp2[i];
            self.lam[i] += t * dl;
        }
        enter.lam += enter.dir * t;
        if own_blocks {
            *last_swap = None;
            if enter.dir > T::ZERO {
                // Reached its price: penalised from now on.
                let a = if enter.side == Side::Lower {
                    Activity::PenalisedLower
                } else {
                    Activity::PenalisedUpper
                };
                self.set_activity(enter.id, a);
                self.refresh_linear_term();
            } else {
                self.set_activity(enter.id, Activity::Inactive);
            }
            return Ok(false);
        }
        // `i < k ≤ N`: the filter only shows the optimiser so.
        if let Some((i, exit)) = blocker.filter(|&(i, _)| i < N) {
            if exit == Exit::Inactive {
                if let Some(l) = self.lam.get_mut(i) {
                    *l = T::ZERO;
                }
            }
            *last_swap = Some(((enter.id, enter.side), (self.w_id[i], self.w_side[i])));
            self.remove(i, exit);
        }
        Ok(true)
    }

    /// The active-set iterations from the current working set and
    /// multipliers.
    fn active_set(&mut self, settings: &QpSettings<T>, iterations: &mut u16) -> Stop {
        let mut entering: Option<Entering<T>> = None;
        let mut last_swap: SwapMemory = None;
        let mut fresh = true;
        let mut readmissions = 0u8;
        let dual_tol = settings.dual_tolerance;
        loop {
            if *iterations >= settings.max_iterations {
                // The multipliers are feasible, so x is a meaningful iterate.
                self.primal_from_dual();
                return Stop::Limit;
            }
            *iterations += 1;
            if let Some(mut enter) = entering.take() {
                match self.push(enter.id, enter.side, enter.lam, settings.pivot_tolerance) {
                    // Only a swap straight back counts as one; anything else
                    // in between clears the memory.
                    Push::Added if fresh => last_swap = None,
                    Push::Added => {}
                    Push::Dependent => match self.null_step(
                        &mut enter,
                        settings.infeasibility_tolerance,
                        settings.dual_tolerance,
                        &mut last_swap,
                        settings.primal_tolerance,
                    ) {
                        Ok(true) => {
                            entering = Some(enter);
                            fresh = false;
                            continue;
                        }
                        Ok(false) => continue,
                        Err(stop) => {
                            self.primal_from_dual();
                            return stop;
                        }
                    },
                }
            }
            // λ* of the equality-constrained dual subproblem on W.
            let k = self.members();
            for i in 0..k {
                self.lam_star[i] = -self.dw[i];
            }
            linalg::unit_forward_t(self.factors.as_slice(), self.lam_star.as_mut_slice(), k, N);
            for i in 0..k {
                self.lam_star[i] /= self.diag[i];
            }
            linalg::unit_backward_t(self.factors.as_slice(), self.lam_star.as_mut_slice(), k, N);
            // H + δI with a small δ is ill-conditioned, hence M_W too; and a
            // working set whose pivots spread widely has lost the digits that
            // `x` needs (the error of λ* grows with the pivot spread, which
            // estimates the condition of M_W M_Wᵀ), so it is refined even in
            // f64. The check is O(|W|); well-conditioned sets skip the step.
            let steps = if self.prox > T::ZERO {
                settings.refinement_steps.max(REFINEMENT_STEPS_PROXIMAL)
            } else if self.set_aside {
                settings.refinement_steps.max(REFINEMENT_STEPS_DEGENERATE)
            } else if self.pivots_spread(k) {
                settings.refinement_steps.max(1)
            } else {
                settings.refinement_steps
            };
            for _ in 0..steps {
                self.refine_lam_star();
            }
            // Longest step towards λ* that keeps every multiplier in its box.
            let mut t_best = T::ONE;
            let mut blocker: Option<(usize, Exit)> = None;
            for i in 0..k {
                let ls = self.lam_star[i];
                if !ls.finite() {
                    self.primal_from_dual();
                    return Stop::Failure;
                }
                if self.w_side[i] == Side::Equal {
                    continue;
                }
                let l = self.lam[i];
                let rho = self.price(self.w_id[i]);
                if ls < -dual_tol {
                    let t = l / (l - ls);
                    if t < t_best {
                        t_best = t;
                        blocker = Some((i, Exit::Inactive));
                    }
                } else if rho > T::ZERO && ls > rho + dual_tol {
                    let t = (rho - l) / (ls - l);
                    if t < t_best {
                        t_best = t;
                        blocker = Some((i, Exit::Penalised));
                    }
                }
            }
            // `p < k ≤ N`: the filter only shows the optimiser so.
            match blocker.filter(|&(p, _)| p < N) {
                Some((p, exit)) => {
                    let t = t_best.max(T::ZERO);
                    for i in 0..k {
                        let l = self.lam[i];
                        self.lam[i] = l + t * (self.lam_star[i] - l);
                    }
                    if exit == Exit::Inactive {
                        self.lam[p] = T::ZERO;
                    }
                    self.remove(p, exit);
                    last_swap = None;
                }
                None => {
                    self.lam.as_mut_slice()[..k].copy_from_slice(&self.lam_star.as_slice()[..k]);
                    self.primal_from_dual();
                    if !self.x.iter().take(self.n).all(|v| v.finite()) {
                        return Stop::Failure;
                    }
                    let mut next = self.most_violated(settings.primal_tolerance);
                    if next.is_none() {
                        let stop = self.check_skipped(settings.infeasibility_tolerance);
                        if matches!(stop, Stop::SetAsideViolated) && readmissions < MAX_READMISSIONS
                        {
                            // A constraint set aside as rounding noise is
                            // violated at this stationary point after all
                            // (in proximal rounds `x` moves on after it was
                            // set aside): let every set-aside constraint
                            // compete again before giving up.
                            readmissions += 1;
                            self.clear_set_aside();
                            next = self.most_violated(settings.primal_tolerance);
                        }
                        if next.is_none() {
                            return stop;
                        }
                    }
                    match next {
                        None => return Stop::Failure,
                        Some(enter) => {
                            if enter.dir < T::ZERO {
                                // Leaves the penalised set before entering W.
                                self.set_activity(enter.id, Activity::Inactive);
                                self.refresh_linear_term();
                            }
                            self.count_entry(enter.id);
                            entering = Some(enter);
                            fresh = true;
                        }
                    }
                }
            }
        }
    }

    /// Multipliers, objective and working-set record of the final iterate.
    fn finish(&mut self, info: &mut QpInfo<T>) {
        let (n, rows) = self.dims();
        self.row_y.fill(T::ZERO);
        self.bound_z.fill(T::ZERO);
        for k in 0..self.members() {
            let (id, side) = (self.w_id[k], self.w_side[k]);
            let y = side.sign::<T>() * self.lam[k];
            if id < N {
                self.bound_z[id] = y;
            } else if let Some(r) = self.row_y.get_mut(id - N) {
                *r = y;
            }
            if side == Side::Equal && self.lam[k] < T::ZERO {
                self.set_activity(id, Activity::Lower);
            }
        }
        let mut obj = T::ZERO;
        for j in 0..rows {
            match self.ws.rows[j] {
                Activity::PenalisedUpper => self.row_y[j] = self.soft[j],
                Activity::PenalisedLower => self.row_y[j] = -self.soft[j],
                _ => {}
            }
            let rho = self.soft[j];
            if rho > T::ZERO {
                let r = self.ax[j];
                let mut viol = T::ZERO;
                if !unbounded(self.bu[j]) {
                    viol = viol.max(r - self.bu[j]);
                }
                if !unbounded(self.bl[j]) {
                    viol = viol.max(self.bl[j] - r);
                }
                obj += rho * viol;
            }
        }
        // ½ xᵀHx + gᵀx with the full H as given.
        for c in 0..n {
            let hx = linalg::dot(col(self.h.as_slice(), N, c, n), &self.x.as_slice()[..n]);
            obj += self.x[c] * (T::of(0.5) * hx + self.g[c]);
        }
        info.active = u16::try_from(self.wlen).unwrap_or(u16::MAX);
        info.objective = obj;
        if !obj.finite() && info.status != QpStatus::NumericalFailure {
            info.status = QpStatus::NumericalFailure;
        }
        if info.status == QpStatus::NumericalFailure {
            self.clear_warm_start();
        }
    }
}

#[cfg(test)]
mod tests;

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
//!   iterations confirm it; the guesses its first subproblems reject (a
//!   negative multiplier while every multiplier is still zero) leave
//!   together, in one iteration;
//! * far from the solution (a cold start, a guess whose plan changed its
//!   mind, a saturated plan with most variables at their limits) the
//!   simple bounds violated at a stationary point enter together with the
//!   constraint it picks, and those the subproblem rejects leave together
//!   before the first step: one iteration where one per bound would be;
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
//! far above the objective). Degenerate vertices (duplicate rows, more tight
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
//! substitution at each stationary point. `A x` runs over each column's
//! nonzero span only, measured with the row norms (the SMPC's causal rows
//! leave a third of `A` zero). Setup is one Cholesky
//! (`n³/6`) plus the row norms; a warm start appends each guessed
//! constraint (`≈ n²/2 + |W| n` each), which is where a warm solve spends
//! about half its time. Rows whose leading entries are zero are cheaper to
//! append (the solve skips them), so ordering the SMPC's variables with the
//! last stage first (a stage-`k` row then has its nonzeros at the end)
//! makes appending it cost about `(2k + 2)²/2` instead of `n²/2`.
//! On the host (`infeat-sim bench qp`, 400 condensed MPC QPs with `n = 60`
//! and 90–180 rows) a warm-started solve takes a median of about 20 µs and
//! one iteration, a cold one about 25 µs and 3.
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

// The rooms of one algorithm, each using only those listed after it:
// `solve` (the entry points and results) → `prox` (the proximal outer
// loop) → `active_set` (the dual active-set loop) → `degenerate` (null
// steps, set-aside rows) → `working_set` (adding and removing constraints)
// → `factor` (the factors and the solves with them) → `constraints`
// (lookups and violations by id) → `workspace` (the struct and its sizes)
// → `settings`, `types`, `linalg`.
mod active_set;
mod constraints;
mod degenerate;
mod factor;
mod linalg;
mod prox;
mod settings;
mod solve;
mod types;
mod working_set;
mod workspace;

pub use settings::QpSettings;
pub use types::{Activity, QpError, QpInfo, QpStatus, WorkingSet};
pub use workspace::DenseQp;

#[cfg(test)]
mod tests;

//! [`DenseQp`]: the problem data and the whole solver workspace in one
//! caller-owned struct of fixed capacity, the sizes in use, and the working
//! set kept between solves for a warm start.

use nalgebra::{SMatrix, SVector};

use super::types::{Activity, QpError, Side, WorkingSet};
use crate::scalar::{filled, zeros, Scalar};

/// A dense convex QP of at most `N` variables and `M` general rows, with its
/// solver workspace. See the [module docs](crate::qp) for the problem and method.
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

    pub(super) n: usize,
    pub(super) rows: usize,
    /// Both triangular factors in one square, since their triangles are
    /// disjoint: on and below the diagonal the Cholesky factor `L` of `H`
    /// (or `H + δI`); strictly above it the unit lower factor of
    /// `M_W Mᵀ_W`, transposed (column `k` holds row `k` of that factor,
    /// entries `0..k`). `linalg`'s kernels read and write only their own
    /// triangle. (One `N × N` less: 14 kB of the `f32` controller.)
    pub(super) factors: SMatrix<T, N, N>,
    /// The rows that enter with the bounds ([`DenseQp::set_bulk_rows`]).
    pub(super) bulk_rows: core::ops::Range<u16>,
    /// Column k: `m_k = L⁻¹ c_k` of working-set member k. Every solve
    /// rebuilds it from an empty working set, so between solves it is a
    /// caller's scratch ([`Self::hessian_and_scratch`]).
    pub(super) wm: SMatrix<T, N, N>,
    pub(super) diag: SVector<T, N>,
    pub(super) lam: SVector<T, N>,
    pub(super) lam_star: SVector<T, N>,
    /// `d_k = e_k + m_kᵀ v` per member.
    pub(super) dw: SVector<T, N>,
    pub(super) w_id: [usize; N],
    pub(super) w_side: [Side; N],
    pub(super) wlen: usize,
    /// `L⁻¹ geff`, `geff` being `g` shifted by the penalised soft rows
    /// (and the proximal term).
    pub(super) v: SVector<T, N>,
    pub(super) x: SVector<T, N>,
    pub(super) prox: T,
    /// Squared residual of the last row `push` tested, relative to its
    /// squared norm (`0` when it could not be tested).
    pub(super) dependence_residual: T,
    /// `prox / max(1, max H_ii)`.
    pub(super) prox_relative: T,
    /// `factors` holds the Cholesky factor of `h + prox·I` for the current
    /// `n`: set by a successful factorisation, cleared by a failed one and
    /// by a change of size. [`DenseQp::solve_same_hessian`] reuses it.
    pub(super) hessian_factored: bool,
    pub(super) tmp: SVector<T, N>,
    pub(super) tmp2: SVector<T, N>,
    pub(super) work: SVector<T, N>,
    pub(super) work2: SVector<T, N>,
    pub(super) ax: SVector<T, M>,
    /// Per column of `A`, the rows `col_lo..col_hi` outside which it is
    /// zero, measured with the row norms at the start of each solve: the
    /// SMPC's rows are causal (a stage's row touches only the stages before
    /// it, a channel's rate rows only that channel), so `A x`, computed at
    /// every stationary point, skips a third of `A`.
    pub(super) col_lo: [u16; N],
    pub(super) col_hi: [u16; N],
    pub(super) scale_row: SVector<T, M>,
    /// During a solve, each row's `1 / ‖a_j‖` (set by `measure_rows`);
    /// after it, the row multipliers (set by `finish`). One vector for
    /// both, since the solve reads the norms only before it finishes.
    pub(super) row_y: SVector<T, M>,
    /// During a solve, the proximal centre `x_prev`; after it, the bound
    /// multipliers (set by `finish`), as [`Self::row_y`] is both.
    pub(super) bound_z: SVector<T, N>,
    pub(super) ws: WorkingSet<N, M>,
    /// Constraints whose only infeasibility proof was below the noise floor.
    pub(super) skip_bounds: [bool; N],
    pub(super) skip_rows: [bool; M],
    /// Whether any constraint is set aside (the vertex is degenerate).
    pub(super) set_aside: bool,
    /// Times each constraint was picked to enter in this solve.
    pub(super) entry_bounds: [u8; N],
    pub(super) entry_rows: [u8; M],
    /// The work this solve has done so far, in the units of
    /// [`QpSettings::max_work`](crate::qp::QpSettings::max_work).
    pub(super) spent: u32,
    /// What of it came before the first iteration: the factorisation
    /// and the warm start's rebuild.
    pub(super) setup_spent: u32,
}

impl<T: Scalar, const N: usize, const M: usize> Default for DenseQp<T, N, M> {
    fn default() -> Self {
        Self::new()
    }
}

/// The work model of [`QpSettings::max_work`](crate::qp::QpSettings::max_work):
/// each kernel's multiply–adds, counted from its sizes, times a weight,
/// and a fixed charge per active-set iteration, so that a unit is about
/// one instruction of the Cortex-M4F the firmware runs on (the weights are
/// a least-squares fit of the chip's instructions per step on the test
/// course and two fault scenarios: docs/DECISIONS.md). The counts are
/// the same on every machine; the weights make them a deadline on that
/// one.
pub(super) mod cost {
    /// The Cholesky factorisation and the rows' norms and spans (in the
    /// fit, also the rest of a fresh solve's setup, which comes with
    /// every factorisation).
    pub(in crate::qp) const FACTOR: usize = 12;
    /// A constraint's row of `M` and its products with the working set.
    pub(in crate::qp) const APPEND: usize = 6;
    /// A member's deletion from the working set's factor.
    pub(in crate::qp) const DELETE: usize = 10;
    /// The working set's triangular solves and their refinement.
    pub(in crate::qp) const SOLVE: usize = 4;
    /// `x` from the multipliers, `A x` and the linear term.
    pub(in crate::qp) const PRIMAL: usize = 4;
    /// The rest of an iteration: its ratio test, the search for the most
    /// violated constraint, the polishing of a stationary point.
    pub(in crate::qp) const ITERATION: usize = 39_000;
}

/// `true` when `b` stands for "no bound" on that side.
#[inline]
pub(super) fn unbounded<T: Scalar>(b: T) -> bool {
    b >= T::MAX || b <= -T::MAX
}

impl<T: Scalar, const N: usize, const M: usize> DenseQp<T, N, M> {
    /// The row and column indices of `A`'s profile are `u16`: checked when
    /// the type is built, not at run time.
    const ROWS_FIT: () = assert!(M <= u16::MAX as usize && N <= u16::MAX as usize);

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
        let () = Self::ROWS_FIT;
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
            bulk_rows: 0..0,
            wm: zeros(),
            diag: zeros(),
            lam: zeros(),
            lam_star: zeros(),
            dw: zeros(),
            w_id: [0; N],
            w_side: [Side::Lower; N],
            wlen: 0,
            v: zeros(),
            x: zeros(),
            prox: T::ZERO,
            dependence_residual: T::ZERO,
            prox_relative: T::ZERO,
            hessian_factored: false,
            spent: 0,
            setup_spent: 0,
            tmp: zeros(),
            tmp2: zeros(),
            work: zeros(),
            work2: zeros(),
            ax: zeros(),
            col_lo: [0; N],
            col_hi: [0; N],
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

    /// Adds a kernel's `count` of multiply–adds, at `weight` units each,
    /// to the solve's work.
    #[inline]
    pub(super) fn charge(&mut self, weight: usize, count: usize) {
        let units = u32::try_from(weight.saturating_mul(count)).unwrap_or(u32::MAX);
        self.spent = self.spent.saturating_add(units);
    }

    /// `(n, rows)`, which [`Self::set_dims`] keeps within `(N, M)`: the
    /// `min` shows the optimiser so, and every loop up to them indexes
    /// the fixed-size storage without a bounds check that could panic.
    #[inline]
    pub(super) fn dims(&self) -> (usize, usize) {
        (self.n.min(N), self.rows.min(M))
    }

    /// The Hessian, to fill, and room for an `R × R` scratch matrix
    /// (column-major, `R · R` entries) for the caller building it, in the
    /// working-set columns: dead between solves, since every solve rebuilds
    /// them (the SMPC's condensing, an `N/2 × N/2` block at a time: 3.6 kB
    /// of the `f32` controller).
    pub(crate) fn hessian_and_scratch<const R: usize>(
        &mut self,
    ) -> (&mut SMatrix<T, N, N>, &mut [T]) {
        const { assert!(R <= N, "the scratch must fit the working-set columns") };
        (&mut self.h, &mut self.wm.as_mut_slice()[..R * R])
    }

    /// The solution, and room for one more `N`-vector in the working-set
    /// columns, dead between solves as for [`Self::hessian_and_scratch`]
    /// (the SMPC's line-search trial: 248 B of the `f32` controller's
    /// stack). [`Self::vector_scratch`] reads it back.
    pub(crate) fn solution_and_vector_scratch(&mut self) -> (&SVector<T, N>, &mut [T; N]) {
        (&self.x, &mut self.wm.data.0[0])
    }

    /// The vector [`Self::solution_and_vector_scratch`] left.
    pub(crate) fn vector_scratch(&self) -> &[T; N] {
        &self.wm.data.0[0]
    }

    /// Members of the working set, at most `N` (`push` refuses more than
    /// `n`), for the same reason as [`Self::dims`].
    #[inline]
    pub(super) fn members(&self) -> usize {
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

    /// Lets the general rows `rows` enter the working set together with
    /// the bounds: where a stationary point adds its most violated
    /// constraint, every bound and every one of these rows violated by at
    /// least a tenth as much (relatively) enters with it, and those the
    /// subproblem rejects leave together before the step. Each entry
    /// otherwise takes an iteration of its own. For rows seldom rejected,
    /// as the SMPC's speed and turn-rate rows are (exact in the features,
    /// and violated along a stretch of stages at once). Default: none.
    /// Rows beyond the ones in use are ignored.
    pub fn set_bulk_rows(&mut self, rows: core::ops::Range<usize>) {
        let clip = |r: usize| u16::try_from(r.min(M)).unwrap_or(u16::MAX);
        self.bulk_rows = clip(rows.start)..clip(rows.end);
    }

    /// Number of variables in use.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of general rows in use.
    pub fn rows(&self) -> usize {
        self.rows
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

    /// Takes every constraint that entered the working set during the last
    /// solve out of the next warm start, leaving the members that solve was
    /// warm started with and kept: for a solve on new data after one that
    /// was capped, whose own entries answered the old data.
    pub fn drop_last_entries(&mut self) {
        for (a, &e) in self.ws.bounds.iter_mut().zip(self.entry_bounds.iter()) {
            if e > 0 {
                *a = Activity::Inactive;
            }
        }
        for (a, &e) in self.ws.rows.iter_mut().zip(self.entry_rows.iter()) {
            if e > 0 {
                *a = Activity::Inactive;
            }
        }
    }

    /// Replaces the warm-start guess. Entries that make no sense for the data
    /// at solve time (a penalised hard row, a side without a bound, dependent
    /// constraints) are dropped then.
    pub fn set_working_set(&mut self, ws: &WorkingSet<N, M>) {
        self.ws = *ws;
    }
}

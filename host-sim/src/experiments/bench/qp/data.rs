//! The benchmark's vocabulary: the sizes of every QP in the set, the
//! solver type, and one QP as every solver gets it.

use infeat::qp::DenseQp;
use serde::Serialize;

/// Stages of the horizon.
pub const HORIZON: usize = 30;
/// Inputs (decision variables) per stage.
pub const INPUTS: usize = 2;
/// Variables of every QP in the set.
pub const NV: usize = HORIZON * INPUTS;
/// Row capacity of the solver used here.
pub const MAXROWS: usize = 240;
/// Timed runs per QP and solver (fewer for runs over 50 ms); the median is kept.
pub const REPEATS: usize = 5;
/// Accuracy asked of the peers.
pub const PEER_TOLERANCE: f64 = 1e-6;

/// The solver type of the benchmark.
pub type Solver = DenseQp<f64, NV, MAXROWS>;

/// One QP of the set, dense and row-major, with what the warm starts need.
#[derive(Debug, Clone, Serialize)]
pub struct QpData {
    /// Which closed loop and step it comes from.
    pub name: String,
    /// Variables.
    pub n: usize,
    /// General rows.
    pub m: usize,
    /// Hessian, row-major `n × n`.
    #[serde(rename = "H")]
    pub h: Vec<Vec<f64>>,
    /// Linear term.
    pub g: Vec<f64>,
    /// Constant term of the objective (not seen by the solvers; it makes
    /// objectives comparable in relative terms).
    pub c0: f64,
    /// Rows, row-major `m × n`.
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    /// Row lower bounds.
    pub bl: Vec<f64>,
    /// Row upper bounds.
    pub bu: Vec<f64>,
    /// Variable lower bounds.
    pub lb: Vec<f64>,
    /// Variable upper bounds.
    pub ub: Vec<f64>,
    /// Per-row ℓ1 price, 0 = hard: minimise `½xᵀHx + gᵀx + Σ soft_j ·
    /// dist(a_j x, [bl_j, bu_j])`.
    pub soft: Vec<f64>,
    /// Rows per stage (rows are stage-major, like the variables).
    pub rows_per_stage: usize,
    /// The warm start from the previous QP must be shifted by one stage.
    pub shift: bool,
    /// Our solution.
    pub x: Vec<f64>,
    /// Our objective including `c0`.
    pub objective: f64,
    /// Our cold solve of this problem, median µs (set by the benchmark).
    pub infeat_us: f64,
    /// Our warm-started solve, median µs (set by the benchmark).
    pub infeat_warm_us: f64,
}

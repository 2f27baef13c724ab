//! Property tests of the dense QP solver (`infeat::qp`) on random strictly
//! convex QPs with mixed bounds, general rows, soft rows and degenerate
//! cases, against the KKT conditions and against Clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use infeat::qp::{DenseQp, QpSettings, QpStatus};
use infeat::Scalar;
use proptest::prelude::*;

/// A QP in plain row-major `f64` arrays; `±INF` bounds mean none.
#[derive(Debug, Clone)]
struct Problem {
    n: usize,
    m: usize,
    h: Vec<f64>,
    g: Vec<f64>,
    a: Vec<f64>,
    bl: Vec<f64>,
    bu: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    soft: Vec<f64>,
    /// The rows that enter with the bounds: every property holds with and
    /// without.
    bulk: core::ops::Range<usize>,
}

const INF: f64 = f64::INFINITY;

/// splitmix64: the tests need reproducible streams, not quality.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
    fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
    fn below(&mut self, k: usize) -> usize {
        (self.next_u64() % k.max(1) as u64) as usize
    }
}

/// How the random problem is shaped.
#[derive(Debug, Clone, Copy)]
struct Shape {
    /// Smallest eigenvalue shift of H (conditioning).
    mu: f64,
    /// Probability that a row is a copy of an earlier one.
    dup: f64,
    /// Probability that a hard row is an equality.
    eq: f64,
    /// Probability that a row is soft.
    soft: f64,
    /// Probability that a constraint is exactly tight at the interior point
    /// (many tight rows make the optimum degenerate).
    tight: f64,
    /// Rank of H (n = strictly convex).
    rank: Option<usize>,
}

const MIXED: Shape = Shape {
    mu: 0.05,
    dup: 0.1,
    eq: 0.05,
    soft: 0.2,
    tight: 0.3,
    rank: None,
};

/// A random QP whose hard constraints all hold at a random point `x0`, so
/// it is feasible; `g` pulls the unconstrained minimiser well outside.
fn random_problem(seed: u64, n: usize, m: usize, shape: Shape) -> Problem {
    let mut r = Rng(seed);
    let k = shape.rank.unwrap_or(n);
    let b: Vec<f64> = (0..n * k).map(|_| r.normal()).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let s: f64 = (0..k).map(|t| b[i * k + t] * b[j * k + t]).sum();
            h[i * n + j] = s / k.max(1) as f64;
        }
        if shape.rank.is_none() {
            h[i * n + i] += shape.mu + r.range(0.0, 0.5);
        }
    }
    let x0: Vec<f64> = (0..n).map(|_| r.range(-1.0, 1.0)).collect();
    let dir: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    let push = r.range(0.5, 4.0);
    let target: Vec<f64> = (0..n).map(|i| x0[i] + push * dir[i]).collect();
    let g: Vec<f64> = (0..n)
        .map(|i| -(0..n).map(|j| h[i * n + j] * target[j]).sum::<f64>() + 0.1 * r.normal())
        .collect();
    let mut a = vec![0.0; m * n];
    let (mut bl, mut bu, mut soft) = (vec![-INF; m], vec![INF; m], vec![0.0; m]);
    let mut eq_count = 0;
    for j in 0..m {
        if j > 0 && r.chance(shape.dup) {
            let src = r.below(j);
            let f = if r.chance(0.5) {
                1.0
            } else {
                r.range(0.2, 3.0)
            };
            for c in 0..n {
                a[j * n + c] = f * a[src * n + c];
            }
        } else {
            for c in 0..n {
                // Sparse-ish rows like an MPC's, sometimes dense.
                a[j * n + c] = if r.chance(0.6) { r.normal() } else { 0.0 };
            }
        }
        let val: f64 = (0..n).map(|c| a[j * n + c] * x0[c]).sum();
        let is_soft = r.chance(shape.soft);
        let margin = |r: &mut Rng| {
            if r.chance(shape.tight) {
                0.0
            } else {
                r.range(0.0, 1.5)
            }
        };
        if !is_soft && eq_count < n / 3 && r.chance(shape.eq) {
            eq_count += 1;
            bl[j] = val;
            bu[j] = val;
            continue;
        }
        match r.below(3) {
            0 => bu[j] = val + margin(&mut r),
            1 => bl[j] = val - margin(&mut r),
            _ => {
                // Equalities come only from the branch above, so that tight
                // rows never pile up into an ill-posed equality system.
                bl[j] = val - margin(&mut r);
                bu[j] = val + r.range(0.01, 1.5);
            }
        }
        if is_soft {
            soft[j] = r.range(0.05, 5.0);
            // Soft rows may exclude x0: they get violated at a price.
            let shift = r.range(-1.0, 1.0);
            if bl[j].is_finite() {
                bl[j] += shift;
            }
            if bu[j].is_finite() {
                bu[j] += shift.max(bl[j] - bu[j]).max(shift);
                if bu[j] < bl[j] {
                    bu[j] = bl[j];
                }
            }
        }
    }
    let (mut lb, mut ub) = (vec![-INF; n], vec![INF; n]);
    for i in 0..n {
        match r.below(5) {
            0 => {}
            1 => lb[i] = x0[i] - r.range(0.0, 1.0),
            2 => ub[i] = x0[i] + r.range(0.0, 1.0),
            3 if r.chance(0.1) => {
                lb[i] = x0[i];
                ub[i] = x0[i];
            }
            _ => {
                lb[i] = x0[i]
                    - if r.chance(shape.tight) {
                        0.0
                    } else {
                        r.range(0.0, 1.0)
                    };
                ub[i] = x0[i] + r.range(0.0, 1.0);
            }
        }
    }
    if shape.rank.is_some() {
        // A semidefinite H needs every direction bounded.
        for i in 0..n {
            if !lb[i].is_finite() {
                lb[i] = x0[i] - 2.0;
            }
            if !ub[i].is_finite() {
                ub[i] = x0[i] + 2.0;
            }
        }
    }
    let bulk = if (seed / 3) % 2 == 1 { m / 3..m } else { 0..0 };
    Problem {
        n,
        m,
        h,
        g,
        a,
        bl,
        bu,
        lb,
        ub,
        soft,
        bulk,
    }
}

/// Copies `p` into a solver of capacity `N × M` in the scalar `T`.
fn load<T: Scalar, const N: usize, const M: usize>(p: &Problem, qp: &mut DenseQp<T, N, M>) {
    qp.set_dims(p.n, p.m).expect("within capacity");
    qp.set_bulk_rows(p.bulk.clone());
    for i in 0..p.n {
        for j in 0..p.n {
            qp.h[(i, j)] = T::of(p.h[i * p.n + j]);
        }
        qp.g[i] = T::of(p.g[i]);
        qp.lb[i] = T::of(p.lb[i]);
        qp.ub[i] = T::of(p.ub[i]);
    }
    for j in 0..p.m {
        for c in 0..p.n {
            qp.a[(j, c)] = T::of(p.a[j * p.n + c]);
        }
        qp.bl[j] = T::of(p.bl[j]);
        qp.bu[j] = T::of(p.bu[j]);
        qp.soft[j] = T::of(p.soft[j]);
    }
}

/// What a solve returned, in `f64`.
#[derive(Debug, Clone)]
struct Outcome {
    status: QpStatus,
    iterations: u16,
    objective: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
}

fn outcome<T: Scalar, const N: usize, const M: usize>(
    qp: &DenseQp<T, N, M>,
    info: infeat::qp::QpInfo<T>,
) -> Outcome {
    Outcome {
        status: info.status,
        iterations: info.iterations,
        objective: info.objective.to_f64(),
        x: (0..qp.n()).map(|i| qp.solution()[i].to_f64()).collect(),
        y: (0..qp.rows())
            .map(|j| qp.row_multipliers()[j].to_f64())
            .collect(),
        z: (0..qp.n())
            .map(|i| qp.bound_multipliers()[i].to_f64())
            .collect(),
    }
}

fn cold<T: Scalar>() -> QpSettings<T> {
    QpSettings {
        warm_start: false,
        ..QpSettings::default()
    }
}

fn solve_with<T: Scalar, const N: usize, const M: usize>(p: &Problem) -> Outcome {
    let mut qp: Box<DenseQp<T, N, M>> = Box::default();
    load(p, &mut qp);
    let info = qp.solve(&cold());
    outcome(&qp, info)
}

/// Largest scaled residual of the KKT conditions, per kind.
#[derive(Debug, Default)]
struct Kkt {
    primal: f64,
    dual: f64,
    complementarity: f64,
    stationarity: f64,
}

impl Kkt {
    fn max(&self) -> f64 {
        self.primal
            .max(self.dual)
            .max(self.complementarity)
            .max(self.stationarity)
    }
}

/// KKT residuals of `(x, y, z)` for `p` with the sign convention
/// `H x + g + Aᵀ y + z = 0` (positive multipliers at upper bounds); each is
/// relative to the size of the terms it compares.
fn kkt(p: &Problem, o: &Outcome) -> Kkt {
    let (n, m) = (p.n, p.m);
    let mut k = Kkt::default();
    let ax: Vec<f64> = (0..m)
        .map(|j| (0..n).map(|c| p.a[j * n + c] * o.x[c]).sum())
        .collect();
    // Constraint list: (value, lo, hi, multiplier, price, row norm).
    let mut cons = Vec::new();
    for i in 0..n {
        cons.push((o.x[i], p.lb[i], p.ub[i], o.z[i], 0.0, 1.0));
    }
    for j in 0..m {
        let norm = (0..n).map(|c| p.a[j * n + c].powi(2)).sum::<f64>().sqrt();
        cons.push((ax[j], p.bl[j], p.bu[j], o.y[j], p.soft[j], norm));
    }
    for &(v, lo, hi, mult, rho, norm) in &cons {
        let mut scale = 1.0f64.max(norm);
        if lo.is_finite() {
            scale = scale.max(lo.abs());
        }
        if hi.is_finite() {
            scale = scale.max(hi.abs());
        }
        let above = if hi.is_finite() { v - hi } else { -INF };
        let below = if lo.is_finite() { lo - v } else { -INF };
        let viol = above.max(below).max(0.0);
        let mscale = 1.0f64.max(mult.abs()).max(rho);
        if rho == 0.0 {
            k.primal = k.primal.max(viol / scale);
        } else {
            k.dual = k.dual.max((mult.abs() - rho).max(0.0) / mscale);
            // Below the price the row must hold; a violated row pays ρ.
            k.complementarity = k
                .complementarity
                .max((rho - mult.abs()).max(0.0) * viol / (mscale * scale));
        }
        // A positive multiplier needs the upper side active, a negative one the lower.
        let slack_hi = if hi.is_finite() {
            (hi - v).max(0.0)
        } else {
            INF
        };
        let slack_lo = if lo.is_finite() {
            (v - lo).max(0.0)
        } else {
            INF
        };
        if mult > 0.0 {
            if slack_hi.is_infinite() {
                k.dual = k.dual.max(mult / mscale);
            } else {
                k.complementarity = k.complementarity.max(mult * slack_hi / (mscale * scale));
            }
        } else if mult < 0.0 {
            if slack_lo.is_infinite() {
                k.dual = k.dual.max(-mult / mscale);
            } else {
                k.complementarity = k.complementarity.max(-mult * slack_lo / (mscale * scale));
            }
        }
    }
    for i in 0..n {
        let hx: f64 = (0..n).map(|c| p.h[i * n + c] * o.x[c]).sum();
        let aty: f64 = (0..m).map(|j| p.a[j * n + i] * o.y[j]).sum();
        let r = hx + p.g[i] + aty + o.z[i];
        let s = 1.0f64
            .max(hx.abs())
            .max(p.g[i].abs())
            .max(aty.abs())
            .max(o.z[i].abs());
        k.stationarity = k.stationarity.max(r.abs() / s);
    }
    k
}

/// The optimal value and point from Clarabel, with one slack per soft row
/// (`bl − s ≤ a x ≤ bu + s`, `s ≥ 0`, cost `ρ s`). `None` if Clarabel
/// cannot be set up.
fn clarabel_objective(p: &Problem) -> Option<(SolverStatus, f64, Vec<f64>)> {
    let (n, m) = (p.n, p.m);
    let soft_rows: Vec<usize> = (0..m).filter(|&j| p.soft[j] > 0.0).collect();
    let nv = n + soft_rows.len();
    let mut slack_of = vec![usize::MAX; m];
    for (s, &j) in soft_rows.iter().enumerate() {
        slack_of[j] = n + s;
    }
    // P: upper triangle of H, slacks have no curvature.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for c in 0..nv {
        if c < n {
            for r in 0..=c {
                rowval.push(r);
                nzval.push(p.h[r * n + c]);
            }
        }
        colptr.push(rowval.len());
    }
    let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);
    let mut q = p.g.clone();
    q.extend(soft_rows.iter().map(|&j| p.soft[j]));
    // Constraint rows as dense triplets: equalities first (zero cone), then
    // inequalities `row · v ≤ b` (nonnegative cone on b − row · v).
    let mut eq_rows: Vec<(Vec<f64>, f64)> = Vec::new();
    let mut le_rows: Vec<(Vec<f64>, f64)> = Vec::new();
    for i in 0..n {
        let mut e = vec![0.0; nv];
        e[i] = 1.0;
        if p.lb[i] == p.ub[i] {
            eq_rows.push((e, p.ub[i]));
            continue;
        }
        if p.ub[i].is_finite() {
            le_rows.push((e.clone(), p.ub[i]));
        }
        if p.lb[i].is_finite() {
            le_rows.push((e.iter().map(|v| -v).collect(), -p.lb[i]));
        }
    }
    for j in 0..m {
        let mut row: Vec<f64> = (0..n).map(|c| p.a[j * n + c]).collect();
        let s = slack_of[j];
        // A row of zeros that 0 satisfies constrains nothing, and Clarabel
        // stalls on such a degenerate cone (the hunt's seed
        // 484198959221722953: `MaxIterations` at any tolerance).
        if s == usize::MAX && row.iter().all(|&v| v == 0.0) && p.bl[j] <= 0.0 && 0.0 <= p.bu[j] {
            continue;
        }
        row.resize(nv, 0.0);
        if s == usize::MAX && p.bl[j] == p.bu[j] {
            eq_rows.push((row, p.bu[j]));
            continue;
        }
        if p.bu[j].is_finite() {
            let mut r = row.clone();
            if s != usize::MAX {
                r[s] = -1.0;
            }
            le_rows.push((r, p.bu[j]));
        }
        if p.bl[j].is_finite() {
            let mut r: Vec<f64> = row.iter().map(|v| -v).collect();
            if s != usize::MAX {
                r[s] = -1.0;
            }
            le_rows.push((r, -p.bl[j]));
        }
    }
    for &s in slack_of.iter().filter(|&&s| s != usize::MAX) {
        let mut r = vec![0.0; nv];
        r[s] = -1.0;
        le_rows.push((r, 0.0));
    }
    let all: Vec<&(Vec<f64>, f64)> = eq_rows.iter().chain(le_rows.iter()).collect();
    let nr = all.len();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for c in 0..nv {
        for (r, row) in all.iter().enumerate() {
            if row.0[c] != 0.0 {
                rowval.push(r);
                nzval.push(row.0[c]);
            }
        }
        colptr.push(rowval.len());
    }
    let am = CscMatrix::new(nr, nv, colptr, rowval, nzval);
    let b: Vec<f64> = all.iter().map(|row| row.1).collect();
    let mut cones = Vec::new();
    if !eq_rows.is_empty() {
        cones.push(SupportedConeT::ZeroConeT(eq_rows.len()));
    }
    if !le_rows.is_empty() {
        cones.push(SupportedConeT::NonnegativeConeT(le_rows.len()));
    }
    // At 1e-10 Clarabel occasionally stalls (`InsufficientProgress`,
    // `MaxIterations`: the hunt's small problems with seeds
    // 484198959221722953 and 11277345998997377091); 1e-8 is still a hundred
    // times tighter than the 1e-6 objective gap the tests ask for.
    let mut last = None;
    for (tol, iters) in [(1e-10, 200), (1e-8, 2000)] {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .max_iter(iters)
            .build()
            .expect("valid Clarabel settings");
        let mut solver = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings).ok()?;
        solver.solve();
        let status = solver.solution.status;
        last = Some((
            status,
            solver.solution.obj_val,
            solver.solution.x[..n].to_vec(),
        ));
        if matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            break;
        }
    }
    last
}

/// The objective (soft rows' penalties included) of `x` and its largest
/// violation of a hard constraint, relative to the constraint's scale.
fn evaluate(p: &Problem, x: &[f64]) -> (f64, f64) {
    let n = p.n;
    let mut f = 0.0;
    for i in 0..n {
        let hx: f64 = (0..n).map(|j| p.h[i * n + j] * x[j]).sum();
        f += x[i] * (0.5 * hx + p.g[i]);
    }
    let mut v = 0.0f64;
    let scaled = |viol: f64, lo: f64, hi: f64, norm: f64| {
        let mut s = norm.max(1.0);
        if lo.is_finite() {
            s = s.max(lo.abs());
        }
        if hi.is_finite() {
            s = s.max(hi.abs());
        }
        viol / s
    };
    for i in 0..n {
        let viol = (p.lb[i] - x[i]).max(x[i] - p.ub[i]).max(0.0);
        v = v.max(scaled(viol, p.lb[i], p.ub[i], 1.0));
    }
    for j in 0..p.m {
        let row = &p.a[j * n..j * n + n];
        let ax: f64 = row.iter().zip(x).map(|(a, b)| a * b).sum();
        let viol = (p.bl[j] - ax).max(ax - p.bu[j]).max(0.0);
        if p.soft[j] > 0.0 {
            f += p.soft[j] * viol;
        } else {
            let norm = row.iter().map(|a| a * a).sum::<f64>().sqrt();
            v = v.max(scaled(viol, p.bl[j], p.bu[j], norm));
        }
    }
    (f, v)
}

/// `|a − b| / max(1, |b|)`.
fn rel_gap(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

/// `Σ |multiplier| · max(1, |bounds|, ‖row‖)` over the constraints: how far
/// the objective moves when each constraint is violated by one unit of its
/// own scale.
fn multiplier_weight(p: &Problem, o: &Outcome) -> f64 {
    let scale = |lo: f64, hi: f64, norm: f64| {
        let mut s = norm.max(1.0);
        if lo.is_finite() {
            s = s.max(lo.abs());
        }
        if hi.is_finite() {
            s = s.max(hi.abs());
        }
        s
    };
    let rows: f64 = (0..p.m)
        .map(|j| {
            let norm = (0..p.n)
                .map(|c| p.a[j * p.n + c].powi(2))
                .sum::<f64>()
                .sqrt();
            o.y[j].abs() * scale(p.bl[j], p.bu[j], norm)
        })
        .sum();
    let bounds: f64 = (0..p.n)
        .map(|i| o.z[i].abs() * scale(p.lb[i], p.ub[i], 1.0))
        .sum();
    rows + bounds
}

/// The checks every generated problem must pass in f64.
fn check_f64<const N: usize, const M: usize>(p: &Problem) -> Result<Outcome, TestCaseError> {
    let o = solve_with::<f64, N, M>(p);
    prop_assert_eq!(o.status, QpStatus::Optimal, "{:?}", o);
    let k = kkt(p, &o);
    // A constraint the solver set aside at a degenerate vertex is accepted
    // at the end if violated by at most `infeasibility_tolerance` (√ε ≈
    // 1.5e-8, see the solver's docs); the hunt's seed 7586998557127263415
    // (n = 3, m = 23, rank 2) ends at 1.34e-8. Everything else to 1e-8.
    let primal_tol = QpSettings::<f64>::default().infeasibility_tolerance;
    prop_assert!(
        k.primal <= primal_tol && k.dual.max(k.complementarity).max(k.stationarity) <= 1e-8,
        "KKT {:?}",
        k
    );
    let (status, obj, xc) = clarabel_objective(p).expect("Clarabel setup");
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        // The KKT conditions of a convex QP are sufficient for optimality,
        // so they stand alone where the reference stalls, at a tolerance a
        // hundred times tighter (the hunt's seed 484198959221722953: a
        // 2-variable problem Clarabel ends at `MaxIterations` at any
        // tolerance, which infeat meets to 3e-17).
        eprintln!("Clarabel {status:?}; checked by the KKT conditions alone: {k:?}");
        prop_assert!(k.max() <= 1e-10, "Clarabel: {:?}, KKT {:?}", status, k);
        return Ok(o);
    }
    let gap = rel_gap(o.objective, obj);
    if gap > 1e-6 {
        // Clarabel's reported value can be wrong (the hunt's seed
        // 12518956060376087128, n = 2, rank 1: `Solved` at 1.3e26 where
        // infeat's KKT point has 1.52). The arbiter is Clarabel's own point:
        // infeat is wrong only if that point is feasible and better.
        let (fc, vc) = evaluate(p, &xc);
        let better = vc <= 1e-7 && fc < o.objective - 1e-6 * o.objective.abs().max(1.0);
        eprintln!(
            "Clarabel reports {obj} against {}; its point has objective {fc} and violation {vc:e}",
            o.objective
        );
        prop_assert!(
            !better,
            "Clarabel's point {:?} is feasible and better: {} < {}",
            xc,
            fc,
            o.objective
        );
    }
    Ok(o)
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(400))]

    /// Small problems of every shape, in f64 and f32.
    #[test]
    fn small_problems_meet_kkt_and_match_clarabel(
        seed in any::<u64>(), n in 1usize..=12, m in 0usize..=30,
        tight in 0.0f64..0.9, dup in 0.0f64..0.4, eq in 0.0f64..0.3,
    ) {
        small_case(seed, n, m, tight, dup, eq)?;
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(48))]

    /// The SMPC's sizes: up to 60 variables and 240 rows, many of them
    /// tight at one point. f32 is only asked to return here (no panic, a
    /// status): on a vertex with up to twice as many tight rows as
    /// variables its rounding decides which rows are active, and it may
    /// even misjudge such a vertex as infeasible.
    #[test]
    fn smpc_sized_problems_meet_kkt_and_match_clarabel(
        seed in any::<u64>(), n in 30usize..=60, m in 100usize..=240, tight in 0.0f64..0.6,
    ) {
        let p = random_problem(seed, n, m, Shape { tight, ..MIXED });
        check_f64::<60, 240>(&p)?;
        let o32 = solve_with::<f32, 60, 240>(&p);
        prop_assert!(o32.iterations <= QpSettings::<f32>::default().max_iterations);
    }

    /// f32 against f64 at the SMPC's sizes, few rows tight or duplicated,
    /// to the accuracy the f64 multipliers imply (see `check_f32_against`).
    #[test]
    fn f32_matches_f64_at_smpc_sizes(
        seed in any::<u64>(), n in 30usize..=60, m in 100usize..=240,
    ) {
        smpc_f32_case(seed, n, m)?;
    }

    /// Many tight rows at one point: more active constraints than variables.
    #[test]
    fn degenerate_vertices_with_more_active_rows_than_variables(
        seed in any::<u64>(), n in 2usize..=20,
    ) {
        let shape = Shape { tight: 1.0, dup: 0.3, soft: 0.0, ..MIXED };
        let p = random_problem(seed, n, 4 * n, shape);
        check_f64::<20, 80>(&p)?;
    }

    /// Rank-deficient H, bounded by the box: proximal-point rounds.
    #[test]
    fn semidefinite_hessians_are_solved_by_proximal_rounds(
        seed in any::<u64>(), n in 2usize..=15, m in 0usize..=30, rank in 0usize..=8,
    ) {
        semidefinite_case(seed, n, m, rank)?;
    }

    /// The same with one more eigenvalue between 1e-7 and 1e-2: proximal
    /// rounds contract that direction only by `δ / (μ + δ)`, and an `H` of
    /// such small curvature that still factors is barely conditioned.
    #[test]
    fn semidefinite_hessians_with_small_curvature_are_solved(
        seed in any::<u64>(), n in 3usize..=15, m in 0usize..=30, rank in 0usize..=8,
        log_mu in -7.0f64..-2.0,
    ) {
        small_curvature_case(seed, n, m, rank, log_mu)?;
    }

    /// Hard constraints that contradict each other are reported infeasible.
    #[test]
    fn contradicting_hard_constraints_are_infeasible(
        seed in any::<u64>(), n in 1usize..=15, m in 0usize..=20, how in 0usize..3,
    ) {
        contradiction_case(seed, n, m, how)?;
    }

    /// The same contradictions made soft are solved, at their price.
    #[test]
    fn soft_rows_keep_contradictions_feasible(
        seed in any::<u64>(), n in 1usize..=15, m in 0usize..=20,
    ) {
        let mut p = random_problem(seed, n, m, MIXED);
        let mut r = Rng(seed ^ 0x1234);
        let row: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let c = r.normal();
        add_row(&mut p, &row, c + 1.0, INF, r.range(0.1, 3.0));
        add_row(&mut p, &row, -INF, c, r.range(0.1, 3.0));
        check_f64::<16, 22>(&p)?;
    }

    /// A warm start from the solution's working set gives the same solution
    /// in no more iterations.
    #[test]
    fn warm_start_reaches_the_same_solution_in_no_more_iterations(
        seed in any::<u64>(), n in 1usize..=40, m in 0usize..=100,
    ) {
        warm_start_matches_cold(seed, n, m)?;
    }

    /// A re-solve that keeps the factor of an unchanged `H` (the SMPC's
    /// later re-linearisations) reaches what a fresh solve of the new data
    /// reaches, for positive definite and semidefinite `H` alike.
    #[test]
    fn a_solve_keeping_the_hessian_matches_a_fresh_solve(
        seed in any::<u64>(), n in 1usize..=40, m in 0usize..=100, rank in 0usize..=40,
        semidefinite in any::<bool>(),
    ) {
        same_hessian_case(seed, n, m, semidefinite.then_some(rank.min(n.saturating_sub(1))))?;
    }

    /// Data with a NaN anywhere gives NumericalFailure, never a panic.
    #[test]
    fn nan_anywhere_is_a_numerical_failure(
        seed in any::<u64>(), n in 1usize..=10, m in 1usize..=12, which in 0usize..7,
    ) {
        let mut p = random_problem(seed, n, m, MIXED);
        let mut r = Rng(seed);
        let (i, j) = (r.below(n), r.below(m));
        match which {
            0 => p.h[i * n + r.below(n)] = f64::NAN,
            1 => p.g[i] = f64::NAN,
            2 => p.a[j * n + i] = f64::NAN,
            3 => p.bl[j] = f64::NAN,
            4 => p.ub[i] = f64::NAN,
            5 => p.soft[j] = f64::NAN,
            _ => p.a[j * n + i] = f64::INFINITY,
        }
        let o = solve_with::<f64, 10, 12>(&p);
        prop_assert_eq!(o.status, QpStatus::NumericalFailure);
        let o32 = solve_with::<f32, 10, 12>(&p);
        prop_assert_eq!(o32.status, QpStatus::NumericalFailure);
    }
}

/// The body of `warm_start_reaches_the_same_solution_in_no_more_iterations`.
/// Rows let in with the bounds reach the same solution in fewer
/// iterations where many are violated at the unconstrained minimiser.
#[test]
fn bulk_rows_reach_the_solution_in_fewer_iterations() {
    let n = 30;
    let mut p = random_problem(0xB01C, n, 60, MIXED);
    p.lb.fill(-INF);
    p.ub.fill(INF);
    let mut runs = Vec::new();
    for bulk in [0..0, 0..60] {
        p.bulk = bulk.clone();
        let o = solve_with::<f64, 30, 60>(&p);
        assert_eq!(o.status, QpStatus::Optimal, "{bulk:?}");
        runs.push(o);
    }
    for (a, b) in runs[1].x.iter().zip(&runs[0].x) {
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0),
            "x {a} against {b}"
        );
    }
    assert!(
        runs[1].iterations < runs[0].iterations,
        "with bulk rows {} iterations, without {}",
        runs[1].iterations,
        runs[0].iterations
    );
}

fn warm_start_matches_cold(seed: u64, n: usize, m: usize) -> Result<(), TestCaseError> {
    let p = random_problem(seed, n, m, MIXED);
    let mut qp: Box<DenseQp<f64, 40, 100>> = Box::default();
    load(&p, &mut qp);
    let c = {
        let info = qp.solve(&cold());
        outcome(&qp, info)
    };
    prop_assert_eq!(c.status, QpStatus::Optimal);
    let w = {
        let info = qp.solve(&QpSettings::default());
        outcome(&qp, info)
    };
    prop_assert_eq!(w.status, QpStatus::Optimal);
    prop_assert!(
        w.iterations <= c.iterations,
        "warm {} cold {}",
        w.iterations,
        c.iterations
    );
    let dx =
        c.x.iter()
            .zip(&w.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
    // Both are solutions only to the solver's tolerances, and where nearly
    // dependent rows are active (multipliers in the thousands) the solution
    // moves by about the primal residual times the multipliers (a row moved
    // by r tilts the vertex by r / sin(angle), and |y| ≈ |g| / sin(angle)).
    // The hunt's seeds 6583753556732200473 (n = 6, m = 33, |y| = 2.7e3,
    // primal residual 1.1e-9) and 5523221979328799215 (n = 20, m = 100,
    // |y| = 6.0e3) differed by 2.4e-9 and 2.6e-9.
    let (kc, kw) = (kkt(&p, &c), kkt(&p, &w));
    let primal_tol = QpSettings::<f64>::default().infeasibility_tolerance;
    for k in [&kc, &kw] {
        prop_assert!(
            k.primal <= primal_tol && k.dual.max(k.complementarity).max(k.stationarity) <= 1e-8,
            "KKT {:?}",
            k
        );
    }
    let ymax = c.y.iter().chain(&c.z).fold(1.0f64, |a, v| a.max(v.abs()));
    let residual = kc.max().max(kw.max()).max(1e-13);
    let bound = 1e-9 + 10.0 * residual * ymax;
    prop_assert!(
        dx <= bound,
        "dx {} against {} (|y| {}, residual {})",
        dx,
        bound,
        ymax,
        residual
    );
    prop_assert!(
        rel_gap(c.objective, w.objective) <= 1e-8,
        "objective {} vs {}",
        c.objective,
        w.objective
    );
    Ok(())
}

/// The body of `a_solve_keeping_the_hessian_matches_a_fresh_solve`: a
/// first problem is solved, then `g`, `A` and every bound are replaced by
/// those of a second problem with the same `H` and solved with
/// `solve_same_hessian`; a fresh solver solves the second problem from
/// scratch. Both meet the KKT conditions and agree on the objective.
fn same_hessian_case(
    seed: u64,
    n: usize,
    m: usize,
    rank: Option<usize>,
) -> Result<(), TestCaseError> {
    let shape = Shape { rank, ..MIXED };
    let first = random_problem(seed, n, m, shape);
    let mut second = random_problem(seed ^ 0x005E_ED0F_5A4E, n, m, shape);
    second.h = first.h.clone();
    let mut qp: Box<DenseQp<f64, 40, 100>> = Box::default();
    load(&first, &mut qp);
    let info = qp.solve(&QpSettings::default());
    prop_assume!(info.status == QpStatus::Optimal);
    load(&second, &mut qp);
    let kept = {
        let info = qp.solve_same_hessian(&QpSettings::default());
        outcome(&qp, info)
    };
    let fresh = solve_with::<f64, 40, 100>(&second);
    prop_assert_eq!(kept.status, fresh.status);
    if fresh.status != QpStatus::Optimal {
        return Ok(());
    }
    let primal_tol = QpSettings::<f64>::default().infeasibility_tolerance;
    for (what, o) in [("kept", &kept), ("fresh", &fresh)] {
        let k = kkt(&second, o);
        prop_assert!(
            k.primal <= primal_tol && k.dual.max(k.complementarity).max(k.stationarity) <= 1e-8,
            "{}: KKT {:?}",
            what,
            k
        );
    }
    prop_assert!(
        rel_gap(kept.objective, fresh.objective) <= 1e-8,
        "objective kept {} against fresh {}",
        kept.objective,
        fresh.objective
    );
    // The factor is the one kept: with `h` overwritten (against the
    // contract, to see it) the solution is still the first `H`'s.
    let mut other = second.clone();
    for v in &mut other.h {
        *v *= 3.0;
    }
    load(&other, &mut qp);
    let stale = {
        let info = qp.solve_same_hessian(&QpSettings::default());
        outcome(&qp, info)
    };
    prop_assert_eq!(stale.status, QpStatus::Optimal);
    let k = kkt(&second, &stale);
    prop_assert!(
        k.primal <= primal_tol && k.dual.max(k.complementarity).max(k.stationarity) <= 1e-8,
        "stale: KKT {:?} against the kept H",
        k
    );
    // A change of size refactors.
    if n >= 2 {
        let smaller = random_problem(seed ^ 0x0000_512E, n - 1, m, shape);
        load(&smaller, &mut qp);
        let resized = {
            let info = qp.solve_same_hessian(&QpSettings::default());
            outcome(&qp, info)
        };
        let fresh = solve_with::<f64, 40, 100>(&smaller);
        prop_assert_eq!(resized.status, fresh.status);
        if fresh.status == QpStatus::Optimal {
            prop_assert!(
                rel_gap(resized.objective, fresh.objective) <= 1e-8,
                "resized {} against fresh {}",
                resized.objective,
                fresh.objective
            );
        }
    }
    Ok(())
}

/// Found by the random-seed hunt: see the bound in the body.
#[test]
fn warm_start_regressions_of_the_hunt() {
    for (seed, n, m) in [(6583753556732200473, 6, 33), (5523221979328799215, 20, 100)] {
        warm_start_matches_cold(seed, n, m)
            .unwrap_or_else(|e| panic!("seed {seed} n {n} m {m}: {e}"));
    }
}

/// The counterexample that failed CI once (`dx 1.69e-8` against `1e-9`).
#[test]
fn warm_start_regression_seed_6572697040831511955() {
    warm_start_matches_cold(6572697040831511955, 14, 82).expect("warm start matches cold");
}

/// The body of `contradicting_hard_constraints_are_infeasible`.
fn contradiction_case(seed: u64, n: usize, m: usize, how: usize) -> Result<(), TestCaseError> {
    let mut p = random_problem(seed, n, m, Shape { soft: 0.0, ..MIXED });
    let mut r = Rng(seed ^ 0xABCD);
    let row: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    match how {
        // a x ≥ c + 1 and a x ≤ c.
        0 => {
            let c = r.normal();
            add_row(&mut p, &row, c + 1.0, INF, 0.0);
            add_row(&mut p, &row, -INF, c, 0.0);
        }
        // a row beyond what the box allows.
        1 => {
            for i in 0..n {
                p.lb[i] = -1.0;
                p.ub[i] = 1.0;
            }
            let reach: f64 = row.iter().map(|v| v.abs()).sum();
            add_row(&mut p, &row, reach + 0.5, INF, 0.0);
        }
        // crossed bounds.
        _ => {
            p.lb[0] = 1.0;
            p.ub[0] = 0.0;
        }
    }
    let o = solve_with::<f64, 16, 22>(&p);
    prop_assert_eq!(o.status, QpStatus::Infeasible);
    // In f32 a contradiction at a degenerate vertex (the shape has duplicate
    // and tight rows) can cycle to the iteration cap instead of proving
    // infeasibility, as the solver's docs say (counterexample
    // `contradiction_regression_seed_3752228440944494166`: f64 proves it in
    // 20 iterations, f32 runs to the cap of 1000). It must never claim a
    // solution.
    let o32 = solve_with::<f32, 16, 22>(&p);
    prop_assert!(
        matches!(o32.status, QpStatus::Infeasible | QpStatus::IterationLimit),
        "f32: {:?}",
        o32.status
    );
    Ok(())
}

/// The body of `semidefinite_hessians_are_solved_by_proximal_rounds`.
fn semidefinite_case(seed: u64, n: usize, m: usize, rank: usize) -> Result<(), TestCaseError> {
    let shape = Shape {
        rank: Some(rank.min(n - 1)),
        soft: 0.1,
        ..MIXED
    };
    let p = random_problem(seed, n, m, shape);
    check_f64::<15, 30>(&p)?;
    Ok(())
}

/// The body of `semidefinite_hessians_with_small_curvature_are_solved`:
/// `H` of rank `rank ≤ n − 2` plus `μ u uᵀ` for a random unit `u`.
fn small_curvature_case(
    seed: u64,
    n: usize,
    m: usize,
    rank: usize,
    log_mu: f64,
) -> Result<(), TestCaseError> {
    let shape = Shape {
        rank: Some(rank.min(n - 2)),
        soft: 0.1,
        ..MIXED
    };
    let mut p = random_problem(seed, n, m, shape);
    let mut r = Rng(seed ^ 0x5EED_CAFE);
    let u: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    let norm2: f64 = u.iter().map(|x| x * x).sum();
    let mu = 10f64.powf(log_mu);
    for i in 0..n {
        for j in 0..n {
            p.h[i * n + j] += mu * u[i] * u[j] / norm2;
        }
    }
    check_f64::<15, 30>(&p)?;
    Ok(())
}

/// Found by the random-seed hunt (`INFEAT_PROPTEST_SEED=random`) on rank
/// 1–3 Hessians. With the old proximal weight `δ = ε^(1/3)` (6e-6) the
/// rounds' factor `H + δI` had a condition of 1e5 and the solves lost the
/// digits the tolerances need: KKT residuals of 1e-8 to 7e-8,
/// `NumericalFailure`, or the iteration cap. `δ` is now `1e-3` (lowered
/// only when the rounds converge slowly). The last two are the cycling
/// seeds: a row violated by 1.9e-9 re-entering with a multiplier of 7e6
/// and leaving on the next step, forever (now set aside like any
/// violation below `infeasibility_tolerance` that keeps coming back).
#[test]
fn semidefinite_regressions_of_the_hunt() {
    for (seed, n, m, rank) in [
        (2081839985396472669, 10, 25, 1),
        (17248026062484658482, 4, 27, 3),
        (4164015199226442484, 4, 12, 1),
        (10153723290015343119, 4, 23, 1),
        (8170995052502608916, 11, 29, 3),
        (13170234202646317490, 2, 3, 1),
        (2402337384850717507, 3, 14, 2),
        (17502177030278113529, 6, 18, 1),
        (7742219847195622137, 5, 26, 3),
        // Clarabel's value is wrong here, not infeat's (see `check_f64`).
        (12518956060376087128, 2, 16, 1),
    ] {
        semidefinite_case(seed, n, m, rank)
            .unwrap_or_else(|e| panic!("seed {seed} n {n} m {m} rank {rank}: {e}"));
    }
}

/// Found by a sweep of small-curvature Hessians: a rank-3 `H` of size 4 whose
/// Cholesky factor ended on a pivot of 6.6e-11 (rounding, not curvature)
/// passed the semidefinite test at `ε^(2/3)` and came out a wrong `Optimal`
/// (objective −0.825 against Clarabel's −0.879, complementarity 0.076).
#[test]
fn near_singular_hessian_regression_seed_18093159083406644621() {
    let shape = Shape {
        rank: Some(2),
        soft: 0.1,
        ..MIXED
    };
    let mut p = random_problem(18093159083406644621, 4, 1, shape);
    let mu = 0.0016268457906497152;
    let u = [
        -0.5275178609099893,
        -0.4130401879153449,
        0.5019814958598766,
        -0.6351924353252785,
    ];
    let norm2: f64 = u.iter().map(|x| x * x).sum();
    for i in 0..4 {
        for j in 0..4 {
            p.h[i * 4 + j] += mu * u[i] * u[j] / norm2;
        }
    }
    check_f64::<15, 30>(&p).expect("solved");
}

/// Found by the random-seed hunt: the reference, Clarabel at 1e-10, stalled
/// on these (rows of zeros are now left out, and a stall is retried at 1e-8).
#[test]
fn small_regressions_of_the_hunt() {
    for (seed, n, m, tight) in [
        (484198959221722953, 2, 9, 0.29340202842384294),
        (11277345998997377091, 2, 3, 0.6139948982427167),
    ] {
        small_case(seed, n, m, tight, 0.0, 0.0)
            .unwrap_or_else(|e| panic!("seed {seed} n {n} m {m}: {e}"));
    }
}

/// Found by the random-seed hunt (`INFEAT_PROPTEST_SEED=random`): f32
/// cycles to the iteration cap on this contradiction (see the body).
#[test]
fn contradiction_regression_seed_3752228440944494166() {
    contradiction_case(3752228440944494166, 12, 18, 0).expect("reported infeasible");
}

/// Found by the random-seed hunt (`INFEAT_PROPTEST_SEED=random`): a rank-7
/// `H` of size 8 whose last Cholesky pivot, built up from rounding, passed
/// the pivot test (3.5e-11 against 4.8e-12); the unregularised solve saw a
/// dual ray on this feasible box-only problem and said `Infeasible`. An
/// unregularised `Infeasible` is now checked on `H + δI`.
#[test]
fn semidefinite_regression_seed_16297524366435107989() {
    semidefinite_case(16297524366435107989, 8, 0, 7).expect("solved");
}

/// The body of `f32_matches_f64_at_smpc_sizes`.
fn smpc_f32_case(seed: u64, n: usize, m: usize) -> Result<(), TestCaseError> {
    let p = random_problem(
        seed,
        n,
        m,
        Shape {
            tight: 0.05,
            dup: 0.05,
            ..MIXED
        },
    );
    let o64 = solve_with::<f64, 60, 240>(&p);
    prop_assert_eq!(o64.status, QpStatus::Optimal);
    let o32 = solve_with::<f32, 60, 240>(&p);
    check_f32_against(&p, &o64, &o32)
}

/// Found by the random-seed hunt: f32 0.3 % off f64 (1.6504 against
/// 1.6456 for the first) where duplicated rows are active with large
/// multipliers; the flat 1e-3 bound was tighter than f32's own tolerances
/// allow there.
#[test]
fn f32_smpc_sized_regressions_of_the_hunt() {
    for (seed, n, m) in [
        (7767604762298547867, 49, 239),
        (16226759592335261978, 39, 131),
        (1318420710459331543, 53, 160),
        (7183689883085925749, 45, 226),
    ] {
        smpc_f32_case(seed, n, m).unwrap_or_else(|e| panic!("seed {seed} n {n} m {m}: {e}"));
    }
}

/// f32's answer `o32` against the f64 solution `o64` of the same problem.
fn check_f32_against(p: &Problem, o64: &Outcome, o32: &Outcome) -> Result<(), TestCaseError> {
    // f32 may leave a constraint violated by up to its infeasibility
    // tolerance √ε (relative to the constraint's scale), which moves the
    // objective by up to Σ |multiplier| · √ε · scale: nearly dependent
    // active rows have multipliers of 100–650 on objectives of 2–10
    // (the random-seed hunt's counterexamples, e.g. seed
    // 9995392762527090157: f32 −2.3975 against f64 −2.3818).
    let tol = 1e-3 * o64.objective.abs().max(1.0);
    let sensitivity = f64::from(f32::EPSILON).sqrt() * multiplier_weight(p, o64);
    if sensitivity <= tol {
        prop_assert_eq!(o32.status, QpStatus::Optimal);
        prop_assert!(
            (o32.objective - o64.objective).abs() <= tol,
            "f32 {} vs f64 {}",
            o32.objective,
            o64.objective
        );
        let k = kkt(p, o32);
        prop_assert!(k.max() <= 1e-3, "f32 KKT {:?}", k);
    } else if o32.status == QpStatus::Optimal {
        prop_assert!(
            (o32.objective - o64.objective).abs() <= tol + sensitivity,
            "f32 {} vs f64 {} (allowed {})",
            o32.objective,
            o64.objective,
            tol + sensitivity
        );
    } else {
        // Nearly parallel active rows: in f32 such a problem may be
        // indistinguishable from an infeasible one; it must only return
        // a status (never a wrong `Optimal`).
        prop_assert!(o32.iterations <= QpSettings::<f32>::default().max_iterations);
    }
    Ok(())
}

/// The body of `small_problems_meet_kkt_and_match_clarabel`.
fn small_case(
    seed: u64,
    n: usize,
    m: usize,
    tight: f64,
    dup: f64,
    eq: f64,
) -> Result<(), TestCaseError> {
    let shape = Shape {
        tight,
        dup,
        eq,
        ..MIXED
    };
    let p = random_problem(seed, n, m, shape);
    let o64 = check_f64::<12, 30>(&p)?;
    let o32 = solve_with::<f32, 12, 30>(&p);
    check_f32_against(&p, &o64, &o32)
}

/// Found by the random-seed hunt: f32 within its tolerance on nearly
/// dependent active rows (multipliers 164 and 143 on an objective of 2.4).
#[test]
fn f32_regression_seed_9995392762527090157() {
    small_case(
        9995392762527090157,
        3,
        10,
        0.47596987504645744,
        0.36496276818025164,
        0.19473452569628946,
    )
    .expect("within the derived tolerance");
}

/// Found by the random-seed hunt: f32 reports `NumericalFailure` (multiplier 113).
#[test]
fn f32_regression_seed_18165373655612486169() {
    small_case(
        18165373655612486169,
        10,
        28,
        0.6608806567034958,
        0.3730619004707371,
        0.19628228232702788,
    )
    .expect("a status");
}

/// Found by the random-seed hunt: f32 within its tolerance (multiplier 647).
#[test]
fn f32_regression_seed_1222009764040999014() {
    small_case(
        1222009764040999014,
        12,
        23,
        0.8017049387748159,
        0.1477405019376057,
        0.15925060583418224,
    )
    .expect("within the derived tolerance");
}

/// Found by the random-seed hunt (see `check_f64`).
#[test]
fn semidefinite_regression_seed_7586998557127263415() {
    semidefinite_case(7586998557127263415, 3, 23, 2).expect("solved");
}

/// Found by the random-seed hunt: a constraint set aside as rounding noise
/// during the proximal rounds was violated at the end (`NumericalFailure`);
/// set-aside constraints now compete again before the solver gives up.
#[test]
fn semidefinite_regression_seed_16385747943530052317() {
    semidefinite_case(16385747943530052317, 7, 24, 2).expect("solved");
}

fn add_row(p: &mut Problem, row: &[f64], lo: f64, hi: f64, rho: f64) {
    p.a.extend_from_slice(row);
    p.bl.push(lo);
    p.bu.push(hi);
    p.soft.push(rho);
    p.m += 1;
}

/// Along sequences of slowly changing problems (a receding horizon), warm
/// starts from the previous working set need fewer iterations in total and
/// land on the cold solution.
#[test]
fn warm_starts_along_a_sequence_save_iterations() {
    let (mut warm_total, mut cold_total) = (0u32, 0u32);
    for seq in 0..10u64 {
        let base = random_problem(seq * 7919 + 1, 30, 90, MIXED);
        let mut warm: Box<DenseQp<f64, 30, 90>> = Box::default();
        let mut fresh: Box<DenseQp<f64, 30, 90>> = Box::default();
        let mut r = Rng(seq);
        let mut p = base.clone();
        for _ in 0..8 {
            for gi in p.g.iter_mut() {
                *gi += 0.05 * r.normal();
            }
            load(&p, &mut warm);
            load(&p, &mut fresh);
            let w = {
                let info = warm.solve(&QpSettings::default());
                outcome(&warm, info)
            };
            let c = {
                let info = fresh.solve(&cold());
                outcome(&fresh, info)
            };
            assert_eq!(w.status, QpStatus::Optimal);
            assert_eq!(c.status, QpStatus::Optimal);
            assert!(rel_gap(w.objective, c.objective) < 1e-10);
            warm_total += u32::from(w.iterations);
            cold_total += u32::from(c.iterations);
        }
    }
    assert!(
        warm_total <= cold_total,
        "warm {warm_total} cold {cold_total}"
    );
}

/// The iteration cap is honoured and reported.
#[test]
fn iteration_cap_is_reported() {
    let p = random_problem(
        3,
        30,
        90,
        Shape {
            tight: 0.0,
            ..MIXED
        },
    );
    let mut qp: Box<DenseQp<f64, 30, 90>> = Box::default();
    load(&p, &mut qp);
    let full = qp.solve(&cold());
    assert_eq!(full.status, QpStatus::Optimal);
    assert!(full.iterations > 3);
    let capped = qp.solve(&QpSettings {
        max_iterations: 3,
        ..cold()
    });
    assert_eq!(capped.status, QpStatus::IterationLimit);
    assert_eq!(capped.iterations, 3);
}

/// The work cap stops a solve only when its count is reached: capped at
/// exactly the work an uncapped solve did, a solve repeats it to the bit;
/// capped at a share of it, the solve stops at `IterationLimit` with fewer
/// iterations and no more work than the uncapped one, having reached the
/// cap, and `clamp_to_bounds` moves that iterate into the simple bounds
/// with `A x` recomputed (checked against the product formed here).
#[test]
fn the_work_cap_stops_at_its_count_and_the_clamp_meets_the_bounds() {
    let mut stopped = 0;
    let mut moved = 0;
    for seed in 0..30u64 {
        let p = random_problem(seed, 20, 60, Shape { soft: 0.3, ..MIXED });
        let mut qp: Box<DenseQp<f64, 20, 60>> = Box::default();
        load(&p, &mut qp);
        let full = qp.solve(&cold());
        let full_out = outcome(&qp, full);
        let work = qp.work();
        assert!(work > 0, "seed {seed}");
        let exact = qp.solve(&QpSettings {
            max_work: work,
            ..cold()
        });
        assert_eq!(exact.status, full.status, "seed {seed}");
        assert_eq!(exact.iterations, full.iterations, "seed {seed}");
        assert_eq!(qp.work(), work, "seed {seed}");
        assert_eq!(outcome(&qp, exact).x, full_out.x, "seed {seed}");
        if full.status != QpStatus::Optimal || full.iterations < 4 {
            continue;
        }
        let cap = work / 2;
        let capped = qp.solve(&QpSettings {
            max_work: cap,
            ..cold()
        });
        assert_eq!(capped.status, QpStatus::IterationLimit, "seed {seed}");
        assert!(capped.iterations < full.iterations, "seed {seed}");
        assert!(qp.work() >= cap && qp.work() <= work, "seed {seed}");
        stopped += 1;
        let before: Vec<f64> = (0..p.n).map(|i| qp.solution()[i]).collect();
        qp.clamp_to_bounds();
        for i in 0..p.n {
            let x = qp.solution()[i];
            assert!(p.lb[i] <= x && x <= p.ub[i], "seed {seed}: x{i} = {x}");
            assert_eq!(x, before[i].clamp(p.lb[i], p.ub[i]), "seed {seed}");
            moved += usize::from(x != before[i]);
        }
        for j in 0..p.m {
            let ax: f64 = (0..p.n).map(|c| p.a[j * p.n + c] * qp.solution()[c]).sum();
            assert!(
                (qp.row_values()[j] - ax).abs() <= 1e-12 * ax.abs().max(1.0),
                "seed {seed}: row {j}"
            );
        }
    }
    // The check has teeth: solves were cut off, and their iterates lay
    // outside the bounds.
    assert!(
        stopped > 10 && moved > 10,
        "{stopped} cut off, {moved} moved"
    );
}

/// `hard_violation` is the largest violation of a hard bound or row,
/// relative to `max(1, |bound|)`: checked against the same measure computed
/// here from the data and `x`, on solves cut off by the iteration cap (whose
/// dual iterates are primal infeasible) and on optimal ones (within the
/// primal tolerance).
#[test]
fn hard_violation_matches_an_independent_residual() {
    let mut capped_infeasible = 0;
    for seed in 0..30u64 {
        let p = random_problem(seed, 20, 60, Shape { soft: 0.3, ..MIXED });
        let mut qp: Box<DenseQp<f64, 20, 60>> = Box::default();
        load(&p, &mut qp);
        for cap in [2u16, 5, 1000] {
            let info = qp.solve(&QpSettings {
                max_iterations: cap,
                ..cold()
            });
            let o = outcome(&qp, info);
            let rel = |v: f64, lo: f64, hi: f64| {
                let above = if hi.is_finite() {
                    (v - hi) / hi.abs().max(1.0)
                } else {
                    0.0
                };
                let below = if lo.is_finite() {
                    (lo - v) / lo.abs().max(1.0)
                } else {
                    0.0
                };
                above.max(below).max(0.0)
            };
            let mut own = 0.0f64;
            for i in 0..p.n {
                own = own.max(rel(o.x[i], p.lb[i], p.ub[i]));
            }
            for j in (0..p.m).filter(|&j| p.soft[j] == 0.0) {
                let ax: f64 = (0..p.n).map(|c| p.a[j * p.n + c] * o.x[c]).sum();
                own = own.max(rel(ax, p.bl[j], p.bu[j]));
            }
            let reported = qp.hard_violation();
            assert!(
                (reported - own).abs() <= 1e-9 * own.max(1.0),
                "seed {seed} cap {cap}: reported {reported}, computed {own}"
            );
            if o.status == QpStatus::Optimal {
                assert!(reported <= QpSettings::<f64>::default().primal_tolerance);
            } else if reported > 1e-6 {
                capped_infeasible += 1;
            }
        }
    }
    // The check has teeth: capped iterates do violate hard constraints.
    assert!(capped_infeasible > 10, "{capped_infeasible}");
}

/// The random-seed hunt's degenerate vertices at the SMPC's sizes: about
/// 40 % of 220 rows tight at one point, so the optimum has far more tight
/// rows than variables and the rows set aside depend on the working set
/// with coefficients up to 1e4. Unrefined, the members held to 5e-11, which
/// those coefficients turned into 4.1e-8 (seed 8677720997684969625) outside
/// a set-aside row, beyond the `infeasibility_tolerance` (1.5e-8) the end
/// accepts: `NumericalFailure` after 417 iterations. Refined (see
/// `REFINEMENT_STEPS_DEGENERATE` in the solver) they meet the KKT
/// conditions to 3e-12 and Clarabel's objective.
#[test]
fn degenerate_vertex_regressions_of_the_hunt() {
    for (seed, n, m, tight) in [
        (8677720997684969625, 42, 218, 0.44054384275762043),
        (14693210338427211244, 44, 233, 0.36167529020629374),
    ] {
        let p = random_problem(seed, n, m, Shape { tight, ..MIXED });
        check_f64::<60, 240>(&p).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    }
}

//! Building condensed MPC QPs: affine functions of the decision variables,
//! a builder that sums weighted squares and rows into a [`QpData`], and the
//! condensing of a linear(ised) system's trajectory over the horizon.

// Matrix code indexes several arrays with one loop variable; iterator
// chains would hide the algebra.
#![allow(clippy::needless_range_loop)]

use super::data::{QpData, HORIZON, INPUTS, NV};

/// An affine function `cᵀx + d` of the decision variables.
#[derive(Debug, Clone)]
pub(super) struct Expr {
    c: Vec<f64>,
    d: f64,
}

impl Expr {
    pub(super) fn constant(d: f64) -> Self {
        Expr {
            c: vec![0.0; NV],
            d,
        }
    }
    pub(super) fn var(i: usize) -> Self {
        let mut e = Expr::constant(0.0);
        e.c[i] = 1.0;
        e
    }
    pub(super) fn sub(&self, o: &Expr) -> Expr {
        Expr {
            c: self.c.iter().zip(&o.c).map(|(a, b)| a - b).collect(),
            d: self.d - o.d,
        }
    }
    pub(super) fn scale(&self, s: f64) -> Expr {
        Expr {
            c: self.c.iter().map(|a| a * s).collect(),
            d: self.d * s,
        }
    }
    pub(super) fn add(&self, o: &Expr) -> Expr {
        self.sub(&o.scale(-1.0))
    }
}

/// Accumulates `Σ w (e − target)²` and rows into a QP.
pub(super) struct Builder {
    h: Vec<f64>,
    g: Vec<f64>,
    c0: f64,
    rows: Vec<(Vec<f64>, f64, f64, f64)>,
    /// Variable lower bounds (−∞ until set).
    pub(super) lb: Vec<f64>,
    /// Variable upper bounds (+∞ until set).
    pub(super) ub: Vec<f64>,
}

impl Builder {
    pub(super) fn new() -> Self {
        Builder {
            h: vec![0.0; NV * NV],
            g: vec![0.0; NV],
            c0: 0.0,
            rows: Vec::new(),
            lb: vec![f64::NEG_INFINITY; NV],
            ub: vec![f64::INFINITY; NV],
        }
    }
    /// `w (e − target)²` = ½ xᵀ(2w c cᵀ)x + 2w (d − target) cᵀx + w (d − target)².
    pub(super) fn square(&mut self, e: &Expr, target: f64, w: f64) {
        let r = e.d - target;
        let nz: Vec<usize> = (0..NV).filter(|&i| e.c[i] != 0.0).collect();
        for &i in &nz {
            for &j in &nz {
                self.h[i * NV + j] += 2.0 * w * e.c[i] * e.c[j];
            }
            self.g[i] += 2.0 * w * r * e.c[i];
        }
        self.c0 += w * r * r;
    }
    pub(super) fn row(&mut self, e: &Expr, lo: f64, hi: f64, soft: f64) {
        self.rows.push((e.c.clone(), lo - e.d, hi - e.d, soft));
    }
    pub(super) fn finish(self, name: String, rows_per_stage: usize, shift: bool) -> QpData {
        let m = self.rows.len();
        QpData {
            name,
            n: NV,
            m,
            h: self.h.chunks(NV).map(|r| r.to_vec()).collect(),
            g: self.g,
            c0: self.c0,
            a: self.rows.iter().map(|r| r.0.clone()).collect(),
            bl: self.rows.iter().map(|r| r.1).collect(),
            bu: self.rows.iter().map(|r| r.2).collect(),
            lb: self.lb,
            ub: self.ub,
            soft: self.rows.iter().map(|r| r.3).collect(),
            rows_per_stage,
            shift,
            x: Vec::new(),
            objective: f64::NAN,
            infeat_us: f64::NAN,
            infeat_warm_us: f64::NAN,
        }
    }
}

/// State trajectory of a linear(ised) system as affine functions of the
/// inputs: `s_k = s_nom_k + G_k (u − u_nom)`, from per-stage Jacobians.
pub(super) fn condense(
    a: &[Vec<Vec<f64>>],
    b: &[Vec<Vec<f64>>],
    s_nom: &[Vec<f64>],
    u_nom: &[f64],
) -> Vec<Vec<Expr>> {
    let ns = s_nom[0].len();
    let mut states: Vec<Vec<Expr>> = Vec::with_capacity(HORIZON + 1);
    // δs_0 = 0.
    let mut ds: Vec<Expr> = (0..ns).map(|_| Expr::constant(0.0)).collect();
    let du = |k: usize, c: usize| {
        let mut e = Expr::var(k * INPUTS + c);
        e.d = -u_nom[k * INPUTS + c];
        e
    };
    for k in 0..=HORIZON {
        states.push(
            (0..ns)
                .map(|i| {
                    let mut e = ds[i].clone();
                    e.d += s_nom[k][i];
                    e
                })
                .collect(),
        );
        if k == HORIZON {
            break;
        }
        let next: Vec<Expr> = (0..ns)
            .map(|i| {
                let mut e = Expr::constant(0.0);
                for j in 0..ns {
                    if a[k][i][j] != 0.0 {
                        e = e.add(&ds[j].scale(a[k][i][j]));
                    }
                }
                for c in 0..INPUTS {
                    if b[k][i][c] != 0.0 {
                        e = e.add(&du(k, c).scale(b[k][i][c]));
                    }
                }
                e
            })
            .collect();
        ds = next;
    }
    states
}

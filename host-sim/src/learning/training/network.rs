//! One network as the trainer holds it (the paper's 3 → 3 × 20 ReLU → 1
//! network, its parameters flat in the core's order) and its gradients: the
//! L1 loss's and the monotonicity penalty's, by hand-written reverse passes.

use infeat::mlp::{FeatureMlp, MlpError, Standardisation};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Inputs of every network.
pub(super) const IN: usize = 3;
/// Units per hidden layer.
const H: usize = 20;
/// Parameters of one network (941).
pub const PARAMS: usize = FeatureMlp::<f64>::PARAMS;

// Offsets of the blocks in the core's flat parameter order.
const W1: usize = 0;
const B1: usize = W1 + H * IN;
const W2: usize = B1 + H;
const B2: usize = W2 + H * H;
const W3: usize = B2 + H;
const B3: usize = W3 + H * H;
const W4: usize = B3 + H;
const B4: usize = W4 + H;
const _: () = assert!(B4 + 1 == PARAMS);

/// One network as the trainer holds it: the flat parameters in the core's
/// order and the standardisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    pub(super) params: Box<[f64; PARAMS]>,
    scaling: Standardisation<f64, IN>,
}

/// Post-activations of the three hidden layers of one forward pass.
#[derive(Debug, Clone, Copy)]
struct Activations {
    a1: [f64; H],
    a2: [f64; H],
    a3: [f64; H],
}

impl Activations {
    const ZERO: Self = Self {
        a1: [0.0; H],
        a2: [0.0; H],
        a3: [0.0; H],
    };
}

/// `out = relu(W x + b)` (or without ReLU), `W` row-major `[O][I]`.
#[inline(always)]
fn dense<const I: usize, const O: usize>(
    w: &[f64],
    b: &[f64],
    x: &[f64; I],
    out: &mut [f64; O],
    relu: bool,
) {
    for ((o, row), &bias) in out.iter_mut().zip(w.chunks_exact(I)).zip(b) {
        let mut s = bias;
        for (wi, xi) in row.iter().zip(x) {
            s += wi * xi;
        }
        *o = if relu && s < 0.0 { 0.0 } else { s };
    }
}

/// Adds the layer's parameter gradient for output adjoint `delta` and
/// input `x`.
#[inline(always)]
fn accumulate<const I: usize, const O: usize>(
    gw: &mut [f64],
    gb: &mut [f64],
    delta: &[f64; O],
    x: &[f64; I],
) {
    for ((row, g), &d) in gw.chunks_exact_mut(I).zip(gb.iter_mut()).zip(delta) {
        *g += d;
        for (gwi, xi) in row.iter_mut().zip(x) {
            *gwi += d * xi;
        }
    }
}

/// The adjoint of the layer's input, `Wᵀ delta`, masked by the ReLU of the
/// layer below (its post-activation `below`, zero where inactive).
#[inline(always)]
fn pull_back<const I: usize, const O: usize>(
    w: &[f64],
    delta: &[f64; O],
    below: &[f64; I],
) -> [f64; I] {
    let mut adj = [0.0; I];
    for (row, &d) in w.chunks_exact(I).zip(delta) {
        for (a, wi) in adj.iter_mut().zip(row) {
            *a += wi * d;
        }
    }
    for (a, &h) in adj.iter_mut().zip(below) {
        if h <= 0.0 {
            *a = 0.0;
        }
    }
    adj
}

impl Network {
    /// He-uniform weights, zero biases.
    pub(super) fn initial(scaling: Standardisation<f64, IN>, rng: &mut ChaCha8Rng) -> Self {
        let mut params = Box::new([0.0; PARAMS]);
        for (start, end, fan_in) in [(W1, B1, IN), (W2, B2, H), (W3, B3, H), (W4, B4, H)] {
            let bound = (6.0 / fan_in as f64).sqrt();
            for p in params.get_mut(start..end).into_iter().flatten() {
                *p = rng.random_range(-bound..bound);
            }
        }
        Self { params, scaling }
    }

    /// A network from parameters in the core's order.
    pub fn from_params(
        params: &[f64],
        scaling: Standardisation<f64, IN>,
    ) -> Result<Self, MlpError> {
        let params: Box<[f64; PARAMS]> =
            params
                .to_vec()
                .into_boxed_slice()
                .try_into()
                .map_err(|p: Box<[f64]>| MlpError::WrongLength {
                    expected: PARAMS,
                    got: p.len(),
                })?;
        if let Some(index) = params.iter().position(|p| !p.is_finite()) {
            return Err(MlpError::NonFinite { index });
        }
        Ok(Self { params, scaling })
    }

    /// The parameters in the core's order (see [`infeat::mlp`]).
    pub fn params(&self) -> &[f64] {
        &self.params[..]
    }

    /// The standardisation.
    pub fn scaling(&self) -> &Standardisation<f64, IN> {
        &self.scaling
    }

    pub(super) fn standardise(&self, x: &[f64; IN]) -> [f64; IN] {
        let (m, s) = (self.scaling.in_mean(), self.scaling.in_std());
        std::array::from_fn(|i| (x[i] - m[i]) / s[i])
    }

    /// Output in standardised units, keeping the activations.
    #[inline(always)]
    fn pass(&self, z: &[f64; IN], act: &mut Activations) -> f64 {
        let p = &self.params[..];
        dense(&p[W1..B1], &p[B1..W2], z, &mut act.a1, true);
        dense(&p[W2..B2], &p[B2..W3], &act.a1, &mut act.a2, true);
        dense(&p[W3..B3], &p[B3..W4], &act.a2, &mut act.a3, true);
        let mut y = [0.0; 1];
        dense(&p[W4..B4], &p[B4..], &act.a3, &mut y, false);
        y[0]
    }

    /// The trainer's own prediction at the raw input `x`.
    pub fn predict(&self, x: &[f64; IN]) -> f64 {
        let mut act = Activations::ZERO;
        let y = self.pass(&self.standardise(x), &mut act);
        self.scaling.out_mean() + self.scaling.out_std() * y
    }

    /// The core model with these parameters and this standardisation.
    pub fn to_feature_mlp(&self) -> Result<FeatureMlp<f64>, MlpError> {
        FeatureMlp::from_params(self.params(), self.scaling)
    }

    /// Adds the gradient of `|y − target| · weight` (standardised units) at
    /// `z` to `grad` and returns `|y − target|`.
    pub(super) fn backprop(
        &self,
        z: &[f64; IN],
        target: f64,
        weight: f64,
        grad: &mut [f64],
    ) -> f64 {
        let mut act = Activations::ZERO;
        let err = self.pass(z, &mut act) - target;
        let dy = if err > 0.0 {
            weight
        } else if err < 0.0 {
            -weight
        } else {
            0.0
        };
        let p = &self.params[..];
        let (g123, g4) = grad.split_at_mut(W4);
        let (gw4, gb4) = g4.split_at_mut(H);
        accumulate(gw4, gb4, &[dy], &act.a3);
        let d3 = pull_back(&p[W4..B4], &[dy], &act.a3);
        let (g12, g3) = g123.split_at_mut(W3);
        let (gw3, gb3) = g3.split_at_mut(H * H);
        accumulate(gw3, gb3, &d3, &act.a2);
        let d2 = pull_back(&p[W3..B3], &d3, &act.a2);
        let (g1, g2) = g12.split_at_mut(W2);
        let (gw2, gb2) = g2.split_at_mut(H * H);
        accumulate(gw2, gb2, &d2, &act.a1);
        let d1 = pull_back(&p[W2..B2], &d2, &act.a1);
        let (gw1, gb1) = g1.split_at_mut(H * IN);
        accumulate(gw1, gb1, &d1, z);
        err.abs()
    }
}

impl Network {
    /// The slope `s = ∂y/∂z_u` (standardised units) at `z` and, when
    /// `s < margin`, adds the gradient of `weight · (margin − s)` to `grad`.
    ///
    /// With the ReLU masks of the pass fixed, `s = w4ᵀ D3 W3 D2 W2 D1 W1[:, u]`
    /// is multilinear in the weights and independent of the biases, so its
    /// parameter gradient is one more reverse pass over the forward
    /// tangents `t_k` (the activations' derivatives along `z_u`).
    pub(super) fn backprop_slope_penalty(
        &self,
        z: &[f64; IN],
        margin: f64,
        weight: f64,
        grad: &mut [f64],
    ) -> f64 {
        let mut act = Activations::ZERO;
        self.pass(z, &mut act);
        let p = &self.params[..];
        let mask = |t: &mut [f64; H], a: &[f64; H]| {
            for (ti, &ai) in t.iter_mut().zip(a) {
                if ai <= 0.0 {
                    *ti = 0.0;
                }
            }
        };
        let mut t1: [f64; H] =
            std::array::from_fn(|j| p.get(W1 + j * IN + 2).copied().unwrap_or(0.0));
        mask(&mut t1, &act.a1);
        let mut t2 = [0.0; H];
        dense(&p[W2..B2], &[0.0; H], &t1, &mut t2, false);
        mask(&mut t2, &act.a2);
        let mut t3 = [0.0; H];
        dense(&p[W3..B3], &[0.0; H], &t2, &mut t3, false);
        mask(&mut t3, &act.a3);
        let slope: f64 = p[W4..B4].iter().zip(&t3).map(|(w, t)| w * t).sum();
        if slope >= margin {
            return slope;
        }
        let ds = -weight;
        let mut no_bias = [0.0; H];
        for (g, t) in grad[W4..B4].iter_mut().zip(&t3) {
            *g += ds * t;
        }
        let l3 = pull_back(&p[W4..B4], &[ds], &act.a3);
        accumulate(&mut grad[W3..B3], &mut no_bias, &l3, &t2);
        let l2 = pull_back(&p[W3..B3], &l3, &act.a2);
        accumulate(&mut grad[W2..B2], &mut no_bias, &l2, &t1);
        let l1 = pull_back(&p[W2..B2], &l2, &act.a1);
        for (row, l) in grad[W1..B1].chunks_exact_mut(IN).zip(&l1) {
            if let Some(g) = row.get_mut(2) {
                *g += l;
            }
        }
        slope
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    fn test_network(seed: u64) -> Network {
        let scaling = Standardisation::new([0.3, -0.1, 0.5], [0.7, 0.4, 0.6], 0.2, 1.5)
            .expect("valid scaling");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut net = Network::initial(scaling, &mut rng);
        for b in [B1..W2, B2..W3, B3..W4, B4..PARAMS] {
            for p in net.params.get_mut(b).into_iter().flatten() {
                *p = rng.random_range(-0.3..0.3);
            }
        }
        net
    }

    /// The parameter blocks, for reporting and coverage.
    const BLOCKS: [(&str, std::ops::Range<usize>); 8] = [
        ("W1", W1..B1),
        ("b1", B1..W2),
        ("W2", W2..B2),
        ("b2", B2..W3),
        ("W3", W3..B3),
        ("b3", B3..W4),
        ("w4", W4..B4),
        ("b4", B4..PARAMS),
    ];

    /// Inputs (standardised units) at which the gradients are checked.
    const PROBES: [[f64; IN]; 3] = [[0.4, -1.1, 0.8], [-0.7, 0.3, -0.2], [1.2, 0.9, 1.5]];

    /// The smallest `|pre-activation|` of the hidden units at `z`: a
    /// central difference with step `h` is exact (up to rounding) only if no
    /// ReLU changes side, which a step of `h` in one parameter cannot do
    /// when this is much larger than `h` times the largest activation.
    fn min_abs_preactivation(net: &Network, z: &[f64; IN]) -> f64 {
        let p = &net.params[..];
        let mut pre1 = [0.0; H];
        dense(&p[W1..B1], &p[B1..W2], z, &mut pre1, false);
        let a1 = pre1.map(|x| x.max(0.0));
        let mut pre2 = [0.0; H];
        dense(&p[W2..B2], &p[B2..W3], &a1, &mut pre2, false);
        let a2 = pre2.map(|x| x.max(0.0));
        let mut pre3 = [0.0; H];
        dense(&p[W3..B3], &p[B3..W4], &a2, &mut pre3, false);
        pre1.iter()
            .chain(&pre2)
            .chain(&pre3)
            .fold(f64::INFINITY, |m, x| m.min(x.abs()))
    }

    /// Finite-difference step of both gradient tests.
    const H_STEP: f64 = 1e-6;

    /// `|numeric − analytic| ≤ 1e-7 · |analytic| + 1e-8`. With the ReLU
    /// masks fixed the output is linear in any single parameter (each
    /// appears once in the chain of layers), and so is the slope `∂y/∂z_u`
    /// (it is multilinear in the weights and does not depend on the
    /// biases), so a central difference is exact but for rounding: about
    /// `ε·|y|/h ≈ 1e-16 · 3 / 1e-6 ≈ 3e-10` here. The bound is 30 times
    /// that, while a wrong index, a missed ReLU mask or a factor error
    /// shows as an error of the size of the entry itself (entries of
    /// interest are 1e-3 to 1).
    fn close(numeric: f64, analytic: f64) -> bool {
        (numeric - analytic).abs() <= 1e-7 * analytic.abs() + 1e-8
    }

    /// In every block, at least half of the entries that can have a
    /// gradient (`expected`) had a sizeable one at some probe, so the
    /// tolerance above is tested against non-trivial values everywhere.
    fn assert_every_block_covered(nonzero: &[bool], expected: impl Fn(usize) -> bool) {
        for (name, range) in BLOCKS {
            let candidates: Vec<usize> = range.filter(|&i| expected(i)).collect();
            let covered = candidates
                .iter()
                .filter(|&&i| nonzero.get(i).copied().unwrap_or(false))
                .count();
            assert!(
                covered * 2 >= candidates.len(),
                "block {name}: only {covered} of {} entries had a gradient above 1e-3",
                candidates.len()
            );
        }
    }

    /// The L1 loss's gradient, every one of the 941 parameters at three
    /// inputs, with the error on either side of the target.
    #[test]
    fn gradient_matches_finite_differences() {
        let net = test_network(5);
        let weight = 0.37;
        let mut nonzero = vec![false; PARAMS];
        for z in PROBES {
            assert!(
                min_abs_preactivation(&net, &z) > 1e-3,
                "probe {z:?} near a kink"
            );
            let mut act = Activations::ZERO;
            let y = net.pass(&z, &mut act);
            // Target above and below the output: both signs of the error.
            for target in [y - 2.0, y + 1.5] {
                let loss = |n: &Network| {
                    let mut act = Activations::ZERO;
                    weight * (n.pass(&z, &mut act) - target).abs()
                };
                let mut grad = vec![0.0; PARAMS];
                let err = net.backprop(&z, target, weight, &mut grad);
                assert!((err - (y - target).abs()).abs() < 1e-12);
                for i in 0..PARAMS {
                    let mut plus = net.clone();
                    plus.params[i] += H_STEP;
                    let mut minus = net.clone();
                    minus.params[i] -= H_STEP;
                    let numeric = (loss(&plus) - loss(&minus)) / (2.0 * H_STEP);
                    assert!(
                        close(numeric, grad[i]),
                        "param {i}: numeric {numeric}, analytic {}",
                        grad[i]
                    );
                    nonzero[i] |= grad[i].abs() > 1e-3;
                }
            }
        }
        assert_every_block_covered(&nonzero, |_| true);
    }

    /// The monotonicity penalty: its slope against a finite difference in
    /// the command input, and its parameter gradient (of
    /// `weight · (margin − slope)` while active) against finite
    /// differences of that slope, every parameter at three inputs; an
    /// inactive penalty adds nothing.
    #[test]
    fn slope_penalty_gradient_matches_finite_differences() {
        let net = test_network(11);
        let weight = 0.6;
        let mut nonzero = vec![false; PARAMS];
        let slope_of = |n: &Network, z: &[f64; IN]| {
            let mut scratch = vec![0.0; PARAMS];
            // margin −∞: never active, so only the slope is computed.
            n.backprop_slope_penalty(z, f64::NEG_INFINITY, weight, &mut scratch)
        };
        for z in PROBES {
            assert!(
                min_abs_preactivation(&net, &z) > 1e-3,
                "probe {z:?} near a kink"
            );
            let slope = slope_of(&net, &z);
            let output_at = |u: f64| {
                let mut act = Activations::ZERO;
                net.pass(&[z[0], z[1], u], &mut act)
            };
            let numeric_slope =
                (output_at(z[2] + H_STEP) - output_at(z[2] - H_STEP)) / (2.0 * H_STEP);
            assert!(
                close(numeric_slope, slope),
                "slope at {z:?}: numeric {numeric_slope}, analytic {slope}"
            );

            // Inactive (slope above the margin): the gradient is untouched.
            let mut grad = vec![0.0; PARAMS];
            let returned = net.backprop_slope_penalty(&z, slope - 1.0, weight, &mut grad);
            assert_eq!(returned, slope);
            assert!(grad.iter().all(|&g| g == 0.0));

            // Active: the gradient of weight · (margin − slope).
            let margin = slope + 1.0;
            let returned = net.backprop_slope_penalty(&z, margin, weight, &mut grad);
            assert_eq!(returned, slope);
            for i in 0..PARAMS {
                let mut plus = net.clone();
                plus.params[i] += H_STEP;
                let mut minus = net.clone();
                minus.params[i] -= H_STEP;
                let penalty = |n: &Network| weight * (margin - slope_of(n, &z));
                let numeric = (penalty(&plus) - penalty(&minus)) / (2.0 * H_STEP);
                assert!(
                    close(numeric, grad[i]),
                    "param {i}: numeric {numeric}, analytic {}",
                    grad[i]
                );
                nonzero[i] |= grad[i].abs() > 1e-3;
            }
        }
        // The slope depends neither on the biases nor on the first layer's
        // weights of the other two inputs: their gradient is zero (checked
        // above against the finite differences), so they are not required
        // to be covered.
        let is_bias = |i: usize| {
            BLOCKS
                .iter()
                .any(|(n, r)| n.starts_with('b') && r.contains(&i))
        };
        let is_other_w1_input = |i: usize| (W1..B1).contains(&i) && (i - W1) % IN != 2;
        assert_every_block_covered(&nonzero, |i| !is_bias(i) && !is_other_w1_input(i));
    }

    #[test]
    fn export_reproduces_the_trainers_predictions() {
        let net = test_network(9);
        let mlp = net.to_feature_mlp().expect("exports");
        for k in 0..50 {
            let x = [
                k as f64 * 0.07 - 1.0,
                (k as f64 * 0.3).sin(),
                1.6 - k as f64 * 0.04,
            ];
            assert!((net.predict(&x) - mlp.forward(&x)).abs() <= 1e-12);
        }
    }
}

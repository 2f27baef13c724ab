//! One pass's QP in the feature step `δ = z − z̄`, condensed from the
//! dynamics linearised about the guess: the causal maps from the features
//! to speed, turn rate and heading, and the Hessian of the terms they alone
//! fix (once per sample); the position Jacobians along the guess and the
//! position terms' Hessian and gradient; the lateral, speed and turn-rate
//! rows with their tightened bounds; the feature bounds.

use nalgebra::SVector;

use super::causal::{add_sparse_outer, block, right_geometric, right_strict_suffix};
use super::interface::SmpcInput;
use super::workspace::Smpc;
use crate::dynamics::Unicycle;
use crate::scalar::{cos, sin, wrap_angle};
use crate::Scalar;

impl<T: Scalar, const H: usize, const Z: usize, const C: usize> Smpc<T, H, Z, C> {
    /// `∂v/∂a_v`, `∂ω/∂a_ω`, `∂θ/∂a_ω` and the Hessian of every term that
    /// does not depend on the linearisation point.
    pub(super) fn build_fixed(&mut self, model: &Unicycle<T>) {
        let dt = self.config.dt;
        // A range, not an array of pairs: the optimiser then sees `c < 2`.
        for c in 0..2 {
            let g = if c == 0 { &mut self.gv } else { &mut self.gw };
            let (alpha, beta) = model.channels[c].discrete(dt);
            self.alpha[c] = alpha;
            self.beta[c] = beta;
            // Row r is state r+1: ∂ξ_{r+1}/∂a_j = α^{r−j} β for j ≤ r.
            let mut coef = beta;
            for k in 0..H {
                g.c[k] = coef;
                coef *= alpha;
            }
        }
        // θ_{i} = θ_0 + dt Σ_{l<i} ω_l with ω_0 fixed: row r (state r+1) sums
        // ω rows < r, so lag k sums the turn-rate map's lags below k.
        self.gth.c[0] = T::ZERO;
        for k in 1..H {
            self.gth.c[k] = self.gth.c[k - 1] + dt * self.gw.c[k - 1];
        }

        // Speed and turn-rate constraint rows are as fixed as the channels.
        self.qp.a.as_mut_slice().fill(T::ZERO);
        for r in 0..H {
            for j in 0..=r {
                self.qp.a[(H + r, j)] = self.gv.at(r, j);
                self.qp.a[(2 * H + r, H + j)] = self.gw.at(r, j);
            }
        }
        self.fixed_hessian();
    }

    /// The fixed terms' Hessian blocks, written over the QP's `H` (the
    /// maps of [`Self::build_fixed`] must be current): what a sample's first
    /// pass starts from, and a refreshed later pass again.
    pub(super) fn fixed_hessian(&mut self) {
        let dt = self.config.dt;
        // Every fixed term is a quadratic in one channel's states ξ_1..ξ_H
        // (or the headings θ_1..θ_H): tracking is diagonal, acceleration
        // and jerk are finite differences, so `X` is pentadiagonal in state
        // space and the Hessian block is `Gᵀ X G`, applied with the filter
        // recursions in O(H²). No fixed term couples the channels: the
        // blocks go on the QP Hessian's diagonal, where the first pass adds
        // the position terms.
        let (h, x) = self.qp.hessian_and_scratch::<H>();
        h.as_mut_slice().fill(T::ZERO);
        let wts = self.config.weights;
        let term = wts.terminal;
        let weight_at = |w: T, r: usize| if r + 1 == H { w * term } else { w };
        for c in 0..2 {
            let w_track = if c == 0 { wts.speed } else { wts.turn_rate };
            x.fill(T::ZERO);
            for r in 0..H {
                x[r * H + r] += weight_at(w_track, r);
            }
            // acc_r = (ξ_{r+1} − ξ_r)/dt: row r of D is e_r/dt − e_{r−1}/dt
            // (ξ_0 is measured). jerk_r = (acc_r − acc_{r−1})/dt.
            let inv = T::ONE / dt;
            for r in 0..H {
                let d_row = [(r, inv), (r.wrapping_sub(1), -inv)];
                add_sparse_outer::<_, H>(x, wts.accel[c], &d_row);
                let j_row = [
                    (r, inv * inv),
                    (r.wrapping_sub(1), -T::of(2.0) * inv * inv),
                    (r.wrapping_sub(2), inv * inv),
                ];
                add_sparse_outer::<_, H>(x, wts.jerk[c], &j_row);
            }
            // Entries on the measured ξ_0 and acc_{−1} fall outside `x`:
            // constants of the residuals, they only enter the gradient.
            let (alpha, beta) = (self.alpha[c], self.beta[c]);
            right_geometric::<_, H>(x, alpha, beta);
            // Transposed in place: an `H × H` copy less on the stack.
            block::<_, H>(x).transpose_mut();
            right_geometric::<_, H>(x, alpha, beta);
            let mut dst = h.fixed_view_mut::<H, H>(c * H, c * H);
            dst += &block::<_, H>(x);
        }
        // Heading rows: θ = θ̄ + G_θ δa_ω with G_θ = dt·L·G_ω.
        x.fill(T::ZERO);
        for r in 0..H {
            x[r * H + r] = weight_at(wts.heading, r);
        }
        let (aw, bw) = (self.alpha[1], dt * self.beta[1]);
        right_strict_suffix::<_, H>(x);
        right_geometric::<_, H>(x, aw, bw);
        block::<_, H>(x).transpose_mut();
        right_strict_suffix::<_, H>(x);
        right_geometric::<_, H>(x, aw, bw);
        let mut dst = h.fixed_view_mut::<H, H>(H, H);
        dst += &block::<_, H>(x);
        // Rounding leaves the blocks a hair off symmetric; the QP wants exact.
        for base in [0, H] {
            // `Z = 2H` (`SIZES_MATCH`); the `min` shows the
            // optimiser that the indices stay inside `h`.
            for r in base..(base + H).min(Z) {
                for c in base..r {
                    let m = (h[(r, c)] + h[(c, r)]) * T::of(0.5);
                    h[(r, c)] = m;
                    h[(c, r)] = m;
                }
            }
        }
    }

    /// Condenses the QP in `δ = z − z̄` about the current guess.
    /// With `hessian`, adds the position terms' Hessian to the fixed blocks
    /// [`Self::build_fixed`] left in the QP's `H` (once per sample);
    /// without, `H` is left as it is.
    pub(super) fn build_qp(
        &mut self,
        model: &Unicycle<T>,
        input: &SmpcInput<'_, T>,
        hessian: bool,
    ) {
        let dt = self.config.dt;
        let wts = self.config.weights;
        let term = wts.terminal;
        // Position Jacobians by the recursion
        // ∂p_{i+1} = ∂p_i + dt c_i ∂v_i + dt v_i c⊥_i ∂θ_i, with ∂v_0 = ∂θ_0 = 0.
        // Row 0 (state 1) does not depend on the features; the recursion
        // overwrites every other row.
        // Each row is needed once, for the contouring row `n·∂p` of its
        // state (the lateral constraint row), so only the current row is
        // kept.
        // The maps are causal: state r + 1 depends on the features of
        // stages 0..=r alone, so row r has nonzeros only in the first r
        // columns of each channel, and the rest of the row keeps the zero
        // `build_fixed` wrote.
        let mut px = SVector::<T, Z>::zeros();
        let mut py = SVector::<T, Z>::zeros();
        // B_l's columns (see `add_position_terms`), which the position
        // terms take too: one sine and cosine a state.
        let zero2 = [T::ZERO; 2];
        let mut bv = [zero2; H];
        let mut bt = [zero2; H];
        for r in 0..H {
            let [nx, ny] = self.guess.normal[r];
            for c in 0..2 {
                for j in c * H..c * H + r {
                    self.qp.a[(r, j)] = nx * px[j] + ny * py[j];
                }
            }
            if r + 1 == H {
                break;
            }
            let st = self.guess.states[r];
            let (c, s) = (cos(st.pose.theta), sin(st.pose.theta));
            let v = st.twist.v;
            // `−dt·v·s·dth` subtracted is `(−dt·v·s)·dth` added, to the bit.
            let (b_v, b_t) = ([dt * c, dt * s], [-dt * v * s, dt * v * c]);
            bv[r] = b_v;
            bt[r] = b_t;
            for j in 0..=r {
                let dv = self.gv.c[r - j];
                let dth = self.gth.c[r - j];
                px[j] += b_v[0] * dv;
                py[j] += b_v[1] * dv;
                px[H + j] += b_t[0] * dth;
                py[H + j] += b_t[1] * dth;
            }
        }
        self.qp.g.fill(T::ZERO);
        self.add_position_terms(hessian, &bv, &bt);
        let g = &mut self.qp.g;
        for c in 0..2 {
            let ch = model.channels[c];
            let gm = if c == 0 { &self.gv } else { &self.gw };
            let w_track = if c == 0 { wts.speed } else { wts.turn_rate };
            // Tracking residuals and the acceleration / jerk residuals of the guess.
            let mut y_track = SVector::<T, H>::zeros();
            let mut y_acc = SVector::<T, H>::zeros();
            let mut prev_xi = if c == 0 {
                input.state.twist.v
            } else {
                input.state.twist.omega
            };
            let mut prev_acc = input.previous_rate[c];
            let (wa, wj) = (wts.accel[c], wts.jerk[c] / (dt * dt));
            let mut jerk_w = SVector::<T, H>::zeros();
            for r in 0..H {
                let st = self.guess.states[r];
                let xi = if c == 0 { st.twist.v } else { st.twist.omega };
                let reference = if c == 0 {
                    self.guess.speed_ref[r]
                } else {
                    self.guess.turn_ref[r]
                };
                let wt = if r + 1 == H { term } else { T::ONE };
                y_track[r] = w_track * wt * (xi - reference);
                let acc = (xi - prev_xi) / dt;
                y_acc[r] = wa * acc;
                jerk_w[r] = wj * (acc - prev_acc);
                prev_xi = xi;
                prev_acc = acc;
            }
            // Jerk is D·acc, so its gradient pulls back through Dᵀ.
            for r in 0..H {
                let next = if r + 1 < H { jerk_w[r + 1] } else { T::ZERO };
                y_acc[r] += jerk_w[r] - next;
            }
            // acc_r = w_f a_r + w_ξ ξ_r with ∂ξ_r/∂a = row r−1 of G.
            let gb = &mut g.as_mut_slice()[c * H..(c + 1) * H];
            for (o, &y) in gb.iter_mut().zip(y_acc.iter()) {
                *o += ch.w_feature * y;
            }
            let mut shifted = SVector::<T, H>::zeros();
            for r in 0..H - 1 {
                shifted[r] = y_acc[r + 1];
            }
            gm.add_transpose_times(ch.w_state, shifted.as_slice(), gb);
            gm.add_transpose_times(T::ONE, y_track.as_slice(), gb);
        }
        let mut yh = SVector::<T, H>::zeros();
        for r in 0..H {
            let wt = if r + 1 == H { term } else { T::ONE };
            let e = wrap_angle(self.guess.states[r].pose.theta - self.guess.path_heading[r]);
            yh[r] = wts.heading * wt * e;
        }
        self.gth
            .add_transpose_times(T::ONE, yh.as_slice(), &mut g.as_mut_slice()[H..2 * H]);

        // Constraint rows: lateral, speed, turn rate after each step.
        let rho = self.config.limits.soft_penalty;
        // The lateral rows were written above, the speed and turn-rate rows
        // by `build_fixed`.
        for r in 0..H {
            let st = self.guess.states[r];
            let now = [self.guess.contouring[r], st.twist.v, st.twist.omega];
            for (k, &value) in now.iter().enumerate() {
                let (lo, hi) = self.tightened(k, r);
                self.qp.bl[k * H + r] = lo - value;
                self.qp.bu[k * H + r] = hi - value;
                self.qp.soft[k * H + r] = rho;
            }
        }
        for c in 0..2 {
            for i in 0..H {
                let b = self.bounds[i][c];
                let k = c * H + i;
                self.qp.lb[k] = b.lo - self.z[k];
                self.qp.ub[k] = b.hi - self.z[k];
            }
        }
        // The sizes are the const capacities, which cannot fail.
        let _ = self.qp.set_dims(Z, C);
    }

    /// Adds the contouring and lag terms to the QP's Hessian and gradient.
    ///
    /// Written out, `δp_s = Σ_{l<s} B_l u_l` with `u_l = (δv_l, δθ_l)` and
    /// `B_l = dt·[c_l, v̄_l c⊥_l]` (eq. 18 linearised), and the position cost
    /// is `½ Σ_s δp_sᵀ Q_s δp_s` with `Q_s = w_c n nᵀ + w_l g gᵀ + w_θ h hᵀ`,
    /// `g` the lag error's gradient, zero unless the projection is pinned
    /// (see the [module docs](self)), and `h = κ ∂s/∂p` the reference
    /// heading's, through which the heading error depends on the position
    /// (its dependence on the heading itself is in the fixed block). The
    /// Gauss–Newton cross terms between the two, `−w_θ (∂θ (hᵀ∂p)ᵀ + …)`,
    /// are left out: they would cost an `H × H × Z` product per pass, and
    /// their size is `κ`-small (on a 16-chord arc of curvature 0.014 1/m,
    /// 6e-3 against |H| = 15). The Hessian stays positive semi-definite and
    /// the gradient is exact. So the
    /// Hessian in `u` has blocks `B_lᵀ S_{max(l,m)+1} B_m`, `S_k = Σ_{s≥k} Q_s`
    /// — one 2-vector dot per entry after a suffix sum — and the map from
    /// the features to `u` is a geometric filter (`∂v/∂a_v`) and a running
    /// sum of one (`∂θ/∂a_ω`), applied by recursions in `O(H²)`. Forming
    /// `JᵀJ` from the position rows instead costs `O(H³)` and was a third of
    /// the controller's time.
    /// `bv`, `bt`: B_l's columns for states l = 1..H−1 at index l−1.
    fn add_position_terms(&mut self, hessian: bool, bv: &[[T; 2]; H], bt: &[[T; 2]; H]) {
        let dt = self.config.dt;
        let w = self.config.weights;
        let zero2 = [T::ZERO; 2];
        // Suffix sums of Q (symmetric 2×2 as [xx, xy, yy]) and of the
        // position gradients q_s = w_c ē_c n + w_l ē_l g − w_θ ē_θ h, by
        // state index − 1.
        let mut suffix = [[T::ZERO; 3]; H];
        let mut q_suffix = [zero2; H];
        let mut acc = [T::ZERO; 3];
        let mut q_acc = zero2;
        for r in (0..H).rev() {
            let [nx, ny] = self.guess.normal[r];
            let wt = if r + 1 == H { w.terminal } else { T::ONE };
            let [gx, gy] = self.guess.lag_gradient[r];
            let [hx, hy] = self.guess.heading_gradient[r];
            let (wc, wl, wh) = (w.contouring * wt, w.lag * wt, w.heading * wt);
            acc[0] += wc * nx * nx + wl * gx * gx + wh * hx * hx;
            acc[1] += wc * nx * ny + wl * gx * gy + wh * hx * hy;
            acc[2] += wc * ny * ny + wl * gy * gy + wh * hy * hy;
            let (ec, el) = (wc * self.guess.contouring[r], wl * self.guess.lag[r]);
            let eh = wh * wrap_angle(self.guess.states[r].pose.theta - self.guess.path_heading[r]);
            q_acc[0] += ec * nx + el * gx - eh * hx;
            q_acc[1] += ec * ny + el * gy - eh * hy;
            suffix[r] = acc;
            q_suffix[r] = q_acc;
        }
        // T_k = S_{k+2} b_k (state k+1's successors), and the gradient in u.
        let mut tv = [zero2; H];
        let mut tt = [zero2; H];
        let mut gu_v = SVector::<T, H>::zeros();
        let mut gu_t = SVector::<T, H>::zeros();
        for k in 0..H - 1 {
            tv[k] = sym2_apply(&suffix[k + 1], &bv[k]);
            tt[k] = sym2_apply(&suffix[k + 1], &bt[k]);
            gu_v[k] = dot2(&bv[k], &q_suffix[k + 1]);
            gu_t[k] = dot2(&bt[k], &q_suffix[k + 1]);
        }
        // Gradient: Gᵀ g_u.
        let g = self.qp.g.as_mut_slice();
        self.gv
            .add_transpose_times(T::ONE, gu_v.as_slice(), &mut g[..H]);
        self.gth
            .add_transpose_times(T::ONE, gu_t.as_slice(), &mut g[H..2 * H]);
        if !hessian {
            return;
        }
        // From u to the features: Gᵀ X G by the filters' recursions.
        let (av, bv_gain) = (self.alpha[0], self.beta[0]);
        let (aw, bw_gain) = (self.alpha[1], self.beta[1]);
        let to_v = |x: &mut [T]| right_geometric::<_, H>(x, av, bv_gain);
        // θ_k = θ_0 + dt Σ_{q<k} ω_q: a strict running sum, then ω's filter.
        let to_w = |x: &mut [T]| {
            right_strict_suffix::<_, H>(x);
            right_geometric::<_, H>(x, aw, dt * bw_gain);
        };
        // Hessian in u, one block (vv, vω, ωω) at a time in the QP's scratch:
        // X_ab[k][k'] = b^a_k · T^b_k' (k ≤ k') or T^a_k · b^b_k'.
        let half = T::of(0.5);
        for (a_is_v, b_is_v) in [(true, true), (true, false), (false, false)] {
            let (ba, ta) = if a_is_v { (bv, &tv) } else { (bt, &tt) };
            let (bb, tb) = if b_is_v { (bv, &tv) } else { (bt, &tt) };
            let (h, x) = self.qp.hessian_and_scratch::<H>();
            x.fill(T::ZERO);
            for k in 0..H - 1 {
                for kk in 0..H - 1 {
                    x[kk * H + k] = if k <= kk {
                        dot2(&ba[k], &tb[kk])
                    } else {
                        dot2(&ta[k], &bb[kk])
                    };
                }
            }
            match (a_is_v, b_is_v) {
                // vv block: Gvᵀ X Gv.
                (true, true) => {
                    // Transposed in place, as in `fixed_hessian`.
                    to_v(x);
                    block::<_, H>(x).transpose_mut();
                    to_v(x);
                    let t = block::<_, H>(x);
                    for r in 0..H {
                        for c in 0..H {
                            h[(r, c)] += half * (t[(r, c)] + t[(c, r)]);
                        }
                    }
                }
                // vω block: Gvᵀ X Gθ, i.e. (Gθᵀ Xᵀ Gv)ᵀ: rows ω, columns v.
                (true, false) => {
                    to_w(x);
                    block::<_, H>(x).transpose_mut();
                    to_v(x);
                    let u = block::<_, H>(x);
                    for r in 0..H {
                        for c in 0..H {
                            h[(H + r, c)] += u[(r, c)];
                            h[(c, H + r)] += u[(r, c)];
                        }
                    }
                }
                // ωω block: Gθᵀ X Gθ.
                _ => {
                    to_w(x);
                    block::<_, H>(x).transpose_mut();
                    to_w(x);
                    let ww = block::<_, H>(x);
                    for r in 0..H {
                        for c in 0..H {
                            h[(H + r, H + c)] += half * (ww[(r, c)] + ww[(c, r)]);
                        }
                    }
                }
            }
        }
    }
}

/// `M b` for a symmetric 2×2 `M` stored as `[xx, xy, yy]`.
#[inline(always)]
fn sym2_apply<T: Scalar>(m: &[T; 3], b: &[T; 2]) -> [T; 2] {
    [m[0] * b[0] + m[1] * b[1], m[1] * b[0] + m[2] * b[1]]
}

#[inline(always)]
fn dot2<T: Scalar>(a: &[T; 2], b: &[T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

#[cfg(test)]
mod tests;

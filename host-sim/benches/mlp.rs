//! Cost of the input-feature networks per call: `FeatureMlp` forward and
//! forward-with-gradient, and the refined inverse `LearnedFeature::command`,
//! in `f64` (host) and `f32` (device scalar).
//!
//! Run: `cargo bench -p infeat-sim --bench mlp -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion};
use infeat::input_feature::{InputFeatureModel, LearnedFeature, Refinement};
use infeat::mlp::{FeatureMlp, Standardisation};
use infeat::{Interval, Scalar, Twist};
use std::hint::black_box;

/// splitmix64, uniform in `[-1, 1)`.
struct Rng(u64);

impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn unit(&mut self) -> f64 {
        0.5 * (self.sym() + 1.0)
    }
}

const WIDTH: usize = 20;

/// A random network with moderate weights (uniform ±1/√fan_in).
fn random_net(seed: u64) -> FeatureMlp<f64> {
    let mut rng = Rng(seed);
    let mut p = Vec::with_capacity(FeatureMlp::<f64>::PARAMS);
    for (out, fan_in) in [(WIDTH, 3), (WIDTH, WIDTH), (WIDTH, WIDTH), (1, WIDTH)] {
        let scale = 1.0 / (fan_in as f64).sqrt();
        p.extend((0..out * fan_in).map(|_| scale * rng.sym()));
        p.extend((0..out).map(|_| 0.5 * rng.sym()));
    }
    let scaling = Standardisation::new([0.5, 0.0, 0.5], [0.5, 0.3, 0.6], 0.0, 0.8).expect("valid");
    FeatureMlp::from_params(&p, scaling).expect("finite")
}

/// A forward network strictly increasing in `u`, with kinks (one sign on
/// every path from `u`, one always-active pass-through unit per layer).
fn monotone_forward(seed: u64) -> FeatureMlp<f64> {
    let mut rng = Rng(seed);
    let mut p = Vec::with_capacity(FeatureMlp::<f64>::PARAMS);
    for r in 0..WIDTH {
        if r == 0 {
            p.extend([0.0, 0.0, 1.0]);
        } else {
            p.extend([rng.sym(), rng.sym(), 1.5 * rng.unit()]);
        }
    }
    p.extend((0..WIDTH).map(|r| if r == 0 { 20.0 } else { rng.sym() }));
    for _ in 0..2 {
        for r in 0..WIDTH {
            for c in 0..WIDTH {
                p.push(if r == 0 {
                    f64::from(u8::from(c == 0))
                } else {
                    0.4 * rng.unit()
                });
            }
        }
        p.extend((0..WIDTH).map(|r| if r == 0 { 0.0 } else { 2.0 * rng.sym() }));
    }
    p.extend((0..WIDTH).map(|c| if c == 0 { 0.2 } else { 0.3 * rng.unit() }));
    p.push(-8.0);
    let scaling = Standardisation::new([0.5, 0.0, 0.5], [0.5, 0.3, 0.6], 0.0, 0.8).expect("valid");
    FeatureMlp::from_params(&p, scaling).expect("finite")
}

/// A rough learned inverse: the secant through the features at the limits
/// at ξ = 0 (what a trained network approximates much better).
fn secant_inverse(forward: &FeatureMlp<f64>, limits: &Interval<f64>) -> FeatureMlp<f64> {
    let f_lo = forward.forward(&[0.0, 0.0, limits.lo]);
    let f_hi = forward.forward(&[0.0, 0.0, limits.hi]);
    let k = (limits.hi - limits.lo) / (f_hi - f_lo);
    let offset = 1e3;
    let mut p = vec![0.0; FeatureMlp::<f64>::PARAMS];
    p[2] = 1.0;
    p[60] = offset;
    p[80] = 1.0;
    p[500] = 1.0;
    p[920] = k;
    p[940] = limits.lo - k * (f_lo + offset);
    FeatureMlp::from_params(&p, Standardisation::identity()).expect("finite")
}

struct Case<T> {
    xi: Twist<T>,
    u: T,
    feature: T,
}

/// Inputs the benchmark cycles through, so that no branch pattern or
/// constant is learned; features spread over the reachable set.
fn cases(model: &LearnedFeature<f64>, limits: &Interval<f64>) -> Vec<Case<f64>> {
    let mut rng = Rng(7);
    (0..64)
        .map(|_| {
            let xi = Twist {
                v: 0.8 * rng.unit(),
                omega: 0.4 * rng.sym(),
            };
            let r = model.reachable(&xi, limits);
            Case {
                xi,
                u: limits.lo + rng.unit() * (limits.hi - limits.lo),
                feature: r.lo + rng.unit() * (r.hi - r.lo),
            }
        })
        .collect()
}

fn bench_scalar<T: Scalar>(c: &mut Criterion, name: &str) {
    let net = random_net(1).cast::<T>().expect("fits");
    let limits64 = Interval::new(-1.5, 1.5).expect("ordered");
    let forward = monotone_forward(2);
    let inverse = secant_inverse(&forward, &limits64);
    let pair64 = LearnedFeature::new(forward, inverse, Refinement::default());
    let cases64 = cases(&pair64, &limits64);
    let pair = pair64.cast::<T>(Refinement::default()).expect("fits");
    let limits = Interval::new(T::of(-1.5), T::of(1.5)).expect("ordered");
    let conv = |x: f64| T::of(x);
    let cases: Vec<Case<T>> = cases64
        .iter()
        .map(|k| Case {
            xi: Twist {
                v: conv(k.xi.v),
                omega: conv(k.xi.omega),
            },
            u: conv(k.u),
            feature: conv(k.feature),
        })
        .collect();
    let inputs: Vec<[T; 3]> = cases.iter().map(|k| [k.xi.v, k.xi.omega, k.u]).collect();

    let mut group = c.benchmark_group(name);
    let mut i = 0usize;
    group.bench_function("FeatureMlp::forward", |b| {
        b.iter(|| {
            i = (i + 1) % inputs.len();
            black_box(&net).forward(black_box(&inputs[i]))
        })
    });
    group.bench_function("FeatureMlp::forward_with_gradient", |b| {
        b.iter(|| {
            i = (i + 1) % inputs.len();
            black_box(&net).forward_with_gradient(black_box(&inputs[i]))
        })
    });
    let mut iterations = 0u64;
    let mut calls = 0u64;
    group.bench_function("LearnedFeature::command", |b| {
        b.iter(|| {
            i = (i + 1) % cases.len();
            let k = &cases[i];
            let inv = black_box(&pair).command(black_box(&k.xi), black_box(k.feature), &limits);
            iterations += u64::from(inv.iterations);
            calls += 1;
            inv
        })
    });
    group.finish();
    if calls > 0 {
        println!(
            "{name}: LearnedFeature::command took {:.2} refinement steps per call on average",
            iterations as f64 / calls as f64
        );
    }
}

fn benches(c: &mut Criterion) {
    bench_scalar::<f64>(c, "mlp_f64");
    bench_scalar::<f32>(c, "mlp_f32");
}

criterion_group!(mlp, benches);
criterion_main!(mlp);

//! Cost of the online model per call: `update`, `predict` and
//! `log_predictive` of a 2-weight recursive BLR, in f64 and f32.
//!
//! `cargo bench -p infeat-sim --bench blr -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::Scalar;
use nalgebra::Vector2;

/// A model in steady state (fitted, then run with default forgetting), and a
/// cyclic stream of samples so every update does real work.
fn setup<T: Scalar>() -> (RecursiveBlr<T, 2>, Vec<(Vector2<T>, T)>) {
    let prior =
        NigPrior::isotropic(Vector2::zeros(), T::of(1.0), T::of(2.0), T::of(0.01)).expect("prior");
    let stream: Vec<(Vector2<T>, T)> = (0..1024)
        .map(|i| {
            let t = i as f64 * 0.1;
            let phi = [t.sin(), 1.0 + 0.3 * (0.7 * t).cos()];
            let y = 0.8 * phi[0] - 0.1 * phi[1] + 0.01 * (13.0 * t).sin();
            (Vector2::new(T::of(phi[0]), T::of(phi[1])), T::of(y))
        })
        .collect();
    let mut blr = RecursiveBlr::new(prior, Forgetting::default()).expect("blr");
    for (phi, y) in &stream {
        blr.update(phi, *y).expect("update");
    }
    (blr, stream)
}

fn bench_type<T: Scalar>(c: &mut Criterion, name: &str) {
    let (model, stream) = setup::<T>();
    let mut group = c.benchmark_group(format!("blr_d2_{name}"));

    let mut blr = model.clone();
    let mut i = 0usize;
    group.bench_function("update", |b| {
        b.iter(|| {
            let (phi, y) = &stream[i & 1023];
            i = i.wrapping_add(1);
            black_box(blr.update(black_box(phi), black_box(*y))).ok();
        })
    });

    let mut i = 0usize;
    group.bench_function("predict", |b| {
        b.iter(|| {
            let (phi, _) = &stream[i & 1023];
            i = i.wrapping_add(1);
            black_box(model.predict(black_box(phi)))
        })
    });

    let mut i = 0usize;
    group.bench_function("log_predictive", |b| {
        b.iter(|| {
            let (phi, y) = &stream[i & 1023];
            i = i.wrapping_add(1);
            black_box(model.log_predictive(black_box(phi), black_box(*y)))
        })
    });
    group.finish();
}

fn blr(c: &mut Criterion) {
    bench_type::<f64>(c, "f64");
    bench_type::<f32>(c, "f32");
}

criterion_group!(benches, blr);
criterion_main!(benches);

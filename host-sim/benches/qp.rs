//! Criterion view of `infeat-sim bench qp`: the same recorded QP set (a
//! shorter run of both closed loops), solved per benchmark iteration by our
//! solver cold and warm, Clarabel and OSQP (so it is built with the `peers`
//! feature: `cargo bench -p infeat-sim --features peers`).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use infeat::qp::{QpSettings, WorkingSet};
use infeat_sim::experiments::bench::qp::{
    load, problem_set, shift_working_set, PeerForm, Solver, MAXROWS, NV,
};

fn qp(c: &mut Criterion) {
    let set = problem_set(8).expect("QP set");
    let forms: Vec<PeerForm> = set.iter().map(PeerForm::new).collect();
    let mut solver: Box<Solver> = Box::default();
    // Warm starts of each QP from our solution of the previous one.
    let mut starts: Vec<WorkingSet<NV, MAXROWS>> = Vec::new();
    let mut prev = WorkingSet::new();
    for d in &set {
        starts.push(if d.shift {
            shift_working_set(&prev, d.m, d.rows_per_stage)
        } else {
            prev
        });
        load(d, &mut solver).expect("load");
        solver.solve(&QpSettings::default());
        prev = *solver.working_set();
    }
    let mut group = c.benchmark_group(format!("qp_set_of_{}", set.len()));
    group.sample_size(10);
    let cold = QpSettings {
        warm_start: false,
        ..QpSettings::default()
    };
    group.bench_function("infeat_cold", |b| {
        b.iter(|| {
            for d in &set {
                load(d, &mut solver).expect("load");
                black_box(solver.solve(&cold));
            }
        })
    });
    let warm = QpSettings::default();
    group.bench_function("infeat_warm", |b| {
        b.iter(|| {
            for (d, ws) in set.iter().zip(&starts) {
                load(d, &mut solver).expect("load");
                solver.set_working_set(ws);
                black_box(solver.solve(&warm));
            }
        })
    });
    group.bench_function("clarabel", |b| {
        b.iter(|| {
            black_box(infeat_sim::experiments::bench::qp::clarabel_objectives(
                &forms, 1e-6,
            ))
        })
    });
    group.bench_function("osqp_cold", |b| {
        b.iter(|| {
            black_box(infeat_sim::experiments::bench::qp::osqp_cold_objectives(
                &forms,
            ))
        })
    });
    group.finish();
}

criterion_group!(benches, qp);
criterion_main!(benches);

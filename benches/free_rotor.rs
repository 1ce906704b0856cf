//! Free rotor: the Figure 4 nonlinear run and the linear analysis of one case at one speed.

use criterion::{criterion_group, criterion_main, Criterion};
use freerotor::analysis::linear::{modes, LinearModel};
use freerotor::model::system::{Formulation, Model};
use freerotor::numerics::integrate::{integrate, SimOptions};
use freerotor::reference::twin::{paper_case, paper_initial_state};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let sys = paper_case(1);
    let y0 = paper_initial_state(1);
    let opts = SimOptions {
        duration_s: 0.1,
        sample_dt_s: 1e-4,
        rtol: 1e-10,
        atol: 1e-13,
        ..Default::default()
    };
    let model = Model::new(&sys, Formulation::Nonlinear);
    let tr = integrate(&model, 0.0, &y0, &opts).unwrap();
    eprintln!(
        "fig4 nonlinear 0.1 s: {} rhs evaluations, {} accepted / {} rejected steps",
        tr.n_eval, tr.n_accepted, tr.n_rejected
    );
    c.bench_function("fig4_nonlinear_0.1s_rtol1e-10", |b| {
        b.iter(|| integrate(black_box(&model), 0.0, black_box(&y0), &opts).unwrap())
    });
    let semi = Model::new(&sys, Formulation::SemiLinear);
    c.bench_function("fig4_semilinear_0.1s_rtol1e-10", |b| {
        b.iter(|| integrate(black_box(&semi), 0.0, black_box(&y0), &opts).unwrap())
    });
    c.bench_function("linear_analysis_case1_1000rad_s", |b| {
        b.iter(|| modes(black_box(&sys), black_box(1000.0)).unwrap())
    });
    c.bench_function("linear_matrices_case1_1000rad_s", |b| {
        b.iter(|| LinearModel::at_angle(black_box(&sys), black_box(1000.0), 0.0).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);

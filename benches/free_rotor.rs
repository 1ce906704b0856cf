//! Free rotor: the Figure 4 run in each formulation (nonlinear, semi-linear, semi-linear-paper,
//! linear) and the linear analysis of one case at one speed.

use criterion::{criterion_group, criterion_main, Criterion};
use freerotor::analysis::linear::{modes, LinearModel, LinearSim};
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
    for (form, id) in [
        (Formulation::Nonlinear, "fig4_nonlinear_0.1s_rtol1e-10"),
        (Formulation::SemiLinear, "fig4_semilinear_0.1s_rtol1e-10"),
        (
            Formulation::SemiLinearPaper,
            "fig4_semilinear_paper_0.1s_rtol1e-10",
        ),
    ] {
        let model = Model::new(&sys, form);
        let tr = integrate(&model, 0.0, &y0, &opts).unwrap();
        eprintln!(
            "fig4 {} 0.1 s: {} rhs evaluations, {} accepted / {} rejected steps",
            form.name(),
            tr.n_eval,
            tr.n_accepted,
            tr.n_rejected
        );
        c.bench_function(id, |b| {
            b.iter(|| integrate(black_box(&model), 0.0, black_box(&y0), &opts).unwrap())
        });
    }
    let linear = LinearSim::new(&sys, 1000.0).unwrap();
    let tr = integrate(&linear, 0.0, &y0, &opts).unwrap();
    eprintln!(
        "fig4 linear 0.1 s: {} rhs evaluations, {} accepted / {} rejected steps",
        tr.n_eval, tr.n_accepted, tr.n_rejected
    );
    c.bench_function("fig4_linear_0.1s_rtol1e-10", |b| {
        b.iter(|| integrate(black_box(&linear), 0.0, black_box(&y0), &opts).unwrap())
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

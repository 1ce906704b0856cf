//! Nonlinear fixed rotor of section 2: ε = 100 µm, 9000 rpm, 1 s simulated, rtol 1e-9.

use criterion::{criterion_group, criterion_main, Criterion};
use freerotor::model::system::{Formulation, Model};
use freerotor::numerics::integrate::{integrate, SimOptions};
use freerotor::reference::fixed_rotor::FixedRotor;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let r = FixedRotor::paper(100e-6);
    let sys = r.system();
    let w0 = freerotor::model::units::rpm_to_rad_s(9000.0);
    let y0 = r.steady_state(w0, 0.0);
    let opts = SimOptions {
        duration_s: 1.0,
        sample_dt_s: 1e-3,
        rtol: 1e-9,
        atol: 1e-12,
        ..Default::default()
    };
    let model = Model::new(&sys, Formulation::Nonlinear);
    let tr = integrate(&model, 0.0, &y0, &opts).unwrap();
    eprintln!(
        "fixed rotor nonlinear 1 s: {} rhs evaluations, {} accepted / {} rejected steps",
        tr.n_eval, tr.n_accepted, tr.n_rejected
    );
    c.bench_function("fixed_rotor_nonlinear_1s_rtol1e-9", |b| {
        b.iter(|| integrate(black_box(&model), 0.0, black_box(&y0), &opts).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);

//! Campbell diagrams: the twin-body rotor at 10 000 speeds, a 50-body chain at 200 speeds, and
//! the cost per speed beside a plain dense real eigen-solve of the same state matrix.

use criterion::{criterion_group, criterion_main, Criterion};
use freerotor::analysis::campbell::campbell;
use freerotor::analysis::linear::{LateralPath, LinearModel, ModeSolver, Sweep};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let twin = freerotor::reference::twin::paper_case(2);
    let speeds: Vec<f64> = (0..10_000).map(|i| i as f64 * 0.2).collect();
    let cb = campbell(&twin, &speeds, &[1.0]).unwrap();
    eprintln!(
        "twin Campbell: {} branches, {} thresholds",
        cb.branches.len(),
        cb.thresholds.len()
    );
    let mut g = c.benchmark_group("campbell");
    g.sample_size(10);
    g.bench_function("twin_case2_10000_speeds", |b| {
        b.iter(|| campbell(black_box(&twin), black_box(&speeds), &[1.0]).unwrap())
    });
    g.finish();
    // the 50-body chain takes seconds per diagram: timed directly (three runs) rather than
    // with criterion's sampling
    let ch = freerotor::reference::chain::free_chain(50);
    let sp200: Vec<f64> = (0..200).map(|i| i as f64 * 0.5).collect();
    let mut times = Vec::new();
    for _ in 0..3 {
        let t0 = std::time::Instant::now();
        let cb = black_box(campbell(black_box(&ch), black_box(&sp200), &[1.0]).unwrap());
        times.push(t0.elapsed().as_secs_f64());
        eprintln!(
            "chain50 Campbell at 200 speeds: {:.3} s ({} branches, {} thresholds, {} critical)",
            times.last().unwrap(),
            cb.branches.len(),
            cb.thresholds.len(),
            cb.critical.len()
        );
    }
    times.sort_by(|a, b| a.total_cmp(b));
    eprintln!("chain50 Campbell at 200 speeds: median {:.3} s", times[1]);
    // cost per speed: freerotor's modes at one speed of a sweep (the complex lateral block
    // continued from the two speeds before, the rest solved once), freerotor's modes at a single
    // speed (dense block solves, eigenvectors, classification), and a plain dense real
    // eigen-solve (eigenvalues only) of the full state matrix of the same system
    let mut g = c.benchmark_group("per_speed");
    g.sample_size(10);
    for (name, sys) in [("twin", twin.clone()), ("chain50", ch.clone())] {
        let lm = LinearModel::new(&sys, 1.0).unwrap();
        let at = lm.at_speed(50.0);
        let a = at.state_matrix();
        let solver = ModeSolver::new(&sys, &lm, LateralPath::Auto);
        let mut sw = Sweep::default();
        for w in [49.0, 49.5] {
            solver.sweep_at(w, &mut sw).unwrap();
        }
        g.bench_function(format!("{name}_freerotor_sweep_step"), |b| {
            b.iter(|| {
                let mut s = sw.clone();
                solver.sweep_at(black_box(50.0), &mut s).unwrap()
            })
        });
        g.bench_function(format!("{name}_freerotor_modes"), |b| {
            b.iter(|| {
                freerotor::analysis::linear::modes_of(black_box(&sys), black_box(&at), 50.0)
                    .unwrap()
            })
        });
        g.bench_function(format!("{name}_dense_real_eigenvalues"), |b| {
            b.iter(|| freerotor::numerics::linalg::real_eigenvalues_faer(black_box(&a)).unwrap())
        });
        if name == "twin" {
            // not on the chain: nalgebra's iteration has no cap (ARCHITECTURE.md)
            g.bench_function(format!("{name}_nalgebra_eigenvalues"), |b| {
                b.iter(|| black_box(&a).complex_eigenvalues())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

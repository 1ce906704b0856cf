//! Quick timing of the 50-body chain Campbell diagram and of its parts: the linear
//! model, the sweep of the modes over the 200 speeds (continuation, one thread), and the whole
//! diagram with tracking and root-finding. `cargo run --release --example chain_timing`.

use freerotor::analysis::campbell::campbell;
use freerotor::analysis::linear::{LateralPath, LinearModel, ModeSolver, Sweep};
use freerotor::reference::chain::free_chain;
use std::time::Instant;

fn main() {
    let sys = free_chain(50);
    let speeds: Vec<f64> = (0..200).map(|i| i as f64 * 0.5).collect();
    let t = Instant::now();
    let lm1 = LinearModel::new(&sys, 1.0).expect("an axisymmetric chain");
    eprintln!("linear model: {:.3} s", t.elapsed().as_secs_f64());
    let solver = ModeSolver::new(&sys, &lm1, LateralPath::Auto);
    let mut sw = Sweep::default();
    let t = Instant::now();
    for &w in &speeds {
        std::hint::black_box(solver.sweep_at(w, &mut sw).expect("modes"));
    }
    eprintln!(
        "sweep of the modes, one thread: {:.3} s ({} speeds continued, {} dense)",
        t.elapsed().as_secs_f64(),
        sw.continued,
        sw.dense
    );
    let threads: usize = std::env::var("THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    for _ in 0..3 {
        let t = Instant::now();
        let c = if threads > 0 {
            freerotor::analysis::campbell::campbell_threads(&sys, &speeds, &[1.0], threads)
        } else {
            campbell(&sys, &speeds, &[1.0])
        }
        .expect("a Campbell diagram");
        eprintln!(
            "Campbell diagram: {:.3} s ({} branches, {} thresholds, {} critical speeds)",
            t.elapsed().as_secs_f64(),
            c.branches.len(),
            c.thresholds.len(),
            c.critical.len()
        );
        if std::env::var("PRINT").is_ok() {
            for t in &c.thresholds {
                eprintln!(
                    "  threshold {:.9} rad/s (branch {}, resolved {})",
                    t.speed_rad_s, t.branch, t.resolved
                );
            }
        }
    }
}

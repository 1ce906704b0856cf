//! Benchmarks of the closed loop: one QP step of the active damper (4 and 8 actuators), and a 2 s
//! closed-loop run of the twin-body rotor with control at 1 kHz.
//!
//! Before criterion runs, the QP step is also timed 10 000 times per layout, after 2000 warm-up
//! steps, and the median and 99th percentile printed (criterion reports means and confidence
//! intervals, not tails), with Clarabel at every step and with the exact unconstrained shortcut
//! (`ActiveDamper::set_unconstrained_shortcut`).
//!
//! The closed-loop runs: `uniform_atol` integrates every state component with the configured
//! `atol` (the original setting); `rate_atol` measures the rates against `atol · Ω`
//! (`closed_loop::rate_atol_scale`, `Ω` the initial spin; docs/control.md has the convergence
//! check); `_shortcut` turns the damper's exact shortcut on (Clarabel solves only the steps
//! where a constraint binds).
//!
//! `closed_loop_campbell`: the closed-loop Campbell diagram of the case-2 loop at 1000 speeds
//! over 0–2000 rad/s (`control::campbell`), continuous and sampled, thresholds located.

use criterion::{criterion_group, criterion_main, Criterion};
use freerotor::config::control::load_with_control;
use freerotor::control::closed_loop::{channels, rate_atol_scale, run_channels, LoopOptions};
use freerotor::control::damper::{ActiveDamper, DamperSpec, QpStatus};
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::path::Path;

/// The damper of the case-2 study (4 actuators) and the axial-point damper of case 4 (8).
fn damper(case: usize) -> DamperSpec {
    let (_, spec) =
        load_with_control(Path::new(&format!("config/closed_loop_case{case}.toml"))).unwrap();
    let spec = spec.unwrap();
    spec.dampers.into_iter().last().unwrap()
}

/// Targets of a slowly turning whirl with noise, large enough to make limits bind at times.
fn targets(n: usize, dim: usize, scale: f64) -> Vec<DVector<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    (0..n)
        .map(|k| {
            let a = 0.96 * k as f64;
            DVector::from_fn(dim, |i, _| {
                let base = match i % 3 {
                    0 => a.cos(),
                    1 => a.sin(),
                    _ => 0.0,
                };
                scale * (base + 0.3 * rng.gen_range(-1.0..1.0))
            })
        })
        .collect()
}

fn percentiles(case: usize, label: &str, shortcut: bool, gain: f64) {
    let spec = damper(case);
    let dim = 3 * spec.points().0.len();
    let scale = gain * 0.8 * spec.actuators[0].max_n;
    let mut d = ActiveDamper::new(spec).unwrap();
    assert!(d.set_unconstrained_shortcut(shortcut) || !shortcut);
    let ts = targets(10_000, dim, scale);
    // warm-up on a second damper (caches, branch predictors, the CPU's clock), as criterion
    // warms up before it samples; the timed damper starts from the zero command
    let mut warm = ActiveDamper::new(d.spec.clone()).unwrap();
    warm.set_unconstrained_shortcut(shortcut);
    for t in ts.iter().take(2000) {
        black_box(warm.solve_for(t));
    }
    let mut times = Vec::with_capacity(ts.len());
    for t in &ts {
        let t0 = std::time::Instant::now();
        black_box(d.solve_for(t));
        times.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    let p = |q: f64| freerotor::numerics::stats::percentile(&times, q);
    let unconstrained = d.status_counts[QpStatus::Unconstrained.code()];
    println!(
        "qp_step/{label}{}{}: 10000 steps: median {:.1} us, p90 {:.1} us, p99 {:.1} us, \
         max {:.1} us; fallbacks {}, Clarabel solves {}, shortcut steps {unconstrained}",
        if shortcut { "_shortcut" } else { "" },
        if gain != 1.0 {
            format!("_targets_x{gain}")
        } else {
            String::new()
        },
        p(0.5),
        p(0.9),
        p(0.99),
        times.last().unwrap(),
        d.fallback_count,
        d.solves,
    );
}

fn qp(c: &mut Criterion) {
    // the benchmark targets (limits active in the QP's interior-point sense, but the
    // unconstrained minimizer always feasible), and targets three times larger, where the
    // box or the budget binds at about half the steps
    for (shortcut, gain) in [(false, 1.0), (true, 1.0), (false, 3.0), (true, 3.0)] {
        percentiles(2, "4_actuators", shortcut, gain);
        percentiles(4, "8_actuators", shortcut, gain);
    }
    for (case, label) in [(2, "4_actuators"), (4, "8_actuators")] {
        let spec = damper(case);
        let dim = 3 * spec.points().0.len();
        let scale = 0.8 * spec.actuators[0].max_n;
        let mut d = ActiveDamper::new(spec).unwrap();
        let ts = targets(1000, dim, scale);
        let mut k = 0;
        c.bench_function(&format!("qp_step/{label}"), |b| {
            b.iter(|| {
                k = (k + 1) % ts.len();
                black_box(d.solve_for(&ts[k]))
            })
        });
    }
}

fn closed_loop(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
    for case in [2, 4] {
        let (cfg, spec) =
            load_with_control(Path::new(&format!("config/closed_loop_case{case}.toml"))).unwrap();
        let (sys, spec) = (cfg.system.unwrap(), spec.unwrap());
        let y0 = cfg.initial_state.unwrap();
        let uniform = LoopOptions {
            duration_s: 2.0,
            rtol: cfg.sim.rtol,
            atol: cfg.sim.atol,
            ..LoopOptions::default()
        };
        let nd = sys.n_dof();
        let spin = (0..sys.n_bodies())
            .map(|i| y0[nd + 6 * i + 5].abs())
            .fold(0.0, f64::max);
        let rate = LoopOptions {
            atol_scale: rate_atol_scale(&sys, spin),
            ..uniform.clone()
        };
        for (label, opts, shortcut) in [
            ("uniform_atol", &uniform, false),
            ("rate_atol", &rate, false),
            ("rate_atol_shortcut", &rate, true),
        ] {
            let run = || {
                let mut ch = channels(&spec).unwrap();
                for c in ch.iter_mut() {
                    c.controller.set_unconstrained_shortcut(shortcut);
                }
                run_channels(&sys, &y0, &mut ch, opts).unwrap()
            };
            let r = run();
            println!(
                "closed_loop/twin_case{case}_2s_1kHz_{label}: {} right-hand-side evaluations",
                r.n_eval
            );
            g.bench_function(format!("twin_case{case}_2s_1kHz_{label}"), |b| {
                b.iter(|| black_box(run()))
            });
        }
    }
    g.finish();
}

fn closed_loop_campbell(c: &mut Criterion) {
    use freerotor::analysis::campbell::{campbell_of, campbell_with, CampbellOptions};
    use freerotor::control::ClosedLoop;
    let mut g = c.benchmark_group("closed_loop_campbell");
    g.sample_size(10);
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let (sys, spec) = (cfg.system.unwrap(), spec.unwrap());
    let speeds: Vec<f64> = (0..1000).map(|i| i as f64 * 2000.0 / 999.0).collect();
    let opts = CampbellOptions {
        threads: 1,
        ..Default::default()
    };
    // the reference that moves with the machine: the open loop's diagram of the same plant on
    // the same grid
    g.bench_function("twin_case2_1000_speeds_open_loop", |b| {
        b.iter(|| black_box(campbell_with(&sys, &speeds, &[], &opts).unwrap()))
    });
    g.bench_function("twin_case2_1000_speeds_continuous", |b| {
        b.iter(|| {
            let cl = ClosedLoop::new(&sys, &spec).unwrap();
            black_box(campbell_of(&cl.continuous(), &speeds, &[], &opts).unwrap())
        })
    });
    g.bench_function("twin_case2_1000_speeds_continuous_and_sampled", |b| {
        b.iter(|| {
            let cl = ClosedLoop::new(&sys, &spec).unwrap();
            black_box(cl.campbell(&speeds, &[], &opts).unwrap())
        })
    });
    g.finish();
}

/// One design evaluation's linear analysis: the case-2 loop of the design study at 4 kHz,
/// prepared, and its sampled loop's least decay rate at 101 speeds over 0–2000 rad/s, as
/// configured and with one extra sample of delay on the damper (202 monodromies).
fn design_evaluation(c: &mut Criterion) {
    use freerotor::control::ClosedLoop;
    let mut g = c.benchmark_group("design_evaluation");
    g.sample_size(20);
    let (cfg, spec) = load_with_control(Path::new("config/closed_loop_case2.toml")).unwrap();
    let (sys, mut spec) = (cfg.system.unwrap(), spec.unwrap());
    spec.dampers[0].rate_hz = 4000.0;
    spec.dampers[0].c_nr_n_s_m = 1014.8;
    let speeds: Vec<f64> = (0..101).map(|i| i as f64 * 20.0).collect();
    g.bench_function("twin_case2_101_speeds_sampled_with_delay_margin", |b| {
        b.iter(|| {
            let cl = ClosedLoop::new(&sys, &spec).unwrap();
            let mut least = f64::INFINITY;
            for extra in [[0, 0], [0, 1]] {
                let s = cl.sampled_with_delays(&extra).unwrap();
                for &w in &speeds {
                    least = least.min(s.least_decay_1_s(w).unwrap());
                }
            }
            black_box(least)
        })
    });
    g.finish();
}

fn closed_loop_chain_lowest_modes(c: &mut Criterion) {
    use freerotor::analysis::linear::{LateralPath, ModeSelection, ModeSolver};
    use freerotor::control::damper::{ActuatorSpec, DamperSpec};
    use freerotor::control::{ClosedLoop, ControlSpec, Loop};
    let mut g = c.benchmark_group("closed_loop_chain");
    g.sample_size(10);
    let sys = freerotor::reference::chain::free_chain(1000);
    let ids: Vec<_> = sys.body_ids().collect();
    let d = DamperSpec::new("joint1", ids[0], ids[1], 50.0, 1000.0)
        .with_weights(1e-3, 0.0)
        .actuator(ActuatorSpec::new("x", [0.0; 3], [1.0, 0.0, 0.0]))
        .actuator(ActuatorSpec::new("y", [0.0; 3], [0.0, 1.0, 0.0]));
    let spec = ControlSpec::new(ids[0]).with_damper(d);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // the closed loop's lowest 20 at one speed, prepared and solved, beside the open loop's
    g.bench_function("1000_bodies_lowest_20_closed_loop", |b| {
        b.iter(|| {
            let cl =
                ClosedLoop::with_options(&sys, &spec, ModeSelection::Lowest(20), threads).unwrap();
            black_box(cl.modes(Loop::Continuous, 500.0).unwrap())
        })
    });
    g.bench_function("1000_bodies_lowest_20_open_loop", |b| {
        b.iter(|| {
            let s = ModeSolver::for_system_on(&sys, LateralPath::Auto, threads)
                .unwrap()
                .with_selection(ModeSelection::Lowest(20));
            black_box(s.at_speed(500.0).unwrap())
        })
    });
    g.finish();
}

criterion_group!(
    benches,
    qp,
    closed_loop,
    closed_loop_campbell,
    design_evaluation,
    closed_loop_chain_lowest_modes
);
criterion_main!(benches);

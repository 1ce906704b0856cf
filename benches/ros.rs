//! The ROS 2 plant between two processes, inside an isolated loopback-only network namespace
//! (`unshare -rn`): lockstep periods per second with the example controller, the period
//! jitter of the real-time plant at 1 kHz, and the attribution of missed periods to the plant's
//! own work when that work is longer than the period.
//!
//! Criterion times the lockstep period: each sample is one lockstep session of at least 2000
//! periods (Table 2 case 2, both controllers external), timed by the plant over its stepping
//! loop (process start and DDS discovery excluded). The real-time jitter is
//! a 10 s session at 1 kHz whose period lateness percentiles the plant reports; the plant's own
//! overruns (missed periods its work explains) should be none there. The attribution check runs
//! the attitude controller and the damper at 100 kHz (a Clarabel solve, ~20 µs, in every 10 µs
//! period): most periods are then missed by the plant's own work, with its own lateness p99
//! above 1 ms.

use criterion::{criterion_group, criterion_main, Criterion};
use std::process::Command;
use std::time::Duration;

const PLANT: &str = env!("CARGO_BIN_EXE_freerotor");
const CONTROLLER: &str = env!("CARGO_BIN_EXE_freerotor-controller");
const CASE2: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/closed_loop_case2.toml");

fn session(prefix: &[&str], plant_flags: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("freerotor-ros-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = format!(
        "set -e; ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; \
         {PLANT} ros {CASE2} --external all {plant_flags} --out {out} > /dev/null 2>&1 & P=$!; \
         {CONTROLLER} {CASE2} > /dev/null; wait $P",
        out = dir.display()
    );
    let mut argv: Vec<&str> = prefix.to_vec();
    argv.extend(["unshare", "-rn", "sh", "-c", &script]);
    let st = Command::new(argv[0]).args(&argv[1..]).status().unwrap();
    assert!(st.success(), "session failed");
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The plant alone (its built-in controllers) in the namespace, with `plant_flags`.
fn plant_alone(config: &std::path::Path, plant_flags: &str) -> serde_json::Value {
    let dir =
        std::env::temp_dir().join(format!("freerotor-ros-bench-alone-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = format!(
        "set -e; ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; \
         {PLANT} ros {cfg} {plant_flags} --out {out} > /dev/null 2>&1",
        cfg = config.display(),
        out = dir.display()
    );
    let st = Command::new("unshare")
        .args(["-rn", "sh", "-c", &script])
        .status()
        .unwrap();
    assert!(st.success(), "session failed");
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn bench(c: &mut Criterion) {
    // real-time jitter first (a quiet machine): spinning at nice -10 (when allowed), and
    // sleeping under SCHED_FIFO 50 (when allowed), three 10 s sessions each
    let ok = |argv: &[&str]| {
        Command::new(argv[0])
            .args(&argv[1..])
            .status()
            .is_ok_and(|s| s.success())
    };
    let nice: &[&str] = if ok(&["nice", "-n", "-10", "true"]) {
        &["nice", "-n", "-10"]
    } else {
        &[]
    };
    let fifo: &[&str] = if ok(&["chrt", "-f", "50", "true"]) {
        &["chrt", "-f", "50"]
    } else {
        &[]
    };
    for (label, prefix, flags) in [
        ("spinning (--busy-wait)", nice, "--busy-wait"),
        ("sleeping, SCHED_FIFO 50", fifo, "--rt-priority 50"),
    ] {
        if prefix.is_empty() && flags.contains("rt-priority") {
            continue;
        }
        for _ in 0..3 {
            let s = session(
                prefix,
                &format!("--mode realtime {flags} --rate 1000 --duration 10"),
            );
            eprintln!(
                "real time 1 kHz, 10 s, {label}: lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us \
                 (the plant's own p99 {:.1} us); missed periods {} ({} not explained by the \
                 plant's work, {} its own); work CPU time p50 {:.1} us, p99 {:.1} us, max {:.1} us",
                s["lateness_us"][0].as_f64().unwrap_or(f64::NAN),
                s["lateness_us"][1].as_f64().unwrap_or(f64::NAN),
                s["lateness_us"][2].as_f64().unwrap_or(f64::NAN),
                s["lateness_running_us"][1].as_f64().unwrap_or(f64::NAN),
                s["missed_periods"],
                s["missed_periods_not_running"],
                own_missed(&s),
                s["work_cpu_us"][0].as_f64().unwrap_or(f64::NAN),
                s["work_cpu_us"][1].as_f64().unwrap_or(f64::NAN),
                s["work_cpu_us"][2].as_f64().unwrap_or(f64::NAN),
            );
        }
    }
    // the attribution sees an overrun when there is one: controllers at 100 kHz, the plant
    // spinning at 100 kHz for 0.05 s
    let dir =
        std::env::temp_dir().join(format!("freerotor-ros-bench-100khz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = std::fs::read_to_string(CASE2).unwrap();
    assert_eq!(src.matches("rate_hz = 1000.0").count(), 2);
    let fast = dir.join("case2_100kHz.toml");
    std::fs::write(&fast, src.replace("rate_hz = 1000.0", "rate_hz = 100000.0")).unwrap();
    let o = plant_alone(
        &fast,
        "--mode realtime --busy-wait --rate 100000 --duration 0.05",
    );
    eprintln!(
        "real time 100 kHz, controllers at 100 kHz, 0.05 s: {} periods, {} missed, {} of them \
         the plant's own (expected: most); the plant's own lateness p99 {:.1} us (expected: \
         above 1000); work CPU time p50 {:.1} us (expected: above 10)",
        o["periods"],
        o["missed_periods"],
        own_missed(&o),
        o["lateness_running_us"][1].as_f64().unwrap_or(f64::NAN),
        o["work_cpu_us"][0].as_f64().unwrap_or(f64::NAN),
    );
    let s = session(&[], "--mode lockstep --duration 2");
    eprintln!(
        "lockstep, 2 s at 1 kHz: {} periods in {:.3} s = {:.0} periods/s",
        s["periods"],
        s["wall_s"].as_f64().unwrap(),
        s["periods_per_s"].as_f64().unwrap()
    );
    let mut g = c.benchmark_group("ros2");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(100))
        .measurement_time(Duration::from_secs(15));
    g.bench_function("lockstep period, plant + example controller", |b| {
        // one session of at least 2000 periods per sample; the sample's time is the plant's
        // own stepping time per period, times the iterations criterion asked for
        b.iter_custom(|iters| {
            let periods = iters.max(2000);
            let d = (periods - 1) as f64 / 1000.0;
            let s = session(&[], &format!("--mode lockstep --duration {d}"));
            let per = s["wall_s"].as_f64().unwrap() / s["periods"].as_f64().unwrap();
            Duration::from_secs_f64(per * iters as f64)
        })
    });
    g.finish();
}

/// Missed periods the plant's own work explains.
fn own_missed(s: &serde_json::Value) -> u64 {
    let missed = s["missed_periods"].as_u64().unwrap_or(0);
    missed.saturating_sub(s["missed_periods_not_running"].as_u64().unwrap_or(0))
}

criterion_group!(benches, bench);
criterion_main!(benches);

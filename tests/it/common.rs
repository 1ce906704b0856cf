//! Reference models and helpers shared by the test modules.
//!
//! (System, exact answer) pairs, random states, chain configurations, ideal actuators and
//! dampers, and a headless browser for the report pages ([`browser`]).
#![allow(dead_code)]

use freerotor::config::control::ControlSpec;
use freerotor::control::damper::{ActuatorSpec, DamperSpec};
use freerotor::model::body::BodyId;
use freerotor::model::body::{Kinematics, RigidBody};
use freerotor::model::element::{Anchor, Damper, DampingFrame, Spring};
use freerotor::model::system::System;
use nalgebra::Vector3;
use num_complex::Complex64 as C64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random large-angle state of `n` bodies (|φy| < 1.2 rad).
pub fn random_state(r: &mut ChaCha8Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut q = Vec::new();
    let mut qd = Vec::new();
    for _ in 0..n {
        q.extend([
            r.gen_range(-0.1..0.1),
            r.gen_range(-0.1..0.1),
            r.gen_range(-0.1..0.1),
            r.gen_range(-1.5..1.5),
            r.gen_range(-1.2..1.2),
            r.gen_range(-6.0..6.0),
        ]);
        qd.extend([
            r.gen_range(-3.0..3.0),
            r.gen_range(-3.0..3.0),
            r.gen_range(-3.0..3.0),
            r.gen_range(-50.0..50.0),
            r.gen_range(-50.0..50.0),
            r.gen_range(-1000.0..1000.0),
        ]);
    }
    (q, qd)
}

/// Two non-axisymmetric bodies, with springs and dampers of every kind at off-axis points,
/// including ground elements and dampers rotating with either body or fixed in space.
pub fn mixed_system() -> System {
    let mut s = System::default();
    s.bodies.push(RigidBody {
        name: "a".into(),
        mass_kg: 3.0,
        inertia_kg_m2: [0.02, 0.03, 0.04],
    });
    s.bodies.push(RigidBody {
        name: "b".into(),
        mass_kg: 2.0,
        inertia_kg_m2: [0.015, 0.01, 0.02],
    });
    let pts = [
        Vector3::new(0.1, -0.05, 0.2),
        Vector3::new(-0.07, 0.12, -0.03),
        Vector3::new(0.0, 0.0, 0.25),
    ];
    for (i, p) in pts.iter().enumerate() {
        let q = p + Vector3::new(0.01, 0.02 * i as f64, -0.015);
        s.springs.push(Spring {
            name: format!("s{i}"),
            a: Anchor::Body(freerotor::model::body::BodyId::from_index(0), *p),
            b: Anchor::Body(freerotor::model::body::BodyId::from_index(1), q),
            stiffness_n_m: 1e4 * (i + 1) as f64,
        });
        let frame = match i {
            0 => DampingFrame::Body(freerotor::model::body::BodyId::from_index(0)),
            1 => DampingFrame::Body(freerotor::model::body::BodyId::from_index(1)),
            _ => DampingFrame::Inertial,
        };
        s.dampers.push(Damper {
            name: format!("d{i}"),
            a: Anchor::Body(freerotor::model::body::BodyId::from_index(0), *p),
            b: Anchor::Body(freerotor::model::body::BodyId::from_index(1), q),
            damping_n_s_m: 10.0 * (i + 1) as f64,
            frame,
        });
    }
    s.springs.push(Spring {
        name: "g".into(),
        a: Anchor::Body(
            freerotor::model::body::BodyId::from_index(1),
            Vector3::new(0.05, 0.0, -0.1),
        ),
        b: Anchor::Ground(Vector3::new(0.0, 0.02, -0.1)),
        stiffness_n_m: 5e3,
    });
    s.dampers.push(Damper {
        name: "gd".into(),
        a: Anchor::Ground(Vector3::new(0.0, 0.02, -0.1)),
        b: Anchor::Body(
            freerotor::model::body::BodyId::from_index(0),
            Vector3::new(0.05, 0.0, -0.1),
        ),
        damping_n_s_m: 7.0,
        frame: DampingFrame::Inertial,
    });
    s
}

/// Matches two spectra. The rigid-body eigenvalues are zero with Jordan blocks (free rotor:
/// positions grow linearly under constant velocity), which rounding splits by about
/// `sqrt(eps) * |A|`; those are matched as a cluster: the same number below `1e-7 |λ|max` in each.
pub fn match_eigs(a: &[C64], b: &[C64], tol: f64) {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let zero = 1e-7 * scale;
    let za = a.iter().filter(|v| v.norm() < zero).count();
    let zb = b.iter().filter(|v| v.norm() < zero).count();
    assert_eq!(za, zb, "different numbers of rigid-body eigenvalues");
    let a: Vec<C64> = a.iter().copied().filter(|v| v.norm() >= zero).collect();
    let b: Vec<C64> = b.iter().copied().filter(|v| v.norm() >= zero).collect();
    for (x, y) in partners(&a, &b) {
        let d = (x - y).norm();
        assert!(
            d <= tol * x.norm(),
            "eigenvalue {x} unmatched: nearest differs by {d:e}"
        );
    }
}

/// Each eigenvalue of `a` with its partner in `b` (`b` at least as long): the nearest not yet
/// taken, in the order of `a`.
pub fn partners(a: &[C64], b: &[C64]) -> Vec<(C64, C64)> {
    let mut used = vec![false; b.len()];
    a.iter()
        .map(|x| {
            let (j, _) = b
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .map(|(j, y)| (j, (x - y).norm()))
                .min_by(|p, q| p.1.total_cmp(&q.1))
                .expect("a partner left");
            used[j] = true;
            (*x, b[j])
        })
        .collect()
}

/// A `[chain]` configuration: `n` segments on a carrier, joints with damping in `frame`.
pub fn chain_text(n: usize, frame: &str) -> String {
    format!(
        r#"title = "test chain"

[chain]
n_segments = {n}
name_prefix = "seg"
length_m = 5.0
total_mass_kg = 100.0
total_jp_kg_m2 = 2.0

[chain.joint]
k_n_m = 2e5
kt_n_m = 2e5
a_m = 0.05
b_m = 0.05
c_n_s_m = 5.0
ct_n_s_m = 5.0
frame = "{frame}"

[chain.carrier]
name = "carrier"
mass_kg = 500.0
jt_kg_m2 = 80.0
jp_kg_m2 = 120.0
half_length_m = 0.5

[initial]
theta_dot = 100.0
"#
    )
}

// Closed-loop helpers: actuators, dampers and kinematics of the twin-body rotor.

/// An actuator without limits (force, slew rate) at `p`, pushing along `d`.
pub fn actuator(name: &str, p: [f64; 3], d: [f64; 3]) -> ActuatorSpec {
    ActuatorSpec {
        name: name.into(),
        point_m: Vector3::from(p),
        other_point_m: Vector3::from(p),
        direction: Vector3::from(d),
        min_n: f64::NEG_INFINITY,
        max_n: f64::INFINITY,
        slew_n_s: f64::INFINITY,
    }
}

/// Six unlimited actuators (±x, ±y, ±z of the carrier) at each of `points`.
pub fn ideal_damper(points: &[[f64; 3]], c_nr: f64) -> DamperSpec {
    let mut acts = Vec::new();
    for (k, p) in points.iter().enumerate() {
        for (n, d) in [
            ("px", [1.0, 0.0, 0.0]),
            ("mx", [-1.0, 0.0, 0.0]),
            ("py", [0.0, 1.0, 0.0]),
            ("my", [0.0, -1.0, 0.0]),
            ("pz", [0.0, 0.0, 1.0]),
            ("mz", [0.0, 0.0, -1.0]),
        ] {
            acts.push(actuator(&format!("p{k}_{n}"), *p, d));
        }
    }
    DamperSpec {
        name: "ideal".into(),
        carrier: BodyId::from_index(0),
        other: BodyId::from_index(1),
        actuators: acts,
        c_nr_n_s_m: c_nr,
        cancel_rotating_n_s_m: 0.0,
        rho: 0.0,
        sigma: 0.0,
        weights: [1.0; 3],
        f_total_n: f64::INFINITY,
        rate_hz: 1000.0,
        delay_samples: 0,
        qp_max_iter: 100,
        compensate_hold: false,
        qp_shortcut: false,
        bandwidth_hz: f64::INFINITY,
        quantum_n: 0.0,
    }
}

/// A control specification of `dampers` on carrier body 0, without attitude control or noise.
pub fn spec_of(dampers: Vec<DamperSpec>) -> ControlSpec {
    ControlSpec {
        carrier: BodyId::from_index(0),
        enabled: true,
        noise: Default::default(),
        attitude: None,
        dampers,
    }
}

/// The kinematics of the `n` bodies of the state `y` (coordinates, then rates).
pub fn kin_of(y: &[f64], n: usize) -> Vec<Kinematics<f64>> {
    let nd = 6 * n;
    (0..n)
        .map(|i| Kinematics::new(&y[6 * i..6 * i + 6], &y[nd + 6 * i..nd + 6 * i + 6]))
        .collect()
}

/// A shipped closed-loop configuration (`config/closed_loop_case{case}.toml`): its system,
/// initial state, controllers and (rtol, atol).
pub fn closed_loop_case(case: usize) -> (System, Vec<f64>, ControlSpec, (f64, f64)) {
    let (cfg, spec) = freerotor::config::control::load_with_control(std::path::Path::new(
        &format!("config/closed_loop_case{case}.toml"),
    ))
    .unwrap();
    (
        cfg.system.unwrap(),
        cfg.initial_state.unwrap(),
        spec.unwrap(),
        (cfg.sim.rtol, cfg.sim.atol),
    )
}

/// A closed-loop run of `spec`, with the damper's exact unconstrained shortcut on or off.
pub fn run_closed_loop(
    sys: &System,
    y0: &[f64],
    spec: &ControlSpec,
    opts: &freerotor::control::closed_loop::LoopOptions,
    shortcut: bool,
) -> freerotor::control::closed_loop::ClosedLoopResult {
    let mut ch = freerotor::control::closed_loop::channels(spec).unwrap();
    for c in ch.iter_mut() {
        c.controller.set_unconstrained_shortcut(shortcut);
    }
    freerotor::control::closed_loop::run_channels(sys, y0, &mut ch, opts).unwrap()
}

/// The `freerotor` binary built for these tests (the modules that run it need feature `cli`).
#[cfg(feature = "cli")]
pub fn freerotor_bin() -> &'static str {
    env!("CARGO_BIN_EXE_freerotor")
}

/// An empty folder under the system's temporary folder, unique to this test process and `name`.
pub fn fresh_temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("freerotor-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `freerotor report STUDY --out OUT` and returns what it printed and its status.
#[cfg(feature = "cli")]
pub fn run_report(study: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    std::process::Command::new(freerotor_bin())
        .arg("report")
        .arg(study)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Asserts the exit status of a run, showing its standard error otherwise.
#[cfg(feature = "cli")]
pub fn assert_exit(st: &std::process::Output, code: i32) {
    assert_eq!(
        st.status.code(),
        Some(code),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

/// The continuous closed loop's modes at `w` (ideal controllers), by the one engine.
pub fn closed_loop_modes(
    sys: &System,
    spec: &ControlSpec,
    w: f64,
) -> Result<freerotor::analysis::linear::ModeSet, freerotor::control::ControlError> {
    use freerotor::control::{ClosedLoop, Loop};
    Ok(ClosedLoop::new(sys, spec)?
        .modes(Loop::Continuous, w)?
        .modes)
}

/// Pages in a real browser: a headless Chromium driven through the DevTools protocol, the
/// network switched off (the report pages of studies and of designs).
pub mod browser {
    use serde_json::{json, Value};
    use std::io::{BufRead, BufReader};
    use std::net::TcpStream;
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};
    use tungstenite::stream::MaybeTlsStream;
    use tungstenite::{Message, WebSocket};

    /// The Chromium on PATH, if any.
    pub fn chromium() -> Option<PathBuf> {
        ["chromium", "chromium-browser", "google-chrome"]
            .iter()
            .find_map(|n| {
                std::env::var_os("PATH").and_then(|p| {
                    std::env::split_paths(&p)
                        .map(|d| d.join(n))
                        .find(|c| c.exists())
                })
            })
    }

    /// A headless Chromium with its DevTools endpoint; killed on drop.
    pub struct Browser {
        child: Child,
        ws: WebSocket<MaybeTlsStream<TcpStream>>,
        next_id: u64,
        /// Every event received so far (method, params, session).
        events: Vec<Value>,
    }

    impl Drop for Browser {
        fn drop(&mut self) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }

    impl Browser {
        pub fn start(exe: &Path, profile: &Path) -> Browser {
            let mut child = Command::new(exe)
                .args([
                    "--headless",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-quic",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--remote-debugging-port=0",
                    "--remote-allow-origins=*",
                ])
                .arg(format!("--user-data-dir={}", profile.display()))
                .arg("about:blank")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("chromium starts");
            // the endpoint is announced on the standard error; the rest of it is drained
            let (tx, rx) = std::sync::mpsc::channel();
            let err = child.stderr.take().unwrap();
            std::thread::spawn(move || {
                for line in BufReader::new(err).lines().map_while(Result::ok) {
                    if let Some(i) = line.find("ws://") {
                        let _ = tx.send(line[i..].trim().to_string());
                    }
                }
            });
            let url = rx
                .recv_timeout(Duration::from_secs(30))
                .expect("chromium announces its DevTools endpoint");
            let (ws, _) = tungstenite::connect(url.as_str()).expect("DevTools websocket");
            if let MaybeTlsStream::Plain(s) = ws.get_ref() {
                s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
            }
            Browser {
                child,
                ws,
                next_id: 1,
                events: Vec::new(),
            }
        }

        /// Sends a command (to a page session, or to the browser) and returns its result.
        pub fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
            let id = self.next_id;
            self.next_id += 1;
            let mut msg = json!({"id": id, "method": method, "params": params});
            if let Some(s) = session {
                msg["sessionId"] = json!(s);
            }
            self.ws.send(Message::text(msg.to_string())).unwrap();
            loop {
                let m = match self.ws.read() {
                    Ok(m) => m,
                    // A socket read with a timeout fails with EINTR when the process is stopped and
                    // resumed (a host stall, a debugger), even with no signal handler: read again.
                    Err(tungstenite::Error::Io(e))
                        if e.kind() == std::io::ErrorKind::Interrupted =>
                    {
                        continue;
                    }
                    Err(e) => panic!("DevTools gave no answer to {method}: {e}"),
                };
                let Message::Text(t) = m else { continue };
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["id"] == json!(id) {
                    assert!(v.get("error").is_none(), "{method} failed: {}", v["error"]);
                    return v["result"].clone();
                }
                if v.get("method").is_some() {
                    self.events.push(v);
                }
            }
        }

        /// Evaluates JavaScript in a page and returns its value.
        pub fn eval(&mut self, session: &str, expr: &str) -> Value {
            let r = self.call(
                Some(session),
                "Runtime.evaluate",
                json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
            );
            assert!(
                r.get("exceptionDetails").is_none(),
                "{expr}: {}",
                r["exceptionDetails"]
            );
            r["result"]["value"].clone()
        }

        /// Polls `expr` until it is true (or fails after `secs`).
        pub fn wait_for(&mut self, session: &str, expr: &str, secs: u64) {
            let t0 = Instant::now();
            while self.eval(session, expr) != json!(true) {
                assert!(
                    t0.elapsed() < Duration::from_secs(secs),
                    "timed out waiting for {expr}"
                );
                std::thread::sleep(Duration::from_millis(100));
            }
        }

        /// The console errors, uncaught exceptions and failed loads of a session.
        pub fn errors(&self, session: &str) -> Vec<String> {
            self.events
                .iter()
                .filter(|e| e["sessionId"] == json!(session))
                .filter_map(|e| {
                    let p = &e["params"];
                    match e["method"].as_str()? {
                        "Runtime.exceptionThrown" => {
                            Some(format!("exception: {}", p["exceptionDetails"]))
                        }
                        "Runtime.consoleAPICalled" if p["type"] == "error" => {
                            Some(format!("console.error: {}", p["args"]))
                        }
                        "Log.entryAdded" if p["entry"]["level"] == "error" => {
                            Some(format!("log: {}", p["entry"]["text"]))
                        }
                        _ => None,
                    }
                })
                .collect()
        }
    }

    impl Browser {
        /// Opens `page` (a file) in a new tab, the network off and a 1500 x 2200 viewport, waits
        /// until it is loaded and its script has drawn every plot (`document.body.dataset.plotsDone`
        /// is `true`), and returns (target, session).
        pub fn open(&mut self, page: &Path) -> (String, String) {
            let target = self.call(None, "Target.createTarget", json!({"url": "about:blank"}));
            let target = target["targetId"].as_str().unwrap().to_string();
            let attached = self.call(
                None,
                "Target.attachToTarget",
                json!({"targetId": target, "flatten": true}),
            );
            let s = attached["sessionId"].as_str().unwrap().to_string();
            for m in [
                "Runtime.enable",
                "Log.enable",
                "Page.enable",
                "Network.enable",
            ] {
                self.call(Some(&s), m, json!({}));
            }
            // no network at view time: every request beyond the folder fails (and is logged)
            self.call(
            Some(&s),
            "Network.emulateNetworkConditions",
            json!({"offline": true, "latency": 0, "downloadThroughput": 0, "uploadThroughput": 0}),
        );
            self.call(
                Some(&s),
                "Emulation.setDeviceMetricsOverride",
                json!({"width": 1500, "height": 2200, "deviceScaleFactor": 1, "mobile": false}),
            );
            let url = format!("file://{}", page.display());
            self.call(Some(&s), "Page.navigate", json!({"url": url}));
            self.wait_for(
                &s,
                "document.readyState === 'complete' && document.body.dataset.plotsDone === 'true'",
                60,
            );
            (target, s)
        }

        /// Every `.plot` of the page holds a rendered plotly figure with data; returns their ids.
        pub fn assert_plots_rendered(&mut self, session: &str, name: &str) -> Vec<String> {
            let plots = self.eval(
            session,
            "[...document.querySelectorAll('.plot')].map(d => ({id: d.id, svg: !!d.querySelector('.main-svg'), traces: (d.data || []).length}))",
        );
            let plots = plots.as_array().unwrap();
            assert!(!plots.is_empty(), "{name}: no plots");
            for p in plots {
                assert!(
                    p["svg"] == json!(true) && p["traces"].as_u64().unwrap() > 0,
                    "{name}: plot {} did not render: {p}",
                    p["id"]
                );
            }
            plots
                .iter()
                .map(|p| p["id"].as_str().unwrap().to_string())
                .collect()
        }

        /// Saves a screenshot of the whole page of `session` as PNG at `path`.
        pub fn screenshot(&mut self, session: &str, path: &Path) {
            let shot = self.call(
                Some(session),
                "Page.captureScreenshot",
                json!({"format": "png", "captureBeyondViewport": true}),
            );
            let png = base64_decode(shot["data"].as_str().unwrap());
            std::fs::write(path, png).unwrap();
        }

        /// Closes the tab `target`.
        pub fn close(&mut self, target: &str) {
            self.call(None, "Target.closeTarget", json!({"targetId": target}));
        }
    }

    /// The Chromium to drive, or `None` after saying on the standard error why the test calling it
    /// (`test`) is skipped: none on PATH. With `CI` set, no browser is a failure.
    pub fn chromium_or_skip(test: &str) -> Option<PathBuf> {
        let exe = chromium();
        if exe.is_none() {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set and no chromium, chromium-browser or google-chrome is on PATH: CI must \
             provide a browser for {test}"
            );
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "{test} SKIPPED: no chromium on PATH (apt-get install chromium); with CI set \
             this is a failure"
            );
        }
        exe
    }

    /// Standard base64 (the screenshot's encoding).
    pub fn base64_decode(s: &str) -> Vec<u8> {
        let val = |c: u8| -> u32 {
            match c {
                b'A'..=b'Z' => (c - b'A') as u32,
                b'a'..=b'z' => (c - b'a' + 26) as u32,
                b'0'..=b'9' => (c - b'0' + 52) as u32,
                b'+' => 62,
                b'/' => 63,
                _ => 0,
            }
        };
        let bytes: Vec<u8> = s.bytes().filter(|c| !c.is_ascii_whitespace()).collect();
        let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
        for chunk in bytes.chunks(4) {
            let n = chunk.iter().filter(|&&c| c != b'=').count();
            let mut acc = 0u32;
            for (i, &c) in chunk.iter().enumerate() {
                acc |= val(c) << (18 - 6 * i);
            }
            out.push((acc >> 16) as u8);
            if n > 2 {
                out.push((acc >> 8) as u8);
            }
            if n > 3 {
                out.push(acc as u8);
            }
        }
        out
    }
}

/// A shipped design file (`config/NAME`) with its base (`config/BASE`) by absolute path, on
/// `points` speeds, `edit` applied to its text, written as `dir/d.design.toml`.
pub fn shipped_design(
    name: &str,
    base: &str,
    points: usize,
    dir: &std::path::Path,
    edit: &dyn Fn(String) -> String,
) -> std::path::PathBuf {
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let text = std::fs::read_to_string(config.join(name))
        .unwrap()
        .replace(
            &format!("base = \"{base}\""),
            &format!("base = {:?}", config.join(base).display().to_string()),
        )
        .replace("points = 101", &format!("points = {points}"));
    let f = dir.join("d.design.toml");
    std::fs::write(&f, edit(text)).unwrap();
    f
}

/// `freerotor design FILE --out OUT`, its output.
pub fn run_design_command(file: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    std::process::Command::new(freerotor_bin())
        .arg("design")
        .arg(file)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

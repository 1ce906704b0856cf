//! The study reports in a real browser: headless Chromium driven through the DevTools protocol,
//! the network switched off. Every report page of the shipped studies (and of the built-in
//! default study) must load with no console error, render every plot, and show a Campbell
//! branch's values on a mouse hover; a screenshot of each page is left in
//! `target/report-screenshots/` to look at.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

fn chromium() -> Option<PathBuf> {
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
struct Browser {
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
    fn start(exe: &Path, profile: &Path) -> Browser {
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
    fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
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
                Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::Interrupted => {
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
    fn eval(&mut self, session: &str, expr: &str) -> Value {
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
    fn wait_for(&mut self, session: &str, expr: &str, secs: u64) {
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
    fn errors(&self, session: &str) -> Vec<String> {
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

/// Runs `freerotor report [study] --out out`; returns the exit code.
fn report(study: Option<&Path>, out: &Path) -> i32 {
    let mut c = Command::new(bin());
    c.arg("report");
    if let Some(s) = study {
        c.arg(s);
    }
    let st = c.arg("--out").arg(out).output().unwrap();
    let code = st.status.code().unwrap_or(-1);
    assert!(
        code == 0 || code == 3,
        "report {study:?} failed: {}",
        String::from_utf8_lossy(&st.stderr)
    );
    code
}

/// The JavaScript that finds the screen position of a point in the middle of the first coloured
/// (lightly damped, in range) branch of the first Campbell diagram, scrolled into view.
const FIND_POINT: &str = r#"(() => {
  const gd = document.querySelector('.campbell');
  gd.scrollIntoView();
  const k = gd.data.findIndex(t => t.meta && t.meta.startsWith('branch') && t.opacity === 1 && t.x.length > 2);
  const t = gd.data[k];
  const fl = gd._fullLayout;
  let j = Math.floor(t.x.length / 2);
  // a point inside the axes
  while (j < t.x.length - 1 && !(t.y[j] < fl.yaxis.range[1])) j++;
  const r = gd.getBoundingClientRect();
  return {x: r.left + fl.xaxis._offset + fl.xaxis.l2p(t.x[j]),
          y: r.top + fl.yaxis._offset + fl.yaxis.l2p(t.y[j]),
          meta: t.meta};
})()"#;

#[test]
fn every_shipped_report_renders_offline_and_shows_branch_values_on_hover() {
    let Some(exe) = chromium() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set and no chromium, chromium-browser or google-chrome is on PATH: CI must \
             provide a browser for the report test"
        );
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "report_browser SKIPPED: no chromium on PATH (apt-get install chromium); with CI set \
             this is a failure"
        );
        return;
    };
    let dir = tmp("report-browser");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shots = root.join("target/report-screenshots");
    std::fs::create_dir_all(&shots).unwrap();
    let mut studies: Vec<(String, Option<PathBuf>)> = vec![("builtin-default".into(), None)];
    let mut shipped: Vec<PathBuf> = std::fs::read_dir(root.join("config"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".study.toml"))
        .collect();
    shipped.sort();
    assert!(shipped.len() >= 4, "the shipped studies: {shipped:?}");
    for p in shipped {
        let name = p
            .file_name()
            .unwrap()
            .to_string_lossy()
            .trim_end_matches(".study.toml")
            .to_string();
        studies.push((name, Some(p)));
    }
    let mut browser = Browser::start(&exe, &dir.join("profile"));
    for (name, study) in &studies {
        let out = dir.join(name);
        report(study.as_deref(), &out);
        let target = browser.call(None, "Target.createTarget", json!({"url": "about:blank"}));
        let attached = browser.call(
            None,
            "Target.attachToTarget",
            json!({"targetId": target["targetId"], "flatten": true}),
        );
        let s = attached["sessionId"].as_str().unwrap().to_string();
        let s = s.as_str();
        for m in [
            "Runtime.enable",
            "Log.enable",
            "Page.enable",
            "Network.enable",
        ] {
            browser.call(Some(s), m, json!({}));
        }
        // no network at view time: every request beyond the folder fails (and is logged)
        browser.call(
            Some(s),
            "Network.emulateNetworkConditions",
            json!({"offline": true, "latency": 0, "downloadThroughput": 0, "uploadThroughput": 0}),
        );
        browser.call(
            Some(s),
            "Emulation.setDeviceMetricsOverride",
            json!({"width": 1500, "height": 2200, "deviceScaleFactor": 1, "mobile": false}),
        );
        let url = format!("file://{}", out.join("index.html").display());
        browser.call(Some(s), "Page.navigate", json!({"url": url}));
        browser.wait_for(
            s,
            "document.readyState === 'complete' && document.body.dataset.plotsDone === 'true'",
            60,
        );
        // every plot div holds a rendered plotly figure with data
        let plots = browser.eval(
            s,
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
        let campbells = plots
            .iter()
            .filter(|p| p["id"].as_str().unwrap().starts_with("campbell-"))
            .count();
        assert!(campbells >= 1, "{name}: no Campbell diagram");
        // hover a branch with the mouse: the label shows its values
        let at = browser.eval(s, FIND_POINT);
        let (x, y) = (at["x"].as_f64().unwrap(), at["y"].as_f64().unwrap());
        browser.call(
            Some(s),
            "Input.dispatchMouseEvent",
            json!({"type": "mouseMoved", "x": x, "y": y}),
        );
        browser.wait_for(
            s,
            "!!document.querySelector('.campbell .hoverlayer .hovertext')",
            10,
        );
        let label = browser.eval(
            s,
            "document.querySelector('.campbell .hoverlayer .hovertext').textContent",
        );
        let label = label.as_str().unwrap();
        for part in [
            "branch",
            "speed",
            "whirl speed",
            "decay rate",
            "damping ratio",
            "log decrement",
        ] {
            assert!(
                label.contains(part),
                "{name}: hover label {label:?} lacks {part:?}"
            );
        }
        assert!(
            ["translational", "rotational", "axial", "torsional"]
                .iter()
                .any(|k| label.contains(k)),
            "{name}: hover label {label:?} names no mode kind"
        );
        let shot = browser.call(
            Some(s),
            "Page.captureScreenshot",
            json!({"format": "png", "captureBeyondViewport": true}),
        );
        let png = base64_decode(shot["data"].as_str().unwrap());
        std::fs::write(shots.join(format!("{name}.png")), png).unwrap();
        let errors = browser.errors(s);
        assert!(errors.is_empty(), "{name}: console errors: {errors:#?}");
        browser.call(
            None,
            "Target.closeTarget",
            json!({"targetId": target["targetId"]}),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Standard base64 (the screenshot's encoding).
fn base64_decode(s: &str) -> Vec<u8> {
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

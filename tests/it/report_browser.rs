//! The study reports in a real browser: headless Chromium driven through the DevTools protocol,
//! the network switched off. Every report page of the shipped studies (and of the built-in
//! default study) must load with no console error, render every plot, and show a Campbell
//! branch's values on a mouse hover; a screenshot of each page is left in
//! `target/report-screenshots/` to look at.

use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::browser::{chromium_or_skip, Browser};
use crate::common::{freerotor_bin as bin, fresh_temp_dir as tmp};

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
    let Some(exe) = chromium_or_skip("report_browser") else {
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
        let (target, s) = browser.open(&out.join("index.html"));
        let s = s.as_str();
        // every plot div holds a rendered plotly figure with data
        let plots = browser.assert_plots_rendered(s, name);
        let campbells = plots.iter().filter(|p| p.starts_with("campbell-")).count();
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
        browser.screenshot(s, &shots.join(format!("{name}.png")));
        let errors = browser.errors(s);
        assert!(errors.is_empty(), "{name}: console errors: {errors:#?}");
        browser.close(&target);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

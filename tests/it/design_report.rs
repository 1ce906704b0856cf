//! The report of `freerotor design`: `index.html` in the design's folder loads offline in a real
//! browser with every plot rendered; no figure, on the page or in `least_decay.svg`, draws a value
//! that is not in design.json or least_decay.csv (a speed with no value is a gap); an alternative
//! far off the design's axis is drawn in a panel of every alternative and named, with its real
//! range, in the design's; an infeasible design's page says NOT A DESIGN with each violation.
//! Screenshots are left in `target/report-screenshots/`.

use crate::common::browser::{chromium_or_skip, Browser};
use crate::common::{fresh_temp_dir, run_design_command, shipped_design};
use serde_json::Value;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// A shipped design on 11 speeds, its base by absolute path, run by the command line into a
/// fresh folder: the feasible one (`config/design_case2.design.toml`, the damper's c_nr and
/// rate), or the infeasible one (`config/design_case2_damper_only.design.toml`). Returns
/// (exit status, standard output, output folder).
fn run_design(name: &str, feasible: bool) -> (Option<i32>, String, PathBuf) {
    let dir = fresh_temp_dir(name);
    let (file, base) = if feasible {
        (
            "design_case2.design.toml",
            "closed_loop_case2_from_rest.toml",
        )
    } else {
        (
            "design_case2_damper_only.design.toml",
            "closed_loop_case2.toml",
        )
    };
    let f = shipped_design(file, base, 11, &dir, &|text| {
        if !feasible {
            return text;
        }
        // the damper alone (no k_r), at 2 or 4 kHz: a quick search
        let kr = "[[parameter]]\npath = \"control.attitude.kr_n_m\"\nfrom = 0.001\nto = 1.0\nspacing = \"log\"\n\n";
        assert!(text.contains(kr));
        text.replace(kr, "").replace(
            "values = [1000.0, 2000.0, 4000.0]",
            "values = [2000.0, 4000.0]",
        )
    });
    let out = dir.join("out");
    let r = run_design_command(&f, &out);
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    assert_eq!(
        r.status.code(),
        Some(if feasible { 0 } else { 3 }),
        "{stdout}\n{}",
        String::from_utf8_lossy(&r.stderr)
    );
    (r.status.code(), stdout, out)
}

/// The data the page's script draws (`<script id="design-data">`).
fn page_data(html: &str) -> Value {
    let start = "<script id=\"design-data\" type=\"application/json\">";
    let i = html.find(start).expect("the page embeds its data") + start.len();
    let j = i + html[i..].find("</script>").unwrap();
    serde_json::from_str(&html[i..j].replace("<\\/", "</")).unwrap()
}

/// Every number of a JSON value.
fn numbers(v: &Value, into: &mut HashSet<u64>) {
    match v {
        Value::Number(n) => {
            into.insert(n.as_f64().unwrap().to_bits());
        }
        Value::Array(a) => a.iter().for_each(|x| numbers(x, into)),
        Value::Object(o) => o.values().for_each(|x| numbers(x, into)),
        _ => {}
    }
}

/// least_decay.csv by column: each field a number, or `None` where it is empty (no value).
fn decay_columns(out: &Path) -> HashMap<String, Vec<Option<f64>>> {
    let text = std::fs::read_to_string(out.join("least_decay.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: HashMap<String, Vec<Option<f64>>> =
        head.iter().map(|h| (h.clone(), Vec::new())).collect();
    for l in lines {
        for (h, f) in head.iter().zip(l.split(',')) {
            cols.get_mut(h).unwrap().push(f.parse().ok());
        }
    }
    cols
}

/// The least and greatest of the values.
fn range(v: &[Option<f64>]) -> [f64; 2] {
    let f: Vec<f64> = v.iter().flatten().copied().collect();
    [
        f.iter().copied().fold(f64::INFINITY, f64::min),
        f.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    ]
}

/// Checks that every plotted value of the page is a value of design.json or least_decay.csv, that
/// each least-decay trace is its column of least_decay.csv (a gap where the column is empty),
/// and that the design's panels keep the design readable; returns the page's data.
fn check_page_values(out: &Path) -> Value {
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let data = page_data(&html);
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    let mut known = HashSet::new();
    numbers(&json, &mut known);
    let cols = decay_columns(out);
    for c in cols.values() {
        known.extend(c.iter().flatten().map(|x| x.to_bits()));
    }
    let plots = data["plots"].as_array().unwrap();
    let ids: Vec<&str> = plots.iter().map(|p| p["id"].as_str().unwrap()).collect();
    for id in [
        "decay-moved",
        "decay-all",
        "evaluations-0",
        "evaluations-1",
        "sensitivity-0",
        "loop-sensitivity",
    ] {
        assert!(ids.contains(&id), "no plot {id} among {ids:?}");
        assert!(html.contains(&format!("id=\"{id}\"")), "no div of {id}");
    }
    for p in plots {
        let id = p["id"].as_str().unwrap();
        for t in p["traces"].as_array().unwrap() {
            for axis in ["x", "y"] {
                for v in t[axis].as_array().unwrap() {
                    if v.is_null() {
                        continue;
                    }
                    let x = v.as_f64().unwrap();
                    assert!(
                        known.contains(&x.to_bits()),
                        "{id}, trace {}: {axis} = {x} is in neither design.json nor least_decay.csv",
                        t["name"]
                    );
                }
            }
        }
        let Some(kind) = id
            .strip_prefix("decay-")
            .map(|k| k.trim_end_matches("-every"))
        else {
            continue;
        };
        // a least-decay trace is its column, null where the column has no value
        for t in p["traces"].as_array().unwrap() {
            let col = &cols[&format!("{}_{kind}_1_s", t["meta"].as_str().unwrap())];
            let y: Vec<Option<f64>> = t["y"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64())
                .collect();
            assert_eq!(&y, col, "{id}: {}", t["meta"]);
        }
        // the far-off alternatives: named with their real range, hidden in the design's panel
        let far = p["far_off"].as_array().unwrap();
        let every = p["every_alternative"].as_bool().unwrap();
        let mut shown = range(&cols[&format!("design_{kind}_1_s")]);
        shown = [shown[0].min(0.0), shown[1].max(0.0)];
        let focus = shown[1] - shown[0];
        for t in p["traces"].as_array().unwrap() {
            let name = t["meta"].as_str().unwrap();
            let col = &cols[&format!("{name}_{kind}_1_s")];
            match far.iter().find(|f| f["series"] == name) {
                Some(f) => {
                    let r = range(col);
                    assert_eq!(f["range"][0].as_f64().unwrap(), r[0], "{id}: {f}");
                    assert_eq!(f["range"][1].as_f64().unwrap(), r[1], "{id}: {f}");
                    if !every {
                        assert_eq!(t["visible"], "legendonly", "{id}: {name}");
                        let label = t["name"].as_str().unwrap();
                        assert!(label.contains("off this axis"), "{id}: {label}");
                        let lo = freerotor::output::style::sig(r[0], 4);
                        assert!(label.contains(&lo), "{id}: {label} lacks {lo}");
                    }
                }
                None => {
                    assert_eq!(t["visible"], true, "{id}: {name}");
                    let r = range(col);
                    shown = [shown[0].min(r[0]), shown[1].max(r[1])];
                }
            }
        }
        if !every {
            // what the design's panel draws leaves the design a fifth of the axis at least
            assert!(
                focus >= 0.2 * (shown[1] - shown[0]),
                "{id}: the design spans {focus} of {shown:?}"
            );
        }
    }
    data
}

#[test]
fn feasible_design_page_draws_only_values_of_its_data() {
    let (_, stdout, out) = run_design("design-page-ok", true);
    assert!(stdout.contains("least_decay.svg, index.html"), "{stdout}");
    assert!(out.join("plotly-cartesian.min.js").exists());
    // the loop-sensitivity zones in the summary, one line per speed
    assert!(
        stdout.contains("loop sensitivity at the plant input (ISO 14839-3"),
        "{stdout}"
    );
    assert!(
        stdout.contains("at 0 rad/s (") && stdout.contains(": zone A, worst channel "),
        "{stdout}"
    );
    let data = check_page_values(&out);
    // passive rotating dampers (near -270 1/s) and no damper are far off a design near +9 1/s
    let plots = data["plots"].as_array().unwrap();
    let moved = plots.iter().find(|p| p["id"] == "decay-moved").unwrap();
    let far: Vec<&str> = moved["far_off"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["series"].as_str().unwrap())
        .collect();
    assert!(far.contains(&"passive_rotating"), "{far:?}");
    assert!(plots.iter().any(|p| p["id"] == "decay-moved-every"));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(!html.contains("NOT A DESIGN"));
    assert!(
        html.contains("id=\"far-off\""),
        "no note of the far-off series"
    );
    for part in [
        "Designed values",
        "Constraints",
        "holds",
        "zone A (below 3)",
    ] {
        assert!(html.contains(part), "the page lacks {part:?}");
    }
}

#[test]
fn infeasible_design_page_says_not_a_design_and_draws_only_values_of_its_data() {
    let (_, _, out) = run_design("design-page-infeasible", false);
    check_page_values(&out);
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("NOT A DESIGN"), "no banner");
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("design.json")).unwrap()).unwrap();
    let violations = json["design"]["best"]["violations"].as_array().unwrap();
    assert!(!violations.is_empty());
    for v in violations {
        let key = v["constraint"].as_str().unwrap();
        assert!(
            html.contains(&format!("<td class=\"l\">{key}</td>")),
            "the banner's table lacks {key}"
        );
    }
    assert!(html.contains("FAILS"));
}

/// The texts of an SVG document.
fn svg_texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("the SVG parses");
    doc.descendants()
        .filter(|n| n.is_text())
        .filter_map(|n| n.text())
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .collect()
}

#[test]
fn least_decay_svg_has_its_labels_and_names_the_far_off_series() {
    let (_, _, out) = run_design("design-svg", true);
    let texts = svg_texts(&std::fs::read_to_string(out.join("least_decay.svg")).unwrap());
    for part in [
        "spin speed [rad/s]",
        "least decay rate [1/s]",
        "design",
        "base",
        "passive non rotating",
        "passive rotating",
        "no damper",
    ] {
        assert!(texts.iter().any(|t| t == part), "no {part:?} in {texts:?}");
    }
    assert!(texts.iter().any(|t| t.ends_with("every alternative")));
    // the far-off series' note in the design's panel: its real range, and where it is drawn
    let r = range(&decay_columns(&out)["passive_rotating_moved_1_s"]);
    let note = format!(
        "passive rotating: off this axis, {} to {} 1/s, in (c)",
        freerotor::output::style::sig(r[0], 4),
        freerotor::output::style::sig(r[1], 4)
    );
    assert!(texts.contains(&note), "no {note:?} in {texts:?}");
}

#[test]
fn far_off_series_are_those_that_would_squash_the_design() {
    use freerotor::output::design::{far_off, FarOff};
    let design = [9.0, 13.5];
    let near = [0.8, 25.7];
    let far = [-270.0, 13.5];
    let gap = [f64::NAN, f64::INFINITY];
    let f = far_off(&design, &[&design, &near, &far, &gap]);
    assert_eq!(
        f,
        vec![FarOff {
            index: 2,
            range: [-270.0, 13.5]
        }]
    );
    // no finite value to focus on: nothing is far off
    assert!(far_off(&gap, &[&far]).is_empty());
}

#[test]
fn svg_curves_have_gaps_where_a_value_is_missing() {
    use freerotor::output::plot::{svg_text, Panel, Series};
    let panel = |y: Vec<f64>| Panel {
        title: "gaps".into(),
        x_label: "x".into(),
        y_label: "y".into(),
        series: vec![Series {
            label: "s".into(),
            x: (0..y.len()).map(|i| i as f64).collect(),
            y,
            dashed: false,
        }],
    };
    let polylines = |y: Vec<f64>| {
        let svg = svg_text("t", &[panel(y)], 1).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let n = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline"))
            .filter(|n| n.attribute("stroke") == Some("#1F77B4"))
            .count();
        let dots = doc
            .descendants()
            .filter(|n| n.has_tag_name("circle"))
            .count();
        (n, dots)
    };
    let (whole, _) = polylines(vec![1.0, 2.0, 3.0, 4.0, 5.0]);
    // one missing value in the middle: two pieces (and the legend's sample alike)
    let (split, _) = polylines(vec![1.0, 2.0, f64::NAN, 4.0, 5.0]);
    assert_eq!(split, whole + 1);
    // a lone value between gaps is a dot, not a line to its neighbours
    let (_, dots) = polylines(vec![1.0, 2.0, f64::INFINITY, 4.0, f64::NAN, 6.0, 7.0]);
    assert!(dots >= 1);
}

#[test]
fn design_pages_render_offline_in_chromium() {
    let Some(exe) = chromium_or_skip("design_report") else {
        return;
    };
    let dir = fresh_temp_dir("design-browser");
    let shots = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/report-screenshots");
    std::fs::create_dir_all(&shots).unwrap();
    let mut browser = Browser::start(&exe, &dir.join("profile"));
    for (name, feasible) in [("design-feasible", true), ("design-infeasible", false)] {
        let (_, _, out) = run_design(&format!("browser-{name}"), feasible);
        let (target, s) = browser.open(&out.join("index.html"));
        let plots = browser.assert_plots_rendered(&s, name);
        for id in ["decay-moved", "decay-all", "loop-sensitivity"] {
            assert!(
                plots.iter().any(|p| p == id),
                "{name}: no {id} in {plots:?}"
            );
        }
        let banner = browser.eval(&s, "!!document.getElementById('not-a-design')");
        assert_eq!(banner, Value::Bool(!feasible), "{name}");
        browser.screenshot(&s, &shots.join(format!("{name}.png")));
        let errors = browser.errors(&s);
        assert!(errors.is_empty(), "{name}: console errors: {errors:#?}");
        browser.close(&target);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

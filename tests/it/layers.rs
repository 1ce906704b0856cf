//! The library's layers: no module imports from a layer above its own (ARCHITECTURE.md).
//!
//! Every `crate::…` and `super::…` path in the code of `src/` (comments aside) is resolved to
//! the module it names, and the layer of that module is compared with the layer of the file. A
//! module of `src/` that belongs to no layer fails the check too, so a new folder gets its place
//! in the table below (and in ARCHITECTURE.md) when it is created. Within a layer the imports
//! go one way too: no module imports, directly or through others, from a module that imports
//! from it.

use std::path::Path;

/// Layers from the bottom: a module may import from its own layer and those below.
const LAYERS: &[(&str, u32)] = &[
    ("model", 0),
    ("reference::equations", 0),
    // the errors of reading input files: nothing of the crate, wrapped by the study layer's
    ("config::error", 0),
    ("numerics", 1),
    ("analysis", 2),
    ("reference", 3),
    ("control", 4),
    ("study", 5),
    ("config", 6),
    ("output", 7),
    ("reproduce", 8),
    ("ros", 9),
    // the crate's one error type and the prelude: re-exports from every layer
    ("error", 10),
    ("prelude", 10),
];

/// The layer of a module path (longest matching prefix), if it has one.
fn layer(module: &str) -> Option<(&'static str, u32)> {
    LAYERS
        .iter()
        .filter(|(name, _)| module == *name || module.starts_with(&format!("{name}::")))
        .max_by_key(|(name, _)| name.len())
        .copied()
}

/// Module path of a file under `src/` (`src/control/damper.rs` → `control::damper`).
fn module_of(rel: &str) -> String {
    rel.trim_end_matches(".rs")
        .trim_end_matches("/mod")
        .replace('/', "::")
}

/// Paths a line of code names, resolved against the file's module: `crate::a::b` → `a::b`,
/// `super::x` in `control::damper` → `control::x`; `crate::{a, b}` gives both.
fn named_paths(module: &str, line: &str) -> Vec<String> {
    let code = line.split("//").next().unwrap_or("");
    let mut out = Vec::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
            .collect::<String>()
            .trim_end_matches(':')
            .to_string()
    };
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let tail = &rest[i + "crate::".len()..];
        if let Some(group) = tail.strip_prefix('{') {
            let inner = group.split('}').next().unwrap_or("");
            out.extend(
                inner
                    .split(',')
                    .map(|p| ident(p.trim()))
                    .filter(|p| !p.is_empty()),
            );
        } else {
            out.push(ident(tail));
        }
        rest = tail;
    }
    let mut rest = code;
    while let Some(i) = rest.find("super::") {
        // `super::super::x` climbs twice
        let mut tail = &rest[i..];
        let mut base: Vec<&str> = module.split("::").collect();
        while let Some(t) = tail.strip_prefix("super::") {
            base.pop();
            tail = t;
        }
        let name = ident(tail);
        if !name.is_empty() {
            let mut p = base.join("::");
            if !p.is_empty() {
                p.push_str("::");
            }
            p.push_str(&name);
            out.push(p);
        }
        rest = tail;
    }
    out
}

/// Every upward import of the given files (module path, text), as `file:line: a -> b` messages;
/// modules outside every layer are reported too.
fn upward_imports(files: &[(String, String)]) -> Vec<String> {
    let mut bad = Vec::new();
    for (module, text) in files {
        let Some((own_name, own)) = layer(module) else {
            bad.push(format!("{module}: belongs to no layer"));
            continue;
        };
        for (n, line) in text.lines().enumerate() {
            for path in named_paths(module, line) {
                if let Some((name, rank)) = layer(&path) {
                    if rank > own {
                        bad.push(format!(
                            "{module}:{}: {own_name} imports {path} from the layer above ({name})",
                            n + 1
                        ));
                    }
                }
            }
        }
    }
    bad
}

/// The modules of `files` that each file's code names (a path resolved to the longest module
/// of `files` it starts with), the file's own module aside.
fn import_graph(files: &[(String, String)]) -> Vec<Vec<usize>> {
    let resolve = |path: &str| {
        files
            .iter()
            .enumerate()
            .filter(|(_, (m, _))| path == m || path.starts_with(&format!("{m}::")))
            .max_by_key(|(_, (m, _))| m.len())
            .map(|(i, _)| i)
    };
    files
        .iter()
        .enumerate()
        .map(|(i, (module, text))| {
            let mut to: Vec<usize> = text
                .lines()
                .flat_map(|line| named_paths(module, line))
                .filter_map(|p| resolve(&p))
                .filter(|&j| j != i)
                .collect();
            to.sort_unstable();
            to.dedup();
            to
        })
        .collect()
}

/// The groups of modules of `files` that import from each other, directly or through others
/// (each group's modules sorted, the groups in order of their first module).
fn import_cycles(files: &[(String, String)]) -> Vec<Vec<String>> {
    let graph = import_graph(files);
    // the modules each module reaches through its imports
    let reach: Vec<Vec<bool>> = (0..files.len())
        .map(|start| {
            let mut seen = vec![false; files.len()];
            let mut stack = graph[start].clone();
            while let Some(i) = stack.pop() {
                if !seen[i] {
                    seen[i] = true;
                    stack.extend(&graph[i]);
                }
            }
            seen
        })
        .collect();
    let mut groups: Vec<Vec<String>> = (0..files.len())
        .filter(|&i| reach[i][i])
        .map(|i| {
            let mut g: Vec<String> = (0..files.len())
                .filter(|&j| reach[i][j] && reach[j][i])
                .map(|j| files[j].0.clone())
                .collect();
            g.sort();
            g
        })
        .collect();
    groups.sort();
    groups.dedup();
    groups
}

fn library_files() -> Vec<(String, String)> {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<(String, String)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, root, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p
                    .strip_prefix(root)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                // the binaries sit on top of every layer; lib.rs only declares the modules
                if rel.starts_with("cli/") || rel.starts_with("bin/") || rel == "lib.rs" {
                    continue;
                }
                out.push((module_of(&rel), std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut out = Vec::new();
    walk(&root, &root, &mut out);
    out
}

#[test]
fn no_module_imports_from_a_layer_above() {
    let files = library_files();
    assert!(
        files.len() > 30,
        "found only {} files under src/",
        files.len()
    );
    let bad = upward_imports(&files);
    assert!(bad.is_empty(), "upward imports:\n{}", bad.join("\n"));
}

#[test]
fn layer_check_finds_an_upward_import() {
    let files =
        vec![
        (
            "model::body".to_string(),
            "use crate::scalar::Scalar;\nuse crate::config::Config; // the model reads files\n"
                .to_string(),
        ),
        (
            "control::damper".to_string(),
            "use super::sensor::Measurement;\nfn f() { crate::output::files::write_atomic(); }\n"
                .to_string(),
        ),
        (
            "analysis::linear".to_string(),
            "use crate::{model::system::System, study::Study};\n".to_string(),
        ),
        ("study::points".to_string(), "use super::super::ros::x;\n".to_string()),
        ("plugins::x".to_string(), String::new()),
    ];
    let bad = upward_imports(&files);
    assert_eq!(bad.len(), 5, "{bad:#?}");
    assert!(
        bad[0].starts_with("model::body:2: model imports config"),
        "{}",
        bad[0]
    );
    assert!(
        bad[1].starts_with("control::damper:2: control imports output::files"),
        "{}",
        bad[1]
    );
    assert!(bad[2].contains("imports study"), "{}", bad[2]);
    assert!(bad[3].contains("imports ros::x"), "{}", bad[3]);
    assert!(bad[4].contains("belongs to no layer"), "{}", bad[4]);
    // comments and same-layer or downward imports are fine
    let ok = vec![(
        "study".to_string(),
        "// see crate::output::study\nuse crate::control::ControlSpec;\nuse super::model::x;\n"
            .to_string(),
    )];
    assert!(upward_imports(&ok).is_empty());
}

#[test]
fn no_module_imports_from_a_module_that_imports_from_it() {
    let cycles = import_cycles(&library_files());
    assert!(
        cycles.is_empty(),
        "modules that import from each other:\n{}",
        cycles
            .iter()
            .map(|g| g.join(" <-> "))
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn cycle_check_finds_cycles() {
    let file = |m: &str, text: &str| (m.to_string(), text.to_string());
    let files = vec![
        file("numerics::a", "use crate::numerics::b::Step;\n"),
        file("numerics::b", "use super::a::Error;\n"),
        file(
            "numerics::c",
            "use crate::numerics::a::Error; // and not back\n",
        ),
        file("output::p", "use super::q::x;\n"),
        file("output::q", "fn f() { crate::output::r::g(); }\n"),
        file("output::r", "use crate::{numerics::c, output::p::View};\n"),
        file(
            "output::s",
            "// see crate::output::t\nuse super::p::View;\n",
        ),
        file("output::t", "use super::s::x;\n"),
    ];
    assert_eq!(
        import_cycles(&files),
        vec![
            vec!["numerics::a".to_string(), "numerics::b".to_string()],
            vec![
                "output::p".to_string(),
                "output::q".to_string(),
                "output::r".to_string()
            ],
        ]
    );
    // one-way imports, comments and a module's own items are no cycle
    let ok = vec![
        file(
            "analysis::solver",
            "use super::modes::Mode;\nuse crate::analysis::solver::x;\n",
        ),
        file("analysis::modes", "// built by crate::analysis::solver\n"),
    ];
    assert!(import_cycles(&ok).is_empty());
}

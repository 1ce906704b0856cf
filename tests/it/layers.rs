//! The library's layers: no module imports from a layer above its own (ARCHITECTURE.md).
//!
//! Every `crate::…` and `super::…` path in the code of `src/` (comments aside) is resolved to
//! the module it names, and the layer of that module is compared with the layer of the file. A
//! module of `src/` that belongs to no layer fails the check too, so a new folder gets its place
//! in the table below (and in ARCHITECTURE.md) when it is created.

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

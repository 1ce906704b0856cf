//! Output files: atomic writes, CSV time histories, comparison rows.

use crate::numerics::integrate::Trajectory;
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(d) = dir {
        std::fs::create_dir_all(d)?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

/// CSV text of a trajectory: first column `t`, then `names` (one per state component), then
/// any `extra` columns (name, values per sample).
pub fn trajectory_csv(traj: &Trajectory, names: &[String], extra: &[(String, Vec<f64>)]) -> String {
    let mut s = String::with_capacity(traj.t.len() * (names.len() + 1) * 16);
    s.push('t');
    for n in names.iter().chain(extra.iter().map(|(n, _)| n)) {
        s.push(',');
        s.push_str(n);
    }
    s.push('\n');
    for (i, (t, y)) in traj.t.iter().zip(&traj.y).enumerate() {
        s.push_str(&format!("{t:.9e}"));
        for v in y.iter().take(names.len()) {
            s.push_str(&format!(",{v:.12e}"));
        }
        for (_, col) in extra {
            s.push_str(&format!(",{:.12e}", col[i]));
        }
        s.push('\n');
    }
    s
}

/// One row of a side-by-side comparison with the paper (JSON shape of `reproduce`).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Row {
    /// Table or figure, e.g. `table1`.
    pub table: String,
    /// Case label.
    pub case: String,
    /// Quantity with unit.
    pub quantity: String,
    /// Model.
    pub model: String,
    /// The paper's printed value (None where the paper prints none).
    pub paper: Option<f64>,
    /// freerotor's value.
    pub value: f64,
    /// `(value − paper) / |paper|`, when defined.
    pub rel_diff: Option<f64>,
}

impl Row {
    /// A row; `rel_diff` computed from `paper` and `value`.
    pub fn new(
        table: &str,
        case: &str,
        quantity: &str,
        model: &str,
        paper: Option<f64>,
        value: f64,
    ) -> Self {
        let rel_diff = paper.filter(|p| *p != 0.0).map(|p| (value - p) / p.abs());
        Self {
            table: table.into(),
            case: case.into(),
            quantity: quantity.into(),
            model: model.into(),
            paper,
            value,
            rel_diff,
        }
    }
}

/// Rows as CSV.
pub fn rows_csv(rows: &[Row]) -> String {
    let mut s = String::from("table,case,quantity,model,paper,value,rel_diff\n");
    for r in rows {
        let f = |v: Option<f64>| v.map(|x| format!("{x:.6e}")).unwrap_or_default();
        s.push_str(&format!(
            "{},{},{},{},{},{:.6e},{}\n",
            r.table,
            r.case,
            r.quantity,
            r.model,
            f(r.paper),
            r.value,
            f(r.rel_diff)
        ));
    }
    s
}

/// Rows as an aligned text table.
pub fn rows_text(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<8} {:<22} {:<22} {:<10} {:>13} {:>13} {:>9}\n",
        "table", "case", "quantity", "model", "paper", "freerotor", "rel.diff"
    );
    for r in rows {
        let p = r
            .paper
            .map(|x| format!("{x:.4e}"))
            .unwrap_or_else(|| "-".into());
        let d = r
            .rel_diff
            .map(|x| format!("{:+.2}%", 100.0 * x))
            .unwrap_or_else(|| "-".into());
        s.push_str(&format!(
            "{:<8} {:<22} {:<22} {:<10} {:>13} {:>13.4e} {:>9}\n",
            r.table, r.case, r.quantity, r.model, p, r.value, d
        ));
    }
    s
}

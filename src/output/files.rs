//! Output files: atomic writes, CSV (through the `csv` crate) of time histories and comparison
//! rows.

use super::OutputError;
use crate::numerics::integrate::Trajectory;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder (created, never
/// reused), written and synced, renamed over `path`, then the folder synced so that the rename
/// itself is durable. A reader sees the old file or the whole new one, never a part. On every
/// failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static SEQ: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(d) = dir {
        std::fs::create_dir_all(d)?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    let tmp = path.with_file_name(format!(
        ".{name}.tmp{}.{}",
        std::process::id(),
        SEQ.fetch_add(1, Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        // the temporary file may not exist (creation failed); nothing else to do about it
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    sync_dir(dir.unwrap_or(Path::new(".")))
}

/// Syncs a folder's entries (the rename of [`write_atomic`]) to disk.
#[cfg(unix)]
fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Folders cannot be opened as files here; the rename is as durable as the platform makes it.
#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> std::io::Result<()> {
    Ok(())
}

/// CSV text built through the `csv` crate: fields quoted where they need it (a comma, a quote,
/// a line break), records ended by `\n`, every record as long as the header.
pub struct CsvText {
    w: csv::Writer<Vec<u8>>,
    buf: String,
}

impl CsvText {
    /// An empty text with room for about `capacity` bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            w: csv::WriterBuilder::new().from_writer(Vec::with_capacity(capacity)),
            buf: String::new(),
        }
    }

    /// Appends one field to the current record.
    pub fn field(&mut self, s: &str) -> Result<(), OutputError> {
        Ok(self.w.write_field(s)?)
    }

    /// Appends one formatted field (`format_args!("{v:.6e}")`) without allocating.
    pub fn fmt(&mut self, args: std::fmt::Arguments) -> Result<(), OutputError> {
        self.buf.clear();
        // formatting into a String cannot fail
        let _ = self.buf.write_fmt(args);
        Ok(self.w.write_field(&self.buf)?)
    }

    /// Appends a number in its shortest form that reads back to the same `f64` (`ryu`: exact
    /// and several times faster than formatting to a fixed number of digits); `inf`, `-inf` and
    /// `NaN` as Rust writes them.
    pub fn num(&mut self, x: f64) -> Result<(), OutputError> {
        if x.is_finite() {
            let mut b = ryu::Buffer::new();
            Ok(self.w.write_field(b.format_finite(x))?)
        } else {
            self.fmt(format_args!("{x}"))
        }
    }

    /// Ends the current record.
    pub fn end(&mut self) -> Result<(), OutputError> {
        Ok(self.w.write_record(None::<&[u8]>)?)
    }

    /// Appends a whole record.
    pub fn record<I, T>(&mut self, fields: I) -> Result<(), OutputError>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        Ok(self.w.write_record(fields)?)
    }

    /// The text.
    pub fn finish(self) -> Result<String, OutputError> {
        let bytes = self
            .w
            .into_inner()
            .map_err(|e| OutputError::Csv(e.into_error().into()))?;
        // every field came from a &str
        String::from_utf8(bytes).map_err(|e| OutputError::Csv(std::io::Error::other(e).into()))
    }
}

/// CSV text of a trajectory: first column `t`, then `names` (one per state component), then
/// any `extra` columns (name, values per sample; NaN written as an empty field: missing). The
/// numbers are written exactly (shortest round-trip form, [`CsvText::num`]).
pub fn trajectory_csv(
    traj: &Trajectory,
    names: &[String],
    extra: &[(String, Vec<f64>)],
) -> Result<String, OutputError> {
    let mut c = CsvText::with_capacity(traj.t.len() * (names.len() + extra.len() + 1) * 20);
    c.field("t")?;
    for n in names.iter().chain(extra.iter().map(|(n, _)| n)) {
        c.field(n)?;
    }
    c.end()?;
    for (i, (t, y)) in traj.t.iter().zip(&traj.y).enumerate() {
        c.fmt(format_args!("{t:.9e}"))?;
        for v in y.iter().take(names.len()) {
            c.num(*v)?;
        }
        for (_, col) in extra {
            // NaN marks a value missing at this sample (a controller that did not sample):
            // an empty field, which CSV readers (pandas among them) take as missing
            match col[i] {
                x if x.is_nan() => c.field("")?,
                x => c.num(x)?,
            }
        }
        c.end()?;
    }
    c.finish()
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

/// Rows as CSV (columns `table,case,quantity,model,paper,value,rel_diff`; a missing paper
/// value or difference is an empty field).
pub fn rows_csv(rows: &[Row]) -> Result<String, OutputError> {
    let mut c = CsvText::with_capacity(64 * (rows.len() + 1));
    c.record([
        "table", "case", "quantity", "model", "paper", "value", "rel_diff",
    ])?;
    for r in rows {
        c.field(&r.table)?;
        c.field(&r.case)?;
        c.field(&r.quantity)?;
        c.field(&r.model)?;
        match r.paper {
            Some(x) => c.fmt(format_args!("{x:.6e}"))?,
            None => c.field("")?,
        }
        c.fmt(format_args!("{:.6e}", r.value))?;
        match r.rel_diff {
            Some(x) => c.fmt(format_args!("{x:.6e}"))?,
            None => c.field("")?,
        }
        c.end()?;
    }
    c.finish()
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

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("freerotor_files_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .filter(|n| n.contains(".tmp"))
            .collect()
    }

    #[test]
    fn atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let d = scratch("ok");
        let p = d.join("a.txt");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert!(leftovers(&d).is_empty());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file() {
        let d = scratch("fail");
        // the target is a folder that is not empty: the temporary file is written and synced,
        // then the rename over the folder fails
        let target = d.join("taken");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        let e = write_atomic(&target, b"data");
        assert!(
            e.is_err(),
            "renaming a file over a non-empty folder must fail"
        );
        assert!(target.join("inside").is_dir());
        assert_eq!(leftovers(&d), Vec::<String>::new());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn csv_fields_with_commas_and_quotes_are_quoted() {
        let rows = [Row::new(
            "t",
            "case \"a\"",
            "orbit radius, m",
            "linear",
            None,
            1.5,
        )];
        let s = rows_csv(&rows).unwrap();
        assert_eq!(
            s,
            "table,case,quantity,model,paper,value,rel_diff\n\
             t,\"case \"\"a\"\"\",\"orbit radius, m\",linear,,1.500000e0,\n"
        );
    }
}

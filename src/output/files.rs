//! Output files: atomic writes, CSV (through the `csv` crate) of time histories and comparison
//! rows.

use super::OutputError;
use crate::numerics::integrate::Trajectory;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder (created, never
/// reused), written and synced, renamed over `path`, then the folder synced so that the rename
/// itself is durable. A reader sees the old file or the whole new one, never a part. On every
/// failure the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()?;
    sync_dir(parent_or_here(path))
}

/// The folder of `path` (`.` for a bare file name).
fn parent_or_here(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A file written atomically as it is produced: through a buffer into a temporary file in the
/// target's folder (created, never reused), then synced and renamed over the target by
/// [`AtomicFile::commit`]. Until then readers see the old file (or none); a file dropped
/// without being committed (a failure on the way) removes its temporary file. The rename is
/// made durable by syncing the folder ([`write_atomic`] does at once, [`AtomicBatch`] once per
/// folder for all its files).
pub struct AtomicFile {
    /// The open temporary file; `None` once handed to an [`AtomicBatch`] to sync.
    w: Option<std::io::BufWriter<std::fs::File>>,
    tmp: PathBuf,
    path: PathBuf,
    renamed: bool,
}

impl AtomicFile {
    /// Starts writing `path` (its folder created if needed).
    pub fn create(path: &Path) -> std::io::Result<Self> {
        static SEQ: AtomicU64 = AtomicU64::new(0);
        std::fs::create_dir_all(parent_or_here(path))?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "out".into());
        let tmp = path.with_file_name(format!(
            ".{name}.tmp{}.{}",
            std::process::id(),
            SEQ.fetch_add(1, Ordering::Relaxed)
        ));
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        Ok(Self {
            w: Some(std::io::BufWriter::with_capacity(1 << 16, f)),
            tmp,
            path: path.into(),
            renamed: false,
        })
    }

    /// The open temporary file (an error once it is handed to a batch).
    fn open(&mut self) -> std::io::Result<&mut std::io::BufWriter<std::fs::File>> {
        self.w
            .as_mut()
            .ok_or_else(|| std::io::Error::other("the file is written already"))
    }

    /// Writes out the buffer and hands over the file (to be synced).
    fn written(&mut self) -> std::io::Result<std::fs::File> {
        let w = self
            .w
            .take()
            .ok_or_else(|| std::io::Error::other("the file is written already"))?;
        w.into_inner().map_err(std::io::IntoInnerError::into_error)
    }

    /// Syncs the file's data and renames it over the target; the folder is not synced (a
    /// crash may lose the rename, never leave a part of the file).
    pub fn commit(mut self) -> std::io::Result<()> {
        self.written()?.sync_all()?;
        self.rename()
    }

    /// [`AtomicFile::commit`] on a thread of its own (the caller goes on while the disk syncs;
    /// inline when no thread can be started).
    pub(crate) fn commit_in_background(self) -> Syncing {
        background(move || self.commit())
    }

    fn rename(&mut self) -> std::io::Result<()> {
        std::fs::rename(&self.tmp, &self.path)?;
        self.renamed = true;
        Ok(())
    }
}

impl std::io::Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.open()?.write(buf)
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.open()?.write_all(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.open()?.flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.renamed {
            // the temporary file of a write that did not finish; nothing else to do about it
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// A sync (or commit) under way on a thread of its own, or its result when it ran inline.
#[derive(Debug)]
pub(crate) enum Syncing {
    Running(std::thread::JoinHandle<std::io::Result<()>>),
    Done(std::io::Result<()>),
}

impl Syncing {
    /// Waits for the sync; its result.
    pub(crate) fn wait(self) -> std::io::Result<()> {
        match self {
            Syncing::Running(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            Syncing::Done(r) => r,
        }
    }
}

/// `f` on a thread of its own, or inline when no thread can be started.
fn background(f: impl FnOnce() -> std::io::Result<()> + Send + 'static) -> Syncing {
    let f = std::sync::Arc::new(std::sync::Mutex::new(Some(f)));
    let g = std::sync::Arc::clone(&f);
    let run = move || match g.lock().ok().and_then(|mut f| f.take()) {
        Some(f) => f(),
        None => Ok(()),
    };
    match std::thread::Builder::new().name("sync".into()).spawn(run) {
        Ok(h) => Syncing::Running(h),
        Err(_) => Syncing::Done(match f.lock().ok().and_then(|mut f| f.take()) {
            Some(f) => f(),
            None => Ok(()),
        }),
    }
}

/// Syncs started at once beyond which [`AtomicBatch::add`] first waits for those under way.
const MAX_SYNCS: usize = 32;

/// Files written atomically together, with one sync per folder: each file's sync starts on a
/// thread of its own as soon as the file is added (the next file is produced meanwhile, and the
/// disk's cache flushes of syncs under way together are merged, where one after the other each
/// waits for its own); [`AtomicBatch::commit`] waits for them, renames each file over its
/// target and syncs each folder once, instead of a file and a folder sync per file one after
/// the other. Dropped without being committed, the batch removes its temporary files.
#[derive(Default)]
pub struct AtomicBatch {
    files: Vec<AtomicFile>,
    syncing: Vec<(PathBuf, Syncing)>,
    failed: Option<(PathBuf, std::io::Error)>,
    dirs: Vec<PathBuf>,
}

impl AtomicBatch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a file written with [`AtomicFile::create`] and the `Write` calls; its sync starts.
    pub fn add(&mut self, mut f: AtomicFile) -> std::io::Result<()> {
        let file = f.written()?;
        if self.syncing.len() >= MAX_SYNCS {
            self.wait();
        }
        self.syncing
            .push((f.path.clone(), background(move || file.sync_all())));
        self.files.push(f);
        Ok(())
    }

    /// Adds `path` with the contents `bytes`.
    pub fn write(&mut self, path: &Path, bytes: &[u8]) -> std::io::Result<()> {
        let mut f = AtomicFile::create(path)?;
        f.write_all(bytes)?;
        self.add(f)
    }

    /// Adds `path` with the text `produce` returns, produced on a thread of its own while
    /// `beside` adds other files (on two cores a figure is drawn while a table is written).
    pub fn write_beside<E: From<OutputError>>(
        &mut self,
        path: &Path,
        produce: impl FnOnce() -> std::io::Result<String> + Send,
        beside: impl FnOnce(&mut Self) -> Result<(), E>,
    ) -> Result<(), E> {
        let io = |e| OutputError::Io {
            path: path.display().to_string(),
            source: e,
        };
        let text = std::thread::scope(|s| {
            let text = s.spawn(produce);
            beside(self)?;
            Ok::<_, E>(text.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
        })?;
        let text = text.map_err(io)?;
        Ok(self.write(path, text.as_bytes()).map_err(io)?)
    }

    /// Also syncs the folder `dir` at [`AtomicBatch::commit`] (for files renamed into it
    /// before, [`AtomicFile::commit`]).
    pub fn sync_folder(&mut self, dir: &Path) {
        if !self.dirs.iter().any(|d| d == dir) {
            self.dirs.push(dir.into());
        }
    }

    /// Waits for the syncs under way, keeping the first failure.
    fn wait(&mut self) {
        for (p, s) in self.syncing.drain(..) {
            if let Err(e) = s.wait() {
                self.failed.get_or_insert((p, e));
            }
        }
    }

    /// Waits for every file's sync, renames each over its target, then syncs each folder once
    /// (the folders at the same time); on failure, the error with the path of the file (or
    /// folder) it concerns.
    pub fn commit(mut self) -> Result<(), (PathBuf, std::io::Error)> {
        self.wait();
        if let Some(e) = self.failed.take() {
            return Err(e);
        }
        let mut dirs = std::mem::take(&mut self.dirs);
        for f in &mut self.files {
            f.rename().map_err(|e| (f.path.clone(), e))?;
            let d = parent_or_here(&f.path).to_path_buf();
            if !dirs.contains(&d) {
                dirs.push(d);
            }
        }
        sync_folders(&dirs)
    }
}

/// Syncs the folders `dirs` (their entries: renames made into them) at the same time; the
/// first failure, if any.
pub(crate) fn sync_dirs(dirs: &[PathBuf]) -> std::io::Result<()> {
    sync_folders(dirs).map_err(|(_, e)| e)
}

/// [`sync_dirs`], a failure with the folder's path.
fn sync_folders(dirs: &[PathBuf]) -> Result<(), (PathBuf, std::io::Error)> {
    let syncs: Vec<_> = dirs
        .iter()
        .map(|d| {
            let d = d.clone();
            (d.clone(), background(move || sync_dir(&d)))
        })
        .collect();
    for (d, s) in syncs {
        s.wait().map_err(|e| (d, e))?;
    }
    Ok(())
}

/// Syncs a folder's entries (the renames of [`AtomicFile::commit`]) to disk.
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
/// a line break), records ended by `\n`, every record as long as the header. Built in memory
/// ([`CsvText::with_capacity`], [`CsvText::finish`]) or written as it is produced into any
/// writer ([`CsvText::to_writer`], e.g. an [`AtomicFile`]).
pub struct CsvText<W: std::io::Write = Vec<u8>> {
    w: csv::Writer<W>,
    buf: String,
}

impl CsvText {
    /// An empty text with room for about `capacity` bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        Self::to_writer(Vec::with_capacity(capacity))
    }

    /// The text.
    pub fn finish(self) -> Result<String, OutputError> {
        let bytes = self.into_inner()?;
        // every field came from a &str
        String::from_utf8(bytes).map_err(|e| OutputError::Csv(std::io::Error::other(e).into()))
    }
}

impl<W: std::io::Write> CsvText<W> {
    /// CSV written into `w` as it is produced (the `csv` crate's buffer in between).
    pub fn to_writer(w: W) -> Self {
        Self {
            w: csv::WriterBuilder::new().from_writer(w),
            buf: String::new(),
        }
    }

    /// Writes out what is buffered and returns the writer.
    pub fn into_inner(self) -> Result<W, OutputError> {
        self.w
            .into_inner()
            .map_err(|e| OutputError::Csv(e.into_error().into()))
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
}

/// CSV text of a trajectory: first column `t`, then `names` (one per state component), then
/// any `extra` columns (name, values per sample; NaN written as an empty field: missing). The
/// numbers are written exactly (shortest round-trip form, [`CsvText::num`]).
pub fn trajectory_csv(
    traj: &Trajectory,
    names: &[String],
    extra: &[(String, Vec<f64>)],
) -> Result<String, OutputError> {
    let w = Vec::with_capacity(traj.t.len() * (names.len() + extra.len() + 1) * 20);
    let bytes = trajectory_rows(w, traj, names, extra)?;
    // every field came from a &str
    String::from_utf8(bytes).map_err(|e| OutputError::Csv(std::io::Error::other(e).into()))
}

/// [`trajectory_csv`] written atomically to `path` as it is produced (no text of the whole
/// file in memory), added to `batch` (its sync started, the rename when the batch is
/// committed).
pub fn stage_trajectory_csv(
    batch: &mut AtomicBatch,
    path: &Path,
    traj: &Trajectory,
    names: &[String],
    extra: &[(String, Vec<f64>)],
) -> Result<(), OutputError> {
    let io = |e| OutputError::Io {
        path: path.display().to_string(),
        source: e,
    };
    let f = trajectory_rows(AtomicFile::create(path).map_err(io)?, traj, names, extra)?;
    batch.add(f).map_err(io)
}

/// The header and rows of [`trajectory_csv`] written into `w`: the header through the `csv`
/// crate (names are quoted where they need it), the rows directly (numbers never need it).
fn trajectory_rows<W: std::io::Write>(
    w: W,
    traj: &Trajectory,
    names: &[String],
    extra: &[(String, Vec<f64>)],
) -> Result<W, OutputError> {
    let mut c = CsvText::to_writer(w);
    c.field("t")?;
    for n in names.iter().chain(extra.iter().map(|(n, _)| n)) {
        c.field(n)?;
    }
    c.end()?;
    let mut w = c.into_inner()?;
    let mut line: Vec<u8> = Vec::with_capacity(32 * (names.len() + extra.len() + 1));
    let mut rb = ryu::Buffer::new();
    let mut num = |line: &mut Vec<u8>, x: f64| {
        line.push(b',');
        if x.is_finite() {
            line.extend_from_slice(rb.format_finite(x).as_bytes());
        } else {
            // `inf`, `-inf` and `NaN` as Rust writes them
            let _ = std::io::Write::write_fmt(line, format_args!("{x}"));
        }
    };
    for (i, (t, y)) in traj.t.iter().zip(&traj.y).enumerate() {
        line.clear();
        line.extend_from_slice(super::number::exp(*t, 9).as_str().as_bytes());
        for v in y.iter().take(names.len()) {
            num(&mut line, *v);
        }
        for (_, col) in extra {
            // NaN marks a value missing at this sample (a controller that did not sample):
            // an empty field, which CSV readers (pandas among them) take as missing
            match col[i] {
                x if x.is_nan() => line.push(b','),
                x => num(&mut line, x),
            }
        }
        line.push(b'\n');
        w.write_all(&line).map_err(|e| OutputError::Csv(e.into()))?;
    }
    Ok(w)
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

//! A study's files: the output folder of point files (`study.json` and `points/p#####.json`,
//! each written atomically as its point finishes, so a study started again resumes), the joining
//! of one or several (shard) folders, and the report files `report.json`, `modes.csv` and
//! `index.html`.

use super::files::{sync_dirs, AtomicBatch, AtomicFile, Syncing};
use super::number::exp;
use crate::analysis::linear::Direction;
use crate::study::{io_error as io, Header, PointResult, PointStore, Report, Study, StudyError};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Path of the file of point `i` in the output folder `out`.
pub fn point_file(out: &Path, i: usize) -> PathBuf {
    out.join("points").join(format!("p{i:05}.json"))
}

/// A point file: the point's results with the signature of the study it belongs to and its
/// index, checked whenever the file is read (resume, collect, merge).
#[derive(serde::Serialize, serde::Deserialize)]
struct PointFile {
    signature: String,
    index: usize,
    result: PointResult,
}

/// Reads the point file `path`, checking that it belongs to the study of `signature` and is the
/// point its name says.
fn read_point(path: &Path, signature: &str) -> Result<PointResult, StudyError> {
    let bytes = std::fs::read(path).map_err(|e| io(path, e))?;
    let f: PointFile = serde_json::from_slice(&bytes).map_err(|e| {
        StudyError::Mismatch(format!(
            "{}: not a point file of this version ({e}); remove it to compute the point again",
            path.display()
        ))
    })?;
    if f.signature != signature {
        return Err(StudyError::Mismatch(format!(
            "{}: a point of another study (signature {} != {signature}); the folder mixes studies: remove the file or choose another --out",
            path.display(),
            f.signature
        )));
    }
    let named = path
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix('p'))
        .and_then(|n| n.strip_suffix(".json"))
        .and_then(|n| n.parse::<usize>().ok());
    if named != Some(f.index) || f.result.index != f.index {
        return Err(StudyError::Mismatch(format!(
            "{}: holds point {} (of the result {}), not the point its name says",
            path.display(),
            f.index,
            f.result.index
        )));
    }
    Ok(f.result)
}

/// The point files of the folder `out` (`points/p#####.json`), by name.
fn point_files(out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    let pd = out.join("points");
    let mut v = Vec::new();
    for ent in std::fs::read_dir(&pd).map_err(|e| io(&pd, e))? {
        let ent = ent.map_err(|e| io(&pd, e))?;
        let name = ent.file_name().to_string_lossy().to_string();
        if name.starts_with('p') && name.ends_with(".json") {
            v.push(ent.path());
        }
    }
    v.sort();
    Ok(v)
}

/// Removes the temporary files of writes that never finished (a killed or failed run) from `dir`.
fn remove_stale_temporaries(dir: &Path) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for ent in rd.flatten() {
            let name = ent.file_name().to_string_lossy().to_string();
            if name.starts_with('.') && name.contains(".tmp") {
                let _ = std::fs::remove_file(ent.path());
            }
        }
    }
}

/// This machine's name (for the lock file).
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at most that
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if r != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).to_string()
}

/// Whether process `pid` of this machine is alive.
fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks that the process exists
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// The lock of an output folder (`.lock`: the writer's pid and host), held while a process
/// writes the folder and removed when it is dropped. A second writer is refused with the
/// holder's pid and host; a lock left by a process of this machine that is gone (or that had
/// this process's pid: a container restarted in place) is taken over.
#[derive(Debug)]
pub struct FolderLock {
    path: PathBuf,
}

impl FolderLock {
    /// Takes the lock of `out` (created if needed).
    pub fn take(out: &Path) -> Result<Self, StudyError> {
        std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
        let path = out.join(".lock");
        let me = format!("{} {}\n", std::process::id(), host_name());
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(me.as_bytes()).map_err(|e| io(&path, e))?;
                    if let Ok(mut h) = held_here().lock() {
                        h.insert(path.clone());
                    }
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let held = std::fs::read_to_string(&path).unwrap_or_default();
                    let mut it = held.split_whitespace();
                    let pid: Option<i32> = it.next().and_then(|p| p.parse().ok());
                    let host = it.next().unwrap_or("?").to_string();
                    // gone, or this very pid without this process holding it: a container
                    // restarted in place (pid 1 again) left it
                    let mine = pid == Some(std::process::id() as i32)
                        && !held_here().lock().is_ok_and(|h| h.contains(&path));
                    let stale = host == host_name() && pid.is_some_and(|p| mine || !alive(p));
                    if stale {
                        let _ = std::fs::remove_file(&path);
                        continue;
                    }
                    return Err(StudyError::Mismatch(format!(
                        "{} is being written by process {} on {host} (lock file {}); wait for it to end, or remove the lock if that process is gone",
                        out.display(),
                        pid.map(|p| p.to_string()).unwrap_or_else(|| "?".into()),
                        path.display()
                    )));
                }
                Err(e) => return Err(io(&path, e)),
            }
        }
        Err(StudyError::Mismatch(format!(
            "{}: cannot take the lock {}",
            out.display(),
            path.display()
        )))
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        if let Ok(mut h) = held_here().lock() {
            h.remove(&self.path);
        }
    }
}

/// The lock files this process holds.
fn held_here() -> &'static std::sync::Mutex<std::collections::HashSet<PathBuf>> {
    static HELD: std::sync::OnceLock<std::sync::Mutex<std::collections::HashSet<PathBuf>>> =
        std::sync::OnceLock::new();
    HELD.get_or_init(Default::default)
}

/// Writes `study.json` of `header` into `out`, or checks that the one there is of the same
/// study (an error names the folder otherwise); returns the header as the file reads back and,
/// when it is written, its commit under way (the folder's entry is not synced: a crash before
/// it is loses only this file, which the next run writes again).
fn own_folder(out: &Path, header: &Header) -> Result<(Header, Option<Syncing>), StudyError> {
    let hpath = out.join("study.json");
    if hpath.exists() {
        let old: Header =
            serde_json::from_slice(&std::fs::read(&hpath).map_err(|e| io(&hpath, e))?)
                .map_err(|e| StudyError::Mismatch(format!("{}: {e}", hpath.display())))?;
        if old.signature != header.signature {
            return Err(StudyError::Mismatch(format!(
                "{} holds the results of another study (signature {} != {}); choose another --out or remove it",
                out.display(),
                old.signature,
                header.signature
            )));
        }
        Ok((old, None))
    } else {
        let text = serde_json::to_string_pretty(header)
            .map_err(|e| StudyError::Mismatch(e.to_string()))?;
        let mut f = AtomicFile::create(&hpath).map_err(|e| io(&hpath, e))?;
        f.write_all(text.as_bytes()).map_err(|e| io(&hpath, e))?;
        let back = serde_json::from_str(&text)
            .map_err(|e| StudyError::Mismatch(format!("{}: {e}", hpath.display())))?;
        Ok((back, Some(f.commit_in_background())))
    }
}

/// An output folder of point files, the [`PointStore`] of `freerotor report`: owned by one
/// study (its `study.json`), locked while this process writes it, its point files checked.
/// The folder keeps its points as their files read back (those read when it was opened and
/// those saved since), so that [`PointFolder::finish`] reports them without reading the files
/// again: the report is the one [`collect`] of the folder gives.
#[derive(Debug)]
pub struct PointFolder {
    out: PathBuf,
    header: Header,
    points: std::sync::Mutex<std::collections::BTreeMap<usize, PointResult>>,
    pending: std::sync::Mutex<Pending>,
    _lock: FolderLock,
}

/// The writes of a [`PointFolder`] not finished yet: the commits under way (`study.json`, the
/// point files: synced and renamed on threads of their own while the next points are
/// analysed) and the folders whose entries they change, not synced yet.
#[derive(Debug, Default)]
struct Pending {
    commits: Vec<(PathBuf, Syncing)>,
    dirs: Vec<PathBuf>,
    /// The first commit that failed among those waited for.
    failed: Option<StudyError>,
}

/// Commits under way beyond which a new one first waits for them (a study of many points
/// keeps a bounded number of threads).
const MAX_COMMITS: usize = 32;

impl Pending {
    fn push(&mut self, file: PathBuf, commit: Syncing) {
        if self.commits.len() >= MAX_COMMITS {
            self.wait();
        }
        let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        if !self.dirs.contains(&dir) {
            self.dirs.push(dir);
        }
        self.commits.push((file, commit));
    }

    /// Waits for the commits under way, keeping the first failure.
    fn wait(&mut self) {
        for (path, c) in self.commits.drain(..) {
            if let Err(e) = c.wait() {
                self.failed.get_or_insert(io(&path, e));
            }
        }
    }
}

impl PointFolder {
    /// Opens (creating it) the folder of `study`: takes its lock, writes `study.json` or checks
    /// that the one there is of the same study, removes temporary files of writes that never
    /// finished, and reads which points are done, checking every point file (each read once).
    pub fn open(out: &Path, study: &Study) -> Result<Self, StudyError> {
        let lock = FolderLock::take(out)?;
        std::fs::create_dir_all(out.join("points")).map_err(|e| io(out, e))?;
        // before study.json is written: its temporary file is renamed on a thread of its own
        remove_stale_temporaries(out);
        remove_stale_temporaries(&out.join("points"));
        let (header, commit) = own_folder(out, &study.header())?;
        let mut pending = Pending::default();
        if let Some(c) = commit {
            pending.push(out.join("study.json"), c);
        }
        let mut points = std::collections::BTreeMap::new();
        for p in point_files(out)? {
            let r = read_point(&p, &header.signature)?;
            points.insert(r.index, r);
        }
        Ok(Self {
            out: out.into(),
            header,
            points: std::sync::Mutex::new(points),
            pending: std::sync::Mutex::new(pending),
            _lock: lock,
        })
    }

    /// Waits for the commits under way; the folders to sync, or the first failure.
    fn settle(&self) -> Result<Vec<PathBuf>, StudyError> {
        let mut p = std::mem::take(&mut *self.pending.lock().unwrap_or_else(|e| e.into_inner()));
        p.wait();
        p.failed.map_or(Ok(p.dirs), Err)
    }

    /// Finishes the folder's writes (a shard's: no report) and releases its lock.
    pub fn close(self) -> Result<(), StudyError> {
        sync_dirs(&self.settle()?).map_err(|e| io(&self.out, e))
    }

    /// The report of the folder's points, its files written into the folder
    /// ([`write_report`], the folders of the points saved synced with them) while the folder
    /// is still locked; then the lock is released.
    pub fn finish(self) -> Result<Report, StudyError> {
        let points = std::mem::take(&mut *self.points.lock().unwrap_or_else(|e| e.into_inner()));
        let r = Report::assemble(self.header.clone(), points.into_values().collect())?;
        let mut batch = AtomicBatch::new();
        for d in self.settle()? {
            batch.sync_folder(&d);
        }
        write_report_in(batch, &r, &self.out)?;
        Ok(r)
    }
}

impl PointStore for PointFolder {
    fn is_done(&self, i: usize) -> bool {
        self.points.lock().is_ok_and(|m| m.contains_key(&i))
    }
    /// Writes the point's file atomically (synced and renamed on a thread of its own; the
    /// `points/` folder itself is synced once, with the report's files or when the folder is
    /// closed or dropped: a point whose file a crash lost is computed again) and keeps the
    /// point as the file reads back.
    fn save(&self, r: &PointResult) -> Result<(), StudyError> {
        let p = point_file(&self.out, r.index);
        let file = PointFile {
            signature: self.header.signature.clone(),
            index: r.index,
            result: r.clone(),
        };
        let text = serde_json::to_string(&file).map_err(|e| StudyError::Mismatch(e.to_string()))?;
        // a file that would not read back (a non-finite number written as null) would wedge
        // every later resume: refused here, with the reason, and not written
        let back = match serde_json::from_str::<PointFile>(&text) {
            Ok(f) => f.result,
            Err(e) => {
                return Err(StudyError::Mismatch(format!(
                    "point {} ({}): its results do not survive JSON ({e}; a non-finite value?); not written",
                    r.index, r.label
                )))
            }
        };
        let mut f = AtomicFile::create(&p).map_err(|e| io(&p, e))?;
        std::io::Write::write_all(&mut f, text.as_bytes()).map_err(|e| io(&p, e))?;
        let commit = f.commit_in_background();
        self.pending
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(p, commit);
        if let Ok(mut m) = self.points.lock() {
            m.insert(back.index, back);
        }
        Ok(())
    }
}

impl Drop for PointFolder {
    fn drop(&mut self) {
        // the entries not synced yet (a shard, an interrupted or failed run): best effort, a
        // point lost is computed again
        if let Ok(dirs) = self.settle() {
            let _ = sync_dirs(&dirs);
        }
    }
}

/// Joins the point files of `dirs` (one study, e.g. its shards) into a report; errors if
/// points are missing, a folder is of another study, or a point file is not of the study or not
/// the point its name says.
pub fn collect(dirs: &[PathBuf]) -> Result<Report, StudyError> {
    let mut header: Option<Header> = None;
    let mut points: Vec<PointResult> = Vec::new();
    for d in dirs {
        let hp = d.join("study.json");
        let h: Header = serde_json::from_slice(&std::fs::read(&hp).map_err(|e| io(&hp, e))?)
            .map_err(|e| StudyError::Mismatch(format!("{}: {e}", hp.display())))?;
        if let Some(h0) = &header {
            if h0.signature != h.signature {
                return Err(StudyError::Mismatch(format!(
                    "{} is from another study (signature {} != {})",
                    d.display(),
                    h.signature,
                    h0.signature
                )));
            }
        }
        for p in point_files(d)? {
            points.push(read_point(&p, &h.signature)?);
        }
        header = Some(h);
    }
    let header = header.ok_or_else(|| StudyError::Mismatch("no folders given".into()))?;
    Report::assemble(header, points)
}

/// Merges the shard folders `dirs` of one study into the folder `out` (locked while it is
/// written): its `study.json` (refused if `out` holds another study), every point file, and the
/// report files; returns the report.
pub fn merge_into(dirs: &[PathBuf], out: &Path) -> Result<Report, StudyError> {
    let r = collect(dirs)?;
    let _lock = FolderLock::take(out)?;
    if let (_, Some(c)) = own_folder(out, &r.study)? {
        c.wait().map_err(|e| io(&out.join("study.json"), e))?;
    }
    let pd = out.join("points");
    std::fs::create_dir_all(&pd).map_err(|e| io(&pd, e))?;
    remove_stale_temporaries(out);
    remove_stale_temporaries(&pd);
    let mut copies = AtomicBatch::new();
    for d in dirs {
        for src in point_files(d)? {
            let dst = pd.join(src.file_name().unwrap_or_default());
            if !dst.exists() {
                let bytes = std::fs::read(&src).map_err(|e| io(&src, e))?;
                copies.write(&dst, &bytes).map_err(|e| io(&dst, e))?;
            }
        }
    }
    copies.commit().map_err(|(p, e)| io(&p, e))?;
    // points already in `out` are checked as well (the report below is of `dirs`)
    for p in point_files(out)? {
        read_point(&p, &r.study.signature)?;
    }
    write_report(&r, out)?;
    Ok(r)
}

/// Tidy CSV: one row per point, speed and branch, written into `s` as it is formed.
fn write_modes_csv(s: &mut impl std::io::Write, r: &Report) -> std::io::Result<()> {
    s.write_all(b"point,label,loop,speed_rad_s,branch,kind,direction,frequency_rad_s,decay_rate_1_s,damping_ratio,log_decrement\n")?;
    let dir = |d: Direction| match d {
        Direction::Forward => "forward",
        Direction::Backward => "backward",
        Direction::None => "none",
    };
    for p in &r.points {
        let label = p.label.replace('"', "'");
        let mut row = |lp: &str, si: usize, id: usize, kind: &str, d: &str, f: f64, dr: f64| {
            let z = dr / f.hypot(dr);
            // `{:.9e}` and `{:.6e}`, the fast way
            let (fe, de, ze) = (exp(f, 9), exp(dr, 9), exp(z, 6));
            write!(
                s,
                "{},\"{}\",{lp},{},{id},{kind},{d},{fe},{de},{ze},",
                p.index, label, p.campbell.speeds_rad_s[si],
            )?;
            // empty for a mode that does not oscillate
            match crate::study::log_decrement(f, dr) {
                Some(x) => writeln!(s, "{}", exp(x, 6)),
                None => writeln!(s),
            }
        };
        for b in &p.campbell.branches {
            for (j, &si) in b.speed_index.iter().enumerate() {
                row(
                    "open",
                    si,
                    b.id,
                    b.kind.name(),
                    dir(b.direction),
                    b.frequency_rad_s[j],
                    b.decay_rate_1_s[j],
                )?;
            }
        }
        // the closed loop: each loop's diagram with its own branch numbers, continuous
        // (`closed`) and `sampled`
        for c in p.closed_loop.iter().map(|c| &c.campbell) {
            let loops = [
                ("closed", Some(&c.continuous)),
                ("sampled", c.sampled.as_ref()),
            ];
            for (lp, d) in loops {
                for b in d.iter().flat_map(|d| &d.branches) {
                    for (j, &si) in b.speed_index.iter().enumerate() {
                        row(
                            lp,
                            si,
                            b.id,
                            b.kind.name(),
                            dir(b.direction),
                            b.frequency_rad_s[j],
                            b.decay_rate_1_s[j],
                        )?;
                    }
                }
            }
        }
    }
    Ok(())
}

/// Writes `report.json`, `modes.csv`, `index.html`, the plotly.js bundle it loads (once: not
/// again when the folder has it already) and the SVG figures for print (`figures/`) into `out`:
/// each file written as it is produced, all synced and renamed together, each folder synced
/// once.
pub fn write_report(r: &Report, out: &Path) -> Result<(), StudyError> {
    write_report_in(AtomicBatch::new(), r, out)
}

/// [`write_report`] with the files (and folders to sync) of `batch`.
fn write_report_in(mut batch: AtomicBatch, r: &Report, out: &Path) -> Result<(), StudyError> {
    // the page and the figures drawn while report.json and modes.csv are written
    let (pages, tables) = std::thread::scope(|s| {
        let pages = s.spawn(|| super::html::report_files(r));
        let tables = stream(&mut batch, &out.join("report.json"), |f| {
            Ok(serde_json::to_writer_pretty(f, r)?)
        })
        .and_then(|()| {
            stream(&mut batch, &out.join("modes.csv"), |f| {
                write_modes_csv(f, r)
            })
        });
        let pages = pages
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p));
        (pages, tables)
    });
    tables?;
    let mut w = |name: &str, bytes: &[u8]| {
        let p = out.join(name);
        batch.write(&p, bytes).map_err(|e| io(&p, e))
    };
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures).map_err(|e| io(&figures, e))?;
    for (name, bytes) in pages {
        w(&name, &bytes)?;
    }
    if super::html::plotly_bundle_missing(out) {
        w(super::html::PLOTLY_FILE, super::html::PLOTLY_JS.as_bytes())?;
    }
    if let (Some(u), Some(sum)) = (&r.study.uncertainty, &r.uncertainty) {
        w("samples.csv", samples_csv(r).as_bytes())?;
        if let Some(rerun) = &u.rerun {
            let worst = out.join("worst");
            std::fs::create_dir_all(&worst).map_err(|e| io(&worst, e))?;
            for ws in &sum.worst {
                let name = crate::study::uncertainty::sample_name(ws.index);
                let values: Vec<f64> = ws.params.iter().map(|x| x.1).collect();
                let header = format!(
                    "Sample {} of the uncertainty study \"{}\" (seed {}): {}",
                    ws.index,
                    r.study.title,
                    u.seed,
                    ws.params
                        .iter()
                        .map(|(k, v)| format!("{k} = {v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
                w(
                    &format!("worst/{name}.toml"),
                    rerun.config_text(&values, &header).as_bytes(),
                )?;
                w(
                    &format!("worst/{name}.study.toml"),
                    rerun
                        .study_text(
                            &format!("{name}.toml"),
                            &format!("sample {}", ws.index),
                            &header,
                        )
                        .as_bytes(),
                )?;
            }
        }
    }
    batch.commit().map_err(|(p, e)| io(&p, e))
}

/// Adds the file `path` to `batch`, its contents written by `write` as they are produced.
fn stream(
    batch: &mut AtomicBatch,
    path: &Path,
    write: impl FnOnce(&mut AtomicFile) -> std::io::Result<()>,
) -> Result<(), StudyError> {
    let mut f = AtomicFile::create(path).map_err(|e| io(path, e))?;
    write(&mut f).map_err(|e| io(path, e))?;
    batch.add(f).map_err(|e| io(path, e))
}

/// Tidy CSV of an uncertainty study: one row per point (the base design, then the samples),
/// its parameter values and margins, and each requirement's value and verdict.
pub(crate) fn samples_csv(r: &Report) -> String {
    let Some(u) = &r.study.uncertainty else {
        return String::new();
    };
    let mut checks: Vec<String> = Vec::new();
    for p in &r.points {
        for c in &p.margins.checks {
            if !checks.contains(&c.0) {
                checks.push(c.0.clone());
            }
        }
    }
    let q = |t: &str| format!("\"{}\"", t.replace('"', "'"));
    let mut s = String::from("point,label");
    for par in &u.parameters {
        s.push(',');
        s.push_str(&q(&par.path));
    }
    s.push_str(
        ",min_decay_rate_1_s,min_damping_ratio,weakest_mode,threshold_rad_s,threshold_ratio",
    );
    for c in &checks {
        s.push_str(&format!(",{c}_value,{c}_pass"));
    }
    s.push_str(",pass\n");
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.9e}")).unwrap_or_default();
    for p in &r.points {
        let m = &p.margins;
        s.push_str(&format!("{},{}", p.index, q(&p.label)));
        let base = u.base_values();
        for (k, par) in u.parameters.iter().enumerate() {
            // the base design: the values of its file (1 for a factor)
            let v = p
                .params
                .get(k)
                .filter(|x| x.0 == par.path)
                .map(|x| x.1)
                .or(base.get(k).copied().flatten());
            s.push(',');
            s.push_str(&v.map(|x| format!("{x:.9e}")).unwrap_or_default());
        }
        s.push_str(&format!(
            ",{:.9e},{:.9e},{},{},{}",
            m.min_decay_rate_1_s,
            m.min_damping_ratio,
            q(&m.weakest_mode),
            opt(m.threshold_rad_s),
            opt(m.threshold_ratio)
        ));
        for c in &checks {
            match m.checks.iter().find(|x| &x.0 == c) {
                Some(x) => s.push_str(&format!(",{:.9e},{}", x.2, x.3)),
                None => s.push_str(",,"),
            }
        }
        s.push_str(&format!(",{}\n", m.pass));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_of_this_pid_not_held_here_is_stale_and_one_held_here_is_refused() {
        let dir = std::env::temp_dir().join(format!("freerotor-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // left by an earlier process that had this pid (a container restarted in place)
        std::fs::write(
            dir.join(".lock"),
            format!("{} {}\n", std::process::id(), host_name()),
        )
        .unwrap();
        let held = FolderLock::take(&dir).expect("a stale lock is taken over");
        let e = FolderLock::take(&dir).expect_err("held by this process");
        assert!(e.to_string().contains("is being written by process"), "{e}");
        drop(held);
        assert!(!dir.join(".lock").exists());
        FolderLock::take(&dir).expect("free again");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

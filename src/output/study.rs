//! A study's files: the output folder of point files (`study.json` and `points/p#####.json`,
//! each written atomically as its point finishes, so a study started again resumes), the joining
//! of one or several (shard) folders, and the report files `report.json`, `modes.csv` and
//! `index.html`.

use super::files::write_atomic;
use crate::analysis::linear::Direction;
use crate::study::{io_error as io, Header, PointResult, PointStore, Report, Study, StudyError};
use std::path::{Path, PathBuf};

/// Path of the file of point `i` in the output folder `out`.
pub fn point_file(out: &Path, i: usize) -> PathBuf {
    out.join("points").join(format!("p{i:05}.json"))
}

/// An output folder of point files, the [`PointStore`] of `freerotor report`.
#[derive(Debug)]
pub struct PointFolder {
    out: PathBuf,
}

impl PointFolder {
    /// Opens (creating it) the folder of `study`: writes `study.json`, or checks that the one
    /// there is of the same study (an error names the folder otherwise).
    pub fn open(out: &Path, study: &Study) -> Result<Self, StudyError> {
        std::fs::create_dir_all(out.join("points")).map_err(|e| io(out, e))?;
        let hpath = out.join("study.json");
        let header = study.header();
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
        } else {
            let text = serde_json::to_string_pretty(&header)
                .map_err(|e| StudyError::Mismatch(e.to_string()))?;
            write_atomic(&hpath, text.as_bytes()).map_err(|e| io(&hpath, e))?;
        }
        Ok(Self { out: out.into() })
    }
}

impl PointStore for PointFolder {
    fn is_done(&self, i: usize) -> bool {
        point_file(&self.out, i).exists()
    }
    fn save(&self, r: &PointResult) -> Result<(), StudyError> {
        let p = point_file(&self.out, r.index);
        let text = serde_json::to_string(r).map_err(|e| StudyError::Mismatch(e.to_string()))?;
        write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))
    }
}

/// Joins the point files of `dirs` (one study, e.g. its shards) into a report; errors if
/// points are missing or a folder is of another study.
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
        let pd = d.join("points");
        let rd = std::fs::read_dir(&pd).map_err(|e| io(&pd, e))?;
        for ent in rd {
            let ent = ent.map_err(|e| io(&pd, e))?;
            let name = ent.file_name().to_string_lossy().to_string();
            if !(name.starts_with('p') && name.ends_with(".json")) {
                continue; // temporary files of an interrupted write
            }
            let r: PointResult =
                serde_json::from_slice(&std::fs::read(ent.path()).map_err(|e| io(&ent.path(), e))?)
                    .map_err(|e| StudyError::Mismatch(format!("{}: {e}", ent.path().display())))?;
            points.push(r);
        }
        header = Some(h);
    }
    let header = header.ok_or_else(|| StudyError::Mismatch("no folders given".into()))?;
    Report::assemble(header, points)
}

/// Tidy CSV: one row per point, speed and branch.
pub fn modes_csv(r: &Report) -> String {
    let mut s = String::from("point,label,loop,speed_rad_s,branch,kind,direction,frequency_rad_s,decay_rate_1_s,damping_ratio,log_decrement\n");
    let dir = |d: Direction| match d {
        Direction::Forward => "forward",
        Direction::Backward => "backward",
        Direction::None => "none",
    };
    for p in &r.points {
        let label = p.label.replace('"', "'");
        let mut row = |lp: &str, si: usize, id: usize, kind: &str, d: &str, f: f64, dr: f64| {
            let z = dr / f.hypot(dr);
            // empty for a mode that does not oscillate
            let ld = crate::study::log_decrement(f, dr)
                .map(|x| format!("{x:.6e}"))
                .unwrap_or_default();
            s.push_str(&format!(
                "{},\"{}\",{lp},{},{id},{kind},{d},{f:.9e},{dr:.9e},{z:.6e},{ld}\n",
                p.index, label, p.campbell.speeds_rad_s[si],
            ));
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
                );
            }
        }
        // the closed loop: its own branch numbers, continuous (`closed`) and `sampled`
        for b in p.closed_loop.iter().flat_map(|c| &c.branches) {
            for (j, &si) in b.speed_index.iter().enumerate() {
                row(
                    "closed",
                    si,
                    b.id,
                    b.kind.name(),
                    dir(b.direction),
                    b.frequency_rad_s[j],
                    b.decay_rate_1_s[j],
                );
                if let (Some(f), Some(d)) =
                    (b.sampled_frequency_rad_s[j], b.sampled_decay_rate_1_s[j])
                {
                    row("sampled", si, b.id, b.kind.name(), dir(b.direction), f, d);
                }
            }
        }
    }
    s
}

/// Writes `report.json`, `modes.csv`, `index.html`, the plotly.js bundle it loads and the SVG
/// figures for print (`figures/`) into `out`.
pub fn write_report(r: &Report, out: &Path) -> Result<(), StudyError> {
    let w = |name: &str, bytes: &[u8]| {
        let p = out.join(name);
        write_atomic(&p, bytes).map_err(|e| io(&p, e))
    };
    let json = serde_json::to_string_pretty(r).map_err(|e| StudyError::Mismatch(e.to_string()))?;
    w("report.json", json.as_bytes())?;
    w("modes.csv", modes_csv(r).as_bytes())?;
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures).map_err(|e| io(&figures, e))?;
    for (name, bytes) in super::html::report_files(r) {
        w(&name, &bytes)?;
    }
    Ok(())
}

//! Files of a spin-up: `spin_up.json` (the [`SpinUpSummary`]) and, with the cargo feature
//! `svg`, `spin_up.svg`: the whirl amplitude, the tilt and the actuator forces against the spin
//! speed, and the speed against time. Staged into the closed-loop run's batch
//! ([`super::closed_loop::write_outputs`]), so that every file of the run is committed together.

use super::files::AtomicBatch;
#[cfg(feature = "svg")]
use super::plot::{svg_text, Panel, Series};
use super::OutputError;
use crate::control::spin_up::{SpinUpHistory, SpinUpSummary};
use std::path::Path;

/// A spin-up's history and summary, to write beside its closed-loop run.
#[derive(Clone, Copy, Debug)]
pub struct SpinUpFiles<'a> {
    /// The run sample by sample.
    pub history: &'a SpinUpHistory,
    /// Its peaks.
    pub summary: &'a SpinUpSummary,
}

impl SpinUpFiles<'_> {
    /// The trajectory columns a spin-up adds: `spin_up.speed_rad_s` (the torque is a command
    /// column already).
    pub fn columns(&self) -> Vec<(String, Vec<f64>)> {
        vec![(
            format!("{}.speed_rad_s", crate::control::spin_up::NAME),
            self.history.speed_rad_s.clone(),
        )]
    }

    /// Stages `spin_up.json` and (feature `svg`) `spin_up.svg` in `dir` into `batch`.
    pub fn stage(&self, batch: &mut AtomicBatch, dir: &Path) -> Result<(), OutputError> {
        let io = |p: &Path| {
            let p = p.display().to_string();
            move |e| OutputError::Io { path: p, source: e }
        };
        let json = dir.join("spin_up.json");
        let text = serde_json::to_string_pretty(self.summary)
            .map_err(|e| io(&json)(std::io::Error::other(e)))?;
        batch.write(&json, text.as_bytes()).map_err(io(&json))?;
        #[cfg(feature = "svg")]
        {
            let svg = dir.join("spin_up.svg");
            batch
                .write(&svg, svg_of(self.history)?.as_bytes())
                .map_err(io(&svg))?;
        }
        Ok(())
    }
}

/// The SVG text of a spin-up's history: four panels against the spin speed (relative lateral
/// whirl, carrier tilt and relative tilt, actuator force norms, log scales for the amplitudes)
/// and the speed against time.
#[cfg(feature = "svg")]
fn svg_of(h: &SpinUpHistory) -> Result<String, OutputError> {
    let w = &h.speed_rad_s;
    let series = |label: &str, y: &[f64], log: bool| Series {
        label: label.into(),
        x: w.clone(),
        y: if log {
            y.iter().map(|v| v.max(1e-300).log10()).collect()
        } else {
            y.to_vec()
        },
        dashed: false,
    };
    let speed = "spin speed [rad/s]";
    let mut panels = Vec::new();
    if !h.relative_lateral_m.is_empty() {
        panels.push(Panel {
            title: "relative lateral whirl of the centres of mass".into(),
            x_label: speed.into(),
            y_label: "log10 amplitude [m]".into(),
            series: vec![series("relative lateral", &h.relative_lateral_m, true)],
        });
    }
    let mut tilt = vec![series("carrier tilt", &h.carrier_tilt_rad, true)];
    if !h.relative_tilt_rad.is_empty() {
        tilt.push(Series {
            dashed: true,
            ..series("relative tilt", &h.relative_tilt_rad, true)
        });
    }
    panels.push(Panel {
        title: "tilt".into(),
        x_label: speed.into(),
        y_label: "log10 angle [rad]".into(),
        series: tilt,
    });
    if !h.force_norm_n.is_empty() {
        panels.push(Panel {
            title: "actuator force norm".into(),
            x_label: speed.into(),
            y_label: "|u| [N]".into(),
            series: h
                .force_norm_n
                .iter()
                .map(|(n, v)| series(n, v, false))
                .collect(),
        });
    }
    panels.push(Panel {
        title: "spin speed".into(),
        x_label: "t [s]".into(),
        y_label: speed.into(),
        series: vec![Series {
            label: "spin speed".into(),
            x: h.t_s.clone(),
            y: w.clone(),
            dashed: false,
        }],
    });
    let io = |e| OutputError::Io {
        path: "spin_up.svg".into(),
        source: e,
    };
    svg_text("spin-up through the critical speed", &panels, 2).map_err(io)
}

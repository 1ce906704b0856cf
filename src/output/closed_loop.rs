//! Files of a closed-loop run: the CSV time history with commands and QP statuses, and (cargo
//! feature `svg`) the SVG of the relative whirl, open against closed loop.

use super::files::{stage_trajectory_csv, AtomicBatch};
#[cfg(feature = "svg")]
use super::plot::{svg_text, Panel, Series};
use super::OutputError;
use crate::control::closed_loop::ClosedLoopResult;
#[cfg(feature = "svg")]
use crate::control::closed_loop::{relative_lateral_amplitude, relative_tilt_amplitude};
use crate::model::system::System;
use std::path::Path;

/// Writes `<stem>.csv` (state, commands, QP status and solve time per step) and, with the
/// cargo feature `svg`, `<stem>.svg` (relative whirl amplitude of the first damper's bodies,
/// open against closed loop when an open-loop run is given, and the commands) into `dir`;
/// with a spin-up, also its speed column in the CSV and its files
/// ([`super::spin_up::SpinUpFiles::stage`]), all committed together.
pub fn write_outputs(
    dir: &Path,
    stem: &str,
    sys: &System,
    closed: &ClosedLoopResult,
    open: Option<&ClosedLoopResult>,
    bodies: (usize, usize),
    spin_up: Option<super::spin_up::SpinUpFiles>,
) -> Result<(), OutputError> {
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |e| OutputError::Io { path: p, source: e }
    };
    let mut extra: Vec<(String, Vec<f64>)> = Vec::new();
    for (j, n) in closed.command_names.iter().enumerate() {
        extra.push((n.clone(), closed.commands.iter().map(|r| r[j]).collect()));
    }
    for (d, pair) in closed.qp_names.chunks(2).enumerate() {
        extra.push((
            pair[0].clone(),
            closed
                .qp_status
                .iter()
                .map(|r| r[d].map_or(f64::NAN, |s| s.code() as f64))
                .collect(),
        ));
        extra.push((
            pair[1].clone(),
            closed.qp_solve_s.iter().map(|r| r[d]).collect(),
        ));
    }
    if let Some(s) = &spin_up {
        extra.extend(s.columns());
    }
    // both files written as they are produced (the figure drawn meanwhile), synced together,
    // their folder synced once
    let mut batch = AtomicBatch::new();
    let (csv, names) = (dir.join(format!("{stem}.csv")), sys.state_names());
    let table = |b: &mut AtomicBatch| {
        stage_trajectory_csv(b, &csv, &closed.traj, &names, &extra)?;
        match &spin_up {
            Some(s) => s.stage(b, dir),
            None => Ok(()),
        }
    };
    #[cfg(feature = "svg")]
    batch.write_beside(
        &dir.join(format!("{stem}.svg")),
        || svg_of(sys, closed, open, bodies),
        table,
    )?;
    #[cfg(not(feature = "svg"))]
    {
        table(&mut batch)?;
        let _ = (open, bodies);
    }
    batch.commit().map_err(|(p, e)| io(&p)(e))
}

/// The SVG text of [`write_outputs`].
#[cfg(feature = "svg")]
fn svg_of(
    sys: &System,
    closed: &ClosedLoopResult,
    open: Option<&ClosedLoopResult>,
    bodies: (usize, usize),
) -> std::io::Result<String> {
    let (a, b) = bodies;
    let mut amp = vec![Series {
        label: "closed loop".into(),
        x: closed.traj.t.clone(),
        y: relative_lateral_amplitude(sys, &closed.traj, a, b),
        dashed: false,
    }];
    let mut tilt = vec![Series {
        label: "closed loop".into(),
        x: closed.traj.t.clone(),
        y: relative_tilt_amplitude(&closed.traj, a, b),
        dashed: false,
    }];
    if let Some(o) = open {
        amp.push(Series {
            label: "open loop".into(),
            x: o.traj.t.clone(),
            y: relative_lateral_amplitude(sys, &o.traj, a, b),
            dashed: true,
        });
        tilt.push(Series {
            label: "open loop".into(),
            x: o.traj.t.clone(),
            y: relative_tilt_amplitude(&o.traj, a, b),
            dashed: true,
        });
    }
    let log = |v: Vec<Series>| -> Vec<Series> {
        v.into_iter()
            .map(|mut s| {
                s.y = s.y.iter().map(|v| v.max(1e-300).log10()).collect();
                s
            })
            .collect()
    };
    let mut panels = vec![
        Panel {
            title: "relative lateral whirl of the centres of mass".into(),
            x_label: "t [s]".into(),
            y_label: "log10 amplitude [m]".into(),
            series: log(amp),
        },
        Panel {
            title: "relative tilt".into(),
            x_label: "t [s]".into(),
            y_label: "log10 amplitude [rad]".into(),
            series: log(tilt),
        },
    ];
    let cmd: Vec<Series> = closed
        .command_names
        .iter()
        .enumerate()
        .map(|(j, n)| Series {
            label: n.clone(),
            x: closed.traj.t.clone(),
            y: closed.commands.iter().map(|r| r[j]).collect(),
            dashed: false,
        })
        .collect();
    if !cmd.is_empty() {
        panels.push(Panel {
            title: "commands".into(),
            x_label: "t [s]".into(),
            y_label: "N, N m".into(),
            series: cmd,
        });
    }
    svg_text("closed loop against open loop", &panels, 1)
}

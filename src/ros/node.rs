//! The plant node (`freerotor ros`): the closed loop of [`crate::control::closed_loop::Stepper`]
//! with the external controllers' commands taken from ROS 2 topics, in lockstep or in real
//! time.
//!
//! Each period, at the instant `t_k = k / rate`:
//! * *lockstep*: the node publishes the state at `t_k` (and `/clock = t_k`), then waits until
//!   every external controller has sent its command for `t_k` (a wrench stamped `t_k`, the next
//!   valid actuator array), holds them, samples the built-in controllers and integrates to
//!   `t_{k+1}`. The trajectory is the in-process closed loop's, step for step.
//! * *real time*: the node sleeps to the wall-clock deadline `T₀ + k / rate`, takes every
//!   command that arrived, holds the latest valid one of each controller, zeroes any older
//!   than `--stale-after` (the watchdog), publishes and integrates. A period whose work ends
//!   after the next deadline is a *missed period*. Each period's work is also timed in the
//!   stepping thread's CPU time, and a missed period that this work alone does not explain
//!   (the thread was kept from running: host steal on a virtual machine, preemption, a late
//!   wake-up) is counted apart from the plant's own overruns ([`Summary`]).
//!
//! Every incoming command passes [`super::check_wrench`] / [`super::check_array`]; a rejected
//! one is counted, reported in the diagnostics and never held.

use super::client::{describe_qos, drain, publish, reliable_qos, state_qos, RosNode, Waker};
use super::msg::{self, Header, Time};
use super::{
    check_array, check_wrench, keys, Mode, Plan, RejectCounts, RosError, StampClock, StampLimits,
};
use crate::control::closed_loop::{Channel, LoopOptions, Stepper};
use crate::model::body::Kinematics;
use crate::model::element::{Anchor, Relative};
use crate::model::system::{Formulation, System};
use crate::output::files::write_atomic;
use nalgebra::Vector3;
use ros2_client::{Publisher, QosProfile};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// What a plant run did, written to `summary.json`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Mode.
    pub mode: String,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Periods run (state publications).
    pub periods: u64,
    /// Simulated time reached, s.
    pub sim_time_s: f64,
    /// Wall-clock time of the stepping (discovery excluded), s.
    pub wall_s: f64,
    /// Periods per wall-clock second.
    pub periods_per_s: f64,
    /// Real time: periods whose work ended after the next deadline.
    pub missed_periods: u64,
    /// Real time: of the missed periods, those the plant's own work does not explain. Each
    /// period's work (taking the commands, publishing, integrating) is timed in the stepping
    /// thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`), and the lateness that work alone would
    /// have caused is carried from period to period (`L_k = max(0, L_{k−1} + work_{k−1} − T)`,
    /// `T` the period); a missed period with `L_k < T` was lost to time the thread was kept
    /// from running (the host's steal on a virtual machine, preemption, a late wake-up), the
    /// others, `missed_periods − missed_periods_not_running`, are the plant's own overruns.
    pub missed_periods_not_running: u64,
    /// Real time: the lateness the plant's own work explains, `L_k` above, µs (50th, 99th
    /// percentile, maximum).
    pub lateness_running_us: [f64; 3],
    /// Real time: CPU time of one period's work, µs (50th, 99th percentile, maximum).
    pub work_cpu_us: [f64; 3],
    /// Real time: lateness of the period starts behind their deadlines, µs (50th, 99th
    /// percentile, maximum; the percentiles of a run without end are over its latest 2^20
    /// periods, as are the other two spreads).
    pub lateness_us: [f64; 3],
    /// Accepted commands per input.
    pub accepted: BTreeMap<String, u64>,
    /// Rejected commands per input and reason.
    pub rejected: RejectCounts,
    /// Commands outside their input's limits clamped to them (`--out-of-limits clamp`), per
    /// input.
    pub clamped: BTreeMap<String, u64>,
    /// Lockstep: valid wrenches stamped for an earlier period, ignored.
    pub late: u64,
    /// Samples that did not decode.
    pub undecodable: u64,
    /// Real time: times the watchdog zeroed a stale command, per input.
    pub watchdog_zeroed: BTreeMap<String, u64>,
    /// Real time: whether each input was stale at the end.
    pub stale_at_end: BTreeMap<String, bool>,
    /// QP fallbacks of the built-in dampers.
    pub qp_fallbacks: Vec<u64>,
    /// Why the run stopped early, if it did.
    pub stopped: Option<String>,
    /// The signal that asked the plant to stop (`SIGINT`, `SIGTERM`), if one did.
    pub signal: Option<String>,
}

/// A command as it arrived, before the checks.
enum Raw {
    Wrench(msg::WrenchStamped),
    Array(msg::Float64MultiArray),
}

/// A subscription of the I/O thread.
enum Input {
    Wrench(ros2_client::Subscription<msg::WrenchStamped>),
    Array(ros2_client::Subscription<msg::Float64MultiArray>),
}

/// An external command input, as the stepping thread sees it.
struct External {
    name: String,
    channel: usize,
    n: usize,
    limits: Option<super::InputLimits>,
    last_ok: Option<Instant>,
    stale: bool,
}

/// What the stepping thread asks the I/O thread to publish.
enum ToIo {
    State {
        clock: Time,
        stamp: Time,
        y: Vec<f64>,
        dy: Vec<f64>,
        diag: Option<msg::DiagnosticArray>,
    },
    Diag(msg::DiagnosticArray),
    Stop,
}

/// How often a wait (lockstep commands, discovery) looks for a stop asked for by a signal.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// How long a lockstep period waits without any command before its state is published again.
const LOCKSTEP_RESEND: Duration = Duration::from_secs(1);

/// The signal that asked the plant to stop (0: none).
static STOP_SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    // async-signal-safe: one atomic store
    STOP_SIGNAL.store(sig, std::sync::atomic::Ordering::SeqCst);
}

/// Makes SIGINT and SIGTERM ask the plant to stop gracefully (finish the period, write the
/// outputs, leave the DDS domain) instead of ending the process at once.
fn stop_on_signals() -> Result<(), RosError> {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a handler that only stores to an atomic; the
        // pointers passed are valid for the call.
        let rc = unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_stop_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut())
        };
        if rc != 0 {
            return Err(RosError::Dds(format!(
                "installing the handler of signal {sig}: {}",
                std::io::Error::last_os_error()
            )));
        }
    }
    Ok(())
}

/// The name of the signal that asked the plant to stop, if one did.
fn stop_signal() -> Option<&'static str> {
    match STOP_SIGNAL.load(std::sync::atomic::Ordering::SeqCst) {
        0 => None,
        libc::SIGINT => Some("SIGINT"),
        libc::SIGTERM => Some("SIGTERM"),
        _ => Some("a signal"),
    }
}

fn stop_requested() -> bool {
    stop_signal().is_some()
}

/// Pairs of connected bodies (by the springs and dampers), in order of first appearance.
fn body_pairs(sys: &System) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let ends = sys
        .springs
        .iter()
        .map(|s| (&s.a, &s.b))
        .chain(sys.dampers.iter().map(|d| (&d.a, &d.b)));
    for (a, b) in ends {
        if let (Anchor::Body(i, _), Anchor::Body(j, _)) = (a, b) {
            let (i, j) = (i.index(), j.index());
            let p = (i.min(j), i.max(j));
            if p.0 != p.1 && !out.contains(&p) {
                out.push(p);
            }
        }
    }
    out
}

struct Outputs {
    imu: Vec<Publisher<msg::Imu>>,
    odom: Vec<Publisher<msg::Odometry>>,
    joints: Publisher<msg::JointState>,
    state: Publisher<msg::JointState>,
    clock: Publisher<msg::Clock>,
    diag: Publisher<msg::DiagnosticArray>,
    tf: Publisher<msg::TfMessage>,
    cov: super::Covariance,
    /// QoS of the state topics.
    state_q: QosProfile,
    /// Resolved names of the controller-facing outputs, in the order of
    /// [`Outputs::controller_facing`].
    names: Vec<String>,
    pairs: Vec<(usize, usize)>,
    joint_names: Vec<String>,
    coord_names: Vec<String>,
    frames: Vec<String>,
}

fn header(stamp: Time, frame: &str) -> Header {
    Header {
        stamp,
        frame_id: frame.to_string(),
    }
}

impl Outputs {
    fn new(
        node: &mut RosNode,
        sys: &System,
        plan: &Plan,
        q: super::StateQos,
    ) -> Result<Self, RosError> {
        let sq = state_qos(q);
        let rq = reliable_qos();
        let mut imu = Vec::new();
        let mut odom = Vec::new();
        for b in &sys.bodies {
            imu.push(node.publisher(plan.topic(&keys::imu(&b.name)), &sq)?);
            odom.push(node.publisher(plan.topic(&keys::odom(&b.name)), &sq)?);
        }
        let pairs = body_pairs(sys);
        let mut joint_names = Vec::new();
        for (a, b) in &pairs {
            let p = format!(
                "{}__{}",
                super::token_of(&sys.bodies[*a].name),
                super::token_of(&sys.bodies[*b].name)
            );
            for c in ["tilt_x", "tilt_y", "twist", "dx", "dy", "dz"] {
                joint_names.push(format!("{p}/{c}"));
            }
        }
        let nd = sys.n_dof();
        let mut names: Vec<String> = Vec::new();
        for b in &sys.bodies {
            names.push(plan.topic(&keys::imu(&b.name)).into());
        }
        for b in &sys.bodies {
            names.push(plan.topic(&keys::odom(&b.name)).into());
        }
        for k in [keys::JOINTS, keys::STATE, keys::CLOCK] {
            names.push(plan.topic(k).into());
        }
        Ok(Self {
            state_q: sq.clone(),
            names,
            imu,
            odom,
            joints: node.publisher(plan.topic(keys::JOINTS), &sq)?,
            state: node.publisher(plan.topic(keys::STATE), &rq)?,
            clock: node.publisher(plan.topic(keys::CLOCK), &rq)?,
            diag: node.publisher(plan.topic(keys::DIAGNOSTICS), &rq)?,
            tf: node.publisher(plan.topic(keys::TF), &rq)?,
            cov: plan.covariance,
            pairs,
            joint_names,
            coord_names: sys.state_names()[..nd].to_vec(),
            frames: sys
                .bodies
                .iter()
                .map(|b| super::token_of(&b.name))
                .collect(),
        })
    }

    /// Publishes the state `y` (derivative `dy`) of the simulated instant `clock`, the
    /// messages' headers stamped `stamp`.
    fn publish(
        &self,
        sys: &System,
        clock: Time,
        stamp: Time,
        y: &[f64],
        dy: &[f64],
    ) -> Result<(), RosError> {
        let nd = sys.n_dof();
        let kin: Vec<Kinematics<f64>> = (0..sys.n_bodies())
            .map(|i| Kinematics::new(&y[6 * i..6 * i + 6], &y[nd + 6 * i..nd + 6 * i + 6]))
            .collect();
        // `/clock` first: a `use_sim_time` node's clock reads `t_k` when the state of `t_k`
        // reaches it, so a command stamped with its `now()` carries the state's stamp
        publish(&self.clock, msg::Clock { clock }, "/clock")?;
        publish(
            &self.state,
            msg::JointState {
                header: header(stamp, "world"),
                name: self.coord_names.clone(),
                position: y[..nd].to_vec(),
                velocity: y[nd..2 * nd].to_vec(),
                effort: Vec::new(),
            },
            "state",
        )?;
        let c = &self.cov;
        let (att, rate) = (c.attitude_rad2, c.rate_rad2_s2);
        let (d2, v2) = (c.displacement_m2, c.velocity_m2_s2);
        let pose_cov = super::Covariance::diagonal::<36>(&[d2, d2, d2, att, att, att]);
        let twist_cov = super::Covariance::diagonal::<36>(&[v2, v2, v2, rate, rate, rate]);
        let mut tf = Vec::with_capacity(kin.len());
        for (i, k) in kin.iter().enumerate() {
            let q = msg::quaternion_of(&k.r);
            tf.push(msg::TransformStamped {
                header: header(stamp, "world"),
                child_frame_id: self.frames[i].clone(),
                transform: msg::Transform {
                    translation: k.pos.into(),
                    rotation: q,
                },
            });
            let w_body = k.r * k.omega;
            let acc = Vector3::new(dy[nd + 6 * i], dy[nd + 6 * i + 1], dy[nd + 6 * i + 2]);
            publish(
                &self.imu[i],
                msg::Imu {
                    header: header(stamp, &self.frames[i]),
                    orientation: q,
                    orientation_covariance: msg::FixedF64(super::Covariance::diagonal(&[
                        att, att, att,
                    ])),
                    angular_velocity: w_body.into(),
                    angular_velocity_covariance: msg::FixedF64(super::Covariance::diagonal(&[
                        rate, rate, rate,
                    ])),
                    linear_acceleration: (k.r * acc).into(),
                    // the sensor model measures no acceleration
                    linear_acceleration_covariance: msg::FixedF64(super::Covariance::NOT_PROVIDED),
                },
                "imu",
            )?;
            publish(
                &self.odom[i],
                msg::Odometry {
                    header: header(stamp, "world"),
                    child_frame_id: self.frames[i].clone(),
                    pose: msg::PoseWithCovariance {
                        pose: msg::Pose {
                            position: k.pos.into(),
                            orientation: q,
                        },
                        covariance: msg::FixedF64(pose_cov),
                    },
                    twist: msg::TwistWithCovariance {
                        twist: msg::Twist {
                            linear: (k.r * k.vel).into(),
                            angular: w_body.into(),
                        },
                        covariance: msg::FixedF64(twist_cov),
                    },
                },
                "odom",
            )?;
        }
        publish(&self.tf, msg::TfMessage { transforms: tf }, "/tf")?;
        let mut pos = Vec::with_capacity(self.joint_names.len());
        let mut vel = Vec::with_capacity(self.joint_names.len());
        for (a, b) in &self.pairs {
            let rel = Relative::new(&kin[*a], &kin[*b]);
            let d0 = sys.rest_position(*b) - sys.rest_position(*a);
            let d = rel.delta - d0;
            pos.extend([rel.s.x, rel.s.y, rel.s.z, d.x, d.y, d.z]);
            vel.extend([
                rel.s_dot.x,
                rel.s_dot.y,
                rel.s_dot.z,
                rel.delta_dot.x,
                rel.delta_dot.y,
                rel.delta_dot.z,
            ]);
        }
        publish(
            &self.joints,
            msg::JointState {
                header: header(stamp, "world"),
                name: self.joint_names.clone(),
                position: pos,
                velocity: vel,
                effort: Vec::new(),
            },
            "joint_states",
        )
    }
}

fn kv(key: &str, value: impl ToString) -> msg::KeyValue {
    msg::KeyValue {
        key: key.to_string(),
        value: value.to_string(),
    }
}

/// Nanoseconds of the period instant `k` at `rate`.
pub(crate) fn tick_ns(k: u64, rate_hz: f64) -> i64 {
    (k as f64 * 1e9 / rate_hz).round() as i64
}

fn system_now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// Runs the plant node: `sys` in formulation `opts.form` from `y0`, controllers `channels`
/// (external ones flagged), until `plan.duration_s`. Writes `trajectory.csv` and
/// `summary.json` into `out` and returns the summary.
///
/// Two threads: the stepping thread runs the loop and never touches DDS; an I/O thread
/// publishes what it is handed and forwards every command that arrives, so no DDS lock or
/// discovery work can delay a period.
#[allow(clippy::too_many_arguments)]
pub fn run_plant(
    sys: &System,
    y0: &[f64],
    channels: &mut [Channel],
    external: &[bool],
    plan: &Plan,
    opts: &LoopOptions,
    state_q: super::StateQos,
    timeout: Duration,
    rt_priority: Option<i32>,
    out: &Path,
) -> Result<Summary, RosError> {
    // a run's outputs are never mixed with an older run's: whatever this run ends with, the
    // files in `out` are its own or absent
    for f in ["summary.json", "trajectory.csv"] {
        let p = out.join(f);
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(RosError::Io {
                    path: p.display().to_string(),
                    source: e,
                })
            }
            _ => {}
        }
    }
    stop_on_signals()?;
    let mut node = open_demoted(plan)?;
    let outputs = Outputs::new(&mut node, sys, plan, state_q)?;
    let rq = reliable_qos();
    let mut waker = Waker::new()?;
    let mut ext: Vec<External> = Vec::new();
    let mut inputs: Vec<Input> = Vec::new();
    for (ci, c) in channels.iter().enumerate() {
        if !external[ci] {
            continue;
        }
        let name = c.controller.name().to_string();
        let (key, input) = if c.controller.sensor_points().is_empty() {
            let mut s = node.subscription::<msg::WrenchStamped>(plan.topic(keys::WRENCH), &rq)?;
            waker.register(&mut s, ext.len())?;
            (keys::WRENCH.to_string(), Input::Wrench(s))
        } else {
            let key = keys::damper(&name);
            let mut s = node.subscription::<msg::Float64MultiArray>(plan.topic(&key), &rq)?;
            waker.register(&mut s, ext.len())?;
            (key, Input::Array(s))
        };
        inputs.push(input);
        ext.push(External {
            name: plan.topic(&key).to_string(),
            channel: ci,
            n: c.controller.command().len(),
            limits: plan.limits.get(plan.topic(&key)).cloned(),
            last_ok: None,
            stale: true,
        });
    }
    let carrier = channels
        .first()
        .map(|c| c.controller.carrier().index())
        .unwrap_or(0);
    let carrier_frame = super::token_of(&sys.bodies[carrier].name);
    if !ext.is_empty() {
        wait_for_controllers(&node, &outputs, &inputs, &ext, &rq, timeout)?;
    }
    let (to_io, io_rx) = std::sync::mpsc::channel::<ToIo>();
    let (io_tx, from_io) = std::sync::mpsc::channel::<(usize, Raw)>();
    let io_waker = waker.waker(usize::MAX)?;
    std::thread::scope(|scope| {
        let io = std::thread::Builder::new()
            .name("ros2-io".into())
            .spawn_scoped(scope, move || {
                io_loop(sys, node, outputs, inputs, waker, io_rx, io_tx)
            })
            .map_err(|e| RosError::Dds(format!("I/O thread: {e}")))?;
        let stepped = step_loop(StepCtx {
            sys,
            y0,
            channels,
            external,
            plan,
            opts,
            timeout,
            rt_priority,
            ext: &mut ext,
            carrier,
            carrier_frame: &carrier_frame,
            to_io: &to_io,
            io_waker: &io_waker,
            from_io: &from_io,
        });
        let _ = to_io.send(ToIo::Stop);
        let _ = io_waker.wake();
        let undecodable = io
            .join()
            .map_err(|_| RosError::Dds("the I/O thread panicked".into()))??;
        let (mut summary, res, failure) = stepped?;
        summary.undecodable = undecodable;
        write_results(out, sys, &res, &summary)?;
        match failure {
            Some(e) => Err(e),
            None => Ok(summary),
        }
    })
}

impl Input {
    /// Matched (QoS-compatible) publishers of the input.
    fn matched(&self, node: &ros2_client::Node) -> usize {
        match self {
            Input::Wrench(s) => s.get_publisher_count(node),
            Input::Array(s) => s.get_publisher_count(node),
        }
    }
}

impl Outputs {
    /// The plant's outputs a controller may read (all but `/diagnostics`): resolved name,
    /// matched readers, QoS offered.
    fn controller_facing(&self, node: &ros2_client::Node) -> Vec<(usize, QosProfile)> {
        let mut v: Vec<(usize, QosProfile)> = Vec::new();
        let sq = self.state_q.clone();
        for p in &self.imu {
            v.push((p.get_subscription_count(node), sq.clone()));
        }
        for p in &self.odom {
            v.push((p.get_subscription_count(node), sq.clone()));
        }
        v.push((self.joints.get_subscription_count(node), sq));
        v.push((self.state.get_subscription_count(node), reliable_qos()));
        v.push((self.clock.get_subscription_count(node), reliable_qos()));
        v
    }
}

/// Waits until every command input has a matched (QoS-compatible) publisher and the plant's
/// outputs that controllers read have at least one matched reader, every discovered reader
/// that can match them matched (so the first period's state reaches them). A publisher whose
/// QoS cannot match an input's reader is reported as an ERROR on `/diagnostics` while the
/// plant waits, and is the error when the wait runs out.
fn wait_for_controllers(
    node: &RosNode,
    outputs: &Outputs,
    inputs: &[Input],
    ext: &[External],
    requested: &QosProfile,
    timeout: Duration,
) -> Result<(), RosError> {
    let t0 = Instant::now();
    let mut last_report: Option<Instant> = None;
    let n = &node.node;
    loop {
        if let Some(sig) = stop_signal() {
            return Err(RosError::Discovery(format!(
                "stopped by {sig} while waiting for the external controllers"
            )));
        }
        let unmatched: Vec<&External> = ext
            .iter()
            .zip(inputs)
            .filter(|(_, i)| i.matched(n) == 0)
            .map(|(e, _)| e)
            .collect();
        let facing = outputs.controller_facing(n);
        let read = facing.iter().any(|(m, _)| *m > 0)
            && outputs.names.iter().zip(&facing).all(|(name, (m, q))| {
                let cannot = node.incompatible(name, q, false).len();
                *m + cannot >= node.discovered(name, false)
            });
        if unmatched.is_empty() && read {
            return Ok(());
        }
        let mut mismatches = Vec::new();
        for e in &unmatched {
            for (offered, policy) in node.incompatible(&e.name, requested, true) {
                mismatches.push(format!(
                    "{}: a publisher offers {} while the plant's reader requests {} ({policy} incompatible)",
                    e.name,
                    describe_qos(&offered),
                    describe_qos(requested)
                ));
            }
        }
        if !mismatches.is_empty()
            && last_report.is_none_or(|t| t.elapsed() > Duration::from_millis(500))
        {
            let d = error_diagnostic(
                Time::from_nanos(0),
                &format!("QoS mismatch: {}", mismatches.join("; ")),
            );
            publish(&outputs.diag, d, "/diagnostics")?;
            last_report = Some(Instant::now());
        }
        if t0.elapsed() > timeout {
            if !mismatches.is_empty() {
                return Err(RosError::QosMismatch(format!(
                    "{}; the plant does not start (no matched publisher within {:.1} s)",
                    mismatches.join("; "),
                    timeout.as_secs_f64()
                )));
            }
            let mut what: Vec<String> = unmatched
                .iter()
                .map(|e| format!("no publisher on {}", e.name))
                .collect();
            if !read {
                what.push("no reader matched on the plant's outputs".into());
            }
            return Err(RosError::Discovery(format!(
                "the external controller not discovered within {:.1} s: {}",
                timeout.as_secs_f64(),
                what.join(", ")
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The I/O thread: publishes the states handed to it, forwards every command that arrives.
/// Returns the number of samples that did not decode.
fn io_loop(
    sys: &System,
    node: RosNode,
    outputs: Outputs,
    inputs: Vec<Input>,
    mut waker: Waker,
    rx: std::sync::mpsc::Receiver<ToIo>,
    tx: std::sync::mpsc::Sender<(usize, Raw)>,
) -> Result<u64, RosError> {
    let mut bad = 0u64;
    let mut bad_before = 0u64;
    let mut wr = Vec::new();
    let mut ar = Vec::new();
    loop {
        while let Ok(m) = rx.try_recv() {
            match m {
                ToIo::State {
                    clock,
                    stamp,
                    y,
                    dy,
                    diag,
                } => {
                    outputs.publish(sys, clock, stamp, &y, &dy)?;
                    if let Some(mut d) = diag {
                        // the samples that did not decode are counted here, in this thread
                        let st = &mut d.status[0];
                        st.values.push(kv("undecodable_samples", bad));
                        if bad > bad_before {
                            st.level = st.level.max(1);
                            let m = format!("{} samples did not decode", bad - bad_before);
                            st.message = if st.level == 1 && st.message == "ok" {
                                m
                            } else {
                                format!("{}; {m}", st.message)
                            };
                            bad_before = bad;
                        }
                        publish(&outputs.diag, d, "/diagnostics")?;
                    }
                }
                ToIo::Diag(d) => publish(&outputs.diag, d, "/diagnostics")?,
                ToIo::Stop => {
                    // let reliable readers take the last period's samples (ros2-client has no
                    // wait for acknowledgements), then leave the domain at once
                    std::thread::sleep(LINGER);
                    drop(outputs);
                    drop(inputs);
                    node.close();
                    return Ok(bad);
                }
            }
        }
        for (i, input) in inputs.iter().enumerate() {
            match input {
                Input::Wrench(s) => {
                    drain(s, &mut wr, &mut bad);
                    for m in wr.drain(..) {
                        let _ = tx.send((i, Raw::Wrench(m)));
                    }
                }
                Input::Array(s) => {
                    drain(s, &mut ar, &mut bad);
                    for m in ar.drain(..) {
                        let _ = tx.send((i, Raw::Array(m)));
                    }
                }
            }
        }
        waker.wait(Duration::from_millis(5))?;
    }
}

/// How long the plant keeps publishing's last samples on offer before it leaves the domain.
const LINGER: Duration = Duration::from_millis(200);

struct StepCtx<'a, 'c> {
    sys: &'a System,
    y0: &'a [f64],
    channels: &'c mut [Channel],
    external: &'a [bool],
    plan: &'a Plan,
    opts: &'a LoopOptions,
    timeout: Duration,
    rt_priority: Option<i32>,
    ext: &'a mut [External],
    carrier: usize,
    carrier_frame: &'a str,
    to_io: &'a std::sync::mpsc::Sender<ToIo>,
    io_waker: &'a super::client::Wake,
    from_io: &'a std::sync::mpsc::Receiver<(usize, Raw)>,
}

/// What the stepping thread hands back: the summary, the log, and the failure that ended the
/// run early (its outputs are written all the same).
type Stepped = (Summary, crate::control::ClosedLoopResult, Option<RosError>);

/// The stepping thread's loop.
fn step_loop(c: StepCtx) -> Result<Stepped, RosError> {
    let StepCtx {
        sys,
        y0,
        channels,
        external,
        plan,
        opts,
        timeout,
        rt_priority,
        ext,
        carrier,
        carrier_frame,
        to_io,
        io_waker,
        from_io,
    } = c;
    let mut summary = Summary {
        mode: format!("{:?}", plan.mode).to_lowercase(),
        rate_hz: plan.rate_hz,
        ..Default::default()
    };
    for e in ext.iter() {
        summary.accepted.insert(e.name.clone(), 0);
        summary.clamped.insert(e.name.clone(), 0);
        summary.watchdog_zeroed.insert(e.name.clone(), 0);
    }
    let limits = StampLimits {
        max_age_ns: (plan.max_stamp_age_s * 1e9) as i64,
        max_lead_ns: (plan.max_stamp_lead_s * 1e9) as i64,
    };
    if let Some(prio) = rt_priority {
        set_realtime(prio)?;
    }
    let mut st = Stepper::new(sys, y0, channels, opts.clone())?;
    for (i, e) in external.iter().enumerate() {
        st.set_external(i, *e);
    }
    // a run without end keeps only its latest instant (a full log would grow without bound)
    st.set_logging(plan.duration_s.is_finite());
    let periods = (plan.duration_s * plan.rate_hz).ceil() + 2.0;
    if periods.is_finite() {
        // one logged instant per period at least; a growing log would copy itself mid-run
        st.reserve(periods as usize);
    }
    // real time: the per-period samples of the summary, preallocated (a run without end keeps
    // its latest 2^20 periods)
    let cap = match plan.mode {
        Mode::Realtime => periods.min((1u64 << 20) as f64) as usize,
        Mode::Lockstep => 0,
    };
    let h0 = sys.angular_momentum_cm(y0);
    let period = Duration::from_secs_f64(1.0 / plan.rate_hz);
    let diag_every = ((plan.rate_hz / 10.0).round() as u64).max(1);
    let mut lateness = Samples::new(cap);
    let mut lateness_running = Samples::new(cap);
    let mut work_cpu = Samples::new(cap);
    // real time: the thread's CPU time when the previous period's work began, and the
    // lateness that work alone explains
    let mut work_from: Option<Duration> = None;
    let mut own_late = Duration::ZERO;
    let mut k: u64 = 0;
    let t_start = Instant::now();
    // hands the state (and its derivative, for the accelerations) to the I/O thread
    let send_state = |st: &Stepper, stamp: Time, diag: Option<msg::DiagnosticArray>| {
        let mut dy = vec![0.0; sys.state_len()];
        st.derivative(&mut dy);
        // real time may stamp the headers with the system clock; `/clock` is simulated time
        let header_stamp = match (plan.mode, plan.header_stamps) {
            (Mode::Realtime, StampClock::System) => Time::from_nanos(system_now_ns()),
            _ => stamp,
        };
        let m = ToIo::State {
            clock: stamp,
            stamp: header_stamp,
            y: st.y().to_vec(),
            dy,
            diag,
        };
        to_io
            .send(m)
            .map_err(|_| RosError::Dds("the I/O thread stopped".into()))?;
        io_waker
            .wake()
            .map_err(|e| RosError::Dds(format!("waking the I/O thread: {e}")))
    };
    let mut latest: Vec<Option<Vec<f64>>> = vec![None; ext.len()];
    // the first failure ends the run (its outputs are still written)
    let mut failure: Option<RosError> = None;
    macro_rules! go {
        ($l:lifetime, $e:expr) => {
            match $e {
                Ok(v) => v,
                Err(e) => {
                    failure = Some(e.into());
                    break $l;
                }
            }
        };
    }
    let mut last_stamp = Time::from_nanos(0);
    let mut rejected_before = 0;
    'run: loop {
        let t = st.t();
        let tick_t = k as f64 / plan.rate_hz;
        if (t - tick_t).abs() <= 1e-9 / plan.rate_hz {
            let now_ns = match plan.stamp_clock {
                StampClock::Sim => tick_ns(k, plan.rate_hz),
                StampClock::System => system_now_ns(),
            };
            let stamp = Time::from_nanos(tick_ns(k, plan.rate_hz));
            last_stamp = stamp;
            let r_carrier = Kinematics::new(&st.y()[6 * carrier..6 * carrier + 6], &[0.0; 6]).r;
            let diag = (k % diag_every == 0).then(|| {
                let d = diagnostics(
                    sys,
                    opts.form,
                    &st,
                    ext,
                    &summary,
                    stamp,
                    &h0,
                    rejected_before,
                );
                rejected_before = summary.rejected.total();
                d
            });
            // the checks, then the limits: a command that passes is within them
            let action = plan.out_of_limits;
            let check = |raw: &Raw, e: &External| {
                let (mut cmd, stamp) = match raw {
                    Raw::Wrench(m) => check_wrench(m, now_ns, limits, carrier_frame, &r_carrier)
                        .map(|w| (w.to_vec(), Some(m.header.stamp.nanos())))?,
                    Raw::Array(m) => check_array(m, e.n).map(|u| (u, None))?,
                };
                let clamped = match &e.limits {
                    Some(l) => l.apply(&mut cmd, action)?,
                    None => false,
                };
                Ok((cmd, stamp, clamped))
            };
            match plan.mode {
                Mode::Lockstep => {
                    go!('run, send_state(&st, stamp, diag));
                    let mut got = vec![false; ext.len()];
                    let t_wait = Instant::now();
                    let mut sent = Instant::now();
                    while got.iter().any(|g| !g) && !stop_requested() {
                        // a reader matched from the plant's side may not yet know the plant's
                        // writer when the state goes out, and then never gets it: after a
                        // quiet second the same state (same stamp) goes out again
                        if !got.iter().any(|g| *g) && sent.elapsed() >= LOCKSTEP_RESEND {
                            go!('run, send_state(&st, stamp, None));
                            sent = Instant::now();
                        }
                        let left = timeout.saturating_sub(t_wait.elapsed());
                        if left.is_zero() {
                            let missing: Vec<&str> = ext
                                .iter()
                                .zip(&got)
                                .filter(|(_, g)| !**g)
                                .map(|(e, _)| e.name.as_str())
                                .collect();
                            failure = Some(RosError::Timeout(format!(
                                "no command for t = {t:.6} s on {} within {:.1} s",
                                missing.join(", "),
                                timeout.as_secs_f64()
                            )));
                            break 'run;
                        }
                        // in slices, so that a stop asked for by a signal is seen
                        let (i, raw) = match from_io.recv_timeout(left.min(SIGNAL_POLL)) {
                            Ok(m) => m,
                            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
                            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                                go!('run, Err(RosError::Dds("the I/O thread stopped".into())))
                            }
                        };
                        let e = &mut ext[i];
                        match check(&raw, e) {
                            Err(r) => summary.rejected.add(&e.name, r),
                            // a wrench stamped for another period, or a second array within
                            // one period (the controller running ahead): not this period's
                            Ok((_, Some(ns), _)) if ns != stamp.nanos() => summary.late += 1,
                            Ok(_) if got[i] => summary.late += 1,
                            Ok((cmd, _, clamped)) => {
                                go!('run, hold(&mut st, e.channel, &cmd));
                                *summary.accepted.get_mut(&e.name).expect("input") += 1;
                                if clamped {
                                    *summary.clamped.get_mut(&e.name).expect("input") += 1;
                                }
                                e.last_ok = Some(Instant::now());
                                e.stale = false;
                                got[i] = true;
                            }
                        }
                    }
                }
                Mode::Realtime => {
                    let deadline = t_start + period.mul_f64(k as f64);
                    let work_to = thread_cpu_time();
                    wait_until(deadline, plan.busy_wait);
                    let now = Instant::now();
                    let late = now.saturating_duration_since(deadline);
                    lateness.push(late.as_secs_f64() * 1e6);
                    if let (Some(a), Some(b)) = (work_from, work_to) {
                        let work = b.saturating_sub(a);
                        work_cpu.push(work.as_secs_f64() * 1e6);
                        own_late = (own_late + work).saturating_sub(period);
                    }
                    lateness_running.push(own_late.as_secs_f64() * 1e6);
                    work_from = thread_cpu_time();
                    if late >= period {
                        summary.missed_periods += 1;
                        if own_late < period {
                            summary.missed_periods_not_running += 1;
                        }
                    }
                    latest.iter_mut().for_each(|l| *l = None);
                    while let Ok((i, raw)) = from_io.try_recv() {
                        match check(&raw, &ext[i]) {
                            Err(r) => summary.rejected.add(&ext[i].name, r),
                            Ok((cmd, _, clamped)) => {
                                if clamped {
                                    *summary.clamped.get_mut(&ext[i].name).expect("input") += 1;
                                }
                                latest[i] = Some(cmd)
                            }
                        }
                    }
                    for (e, cmd) in ext.iter_mut().zip(latest.iter_mut()) {
                        if let Some(c) = cmd.take() {
                            go!('run, hold(&mut st, e.channel, &c));
                            *summary.accepted.get_mut(&e.name).expect("input") += 1;
                            e.last_ok = Some(now);
                            e.stale = false;
                        }
                        let age = e.last_ok.map(|t0| now - t0);
                        if !e.stale && age.is_some_and(|a| a.as_secs_f64() > plan.stale_after_s) {
                            go!('run, hold(&mut st, e.channel, &vec![0.0; e.n]));
                            e.stale = true;
                            *summary.watchdog_zeroed.get_mut(&e.name).expect("input") += 1;
                        }
                    }
                    go!('run, send_state(&st, stamp, diag));
                }
            }
            k += 1;
        }
        st.sample();
        if let Some(sig) = stop_signal() {
            // the period is finished and logged: a stop that was asked for
            summary.signal = Some(sig.to_string());
            break;
        }
        if !go!('run, st.advance().map_err(|e| RosError::Stopped(e.to_string()))) {
            break;
        }
    }
    summary.periods = k;
    summary.sim_time_s = st.t();
    summary.wall_s = t_start.elapsed().as_secs_f64();
    summary.periods_per_s = k as f64 / summary.wall_s.max(1e-12);
    summary.lateness_us = lateness.spread();
    summary.lateness_running_us = lateness_running.spread();
    summary.work_cpu_us = work_cpu.spread();
    for e in ext.iter() {
        summary.stale_at_end.insert(e.name.clone(), e.stale);
    }
    let t_end = st.t();
    let res = st.finish();
    summary.qp_fallbacks = res.fallback_counts.clone();
    let stop = res.stopped.as_ref().map(|(t, m)| format!("t = {t} s: {m}"));
    if failure.is_none() {
        failure = stop.clone().map(RosError::Stopped);
    }
    summary.stopped = stop.or_else(|| failure.as_ref().map(|e| format!("t = {t_end} s: {e}")));
    if let Some(e) = &failure {
        // the last word on /diagnostics: an ERROR with the reason
        let _ = to_io.send(ToIo::Diag(error_diagnostic(last_stamp, &e.to_string())));
        let _ = io_waker.wake();
    }
    Ok((summary, res, failure))
}

/// Per-period samples for the summary's percentiles, in room reserved up front so that the
/// stepping loop never reallocates: once `cap` samples are in, each new one replaces the
/// oldest (a run without end reports its latest periods).
struct Samples {
    v: Vec<f64>,
    cap: usize,
    next: usize,
}

impl Samples {
    fn new(cap: usize) -> Self {
        Self {
            v: Vec::with_capacity(cap),
            cap,
            next: 0,
        }
    }

    fn push(&mut self, x: f64) {
        if self.v.len() < self.cap {
            self.v.push(x);
        } else if self.cap > 0 {
            self.v[self.next] = x;
            self.next = (self.next + 1) % self.cap;
        }
    }

    /// 50th and 99th percentile and maximum (NaN without samples).
    fn spread(mut self) -> [f64; 3] {
        self.v.sort_by(|a, b| a.total_cmp(b));
        [
            crate::numerics::stats::percentile(&self.v, 0.5),
            crate::numerics::stats::percentile(&self.v, 0.99),
            self.v.last().copied().unwrap_or(f64::NAN),
        ]
    }
}

fn hold(st: &mut Stepper, channel: usize, cmd: &[f64]) -> Result<(), RosError> {
    st.channels_mut()[channel]
        .controller
        .hold(cmd)
        .map_err(|m| RosError::Dds(format!("holding a command: {m}")))
}

/// Opens the node from a thread under the normal scheduling policy, so that the DDS threads
/// (which inherit the policy of the thread that creates them) never compete with a real-time
/// stepping thread.
fn open_demoted(plan: &Plan) -> Result<RosNode, RosError> {
    let (name, ns, dom, lo) = (
        plan.node_name.clone(),
        plan.namespace.clone(),
        plan.domain_id,
        plan.localhost_only,
    );
    std::thread::spawn(move || {
        // SAFETY: sched_getscheduler/sched_setscheduler on the calling thread, valid parameter
        // block; lowering to SCHED_OTHER is always allowed.
        unsafe {
            if libc::sched_getscheduler(0) != libc::SCHED_OTHER {
                let p = libc::sched_param { sched_priority: 0 };
                libc::sched_setscheduler(0, libc::SCHED_OTHER, &p);
            }
        }
        RosNode::open(&name, &ns, dom, lo)
    })
    .join()
    .map_err(|_| RosError::Dds("the DDS set-up thread panicked".into()))?
}

/// Puts the calling thread under SCHED_FIFO at `prio` and locks the process's memory (the
/// latter when allowed: a warning otherwise). A process started under SCHED_FIFO (by `chrt`)
/// that may not change its priority keeps the one it has.
fn set_realtime(prio: i32) -> Result<(), RosError> {
    let param = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: plain system calls on the calling thread with a valid parameter block.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    // SAFETY: as above.
    let already = unsafe { libc::sched_getscheduler(0) } == libc::SCHED_FIFO;
    if rc != 0 && already {
        eprintln!("freerotor ros: keeping the SCHED_FIFO priority the process was started with");
    } else if rc != 0 {
        return Err(RosError::Option {
            option: "--rt-priority".into(),
            message: format!(
                "SCHED_FIFO {prio} refused ({}): needs CAP_SYS_NICE, a real-time limit (`ulimit -r {prio}`), or a start under `chrt -f {prio}`",
                std::io::Error::last_os_error()
            ),
        });
    }
    // SAFETY: as above.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        eprintln!(
            "freerotor ros: memory not locked ({}); page faults may delay periods",
            std::io::Error::last_os_error()
        );
    }
    Ok(())
}

/// CPU time the calling thread has run (`CLOCK_THREAD_CPUTIME_ID`), or `None` when the clock is
/// not available.
fn thread_cpu_time() -> Option<Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0 && ts.tv_sec >= 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// Waits for `deadline`: sleeps to shortly before it and yields the last stretch, or (`busy`)
/// spins all the way, so that the CPU never goes idle.
fn wait_until(deadline: Instant, busy: bool) {
    let spin = Duration::from_micros(300);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if busy {
            std::hint::spin_loop();
        } else if left > spin {
            std::thread::sleep(left - spin);
        } else {
            std::thread::yield_now();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn diagnostics(
    sys: &System,
    form: Formulation,
    st: &Stepper,
    ext: &[External],
    s: &Summary,
    stamp: Time,
    h0: &Vector3<f64>,
    rejected_before: u64,
) -> msg::DiagnosticArray {
    let y = st.y();
    let d = sys.diagnostics(form, y);
    let h = Vector3::from(d.momentum_cm);
    let drift = (h - h0).norm() / h0.norm().max(1e-300);
    let mut values = vec![
        kv("time_s", stamp.secs_f64()),
        kv("energy_j", d.total_j()),
        kv("dissipated_work_j", d.dissipated_j),
        kv("angular_momentum_drift", drift),
        kv("rejected_commands", s.rejected.total()),
        kv("missed_periods", s.missed_periods),
        kv("missed_periods_not_running", s.missed_periods_not_running),
    ];
    let res = st.result();
    for (i, n) in res.qp_names.iter().enumerate().filter(|(i, _)| i % 2 == 0) {
        let last = res.qp_status.last().and_then(|r| r.get(i / 2)).copied();
        let status = last
            .flatten()
            .map(|s| s.code().to_string())
            .unwrap_or_else(|| "none".into());
        values.push(kv(&format!("{n}_code"), status));
    }
    let now = Instant::now();
    let mut level = 0u8;
    let mut why = Vec::new();
    let started = stamp.nanos() > 0;
    for e in ext {
        let age = e
            .last_ok
            .map(|t| (now - t).as_secs_f64().to_string())
            .unwrap_or_else(|| "never".into());
        values.push(kv(&format!("{}.command_age_s", e.name), age));
        values.push(kv(&format!("{}.stale", e.name), e.stale));
        values.push(kv(
            &format!("{}.clamped", e.name),
            s.clamped.get(&e.name).copied().unwrap_or(0),
        ));
        // while it lasts: an input that never delivered is an ERROR, a stale one a WARN
        if started && e.last_ok.is_none() {
            level = 2;
            why.push(format!("no command ever received on {}", e.name));
        } else if started && e.stale {
            level = level.max(1);
            why.push(format!("{} stale (zeroed)", e.name));
        }
    }
    for (input, m) in &s.rejected.0 {
        for (r, n) in m {
            values.push(kv(&format!("{input}.rejected.{r}"), n));
        }
    }
    // since the previous diagnostics only: one rejected command does not colour the rest
    if s.rejected.total() > rejected_before {
        level = level.max(1);
        why.push(format!(
            "{} commands rejected",
            s.rejected.total() - rejected_before
        ));
    }
    let message = if level == 0 {
        "ok".to_string()
    } else {
        why.join("; ")
    };
    msg::DiagnosticArray {
        header: header(stamp, ""),
        status: vec![msg::DiagnosticStatus {
            level,
            name: DIAG_NAME.into(),
            message,
            hardware_id: "freerotor".into(),
            values,
        }],
    }
}

const DIAG_NAME: &str = "freerotor: plant";

/// A diagnostic of level ERROR with `message` and nothing else.
fn error_diagnostic(stamp: Time, message: &str) -> msg::DiagnosticArray {
    msg::DiagnosticArray {
        header: header(stamp, ""),
        status: vec![msg::DiagnosticStatus {
            level: 2,
            name: DIAG_NAME.into(),
            message: message.into(),
            hardware_id: "freerotor".into(),
            values: Vec::new(),
        }],
    }
}

/// Writes `trajectory.csv` (time, state, held commands; every number in shortest round-trip
/// form, so the file holds the exact doubles) and `summary.json`.
pub(crate) fn write_results(
    out: &Path,
    sys: &System,
    res: &crate::control::ClosedLoopResult,
    summary: &Summary,
) -> Result<(), RosError> {
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| RosError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut csv = String::from("t_s");
    for n in sys.state_names().iter().chain(&res.command_names) {
        csv.push(',');
        csv.push_str(n);
    }
    csv.push('\n');
    for (i, t) in res.traj.t.iter().enumerate() {
        csv.push_str(&format!("{t:e}"));
        for v in res.traj.y[i].iter().chain(&res.commands[i]) {
            csv.push_str(&format!(",{v:e}"));
        }
        csv.push('\n');
    }
    let p = out.join("trajectory.csv");
    write_atomic(&p, csv.as_bytes()).map_err(io(&p))?;
    let p = out.join("summary.json");
    let json = serde_json::to_string_pretty(summary).expect("summary serializes");
    write_atomic(&p, json.as_bytes()).map_err(io(&p))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::Samples;

    #[test]
    fn samples_keep_the_latest_without_growing() {
        let mut s = Samples::new(4);
        for x in [9.0, 1.0, 2.0, 3.0, 4.0, 5.0] {
            s.push(x);
        }
        assert_eq!(s.v.capacity(), 4);
        // 9 and 1 were replaced by 4 and 5
        let mut v = s.v.clone();
        v.sort_by(f64::total_cmp);
        assert_eq!(v, [2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.spread()[2], 5.0);
        let mut none = Samples::new(0);
        none.push(1.0);
        assert!(none.spread()[0].is_nan());
    }
}

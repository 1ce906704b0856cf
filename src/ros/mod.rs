//! The free-rotor plant as a ROS 2 node (`freerotor ros`), and what an external controller
//! needs to talk to it.
//!
//! This module is the part that does not need DDS: the message layouts ([`msg`]), the plan of
//! a node (topic names after the namespace and the remappings, QoS, which controllers are
//! external: [`Plan`]), and the checks every incoming command passes before it can reach the
//! plant ([`check_wrench`], [`check_array`]). The DDS side (cargo feature `ros2`, through the
//! `ros2-client` crate) is [`node`] for the plant and [`client`] for external controllers.
//! `docs/ros2.md` describes the topics, the two modes and the conventions.

pub mod msg;
pub(crate) mod typehash;

#[cfg(feature = "ros2")]
pub mod client;
#[cfg(feature = "ros2")]
pub mod node;

use serde::Serialize;
use std::collections::BTreeMap;

/// How the plant advances.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// One control period only once the commands for it have arrived; `/clock` published.
    Lockstep,
    /// Paced by the wall clock, holding the last command; a watchdog zeroes stale commands.
    Realtime,
}

/// The clock incoming stamps are compared with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StampClock {
    /// The plant's simulated time (what it publishes on `/clock`; `use_sim_time` nodes).
    Sim,
    /// The system (wall) clock, nanoseconds since the Unix epoch.
    System,
}

/// What happens to a command outside the limits of its input ([`InputLimits`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LimitAction {
    /// Clamped to the limits (counted per input as `clamped`), then held.
    Clamp,
    /// Refused (counted as rejected, reason `out_of_limits`), never held.
    Refuse,
}

/// The limits of one command input. Those the configuration sets (an attitude controller's
/// `max_torque_n_m`, an actuator's `min_n` / `max_n`) are taken from it; the others (the
/// carrier's force, a side without a limit) are ±`--command-bound`.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputLimits {
    /// A wrench: bounds on the magnitudes of the force (N) and of the torque (N m).
    Wrench {
        /// Largest force magnitude, N.
        max_force_n: f64,
        /// Largest torque magnitude, N m.
        max_torque_n_m: f64,
    },
    /// Actuator forces, one range per actuator, N.
    Actuators {
        /// Lower limits, N.
        min_n: Vec<f64>,
        /// Upper limits, N.
        max_n: Vec<f64>,
    },
}

impl InputLimits {
    /// Brings a checked command (`[F; T]` for a wrench, one force per actuator) within the
    /// limits: `Ok(true)` when it was clamped, `Err(OutOfLimits)` when it is outside and the
    /// action is to refuse.
    pub fn apply(&self, cmd: &mut [f64], action: LimitAction) -> Result<bool, Reject> {
        let mut outside = false;
        match self {
            InputLimits::Wrench {
                max_force_n,
                max_torque_n_m,
            } => {
                for (part, max) in cmd.chunks_mut(3).zip([*max_force_n, *max_torque_n_m]) {
                    let mag = part.iter().map(|v| v * v).sum::<f64>().sqrt();
                    if mag > max {
                        outside = true;
                        if action == LimitAction::Clamp {
                            // scaled in two steps: a magnitude near f64::MAX overflows its
                            // square to infinity, so the first step brings it within range
                            let big = part.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                            part.iter_mut().for_each(|v| *v /= big);
                            let unit = part.iter().map(|v| v * v).sum::<f64>().sqrt();
                            part.iter_mut().for_each(|v| *v *= max / unit);
                        }
                    }
                }
            }
            InputLimits::Actuators { min_n, max_n } => {
                for ((v, lo), hi) in cmd.iter_mut().zip(min_n).zip(max_n) {
                    if *v < *lo || *v > *hi {
                        outside = true;
                        *v = v.clamp(*lo, *hi);
                    }
                }
            }
        }
        match (outside, action) {
            (true, LimitAction::Refuse) => Err(Reject::OutOfLimits),
            (o, _) => Ok(o),
        }
    }
}

/// QoS of the published state topics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateQos {
    /// Reliable, volatile, keep last 10 (ROS 2 default).
    Reliable,
    /// ROS 2 sensor-data QoS: best effort, volatile, keep last 5.
    SensorData,
}

/// A topic of the node.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TopicPlan {
    /// Name in the node's code (relative unless it starts with `/`).
    pub key: String,
    /// Fully qualified name after namespace and remapping.
    pub name: String,
    /// ROS 2 type, `package/msg/Type`.
    pub msg_type: String,
    /// `publish` or `subscribe`.
    pub direction: &'static str,
    /// QoS in words.
    pub qos: String,
    /// The type's REP-2011 hash, `RIHS01_…` (what a Jazzy endpoint announces in its user data
    /// as `typehash=RIHS01_…;`).
    pub type_hash: String,
}

/// Errors of the ROS 2 layer.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// A command-line value is invalid.
    #[error("{option}: {message}")]
    Option {
        /// The option.
        option: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The DDS layer failed.
    #[error("ROS 2: {0}")]
    Dds(String),
    /// A lockstep peer did not answer.
    #[error("lockstep: {0}")]
    Timeout(String),
    /// The external controllers were not discovered (either mode).
    #[error("discovery: {0}")]
    Discovery(String),
    /// A command topic's publishers offer a QoS its reader cannot match.
    #[error("QoS mismatch: {0}")]
    QosMismatch(String),
    /// The plant cannot go on (a divergence, the singularity guard, an integrator failure).
    #[error("the plant cannot go on: {0}")]
    Stopped(String),
    /// The closed loop failed.
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    /// Writing the outputs failed.
    #[error("cannot write `{path}`: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

fn opt_err(option: &str, message: impl Into<String>) -> RosError {
    RosError::Option {
        option: option.to_string(),
        message: message.into(),
    }
}

/// Whether `s` is a valid ROS 2 name token (`[A-Za-z_][A-Za-z0-9_]*`, no `__`).
pub(crate) fn is_token(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && s.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        && !s.contains("__")
}

/// A body or damper name made a ROS 2 name token: characters outside `[A-Za-z0-9_]` become
/// `_`, a leading digit gets a `_` before it.
pub(crate) fn token_of(name: &str) -> String {
    let mut t: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    while t.contains("__") {
        t = t.replace("__", "_");
    }
    if t.is_empty() || t.starts_with(|c: char| c.is_ascii_digit()) {
        t.insert(0, 'n');
    }
    t
}

/// Checks a namespace (`/` or `/a/b`).
pub fn check_namespace(ns: &str) -> Result<String, RosError> {
    if ns == "/" {
        return Ok(ns.to_string());
    }
    let body = ns.strip_prefix('/').unwrap_or(ns);
    let body = body.strip_suffix('/').unwrap_or(body);
    if body.split('/').all(is_token) {
        Ok(format!("/{body}"))
    } else {
        Err(opt_err(
            "--namespace",
            format!(
                "`{ns}` is not a ROS 2 namespace: `/` or `/a/b` with tokens [A-Za-z_][A-Za-z0-9_]*"
            ),
        ))
    }
}

/// Parses `FROM:=TO` remappings.
pub fn parse_remaps(remaps: &[String]) -> Result<BTreeMap<String, String>, RosError> {
    let mut out = BTreeMap::new();
    for r in remaps {
        let (from, to) = r.split_once(":=").ok_or_else(|| {
            opt_err(
                "--remap",
                format!("`{r}`: expected FROM:=TO, e.g. joint_states:=/plant/joints"),
            )
        })?;
        for part in [from, to] {
            let body = part.trim_start_matches('/');
            if body.is_empty() || !body.split('/').all(is_token) {
                return Err(opt_err(
                    "--remap",
                    format!("`{r}`: `{part}` is not a topic name (tokens [A-Za-z_][A-Za-z0-9_]* joined by `/`)"),
                ));
            }
        }
        out.insert(from.to_string(), to.to_string());
    }
    Ok(out)
}

/// Resolves a topic key under a namespace, then applies the remappings (matched on the key or
/// on the resolved name).
pub fn resolve(key: &str, namespace: &str, remaps: &BTreeMap<String, String>) -> String {
    let full = |k: &str| {
        if k.starts_with('/') {
            k.to_string()
        } else if namespace == "/" {
            format!("/{k}")
        } else {
            format!("{namespace}/{k}")
        }
    };
    let resolved = full(key);
    match remaps.get(key).or_else(|| remaps.get(&resolved)) {
        Some(to) => full(to),
        None => resolved,
    }
}

/// The topic keys of a system: per body `<body>/imu` and `<body>/odom`, and the shared ones.
pub mod keys {
    /// Generalized state (`sensor_msgs/msg/JointState`: coordinates and rates of every body).
    pub const STATE: &str = "state";
    /// Relative coordinates between connected bodies.
    pub const JOINTS: &str = "joint_states";
    /// Simulated time.
    pub const CLOCK: &str = "/clock";
    /// Diagnostics.
    pub const DIAGNOSTICS: &str = "/diagnostics";
    /// World → body transforms.
    pub const TF: &str = "/tf";
    /// External wrench on the carrier.
    pub const WRENCH: &str = "cmd/wrench";
    /// IMU of a body.
    pub fn imu(body: &str) -> String {
        format!("{}/imu", super::token_of(body))
    }
    /// Odometry of a body.
    pub fn odom(body: &str) -> String {
        format!("{}/odom", super::token_of(body))
    }
    /// Actuator forces of a damper.
    pub fn damper(name: &str) -> String {
        format!("cmd/{}", super::token_of(name))
    }
}

/// Everything the node will do, resolved from the configuration and the command line; printed
/// by `freerotor ros --check`.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    /// Node name.
    pub node_name: String,
    /// Namespace.
    pub namespace: String,
    /// Mode.
    pub mode: Mode,
    /// Control (publishing) rate, Hz.
    pub rate_hz: f64,
    /// Simulated duration, s (infinite: until stopped).
    pub duration_s: f64,
    /// DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// DDS restricted to the loopback interface (`ROS_LOCALHOST_ONLY=1` or
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`).
    pub localhost_only: bool,
    /// Built-in controllers that run in the plant.
    pub builtin: Vec<String>,
    /// Controllers whose commands come over ROS 2.
    pub external: Vec<String>,
    /// The same controllers by what they are (the attitude controller's wrench, or damper `i`
    /// of the `[control]` section), in the order of [`Plan::external`].
    pub external_ids: Vec<crate::control::ControllerId>,
    /// Age after which a held external command is zeroed (real time), s.
    pub stale_after_s: f64,
    /// Stamps older than this are rejected, s.
    pub max_stamp_age_s: f64,
    /// Stamps further ahead than this are rejected, s.
    pub max_stamp_lead_s: f64,
    /// Clock the stamps are compared with.
    pub stamp_clock: StampClock,
    /// Real time: spin between periods instead of sleeping.
    pub busy_wait: bool,
    /// Commands outside their input's limits: clamped or refused.
    pub out_of_limits: LimitAction,
    /// The limits of each command input, by resolved topic name.
    pub limits: BTreeMap<String, InputLimits>,
    /// Covariances of the published measurements, from the configuration's sensor noise.
    pub covariance: Covariance,
    /// Header stamps of the published messages.
    pub header_stamps: StampClock,
    /// The SROS 2 enclave of the participant (`/`: the default, none); a Jazzy participant
    /// announces it in its user data as `enclave=/;`.
    pub enclave: String,
    /// Topics.
    pub topics: Vec<TopicPlan>,
}

impl Plan {
    /// The resolved name of a topic key.
    pub fn topic(&self, key: &str) -> &str {
        self.topics
            .iter()
            .find(|t| t.key == key)
            .map(|t| t.name.as_str())
            .unwrap_or("")
    }
}

/// Variances of the published measurements (the diagonals of the messages' covariances), from
/// the sensor model's noise (its standard deviations, squared). A zero noise (an exact
/// measurement) is published as [`Covariance::EXACT`], not 0: `sensor_msgs/msg/Imu` reads an
/// all-zero covariance as "unknown". A field the sensor model does not measure (the IMU's
/// linear acceleration) is published with the `-1` "not provided" convention.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Covariance {
    /// Attitude, rad².
    pub attitude_rad2: f64,
    /// Angular rate, rad²/s².
    pub rate_rad2_s2: f64,
    /// Displacement, m².
    pub displacement_m2: f64,
    /// Velocity, m²/s².
    pub velocity_m2_s2: f64,
}

impl Covariance {
    /// The variance published for an exact measurement.
    pub const EXACT: f64 = 1e-30;

    /// From the sensor noise of a control specification (none: exact).
    pub fn of(noise: Option<&crate::control::sensor::NoiseSpec>) -> Self {
        let v = |sd: f64| (sd * sd).max(Self::EXACT);
        match noise {
            Some(n) => Self {
                attitude_rad2: v(n.attitude_rad),
                rate_rad2_s2: v(n.rate_rad_s),
                displacement_m2: v(n.displacement_m),
                velocity_m2_s2: v(n.velocity_m_s),
            },
            None => Self {
                attitude_rad2: Self::EXACT,
                rate_rad2_s2: Self::EXACT,
                displacement_m2: Self::EXACT,
                velocity_m2_s2: Self::EXACT,
            },
        }
    }

    /// A row-major `n × n` matrix with `diag` on its diagonal.
    pub fn diagonal<const N: usize>(diag: &[f64]) -> [f64; N] {
        let n = diag.len();
        let mut m = [0.0; N];
        for (i, d) in diag.iter().enumerate() {
            m[i * n + i] = *d;
        }
        m
    }

    /// The `-1` "not provided" 3 × 3 covariance of `sensor_msgs/msg/Imu`.
    pub const NOT_PROVIDED: [f64; 9] = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
}

/// Reads `ROS_DOMAIN_ID` (0 when unset) and whether discovery is restricted to localhost.
pub fn ros_env() -> Result<(u16, bool), RosError> {
    let domain = match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or_else(|| {
                opt_err(
                    "ROS_DOMAIN_ID",
                    format!("`{s}`: expected an integer in 0..=232"),
                )
            })?,
        _ => 0,
    };
    let localhost = std::env::var("ROS_LOCALHOST_ONLY")
        .map(|v| v.trim() == "1")
        .unwrap_or(false)
        || std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .map(|v| v.trim().eq_ignore_ascii_case("LOCALHOST"))
            .unwrap_or(false);
    Ok((domain, localhost))
}

/// Why an incoming command was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reject {
    /// A NaN or infinite value.
    NonFinite,
    /// An array of the wrong length.
    WrongLength,
    /// A stamp ahead of the plant's clock by more than the allowed lead.
    FromFuture,
    /// A stamp older than the allowed age.
    TooOld,
    /// A wrench in a frame other than `world` or the carrier's.
    UnknownFrame,
    /// Outside the input's limits, refused (`--out-of-limits refuse`).
    OutOfLimits,
}

impl Reject {
    /// All reasons, in report order.
    pub const ALL: [Reject; 6] = [
        Reject::NonFinite,
        Reject::WrongLength,
        Reject::FromFuture,
        Reject::TooOld,
        Reject::UnknownFrame,
        Reject::OutOfLimits,
    ];

    /// Snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            Reject::NonFinite => "non_finite",
            Reject::WrongLength => "wrong_length",
            Reject::FromFuture => "from_future",
            Reject::TooOld => "too_old",
            Reject::UnknownFrame => "unknown_frame",
            Reject::OutOfLimits => "out_of_limits",
        }
    }
}

/// Limits for stamps, in nanoseconds of the stamp clock.
#[derive(Clone, Copy, Debug)]
pub struct StampLimits {
    /// Oldest accepted age.
    pub max_age_ns: i64,
    /// Largest accepted lead.
    pub max_lead_ns: i64,
}

/// Checks a wrench command against the plant's clock `now_ns`; returns
/// `[F; T]` in inertial (world) axes. `carrier_frame` is the carrier's frame id, `r_carrier`
/// its world → body rotation (a wrench given in body axes is turned into world axes).
pub fn check_wrench(
    m: &msg::WrenchStamped,
    now_ns: i64,
    limits: StampLimits,
    carrier_frame: &str,
    r_carrier: &nalgebra::Matrix3<f64>,
) -> Result<[f64; 6], Reject> {
    let f = m.wrench.force.to_array();
    let t = m.wrench.torque.to_array();
    if f.iter().chain(&t).any(|v| !v.is_finite()) {
        return Err(Reject::NonFinite);
    }
    let stamp = m.header.stamp.nanos();
    if stamp > now_ns + limits.max_lead_ns {
        return Err(Reject::FromFuture);
    }
    if stamp < now_ns - limits.max_age_ns {
        return Err(Reject::TooOld);
    }
    let frame = m.header.frame_id.trim_start_matches('/');
    let (f, t) = if frame.is_empty() || frame == "world" {
        (nalgebra::Vector3::from(f), nalgebra::Vector3::from(t))
    } else if frame == carrier_frame {
        let rt = r_carrier.transpose();
        (
            rt * nalgebra::Vector3::from(f),
            rt * nalgebra::Vector3::from(t),
        )
    } else {
        return Err(Reject::UnknownFrame);
    };
    Ok([f.x, f.y, f.z, t.x, t.y, t.z])
}

/// Checks an actuator-force command of a damper with `n` actuators.
pub fn check_array(m: &msg::Float64MultiArray, n: usize) -> Result<Vec<f64>, Reject> {
    if m.data.len() != n {
        return Err(Reject::WrongLength);
    }
    if m.data.iter().any(|v| !v.is_finite()) {
        return Err(Reject::NonFinite);
    }
    Ok(m.data.clone())
}

/// Rejected commands, per input and reason.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RejectCounts(pub BTreeMap<String, BTreeMap<&'static str, u64>>);

impl RejectCounts {
    /// Counts one rejection.
    pub fn add(&mut self, input: &str, r: Reject) {
        *self
            .0
            .entry(input.to_string())
            .or_default()
            .entry(r.name())
            .or_default() += 1;
    }

    /// Total over every input and reason.
    pub fn total(&self) -> u64 {
        self.0.values().flat_map(|m| m.values()).sum()
    }
}

/// Settings of the plant node, as `freerotor ros` takes them from its command line; the
/// defaults are the command's.
#[derive(Clone, Debug, PartialEq)]
pub struct RosOptions {
    /// Lockstep (deterministic, waits for each period's commands) or real time (wall clock).
    pub mode: Mode,
    /// Control rate, Hz: one state publication and one command per period; `None`: the
    /// fastest controller of the configuration, else 1000.
    pub rate_hz: Option<f64>,
    /// Simulated time, s (infinite: until stopped); `None`: the configuration's duration.
    pub duration_s: Option<f64>,
    /// Node name (a ROS 2 token).
    pub node_name: String,
    /// Namespace of the node's relative topics (`/` or `/a/b`).
    pub namespace: String,
    /// Topic remappings `FROM:=TO`.
    pub remaps: Vec<String>,
    /// Built-in controllers switched off, their commands taken over ROS 2: `attitude`, a
    /// damper's name, or `all`.
    pub external: Vec<String>,
    /// QoS of the published state topics (the generalized `state` topic stays reliable).
    pub state_qos: StateQos,
    /// Real time: a held external command older than this is zeroed (watchdog), s.
    pub stale_after_s: f64,
    /// Command stamps older than this are rejected, s.
    pub max_stamp_age_s: f64,
    /// Command stamps ahead of the plant's clock by more than this are rejected, s.
    pub max_stamp_lead_s: f64,
    /// Clock the command stamps are compared with.
    pub stamp_clock: StampClock,
    /// Commands outside their input's limits: clamped or refused.
    pub out_of_limits: LimitAction,
    /// Header stamps of the published messages in real time: the simulated time (as
    /// `/clock`) or the system clock's; lockstep stamps simulated time.
    pub header_stamps: StampClock,
    /// The bound of every command component the configuration does not limit (the carrier's
    /// force, a torque or an actuator side without a limit), N or N m.
    pub command_bound: f64,
    /// Time to wait for the external controllers to be discovered and (lockstep) for each
    /// period's commands, s.
    pub timeout_s: f64,
    /// Real time: SCHED_FIFO priority (1-99) of the stepping thread; `None`: normal policy.
    pub rt_priority: Option<i32>,
    /// Real time: wait for each period by spinning instead of sleeping.
    pub busy_wait: bool,
    /// Folder for the trajectory (CSV) and the run summary (JSON).
    pub out: std::path::PathBuf,
}

impl Default for RosOptions {
    fn default() -> Self {
        Self {
            mode: Mode::Lockstep,
            rate_hz: None,
            duration_s: None,
            node_name: "freerotor_plant".into(),
            namespace: "/".into(),
            remaps: Vec::new(),
            external: Vec::new(),
            state_qos: StateQos::Reliable,
            stale_after_s: 0.05,
            max_stamp_age_s: 0.5,
            max_stamp_lead_s: 0.001,
            stamp_clock: StampClock::Sim,
            out_of_limits: LimitAction::Clamp,
            header_stamps: StampClock::Sim,
            command_bound: 1e4,
            timeout_s: 30.0,
            rt_priority: None,
            busy_wait: false,
            out: "out/ros".into(),
        }
    }
}

/// The plan of the plant node for a system, its control specification and the command line.
pub fn plan(
    sys: &crate::model::system::System,
    spec: Option<&crate::config::control::ControlSpec>,
    default_duration_s: f64,
    options: &RosOptions,
) -> Result<Plan, RosError> {
    let namespace = check_namespace(&options.namespace)?;
    if !is_token(&options.node_name) {
        return Err(opt_err(
            "--node-name",
            format!("`{}`: a token [A-Za-z_][A-Za-z0-9_]*", options.node_name),
        ));
    }
    let remaps = parse_remaps(&options.remaps)?;
    use crate::control::ControllerId;
    let dampers: Vec<&str> = spec
        .map(|s| s.dampers.iter().map(|d| d.name.as_str()).collect())
        .unwrap_or_default();
    // each name resolved once to the controller it is
    let resolve_name = |e: &str| -> Result<ControllerId, RosError> {
        let damper = dampers.iter().position(|d| *d == e);
        match (e == "attitude", damper) {
            (true, Some(_)) => Err(opt_err(
                "--external",
                "`attitude` names both the attitude controller and a damper named `attitude`; \
                 rename the damper in the [control] section"
                    .to_string(),
            )),
            (true, None) => Ok(ControllerId::Attitude),
            (false, Some(i)) => Ok(ControllerId::Damper(i)),
            (false, None) => Err(opt_err(
                "--external",
                format!(
                    "`{e}` names no controller; allowed: attitude, all{}",
                    dampers.iter().map(|d| format!(", {d}")).collect::<String>()
                ),
            )),
        }
    };
    let mut external_ids: Vec<ControllerId> = Vec::new();
    for e in &options.external {
        if e == "all" {
            external_ids.push(ControllerId::Attitude);
            external_ids.extend((0..dampers.len()).map(ControllerId::Damper));
        } else {
            external_ids.push(resolve_name(e)?);
        }
    }
    external_ids.sort();
    external_ids.dedup();
    let name = |id: ControllerId| match id {
        ControllerId::Attitude => "attitude".to_string(),
        ControllerId::Damper(i) => dampers[i].to_string(),
    };
    let external: Vec<String> = external_ids.iter().map(|&id| name(id)).collect();
    let builtin: Vec<String> = spec
        .map(|s| s.controller_ids())
        .unwrap_or_default()
        .into_iter()
        .filter(|id| !external_ids.contains(id))
        .map(name)
        .collect();
    let fastest = spec
        .map(|s| {
            s.attitude
                .iter()
                .map(|a| a.rate_hz)
                .chain(s.dampers.iter().map(|d| d.rate_hz))
                .fold(0.0, f64::max)
        })
        .filter(|r| *r > 0.0)
        .unwrap_or(1000.0);
    let rate_hz = options.rate_hz.unwrap_or(fastest);
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 100_000.0) {
        return Err(opt_err(
            "--rate",
            format!("{rate_hz}: allowed 0 < rate <= 100000 Hz"),
        ));
    }
    let duration_s = options.duration_s.unwrap_or(default_duration_s);
    if duration_s.is_nan() || duration_s <= 0.0 {
        return Err(opt_err(
            "--duration",
            format!("{duration_s}: allowed > 0 s (or inf)"),
        ));
    }
    if duration_s.is_infinite() && options.mode == Mode::Lockstep && external.is_empty() {
        return Err(opt_err(
            "--duration",
            "inf in lockstep with no external controller would run flat out forever; give a duration",
        ));
    }
    for (opt, v) in [
        ("--stale-after", options.stale_after_s),
        ("--max-stamp-age", options.max_stamp_age_s),
        ("--timeout", options.timeout_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(opt_err(opt, format!("{v}: allowed > 0 s")));
        }
    }
    if let Some(p) = options.rt_priority {
        if !(1..=99).contains(&p) {
            return Err(opt_err("--rt-priority", format!("{p}: allowed 1..=99")));
        }
        if options.busy_wait {
            return Err(opt_err(
                "--busy-wait",
                "not with --rt-priority: the kernel throttles a SCHED_FIFO thread that never sleeps (50 ms of every second by default)",
            ));
        }
    }
    let bound = options.command_bound;
    if !(bound.is_finite() && bound > 0.0) {
        return Err(opt_err(
            "--command-bound",
            format!("{bound}: allowed a finite value > 0 (N, N m)"),
        ));
    }
    if options.header_stamps == StampClock::System && options.mode == Mode::Lockstep {
        return Err(opt_err(
            "--header-stamps",
            "system: only in real time (a lockstep period has no wall-clock instant); allowed in lockstep: sim",
        ));
    }
    if !(options.max_stamp_lead_s.is_finite() && options.max_stamp_lead_s >= 0.0) {
        return Err(opt_err(
            "--max-stamp-lead",
            format!("{}: allowed >= 0 s", options.max_stamp_lead_s),
        ));
    }
    let (domain_id, localhost_only) = ros_env()?;
    let state_qos = match options.state_qos {
        StateQos::Reliable => "reliable, volatile, keep last 10",
        StateQos::SensorData => "best effort, volatile, keep last 5 (sensor data)",
    };
    let reliable = "reliable, volatile, keep last 10";
    let mut topics = Vec::new();
    let mut push = |key: String, ty: &str, dir: &'static str, qos: &str| {
        topics.push(TopicPlan {
            name: resolve(&key, &namespace, &remaps),
            key,
            msg_type: ty.to_string(),
            direction: dir,
            qos: qos.to_string(),
            type_hash: typehash::type_hash(ty).unwrap_or_default(),
        });
    };
    for b in &sys.bodies {
        push(
            keys::imu(&b.name),
            "sensor_msgs/msg/Imu",
            "publish",
            state_qos,
        );
        push(
            keys::odom(&b.name),
            "nav_msgs/msg/Odometry",
            "publish",
            state_qos,
        );
    }
    push(
        keys::JOINTS.into(),
        "sensor_msgs/msg/JointState",
        "publish",
        state_qos,
    );
    push(
        keys::STATE.into(),
        "sensor_msgs/msg/JointState",
        "publish",
        reliable,
    );
    push(
        keys::CLOCK.into(),
        "rosgraph_msgs/msg/Clock",
        "publish",
        reliable,
    );
    push(
        keys::DIAGNOSTICS.into(),
        "diagnostic_msgs/msg/DiagnosticArray",
        "publish",
        reliable,
    );
    push(
        keys::TF.into(),
        "tf2_msgs/msg/TFMessage",
        "publish",
        reliable,
    );
    for (e, id) in external.iter().zip(&external_ids) {
        if *id == ControllerId::Attitude {
            push(
                keys::WRENCH.into(),
                "geometry_msgs/msg/WrenchStamped",
                "subscribe",
                reliable,
            );
        } else {
            push(
                keys::damper(e),
                "std_msgs/msg/Float64MultiArray",
                "subscribe",
                reliable,
            );
        }
    }
    let within = |v: f64| v.clamp(-bound, bound);
    let mut limits = BTreeMap::new();
    for (e, id) in external.iter().zip(&external_ids) {
        if *id == ControllerId::Attitude {
            let torque = spec
                .and_then(|s| s.attitude.as_ref())
                .map(|a| a.max_torque_n_m)
                .unwrap_or(f64::INFINITY);
            limits.insert(
                resolve(keys::WRENCH, &namespace, &remaps),
                InputLimits::Wrench {
                    max_force_n: bound,
                    max_torque_n_m: within(torque),
                },
            );
        } else if let Some(d) = spec.and_then(|s| s.dampers.iter().find(|d| &d.name == e)) {
            limits.insert(
                resolve(&keys::damper(e), &namespace, &remaps),
                InputLimits::Actuators {
                    min_n: d.actuators.iter().map(|a| within(a.min_n)).collect(),
                    max_n: d.actuators.iter().map(|a| within(a.max_n)).collect(),
                },
            );
        }
    }
    let mut seen = BTreeMap::new();
    for t in &topics {
        if let Some(k) = seen.insert(t.name.clone(), t.key.clone()) {
            // two bodies whose names make the same token, or a remapping onto a taken name
            let bodies: Vec<&str> = sys
                .bodies
                .iter()
                .map(|b| b.name.as_str())
                .filter(|b| t.key.starts_with(&format!("{}/", token_of(b))))
                .collect();
            if bodies.len() > 1 {
                return Err(opt_err(
                    "[[body]] name",
                    format!(
                        "bodies {} all become the ROS 2 name token `{}` (characters outside \
                         [A-Za-z0-9_] turn into `_`), so their topics collide on `{}`; rename one",
                        bodies
                            .iter()
                            .map(|b| format!("`{b}`"))
                            .collect::<Vec<_>>()
                            .join(", "),
                        token_of(bodies[0]),
                        t.name
                    ),
                ));
            }
            return Err(opt_err(
                "--remap",
                format!("`{}` and `{}` both resolve to `{}`", k, t.key, t.name),
            ));
        }
    }
    Ok(Plan {
        node_name: options.node_name.clone(),
        namespace,
        mode: options.mode,
        rate_hz,
        duration_s,
        domain_id,
        localhost_only,
        builtin,
        external,
        external_ids,
        stale_after_s: options.stale_after_s,
        max_stamp_age_s: options.max_stamp_age_s,
        max_stamp_lead_s: options.max_stamp_lead_s,
        stamp_clock: options.stamp_clock,
        busy_wait: options.busy_wait,
        out_of_limits: options.out_of_limits,
        limits,
        covariance: Covariance::of(spec.map(|s| &s.noise)),
        header_stamps: options.header_stamps,
        enclave: "/".into(),
        topics,
    })
}

/// The plant's channels for a plan: the built-in controllers of `spec` in the order of
/// [`crate::control::closed_loop::channels`] (so their noise seeds are those of an in-process
/// run), the attitude controller replaced by a held wrench when it is external, external
/// dampers at the plan's rate; when nothing samples at the plan's rate a zero wrench keeps the
/// period grid. Returns the channels and which are external.
pub fn plant_channels(
    spec: Option<&crate::config::control::ControlSpec>,
    plan: &Plan,
) -> Result<(Vec<crate::control::closed_loop::Channel>, Vec<bool>), RosError> {
    use crate::control::closed_loop::{channels, Channel};
    use crate::control::external::HeldWrench;
    use crate::control::sensor::Sensor;
    let held = |carrier: crate::model::body::BodyId| {
        let c = HeldWrench::new("wrench", plan.rate_hz, carrier);
        Channel {
            sensor: Sensor::new(carrier, Vec::new(), Default::default(), 0),
            controller: Box::new(c),
        }
    };
    let Some(spec) = spec else {
        let ext = plan
            .external_ids
            .contains(&crate::control::ControllerId::Attitude);
        return Ok((
            vec![held(crate::model::body::BodyId::from_index(0))],
            vec![ext],
        ));
    };
    let mut spec = spec.clone();
    use crate::control::ControllerId;
    for (i, d) in spec.dampers.iter_mut().enumerate() {
        if plan.external_ids.contains(&ControllerId::Damper(i)) {
            d.rate_hz = plan.rate_hz;
        }
    }
    let ext_att = plan.external_ids.contains(&ControllerId::Attitude);
    let mut ch = channels(&spec)?;
    let mut external = Vec::with_capacity(ch.len());
    let mut k = 0;
    if spec.attitude.is_some() {
        if ext_att {
            ch[0] = held(spec.carrier);
        }
        external.push(ext_att);
        k = 1;
    }
    for i in 0..spec.dampers.len() {
        external.push(plan.external_ids.contains(&ControllerId::Damper(i)));
        k += 1;
    }
    debug_assert_eq!(k, ch.len());
    if spec.attitude.is_none() && ext_att {
        ch.insert(0, held(spec.carrier));
        external.insert(0, true);
    }
    let on_grid = ch
        .iter()
        .any(|c| (c.controller.rate_hz() - plan.rate_hz).abs() <= 1e-9 * plan.rate_hz);
    if !on_grid || ch.is_empty() {
        ch.push(held(spec.carrier));
        external.push(false);
    }
    Ok((ch, external))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn external_controllers_resolve_to_what_they_are_not_to_a_reserved_name() {
        let (cfg, spec) = crate::config::control::load_with_control(std::path::Path::new(
            "config/closed_loop_case2.toml",
        ))
        .unwrap();
        let (sys, mut spec) = (cfg.system.unwrap(), spec.unwrap());
        spec.dampers[0].name = "attitude".into();
        let with = |ext: &[&str]| RosOptions {
            external: ext.iter().map(|e| e.to_string()).collect(),
            ..RosOptions::default()
        };
        // a damper named `attitude` beside the attitude controller: `--external attitude` is
        // ambiguous and refused with the reason; `all` takes both, each on its own topic
        let e = plan(&sys, Some(&spec), 1.0, &with(&["attitude"])).unwrap_err();
        assert!(e.to_string().contains("rename the damper"), "{e}");
        let p = plan(&sys, Some(&spec), 1.0, &with(&["all"])).unwrap();
        use crate::control::ControllerId;
        assert_eq!(
            p.external_ids,
            [ControllerId::Attitude, ControllerId::Damper(0)]
        );
        assert!(p.builtin.is_empty());
        let (ch, ext) = plant_channels(Some(&spec), &p).unwrap();
        assert_eq!(ext[..2], [true, true]);
        assert!(ch.len() >= 2);
        // a damper by its name
        spec.attitude = None;
        spec.dampers[0].name = "centre".into();
        let p = plan(&sys, Some(&spec), 1.0, &with(&["centre"])).unwrap();
        assert_eq!(p.external_ids, [ControllerId::Damper(0)]);
    }

    #[test]
    fn names_resolve_under_namespace_and_remaps() {
        let r =
            parse_remaps(&["joint_states:=joints".into(), "/clock:=/sim/clock".into()]).unwrap();
        assert_eq!(resolve("body1/imu", "/", &r), "/body1/imu");
        assert_eq!(resolve("body1/imu", "/sc", &r), "/sc/body1/imu");
        assert_eq!(resolve("joint_states", "/sc", &r), "/sc/joints");
        assert_eq!(resolve("/clock", "/sc", &r), "/sim/clock");
        assert!(parse_remaps(&["a=b".into()]).is_err());
        assert!(parse_remaps(&["a:=b c".into()]).is_err());
        assert_eq!(check_namespace("sc/").unwrap(), "/sc");
        assert!(check_namespace("/1x").is_err());
        assert_eq!(token_of("kt_x+"), "kt_x_");
        assert_eq!(token_of("2nd body"), "n2nd_body");
    }

    #[test]
    fn malformed_commands_are_rejected() {
        let lim = StampLimits {
            max_age_ns: 500_000_000,
            max_lead_ns: 1_000_000,
        };
        let r = nalgebra::Matrix3::identity();
        let mut w = msg::WrenchStamped::default();
        w.header.stamp = msg::Time::from_nanos(2_000_000_000);
        let now = 2_000_000_000;
        assert!(check_wrench(&w, now, lim, "body1", &r).is_ok());
        w.wrench.torque.y = f64::NAN;
        assert_eq!(
            check_wrench(&w, now, lim, "body1", &r),
            Err(Reject::NonFinite)
        );
        w.wrench.torque.y = 0.0;
        w.wrench.force.x = f64::INFINITY;
        assert_eq!(
            check_wrench(&w, now, lim, "body1", &r),
            Err(Reject::NonFinite)
        );
        w.wrench.force.x = 1.0;
        w.header.stamp = msg::Time::from_nanos(now + 2_000_000);
        assert_eq!(
            check_wrench(&w, now, lim, "body1", &r),
            Err(Reject::FromFuture)
        );
        w.header.stamp = msg::Time::from_nanos(now - 600_000_000);
        assert_eq!(check_wrench(&w, now, lim, "body1", &r), Err(Reject::TooOld));
        w.header.stamp = msg::Time::from_nanos(now);
        w.header.frame_id = "elsewhere".into();
        assert_eq!(
            check_wrench(&w, now, lim, "body1", &r),
            Err(Reject::UnknownFrame)
        );
        let a = msg::Float64MultiArray::vector("actuator", vec![1.0, 2.0, 3.0]);
        assert_eq!(check_array(&a, 4), Err(Reject::WrongLength));
        assert_eq!(check_array(&a, 3), Ok(vec![1.0, 2.0, 3.0]));
        let b = msg::Float64MultiArray::vector("actuator", vec![1.0, f64::NAN, 3.0]);
        assert_eq!(check_array(&b, 3), Err(Reject::NonFinite));
    }

    #[test]
    fn commands_outside_the_limits_are_clamped_or_refused() {
        let w = InputLimits::Wrench {
            max_force_n: 10.0,
            max_torque_n_m: 2.0,
        };
        let mut c = [1e300, 0.0, -1e300, 0.0, 0.0, 1.0];
        assert_eq!(w.apply(&mut c, LimitAction::Clamp), Ok(true));
        let f = (c[0] * c[0] + c[2] * c[2]).sqrt();
        assert!(
            (f - 10.0).abs() < 1e-12 && (c[0] + c[2]).abs() < 1e-12,
            "{c:?}"
        );
        assert_eq!(c[5], 1.0, "the torque within its limit is kept");
        let mut c = [0.0, 0.0, 0.0, 0.0, 3.0, 4.0];
        assert_eq!(
            w.apply(&mut c, LimitAction::Refuse),
            Err(Reject::OutOfLimits)
        );
        assert_eq!(w.apply(&mut c, LimitAction::Clamp), Ok(true));
        assert!((c[4] - 1.2).abs() < 1e-15 && (c[5] - 1.6).abs() < 1e-15);
        let a = InputLimits::Actuators {
            min_n: vec![-50.0, -50.0],
            max_n: vec![50.0, 20.0],
        };
        let mut u = [1e6, -10.0];
        assert_eq!(a.apply(&mut u, LimitAction::Clamp), Ok(true));
        assert_eq!(u, [50.0, -10.0]);
        let mut u = [10.0, -10.0];
        assert_eq!(a.apply(&mut u, LimitAction::Refuse), Ok(false));
        assert_eq!(u, [10.0, -10.0]);
        let mut u = [10.0, 21.0];
        assert_eq!(
            a.apply(&mut u, LimitAction::Refuse),
            Err(Reject::OutOfLimits)
        );
    }

    #[test]
    fn a_body_frame_wrench_turns_into_world_axes() {
        let lim = StampLimits {
            max_age_ns: 1,
            max_lead_ns: 1,
        };
        // body frame turned by +90 deg about z: world x is body -y
        let r = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            0.5 * std::f64::consts::PI,
        )
        .matrix()
        .transpose();
        let mut w = msg::WrenchStamped::default();
        w.header.frame_id = "body1".into();
        w.wrench.force.x = 1.0;
        let out = check_wrench(&w, 0, lim, "body1", &r).unwrap();
        assert!((out[0] - 0.0).abs() < 1e-15 && (out[1] - 1.0).abs() < 1e-15);
    }
}

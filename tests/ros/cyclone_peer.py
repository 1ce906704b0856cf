"""A ROS 2 peer of the freerotor plant on an independent DDS implementation: Eclipse Cyclone DDS
through its Python binding (`cyclonedds` on PyPI), message types written here from the ROS 2
`.msg` definitions as IDL dataclasses (DDS type names after the ROS 2 convention,
`pkg::msg::dds_::Type_`, topics `rt/<name>`).

Run by tests/ros/main.rs inside the loopback-only network namespace, never outside it. One
scenario a run, chosen by the first argument; the report is one JSON object on standard output.

  realtime PLANT_PID SECONDS   read and decode every topic, send good commands and bad ones
                               (non-finite, huge, out of limits, wrong length, future, past,
                               unknown frame) for SECONDS, then SIGTERM the plant and time
                               until its participant is seen leaving
  relay SECONDS                lockstep: take the example controller's commands from /ctl/...,
                               stamp each wrench with this node's ROS time (the latest /clock,
                               as a use_sim_time node's now()), publish them on /cmd/...
  best_effort SECONDS          publish the commands best effort; record /diagnostics
  inputs SECONDS               wrenches for the first half only, no actuator array ever;
                               record /diagnostics
  diverge SECONDS              send a wrench of 1e300 N (the plant bounded only by
                               --command-bound 1e300); record /diagnostics
"""

import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant
from cyclonedds.core import InstanceState, Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


# builtin_interfaces/Time, std_msgs/Header
@dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time
    frame_id: str


# rosgraph_msgs/Clock
@dataclass
class Clock(IdlStruct, typename=ros("rosgraph_msgs", "Clock")):
    clock: Time


# geometry_msgs
@dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: float64
    y: float64
    z: float64


@dataclass
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class Twist(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename=ros("geometry_msgs", "TwistWithCovariance")):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Wrench(IdlStruct, typename=ros("geometry_msgs", "Wrench")):
    force: Vector3
    torque: Vector3


@dataclass
class WrenchStamped(IdlStruct, typename=ros("geometry_msgs", "WrenchStamped")):
    header: Header
    wrench: Wrench


# geometry_msgs/Transform(Stamped), tf2_msgs/TFMessage
@dataclass
class Transform(IdlStruct, typename=ros("geometry_msgs", "Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename=ros("geometry_msgs", "TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename=ros("tf2_msgs", "TFMessage")):
    transforms: sequence[TransformStamped]


# sensor_msgs, nav_msgs
@dataclass
class Imu(IdlStruct, typename=ros("sensor_msgs", "Imu")):
    header: Header
    orientation: Quaternion
    orientation_covariance: array[float64, 9]
    angular_velocity: Vector3
    angular_velocity_covariance: array[float64, 9]
    linear_acceleration: Vector3
    linear_acceleration_covariance: array[float64, 9]


@dataclass
class JointState(IdlStruct, typename=ros("sensor_msgs", "JointState")):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class Odometry(IdlStruct, typename=ros("nav_msgs", "Odometry")):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


# diagnostic_msgs
@dataclass
class KeyValue(IdlStruct, typename=ros("diagnostic_msgs", "KeyValue")):
    key: str
    value: str


@dataclass
class DiagnosticStatus(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticStatus")):
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclass
class DiagnosticArray(IdlStruct, typename=ros("diagnostic_msgs", "DiagnosticArray")):
    header: Header
    status: sequence[DiagnosticStatus]


# std_msgs/Float64MultiArray
@dataclass
class MultiArrayDimension(IdlStruct, typename=ros("std_msgs", "MultiArrayDimension")):
    label: str
    size: uint32
    stride: uint32


@dataclass
class MultiArrayLayout(IdlStruct, typename=ros("std_msgs", "MultiArrayLayout")):
    dim: sequence[MultiArrayDimension]
    data_offset: uint32


@dataclass
class Float64MultiArray(IdlStruct, typename=ros("std_msgs", "Float64MultiArray")):
    layout: MultiArrayLayout
    data: sequence[float64]


def reliable(depth=10):
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
    )


def best_effort(depth=10):
    return Qos(
        Policy.Reliability.BestEffort,
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
    )


def nanos(t):
    return t.sec * 1_000_000_000 + t.nanosec


def time_of(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Peer:
    def __init__(self):
        self.dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
        self.readers = {}
        self.count = {}
        self.last = {}
        # the latest samples of some topics by stamp, to compare topics of one period
        self.by_stamp = {"/tf": {}, "/body2/odom": {}}

    def reader(self, name, ty, qos=None):
        t = Topic(self.dp, "rt" + name, ty)
        self.readers[name] = DataReader(self.dp, t, qos=qos or reliable(100))
        self.count[name] = 0

    def writer(self, name, ty, qos=None):
        return DataWriter(self.dp, Topic(self.dp, "rt" + name, ty), qos=qos or reliable())

    def poll(self):
        """Takes every pending sample of every reader; returns {topic: [samples]}."""
        got = {}
        for name, r in self.readers.items():
            s = [m for m in r.take(N=1000) if m is not None and m.sample_info.valid_data]
            if s:
                self.count[name] += len(s)
                self.last[name] = s[-1]
                got[name] = s
                if name in self.by_stamp:
                    h = self.by_stamp[name]
                    # every sample of the run (a few thousand): under load the two topics'
                    # batches arrive apart, and only the whole runs surely share periods
                    for m in s:
                        stamp = m.transforms[0].header.stamp if name == "/tf" else m.header.stamp
                        h[nanos(stamp)] = m
        return got


def all_outputs(p):
    for b in ("body1", "body2"):
        p.reader(f"/{b}/imu", Imu, best_effort(100))
        p.reader(f"/{b}/odom", Odometry, best_effort(100))
    p.reader("/joint_states", JointState, best_effort(100))
    p.reader("/state", JointState, best_effort(100))
    p.reader("/clock", Clock, best_effort(100))
    p.reader("/diagnostics", DiagnosticArray)
    p.reader("/tf", TFMessage, reliable(100))


def decoded(p):
    """What the last sample of each topic says, checked against the layouts."""
    out = {"counts": p.count}
    imu = p.last.get("/body1/imu")
    if imu is not None:
        q = imu.orientation
        out["imu_frame"] = imu.header.frame_id
        out["imu_quaternion_norm"] = math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2)
        out["imu_orientation_covariance"] = list(imu.orientation_covariance)
        out["imu_angular_velocity_covariance"] = list(imu.angular_velocity_covariance)
        out["imu_linear_acceleration_covariance"] = list(imu.linear_acceleration_covariance)
        out["imu_angular_velocity"] = [
            imu.angular_velocity.x,
            imu.angular_velocity.y,
            imu.angular_velocity.z,
        ]
    od = p.last.get("/body2/odom")
    if od is not None:
        out["odom_frames"] = [od.header.frame_id, od.child_frame_id]
        out["odom_twist_covariance_0"] = od.twist.covariance[0]
    st = p.last.get("/state")
    if st is not None:
        out["state_names"] = list(st.name)
        out["state_lengths"] = [len(st.position), len(st.velocity)]
        out["state_theta_dot"] = st.velocity[list(st.name).index("body1.theta")]
    js = p.last.get("/joint_states")
    if js is not None:
        out["joint_names"] = list(js.name)
    tf = p.last.get("/tf")
    if tf is not None:
        out["tf"] = [[t.header.frame_id, t.child_frame_id] for t in tf.transforms]
        # one period's /tf and odometry: the same pose of body2
        common = set(p.by_stamp["/tf"]) & set(p.by_stamp["/body2/odom"])
        out["tf_odom_common_periods"] = len(common)
        if common:
            k = max(common)
            t = p.by_stamp["/tf"][k].transforms[1].transform.translation
            o = p.by_stamp["/body2/odom"][k].pose.pose.position
            out["tf_body2_translation"] = [t.x, t.y, t.z]
            out["odom_body2_position"] = [o.x, o.y, o.z]
    d = p.last.get("/diagnostics")
    if d is not None:
        out["diagnostic_keys"] = [kv.key for kv in d.status[0].values]
    return out


def participant_watch(p):
    return BuiltinDataReader(p.dp, BuiltinTopicDcpsParticipant)


def others_alive(watch, own, alive):
    """Updates the set of other participants alive; returns those that left."""
    left = []
    for s in watch.take(N=100):
        key = str(s.key)
        if key == own:
            continue
        st = s.sample_info.instance_state
        if st == InstanceState.Alive:
            alive.add(key)
        elif key in alive:
            alive.discard(key)
            left.append(key)
    return left


def realtime(pid, seconds):
    p = Peer()
    all_outputs(p)
    own = str(p.dp.guid)
    watch = participant_watch(p)
    alive = set()
    ww = p.writer("/cmd/wrench", WrenchStamped)
    wa = p.writer("/cmd/centre", Float64MultiArray)
    sent = {}

    def count(k):
        sent[k] = sent.get(k, 0) + 1

    def wrench(ns, frame="world", f=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)):
        return WrenchStamped(
            header=Header(stamp=time_of(ns), frame_id=frame),
            wrench=Wrench(force=Vector3(*f), torque=Vector3(*t)),
        )

    def array(data):
        return Float64MultiArray(
            layout=MultiArrayLayout(dim=[MultiArrayDimension("actuator", len(data), 1)], data_offset=0),
            data=data,
        )

    # the bad commands, each sent once at its step, between good ones
    bad = {
        4: ("wrench.non_finite", lambda ns: ww.write(wrench(ns, t=(math.nan, 0.0, 0.0)))),
        6: ("wrench.non_finite", lambda ns: ww.write(wrench(ns, f=(0.0, math.inf, 0.0)))),
        8: ("wrench.from_future", lambda ns: ww.write(wrench(ns + 1_000_000_000))),
        10: ("wrench.too_old", lambda ns: ww.write(wrench(ns - 1_000_000_000))),
        12: ("wrench.unknown_frame", lambda ns: ww.write(wrench(ns, frame="elsewhere"))),
        14: ("wrench.clamped", lambda ns: ww.write(wrench(ns, f=(1e300, 0.0, 0.0), t=(0.0, 0.0, 1e300)))),
        16: ("array.non_finite", lambda ns: wa.write(array([math.nan, 0.0, 0.0, 0.0]))),
        18: ("array.non_finite", lambda ns: wa.write(array([0.0, -math.inf, 0.0, 0.0]))),
        20: ("array.wrong_length", lambda ns: wa.write(array([0.0, 0.0, 0.0]))),
        22: ("array.wrong_length", lambda ns: wa.write(array([0.0] * 5))),
        24: ("array.clamped", lambda ns: wa.write(array([1e6, 0.0, -1e300, 0.0]))),
    }
    t0 = time.monotonic()
    step = 0
    clock_ns = None
    diagnostics = []
    # at least SECONDS, and until every bad command and 20 good ones after them went out
    while time.monotonic() - t0 < seconds or (step < max(bad) + 20 and time.monotonic() - t0 < 60):
        for k, v in p.poll().items():
            if k == "/clock":
                clock_ns = nanos(v[-1].clock)
            if k == "/diagnostics":
                diagnostics += [(d.status[0].level, d.status[0].message) for d in v]
        others_alive(watch, own, alive)
        if clock_ns is not None:
            if step in bad:
                kind, send = bad[step]
                send(clock_ns)
                count(kind)
            else:
                # good commands: a small torque and small actuator forces, the plant's stamp
                ww.write(wrench(clock_ns, t=(0.0, 0.0, 1e-3)))
                wa.write(array([0.1, 0.0, 0.0, 0.0]))
                count("good")
            step += 1
        time.sleep(0.005)
    report = decoded(p)
    report["sent"] = sent
    report["diagnostics"] = diagnostics
    # stop the plant as `ros2 launch` would, and time until it is seen leaving
    others_alive(watch, own, alive)
    before = set(alive)
    t_kill = time.monotonic()
    os.kill(pid, signal.SIGTERM)
    left_after = None
    while time.monotonic() - t_kill < 10.0:
        if others_alive(watch, own, alive):
            left_after = time.monotonic() - t_kill
            break
        time.sleep(0.001)
    report["participants_before_kill"] = len(before)
    report["left_after_s"] = left_after
    # what reached this peer after the stop was asked for: the last period's messages
    time.sleep(0.3)
    p.poll()
    report["counts_at_end"] = p.count
    report["last_clock_s"] = nanos(p.last["/clock"].clock) * 1e-9
    print(json.dumps(report))


def relay(seconds):
    """Lockstep with this node's ROS time: each wrench is stamped with the latest /clock."""
    p = Peer()
    p.reader("/clock", Clock, reliable(100))
    p.reader("/body1/imu", Imu, reliable(100))
    p.reader("/ctl/wrench", WrenchStamped, reliable(100))
    p.reader("/ctl/centre", Float64MultiArray, reliable(100))
    ww = p.writer("/cmd/wrench", WrenchStamped)
    wa = p.writer("/cmd/centre", Float64MultiArray)
    clock_ns = None
    relayed = 0
    pending = []
    last = time.monotonic()
    t0 = time.monotonic()
    while time.monotonic() - last < seconds and time.monotonic() - t0 < 600:
        got = p.poll()
        for c in got.get("/clock", []):
            clock_ns = nanos(c.clock)
        pending.extend(got.get("/ctl/wrench", []))
        # a use_sim_time node answers the state of t_k once its clock reads t_k: the /clock
        # and the controller's command come by different paths, so a command that overtook
        # its /clock waits for it
        while pending and clock_ns is not None and nanos(pending[0].header.stamp) <= clock_ns:
            m = pending.pop(0)
            # the stamp of a use_sim_time node: its now(), the latest /clock
            m.header.stamp = time_of(clock_ns)
            ww.write(m)
            relayed += 1
        for m in got.get("/ctl/centre", []):
            wa.write(m)
        if got:
            last = time.monotonic()
        time.sleep(0.0002)
    print(json.dumps({"relayed": relayed, "counts": p.count}))


def record_diagnostics(p, seconds, send, after_first_diagnostic=False):
    p.reader("/diagnostics", DiagnosticArray)
    p.reader("/clock", Clock, best_effort(100))
    levels = []
    messages = []
    t0 = time.monotonic()
    clock_ns = 0
    while time.monotonic() - t0 < seconds:
        got = p.poll()
        for c in got.get("/clock", []):
            clock_ns = nanos(c.clock)
        for d in got.get("/diagnostics", []):
            for s in d.status:
                levels.append(s.level)
                if s.level == 2:
                    messages.append(s.message)
        # a command that ends the plant waits until the diagnostics are seen to arrive (the
        # reader matched), so the plant's last ERROR cannot go out before anyone listens
        if not after_first_diagnostic or p.count.get("/diagnostics", 0) > 0:
            send(clock_ns)
        time.sleep(0.01)
    return {"levels": sorted(set(levels)), "errors": messages[:5], "counts": p.count}


def best_effort_controller(seconds):
    p = Peer()
    ww = p.writer("/cmd/wrench", WrenchStamped, best_effort())
    wa = p.writer("/cmd/centre", Float64MultiArray, best_effort())
    p.reader("/state", JointState, reliable(10))

    def send(ns):
        ww.write(
            WrenchStamped(
                Header(time_of(ns), "world"),
                Wrench(Vector3(0.0, 0.0, 0.0), Vector3(0.0, 0.0, 0.0)),
            )
        )
        wa.write(Float64MultiArray(MultiArrayLayout([], 0), [0.0] * 4))

    print(json.dumps(record_diagnostics(p, seconds, send)))


def diverge(seconds):
    p = Peer()
    ww = p.writer("/cmd/wrench", WrenchStamped)

    def send(ns):
        ww.write(
            WrenchStamped(
                Header(time_of(ns), "world"),
                Wrench(Vector3(1e300, 0.0, 0.0), Vector3(0.0, 0.0, 0.0)),
            )
        )

    print(json.dumps(record_diagnostics(p, seconds, send, after_first_diagnostic=True)))


def inputs(seconds):
    """Writers on both command topics; wrenches for the first half only, no actuator array
    ever; /diagnostics recorded with the plant's time."""
    p = Peer()
    p.reader("/diagnostics", DiagnosticArray)
    p.reader("/clock", Clock, best_effort(100))
    ww = p.writer("/cmd/wrench", WrenchStamped)
    # kept (a writer without a reference is deleted): matched, silent
    silent = p.writer("/cmd/centre", Float64MultiArray)
    t0 = time.monotonic()
    clock_ns = None
    seen = []
    while time.monotonic() - t0 < seconds:
        got = p.poll()
        for c in got.get("/clock", []):
            clock_ns = nanos(c.clock)
        for d in got.get("/diagnostics", []):
            seen.append([time.monotonic() - t0, d.status[0].level, d.status[0].message])
        if clock_ns is not None and time.monotonic() - t0 < seconds / 2:
            ww.write(
                WrenchStamped(
                    Header(time_of(clock_ns), "world"),
                    Wrench(Vector3(0.0, 0.0, 0.0), Vector3(0.0, 0.0, 1e-3)),
                )
            )
        time.sleep(0.005)
    del silent
    print(json.dumps({"diagnostics": seen}))


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "realtime":
        realtime(int(sys.argv[2]), float(sys.argv[3]))
    elif mode == "relay":
        relay(float(sys.argv[2]))
    elif mode == "best_effort":
        best_effort_controller(float(sys.argv[2]))
    elif mode == "inputs":
        inputs(float(sys.argv[2]))
    elif mode == "diverge":
        diverge(float(sys.argv[2]))
    else:
        sys.exit(f"unknown scenario {mode}")

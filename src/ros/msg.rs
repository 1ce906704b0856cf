//! ROS 2 message types, laid out field for field as their `.msg` definitions, so the CDR
//! encoding (what DDS sends) is that of any ROS 2 node (rclcpp or rclpy, on any DDS).
//!
//! Fixed-size arrays (`float64[9]`, `float64[36]`) are serialized as tuples, which CDR encodes
//! without a length prefix; unbounded sequences (`float64[]`, `string[]`) as sequences, with
//! one. The DDS type name of each message is [`RosMessage::TYPE`] (`package`, `type`), mapped
//! by `ros2-client` to `package::msg::dds_::Type_`.

use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A message with its ROS 2 package and type name.
pub trait RosMessage {
    /// `(package, type)`, e.g. `("sensor_msgs", "Imu")`.
    const TYPE: (&'static str, &'static str);
}

macro_rules! ros_type {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosMessage for $t {
            const TYPE: (&'static str, &'static str) = ($pkg, $name);
        }
    };
}

/// A fixed-size array `float64[N]`, serialized without a length (CDR array).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedF64<const N: usize>(pub [f64; N]);

impl<const N: usize> Default for FixedF64<N> {
    fn default() -> Self {
        Self([0.0; N])
    }
}

impl<const N: usize> Serialize for FixedF64<N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de, const N: usize> Deserialize<'de> for FixedF64<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<const N: usize>;
        impl<'de, const N: usize> Visitor<'de> for V<N> {
            type Value = FixedF64<N>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "an array of {N} float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = [0.0; N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(FixedF64(out))
            }
        }
        d.deserialize_tuple(N, V::<N>)
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0 ≤ nanosec < 10⁹`.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds (non-negative, below 2³¹ s).
    pub fn from_nanos(ns: i64) -> Self {
        Self {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Nanoseconds.
    pub fn nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// Seconds as a float.
    pub fn secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time stamp.
    pub stamp: Time,
    /// Frame this data is associated with.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<nalgebra::Vector3<f64>> for Vector3 {
    fn from(v: nalgebra::Vector3<f64>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl Vector3 {
    /// The components.
    pub(crate) fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

/// `geometry_msgs/msg/Point`.
pub type Point = Vector3;

/// `geometry_msgs/msg/Quaternion` (`x, y, z, w`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance.
    pub covariance: FixedF64<36>,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6×6 covariance.
    pub covariance: FixedF64<36>,
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N m.
    pub torque: Vector3,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Header.
    pub header: Header,
    /// Wrench.
    pub wrench: Wrench,
}
ros_type!(WrenchStamped, "geometry_msgs", "WrenchStamped");

/// `geometry_msgs/msg/Transform`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Header (frame id: the parent frame).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child frame's pose in the parent frame.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage` (`/tf`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}
ros_type!(TfMessage, "tf2_msgs", "TFMessage");

/// `sensor_msgs/msg/Imu`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Imu {
    /// Header (frame id: the body's name).
    pub header: Header,
    /// Orientation of the body frame in the world frame.
    pub orientation: Quaternion,
    /// Row-major 3×3 covariance.
    pub orientation_covariance: FixedF64<9>,
    /// Angular velocity, rad/s, body axes.
    pub angular_velocity: Vector3,
    /// Row-major 3×3 covariance.
    pub angular_velocity_covariance: FixedF64<9>,
    /// Linear acceleration of the centre of mass, m/s², body axes.
    pub linear_acceleration: Vector3,
    /// Row-major 3×3 covariance.
    pub linear_acceleration_covariance: FixedF64<9>,
}
ros_type!(Imu, "sensor_msgs", "Imu");

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Header (frame id: the world frame).
    pub header: Header,
    /// Frame of the twist: the body's name.
    pub child_frame_id: String,
    /// Pose in the world frame.
    pub pose: PoseWithCovariance,
    /// Twist in the child (body) frame.
    pub twist: TwistWithCovariance,
}
ros_type!(Odometry, "nav_msgs", "Odometry");

/// `sensor_msgs/msg/JointState`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Header.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions.
    pub position: Vec<f64>,
    /// Velocities.
    pub velocity: Vec<f64>,
    /// Efforts.
    pub effort: Vec<f64>,
}
ros_type!(JointState, "sensor_msgs", "JointState");

/// `rosgraph_msgs/msg/Clock`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Simulated time.
    pub clock: Time,
}
ros_type!(Clock, "rosgraph_msgs", "Clock");

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// `OK = 0`, `WARN = 1`, `ERROR = 2`, `STALE = 3`.
    pub level: u8,
    /// Name.
    pub name: String,
    /// Message.
    pub message: String,
    /// Hardware id.
    pub hardware_id: String,
    /// Values.
    pub values: Vec<KeyValue>,
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Header.
    pub header: Header,
    /// One status per component.
    pub status: Vec<DiagnosticStatus>,
}
ros_type!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Label.
    pub label: String,
    /// Size.
    pub size: u32,
    /// Stride.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// Dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Offset of the first element.
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// Layout.
    pub layout: MultiArrayLayout,
    /// Data.
    pub data: Vec<f64>,
}
ros_type!(Float64MultiArray, "std_msgs", "Float64MultiArray");

impl Float64MultiArray {
    /// A one-dimensional array with a labelled dimension.
    pub fn vector(label: &str, data: Vec<f64>) -> Self {
        let n = data.len() as u32;
        Self {
            layout: MultiArrayLayout {
                dim: vec![MultiArrayDimension {
                    label: label.to_string(),
                    size: n,
                    stride: n,
                }],
                data_offset: 0,
            },
            data,
        }
    }
}

/// The quaternion `(x, y, z, w)` of the body → world rotation `Rᵀ` (`R`: world → body).
pub fn quaternion_of(r_world_to_body: &nalgebra::Matrix3<f64>) -> Quaternion {
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r_world_to_body.transpose());
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&rot);
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

#[cfg(test)]
mod tests {
    //! The CDR bytes of the messages, against layouts worked out by hand from the `.msg`
    //! definitions (CDR aligns each primitive to its size, relative to the payload start;
    //! strings and sequences carry a `u32` length, fixed arrays none).
    use super::*;
    use byteorder::LittleEndian;

    fn cdr<T: Serialize>(m: &T) -> Vec<u8> {
        cdr_encoding::to_vec::<T, LittleEndian>(m).unwrap()
    }

    fn back<T: for<'de> Deserialize<'de>>(b: &[u8]) -> T {
        cdr_encoding::from_bytes::<T, LittleEndian>(b).unwrap().0
    }

    #[test]
    fn clock_is_two_u32() {
        let b = cdr(&Clock {
            clock: Time { sec: 1, nanosec: 2 },
        });
        assert_eq!(b, [1, 0, 0, 0, 2, 0, 0, 0]);
    }

    #[test]
    fn imu_layout() {
        let mut m = Imu {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "b".into(),
            },
            ..Default::default()
        };
        m.orientation.x = 0.5;
        m.linear_acceleration_covariance.0[8] = 7.0;
        let b = cdr(&m);
        // header 4 + 4 + (4 + "b\0") = 14, padded to 16; quaternion 32; 9 doubles 72; vector
        // 24; 72; 24; 72
        assert_eq!(b.len(), 16 + 32 + 72 + 24 + 72 + 24 + 72);
        assert_eq!(&b[8..14], &[2, 0, 0, 0, b'b', 0]);
        assert_eq!(f64::from_le_bytes(b[16..24].try_into().unwrap()), 0.5);
        assert_eq!(
            f64::from_le_bytes(b[b.len() - 8..].try_into().unwrap()),
            7.0
        );
        assert_eq!(back::<Imu>(&b), m);
    }

    #[test]
    fn odometry_layout() {
        let m = Odometry {
            header: Header {
                stamp: Time::default(),
                frame_id: "world".into(),
            },
            child_frame_id: "b".into(),
            ..Default::default()
        };
        let b = cdr(&m);
        // header 8 + (4 + "world\0") = 18, aligned to 20; child 4 + 2 = 26, aligned to 32;
        // pose 24 + 32 + 288; twist 48 + 288
        assert_eq!(b.len(), 32 + 56 + 288 + 48 + 288);
        assert_eq!(back::<Odometry>(&b), m);
    }

    #[test]
    fn sequences_carry_their_length() {
        let m = JointState {
            header: Header::default(),
            name: vec!["a".into()],
            position: vec![1.0, 2.0],
            velocity: vec![],
            effort: vec![],
        };
        let b = cdr(&m);
        // header 8 + 4 + 1 ("\0") = 13 → 16: name count 4, "a": 4 + 2 → 26 → 28: position count
        // 4 → 32, 2 doubles → 48; velocity count 4 → 52, effort count 4 → 56
        assert_eq!(b.len(), 56);
        assert_eq!(&b[16..20], &[1, 0, 0, 0]);
        assert_eq!(&b[28..32], &[2, 0, 0, 0]);
        assert_eq!(back::<JointState>(&b), m);
        let a = Float64MultiArray::vector("actuator", vec![1.5; 3]);
        assert_eq!(back::<Float64MultiArray>(&cdr(&a)), a);
        let w = WrenchStamped::default();
        assert_eq!(cdr(&w).len(), 8 + 4 + 1 + 3 + 48);
    }

    #[test]
    fn quaternion_of_a_rotation_about_z() {
        // body turned by +a about z: R (world → body) = Rz(a)ᵀ, q = (0, 0, sin a/2, cos a/2)
        let a: f64 = 0.3;
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), a)
            .matrix()
            .transpose();
        let q = quaternion_of(&r);
        assert!((q.z - (a / 2.0).sin()).abs() < 1e-15 && (q.w - (a / 2.0).cos()).abs() < 1e-15);
        assert!(q.x.abs() < 1e-15 && q.y.abs() < 1e-15);
    }
}

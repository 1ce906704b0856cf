//! ROS 2 type hashes (REP-2011, version `RIHS01`) of the message types the plant uses.
//!
//! A type's hash is the SHA-256 of its *type description* in canonical JSON: the type's name
//! and fields (name; type id, capacity, string capacity, nested type name), with every type it
//! references, directly or not, listed once each, sorted by name; default values left out;
//! keys in that order; separators `", "` and `": "` (the form `rosidl_generator_type_description`
//! and rcl hash). It is written `RIHS01_` and 64 lowercase hex digits. Jazzy and later announce
//! it in each endpoint's user data (`typehash=RIHS01_…;`); [`super::Plan`] carries it per topic.

use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

/// Field type ids of `type_description_interfaces/msg/FieldType` used here.
mod id {
    pub const NESTED: u8 = 1;
    pub const UINT32: u8 = 7;
    pub const INT32: u8 = 6;
    pub const DOUBLE: u8 = 11;
    pub const BYTE: u8 = 16;
    pub const STRING: u8 = 17;
    /// Added to a type id for a fixed-size array.
    pub const ARRAY: u8 = 48;
    /// Added to a type id for an unbounded sequence.
    pub const SEQUENCE: u8 = 144;
}

/// A field of a message type.
#[derive(Clone, Copy, Debug)]
struct Field {
    name: &'static str,
    type_id: u8,
    capacity: u64,
    nested: &'static str,
}

const fn f(name: &'static str, type_id: u8) -> Field {
    Field {
        name,
        type_id,
        capacity: 0,
        nested: "",
    }
}

const fn array(name: &'static str, type_id: u8, n: u64) -> Field {
    Field {
        name,
        type_id: type_id + id::ARRAY,
        capacity: n,
        nested: "",
    }
}

const fn nested(name: &'static str, ty: &'static str) -> Field {
    Field {
        name,
        type_id: id::NESTED,
        capacity: 0,
        nested: ty,
    }
}

const fn nested_seq(name: &'static str, ty: &'static str) -> Field {
    Field {
        name,
        type_id: id::NESTED + id::SEQUENCE,
        capacity: 0,
        nested: ty,
    }
}

const TIME: &str = "builtin_interfaces/msg/Time";
const HEADER: &str = "std_msgs/msg/Header";
const VECTOR3: &str = "geometry_msgs/msg/Vector3";
const POINT: &str = "geometry_msgs/msg/Point";
const QUATERNION: &str = "geometry_msgs/msg/Quaternion";
const POSE: &str = "geometry_msgs/msg/Pose";
const TWIST: &str = "geometry_msgs/msg/Twist";
const XYZ: [Field; 3] = [f("x", id::DOUBLE), f("y", id::DOUBLE), f("z", id::DOUBLE)];

/// The fields of every type the plant uses or references, from the ROS 2 `.msg` definitions
/// (constants are not part of a type description).
fn definitions() -> BTreeMap<&'static str, Vec<Field>> {
    let d = id::DOUBLE;
    let mut m = BTreeMap::new();
    m.insert(TIME, vec![f("sec", id::INT32), f("nanosec", id::UINT32)]);
    m.insert(
        HEADER,
        vec![nested("stamp", TIME), f("frame_id", id::STRING)],
    );
    m.insert(VECTOR3, XYZ.to_vec());
    m.insert(POINT, XYZ.to_vec());
    m.insert(QUATERNION, [&XYZ[..], &[f("w", d)]].concat());
    m.insert(
        POSE,
        vec![nested("position", POINT), nested("orientation", QUATERNION)],
    );
    m.insert(
        "geometry_msgs/msg/PoseWithCovariance",
        vec![nested("pose", POSE), array("covariance", d, 36)],
    );
    m.insert(
        TWIST,
        vec![nested("linear", VECTOR3), nested("angular", VECTOR3)],
    );
    m.insert(
        "geometry_msgs/msg/TwistWithCovariance",
        vec![nested("twist", TWIST), array("covariance", d, 36)],
    );
    m.insert(
        "geometry_msgs/msg/Wrench",
        vec![nested("force", VECTOR3), nested("torque", VECTOR3)],
    );
    m.insert(
        "geometry_msgs/msg/WrenchStamped",
        vec![
            nested("header", HEADER),
            nested("wrench", "geometry_msgs/msg/Wrench"),
        ],
    );
    m.insert(
        "geometry_msgs/msg/Transform",
        vec![
            nested("translation", VECTOR3),
            nested("rotation", QUATERNION),
        ],
    );
    m.insert(
        "geometry_msgs/msg/TransformStamped",
        vec![
            nested("header", HEADER),
            f("child_frame_id", id::STRING),
            nested("transform", "geometry_msgs/msg/Transform"),
        ],
    );
    m.insert(
        "tf2_msgs/msg/TFMessage",
        vec![nested_seq(
            "transforms",
            "geometry_msgs/msg/TransformStamped",
        )],
    );
    m.insert(
        "sensor_msgs/msg/Imu",
        vec![
            nested("header", HEADER),
            nested("orientation", QUATERNION),
            array("orientation_covariance", d, 9),
            nested("angular_velocity", VECTOR3),
            array("angular_velocity_covariance", d, 9),
            nested("linear_acceleration", VECTOR3),
            array("linear_acceleration_covariance", d, 9),
        ],
    );
    m.insert(
        "sensor_msgs/msg/JointState",
        vec![
            nested("header", HEADER),
            f("name", id::STRING + id::SEQUENCE),
            f("position", d + id::SEQUENCE),
            f("velocity", d + id::SEQUENCE),
            f("effort", d + id::SEQUENCE),
        ],
    );
    m.insert(
        "nav_msgs/msg/Odometry",
        vec![
            nested("header", HEADER),
            f("child_frame_id", id::STRING),
            nested("pose", "geometry_msgs/msg/PoseWithCovariance"),
            nested("twist", "geometry_msgs/msg/TwistWithCovariance"),
        ],
    );
    m.insert("rosgraph_msgs/msg/Clock", vec![nested("clock", TIME)]);
    m.insert(
        "diagnostic_msgs/msg/KeyValue",
        vec![f("key", id::STRING), f("value", id::STRING)],
    );
    m.insert(
        "diagnostic_msgs/msg/DiagnosticStatus",
        vec![
            f("level", id::BYTE),
            f("name", id::STRING),
            f("message", id::STRING),
            f("hardware_id", id::STRING),
            nested_seq("values", "diagnostic_msgs/msg/KeyValue"),
        ],
    );
    m.insert(
        "diagnostic_msgs/msg/DiagnosticArray",
        vec![
            nested("header", HEADER),
            nested_seq("status", "diagnostic_msgs/msg/DiagnosticStatus"),
        ],
    );
    m.insert(
        "std_msgs/msg/MultiArrayDimension",
        vec![
            f("label", id::STRING),
            f("size", id::UINT32),
            f("stride", id::UINT32),
        ],
    );
    m.insert(
        "std_msgs/msg/MultiArrayLayout",
        vec![
            nested_seq("dim", "std_msgs/msg/MultiArrayDimension"),
            f("data_offset", id::UINT32),
        ],
    );
    m.insert(
        "std_msgs/msg/Float64MultiArray",
        vec![
            nested("layout", "std_msgs/msg/MultiArrayLayout"),
            f("data", d + id::SEQUENCE),
        ],
    );
    m
}

fn individual(out: &mut String, name: &str, fields: &[Field]) {
    out.push_str(&format!("{{\"type_name\": \"{name}\", \"fields\": ["));
    for (i, fl) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str(&format!(
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \
             \"string_capacity\": 0, \"nested_type_name\": \"{}\"}}}}",
            fl.name, fl.type_id, fl.capacity, fl.nested
        ));
    }
    out.push_str("]}");
}

/// The canonical JSON of the type description of `type_name` (`pkg/msg/Type`) that the hash is
/// taken over, or `None` for a type not known here.
pub(crate) fn type_description_json(type_name: &str) -> Option<String> {
    let defs = definitions();
    let fields = defs.get(type_name)?;
    // every referenced type, once, sorted by name
    let mut refs = std::collections::BTreeSet::new();
    let mut todo: Vec<&str> = fields.iter().map(|f| f.nested).collect();
    while let Some(t) = todo.pop() {
        if !t.is_empty() && refs.insert(t) {
            todo.extend(defs.get(t)?.iter().map(|f| f.nested));
        }
    }
    let mut out = String::from("{\"type_description\": ");
    individual(&mut out, type_name, fields);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in refs.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        individual(&mut out, r, defs.get(r)?);
    }
    out.push_str("]}");
    Some(out)
}

/// The REP-2011 hash `RIHS01_<64 hex digits>` of `type_name` (`pkg/msg/Type`), or `None` for a
/// type not known here.
pub fn type_hash(type_name: &str) -> Option<String> {
    let json = type_description_json(type_name)?;
    let digest = Sha256::digest(json.as_bytes());
    Some(format!(
        "RIHS01_{}",
        digest
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<String>()
    ))
}

#[cfg(test)]
mod tests {
    use super::type_hash;

    /// Hashes generated by ROS 2 (`rosidl_generator_c`, Kilted, the same as Jazzy's for these
    /// unchanged types): each `*__get_type_hash` and `*__EXPECTED_HASH` of the generated
    /// `*__description.c` files of micro-ROS for Kilted in github.com/hpmicro/hpm_sdk,
    /// `middleware/microros/kilted/include/<pkg>/<pkg>/msg/detail/` (commit a52d08d1):
    /// `nav_msgs/.../odometry__description.c` (Odometry and, as its expected hashes, Time,
    /// Point, Pose, PoseWithCovariance, Quaternion, Twist, TwistWithCovariance, Vector3,
    /// Header), `sensor_msgs/.../imu__description.c` (Imu), `sensor_msgs/.../
    /// joint_state__description.c` (JointState), `diagnostic_msgs/.../
    /// diagnostic_array__description.c` (DiagnosticArray, DiagnosticStatus, KeyValue),
    /// `std_msgs/.../float64_multi_array__description.c` (Float64MultiArray,
    /// MultiArrayDimension, MultiArrayLayout), `geometry_msgs/.../wrench_stamped__description.c`
    /// (WrenchStamped, Wrench); Clock from rosidl_generator_c's `clock__description.c` for
    /// `rosgraph_msgs/msg/Clock` (a public generated copy; Time's hash in it is the one above).
    /// Time's hash is also the value rosidl's type-description tests pin.
    const REFERENCE: [(&str, &str); 21] = [
        (
            "builtin_interfaces/msg/Time",
            "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
        ),
        (
            "std_msgs/msg/Header",
            "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
        ),
        (
            "geometry_msgs/msg/Vector3",
            "cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
        ),
        (
            "geometry_msgs/msg/Point",
            "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
        ),
        (
            "geometry_msgs/msg/Quaternion",
            "8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
        ),
        (
            "geometry_msgs/msg/Pose",
            "d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa",
        ),
        (
            "geometry_msgs/msg/PoseWithCovariance",
            "9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb",
        ),
        (
            "geometry_msgs/msg/Twist",
            "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
        ),
        (
            "geometry_msgs/msg/TwistWithCovariance",
            "49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18",
        ),
        (
            "geometry_msgs/msg/Wrench",
            "018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52",
        ),
        (
            "geometry_msgs/msg/WrenchStamped",
            "8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
        ),
        (
            "sensor_msgs/msg/Imu",
            "7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
        ),
        (
            "sensor_msgs/msg/JointState",
            "a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
        ),
        (
            "nav_msgs/msg/Odometry",
            "3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
        ),
        (
            "rosgraph_msgs/msg/Clock",
            "692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
        ),
        (
            "diagnostic_msgs/msg/KeyValue",
            "d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticArray",
            "5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
        ),
        (
            "std_msgs/msg/MultiArrayDimension",
            "5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe",
        ),
        (
            "std_msgs/msg/MultiArrayLayout",
            "4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6",
        ),
        (
            "std_msgs/msg/Float64MultiArray",
            "1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
        ),
    ];

    #[test]
    fn type_hashes_equal_those_ros2_generates_for_the_standard_types() {
        for (ty, hex) in REFERENCE {
            assert_eq!(
                type_hash(ty).as_deref(),
                Some(format!("RIHS01_{hex}").as_str()),
                "{ty}"
            );
        }
        assert_eq!(type_hash("no_msgs/msg/Nothing"), None);
    }

    #[test]
    fn every_message_type_of_the_plant_has_a_hash() {
        use crate::ros::msg::{self, RosMessage};
        fn name<T: RosMessage>() -> String {
            format!("{}/msg/{}", T::TYPE.0, T::TYPE.1)
        }
        for ty in [
            name::<msg::WrenchStamped>(),
            name::<msg::Imu>(),
            name::<msg::Odometry>(),
            name::<msg::JointState>(),
            name::<msg::Clock>(),
            name::<msg::DiagnosticArray>(),
            name::<msg::Float64MultiArray>(),
            name::<msg::TfMessage>(),
        ] {
            let h = type_hash(&ty).unwrap_or_else(|| panic!("{ty}: no hash"));
            assert!(h.len() == 7 + 64 && h.starts_with("RIHS01_"), "{ty}: {h}");
        }
    }
}

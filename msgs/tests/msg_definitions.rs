//! Every mirror struct has the fields of its `.msg` definition
//! ([`RosType::DEFINITION`]: `msg/*.msg` for the project's own types, the
//! Kilted text for the standard ones), in the same order and of the same
//! types, nested types included; and every mirror survives a round trip
//! through the CDR that ros2-client puts on the wire. No Python needed.
//!
//! The struct's layout is read through serde: a probing `Deserializer`
//! drives `T::deserialize` and records what it asks for (a struct's field
//! names, `f64`, a sequence, a tuple of 9, …), so no sample value is needed.

use haltere_msgs::std_srvs::{
    EmptyRequest, EmptyResponse, SetBoolRequest, SetBoolResponse, TriggerRequest, TriggerResponse,
};
use haltere_msgs::visualization_msgs::{MeshFile, UVCoordinate};
use haltere_msgs::{
    definition, Clock, ColorRGBA, CompressedImage, ControlDebug, DiagnosticArray, DiagnosticStatus,
    Duration, HaltereAfferents, HaltereRateCycle, HaltereState, Header, Imu, KeyValue,
    LockstepProgress, Marker, MarkerArray, NavCommand, Odometry, Point, Pose, PoseWithCovariance,
    Quaternion, RosType, TFMessage, Time, Transform, TransformStamped, Twist, TwistStamped,
    TwistWithCovariance, Vector3, Wrench, WrenchStamped, ALL_TYPES,
};
use ros2_client::dds::rustdds::{
    bytes::Bytes,
    no_key::{DeserializerAdapter, SerializerAdapter},
    CDRDeserializerAdapter, CDRSerializerAdapter, SerializedPayload,
};
use serde::de::{self, DeserializeSeed, Deserializer, SeqAccess, Visitor};
use serde::{de::DeserializeOwned, Serialize};

// ---------------------------------------------------------------------------
// The layout serde sees.

/// What `T::deserialize` asked for.
#[derive(Debug, Clone, PartialEq)]
enum Shape {
    /// A primitive, by its ROS name (`float64`, `uint8`, `string`, …).
    Prim(&'static str),
    /// A struct: its Rust name and fields in order.
    Struct(&'static str, Vec<(&'static str, Shape)>),
    /// A sequence (`T[]`) of the element shape.
    Seq(Box<Shape>),
    /// A fixed array (`T[N]`).
    Array(usize, Box<Shape>),
}

type Error = de::value::Error;

struct Probe<'a> {
    out: &'a mut Option<Shape>,
}

macro_rules! prim {
    ($($method:ident, $visit:ident, $value:expr, $ros:literal;)*) => {
        $(fn $method<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
            *self.out = Some(Shape::Prim($ros));
            v.$visit($value)
        })*
    };
}

impl<'de> Deserializer<'de> for Probe<'_> {
    type Error = Error;

    prim! {
        deserialize_bool, visit_bool, false, "bool";
        deserialize_u8, visit_u8, 0, "uint8";
        deserialize_u16, visit_u16, 0, "uint16";
        deserialize_u32, visit_u32, 0, "uint32";
        deserialize_u64, visit_u64, 0, "uint64";
        deserialize_i8, visit_i8, 0, "int8";
        deserialize_i16, visit_i16, 0, "int16";
        deserialize_i32, visit_i32, 0, "int32";
        deserialize_i64, visit_i64, 0, "int64";
        deserialize_f32, visit_f32, 0.0, "float32";
        deserialize_f64, visit_f64, 0.0, "float64";
        deserialize_string, visit_string, String::new(), "string";
        deserialize_str, visit_string, String::new(), "string";
    }

    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let mut element = None;
        let r = v.visit_seq(Elements {
            left: 1,
            shape: &mut element,
        })?;
        *self.out = Some(Shape::Seq(Box::new(element.expect("element shape"))));
        Ok(r)
    }

    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, v: V) -> Result<V::Value, Error> {
        let mut element = None;
        let r = v.visit_seq(Elements {
            left: len,
            shape: &mut element,
        })?;
        *self.out = Some(Shape::Array(len, Box::new(element.expect("element shape"))));
        Ok(r)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        let mut seen = Vec::new();
        let r = v.visit_seq(Fields {
            fields,
            seen: &mut seen,
        })?;
        *self.out = Some(Shape::Struct(name, seen));
        Ok(r)
    }

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Error> {
        Err(de::Error::custom(
            "a mirror asked for a self-describing value",
        ))
    }

    serde::forward_to_deserialize_any! {
        i128 u128 char bytes byte_buf option unit unit_struct newtype_struct
        tuple_struct map enum identifier ignored_any
    }
}

/// The elements of a sequence or array: the same shape `left` times.
struct Elements<'a> {
    left: usize,
    shape: &'a mut Option<Shape>,
}

impl<'de> SeqAccess<'de> for Elements<'_> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        let mut shape = None;
        let v = seed.deserialize(Probe { out: &mut shape })?;
        *self.shape = shape;
        Ok(Some(v))
    }
}

/// The fields of a struct, in declaration order.
struct Fields<'a> {
    fields: &'static [&'static str],
    seen: &'a mut Vec<(&'static str, Shape)>,
}

impl<'de> SeqAccess<'de> for Fields<'_> {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        let Some(name) = self.fields.get(self.seen.len()) else {
            return Ok(None);
        };
        let mut shape = None;
        let v = seed.deserialize(Probe { out: &mut shape })?;
        self.seen.push((name, shape.expect("field shape")));
        Ok(Some(v))
    }
}

fn shape_of<T: DeserializeOwned>() -> Shape {
    let mut out = None;
    T::deserialize(Probe { out: &mut out }).expect("probe the mirror");
    out.expect("a shape")
}

// ---------------------------------------------------------------------------
// The `.msg` text.

/// A field line: `type name [default]`.
#[derive(Debug)]
struct Field {
    ty: String,
    name: String,
}

/// Fields and constants (`(type, NAME, value)`) of a definition.
fn parse_definition(text: &str) -> (Vec<Field>, Vec<(String, String, String)>) {
    let mut fields = Vec::new();
    let mut constants = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let (ty, rest) = line.split_once(char::is_whitespace).expect("type and name");
        let rest = rest.trim();
        if let Some((name, value)) = rest.split_once('=') {
            constants.push((ty.into(), name.trim().into(), value.trim().into()));
        } else {
            let name = rest.split_whitespace().next().unwrap();
            fields.push(Field {
                ty: ty.into(),
                name: name.into(),
            });
        }
    }
    if fields.is_empty() {
        // rosidl gives every empty structure this placeholder.
        fields.push(Field {
            ty: "uint8".into(),
            name: "structure_needs_at_least_one_member".into(),
        });
    }
    (fields, constants)
}

/// Checks `shape` against the `.msg` type `ty` (as written in a field of a
/// message of package `package`), descending into nested messages.
fn check_type(ty: &str, package: &str, shape: &Shape, path: &str) {
    if let Some(base) = ty.strip_suffix("[]") {
        let Shape::Seq(element) = shape else {
            panic!("{path}: .msg has {ty}, the mirror {shape:?}");
        };
        return check_type(base, package, element, path);
    }
    if let Some((base, n)) = ty.strip_suffix(']').and_then(|t| t.split_once('[')) {
        assert!(!n.starts_with("<="), "{path}: bounded {ty} is not mirrored");
        let n: usize = n.parse().unwrap();
        let Shape::Array(len, element) = shape else {
            panic!("{path}: .msg has {ty}, the mirror {shape:?}");
        };
        assert_eq!(*len, n, "{path}: array length");
        return check_type(base, package, element, path);
    }
    let primitive = match ty {
        "byte" | "char" => Some("uint8"),
        "bool" | "int8" | "uint8" | "int16" | "uint16" | "int32" | "uint32" | "int64"
        | "uint64" | "float32" | "float64" | "string" => Some(ty),
        _ => None,
    };
    if let Some(p) = primitive {
        assert!(
            matches!(shape, Shape::Prim(s) if *s == p),
            "{path}: .msg type {ty}, the mirror {shape:?}"
        );
        return;
    }
    let (pkg, name) = ty.split_once('/').unwrap_or((package, ty));
    let Shape::Struct(rust_name, _) = shape else {
        panic!("{path}: .msg has the message {ty}, the mirror {shape:?}");
    };
    assert_eq!(*rust_name, name, "{path}: nested message type");
    let def = definition(&format!("{pkg}/{name}"))
        .unwrap_or_else(|| panic!("{path}: {pkg}/{name} has no mirror"));
    check_struct(def, pkg, shape, path);
}

fn check_struct(def: &str, package: &str, shape: &Shape, path: &str) {
    let Shape::Struct(_, fields) = shape else {
        panic!("{path}: not a struct: {shape:?}");
    };
    let (msg_fields, _) = parse_definition(def);
    let names = |v: Vec<&str>| v.join(", ");
    assert_eq!(
        names(fields.iter().map(|(n, _)| *n).collect()),
        names(msg_fields.iter().map(|f| f.name.as_str()).collect()),
        "{path}: field names and order (mirror, then .msg)"
    );
    for ((name, s), f) in fields.iter().zip(&msg_fields) {
        check_type(&f.ty, package, s, &format!("{path}.{name}"));
    }
}

/// Checks `T` against its definition; returns its `pkg/iface/Name`.
fn check<T: RosType + DeserializeOwned>() -> String {
    let name = T::ros_type_name();
    check_struct(T::DEFINITION, T::PACKAGE, &shape_of::<T>(), &name);
    assert_eq!(definition(&name), Some(T::DEFINITION), "{name}: lookup");
    name
}

#[test]
fn every_mirror_has_the_fields_of_its_definition() {
    let checked = [
        check::<Time>(),
        check::<Duration>(),
        check::<Header>(),
        check::<ColorRGBA>(),
        check::<Vector3>(),
        check::<Point>(),
        check::<Quaternion>(),
        check::<Pose>(),
        check::<PoseWithCovariance>(),
        check::<Twist>(),
        check::<TwistWithCovariance>(),
        check::<TwistStamped>(),
        check::<Wrench>(),
        check::<WrenchStamped>(),
        check::<Transform>(),
        check::<TransformStamped>(),
        check::<Imu>(),
        check::<CompressedImage>(),
        check::<Odometry>(),
        check::<Clock>(),
        check::<TFMessage>(),
        check::<UVCoordinate>(),
        check::<MeshFile>(),
        check::<Marker>(),
        check::<MarkerArray>(),
        check::<KeyValue>(),
        check::<DiagnosticStatus>(),
        check::<DiagnosticArray>(),
        check::<EmptyRequest>(),
        check::<EmptyResponse>(),
        check::<TriggerRequest>(),
        check::<TriggerResponse>(),
        check::<SetBoolRequest>(),
        check::<SetBoolResponse>(),
        check::<HaltereAfferents>(),
        check::<HaltereState>(),
        check::<NavCommand>(),
        check::<ControlDebug>(),
        check::<LockstepProgress>(),
        check::<HaltereRateCycle>(),
    ];
    let listed: Vec<String> = ALL_TYPES
        .iter()
        .map(|(p, i, n, _)| format!("{p}/{i}/{n}"))
        .collect();
    assert_eq!(checked.to_vec(), listed, "ALL_TYPES and this test list");
}

#[test]
#[should_panic(expected = "field names and order")]
fn a_swapped_field_is_caught() {
    check_struct(
        "float64 y\nfloat64 x\nfloat64 z\n",
        "geometry_msgs",
        &shape_of::<Vector3>(),
        "swapped",
    );
}

#[test]
#[should_panic(expected = ".msg type float32")]
fn a_wrong_field_type_is_caught() {
    check_struct(
        "builtin_interfaces/Time stamp\nfloat32 frame_id\n",
        "std_msgs",
        &shape_of::<Header>(),
        "retyped",
    );
}

#[test]
#[should_panic(expected = "array length")]
fn a_wrong_array_length_is_caught() {
    check_struct(
        "Pose pose\nfloat64[35] covariance\n",
        "geometry_msgs",
        &shape_of::<PoseWithCovariance>(),
        "short",
    );
}

#[test]
fn the_own_definitions_are_the_msg_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("msg");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "msg"))
        .map(|p| p.file_stem().unwrap().to_str().unwrap().to_owned())
        .collect();
    files.sort();
    let mut own: Vec<String> = ALL_TYPES
        .iter()
        .filter(|(p, ..)| *p == "haltere_msgs")
        .map(|(.., n, _)| (*n).to_owned())
        .collect();
    own.sort();
    assert_eq!(own, files, "every msg/*.msg is mirrored, and nothing else");
    for name in files {
        let text = std::fs::read_to_string(dir.join(format!("{name}.msg"))).unwrap();
        assert_eq!(
            definition(&format!("haltere_msgs/msg/{name}")),
            Some(text.as_str())
        );
    }
    let cmake = std::fs::read_to_string(dir.with_file_name("CMakeLists.txt")).unwrap();
    for (.., n, _) in ALL_TYPES.iter().filter(|(p, ..)| *p == "haltere_msgs") {
        assert!(
            cmake.contains(&format!("\"msg/{n}.msg\"")),
            "CMakeLists.txt does not generate {n}"
        );
    }
}

#[test]
fn constants_equal_the_definitions() {
    let check = |def: &str, rust: &[(&str, i64)]| {
        let (_, constants) = parse_definition(def);
        let parsed: Vec<(String, i64)> = constants
            .iter()
            .map(|(_, n, v)| (n.clone(), v.parse().unwrap()))
            .collect();
        let rust: Vec<(String, i64)> = rust.iter().map(|(n, v)| (n.to_string(), *v)).collect();
        assert_eq!(rust, parsed);
    };
    check(
        Marker::DEFINITION,
        &[
            ("ARROW", Marker::ARROW.into()),
            ("CUBE", Marker::CUBE.into()),
            ("SPHERE", Marker::SPHERE.into()),
            ("CYLINDER", Marker::CYLINDER.into()),
            ("LINE_STRIP", Marker::LINE_STRIP.into()),
            ("LINE_LIST", Marker::LINE_LIST.into()),
            ("CUBE_LIST", Marker::CUBE_LIST.into()),
            ("SPHERE_LIST", Marker::SPHERE_LIST.into()),
            ("POINTS", Marker::POINTS.into()),
            ("TEXT_VIEW_FACING", Marker::TEXT_VIEW_FACING.into()),
            ("MESH_RESOURCE", Marker::MESH_RESOURCE.into()),
            ("TRIANGLE_LIST", Marker::TRIANGLE_LIST.into()),
            ("ARROW_STRIP", Marker::ARROW_STRIP.into()),
            ("ADD", Marker::ADD.into()),
            ("MODIFY", Marker::MODIFY.into()),
            ("DELETE", Marker::DELETE.into()),
            ("DELETEALL", Marker::DELETEALL.into()),
        ],
    );
    check(
        DiagnosticStatus::DEFINITION,
        &[
            ("OK", DiagnosticStatus::OK.into()),
            ("WARN", DiagnosticStatus::WARN.into()),
            ("ERROR", DiagnosticStatus::ERROR.into()),
            ("STALE", DiagnosticStatus::STALE.into()),
        ],
    );
}

// ---------------------------------------------------------------------------
// CDR round trips (the bytes a ros2-client publisher sends, decoded as a
// subscription does).

fn wire_bytes<T: Serialize>(value: &T) -> Vec<u8> {
    let body = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::to_bytes(value).unwrap();
    let rep_id = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::output_encoding();
    Bytes::from(SerializedPayload::new_from_bytes(rep_id, body)).to_vec()
}

fn from_wire<T: DeserializeOwned>(bytes: &[u8]) -> T {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(bytes)).unwrap();
    <CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::from_bytes(
        &payload.value,
        payload.representation_identifier,
    )
    .unwrap()
}

fn round_trip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(value: T) {
    let bytes = wire_bytes(&value);
    assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR_LE, options 0");
    assert_eq!(from_wire::<T>(&bytes), value);
}

fn stamp() -> Time {
    Time {
        sec: 42,
        nanosec: 123_456_789,
    }
}

fn v(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

#[test]
fn own_messages_round_trip_through_cdr() {
    round_trip(HaltereAfferents {
        header: Header::new(stamp(), "haltere_right"),
        side: "right".into(),
        stroke_cycle: 9,
        dt: 5e-5,
        num_sensilla: 110,
        beat_freq_hz: 200.0,
        settings_hash: 0x8000_0000_0000_0001,
        spike_counts: vec![0, 4, 65_535],
        stroke_phase: vec![0.0, 0.5, 6.25],
        theta: vec![],
        theta_dot: vec![],
        linear_acceleration: v(0.0, 0.0, 9.80665),
        linear_acceleration_covariance: [0.0; 9],
        input_stamp: Time {
            sec: 42,
            nanosec: 124_000_000,
        },
    });
    round_trip(HaltereState {
        header: Header::new(stamp(), "haltere_left"),
        side: "left".into(),
        gamma: -1.0,
        theta: 1e-4,
        theta_dot: -0.5,
        omega1: 1.0,
        omega2: 2.0,
        omega3: 3.0,
    });
    round_trip(NavCommand {
        header: Header::new(stamp(), "odom"),
        direction: v(0.0, 1.0, 0.0),
        sigma_obs: 0.25,
        target_range: 3.5,
        active: true,
    });
    round_trip(ControlDebug {
        header: Header::new(stamp(), "base_link"),
        active: false,
        torque_command: v(1e-7, 0.0, -1e-7),
        torque_damping: v(0.0, 2e-8, 0.0),
        rate_feedback: v(0.1, 0.2, 0.3),
        force_up_error: -1e-6,
        bank_to_turn: true,
        heading_command: 1.5,
        roll_command: 0.25,
    });
    round_trip(LockstepProgress {
        header: Header::new(stamp(), "haltere_sensing"),
        inputs: u64::MAX,
        outputs: 7,
    });
    round_trip(HaltereRateCycle {
        header: Header::new(stamp(), "base_link"),
        stroke_cycle: u32::MAX,
        start: Time::ZERO,
        end: stamp(),
        available: stamp(),
        angular_velocity: v(-1.0, 0.5, 2.0),
    });
    // A NaN rate (no estimate) is carried as such.
    let d = ControlDebug {
        rate_feedback: v(f64::NAN, f64::NAN, f64::NAN),
        ..ControlDebug::default()
    };
    let back: ControlDebug = from_wire(&wire_bytes(&d));
    assert!(back.rate_feedback.x.is_nan() && back.rate_feedback.z.is_nan());
}

#[test]
fn new_standard_messages_round_trip_through_cdr() {
    let header = Header::new(stamp(), "odom");
    let t = TransformStamped::world_to_body(
        stamp(),
        "odom",
        "base_link",
        Point {
            x: 1.0,
            y: 2.0,
            z: 3.0,
        },
        Quaternion::default(),
    );
    round_trip(TFMessage::single(t));
    let mut marker = Marker::line_strip_box(
        header.clone(),
        "bounds",
        2,
        Point::default(),
        Point {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        0.01,
        ColorRGBA::new(0.0, 1.0, 0.0, 0.5),
    );
    marker.uv_coordinates = vec![UVCoordinate { u: 0.5, v: 0.5 }];
    marker.mesh_file.data = vec![1, 2];
    round_trip(MarkerArray {
        markers: vec![Marker::delete_all(header.clone(), ""), marker],
    });
    let mut status = DiagnosticStatus {
        level: DiagnosticStatus::STALE,
        name: "n".into(),
        ..DiagnosticStatus::default()
    };
    status.push("k", 1.5);
    round_trip(DiagnosticArray {
        header,
        status: vec![status],
    });
    round_trip(EmptyRequest::default());
    round_trip(TriggerResponse::failed("no"));
    round_trip(SetBoolRequest { data: true });
    round_trip(SetBoolResponse::ok(""));
    round_trip(EmptyResponse::default());
    round_trip(TriggerRequest::default());
}

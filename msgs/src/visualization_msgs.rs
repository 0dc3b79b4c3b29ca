//! `visualization_msgs`: markers for viewers (`/arena/markers`, RViz and
//! Foxglove), with helpers for the shapes the arena needs (cylinders,
//! spheres, a box outline).

use serde::{Deserialize, Serialize};

use crate::{ros_type, ColorRGBA, CompressedImage, Duration, Header, Point, Pose, Vector3};

/// [`visualization_msgs/msg/UVCoordinate`](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/UVCoordinate.msg):
/// a texture coordinate of a [`Marker`] point.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct UVCoordinate {
    /// Horizontal texture coordinate, in `[0, 1]` (dimensionless).
    pub u: f32,
    /// Vertical texture coordinate, in `[0, 1]` (dimensionless).
    pub v: f32,
}
ros_type!(
    UVCoordinate,
    "visualization_msgs",
    "UVCoordinate",
    "float32 u\nfloat32 v\n"
);

/// [`visualization_msgs/msg/MeshFile`](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/MeshFile.msg):
/// a mesh sent inline with a [`Marker`] (`MESH_RESOURCE` with a
/// `mesh_resource` of `embedded://…`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name, whose extension tells the mesh format (`.dae`, `.stl`, …).
    pub filename: String,
    /// The file's content, bytes.
    pub data: Vec<u8>,
}
ros_type!(
    MeshFile,
    "visualization_msgs",
    "MeshFile",
    "string filename\nuint8[] data\n"
);

/// The Kilted `Marker.msg`, constants and fields, without comments.
const MARKER: &str = "int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string texture_resource
sensor_msgs/CompressedImage texture
UVCoordinate[] uv_coordinates
string text
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
";

/// [`visualization_msgs/msg/Marker`](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/Marker.msg)
/// (Kilted, with texture and embedded-mesh fields): one shape for a viewer.
/// On `/arena/markers` the frame is world ENU (`odom`) and lengths are m.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp (sim time) and the frame of `pose` and `points`.
    pub header: Header,
    /// Namespace; with `id` it names the marker (a new one replaces it).
    pub ns: String,
    /// Identifier within `ns`.
    pub id: i32,
    /// Shape: [`Marker::ARROW`], [`Marker::CUBE`], [`Marker::SPHERE`], ….
    pub r#type: i32,
    /// [`Marker::ADD`] (= `MODIFY`), [`Marker::DELETE`] or
    /// [`Marker::DELETEALL`].
    pub action: i32,
    /// Pose of the shape in `header.frame_id`: position m (the shape's
    /// centre), orientation shape → frame.
    pub pose: Pose,
    /// Size along the shape's own axes, m: the full extent of a cube,
    /// sphere or cylinder (diameter, diameter, height); `x` is the line
    /// width of `LINE_STRIP` / `LINE_LIST`.
    pub scale: Vector3,
    /// Colour of the whole shape (used when `colors` is empty).
    pub color: ColorRGBA,
    /// How long the marker stays after its last update; zero = forever.
    pub lifetime: Duration,
    /// Re-transform the marker into its frame every time it is drawn.
    pub frame_locked: bool,
    /// Vertices of `LINE_STRIP`, `LINE_LIST`, `POINTS`, `*_LIST` and
    /// `TRIANGLE_LIST`, m, in the pose's frame.
    pub points: Vec<Point>,
    /// Per-point colours, as many as `points`, or empty.
    pub colors: Vec<ColorRGBA>,
    /// Texture URI for `TRIANGLE_LIST` (`embedded://…` for `texture`);
    /// empty: none.
    pub texture_resource: String,
    /// An embedded texture image; empty here.
    pub texture: CompressedImage,
    /// Texture coordinates, one per point, or empty.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of `TEXT_VIEW_FACING`.
    pub text: String,
    /// Mesh URI of `MESH_RESOURCE` (`package://…`, `file://…`,
    /// `embedded://…`).
    pub mesh_resource: String,
    /// An embedded mesh; empty here.
    pub mesh_file: MeshFile,
    /// Use the mesh's own materials for `MESH_RESOURCE`.
    pub mesh_use_embedded_materials: bool,
}
ros_type!(Marker, "visualization_msgs", "Marker", MARKER);

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const MESH_RESOURCE: i32 = 10;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ARROW_STRIP: i32 = 12;

    pub const ADD: i32 = 0;
    pub const MODIFY: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;

    /// An `ADD` marker of shape `marker_type` with identity pose, zero
    /// scale, transparent black, living forever; set the rest.
    pub fn new(header: Header, ns: impl Into<String>, id: i32, marker_type: i32) -> Marker {
        Marker {
            header,
            ns: ns.into(),
            id,
            r#type: marker_type,
            action: Marker::ADD,
            ..Marker::default()
        }
    }

    /// An upright cylinder (axis along the frame's z, up in ENU) of
    /// `radius` and `height` (m) centred on `center` (m).
    pub fn cylinder(
        header: Header,
        ns: impl Into<String>,
        id: i32,
        center: Point,
        radius: f64,
        height: f64,
        color: ColorRGBA,
    ) -> Marker {
        let mut m = Marker::new(header, ns, id, Marker::CYLINDER);
        m.pose.position = center;
        m.scale = Vector3 {
            x: 2.0 * radius,
            y: 2.0 * radius,
            z: height,
        };
        m.color = color;
        m
    }

    /// A sphere of `radius` (m) centred on `center` (m).
    pub fn sphere(
        header: Header,
        ns: impl Into<String>,
        id: i32,
        center: Point,
        radius: f64,
        color: ColorRGBA,
    ) -> Marker {
        let mut m = Marker::new(header, ns, id, Marker::SPHERE);
        m.pose.position = center;
        let d = 2.0 * radius;
        m.scale = Vector3 { x: d, y: d, z: d };
        m.color = color;
        m
    }

    /// The twelve edges of the axis-aligned box from `min` to `max` (m, in
    /// `header.frame_id`) as one `LINE_STRIP` of `line_width` (m): the
    /// bottom rectangle, then round the top, dropping down each vertical
    /// edge once (three top-to-bottom edges are drawn twice).
    pub fn line_strip_box(
        header: Header,
        ns: impl Into<String>,
        id: i32,
        min: Point,
        max: Point,
        line_width: f64,
        color: ColorRGBA,
    ) -> Marker {
        let mut m = Marker::new(header, ns, id, Marker::LINE_STRIP);
        let corner = |i: usize, top: bool| {
            let (x, y) = [
                (min.x, min.y),
                (max.x, min.y),
                (max.x, max.y),
                (min.x, max.y),
            ][i % 4];
            Point {
                x,
                y,
                z: if top { max.z } else { min.z },
            }
        };
        // b0 b1 b2 b3 b0 t0 t1 b1 t1 t2 b2 t2 t3 b3 t3 t0
        m.points = (0..5).map(|i| corner(i, false)).collect();
        m.points.push(corner(0, true));
        for i in 1..4 {
            m.points.push(corner(i, true));
            m.points.push(corner(i, false));
            m.points.push(corner(i, true));
        }
        m.points.push(corner(0, true));
        m.scale.x = line_width;
        m.color = color;
        m
    }

    /// `DELETEALL`: removes every marker of the publisher (in `ns`, when
    /// not empty) before the ones that follow in the same array.
    pub fn delete_all(header: Header, ns: impl Into<String>) -> Marker {
        Marker {
            action: Marker::DELETEALL,
            ..Marker::new(header, ns, 0, Marker::ARROW)
        }
    }
}

/// [`visualization_msgs/msg/MarkerArray`](https://github.com/ros2/common_interfaces/blob/rolling/visualization_msgs/msg/MarkerArray.msg).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers, applied in order.
    pub markers: Vec<Marker>,
}
ros_type!(
    MarkerArray,
    "visualization_msgs",
    "MarkerArray",
    "Marker[] markers\n"
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Time;

    fn header() -> Header {
        Header::new(Time { sec: 1, nanosec: 0 }, "odom")
    }

    #[test]
    fn shapes_have_their_sizes() {
        let red = ColorRGBA::new(1.0, 0.0, 0.0, 1.0);
        let c = Marker::cylinder(
            header(),
            "obstacles",
            3,
            Point {
                x: 1.0,
                y: 2.0,
                z: 0.5,
            },
            0.1,
            1.0,
            red,
        );
        assert_eq!(
            (c.r#type, c.action, c.id),
            (Marker::CYLINDER, Marker::ADD, 3)
        );
        assert_eq!((c.scale.x, c.scale.y, c.scale.z), (0.2, 0.2, 1.0));
        assert_eq!(c.pose.orientation.w, 1.0);
        let s = Marker::sphere(header(), "target", 0, Point::default(), 0.05, red);
        assert_eq!((s.r#type, s.scale.z), (Marker::SPHERE, 0.1));
        assert_eq!(Marker::delete_all(header(), "").action, Marker::DELETEALL);
    }

    #[test]
    fn the_box_outline_covers_all_twelve_edges() {
        let min = Point {
            x: -1.0,
            y: -2.0,
            z: 0.0,
        };
        let max = Point {
            x: 1.0,
            y: 2.0,
            z: 3.0,
        };
        let m = Marker::line_strip_box(header(), "bounds", 0, min, max, 0.01, ColorRGBA::default());
        assert_eq!(m.r#type, Marker::LINE_STRIP);
        assert_eq!(m.scale.x, 0.01);
        let key = |p: &Point| (p.x as i32, p.y as i32, p.z as i32);
        let mut edges: Vec<_> = m
            .points
            .windows(2)
            .map(|w| {
                let (a, b) = (key(&w[0]), key(&w[1]));
                // Each segment is along one axis.
                let changed = [a.0 != b.0, a.1 != b.1, a.2 != b.2];
                assert_eq!(changed.iter().filter(|c| **c).count(), 1, "{a:?} {b:?}");
                if a < b {
                    (a, b)
                } else {
                    (b, a)
                }
            })
            .collect();
        edges.sort();
        edges.dedup();
        assert_eq!(edges.len(), 12);
        assert!(m.points.iter().all(|p| [min.x, max.x].contains(&p.x)
            && [min.y, max.y].contains(&p.y)
            && [min.z, max.z].contains(&p.z)));
    }
}

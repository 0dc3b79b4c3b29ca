//! The arena as `visualization_msgs/MarkerArray` for RViz or Foxglove.

use behaviour::Scenario;
use haltere_msgs::{ColorRGBA, Header, Marker, MarkerArray, Point, Time};
use nalgebra::Vector3 as V3;

/// The arena as markers in the world frame (ENU): a `DELETEALL`, then the
/// cylinders (grey), the target (green sphere of the capture radius) and
/// the box's edges (white lines).
pub fn arena_markers(scenario: &Scenario, world_frame: &str) -> MarkerArray {
    let header = Header::new(Time::ZERO, world_frame);
    let h = scenario.arena.height_m;
    let mut markers = vec![Marker::delete_all(header.clone(), "")];
    for (i, c) in scenario.obstacles.iter().enumerate() {
        markers.push(Marker::cylinder(
            header.clone(),
            "obstacles",
            i as i32,
            Point::from_world_ned(&V3::new(c.x_m, c.y_m, -0.5 * h)),
            c.radius_m,
            h,
            ColorRGBA::new(0.6, 0.6, 0.6, 0.9),
        ));
    }
    markers.push(Marker::sphere(
        header.clone(),
        "target",
        0,
        Point::from_world_ned(&scenario.target.ned()),
        scenario.capture_radius_m,
        ColorRGBA::new(0.1, 0.8, 0.2, 0.8),
    ));
    let a = scenario.arena;
    markers.push(Marker::line_strip_box(
        header,
        "arena",
        0,
        // Per-axis minimum and maximum in ENU: (0, 0, 0) and (W, L, H).
        Point::from_world_ned(&V3::new(0.0, 0.0, 0.0)),
        Point::from_world_ned(&V3::new(a.length_m, a.width_m, -a.height_m)),
        0.02,
        ColorRGBA::new(1.0, 1.0, 1.0, 0.6),
    ));
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_marker_per_cylinder_plus_clear_target_and_box() {
        let s = Scenario::random(3, &behaviour::GeneratorParams::default());
        let m = arena_markers(&s, "odom");
        assert!(!s.obstacles.is_empty());
        assert_eq!(m.markers.len(), s.obstacles.len() + 3);
        assert!(m.markers.iter().all(|k| k.header.frame_id == "odom"));
        // The target sphere sits at the target, in ENU (x east = NED y).
        let t = &m.markers[s.obstacles.len() + 1];
        assert_eq!(t.pose.position.x, s.target.ned().y);
        assert_eq!(t.pose.position.z, -s.target.ned().z);
    }
}

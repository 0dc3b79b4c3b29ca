//! Arena and scenario files (§5.2.4): generation, validation, round trip.

use behaviour::{ArenaEvent, Cylinder, GeneratorParams, Scenario};
use nalgebra::Vector3;

#[test]
fn random_scenarios_are_deterministic_valid_and_within_olfactory_range() {
    let g = GeneratorParams::default();
    for seed in 0..200 {
        let a = Scenario::random(seed, &g);
        assert_eq!(a, Scenario::random(seed, &g), "seed {seed}");
        a.validate().unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert!(a.obstacles.len() >= 8, "seed {seed}: {}", a.obstacles.len());
        let range = (a.target.ned() - a.start_ned()).norm();
        assert!(range <= 15.0, "seed {seed}: range {range}");
        for c in &a.obstacles {
            assert!(c.surface_distance(&a.start_ned()) > g.clearance_m);
            assert!(c.surface_distance(&a.target.ned()) > g.clearance_m);
        }
    }
    assert_ne!(Scenario::random(1, &g), Scenario::random(2, &g));
}

#[test]
fn yaml_round_trip_is_exact() {
    let a = Scenario::random(42, &GeneratorParams::default());
    let text = a.to_yaml_string().unwrap();
    let b = Scenario::from_yaml_str(&text).unwrap();
    assert_eq!(a, b);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/s.yaml");
    a.save_yaml(&path).unwrap();
    assert_eq!(Scenario::from_yaml_file(&path).unwrap(), a);
}

#[test]
fn bad_scenarios_are_refused_naming_the_field() {
    let base = Scenario::empty_default();
    let field = |s: &Scenario| s.validate().unwrap_err().field().unwrap().to_owned();

    let mut s = base.clone();
    s.obstacles.push(Cylinder {
        x_m: s.target.x_m + 0.1,
        y_m: s.target.y_m,
        radius_m: 0.3,
    });
    assert_eq!(field(&s), "target");
    assert!(s
        .validate()
        .unwrap_err()
        .to_string()
        .contains("inside obstacle 0"));

    let mut s = base.clone();
    s.start.x_m = -1.0;
    assert_eq!(field(&s), "start.x_m");
    let mut s = base.clone();
    s.start.y_m = 11.0;
    assert_eq!(field(&s), "start.y_m");
    let mut s = base.clone();
    s.target.altitude_m = 6.0;
    assert_eq!(field(&s), "target.altitude_m");
    let mut s = base.clone();
    s.obstacles.push(Cylinder {
        x_m: 5.0,
        y_m: 5.0,
        radius_m: f64::NAN,
    });
    assert_eq!(field(&s), "obstacles[0].radius_m");
    let mut s = base.clone();
    s.obstacles.push(Cylinder {
        x_m: s.start.x_m,
        y_m: s.start.y_m,
        radius_m: 0.2,
    });
    assert_eq!(field(&s), "start");
    let mut s = base.clone();
    s.arena.height_m = 0.0;
    assert_eq!(field(&s), "arena.height_m");

    // Unknown fields are a parse error, not silently ignored.
    let text = base.to_yaml_string().unwrap() + "wind_m_s: 3\n";
    assert!(Scenario::from_yaml_str(&text).is_err());
}

#[test]
fn arena_events() {
    let mut s = Scenario::empty_default();
    s.obstacles.push(Cylinder {
        x_m: 5.0,
        y_m: 5.0,
        radius_m: 0.5,
    });
    assert_eq!(s.check(&Vector3::new(3.0, 5.0, -1.0)), ArenaEvent::Clear);
    assert_eq!(
        s.check(&Vector3::new(4.498, 5.0, -1.0)),
        ArenaEvent::Collided { index: 0 }
    );
    assert_eq!(
        s.check(&Vector3::new(3.0, 5.0, -5.1)),
        ArenaEvent::LeftArena
    );
    assert_eq!(
        s.check(&Vector3::new(3.0, 5.0, 0.01)),
        ArenaEvent::LeftArena
    );
    assert_eq!(
        s.check(&Vector3::new(-0.1, 5.0, -1.0)),
        ArenaEvent::LeftArena
    );
    assert_eq!(s.check(&s.target.ned()), ArenaEvent::ReachedTarget);
    let (d, i) = s.clearance(&Vector3::new(3.0, 5.0, -1.0));
    assert!((d - 1.5).abs() < 1e-12 && i == Some(0));
}

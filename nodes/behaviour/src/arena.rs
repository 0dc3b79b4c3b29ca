//! The flight environment of §5.2.4: a box 10 m wide, 20 m long and 5 m high
//! with vertical cylindrical columns from the ground to the ceiling, a start
//! point on the ground and a target (Fig. 5-3).
//!
//! World frame NED with the origin at a ground corner: `x ∈ [0, length]`
//! (north, the long side), `y ∈ [0, width]` (east), altitude `h = −z ∈ [0,
//! height]`. Leaving the box (including touching the ground after take-off)
//! ends a run; so does touching a cylinder, a collision.

use std::path::Path;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A scenario that failed validation or could not be read. `field` is the
/// path of the offending YAML field, e.g. `target`, `obstacles[3].radius_m`.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error("cannot parse scenario YAML: {0}")]
    Yaml(#[from] serde_norway::Error),
    #[error("cannot read or write {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl ScenarioError {
    fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
    /// The offending field, if the error is a validation error.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// Dimensions of the arena box, m (§5.2.4: 10 × 20 × 5 m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// Extent along x (north), m. §5.2.4: 20 m.
    pub length_m: f64,
    /// Extent along y (east), m. §5.2.4: 10 m.
    pub width_m: f64,
    /// Ceiling altitude, m. §5.2.4: 5 m.
    pub height_m: f64,
}

impl Default for Arena {
    fn default() -> Self {
        Self {
            length_m: 20.0,
            width_m: 10.0,
            height_m: 5.0,
        }
    }
}

impl Arena {
    /// Altitude above ground of an NED position, m: `h = −z`.
    #[inline]
    pub fn altitude(p_ned: &Vector3<f64>) -> f64 {
        -p_ned.z
    }

    /// Whether the NED point is inside the box (boundaries included),
    /// with `ground_tolerance_m` allowed below the ground.
    pub fn contains(&self, p: &Vector3<f64>, ground_tolerance_m: f64) -> bool {
        let h = Self::altitude(p);
        (0.0..=self.length_m).contains(&p.x)
            && (0.0..=self.width_m).contains(&p.y)
            && h >= -ground_tolerance_m
            && h <= self.height_m
    }

    /// Which face a point outside the box crossed ("north", "ceiling", …).
    pub fn exit_face(&self, p: &Vector3<f64>) -> &'static str {
        let h = Self::altitude(p);
        if h < 0.0 {
            "ground"
        } else if h > self.height_m {
            "ceiling"
        } else if p.x < 0.0 {
            "south wall (x < 0)"
        } else if p.x > self.length_m {
            "north wall (x > length)"
        } else if p.y < 0.0 {
            "west wall (y < 0)"
        } else {
            "east wall (y > width)"
        }
    }
}

/// A point on the ground, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point2 {
    pub x_m: f64,
    pub y_m: f64,
}

/// The target, a point in the air, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub x_m: f64,
    pub y_m: f64,
    /// Altitude above ground, m.
    pub altitude_m: f64,
}

impl Target {
    /// Position in NED, m.
    pub fn ned(&self) -> Vector3<f64> {
        Vector3::new(self.x_m, self.y_m, -self.altitude_m)
    }
}

/// A vertical cylinder from the ground to the ceiling (§5.2.4), m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    /// Axis position, north, m.
    pub x_m: f64,
    /// Axis position, east, m.
    pub y_m: f64,
    /// Radius, m.
    pub radius_m: f64,
}

impl Cylinder {
    /// Horizontal distance from an NED point to the surface, m (negative inside).
    #[inline]
    pub fn surface_distance(&self, p: &Vector3<f64>) -> f64 {
        let dx = p.x - self.x_m;
        let dy = p.y - self.y_m;
        (dx * dx + dy * dy).sqrt() - self.radius_m
    }
}

/// What the arena says about the fly's position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "event")]
pub enum ArenaEvent {
    /// Inside, clear of all cylinders.
    Clear,
    /// Within the capture radius of the target.
    ReachedTarget,
    /// Touching cylinder `index` (surface distance ≤ the fly's radius).
    Collided { index: usize },
    /// Outside the box.
    LeftArena,
}

/// A complete flight scenario (§5.2.4): arena, cylinders, start, target.
/// Stored as YAML in `launch_configs/scenarios/`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free-text name.
    #[serde(default)]
    pub name: String,
    /// Seed the scenario was generated from, if any (provenance only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default)]
    pub arena: Arena,
    /// Start point on the ground, m.
    pub start: Point2,
    /// Initial heading (azimuth from north, clockwise seen from above), deg.
    #[serde(default)]
    pub start_heading_deg: f64,
    pub target: Target,
    /// Distance to the target that counts as reaching it, m.
    #[serde(default = "default_capture")]
    pub capture_radius_m: f64,
    /// Radius of the fly for collisions, m (a blowfly body is ~1 cm long).
    #[serde(default = "default_fly_radius")]
    pub fly_radius_m: f64,
    /// Longest flight, s.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    #[serde(default)]
    pub obstacles: Vec<Cylinder>,
}

fn default_capture() -> f64 {
    0.1
}
fn default_fly_radius() -> f64 {
    0.005
}
fn default_duration() -> f64 {
    20.0
}

/// How random scenarios are drawn (uniform distributions), m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeneratorParams {
    pub arena: Arena,
    /// Number of cylinders, drawn uniformly from `[min, max]`.
    pub obstacles_min: usize,
    pub obstacles_max: usize,
    /// Cylinder radius range, m (Fig. 5-3: "randomly selected diameters").
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    /// Cylinders are drawn with their axes in `x ∈ [x_min, x_max]`, m.
    pub obstacle_x_min_m: f64,
    pub obstacle_x_max_m: f64,
    /// Start `x`, m (Fig. 5-3: the start is at one end); `y` is drawn in the middle 40 %.
    pub start_x_m: f64,
    /// Target `x` range, m, and altitude range, m (the far end of the arena).
    pub target_x_min_m: f64,
    pub target_x_max_m: f64,
    pub target_altitude_min_m: f64,
    pub target_altitude_max_m: f64,
    /// Smallest surface clearance of a cylinder from start and target, m.
    pub clearance_m: f64,
    /// Smallest gap between two cylinders, m.
    pub gap_m: f64,
    /// Largest start–target range, m: keep it below the olfactory threshold
    /// (15 m, §5.2.1.1) or the fly never takes off.
    pub max_target_range_m: f64,
    pub duration_s: f64,
}

impl Default for GeneratorParams {
    fn default() -> Self {
        Self {
            arena: Arena::default(),
            obstacles_min: 12,
            obstacles_max: 20,
            radius_min_m: 0.1,
            radius_max_m: 0.4,
            obstacle_x_min_m: 2.5,
            obstacle_x_max_m: 12.5,
            start_x_m: 1.0,
            target_x_min_m: 13.0,
            target_x_max_m: 14.5,
            target_altitude_min_m: 0.5,
            target_altitude_max_m: 1.5,
            clearance_m: 0.8,
            gap_m: 0.3,
            max_target_range_m: 14.5,
            duration_s: 20.0,
        }
    }
}

impl Scenario {
    /// The default arena with no obstacles, start at (1, 5), target at
    /// (14, 5, 1 m).
    pub fn empty_default() -> Self {
        Self {
            name: "empty".into(),
            seed: None,
            arena: Arena::default(),
            start: Point2 { x_m: 1.0, y_m: 5.0 },
            start_heading_deg: 0.0,
            target: Target {
                x_m: 14.0,
                y_m: 5.0,
                altitude_m: 1.0,
            },
            capture_radius_m: default_capture(),
            fly_radius_m: default_fly_radius(),
            duration_s: default_duration(),
            obstacles: Vec::new(),
        }
    }

    /// Start position, NED, on the ground, m.
    pub fn start_ned(&self) -> Vector3<f64> {
        Vector3::new(self.start.x_m, self.start.y_m, 0.0)
    }

    /// A random scenario from `seed` (ChaCha8, so identical on every
    /// platform). Cylinders that would overlap each other or come within
    /// `clearance_m` of start or target are redrawn (at most 200 tries each).
    pub fn random(seed: u64, g: &GeneratorParams) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = g.arena;
        let start = Point2 {
            x_m: g.start_x_m,
            y_m: rng.random_range(0.3 * a.width_m..=0.7 * a.width_m),
        };
        let mut target;
        let mut tries = 0;
        loop {
            target = Target {
                x_m: rng.random_range(g.target_x_min_m..=g.target_x_max_m),
                y_m: rng.random_range(0.2 * a.width_m..=0.8 * a.width_m),
                altitude_m: rng.random_range(g.target_altitude_min_m..=g.target_altitude_max_m),
            };
            let d = (target.ned() - Vector3::new(start.x_m, start.y_m, 0.0)).norm();
            tries += 1;
            if d <= g.max_target_range_m || tries > 200 {
                break;
            }
        }
        let n = rng.random_range(g.obstacles_min..=g.obstacles_max.max(g.obstacles_min));
        let mut obstacles: Vec<Cylinder> = Vec::with_capacity(n);
        let start_ned = Vector3::new(start.x_m, start.y_m, 0.0);
        let target_ned = target.ned();
        for _ in 0..n {
            for _ in 0..200 {
                let r = rng.random_range(g.radius_min_m..=g.radius_max_m);
                let c = Cylinder {
                    x_m: rng.random_range(g.obstacle_x_min_m..=g.obstacle_x_max_m),
                    y_m: rng.random_range(r..=a.width_m - r),
                    radius_m: r,
                };
                let ok = c.surface_distance(&start_ned) > g.clearance_m
                    && c.surface_distance(&target_ned) > g.clearance_m
                    && obstacles.iter().all(|o| {
                        let d = ((o.x_m - c.x_m).powi(2) + (o.y_m - c.y_m).powi(2)).sqrt();
                        d - o.radius_m - c.radius_m > g.gap_m
                    });
                if ok {
                    obstacles.push(c);
                    break;
                }
            }
        }
        Self {
            name: format!("random arena, seed {seed}"),
            seed: Some(seed),
            arena: a,
            start,
            start_heading_deg: 0.0,
            target,
            capture_radius_m: default_capture(),
            fly_radius_m: default_fly_radius(),
            duration_s: g.duration_s,
            obstacles,
        }
    }

    /// Checks the scenario; the error names the first bad field.
    ///
    /// Refused: non-finite or non-positive sizes, a start or target outside
    /// the arena, a start or target inside (or touching) a cylinder, a
    /// cylinder with its axis outside the arena.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let fin = |field: &str, v: f64| -> Result<(), ScenarioError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ScenarioError::invalid(field, format!("{v} is not finite")))
            }
        };
        let pos = |field: &str, v: f64| -> Result<(), ScenarioError> {
            fin(field, v)?;
            if v > 0.0 {
                Ok(())
            } else {
                Err(ScenarioError::invalid(
                    field,
                    format!("must be > 0, got {v}"),
                ))
            }
        };
        let a = &self.arena;
        pos("arena.length_m", a.length_m)?;
        pos("arena.width_m", a.width_m)?;
        pos("arena.height_m", a.height_m)?;
        pos("capture_radius_m", self.capture_radius_m)?;
        pos("fly_radius_m", self.fly_radius_m)?;
        pos("duration_s", self.duration_s)?;
        fin("start_heading_deg", self.start_heading_deg)?;
        fin("start.x_m", self.start.x_m)?;
        fin("start.y_m", self.start.y_m)?;
        if !(self.start.x_m > 0.0 && self.start.x_m < a.length_m) {
            return Err(ScenarioError::invalid(
                "start.x_m",
                format!(
                    "start ({}, {}) is outside the arena: x must be in (0, {})",
                    self.start.x_m, self.start.y_m, a.length_m
                ),
            ));
        }
        if !(self.start.y_m > 0.0 && self.start.y_m < a.width_m) {
            return Err(ScenarioError::invalid(
                "start.y_m",
                format!(
                    "start ({}, {}) is outside the arena: y must be in (0, {})",
                    self.start.x_m, self.start.y_m, a.width_m
                ),
            ));
        }
        let t = &self.target;
        fin("target.x_m", t.x_m)?;
        fin("target.y_m", t.y_m)?;
        fin("target.altitude_m", t.altitude_m)?;
        for (field, v, hi) in [
            ("target.x_m", t.x_m, a.length_m),
            ("target.y_m", t.y_m, a.width_m),
            ("target.altitude_m", t.altitude_m, a.height_m),
        ] {
            if !(v > 0.0 && v < hi) {
                return Err(ScenarioError::invalid(
                    field,
                    format!("target is outside the arena: {field} = {v} must be in (0, {hi})"),
                ));
            }
        }
        let start = self.start_ned();
        let target = t.ned();
        for (i, c) in self.obstacles.iter().enumerate() {
            fin(&format!("obstacles[{i}].x_m"), c.x_m)?;
            fin(&format!("obstacles[{i}].y_m"), c.y_m)?;
            pos(&format!("obstacles[{i}].radius_m"), c.radius_m)?;
            if !(0.0..=a.length_m).contains(&c.x_m) || !(0.0..=a.width_m).contains(&c.y_m) {
                return Err(ScenarioError::invalid(
                    format!("obstacles[{i}]"),
                    format!("axis ({}, {}) is outside the arena", c.x_m, c.y_m),
                ));
            }
            if c.surface_distance(&target) <= self.capture_radius_m {
                return Err(ScenarioError::invalid(
                    "target",
                    format!(
                        "target ({}, {}, {}) is inside obstacle {i} (centre ({}, {}), radius {} m)",
                        t.x_m, t.y_m, t.altitude_m, c.x_m, c.y_m, c.radius_m
                    ),
                ));
            }
            if c.surface_distance(&start) <= self.fly_radius_m {
                return Err(ScenarioError::invalid(
                    "start",
                    format!(
                        "start ({}, {}) is inside obstacle {i} (centre ({}, {}), radius {} m)",
                        self.start.x_m, self.start.y_m, c.x_m, c.y_m, c.radius_m
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Parses and validates YAML text.
    pub fn from_yaml_str(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = serde_norway::from_str(text)?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_yaml_str(&text)
    }

    /// YAML text (with a unit header comment).
    pub fn to_yaml_string(&self) -> Result<String, ScenarioError> {
        let body = serde_norway::to_string(self)?;
        Ok(format!(
            "# haltere flight scenario (dissertation §5.2.4). World frame NED, origin at a ground\n\
             # corner: x north along the 20 m side, y east, altitude up. Lengths m, angles deg, time s.\n{body}"
        ))
    }

    /// Writes the scenario as YAML (creating the directory).
    pub fn save_yaml(&self, path: impl AsRef<Path>) -> Result<(), ScenarioError> {
        let path = path.as_ref();
        let io = |source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        std::fs::write(path, self.to_yaml_string()?).map_err(io)
    }

    /// Smallest surface clearance to any cylinder, m (`+∞` with none), and its index.
    pub fn clearance(&self, p: &Vector3<f64>) -> (f64, Option<usize>) {
        let mut best = (f64::INFINITY, None);
        for (i, c) in self.obstacles.iter().enumerate() {
            let d = c.surface_distance(p);
            if d < best.0 {
                best = (d, Some(i));
            }
        }
        best
    }

    /// Classifies an NED position: target, collision, out of bounds or clear.
    /// Collisions take precedence over reaching the target.
    pub fn check(&self, p: &Vector3<f64>) -> ArenaEvent {
        if !self.arena.contains(p, 0.0) {
            return ArenaEvent::LeftArena;
        }
        if let (d, Some(i)) = self.clearance(p) {
            if d <= self.fly_radius_m {
                return ArenaEvent::Collided { index: i };
            }
        }
        if (p - self.target.ned()).norm() <= self.capture_radius_m {
            return ArenaEvent::ReachedTarget;
        }
        ArenaEvent::Clear
    }
}

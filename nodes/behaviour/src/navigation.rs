//! Behavioural decision logic, dissertation §5.2.1, eqs. (5-5)–(5-14).
//!
//! Each activation function gives a scalar in `[0, 1]` (or `[−1, 1]` for
//! altitude) that scales a unit vector; the gained sum of the responses,
//! normalised, is the navigation direction `û_control` (5-14). All vectors are
//! world frame NED (x north, y east, z down), SI units.
//!
//! | eq. | quantity | here |
//! |---|---|---|
//! | (5-5) | `σ_h = 1/(1+exp(G_LR (R_tgt − R_thr)))`, `u_h = σ_h û_t` | [`long_range_activation`] |
//! | (5-6) | `σ_alt = 2/(1+exp(G_alt (Z − Z_d))) − 1`, `u_alt = σ_alt û_z` | [`altitude_activation`] |
//! | (5-7) | `û_lr = (u_h + u_alt)/‖u_h + u_alt‖` | [`Brain::step`] |
//! | (5-8) | `σ_obs = 1/(1+exp(−G_obs (V_perp/R_obs − K_thr)))` | [`obstacle_response`] |
//! | (5-9) | `u_obs = −σ_obs r̂_obs`, summed over the 3 nearest | [`obstacle_response`] |
//! | (5-10)–(5-13) | proportional-navigation vector `û_sr` | [`close_range_vector`] |
//! | (5-14) | `û_control = (G1 u_obs + G2 û_lr + G3 û_sr)/‖…‖` | [`Brain::step`] |
//!
//! The dissertation gives the two thresholds (15 m olfactory, 1.5 m optical)
//! but none of the gains; the defaults of [`BehaviourParams`] are this
//! project's choices, documented field by field: `G1`, `K_threshold` and
//! `G_obs` fitted on training arenas against success, time to target and
//! dithering (docs/chapter5.md), the others chosen by hand. The first
//! hand-chosen set is [`BehaviourParams::first_guess`].

use haltere_frames::{check_non_negative, check_positive, FieldError};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::arena::{Arena, Scenario};
use crate::sigmoid;

/// "Up" in NED: the `û_z` of (5-6).
#[inline]
pub fn up() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -1.0)
}

/// Parameters of the decision logic (§5.2.1). Units in the field names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BehaviourParams {
    /// `R_threshold` of (5-5), m. §5.2.1.1: 15 m.
    pub olfactory_range_m: f64,
    /// `G_LR` of (5-5), 1/m. Not given in the text; 2 /m makes σ_h go from
    /// 0.12 to 0.88 over ±1 m about the threshold.
    pub g_lr_per_m: f64,
    /// `σ_h` above which the fly leaves the ground (§5.2.1: "until the time
    /// that the olfactory signal rises above some threshold"). Default 0.5,
    /// i.e. take-off once the target is within `olfactory_range_m`.
    pub takeoff_activation: f64,
    /// `Z_desired` of (5-6), altitude above ground, m. Not given; 1 m.
    pub desired_altitude_m: f64,
    /// `G_alt` of (5-6), 1/m. Not given; 2 /m (slope of σ_alt at Z_d is
    /// G_alt/2 = 1 per metre of error).
    pub g_alt_per_m: f64,
    /// `K_threshold` of (5-8): angular growth rate `V_perp/R` at which
    /// avoidance is half active, 1/s. Not given; 5.8 /s, fitted
    /// (docs/chapter5.md, "The gain fit"): at 2 m/s the response is half on
    /// 0.34 m from the surface. The first guess was 1.5 /s.
    pub obstacle_threshold_per_s: f64,
    /// `G_obs` of (5-8), s. Not given; 1.2 s, fitted (first guess 4 s).
    pub g_obs_s: f64,
    /// Number of nearest obstacles whose responses are summed (§5.2.1.3: 3).
    pub nearest_obstacles: usize,
    /// Optical acquisition range of §5.2.1.4, m: 1.5 m.
    pub optical_range_m: f64,
    /// Gain of the σ_sr sigmoid, 1/m: `σ_sr = 1/(1+exp(G_sr (R − R_opt)))`.
    /// Not given; 8 /m.
    pub g_sr_per_m: f64,
    /// `G1` of (5-14), weight of obstacle avoidance. Not given; 1.85,
    /// fitted (first guess 3; with 3 the summed avoidance of two cylinders
    /// either side swings the direction by ~100° at every step of the
    /// heading, the dithering of docs/chapter5.md).
    pub g1: f64,
    /// `G2` of (5-14), weight of the long-range vector. Not given; 1.
    pub g2: f64,
    /// `G3` of (5-14), weight of the close-range vector. Not given; 3
    /// (§5.2.1.5: avoidance and close range have precedence over long range).
    pub g3: f64,
}

impl Default for BehaviourParams {
    fn default() -> Self {
        Self {
            olfactory_range_m: 15.0,
            g_lr_per_m: 2.0,
            takeoff_activation: 0.5,
            desired_altitude_m: 1.0,
            g_alt_per_m: 2.0,
            obstacle_threshold_per_s: 5.8,
            g_obs_s: 1.2,
            nearest_obstacles: 3,
            optical_range_m: 1.5,
            g_sr_per_m: 8.0,
            g1: 1.85,
            g2: 1.0,
            g3: 3.0,
        }
    }
}

impl BehaviourParams {
    /// The gains this project first chose by hand (documented field by field
    /// above, before the fit of docs/chapter5.md), kept as a preset. With
    /// them most arenas dither (docs/chapter5.md, "No dithering").
    pub fn first_guess() -> Self {
        Self {
            olfactory_range_m: 15.0,
            g_lr_per_m: 2.0,
            takeoff_activation: 0.5,
            desired_altitude_m: 1.0,
            g_alt_per_m: 2.0,
            obstacle_threshold_per_s: 1.5,
            g_obs_s: 4.0,
            nearest_obstacles: 3,
            optical_range_m: 1.5,
            g_sr_per_m: 8.0,
            g1: 3.0,
            g2: 1.0,
            g3: 3.0,
        }
    }

    /// Every value finite; ranges and gains `> 0` (the `G1…G3` weights `≥ 0`),
    /// `takeoff_activation` in (0, 1), at least one nearest obstacle.
    pub fn validate(&self) -> Result<(), FieldError> {
        let positive = [
            ("olfactory_range_m", self.olfactory_range_m),
            ("g_lr_per_m", self.g_lr_per_m),
            ("desired_altitude_m", self.desired_altitude_m),
            ("g_alt_per_m", self.g_alt_per_m),
            ("obstacle_threshold_per_s", self.obstacle_threshold_per_s),
            ("g_obs_s", self.g_obs_s),
            ("optical_range_m", self.optical_range_m),
            ("g_sr_per_m", self.g_sr_per_m),
        ];
        for (field, v) in positive {
            check_positive(field, v)?;
        }
        for (field, v) in [("g1", self.g1), ("g2", self.g2), ("g3", self.g3)] {
            check_non_negative(field, v)?;
        }
        if !(self.takeoff_activation > 0.0 && self.takeoff_activation < 1.0) {
            return Err(FieldError::new(
                "takeoff_activation",
                format!("must be in (0, 1), got {}", self.takeoff_activation),
            ));
        }
        if self.nearest_obstacles == 0 {
            return Err(FieldError::new("nearest_obstacles", "must be at least 1"));
        }
        Ok(())
    }
}

/// Long-range (olfactory) activation (5-5): `σ_h = 1/(1 + exp(G_LR (R − R_thr)))`,
/// with `R` the range to the target, m. 0.5 at the threshold, → 1 inside it.
#[inline]
pub fn long_range_activation(range_m: f64, p: &BehaviourParams) -> f64 {
    sigmoid(-p.g_lr_per_m * (range_m - p.olfactory_range_m))
}

/// Altitude activation (5-6): `σ_alt = 2/(1 + exp(G_alt (Z − Z_d))) − 1
/// = −tanh(G_alt (Z − Z_d)/2)`, with `Z` the altitude above ground, m.
/// Positive (climb) below `Z_d`, negative above, in `(−1, 1)`.
#[inline]
pub fn altitude_activation(altitude_m: f64, p: &BehaviourParams) -> f64 {
    -(0.5 * p.g_alt_per_m * (altitude_m - p.desired_altitude_m)).tanh()
}

/// One obstacle's looming response, (5-8)/(5-9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObstacleResponse {
    /// Index into the arena's obstacle list.
    pub index: usize,
    /// Horizontal range from the fly to the cylinder surface, m (≥ 1 mm).
    pub range_m: f64,
    /// `V_perp`: velocity component along the line of sight towards the
    /// obstacle (closing speed, > 0 when approaching), m/s.
    pub closing_speed_m_s: f64,
    /// `σ_obs` of (5-8).
    pub activation: f64,
    /// `u_obs = −σ_obs r̂_obs` (5-9), NED, horizontal; `r̂_obs` is the
    /// horizontal line of sight from the fly to the cylinder axis.
    pub vector: Vector3<f64>,
}

/// Looming response to one vertical cylinder, (5-8)/(5-9).
///
/// `R_obs` is the horizontal range to the surface (the cylinders span the
/// full height), `V_perp = V · r̂_obs` (the text: "the magnitude of the
/// velocity component along the range vector"; its sign is kept so that a
/// receding obstacle gives σ_obs → 0):
/// ```text
/// σ_obs = 1 / (1 + exp(−G_obs (V_perp / R_obs − K_thr)))
/// u_obs = −σ_obs r̂_obs
/// ```
pub fn obstacle_response(
    index: usize,
    fly_ned: &Vector3<f64>,
    vel_ned: &Vector3<f64>,
    centre_xy: (f64, f64),
    radius_m: f64,
    p: &BehaviourParams,
) -> ObstacleResponse {
    let d = Vector3::new(centre_xy.0 - fly_ned.x, centre_xy.1 - fly_ned.y, 0.0);
    let dist = d.norm();
    let los = if dist > 1e-12 { d / dist } else { Vector3::x() };
    let range = (dist - radius_m).max(1e-3);
    let v_perp = vel_ned.x * los.x + vel_ned.y * los.y;
    let activation = sigmoid(p.g_obs_s * (v_perp / range - p.obstacle_threshold_per_s));
    ObstacleResponse {
        index,
        range_m: range,
        closing_speed_m_s: v_perp,
        activation,
        vector: -activation * los,
    }
}

/// Close-range target acquisition, (5-10)–(5-13): the proportional-navigation
/// unit vector (without the factor `σ_sr`).
///
/// ```text
/// ΔV = V_fly − V_tar,  r̂_LOS = (P_tar − P_fly)/‖·‖
/// ΔV_par = (ΔV·r̂_LOS) r̂_LOS,  ΔV_perp = ΔV − ΔV_par
/// û = (ΔV_par − ΔV_perp)/‖ΔV_par − ΔV_perp‖
/// ```
/// The text does not say what happens when the fly is not closing on the
/// target (ΔV·r̂ ≤ 0) or barely moving; there the literal vector would point
/// away from the target. We use `|ΔV·r̂_LOS| r̂_LOS` for the parallel part (the
/// literal formula whenever the fly closes) and return `r̂_LOS` itself when
/// `‖ΔV‖ < 1 cm/s`.
pub fn close_range_vector(
    fly_ned: &Vector3<f64>,
    vel_ned: &Vector3<f64>,
    target_ned: &Vector3<f64>,
    target_vel_ned: &Vector3<f64>,
) -> Vector3<f64> {
    let rel = target_ned - fly_ned;
    let dist = rel.norm();
    if dist < 1e-9 {
        return Vector3::zeros();
    }
    let los = rel / dist;
    let dv = vel_ned - target_vel_ned;
    if dv.norm() < 1e-2 {
        return los;
    }
    let along = dv.dot(&los);
    let par = along.abs() * los;
    let perp = dv - along * los;
    let u = par - perp;
    let n = u.norm();
    if n < 1e-12 {
        los
    } else {
        u / n
    }
}

/// Everything the brain computed in one step (for logging and plots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavigationOutput {
    /// `û_control` of (5-14), NED unit vector (zero before take-off).
    pub direction: Vector3<f64>,
    /// Whether the fly has been activated (σ_h passed the take-off threshold).
    pub active: bool,
    /// Range to the target, m.
    pub target_range_m: f64,
    /// σ_h of (5-5).
    pub sigma_h: f64,
    /// σ_alt of (5-6).
    pub sigma_alt: f64,
    /// σ_sr of §5.2.1.4.
    pub sigma_sr: f64,
    /// Sum of σ_obs over the nearest obstacles (0 … `nearest_obstacles`).
    pub sigma_obs_sum: f64,
    /// `û_lr` of (5-7).
    pub u_lr: Vector3<f64>,
    /// `u_obs` summed over the nearest obstacles, (5-9).
    pub u_obs: Vector3<f64>,
    /// `σ_sr û_sr` of (5-13).
    pub u_sr: Vector3<f64>,
}

/// The decision logic of Fig. 5-1 with its take-off latch.
#[derive(Debug, Clone)]
pub struct Brain {
    params: BehaviourParams,
    active: bool,
    last_direction: Vector3<f64>,
    /// Scratch for the nearest-obstacle search (no allocation per step).
    scratch: Vec<(f64, usize)>,
}

impl Brain {
    /// A brain on the ground, not yet activated. Validates the parameters.
    pub fn new(params: BehaviourParams) -> Result<Self, FieldError> {
        params.validate()?;
        Ok(Self {
            params,
            active: false,
            last_direction: Vector3::x(),
            scratch: Vec::new(),
        })
    }

    pub fn params(&self) -> &BehaviourParams {
        &self.params
    }

    /// Whether the fly has taken off.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// One decision step from the fly's NED position and velocity.
    ///
    /// The composite (5-14) is normalised; if its norm vanishes (responses
    /// cancelling exactly) the previous direction is kept.
    pub fn step(
        &mut self,
        scenario: &Scenario,
        fly_ned: &Vector3<f64>,
        vel_ned: &Vector3<f64>,
    ) -> NavigationOutput {
        let p = self.params;
        let target = scenario.target.ned();
        let rel = target - fly_ned;
        let range = rel.norm();
        let sigma_h = long_range_activation(range, &p);
        if sigma_h >= p.takeoff_activation {
            self.active = true;
        }
        // (5-5): horizontal unit vector towards the target.
        let horiz = Vector3::new(rel.x, rel.y, 0.0);
        let u_t = if horiz.norm() > 1e-9 {
            horiz.normalize()
        } else {
            Vector3::zeros()
        };
        let altitude = Arena::altitude(fly_ned);
        let sigma_alt = altitude_activation(altitude, &p);
        let lr = sigma_h * u_t + sigma_alt * up();
        let u_lr = if lr.norm() > 1e-12 {
            lr.normalize()
        } else {
            Vector3::zeros()
        };
        // (5-8)/(5-9) over the nearest obstacles.
        let obstacles = &scenario.obstacles;
        self.scratch.clear();
        self.scratch.extend(
            obstacles
                .iter()
                .enumerate()
                .map(|(i, c)| (c.surface_distance(fly_ned), i)),
        );
        let k = p.nearest_obstacles.min(self.scratch.len());
        if k > 0 && k < self.scratch.len() {
            self.scratch
                .select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
        }
        let mut u_obs = Vector3::zeros();
        let mut sigma_obs_sum = 0.0;
        for &(_, i) in &self.scratch[..k] {
            let c = &obstacles[i];
            let r = obstacle_response(i, fly_ned, vel_ned, (c.x_m, c.y_m), c.radius_m, &p);
            u_obs += r.vector;
            sigma_obs_sum += r.activation;
        }
        // (5-10)–(5-13).
        let sigma_sr = sigmoid(-p.g_sr_per_m * (range - p.optical_range_m));
        let u_sr = sigma_sr * close_range_vector(fly_ned, vel_ned, &target, &Vector3::zeros());
        // (5-14).
        let sum = p.g1 * u_obs + p.g2 * u_lr + p.g3 * u_sr;
        let direction = if !self.active {
            Vector3::zeros()
        } else if sum.norm() > 1e-9 {
            let d = sum.normalize();
            self.last_direction = d;
            d
        } else {
            self.last_direction
        };
        NavigationOutput {
            direction,
            active: self.active,
            target_range_m: range,
            sigma_h,
            sigma_alt,
            sigma_sr,
            sigma_obs_sum,
            u_lr,
            u_obs,
            u_sr,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn activations_are_one_half_at_their_thresholds() {
        let p = BehaviourParams::default();
        assert_relative_eq!(long_range_activation(15.0, &p), 0.5, epsilon = 1e-15);
        assert_relative_eq!(altitude_activation(1.0, &p), 0.0, epsilon = 1e-15);
        // (5-6) literally equals −tanh(G (Z − Zd)/2).
        let z = 0.3;
        let literal = 2.0 / (1.0 + (p.g_alt_per_m * (z - p.desired_altitude_m)).exp()) - 1.0;
        assert_relative_eq!(altitude_activation(z, &p), literal, epsilon = 1e-15);
        // Limits.
        assert!(long_range_activation(0.0, &p) > 0.999_999);
        assert!(long_range_activation(40.0, &p) < 1e-9);
        assert!(altitude_activation(-100.0, &p) > 0.999_999);
        assert!(altitude_activation(100.0, &p) < -0.999_999);
    }

    #[test]
    fn obstacle_response_points_away_and_needs_closing_speed() {
        let p = BehaviourParams::default();
        let fly = Vector3::new(0.0, 0.0, -1.0);
        // Cylinder 2 m north (surface at 1.8 m), fly flying north at 2 m/s.
        let r = obstacle_response(0, &fly, &Vector3::new(2.0, 0.0, 0.0), (2.0, 0.0), 0.2, &p);
        assert_relative_eq!(r.range_m, 1.8, epsilon = 1e-12);
        assert_relative_eq!(r.closing_speed_m_s, 2.0, epsilon = 1e-12);
        let expect = sigmoid(p.g_obs_s * (2.0 / 1.8 - p.obstacle_threshold_per_s));
        assert_relative_eq!(r.activation, expect, epsilon = 1e-15);
        assert!(r.vector.x < 0.0 && r.vector.y.abs() < 1e-15 && r.vector.z == 0.0);
        assert_relative_eq!(r.vector.norm(), r.activation, epsilon = 1e-15);
        // Flying away: no response; flying past (perpendicular): V_perp = 0.
        let away = obstacle_response(0, &fly, &Vector3::new(-2.0, 0.0, 0.0), (2.0, 0.0), 0.2, &p);
        assert!(away.activation < 1e-3);
        let past = obstacle_response(0, &fly, &Vector3::new(0.0, 2.0, 0.0), (2.0, 0.0), 0.2, &p);
        assert_relative_eq!(
            past.activation,
            sigmoid(-p.g_obs_s * p.obstacle_threshold_per_s),
            epsilon = 1e-15
        );
        // Very close and closing fast: saturates at 1.
        let close = obstacle_response(0, &fly, &Vector3::new(2.0, 0.0, 0.0), (0.25, 0.0), 0.2, &p);
        assert!(close.activation > 0.999);
    }

    #[test]
    fn proportional_navigation_removes_the_line_of_sight_rate() {
        let fly = Vector3::zeros();
        let tgt = Vector3::new(1.0, 0.0, 0.0);
        // Closing straight on: the vector is the line of sight.
        let u = close_range_vector(&fly, &Vector3::new(1.0, 0.0, 0.0), &tgt, &Vector3::zeros());
        assert_relative_eq!(u, Vector3::x(), epsilon = 1e-15);
        // Closing with a sideways drift: the perpendicular part is reversed.
        let u = close_range_vector(&fly, &Vector3::new(1.0, 0.5, 0.0), &tgt, &Vector3::zeros());
        assert_relative_eq!(u, Vector3::new(1.0, -0.5, 0.0).normalize(), epsilon = 1e-15);
        // Hovering: fall back to the line of sight.
        let u = close_range_vector(&fly, &Vector3::zeros(), &tgt, &Vector3::zeros());
        assert_relative_eq!(u, Vector3::x(), epsilon = 1e-15);
        // Receding: still towards the target along the LOS.
        let u = close_range_vector(&fly, &Vector3::new(-1.0, 0.0, 0.0), &tgt, &Vector3::zeros());
        assert_relative_eq!(u, Vector3::x(), epsilon = 1e-15);
    }

    #[test]
    fn brain_output_is_a_unit_vector_with_the_right_limits() {
        use crate::arena::{Cylinder, Point2, Target};
        let mut s = Scenario::empty_default();
        s.start = Point2 { x_m: 1.0, y_m: 5.0 };
        s.target = Target {
            x_m: 12.0,
            y_m: 5.0,
            altitude_m: 1.0,
        };
        let mut b = Brain::new(BehaviourParams::default()).unwrap();
        // At the desired altitude, far from anything but inside 15 m: heads for the target.
        let fly = Vector3::new(2.0, 5.0, -1.0);
        let out = b.step(&s, &fly, &Vector3::zeros());
        assert!(out.active);
        assert_relative_eq!(out.direction.norm(), 1.0, epsilon = 1e-12);
        assert!(out.direction.x > 0.999, "{:?}", out.direction);
        // On the ground: climbs as well.
        let out = b.step(&s, &Vector3::new(1.0, 5.0, 0.0), &Vector3::zeros());
        assert!(out.direction.z < -0.3 && out.direction.x > 0.3);
        // An obstacle right ahead while flying fast at it (4 m/s, 0.3 m from
        // the surface: V/R ≈ 13 /s, well above K_threshold): the composite
        // turns back.
        s.obstacles.push(Cylinder {
            x_m: 2.5,
            y_m: 5.1,
            radius_m: 0.2,
        });
        let out = b.step(&s, &fly, &Vector3::new(4.0, 0.0, 0.0));
        assert!(out.sigma_obs_sum > 0.99, "{}", out.sigma_obs_sum);
        assert!(out.direction.x < 0.0);
        // Far from the target: not activated.
        let mut b = Brain::new(BehaviourParams::default()).unwrap();
        s.target.x_m = 19.5;
        s.start.x_m = 0.2;
        let out = b.step(&s, &Vector3::new(0.2, 5.0, 0.0), &Vector3::zeros());
        assert!(!out.active && out.direction == Vector3::zeros());
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let p = BehaviourParams {
            g1: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "g1");
        let p = BehaviourParams {
            optical_range_m: -1.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "optical_range_m");
    }
}

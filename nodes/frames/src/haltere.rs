//! Haltere frames `b` (right) and `c` (left) and the body ↔ haltere transforms,
//! dissertation eqs. (3-8)–(3-11).
//!
//! Figure 3-3, which would show the frames, is missing from the text. The only
//! right-handed frames that make (3-9)–(3-11) exact, with FRD body axes
//! (x1 forward, x2 right, x3 down), are (ERRATA, "Frames"):
//!
//! ```text
//! b1 = -x3            c1 = -x3             both stroke planes contain the yaw axis
//! b2 = -c x1 - s x2   c2 = +c x1 - s x2    stroke-plane normals (the γ rotation axis, A-2)
//! b3 = -s x1 + c x2   c3 = -s x1 - c x2    mid-stroke directions, swept back by α
//! s = sin α, c = cos α
//! ```
//!
//! In each haltere frame γ = 0 is mid-stroke with the stalk along `b3`; the
//! knob sits at `r (sin γ b1 + cos γ b3)` for θ = 0, and a positive θ moves it
//! towards `−f2` (App. A).
//!
//! # The sign of θ on the left haltere
//! Eq. (3-12) is used unchanged on both halteres, each in its own frame. So a
//! positive θ is an anterior bend on the right haltere and a **posterior** bend
//! on the left one. Anything that needs mirror-symmetric strain (the tension-only
//! sensilla of Ch. 4, Fig. 3-13) uses [`mirrored_deflection`], which flips the
//! sign on the left side only.

use crate::{BodyFrd, Side};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Angular rate components in one haltere frame, `(Ω1, Ω2, Ω3)` of eq. (3-1):
/// Ω1 along the vertical in-plane axis, Ω2 along the stroke-plane normal
/// (out of plane), Ω3 along the mid-stroke direction (horizontal in-plane).
pub type HaltereRates = Vector3<f64>;

/// Orientation of one haltere frame relative to the FRD body frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HaltereFrame {
    pub side: Side,
    /// Rows are `b1, b2, b3` (or `c1, c2, c3`) in FRD body components, so
    /// `Ω = rows · W` (eq. 3-8) and `W = rowsᵀ · Ω`.
    rows: Matrix3<f64>,
}

impl HaltereFrame {
    /// The frame of `side` for a stroke-plane setback angle `alpha` (rad).
    pub fn new(side: Side, alpha: f64) -> Self {
        let (s, c) = alpha.sin_cos();
        let rows = match side {
            Side::Right => Matrix3::new(
                0.0, 0.0, -1.0, //
                -c, -s, 0.0, //
                -s, c, 0.0,
            ),
            Side::Left => Matrix3::new(
                0.0, 0.0, -1.0, //
                c, -s, 0.0, //
                -s, -c, 0.0,
            ),
        };
        Self { side, rows }
    }

    /// Unit vectors `[e1, e2, e3]` of this frame in FRD body components.
    pub fn axes(&self) -> [Vector3<f64>; 3] {
        [0, 1, 2].map(|i| self.rows.row(i).transpose())
    }

    /// Body rates `W` (FRD, rad/s) into this haltere's components, eq. (3-8).
    #[inline]
    pub fn from_body(&self, w: &BodyFrd) -> HaltereRates {
        self.rows * w
    }

    /// Haltere components back into FRD body rates (exact inverse of
    /// [`Self::from_body`], the frame being orthonormal).
    #[inline]
    pub fn to_body(&self, omega: &HaltereRates) -> BodyFrd {
        self.rows.transpose() * omega
    }
}

/// The pair of haltere frames for one setback angle α.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HalterePairFrames {
    pub right: HaltereFrame,
    pub left: HaltereFrame,
    alpha: f64,
}

impl HalterePairFrames {
    pub fn new(alpha: f64) -> Self {
        Self {
            right: HaltereFrame::new(Side::Right, alpha),
            left: HaltereFrame::new(Side::Left, alpha),
            alpha,
        }
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    pub fn frame(&self, side: Side) -> &HaltereFrame {
        match side {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }

    /// Bilateral reconstruction of the body rates from the **in-plane**
    /// components that each haltere measures, eqs. (3-9)–(3-11):
    ///
    /// ```text
    /// W1 = −(Ωb3 + Ωc3) / (2 sin α)
    /// W2 =  (Ωb3 − Ωc3) / (2 cos α)
    /// W3 = −(Ωb1 + Ωc1) / 2
    /// ```
    ///
    /// `right = (Ωb1, Ωb3)`, `left = (Ωc1, Ωc3)`; the out-of-plane Ω2 is not
    /// needed. Returns FRD body rates (rad/s).
    pub fn body_from_in_plane(&self, right: [f64; 2], left: [f64; 2]) -> BodyFrd {
        let (s, c) = self.alpha.sin_cos();
        let [b1, b3] = right;
        let [c1, c3] = left;
        Vector3::new(
            -(b3 + c3) / (2.0 * s),
            (b3 - c3) / (2.0 * c),
            -(b1 + c1) / 2.0,
        )
    }
}

/// Deflection in the mirror-symmetric convention of Ch. 4 and Fig. 3-13:
/// the right haltere's θ unchanged, the left haltere's θ negated, so that the
/// same sign means the same anatomical bend (anterior) on both sides.
#[inline]
pub fn mirrored_deflection(side: Side, theta: f64) -> f64 {
    match side {
        Side::Right => theta,
        Side::Left => -theta,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const ALPHA: f64 = std::f64::consts::FRAC_PI_6;

    #[test]
    fn frames_are_right_handed_and_orthonormal() {
        for side in Side::BOTH {
            let [e1, e2, e3] = HaltereFrame::new(side, ALPHA).axes();
            assert_relative_eq!(e1.cross(&e2), e3, epsilon = 1e-15);
            for (a, b) in [(e1, e2), (e2, e3), (e1, e3)] {
                assert_relative_eq!(a.dot(&b), 0.0, epsilon = 1e-15);
            }
            for e in [e1, e2, e3] {
                assert_relative_eq!(e.norm(), 1.0, epsilon = 1e-15);
            }
        }
    }

    #[test]
    fn the_two_frames_are_mirror_images_in_the_sagittal_plane() {
        // Reflecting y (x2) maps the right frame's in-plane axes onto the left's.
        let mirror = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let [b1, _, b3] = HaltereFrame::new(Side::Right, ALPHA).axes();
        let [c1, _, c3] = HaltereFrame::new(Side::Left, ALPHA).axes();
        assert_relative_eq!(mirror * b1, c1, epsilon = 1e-15);
        assert_relative_eq!(mirror * b3, c3, epsilon = 1e-15);
    }

    #[test]
    fn body_to_haltere_round_trips() {
        let pair = HalterePairFrames::new(0.4);
        let w = Vector3::new(1.5, -2.25, 7.0);
        for side in Side::BOTH {
            let f = pair.frame(side);
            assert_relative_eq!(f.to_body(&f.from_body(&w)), w, epsilon = 1e-14);
        }
    }

    #[test]
    fn bilateral_reconstruction_inverts_the_transform() {
        // (3-9)–(3-11) must be exact for any body rate and any α in (0, π/2).
        for alpha in [0.1, ALPHA, 1.2] {
            let pair = HalterePairFrames::new(alpha);
            for w in [
                Vector3::new(1.0, 0.0, 0.0),
                Vector3::new(0.0, -3.0, 0.0),
                Vector3::new(0.0, 0.0, 2.0),
                Vector3::new(-4.0, 5.0, 6.5),
            ] {
                let ob = pair.right.from_body(&w);
                let oc = pair.left.from_body(&w);
                let back = pair.body_from_in_plane([ob.x, ob.z], [oc.x, oc.z]);
                assert_relative_eq!(back, w, epsilon = 1e-13);
            }
        }
    }

    #[test]
    fn yaw_is_the_common_vertical_component() {
        // eq. (3-11): W3 = −Ωb1 = −Ωc1.
        let pair = HalterePairFrames::new(ALPHA);
        let w = Vector3::new(0.7, -0.2, 3.0);
        assert_relative_eq!(pair.right.from_body(&w).x, -3.0, epsilon = 1e-15);
        assert_relative_eq!(pair.left.from_body(&w).x, -3.0, epsilon = 1e-15);
    }
}

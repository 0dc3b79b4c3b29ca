//! Input checks: a node rejects a non-finite or malformed message with a
//! reason and keeps its last good state.

use crate::{Imu, Time, Vector3};

/// Why an input message was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidMessage {
    #[error("{field} is not finite ({value:?})")]
    NonFinite { field: &'static str, value: String },
    #[error("header.stamp has nanosec = {0}, which is not below 10^9")]
    BadStamp(u32),
    #[error("{0}")]
    Other(String),
}

/// A stamp with `nanosec < 10⁹`.
pub fn check_stamp(t: &Time) -> Result<(), InvalidMessage> {
    if t.nanosec >= 1_000_000_000 {
        return Err(InvalidMessage::BadStamp(t.nanosec));
    }
    Ok(())
}

/// All three components finite.
pub fn check_vector(field: &'static str, v: &Vector3) -> Result<(), InvalidMessage> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(InvalidMessage::NonFinite {
            field,
            value: format!("({}, {}, {})", v.x, v.y, v.z),
        })
    }
}

/// What the haltere nodes need of an `Imu`: a valid stamp and a finite
/// angular velocity. Linear acceleration only has to be finite when it is
/// marked as provided; non-finite values there are reported by
/// [`imu_linear_acceleration`] instead of rejecting the sample.
pub fn check_imu_rates(m: &Imu) -> Result<(), InvalidMessage> {
    check_stamp(&m.header.stamp)?;
    check_vector("angular_velocity", &m.angular_velocity)
}

/// The linear acceleration of `m` when it is provided (covariance[0] ≠ −1)
/// and finite.
pub fn imu_linear_acceleration(m: &Imu) -> Option<(Vector3, [f64; 9])> {
    if m.linear_acceleration_unknown()
        || !m.linear_acceleration.is_finite()
        || m.linear_acceleration_covariance
            .iter()
            .any(|c| !c.is_finite())
    {
        None
    } else {
        Some((m.linear_acceleration, m.linear_acceleration_covariance))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_rates_and_bad_stamps_are_rejected() {
        let mut m = Imu::default();
        check_imu_rates(&m).unwrap();
        m.angular_velocity.y = f64::NAN;
        let e = check_imu_rates(&m).unwrap_err();
        assert!(e.to_string().contains("angular_velocity"));
        let mut m = Imu::default();
        m.header.stamp.nanosec = 1_000_000_000;
        assert_eq!(
            check_imu_rates(&m),
            Err(InvalidMessage::BadStamp(1_000_000_000))
        );
    }

    #[test]
    fn linear_acceleration_passes_only_when_provided_and_finite() {
        let mut m = Imu::default();
        m.linear_acceleration.z = 9.81;
        assert!(imu_linear_acceleration(&m).is_some());
        m.linear_acceleration_covariance = Imu::COVARIANCE_NOT_PROVIDED;
        assert!(imu_linear_acceleration(&m).is_none());
        let mut m = Imu::default();
        m.linear_acceleration.x = f64::INFINITY;
        assert!(imu_linear_acceleration(&m).is_none());
    }
}

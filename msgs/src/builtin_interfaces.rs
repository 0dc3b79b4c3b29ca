//! `builtin_interfaces`.

use serde::{Deserialize, Serialize};

use crate::ros_type;

const NANOS_PER_SEC: i64 = 1_000_000_000;

/// [`builtin_interfaces/msg/Time`](https://github.com/ros2/rcl_interfaces/blob/rolling/builtin_interfaces/msg/Time.msg):
/// a point in time, `sec + nanosec·10⁻⁹` s.
///
/// In this project every stamp is **sim time** (the time of the sample a
/// message describes), counted from the start of the simulation, or wall time
/// since the Unix epoch when a node runs without `use_sim_time`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Time {
    /// Whole seconds, s (may be negative).
    pub sec: i32,
    /// Nanoseconds past `sec`, ns, in `[0, 10⁹)`.
    pub nanosec: u32,
}
ros_type!(
    Time,
    "builtin_interfaces",
    "Time",
    "int32 sec\nuint32 nanosec\n"
);

impl Time {
    /// Time zero.
    pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

    /// From a nanosecond count. `None` when the seconds do not fit in `i32`.
    pub fn from_nanos(nanos: i64) -> Option<Time> {
        let sec = i32::try_from(nanos.div_euclid(NANOS_PER_SEC)).ok()?;
        let nanosec = nanos.rem_euclid(NANOS_PER_SEC) as u32;
        Some(Time { sec, nanosec })
    }

    /// Total nanoseconds, ns.
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * NANOS_PER_SEC + i64::from(self.nanosec)
    }

    /// From seconds, rounded to the nearest nanosecond. `None` for a
    /// non-finite value or one outside the `i32` seconds range.
    pub fn from_secs_f64(t: f64) -> Option<Time> {
        if !t.is_finite() {
            return None;
        }
        let nanos = (t * 1e9).round();
        if nanos < i64::MIN as f64 || nanos > i64::MAX as f64 {
            return None;
        }
        Time::from_nanos(nanos as i64)
    }

    /// Seconds, s.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// [`builtin_interfaces/msg/Duration`](https://github.com/ros2/rcl_interfaces/blob/rolling/builtin_interfaces/msg/Duration.msg):
/// a span of time, `sec + nanosec·10⁻⁹` s (e.g. a marker's lifetime; zero =
/// forever).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Duration {
    /// Whole seconds, s (may be negative).
    pub sec: i32,
    /// Nanoseconds past `sec`, ns, in `[0, 10⁹)`.
    pub nanosec: u32,
}
ros_type!(
    Duration,
    "builtin_interfaces",
    "Duration",
    "int32 sec\nuint32 nanosec\n"
);

impl Duration {
    /// Zero length.
    pub const ZERO: Duration = Duration { sec: 0, nanosec: 0 };

    /// From a nanosecond count. `None` when the seconds do not fit in `i32`.
    pub fn from_nanos(nanos: i64) -> Option<Duration> {
        let t = Time::from_nanos(nanos)?;
        Some(Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        })
    }

    /// Total nanoseconds, ns.
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * NANOS_PER_SEC + i64::from(self.nanosec)
    }

    /// From seconds, rounded to the nearest nanosecond. `None` for a
    /// non-finite value or one outside the `i32` seconds range.
    pub fn from_secs_f64(t: f64) -> Option<Duration> {
        let t = Time::from_secs_f64(t)?;
        Some(Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        })
    }

    /// Seconds, s.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

impl TryFrom<std::time::Duration> for Duration {
    type Error = std::num::TryFromIntError;

    /// A non-negative `std` duration; fails beyond `i32::MAX` seconds.
    fn try_from(d: std::time::Duration) -> Result<Self, Self::Error> {
        Ok(Duration {
            sec: i32::try_from(d.as_secs())?,
            nanosec: d.subsec_nanos(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanos_round_trip_including_negative_times() {
        for n in [
            0,
            1,
            999_999_999,
            1_000_000_000,
            -1,
            -1_500_000_000,
            12_345_678_901,
        ] {
            let t = Time::from_nanos(n).unwrap();
            assert!(t.nanosec < 1_000_000_000);
            assert_eq!(t.as_nanos(), n);
        }
        assert_eq!(
            Time::from_nanos(-1).unwrap(),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
    }

    #[test]
    fn seconds_round_to_the_nearest_nanosecond() {
        assert_eq!(
            Time::from_secs_f64(1.25).unwrap(),
            Time {
                sec: 1,
                nanosec: 250_000_000
            }
        );
        assert_eq!(
            Time::from_secs_f64(0.001).unwrap(),
            Time {
                sec: 0,
                nanosec: 1_000_000
            }
        );
        assert_eq!(Time::from_secs_f64(f64::NAN), None);
        assert_eq!(Time::from_secs_f64(1e12), None);
        let t = Time::from_secs_f64(3.123_456_789).unwrap();
        assert!((t.as_secs_f64() - 3.123_456_789).abs() < 1e-9);
    }

    #[test]
    fn durations_convert_like_times() {
        let d = Duration::from_secs_f64(-0.25).unwrap();
        assert_eq!(
            d,
            Duration {
                sec: -1,
                nanosec: 750_000_000
            }
        );
        assert_eq!(d.as_nanos(), -250_000_000);
        assert_eq!(d.as_secs_f64(), -0.25);
        assert_eq!(
            Duration::try_from(std::time::Duration::from_millis(1500)).unwrap(),
            Duration {
                sec: 1,
                nanosec: 500_000_000
            }
        );
        assert!(Duration::try_from(std::time::Duration::from_secs(1 << 40)).is_err());
        assert_eq!(Duration::from_nanos(0), Some(Duration::ZERO));
    }
}

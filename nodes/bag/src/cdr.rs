//! CDR bytes ⇄ the typed `haltere_msgs` mirrors, exactly as a ros2-client
//! publisher / subscription does it (RustDDS `CDRSerializerAdapter`,
//! little-endian, 4-byte encapsulation header).

use ros2_client::dds::rustdds::{
    bytes::Bytes,
    no_key::{DeserializerAdapter, SerializerAdapter},
    CDRDeserializerAdapter, CDRSerializerAdapter, SerializedPayload,
};
use serde::{de::DeserializeOwned, Serialize};

/// The serialized payload a ros2-client `Publisher<T>` sends for `value`.
pub fn to_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    let body = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::to_bytes(value)
        .map_err(|e| format!("CDR serialization: {e}"))?;
    let rep_id = <CDRSerializerAdapter<T> as SerializerAdapter<T>>::output_encoding();
    Ok(Bytes::from(SerializedPayload::new_from_bytes(rep_id, body)).to_vec())
}

/// Decodes a serialized payload (either endianness) as a ros2-client
/// `Subscription<T>` does.
pub fn from_cdr<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(bytes))
        .map_err(|e| format!("CDR encapsulation header: {e:?}"))?;
    <CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::from_bytes(
        &payload.value,
        payload.representation_identifier,
    )
    .map_err(|e| format!("CDR deserialization: {e}"))
}

/// Runs `$body` with the type alias `$T` bound to the mirror of `$t`.
macro_rules! with_msg_type {
    ($t:expr, $T:ident => $body:expr) => {
        match $t {
            $crate::MsgType::Imu => {
                type $T = haltere_msgs::Imu;
                $body
            }
            $crate::MsgType::HaltereAfferents => {
                type $T = haltere_msgs::HaltereAfferents;
                $body
            }
            $crate::MsgType::HaltereState => {
                type $T = haltere_msgs::HaltereState;
                $body
            }
            $crate::MsgType::Clock => {
                type $T = haltere_msgs::Clock;
                $body
            }
            $crate::MsgType::WrenchStamped => {
                type $T = haltere_msgs::WrenchStamped;
                $body
            }
            $crate::MsgType::TwistStamped => {
                type $T = haltere_msgs::TwistStamped;
                $body
            }
            $crate::MsgType::Odometry => {
                type $T = haltere_msgs::Odometry;
                $body
            }
            $crate::MsgType::TFMessage => {
                type $T = haltere_msgs::TFMessage;
                $body
            }
            $crate::MsgType::MarkerArray => {
                type $T = haltere_msgs::MarkerArray;
                $body
            }
            $crate::MsgType::Twist => {
                type $T = haltere_msgs::Twist;
                $body
            }
            $crate::MsgType::DiagnosticArray => {
                type $T = haltere_msgs::DiagnosticArray;
                $body
            }
            $crate::MsgType::DiagnosticStatus => {
                type $T = haltere_msgs::DiagnosticStatus;
                $body
            }
            $crate::MsgType::NavCommand => {
                type $T = haltere_msgs::NavCommand;
                $body
            }
            $crate::MsgType::ControlDebug => {
                type $T = haltere_msgs::ControlDebug;
                $body
            }
            $crate::MsgType::LockstepProgress => {
                type $T = haltere_msgs::LockstepProgress;
                $body
            }
            $crate::MsgType::HaltereRateCycle => {
                type $T = haltere_msgs::HaltereRateCycle;
                $body
            }
        }
    };
}
pub(crate) use with_msg_type;

#[cfg(test)]
mod tests {
    use super::*;
    use haltere_msgs::{Imu, Vector3};

    #[test]
    fn round_trip_and_header() {
        let mut imu = Imu::default();
        imu.header.frame_id = "base_link".into();
        imu.angular_velocity = Vector3 {
            x: 0.5,
            y: -1.0,
            z: 2.0,
        };
        let b = to_cdr(&imu).unwrap();
        assert_eq!(&b[..4], &[0, 1, 0, 0], "CDR_LE, options 0");
        assert_eq!(from_cdr::<Imu>(&b).unwrap(), imu);
        assert!(from_cdr::<Imu>(&b[..10]).is_err());
    }
}

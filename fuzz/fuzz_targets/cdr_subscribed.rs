//! One input, decoded as every type a haltere node subscribes to, through
//! the path of a ros2-client 0.12.1 `Subscription<T>` (see
//! `msgs/tests/cdr_robustness.rs`): split the encapsulation header, check the
//! representation id, `CDRDeserializerAdapter::from_bytes`. A panic, or an
//! allocation above `-malloc_limit_mb`, is a finding.
#![no_main]

use haltere_msgs::{
    Clock, ControlDebug, HaltereAfferents, HaltereRateCycle, Imu, LockstepProgress, NavCommand,
    Odometry, Twist, WrenchStamped,
};
use libfuzzer_sys::fuzz_target;
use ros2_client::dds::rustdds::{
    bytes::Bytes, no_key::DeserializerAdapter, CDRDeserializerAdapter, SerializedPayload,
};
use serde::de::DeserializeOwned;

fn decode<T: DeserializeOwned>(payload: &Bytes) -> Option<T> {
    let payload = SerializedPayload::from_bytes(payload).ok()?;
    let rep_id = payload.representation_identifier;
    if !<CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::supported_encodings()
        .contains(&rep_id)
    {
        return None;
    }
    <CDRDeserializerAdapter<T> as DeserializerAdapter<T>>::from_bytes(&payload.value, rep_id).ok()
}

fuzz_target!(|data: &[u8]| {
    let bytes = Bytes::copy_from_slice(data);
    let _ = decode::<Imu>(&bytes);
    let _ = decode::<HaltereAfferents>(&bytes);
    let _ = decode::<Odometry>(&bytes);
    let _ = decode::<Twist>(&bytes);
    let _ = decode::<WrenchStamped>(&bytes);
    let _ = decode::<Clock>(&bytes);
    let _ = decode::<NavCommand>(&bytes);
    let _ = decode::<ControlDebug>(&bytes);
    let _ = decode::<LockstepProgress>(&bytes);
    let _ = decode::<HaltereRateCycle>(&bytes);
});

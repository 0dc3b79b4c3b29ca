//! The node's two event loops: DDS events in, the runtime machine's
//! actions out (`fly_plant::runtime` decides).

use std::time::{Duration, Instant};

use fly_plant::runtime::{Action, FreeRun, Lockstep, Reply};
use futures::StreamExt;
use haltere_msgs::std_srvs::{SetBoolResponse, TriggerResponse};
use haltere_msgs::topics;
use haltere_msgs::LockstepProgress;
use haltere_ros::node::StartError;
use haltere_ros::shutdown::Signal;
use haltere_ros::{RateLimited, RosNode};
use ros2_client::Subscription;

use crate::outputs::Outputs;
use crate::{Inputs, PlantNodeParams};

type Shutdown<'a> = std::pin::Pin<&'a mut (dyn std::future::Future<Output = Signal> + Send)>;

/// Lockstep: returns at the end of the flight, on a signal, or with
/// [`StartError::PeerTimeout`] naming `/fly/wrench` (or the collector).
pub async fn lockstep_run(
    ros: &RosNode<PlantNodeParams>,
    mut m: Lockstep,
    first: Vec<Action>,
    out: &mut Outputs,
    inputs: &Inputs,
    mut shutdown: Shutdown<'_>,
) -> Result<(), StartError> {
    out.apply(m.stage(), first, &ros.log).await;
    let mut wrenches = Box::pin(inputs.wrench.async_stream());
    let mut resets = Box::pin(inputs.reset.receive_request_stream());
    let mut pauses = Box::pin(inputs.pause.receive_request_stream());
    let mut signals = progress_stream(inputs.progress.as_ref());
    while !m.done() {
        let actions = tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(m.shutdown_line(sig));
                return Ok(());
            }
            _ = tokio::time::sleep_until(m.wake_at().into()) => {
                m.on_wake(Instant::now()).map_err(StartError::PeerTimeout)?
            }
            item = wrenches.next() => match item {
                None => return Err(ended(topics::FLY_WRENCH.name)),
                Some(Ok((w, _))) => m.on_wrench(w, Instant::now()),
                Some(Err(e)) => m.on_malformed_wrench(format!("{e:?}")),
            },
            Some(item) = signals.next() => match item {
                Ok(_) => m.on_collector(Instant::now()),
                Err(e) => { ros.log.warn(format!("malformed {} rejected: {e}", topics::LOCKSTEP_COLLECTOR.name)); continue; }
            },
            Some(Ok((id, _))) = resets.next() => {
                let _ = inputs.reset.async_send_response(id, trigger(Lockstep::refuse("reset"))).await;
                continue;
            }
            Some(Ok((id, _))) = pauses.next() => {
                let _ = inputs.pause.async_send_response(id, set_bool(Lockstep::refuse("pause"))).await;
                continue;
            }
        };
        out.apply(m.stage(), actions, &ros.log).await;
    }
    Ok(())
}

/// Free-run: returns on a signal.
pub async fn free_run(
    ros: &RosNode<PlantNodeParams>,
    mut m: FreeRun,
    first: Vec<Action>,
    out: &mut Outputs,
    inputs: &Inputs,
    mut shutdown: Shutdown<'_>,
) -> Result<(), StartError> {
    out.apply(m.stage(), first, &ros.log).await;
    let mut param_rx = ros.params.subscribe();
    let mut wrenches = Box::pin(inputs.wrench.async_stream());
    let mut resets = Box::pin(inputs.reset.receive_request_stream());
    let mut pauses = Box::pin(inputs.pause.receive_request_stream());
    let mut ready = progress_stream(inputs.progress.as_ref());
    let mut service_log = RateLimited::new(Duration::from_secs(2));
    loop {
        let actions = tokio::select! {
            sig = &mut shutdown => {
                ros.log.info(m.shutdown_line(sig));
                return Ok(());
            }
            changed = param_rx.changed() => {
                if changed.is_err() { continue; }
                let p = param_rx.borrow_and_update().clone();
                m.set_params(p.real_time_factor, p.viewer_rate_hz, p.wrench_timeout_s, Instant::now())
            }
            _ = tokio::time::sleep_until(m.wake_at().into()) => m.on_wake(Instant::now()),
            item = wrenches.next() => match item {
                None => return Err(ended(topics::FLY_WRENCH.name)),
                Some(Ok((w, _))) => m.on_wrench(w, Instant::now()),
                Some(Err(e)) => m.on_malformed_wrench(format!("{e:?}")),
            },
            Some(item) = ready.next() => match item {
                // The decoder's "ready": nothing decoded yet.
                Ok(p) if p.inputs == 0 && p.outputs == 0 => m.on_decoder_ready(Instant::now()),
                Ok(_) => continue,
                Err(e) => { ros.log.warn(format!("malformed {} rejected: {e}", topics::LOCKSTEP_RATE_DECODING.name)); continue; }
            },
            Some(req) = resets.next() => match req {
                Ok((id, _)) => {
                    let (reply, actions) = m.on_reset(Instant::now());
                    out.apply(m.stage(), actions, &ros.log).await;
                    if let Err(e) = inputs.reset.async_send_response(id, trigger(reply)).await {
                        ros.log.warn(format!("reply on ~/reset: {e:?}"));
                    }
                    continue;
                }
                Err(e) => { bad_request(ros, &mut service_log, "~/reset", e); continue; }
            },
            Some(req) = pauses.next() => match req {
                Ok((id, r)) => {
                    let (reply, actions) = m.on_pause(r.data, Instant::now());
                    out.apply(m.stage(), actions, &ros.log).await;
                    if let Err(e) = inputs.pause.async_send_response(id, set_bool(reply)).await {
                        ros.log.warn(format!("reply on ~/pause: {e:?}"));
                    }
                    continue;
                }
                Err(e) => { bad_request(ros, &mut service_log, "~/pause", e); continue; }
            },
        };
        out.apply(m.stage(), actions, &ros.log).await;
    }
}

/// A progress subscription's messages (or none), errors as text.
fn progress_stream(
    sub: Option<&Subscription<LockstepProgress>>,
) -> futures::stream::LocalBoxStream<'_, Result<LockstepProgress, String>> {
    match sub {
        Some(s) => s
            .async_stream()
            .map(|r| r.map(|(m, _)| m).map_err(|e| format!("{e:?}")))
            .boxed_local(),
        None => futures::stream::pending().boxed_local(),
    }
}

fn bad_request(
    ros: &RosNode<PlantNodeParams>,
    limit: &mut RateLimited,
    service: &str,
    e: impl std::fmt::Debug,
) {
    if let Some(n) = limit.allow() {
        ros.log.warn(format!(
            "bad request on {service}: {e:?} ({n} more suppressed)"
        ));
    }
}

fn ended(topic: &str) -> StartError {
    StartError::Ros(format!("{topic}: the subscription ended"))
}

fn trigger(r: Reply) -> TriggerResponse {
    match r.success {
        true => TriggerResponse::ok(r.message),
        false => TriggerResponse::failed(r.message),
    }
}

fn set_bool(r: Reply) -> SetBoolResponse {
    match r.success {
        true => SetBoolResponse::ok(r.message),
        false => SetBoolResponse::failed(r.message),
    }
}

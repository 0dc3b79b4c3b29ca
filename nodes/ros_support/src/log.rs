//! Node logging: one line on stderr (which `haltere launch` prefixes with the
//! node name) and the same text on `/rosout` (so `rqt_console` or an rclpy
//! `/rosout` subscriber sees it). The DDS layer's own records (RustDDS,
//! ros2-client: discovery, security handshakes, key exchange) go to stderr
//! only when `RUST_LOG` asks for them ([`dds_log_from_env`]).

use std::time::{Duration, Instant};

use ros2_client::log::LogLevel;
use ros2_client::rosout::RosoutRaw;
use ros2_client::NodeLoggingHandle;

/// Sends the `log` records of RustDDS and ros2-client to stderr, filtered
/// by `RUST_LOG` (e.g. `RUST_LOG=rustdds=warn`, `RUST_LOG=rustdds::discovery=debug`),
/// one line each, `[LEVEL target] message`. Without `RUST_LOG` nothing is
/// installed and those records cost nothing. Safe to call more than once.
pub fn dds_log_from_env() {
    let Ok(filter) = tracing_subscriber::EnvFilter::try_from_default_env() else {
        return;
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .without_time()
        .try_init();
}

/// A cloneable-by-construction logger of one node.
pub struct Logger {
    handle: NodeLoggingHandle,
    name: String,
}

impl Logger {
    pub fn new(handle: NodeLoggingHandle, name: impl Into<String>) -> Self {
        Self {
            handle,
            name: name.into(),
        }
    }

    fn emit(&self, level: LogLevel, tag: &str, msg: &str) {
        eprintln!("[{tag}] [{}] {msg}", self.name);
        self.handle.rosout_raw(
            ros2_client::builtin_interfaces::Time::now(),
            level,
            &self.name,
            msg,
            file!(),
            "",
            line!(),
        );
    }

    pub fn info(&self, msg: impl AsRef<str>) {
        self.emit(LogLevel::Info, "INFO", msg.as_ref());
    }
    pub fn warn(&self, msg: impl AsRef<str>) {
        self.emit(LogLevel::Warn, "WARN", msg.as_ref());
    }
    pub fn error(&self, msg: impl AsRef<str>) {
        self.emit(LogLevel::Error, "ERROR", msg.as_ref());
    }
}

/// Lets a repeated log line through at most once per `period`, counting what
/// it suppressed (a node fed 1 kHz of bad samples must not log 1 kHz).
#[derive(Debug)]
pub struct RateLimited {
    period: Duration,
    last: Option<Instant>,
    suppressed: u64,
}

impl RateLimited {
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            last: None,
            suppressed: 0,
        }
    }

    /// `Some(n)` when a line may be logged now, `n` being how many were
    /// suppressed since the last one; `None` to stay quiet.
    pub fn allow(&mut self) -> Option<u64> {
        let now = Instant::now();
        match self.last {
            Some(t) if now.duration_since(t) < self.period => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now);
                Some(std::mem::take(&mut self.suppressed))
            }
        }
    }
}

/// Publishes `msg`; a failure is logged as a warning through `limiter`.
/// Returns whether the message was written.
pub async fn publish_logged<T: serde::Serialize + std::fmt::Debug>(
    publisher: &ros2_client::Publisher<T>,
    msg: T,
    limiter: &mut RateLimited,
    log: &Logger,
    what: &str,
) -> bool {
    match publisher.async_publish(msg).await {
        Ok(()) => true,
        Err(e) => {
            if let Some(n) = limiter.allow() {
                log.warn(format!(
                    "publish {what} failed: {e:?} ({n} more suppressed)"
                ));
            }
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_counts_suppressed_lines() {
        let mut r = RateLimited::new(Duration::from_secs(3600));
        assert_eq!(r.allow(), Some(0));
        assert_eq!(r.allow(), None);
        assert_eq!(r.allow(), None);
        r.last = Some(Instant::now() - Duration::from_secs(7200));
        assert_eq!(r.allow(), Some(2));
    }
}

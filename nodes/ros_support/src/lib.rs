//! Shared ROS 2 plumbing of the haltere nodes, on ros2-client 0.12.
//!
//! Every node binary of the project is a thin adapter: it declares one typed
//! parameter struct ([`NodeParams`]), lets [`RosNode::start`] build the DDS
//! context and node, and then only moves messages between topics and a
//! DDS-free library. This crate holds what all of them share:
//!
//! * [`domain`]: `ROS_DOMAIN_ID`, read and validated (ros2-client's
//!   `Context::new()` ignores it).
//! * [`peers`]: `ROS_STATIC_PEERS`, as rcl reads it, as RustDDS SPDP
//!   unicast destinations.
//! * [`qos`]: the QoS presets and why they were chosen (rclpy's default
//!   publishers *and* subscribers must connect).
//! * [`clock`]: a `/clock` subscriber of the right type
//!   (`rosgraph_msgs/msg/Clock`) that honours `use_sim_time` (ros2-client's
//!   built-in one subscribes `builtin_interfaces/Time` and never matches).
//! * [`params`]: declared, typed, validated ROS 2 parameters backed by one
//!   serde struct per node, with defaults from a ROS 2 params YAML
//!   (`node_name: ros__parameters: …`).
//! * [`args`]: the `--ros-args` subset the launcher passes (`--params-file`,
//!   `-p name:=value`, `-r from:=to`, `__node:=`, `__ns:=`).
//! * [`shutdown`]: SIGINT/SIGTERM as a future.
//! * [`log`]: log lines to stderr and `/rosout`, with a rate limit for
//!   repeated rejections.
//! * [`validate`]: checks that reject non-finite or malformed messages.
//! * [`security`]: SROS2 enclaves from `ROS_SECURITY_*` and `--enclave`, as
//!   rcl reads them (ros2-client reads none of them).
//! * [`node`]: [`RosNode`], which ties these together.

pub mod args;
pub mod clock;
pub mod domain;
pub mod log;
pub mod node;
pub mod params;
pub mod peers;
pub mod qos;
pub mod security;
pub mod shutdown;
/// Input checks, DDS-free in `haltere_msgs` (re-exported for the nodes).
pub use haltere_msgs::validate;

pub use args::NodeArgs;
pub use clock::NodeClock;
pub use domain::{dds_context, domain_id_from_env, DiscoveryRange};
pub use log::{Logger, RateLimited};
pub use node::RosNode;
pub use params::{NodeParams, ParamHandle, ParamsError};

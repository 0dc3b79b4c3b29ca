#!/usr/bin/env bash
# The whole test suite: the Python venv the ROS 2 interop tests need, with the
# ROS workspace tools (colcon, cmake), Slurm and MUNGE for the one-node
# Slurm test, and the npm packages of the Foxglove client test (each installed
# when missing, a no-op when present), then every test of the workspace.
# Extra arguments go to `cargo test`, e.g. `scripts/test.sh -p haltere_sensing`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/setup_ros_workspace.sh
scripts/setup_slurm.sh
scripts/setup_node.sh
# The system tests start the node binaries, the `haltere` CLI and the msgs
# example as separate processes. They never build them (a test that runs
# `cargo build` is slow and fragile); they take them from the target profile
# directory and fail, naming these commands, when one is missing.
# Every binary of the workspace (the five nodes and `haltere`) in one build, with
# the workspace's feature set, which the colcon build below reuses as it is.
cargo build --quiet --profile test --workspace --bins
cargo build --quiet --profile test -p haltere_msgs --example imu_talker
# The repository built by colcon as a ROS workspace in target/ros_ws (reusing
# the binaries just built; docs/ros_workspace.md): the installed nodes, the
# ament index and the rosidl-generated haltere_msgs the tests use.
scripts/build_ros_workspace.sh --profile test
cargo test --workspace --no-fail-fast "$@"

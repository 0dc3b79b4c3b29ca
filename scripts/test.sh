#!/usr/bin/env bash
# The whole test suite: the Python venv the ROS 2 interop tests need (created
# when missing, a no-op when present), then every test of the workspace.
# Extra arguments go to `cargo test`, e.g. `scripts/test.sh -p haltere_sensing`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/setup_python.sh
# The system tests start the node binaries, the `haltere` CLI and the msgs
# example as separate processes, building them on demand with exactly these
# commands (a no-op when up to date). Building them here first keeps minutes
# of compilation out of the tests' discovery and matching windows.
cargo build --quiet --profile test -p haltere_sensing_node -p rate_decoding_node --bins
cargo build --quiet --profile test -p haltere_cli --bin haltere
cargo build --quiet --profile test -p haltere_msgs --example imu_talker
cargo test --workspace --no-fail-fast "$@"

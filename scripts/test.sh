#!/usr/bin/env bash
# The whole test suite: the Python venv the ROS 2 interop tests need (created
# when missing, a no-op when present), then every test of the workspace.
# Extra arguments go to `cargo test`, e.g. `scripts/test.sh -p haltere_sensing`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/setup_python.sh
cargo test --workspace --no-fail-fast "$@"

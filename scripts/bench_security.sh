#!/usr/bin/env bash
# The cost of SROS2 security on the haltere gyro at 1 kHz Imu input:
# haltere_sensing + rate_decoding unsecured and secured (enclaves of a
# keystore made by `haltere security` in a temporary folder), alternating,
# each fed by and read from one ros2-client participant of the test process
# (tests/tests/security.rs, bench_gyro_security_cost). Prints a Markdown
# table: CPU of each node as % of one core over the window, and the
# latency of /haltere/imu (receive wall time − its stamp, the middle of its
# stroke cycle).
#
#     scripts/bench_security.sh [ROUNDS] [WINDOW_S]      # defaults 3 and 5
#
# The node binaries are release builds (as scripts/bench_gyro_cpu.sh uses);
# the feeder runs in the test profile. Domains 110-119.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
cargo build --release --quiet -p haltere_sensing_node -p rate_decoding_node
cargo build --profile test --quiet -p fly_plant_node -p haltere_sensing_node -p rate_decoding_node \
    -p behaviour_node -p flight_control_node -p haltere_cli --bins
HALTERE_NODE_DIR="${CARGO_TARGET_DIR:-$root/target}/release" \
HALTERE_SEC_BENCH_ROUNDS="${1:-3}" HALTERE_SEC_BENCH_WINDOW_S="${2:-5}" \
    cargo test --profile test --quiet -p haltere_system_tests --test security \
    -- --ignored --exact bench_gyro_security_cost --nocapture --test-threads 1

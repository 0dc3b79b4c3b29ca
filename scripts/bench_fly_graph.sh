#!/usr/bin/env bash
# Benchmark of the fly as a ROS 2 node graph (docs/ros_benchmarks.md): lockstep
# throughput of `haltere fly --graph` at the 1 kHz and 4 kHz exchange beside the
# embedded run, and free-run CPU and /clock lag of `haltere launch
# launch_configs/fly.yaml`. Builds the release binaries first. Extra arguments go
# to the bench (nodes/haltere_cli/benches/fly_graph.rs), e.g.
#
#     scripts/bench_fly_graph.sh --reps 3 --skip-free-run
#
# It uses ROS_DOMAIN_ID 195-199. Results: a markdown table on stdout and
# target/bench_fly_graph/results.json.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --quiet --release -p fly_plant_node -p haltere_sensing_node -p rate_decoding_node \
    -p behaviour_node -p flight_control_node --bins
echo "date: $(date -u +%Y-%m-%dT%H:%MZ); load average: $(cut -d' ' -f1-3 /proc/loadavg); $(nproc) cores"
cargo bench --quiet -p haltere_cli --bench fly_graph -- "$@"

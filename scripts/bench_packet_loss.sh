#!/usr/bin/env bash
# Benchmark of lockstep under packet loss (docs/ros_benchmarks.md, "Lockstep
# under packet loss"): `haltere fly --graph --seed 1 --duration 10`, loss-free
# and with every node dropping 10 % of the datagrams it receives (the vendored
# RustDDS's test-only hook HALTERE_TEST_RX_LOSS; vendor/rustdds/HALTERE.md),
# interleaved, REPS times each. Prints each run's flight wall time (from
# <out>/graph/timing.json), the medians and their ratio (target < 3), and
# checks that every lossy trajectory.csv equals the loss-free one byte for byte.
#
#     scripts/bench_packet_loss.sh [REPS (3)] [DURATION_S (10)] [LOSS (0.1)]
#
# BIN_DIR=... runs the haltere and node binaries of another build (default:
# target/release, built first). It uses ROS_DOMAIN_ID 130-131.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
reps=${1:-3}
duration=${2:-10}
loss=${3:-0.1}
if [[ -z "${BIN_DIR:-}" ]]; then
    cargo build --quiet --release -p fly_plant_node -p haltere_sensing_node -p rate_decoding_node \
        -p behaviour_node -p flight_control_node -p haltere_cli --bins
    BIN_DIR=target/release
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "date: $(date -u +%Y-%m-%dT%H:%MZ); load average: $(cut -d' ' -f1-3 /proc/loadavg); $(nproc) cores"
echo "haltere fly --graph --seed 1 --duration $duration; loss $loss; $reps runs each, interleaved"
wall() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["wall_flight_s"])' "$1/graph/timing.json"; }
clean=(); lossy=()
for i in $(seq "$reps"); do
    env -u HALTERE_TEST_RX_LOSS "$BIN_DIR/haltere" fly --graph --seed 1 --duration "$duration" \
        --domain-id 130 --out "$out/clean$i" >"$out/clean$i.log" 2>&1
    HALTERE_TEST_RX_LOSS=$loss HALTERE_TEST_RX_LOSS_SEED=$i "$BIN_DIR/haltere" fly --graph --seed 1 \
        --duration "$duration" --domain-id 131 --out "$out/lossy$i" >"$out/lossy$i.log" 2>&1
    c=$(wall "$out/clean$i"); l=$(wall "$out/lossy$i")
    cmp -s "$out/clean1/trajectory.csv" "$out/clean$i/trajectory.csv" || { echo "loss-free run $i differs"; exit 1; }
    cmp -s "$out/clean1/trajectory.csv" "$out/lossy$i/trajectory.csv" || { echo "lossy run $i: trajectory differs"; exit 1; }
    echo "run $i: loss-free $c s, loss $loss $l s wall (trajectory identical)"
    clean+=("$c"); lossy+=("$l")
done
python3 - "$duration" "${clean[*]}" "${lossy[*]}" <<'EOF'
import statistics, sys
d = float(sys.argv[1])
c = [float(x) for x in sys.argv[2].split()]
l = [float(x) for x in sys.argv[3].split()]
mc, ml = statistics.median(c), statistics.median(l)
ratios = [b / a for a, b in zip(c, l)]
print(f"median flight wall time: loss-free {mc:.2f} s ({d / mc:.2f} sim s per wall s), "
      f"lossy {ml:.2f} s ({d / ml:.2f}); ratio of medians {ml / mc:.2f} (target < 3); "
      f"per-pair ratios {', '.join(f'{r:.2f}' for r in ratios)}")
EOF

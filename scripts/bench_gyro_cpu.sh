#!/usr/bin/env bash
# CPU use of the haltere gyro pipeline (haltere_sensing + rate_decoding) at a
# given Imu input rate, fed by an rclpy publisher.
#
#     scripts/bench_gyro_cpu.sh [--rate HZ] [--window S] [--domain ID] [--threads]
#                               [--sensing 'ROS ARGS'] [--decoding 'ROS ARGS']
#
# Builds both nodes in release, starts them with the committed params file on
# their own ROS_DOMAIN_ID, streams RATE Hz sensor_msgs/Imu into
# /fly/imu/truth (tests/py/gyro_peer.py feed), and reads utime + stime of each
# node from /proc/PID/stat at the start and end of a WINDOW-second span inside
# the stream. Prints CPU as % of one core per node and in total, and how many
# /haltere/imu messages rclpy received. --threads adds each thread's CPU and
# voluntary context switches per second. --sensing / --decoding add ROS
# arguments to one node (e.g. --decoding '-p decoder:=midstroke'), split at
# spaces. Needs .venv (scripts/setup_python.sh).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
rate=1000
window=5
domain=140
sensing_args=""
decoding_args=""
threads=0
while [[ $# -gt 0 ]]; do
    case "$1" in
        --rate) rate="$2"; shift 2 ;;
        --window) window="$2"; shift 2 ;;
        --domain) domain="$2"; shift 2 ;;
        --threads) threads=1; shift ;;
        --sensing) sensing_args="$2"; shift 2 ;;
        --decoding) decoding_args="$2"; shift 2 ;;
        -h | --help) sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "bench_gyro_cpu.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

cd "$root"
cargo build --release --quiet -p haltere_sensing_node -p rate_decoding_node
bin="${CARGO_TARGET_DIR:-$root/target}/release"
# shellcheck source=scripts/ros_env.sh
source scripts/ros_env.sh
export ROS_DOMAIN_ID="$domain"

work="$(mktemp -d)"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

params="launch_configs/params/haltere_gyro.params.yaml"
# shellcheck disable=SC2086 # split the extra arguments at spaces
"$bin/haltere_sensing" --ros-args --params-file "$params" $sensing_args >"$work/haltere_sensing.log" 2>&1 &
pids+=("$!")
# shellcheck disable=SC2086
"$bin/rate_decoding" --ros-args --params-file "$params" $decoding_args >"$work/rate_decoding.log" 2>&1 &
pids+=("$!")

ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }
# One line per thread: node tid name utime+stime voluntary_ctxt_switches. The
# name may hold spaces, so the stat fields are counted after its ')'.
thread_ticks() {
    local i t
    for i in 0 1; do
        for t in /proc/"${pids[i]}"/task/*; do
            printf '%s %s %s %s %s\n' "$i" "${t##*/}" "$(tr ' ' _ <"$t/comm")" \
                "$(sed 's/.*) //' "$t/stat" | awk '{print $12 + $13}')" \
                "$(awk '/^voluntary_ctxt_switches/ {print $2}' "$t/status")"
        done
    done
}

# Stream 3 s of warm-up, the window, and 2 s of tail.
duration=$((window + 5))
python tests/py/gyro_peer.py feed "$work/feed.json" "$rate" "$duration" 0 >"$work/feed.log" 2>&1 &
feeder=$!
# The feeder prints "streaming" once discovery is done and the stream starts.
for _ in $(seq 1 600); do
    grep -q '^streaming' "$work/feed.log" && break
    sleep 0.1
done
sleep 3
declare -a start
for i in 0 1; do start[i]=$(ticks "${pids[i]}"); done
thread_ticks >"$work/threads.start"
sleep "$window"
declare -a stop
for i in 0 1; do stop[i]=$(ticks "${pids[i]}"); done
thread_ticks >"$work/threads.stop"
wait "$feeder"

hz=$(getconf CLK_TCK)
names=(haltere_sensing rate_decoding)
total=0
printf '| node | CPU, %% of one core |\n|---|---|\n'
for i in 0 1; do
    pct=$(awk -v d=$((stop[i] - start[i])) -v hz="$hz" -v w="$window" 'BEGIN { printf "%.1f", 100 * d / hz / w }')
    total=$(awk -v a="$total" -v b="$pct" 'BEGIN { printf "%.1f", a + b }')
    printf '| %s | %s |\n' "${names[i]}" "$pct"
done
printf '| **total** | **%s** |\n' "$total"
echo "rclpy: $(tail -n 1 "$work/feed.log") (input $rate Hz for ${duration} s)"
if [[ $threads == 1 ]]; then
    printf '\n| node | thread | CPU, %% of one core | voluntary context switches per s |\n|---|---|---|---|\n'
    join <(awk '{print $1 "/" $2, $3, $4, $5}' "$work/threads.start" | sort) \
        <(awk '{print $1 "/" $2, $4, $5}' "$work/threads.stop" | sort) |
        awk -v hz="$hz" -v w="$window" '{
            split($1, k, "/"); node = (k[1] == 0) ? "haltere_sensing" : "rate_decoding"
            printf "| %s | %s | %.1f | %.0f |\n", node, $2, 100 * ($5 - $3) / hz / w, ($6 - $4) / w
        }'
fi

#!/usr/bin/env bash
# Soak of `haltere record` at the gyro's rates (issue 12 section 4): the gyro
# graph (haltere_sensing + rate_decoding, committed params) fed by an rclpy
# sensor_msgs/Imu publisher on /fly/imu/truth, recorded with the default
# gyro topics for MINUTES.
#
#     scripts/soak_record.sh [--minutes M] [--rate HZ] [--domain ID] [--sample-s S]
#                            [--no-graph] [--out DIR] [-- RECORD OPTIONS...]
#
# Defaults: 30 minutes, 1000 Hz, domain 209, an RSS sample every 10 s, output
# in a new temporary directory (kept, printed). Options after `--` go to
# `haltere record` (e.g. -- --compression zstd --max-bag-duration 300).
# --no-graph records /fly/imu/truth alone, without the gyro nodes.
#
# Reports, and writes to OUT/soak.json:
# * the recorder's RSS over time (OUT/rss.csv: t_s, rss_kib, bag_bytes) and
#   its first, last and largest value, and the growth from the first minute
#   to the end;
# * messages lost: /fly/imu/truth published vs recorded (each message k
#   is stamped 100 s + k / RATE, so the missing ones are counted
#   exactly), and the gaps in stroke_cycle of the recorded afferents and in
#   the /haltere/imu stamps (an upper bound: the nodes' own drops count
#   there too);
# * whether the gyro ran the whole stream: each afferents topic and
#   /haltere/imu must hold at least 99 % of one message per stroke period
#   of the stream's length (gyro_topics_short lists those that do not).
# Run it nice'd on a shared machine: nice -n 19 scripts/soak_record.sh.
# Needs .venv (scripts/setup_python.sh). Exit 0 when nothing was lost, 1
# otherwise, 2 on bad usage.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
minutes=30
rate=1000
domain=209
sample=10
graph=1
out=""
record_args=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --minutes) minutes="$2"; shift 2 ;;
        --rate) rate="$2"; shift 2 ;;
        --domain) domain="$2"; shift 2 ;;
        --sample-s) sample="$2"; shift 2 ;;
        --no-graph) graph=0; shift ;;
        --out) out="$2"; shift 2 ;;
        --) shift; record_args=("$@"); break ;;
        -h | --help) sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "soak_record.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
for v in "$minutes" "$rate" "$sample"; do
    if ! awk -v x="$v" 'BEGIN { exit !(x + 0 > 0) }'; then
        echo "soak_record.sh: '$v' is not a positive number (see --help)" >&2
        exit 2
    fi
done

cd "$root"
cargo build --release --quiet -p haltere_cli -p haltere_sensing_node -p rate_decoding_node --bins
bin="${CARGO_TARGET_DIR:-$root/target}/release"
# shellcheck source=scripts/ros_env.sh
source scripts/ros_env.sh
export ROS_DOMAIN_ID="$domain"
[[ -n "$out" ]] || out="$(mktemp -d -t haltere_soak.XXXXXX)"
mkdir -p "$out"
bag="$out/bag"
if [[ -e "$bag" ]]; then
    echo "soak_record.sh: $bag exists already; give a new --out" >&2
    exit 2
fi

pids=()
cleanup() {
    for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
}
trap cleanup EXIT

topics=()
if [[ $graph == 1 ]]; then
    params="launch_configs/params/haltere_gyro.params.yaml"
    "$bin/haltere_sensing" --ros-args --params-file "$params" >"$out/haltere_sensing.log" 2>&1 &
    pids+=("$!")
    "$bin/rate_decoding" --ros-args --params-file "$params" >"$out/rate_decoding.log" 2>&1 &
    pids+=("$!")
else
    topics=(/fly/imu/truth)
fi
"$bin/haltere" record -o "$bag" --domain-id "$domain" "${record_args[@]}" "${topics[@]}" \
    >"$out/record.log" 2>&1 &
recorder=$!
pids+=("$recorder")

seconds=$(awk -v m="$minutes" 'BEGIN { print m * 60 }')
python tests/py/imu_stream.py "$out/sent.json" "$rate" "$seconds" >"$out/stream.log" 2>&1 &
stream=$!
pids+=("$stream")
for _ in $(seq 1 600); do
    grep -q '^streaming' "$out/stream.log" && break
    sleep 0.1
done
echo "streaming $rate Hz for $minutes min into $bag (recorder pid $recorder)"

rss() { awk '/^VmRSS/ {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }
echo "t_s,rss_kib,bag_bytes" >"$out/rss.csv"
t0=$(date +%s.%N)
while kill -0 "$stream" 2>/dev/null; do
    t=$(awk -v a="$(date +%s.%N)" -v b="$t0" 'BEGIN { printf "%.1f", a - b }')
    printf '%s,%s,%s\n' "$t" "$(rss "$recorder")" "$(du -sb "$bag" | cut -f1)" >>"$out/rss.csv"
    sleep "$sample"
done
wait "$stream" || { echo "soak_record.sh: the rclpy stream failed (see $out/stream.log)" >&2; exit 1; }
sleep 2
kill -TERM "$recorder"
wait "$recorder" || { echo "soak_record.sh: haltere record failed (see $out/record.log)" >&2; exit 1; }
pids=("${pids[@]:0:${#pids[@]}-2}")

python - "$out" "$bag" "$rate" <<'EOF'
import csv, json, sys
from pathlib import Path
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

out, bag, rate = Path(sys.argv[1]), Path(sys.argv[2]), float(sys.argv[3])
sent = json.load(open(out / "sent.json"))["count"]
truth_k, cycles, imu_stamps, counts, beat_hz = set(), {}, [], {}, 0.0
def key(p):
    stem, _, n = p.stem.rpartition("_")
    return int(n) if n.isdigit() else -1
for path in sorted(bag.glob("*.mcap"), key=key):
    with open(path, "rb") as f:
        for _, ch, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            counts[ch.topic] = counts.get(ch.topic, 0) + 1
            if ch.topic == "/fly/imu/truth":
                ns = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                truth_k.add(round((ns - 100 * 10**9) * rate / 1e9))
            elif ch.topic.endswith("/afferents"):
                cycles.setdefault(ch.topic, []).append(m.stroke_cycle)
                beat_hz = m.beat_freq_hz
            elif ch.topic == "/haltere/imu":
                imu_stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
def gaps(xs):
    xs = sorted(set(xs))
    return sum(b - a - 1 for a, b in zip(xs, xs[1:]))
rows = list(csv.DictReader(open(out / "rss.csv")))
rss = [int(r["rss_kib"]) for r in rows if int(r["rss_kib"]) > 0]
t = [float(r["t_s"]) for r in rows if int(r["rss_kib"]) > 0]
after_1min = [r for tt, r in zip(t, rss) if tt >= 60] or rss
d = sorted(b - a for a, b in zip(imu_stamps, imu_stamps[1:]))
period = d[len(d) // 2] if d else 0
imu_gaps = sum(max(0, round(x / period) - 1) for x in d) if period else 0
meta = (bag / "metadata.yaml").read_text()
# The gyro must have run the whole stream: one stroke cycle per period.
expected_cycles = int(sent / rate * beat_hz)
gyro_topics = list(cycles) + ["/haltere/imu"] if cycles else []
short = {k: counts.get(k, 0) for k in gyro_topics if counts.get(k, 0) < 0.99 * expected_cycles}
report = {
    "minutes": (t[-1] if t else 0) / 60,
    "files": sorted(p.name for p in bag.glob("*.mcap")),
    "bag_bytes": sum(p.stat().st_size for p in bag.glob("*.mcap")),
    "counts": counts,
    "truth_sent": sent,
    "truth_recorded": len(truth_k),
    "truth_lost": sent - len(truth_k),
    "afferent_cycle_gaps": {k: gaps(v) for k, v in cycles.items()},
    "haltere_imu_gaps": imu_gaps,
    "gyro_cycles_expected": expected_cycles,
    "gyro_topics_short": short,
    "rss_kib": {"first": rss[0] if rss else 0, "last": rss[-1] if rss else 0,
                "max": max(rss) if rss else 0,
                "growth_after_first_minute": (rss[-1] - after_1min[0]) if rss else 0},
    "metadata_message_count_matches": f"message_count: {sum(counts.values())}" in meta,
}
json.dump(report, open(out / "soak.json", "w"), indent=2)
print(json.dumps(report, indent=2))
lost = report["truth_lost"] + sum(report["afferent_cycle_gaps"].values()) + imu_gaps
sys.exit(0 if lost == 0 and not short and report["metadata_message_count_matches"] else 1)
EOF

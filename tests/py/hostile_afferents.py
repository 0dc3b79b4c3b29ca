"""A hostile plain Cyclone DDS peer (PyPI cyclonedds, no ROS) publishing
invalid haltere_msgs/HaltereAfferents (our own type, which rclpy cannot
send) on /haltere/{right,left}/afferents, for tests/tests/hostile_peer.rs.

argv: OUT.json SECONDS [stray]. ROS_DOMAIN_ID from the environment. Every
20 ms one message on each side, cycling through: num_sensilla 7;
stroke_phase of 3 elements for 100 spike counts; dt NaN; dt 1e300;
header.stamp.nanosec 2e9; beat_freq_hz 123 (otherwise the gyro's settings:
100 steps of 5e-5 s, 110 sensilla, 200 Hz, settings_hash 0 = not stated).
With `stray` also an empty cycle and a valid-looking cycle stamped one hour
ahead with stroke_cycle 4e9, which only the time rules refuse; those two
start once the peer has seen haltere_sensing's afferents on both sides,
since a stray that arrives before any valid message would itself start
rate_decoding's time base (docs/ros.md, "Time rules of the inputs").
Writes the count sent.
"""

import json
import math
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint16, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class HaltereAfferents(IdlStruct, typename="haltere_msgs::msg::dds_::HaltereAfferents_"):
    header: Header
    side: str
    stroke_cycle: uint32
    dt: float64
    num_sensilla: uint32
    beat_freq_hz: float64
    settings_hash: uint64
    spike_counts: sequence[uint16]
    stroke_phase: sequence[float64]
    theta: sequence[float64]
    theta_dot: sequence[float64]
    linear_acceleration: Vector3
    linear_acceleration_covariance: array[float64, 9]
    input_stamp: Time


def message(kind, side, k):
    n = 100
    sec, nsec = 100, (k * 5_000_000) % 1_000_000_000
    m = dict(
        header=Header(Time(sec, nsec), f"haltere_{side}"),
        side=side,
        stroke_cycle=k,
        dt=5e-5,
        num_sensilla=110,
        beat_freq_hz=200.0,
        settings_hash=0,
        spike_counts=[3] * n,
        stroke_phase=[2 * math.pi * i / n for i in range(n)],
        theta=[],
        theta_dot=[],
        linear_acceleration=Vector3(0.0, 0.0, 9.80665),
        linear_acceleration_covariance=[-1.0] + [0.0] * 8,
        input_stamp=Time(sec, nsec),
    )
    if kind == 0:
        m["num_sensilla"] = 7
    elif kind == 1:
        m["stroke_phase"] = [0.0, 1.0, 2.0]
    elif kind == 2:
        m["dt"] = math.nan
    elif kind == 3:
        m["dt"] = 1e300
    elif kind == 4:
        m["header"] = Header(Time(sec, 2_000_000_000), f"haltere_{side}")
    elif kind == 5:
        m["beat_freq_hz"] = 123.0
    elif kind == 6:
        m["spike_counts"], m["stroke_phase"] = [], []
    elif kind == 7:
        m["header"] = Header(Time(sec + 3600, nsec), f"haltere_{side}")
        m["stroke_cycle"] = 4_000_000_000
    return HaltereAfferents(**m)


def main():
    out, seconds = sys.argv[1], float(sys.argv[2])
    stray = sys.argv[3:] == ["stray"]
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
    writers = {
        side: DataWriter(dp, Topic(dp, f"rt/haltere/{side}/afferents", HaltereAfferents), qos=qos)
        for side in ("right", "left")
    }
    readers = {
        side: DataReader(dp, Topic(dp, f"rt/haltere/{side}/afferents", HaltereAfferents), qos=qos)
        for side in ("right", "left")
    }
    seen = set()
    sent, strays, k = 0, 0, 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for side, r in readers.items():
            if any(m.settings_hash != 0 for m in r.take(N=100)):
                seen.add(side)
        kinds = 8 if stray and len(seen) == 2 else 6
        kind = k % kinds
        for side, w in writers.items():
            w.write(message(kind, side, k))
            sent += 1
            strays += kind >= 6
        k += 1
        time.sleep(0.02)
    with open(out, "w") as f:
        json.dump({"sent": sent, "strays": strays}, f)
    print(f"cyclone sent {sent} invalid afferents, {strays} of them empty or stray", flush=True)


if __name__ == "__main__":
    main()

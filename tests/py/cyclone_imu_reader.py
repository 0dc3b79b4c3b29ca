"""A plain Cyclone DDS participant (PyPI cyclonedds, no ROS) reading the
haltere gyro's /haltere/imu (DDS topic rt/haltere/imu, type
sensor_msgs::msg::dds_::Imu_). argv: COUNT TIMEOUT_S. Exits 0 after COUNT
valid samples, 1 on a timeout or a bad sample. ROS_DOMAIN_ID from the
environment."""

import math
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, uint32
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
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header
    orientation: Quaternion
    orientation_covariance: array[float64, 9]
    angular_velocity: Vector3
    angular_velocity_covariance: array[float64, 9]
    linear_acceleration: Vector3
    linear_acceleration_covariance: array[float64, 9]


def main():
    count, timeout_s = int(sys.argv[1]), float(sys.argv[2])
    dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
    topic = Topic(dp, "rt/haltere/imu", Imu)
    reader = DataReader(dp, topic, qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100)))
    got, errors = [], []
    deadline = time.monotonic() + timeout_s
    while len(got) < count and time.monotonic() < deadline:
        for m in reader.take(N=100):
            if not isinstance(m, Imu):
                continue
            w = m.angular_velocity
            if m.header.frame_id != "base_link" or m.orientation_covariance[0] != -1.0:
                errors.append(f"bad REP-145 fields: {m.header.frame_id!r} {m.orientation_covariance[0]}")
            if not all(math.isfinite(x) for x in (w.x, w.y, w.z)):
                errors.append("non-finite rate")
            got.append((m.header.stamp.sec, m.header.stamp.nanosec, w.x, w.y, w.z))
        time.sleep(0.01)
    print(f"cyclone received {len(got)} samples on rt/haltere/imu", flush=True)
    for g in got[:3]:
        print("sample", g, flush=True)
    for e in errors[:5]:
        print("ERROR", e, flush=True)
    sys.exit(0 if len(got) >= count and not errors else 1)


if __name__ == "__main__":
    main()

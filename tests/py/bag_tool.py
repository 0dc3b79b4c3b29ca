"""rosbags / rclpy side of the bag system tests (tests/tests/bags.rs).

Modes (ROS_DOMAIN_ID from the environment; run under `timeout -k`):

  write BAG N RATE_HZ
      Writes a rosbag2 MCAP directory BAG with `rosbags` (standing in for
      `ros2 bag record` of a real IMU): N sensor_msgs/Imu messages on
      /fly/imu/truth at RATE_HZ, stamp = log time = 100 s + k / RATE_HZ,
      angular velocity (FLU) constant (0.8, 0.5, -1.2) rad/s, linear
      acceleration (0, 0, 9.80665) m/s^2.
  read BAG OUT.json
      Reads BAG with `rosbags` (AnyReader: schemas from the bag itself) and
      writes every message's decoded fields, per topic, to OUT.json.
  listen OUT.json SECONDS
      Subscribes /haltere/imu with rclpy's default QoS for SECONDS and writes
      what arrived to OUT.json.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np


def write(bag, n, rate_hz):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    imu_t = "sensor_msgs/msg/Imu"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/fly/imu/truth", imu_t, typestore=ts)
        for k in range(n):
            t_ns = 100_000_000_000 + round(k * 1e9 / rate_hz)
            m = T[imu_t](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](
                        sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000
                    ),
                    frame_id="base_link",
                ),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.array([-1.0] + [0.0] * 8),
                angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.8, y=0.5, z=-1.2),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.80665),
                linear_acceleration_covariance=np.zeros(9),
            )
            w.write(conn, t_ns, ts.serialize_cdr(m, imu_t))
    return 0


def plain(v):
    """A decoded rosbags message as JSON-able data."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "__dataclass_fields__"):
        return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return v


def read(bag, out):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    res = {"topics": {}, "messages": {}}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for c in r.connections:
            res["topics"][c.topic] = {"type": c.msgtype, "count": c.msgcount}
        for conn, t_ns, raw in r.messages():
            m = r.deserialize(raw, conn.msgtype)
            d = plain(m)
            d["log_time_ns"] = t_ns
            res["messages"].setdefault(conn.topic, []).append(d)
    Path(out).write_text(json.dumps(res))
    return 0


def listen(out, seconds):
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = Node("bag_test_listener")
    got = []
    node.create_subscription(
        Imu,
        "/haltere/imu",
        lambda m: got.append(
            {
                "stamp_ns": m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                "w": [m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z],
                "a": [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z],
            }
        ),
        10,
    )
    # Report READY only once the gyro's publisher is in the graph and the
    # endpoints have had time to match (rclpy needs ~1 s for a Rust writer);
    # on a loaded machine the import alone can take several seconds.
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and node.count_publishers("/haltere/imu") < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    print("READY", flush=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    Path(out).write_text(json.dumps({"received": got}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


def main(argv):
    mode = argv[1]
    if mode == "write":
        return write(argv[2], int(argv[3]), float(argv[4]))
    if mode == "read":
        return read(argv[2], argv[3])
    if mode == "listen":
        return listen(argv[2], float(argv[3]))
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))

"""rclpy peer of the fly graph's checks (free-run graph, docs/ros.md).

Modes (ROS_DOMAIN_ID from the environment; run under `timeout -k`):

  watch SECONDS OUT.json
      Subscribes /fly/odom (sensor-data QoS), /fly/state
      (diagnostic_msgs/DiagnosticStatus), /clock (rosgraph_msgs/Clock) and
      /arena/markers (visualization_msgs/MarkerArray, transient-local) for
      SECONDS and writes what it saw: the first and last odometry position
      (ENU, m) and stamp, the count of each, every distinct flight phase and
      outcome of /fly/state, the last clock, the markers' count.
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray


def stamp_ns(s):
    return s.sec * 1_000_000_000 + s.nanosec


def watch(node, seconds, out):
    seen = {"odom": [], "states": [], "phases": [], "outcomes": [], "clock_ns": None, "markers": None,
            "failsafe": []}

    def on_odom(m):
        p = m.pose.pose.position
        seen["odom"].append((stamp_ns(m.header.stamp), [p.x, p.y, p.z]))

    def on_state(m):
        kv = {v.key: v.value for v in m.values}
        seen["states"].append(kv)
        if kv.get("phase") not in seen["phases"]:
            seen["phases"].append(kv.get("phase"))
        if kv.get("outcome") not in seen["outcomes"]:
            seen["outcomes"].append(kv.get("outcome"))
        if kv.get("failsafe") not in seen["failsafe"]:
            seen["failsafe"].append(kv.get("failsafe"))

    def on_clock(m):
        seen["clock_ns"] = stamp_ns(m.clock)

    def on_markers(m):
        seen["markers"] = len(m.markers)

    node.create_subscription(Odometry, "/fly/odom", on_odom, qos_profile_sensor_data)
    node.create_subscription(DiagnosticStatus, "/fly/state", on_state, 10)
    node.create_subscription(Clock, "/clock", on_clock, qos_profile_sensor_data)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(MarkerArray, "/arena/markers", on_markers, latched)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    odom = seen.pop("odom")
    states = seen.pop("states")
    seen["odom_count"] = len(odom)
    seen["state_count"] = len(states)
    seen["odom_first"] = odom[0] if odom else None
    seen["odom_last"] = odom[-1] if odom else None
    seen["state_last"] = states[-1] if states else None
    with open(out, "w") as f:
        json.dump(seen, f, indent=1)
    print(json.dumps(seen, indent=1))


def main():
    rclpy.init()
    node = Node("fly_peer")
    try:
        if sys.argv[1] == "watch":
            watch(node, float(sys.argv[2]), sys.argv[3])
        else:
            raise SystemExit(f"unknown mode {sys.argv[1]!r}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

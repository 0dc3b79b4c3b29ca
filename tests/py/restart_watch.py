"""rclpy watcher of the free-run fly graph for tests/tests/restarts.rs.

argv: EVENTS.jsonl SECONDS. ROS_DOMAIN_ID from the environment; run under
`timeout -k`.

Subscribes (sensor-data QoS) to every node's output that rclpy can read:
/fly/odom (fly_plant), /fly/cmd_vel (behaviour), /fly/wrench
(flight_control), /haltere/imu (rate_decoding, and so haltere_sensing behind
it), /fly/state (fly_plant, reliable). Appends one JSON line per event to
EVENTS.jsonl, flushed at once, so the test can poll it while the graph runs:

  {"topic": T, "wall": time.time(), ...}

at most one line per topic every 20 ms (the first message after a quiet
spell is always written), with the stamp (ns) of stamped messages; odometry
lines carry the ENU altitude z, the world vertical velocity vz and the tilt
(rad, body z from world z); every /fly/state whose failsafe value changed is
written with it. Every 50 ms it writes the publisher counts it sees
({"topic": "count", "wall", "counts": {topic: n}}): a killed node's
publisher leaves the count when its participant lease expires.
"""

import json
import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Twist, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu

TOPICS = ["/fly/odom", "/fly/cmd_vel", "/fly/wrench", "/haltere/imu", "/fly/state"]
# Counted only (haltere_sensing's output, for its lease).
COUNTED = TOPICS + ["/haltere/right/afferents"]


def stamp_ns(s):
    return s.sec * 1_000_000_000 + s.nanosec


def main():
    out_path, seconds = sys.argv[1], float(sys.argv[2])
    out = open(out_path, "a", buffering=1)
    rclpy.init()
    node = Node("restart_watch")
    last = {}
    failsafe = [None]

    def write(topic, force=False, **kw):
        now = time.time()
        if not force and now - last.get(topic, 0.0) < 0.02:
            return
        last[topic] = now
        out.write(json.dumps({"topic": topic, "wall": now, **kw}) + "\n")

    def on_odom(m):
        q = m.pose.pose.orientation
        v = m.twist.twist.linear
        # Body FLU -> world ENU: the z row of R(q).
        r20 = 2.0 * (q.x * q.z - q.w * q.y)
        r21 = 2.0 * (q.y * q.z + q.w * q.x)
        r22 = 1.0 - 2.0 * (q.x * q.x + q.y * q.y)
        write(
            "/fly/odom",
            t_ns=stamp_ns(m.header.stamp),
            z=m.pose.pose.position.z,
            vz=r20 * v.x + r21 * v.y + r22 * v.z,
            tilt=math.acos(max(-1.0, min(1.0, r22))),
        )

    def on_state(m):
        kv = {x.key: x.value for x in m.values}
        fs = kv.get("failsafe")
        if fs != failsafe[0]:
            failsafe[0] = fs
            write("/fly/state", force=True, failsafe=fs, t_ns=int(kv.get("t_ns", "0")))

    node.create_subscription(Odometry, "/fly/odom", on_odom, qos_profile_sensor_data)
    node.create_subscription(
        Twist, "/fly/cmd_vel", lambda m: write("/fly/cmd_vel"), qos_profile_sensor_data
    )
    node.create_subscription(
        WrenchStamped,
        "/fly/wrench",
        lambda m: write("/fly/wrench", t_ns=stamp_ns(m.header.stamp)),
        qos_profile_sensor_data,
    )
    node.create_subscription(
        Imu,
        "/haltere/imu",
        lambda m: write("/haltere/imu", t_ns=stamp_ns(m.header.stamp)),
        qos_profile_sensor_data,
    )
    node.create_subscription(DiagnosticStatus, "/fly/state", on_state, 100)

    def counts():
        c = {t: node.count_publishers(t) for t in COUNTED}
        out.write(json.dumps({"topic": "count", "wall": time.time(), "counts": c}) + "\n")

    node.create_timer(0.05, counts)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    out.write(json.dumps({"topic": "end", "wall": time.time()}) + "\n")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()

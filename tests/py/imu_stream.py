"""rclpy publisher of a known sensor_msgs/Imu stream, for the bag crash test
(tests/tests/bag_kill.rs) and scripts/soak_record.sh.

Usage (ROS_DOMAIN_ID from the environment; run under `timeout -k`):

  imu_stream.py OUT.json RATE_HZ SECONDS [TOPIC]

Waits (40 s at most) until a subscriber of TOPIC (default /fly/imu/truth)
has matched, lets it settle for 1 s, prints "streaming", then publishes
RATE_HZ * SECONDS messages with rclpy's default QoS (reliable, keep-last
10). Message k: stamp = 100 s + k / RATE_HZ, frame_id "base_link",
angular_velocity = ((k mod 1021) / 256, (k mod 1009) / 256, -(k mod 4093) /
4096) (dyadic, so exact through JSON; within the gyro's ±1e4 rad/s input
limit however long the stream: k itself is recovered from the stamp),
linear_acceleration
(0, 0, 9.80665), orientation identity, covariances zero. Writes
{"sent": [{"k", "stamp_ns", "wall_ns"}...]} to OUT.json, wall_ns being
time.time_ns() just before the publish. With SECONDS * RATE_HZ above 100000
only every 1000th entry is kept in "sent", and "count" gives the total.
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu


def main():
    out, rate_hz, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    topic = sys.argv[4] if len(sys.argv) > 4 else "/fly/imu/truth"
    rclpy.init()
    node = Node("imu_stream")
    pub = node.create_publisher(Imu, topic, 10)
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline and pub.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.05)
    if pub.get_subscription_count() < 1:
        print("ERROR: nobody subscribed " + topic, flush=True)
        return 1
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    n = int(round(rate_hz * seconds))
    sparse = n > 100_000
    period = 1.0 / rate_hz
    sent = []
    m = Imu()
    m.header.frame_id = "base_link"
    m.orientation.w = 1.0
    m.linear_acceleration.z = 9.80665
    print("streaming", flush=True)
    t0 = time.monotonic()
    for k in range(n):
        wait = t0 + k * period - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        stamp_ns = 100_000_000_000 + int(round(k * period * 1e9))
        m.header.stamp.sec = stamp_ns // 1_000_000_000
        m.header.stamp.nanosec = stamp_ns % 1_000_000_000
        m.angular_velocity.x = (k % 1021) / 256.0
        m.angular_velocity.y = (k % 1009) / 256.0
        m.angular_velocity.z = -(k % 4093) / 4096.0
        wall = time.time_ns()
        pub.publish(m)
        if not sparse or k % 1000 == 0:
            sent.append({"k": k, "stamp_ns": stamp_ns, "wall_ns": wall})
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    with open(out, "w") as f:
        json.dump({"count": n, "sent": sent}, f)
    print(f"sent {n}", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""rclpy -> rclpy latency of one sensor_msgs/Imu hop (used by the bench
nodes/ros_support/benches/imu_latency.rs).

  sub N OUT.json   subscribe /bench/imu (default QoS, depth 10), record
                   header.stamp and receive time - header.stamp (wall
                   clock, ns) for N messages or until 10 s without one;
                   write them ("sent_ns", "latency_ns").
  pub N RATE_HZ    wait for a subscriber, then publish N Imu at RATE_HZ with
                   header.stamp = wall clock at publish.
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu


def main(argv):
    rclpy.init()
    node = Node("imu_latency_" + argv[1])
    n = int(argv[2])
    if argv[1] == "sub":
        lat = []
        sent = []

        def cb(m):
            now = time.time_ns()
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            sent.append(stamp)
            lat.append(now - stamp)

        node.create_subscription(Imu, "/bench/imu", cb, 10)
        last = time.monotonic()
        start = last
        seen = 0
        while len(lat) < n and time.monotonic() - last < 10 and time.monotonic() - start < 60:
            rclpy.spin_once(node, timeout_sec=0.05)
            if len(lat) != seen:
                seen = len(lat)
                last = time.monotonic()
        with open(argv[3], "w") as f:
            json.dump({"sent_ns": sent, "latency_ns": lat}, f)
    else:
        rate = float(argv[3])
        pub = node.create_publisher(Imu, "/bench/imu", 10)
        while pub.get_subscription_count() < 1:
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(1.5)
        period = 1.0 / rate
        t0 = time.monotonic()
        m = Imu()
        m.header.frame_id = "base_link"
        for k in range(n):
            due = t0 + k * period
            while True:
                d = due - time.monotonic()
                if d <= 0:
                    break
                time.sleep(min(d, 0.0005))
            now = time.time_ns()
            m.header.stamp.sec = now // 1_000_000_000
            m.header.stamp.nanosec = now % 1_000_000_000
            m.angular_velocity.x = float(k)
            pub.publish(m)
        time.sleep(0.5)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

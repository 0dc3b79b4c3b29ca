"""A hostile rclpy peer for tests/tests/hostile_peer.rs: a valid stream with
invalid messages mixed in, on an input topic of the running graph.

Modes (ROS_DOMAIN_ID from the environment; run under `timeout -k`):

  gyro OUT.json
      Publishes sensor_msgs/Imu on /fly/imu/truth (rclpy default QoS) at
      1 kHz for 0.6 s: valid samples (stamps 100 s + k ms, rates exactly
      representable: (0.5, -0.25, 0.125) rad/s, then (-0.25, 0.5, 0.375)
      from 0.3 s), and after every third one an invalid one with rates
      (9, 9, 9) that would change the output if taken, cycling through: NaN,
      +Inf, 1e300, nanosec = 2e9, a repeated stamp, a stamp 0.5 ms back, a
      stamp 1 h ahead, and a run of three samples 2 h ahead (one short of
      the five that confirm a jump). Subscribes /haltere/imu and writes what
      it sent (valid and invalid separately) and received.
  odom OUT.json
      Publishes nav_msgs/Odometry on /fly/odom at 500 Hz for 1 s (valid:
      stamps 50 s + 2k ms, level, heading north, moving north at 0.5 m/s at
      1 m altitude), with an invalid one after every third: NaN position,
      +Inf twist, 1e300 position, a zero quaternion, a repeated stamp, a
      stamp 1 ms back, a stamp 1 h ahead, three stamps 2 h ahead in a row.
      Subscribes /fly/wrench (flight_control answers every odometry it
      takes with a wrench stamped like it) and /fly/cmd_vel (behaviour's
      Twist, one per odometry it takes) and writes the stamps.
"""

import json
import math
import sys
import time

import rclpy
from geometry_msgs.msg import Twist, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

# Best-effort (matches every writer) and deep: nothing overwritten while the
# script is busy publishing.
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
from sensor_msgs.msg import Imu

HOUR = 3_600_000_000_000


def stamp_ns(s):
    return s.sec * 1_000_000_000 + s.nanosec


def set_stamp(m, ns, nanosec=None):
    m.header.stamp.sec = ns // 1_000_000_000
    m.header.stamp.nanosec = ns % 1_000_000_000 if nanosec is None else nanosec


def spin_for(node, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)


def wait_matched(node, pub, topic_out):
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (
        pub.get_subscription_count() < 1 or node.count_publishers(topic_out) < 1
    ):
        spin_for(node, 0.1)
    if pub.get_subscription_count() < 1:
        print("ERROR: nobody subscribed", flush=True)
        sys.exit(1)
    spin_for(node, 1.5)  # let the Rust side finish matching our endpoints


def strays(kind, last_ns):
    """The invalid messages of `kind` after the valid one at last_ns:
    (stamp ns, nanosec override, field override)."""
    return {
        0: [(last_ns + 500_000, None, "nan")],
        1: [(last_ns + 500_000, None, "inf")],
        2: [(last_ns + 500_000, None, "huge")],
        3: [(last_ns + 500_000, 2_000_000_000, None)],
        4: [(last_ns, None, None)],
        5: [(last_ns - 500_000, None, None)],
        6: [(last_ns + HOUR, None, None)],
        7: [(last_ns + 2 * HOUR + k * 1_000_000, None, None) for k in range(3)],
    }[kind]


def paced(node, n, period, body):
    t0 = time.monotonic()
    for i in range(n):
        wait = t0 + i * period - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        body(i)
        for _ in range(8):  # every callback that is ready (one per call)
            rclpy.spin_once(node, timeout_sec=0)


def gyro(node, out):
    received = []

    def on_imu(m):
        v = m.angular_velocity
        received.append({"stamp_ns": stamp_ns(m.header.stamp), "w": [v.x, v.y, v.z]})

    node.create_subscription(Imu, "/haltere/imu", on_imu, 100)
    pub = node.create_publisher(Imu, "/fly/imu/truth", 100)
    wait_matched(node, pub, "/haltere/imu")
    sent, bad = [], []
    kind = [0]

    def imu(ns, w, nanosec=None):
        m = Imu()
        set_stamp(m, ns, nanosec)
        m.header.frame_id = "base_link"
        m.orientation_covariance[0] = -1.0
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = w
        m.linear_acceleration_covariance[0] = -1.0
        return m

    def step(i):
        ns = 100_000_000_000 + i * 1_000_000
        w = (0.5, -0.25, 0.125) if i < 300 else (-0.25, 0.5, 0.375)
        pub.publish(imu(ns, w))
        sent.append({"stamp_ns": ns, "w": list(w)})
        if i % 3 == 2:
            for s_ns, nanosec, field in strays(kind[0] % 8, ns):
                w = [9.0, 9.0, 9.0]
                if field == "nan":
                    w[0] = math.nan
                elif field == "inf":
                    w[1] = math.inf
                elif field == "huge":
                    w[2] = 1e300
                pub.publish(imu(s_ns, w, nanosec))
                bad.append({"stamp_ns": s_ns, "kind": kind[0] % 8})
            kind[0] += 1

    paced(node, 600, 0.001, step)
    spin_for(node, 2.0)
    with open(out, "w") as f:
        json.dump({"sent": sent, "bad": bad, "received": received}, f)
    print(f"sent {len(sent)} + {len(bad)} bad, received {len(received)}", flush=True)


def odom(node, out):
    wrenches, twists = [], []
    node.create_subscription(
        WrenchStamped,
        "/fly/wrench",
        lambda m: wrenches.append(stamp_ns(m.header.stamp)),
        DEEP,
    )
    node.create_subscription(
        Twist, "/fly/cmd_vel", lambda m: twists.append(m.linear.x), DEEP
    )
    pub = node.create_publisher(Odometry, "/fly/odom", 100)
    wait_matched(node, pub, "/fly/wrench")
    sent, bad = [], []
    kind = [0]

    def msg(ns, i, nanosec=None, field=None):
        m = Odometry()
        set_stamp(m, ns, nanosec)
        m.header.frame_id = "odom"
        m.child_frame_id = "base_link"
        # ENU: heading north is yaw +90 deg about z.
        m.pose.pose.position.x = 5.0
        m.pose.pose.position.y = 1.0 + 0.001 * i
        m.pose.pose.position.z = 1.0
        m.pose.pose.orientation.z = math.sin(math.pi / 4)
        m.pose.pose.orientation.w = math.cos(math.pi / 4)
        m.twist.twist.linear.x = 0.5
        if field == "nan":
            m.pose.pose.position.x = math.nan
        elif field == "inf":
            m.twist.twist.angular.z = math.inf
        elif field == "huge":
            m.pose.pose.position.y = 1e300
        elif field == "zero_q":
            m.pose.pose.orientation.z = 0.0
            m.pose.pose.orientation.w = 0.0
        return m

    def step(i):
        ns = 50_000_000_000 + i * 2_000_000
        pub.publish(msg(ns, i))
        sent.append(ns)
        if i % 3 == 2:
            k = kind[0] % 8
            items = strays(k, ns)
            if k == 3:
                items = [(ns + 500_000, None, "zero_q")]
            if k == 5:
                items = [(ns - 1_000_000, None, None)]
            for s_ns, nanosec, field in items:
                pub.publish(msg(s_ns, i, nanosec, field))
                bad.append({"stamp_ns": s_ns, "kind": k})
            kind[0] += 1

    paced(node, 500, 0.002, step)
    spin_for(node, 2.0)
    with open(out, "w") as f:
        json.dump({"sent": sent, "bad": bad, "wrench": wrenches, "twist": len(twists)}, f)
    print(f"sent {len(sent)} + {len(bad)} bad, wrenches {len(wrenches)}", flush=True)


def main():
    mode, out = sys.argv[1], sys.argv[2]
    rclpy.init()
    node = Node("hostile_peer")
    {"gyro": gyro, "odom": odom}[mode](node, out)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()

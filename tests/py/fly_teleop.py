"""rclpy peers of the fly graph tests (tests/tests/fly_teleop.rs, fly_graph.rs).

Modes (ROS_DOMAIN_ID from the environment; run under `timeout -k`):

  teleop OUT.json FORWARD_S TURN_S
      Steers the fly with plain geometry_msgs/Twist on /fly/cmd_vel (rclpy's
      default QoS) at 20 Hz: linear.x = 1 with linear.z = 0.3 (forward and
      up) for FORWARD_S seconds, then
      linear.x = 1 and angular.z = 1 rad/s (a left turn) for TURN_S seconds.
      Subscribes /fly/odom (nav_msgs/Odometry), /arena/markers
      (visualization_msgs/MarkerArray, reliable + transient-local) and /clock
      (rosgraph_msgs/Clock) and writes what it saw: odometry samples
      (phase, stamp, ENU position, ENU yaw), the markers and the clock.
  climb OUT.json FORCE_N SECONDS
      Stands in for flight_control: answers /fly/odom with
      geometry_msgs/WrenchStamped on /fly/wrench (body FLU, frame base_link,
      stamped with the odometry it answers), force (0, 0, FORCE_N), no
      torque, for SECONDS; writes the odometry it saw.
  bad OUT.json
      Takes the fly off with a forward, climbing Twist, then sends one of
      each bad input (those for the same node 2.6 s apart), keeping that
      Twist going: a NaN Twist on /fly/cmd_vel, a NaN WrenchStamped on
      /fly/wrench, an Odometry on /fly/odom stamped 1 s before the latest
      one, and an Imu on /fly/imu/truth stamped 1 s before the latest one;
      writes the odometry it saw and when each bad input went out (the stamp
      of the latest odometry then).
  late OUT.json SECONDS
      Joins late: subscribes /fly/odom, /fly/imu/truth and /fly/state with
      the lockstep QoS (reliable, transient-local, keep-last 1000) and writes
      the stamps (ns) it got on each within SECONDS.
"""

import json
import math
import sys
import time

import rclpy
from geometry_msgs.msg import Twist, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from visualization_msgs.msg import MarkerArray


def stamp_ns(s):
    return s.sec * 1_000_000_000 + s.nanosec


def yaw_enu(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class Watch:
    """The odometry (every sample, tagged with the current phase)."""

    def __init__(self, node):
        self.phase = "wait"
        self.odom = []
        self.last = None
        node.create_subscription(Odometry, "/fly/odom", self.on_odom, qos_profile_sensor_data)

    def on_odom(self, m):
        self.last = m
        p = m.pose.pose.position
        self.odom.append(
            {
                "phase": self.phase,
                "t_ns": stamp_ns(m.header.stamp),
                "enu": [p.x, p.y, p.z],
                "yaw_enu": yaw_enu(m.pose.pose.orientation),
            }
        )


def spin_for(node, seconds, every=None, period=0.05):
    end = time.monotonic() + seconds
    next_tick = time.monotonic()
    while time.monotonic() < end:
        if every is not None and time.monotonic() >= next_tick:
            every()
            next_tick += period
        rclpy.spin_once(node, timeout_sec=0.005)


def wait_for(node, what, cond, limit=40.0):
    end = time.monotonic() + limit
    while time.monotonic() < end and not cond():
        rclpy.spin_once(node, timeout_sec=0.05)
    if not cond():
        raise SystemExit(f"ERROR: timed out waiting for {what}")


def twist(x=0.0, yaw_rate=0.0, climb=0.0):
    t = Twist()
    t.linear.x = x
    t.linear.z = climb
    t.angular.z = yaw_rate
    return t


def teleop(node, out, forward_s, turn_s):
    w = Watch(node)
    seen = {"markers": None, "marker_namespaces": [], "clock_count": 0, "clock_last_ns": None}

    def on_markers(m):
        seen["markers"] = len(m.markers)
        seen["marker_namespaces"] = sorted({mk.ns for mk in m.markers})
        seen["marker_type"] = type(m).__module__ + "." + type(m).__name__

    def on_clock(m):
        seen["clock_count"] += 1
        seen["clock_last_ns"] = stamp_ns(m.clock)
        seen["clock_type"] = type(m).__module__ + "." + type(m).__name__

    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    node.create_subscription(MarkerArray, "/arena/markers", on_markers, latched)
    node.create_subscription(Clock, "/clock", on_clock, qos_profile_sensor_data)
    pub = node.create_publisher(Twist, "/fly/cmd_vel", 10)
    wait_for(node, "/fly/odom", lambda: w.last is not None)
    wait_for(node, "flight_control on /fly/cmd_vel", lambda: pub.get_subscription_count() > 0)
    spin_for(node, 1.0)  # the Rust side matches our publisher too
    w.phase = "forward"
    spin_for(node, forward_s, lambda: pub.publish(twist(1.0, climb=0.3)))
    w.phase = "turn"
    spin_for(node, turn_s, lambda: pub.publish(twist(1.0, 1.0)))
    w.phase = "done"
    spin_for(node, 0.2)
    seen["odom"] = w.odom
    with open(out, "w") as f:
        json.dump(seen, f)
    print(f"teleop: {len(w.odom)} odometry samples, markers {seen['markers']}, "
          f"clock {seen['clock_count']}", flush=True)


def climb(node, out, force_n, seconds):
    w = Watch(node)
    pub = node.create_publisher(WrenchStamped, "/fly/wrench", 10)

    def send():
        if w.last is None:
            return
        m = WrenchStamped()
        m.header.stamp = w.last.header.stamp
        m.header.frame_id = "base_link"
        m.wrench.force.z = force_n
        pub.publish(m)

    wait_for(node, "/fly/odom", lambda: w.last is not None)
    wait_for(node, "fly_plant on /fly/wrench", lambda: pub.get_subscription_count() > 0)
    spin_for(node, 1.0)
    w.phase = "climb"
    spin_for(node, seconds, send, period=0.01)
    with open(out, "w") as f:
        json.dump({"odom": w.odom}, f)
    print(f"climb: {len(w.odom)} odometry samples", flush=True)


def bad(node, out):
    w = Watch(node)
    cmd = node.create_publisher(Twist, "/fly/cmd_vel", 10)
    wrench = node.create_publisher(WrenchStamped, "/fly/wrench", 10)
    odom = node.create_publisher(Odometry, "/fly/odom", 10)
    imu = node.create_publisher(Imu, "/fly/imu/truth", 10)
    wait_for(node, "/fly/odom", lambda: w.last is not None)
    for name, p in [("cmd_vel", cmd), ("wrench", wrench), ("odom", odom), ("imu", imu)]:
        wait_for(node, f"a subscriber of our {name}", lambda p=p: p.get_subscription_count() > 0)
    spin_for(node, 1.0)
    forward = lambda: cmd.publish(twist(1.0, climb=0.2))
    w.phase = "takeoff"
    spin_for(node, 1.5, forward)
    sent = {}
    nan = float("nan")

    def latest_ns():
        return stamp_ns(w.last.header.stamp)

    # A NaN Twist.
    w.phase = "nan_twist"
    t = twist(1.0)
    t.linear.x = nan
    cmd.publish(t)
    sent["nan_twist"] = latest_ns()
    spin_for(node, 1.0, forward)
    # A NaN wrench.
    w.phase = "nan_wrench"
    m = WrenchStamped()
    m.header.stamp = w.last.header.stamp
    m.header.frame_id = "base_link"
    m.wrench.force.z = nan
    m.wrench.torque.x = nan
    wrench.publish(m)
    sent["nan_wrench"] = latest_ns()
    # flight_control rate-limits its rejection lines (one per 2 s): the next
    # bad input for it comes 2.6 s after the NaN Twist.
    spin_for(node, 1.6, forward)
    # Odometry and Imu stamped 1 s in the past.
    w.phase = "old_stamps"
    back = w.last
    t_old = latest_ns() - 1_000_000_000
    back.header.stamp.sec = t_old // 1_000_000_000
    back.header.stamp.nanosec = t_old % 1_000_000_000
    odom.publish(back)
    i = Imu()
    i.header.stamp = back.header.stamp
    i.header.frame_id = "base_link"
    i.orientation_covariance[0] = -1.0
    imu.publish(i)
    sent["old_stamps"] = latest_ns()
    spin_for(node, 1.5, forward)
    w.phase = "done"
    with open(out, "w") as f:
        json.dump({"odom": w.odom, "sent": sent}, f)
    print(f"bad: {len(w.odom)} odometry samples, sent {sent}", flush=True)


def late(node, out, seconds):
    qos = QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    got = {"/fly/odom": [], "/fly/imu/truth": [], "/fly/state": []}
    node.create_subscription(
        Odometry, "/fly/odom", lambda m: got["/fly/odom"].append(stamp_ns(m.header.stamp)), qos
    )
    node.create_subscription(
        Imu, "/fly/imu/truth", lambda m: got["/fly/imu/truth"].append(stamp_ns(m.header.stamp)), qos
    )
    from diagnostic_msgs.msg import DiagnosticStatus

    def on_state(m):
        kv = {v.key: v.value for v in m.values}
        got["/fly/state"].append(int(kv.get("t_ns", "-1")))

    node.create_subscription(DiagnosticStatus, "/fly/state", on_state, qos)
    spin_for(node, seconds)
    with open(out, "w") as f:
        json.dump(got, f)
    print(f"late: {got}", flush=True)


def main():
    mode, out = sys.argv[1], sys.argv[2]
    rclpy.init()
    node = Node("fly_teleop_peer")
    try:
        if mode == "teleop":
            teleop(node, out, float(sys.argv[3]), float(sys.argv[4]))
        elif mode == "climb":
            climb(node, out, float(sys.argv[3]), float(sys.argv[4]))
        elif mode == "bad":
            bad(node, out)
        elif mode == "late":
            late(node, out, float(sys.argv[3]))
        else:
            raise SystemExit(f"unknown mode {mode!r}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

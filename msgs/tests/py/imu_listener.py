"""rclpy listener for msgs/tests/rclpy_interop.rs.

Subscribes sensor_msgs/Imu on argv[1] with rclpy's default QoS (reliable,
keep-last 10, volatile), prints "ready" once the subscription exists, and
exits 0 when it has received argv[2] messages, each equal field for field to
sample(i) of msgs/examples/imu_talker.rs, in order. Exits 1 on a wrong value,
a gap or a timeout (argv[3] seconds). ROS_DOMAIN_ID comes from the environment.
"""

import math
import sys
import time

import rclpy
from sensor_msgs.msg import Imu


def expected(i):
    """sample(i) of imu_talker.rs, with the same floating-point operations."""
    k = float(i)
    return {
        "stamp": (1000, i * 1_000_000),
        "frame_id": "base_link",
        "orientation": (0.1, -0.2, 0.3, math.sqrt(0.86)),
        "orientation_covariance": [0.001 * (j + 1.0) for j in range(9)],
        "angular_velocity": (0.01 * k, -0.02 * k, 0.5 + k),
        "angular_velocity_covariance": [1e-4 * j + k for j in range(9)],
        "linear_acceleration": (0.25, -0.125, 9.80665),
        "linear_acceleration_covariance": [-1.0] + [0.0] * 8,
    }


def actual(m):
    o, w, a = m.orientation, m.angular_velocity, m.linear_acceleration
    return {
        "stamp": (m.header.stamp.sec, m.header.stamp.nanosec),
        "frame_id": m.header.frame_id,
        "orientation": (o.x, o.y, o.z, o.w),
        "orientation_covariance": list(m.orientation_covariance),
        "angular_velocity": (w.x, w.y, w.z),
        "angular_velocity_covariance": list(m.angular_velocity_covariance),
        "linear_acceleration": (a.x, a.y, a.z),
        "linear_acceleration_covariance": list(m.linear_acceleration_covariance),
    }


def main():
    topic, count, timeout_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("imu_listener")
    received = []
    node.create_subscription(Imu, topic, received.append, 10)
    print("ready", flush=True)

    deadline = time.monotonic() + timeout_s
    while len(received) < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)

    errors = []
    indices = [m.header.stamp.nanosec // 1_000_000 for m in received]
    if indices != list(range(count)):
        errors.append(f"received indices {indices}, expected 0..{count - 1}")
    for i, m in zip(indices, received):
        want, got = expected(i), actual(m)
        for field in want:
            if want[field] != got[field]:
                errors.append(f"message {i}: {field} = {got[field]}, expected {want[field]}")
    print(f"received {len(received)} of {count} messages on {topic}", flush=True)
    for e in errors[:20]:
        print("ERROR", e, flush=True)

    node.destroy_node()
    rclpy.shutdown()
    sys.exit(1 if errors else 0)


if __name__ == "__main__":
    main()

"""`gyro_peer.py feed` with reliable, transient-local QoS (keep-last 1000) on
the /fly/imu/truth publisher and a keep-last 1000 /haltere/imu subscriber, so
that the gyro nodes can run with `lockstep:=true` (reliable afferents, the
lockstep QoS) behind an rclpy Imu source (tests/tests/packet_loss.rs).
Same arguments and output as `gyro_peer.py feed`."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

import gyro_peer  # noqa: E402

_publisher, _subscription = Node.create_publisher, Node.create_subscription


def create_publisher(self, msg_type, topic, qos, *args, **kwargs):
    if topic == "/fly/imu/truth":
        qos = QoSProfile(
            depth=1000,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
    return _publisher(self, msg_type, topic, qos, *args, **kwargs)


def create_subscription(self, msg_type, topic, callback, qos, *args, **kwargs):
    if topic == "/haltere/imu":
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    return _subscription(self, msg_type, topic, callback, qos, *args, **kwargs)


Node.create_publisher = create_publisher
Node.create_subscription = create_subscription

if __name__ == "__main__":
    gyro_peer.main()

"""rclpy peer of the haltere gyro system tests (tests/tests/*.rs).

Modes (ROS_DOMAIN_ID from the environment; run under `timeout -k`):

  feed OUT.json RATE_HZ CONSTANT_S CH4_S [ROLL,PITCH,YAW]
      Publishes sensor_msgs/Imu on /fly/imu/truth with rclpy's default QoS
      (reliable, keep-last 10) at RATE_HZ: first CONSTANT_S seconds of
      constant rates (CONSTANT_FRD, or the FRD rad/s given), then CH4_S seconds of the Ch. 4 test case
      roll = sin(5 pi t), pitch = sin(10 pi t), yaw = sin(15 pi t) rad/s
      (dissertation FRD axes; REP-103 FLU on the wire: x = roll,
      y = -pitch, z = -yaw), linear_acceleration (0, 0, 9.80665). It
      subscribes /haltere/imu and /diagnostics (diagnostic_msgs/
      DiagnosticArray) with the default QoS and writes what it sent and what
      it received to OUT.json ("diagnostics": every status received).
  graph OUT.json
      Waits until the graph shows our nodes and topics; writes what rclpy's
      graph API reports.
  params OUT.json
      Lists, gets and sets the parameters of /haltere_sensing and
      /rate_decoding through the parameter services; tries invalid values.
"""

import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu

CONSTANT_FRD = (0.8, -0.5, 1.2)  # rad/s, roll, pitch, yaw (FRD)
BASE_SEC = 100


def truth_frd(t, constant_s, constant=CONSTANT_FRD):
    if t < constant_s:
        return constant
    u = t - constant_s
    return (math.sin(5 * math.pi * u), math.sin(10 * math.pi * u), math.sin(15 * math.pi * u))


def spin_for(node, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)


def feed(node, out, rate_hz, constant_s, ch4_s, constant=CONSTANT_FRD):
    received = []
    pub = node.create_publisher(Imu, "/fly/imu/truth", 10)
    node.create_subscription(
        Imu,
        "/haltere/imu",
        lambda m: received.append(
            {
                "stamp_ns": m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                "frame_id": m.header.frame_id,
                "w": [m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z],
                "w_cov": list(m.angular_velocity_covariance),
                "orientation_cov0": m.orientation_covariance[0],
                "a": [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z],
                "a_cov0": m.linear_acceleration_covariance[0],
            }
        ),
        10,
    )
    diagnostics = []

    def on_diagnostics(m):
        for st in m.status:
            level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
            diagnostics.append(
                {
                    "level": level,
                    "name": st.name,
                    "message": st.message,
                    "values": {kv.key: kv.value for kv in st.values},
                }
            )

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline and (
        pub.get_subscription_count() < 1 or node.count_publishers("/haltere/imu") < 1
    ):
        spin_for(node, 0.1)
    if pub.get_subscription_count() < 1:
        print("ERROR: haltere_sensing did not subscribe /fly/imu/truth", flush=True)
        return 1
    spin_for(node, 1.5)  # let the Rust side finish matching our endpoints

    n = int(round((constant_s + ch4_s) * rate_hz)) + 1
    period = 1.0 / rate_hz
    sent = []
    print("streaming", flush=True)
    t0 = time.monotonic()
    for i in range(n):
        t = i * period
        wait = t0 + t - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        roll, pitch, yaw = truth_frd(t, constant_s, constant)
        stamp_ns = BASE_SEC * 1_000_000_000 + int(round(t * 1e9))
        m = Imu()
        m.header.stamp.sec = stamp_ns // 1_000_000_000
        m.header.stamp.nanosec = stamp_ns % 1_000_000_000
        m.header.frame_id = "base_link"
        m.orientation_covariance[0] = -1.0
        m.angular_velocity.x = roll
        m.angular_velocity.y = -pitch
        m.angular_velocity.z = -yaw
        m.linear_acceleration.z = 9.80665
        pub.publish(m)
        sent.append({"stamp_ns": stamp_ns, "w": [roll, -pitch, -yaw]})
        rclpy.spin_once(node, timeout_sec=0)
    spin_for(node, 2.0)
    with open(out, "w") as f:
        json.dump({"sent": sent, "received": received, "diagnostics": diagnostics}, f)
    print(f"sent {len(sent)} received {len(received)}", flush=True)
    return 0


def graph(node, out):
    want_nodes = {"haltere_sensing", "rate_decoding"}
    want_topics = {
        "/fly/imu/truth": "sensor_msgs/msg/Imu",
        "/haltere/right/afferents": "haltere_msgs/msg/HaltereAfferents",
        "/haltere/left/afferents": "haltere_msgs/msg/HaltereAfferents",
        "/haltere/imu": "sensor_msgs/msg/Imu",
    }
    deadline = time.monotonic() + 30
    while True:
        spin_for(node, 0.2)
        nodes = node.get_node_names_and_namespaces()
        topics = {n: t for n, t in node.get_topic_names_and_types()}
        ok = want_nodes <= {n for n, _ in nodes} and all(
            ty in topics.get(name, []) for name, ty in want_topics.items()
        )
        if ok or time.monotonic() > deadline:
            break
    info = {
        "nodes": [[n, ns] for n, ns in nodes],
        "topics": topics,
        "sensing_publishers": [
            [n, ns] for n, ns in [(e.node_name, e.node_namespace) for e in node.get_publishers_info_by_topic("/haltere/right/afferents")]
        ],
        "decoding_subscriptions": node.get_subscriber_names_and_types_by_node("rate_decoding", "/"),
        "decoding_publications": node.get_publisher_names_and_types_by_node("rate_decoding", "/"),
    }
    with open(out, "w") as f:
        json.dump(info, f, default=list)
    print("graph ok" if ok else "graph incomplete", flush=True)
    return 0 if ok else 1


def params(node, out):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

    def call(srv_type, name, req):
        cli = node.create_client(srv_type, name)
        if not cli.wait_for_service(timeout_sec=20):
            raise RuntimeError(f"service {name} not available")
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
        if fut.result() is None:
            raise RuntimeError(f"no answer from {name}")
        return fut.result()

    def value(v):
        return {
            ParameterType.PARAMETER_BOOL: v.bool_value,
            ParameterType.PARAMETER_INTEGER: v.integer_value,
            ParameterType.PARAMETER_DOUBLE: v.double_value,
            ParameterType.PARAMETER_STRING: v.string_value,
        }.get(v.type, None)

    def set_one(node_name, name, pv):
        req = SetParameters.Request()
        req.parameters = [Parameter(name=name, value=pv)]
        r = call(SetParameters, f"/{node_name}/set_parameters", req).results[0]
        return {"successful": r.successful, "reason": r.reason}

    def get(node_name, names):
        req = GetParameters.Request()
        req.names = names
        return [value(v) for v in call(GetParameters, f"/{node_name}/get_parameters", req).values]

    result = {}
    for node_name in ["haltere_sensing", "rate_decoding"]:
        result[node_name] = {"names": list(call(ListParameters, f"/{node_name}/list_parameters", ListParameters.Request()).result.names)}
    result["sensing_get"] = get("haltere_sensing", ["haltere.beat_freq_hz", "haltere.model", "campaniform.count", "use_sim_time"])
    d = lambda x: ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=x)
    s = lambda x: ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=x)
    i = lambda x: ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=x)
    result["set_valid"] = set_one("haltere_sensing", "haltere.natural_freq_hz", d(380.0))
    result["after_valid"] = get("haltere_sensing", ["haltere.natural_freq_hz"])
    result["set_negative"] = set_one("haltere_sensing", "haltere.natural_freq_hz", d(-5.0))
    result["set_bad_enum"] = set_one("haltere_sensing", "haltere.model", s("quadratic"))
    result["set_wrong_type"] = set_one("haltere_sensing", "campaniform.count", s("many"))
    result["set_zero_count"] = set_one("haltere_sensing", "campaniform.count", i(0))
    result["after_invalid"] = get("haltere_sensing", ["haltere.natural_freq_hz", "haltere.model", "campaniform.count"])
    result["set_frame_id"] = set_one("rate_decoding", "frame_id", s("imu_link"))
    result["set_bad_decoder"] = set_one("rate_decoding", "decoder", s("kalman"))
    result["set_decoder_running"] = set_one("rate_decoding", "decoder", s("midstroke"))
    da = lambda xs: ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=xs)
    result["set_mounting_bad"] = set_one("rate_decoding", "mounting_rpy", da([0.0, float("nan"), 0.0]))
    result["set_mounting"] = set_one("rate_decoding", "mounting_rpy", da([0.0, 0.0, 0.5]))
    req = GetParameters.Request()
    req.names = ["mounting_rpy"]
    result["mounting_after"] = list(call(GetParameters, "/rate_decoding/get_parameters", req).values[0].double_array_value)
    result["decoder_after"] = get("rate_decoding", ["frame_id", "decoder"])
    with open(out, "w") as f:
        json.dump(result, f)
    print("params done", flush=True)
    return 0


def main():
    mode, out = sys.argv[1], sys.argv[2]
    rclpy.init()
    node = Node("gyro_peer")
    try:
        if mode == "feed":
            constant = tuple(float(x) for x in sys.argv[6].split(",")) if len(sys.argv) > 6 else CONSTANT_FRD
            rc = feed(node, out, float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), constant)
        elif mode == "graph":
            rc = graph(node, out)
        elif mode == "params":
            rc = params(node, out)
        else:
            print(f"unknown mode {mode}", flush=True)
            rc = 2
    finally:
        node.destroy_node()
        rclpy.shutdown()
    sys.exit(rc)


if __name__ == "__main__":
    main()

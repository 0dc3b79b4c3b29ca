"""CDR-serialize messages given as JSON, with rclpy and with rosbags.

Used by msgs/tests/cdr_matches_rclpy.rs. Reads from stdin a JSON list of
    {"type": "sensor_msgs/msg/Imu", "value": {...field: value...}}
where the field names are those of the ROS .msg (the Rust mirrors serialize to
exactly this JSON with serde_json). Writes to stdout a JSON list, one entry per
input, of
    {"rclpy": "<hex>" or null, "rosbags": "<hex>", "padding": [offsets],
     "size": total_length}
- "rclpy": rclpy.serialization.serialize_message (Fast DDS typesupport), for
  types with a Python package installed; null for the project's own types.
- "rosbags": rosbags' CDR serializer, with the project's own .msg files (from
  the directory given as argv[1]) registered. Those files are also parsed with
  rosidl_adapter (the parser rosidl_generate_interfaces uses), which must see
  the same fields.
- "padding": the byte offsets (counted from the start of the 4-byte
  encapsulation header) that are alignment padding in plain little-endian
  CDR, as laid out from the .msg definitions by cdr_layout() below, with no
  serializer involved; "size" is the total length of that layout.
  Fast CDR (under rclpy) leaves padding bytes uninitialised (seen: `f4 fe`
  after a string), so these offsets, and only these, may differ.

Every field of the message must be present in the JSON (no defaults are taken
silently) and no unknown field may be: a renamed or missing field is an error.
"""

import importlib
import json
import sys
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from rosidl_adapter.parser import parse_message_file
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Nodetype

OWN_PACKAGE = "haltere_msgs"


def rclpy_class(type_name):
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def fill_rclpy(msg, value, path):
    fields = msg.get_fields_and_field_types()
    if set(fields) != set(value):
        raise SystemExit(
            f"{path}: fields differ: ROS has {sorted(fields)}, JSON has {sorted(value)}"
        )
    for name, v in value.items():
        current = getattr(msg, name)
        if isinstance(v, dict):
            fill_rclpy(current, v, f"{path}.{name}")
        else:
            setattr(msg, name, v)


NUMPY = {
    "float64": np.float64, "float32": np.float32,
    "int8": np.int8, "uint8": np.uint8, "int16": np.int16, "uint16": np.uint16,
    "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
}


def build_rosbags(store, type_name, value, path):
    fielddefs = store.fielddefs[type_name][1]
    names = [name for name, _ in fielddefs]
    if set(names) != set(value):
        raise SystemExit(f"{path}: fields differ: .msg has {names}, JSON has {sorted(value)}")
    kwargs = {}
    for name, (kind, detail) in fielddefs:
        v = value[name]
        if kind == Nodetype.NAME:
            kwargs[name] = build_rosbags(store, detail, v, f"{path}.{name}")
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (elem_kind, elem_detail), _ = detail
            if elem_kind == Nodetype.BASE and elem_detail[0] in NUMPY:
                kwargs[name] = np.array(v, dtype=NUMPY[elem_detail[0]])
            elif elem_kind == Nodetype.NAME:
                kwargs[name] = [
                    build_rosbags(store, elem_detail, e, f"{path}.{name}[{i}]")
                    for i, e in enumerate(v)
                ]
            else:
                kwargs[name] = list(v)
        else:
            kwargs[name] = v
    return store.types[type_name](**kwargs)


PRIMITIVE_SIZE = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1,
    "int16": 2, "uint16": 2, "int32": 4, "uint32": 4, "float32": 4,
    "int64": 8, "uint64": 8, "float64": 8,
}
HEADER = 4  # encapsulation header; CDR alignment counts from after it


def cdr_layout(store, type_name, value):
    """Padding offsets of `value` in CDR: each primitive aligned to its size,
    strings and sequences prefixed by a uint32 length, arrays without one,
    nested messages without alignment of their own."""
    padding = []
    offset = 0

    def align(n):
        nonlocal offset
        while offset % n:
            padding.append(HEADER + offset)
            offset += 1

    def base(kind, v):
        nonlocal offset
        if kind == "string":
            align(4)
            offset += 4 + len(v.encode()) + 1
        else:
            size = PRIMITIVE_SIZE[kind]
            align(size)
            offset += size

    def field(nodetype, detail, v):
        nonlocal offset
        if nodetype == Nodetype.BASE:
            base(detail[0], v)
        elif nodetype == Nodetype.NAME:
            message(detail, v)
        else:
            (elem_type, elem_detail), _ = detail
            if nodetype == Nodetype.SEQUENCE:
                align(4)
                offset += 4
            for e in v:
                field(elem_type, elem_detail, e)

    def message(name, v):
        for fname, (nodetype, detail) in store.fielddefs[name][1]:
            field(nodetype, detail, v[fname])

    message(type_name, value)
    return padding, HEADER + offset


def main():
    msg_dir = Path(sys.argv[1])
    store = get_typestore(Stores.ROS2_KILTED)
    for msg_file in sorted(msg_dir.glob("*.msg")):
        type_name = f"{OWN_PACKAGE}/msg/{msg_file.stem}"
        store.register(get_types_from_msg(msg_file.read_text(), type_name))
        # The ROS 2 toolchain's own parser (what rosidl_generate_interfaces
        # runs first) must accept the file and see the same fields.
        rosidl = [(str(f.type), f.name) for f in parse_message_file(OWN_PACKAGE, str(msg_file)).fields]
        names = [name for name, _ in store.fielddefs[type_name][1]]
        if [name for _, name in rosidl] != names:
            raise SystemExit(f"{msg_file}: rosidl_adapter sees {rosidl}, rosbags {names}")

    out = []
    for item in json.load(sys.stdin):
        type_name, value = item["type"], item["value"]
        rclpy_hex = None
        if not type_name.startswith(OWN_PACKAGE + "/"):
            msg = rclpy_class(type_name)()
            fill_rclpy(msg, value, type_name)
            rclpy_hex = bytes(serialize_message(msg)).hex()
        rosbags_msg = build_rosbags(store, type_name, value, type_name)
        rosbags_hex = bytes(store.serialize_cdr(rosbags_msg, type_name)).hex()
        padding, size = cdr_layout(store, type_name, value)
        out.append({"rclpy": rclpy_hex, "rosbags": rosbags_hex, "padding": padding, "size": size})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()

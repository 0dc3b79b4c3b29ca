"""Compare definition texts with the installed Kilted interface files.

Used by msgs/tests/kilted_definitions.rs. Reads from stdin a JSON list of
    {"type": "pkg/msg/Name" or "pkg/srv/Name_Request", "definition": "<text>"}
and parses each text, and the wheel's share/pkg/msg/Name.msg (or the request
or response half of share/pkg/srv/Name.srv) under AMENT_PREFIX_PATH, with
rosidl_adapter, the parser rosidl_generate_interfaces uses. Writes to stdout a
JSON list, one entry per input, of
    {"file": "<path>" or null, "equal": bool, "ours": [...], "kilted": [...]}
where each list holds the constants (type, name, value) and the fields (type
as rosidl resolves it, name, default value), in order. "file" is null when
no wheel installs the package (tf2_msgs): then "rosbags_equal" says whether
rosbags parses the text to the definition its Kilted typestore holds.
"""

import json
import os
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosidl_adapter.parser import parse_message_string, parse_service_string


def summary(spec):
    return {
        "constants": [[c.type, c.name, c.value] for c in spec.constants],
        "fields": [[str(f.type), f.name, f.default_value] for f in spec.fields],
    }


def parse(type_name, text):
    package, kind, name = type_name.split("/")
    if kind == "srv":
        service, _, part = name.rpartition("_")
        # The other half is irrelevant here: give it empty.
        srv = f"{text}\n---\n" if part == "Request" else f"---\n{text}"
        spec = parse_service_string(package, service, srv)
        return summary(spec.request if part == "Request" else spec.response)
    return summary(parse_message_string(package, name, text))


def kilted_file(type_name):
    package, kind, name = type_name.split("/")
    share = Path(os.environ["AMENT_PREFIX_PATH"]) / "share" / package
    if kind == "srv":
        path = share / "srv" / f"{name.rpartition('_')[0]}.srv"
    else:
        path = share / "msg" / f"{name}.msg"
    return path if path.exists() else None


def kilted(type_name, path):
    package, kind, name = type_name.split("/")
    text = path.read_text()
    if kind == "srv":
        service, _, part = name.rpartition("_")
        spec = parse_service_string(package, service, text)
        return summary(spec.request if part == "Request" else spec.response)
    return summary(parse_message_string(package, name, text))


def main():
    store = get_typestore(Stores.ROS2_KILTED)
    out = []
    for item in json.load(sys.stdin):
        type_name = item["type"]
        ours = parse(type_name, item["definition"])
        path = kilted_file(type_name)
        theirs = kilted(type_name, path) if path else None
        rosbags_equal = None
        if path is None:
            parsed = get_types_from_msg(item["definition"], type_name)
            rosbags_equal = parsed[type_name] == store.fielddefs.get(type_name)
        out.append({
            "file": str(path) if path else None,
            "rosbags_equal": rosbags_equal,
            "equal": ours == theirs,
            "ours": ours,
            "kilted": theirs,
        })
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()

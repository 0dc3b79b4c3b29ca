"""Read a rosbag2 MCAP directory with two independent readers, as JSON.

Used by nodes/bag/tests/every_type.rs. Usage: read_bag.py BAG_DIR

Writes to stdout {"rosbags": {...}, "mcap": {...}}, each mapping a topic to
{"type": "pkg/msg/Name", "messages": [message as JSON, ...]}:
- "rosbags": rosbags' AnyReader. Its typestore starts empty and is built
  from the ros2msg schemas stored in the bag, so our schema texts are what
  decodes the CDR (the Kilted store is not consulted).
- "mcap": Foxglove's mcap with mcap-ros2-support's DecoderFactory, which
  parses the same schema texts itself (metadata.yaml is not read).
Messages become JSON with the .msg field names: nested messages as objects,
arrays and sequences as lists, uint8[] as lists of ints.
"""

import array
import dataclasses
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


def to_json(v, store=None):
    if dataclasses.is_dataclass(v):
        # A rosbags message: its dataclass also holds __msgtype__ and the
        # constants, so take the field names from the typestore.
        names = [name for name, _ in store.fielddefs[v.__msgtype__][1]]
        return {name: to_json(getattr(v, name), store) for name in names}
    if isinstance(v, SimpleNamespace):
        # An mcap-ros2-support message: its class lists the fields in
        # __slots__, in .msg order.
        return {k: to_json(getattr(v, k)) for k in type(v).__slots__}
    if isinstance(v, np.ndarray):
        return [to_json(x) for x in v.tolist()]
    if isinstance(v, (bytes, bytearray, array.array)):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [to_json(x, store) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def with_rosbags(bag):
    out = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        for conn in reader.connections:
            out[conn.topic] = {"type": conn.msgtype, "messages": []}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out[conn.topic]["messages"].append(to_json(msg, reader.typestore))
    return out


def with_mcap(bag):
    out = {}
    (path,) = sorted(bag.glob("*.mcap"))
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            entry = out.setdefault(channel.topic, {"type": schema.name, "messages": []})
            entry["messages"].append(to_json(decoded))
    return out


def main():
    bag = Path(sys.argv[1])
    json.dump({"rosbags": with_rosbags(bag), "mcap": with_mcap(bag)}, sys.stdout)


if __name__ == "__main__":
    main()

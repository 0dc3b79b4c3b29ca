"""Read a rosbag2 MCAP directory with two independent readers, as JSON.

Used by nodes/bag/tests/every_type.rs and crash.rs. Usage:
read_bag.py BAG_DIR [BAG_DIR...]

Writes to stdout, for one BAG_DIR, {"rosbags": {...}, "mcap": {...},
"rosbags_info": {...}, "mcap_info": [...]}; for several, a JSON list of
those in the order given. "rosbags" and "mcap" map a topic to
{"type": "pkg/msg/Name", "messages": [message as JSON, ...]}:
- "rosbags": rosbags' AnyReader. Its typestore starts empty and is built
  from the ros2msg schemas stored in the bag, so our schema texts are what
  decodes the CDR (the Kilted store is not consulted).
- "mcap": Foxglove's mcap with mcap-ros2-support's DecoderFactory, which
  parses the same schema texts itself (metadata.yaml is not read), over
  every *.mcap file of the directory in name order (numbered files of a
  split bag in number order).
"rosbags_info" is what rosbags takes from metadata.yaml: message_count,
start_time, end_time, duration (ns), per-topic counts.
"mcap_info" lists per MCAP file what its summary says: statistics
(message_count, per-topic counts), chunk count, how many chunk indexes have
message indexes, the chunk compressions.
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
        info = {
            "message_count": reader.message_count,
            "start_time": reader.start_time,
            "end_time": reader.end_time,
            "duration": reader.duration,
            "topics": {t: i.msgcount for t, i in reader.topics.items()},
        }
    return out, info


def mcap_files(bag):
    def key(p):
        stem, _, n = p.stem.rpartition("_")
        return (stem, int(n)) if n.isdigit() else (p.stem, -1)

    return sorted(bag.glob("*.mcap"), key=key)


def with_mcap(bag):
    out = {}
    info = []
    for path in mcap_files(bag):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            stats = summary.statistics
            topic = {c.id: c.topic for c in summary.channels.values()}
            info.append(
                {
                    "name": path.name,
                    "message_count": stats.message_count,
                    "topics": {topic[k]: v for k, v in stats.channel_message_counts.items()},
                    "chunk_count": stats.chunk_count,
                    "chunk_indexes": len(summary.chunk_indexes),
                    "with_message_indexes": sum(
                        1 for c in summary.chunk_indexes if c.message_index_offsets
                    ),
                    "compression": sorted({c.compression for c in summary.chunk_indexes}),
                }
            )
            for schema, channel, _, decoded in reader.iter_decoded_messages():
                entry = out.setdefault(channel.topic, {"type": schema.name, "messages": []})
                entry["messages"].append(to_json(decoded))
    return out, info


def read(bag):
    rosbags, rosbags_info = with_rosbags(bag)
    mcap, mcap_info = with_mcap(bag)
    return {"rosbags": rosbags, "mcap": mcap, "rosbags_info": rosbags_info, "mcap_info": mcap_info}


def main():
    bags = [Path(a) for a in sys.argv[1:]]
    if len(bags) == 1:
        json.dump(read(bags[0]), sys.stdout)
    else:
        json.dump([read(b) for b in bags], sys.stdout)


if __name__ == "__main__":
    main()

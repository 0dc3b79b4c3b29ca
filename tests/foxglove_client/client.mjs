// A Foxglove WebSocket client made of Foxglove's own libraries: connects to a
// server (`haltere launch --foxglove`), subscribes to the given topics,
// decodes their `cdr` payloads with the `ros2msg` schemas the server
// advertises, and prints what it got as one JSON object on stdout.
//
//   node client.mjs URL SECONDS TOPIC...
//
// It collects for SECONDS of wall time after the first message of the first
// TOPIC, then closes. Exit 1 (with the reason on stderr) when the connection
// fails, a topic is not advertised, a channel is not cdr + ros2msg, a payload
// does not decode, or nothing arrives within 60 s.

// The three are CommonJS packages: their default export holds the names.
import wsProtocol from "@foxglove/ws-protocol";
import rosmsg from "@foxglove/rosmsg";
import rosmsg2 from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const { parse } = rosmsg;
const { MessageReader } = rosmsg2;

const [url, secondsArg, ...topics] = process.argv.slice(2);
const seconds = Number(secondsArg);
if (!url || !(seconds > 0) || topics.length === 0) {
  console.error("usage: node client.mjs URL SECONDS TOPIC...");
  process.exit(2);
}

function fail(why) {
  console.error(`foxglove client: ${why}`);
  process.exit(1);
}

// The Foxglove SDK's server speaks `foxglove.sdk.v1`; this client library
// offers `foxglove.websocket.v1`. Offer both (the handshake fails otherwise).
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });

const out = { url, subprotocol: null, serverInfo: null, channels: {}, messages: {}, times: [] };
for (const t of topics) out.messages[t] = [];
const readers = new Map(); // subscription id -> { topic, reader }
let started = null;
const noData = setTimeout(() => fail(`no message on ${topics[0]} within 60 s`), 60_000);

const time = (t) => ({ sec: t.sec, nanosec: t.nanosec });

// The decoded fields the test checks, per type.
function summarise(schemaName, m) {
  switch (schemaName) {
    case "nav_msgs/msg/Odometry":
      return {
        stamp: time(m.header.stamp),
        frame_id: m.header.frame_id,
        child_frame_id: m.child_frame_id,
        position: m.pose.pose.position,
        orientation: m.pose.pose.orientation,
        linear: m.twist.twist.linear,
        angular: m.twist.twist.angular,
      };
    case "visualization_msgs/msg/MarkerArray":
      return {
        markers: m.markers.map((k) => ({
          ns: k.ns,
          id: k.id,
          type: k.type,
          action: k.action,
          frame_id: k.header.frame_id,
          position: k.pose.position,
          scale: k.scale,
          points: k.points.length,
        })),
      };
    default:
      return m;
  }
}

function finish() {
  client.close();
  const text = JSON.stringify(out, (_k, v) => (typeof v === "bigint" ? Number(v) : v)) + "\n";
  // A pipe is written asynchronously: exit once all of it is out.
  process.stdout.write(text, () => process.exit(0));
}

ws.on("upgrade", (res) => {
  out.subprotocol = res.headers["sec-websocket-protocol"] ?? null;
});
client.on("error", (e) => fail(`connection to ${url}: ${e?.message ?? e}`));
client.on("close", () => {
  if (started === null) fail(`${url} closed the connection before any message`);
});
client.on("serverInfo", (info) => {
  out.serverInfo = info;
});
client.on("time", (t) => {
  if (out.times.length < 10000) out.times.push(Number(t.timestamp));
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels[ch.topic] = {
      encoding: ch.encoding,
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding,
    };
    if (!topics.includes(ch.topic)) continue;
    if (ch.encoding !== "cdr" || ch.schemaEncoding !== "ros2msg") {
      fail(`${ch.topic}: encoding ${ch.encoding}, schema ${ch.schemaEncoding}; want cdr, ros2msg`);
    }
    const reader = new MessageReader(parse(ch.schema, { ros2: true }));
    const id = client.subscribe(ch.id);
    readers.set(id, { topic: ch.topic, schemaName: ch.schemaName, reader });
  }
  const missing = topics.filter((t) => !(t in out.channels));
  if (missing.length > 0 && Object.keys(out.channels).length > 0 && readers.size > 0) {
    // Advertisements may come in several messages; check once all should be in.
    setTimeout(() => {
      const still = topics.filter((t) => !(t in out.channels));
      if (still.length > 0) fail(`not advertised: ${still.join(", ")}`);
    }, 5000);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const r = readers.get(subscriptionId);
  if (!r) return;
  let msg;
  try {
    msg = r.reader.readMessage(data);
  } catch (e) {
    fail(`${r.topic}: cannot decode ${data.byteLength} bytes: ${e.message}`);
  }
  out.messages[r.topic].push({ logTime: Number(timestamp), msg: summarise(r.schemaName, msg) });
  if (started === null && r.topic === topics[0]) {
    started = Date.now();
    clearTimeout(noData);
    setTimeout(finish, seconds * 1000);
  }
});

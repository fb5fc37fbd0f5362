// A Foxglove viewer for the tests, built on Foxglove's own WebSocket client.
//
//   node viewer.mjs URL SECONDS MODE TOPIC...
//
// It connects to URL, waits until every TOPIC is advertised, subscribes to them and then either
// reads for SECONDS (MODE "read") or stops reading its socket (MODE "stall": a viewer whose
// network or tab froze) and stays connected for SECONDS. It prints one line "subscribed" once
// subscribed, then, at the end, one JSON object: the advertised channels, and per subscribed
// topic the messages received, those that failed their channel's advertised JSON Schema (with
// the first error), the first and last log time (ns), and the messages themselves for topics
// named with a leading "+" (e.g. +/joint/shoulder/command).

import wsProtocol from "@foxglove/ws-protocol";
import Ajv2020 from "ajv/dist/2020.js";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, secondsArg, mode, ...wanted] = process.argv.slice(2);
const seconds = Number(secondsArg);
if (!url || !(seconds > 0) || !["read", "stall"].includes(mode) || wanted.length === 0) {
  console.error("usage: node viewer.mjs URL SECONDS read|stall [+]TOPIC...");
  process.exit(2);
}
const keep = new Set(wanted.filter((t) => t.startsWith("+")).map((t) => t.slice(1)));
const topics = wanted.map((t) => t.replace(/^\+/, ""));

// The protocol's v1 under the name Foxglove's SDK servers accept: the same messages as the
// "foxglove.websocket.v1" this client library still names (FoxgloveClient.SUPPORTED_SUBPROTOCOL).
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const ajv = new Ajv2020({ allErrors: false, strict: false });
// The numeric formats the log's schemas carry (derived from the Rust types), checked as such.
const numeric = {
  double: (x) => Number.isFinite(x),
  int32: (x) => Number.isInteger(x) && x >= -(2 ** 31) && x < 2 ** 31,
  uint8: (x) => Number.isInteger(x) && x >= 0 && x < 256,
  uint16: (x) => Number.isInteger(x) && x >= 0 && x < 2 ** 16,
  uint32: (x) => Number.isInteger(x) && x >= 0 && x < 2 ** 32,
  int64: (x) => Number.isInteger(x),
  uint64: (x) => Number.isInteger(x) && x >= 0,
};
for (const [name, validate] of Object.entries(numeric)) {
  ajv.addFormat(name, { type: "number", validate });
}
const decoder = new TextDecoder();

const advertised = new Map(); // topic -> channel
const bySubscription = new Map(); // subscription id -> per-topic result
let subscribed = false;

let finished = false;
function finish(code) {
  if (finished) return;
  finished = true;
  const out = {
    channels: [...advertised.values()].map((c) => ({
      topic: c.topic,
      encoding: c.encoding,
      schemaName: c.schemaName,
      schemaEncoding: c.schemaEncoding,
    })),
    topics: Object.fromEntries(
      [...bySubscription.values()].map((r) => [
        r.topic,
        {
          count: r.count,
          invalid: r.invalid,
          firstError: r.firstError,
          firstNs: r.firstNs,
          lastNs: r.lastNs,
          messages: r.messages,
        },
      ]),
    ),
  };
  // Leave as a viewer that closes its tab does: with the closing handshake.
  client.close();
  process.stdout.write(JSON.stringify(out) + "\n", () => {
    ws.once("close", () => process.exit(code));
    setTimeout(() => process.exit(code), 2000);
  });
}

client.on("error", (e) => {
  console.error(`viewer: ${e?.message ?? e}`);
});
client.on("close", () => {
  if (!subscribed && !finished) {
    console.error("viewer: the server closed the connection before the topics were advertised");
    finish(1);
  }
});
client.on("advertise", (channels) => {
  for (const c of channels) advertised.set(c.topic, c);
  if (subscribed || !topics.every((t) => advertised.has(t))) return;
  for (const topic of topics) {
    const channel = advertised.get(topic);
    if (channel.encoding !== "json" || channel.schemaEncoding !== "jsonschema") {
      console.error(`viewer: ${topic} is ${channel.encoding} / ${channel.schemaEncoding}`);
      finish(1);
      return;
    }
    const id = client.subscribe(channel.id);
    bySubscription.set(id, {
      topic,
      validate: ajv.compile(JSON.parse(channel.schema)),
      count: 0,
      invalid: 0,
      firstError: null,
      firstNs: null,
      lastNs: null,
      messages: keep.has(topic) ? [] : undefined,
    });
  }
  subscribed = true;
  console.log("subscribed");
  if (mode === "stall") {
    // Stop reading: the kernel's buffers fill, then the server's backlog for this viewer.
    ws._socket.pause();
  }
  setTimeout(() => finish(0), seconds * 1000);
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const r = bySubscription.get(subscriptionId);
  if (!r) return;
  const text = decoder.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  let msg;
  try {
    msg = JSON.parse(text);
  } catch (e) {
    msg = undefined;
  }
  r.count += 1;
  if (msg === undefined || !r.validate(msg)) {
    r.invalid += 1;
    r.firstError ??= msg === undefined ? `not JSON: ${text}` : ajv.errorsText(r.validate.errors);
  }
  const ns = timestamp.toString();
  r.firstNs ??= ns;
  r.lastNs = ns;
  if (r.messages) r.messages.push({ t: ns, msg });
});

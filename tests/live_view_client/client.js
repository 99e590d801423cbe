// A real client of the Foxglove WebSocket protocol for the live view's tests.
//
//   node client.js [--count] ws://127.0.0.1:PORT /plant/state [/other/topic ...]
//
// Connects with @foxglove/ws-protocol, subscribes to the named topics once the server
// advertises them, decodes each message from its CDR bytes with the channel's ros2msg
// schema (@foxglove/rosmsg, @foxglove/rosmsg2-serialization), and prints one JSON object
// per line on stdout: {"event": "advertise", ...} per channel of a named topic,
// {"event": "message", "topic", "logTime", "message"} per message, {"event": "time", "ns"}
// per server time. --count (for the benchmark): decode every message but print only, at
// the end, {"event": "counts", "counts": {topic: messages}}. Exits 0 on SIGINT/SIGTERM, 1 if
// the connection fails or closes.
'use strict';

const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader } = require('@foxglove/rosmsg2-serialization');
const WebSocket = require('ws');

const args = process.argv.slice(2);
const countOnly = args[0] === '--count';
const [url, ...topics] = countOnly ? args.slice(1) : args;
if (!url || topics.length === 0) {
  process.stderr.write('usage: node client.js [--count] URL TOPIC [TOPIC ...]\n');
  process.exit(2);
}
const wanted = new Set(topics);
const readers = new Map();   // subscription id -> {topic, reader}
const counts = {};
let stopping = false;

function print(record) {
  if (countOnly && record.event !== 'counts') return;
  process.stdout.write(JSON.stringify(record, (_key, value) => {
    if (typeof value === 'bigint') return value.toString();
    if (ArrayBuffer.isView(value)) return Array.from(value);
    return value;
  }) + '\n');
}

// foxglove-sdk servers speak the protocol as "foxglove.sdk.v1"; ws-protocol's own name is offered too.
const client = new FoxgloveClient({
  ws: new WebSocket(url, ['foxglove.sdk.v1', FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});

client.on('serverInfo', (info) => print({ event: 'serverInfo', name: info.name, capabilities: info.capabilities }));
client.on('advertise', (channels) => {
  for (const channel of channels) {
    if (!wanted.has(channel.topic)) continue;
    print({ event: 'advertise', topic: channel.topic, encoding: channel.encoding, schemaName: channel.schemaName,
            schemaEncoding: channel.schemaEncoding });
    if (channel.encoding !== 'cdr' || channel.schemaEncoding !== 'ros2msg') continue;
    const reader = new MessageReader(parse(channel.schema, { ros2: true }));
    readers.set(client.subscribe(channel.id), { topic: channel.topic, reader });
  }
});
client.on('message', ({ subscriptionId, timestamp, data }) => {
  const entry = readers.get(subscriptionId);
  if (entry === undefined) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const message = entry.reader.readMessage(bytes);
  counts[entry.topic] = (counts[entry.topic] || 0) + 1;
  print({ event: 'message', topic: entry.topic, logTime: timestamp, message });
});
client.on('time', ({ timestamp }) => print({ event: 'time', ns: timestamp }));
client.on('error', (error) => {
  process.stderr.write(`error: ${error && error.message ? error.message : error}\n`);
});
client.on('close', () => {
  if (!stopping) {
    process.stderr.write('error: the connection closed\n');
    process.exit(1);
  }
});

function stop() {
  stopping = true;
  print({ event: 'counts', counts });
  client.close();
  process.exit(0);
}
process.on('SIGINT', stop);
process.on('SIGTERM', stop);

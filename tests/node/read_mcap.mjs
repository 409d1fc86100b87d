// Reads an MCAP file with the TypeScript reader (@mcap/core: stream reader with CRC checks,
// then the indexed reader) and decodes every protobuf message with protobufjs from the
// file's own schema, as Foxglove does (toObject with defaults). Prints one JSON summary.
// Usage: node read_mcap.mjs FILE.mcap
import { readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers, protobufFromBinaryDescriptor } from "@mcap/support";

const path = process.argv[2];
const bytes = new Uint8Array(await readFile(path));
const decompressHandlers = await loadDecompressHandlers();

// 1. every record, in file order, CRCs validated (chunks, data section, summary)
const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true, includeChunks: false });
stream.append(bytes);
const streamCounts = {};
let rec;
let sawFooter = false;
while ((rec = stream.nextRecord())) {
  streamCounts[rec.type] = (streamCounts[rec.type] ?? 0) + 1;
  if (rec.type === "Footer") sawFooter = true;
}
if (!sawFooter || !stream.done()) throw new Error("stream reader did not reach the footer");

// 2. the indexed reader: summary, then every message in log-time order
const readable = {
  size: async () => BigInt(bytes.length),
  read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
};
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
const types = new Map();
const channels = {};
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  let type = null;
  if (ch.messageEncoding === "protobuf" && schema?.encoding === "protobuf") {
    type = protobufFromBinaryDescriptor(schema.data).lookupType(schema.name);
  }
  types.set(id, type);
  channels[id] = { topic: ch.topic, schema: schema?.name ?? "", encoding: ch.messageEncoding, count: 0,
                   fields: [], first: null, log_time_min: null, log_time_max: null, time_ordered: true };
}
const fieldSets = new Map();
let last = -1n;
for await (const msg of reader.readMessages({ validateCrcs: true })) {
  const c = channels[msg.channelId];
  if (msg.logTime < last) c.time_ordered = false;
  last = msg.logTime;
  c.count += 1;
  const t = msg.logTime.toString();
  if (c.log_time_min === null) c.log_time_min = t;
  c.log_time_max = t;
  const type = types.get(msg.channelId);
  if (type) {
    const obj = type.toObject(type.decode(msg.data), { defaults: true, longs: String, bytes: String });
    const keys = fieldSets.get(msg.channelId) ?? new Set();
    for (const k of Object.keys(obj)) keys.add(k);
    fieldSets.set(msg.channelId, keys);
    if (c.first === null) c.first = obj;
  }
}
for (const [id, keys] of fieldSets) channels[id].fields = [...keys].sort();
const chunks = reader.chunkIndexes.map((ci) => [ci.messageStartTime.toString(), ci.messageEndTime.toString()]);
const metadata = {};
for (const [name] of reader.metadataIndexes.map((m) => [m.name])) metadata[name] = true;
console.log(JSON.stringify({
  profile: reader.header.profile, library: reader.header.library, stream_records: streamCounts,
  channels: Object.values(channels), chunks, metadata: Object.keys(metadata),
  attachments: reader.attachmentIndexes.map((a) => a.name),
  message_count: reader.statistics ? reader.statistics.messageCount.toString() : null,
}));

// Independent reader check: open an MCAP with @mcap/core and decode every message with
// Foxglove's ROS 2 CDR decoder (@foxglove/rosmsg2-serialization), as Foxglove does.
// Re-encoding each message must give its exact size: no trailing bytes.
// Prints one JSON line: {"topics": {topic: count}, "bad": [...], "logs": [...]}, with
// "logs" the decoded foxglove_msgs/msg/Log messages (what Foxglove's Log panel shows).
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";
import { decompress } from "fzstd";
import { open } from "node:fs/promises";

const fh = await open(process.argv[2], "r");
const size = BigInt((await fh.stat()).size);
const readable = {
  size: async () => size,
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, n) => decompress(data, new Uint8Array(Number(n))) },
});
const codecs = new Map();
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(schema.data), { ros2: true });
  codecs.set(id, { topic: ch.topic, reader: new MessageReader(defs), writer: new MessageWriter(defs),
                   isLog: schema.name === "foxglove_msgs/msg/Log" });
}
const topics = {};
const bad = [];
const logs = [];
for await (const msg of reader.readMessages()) {
  const c = codecs.get(msg.channelId);
  const obj = c.reader.readMessage(msg.data);
  const n = c.writer.calculateByteSize(obj);
  if (n !== msg.data.length && bad.length < 10) bad.push(`${c.topic}: ${msg.data.length} bytes, decodes as ${n}`);
  topics[c.topic] = (topics[c.topic] ?? 0) + 1;
  if (c.isLog && logs.length < 100) {
    logs.push({ level: obj.level, message: obj.message, name: obj.name,
                sec: obj.timestamp.sec, nanosec: obj.timestamp.nanosec,
                log_time: msg.logTime.toString() });
  }
}
console.log(JSON.stringify({ topics, bad, logs }));

// An independent reader of a crm-cosim log: @mcap/core (the MCAP project's TypeScript
// library) through the file's summary and chunk indexes, every chunk's CRC checked.
// Prints, per topic, the message count, the first and last log time and a SHA-256 of
// every (log time, publish time, payload) in log-time order, plus the header and the
// channel and schema records, as JSON.
import { createHash } from "node:crypto";
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";

const handle = await open(process.argv[2]);
const size = BigInt((await handle.stat()).size);
const readable = {
  size: async () => size,
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await handle.read(buffer, 0, Number(length), Number(offset));
    return buffer;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: {
    zstd: (data, decompressedSize) => decompress(data, new Uint8Array(Number(decompressedSize))),
  },
});
const topics = {};
for (const channel of reader.channelsById.values()) {
  const schema = reader.schemasById.get(channel.schemaId);
  topics[channel.topic] = {
    count: 0, first: null, last: null, hash: createHash("sha256"),
    encoding: channel.messageEncoding, metadata: Object.fromEntries(channel.metadata),
    schema: schema.name, schemaEncoding: schema.encoding,
    schemaSha: createHash("sha256").update(schema.data).digest("hex"),
  };
}
for await (const message of reader.readMessages({ validateCrcs: true })) {
  const topic = topics[reader.channelsById.get(message.channelId).topic];
  topic.count += 1;
  topic.first ??= message.logTime.toString();
  topic.last = message.logTime.toString();
  topic.hash.update(`${message.logTime} ${message.publishTime} ${message.data.length}\n`);
  topic.hash.update(message.data);
}
for (const topic of Object.values(topics)) topic.hash = topic.hash.digest("hex");
console.log(JSON.stringify({ profile: reader.header.profile, topics,
                             messages: Number(reader.statistics.messageCount) }));
await handle.close();

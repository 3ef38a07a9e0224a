// Reads a log with the MCAP TypeScript library and decodes its Foxglove 3D messages with
// protobufjs from the schemas stored in the file, independently of the Python writer.
// Usage: node read.mjs LOG.mcap  -> JSON on stdout (see tests/pipeline/test_foxglove.py).
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { decompress } from "fzstd";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

const FLOAT32 = 7;
const UINT8 = 1;

function decodePoints(cloud) {
  const view = new DataView(cloud.data.buffer, cloud.data.byteOffset, cloud.data.byteLength);
  const fields = Object.fromEntries(cloud.fields.map((f) => [f.name, f]));
  const count = cloud.data.byteLength / cloud.point_stride;
  const xyz = [];
  const rgba = [];
  for (let i = 0; i < count; i++) {
    const at = i * cloud.point_stride;
    xyz.push(["x", "y", "z"].map((n) => {
      if (fields[n].type !== FLOAT32) throw new Error(`${n} is not float32`);
      return view.getFloat32(at + fields[n].offset, true);
    }));
    if (fields.red) {
      rgba.push(["red", "green", "blue", "alpha"].map((n) => {
        if (fields[n].type !== UINT8) throw new Error(`${n} is not uint8`);
        return view.getUint8(at + fields[n].offset);
      }));
    }
  }
  return { count, xyz, rgba };
}

const handle = await open(process.argv[2], "r");
const reader = await McapIndexedReader.Initialize({
  readable: new FileHandleReadable(handle),
  decompressHandlers: { zstd: (buffer, size) => decompress(buffer, new Uint8Array(Number(size))) },
});
const types = new Map();
for (const channel of reader.channelsById.values()) {
  const schema = reader.schemasById.get(channel.schemaId);
  if (channel.messageEncoding !== "protobuf" || schema.encoding !== "protobuf") continue;
  const root = protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(schema.data));
  types.set(channel.id, { name: schema.name, type: root.lookupType(schema.name) });
}
const out = { profile: reader.header.profile, point_clouds: {}, scene_updates: [] };
for await (const message of reader.readMessages()) {
  const decoder = types.get(message.channelId);
  if (!decoder) continue;
  const topic = reader.channelsById.get(message.channelId).topic;
  const decoded = decoder.type.toObject(decoder.type.decode(message.data), {
    longs: Number, defaults: true,
  });
  const logTime = Number(message.logTime);
  if (decoder.name === "foxglove.PointCloud") {
    const clouds = (out.point_clouds[topic] ??= []);
    const points = decodePoints(decoded);
    clouds.push({ log_time: logTime, frame_id: decoded.frame_id, point_stride: decoded.point_stride,
      fields: decoded.fields.map((f) => f.name), pose: decoded.pose, ...points });
  } else if (decoder.name === "foxglove.SceneUpdate") {
    for (const entity of decoded.entities) {
      out.scene_updates.push({ log_time: logTime, topic, frame_id: entity.frame_id, id: entity.id,
        cubes: entity.cubes, arrows: entity.arrows, texts: entity.texts.map((t) => t.text),
        metadata: Object.fromEntries(entity.metadata.map((kv) => [kv.key, kv.value])) });
    }
  }
}
await handle.close();
process.stdout.write(JSON.stringify(out));

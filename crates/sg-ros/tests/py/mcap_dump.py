"""Decodes an MCAP file with Python's `mcap` + `mcap-ros2-support` (independent of sg-ros),
re-encodes every message with mcap_ros2's own CDR encoder and compares the bytes, and prints
one JSON line per message with the decoded fields the Rust test checks."""
import json
import struct
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2._dynamic import serialize_dynamic


def plain(value):
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "__slots__"):
        return {k: plain(getattr(value, k)) for k in value.__slots__}
    return value


def main(path):
    encoders = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        print(json.dumps({"summary": {
            "messages": summary.statistics.message_count,
            "channels": {c.topic: [c.message_encoding, summary.schemas[c.schema_id].name,
                                   summary.schemas[c.schema_id].encoding]
                         for c in summary.channels.values()},
        }}))
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            key = schema.name
            if key not in encoders:
                encoders[key] = serialize_dynamic(schema.name, schema.data.decode())[schema.name]
            reencoded = encoders[key](decoded)
            fields = plain(decoded)
            if schema.name == "sensor_msgs/msg/PointCloud2":
                step = decoded.point_step
                data = bytes(decoded.data)
                fields["points"] = [list(struct.unpack_from("<fffI", data, i * step))
                                    for i in range(decoded.width * decoded.height)]
                del fields["data"]
            print(json.dumps({
                "topic": channel.topic,
                "type": schema.name,
                "log_time": message.log_time,
                "same_bytes": bytes(reencoded) == bytes(message.data),
                "fields": fields,
            }))


main(sys.argv[1])

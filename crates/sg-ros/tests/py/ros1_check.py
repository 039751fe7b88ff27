"""Reads records `u32 type-length, type, u32 data-length, data` (ROS 1 messages serialised by
sg-ros), deserialises each with genpy's generated classes of Debian's python3-*-msgs (the
reference ROS 1 implementation), re-serialises it and compares the bytes; prints one JSON line
per message with its fields."""
import io
import json
import struct
import sys

import genpy
from roslib.message import get_message_class


def plain(value):
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, genpy.TVal):
        return {"secs": value.secs, "nsecs": value.nsecs}
    if hasattr(value, "__slots__"):
        return {k: plain(getattr(value, k)) for k in value.__slots__}
    return value


data = open(sys.argv[1], "rb").read()
pos = 0
while pos < len(data):
    (n,) = struct.unpack_from("<I", data, pos)
    pos += 4
    type_name = data[pos:pos + n].decode()
    pos += n
    (m,) = struct.unpack_from("<I", data, pos)
    pos += 4
    payload = data[pos:pos + m]
    pos += m
    cls = get_message_class(type_name)
    msg = cls()
    msg.deserialize(payload)
    buf = io.BytesIO()
    msg.serialize(buf)
    print(json.dumps({"type": type_name, "md5": cls._md5sum,
                      "same_bytes": buf.getvalue() == payload,
                      "fields": plain(msg)}))

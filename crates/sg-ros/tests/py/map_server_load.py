"""Loads a map_server map (YAML + image) by the rules of ROS's map_server documentation
(wiki.ros.org/map_server, "YAML format" and "Value Interpretation"), independently of
sg-slam's code, and prints the nav_msgs/OccupancyGrid it would publish as one JSON object:
width, height, resolution, origin [x, y, yaw], data (row-major, row 0 the image's bottom row).

- origin: the 2-D pose of the lower-left pixel in the map, (x, y, yaw);
- each pixel's occupancy p = (255 - value) / 255 (negate 0) or value / 255 (negate 1);
- trinary mode: p > occupied_thresh is 100, p < free_thresh is 0, anything else -1.

Only binary PGM (P5, 8-bit) images are read.

usage: map_server_load.py MAP.yaml"""
import json
import os
import sys


def read_yaml(path):
    keys = {}
    for line in open(path):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        key, value = line.split(":", 1)
        keys[key.strip()] = value.strip()
    return keys


def read_pgm(path):
    data = open(path, "rb").read()
    fields, pos = [], 0
    while len(fields) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            while data[pos:pos + 1] not in (b"\n", b""):
                pos += 1
            continue
        start = pos
        while not data[pos:pos + 1].isspace():
            pos += 1
        fields.append(data[start:pos])
    if fields[0] != b"P5" or int(fields[3]) != 255:
        raise SystemExit("not an 8-bit binary PGM: %r" % fields)
    width, height = int(fields[1]), int(fields[2])
    pixels = data[pos + 1:pos + 1 + width * height]
    if len(pixels) != width * height:
        raise SystemExit("PGM truncated")
    return width, height, pixels


def main():
    yaml_path = sys.argv[1]
    keys = read_yaml(yaml_path)
    mode = keys.get("mode", "trinary")
    if mode != "trinary":
        raise SystemExit("only trinary mode is read, not %s" % mode)
    origin = [float(v) for v in keys["origin"].strip("[]").split(",")]
    negate = int(keys.get("negate", "0"))
    occupied, free = float(keys["occupied_thresh"]), float(keys["free_thresh"])
    image = keys["image"].strip("\"'")
    if not os.path.isabs(image):
        image = os.path.join(os.path.dirname(yaml_path), image)
    width, height, pixels = read_pgm(image)
    data = [0] * (width * height)
    for j in range(height):
        for i in range(width):
            value = pixels[j * width + i]
            p = value / 255.0 if negate else (255 - value) / 255.0
            cell = 100 if p > occupied else (0 if p < free else -1)
            # The image's top row is the map's highest y.
            data[(height - 1 - j) * width + i] = cell
    print(json.dumps({"width": width, "height": height, "resolution": float(keys["resolution"]),
                      "origin": origin, "data": data}))


main()

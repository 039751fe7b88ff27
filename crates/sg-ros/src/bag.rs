//! ROS 1 bag files (format 2.0), read without ROS: [`Bag`] indexes the connections and
//! messages of a bag in one pass over its record headers (message data stays on disk and is
//! read on demand), and [`RgbdBag`] pairs its colour and depth images as TUM's
//! `associate.py` pairs `rgb.txt` and `depth.txt`, so that `sg-slam run` can track a bag.
//!
//! The format: the line `#ROSBAG V2.0\n`, then records `u32 header_len, header, u32 data_len,
//! data`, a header being fields `u32 len, name=value`; the field `op` gives the record kind:
//! `0x03` bag header, `0x05` chunk (records inside, uncompressed or bz2/lz4), `0x07`
//! connection (topic, type, md5sum, definition in its data), `0x02` message data (connection
//! id and receive time), `0x04` index data and `0x06` chunk info (skipped: one pass over the
//! chunks finds every message, so a bag that was never closed, with no index, reads too).
//! Compressed chunks are reported as an error naming `rosbag decompress`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::convert::{camera_from_info, depth_from_image, rgb_from_image};
use crate::error::{Result, RosError};
use crate::msg::{CameraInfo, Decode, Image, Time};

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_MESSAGE: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;
/// Largest record header accepted (headers are a few hundred bytes).
const MAX_HEADER: u32 = 1 << 20;

/// A connection (one topic with one type) of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Connection {
    /// Connection id.
    pub id: u32,
    /// Topic name.
    pub topic: String,
    /// Message type, e.g. `sensor_msgs/Image`.
    pub message_type: String,
    /// MD5 sum of the type's definition.
    pub md5sum: String,
}

/// Where one message lies in the bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageRef {
    /// Connection id.
    pub connection: u32,
    /// Time the recorder received it.
    pub time: Time,
    /// Byte offset of the message data in the file.
    pub offset: u64,
    /// Data length.
    pub len: u32,
}

/// An indexed ROS 1 bag (see the [module docs](self)).
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    file: BufReader<File>,
    connections: BTreeMap<u32, Connection>,
    messages: Vec<MessageRef>,
}

fn fields(header: &[u8]) -> Result<BTreeMap<String, Vec<u8>>> {
    let mut out = BTreeMap::new();
    let mut pos = 0usize;
    while pos < header.len() {
        if header.len() - pos < 4 {
            return Err(RosError::Malformed(
                "record header field length cut off".into(),
            ));
        }
        let len = u32::from_le_bytes([
            header[pos],
            header[pos + 1],
            header[pos + 2],
            header[pos + 3],
        ]) as usize;
        pos += 4;
        if header.len() - pos < len {
            return Err(RosError::Malformed(format!(
                "record header field of {len} bytes overruns the header"
            )));
        }
        let field = &header[pos..pos + len];
        pos += len;
        let eq = field
            .iter()
            .position(|&b| b == b'=')
            .ok_or_else(|| RosError::Malformed("record header field without '='".into()))?;
        out.insert(
            String::from_utf8_lossy(&field[..eq]).into_owned(),
            field[eq + 1..].to_vec(),
        );
    }
    Ok(out)
}

fn field_u32(f: &BTreeMap<String, Vec<u8>>, name: &str) -> Result<u32> {
    match f.get(name) {
        Some(v) if v.len() == 4 => Ok(u32::from_le_bytes([v[0], v[1], v[2], v[3]])),
        _ => Err(RosError::Malformed(format!(
            "record without a 4-byte `{name}`"
        ))),
    }
}

fn field_str(f: &BTreeMap<String, Vec<u8>>, name: &str) -> Result<String> {
    f.get(name)
        .map(|v| String::from_utf8_lossy(v).into_owned())
        .ok_or_else(|| RosError::Malformed(format!("record without `{name}`")))
}

impl Bag {
    /// Opens and indexes a bag.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let io = |source| RosError::Io {
            path: path.clone(),
            source,
        };
        let file = File::open(&path).map_err(io)?;
        let size = file.metadata().map_err(io)?.len();
        let mut bag = Self {
            path: path.clone(),
            file: BufReader::with_capacity(1 << 16, file),
            connections: BTreeMap::new(),
            messages: Vec::new(),
        };
        let mut magic = [0u8; 13];
        bag.file
            .read_exact(&mut magic)
            .map_err(|_| bag.error(0, "shorter than the bag magic line"))?;
        if magic != MAGIC {
            return Err(bag.error(0, "not a ROS bag v2.0 (magic line `#ROSBAG V2.0` missing)"));
        }
        bag.scan(13, size, true)?;
        bag.messages.sort_by_key(|m| (m.time.as_nanos(), m.offset));
        Ok(bag)
    }

    fn error(&self, offset: u64, reason: &str) -> RosError {
        RosError::Bag {
            path: self.path.clone(),
            reason: format!("at byte {offset}: {reason}"),
        }
    }

    fn read_u32(&mut self, at: u64) -> Result<u32> {
        let mut b = [0u8; 4];
        self.file
            .read_exact(&mut b)
            .map_err(|_| self.error(at, "record cut off (truncated bag?)"))?;
        Ok(u32::from_le_bytes(b))
    }

    /// Reads records in `[start, end)`; `top` allows chunks.
    fn scan(&mut self, start: u64, end: u64, top: bool) -> Result<()> {
        let mut pos = start;
        self.file
            .seek(SeekFrom::Start(pos))
            .map_err(|_| self.error(pos, "cannot seek"))?;
        while pos < end {
            if top && end - pos < 4 {
                break;
            }
            let header_len = self.read_u32(pos)?;
            if header_len > MAX_HEADER || u64::from(header_len) + 8 > end - pos {
                return Err(self.error(pos, &format!("record header of {header_len} bytes")));
            }
            let mut header = vec![0u8; header_len as usize];
            self.file
                .read_exact(&mut header)
                .map_err(|_| self.error(pos, "record header cut off"))?;
            let data_len = self.read_u32(pos)?;
            let data_start = pos + 8 + u64::from(header_len);
            if u64::from(data_len) > end - data_start {
                return Err(self.error(
                    pos,
                    &format!("record data of {data_len} bytes overruns the file (truncated bag?)"),
                ));
            }
            let f = fields(&header).map_err(|e| self.error(pos, &e.to_string()))?;
            let op = f.get("op").and_then(|v| v.first().copied());
            let next = data_start + u64::from(data_len);
            match op {
                Some(OP_CHUNK) if top => {
                    let compression = field_str(&f, "compression").unwrap_or_default();
                    if compression != "none" {
                        return Err(self.error(
                            pos,
                            &format!(
                                "chunk compressed with {compression:?}; run `rosbag decompress` \
                                 on the bag first"
                            ),
                        ));
                    }
                    self.scan(data_start, next, false)?;
                }
                Some(OP_CONNECTION) => {
                    let id = field_u32(&f, "conn").map_err(|e| self.error(pos, &e.to_string()))?;
                    let mut data = vec![0u8; data_len as usize];
                    self.file
                        .read_exact(&mut data)
                        .map_err(|_| self.error(pos, "connection cut off"))?;
                    let c = fields(&data).map_err(|e| self.error(pos, &e.to_string()))?;
                    let topic = field_str(&f, "topic")
                        .or_else(|_| field_str(&c, "topic"))
                        .map_err(|e| self.error(pos, &e.to_string()))?;
                    let connection = Connection {
                        id,
                        topic,
                        message_type: field_str(&c, "type").unwrap_or_default(),
                        md5sum: field_str(&c, "md5sum").unwrap_or_default(),
                    };
                    self.connections.insert(id, connection);
                }
                Some(OP_MESSAGE) => {
                    let connection =
                        field_u32(&f, "conn").map_err(|e| self.error(pos, &e.to_string()))?;
                    let time = match f.get("time") {
                        Some(v) if v.len() == 8 => Time {
                            sec: i32::from_le_bytes([v[0], v[1], v[2], v[3]]),
                            nanosec: u32::from_le_bytes([v[4], v[5], v[6], v[7]]),
                        },
                        _ => return Err(self.error(pos, "message without an 8-byte `time`")),
                    };
                    self.messages.push(MessageRef {
                        connection,
                        time,
                        offset: data_start,
                        len: data_len,
                    });
                }
                Some(OP_BAG_HEADER) | Some(_) => {}
                None => return Err(self.error(pos, "record without `op`")),
            }
            pos = next;
            self.file
                .seek(SeekFrom::Start(pos))
                .map_err(|_| self.error(pos, "cannot seek"))?;
        }
        Ok(())
    }

    /// The bag's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Connections by id.
    pub fn connections(&self) -> &BTreeMap<u32, Connection> {
        &self.connections
    }

    /// Every message, by receive time.
    pub fn messages(&self) -> &[MessageRef] {
        &self.messages
    }

    /// Messages on `topic`, by receive time.
    pub fn messages_on(&self, topic: &str) -> Vec<MessageRef> {
        let ids: Vec<u32> = self
            .connections
            .values()
            .filter(|c| c.topic == topic)
            .map(|c| c.id)
            .collect();
        self.messages
            .iter()
            .filter(|m| ids.contains(&m.connection))
            .copied()
            .collect()
    }

    /// The type of `topic` (`None` when the bag has no such topic).
    pub fn topic_type(&self, topic: &str) -> Option<&str> {
        self.connections
            .values()
            .find(|c| c.topic == topic)
            .map(|c| c.message_type.as_str())
    }

    /// A message's bytes (ROS 1 wire format).
    pub fn read(&mut self, m: &MessageRef) -> Result<Vec<u8>> {
        let mut data = vec![0u8; m.len as usize];
        self.file
            .seek(SeekFrom::Start(m.offset))
            .and_then(|_| self.file.read_exact(&mut data))
            .map_err(|_| self.error(m.offset, "message data unreadable"))?;
        Ok(data)
    }

    /// The first `n` bytes of a message (at most its length).
    fn read_prefix(&mut self, m: &MessageRef, n: usize) -> Result<Vec<u8>> {
        let n = n.min(m.len as usize);
        let mut data = vec![0u8; n];
        self.file
            .seek(SeekFrom::Start(m.offset))
            .and_then(|_| self.file.read_exact(&mut data))
            .map_err(|_| self.error(m.offset, "message data unreadable"))?;
        Ok(data)
    }

    /// The header stamp of a message whose type starts with a `std_msgs/Header`.
    pub fn header_stamp(&mut self, m: &MessageRef) -> Result<Time> {
        let b = self.read_prefix(m, 12)?;
        if b.len() < 12 {
            return Err(self.error(m.offset, "message shorter than a std_msgs/Header"));
        }
        Ok(Time {
            sec: i32::from_le_bytes([b[4], b[5], b[6], b[7]]),
            nanosec: u32::from_le_bytes([b[8], b[9], b[10], b[11]]),
        })
    }
}

/// Topics of an RGB-D bag (the TUM bags' names by default).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbdTopics {
    /// Colour images (`sensor_msgs/Image`, rgb8 / bgr8).
    pub rgb: String,
    /// Depth images registered to the colour camera (`sensor_msgs/Image`, 32FC1 / 16UC1).
    pub depth: String,
    /// The colour camera's `sensor_msgs/CameraInfo`.
    pub camera_info: String,
}

impl Default for RgbdTopics {
    fn default() -> Self {
        Self {
            rgb: "/camera/rgb/image_color".into(),
            depth: "/camera/depth/image".into(),
            camera_info: "/camera/rgb/camera_info".into(),
        }
    }
}

/// One RGB-D frame of a bag.
#[derive(Debug, Clone)]
pub struct BagFrame {
    /// The colour image's header stamp, seconds.
    pub timestamp: f64,
    /// Colour.
    pub rgb: image::RgbImage,
    /// Raw depth in the requested units, row-major.
    pub depth: Vec<u16>,
    /// Depth pixels that were invalid (NaN, negative, beyond the u16 range) and became 0.
    pub invalid_depth: usize,
}

/// A bag's colour and depth images paired by header stamp (see the [module docs](self)).
#[derive(Debug)]
pub struct RgbdBag {
    bag: Bag,
    pairs: Vec<(MessageRef, MessageRef, f64)>,
    camera_info: Option<CameraInfo>,
    unmatched: (usize, usize),
}

impl RgbdBag {
    /// Opens `path` and pairs `topics.rgb` with `topics.depth` (header stamps closer than
    /// `max_difference` seconds, as `associate.py`; TUM uses 0.02).
    pub fn open(path: impl AsRef<Path>, topics: &RgbdTopics, max_difference: f64) -> Result<Self> {
        let mut bag = Bag::open(path)?;
        for topic in [&topics.rgb, &topics.depth] {
            match bag.topic_type(topic) {
                Some("sensor_msgs/Image") => {}
                Some(other) => {
                    return Err(bag.error(
                        0,
                        &format!("topic {topic} is {other}, not sensor_msgs/Image"),
                    ))
                }
                None => {
                    let known: Vec<String> = bag
                        .connections()
                        .values()
                        .map(|c| format!("{} ({})", c.topic, c.message_type))
                        .collect();
                    return Err(bag.error(
                        0,
                        &format!("no topic {topic}; the bag has: {}", known.join(", ")),
                    ));
                }
            }
        }
        let stamped = |bag: &mut Bag, topic: &str| -> Result<Vec<(MessageRef, f64)>> {
            bag.messages_on(topic)
                .into_iter()
                .map(|m| Ok((m, bag.header_stamp(&m)?.as_secs_f64())))
                .collect()
        };
        let rgb = stamped(&mut bag, &topics.rgb)?;
        let depth = stamped(&mut bag, &topics.depth)?;
        let rgb_t: Vec<f64> = rgb.iter().map(|r| r.1).collect();
        let depth_t: Vec<f64> = depth.iter().map(|d| d.1).collect();
        let matches = sg_dataset::sequence::associate_timestamps(&rgb_t, &depth_t, max_difference);
        let pairs: Vec<_> = matches
            .iter()
            .map(|&(i, j)| (rgb[i].0, depth[j].0, rgb[i].1))
            .collect();
        let unmatched = (rgb.len() - pairs.len(), depth.len() - pairs.len());
        let camera_info = match bag.messages_on(&topics.camera_info).first() {
            Some(m) => {
                let data = bag.read(m)?;
                Some(CameraInfo::from_ros1(&data).map_err(|e| {
                    bag.error(
                        m.offset,
                        &format!("camera info on {}: {e}", topics.camera_info),
                    )
                })?)
            }
            None => None,
        };
        Ok(Self {
            bag,
            pairs,
            camera_info,
            unmatched,
        })
    }

    /// Frames (associated pairs).
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// True without frames.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Colour and depth images left without a partner.
    pub fn unmatched(&self) -> (usize, usize) {
        self.unmatched
    }

    /// Timestamps of the frames (the colour images' stamps).
    pub fn timestamps(&self) -> Vec<f64> {
        self.pairs.iter().map(|p| p.2).collect()
    }

    /// The first camera info message, if the bag has one.
    pub fn camera_info(&self) -> Option<&CameraInfo> {
        self.camera_info.as_ref()
    }

    /// The camera of the camera info (an error naming the topic when there is none).
    pub fn camera(&self) -> Result<sg_geometry::PinholeCamera> {
        let info = self.camera_info.as_ref().ok_or_else(|| RosError::Bag {
            path: self.bag.path.clone(),
            reason: "no sensor_msgs/CameraInfo on the camera info topic; pass a settings file"
                .into(),
        })?;
        camera_from_info(info)
    }

    /// The underlying bag.
    pub fn bag(&self) -> &Bag {
        &self.bag
    }

    /// Decodes frame `index` with depth in `depth_map_factor` units per metre. A malformed
    /// image is an error naming the frame (the caller may skip it and go on).
    pub fn load_frame(&mut self, index: usize, depth_map_factor: f64) -> Result<BagFrame> {
        let Some(&(rgb_ref, depth_ref, timestamp)) = self.pairs.get(index) else {
            return Err(RosError::Config(format!(
                "frame {index} of a bag with {} frames",
                self.pairs.len()
            )));
        };
        let path = self.bag.path.clone();
        let context = |what: &str, e: RosError| RosError::Bag {
            path: path.clone(),
            reason: format!("frame {index} (t = {timestamp:.6}) {what}: {e}"),
        };
        let data = self.bag.read(&rgb_ref)?;
        let rgb = Image::from_ros1(&data)
            .and_then(|m| rgb_from_image(&m))
            .map_err(|e| context("colour", e))?;
        let data = self.bag.read(&depth_ref)?;
        let depth_msg = Image::from_ros1(&data).map_err(|e| context("depth", e))?;
        if (depth_msg.width, depth_msg.height) != rgb.dimensions() {
            return Err(context(
                "depth",
                RosError::Unsupported(format!(
                    "depth {}x{} is not the colour size {}x{} (not registered)",
                    depth_msg.width,
                    depth_msg.height,
                    rgb.width(),
                    rgb.height()
                )),
            ));
        }
        let (depth, invalid_depth) =
            depth_from_image(&depth_msg, depth_map_factor).map_err(|e| context("depth", e))?;
        Ok(BagFrame {
            timestamp,
            rgb,
            depth,
            invalid_depth,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(header: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
        let mut h = Vec::new();
        for (name, value) in header {
            let len = (name.len() + 1 + value.len()) as u32;
            h.extend_from_slice(&len.to_le_bytes());
            h.extend_from_slice(name.as_bytes());
            h.push(b'=');
            h.extend_from_slice(value);
        }
        let mut out = (h.len() as u32).to_le_bytes().to_vec();
        out.extend_from_slice(&h);
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(data);
        out
    }

    #[test]
    fn bad_bags_are_reported_with_their_offset() {
        let dir = sg_testdata::scratch_dir("sg-ros-bad-bags");
        let write = |name: &str, bytes: &[u8]| {
            let p = dir.join(name);
            std::fs::write(&p, bytes).expect("write");
            p
        };
        let err = Bag::open(write("magic.bag", b"#ROSBAG V1.2\n")).expect_err("magic");
        assert!(err.to_string().contains("v2.0"), "{err}");
        let conn = 0u32.to_le_bytes();
        let mut bytes = MAGIC.to_vec();
        bytes.extend(record(
            &[
                ("op", &[OP_CHUNK]),
                ("compression", b"bz2"),
                ("size", &conn),
            ],
            &[0; 8],
        ));
        let err = Bag::open(write("bz2.bag", &bytes)).expect_err("bz2");
        assert!(err.to_string().contains("rosbag decompress"), "{err}");
        let mut bytes = MAGIC.to_vec();
        let msg = record(
            &[("op", &[OP_MESSAGE]), ("conn", &conn), ("time", &[0; 8])],
            &[1, 2, 3, 4],
        );
        bytes.extend_from_slice(&msg[..msg.len() - 2]);
        let err = Bag::open(write("cut.bag", &bytes)).expect_err("cut");
        assert!(err.to_string().contains("at byte 13"), "{err}");
        // A well-formed unindexed bag with one message reads.
        let mut bytes = MAGIC.to_vec();
        let mut chunk = record(
            &[("op", &[OP_CONNECTION]), ("conn", &conn), ("topic", b"/x")],
            &record_fields(&[
                ("topic", b"/x"),
                ("type", b"std_msgs/UInt8"),
                ("md5sum", b"7c8164229e7d2c17eb95e9231617fdee"),
            ]),
        );
        chunk.extend(msg);
        bytes.extend(record(
            &[
                ("op", &[OP_CHUNK]),
                ("compression", b"none"),
                ("size", &(chunk.len() as u32).to_le_bytes()),
            ],
            &chunk,
        ));
        let bag = Bag::open(write("one.bag", &bytes)).expect("reads");
        assert_eq!(bag.messages_on("/x").len(), 1);
        assert_eq!(bag.topic_type("/x"), Some("std_msgs/UInt8"));
        std::fs::remove_dir_all(&dir).ok();
    }

    fn record_fields(fields: &[(&str, &[u8])]) -> Vec<u8> {
        let r = record(fields, &[]);
        // Strip the header length prefix and the empty data length.
        r[4..r.len() - 4].to_vec()
    }
}

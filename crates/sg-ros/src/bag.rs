//! ROS 1 bag files (format 2.0), read without ROS: [`Bag`] indexes the connections and
//! messages of a bag in one pass over its record headers, and [`RgbdBag`] pairs its colour and
//! depth images as TUM's `associate.py` pairs `rgb.txt` and `depth.txt`, so that `sg-slam run`
//! can track a bag.
//!
//! The format: the line `#ROSBAG V2.0\n`, then records `u32 header_len, header, u32 data_len,
//! data`, a header being fields `u32 len, name=value`; the field `op` gives the record kind:
//! `0x03` bag header, `0x05` chunk (records inside, stored as they are or compressed with bz2
//! or lz4: the header's `compression` is `none`, `bz2` or `lz4`, its `size` the records'
//! length), `0x07` connection (topic, type, md5sum, definition in its data), `0x02` message
//! data (connection id and receive time), `0x04` index data and `0x06` chunk info (skipped: one
//! pass over the chunks finds every message, so a bag that was never closed, with no index,
//! reads too).
//!
//! Message data stays on disk and is read on demand: from the file for an uncompressed chunk;
//! a compressed chunk (bz2: a bzip2 stream; lz4: an LZ4 frame, as `roslz4` writes it) is
//! decompressed when the bag is indexed and again when one of its messages is read, the last
//! few chunks read being kept decompressed. Any other compression is an error naming the chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Cursor, Read, Seek, SeekFrom};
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
/// Decompressed chunks kept for reads (the colour and depth images of one frame lie in the
/// same chunk or in neighbouring ones).
const CHUNK_CACHE: usize = 4;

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

/// How the records of a chunk are stored (the chunk header's `compression`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Compression {
    /// `none`: as they are.
    None,
    /// `bz2`: one bzip2 stream.
    Bz2,
    /// `lz4`: one LZ4 frame (`roslz4`).
    Lz4,
}

impl Compression {
    fn parse(name: &[u8]) -> Option<Self> {
        match name {
            b"none" => Some(Self::None),
            b"bz2" => Some(Self::Bz2),
            b"lz4" => Some(Self::Lz4),
            _ => None,
        }
    }

    /// The name a chunk header gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Bz2 => "bz2",
            Self::Lz4 => "lz4",
        }
    }

    /// `data` decompressed; an error unless it is exactly `size` bytes.
    fn decompress(self, data: &[u8], size: u32) -> std::result::Result<Vec<u8>, String> {
        // Read one byte past `size` at most, so that a chunk that inflates beyond its header's
        // size is caught without inflating all of it.
        let limit = u64::from(size) + 1;
        let mut out = Vec::with_capacity((size as usize).min(1 << 26));
        let read = match self {
            Self::None => {
                out.extend_from_slice(data);
                Ok(data.len())
            }
            Self::Bz2 => bzip2::read::BzDecoder::new(data)
                .take(limit)
                .read_to_end(&mut out),
            Self::Lz4 => lz4_flex::frame::FrameDecoder::new(data)
                .take(limit)
                .read_to_end(&mut out),
        };
        read.map_err(|e| format!("its {} data do not decompress: {e}", self.name()))?;
        if out.len() != size as usize {
            return Err(format!(
                "its {} data decompress to {}{} bytes, its header says {size}",
                self.name(),
                if out.len() > size as usize {
                    "more than "
                } else {
                    ""
                },
                out.len().min(size as usize),
            ));
        }
        Ok(out)
    }
}

/// A chunk record of a bag.
#[derive(Debug, Clone, Copy)]
struct Chunk {
    /// Byte offset of the record in the file.
    record: u64,
    /// Byte offset of its (compressed) data in the file.
    data: u64,
    /// Length of the data in the file.
    len: u32,
    /// Length of the records it holds (the header's `size`).
    size: u32,
    compression: Compression,
}

/// Where one message lies in the bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageRef {
    /// Connection id.
    pub connection: u32,
    /// Time the recorder received it.
    pub time: Time,
    /// Byte offset of the message data: in the file, or in the decompressed records of its
    /// chunk when `chunk` is set.
    pub offset: u64,
    /// Data length.
    pub len: u32,
    /// The compressed chunk that holds the message (an index into the bag's chunks, see
    /// [`Bag::chunk_compressions`]); `None` when the data lie in the file at `offset`.
    pub chunk: Option<u32>,
}

/// An indexed ROS 1 bag (see the [module docs](self)).
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    file: BufReader<File>,
    connections: BTreeMap<u32, Connection>,
    messages: Vec<MessageRef>,
    chunks: Vec<Chunk>,
    /// Decompressed chunks by index, the most recently read last.
    cache: Vec<(u32, Vec<u8>)>,
}

/// The connections, messages and chunks found by [`Indexer::scan`].
struct Indexer<'a> {
    path: &'a Path,
    connections: BTreeMap<u32, Connection>,
    messages: Vec<MessageRef>,
    chunks: Vec<Chunk>,
}

/// Where the records being scanned lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// In the file, at the top level.
    Top,
    /// In the file, inside an uncompressed chunk.
    InFileChunk,
    /// In the decompressed records of chunk `.0`.
    Decompressed(u32),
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

fn bag_error(path: &Path, reason: String) -> RosError {
    RosError::Bag {
        path: path.to_path_buf(),
        reason,
    }
}

/// Names chunk `index` (its compression and where its record starts) for an error message.
fn chunk_name(index: u32, chunk: &Chunk) -> String {
    format!(
        "chunk {index} ({}, record at byte {})",
        chunk.compression.name(),
        chunk.record
    )
}

impl Indexer<'_> {
    fn error(&self, place: Place, offset: u64, reason: &str) -> RosError {
        let reason = match place {
            Place::Top | Place::InFileChunk => format!("at byte {offset}: {reason}"),
            Place::Decompressed(k) => match self.chunks.get(k as usize) {
                Some(c) => format!(
                    "{}: at byte {offset} of its records: {reason}",
                    chunk_name(k, c)
                ),
                None => format!("chunk {k}: at byte {offset} of its records: {reason}"),
            },
        };
        bag_error(self.path, reason)
    }

    fn read_u32<R: Read>(&self, r: &mut R, place: Place, at: u64) -> Result<u32> {
        let mut b = [0u8; 4];
        r.read_exact(&mut b)
            .map_err(|_| self.error(place, at, "record cut off (truncated bag?)"))?;
        Ok(u32::from_le_bytes(b))
    }

    /// Reads the records of `r` in `[start, end)`; chunks are allowed at the top level only.
    fn scan<R: Read + Seek>(
        &mut self,
        r: &mut R,
        start: u64,
        end: u64,
        place: Place,
    ) -> Result<()> {
        let mut pos = start;
        r.seek(SeekFrom::Start(pos))
            .map_err(|_| self.error(place, pos, "cannot seek"))?;
        while pos < end {
            if place == Place::Top && end - pos < 4 {
                break;
            }
            let header_len = self.read_u32(r, place, pos)?;
            if header_len > MAX_HEADER || u64::from(header_len) + 8 > end - pos {
                return Err(self.error(
                    place,
                    pos,
                    &format!("record header of {header_len} bytes"),
                ));
            }
            let mut header = vec![0u8; header_len as usize];
            r.read_exact(&mut header)
                .map_err(|_| self.error(place, pos, "record header cut off"))?;
            let data_len = self.read_u32(r, place, pos)?;
            let data_start = pos + 8 + u64::from(header_len);
            if u64::from(data_len) > end - data_start {
                let whole = if place == Place::Top { "file" } else { "chunk" };
                return Err(self.error(
                    place,
                    pos,
                    &format!(
                        "record data of {data_len} bytes overruns the {whole} (truncated bag?)"
                    ),
                ));
            }
            let f = fields(&header).map_err(|e| self.error(place, pos, &e.to_string()))?;
            let op = f.get("op").and_then(|v| v.first().copied());
            let next = data_start + u64::from(data_len);
            match op {
                Some(OP_CHUNK) if place == Place::Top => {
                    self.chunk(r, &f, pos, data_start, data_len)?;
                }
                Some(OP_CONNECTION) => {
                    let id = field_u32(&f, "conn")
                        .map_err(|e| self.error(place, pos, &e.to_string()))?;
                    let mut data = vec![0u8; data_len as usize];
                    r.read_exact(&mut data)
                        .map_err(|_| self.error(place, pos, "connection cut off"))?;
                    let c = fields(&data).map_err(|e| self.error(place, pos, &e.to_string()))?;
                    let topic = field_str(&f, "topic")
                        .or_else(|_| field_str(&c, "topic"))
                        .map_err(|e| self.error(place, pos, &e.to_string()))?;
                    let connection = Connection {
                        id,
                        topic,
                        message_type: field_str(&c, "type").unwrap_or_default(),
                        md5sum: field_str(&c, "md5sum").unwrap_or_default(),
                    };
                    self.connections.insert(id, connection);
                }
                Some(OP_MESSAGE) => {
                    let connection = field_u32(&f, "conn")
                        .map_err(|e| self.error(place, pos, &e.to_string()))?;
                    let time = match f.get("time") {
                        Some(v) if v.len() == 8 => Time {
                            sec: i32::from_le_bytes([v[0], v[1], v[2], v[3]]),
                            nanosec: u32::from_le_bytes([v[4], v[5], v[6], v[7]]),
                        },
                        _ => {
                            return Err(self.error(place, pos, "message without an 8-byte `time`"))
                        }
                    };
                    self.messages.push(MessageRef {
                        connection,
                        time,
                        offset: data_start,
                        len: data_len,
                        chunk: match place {
                            Place::Decompressed(k) => Some(k),
                            Place::Top | Place::InFileChunk => None,
                        },
                    });
                }
                Some(OP_BAG_HEADER) | Some(_) => {}
                None => return Err(self.error(place, pos, "record without `op`")),
            }
            pos = next;
            r.seek(SeekFrom::Start(pos))
                .map_err(|_| self.error(place, pos, "cannot seek"))?;
        }
        Ok(())
    }

    /// Indexes the records of the chunk record at `pos` (its header fields `f`, its data of
    /// `data_len` bytes at `data_start` in `r`).
    fn chunk<R: Read + Seek>(
        &mut self,
        r: &mut R,
        f: &BTreeMap<String, Vec<u8>>,
        pos: u64,
        data_start: u64,
        data_len: u32,
    ) -> Result<()> {
        let index = u32::try_from(self.chunks.len())
            .map_err(|_| self.error(Place::Top, pos, "more than 2^32 chunks"))?;
        let name = f.get("compression").map(Vec::as_slice).unwrap_or_default();
        let compression = Compression::parse(name).ok_or_else(|| {
            self.error(
                Place::Top,
                pos,
                &format!(
                    "chunk {index} is compressed with {:?}; this reader reads none, bz2 and lz4 \
                     chunks (`rosbag decompress` rewrites the bag uncompressed)",
                    String::from_utf8_lossy(name)
                ),
            )
        })?;
        let size = match compression {
            Compression::None => data_len,
            _ => field_u32(f, "size").map_err(|e| {
                self.error(
                    Place::Top,
                    pos,
                    &format!("{} chunk {index}: {e}", compression.name()),
                )
            })?,
        };
        self.chunks.push(Chunk {
            record: pos,
            data: data_start,
            len: data_len,
            size,
            compression,
        });
        if compression == Compression::None {
            return self.scan(
                r,
                data_start,
                data_start + u64::from(data_len),
                Place::InFileChunk,
            );
        }
        let mut data = vec![0u8; data_len as usize];
        r.read_exact(&mut data)
            .map_err(|_| self.error(Place::Top, pos, "chunk data cut off"))?;
        let records = compression.decompress(&data, size).map_err(|e| {
            let chunk = &self.chunks[index as usize];
            bag_error(self.path, format!("{}: {e}", chunk_name(index, chunk)))
        })?;
        drop(data);
        self.scan(
            &mut Cursor::new(&records),
            0,
            records.len() as u64,
            Place::Decompressed(index),
        )
    }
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
        let mut file = BufReader::with_capacity(1 << 16, file);
        let mut magic = [0u8; 13];
        file.read_exact(&mut magic)
            .map_err(|_| bag_error(&path, "at byte 0: shorter than the bag magic line".into()))?;
        if magic != MAGIC {
            return Err(bag_error(
                &path,
                "at byte 0: not a ROS bag v2.0 (magic line `#ROSBAG V2.0` missing)".into(),
            ));
        }
        let mut indexer = Indexer {
            path: &path,
            connections: BTreeMap::new(),
            messages: Vec::new(),
            chunks: Vec::new(),
        };
        indexer.scan(&mut file, 13, size, Place::Top)?;
        let Indexer {
            connections,
            mut messages,
            chunks,
            ..
        } = indexer;
        messages.sort_by_key(|m| (m.time.as_nanos(), storage_order(&chunks, m)));
        Ok(Self {
            path,
            file,
            connections,
            messages,
            chunks,
            cache: Vec::new(),
        })
    }

    fn error(&self, offset: u64, reason: &str) -> RosError {
        bag_error(&self.path, format!("at byte {offset}: {reason}"))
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

    /// The compression of each chunk, in file order (empty for a bag without chunks).
    pub fn chunk_compressions(&self) -> Vec<Compression> {
        self.chunks.iter().map(|c| c.compression).collect()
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

    /// Where message `m` lies, for an error message: its topic and its chunk (or byte).
    pub fn describe(&self, m: &MessageRef) -> String {
        let topic = self
            .connections
            .get(&m.connection)
            .map_or("an unknown connection", |c| c.topic.as_str());
        match m
            .chunk
            .and_then(|k| self.chunks.get(k as usize).map(|c| (k, c)))
        {
            Some((k, chunk)) => format!("on {topic} in {}", chunk_name(k, chunk)),
            None => format!("on {topic} at byte {}", m.offset),
        }
    }

    /// A message's bytes (ROS 1 wire format).
    pub fn read(&mut self, m: &MessageRef) -> Result<Vec<u8>> {
        self.read_prefix(m, m.len as usize)
    }

    /// The decompressed records of chunk `k` (decompressed again unless cached).
    fn chunk_records(&mut self, k: u32) -> Result<&[u8]> {
        if let Some(i) = self.cache.iter().position(|c| c.0 == k) {
            let entry = self.cache.remove(i);
            self.cache.push(entry);
        } else {
            let Some(&chunk) = self.chunks.get(k as usize) else {
                return Err(bag_error(
                    &self.path,
                    format!("chunk {k} of a bag with {} chunks", self.chunks.len()),
                ));
            };
            let mut data = vec![0u8; chunk.len as usize];
            self.file
                .seek(SeekFrom::Start(chunk.data))
                .and_then(|_| self.file.read_exact(&mut data))
                .map_err(|_| self.error(chunk.record, "chunk data unreadable"))?;
            let records = chunk
                .compression
                .decompress(&data, chunk.size)
                .map_err(|e| bag_error(&self.path, format!("{}: {e}", chunk_name(k, &chunk))))?;
            if self.cache.len() >= CHUNK_CACHE {
                self.cache.remove(0);
            }
            self.cache.push((k, records));
        }
        match self.cache.last() {
            Some((_, records)) => Ok(records),
            None => Err(bag_error(&self.path, format!("chunk {k} not cached"))),
        }
    }

    /// The first `n` bytes of a message (at most its length).
    fn read_prefix(&mut self, m: &MessageRef, n: usize) -> Result<Vec<u8>> {
        let n = n.min(m.len as usize);
        match m.chunk {
            None => {
                let mut data = vec![0u8; n];
                self.file
                    .seek(SeekFrom::Start(m.offset))
                    .and_then(|_| self.file.read_exact(&mut data))
                    .map_err(|_| self.error(m.offset, "message data unreadable"))?;
                Ok(data)
            }
            Some(k) => {
                let data = usize::try_from(m.offset).ok().and_then(|start| {
                    Some(self.chunk_records(k).ok()?.get(start..start + n)?.to_vec())
                });
                data.ok_or_else(|| {
                    let name = self
                        .chunks
                        .get(k as usize)
                        .map_or_else(|| format!("chunk {k}"), |c| chunk_name(k, c));
                    bag_error(
                        &self.path,
                        format!(
                            "{name}: message data at byte {} of its records unreadable",
                            m.offset
                        ),
                    )
                })
            }
        }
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

    /// The header stamps of `refs` (as [`Bag::header_stamp`]), read in file order so that
    /// each compressed chunk is decompressed once.
    pub fn header_stamps(&mut self, refs: &[MessageRef]) -> Result<Vec<Time>> {
        let mut order: Vec<usize> = (0..refs.len()).collect();
        order.sort_by_key(|&i| storage_order(&self.chunks, &refs[i]));
        let mut out = vec![Time::default(); refs.len()];
        for i in order {
            out[i] = self.header_stamp(&refs[i])?;
        }
        Ok(out)
    }
}

/// A message's place in the file: its chunk's data offset (compressed chunks) or its own.
fn storage_order(chunks: &[Chunk], m: &MessageRef) -> (u64, u64) {
    match m.chunk.and_then(|k| chunks.get(k as usize)) {
        Some(c) => (c.data, m.offset),
        None => (m.offset, 0),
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
            let refs = bag.messages_on(topic);
            let stamps = bag.header_stamps(&refs)?;
            Ok(refs
                .into_iter()
                .zip(stamps)
                .map(|(m, t)| (m, t.as_secs_f64()))
                .collect())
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
        let (rgb_place, depth_place) = (
            format!("colour {}", self.bag.describe(&rgb_ref)),
            format!("depth {}", self.bag.describe(&depth_ref)),
        );
        let context = |what: &str, e: RosError| RosError::Bag {
            path: path.clone(),
            reason: format!("frame {index} (t = {timestamp:.6}) {what}: {e}"),
        };
        let data = self.bag.read(&rgb_ref)?;
        let rgb = Image::from_ros1(&data)
            .and_then(|m| rgb_from_image(&m))
            .map_err(|e| context(&rgb_place, e))?;
        let data = self.bag.read(&depth_ref)?;
        let depth_msg = Image::from_ros1(&data).map_err(|e| context(&depth_place, e))?;
        if (depth_msg.width, depth_msg.height) != rgb.dimensions() {
            return Err(context(
                &depth_place,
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
            depth_from_image(&depth_msg, depth_map_factor).map_err(|e| context(&depth_place, e))?;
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
        // A compression this reader does not know names the chunk and where it starts.
        let chunk_of = |compression: &[u8], size: u32, data: &[u8]| {
            let mut bytes = MAGIC.to_vec();
            bytes.extend(record(
                &[
                    ("op", &[OP_CHUNK]),
                    ("compression", compression),
                    ("size", &size.to_le_bytes()),
                ],
                data,
            ));
            bytes
        };
        let err = Bag::open(write("zstd.bag", &chunk_of(b"zstd", 8, &[0; 8]))).expect_err("zstd");
        let text = err.to_string();
        assert!(text.contains("zstd.bag"), "{text}");
        assert!(text.contains("at byte 13: chunk 0"), "{text}");
        assert!(text.contains("\"zstd\""), "{text}");
        assert!(text.contains("rosbag decompress"), "{text}");
        // Data that are not what the header says they are name the chunk.
        for (name, file) in [(&b"bz2"[..], "bz2.bag"), (&b"lz4"[..], "lz4.bag")] {
            let err = Bag::open(write(file, &chunk_of(name, 8, &[0; 8]))).expect_err("garbage");
            let text = err.to_string();
            let want = format!(
                "chunk 0 ({}, record at byte 13)",
                String::from_utf8_lossy(name)
            );
            assert!(text.contains(&want), "{text}");
            assert!(text.contains("do not decompress"), "{text}");
        }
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

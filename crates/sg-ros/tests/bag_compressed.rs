//! The bag reader against Debian's python3-rosbag (and python3-roslz4 for lz4; both installed
//! by scripts/install-system-deps.sh): bags that rosbag writes uncompressed, bz2- and
//! lz4-compressed read back to the messages rosbag itself reads from them, and to the same
//! RGB-D frames.

use std::path::{Path, PathBuf};
use std::process::Command;

use sg_ros::bag::{Bag, Compression, RgbdBag, RgbdTopics};

const WIDTH: u32 = 24;
const HEIGHT: u32 = 16;
const FRAMES: usize = 12;

/// One message as rosbag reads it: topic, type, md5sum, receive time, bytes.
#[derive(Debug, PartialEq, Eq)]
struct Read {
    topic: String,
    message_type: String,
    md5sum: String,
    time: (i32, u32),
    data: Vec<u8>,
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex"))
        .collect()
}

/// Writes `dir/NAME.bag` with rosbag; returns its path, rosbag's reading of it and the chunk
/// count and compressions rosbag recorded.
fn python_bag(dir: &Path, compression: &str) -> (PathBuf, Vec<Read>, (u64, Vec<String>)) {
    let path = dir.join(format!("{compression}.bag"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/write_compressed_bag.py");
    let out = Command::new("/usr/bin/python3")
        .arg(&script)
        .arg(&path)
        .arg(compression)
        .output()
        .expect("Debian's python3 runs");
    assert!(
        out.status.success(),
        "write_compressed_bag.py {compression} failed (python3-rosbag, python3-roslz4 \
         installed?): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    let summary = lines.pop().expect("summary line");
    let chunks = (
        summary["chunks"].as_u64().expect("chunks"),
        summary["compressions"]
            .as_array()
            .expect("compressions")
            .iter()
            .map(|c| c.as_str().expect("name").to_string())
            .collect(),
    );
    let reads = lines
        .iter()
        .map(|l| Read {
            topic: l["topic"].as_str().expect("topic").into(),
            message_type: l["type"].as_str().expect("type").into(),
            md5sum: l["md5sum"].as_str().expect("md5sum").into(),
            time: (
                l["sec"].as_i64().expect("sec") as i32,
                l["nsec"].as_u64().expect("nsec") as u32,
            ),
            data: hex(l["data"].as_str().expect("data")),
        })
        .collect();
    (path, reads, chunks)
}

fn rust_reads(bag: &mut Bag) -> Vec<Read> {
    bag.messages()
        .to_vec()
        .iter()
        .map(|m| {
            let c = bag.connections()[&m.connection].clone();
            Read {
                topic: c.topic,
                message_type: c.message_type,
                md5sum: c.md5sum,
                time: (m.time.sec, m.time.nanosec),
                data: bag.read(m).expect("message data"),
            }
        })
        .collect()
}

#[test]
fn bz2_and_lz4_bags_read_as_rosbag_reads_them() {
    let dir = sg_testdata::scratch_dir("sg-ros-bag-compressed");
    let mut frames_by_compression = Vec::new();
    for (name, compression) in [
        ("none", Compression::None),
        ("bz2", Compression::Bz2),
        ("lz4", Compression::Lz4),
    ] {
        let (path, python, (chunks, compressions)) = python_bag(&dir, name);
        // rosbag wrote what the test asks for: many chunks, all of them `name`.
        assert!(chunks > 3, "{name}: {chunks} chunks");
        assert_eq!(compressions, vec![name.to_string()]);
        assert_eq!(python.len(), 4 * FRAMES);

        let mut bag = Bag::open(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let ours = bag.chunk_compressions();
        assert_eq!(ours.len() as u64, chunks, "{name}");
        assert!(ours.iter().all(|&c| c == compression), "{name}: {ours:?}");
        let rust = rust_reads(&mut bag);
        assert_eq!(rust.len(), python.len(), "{name}");
        for (i, (r, p)) in rust.iter().zip(&python).enumerate() {
            assert_eq!(r, p, "{name}: message {i}");
        }
        // Reads in any order (each chunk decompressed again once it left the cache).
        let refs = bag.messages().to_vec();
        for (m, p) in refs.iter().zip(&python).rev() {
            assert_eq!(bag.read(m).expect("read"), p.data, "{name}: reverse read");
        }

        let mut rgbd = RgbdBag::open(&path, &RgbdTopics::default(), 0.02)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(rgbd.len(), FRAMES, "{name}");
        assert_eq!(rgbd.unmatched(), (0, 0), "{name}");
        let camera = rgbd.camera().expect("camera info");
        assert_eq!((camera.width, camera.height), (WIDTH, HEIGHT));
        assert_eq!((camera.fx, camera.cx, camera.cy), (20.0, 12.0, 8.0));
        let mut frames = Vec::new();
        for i in 0..FRAMES {
            let f = rgbd.load_frame(i, 5000.0).expect("frame");
            for (x, y, p) in f.rgb.enumerate_pixels() {
                let want = [
                    ((x as usize + i) % 256) as u8,
                    ((y * 3) % 256) as u8,
                    ((x as usize + y as usize + 7 * i) % 256) as u8,
                ];
                assert_eq!(p.0, want, "{name}: frame {i} pixel ({x}, {y})");
            }
            let nan = (0..HEIGHT * WIDTH)
                .filter(|k| ((k % WIDTH + k / WIDTH) as usize + i) % 11 == 0)
                .count();
            // NaN (no measurement) becomes 0 without counting as invalid.
            let zeros = f.depth.iter().filter(|&&d| d == 0).count();
            assert_eq!((zeros, f.invalid_depth), (nan, 0), "{name}: frame {i}");
            // 0.5 m + i at (0, 0) unless that pixel is NaN.
            if i % 11 != 0 {
                let want = ((0.5 + i as f64) * 5000.0).round() as u16;
                assert!(f.depth[0].abs_diff(want) <= 1, "{name}: {}", f.depth[0]);
            }
            frames.push((f.timestamp, f.rgb.into_raw(), f.depth));
        }
        frames_by_compression.push(frames);
    }
    assert_eq!(frames_by_compression[0], frames_by_compression[1]);
    assert_eq!(frames_by_compression[0], frames_by_compression[2]);
    std::fs::remove_dir_all(&dir).ok();
}

/// A compressed chunk whose data were damaged is an error naming the bag and the chunk.
#[test]
fn a_damaged_compressed_chunk_names_the_chunk() {
    let dir = sg_testdata::scratch_dir("sg-ros-bag-damaged");
    for name in ["bz2", "lz4"] {
        let (path, _, _) = python_bag(&dir, name);
        let mut bytes = std::fs::read(&path).expect("read");
        // The first chunk record follows the 4096-byte bag header record; damage the middle of
        // its compressed data.
        let at = 13 + 4096 + 400;
        for b in &mut bytes[at..at + 64] {
            *b ^= 0x5a;
        }
        let damaged = dir.join(format!("damaged-{name}.bag"));
        std::fs::write(&damaged, &bytes).expect("write");
        let err = Bag::open(&damaged).expect_err("damaged chunk");
        let text = err.to_string();
        assert!(text.contains(&format!("damaged-{name}.bag")), "{text}");
        assert!(
            text.contains(&format!("chunk 0 ({name}, record at byte ")),
            "{text}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A colour image in an encoding the reader does not know is an error naming the frame, the
/// topic and the compressed chunk that holds it.
#[test]
fn an_unknown_encoding_names_the_topic_and_the_chunk() {
    let dir = sg_testdata::scratch_dir("sg-ros-bag-encoding");
    let path = dir.join("yuv.bag");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/write_compressed_bag.py");
    let out = Command::new("/usr/bin/python3")
        .arg(&script)
        .arg(&path)
        .arg("bz2")
        .arg("yuv444")
        .output()
        .expect("Debian's python3 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut bag = RgbdBag::open(&path, &RgbdTopics::default(), 0.02).expect("pairs");
    assert!(!bag.is_empty());
    let err = bag.load_frame(0, 5000.0).expect_err("unknown encoding");
    let text = err.to_string();
    for part in [
        "yuv.bag",
        "frame 0",
        "/camera/rgb/image_color",
        "chunk ",
        "(bz2, record at byte ",
        "yuv444",
    ] {
        assert!(text.contains(part), "{part:?} in {text}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

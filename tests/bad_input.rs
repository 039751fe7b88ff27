//! `sg-slam run` (and `eval`) on bad input, one case per defect: small symlinked copies of
//! fr1_xyz with a bad settings value, a bad output folder, a truncated JPEG, saturated depth,
//! damaged detector weights or a file-size limit that makes some outputs fail. Each case
//! checks the exit status, that the message names what is wrong, and what was written.

use std::ffi::OsStr;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use sg_slam::system::OutputDir;

#[path = "common/fr1_copy.rs"]
mod fr1_copy;

use fr1_copy::{fr1_copy, fr1_settings, frame_count, list_entries, replace_entries, sg_slam};

/// Exit statuses of `sg-slam run` (see `src/cli/run.rs`).
const NOTHING_TRACKED: i32 = 4;
const OUTPUTS_INCOMPLETE: i32 = 5;

/// What a run printed.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    elapsed: Duration,
}

impl Run {
    fn from(output: Output, started: Instant) -> Self {
        Self {
            code: output.status.code(),
            stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
            elapsed: started.elapsed(),
        }
    }

    fn context(&self) -> String {
        format!(
            "status {:?}\nstdout:\n{}\nstderr:\n{}",
            self.code, self.stdout, self.stderr
        )
    }

    /// Exit 1 with `needles` in the message, before any frame was tracked, no panic.
    fn refused_before_tracking(&self, needles: &[&str], out: &Path) {
        assert_eq!(self.code, Some(1), "{}", self.context());
        for needle in needles {
            assert!(
                self.stderr.contains(needle),
                "`{needle}` not in the message\n{}",
                self.context()
            );
        }
        assert!(!self.stderr.contains("panicked"), "{}", self.context());
        assert!(
            !self.stdout.contains("frames tracked"),
            "{}",
            self.context()
        );
        assert!(
            !out.join("CameraTrajectory.txt").exists(),
            "refused runs write no trajectory"
        );
    }
}

/// `sg-slam run --no-progress --detector none --dataset SEQ --out OUT EXTRA...`.
fn run(sequence: &Path, out: &Path, extra: &[&OsStr]) -> Run {
    run_with(
        Command::new(env!("CARGO_BIN_EXE_sg-slam")),
        sequence,
        out,
        extra,
    )
}

fn run_with(mut command: Command, sequence: &Path, out: &Path, extra: &[&OsStr]) -> Run {
    let started = Instant::now();
    let output = command
        .args([
            "--log",
            "warn",
            "run",
            "--no-progress",
            "--detector",
            "none",
        ])
        .arg("--dataset")
        .arg(sequence)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("sg-slam starts");
    Run::from(output, started)
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
        .expect("summary parses")
}

fn partial_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.to_string_lossy().ends_with(".sg-slam-partial"))
                .collect()
        })
        .unwrap_or_default()
}

/// Settings values that parse (finite numbers) but cannot run: each exits 1 naming the key
/// and the file, before the first frame.
#[test]
fn settings_values_that_parse_are_refused_before_tracking() {
    let sequence = fr1_copy("bad-input-settings", 5);
    let dir = sequence.parent().expect("scratch").to_path_buf();
    let cases: [(&str, &[&str]); 8] = [
        (
            "Detection.timeoutMs: 1e300\n",
            &["Detection.timeoutMs", "3600000"],
        ),
        (
            "Detection.lookahead: 1e18\n",
            &["Detection.lookahead", "from 0 to 64"],
        ),
        (
            "Octree.resolution: 0\n",
            &["Octree.resolution", "from 0.005"],
        ),
        (
            "Mapping.voxelLeaf: 0\n",
            &["Mapping.voxelLeaf", "from 0.001"],
        ),
        ("Mapping.maxDepth: 0\n", &["Mapping.maxDepth", "above 0"]),
        (
            "Grid.minHeight: 5\nGrid.maxHeight: -5\n",
            &["Grid.minHeight", "Grid.maxHeight", "must be below"],
        ),
        ("Semantic.enabled: 2\n", &["Semantic.enabled", "0 or 1"]),
        (
            "Mapping.stride: abc\n",
            &["Mapping.stride", "finite number"],
        ),
    ];
    for (index, (lines, needles)) in cases.iter().enumerate() {
        let config = dir.join(format!("settings{index}.yaml"));
        std::fs::write(&config, fr1_settings(lines)).expect("settings");
        let out = dir.join(format!("out{index}"));
        let r = run(&sequence, &out, &["--config".as_ref(), config.as_os_str()]);
        let mut needles = needles.to_vec();
        let config_name = config.display().to_string();
        needles.push(&config_name);
        r.refused_before_tracking(&needles, &out);
        assert!(r.elapsed < Duration::from_secs(20), "{:?}", r.elapsed);
    }
    // Images of another size than the settings': refused at the first frame, naming the keys.
    let config = dir.join("small.yaml");
    std::fs::write(
        &config,
        fr1_settings("").replace("Camera.width: 640", "Camera.width: 320"),
    )
    .expect("settings");
    let out = dir.join("out-small");
    let r = run(&sequence, &out, &["--config".as_ref(), config.as_os_str()]);
    r.refused_before_tracking(&["Camera.width", "640x480", "320x480"], &out);
    // A flag out of range.
    let out = dir.join("out-flag");
    let r = run(
        &sequence,
        &out,
        &[
            "--detect-timeout-ms".as_ref(),
            "18446744073709551615".as_ref(),
        ],
    );
    r.refused_before_tracking(&["--detect-timeout-ms"], &out);
}

/// `--out` and `--save-map` that cannot be written are refused before the first frame.
#[test]
fn unwritable_outputs_are_refused_before_tracking() {
    let sequence = fr1_copy("bad-input-outputs", 5);
    let dir = sequence.parent().expect("scratch").to_path_buf();
    let file = dir.join("a-file");
    std::fs::write(&file, "x").expect("file");
    let folder = dir.join("a-folder");
    std::fs::create_dir_all(&folder).expect("folder");
    let out = dir.join("out");

    let r = run(&sequence, &file.join("out"), &[]);
    r.refused_before_tracking(&["cannot create the output folder", "a-file"], &file);
    let r = run(&sequence, &file, &[]);
    r.refused_before_tracking(&["is a file, not a folder"], &out);
    let r = run(
        &sequence,
        &out,
        &["--save-map".as_ref(), folder.as_os_str()],
    );
    r.refused_before_tracking(&["--save-map", "is a folder"], &out);
    let r = run(
        &sequence,
        &out,
        &["--save-map".as_ref(), file.join("m.map").as_os_str()],
    );
    r.refused_before_tracking(&["--save-map", "cannot create its folder"], &out);

    // Another run holds the folder: refused, and the holder's files are left alone.
    let held = dir.join("held");
    let holder = OutputDir::prepare(&held).expect("lock");
    std::fs::write(held.join("CameraTrajectory.txt"), "theirs").expect("write");
    let r = run(&sequence, &held, &[]);
    assert_eq!(r.code, Some(1), "{}", r.context());
    assert!(
        r.stderr.contains("in use by another sg-slam run")
            && r.stderr.contains(&std::process::id().to_string()),
        "{}",
        r.context()
    );
    assert_eq!(
        std::fs::read_to_string(held.join("CameraTrajectory.txt")).expect("read"),
        "theirs"
    );
    drop(holder);
}

/// Outputs larger than a file-size limit (as on a full disk) fail one by one: the others,
/// the trajectory first, are written, the map file's failure leaves no partial file, and the
/// run exits 5 listing what was and was not written.
#[test]
fn a_failing_map_save_keeps_the_other_outputs() {
    const FRAMES: usize = 60;
    const LIMIT_BYTES: u64 = 64 * 1024;
    let sequence = fr1_copy("bad-input-fsize", FRAMES);
    let dir = sequence.parent().expect("scratch").to_path_buf();
    let out = dir.join("out");
    let map = dir.join("nodir").join("base.map");
    let mut command = Command::new(env!("CARGO_BIN_EXE_sg-slam"));
    // SAFETY: only async-signal-safe libc calls between fork and exec.
    unsafe {
        command.pre_exec(|| {
            // Writes past the limit fail with EFBIG instead of killing the process.
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let limit = libc::rlimit {
                rlim_cur: LIMIT_BYTES,
                rlim_max: LIMIT_BYTES,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let r = run_with(
        command,
        &sequence,
        &out,
        &["--save-map".as_ref(), map.as_os_str()],
    );
    assert_eq!(r.code, Some(OUTPUTS_INCOMPLETE), "{}", r.context());
    assert!(
        r.stderr.contains("not every output was written")
            && r.stderr.contains("base.map")
            && r.stderr.contains("written: CameraTrajectory.txt"),
        "{}",
        r.context()
    );
    assert!(dir.join("nodir").is_dir(), "the map's folder is created");
    assert!(!map.exists());
    assert!(partial_files(&dir.join("nodir")).is_empty());
    assert!(partial_files(&out).is_empty());
    let s = summary(&out);
    let tracked = s["tracked"].as_u64().expect("tracked") as usize;
    let frames = frame_count(&sequence);
    assert!(
        frames + 10 >= FRAMES && tracked + 2 >= frames,
        "{tracked} of {frames}"
    );
    let trajectory = sg_dataset::read_tum_trajectory(out.join("CameraTrajectory.txt"))
        .expect("trajectory reads");
    assert_eq!(trajectory.len(), tracked);
    let failed: Vec<&str> = s["outputs"]["failed"]
        .as_array()
        .expect("failed list")
        .iter()
        .filter_map(|f| f["file"].as_str())
        .collect();
    assert!(failed.iter().any(|f| f.ends_with("base.map")), "{failed:?}");
    // Whatever failed is absent (not half-written), whatever is listed as written is there.
    for name in s["outputs"]["written"].as_array().expect("written") {
        let name = name.as_str().expect("name");
        assert!(out.join(name).is_file(), "{name}");
    }
    for name in &failed {
        assert!(!out.join(name).exists(), "{name}");
    }
    assert!(
        r.stdout.contains("NOT WRITTEN") || failed.iter().all(|f| f.ends_with("base.map")),
        "{}",
        r.context()
    );
}

/// A JPEG cut short is skipped, named in the log and in `summary.json`.
#[test]
fn a_truncated_jpeg_is_named_and_skipped() {
    const FRAMES: usize = 30;
    let sequence = fr1_copy("bad-input-truncated", FRAMES);
    let (_, original) = &list_entries(&sequence, "rgb.txt")[10];
    let bytes = std::fs::read(sequence.join(original)).expect("jpeg");
    std::fs::create_dir_all(sequence.join("cut")).expect("dir");
    std::fs::write(
        sequence.join("cut/frame10.jpg"),
        &bytes[..bytes.len() * 3 / 5],
    )
    .expect("write");
    replace_entries(&sequence, "rgb.txt", 10..11, "cut/frame10.jpg");
    let out = sequence.parent().expect("scratch").join("out");
    let r = run(&sequence, &out, &[]);
    assert_eq!(r.code, Some(0), "{}", r.context());
    assert!(
        r.stderr.contains("cut/frame10.jpg") && r.stderr.contains("truncated JPEG"),
        "{}",
        r.context()
    );
    let s = summary(&out);
    assert_eq!(s["unreadable_frames"].as_u64(), Some(1));
    let truncated = s["input_checks"]["truncated_images"]
        .as_array()
        .expect("list");
    assert_eq!(truncated.len(), 1);
    assert!(truncated[0]
        .as_str()
        .is_some_and(|p| p.ends_with("cut/frame10.jpg")));
    assert_eq!(
        s["frames"].as_u64(),
        Some(frame_count(&sequence) as u64 - 1)
    );
}

/// 20 frames of saturated depth (raw 65535, 13.1 m) are no measurement: the trajectory stays
/// accurate and the frames are counted. Saturated at the start, the map is not initialised
/// on them (they are not tracked); in the middle, they are tracked on the map's points.
#[test]
fn saturated_depth_is_no_measurement() {
    const FRAMES: usize = 60;
    for (case, saturated) in [("start", 0..20), ("middle", 20..40)] {
        let sequence = fr1_copy(&format!("bad-input-saturated-{case}"), FRAMES);
        std::fs::create_dir_all(sequence.join("bad")).expect("dir");
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(
            640,
            480,
            image::Luma([65535]),
        )
        .save(sequence.join("bad/saturated.png"))
        .expect("png");
        replace_entries(
            &sequence,
            "depth.txt",
            saturated.clone(),
            "bad/saturated.png",
        );
        let out = sequence.parent().expect("scratch").join("out");
        let r = run(&sequence, &out, &["--mode".as_ref(), "off".as_ref()]);
        assert_eq!(r.code, Some(0), "{case}: {}", r.context());
        assert!(r.stderr.contains("Tracking.maxDepth"), "{}", r.context());
        let s = summary(&out);
        assert_eq!(
            s["input_checks"]["frames_with_invalid_depth"].as_u64(),
            Some(20),
            "{case}"
        );
        assert_eq!(
            s["input_checks"]["invalid_depth_pixels"].as_u64(),
            Some(20 * 640 * 480)
        );
        let frames = frame_count(&sequence);
        let tracked = s["tracked"].as_u64().expect("tracked") as usize;
        let untracked = if saturated.start == 0 { 20 } else { 0 };
        assert!(
            tracked + untracked + 2 >= frames,
            "{case}: {tracked} of {frames}"
        );
        let ate = s["ate_rmse"].as_f64().expect("ATE");
        assert!(ate < 0.03, "{case}: ATE {ate} m");
    }
}

/// A run in which every frame is unreadable tracks nothing: exit 4, said so.
#[test]
fn a_run_that_tracks_nothing_exits_4() {
    let sequence = fr1_copy("bad-input-nothing", 3);
    image::GrayImage::new(640, 480)
        .save(sequence.join("eight-bit.png"))
        .expect("png");
    replace_entries(&sequence, "depth.txt", 0..5, "eight-bit.png");
    let out = sequence.parent().expect("scratch").join("out");
    let r = run(&sequence, &out, &[]);
    assert_eq!(r.code, Some(NOTHING_TRACKED), "{}", r.context());
    assert!(r.stderr.contains("no frame was tracked"), "{}", r.context());
    assert!(!r.stdout.contains("NaN"), "{}", r.context());
    assert_eq!(summary(&out)["tracked"].as_u64(), Some(0));
}

/// Messages that say what happened.
#[test]
fn messages_name_the_real_cause() {
    let sequence = fr1_copy("bad-input-messages", 3);
    let dir = sequence.parent().expect("scratch").to_path_buf();
    let out = dir.join("out");
    // A sequence folder that does not exist.
    let r = run(&dir.join("no_such_fr1_folder"), &out, &[]);
    r.refused_before_tracking(&["does not exist", "no_such_fr1_folder"], &out);
    assert!(
        !r.stderr.contains("cannot tell the camera"),
        "{}",
        r.context()
    );
    // A folder named in rgb.txt.
    std::fs::create_dir_all(sequence.join("a_folder")).expect("dir");
    let rgb = std::fs::read_to_string(sequence.join("rgb.txt")).expect("rgb.txt");
    replace_entries(&sequence, "rgb.txt", 1..2, "a_folder");
    let r = run(&sequence, &out, &[]);
    r.refused_before_tracking(&["a_folder", "is a folder, not an image file"], &out);
    std::fs::write(sequence.join("rgb.txt"), rgb).expect("restore");
    // A key given twice.
    let config = dir.join("twice.yaml");
    std::fs::write(
        &config,
        fr1_settings("Mapping.stride: 2\nMapping.stride: 3\n"),
    )
    .expect("settings");
    let r = run(&sequence, &out, &["--config".as_ref(), config.as_os_str()]);
    r.refused_before_tracking(&["Mapping.stride", "given twice", "line 18"], &out);

    // eval: a coordinate of 1e300, a delta longer than the trajectory, a bad plot name.
    let gt = fr1_copy::fr1_xyz().join("groundtruth.txt");
    let text = std::fs::read_to_string(&gt).expect("gt");
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .take(60)
        .collect();
    let estimate = dir.join("estimate.txt");
    std::fs::write(&estimate, lines.join("\n") + "\n").expect("estimate");
    let mut far: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let mut fields: Vec<String> = far[5].split(' ').map(str::to_string).collect();
    fields[1] = "1e300".into();
    far[5] = fields.join(" ");
    let far_estimate = dir.join("far.txt");
    std::fs::write(&far_estimate, far.join("\n") + "\n").expect("far");
    let eval = |extra: &[&OsStr]| {
        let mut args: Vec<&OsStr> = vec!["eval".as_ref(), gt.as_os_str()];
        args.extend_from_slice(extra);
        let started = Instant::now();
        Run::from(sg_slam(&args), started)
    };
    let r = eval(&[far_estimate.as_os_str()]);
    assert_eq!(r.code, Some(1), "{}", r.context());
    assert!(
        r.stderr.contains("1e300")
            && r.stderr.contains("overflow")
            && !r.stderr.contains("collinear"),
        "{}",
        r.context()
    );
    let r = eval(&[estimate.as_os_str(), "--delta".as_ref(), "100000".as_ref()]);
    assert_eq!(r.code, Some(1), "{}", r.context());
    assert!(
        r.stderr.contains("no RPE pair")
            && r.stderr.contains("60")
            && !r.stderr.contains("0 given"),
        "{}",
        r.context()
    );
    let r = eval(&[
        estimate.as_os_str(),
        "--plot".as_ref(),
        dir.join("x.bmp").as_os_str(),
    ]);
    assert_eq!(r.code, Some(1), "{}", r.context());
    assert!(r.stderr.contains(".svg or .png"), "{}", r.context());
    assert!(
        r.stdout.is_empty(),
        "refused before the statistics: {}",
        r.context()
    );
}

/// Weights full of NaN load (the file has the right size) but are warned about and counted.
#[test]
fn nan_detector_weights_are_warned() {
    let model = sg_testdata::require("models/mobilenetv2-yolov3-nano-voc");
    let sequence = fr1_copy("bad-input-nan-weights", 3);
    let dir = sequence.parent().expect("scratch").join("nan-model");
    std::fs::create_dir_all(&dir).expect("dir");
    for name in ["model.cfg", "classes.txt"] {
        std::fs::copy(model.join(name), dir.join(name)).expect("copy");
    }
    let weights = std::fs::read(model.join("model.weights")).expect("weights");
    // The darknet header (major, minor, revision, seen) kept; every float after it NaN.
    let header = 20;
    let mut nan = weights[..header].to_vec();
    for _ in 0..(weights.len() - header) / 4 {
        nan.extend_from_slice(&f32::NAN.to_le_bytes());
    }
    std::fs::write(dir.join("model.weights"), nan).expect("write");
    let out = sequence.parent().expect("scratch").join("out");
    let started = Instant::now();
    let output = Command::new(env!("CARGO_BIN_EXE_sg-slam"))
        .args([
            "--log",
            "warn",
            "run",
            "--no-progress",
            "--detector",
            "model",
        ])
        .arg("--model")
        .arg(&dir)
        .arg("--dataset")
        .arg(&sequence)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("sg-slam starts");
    let r = Run::from(output, started);
    assert_eq!(r.code, Some(0), "{}", r.context());
    assert!(r.stderr.contains("NaN"), "{}", r.context());
    let warnings = summary(&out)["input_checks"]["detector_warnings"].clone();
    assert_eq!(warnings.as_array().map(Vec::len), Some(1), "{warnings}");
}

//! Early stop: a run stopped before the end of its sequence (the stop flag of
//! [`system::RunOptions`], and a real SIGINT or SIGTERM to `sg-slam run`) still writes every
//! output, the outputs describe exactly the frames that were tracked, and the exit status is
//! the one of a cut-short run (3).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use sg_detect::AnnotationDetector;
use sg_sim::Preset;
use sg_slam::system::{self, OUTPUT_FILES};

const FRAMES: usize = 60;

#[path = "common/sim_sequence.rs"]
mod sim_sequence;

/// One short walking_xyz sequence shared by the tests of this file.
fn sequence() -> &'static Path {
    sim_sequence::sim_sequence("system-stop", Preset::WalkingXyz, FRAMES, 5)
}

/// Every output exists, is non-empty and is read back by its reader; the trajectory and
/// frames.csv hold exactly the `frames` frames of the summary.
fn check_outputs(run_dir: &Path, frames: usize) {
    for name in OUTPUT_FILES {
        let path = run_dir.join(name);
        assert!(
            path.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "{} missing or empty",
            path.display()
        );
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary.json"),
    )
    .expect("summary.json parses");
    assert_eq!(summary["stopped_early"], serde_json::Value::Bool(true));
    assert_eq!(summary["frames"].as_u64(), Some(frames as u64));
    let csv = std::fs::read_to_string(run_dir.join("frames.csv")).expect("frames.csv");
    assert_eq!(
        csv.lines().count(),
        frames + 1,
        "header + one line per frame"
    );
    let tracked = summary["tracked"].as_u64().expect("tracked") as usize;
    let trajectory = sg_dataset::read_tum_trajectory(run_dir.join("CameraTrajectory.txt"))
        .expect("trajectory reads");
    assert_eq!(trajectory.len(), tracked);
    assert!(tracked + 2 >= frames, "{tracked} of {frames} tracked");
    sg_pointcloud::read_ply(run_dir.join("cloud.ply")).expect("ply reads");
    sg_octree::OcTree::read_bt(run_dir.join("octomap.bt")).expect(".bt reads");
    sg_semantic::ObjectDatabase::load(
        &run_dir.join("objects.json"),
        sg_semantic::DatabaseConfig::default(),
    )
    .expect("objects.json reads");
}

#[test]
fn stop_flag_stops_reading_and_writes_every_output() {
    let sequence = sequence();
    let run_dir = sg_testdata::scratch_dir("system-stop-flag").join("run");
    let stop = Arc::new(AtomicBool::new(false));
    const STOP_AFTER: usize = 12;
    let flag = Arc::clone(&stop);
    let progress = move |done: usize, total: usize| {
        assert_eq!(total, FRAMES);
        if done == STOP_AFTER {
            flag.store(true, Ordering::SeqCst);
        }
    };
    let detector = AnnotationDetector::open(&sequence.join("annotations.json")).expect("ann");
    let summary = system::run_sequence(
        sequence,
        &run_dir,
        system::RunOptions {
            detector: Some(Box::new(detector)),
            stop: Some(stop),
            progress: Some(&progress),
            ..system::RunOptions::default()
        },
    )
    .expect("run");
    assert!(summary.stopped_early);
    assert_eq!(summary.frames, STOP_AFTER);
    check_outputs(&run_dir, STOP_AFTER);
}

#[test]
fn sigint_to_sg_slam_run_writes_every_output() {
    signal_to_sg_slam_run_writes_every_output("INT");
}

#[test]
fn sigterm_to_sg_slam_run_writes_every_output() {
    signal_to_sg_slam_run_writes_every_output("TERM");
}

/// Starts `sg-slam run` on `sequence` into `run_dir` with its log on a pipe; returns the child
/// and the log's lines.
fn spawn_run(
    sequence: &std::path::Path,
    run_dir: &std::path::Path,
    mode: &str,
    detector: &str,
) -> (
    std::process::Child,
    std::io::Lines<BufReader<std::process::ChildStderr>>,
) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sg-slam"))
        .args(["--log", "sg_slam=debug,warn", "run", "--no-progress"])
        .args(["--mode", mode, "--detector", detector])
        .arg("--dataset")
        .arg(sequence)
        .arg("--out")
        .arg(run_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sg-slam starts");
    let stderr = child.stderr.take().expect("stderr");
    (child, BufReader::new(stderr).lines())
}

/// Sends `signal` (a `kill -SIGNAL` name) to `sg-slam run` after 5 frames.
fn signal_to_sg_slam_run_writes_every_output(signal: &str) {
    let sequence = sequence();
    let run_dir = sg_testdata::scratch_dir(&format!("system-stop-sig{signal}")).join("run");
    let (child, mut lines) = spawn_run(sequence, &run_dir, "sg", "annotations");
    // Wait until the run has tracked a few frames, then send the signal (SIGINT as a
    // terminal's Ctrl-C does, SIGTERM as `kill`, systemd or a batch scheduler does).
    let mut seen = Vec::new();
    loop {
        let line = lines
            .next()
            .expect("sg-slam ended before tracking 5 frames")
            .expect("stderr line");
        let tracked_five = line.contains("tracked") && line.contains("done=5 ");
        seen.push(line);
        if tracked_five {
            break;
        }
    }
    let status = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    // Drain stderr so the child never blocks on a full pipe.
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let output = child.wait_with_output().expect("sg-slam ends");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(
        output.status.code(),
        Some(3),
        "SIG{signal}: status {:?}\nstdout:\n{stdout}\nstderr:\n{}\n{}",
        output.status,
        seen.join("\n"),
        rest.join("\n")
    );
    assert!(stdout.contains("stopped early"), "{stdout}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary.json"),
    )
    .expect("parses");
    let frames = summary["frames"].as_u64().expect("frames") as usize;
    assert!((5..FRAMES).contains(&frames), "{frames} frames");
    check_outputs(&run_dir, frames);
}

/// Two SIGINTs in a row: the second exits at once (130) and says what had been written.
/// When the run finished writing before the second signal arrived (exit 3, a loaded machine),
/// the attempt is repeated.
#[test]
fn a_second_signal_exits_at_once_saying_what_was_written() {
    for attempt in 0..3 {
        if second_signal_attempt(attempt) {
            return;
        }
    }
    panic!("the run always finished before the second signal");
}

/// One attempt of [`a_second_signal_exits_at_once_saying_what_was_written`]: false when the
/// run ended normally before the second signal.
fn second_signal_attempt(attempt: usize) -> bool {
    let sequence = sequence();
    let run_dir = sg_testdata::scratch_dir(&format!("system-stop-twice-{attempt}")).join("run");
    let (child, mut lines) = spawn_run(sequence, &run_dir, "g", "none");
    let kill = || {
        let status = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(status.success());
    };
    let mut sent = 0;
    let mut rest = Vec::new();
    for line in lines.by_ref() {
        let line = line.expect("stderr line");
        if sent == 0 && line.contains("tracked") && line.contains("done=5 ") {
            kill();
            sent = 1;
        } else if sent == 1 && line.starts_with("signal received") {
            // The first signal is handled: the second one now.
            kill();
            sent = 2;
        }
        rest.push(line);
    }
    let output = child.wait_with_output().expect("sg-slam ends");
    let rest = rest.join("\n");
    if output.status.code() == Some(3) && !rest.contains("second signal") {
        return false;
    }
    assert_eq!(output.status.code(), Some(130), "{rest}");
    let said = rest
        .lines()
        .find(|l| l.starts_with("second signal: exiting now"))
        .unwrap_or_else(|| panic!("no second-signal message in\n{rest}"));
    // What it says was written is there; when it says nothing was, no output is.
    if said.contains("no output was written") {
        for name in OUTPUT_FILES {
            assert!(!run_dir.join(name).exists(), "{name} exists: {said}");
        }
    } else {
        let list = said
            .split(": ")
            .nth(2)
            .and_then(|l| l.split("; the rest").next())
            .unwrap_or_else(|| panic!("no list in {said}"));
        for name in list.split(", ") {
            assert!(run_dir.join(name).is_file(), "{name}: {said}");
        }
    }
    true
}

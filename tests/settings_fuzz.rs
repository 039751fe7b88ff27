//! Every documented settings key (the camera keys, `ORBextractor.*` and sg-slam's own, see
//! `src/system/settings.rs`) set to a huge, zero, negative, NaN, infinite and non-numeric
//! value in turn: reading the settings never panics, a value outside the key's documented
//! range is refused with a message naming the key, and a value inside it is accepted. Through
//! `sg-slam run` (a 3-frame copy of fr1_xyz, `--frames 2`): every accepted value runs without
//! a panic, and one refused value per key (a different mutation for each key, so that every
//! kind of bad value is run) exits 1 before tracking, naming the key.
//!
//! The table [`VALID`] is written from the documentation of each key (its meaning and range),
//! independently of the checks in `src/system/validate.rs`.

use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

use sg_slam::system::{SystemSettings, CAMERA_KEYS, SG_SLAM_KEYS};

#[path = "common/fr1_copy.rs"]
mod fr1_copy;

/// The values each key is set to.
const MUTATIONS: [&str; 6] = ["1e300", "0", "-1", "nan", "inf", "abc"];

/// Every mutation, for keys whose value is any text (paths).
const ANY: &[&str] = &MUTATIONS;

/// Distortion coefficients: any moderate value is accepted when read; whether the combination
/// can be undistorted is checked when the tracker is created, and a refusal names the keys.
const DEPENDS: &[&str] = &["-1"];

/// Which of [`MUTATIONS`] are valid values of each documented key (for the distortion keys,
/// [`DEPENDS`] lists those that depend on the other coefficients).
const VALID: &[(&str, &[&str])] = &[
    ("Camera.fx", &[]),
    ("Camera.fy", &[]),
    // The principal point may sit on the image's corner; distortion coefficients are any
    // moderate number.
    ("Camera.cx", &["0"]),
    ("Camera.cy", &["0"]),
    ("Camera.k1", &["0", "-1"]),
    ("Camera.k2", &["0", "-1"]),
    ("Camera.p1", &["0", "-1"]),
    ("Camera.p2", &["0", "-1"]),
    ("Camera.k3", &["0", "-1"]),
    ("Camera.width", &[]),
    ("Camera.height", &[]),
    ("Camera.fps", &[]),
    ("Camera.bf", &[]),
    // 0: BGR images.
    ("Camera.RGB", &["0"]),
    ("ThDepth", &[]),
    ("DepthMapFactor", &[]),
    ("ORBextractor.nFeatures", &[]),
    ("ORBextractor.nLevels", &[]),
    ("ORBextractor.scaleFactor", &[]),
    ("ORBextractor.iniThFAST", &[]),
    ("ORBextractor.minThFAST", &[]),
    ("Rejection.mode", &[]),
    ("Rejection.epsStd", &[]),
    ("Rejection.lkWindow", &[]),
    // 0: a single pyramid level.
    ("Rejection.lkMaxLevel", &["0"]),
    ("Rejection.maxPatchMad", &[]),
    ("Rejection.fallbackRatio", &["0"]),
    ("Rejection.overlapFlow", &["0"]),
    ("Rejection.holdFrames", &["0", "300"]),
    ("Detection.detector", &[]),
    // A model name or folder: any text (unused with --detector none).
    ("Detection.model", ANY),
    ("Detection.scoreThreshold", &["0"]),
    ("Detection.threads", &[]),
    // 0: never wait for boxes.
    ("Detection.timeoutMs", &["0"]),
    ("Detection.lookahead", &["0"]),
    ("Mapping.stride", &[]),
    ("Mapping.minDepth", &["0"]),
    ("Mapping.maxDepth", &[]),
    ("Mapping.voxelLeaf", &[]),
    ("Mapping.sorMeanK", &[]),
    ("Mapping.sorStdMul", &[]),
    ("Mapping.queue", &[]),
    ("Mapping.synchronous", &["0"]),
    // 0: ORB-SLAM2's keyframe rule.
    ("Tracking.weakInliers", &["0"]),
    ("Tracking.maxDepth", &[]),
    ("Octree.resolution", &[]),
    // <= 0: no range limit.
    ("Octree.maxRange", &["0", "-1"]),
    // Below the default Grid.maxHeight (1.8).
    ("Grid.minHeight", &["0", "-1"]),
    // Not above the default Grid.minHeight (0.1).
    ("Grid.maxHeight", &[]),
    ("Semantic.enabled", &["0"]),
    ("LoopClosing.enabled", &["0"]),
    // A folder name: any text.
    ("Output.debugImages", ANY),
    ("Output.debugEvery", &[]),
];

const ORB_KEYS: [&str; 5] = [
    "ORBextractor.nFeatures",
    "ORBextractor.nLevels",
    "ORBextractor.scaleFactor",
    "ORBextractor.iniThFAST",
    "ORBextractor.minThFAST",
];

/// The fr1 settings file with `key: value` (replacing the key's line when it has one).
fn settings_with(key: &str, value: &str) -> String {
    let base = fr1_copy::fr1_settings("");
    let prefix = format!("{key}:");
    let mut replaced = false;
    let mut lines: Vec<String> = base
        .lines()
        .map(|line| {
            if line.starts_with(&prefix) {
                replaced = true;
                format!("{key}: {value}")
            } else {
                line.to_string()
            }
        })
        .collect();
    if !replaced {
        lines.push(format!("{key}: {value}"));
    }
    lines.join("\n") + "\n"
}

fn run(sequence: &Path, out: &Path, config: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sg-slam"))
        .env("RUST_BACKTRACE", "0")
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
        .args([
            "--config".as_ref(),
            config.as_os_str(),
            OsStr::new("--frames"),
            "2".as_ref(),
        ])
        .output()
        .expect("sg-slam starts")
}

#[test]
fn the_table_covers_every_documented_key() {
    for key in CAMERA_KEYS.iter().chain(&ORB_KEYS).chain(&SG_SLAM_KEYS) {
        assert!(
            VALID.iter().any(|(k, _)| k == key),
            "{key} has no row in VALID"
        );
    }
}

/// Settings read in this process: no panic, refused naming the key exactly when invalid.
#[test]
fn every_key_with_every_value_is_read_or_refused_naming_the_key() {
    let dir = sg_testdata::scratch_dir("settings-fuzz-read");
    let mut failures = Vec::new();
    for (index, (key, valid)) in VALID.iter().enumerate() {
        for (m, value) in MUTATIONS.iter().enumerate() {
            let config = dir.join(format!("s{index}-{m}.yaml"));
            std::fs::write(&config, settings_with(key, value)).expect("settings");
            let read = std::panic::catch_unwind(|| SystemSettings::from_file(&config));
            let wrong = match read {
                Err(_) => Some("panicked".to_string()),
                Ok(Ok(_)) if valid.contains(value) => None,
                Ok(Ok(_)) => Some("accepted".to_string()),
                Ok(Err(e)) if valid.contains(value) => Some(format!("refused: {e:#}")),
                Ok(Err(e)) => {
                    let text = format!("{e:#}");
                    (!(text.contains(key) && text.contains(&config.display().to_string())))
                        .then(|| format!("message without the key or file: {text}"))
                }
            };
            if let Some(wrong) = wrong {
                failures.push(format!("{key}: {value}: {wrong}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn sg_slam_run_never_panics_and_exits_1_naming_the_key() {
    let sequence = fr1_copy::fr1_copy("settings-fuzz", 3);
    let dir = sequence.parent().expect("scratch").to_path_buf();
    let mut failures = Vec::new();
    let mut refused_kinds = std::collections::BTreeSet::new();
    for (index, (key, valid)) in VALID.iter().enumerate() {
        let invalid: Vec<&str> = MUTATIONS
            .iter()
            .copied()
            .filter(|m| !valid.contains(m))
            .collect();
        let mut cases: Vec<&str> = valid.to_vec();
        if !invalid.is_empty() {
            let pick = invalid[index % invalid.len()];
            refused_kinds.insert(pick);
            cases.push(pick);
        }
        for (m, value) in cases.into_iter().enumerate() {
            let config = dir.join(format!("s{index}-{m}.yaml"));
            std::fs::write(&config, settings_with(key, value)).expect("settings");
            let out = dir.join(format!("out{index}-{m}"));
            let output = run(&sequence, &out, &config);
            let stderr = String::from_utf8_lossy(&output.stderr);
            let stdout = String::from_utf8_lossy(&output.stdout);
            let code = output.status.code();
            let refused = code == Some(1)
                && stderr.contains(key)
                && !stdout.contains("frames tracked")
                && !out.join("CameraTrajectory.txt").exists();
            let ok = if stderr.contains("panicked") || code == Some(101) || code.is_none() {
                false
            } else if valid.contains(&value) {
                code == Some(0)
                    || (key.starts_with("Camera.") && DEPENDS.contains(&value) && refused)
            } else {
                refused
            };
            if !ok {
                failures.push(format!(
                    "{key}: {value} (valid: {}): status {code:?}\n{stderr}",
                    valid.contains(&value)
                ));
            }
        }
    }
    assert_eq!(
        refused_kinds.len(),
        MUTATIONS.len(),
        "every kind of bad value run: {refused_kinds:?}"
    );
    assert!(
        failures.is_empty(),
        "{} cases wrong:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

//! Small copies of the shared fr1_xyz sequence made of symlinks (`#[path]`-included by the
//! tests that run `sg-slam` on bad input): the first frames of `rgb.txt` and `depth.txt`, the
//! image folders and `groundtruth.txt` linked, and helpers that replace single list lines by
//! files of the test's own.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shared fr1_xyz folder.
pub fn fr1_xyz() -> PathBuf {
    sg_testdata::require("data/tum/fr1_xyz")
}

/// A copy of the first `frames` colour images of fr1_xyz in the scratch folder `name`; its
/// folder name contains `fr1`, so `sg-slam run` picks the freiburg1 camera. Each colour image
/// is listed with its nearest depth image when that is within 0.02 s (the others are left
/// out), so every line of the copy's `rgb.txt` is one associated frame: data line `i` of
/// `rgb.txt` and of `depth.txt` are frame `i`.
pub fn fr1_copy(name: &str, frames: usize) -> PathBuf {
    let source = fr1_xyz();
    let dir = sg_testdata::scratch_dir(name).join("fr1_xyz_copy");
    std::fs::create_dir_all(&dir).expect("copy folder");
    for linked in ["rgb", "depth", "groundtruth.txt"] {
        std::os::unix::fs::symlink(source.join(linked), dir.join(linked)).expect("symlink");
    }
    let rgb = list_entries(&source, "rgb.txt");
    let depth = list_entries(&source, "depth.txt");
    let time = |t: &str| t.parse::<f64>().expect("timestamp");
    let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
    for (i, (t, _)) in rgb.iter().take(frames).enumerate() {
        let Some((j, difference)) = depth
            .iter()
            .enumerate()
            .map(|(j, (d, _))| (j, (time(d) - time(t)).abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            continue;
        };
        if difference >= 0.02 {
            continue;
        }
        // Two colour images nearest to one depth image: the closer keeps it.
        match pairs.last_mut() {
            Some(last) if last.1 == j => {
                if difference < last.2 {
                    *last = (i, j, difference);
                }
            }
            _ => pairs.push((i, j, difference)),
        }
    }
    let write = |list: &str, lines: Vec<String>| {
        std::fs::write(dir.join(list), lines.concat()).expect("write list");
    };
    write(
        "rgb.txt",
        pairs
            .iter()
            .map(|&(i, _, _)| format!("{} {}\n", rgb[i].0, rgb[i].1))
            .collect(),
    );
    write(
        "depth.txt",
        pairs
            .iter()
            .map(|&(_, j, _)| format!("{} {}\n", depth[j].0, depth[j].1))
            .collect(),
    );
    dir
}

/// Frames of a copy made by [`fr1_copy`].
pub fn frame_count(dir: &Path) -> usize {
    list_entries(dir, "rgb.txt").len()
}

/// The `(timestamp, path)` data lines of list `list` of `dir`.
pub fn list_entries(dir: &Path, list: &str) -> Vec<(String, String)> {
    std::fs::read_to_string(dir.join(list))
        .expect("list")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let mut parts = l.split_whitespace();
            Some((parts.next()?.to_string(), parts.next()?.to_string()))
        })
        .collect()
}

/// Points data lines `indices` of list `list` of `dir` at `relative` (a path inside `dir`).
pub fn replace_entries(dir: &Path, list: &str, indices: std::ops::Range<usize>, relative: &str) {
    let entries = list_entries(dir, list);
    let text: String = entries
        .iter()
        .enumerate()
        .map(|(i, (t, p))| {
            let p = if indices.contains(&i) { relative } else { p };
            format!("{t} {p}\n")
        })
        .collect();
    std::fs::write(dir.join(list), text).expect("write list");
}

/// `sg-slam` with `args`, its output collected.
pub fn sg_slam(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sg-slam"))
        .args(args)
        .output()
        .expect("sg-slam starts")
}

/// A minimal ORB-SLAM2 settings file for fr1 (`extra` lines appended).
pub fn fr1_settings(extra: &str) -> String {
    format!(
        "%YAML:1.0\nCamera.fx: 517.306408\nCamera.fy: 516.469215\nCamera.cx: 318.643040\n\
         Camera.cy: 255.313989\nCamera.k1: 0.262383\nCamera.k2: -0.953104\n\
         Camera.p1: -0.005358\nCamera.p2: 0.002628\nCamera.k3: 1.163314\nCamera.width: 640\n\
         Camera.height: 480\nCamera.fps: 30.0\nCamera.bf: 40.0\nCamera.RGB: 1\nThDepth: 40.0\n\
         DepthMapFactor: 5000.0\n{extra}"
    )
}

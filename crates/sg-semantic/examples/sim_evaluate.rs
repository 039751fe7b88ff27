//! Scores a run's `objects.json` against the simulator's objects: the solid (oriented) boxes
//! of a sg-sim sequence's `objects.json`.
//!
//! `cargo run --release -p sg-semantic --example sim_evaluate -- SEQUENCE_DIR RUN_DIR [LABEL]`
//!
//! An object is *required* when it is seen in at least 30 frames of the sequence's
//! `annotations.json` at a visible fraction of at least 0.3 (the keyframes of the run that see
//! it are printed too, from `KeyFrameTrajectory.txt`). Every confirmed map object is related to
//! the nearest truth object of its class by centre distance; within 0.5 m it is that object's
//! estimate, else a false object. A required object is found when it has an estimate, and
//! found exactly once when it has one. Centre error: the estimate's centre to the solid box's
//! centre; size error: the norm of the difference between the estimate's box size (along its
//! axes) and the solid's size along the same axes (for an axis-aligned estimate, the world
//! axis-aligned extent of the solid). Yaw error, for estimates that carry a yaw: the angle
//! between the estimate's and the solid's horizontal axes, modulo 90 degrees.
//!
//! The last line is one tab-separated row: `LABEL found required duplicates false
//! centre_median centre_max size_median yaw_max` (metres, degrees).

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde_json::Value;

const MATCH_RADIUS: f64 = 0.5;
const MIN_FRAMES: usize = 30;
const MIN_VISIBLE_FRACTION: f64 = 0.3;

/// One object of the simulator: class, id, centre, rotation `world_from_box`, size.
struct Solid {
    class: String,
    instance_id: u64,
    centre: Vector3<f64>,
    rotation: Matrix3<f64>,
    size: Vector3<f64>,
}

impl Solid {
    /// The solid's world axis-aligned extent.
    fn world_extent(&self) -> Vector3<f64> {
        self.rotation.abs() * self.size
    }
}

/// One confirmed object of the run's `objects.json`: class, id, centre, size along its axes,
/// and its axes (`world_from_box`) when it carries an oriented box.
struct Estimate {
    class: String,
    id: u64,
    centre: Vector3<f64>,
    size: Vector3<f64>,
    rotation: Option<Matrix3<f64>>,
    observations: u64,
}

fn matrix(v: &Value) -> Option<Matrix3<f64>> {
    let r: Vec<Vector3<f64>> = v.as_array()?.iter().filter_map(vector).collect();
    (r.len() == 3)
        .then(|| Matrix3::from_rows(&[r[0].transpose(), r[1].transpose(), r[2].transpose()]))
}

fn estimates(path: &Path) -> Result<Vec<Estimate>, Box<dyn std::error::Error>> {
    let value: Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let mut out = Vec::new();
    for o in value["objects"].as_array().ok_or("no objects array")? {
        if o["confirmed"].as_bool() != Some(true) {
            continue;
        }
        let oriented = &o["box"];
        let (centre, size, rotation) = if oriented.is_object() {
            (
                vector(&oriented["centre"]).ok_or("bad box centre")?,
                vector(&oriented["size"]).ok_or("bad box size")?,
                Some(matrix(&oriented["rotation_matrix"]).ok_or("bad box rotation")?),
            )
        } else {
            (
                vector(&o["centre"]).ok_or("bad centre")?,
                vector(&o["size"]).ok_or("bad size")?,
                None,
            )
        };
        out.push(Estimate {
            class: o["class"].as_str().unwrap_or_default().to_string(),
            id: o["id"].as_u64().unwrap_or_default(),
            centre,
            size,
            rotation,
            observations: o["observations"].as_u64().unwrap_or_default(),
        });
    }
    Ok(out)
}

fn vector(v: &Value) -> Option<Vector3<f64>> {
    let a = v.as_array()?;
    Some(Vector3::new(
        a.first()?.as_f64()?,
        a.get(1)?.as_f64()?,
        a.get(2)?.as_f64()?,
    ))
}

fn solids(path: &Path) -> Result<Vec<Solid>, Box<dyn std::error::Error>> {
    let value: Value = serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let mut out = Vec::new();
    for o in value["objects"].as_array().ok_or("no objects array")? {
        out.push(Solid {
            class: o["class"].as_str().unwrap_or_default().to_string(),
            instance_id: o["instance_id"].as_u64().unwrap_or_default(),
            centre: vector(&o["centre"]).ok_or("bad centre")?,
            rotation: matrix(&o["rotation_matrix"]).ok_or("bad rotation_matrix")?,
            size: vector(&o["size"]).ok_or("bad size")?,
        });
    }
    Ok(out)
}

/// Per instance: `(frames seen at the visible fraction, keyframes seen)`.
fn visibility(
    annotations: &Path,
    keyframe_times: &[f64],
) -> Result<BTreeMap<u64, (usize, usize)>, Box<dyn std::error::Error>> {
    let value: Value = serde_json::from_str(&std::fs::read_to_string(annotations)?)?;
    let mut seen: BTreeMap<u64, (usize, usize)> = BTreeMap::new();
    for frame in value["frames"].as_array().ok_or("no frames array")? {
        let t = frame["timestamp"].as_f64().unwrap_or(f64::NAN);
        let is_keyframe = keyframe_times.iter().any(|k| (k - t).abs() < 1e-4);
        for d in frame["detections"].as_array().into_iter().flatten() {
            let (Some(id), Some(fraction)) =
                (d["instance_id"].as_u64(), d["visible_fraction"].as_f64())
            else {
                continue;
            };
            if fraction < MIN_VISIBLE_FRACTION {
                continue;
            }
            let entry = seen.entry(id).or_default();
            entry.0 += 1;
            entry.1 += usize::from(is_keyframe);
        }
    }
    Ok(seen)
}

fn keyframe_times(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The size error and (when the estimate has a yaw) the yaw error in degrees.
fn size_and_yaw_error(solid: &Solid, estimate: &Estimate) -> (f64, Option<f64>) {
    let Some(frame) = estimate.rotation else {
        return ((solid.world_extent() - estimate.size).norm(), None);
    };
    // The solid's extent along the estimate's axes, and the angle between the horizontal axes.
    let box_from_world = frame.transpose();
    let along = (box_from_world * solid.rotation).abs() * solid.size;
    let size_error = (along - estimate.size).norm();
    let up = frame.column(2).into_owned();
    let horizontal = |v: Vector3<f64>| {
        let h = v - up * up.dot(&v);
        h.try_normalize(1e-9)
    };
    let est_axis = frame.column(0).into_owned();
    let yaw = (0..3)
        .filter_map(|k| horizontal(solid.rotation.column(k).into_owned()))
        .map(|s| {
            let angle = s.dot(&est_axis).clamp(-1.0, 1.0).acos().to_degrees();
            let m = angle % 90.0;
            m.min(90.0 - m)
        })
        .min_by(f64::total_cmp);
    (size_error, yaw)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(sequence), Some(run)) = (args.get(1), args.get(2)) else {
        return Err("usage: sim_evaluate SEQUENCE_DIR RUN_DIR [LABEL]".into());
    };
    let label = args.get(3).cloned().unwrap_or_else(|| run.clone());
    let (sequence, run) = (Path::new(sequence), Path::new(run));
    let truth = solids(&sequence.join("objects.json"))?;
    let times = keyframe_times(&run.join("KeyFrameTrajectory.txt"));
    let seen = visibility(&sequence.join("annotations.json"), &times)?;
    let mapped = estimates(&run.join("objects.json"))?;

    let mut estimates: Vec<Vec<&Estimate>> = vec![Vec::new(); truth.len()];
    let mut false_objects = Vec::new();
    for m in &mapped {
        let nearest = truth
            .iter()
            .enumerate()
            .filter(|(_, s)| s.class == m.class)
            .map(|(i, s)| ((s.centre - m.centre).norm(), i))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match nearest {
            Some((d, i)) if d < MATCH_RADIUS => estimates[i].push(m),
            _ => false_objects.push(m),
        }
    }
    let (mut centre, mut size, mut yaw) = (Vec::new(), Vec::new(), Vec::new());
    let (mut required, mut found, mut duplicates) = (0, 0, 0);
    for (solid, ests) in truth.iter().zip(&estimates) {
        let (frames, keyframes) = seen.get(&solid.instance_id).copied().unwrap_or_default();
        let is_required = frames >= MIN_FRAMES;
        required += usize::from(is_required);
        let best = ests.iter().min_by(|a, b| {
            let da = (solid.centre - a.centre).norm();
            let db = (solid.centre - b.centre).norm();
            da.total_cmp(&db)
        });
        let line = match best {
            Some(m) => {
                let e = (solid.centre - m.centre).norm();
                let (s, y) = size_and_yaw_error(solid, m);
                if is_required {
                    found += 1;
                    duplicates += ests.len() - 1;
                    centre.push(e);
                    size.push(s);
                    yaw.extend(y);
                }
                format!(
                    "centre err {e:.3} m, size err {s:.3} m, yaw err {}, {} estimate(s), {} obs",
                    y.map_or("-".to_string(), |y| format!("{y:.1} deg")),
                    ests.len(),
                    m.observations
                )
            }
            None => "not mapped".to_string(),
        };
        println!(
            "{label}: {:>12} #{:<2} {} frames {frames:>3} keyframes {keyframes:>2}: {line}",
            solid.class,
            solid.instance_id,
            if is_required { "required" } else { "optional" },
        );
    }
    for m in &false_objects {
        println!(
            "{label}: false {} #{} at {:.2?} size {:.2?}, {} obs",
            m.class,
            m.id,
            m.centre.as_slice(),
            m.size.as_slice(),
            m.observations
        );
    }
    let max_centre = centre.iter().copied().fold(f64::NAN, f64::max);
    let max_yaw = yaw.iter().copied().fold(f64::NAN, f64::max);
    println!(
        "{label}: found {found}/{required} (duplicates {duplicates}), false {}, centre median \
         {:.3} max {max_centre:.3} m, size median {:.3} m, yaw max {max_yaw:.1} deg",
        false_objects.len(),
        median(&mut centre),
        median(&mut size)
    );
    println!(
        "{label}\t{found}\t{required}\t{duplicates}\t{}\t{:.3}\t{max_centre:.3}\t{:.3}\t{max_yaw:.1}",
        false_objects.len(),
        median(&mut centre),
        median(&mut size)
    );
    Ok(())
}

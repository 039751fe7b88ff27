//! Augmentation of a real TUM sequence with moving textured people.
//!
//! People walk back and forth on the floor of the motion-capture world in front of the first
//! camera's view. Each frame is rendered through the real camera model (rays through the
//! undistorted pixel positions of the raw, distorted image) from the ground-truth pose at the
//! RGB timestamp, and composited where a person is nearer than the real depth (a real depth of
//! 0, no measurement, counts as infinitely far). Depth is composited the same way.
//!
//! Assumptions: the ground truth is TUM's (camera optical frame, motion-capture world with z up)
//! and the floor is the plane `z = floor_height` of that world (0 for the TUM rooms).

use std::path::{Path, PathBuf};

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use nalgebra::{Isometry3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_dataset::{settings_for_sequence_name, AnnotatedBox, TumOptions, TumSequence};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::RgbdCameraSettings;

use crate::annotate::{silhouette_box, visibility};
use crate::error::{Result, SimError};
use crate::output::SequenceOutput;
use crate::people::{Behaviour, Person};
use crate::render::{MaterialLibrary, Renderer};
use crate::sim::{SequenceSummary, TrajectorySource, FIRST_PERSON_ID, MIN_VISIBLE_PIXELS};

/// How to augment a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentOptions {
    /// Number of people (at least 1).
    pub actors: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Only the first `frames` frames (`None` = all).
    pub frames: Option<usize>,
    /// Camera settings; `None` = chosen from the directory name (freiburg1/2/3), else
    /// freiburg1.
    pub settings: Option<RgbdCameraSettings>,
    /// Height of the floor in the ground-truth world (metres, z up).
    pub floor_height: f64,
}

impl Default for AugmentOptions {
    fn default() -> Self {
        Self {
            actors: 2,
            seed: 0,
            frames: None,
            settings: None,
            floor_height: 0.0,
        }
    }
}

/// Linear/slerp interpolation of a sorted trajectory at `t`; `None` outside its time range or
/// across a gap of more than 0.1 s.
pub fn interpolate(samples: &[(f64, Isometry3<f64>)], t: f64) -> Option<Isometry3<f64>> {
    let i = samples.partition_point(|s| s.0 <= t);
    if i == 0 {
        return (samples.first()?.0 - t < 1e-6).then(|| samples[0].1);
    }
    if i >= samples.len() {
        let last = samples.last()?;
        return (t - last.0 < 1e-6).then_some(last.1);
    }
    let (ta, a) = samples[i - 1];
    let (tb, b) = samples[i];
    if tb - ta > 0.1 {
        return None;
    }
    let f = (t - ta) / (tb - ta);
    Some(Isometry3::from_parts(
        Translation3::from(a.translation.vector.lerp(&b.translation.vector, f)),
        a.rotation.slerp(&b.rotation, f),
    ))
}

/// Composites moving people into the real sequence at `source` and writes the result to `out`.
pub fn augment(source: &Path, out: &Path, options: &AugmentOptions) -> Result<SequenceSummary> {
    if options.actors == 0 {
        return Err(SimError::InvalidParameter(
            "at least one actor is needed".into(),
        ));
    }
    let bad = |reason: String| SimError::AugmentSource {
        path: source.to_path_buf(),
        reason,
    };
    if !source.is_dir() {
        return Err(bad("not a directory".into()));
    }
    let settings = options
        .settings
        .or_else(|| settings_for_sequence_name(&source.to_string_lossy()))
        .unwrap_or_else(RgbdCameraSettings::tum_freiburg1);
    let sequence = TumSequence::open_with(source, TumOptions::from_settings(&settings))?;
    let groundtruth: Trajectory = sequence.groundtruth().cloned().ok_or_else(|| {
        bad("it has no groundtruth.txt (the camera poses are needed to place people)".into())
    })?;
    let mut samples: Vec<(f64, Isometry3<f64>)> = groundtruth
        .poses
        .iter()
        .map(|p| (p.timestamp, p.pose))
        .collect();
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pairs = sequence.frame_pairs();
    let count = options.frames.unwrap_or(pairs.len()).min(pairs.len());
    let first = (0..count)
        .find_map(|i| interpolate(&samples, pairs[i].rgb.timestamp).map(|p| (i, p)))
        .ok_or_else(|| bad("the ground truth covers none of its frames".into()))?;
    let (first_index, mocap_from_camera0) = first;
    let t0 = pairs[first_index].rgb.timestamp;

    // Actors walk across the first view, 1.3-2.3 m in front of the first camera.
    let forward = mocap_from_camera0.rotation * Vector3::z();
    let forward = Vector3::new(forward.x, forward.y, 0.0)
        .try_normalize(1e-6)
        .ok_or_else(|| bad("the first camera looks straight up or down".into()))?;
    let right = forward.cross(&Vector3::z());
    let c0 = mocap_from_camera0.translation.vector;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x0a06_3e47);
    let mut library = MaterialLibrary::default();
    let mut people = Vec::new();
    for k in 0..options.actors {
        let distance = 1.3 + 0.5 * (k % 3) as f64 + rng.random_range(-0.1..0.1);
        let half_width = 0.9 + 0.25 * k as f64 + rng.random_range(0.0..0.3);
        let centre = c0 + forward * distance;
        let side = if k % 2 == 0 { 1.0 } else { -1.0 };
        let a = centre - right * half_width * side;
        let b = centre + right * half_width * side;
        let behaviour = Behaviour::Walk {
            waypoints: vec![[a.x, a.y], [b.x, b.y]],
            speed: rng.random_range(0.7..1.1),
            pauses: vec![rng.random_range(0.3..1.5), rng.random_range(0.3..1.5)],
            start_offset: rng.random_range(0.0..4.0),
        };
        people.push(Person::new(
            FIRST_PERSON_ID + k as u32,
            behaviour,
            rng.random(),
            &mut library,
        )?);
    }
    let camera = settings.camera;
    let renderer = Renderer::new(camera);
    let mut output = SequenceOutput::create(out, &camera, camera.width, camera.height)?;
    let factor = settings.depth_map_factor;
    let mut written = 0;
    for (index, pair) in pairs.iter().enumerate().take(count) {
        let Some(mocap_from_camera) = interpolate(&samples, pair.rgb.timestamp) else {
            continue;
        };
        let frame = sequence.load_frame(index)?;
        let t = pair.rgb.timestamp - t0;
        let mut primitives = Vec::new();
        for person in &people {
            for mut p in person.primitives(t) {
                p.centre.z += options.floor_height as f32;
                primitives.push(p);
            }
        }
        let mut rendered = renderer.render(&primitives, &library, &mocap_from_camera);
        let (w, h) = (frame.rgb.width(), frame.rgb.height());
        if (w as usize, h as usize) != (rendered.width, rendered.height) {
            return Err(bad(format!(
                "frame {} is {w}x{h} but the camera is {}x{}",
                pair.rgb.path.display(),
                camera.width,
                camera.height
            )));
        }
        let mut rgb: RgbImage = frame.rgb.clone();
        let mut depth: ImageBuffer<Luma<u16>, Vec<u16>> = frame.depth.raw.clone();
        let mut mask = GrayImage::new(w, h);
        for i in 0..rendered.label.len() {
            if rendered.empty[i] {
                rendered.label[i] = 0;
                continue;
            }
            let real = depth.as_raw()[i];
            let person_raw = (f64::from(rendered.depth[i]) * factor).round();
            let person_raw = if person_raw >= 1.0 && person_raw <= f64::from(u16::MAX) {
                person_raw as u16
            } else {
                0
            };
            let real_metres = f64::from(real) / factor;
            if real == 0 || f64::from(rendered.depth[i]) < real_metres {
                let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
                rgb.put_pixel(
                    x,
                    y,
                    image::Rgb([
                        rendered.rgb[3 * i],
                        rendered.rgb[3 * i + 1],
                        rendered.rgb[3 * i + 2],
                    ]),
                );
                depth.put_pixel(x, y, Luma([person_raw]));
                mask.put_pixel(x, y, Luma([255]));
            } else {
                rendered.label[i] = 0;
            }
        }
        let camera_from_mocap = mocap_from_camera.inverse();
        let mut detections = Vec::new();
        for person in &people {
            let label = u16::try_from(person.instance_id).unwrap_or(u16::MAX);
            let visible_pixels = rendered.label.iter().filter(|&&l| l == label).count();
            if visible_pixels < MIN_VISIBLE_PIXELS {
                continue;
            }
            let parts: Vec<_> = primitives.iter().filter(|p| p.label == label).collect();
            let Some(b) = silhouette_box(&parts, &camera, &camera_from_mocap) else {
                continue;
            };
            let (total, visible) =
                visibility(&parts, label, &rendered, &camera, &mocap_from_camera, &b);
            detections.push(AnnotatedBox {
                class: "person".into(),
                score: 1.0,
                x: b[0],
                y: b[1],
                w: b[2] - b[0],
                h: b[3] - b[1],
                instance_id: Some(person.instance_id),
                visible_fraction: Some(if total > 0 {
                    (visible as f64 / total as f64).min(1.0)
                } else {
                    0.0
                }),
            });
        }
        output.write_frame(pair.rgb.timestamp, &rgb, &depth, &mask, detections)?;
        written += 1;
    }
    let root: PathBuf = output.finish(&groundtruth)?;
    Ok(SequenceSummary {
        root,
        frames: written,
        trajectory: TrajectorySource::Replayed(source.join("groundtruth.txt")),
        unreadable_posters: 0,
    })
}

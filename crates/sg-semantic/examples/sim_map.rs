//! The object map of a sg-sim sequence from its ground-truth poses and its boxes (those of
//! `annotations.json`, what `sg-slam run --detector annotations` reads: amodal, the whole
//! silhouette; `SG_VISIBLE=1`: the visible boxes), without tracking: every `STEP`-th frame is a
//! keyframe.
//! Writes `OUT/objects.json` and `OUT/KeyFrameTrajectory.txt` for `sim_evaluate`, and prints
//! the mapping time per keyframe.
//!
//! `cargo run --release -p sg-semantic --example sim_map -- PRESET SEED FRAMES STEP OUT`
//!
//! With the preset, seed and frame count of a sequence written by `sg-slam sim --shared-dir`
//! (`SG_SHARED_DIR` must name the same shared directory), the frames are that sequence's.
//! `SG_IDEAL=1`: the ideal sensor instead of the preset's default; `SG_COMPONENT`,
//! `SG_OBS_FRACTION`, `SG_HIT_RATIO` override the extent fusion's settings, `SG_CONFIRM` the
//! confirmation count.

use std::io::Write;

use sg_detect::{BoundingBox, ClassTable, Detection};
use sg_pointcloud::DepthImage;
use sg_semantic::{Keyframe, MapperConfig, ObjectMapper};
use sg_sim::{Preset, SimOptions, Simulation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let preset: Preset = args.get(1).map_or("walking_xyz", String::as_str).parse()?;
    let seed: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(11);
    let frames: usize = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(400);
    let step: usize = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(5).max(1);
    let out = std::path::PathBuf::from(args.get(5).map_or("sim-map", String::as_str));
    let mut options = SimOptions {
        frames: Some(frames),
        seed,
        ..SimOptions::new(preset)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    if std::env::var_os("SG_IDEAL").is_some() {
        options.sensor = sg_sim::Sensor::ideal();
    }
    let sim = Simulation::new(options)?;
    let visible_boxes = std::env::var_os("SG_VISIBLE").is_some();
    let classes = ClassTable::voc();
    let mut config = MapperConfig::default();
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(e) = config.database.extent.as_mut() {
        if let Some(v) = env("SG_COMPONENT") {
            e.min_component_fraction = v;
        }
        if let Some(v) = env("SG_OBS_FRACTION") {
            e.min_observation_fraction = v;
        }
        if let Some(v) = env("SG_HIT_RATIO") {
            e.min_hit_ratio = v;
        }
    }
    if let Some(v) = env("SG_CONFIRM") {
        config.database.confirmation_observations = v as u32;
    }
    let mut mapper = ObjectMapper::new(*sim.camera(), 5000.0, classes.clone(), config)?;
    std::fs::create_dir_all(&out)?;
    let mut trajectory = std::fs::File::create(out.join("KeyFrameTrajectory.txt"))?;
    let mut times = Vec::new();
    for (k, index) in (0..frames).step_by(step).enumerate() {
        let frame = sim.frame(index);
        let boxes = if visible_boxes {
            frame.visible_detections()
        } else {
            frame.detections.clone()
        };
        let detections: Vec<Detection> = boxes
            .iter()
            .filter_map(|b| {
                let id = classes.id_of(&b.class)?;
                let bbox = BoundingBox::new(b.x, b.y, b.w, b.h);
                Some(Detection::new(id, b.class.clone(), b.score as f32, bbox))
            })
            .collect();
        let (w, h) = frame.depth.dimensions();
        let keyframe = Keyframe {
            id: k as u64,
            rgb: None,
            depth: DepthImage {
                data: frame.depth.as_raw(),
                width: w,
                height: h,
            },
            world_from_camera: frame.world_from_camera,
            detections: &detections,
        };
        let start = std::time::Instant::now();
        mapper.process_keyframe(&keyframe)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        let t = frame.world_from_camera.translation.vector;
        let q = frame.world_from_camera.rotation;
        writeln!(
            trajectory,
            "{:.6} {} {} {} {} {} {} {}",
            frame.timestamp, t.x, t.y, t.z, q.i, q.j, q.k, q.w
        )?;
    }
    mapper.database().save(&out.join("objects.json"))?;
    times.sort_by(f64::total_cmp);
    println!(
        "{} keyframes, mapping time per keyframe median {:.1} ms, max {:.1} ms",
        times.len(),
        times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
        times.last().copied().unwrap_or(f64::NAN)
    );
    Ok(())
}

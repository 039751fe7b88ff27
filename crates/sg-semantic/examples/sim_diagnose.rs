//! Per-detection diagnosis of object extraction on an sg-sim sequence: for every static
//! ground-truth (visible) box of every 10th frame, the extraction's outcome against the
//! object's exact world-frame bounds.
//!
//! `cargo run --release -p sg-semantic --example sim_diagnose -- static [frames] [class]`
//!
//! Environment: `SG_RATIO` (ratio test), `SG_GRAZING` (grazing factor), `SG_BRIDGE`
//! (occlusion margin in metres, or anything else to disable bridges), `SG_SEMANTIC_DEBUG=1`
//! (print the measured and true bounds), `SG_STEP` (frames between the keyframes, 10),
//! `SG_PLANE_Z2` (plane inlier distance per z²), `SG_CLUSTER_TOLERANCE`, `SG_JOIN=0` (no
//! occluded parts), `SG_PART_FRACTION` (smallest occluded part), `SG_IDEAL=1` (the ideal
//! sensor instead of the preset's Kinect-like one). The last line is the median, 90% and
//! largest centre error of the observations.

use sg_detect::ClassTable;
use sg_geometry::BoundingBox;
use sg_pointcloud::DepthImage;
use sg_semantic::{Extraction, ExtractorConfig, ObjectExtractor};
use sg_sim::{Preset, SimOptions, Simulation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let preset: Preset = args.get(1).map_or("static", String::as_str).parse()?;
    let frames: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(300);
    let only = args.get(3).cloned();
    let mut options = SimOptions {
        frames: Some(frames),
        seed: 3,
        ..SimOptions::new(preset)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    if std::env::var_os("SG_IDEAL").is_some() {
        options.sensor = sg_sim::Sensor::ideal();
    }
    let sim = Simulation::new(options)?;
    let bounds = sim.world_object_bounds();
    let classes = ClassTable::voc();
    let mut config = ExtractorConfig::default();
    if let Ok(f) = std::env::var("SG_GRAZING") {
        config.grazing_factor = f.parse()?;
    }
    if let Ok(r) = std::env::var("SG_RATIO") {
        config.ratio = r.parse()?;
    }
    if let Ok(z) = std::env::var("SG_PLANE_Z2") {
        config.plane_distance_per_z2 = z.parse()?;
    }
    if let Ok(t) = std::env::var("SG_CLUSTER_TOLERANCE") {
        config.cluster_tolerance = t.parse()?;
    }
    if let Ok(f) = std::env::var("SG_PART_FRACTION") {
        config.min_occluded_part_fraction = f.parse()?;
    }
    if std::env::var("SG_JOIN").as_deref() == Ok("0") {
        config.join_occluded_parts = false;
    }
    if let Ok(m) = std::env::var("SG_BRIDGE") {
        config.occlusion_margin = m.parse().ok();
    }
    let extractor = ObjectExtractor::new(*sim.camera(), 5000.0, config)?;
    let step: usize = std::env::var("SG_STEP")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let mut errors: Vec<f64> = Vec::new();
    let mut rejected = 0usize;
    for index in (0..frames).step_by(step.max(1)) {
        let frame = sim.frame(index);
        let (w, h) = frame.depth.dimensions();
        let depth = DepthImage {
            data: frame.depth.as_raw(),
            width: w,
            height: h,
        };
        let visible = frame.visible_detections();
        let people: Vec<BoundingBox> = visible
            .iter()
            .filter(|d| {
                classes
                    .id_of(&d.class)
                    .is_some_and(|c| classes.is_dynamic(c))
            })
            .map(|d| BoundingBox::new(d.x, d.y, d.x + d.w, d.y + d.h))
            .collect();
        for d in &visible {
            if d.class == "person" || only.as_ref().is_some_and(|c| *c != d.class) {
                continue;
            }
            let Some(gt) = bounds.iter().find(|b| Some(b.instance_id) == d.instance_id) else {
                continue;
            };
            let bbox = BoundingBox::new(d.x, d.y, d.x + d.w, d.y + d.h);
            let start = std::time::Instant::now();
            // The keyframe's other static boxes, as the mapper gives them.
            let others: Vec<BoundingBox> = visible
                .iter()
                .filter(|o| o.class != "person" && o.instance_id != d.instance_id)
                .map(|o| BoundingBox::new(o.x, o.y, o.x + o.w, o.y + o.h))
                .collect();
            let result = extractor.extract_among(
                depth,
                &frame.world_from_camera,
                &d.class,
                1.0,
                &bbox,
                &people,
                &others,
            )?;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let c = gt.centre();
            match result {
                Extraction::Object(o) => {
                    let e = ((o.centre.x - c[0]).powi(2)
                        + (o.centre.y - c[1]).powi(2)
                        + (o.centre.z - c[2]).powi(2))
                    .sqrt();
                    errors.push(e);
                    let gs = gt.size();
                    // Purity: the chosen points whose pixel shows this instance (the others
                    // by instance id, 0 = room and clutter).
                    let camera_from_world = frame.world_from_camera.inverse();
                    let mut others: std::collections::BTreeMap<u16, usize> = Default::default();
                    for p in &o.points {
                        let q = camera_from_world * p;
                        let u = (sim.camera().fx * q.x / q.z + sim.camera().cx).round() as usize;
                        let v = (sim.camera().fy * q.y / q.z + sim.camera().cy).round() as usize;
                        let id = frame
                            .instance_ids
                            .get(v * w as usize + u)
                            .copied()
                            .unwrap_or(0);
                        *others.entry(id).or_default() += 1;
                    }
                    let own = others.remove(&(gt.instance_id as u16)).unwrap_or(0);
                    println!(
                        "      partial {} purity {:.3} others {:?}",
                        o.partial,
                        own as f64 / o.points.len().max(1) as f64,
                        others
                    );
                    println!(
                        "{index:>4} {:>12}#{} {:>5.1} ms s{} vis {:.2}: err {:.3} size [{:.2} {:.2} {:.2}] gt [{:.2} {:.2} {:.2}] n {} sim {:.0}/{:.0}",
                        d.class,
                        gt.instance_id,
                        ms,
                        o.stride,
                        d.visible_fraction.unwrap_or(0.0),
                        e,
                        o.size.x, o.size.y, o.size.z, gs[0], gs[1], gs[2],
                        o.n_points,
                        o.similarity,
                        o.second_similarity
                    );
                    if std::env::var_os("SG_SEMANTIC_DEBUG").is_some() {
                        let lo = o.centre - o.size / 2.0;
                        let hi = o.centre + o.size / 2.0;
                        println!(
                            "      min {:.2?} max {:.2?} | gt min {:.2?} max {:.2?}",
                            lo.coords.as_slice(),
                            hi.coords.as_slice(),
                            gt.min,
                            gt.max
                        );
                    }
                }
                Extraction::Rejected(r) => {
                    rejected += 1;
                    println!(
                        "{index:>4} {:>12}#{} {:>5.1} ms vis {:.2}: rejected {r:?}",
                        d.class,
                        gt.instance_id,
                        ms,
                        d.visible_fraction.unwrap_or(0.0)
                    )
                }
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        errors
            .get(((errors.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!(
        "observations {}, rejected {rejected}: centre error against the exact bounds median \
         {:.3} m, 90% {:.3} m, max {:.3} m",
        errors.len(),
        quantile(0.5),
        quantile(0.9),
        quantile(1.0)
    );
    Ok(())
}

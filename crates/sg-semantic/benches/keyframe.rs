//! Time per keyframe of the object mapper with 5 static detections (target <= 30 ms on the
//! project's 2-core machine). The keyframe is frame 0 of sg-sim's `walking_xyz` (640x480,
//! ground-truth visible boxes): the 5 largest static boxes, plus the people's boxes as masks.
//!
//! `cargo bench -p sg-semantic --bench keyframe`

#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{criterion_group, criterion_main, Criterion};
use sg_detect::{BoundingBox, ClassTable, Detection};
use sg_pointcloud::DepthImage;
use sg_semantic::{Keyframe, MapperConfig, ObjectExtractor, ObjectMapper};
use sg_sim::{Preset, SimOptions, Simulation};

fn bench_keyframe(c: &mut Criterion) {
    let options = SimOptions {
        frames: Some(1),
        seed: 3,
        ..SimOptions::new(Preset::WalkingXyz)
    };
    let sim = Simulation::new(options).expect("simulation");
    let frame = sim.frame(0);
    let classes = ClassTable::voc();
    let mut statics: Vec<Detection> = Vec::new();
    let mut people: Vec<Detection> = Vec::new();
    for b in &frame.visible_detections() {
        let Some(id) = classes.id_of(&b.class) else {
            continue;
        };
        let d = Detection::new(
            id,
            b.class.clone(),
            1.0,
            BoundingBox::new(b.x, b.y, b.w, b.h),
        );
        if classes.is_dynamic(id) {
            people.push(d);
        } else {
            statics.push(d);
        }
    }
    statics.sort_by(|a, b| b.bbox.area().total_cmp(&a.bbox.area()));
    statics.truncate(5);
    eprintln!(
        "static boxes: {:?}; people: {}",
        statics
            .iter()
            .map(|d| (d.label.as_str(), d.bbox.area().round()))
            .collect::<Vec<_>>(),
        people.len()
    );
    let mut detections = statics.clone();
    detections.extend(people);
    let (w, h) = frame.depth.dimensions();
    let depth = DepthImage {
        data: frame.depth.as_raw(),
        width: w,
        height: h,
    };
    let mut mapper =
        ObjectMapper::new(*sim.camera(), 5000.0, classes, MapperConfig::default()).expect("mapper");
    let mut id = 0u64;
    let mut group = c.benchmark_group("semantic");
    group.bench_function("keyframe_5_detections", |b| {
        b.iter(|| {
            id += 1;
            let keyframe = Keyframe {
                id,
                rgb: None,
                depth,
                world_from_camera: frame.world_from_camera,
                detections: &detections,
            };
            mapper.process_keyframe(&keyframe).expect("fits")
        })
    });
    // CPU time per keyframe (user + system of the whole process, all threads), to read the
    // wall-clock numbers above on a loaded machine.
    let cpu_ticks = || -> Option<u64> {
        let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
        let rest = stat.rsplit_once(')')?.1;
        let fields: Vec<&str> = rest.split_whitespace().collect();
        Some(fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?)
    };
    if let Some(before) = cpu_ticks() {
        let wall = std::time::Instant::now();
        let n = 100u64;
        for _ in 0..n {
            id += 1;
            let keyframe = Keyframe {
                id,
                rgb: None,
                depth,
                world_from_camera: frame.world_from_camera,
                detections: &detections,
            };
            mapper.process_keyframe(&keyframe).expect("fits");
        }
        if let Some(after) = cpu_ticks() {
            // Clock ticks are 1/100 s on Linux.
            eprintln!(
                "keyframe with 5 detections: CPU {:.1} ms, wall {:.1} ms (mean of {n})",
                (after - before) as f64 * 10.0 / n as f64,
                wall.elapsed().as_secs_f64() * 1e3 / n as f64
            );
        }
    }
    let extractor: &ObjectExtractor = mapper.extractor();
    let largest = &statics[0];
    let bbox = sg_geometry::BoundingBox::new(
        largest.bbox.x,
        largest.bbox.y,
        largest.bbox.right(),
        largest.bbox.bottom(),
    );
    group.bench_function("extract_largest_box", |b| {
        b.iter(|| {
            extractor
                .extract(
                    depth,
                    &frame.world_from_camera,
                    &largest.label,
                    1.0,
                    &bbox,
                    &[],
                )
                .expect("fits")
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench_keyframe
}
criterion_main!(benches);

//! Diagnoses the rejection stage (mode `sg`, depth segmentation) against sg-sim's exact ground
//! truth: the person masks, the per-pixel instance ids (which object a keypoint lies on) and
//! the camera poses. The annotation detector is degraded as in `examples/ablation.rs` (10% of
//! person boxes missed, 5 px jitter, seed = the sim seed), so the precision / recall printed
//! here are those of `ablation --rejection-only`.
//!
//! ```text
//! cargo run --release -p sg-tracking --example rejection_diagnose -- \
//!     [--presets walking_xyz,...] [--frames 0 (= full length)] [--seed 3] [--block 100]
//!     [--cache DIR] [--dump FRAME,FRAME,...] [--set max_depth_step=0.05,...]
//!     [--time-segmentation]
//! ```
//!
//! `--dump` writes `/tmp/diagnose-<preset>-<frame>.png`: the segmented region of each person
//! box tinted red, its support-plane pixels blue, the person mask darkened, keypoints by layer
//! (red on object, blue kept off object, magenta rejected off object, orange other rejected,
//! green other kept; over these: false negatives cyan, false positives yellow), and
//! `/tmp/diagnose-<preset>-<frame>-cells.png`: inside each person box the person's pixels in the
//! region red, on a support plane blue, on an occluder yellow, outside the layer magenta, in the
//! layer but not reached cyan; other pixels in the region green, the rest darkened.
//!
//! `--time-segmentation` times the segmentation of every frame's person boxes with these
//! settings and with the previous round's (no limbs, one-cell gaps, seeds in the middle half of
//! the box up to 0.15 m in front of the head), box by box in alternating order, and prints both
//! medians.
//!
//! `--cache DIR` keeps the rendered frames as raw files under `DIR/<preset>-s<seed>-f<frames>`
//! (about 2.4 MB a frame; delete the directory when done) and reads them back on the next run
//! instead of rendering again (rendering is most of a run's time).
//!
//! Printed per preset:
//! - false positives (rejected, off the mask and off the silhouette) per block of frames and
//!   per layer of the segmentation (on object / off object / box / outside every region);
//! - the same by the object they lie on (instance ids of the renderer: room, desk, monitor,
//!   chair, ...), with the residual of the keypoint's LK partner against the exact
//!   static-world prediction (ground-truth depth and poses): a false positive with a residual
//!   below 1 px was rejected although its flow was right (a wrong `F` or a segmentation that
//!   took it in), one with a larger residual had a wrong flow (occlusion, repeated texture);
//! - the false negatives (kept keypoints on the mask) by layer and flow;
//! - the segmentation of the person boxes cell by cell (every 4th pixel with depth inside the
//!   dilated box): per object, the cells the region takes in, and the person's cells it
//!   misses (on a support plane, outside the depth layer, or in the layer but not reached).

use std::collections::BTreeMap;

use sg_dataset::{AnnotatedBox, Annotations};
use sg_detect::{AnnotationDetector, ClassTable, DetectionInput, Detector};
use sg_geometry::{PointLayer, RejectionMode, RgbdCameraSettings};
use sg_sim::{Preset, SimOptions, Simulation};
use sg_tracking::rejection::runner::mask_membership;
use sg_tracking::rejection::segment::{dilate, ForegroundModel};
use sg_tracking::rejection::{
    DegradeSettings, DegradedDetector, DynamicFeatureRejector, MaskScore, RejectorSettings,
    SegmentationSettings,
};
use sg_tracking::{DepthImage, GrayImage, Tracker, TrackerSettings};

/// One rendered frame with what the diagnosis needs.
struct Frame {
    timestamp: f64,
    rgb: std::sync::Arc<image::RgbImage>,
    depth: DepthImage,
    mask: image::GrayImage,
    instance_ids: Vec<u16>,
    world_from_camera: nalgebra::Isometry3<f64>,
    detections: Vec<AnnotatedBox>,
}

/// Little-endian writer/reader helpers of the cache files.
fn put_f64(out: &mut Vec<u8>, x: f64) {
    out.extend_from_slice(&x.to_le_bytes());
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.bytes.get(self.at..self.at + n)?;
        self.at += n;
        Some(s)
    }
    fn f64(&mut self) -> Option<f64> {
        Some(f64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u16s(&mut self, n: usize) -> Option<Vec<u16>> {
        Some(
            self.take(2 * n)?
                .chunks_exact(2)
                .map(|c| u16::from_le_bytes([c[0], c[1]]))
                .collect(),
        )
    }
}

fn encode(frame: &Frame) -> Vec<u8> {
    let (w, h) = frame.rgb.dimensions();
    let mut out = Vec::with_capacity((w * h * 8) as usize);
    out.extend_from_slice(&w.to_le_bytes());
    out.extend_from_slice(&h.to_le_bytes());
    put_f64(&mut out, frame.timestamp);
    let t = frame.world_from_camera.translation.vector;
    let q = frame.world_from_camera.rotation;
    for x in [t.x, t.y, t.z, q.i, q.j, q.k, q.w] {
        put_f64(&mut out, x);
    }
    out.extend_from_slice(frame.rgb.as_raw());
    for d in frame.depth.data().iter().chain(&frame.instance_ids) {
        out.extend_from_slice(&d.to_le_bytes());
    }
    out.extend_from_slice(frame.mask.as_raw());
    out.extend_from_slice(&(frame.detections.len() as u32).to_le_bytes());
    for b in &frame.detections {
        out.extend_from_slice(&(b.class.len() as u32).to_le_bytes());
        out.extend_from_slice(b.class.as_bytes());
        for x in [
            b.score,
            b.x,
            b.y,
            b.w,
            b.h,
            b.visible_fraction.unwrap_or(f64::NAN),
        ] {
            put_f64(&mut out, x);
        }
        out.extend_from_slice(&b.instance_id.map_or(u32::MAX, |i| i).to_le_bytes());
    }
    out
}

fn decode(bytes: &[u8]) -> Option<Frame> {
    let mut r = Reader { bytes, at: 0 };
    let (w, h) = (r.u32()?, r.u32()?);
    let n = (w * h) as usize;
    let timestamp = r.f64()?;
    let mut p = [0.0; 7];
    for x in &mut p {
        *x = r.f64()?;
    }
    let world_from_camera = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(p[0], p[1], p[2]),
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(p[6], p[3], p[4], p[5])),
    );
    let rgb = image::RgbImage::from_raw(w, h, r.take(3 * n)?.to_vec())?;
    let depth = DepthImage::new(w, h, r.u16s(n)?).ok()?;
    let instance_ids = r.u16s(n)?;
    let mask = image::GrayImage::from_raw(w, h, r.take(n)?.to_vec())?;
    let count = r.u32()?;
    let mut detections = Vec::new();
    for _ in 0..count {
        let len = r.u32()? as usize;
        let class = String::from_utf8(r.take(len)?.to_vec()).ok()?;
        let v = [r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?];
        let id = r.u32()?;
        detections.push(AnnotatedBox {
            class,
            score: v[0],
            x: v[1],
            y: v[2],
            w: v[3],
            h: v[4],
            instance_id: (id != u32::MAX).then_some(id),
            visible_fraction: (!v[5].is_nan()).then_some(v[5]),
        });
    }
    Some(Frame {
        timestamp,
        rgb: std::sync::Arc::new(rgb),
        depth,
        mask,
        instance_ids,
        world_from_camera,
        detections,
    })
}

/// Counters of one group of keypoints: [on object, off object, box, outside] x residual
/// [<1, 1-3, >=3, n/a].
#[derive(Default, Clone)]
struct Table {
    cells: [[usize; 4]; 4],
}

impl Table {
    fn add(&mut self, layer: usize, residual: usize) {
        self.cells[layer][residual] += 1;
    }
    fn total(&self) -> usize {
        self.cells.iter().flatten().sum()
    }
    fn by_layer(&self) -> [usize; 4] {
        self.cells.map(|r| r.iter().sum())
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let presets: Vec<Preset> = match value("--presets") {
        Some(list) => list.split(',').filter_map(|n| n.parse().ok()).collect(),
        None => vec![Preset::WalkingXyz],
    };
    let frames: usize = value("--frames").and_then(|v| v.parse().ok()).unwrap_or(0);
    let seed: u64 = value("--seed").and_then(|v| v.parse().ok()).unwrap_or(3);
    let block: usize = value("--block")
        .and_then(|v| v.parse().ok())
        .unwrap_or(100)
        .max(1);
    let cache = value("--cache").map(std::path::PathBuf::from);
    let dumps: Vec<usize> = value("--dump")
        .map(|l| l.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_default();
    if let Some(dir) = value("--tum") {
        diagnose(
            tum_frames(std::path::Path::new(&dir), frames),
            seed,
            block,
            &dumps,
        );
        return;
    }
    for preset in presets {
        diagnose(
            sim_frames(preset, frames, seed, cache.as_deref()),
            seed,
            block,
            &dumps,
        );
    }
}

/// The frames of a sim preset (rendered, or read back from the cache) with its camera
/// settings, names of the instance ids and annotations.
fn sim_frames(preset: Preset, frames: usize, seed: u64, cache: Option<&std::path::Path>) -> Input {
    let options = SimOptions {
        frames: (frames > 0).then_some(frames),
        seed,
        ..SimOptions::new(preset)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    let sim = Simulation::new(options).expect("simulation builds");
    let camera = *sim.camera();
    let settings_camera = RgbdCameraSettings {
        camera,
        ..RgbdCameraSettings::tum_freiburg3()
    };
    let mut class_of: BTreeMap<u16, String> = sim
        .world_objects()
        .into_iter()
        .filter_map(|o| Some((u16::try_from(o.instance_id).ok()?, o.class)))
        .collect();
    class_of.insert(0, "room".to_string());
    let mut annotations = Annotations::new(camera.width, camera.height);
    let mut rendered = Vec::with_capacity(sim.len());
    let dir = cache.map(|c| c.join(format!("{}-s{seed}-f{frames}", preset.name())));
    let start = std::time::Instant::now();
    for index in 0..sim.len() {
        let file = dir.as_ref().map(|d| d.join(format!("{index:05}.bin")));
        let cached = file
            .as_ref()
            .and_then(|f| std::fs::read(f).ok())
            .and_then(|bytes| decode(&bytes));
        let frame = match cached {
            Some(frame) => frame,
            None => {
                let f = sim.frame(index);
                let detections = f.visible_detections();
                let depth = DepthImage::new(f.depth.width(), f.depth.height(), f.depth.into_raw())
                    .expect("depth");
                let frame = Frame {
                    timestamp: f.timestamp,
                    rgb: std::sync::Arc::new(f.rgb),
                    depth,
                    mask: f.dynamic_mask,
                    instance_ids: f.instance_ids,
                    world_from_camera: f.world_from_camera,
                    detections,
                };
                if let (Some(dir), Some(file)) = (&dir, &file) {
                    std::fs::create_dir_all(dir).expect("cache directory");
                    std::fs::write(file, encode(&frame)).expect("cache write");
                }
                frame
            }
        };
        annotations
            .insert(frame.timestamp, frame.detections.clone())
            .expect("annotations insert");
        rendered.push(frame);
    }
    eprintln!(
        "{}: {} frames ready in {:.1?}",
        preset.name(),
        rendered.len(),
        start.elapsed()
    );
    Input {
        name: preset.name().to_string(),
        settings_camera,
        class_of,
        annotations,
        frames: rendered,
    }
}

/// The frames of a real TUM sequence augmented with people (`sg_sim::augment`: `masks.txt`,
/// `annotations.json` and `groundtruth.txt` beside the images). The instance ids are the
/// mask's: `sg_sim::sim::FIRST_PERSON_ID` on a person, 0 ("scene") elsewhere; the poses are the
/// ground truth's at the RGB timestamps; frames without a ground-truth pose or a mask are
/// skipped.
fn tum_frames(dir: &std::path::Path, frames: usize) -> Input {
    let settings_camera = RgbdCameraSettings::tum_freiburg1();
    let sequence = sg_dataset::TumSequence::open_with_settings(dir, &settings_camera)
        .expect("the augmented sequence opens");
    let annotations = sequence
        .annotations()
        .expect("annotations.json reads")
        .expect("annotations.json exists");
    let mut truth: Vec<(f64, nalgebra::Isometry3<f64>)> = sequence
        .groundtruth()
        .expect("groundtruth.txt exists")
        .poses
        .iter()
        .map(|p| (p.timestamp, p.pose))
        .collect();
    truth.sort_by(|a, b| a.0.total_cmp(&b.0));
    let list = std::fs::read_to_string(dir.join("masks.txt")).expect("masks.txt reads");
    let masks: BTreeMap<i64, std::path::PathBuf> = list
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            let t: f64 = f.next()?.parse().ok()?;
            Some(((t * 1e4).round() as i64, dir.join(f.next()?)))
        })
        .collect();
    let person = u16::try_from(sg_sim::sim::FIRST_PERSON_ID).expect("a u16 id");
    let count = if frames > 0 {
        frames.min(sequence.len())
    } else {
        sequence.len()
    };
    let mut out = Vec::with_capacity(count);
    for index in 0..count {
        let f = sequence.load_frame(index).expect("frame loads");
        let Some(pose) = sg_sim::augment::interpolate(&truth, f.timestamp) else {
            continue;
        };
        let Some(mask) = masks
            .get(&((f.timestamp * 1e4).round() as i64))
            .and_then(|p| image::open(p).ok())
            .map(|m| m.to_luma8())
        else {
            continue;
        };
        let instance_ids = mask
            .as_raw()
            .iter()
            .map(|&m| if m > 127 { person } else { 0 })
            .collect();
        let (w, h) = (f.depth.raw.width(), f.depth.raw.height());
        out.push(Frame {
            timestamp: f.timestamp,
            rgb: std::sync::Arc::new(f.rgb),
            depth: DepthImage::new(w, h, f.depth.raw.into_raw()).expect("depth"),
            mask,
            instance_ids,
            world_from_camera: pose,
            detections: annotations.detections_at(f.timestamp).to_vec(),
        });
    }
    let mut class_of = BTreeMap::new();
    class_of.insert(0, "scene".to_string());
    class_of.insert(person, "person".to_string());
    Input {
        name: dir
            .file_name()
            .map_or("tum".into(), |n| n.to_string_lossy().into_owned()),
        settings_camera,
        class_of,
        annotations,
        frames: out,
    }
}

/// What [`diagnose`] runs on.
struct Input {
    name: String,
    settings_camera: RgbdCameraSettings,
    class_of: BTreeMap<u16, String>,
    annotations: Annotations,
    frames: Vec<Frame>,
}

fn diagnose(input: Input, seed: u64, block: usize, dumps: &[usize]) {
    let Input {
        name,
        settings_camera,
        class_of,
        annotations,
        frames: rendered,
    } = input;
    let camera = settings_camera.camera;
    let factor = settings_camera.depth_map_factor;
    let exact = AnnotationDetector::new(annotations, ClassTable::voc()).expect("detector");
    let mut detector = DegradedDetector::new(
        exact,
        DegradeSettings {
            seed,
            ..DegradeSettings::default()
        },
    );
    let classes = detector.classes().clone();
    let mut tracker =
        Tracker::new(TrackerSettings::default(), &settings_camera).expect("tracker builds");
    let mut settings = RejectorSettings::default();
    settings.classifier.mode = RejectionMode::Fused;
    // Measurement overrides of the segmentation: `--set name=value,name=value`.
    let args: Vec<String> = std::env::args().collect();
    if let Some(list) = args
        .iter()
        .position(|a| a == "--set")
        .and_then(|i| args.get(i + 1))
    {
        let seg = &mut settings.segmentation;
        for item in list.split(',') {
            let Some((name, v)) = item.split_once('=') else {
                continue;
            };
            let v: f64 = v.parse().expect("a number");
            match name {
                "max_depth_step" => seg.max_depth_step = v,
                "depth_tolerance" => seg.depth_tolerance = v,
                "near_tolerance" => seg.near_tolerance = v,
                "plane_tolerance" => seg.plane_tolerance = v,
                "plane_ring" => seg.plane_ring = v,
                "margin" => seg.margin = v,
                "hold_frames" => seg.hold_frames = v as u32,
                "limb_reach" => seg.limb_reach = v,
                "max_limb_fraction" => seg.max_limb_fraction = v,
                "max_gap_cells" => seg.max_gap_cells = v as u32,
                "seed_side_margin" => seg.seed_side_margin = v,
                "seed_front" => seg.seed_front = v,
                other => panic!("unknown setting {other}"),
            }
        }
        eprintln!("segmentation {seg:?}");
    }
    let mut rejector = DynamicFeatureRejector::new(settings, camera).expect("rejector");

    let mut score = MaskScore::default();
    let mut blocks: BTreeMap<usize, (MaskScore, Table)> = BTreeMap::new();
    let mut objects: BTreeMap<String, Table> = BTreeMap::new();
    // False negatives: [on object(never: rejected), off object, box, outside] x flow
    // [valid with d < 1, valid with d >= 1 (weighted test kept it), no flow, -].
    let mut false_negatives = Table::default();
    let width = camera.width as usize;
    // Cells of the person boxes: per object [in region, total]; person cells
    // [in region, on a support plane, outside the layer, in the layer but not reached,
    // occluder].
    let mut cells_by_object: BTreeMap<String, [usize; 2]> = BTreeMap::new();
    let mut person_cells = [0usize; 5];
    // Cells of other people in a person's box: [not in region, in region].
    let mut other_person_cells = [0usize; 2];
    // Depth of cells against the layer depth, 10 cm bins from -0.6 to +0.6 m: person cells in
    // the box, and other cells in the region.
    let mut offsets = [[0usize; 13]; 2];
    let segmentation = settings.segmentation;
    let mut box_weights: BTreeMap<String, [usize; 4]> = BTreeMap::new();
    let mut worst_frames: Vec<(usize, usize)> = Vec::new();
    let mut worst_fn: Vec<(usize, usize)> = Vec::new();
    // Kept off-object keypoints without flow in dynamic boxes: [off mask, on mask, silhouette].
    let mut no_flow_kept = [0usize; 3];
    // False negatives inside a segmented person box by why the segmentation missed them
    // [support plane, occluder, outside the layer, in the layer not reached, no depth] and by
    // the third of the box height they lie in (top, middle, bottom).
    let mut fn_causes = [[0usize; 5]; 3];
    // The same causes x the LK partner's distance to the static-world prediction [< 1, 1-3,
    // >= 3 px] (how far the missed person point moved).
    let mut fn_motion = [[0usize; 3]; 5];
    let mut worst_occluder: Vec<(usize, usize)> = Vec::new();
    // Per frame with boxes, the segmentation time of its boxes [these settings, the previous
    // round's: no limbs, one-cell gaps, seeds in the middle half up to 0.15 m in front].
    let time_segmentation = args.iter().any(|a| a == "--time-segmentation");
    let mut segmentation_times: Vec<[f64; 2]> = Vec::new();
    for (index, frame) in rendered.iter().enumerate() {
        let (w, h) = frame.rgb.dimensions();
        let grey = GrayImage::from_interleaved_rgb(w, h, frame.rgb.as_raw(), true).expect("grey");
        let features = tracker.extract(&grey).expect("extract");
        let detections = detector
            .detect(&DetectionInput::new(
                index as u64,
                frame.timestamp,
                &frame.rgb,
            ))
            .unwrap_or_default();
        let outcome = rejector
            .reject_rgbd(
                &grey,
                &frame.depth,
                factor,
                &features.keypoints,
                &detections,
                &classes,
            )
            .expect("reject");
        if outcome.stats.no_previous_frame || index == 0 {
            continue;
        }
        let boxes: Vec<sg_geometry::BoundingBox> = outcome
            .regions
            .iter()
            .filter(|r| r.weight >= 5.0)
            .map(|r| dilate(&r.bbox, segmentation.margin))
            .collect();
        let occluder_before = person_cells[4];
        let mut frame_time = [0.0f64; 2];
        let mut frame_models: Vec<ForegroundModel> = Vec::new();
        for (bi, b) in boxes.iter().enumerate() {
            let others: Vec<_> = boxes
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != bi)
                .map(|(_, o)| *o)
                .collect();
            if time_segmentation {
                // Both settings on the same box, in alternating order.
                let previous = SegmentationSettings {
                    limb_reach: 0.0,
                    max_gap_cells: 1,
                    seed_side_margin: 0.25,
                    seed_front: 0.15,
                    ..segmentation
                };
                let order = if index % 2 == 0 {
                    [(0, &segmentation), (1, &previous)]
                } else {
                    [(1, &previous), (0, &segmentation)]
                };
                for (slot, s) in order {
                    let start = std::time::Instant::now();
                    let m =
                        ForegroundModel::estimate_excluding(b, &others, &frame.depth, factor, s);
                    frame_time[slot] += start.elapsed().as_secs_f64();
                    std::hint::black_box(m);
                }
            }
            let Some(model) = ForegroundModel::estimate_excluding(
                b,
                &others,
                &frame.depth,
                factor,
                &segmentation,
            ) else {
                continue;
            };
            // The box's own person: the visible ground-truth person box overlapping it most.
            let own = frame
                .detections
                .iter()
                .filter(|d| d.class == "person")
                .map(|d| {
                    let g = sg_geometry::BoundingBox::new(d.x, d.y, d.x + d.w, d.y + d.h);
                    (sg_tracking::rejection::segment::iou(b, &g), d.instance_id)
                })
                .max_by(|x, y| x.0.total_cmp(&y.0))
                .and_then(|(_, id)| id)
                .and_then(|id| u16::try_from(id).ok());
            let (x0, x1) = (
                b.x_min.max(0.0).ceil() as u32,
                b.x_max.min(f64::from(w - 1)) as u32,
            );
            let (y0, y1) = (
                b.y_min.max(0.0).ceil() as u32,
                b.y_max.min(f64::from(h - 1)) as u32,
            );
            for y in (y0..=y1).step_by(4) {
                for x in (x0..=x1).step_by(4) {
                    let Some(z) = frame
                        .depth
                        .get(i64::from(x), i64::from(y))
                        .filter(|&d| d > 0)
                        .map(|d| f64::from(d) / factor)
                    else {
                        continue;
                    };
                    let (u, v) = (f64::from(x), f64::from(y));
                    let inside = model.contains(u, v, z);
                    let id = frame.instance_ids[y as usize * width + x as usize];
                    let bin = (((z - model.depth) / 0.1).round() + 6.0).clamp(0.0, 12.0) as usize;
                    if Some(id) == own {
                        offsets[0][bin] += 1;
                    } else if inside {
                        offsets[1][bin] += 1;
                    }
                    if Some(id) == own {
                        let slot = if inside {
                            0
                        } else if model.on_support_plane(u, v, z) {
                            1
                        } else if model.on_occluder(u, v) {
                            4
                        } else if z - model.depth > model.tolerance
                            || model.depth - z > model.near_tolerance
                        {
                            2
                        } else {
                            3
                        };
                        person_cells[slot] += 1;
                    } else if u32::from(id) >= sg_sim::sim::FIRST_PERSON_ID {
                        other_person_cells[usize::from(inside)] += 1;
                    } else {
                        let name = class_of
                            .get(&id)
                            .map_or_else(|| format!("id {id}"), |c| format!("{c} #{id}"));
                        let e = cells_by_object.entry(name).or_default();
                        e[0] += usize::from(inside);
                        e[1] += 1;
                    }
                }
            }
            frame_models.push(model);
        }
        worst_occluder.push((index, person_cells[4] - occluder_before));
        if time_segmentation && !boxes.is_empty() {
            segmentation_times.push(frame_time);
        }
        for (i, k) in features.keypoints.iter().enumerate() {
            let (on, _) = mask_membership(&frame.mask, k.x, k.y);
            let p = nalgebra::Point2::new(k.x, k.y);
            if !on || !outcome.keep[i] {
                continue;
            }
            let Some(model) = frame_models.iter().find(|m| m.bbox.contains(&p)) else {
                continue;
            };
            let third = (((k.y - model.bbox.y_min) / model.bbox.height() * 3.0) as usize).min(2);
            let z = frame
                .depth
                .get(k.x.round() as i64, k.y.round() as i64)
                .filter(|&d| d > 0)
                .map(|d| f64::from(d) / factor);
            let cause = match z {
                None => 4,
                Some(z) if model.on_support_plane(k.x, k.y, z) => 0,
                Some(_) if model.on_occluder(k.x, k.y) => 1,
                Some(z)
                    if z - model.depth > model.tolerance
                        || model.depth - z > model.near_tolerance =>
                {
                    2
                }
                Some(_) => 3,
            };
            fn_causes[third][cause] += 1;
            if let (Some(lk), Some(z)) = (outcome.previous_points[i], z) {
                let point = camera.back_project(&p, z);
                let previous = &rendered[index - 1];
                let in_previous =
                    previous.world_from_camera.inverse() * (frame.world_from_camera * point);
                if let Some(q) = camera.project(&in_previous) {
                    let r = (q - lk).norm();
                    fn_motion[cause][usize::from(r >= 1.0) + usize::from(r >= 3.0)] += 1;
                }
            }
        }
        if dumps.contains(&index) {
            for (suffix, cells) in [("", false), ("-cells", true)] {
                let path = format!("/tmp/diagnose-{name}-{index}{suffix}.png");
                dump(
                    frame,
                    &features.keypoints,
                    &outcome,
                    &boxes,
                    &segmentation,
                    factor,
                    &path,
                    cells,
                );
                eprintln!("wrote {path}");
            }
        }
        let previous = &rendered[index - 1];
        let entry = blocks.entry(index / block).or_default();
        let fp_before = entry.1.total();
        let mut frame_score = MaskScore::default();
        for (i, k) in features.keypoints.iter().enumerate() {
            let kept = outcome.keep[i];
            frame_score.add(
                &frame.mask,
                k.x,
                k.y,
                kept,
                outcome.labels[i],
                outcome.layers.get(i).copied(),
            );
            let (on, near) = mask_membership(&frame.mask, k.x, k.y);
            let p = nalgebra::Point2::new(k.x, k.y);
            let in_region = outcome.regions.iter().any(|r| r.bbox.contains(&p));
            let layer = match outcome.layers.get(i) {
                Some(PointLayer::OnObject) => 0,
                Some(PointLayer::OffObject { .. }) => 1,
                _ if in_region => 2,
                _ => 3,
            };
            if kept && layer == 1 && outcome.distances[i].is_none() {
                no_flow_kept[usize::from(on) + 2 * usize::from(near && !on)] += 1;
            }
            if on && kept {
                let flow = match outcome.distances[i] {
                    Some(d) if d < 1.0 => 0,
                    Some(_) => 1,
                    None => 2,
                };
                false_negatives.add(layer, flow);
            }
            if on || near || kept {
                continue;
            }
            // Residual of the LK partner against the exact static-world prediction.
            let (u, v) = (k.x.round() as i64, k.y.round() as i64);
            let z = frame.depth.get(u, v).filter(|&z| z > 0);
            let residual = match (outcome.previous_points[i], z) {
                (Some(lk), Some(z)) => {
                    let point = camera.back_project(&p, f64::from(z) / factor);
                    let in_previous =
                        previous.world_from_camera.inverse() * (frame.world_from_camera * point);
                    camera.project(&in_previous).map(|q| (q - lk).norm())
                }
                _ => None,
            };
            let slot = match residual {
                Some(r) if r < 1.0 => 0,
                Some(r) if r < 3.0 => 1,
                Some(_) => 2,
                None => 3,
            };
            entry.1.add(layer, slot);
            let id = if u >= 0 && v >= 0 && (u as usize) < width {
                frame
                    .instance_ids
                    .get(v as usize * width + u as usize)
                    .copied()
                    .unwrap_or(0)
            } else {
                0
            };
            let name = class_of
                .get(&id)
                .map_or_else(|| format!("id {id}"), |c| format!("{c} #{id}"));
            objects.entry(name).or_default().add(layer, slot);
            // Box-layer false positives: the weight of the region that rejected them, and the
            // epipolar distance.
            if layer == 2 {
                let weight = outcome
                    .regions
                    .iter()
                    .filter(|r| r.bbox.contains(&p))
                    .map(|r| r.weight)
                    .fold(0.0, f64::max);
                let d = outcome.distances[i].map_or(3, |d| match d {
                    d if d < 0.5 => 0,
                    d if d < 1.0 => 1,
                    _ => 2,
                });
                box_weights.entry(format!("w{weight}")).or_default()[d] += 1;
            }
        }
        score.merge(&frame_score);
        entry.0.merge(&frame_score);
        worst_frames.push((index, entry.1.total() - fp_before));
        if boxes.len() >= persons_in_view(frame) {
            worst_fn.push((index, frame_score.false_negatives));
        }
    }
    worst_frames.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
    worst_frames.truncate(8);
    println!("frames with most false positives (frame, count): {worst_frames:?}");
    worst_occluder.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
    worst_occluder.truncate(8);
    println!("frames with most own-person cells taken as occluders: {worst_occluder:?}");
    worst_fn.sort_by_key(|&(_, n)| std::cmp::Reverse(n));
    worst_fn.truncate(8);
    println!(
        "frames with every person detected and most false negatives (frame, count): {worst_fn:?}"
    );
    println!(
        "\n{} ({} frames): precision {:.3} recall {:.3} (tp {} fp {} fn {})",
        name,
        rendered.len(),
        score.precision(),
        score.recall(),
        score.true_positives,
        score.false_positives,
        score.false_negatives
    );
    println!("false positives per block of {block} frames [on object, off object, box, outside] and residual of the LK partner [<1, 1-3, >=3, n/a]:");
    for (b, (s, t)) in &blocks {
        let residual: Vec<usize> = (0..4).map(|r| t.cells.iter().map(|c| c[r]).sum()).collect();
        println!(
            "  frames {:>4}-{:<4} precision {:.3} recall {:.3} tp {:>6} fp {:>5} by layer {:?} by residual {:?}",
            b * block,
            (b + 1) * block - 1,
            s.precision(),
            s.recall(),
            s.true_positives,
            t.total(),
            t.by_layer(),
            residual
        );
    }
    println!("false positives by object: total, by layer, [layer x residual]:");
    let mut rows: Vec<(&String, &Table)> = objects.iter().collect();
    rows.sort_by_key(|(_, t)| std::cmp::Reverse(t.total()));
    for (name, t) in rows {
        println!(
            "  {:<16} {:>6} {:?} {:?}",
            name,
            t.total(),
            t.by_layer(),
            t.cells
        );
    }
    println!("box-layer false positives by region weight, [d < 0.5, 0.5-1, >= 1, no flow]: {box_weights:?}");
    println!(
        "person-box cells: own person [in region, on support plane, outside layer, in layer not reached, occluder] {:?}; other people [out, in region] {:?}; other objects [in region, total]: {:?}",
        person_cells, other_person_cells, cells_by_object
    );
    println!(
        "cell depth - layer depth, 10 cm bins -0.6..0.6: own person {:?}, others in region {:?}",
        offsets[0], offsets[1]
    );
    println!(
        "kept off-object keypoints without flow [off mask, on mask, silhouette]: {no_flow_kept:?}"
    );
    println!(
        "false negatives in segmented person boxes, top / middle / bottom third x [support plane, occluder, outside layer, in layer not reached, no depth]: {fn_causes:?}"
    );
    println!("  by cause x motion against the static world [< 1, 1-3, >= 3 px]: {fn_motion:?}");
    if !segmentation_times.is_empty() {
        let median = |slot: usize| {
            let mut t: Vec<f64> = segmentation_times.iter().map(|f| f[slot]).collect();
            t.sort_by(f64::total_cmp);
            t[t.len() / 2] * 1e3
        };
        println!(
            "segmentation of a frame's person boxes, median over {} frames: {:.3} ms (previous round's settings {:.3} ms, same boxes, alternating order)",
            segmentation_times.len(),
            median(0),
            median(1)
        );
    }
    println!(
        "false negatives [off object, box, outside] x [d < 1, d >= 1, no flow]: {:?}",
        &false_negatives.cells[1..]
            .iter()
            .map(|r| [r[0], r[1], r[2]])
            .collect::<Vec<_>>()
    );
}

/// Writes the diagnosis image of one frame (see the module docs).
#[allow(clippy::too_many_arguments)]
fn dump(
    frame: &Frame,
    keypoints: &[sg_tracking::KeyPoint],
    outcome: &sg_tracking::rejection::RejectionOutcome,
    boxes: &[sg_geometry::BoundingBox],
    segmentation: &sg_tracking::rejection::SegmentationSettings,
    factor: f64,
    path: &str,
    cells_view: bool,
) {
    let mut image = (*frame.rgb).clone();
    let (w, h) = image.dimensions();
    for (x, y, p) in image.enumerate_pixels_mut() {
        if frame.mask.get_pixel(x, y).0[0] > 127 {
            p.0 = [p.0[0] / 2, p.0[1] / 2, p.0[2] / 2];
        }
    }
    for (bi, b) in boxes.iter().enumerate() {
        let others: Vec<_> = boxes
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != bi)
            .map(|(_, o)| *o)
            .collect();
        let Some(model) =
            ForegroundModel::estimate_excluding(b, &others, &frame.depth, factor, segmentation)
        else {
            continue;
        };
        eprintln!(
            "box {b:?}: depth {:.3}, planes {:?}",
            model.depth, model.planes
        );
        // Head window (top 15% of the central columns): depth in 10 cm bins and instance ids.
        let mut bins: BTreeMap<i64, usize> = BTreeMap::new();
        let mut ids: BTreeMap<u16, usize> = BTreeMap::new();
        let width = w as usize;
        for y in (b.y_min.max(0.0) as u32..(b.y_min + 0.15 * b.height()) as u32).step_by(4) {
            for x in ((b.x_min + 0.25 * b.width()) as u32..(b.x_max - 0.25 * b.width()) as u32)
                .step_by(4)
            {
                if x >= w || y >= h {
                    continue;
                }
                if let Some(d) = frame
                    .depth
                    .get(i64::from(x), i64::from(y))
                    .filter(|&d| d > 0)
                {
                    *bins
                        .entry((f64::from(d) / factor * 10.0) as i64)
                        .or_default() += 1;
                }
                *ids.entry(frame.instance_ids[y as usize * width + x as usize])
                    .or_default() += 1;
            }
        }
        if let Ok(probe) = std::env::var("DIAG_PROBE") {
            let c: Vec<f64> = probe.split(',').filter_map(|v| v.parse().ok()).collect();
            if c.len() == 2 {
                if let Some(z) = frame.depth.get(c[0] as i64, c[1] as i64) {
                    let z = f64::from(z) / factor;
                    let r: Vec<String> = model
                        .planes
                        .iter()
                        .map(|p| format!("{:.4}", p.residual(c[0], c[1], z)))
                        .collect();
                    eprintln!(
                        "  probe ({}, {}) z {z:.3}: plane residuals {r:?}, on support {}, contains {}",
                        c[0],
                        c[1],
                        model.on_support_plane(c[0], c[1], z),
                        model.contains(c[0], c[1], z)
                    );
                }
            }
        }
        eprintln!("  head window: depth bins (dm) {bins:?}, instance ids {ids:?}");
        for (x, y, p) in image.enumerate_pixels_mut() {
            let Some(z) = frame
                .depth
                .get(i64::from(x), i64::from(y))
                .filter(|&d| d > 0)
                .map(|d| f64::from(d) / factor)
            else {
                continue;
            };
            let (u, v) = (f64::from(x), f64::from(y));
            let near_box = u >= b.x_min - segmentation.plane_ring
                && u <= b.x_max + segmentation.plane_ring
                && v >= b.y_min - segmentation.plane_ring
                && v <= b.y_max + segmentation.plane_ring;
            let inside = model.contains(u, v, z);
            let on_mask = frame.mask.get_pixel(x, y).0[0] > 127;
            if cells_view && b.contains(&nalgebra::Point2::new(u, v)) {
                // Person pixels by why they are out of the region; region pixels off the mask.
                p.0 = match (on_mask, inside) {
                    (true, true) => [255, 0, 0],
                    (false, true) => [0, 255, 0],
                    (true, false) if model.on_support_plane(u, v, z) => [0, 0, 255],
                    (true, false) if model.on_occluder(u, v) => [255, 255, 0],
                    (true, false)
                        if z - model.depth > model.tolerance
                            || model.depth - z > model.near_tolerance =>
                    {
                        [255, 0, 255]
                    }
                    (true, false) => [0, 255, 255],
                    (false, false) => [p.0[0] / 3, p.0[1] / 3, p.0[2] / 3],
                };
            } else if inside {
                p.0 = [255, p.0[1] / 2, p.0[2] / 2];
            } else if near_box && model.on_support_plane(u, v, z) {
                p.0 = [p.0[0] / 2, p.0[1] / 2, 255];
            }
        }
        for x in b.x_min.max(0.0) as u32..=(b.x_max.min(f64::from(w - 1)) as u32) {
            for y in [b.y_min, b.y_max] {
                if y >= 0.0 && y < f64::from(h) {
                    image.put_pixel(x, y as u32, image::Rgb([255, 255, 255]));
                }
            }
        }
    }
    for (i, k) in keypoints.iter().enumerate().filter(|_| !cells_view) {
        let (on, near) = mask_membership(&frame.mask, k.x, k.y);
        let colour = match (outcome.layers.get(i), outcome.keep[i]) {
            _ if on && outcome.keep[i] => [0, 255, 255],
            _ if !on && !near && !outcome.keep[i] => [255, 255, 0],
            (Some(PointLayer::OnObject), _) => [255, 0, 0],
            (Some(PointLayer::OffObject { .. }), true) => [0, 120, 255],
            (Some(PointLayer::OffObject { .. }), false) => [255, 0, 255],
            (_, false) => [255, 140, 0],
            (_, true) => [0, 230, 0],
        };
        let (x, y) = (k.x.round() as i64, k.y.round() as i64);
        for d in -2i64..=2 {
            for (xx, yy) in [(x + d, y), (x, y + d)] {
                if xx >= 0 && yy >= 0 && (xx as u32) < w && (yy as u32) < h {
                    image.put_pixel(xx as u32, yy as u32, image::Rgb(colour));
                }
            }
        }
    }
    image.save(path).expect("save the dump");
}

/// Number of people visible in a frame (ground-truth instance ids).
fn persons_in_view(frame: &Frame) -> usize {
    let mut ids: Vec<u16> = frame
        .detections
        .iter()
        .filter(|d| d.class == "person")
        .filter_map(|d| d.instance_id.and_then(|i| u16::try_from(i).ok()))
        .collect();
    ids.dedup();
    ids.len()
}

//! The semantic object map on sg-sim sequences, against the simulator's exact geometry.
//!
//! Keyframes (every 10th frame of the first 300) are fed with their ground-truth poses and the
//! simulator's ground-truth *visible* boxes ([`SimFrame::visible_detections`]: the extent of
//! each object's pixels in the instance render, what a detector reports; the boxes of
//! `annotations.json` are amodal and cover occluded parts too), optionally degraded on a
//! seeded schedule. Mapped objects (confirmed: seen in 2+ keyframes) are related to the
//! ground-truth objects of the same class by nearest centre (within 0.5 m; farther ones are
//! false objects). The truth of a mapped object is the exact world-frame axis-aligned bounds
//! of the object's geometry ([`sg_sim::Simulation::world_object_bounds`]): its centre and
//! size are what an axis-aligned map object of the world frame measures (the axis-aligned hull
//! of the rotated `objects.json` box is larger where the object does not fill its box's
//! corners; the centres differ by at most 4.4 cm, printed by each test).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_detect::{BoundingBox as DetBox, ClassTable, Detection};
use sg_pointcloud::DepthImage;
use sg_semantic::{Keyframe, MapperConfig, ObjectMapper, SemanticObject};
use sg_sim::{ObjectBounds, Preset, SimFrame, SimOptions, Simulation};

const FRAMES: usize = 300;
const KEYFRAME_STEP: usize = 10;
const MATCH_RADIUS: f64 = 0.5;

struct Degradation {
    seed: u64,
    miss: f64,
    jitter_px: f64,
    wrong_class: f64,
}

fn render(preset: Preset, frames: usize) -> (Simulation, Vec<SimFrame>) {
    let options = SimOptions {
        frames: Some(frames),
        seed: 3,
        ..SimOptions::new(preset)
    }
    .with_shared_dir(&sg_testdata::shared_dir());
    let sim = Simulation::new(options).expect("simulation builds");
    let frames = (0..frames)
        .step_by(KEYFRAME_STEP)
        .map(|i| sim.frame(i))
        .collect();
    (sim, frames)
}

fn detections(
    frame: &SimFrame,
    classes: &ClassTable,
    degradation: Option<&Degradation>,
    rng: &mut ChaCha8Rng,
) -> Vec<Detection> {
    let static_classes: Vec<usize> = (0..classes.len())
        .filter(|&i| !classes.is_dynamic(i))
        .collect();
    let mut out = Vec::new();
    for b in &frame.visible_detections() {
        let Some(mut class_id) = classes.id_of(&b.class) else {
            continue;
        };
        let mut bbox = DetBox::new(b.x, b.y, b.w, b.h);
        if let Some(d) = degradation {
            if !classes.is_dynamic(class_id) {
                // One draw of each kind per box, always, so the schedule does not depend on
                // the outcome of the others.
                let missed = rng.random::<f64>() < d.miss;
                let wrong = rng.random::<f64>() < d.wrong_class;
                let other = static_classes[rng.random_range(0..static_classes.len())];
                let jitter: [f64; 4] =
                    std::array::from_fn(|_| rng.random_range(-d.jitter_px..=d.jitter_px));
                if missed {
                    continue;
                }
                if wrong && other != class_id {
                    class_id = other;
                }
                let (x0, y0) = (b.x + jitter[0], b.y + jitter[1]);
                let (x1, y1) = (b.x + b.w + jitter[2], b.y + b.h + jitter[3]);
                bbox = DetBox::new(x0, y0, (x1 - x0).max(0.0), (y1 - y0).max(0.0));
            }
        }
        let label = classes.name(class_id).unwrap_or("unknown").to_string();
        let mut det = Detection::new(class_id, label, b.score as f32, bbox);
        det.instance_id = b.instance_id;
        out.push(det);
    }
    out
}

fn map(
    sim: &Simulation,
    frames: &[SimFrame],
    degradation: Option<&Degradation>,
) -> (Vec<SemanticObject>, ObjectMapper) {
    let classes = ClassTable::voc();
    let mut mapper = ObjectMapper::new(*sim.camera(), 5000.0, classes.clone(), mapper_config())
        .expect("valid mapper");
    let mut rng = ChaCha8Rng::seed_from_u64(degradation.map_or(0, |d| d.seed));
    let mut times = Vec::new();
    for (k, frame) in frames.iter().enumerate() {
        let dets = detections(frame, &classes, degradation, &mut rng);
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
            detections: &dets,
        };
        let start = std::time::Instant::now();
        mapper.process_keyframe(&keyframe).expect("keyframe fits");
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    eprintln!(
        "mapping time per keyframe (test profile): median {:.1} ms over {} keyframes",
        median(&mut times),
        times.len()
    );
    let confirmed = mapper.database().confirmed().cloned().collect();
    (confirmed, mapper)
}

fn mapper_config() -> MapperConfig {
    let mut config = MapperConfig::default();
    if std::env::var("SG_SEMANTIC_EXTENT").as_deref() == Ok("crop") {
        config.extractor.extent = sg_semantic::ExtentSource::Crop;
    }
    config
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

struct Evaluation {
    /// (gt object, keyframes annotated, mapped objects related to it)
    per_gt: Vec<(ObjectBounds, usize, Vec<SemanticObject>)>,
    false_objects: Vec<SemanticObject>,
}

fn evaluate(sim: &Simulation, frames: &[SimFrame], mapped: &[SemanticObject]) -> Evaluation {
    let gt = sim.world_object_bounds();
    let mut per_gt: Vec<(ObjectBounds, usize, Vec<SemanticObject>)> = gt
        .iter()
        .map(|o| {
            let seen = frames
                .iter()
                .filter(|f| {
                    f.detections
                        .iter()
                        .any(|d| d.instance_id == Some(o.instance_id))
                })
                .count();
            (o.clone(), seen, Vec::new())
        })
        .collect();
    for (g, o) in gt.iter().zip(sim.world_objects()) {
        eprintln!(
            "{:>12} #{:<3} geometry bounds centre {:?} size {:?}; box centre {:.3} m away",
            g.class,
            g.instance_id,
            g.centre().map(|s| (s * 1000.0).round() / 1000.0),
            g.size().map(|s| (s * 1000.0).round() / 1000.0),
            dist(&g.centre(), &o.centre)
        );
    }
    let mut false_objects = Vec::new();
    for m in mapped {
        let nearest = per_gt
            .iter_mut()
            .filter(|(g, _, _)| g.class == m.class)
            .map(|entry| (dist(&entry.0.centre(), &m.centre), entry))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match nearest {
            Some((d, entry)) if d < MATCH_RADIUS => entry.2.push(m.clone()),
            _ => false_objects.push(m.clone()),
        }
    }
    for (g, seen, ms) in &per_gt {
        for m in ms {
            let e = g.size();
            eprintln!(
                "{:>12} #{:<3} gt {:?} seen {seen:>2}: centre err {:.3} m, size {:?} vs gt {:?} (obs {})",
                g.class,
                g.instance_id,
                g.centre().map(|s| (s * 100.0).round() / 100.0),
                dist(&g.centre(), &m.centre),
                m.size.map(|s| (s * 100.0).round() / 100.0),
                e.map(|s| (s * 100.0).round() / 100.0),
                m.observations
            );
        }
        if ms.is_empty() {
            eprintln!(
                "{:>12} #{:<3} seen {seen:>2}: not mapped",
                g.class, g.instance_id
            );
        }
    }
    for f in &false_objects {
        eprintln!(
            "false object: {} at {:?} (obs {})",
            f.class, f.centre, f.observations
        );
    }
    Evaluation {
        per_gt,
        false_objects,
    }
}

/// The accuracy checks of the issue on one undegraded sequence.
fn check_accuracy(preset: Preset) {
    let (sim, frames) = render(preset, FRAMES);
    let (mapped, mapper) = map(&sim, &frames, None);
    eprintln!("{preset:?}: {:?}", mapper.stats());
    let eval = evaluate(&sim, &frames, &mapped);
    assert!(
        mapped.iter().all(|o| o.class != "person"),
        "a person became an object"
    );
    let mut centre_errors = Vec::new();
    let mut size_errors = Vec::new();
    // Objects seen in 3+ keyframes that are not mapped exactly once (reported after the
    // error statistics of the others).
    let mut not_once = Vec::new();
    for (g, seen, ms) in &eval.per_gt {
        if *seen < 3 {
            continue;
        }
        if ms.len() != 1 {
            not_once.push(format!(
                "{} #{} seen in {seen} keyframes is mapped {} times",
                g.class,
                g.instance_id,
                ms.len()
            ));
            continue;
        }
        let e = g.size();
        centre_errors.push(dist(&g.centre(), &ms[0].centre));
        size_errors.push(dist(&e, &ms[0].size));
    }
    assert!(
        !centre_errors.is_empty(),
        "no object visible in 3 keyframes is mapped once"
    );
    let max_centre = centre_errors.iter().copied().fold(0.0, f64::max);
    let median_centre = median(&mut centre_errors);
    let median_size = median(&mut size_errors);
    eprintln!(
        "{preset:?}: {} objects mapped once; centre error median {median_centre:.3} m, max \
         {max_centre:.3} m; size error median {median_size:.3} m; false objects {}; {not_once:?}",
        size_errors.len(),
        eval.false_objects.len()
    );
    assert!(not_once.is_empty(), "{not_once:?}");
    assert!(
        median_centre <= 0.05,
        "median centre error {median_centre:.3} m"
    );
    assert!(max_centre <= 0.10, "max centre error {max_centre:.3} m");
    assert!(median_size <= 0.10, "median size error {median_size:.3} m");
    assert!(
        eval.false_objects.is_empty(),
        "false objects on exact input"
    );
}

fn check_degraded(preset: Preset) {
    let (sim, frames) = render(preset, FRAMES);
    let degradation = Degradation {
        seed: 17,
        miss: 0.10,
        jitter_px: 5.0,
        wrong_class: 0.05,
    };
    let (mapped, mapper) = map(&sim, &frames, Some(&degradation));
    eprintln!("{preset:?} degraded: {:?}", mapper.stats());
    let eval = evaluate(&sim, &frames, &mapped);
    assert!(
        mapped.iter().all(|o| o.class != "person"),
        "a person became an object"
    );
    for (g, _, ms) in &eval.per_gt {
        assert!(
            ms.len() <= 1,
            "{} #{} mapped {} times",
            g.class,
            g.instance_id,
            ms.len()
        );
    }
    assert!(
        eval.false_objects.len() <= 1,
        "{} false objects",
        eval.false_objects.len()
    );
}

/// Always run (fast): people are detected, masked and never mapped; the map survives a JSON
/// round trip.
#[test]
fn walking_people_are_masked_not_mapped_and_the_map_round_trips() {
    let (sim, frames) = render(Preset::WalkingXyz, 60);
    let (mapped, mapper) = map(&sim, &frames, None);
    let stats = mapper.stats();
    eprintln!("{stats:?}");
    assert!(stats.dynamic_detections > 0, "the sequence shows people");
    assert!(stats.observations > 0);
    assert!(mapper
        .database()
        .objects()
        .iter()
        .all(|o| o.class != "person"));
    assert!(!mapped.is_empty());
    let dir = sg_testdata::scratch_dir("sg-semantic-walking");
    let path = dir.join("objects.json");
    mapper.database().save(&path).expect("writes");
    let back = sg_semantic::ObjectDatabase::load(&path, Default::default()).expect("reads");
    assert_eq!(back.objects(), mapper.database().objects());
}

#[test]
#[ignore = "accuracy target not met yet (see the crate README, Status)"]
fn static_sequence_objects_match_ground_truth() {
    check_accuracy(Preset::Static);
}

#[test]
#[ignore = "accuracy target not met yet (see the crate README, Status)"]
fn walking_xyz_objects_match_ground_truth_and_people_are_not_objects() {
    check_accuracy(Preset::WalkingXyz);
}

#[test]
fn degraded_detections_give_no_duplicates_static() {
    check_degraded(Preset::Static);
}

#[test]
fn degraded_detections_give_no_duplicates_walking_xyz() {
    check_degraded(Preset::WalkingXyz);
}

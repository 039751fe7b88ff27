//! Diagnoses the rejection stage against sg-sim's person masks: for keypoints on and off the
//! masks, inside and outside the (degraded) person boxes, the distribution of epipolar
//! distances and labels, mode `sg`.
//!
//! ```text
//! cargo run --release -p sg-tracking --example rejection_diagnose -- [preset] [frames]
//! ```

use sg_detect::DetectionInput;
use sg_geometry::{FeatureLabel, PointLayer, RejectionMode};
use sg_sim::Preset;
use sg_tracking::rejection::{DynamicFeatureRejector, RejectorSettings};
use sg_tracking::{GrayImage, Tracker, TrackerSettings};

#[path = "../tests/common/sim_source.rs"]
mod sim_source;
use sim_source::SimSource;

#[derive(Default, Debug)]
struct Bucket {
    count: usize,
    no_flow: usize,
    d_lt_02: usize,
    d_02_1: usize,
    d_gt_1: usize,
    rejected: usize,
}

impl Bucket {
    fn add(&mut self, d: Option<f64>, label: FeatureLabel) {
        self.count += 1;
        match d {
            None => self.no_flow += 1,
            Some(d) if d < 0.2 => self.d_lt_02 += 1,
            Some(d) if d < 1.0 => self.d_02_1 += 1,
            Some(_) => self.d_gt_1 += 1,
        }
        if label == FeatureLabel::Dynamic {
            self.rejected += 1;
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset = args
        .get(1)
        .and_then(|n| n.parse::<Preset>().ok())
        .unwrap_or(Preset::WalkingXyz);
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(150);
    let source = SimSource::render(preset, frames, 3);
    let mut detector = source.detector(11);
    let classes = detector.classes().clone();
    let mut tracker =
        Tracker::new(TrackerSettings::default(), &source.camera).expect("tracker builds");
    let mut settings = RejectorSettings::default();
    settings.classifier.mode = RejectionMode::Fused;
    let mut rejector =
        DynamicFeatureRejector::new(settings, source.camera.camera).expect("rejector");
    // [on_mask][in_box]
    let mut buckets: [[Bucket; 2]; 2] = Default::default();
    // Residual of the LK partner against the ground-truth static-world prediction, px:
    // [on_mask] -> [<1, 1-3, >=3, no depth/flow]
    let mut residuals = [[0usize; 4]; 2];
    // Off-mask rejected keypoints: [in box][mask pixel within 10 px]
    let mut false_positive_near = [[0usize; 2]; 2];
    // Off-mask, off-silhouette rejected keypoints by layer: [on object, off object, box/none]
    let mut false_positive_layer = [0usize; 3];
    let camera = source.camera.camera;
    let factor = source.camera.depth_map_factor;
    let pose_at = |t: f64| source.groundtruth.nearest(t, 1e-3).map(|p| p.pose);
    for (index, frame) in source.frames.iter().enumerate() {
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
                source.camera.depth_map_factor,
                &features.keypoints,
                &detections,
                &classes,
            )
            .expect("reject");
        if outcome.stats.no_previous_frame {
            continue;
        }
        if std::env::var("DIAG_DUMP_FRAME")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            == Some(index)
        {
            let image =
                sg_tracking::rejection::draw_rejection(&frame.rgb, &features.keypoints, &outcome);
            image.save("/tmp/diag-frame.png").expect("save");
            if let Some(mask) = &frame.dynamic_mask {
                mask.save("/tmp/diag-mask.png").expect("save");
            }
        }
        let Some(mask) = &frame.dynamic_mask else {
            continue;
        };
        for (i, k) in features.keypoints.iter().enumerate() {
            let on_mask = mask
                .get_pixel_checked(k.x.round() as u32, k.y.round() as u32)
                .is_some_and(|p| p.0[0] > 127);
            let in_box = outcome
                .regions
                .iter()
                .any(|r| r.bbox.contains(&nalgebra::Point2::new(k.x, k.y)));
            buckets[usize::from(on_mask)][usize::from(in_box)]
                .add(outcome.distances[i], outcome.labels[i]);
            if !on_mask && outcome.labels[i] == FeatureLabel::Dynamic {
                let (cx, cy) = (k.x.round() as i64, k.y.round() as i64);
                let near = (-3..=3).any(|dy| {
                    (-3..=3).any(|dx| {
                        let (x, y) = (cx + dx, cy + dy);
                        x >= 0
                            && y >= 0
                            && mask
                                .get_pixel_checked(x as u32, y as u32)
                                .is_some_and(|p| p.0[0] > 127)
                    })
                });
                false_positive_near[usize::from(in_box)][usize::from(near)] += 1;
                if !near {
                    let slot = match outcome.layers.get(i) {
                        Some(PointLayer::OnObject) => 0,
                        Some(PointLayer::OffObject { .. }) => 1,
                        _ => 2,
                    };
                    false_positive_layer[slot] += 1;
                }
            }
            let previous_pose = index
                .checked_sub(1)
                .and_then(|p| pose_at(source.frames[p].timestamp));
            let residual = match (
                outcome.previous_points[i],
                frame.depth.get(k.x.round() as i64, k.y.round() as i64),
                pose_at(frame.timestamp),
                previous_pose,
            ) {
                (Some(lk), Some(z), Some(world_from_current), Some(world_from_previous))
                    if z > 0 =>
                {
                    let point = camera
                        .back_project(&nalgebra::Point2::new(k.x, k.y), f64::from(z) / factor);
                    let in_previous = world_from_previous.inverse() * (world_from_current * point);
                    camera.project(&in_previous).map(|p| (p - lk).norm())
                }
                _ => None,
            };
            let slot = match residual {
                Some(r) if r < 1.0 => 0,
                Some(r) if r < 3.0 => 1,
                Some(_) => 2,
                None => 3,
            };
            residuals[usize::from(on_mask)][slot] += 1;
        }
    }
    println!("GT static-world residual of the LK partner [<1, 1-3, >=3, n/a] px:");
    println!("  on mask  {:?}", residuals[1]);
    println!("  off mask {:?}", residuals[0]);
    println!(
        "false positives [far, within 3 px of a person pixel]: in box {:?}, outside {:?}",
        false_positive_near[1], false_positive_near[0]
    );
    println!("false positives off the silhouette by layer [on object, off object, box]: {false_positive_layer:?}");
    for (m, name_m) in [(1, "on mask"), (0, "off mask")] {
        for (b, name_b) in [(1, "in box"), (0, "outside boxes")] {
            println!("{name_m:9} {name_b:14} {:?}", buckets[m][b]);
        }
    }
}

//! Our pyramidal LK ([`sg_tracking::rejection::lk`]) and OpenCV's `calcOpticalFlowPyrLK`
//! side by side on the same fr1_xyz frame pairs and the same ORB keypoints (21x21, 3 levels,
//! 30 iterations, epsilon 0.01): median time of the pyramid build and of the tracking, OpenCV
//! with its thread pool (2 threads here) and with one thread, and how far the tracks differ.
//!
//! ```text
//! cargo run --release -p sg-tracking --example lk_versus_opencv -- [frames (100)]
//! ```

use std::time::{Duration, Instant};

use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use sg_dataset::TumSequence;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::rejection::lk::{self, LkPyramid, LkSettings};
use sg_tracking::{FeatureExtractor, GrayImage, OrbExtractor, OrbSettings};

fn median(mut v: Vec<Duration>) -> f64 {
    v.sort();
    v.get(v.len() / 2).map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// OpenCV's result for one frame: its pyramid, the tracks, their status, the pyramid's and the
/// tracking's time.
type OpencvFlow = (Vector<Mat>, Vector<Point2f>, Vector<u8>, Duration, Duration);

/// OpenCV: pyramid of `grey` (with derivatives) and the LK of `points` into `previous`.
fn opencv_lk(
    grey: &GrayImage,
    previous: &Vector<Mat>,
    points: &Vector<Point2f>,
) -> opencv::Result<OpencvFlow> {
    let start = Instant::now();
    let image =
        Mat::new_rows_cols_with_data(grey.height() as i32, grey.width() as i32, grey.data())?;
    let mut levels = Vector::<Mat>::new();
    opencv::video::build_optical_flow_pyramid(
        &image,
        &mut levels,
        Size::new(21, 21),
        2,
        true,
        opencv::core::BORDER_REFLECT_101,
        opencv::core::BORDER_CONSTANT,
        false,
    )?;
    let pyramid_time = start.elapsed();
    let start = Instant::now();
    let (mut tracked, mut status, mut errors) =
        (Vector::new(), Vector::new(), Vector::<f32>::new());
    if !previous.is_empty() {
        opencv::video::calc_optical_flow_pyr_lk(
            &levels,
            previous,
            points,
            &mut tracked,
            &mut status,
            &mut errors,
            Size::new(21, 21),
            2,
            TermCriteria::new(
                TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
                30,
                0.01,
            )?,
            0,
            1e-4,
        )?;
    }
    Ok((levels, tracked, status, pyramid_time, start.elapsed()))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let camera = RgbdCameraSettings::tum_freiburg1();
    let sequence =
        TumSequence::open_with_settings(sg_testdata::require("data/tum/fr1_xyz"), &camera)?;
    let mut extractor = OrbExtractor::new(OrbSettings::default())?;
    let settings = LkSettings::default();
    let default_threads = opencv::core::get_num_threads()?;
    let (mut ours_pyramid, mut ours_track, mut ours_parallel) = (vec![], vec![], vec![]);
    let (mut cv_pyramid, mut cv_track) = (vec![], vec![]);
    let (mut cv1_pyramid, mut cv1_track) = (vec![], vec![]);
    let (mut differences, mut status_differ, mut total) = (Vec::new(), 0usize, 0usize);
    let mut previous_ours: Option<LkPyramid> = None;
    let mut spare: Option<LkPyramid> = None;
    let mut previous_cv = Vector::<Mat>::new();
    for index in 0..frames.min(sequence.len()) {
        let frame = sequence.load_frame(index)?;
        let (w, h) = frame.rgb.dimensions();
        let grey = GrayImage::from_interleaved_rgb(w, h, frame.rgb.as_raw(), true)?;
        let keypoints = extractor.extract(&grey)?.keypoints;
        let points: Vec<[f32; 2]> = keypoints.iter().map(|k| [k.x as f32, k.y as f32]).collect();
        let cv_points: Vector<Point2f> = points.iter().map(|p| Point2f::new(p[0], p[1])).collect();

        // The buffers of the pyramid before the previous one are reused, as the rejector does.
        let start = Instant::now();
        let pyramid = match spare.take() {
            Some(mut p) => {
                p.rebuild(&grey, &settings);
                p
            }
            None => LkPyramid::build(&grey, &settings),
        };
        let built = start.elapsed();
        let start = Instant::now();
        let ours = previous_ours
            .as_ref()
            .map(|previous| lk::track(&settings, &pyramid, previous, &points));
        let tracked = start.elapsed();
        let start = Instant::now();
        let parallel = previous_ours
            .as_ref()
            .map(|previous| lk::track_parallel(&settings, &pyramid, previous, &points, 2));
        let tracked_parallel = start.elapsed();
        assert_eq!(parallel, ours, "the split changes nothing");

        opencv::core::set_num_threads(1)?;
        let (_, _, _, p1, t1) = opencv_lk(&grey, &previous_cv, &cv_points)?;
        opencv::core::set_num_threads(default_threads)?;
        let (levels, cv_tracked, cv_status, p2, t2) = opencv_lk(&grey, &previous_cv, &cv_points)?;
        if let Some(ours) = ours {
            ours_pyramid.push(built);
            ours_track.push(tracked);
            ours_parallel.push(tracked_parallel);
            cv1_pyramid.push(p1);
            cv1_track.push(t1);
            cv_pyramid.push(p2);
            cv_track.push(t2);
            for (k, t) in ours.iter().enumerate() {
                total += 1;
                let found = cv_status.get(k)? != 0;
                if found != t.found {
                    status_differ += 1;
                } else if found {
                    let p = cv_tracked.get(k)?;
                    differences.push(
                        ((p.x - t.position[0]).powi(2) + (p.y - t.position[1]).powi(2)).sqrt(),
                    );
                }
            }
        }
        spare = previous_ours.replace(pyramid);
        previous_cv = levels;
    }
    differences.sort_by(f32::total_cmp);
    let quantile = |q: f64| {
        differences
            .get(((differences.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(f32::NAN)
    };
    let within = |d: f32| {
        differences.iter().filter(|x| **x < d).count() as f64 / differences.len().max(1) as f64
    };
    println!(
        "fr1_xyz, {} frame pairs, {} tracks (ORB keypoints, 21x21, 3 levels, 30 it, eps 0.01)",
        ours_track.len(),
        total
    );
    println!(
        "median ms   pyramid  track  total\nours (1 thread)    {:.2}  {:.2}  {:.2}\nours (2 threads)   {:.2}  {:.2}  {:.2}\nOpenCV 1 thread    {:.2}  {:.2}  {:.2}\nOpenCV {default_threads} threads    {:.2}  {:.2}  {:.2}",
        median(ours_pyramid.clone()),
        median(ours_track.clone()),
        median(ours_pyramid.iter().zip(&ours_track).map(|(a, b)| *a + *b).collect()),
        median(ours_pyramid.clone()),
        median(ours_parallel.clone()),
        median(ours_pyramid.iter().zip(&ours_parallel).map(|(a, b)| *a + *b).collect()),
        median(cv1_pyramid.clone()),
        median(cv1_track.clone()),
        median(cv1_pyramid.iter().zip(&cv1_track).map(|(a, b)| *a + *b).collect()),
        median(cv_pyramid.clone()),
        median(cv_track.clone()),
        median(cv_pyramid.iter().zip(&cv_track).map(|(a, b)| *a + *b).collect()),
    );
    println!(
        "status differs on {status_differ} of {total} tracks; position difference where both found: median {:.4} px, 99th percentile {:.4} px, within 0.01 px {:.4}, within 0.05 px {:.4}",
        quantile(0.5),
        quantile(0.99),
        within(0.01),
        within(0.05)
    );
    Ok(())
}

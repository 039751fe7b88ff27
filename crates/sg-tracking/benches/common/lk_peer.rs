//! The one LK comparison with OpenCV, shared by `benches/rejection.rs` (`lk_alone`) and
//! `examples/lk_versus_opencv.rs` so that both time the same work on the same input:
//!
//! - input: the fr1_xyz frame pairs `(k - 1, k)` for `k` in [`PAIR_FRAMES`] (associated RGB
//!   frames, grey by the same conversion), the 1000 ORB keypoints of frame `k` (this crate's
//!   extractor, default settings) tracked from frame `k` into frame `k - 1`;
//! - parameters: 21x21 window, `maxLevel` 2 (3 levels), 30 iterations, epsilon 0.01, minimum
//!   eigenvalue 1e-4, no initial flow;
//! - work per call, for both: the pyramid of frame `k` (with the derivatives the tracker needs)
//!   and the tracking of every point into frame `k - 1`'s pyramid, which is built beforehand
//!   (the rejection stage keeps the previous frame's pyramid); buffers are reused between
//!   calls, as the stage reuses them;
//! - threads: OpenCV's pool set to the given count with `cv::setNumThreads`, ours split over
//!   the same count ([`lk::track_parallel`]).

#![allow(dead_code)] // each user calls a part

use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use sg_dataset::TumSequence;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::rejection::lk::{self, LkPyramid, LkSettings, LkTrack};
use sg_tracking::{FeatureExtractor, GrayImage, OrbExtractor, OrbSettings};

/// The current frames of the pairs: spread over the sequence (slow and faster motion).
pub const PAIR_FRAMES: [usize; 8] = [1, 41, 81, 121, 161, 201, 241, 281];

/// One pair with both sides' pyramids of the previous frame built.
pub struct LkPair {
    pub previous: GrayImage,
    pub current: GrayImage,
    /// Frame `k`'s ORB keypoints, pixels.
    pub points: Vec<[f32; 2]>,
    pub opencv_points: Vector<Point2f>,
    pub sg_previous: LkPyramid,
    pub opencv_previous: Vector<Mat>,
}

/// A one-line statement of what is compared, for the outputs.
pub fn describe() -> String {
    format!(
        "same input and work for both: fr1_xyz pairs (k-1, k), k in {PAIR_FRAMES:?}, 1000 ORB \
         keypoints of k tracked into k-1; per call the pyramid of k plus the tracking (k-1's \
         pyramid built beforehand); 21x21, 3 levels, 30 it, eps 0.01, min eigen 1e-4"
    )
}

fn grey_of(sequence: &TumSequence, index: usize) -> GrayImage {
    let frame = sequence.load_frame(index).expect("readable frame");
    let (w, h) = frame.rgb.dimensions();
    GrayImage::from_interleaved_rgb(w, h, frame.rgb.as_raw(), true).expect("grey")
}

fn grey_mat(image: &GrayImage) -> opencv::boxed_ref::BoxedRef<'_, Mat> {
    Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.data())
        .expect("mat")
}

/// OpenCV's pyramid (with derivatives) of `image`, as `calcOpticalFlowPyrLK` takes it.
pub fn opencv_pyramid(image: &GrayImage, pyramid: &mut Vector<Mat>) {
    opencv::video::build_optical_flow_pyramid(
        &grey_mat(image),
        pyramid,
        Size::new(21, 21),
        2,
        true,
        opencv::core::BORDER_REFLECT_101,
        opencv::core::BORDER_CONSTANT,
        true,
    )
    .expect("pyramid");
}

/// The pairs of [`PAIR_FRAMES`].
pub fn load_pairs() -> Vec<LkPair> {
    let camera = RgbdCameraSettings::tum_freiburg1();
    let sequence =
        TumSequence::open_with_settings(sg_testdata::require("data/tum/fr1_xyz"), &camera)
            .expect("fr1_xyz");
    let mut extractor = OrbExtractor::new(OrbSettings::default()).expect("extractor");
    let settings = LkSettings::default();
    PAIR_FRAMES
        .iter()
        .map(|&k| {
            let previous = grey_of(&sequence, k - 1);
            let current = grey_of(&sequence, k);
            let keypoints = extractor.extract(&current).expect("extract").keypoints;
            let points: Vec<[f32; 2]> =
                keypoints.iter().map(|p| [p.x as f32, p.y as f32]).collect();
            let mut opencv_previous = Vector::new();
            opencv_pyramid(&previous, &mut opencv_previous);
            LkPair {
                sg_previous: LkPyramid::build(&previous, &settings),
                opencv_points: points.iter().map(|p| Point2f::new(p[0], p[1])).collect(),
                points,
                previous,
                current,
                opencv_previous,
            }
        })
        .collect()
}

/// Reused buffers of one side.
pub struct Scratch {
    pub sg_pyramid: LkPyramid,
    pub opencv_pyramid: Vector<Mat>,
    pub tracked: Vector<Point2f>,
    pub status: Vector<u8>,
    pub errors: Vector<f32>,
}

impl Scratch {
    pub fn new(pairs: &[LkPair]) -> Self {
        let mut opencv = Vector::new();
        opencv_pyramid(&pairs[0].current, &mut opencv);
        Self {
            sg_pyramid: LkPyramid::build(&pairs[0].current, &LkSettings::default()),
            opencv_pyramid: opencv,
            tracked: Vector::new(),
            status: Vector::new(),
            errors: Vector::new(),
        }
    }
}

/// Ours: the pyramid of the current frame and the tracks, on `threads` threads.
pub fn sg_step(pair: &LkPair, scratch: &mut Scratch, threads: usize) -> Vec<LkTrack> {
    let settings = LkSettings::default();
    scratch.sg_pyramid.rebuild(&pair.current, &settings);
    lk::track_parallel(
        &settings,
        &scratch.sg_pyramid,
        &pair.sg_previous,
        &pair.points,
        threads,
    )
}

/// OpenCV: the same, with its pool at `threads` threads (set by the caller with
/// [`set_opencv_threads`]).
pub fn opencv_step(pair: &LkPair, scratch: &mut Scratch) -> usize {
    opencv_pyramid(&pair.current, &mut scratch.opencv_pyramid);
    opencv::video::calc_optical_flow_pyr_lk(
        &scratch.opencv_pyramid,
        &pair.opencv_previous,
        &pair.opencv_points,
        &mut scratch.tracked,
        &mut scratch.status,
        &mut scratch.errors,
        Size::new(21, 21),
        2,
        TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            30,
            0.01,
        )
        .expect("criteria"),
        0,
        1e-4,
    )
    .expect("lk");
    scratch.tracked.len()
}

/// Sets OpenCV's thread pool size.
pub fn set_opencv_threads(threads: usize) {
    opencv::core::set_num_threads(threads as i32).expect("setNumThreads");
}

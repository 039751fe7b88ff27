//! Our pyramidal LK ([`sg_tracking::rejection::lk`]) and OpenCV's `calcOpticalFlowPyrLK`.
//!
//! First the timing, the same measurement as `cargo bench --bench rejection -- lk_alone`
//! (`benches/common/lk_peer.rs`, shared: the same pairs, keypoints, parameters and work, 1 and
//! 2 threads on both sides), here as medians of `rounds` rounds over the pairs, the two sides
//! alternating in order. Then, on the consecutive pairs of the first `frames` frames (same ORB
//! keypoints, 21x21, 3 levels, 30 iterations, epsilon 0.01), how far the tracks differ.
//!
//! Also with an initial flow (OpenCV's `OPTFLOW_USE_INITIAL_FLOW`, [`lk::track_from`]): the
//! guess of each pair is the affine motion ([`FlowMotion`], as the rejection stage fits it)
//! of our zero-guess tracks of the pair before; printed: the time of both variants, the mean
//! Gauss-Newton steps per track and level, how far the guessed tracks are from the zero-guess
//! ones, and from OpenCV's with the same initial flow. Last, the rejection stage's guesses
//! ([`track_guided`]): zero, `sampled` with 2 levels, `sampled` with 1, timed on one thread in
//! rotating order on each pair.
//!
//! ```text
//! cargo run --release -p sg-tracking --example lk_versus_opencv -- [frames (100)] [rounds (10)]
//! ```

#[path = "../benches/common/lk_peer.rs"]
mod lk_peer;

use std::time::{Duration, Instant};

use opencv::core::{Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use sg_dataset::TumSequence;
use sg_geometry::RgbdCameraSettings;
use sg_tracking::rejection::lk::{self, LkPyramid, LkSettings, LkTrack};
use sg_tracking::rejection::{track_guided, FlowGuess, FlowMotion, RejectorSettings};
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
    initial: Option<&Vector<Point2f>>,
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
    let (mut tracked, mut status, mut errors) = (
        initial.cloned().unwrap_or_default(),
        Vector::new(),
        Vector::<f32>::new(),
    );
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
            if initial.is_some() {
                opencv::video::OPTFLOW_USE_INITIAL_FLOW
            } else {
                0
            },
            1e-4,
        )?;
    }
    Ok((levels, tracked, status, pyramid_time, start.elapsed()))
}

/// The timing of `lk_peer`: median ms per call of ours and OpenCV's at each thread count.
fn peer_timing(rounds: usize) {
    let pairs = lk_peer::load_pairs();
    let mut scratch = lk_peer::Scratch::new(&pairs);
    let default_threads = opencv::core::get_num_threads().map_or(1, |t| t.max(1) as usize);
    println!("LK timing, {}", lk_peer::describe());
    println!(
        "{} calls per side and thread count; median ms per call (pyramid of k + tracking)",
        rounds * pairs.len()
    );
    println!("threads  ours   OpenCV  OpenCV/ours");
    for threads in [1usize, 2] {
        lk_peer::set_opencv_threads(threads);
        let (mut ours, mut theirs) = (vec![], vec![]);
        for round in 0..rounds {
            for (index, pair) in pairs.iter().enumerate() {
                for ours_first in [(round + index) % 2 == 0, (round + index) % 2 != 0] {
                    let start = Instant::now();
                    if ours_first {
                        std::hint::black_box(lk_peer::sg_step(pair, &mut scratch, threads));
                        ours.push(start.elapsed());
                    } else {
                        std::hint::black_box(lk_peer::opencv_step(pair, &mut scratch));
                        theirs.push(start.elapsed());
                    }
                }
            }
        }
        let (a, b) = (median(ours), median(theirs));
        println!("{threads}        {a:.2}   {b:.2}   {:.2}", b / a);
    }
    lk_peer::set_opencv_threads(default_threads);
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let rounds: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    peer_timing(rounds);
    let camera = RgbdCameraSettings::tum_freiburg1();
    let sequence =
        TumSequence::open_with_settings(sg_testdata::require("data/tum/fr1_xyz"), &camera)?;
    let mut extractor = OrbExtractor::new(OrbSettings::default())?;
    let settings = LkSettings::default();
    let (mut ours_track, mut ours_parallel) = (vec![], vec![]);
    let (mut differences, mut status_differ, mut total) = (Vec::new(), 0usize, 0usize);
    let mut previous_ours: Option<LkPyramid> = None;
    let mut spare: Option<LkPyramid> = None;
    let mut previous_cv = Vector::<Mat>::new();
    // The initial flow: the motion of the previous pair's tracks.
    let mut motion: Option<FlowMotion> = None;
    let (mut guessed_track, mut guessed_parallel) = (vec![], vec![]);
    let (mut zero_steps, mut guessed_steps, mut step_tracks) =
        ([0usize; lk::STEP_LEVELS], [0usize; lk::STEP_LEVELS], 0usize);
    let (mut guess_differences, mut guess_status_differ, mut guessed_pairs) =
        (Vec::new(), 0usize, 0usize);
    let (mut cv_guess_differences, mut cv_guess_status_differ) = (Vec::new(), 0usize);
    let mut fewer_time: [Vec<Duration>; 2] = [vec![], vec![]];
    let mut fewer_steps = [[0usize; lk::STEP_LEVELS]; 2];
    let mut fewer_status = [0usize; 2];
    let mut fewer_differences: [Vec<f32>; 2] = [vec![], vec![]];
    let mut exact_steps = [0usize; lk::STEP_LEVELS];
    let mut paired_zero = vec![];
    // Rejection-stage variants: zero, sampled/1, sampled/0.
    let variants: [(FlowGuess, i32); 3] = [
        (FlowGuess::Zero, 2),
        (FlowGuess::Sampled, 1),
        (FlowGuess::Sampled, 0),
    ];
    let mut variant_time: [Vec<Duration>; 3] = Default::default();
    let mut variant_steps = [[0usize; lk::STEP_LEVELS]; 3];
    let mut variant_retracked = [0usize; 3];
    let mut variant_differences: [Vec<f32>; 3] = Default::default();
    let mut variant_status = [0usize; 3];
    let mut variant_tracks = 0usize;
    for index in 0..frames.min(sequence.len()) {
        let frame = sequence.load_frame(index)?;
        let (w, h) = frame.rgb.dimensions();
        let grey = GrayImage::from_interleaved_rgb(w, h, frame.rgb.as_raw(), true)?;
        let keypoints = extractor.extract(&grey)?.keypoints;
        let points: Vec<[f32; 2]> = keypoints.iter().map(|k| [k.x as f32, k.y as f32]).collect();
        let cv_points: Vector<Point2f> = points.iter().map(|p| Point2f::new(p[0], p[1])).collect();

        // The buffers of the pyramid before the previous one are reused, as the rejector does.
        let pyramid = match spare.take() {
            Some(mut p) => {
                p.rebuild(&grey, &settings);
                p
            }
            None => LkPyramid::build(&grey, &settings),
        };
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
        let guesses: Option<Vec<[f32; 2]>> = motion.map(|m| {
            points
                .iter()
                .map(|p| {
                    let q = m.predict(&[f64::from(p[0]), f64::from(p[1])]);
                    [q[0] as f32, q[1] as f32]
                })
                .collect()
        });
        // Zero guess and guess on one thread, timed again back to back in alternating order
        // (the first call of a frame meets the previous pyramid out of cache).
        let (mut tracked_guessed, mut guessed) = (Duration::ZERO, None);
        if let (Some(previous), Some(g)) = (&previous_ours, &guesses) {
            for first_zero in [index % 2 == 0, index % 2 != 0] {
                let start = Instant::now();
                if first_zero {
                    let _ = lk::track(&settings, &pyramid, previous, &points);
                    paired_zero.push(start.elapsed());
                } else {
                    guessed = Some(lk::track_from(&settings, &pyramid, previous, &points, g));
                    tracked_guessed = start.elapsed();
                }
            }
        }
        let start = Instant::now();
        let guessed_in_parallel = match (&previous_ours, &guesses) {
            (Some(previous), Some(g)) => Some(lk::track_parallel_from(
                &settings, &pyramid, previous, &points, g, 2,
            )),
            _ => None,
        };
        let tracked_guessed_parallel = start.elapsed();
        assert_eq!(guessed_in_parallel, guessed, "the split changes nothing");
        // The guess with fewer levels (the top ones skipped), and the exact guess (our
        // zero-guess tracks themselves: the floor of the steps).
        for (slot, levels) in [(0usize, 1usize), (1, 0)] {
            if let (Some(previous), Some(g), Some(z)) = (&previous_ours, &guesses, &ours) {
                let fewer = LkSettings {
                    max_level: levels,
                    ..settings
                };
                let start = Instant::now();
                let t = lk::track_from(&fewer, &pyramid, previous, &points, g);
                fewer_time[slot].push(start.elapsed());
                for (a, b) in t.iter().zip(z) {
                    for (s, n) in fewer_steps[slot].iter_mut().zip(a.steps) {
                        *s += usize::from(n);
                    }
                    if a.found != b.found {
                        fewer_status[slot] += 1;
                    } else if a.found {
                        fewer_differences[slot].push(
                            (a.position[0] - b.position[0]).hypot(a.position[1] - b.position[1]),
                        );
                    }
                }
            }
        }
        if let (Some(previous), Some(z)) = (&previous_ours, &ours) {
            let mut results: [Option<Vec<LkTrack>>; 3] = Default::default();
            for turn in 0..3 {
                let v = (index + turn) % 3;
                let rejector = RejectorSettings {
                    lk_guess: variants[v].0,
                    lk_guess_max_level: variants[v].1,
                    ..RejectorSettings::default()
                };
                let start = Instant::now();
                let guided = track_guided(&rejector, &pyramid, previous, &points, None, 1);
                variant_time[v].push(start.elapsed());
                variant_retracked[v] += guided.retracked;
                results[v] = Some(guided.tracks);
            }
            variant_tracks += points.len();
            for (v, tracks) in results.iter().enumerate() {
                for (a, b) in tracks.iter().flatten().zip(z) {
                    for (s, n) in variant_steps[v].iter_mut().zip(a.steps) {
                        *s += usize::from(n);
                    }
                    if a.found != b.found {
                        variant_status[v] += 1;
                    } else if a.found {
                        variant_differences[v].push(
                            (a.position[0] - b.position[0]).hypot(a.position[1] - b.position[1]),
                        );
                    }
                }
            }
            let exact: Vec<[f32; 2]> = z.iter().map(|t| t.position).collect();
            for t in lk::track_from(&settings, &pyramid, previous, &points, &exact) {
                for (s, n) in exact_steps.iter_mut().zip(t.steps) {
                    *s += usize::from(n);
                }
            }
        }
        // OpenCV with the same initial flow (its default threads).
        let cv_guessed = match &guesses {
            Some(g) if !previous_cv.is_empty() => {
                let initial: Vector<Point2f> = g.iter().map(|p| Point2f::new(p[0], p[1])).collect();
                Some(opencv_lk(&grey, &previous_cv, &cv_points, Some(&initial))?)
            }
            _ => None,
        };
        if let (Some(ours), Some(guessed)) = (&ours, &guessed) {
            guessed_pairs += 1;
            guessed_track.push(tracked_guessed);
            guessed_parallel.push(tracked_guessed_parallel);
            let count = |sums: &mut [usize; lk::STEP_LEVELS], t: &LkTrack| {
                for (s, n) in sums.iter_mut().zip(t.steps) {
                    *s += usize::from(n);
                }
            };
            for (z, g) in ours.iter().zip(guessed) {
                step_tracks += 1;
                count(&mut zero_steps, z);
                count(&mut guessed_steps, g);
                if z.found != g.found {
                    guess_status_differ += 1;
                } else if z.found {
                    guess_differences
                        .push((z.position[0] - g.position[0]).hypot(z.position[1] - g.position[1]));
                }
            }
            if let Some((_, cv_tracked, cv_status, _, _)) = &cv_guessed {
                for (k, g) in guessed.iter().enumerate() {
                    let found = cv_status.get(k)? != 0;
                    if found != g.found {
                        cv_guess_status_differ += 1;
                    } else if found {
                        let p = cv_tracked.get(k)?;
                        cv_guess_differences.push((p.x - g.position[0]).hypot(p.y - g.position[1]));
                    }
                }
            }
        }
        // The next pair's guess: the motion of this pair's zero-guess tracks.
        motion = ours.as_ref().and_then(|tracks| {
            let pairs: Vec<([f64; 2], [f64; 2])> = tracks
                .iter()
                .zip(&points)
                .filter(|(t, _)| t.found)
                .map(|(t, p)| {
                    (
                        [f64::from(p[0]), f64::from(p[1])],
                        [f64::from(t.position[0]), f64::from(t.position[1])],
                    )
                })
                .collect();
            FlowMotion::fit(&pairs, FlowGuess::Affine)
        });

        let (levels, cv_tracked, cv_status, _, _) =
            opencv_lk(&grey, &previous_cv, &cv_points, None)?;
        if let Some(ours) = ours {
            ours_track.push(tracked);
            ours_parallel.push(tracked_parallel);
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
    for d in [
        &mut differences,
        &mut guess_differences,
        &mut cv_guess_differences,
    ]
    .into_iter()
    .chain(fewer_differences.iter_mut())
    .chain(variant_differences.iter_mut())
    {
        d.sort_by(f32::total_cmp);
    }
    let quantile_of = |differences: &[f32], q: f64| {
        differences
            .get(((differences.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(f32::NAN)
    };
    let within_of = |differences: &[f32], d: f32| {
        differences.iter().filter(|x| **x < d).count() as f64 / differences.len().max(1) as f64
    };
    let quantile = |q: f64| quantile_of(&differences, q);
    let within = |d: f32| within_of(&differences, d);
    println!(
        "accuracy on the consecutive pairs of the first frames: fr1_xyz, {} frame pairs, {} tracks (ORB keypoints, 21x21, 3 levels, 30 it, eps 0.01; OpenCV at its default threads)",
        ours_track.len(),
        total
    );
    println!(
        "status differs on {status_differ} of {total} tracks; position difference where both found: median {:.4} px, 99th percentile {:.4} px, within 0.01 px {:.4}, within 0.05 px {:.4}",
        quantile(0.5),
        quantile(0.99),
        within(0.01),
        within(0.05)
    );
    let per_level_of = |sums: &[usize; lk::STEP_LEVELS], tracks: usize| {
        let tracks = tracks.max(1) as f64;
        format!(
            "L0 {:.2} L1 {:.2} L2 {:.2} (all {:.2})",
            sums[0] as f64 / tracks,
            sums[1] as f64 / tracks,
            sums[2] as f64 / tracks,
            sums.iter().sum::<usize>() as f64 / tracks
        )
    };
    let per_level = |sums: &[usize; lk::STEP_LEVELS]| per_level_of(sums, step_tracks);
    println!(
        "initial flow (affine motion of the previous pair's tracks), {guessed_pairs} pairs, {step_tracks} tracks:\nmedian ms tracking  zero guess  guessed\n1 thread            {:.2}        {:.2}   (back to back, alternating order)\n2 threads           {:.2}        {:.2}   (zero guess: the 2-thread run above, same pairs)\nGauss-Newton steps per track: zero guess {}, guessed {}",
        median(paired_zero.clone()),
        median(guessed_track.clone()),
        median(ours_parallel[ours_parallel.len() - guessed_pairs..].to_vec()),
        median(guessed_parallel.clone()),
        per_level(&zero_steps),
        per_level(&guessed_steps),
    );
    println!(
        "guessed vs zero guess: status differs on {guess_status_differ}; position difference median {:.4} px, 99th percentile {:.4} px, within 0.01 px {:.4}, within 0.05 px {:.4}",
        quantile_of(&guess_differences, 0.5),
        quantile_of(&guess_differences, 0.99),
        within_of(&guess_differences, 0.01),
        within_of(&guess_differences, 0.05),
    );
    println!(
        "guessed vs OpenCV with the same initial flow: status differs on {cv_guess_status_differ}; position difference median {:.4} px, 99th percentile {:.4} px, within 0.01 px {:.4}, within 0.05 px {:.4}",
        quantile_of(&cv_guess_differences, 0.5),
        quantile_of(&cv_guess_differences, 0.99),
        within_of(&cv_guess_differences, 0.01),
        within_of(&cv_guess_differences, 0.05),
    );
    println!(
        "exact guess (the zero-guess tracks): steps {}",
        per_level(&exact_steps)
    );
    for (slot, levels) in [(0usize, 2usize), (1, 1)] {
        let d = &fewer_differences[slot];
        println!(
            "guessed, {levels} level(s) only: tracking {:.2} ms (1 thread), steps {}; vs zero guess with 3 levels: status differs on {}, position difference median {:.4} px, 99th percentile {:.4} px, within 0.05 px {:.4}",
            median(fewer_time[slot].clone()),
            per_level(&fewer_steps[slot]),
            fewer_status[slot],
            quantile_of(d, 0.5),
            quantile_of(d, 0.99),
            within_of(d, 0.05),
        );
    }
    println!("the rejection stage's guesses (track_guided, 1 thread, rotating order):");
    for (v, (kind, level)) in variants.iter().enumerate() {
        let d = &variant_differences[v];
        println!(
            "  {kind}/{level}: tracking {:.2} ms, steps {}, redone {:.1} per pair; vs lk::track: status differs on {}, position difference median {:.4} px, 99th percentile {:.4} px, within 0.05 px {:.4}",
            median(variant_time[v].clone()),
            per_level_of(&variant_steps[v], variant_tracks),
            variant_retracked[v] as f64 / variant_time[v].len().max(1) as f64,
            variant_status[v],
            quantile_of(d, 0.5),
            quantile_of(d, 0.99),
            within_of(d, 0.05),
        );
    }
    Ok(())
}

//! Feature richness of the synthetic sequences: OpenCV's ORB (the tracking settings: 1000
//! features, 8 levels, scale 1.2, FAST threshold 20) finds at least 500 keypoints per frame on
//! average in every sg-sim preset. Frames are spread over each sequence; the built-in analytic
//! trajectories are used (nothing downloaded needed), plus the replayed real trajectories when
//! the shared data is present.

use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use sg_sim::{Preset, SimOptions, Simulation};

fn mean_keypoints(options: SimOptions) -> (f64, usize) {
    let sim = Simulation::new(options).expect("simulation");
    let mut orb = opencv::features2d::ORB::create(
        1000,
        1.2,
        8,
        31,
        0,
        2,
        opencv::features2d::ORB_ScoreType::HARRIS_SCORE,
        31,
        20,
    )
    .expect("cv::ORB");
    let indices: Vec<usize> = (0..4).map(|k| k * (sim.len() - 1) / 3).collect();
    let mut total = 0usize;
    let mut fewest = usize::MAX;
    for &index in &indices {
        let frame = sim.frame(index);
        // OpenCV's RGB2GRAY weights in 14-bit fixed point.
        let grey: Vec<u8> = frame
            .rgb
            .as_raw()
            .chunks_exact(3)
            .map(|p| {
                ((4899 * u32::from(p[0]) + 9617 * u32::from(p[1]) + 1868 * u32::from(p[2]) + 8192)
                    >> 14) as u8
            })
            .collect();
        let mat = Mat::new_rows_cols_with_data(
            frame.rgb.height() as i32,
            frame.rgb.width() as i32,
            &grey,
        )
        .expect("mat");
        let mut keypoints = Vector::new();
        orb.detect(&mat, &mut keypoints, &opencv::core::no_array())
            .expect("detect");
        total += keypoints.len();
        fewest = fewest.min(keypoints.len());
    }
    (total as f64 / indices.len() as f64, fewest)
}

#[test]
fn every_preset_is_rich_in_orb_features() {
    let shared =
        sg_testdata::find("data/trajectories/groundtruth").and_then(|_| sg_testdata::find(""));
    for preset in Preset::ALL {
        let options = SimOptions {
            seed: 1,
            ..SimOptions::new(preset)
        };
        let (mean, fewest) = mean_keypoints(options.clone());
        println!("{preset} (analytic path): mean {mean:.0} keypoints, fewest {fewest}");
        assert!(
            mean >= 500.0,
            "{preset}: only {mean:.0} ORB keypoints per frame on average"
        );
        if let Some(shared) = &shared {
            let (mean, fewest) = mean_keypoints(options.with_shared_dir(shared));
            println!("{preset} (replayed TUM path): mean {mean:.0} keypoints, fewest {fewest}");
            assert!(
                mean >= 500.0,
                "{preset} replayed: only {mean:.0} ORB keypoints per frame on average"
            );
        }
    }
}

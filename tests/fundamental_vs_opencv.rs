//! Cross-check of sg-geometry's fundamental-matrix RANSAC against OpenCV 4.6's
//! `findFundamentalMat` on the same correspondences with the same threshold and confidence.
//!
//! OpenCV's classic `FM_RANSAC` keeps the best 7-point hypothesis without refinement, so its
//! inlier set degrades with noise (measured here: 97% agreement with ours already at 0.1 px,
//! and 540-665 of 700 true inliers at 0.3 px where ours finds 679-690); its `USAC_ACCURATE`
//! adds local optimisation like ours. So we compare with `FM_RANSAC` on exact correspondences
//! (same convention, same threshold semantics), with `USAC_ACCURATE` at realistic flow noise,
//! and check against the scene's truth that ours never recovers fewer true inliers than
//! `FM_RANSAC`.

use opencv::core::{Mat, Point2d, Vector};
use opencv::prelude::*;
use sg_geometry::synthetic::{TwoViewScene, TwoViewSceneSettings};
use sg_geometry::{estimate_fundamental_ransac, FundamentalRansac, PinholeCamera};

fn opencv_inliers(scene: &TwoViewScene, method: i32, threshold: f64, confidence: f64) -> Vec<bool> {
    let to_cv = |pts: &[nalgebra::Point2<f64>]| -> Vector<Point2d> {
        pts.iter().map(|p| Point2d::new(p.x, p.y)).collect()
    };
    // OpenCV: points2ᵀ F points1 = 0, so points1 = current and points2 = previous.
    let mut mask = Mat::default();
    let f = opencv::calib3d::find_fundamental_mat(
        &to_cv(&scene.current),
        &to_cv(&scene.previous),
        method,
        threshold,
        confidence,
        1000,
        &mut mask,
    )
    .expect("OpenCV findFundamentalMat");
    assert_eq!(f.rows(), 3, "OpenCV found no F");
    (0..scene.current.len())
        .map(|i| *mask.at::<u8>(i as i32).expect("mask entry") != 0)
        .collect()
}

fn scene(seed: u64, noise_px: f64) -> TwoViewScene {
    TwoViewScene::generate(
        &PinholeCamera::tum_freiburg3(),
        &TwoViewSceneSettings {
            num_points: 1000,
            outlier_ratio: 0.3,
            noise_px,
            seed: 1000 + seed,
            ..Default::default()
        },
    )
}

fn ours(scene: &TwoViewScene, seed: u64) -> Vec<bool> {
    estimate_fundamental_ransac(
        &scene.current,
        &scene.previous,
        &FundamentalRansac {
            threshold_px: 1.0,
            confidence: 0.99,
            seed,
            ..Default::default()
        },
    )
    .expect("our RANSAC")
    .inliers
}

fn agreement(a: &[bool], b: &[bool]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64
}

fn true_inliers_found(mask: &[bool], truth: &[bool]) -> usize {
    mask.iter().zip(truth).filter(|(&m, &t)| m && t).count()
}

#[test]
fn inlier_sets_agree_with_opencv_ransac_on_exact_data() {
    for seed in 0..10u64 {
        let s = scene(seed, 0.0);
        let (a, b) = (
            ours(&s, seed),
            opencv_inliers(&s, opencv::calib3d::FM_RANSAC, 1.0, 0.99),
        );
        let ratio = agreement(&a, &b);
        println!("FM_RANSAC seed {seed}: agreement {ratio:.4}");
        assert!(
            ratio >= 0.98,
            "seed {seed}: only {ratio:.4} of the inlier flags agree with OpenCV"
        );
    }
}

#[test]
fn inlier_sets_agree_with_opencv_usac_at_higher_noise() {
    for seed in 0..10u64 {
        let s = scene(seed, 0.3);
        let (a, b) = (
            ours(&s, seed),
            opencv_inliers(&s, opencv::calib3d::USAC_ACCURATE, 1.0, 0.99),
        );
        let ratio = agreement(&a, &b);
        println!("USAC_ACCURATE seed {seed}: agreement {ratio:.4}");
        assert!(
            ratio >= 0.98,
            "seed {seed}: only {ratio:.4} of the inlier flags agree with OpenCV"
        );
    }
}

#[test]
fn recovers_at_least_as_many_true_inliers_as_opencv_ransac() {
    for seed in 0..10u64 {
        let s = scene(seed, 0.3);
        let (a, b) = (
            ours(&s, seed),
            opencv_inliers(&s, opencv::calib3d::FM_RANSAC, 1.0, 0.99),
        );
        let (found_ours, found_cv) = (
            true_inliers_found(&a, &s.is_inlier),
            true_inliers_found(&b, &s.is_inlier),
        );
        println!("seed {seed}: true inliers found: ours {found_ours}, OpenCV FM_RANSAC {found_cv}");
        assert!(
            found_ours >= found_cv,
            "seed {seed}: ours {found_ours} < OpenCV {found_cv}"
        );
    }
}

//! Exact-math tests of the fundamental-matrix estimators on synthetic two-view scenes.

use nalgebra::{Isometry3, Matrix3, Point2, Translation3, UnitQuaternion};
use sg_geometry::synthetic::{TwoViewScene, TwoViewSceneSettings};
use sg_geometry::{
    epipolar_distance_in_current, epipolar_distance_in_previous, estimate_fundamental_ransac,
    fundamental_eight_point, fundamental_seven_point, FundamentalRansac, GeometryError,
    PinholeCamera,
};

fn motions() -> Vec<Isometry3<f64>> {
    vec![
        Isometry3::from_parts(
            Translation3::new(0.12, -0.03, 0.05),
            UnitQuaternion::from_euler_angles(0.02, -0.05, 0.01),
        ),
        Isometry3::from_parts(
            Translation3::new(-0.02, 0.08, -0.3),
            UnitQuaternion::from_euler_angles(-0.1, 0.04, 0.2),
        ),
        Isometry3::from_parts(
            Translation3::new(0.5, 0.1, 0.02),
            UnitQuaternion::from_euler_angles(0.0, 0.3, 0.0),
        ),
    ]
}

/// Distance between two unit-norm matrices up to sign.
fn up_to_scale(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let a = a / a.norm();
    let b = b / b.norm();
    (a - b).norm().min((a + b).norm())
}

#[test]
fn eight_point_recovers_the_true_f_without_noise() {
    let camera = PinholeCamera::tum_freiburg3();
    for (k, motion) in motions().into_iter().enumerate() {
        let scene = TwoViewScene::generate(
            &camera,
            &TwoViewSceneSettings {
                num_points: 100,
                prev_from_cur: motion,
                seed: k as u64,
                ..Default::default()
            },
        );
        let f = fundamental_eight_point(&scene.current, &scene.previous).unwrap();
        let err = up_to_scale(&f, &scene.fundamental);
        assert!(err < 1e-6, "motion {k}: |F - F_true| = {err:e}");
        for (c, p) in scene.current.iter().zip(&scene.previous) {
            assert!(epipolar_distance_in_previous(&f, c, p) < 1e-6);
            assert!(epipolar_distance_in_current(&f, c, p) < 1e-6);
            // and the true F itself satisfies the convention p_prevᵀ F p_cur = 0
            assert!(epipolar_distance_in_previous(&scene.fundamental, c, p) < 1e-6);
        }
    }
}

#[test]
fn seven_point_has_the_true_solution_among_its_roots() {
    let camera = PinholeCamera::tum_freiburg3();
    for (k, motion) in motions().into_iter().enumerate() {
        for seed in 0..20 {
            let scene = TwoViewScene::generate(
                &camera,
                &TwoViewSceneSettings {
                    num_points: 7,
                    prev_from_cur: motion,
                    seed,
                    ..Default::default()
                },
            );
            let solutions = fundamental_seven_point(&scene.current, &scene.previous).unwrap();
            assert!(
                (1..=3).contains(&solutions.len()),
                "{} solutions",
                solutions.len()
            );
            let best = solutions
                .iter()
                .map(|f| up_to_scale(f, &scene.fundamental))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1e-6, "motion {k} seed {seed}: best {best:e}");
            for f in &solutions {
                assert!(f.determinant().abs() < 1e-9, "rank 2");
                for (c, p) in scene.current.iter().zip(&scene.previous) {
                    assert!(epipolar_distance_in_previous(f, c, p) < 1e-6);
                }
            }
        }
    }
}

#[test]
fn ransac_is_exact_on_clean_data() {
    let camera = PinholeCamera::tum_freiburg3();
    let scene = TwoViewScene::generate(
        &camera,
        &TwoViewSceneSettings {
            num_points: 300,
            ..Default::default()
        },
    );
    let estimate = estimate_fundamental_ransac(
        &scene.current,
        &scene.previous,
        &FundamentalRansac::default(),
    )
    .unwrap();
    assert_eq!(estimate.num_inliers, 300);
    assert!(up_to_scale(&estimate.matrix, &scene.fundamental) < 1e-6);
}

/// 1 px Gaussian noise per coordinate and 40% outliers. The threshold follows from the noise:
/// a pair's epipolar distance has standard deviation about √2 σ, and the 99% two-sided quantile
/// of a normal is 2.576, so 2.576·√2·σ ≈ 3.64 px.
#[test]
fn ransac_separates_noisy_inliers_from_outliers() {
    let camera = PinholeCamera::tum_freiburg3();
    let sigma = 1.0;
    let threshold = 2.576 * std::f64::consts::SQRT_2 * sigma;
    for (k, motion) in motions().into_iter().enumerate() {
        for seed in 0..5u64 {
            let scene = TwoViewScene::generate(
                &camera,
                &TwoViewSceneSettings {
                    num_points: 500,
                    outlier_ratio: 0.4,
                    noise_px: sigma,
                    prev_from_cur: motion,
                    seed: 100 + seed,
                    ..Default::default()
                },
            );
            let settings = FundamentalRansac {
                threshold_px: threshold,
                seed,
                ..Default::default()
            };
            let estimate =
                estimate_fundamental_ransac(&scene.current, &scene.previous, &settings).unwrap();
            let true_inliers = scene.is_inlier.iter().filter(|&&b| b).count();
            let found = estimate
                .inliers
                .iter()
                .zip(&scene.is_inlier)
                .filter(|(&e, &t)| e && t)
                .count();
            let false_inliers = estimate
                .inliers
                .iter()
                .zip(&scene.is_inlier)
                .filter(|(&e, &t)| e && !t)
                .count();
            let recall = found as f64 / true_inliers as f64;
            let false_ratio = false_inliers as f64 / estimate.num_inliers as f64;
            assert!(recall >= 0.95, "motion {k} seed {seed}: recall {recall:.3}");
            assert!(
                false_ratio <= 0.02,
                "motion {k} seed {seed}: false inliers {false_ratio:.3}"
            );
            // Same seed, same result.
            let again =
                estimate_fundamental_ransac(&scene.current, &scene.previous, &settings).unwrap();
            assert_eq!(again, estimate);
        }
    }
}

#[test]
fn bad_input_gives_clear_errors() {
    let camera = PinholeCamera::tum_freiburg3();
    let scene = TwoViewScene::generate(
        &camera,
        &TwoViewSceneSettings {
            num_points: 20,
            ..Default::default()
        },
    );
    let ransac = FundamentalRansac::default();

    // fewer than 8 pairs
    let err = fundamental_eight_point(&scene.current[..7], &scene.previous[..7]).unwrap_err();
    assert_eq!(err, GeometryError::NotEnoughPoints { got: 7, needed: 8 });
    assert!(matches!(
        estimate_fundamental_ransac(&scene.current[..5], &scene.previous[..5], &ransac),
        Err(GeometryError::NotEnoughPoints { got: 5, .. })
    ));
    // empty input
    assert!(matches!(
        estimate_fundamental_ransac(&[], &[], &ransac),
        Err(GeometryError::NotEnoughPoints { got: 0, .. })
    ));
    // length mismatch
    assert!(matches!(
        fundamental_eight_point(&scene.current, &scene.previous[..10]),
        Err(GeometryError::LengthMismatch { .. })
    ));
    // NaN and infinity
    let mut nan = scene.current.clone();
    nan[3].x = f64::NAN;
    assert_eq!(
        fundamental_eight_point(&nan, &scene.previous).unwrap_err(),
        GeometryError::NonFinite {
            what: "current",
            index: 3
        }
    );
    let mut inf = scene.previous.clone();
    inf[5].y = f64::INFINITY;
    assert!(matches!(
        estimate_fundamental_ransac(&scene.current, &inf, &ransac),
        Err(GeometryError::NonFinite {
            what: "previous",
            index: 5
        })
    ));
    // all points collinear in both images
    let line_cur: Vec<Point2<f64>> = (0..30)
        .map(|i| Point2::new(10.0 + 5.0 * i as f64, 100.0 + 2.0 * i as f64))
        .collect();
    let line_prev: Vec<Point2<f64>> = (0..30)
        .map(|i| Point2::new(12.0 + 5.0 * i as f64, 90.0 + 2.0 * i as f64))
        .collect();
    assert!(matches!(
        fundamental_eight_point(&line_cur, &line_prev),
        Err(GeometryError::Degenerate(_))
    ));
    assert!(estimate_fundamental_ransac(&line_cur, &line_prev, &ransac).is_err());
    // all points identical
    let same = vec![Point2::new(5.0, 5.0); 12];
    assert!(matches!(
        fundamental_eight_point(&same, &same),
        Err(GeometryError::Degenerate(_))
    ));
    // invalid settings
    let bad = FundamentalRansac {
        threshold_px: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        estimate_fundamental_ransac(&scene.current, &scene.previous, &bad),
        Err(GeometryError::InvalidParameter { .. })
    ));
}

//! The SG-SLAM classifier on a two-view scene with an independently moving object inside a
//! person box: every label is checked against the known truth of each point.

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_geometry::synthetic::standard_normal;
use sg_geometry::{
    classify_dynamic_features, classify_dynamic_features_layered, BoundingBox, ClassifierSettings,
    FeatureLabel, FitFailure, FlowPair, PinholeCamera, PointLayer, RejectionMode, WeightedRegion,
};

/// A frame pair: static background points everywhere, and a "person" (a box of points 2 m in
/// front of the camera) that moves by itself between the frames.
struct Scene {
    pairs: Vec<FlowPair>,
    moving: Vec<bool>,
    person_box: BoundingBox,
    person_box_previous: BoundingBox,
}

fn scene(seed: u64, noise_px: f64, n_static: usize, n_moving: usize) -> Scene {
    let camera = PinholeCamera::tum_freiburg3();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let prev_from_cur = Isometry3::from_parts(
        Translation3::new(0.03, -0.01, 0.01),
        UnitQuaternion::from_euler_angles(0.005, -0.01, 0.002),
    );
    // The person's own motion between the frames (world = current camera frame): mostly
    // vertical and towards the camera, 4 cm in total, i.e. not along the epipolar direction.
    let person_motion = Vector3::new(0.01, 0.03, -0.025);
    let mut pairs = Vec::new();
    let mut moving = Vec::new();
    let mut push =
        |p_cur: Point3<f64>, p_prev_world: Point3<f64>, is_moving: bool, rng: &mut ChaCha8Rng| {
            let (Some(c), Some(p)) = (
                camera.project_undistorted(&p_cur),
                camera.project_undistorted(&(prev_from_cur * p_prev_world)),
            ) else {
                return false;
            };
            if !(camera.contains(&c) && camera.contains(&p)) {
                return false;
            }
            let jitter = |rng: &mut ChaCha8Rng| noise_px * standard_normal(rng);
            pairs.push(FlowPair {
                current: Point2::new(c.x + jitter(rng), c.y + jitter(rng)),
                previous: Point2::new(p.x + jitter(rng), p.y + jitter(rng)),
                valid: true,
            });
            moving.push(is_moving);
            true
        };
    let mut placed = 0;
    while placed < n_static {
        let u = rng.random_range(0.0..640.0);
        let v = rng.random_range(0.0..480.0);
        let z = rng.random_range(2.5..6.0);
        let p = camera.back_project_undistorted(&Point2::new(u, v), z);
        if push(p, p, false, &mut rng) {
            placed += 1;
        }
    }
    let mut placed = 0;
    while placed < n_moving {
        let p = Point3::new(
            rng.random_range(-0.25..0.25),
            rng.random_range(-0.6..0.6),
            2.0 + rng.random_range(-0.15..0.15),
        );
        if push(p, p - person_motion, true, &mut rng) {
            placed += 1;
        }
    }
    // The person box: the bounding box of the moving points (current and previous), padded.
    let bbox_of = |pts: Vec<Point2<f64>>| {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in pts {
            x0 = x0.min(p.x);
            y0 = y0.min(p.y);
            x1 = x1.max(p.x);
            y1 = y1.max(p.y);
        }
        BoundingBox::new(x0 - 10.0, y0 - 10.0, x1 + 10.0, y1 + 10.0)
    };
    let person_box = bbox_of(
        pairs
            .iter()
            .zip(&moving)
            .filter(|(_, &m)| m)
            .map(|(p, _)| p.current)
            .collect(),
    );
    let person_box_previous = bbox_of(
        pairs
            .iter()
            .zip(&moving)
            .filter(|(_, &m)| m)
            .map(|(p, _)| p.previous)
            .collect(),
    );
    Scene {
        pairs,
        moving,
        person_box,
        person_box_previous,
    }
}

fn settings(mode: RejectionMode) -> ClassifierSettings {
    ClassifierSettings {
        mode,
        ..Default::default()
    }
}

fn person(scene: &Scene) -> Vec<WeightedRegion> {
    vec![WeightedRegion {
        bbox: scene.person_box,
        weight: 5.0,
    }]
}

#[test]
fn fused_rejects_the_moving_person_and_keeps_the_static_scene() {
    // Sub-pixel flow noise (LK is accurate to a few hundredths of a pixel on texture).
    for seed in 0..5 {
        let s = scene(seed, 0.03, 800, 200);
        let out = classify_dynamic_features(
            &s.pairs,
            &person(&s),
            &[s.person_box_previous],
            &settings(RejectionMode::Fused),
        );
        assert!(out.fundamental.is_some());
        assert!(!out.stats.fit_on_all_pairs && out.stats.fit_failure.is_none());
        let (mut moving_dyn, mut moving_n) = (0, 0);
        let (mut in_static, mut in_n, mut out_static, mut out_n) = (0, 0, 0, 0);
        for (i, p) in s.pairs.iter().enumerate() {
            let label = out.labels[i];
            if s.moving[i] {
                moving_n += 1;
                moving_dyn += usize::from(label == FeatureLabel::Dynamic);
            } else if s.person_box.contains(&p.current) {
                in_n += 1;
                in_static += usize::from(label == FeatureLabel::Static);
            } else {
                out_n += 1;
                out_static += usize::from(label == FeatureLabel::Static);
            }
        }
        let moving_recall = moving_dyn as f64 / moving_n as f64;
        let inside = in_static as f64 / in_n as f64;
        let outside = out_static as f64 / out_n as f64;
        assert!(
            in_n > 20,
            "the test needs static points inside the box, got {in_n}"
        );
        assert!(
            moving_recall >= 0.95,
            "seed {seed}: moving points dynamic {moving_recall:.3}"
        );
        assert!(
            inside >= 0.98,
            "seed {seed}: static inside box kept {inside:.3} ({in_n})"
        );
        assert!(
            outside >= 0.98,
            "seed {seed}: static outside box kept {outside:.3}"
        );
        // Deterministic.
        let again = classify_dynamic_features(
            &s.pairs,
            &person(&s),
            &[s.person_box_previous],
            &settings(RejectionMode::Fused),
        );
        assert_eq!(again, out);
    }
}

#[test]
fn weights_scale_the_threshold_and_overlaps_take_the_largest() {
    let s = scene(11, 0.03, 800, 200);
    let mut cfg = settings(RejectionMode::Fused);
    cfg.fallback_ratio = 0.0;
    let out_person =
        classify_dynamic_features(&s.pairs, &person(&s), &[s.person_box_previous], &cfg);
    let f = out_person.fundamental.unwrap();
    // Check the rule literally for every point: static iff d * w < eps.
    let chair = WeightedRegion {
        bbox: s.person_box,
        weight: 2.0,
    };
    let both = [
        chair,
        WeightedRegion {
            bbox: s.person_box,
            weight: 5.0,
        },
    ];
    let out_both = classify_dynamic_features(&s.pairs, &both, &[s.person_box_previous], &cfg);
    assert_eq!(out_both.fundamental, Some(f));
    for (i, p) in s.pairs.iter().enumerate() {
        let d = sg_geometry::epipolar_distance_in_previous(&f, &p.current, &p.previous);
        let w = if s.person_box.contains(&p.current) {
            5.0
        } else {
            1.0
        };
        let expected = if d * w < cfg.eps_std {
            FeatureLabel::Static
        } else {
            FeatureLabel::Dynamic
        };
        assert_eq!(out_both.labels[i], expected, "point {i}: d = {d}");
        assert!((out_both.distances[i].unwrap() - d).abs() < 1e-12);
    }
}

#[test]
fn semantic_rejects_everything_in_the_box() {
    let s = scene(3, 0.03, 800, 200);
    let out = classify_dynamic_features(
        &s.pairs,
        &person(&s),
        &[s.person_box_previous],
        &settings(RejectionMode::Semantic),
    );
    assert!(out.fundamental.is_none(), "S needs no F");
    for (i, p) in s.pairs.iter().enumerate() {
        let expected = if s.person_box.contains(&p.current) {
            FeatureLabel::Dynamic
        } else {
            FeatureLabel::Static
        };
        assert_eq!(out.labels[i], expected);
    }
}

#[test]
fn geometric_ignores_boxes() {
    let s = scene(4, 0.03, 800, 200);
    let cfg = settings(RejectionMode::Geometric);
    let with_boxes =
        classify_dynamic_features(&s.pairs, &person(&s), &[s.person_box_previous], &cfg);
    let without = classify_dynamic_features(&s.pairs, &[], &[], &cfg);
    // The fit differs (previous boxes are excluded from it), but the rule ignores the boxes:
    // every label is the fixed-threshold test on its own F's distance.
    for out in [&with_boxes, &without] {
        for (i, label) in out.labels.iter().enumerate() {
            let d = out.distances[i].unwrap();
            assert_eq!(
                *label,
                if d < cfg.eps_std {
                    FeatureLabel::Static
                } else {
                    FeatureLabel::Dynamic
                }
            );
        }
    }
    // Static points inside the person box survive (they would not in S or S+G).
    let kept_inside = s
        .pairs
        .iter()
        .enumerate()
        .filter(|(i, p)| !s.moving[*i] && s.person_box.contains(&p.current))
        .filter(|(i, _)| without.labels[*i] == FeatureLabel::Static)
        .count();
    let static_inside = s
        .pairs
        .iter()
        .enumerate()
        .filter(|(i, p)| !s.moving[*i] && s.person_box.contains(&p.current))
        .count();
    assert!(kept_inside as f64 >= 0.98 * static_inside as f64);
}

#[test]
fn off_keeps_everything() {
    let s = scene(5, 0.03, 300, 100);
    let out = classify_dynamic_features(
        &s.pairs,
        &person(&s),
        &[s.person_box_previous],
        &settings(RejectionMode::Off),
    );
    assert!(out.labels.iter().all(|&l| l == FeatureLabel::Static));
    assert!(out.fundamental.is_none());
}

#[test]
fn fit_uses_all_pairs_when_previous_boxes_cover_almost_everything() {
    let s = scene(6, 0.03, 300, 100);
    let everything = BoundingBox::new(-1.0, -1.0, 700.0, 500.0);
    let out = classify_dynamic_features(
        &s.pairs,
        &person(&s),
        &[everything],
        &settings(RejectionMode::Fused),
    );
    assert!(out.stats.fit_on_all_pairs);
    assert_eq!(out.stats.fit_pairs, s.pairs.len());
    assert!(out.fundamental.is_some());
}

#[test]
fn failed_fit_falls_back_to_semantic_only() {
    let s = scene(7, 0.03, 5, 2);
    // No survivor fallback here: this test isolates the fit fallback.
    let cfg = ClassifierSettings {
        fallback_ratio: 0.0,
        ..settings(RejectionMode::Fused)
    };
    let out = classify_dynamic_features(&s.pairs, &person(&s), &[], &cfg);
    assert!(matches!(
        out.stats.fit_failure,
        Some(FitFailure::TooFewPairs(7))
    ));
    assert!(out.fundamental.is_none());
    for (i, p) in s.pairs.iter().enumerate() {
        let expected = if s.person_box.contains(&p.current) {
            FeatureLabel::Dynamic
        } else {
            FeatureLabel::Static
        };
        assert_eq!(out.labels[i], expected);
    }
    // Collinear flow: RANSAC cannot fit, semantic fallback again, never a panic.
    let line: Vec<FlowPair> = (0..50)
        .map(|i| FlowPair {
            current: Point2::new(10.0 + 10.0 * i as f64, 240.0),
            previous: Point2::new(12.0 + 10.0 * i as f64, 241.0),
            valid: true,
        })
        .collect();
    let out = classify_dynamic_features(&line, &[], &[], &settings(RejectionMode::Fused));
    assert!(out.stats.fit_failure.is_some());
    assert!(out.labels.iter().all(|&l| l == FeatureLabel::Static));
    // Geometric mode has no regions to fall back on: it keeps everything.
    let out = classify_dynamic_features(&line, &[], &[], &settings(RejectionMode::Geometric));
    assert!(out.stats.fit_failure.is_some());
    assert!(out.labels.iter().all(|&l| l == FeatureLabel::Static));
}

#[test]
fn too_few_survivors_keeps_all_keypoints() {
    // 60 static + 150 moving points: at most 60 survive, under 10% of the 1000 budget.
    let s = scene(8, 0.03, 60, 150);
    let out = classify_dynamic_features(
        &s.pairs,
        &person(&s),
        &[s.person_box_previous],
        &settings(RejectionMode::Fused),
    );
    assert!(out.stats.dynamic_before_fallback > 0);
    assert!(out.stats.kept_all_too_few_survivors);
    assert_eq!(out.stats.dynamic_count, 0);
    // With a budget of 300 (threshold 30 survivors) the same frame is classified normally.
    let cfg = ClassifierSettings {
        feature_budget: 300,
        ..settings(RejectionMode::Fused)
    };
    let out = classify_dynamic_features(&s.pairs, &person(&s), &[s.person_box_previous], &cfg);
    assert!(!out.stats.kept_all_too_few_survivors);
    assert!(out.stats.dynamic_count > 100);
}

#[test]
fn invalid_and_non_finite_pairs_never_panic() {
    assert!(
        classify_dynamic_features(&[], &[], &[], &ClassifierSettings::default())
            .labels
            .is_empty()
    );
    let mut s = scene(9, 0.03, 300, 100);
    s.pairs[0].previous.x = f64::NAN;
    s.pairs[1].valid = false;
    s.pairs[2].current.y = f64::INFINITY;
    let nan_region = WeightedRegion {
        bbox: BoundingBox::new(f64::NAN, 0.0, 10.0, 10.0),
        weight: 5.0,
    };
    let regions = [
        person(&s)[0],
        nan_region,
        WeightedRegion {
            bbox: s.person_box,
            weight: f64::NAN,
        },
    ];
    let out = classify_dynamic_features(
        &s.pairs,
        &regions,
        &[s.person_box_previous],
        &settings(RejectionMode::Fused),
    );
    assert_eq!(out.labels.len(), s.pairs.len());
    assert_eq!(out.stats.non_finite_pairs, 2);
    assert_eq!(out.stats.valid_pairs, s.pairs.len() - 3);
    assert!(out.distances[0].is_none() && out.distances[1].is_none());
    // A failed flow inside the person box is dynamic, outside it is unknown.
    let inside = s.person_box.contains(&s.pairs[1].current);
    assert_eq!(
        out.labels[1],
        if inside {
            FeatureLabel::Dynamic
        } else {
            FeatureLabel::Unknown
        }
    );
}

/// The layered rule: on-object points are rejected whatever their distance, off-object points
/// inside the box get the plain test (`d < eps`) instead of `d * 5 < eps`, box points the rule
/// of §2; the fit is the same as without layers. Static points seen through the person box are
/// kept more often, and still-standing person points (d ~ 0) are rejected.
#[test]
fn layers_split_the_box_into_object_and_background() {
    let s = scene(21, 0.1, 800, 200);
    let mut cfg = settings(RejectionMode::Fused);
    cfg.fallback_ratio = 0.0;
    let plain = classify_dynamic_features(&s.pairs, &person(&s), &[s.person_box_previous], &cfg);
    let layers: Vec<PointLayer> = s
        .pairs
        .iter()
        .zip(&s.moving)
        .map(|(p, &m)| {
            if m {
                PointLayer::OnObject
            } else if s.person_box.contains(&p.current) {
                PointLayer::OffObject { weight: None }
            } else {
                PointLayer::Box
            }
        })
        .collect();
    let layered = classify_dynamic_features_layered(
        &s.pairs,
        &person(&s),
        &[s.person_box_previous],
        &layers,
        &cfg,
    );
    assert_eq!(layered.fundamental, plain.fundamental);
    let mut background_in_box = 0;
    for (i, layer) in layers.iter().enumerate() {
        let d = layered.distances[i].unwrap();
        let expected = match layer {
            PointLayer::OnObject => FeatureLabel::Dynamic,
            PointLayer::OffObject { .. } => {
                background_in_box += 1;
                if d < cfg.eps_std {
                    FeatureLabel::Static
                } else {
                    FeatureLabel::Dynamic
                }
            }
            PointLayer::Box => plain.labels[i],
        };
        assert_eq!(
            layered.labels[i], expected,
            "point {i} ({layer:?}), d = {d}"
        );
    }
    assert!(
        background_in_box > 10,
        "the scene has background in the box"
    );
    // Other modes ignore layers.
    for mode in [
        RejectionMode::Semantic,
        RejectionMode::Geometric,
        RejectionMode::Off,
    ] {
        let cfg = settings(mode);
        let a = classify_dynamic_features(&s.pairs, &person(&s), &[s.person_box_previous], &cfg);
        let b = classify_dynamic_features_layered(
            &s.pairs,
            &person(&s),
            &[s.person_box_previous],
            &layers,
            &cfg,
        );
        assert_eq!(a.labels, b.labels, "{mode:?}");
    }
}

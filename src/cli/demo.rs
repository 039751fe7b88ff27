//! `sg-slam demo`: runs the most complete pipeline that exists on built-in synthetic data.
//!
//! Today that is SG-SLAM's dynamic-feature rejection (sg-geometry's classifier) on a seeded
//! synthetic frame pair: a static room seen by a moving camera and a walking "person" inside a
//! detection box. It prints, for each ablation mode (off, S, G, S+G), how many moving and static
//! keypoints are kept, against the exact truth of the scene.

use clap::Args;
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_geometry::synthetic::standard_normal;
use sg_geometry::{
    classify_dynamic_features, BoundingBox, ClassifierSettings, FeatureLabel, FlowPair,
    PinholeCamera, RejectionMode, WeightedRegion,
};

/// Arguments of `sg-slam demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Seed of every random choice of the demo.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Optical-flow noise (pixels, standard deviation per coordinate).
    #[arg(long, default_value_t = 0.05)]
    pub flow_noise: f64,
}

struct DemoScene {
    pairs: Vec<FlowPair>,
    moving: Vec<bool>,
    person: BoundingBox,
}

fn demo_scene(seed: u64, noise: f64) -> DemoScene {
    let camera = PinholeCamera::tum_freiburg3();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let prev_from_cur = Isometry3::from_parts(
        Translation3::new(0.02, -0.01, 0.015),
        UnitQuaternion::from_euler_angles(0.004, -0.012, 0.003),
    );
    let person_step = Vector3::new(0.015, 0.02, -0.03);
    let (mut pairs, mut moving) = (Vec::new(), Vec::new());
    while pairs.len() < 1000 {
        let is_person = pairs.len() >= 750;
        let p_cur = if is_person {
            Point3::new(
                rng.random_range(-0.25..0.25),
                rng.random_range(-0.7..0.7),
                rng.random_range(1.8..2.2),
            )
        } else {
            let pixel = Point2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..480.0));
            camera.back_project_undistorted(&pixel, rng.random_range(2.5..6.0))
        };
        let p_prev_world = if is_person {
            p_cur - person_step
        } else {
            p_cur
        };
        let (Some(c), Some(p)) = (
            camera.project_undistorted(&p_cur),
            camera.project_undistorted(&(prev_from_cur * p_prev_world)),
        ) else {
            continue;
        };
        if !(camera.contains(&c) && camera.contains(&p)) {
            continue;
        }
        let mut jitter = || noise * standard_normal(&mut rng);
        pairs.push(FlowPair {
            current: Point2::new(c.x + jitter(), c.y + jitter()),
            previous: Point2::new(p.x + jitter(), p.y + jitter()),
            valid: true,
        });
        moving.push(is_person);
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (pair, _) in pairs.iter().zip(&moving).filter(|(_, &m)| m) {
        x0 = x0.min(pair.current.x);
        y0 = y0.min(pair.current.y);
        x1 = x1.max(pair.current.x);
        y1 = y1.max(pair.current.y);
    }
    DemoScene {
        pairs,
        moving,
        person: BoundingBox::new(x0 - 15.0, y0 - 15.0, x1 + 15.0, y1 + 15.0),
    }
}

/// Runs the demo.
pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.flow_noise.is_finite() && args.flow_noise >= 0.0,
        "--flow-noise must be >= 0"
    );
    let scene = demo_scene(args.seed, args.flow_noise);
    let regions = [WeightedRegion {
        bbox: scene.person,
        weight: 5.0,
    }];
    let n_moving = scene.moving.iter().filter(|&&m| m).count();
    let n_static = scene.pairs.len() - n_moving;
    let static_in_box = scene
        .pairs
        .iter()
        .zip(&scene.moving)
        .filter(|(p, &m)| !m && scene.person.contains(&p.current))
        .count();
    println!(
        "sg-slam demo: SG-SLAM dynamic-feature rejection on a synthetic frame pair (seed {})",
        args.seed
    );
    println!(
        "  {} keypoints: {} on a walking person, {} static ({} of them inside the person box), flow noise {} px",
        scene.pairs.len(),
        n_moving,
        n_static,
        static_in_box,
        args.flow_noise
    );
    println!();
    println!("  mode  moving rejected  static kept  static kept in box  F inliers  time");
    for mode in [
        RejectionMode::Off,
        RejectionMode::Semantic,
        RejectionMode::Geometric,
        RejectionMode::Fused,
    ] {
        let settings = ClassifierSettings {
            mode,
            ransac: sg_geometry::FundamentalRansac {
                seed: args.seed,
                ..Default::default()
            },
            ..Default::default()
        };
        let start = std::time::Instant::now();
        let out = classify_dynamic_features(&scene.pairs, &regions, &[scene.person], &settings);
        let elapsed = start.elapsed();
        let (mut moving_rejected, mut static_kept, mut static_kept_box) = (0, 0, 0);
        for (i, pair) in scene.pairs.iter().enumerate() {
            let kept = out.labels[i] != FeatureLabel::Dynamic;
            if scene.moving[i] {
                moving_rejected += usize::from(!kept);
            } else {
                static_kept += usize::from(kept);
                static_kept_box += usize::from(kept && scene.person.contains(&pair.current));
            }
        }
        println!(
            "  {:<4}  {:>6.1}%          {:>6.1}%       {:>6.1}%              {:>5}      {:.2} ms",
            mode.to_string(),
            100.0 * moving_rejected as f64 / n_moving as f64,
            100.0 * static_kept as f64 / n_static as f64,
            100.0 * static_kept_box as f64 / static_in_box.max(1) as f64,
            out.stats.fit_inliers,
            elapsed.as_secs_f64() * 1e3
        );
    }
    println!();
    println!(
        "  S rejects the static scene inside the person box; S+G keeps it (weight-5 threshold)"
    );
    println!(
        "  while rejecting the person. Full SLAM demo: tracking + maps on an sg-sim sequence."
    );
    Ok(())
}

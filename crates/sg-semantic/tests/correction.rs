//! Objects follow a map correction (a closed loop): exact rigid motions of a fused extent and
//! of the objects of a database.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sg_semantic::{DatabaseConfig, ExtentConfig, ObjectDatabase, ObjectExtent, Surface};

/// A 0.5 x 0.3 x 0.8 m box surface sampled every 1 cm on its faces.
fn box_points(centre: Vector3<f64>) -> Vec<Point3<f64>> {
    let half = Vector3::new(0.25, 0.15, 0.4);
    let mut points = Vec::new();
    let steps = |h: f64| (0..=((2.0 * h) / 0.01).round() as i32).map(move |i| -h + i as f64 * 0.01);
    for x in steps(half.x) {
        for y in steps(half.y) {
            for z in steps(half.z) {
                let on_face = [x.abs() - half.x, y.abs() - half.y, z.abs() - half.z]
                    .iter()
                    .any(|d| d.abs() < 1e-9);
                if on_face {
                    points.push(Point3::from(centre + Vector3::new(x, y, z)));
                }
            }
        }
    }
    points
}

fn extent_of(points: &[Point3<f64>], config: &ExtentConfig) -> ObjectExtent {
    let mut extent = ObjectExtent::new(config.voxel_size);
    let surface = Surface::from_points(points.iter().copied(), config.voxel_size);
    // Two views agree on every cell (min_support 2).
    extent.add(&surface, None, 1, config.max_voxels);
    extent.add(&surface, None, 1, config.max_voxels);
    extent
}

#[test]
fn a_translated_extent_has_exactly_the_translated_bounds() {
    let config = ExtentConfig::default();
    let centre = Vector3::new(1.0, -0.5, 2.0);
    let mut extent = extent_of(&box_points(centre), &config);
    let (lo, hi) = extent.bounds(&config).expect("bounds");
    let shift = Vector3::new(0.13, -0.07, 0.311);
    extent.transform(&Isometry3::from_parts(
        Translation3::from(shift),
        UnitQuaternion::identity(),
    ));
    let (lo2, hi2) = extent.bounds(&config).expect("bounds after the move");
    for k in 0..3 {
        assert!(
            (lo2[k] - (lo[k] + shift[k])).abs() < 1e-9,
            "{lo2:?} vs {lo:?}"
        );
        assert!(
            (hi2[k] - (hi[k] + shift[k])).abs() < 1e-9,
            "{hi2:?} vs {hi:?}"
        );
    }
}

#[test]
fn a_rotated_extent_bounds_the_rotated_object() {
    let config = ExtentConfig::default();
    let centre = Vector3::new(0.4, 0.2, 1.5);
    let points = box_points(centre);
    let mut extent = extent_of(&points, &config);
    // A quarter turn about the vertical (camera -y) axis around the origin, and a shift.
    let motion = Isometry3::from_parts(
        Translation3::new(0.05, 0.0, -0.1),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
    );
    extent.transform(&motion);
    let (lo, hi) = extent.bounds(&config).expect("bounds");
    // Truth: the bounds of the moved points. Cells move with their centres, not their corners
    // rotated, so each face may be off by up to half a cell.
    let moved: Vec<Point3<f64>> = points.iter().map(|p| motion * p).collect();
    for k in 0..3 {
        let t_lo = moved.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
        let t_hi = moved.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (lo[k] - t_lo).abs() <= 0.5 * config.voxel_size + 1e-9,
            "axis {k}: {} vs {t_lo}",
            lo[k]
        );
        assert!(
            (hi[k] - t_hi).abs() <= 0.5 * config.voxel_size + 1e-9,
            "axis {k}: {} vs {t_hi}",
            hi[k]
        );
    }
}

#[test]
fn database_objects_move_with_their_correction_and_others_stay() {
    let json = r#"{"format":"sg-slam semantic objects","version":1,"confirmation_observations":3,"objects":[
        {"id":0,"class":"chair","centre":[1.0,0.0,2.0],"size":[0.5,0.9,0.5],"observations":5,
         "confidence":0.9,"first_keyframe":0,"last_keyframe":4,"confirmed":true},
        {"id":1,"class":"tvmonitor","centre":[-1.0,-0.5,3.0],"size":[0.6,0.4,0.1],"observations":4,
         "confidence":0.8,"first_keyframe":10,"last_keyframe":12,"confirmed":true}]}"#;
    let mut database = ObjectDatabase::from_json(
        json,
        DatabaseConfig::default(),
        std::path::Path::new("objects.json"),
    )
    .expect("objects parse");
    let motion = Isometry3::from_parts(
        Translation3::new(0.02, -0.01, 0.03),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 2f64.to_radians()),
    );
    let moved = database.correct_objects(|o| (o.first_keyframe >= 10).then_some(motion));
    assert_eq!(moved, 1);
    let chair = database.get(0).expect("chair");
    assert_eq!(chair.centre, [1.0, 0.0, 2.0]);
    // Loaded from a file, the objects have boxes but no fused extent: the centre moves exactly
    // and the size stays.
    let tv = database.get(1).expect("tv");
    assert_eq!(tv.size, [0.6, 0.4, 0.1]);
    let expected = motion * Point3::new(-1.0, -0.5, 3.0);
    for k in 0..3 {
        assert!(
            (tv.centre[k] - expected[k]).abs() < 1e-12,
            "{:?} vs {expected}",
            tv.centre
        );
    }
}

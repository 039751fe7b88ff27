//! Depth back-projection of a real TUM fr1_xyz frame checked against the raw image itself.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use sg_geometry::PinholeCamera;
use sg_pointcloud::{DepthImage, DepthProjector, FrameOptions, PixelBox};

#[test]
fn fr1_frame_back_projects_every_valid_pixel_and_only_those() {
    let path = sg_testdata::require("data/tum/fr1_xyz/depth/1305031102.160407.png");
    let depth = image::open(path).expect("16-bit PNG decodes").into_luma16();
    let camera = PinholeCamera::tum_freiburg1();
    let view = DepthImage {
        data: depth.as_raw(),
        width: depth.width(),
        height: depth.height(),
    };
    let projector = DepthProjector::new(camera, 5000.0).expect("valid");
    let boxes = [
        PixelBox::new(100.0, 50.0, 300.0, 400.0),
        PixelBox::new(250.0, 300.0, 640.0, 480.0),
    ];
    let options = FrameOptions::new().exclude(boxes);
    let (cloud, pixels) = projector
        .project_with_pixels(view, None, &options)
        .expect("sizes match");

    // Independent count from the raw image: depth in [0.5, 5] m and outside both boxes.
    let mut expected = Vec::new();
    for (u, v, px) in depth.enumerate_pixels() {
        let z = f64::from(px.0[0]) / 5000.0;
        let excluded = boxes.iter().any(|b| b.contains(f64::from(u), f64::from(v)));
        if px.0[0] != 0 && (0.5..=5.0).contains(&z) && !excluded {
            expected.push([u, v]);
        }
    }
    assert!(expected.len() > 100_000, "the frame is mostly valid");
    assert_eq!(
        pixels, expected,
        "exactly the valid, unmasked pixels, row-major"
    );

    // Every point re-projects onto its pixel with its measured depth (pinhole model, the
    // reference code's convention: no undistortion).
    for (p, px) in cloud.points().iter().zip(&pixels) {
        let raw = f64::from(depth.get_pixel(px[0], px[1]).0[0]) / 5000.0;
        assert!((f64::from(p[2]) - raw).abs() < 1e-6);
        let q = camera
            .project_undistorted(&Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ))
            .expect("in front of the camera");
        assert!((q.x - f64::from(px[0])).abs() < 1e-3 && (q.y - f64::from(px[1])).abs() < 1e-3);
    }

    // The world-frame cloud is the camera-frame cloud moved by the pose.
    let pose = Isometry3::from_parts(
        Translation3::new(1.3405, 0.6266, 1.6575),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            -0.3248, 0.6574, 0.6126, -0.2949,
        )),
    );
    let world = projector
        .project(
            view,
            None,
            &FrameOptions::new().exclude(boxes).world_from_camera(pose),
        )
        .expect("sizes match");
    assert_eq!(world.len(), cloud.len());
    for (w, c) in world.points().iter().zip(cloud.points()).step_by(101) {
        let e = pose * Point3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]));
        assert!((0..3).all(|k| (f64::from(w[k]) - e[k]).abs() < 1e-5));
    }
}

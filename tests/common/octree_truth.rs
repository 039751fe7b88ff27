//! The octree against the simulator's true geometry (`#[path]`-included by the end-to-end
//! tests): seen from the ground-truth pose of a view, an occupied voxel centre must not lie in
//! front of the exact rendered depth along its pixel's ray by more than a voxel diagonal
//! (behind it is fine: occluded from that view). Pixels showing a person are not counted
//! against the map (people are masked out of it).

use sg_octree::{OcTree, Occupancy};
use sg_sim::SimFrame;

/// `(agreeing, observed)` occupied voxels over `views` (a voxel is observed when some view sees
/// a static surface at its pixel within 0.5..5 m).
pub fn octree_agreement(
    tree: &OcTree,
    views: &[&SimFrame],
    camera: &sg_geometry::PinholeCamera,
) -> (usize, usize) {
    let (mut observed, mut agree) = (0usize, 0usize);
    for leaf in tree.leaves() {
        if leaf.occupancy != Occupancy::Occupied {
            continue;
        }
        let tolerance = leaf.size * 3f64.sqrt();
        let (mut seen, mut on_surface) = (false, false);
        for view in views {
            let in_camera = view.world_from_camera.inverse() * leaf.center;
            if in_camera.z < 0.5 {
                continue;
            }
            let Some(pixel) = camera.project_undistorted(&in_camera) else {
                continue;
            };
            let (u, v) = (pixel.x.round(), pixel.y.round());
            if u < 0.0 || v < 0.0 || u >= camera.width as f64 || v >= camera.height as f64 {
                continue;
            }
            let (u, v) = (u as u32, v as u32);
            if view.dynamic_mask.get_pixel(u, v)[0] > 0 {
                continue;
            }
            let z = view.depth_metres[(v * camera.width + u) as usize] as f64;
            if z <= 0.0 || z > 5.0 {
                continue;
            }
            seen = true;
            if in_camera.z >= z - tolerance {
                on_surface = true;
                break;
            }
        }
        if seen {
            observed += 1;
            agree += usize::from(on_surface);
        }
    }
    (agree, observed)
}

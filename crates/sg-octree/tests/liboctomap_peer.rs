//! sg-octree against liboctomap 1.9 (through octomap-sys) on identical inputs.

mod common;

use common::{compare, flat, fr1_xyz_scans, lattice_scan, run_tool, synthetic_room_scan, Scan};
use nalgebra::{Point3, Vector3};
use sg_octree::{Color, OcTree, OccupancyParams, RayCast};

fn insert_both(
    resolution: f64,
    scans: &[Scan],
    max_range: Option<f64>,
) -> (OcTree, octomap_sys::OcTree) {
    let mut ours = OcTree::new(resolution).expect("tree");
    let mut theirs = octomap_sys::OcTree::new(resolution).expect("liboctomap tree");
    for s in scans {
        ours.insert_scan(&s.points, s.origin, max_range);
        let o = [s.origin.x, s.origin.y, s.origin.z];
        assert!(theirs.insert_point_cloud(
            &flat(&s.points),
            o,
            max_range.unwrap_or(-1.0),
            false,
            false
        ));
    }
    (ours, theirs)
}

fn assert_agree(ours: &OcTree, theirs: &octomap_sys::OcTree, what: &str) {
    let a = compare(ours, theirs);
    println!("{what}: {a:?}, agreement {:.6}", a.fraction());
    assert!(
        a.union > 1000,
        "{what}: too few leaves to be a meaningful comparison: {a:?}"
    );
    assert!(
        a.fraction() >= 0.999,
        "{what}: leaf states agree for only {:.4}%: {a:?}",
        100.0 * a.fraction()
    );
    assert!(
        a.max_log_odds_diff <= 1e-4,
        "{what}: log-odds differ by {}",
        a.max_log_odds_diff
    );
    assert_eq!(ours.num_nodes(), theirs.size(), "{what}: node counts");
}

fn room_scans(n_scans: usize, points: usize) -> Vec<Scan> {
    let origins = [
        Point3::new(0.0, 0.0, 1.2),
        Point3::new(-1.0, 0.5, 1.0),
        Point3::new(1.5, -1.0, 1.6),
        Point3::new(-0.3, -0.8, 0.4),
        Point3::new(0.7, 1.1, 2.0),
    ];
    (0..n_scans)
        .map(|i| synthetic_room_scan(origins[i % origins.len()], points, 1000 + i as u64))
        .collect()
}

#[test]
fn synthetic_scans_match_liboctomap() {
    let scans = room_scans(5, 20_000);
    let (ours, theirs) = insert_both(0.05, &scans, None);
    assert_agree(&ours, &theirs, "room scans at 0.05 m");
}

#[test]
fn synthetic_scans_match_at_other_resolutions_and_with_max_range() {
    let scans = room_scans(3, 8_000);
    for res in [0.1, 0.037] {
        let (ours, theirs) = insert_both(res, &scans, None);
        assert_agree(&ours, &theirs, &format!("room scans at {res} m"));
    }
    let (ours, theirs) = insert_both(0.05, &scans, Some(1.5));
    assert_agree(&ours, &theirs, "room scans, max range 1.5 m");
}

#[test]
fn discretized_insertion_matches_liboctomap() {
    let scans = fr1_xyz_scans(3, 100, 2);
    let mut ours = OcTree::new(0.05).expect("tree");
    let mut theirs = octomap_sys::OcTree::new(0.05).expect("liboctomap tree");
    for s in &scans {
        let stats = ours.insert_scan_discretized(&s.points, s.origin, None);
        // Far fewer rays than points: many pixels share an end voxel at 0.05 m.
        assert!(stats.rays * 2 < s.points.len(), "{stats:?}");
        let o = [s.origin.x, s.origin.y, s.origin.z];
        assert!(theirs.insert_point_cloud(&flat(&s.points), o, -1.0, false, true));
    }
    assert_agree(&ours, &theirs, "fr1_xyz, discretized insertion");
}

#[test]
fn points_on_cell_borders_get_liboctomaps_keys() {
    // End points at exact multiples of the resolution, where floor(c / res) and
    // floor(c * (1 / res)) differ.
    let scans = [
        lattice_scan(0.05, Point3::new(0.013, -0.021, 0.2)),
        lattice_scan(0.15, Point3::new(0.0, 0.0, 0.0)),
    ];
    let (ours, theirs) = insert_both(0.05, &scans, None);
    assert_agree(&ours, &theirs, "lattice scans");
    for s in &scans {
        for p in &s.points {
            let q = Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
            assert_eq!(ours.search(q), theirs.search(q.x, q.y, q.z), "cell of {q}");
        }
    }
}

#[test]
fn fr1_xyz_frames_match_liboctomap() {
    let scans = fr1_xyz_scans(8, 90, 4);
    assert!(scans.iter().all(|s| s.points.len() > 10_000));
    let (ours, theirs) = insert_both(0.05, &scans, None);
    assert_agree(&ours, &theirs, "fr1_xyz, 8 frames, stride 4, 0.05 m");
    let (ours, theirs) = insert_both(0.03, &scans[..3], Some(3.0));
    assert_agree(&ours, &theirs, "fr1_xyz, 3 frames, 0.03 m, max range 3 m");
}

#[test]
fn bt_files_are_byte_identical_and_cross_readable() {
    let scans = room_scans(2, 10_000);
    let (ours, mut theirs) = insert_both(0.05, &scans, None);
    let our_bt = ours.to_bt_bytes();
    let their_bt = theirs.write_binary_bytes().expect("liboctomap .bt");
    assert_eq!(our_bt.len(), their_bt.len());
    assert!(our_bt == their_bt, ".bt bytes differ");

    // liboctomap reads ours into the tree it wrote itself (max-likelihood, pruned).
    let read_by_them =
        octomap_sys::OcTree::read_binary_bytes(&our_bt).expect("liboctomap reads our .bt");
    assert_eq!(
        common::leaf_map_theirs(&read_by_them),
        common::leaf_map_theirs(&theirs)
    );
    // We read theirs into the same tree liboctomap holds after reading.
    let read_by_us = OcTree::from_bt_bytes(&their_bt, "liboctomap.bt", OccupancyParams::default())
        .expect("we read theirs");
    assert_agree(&read_by_us, &read_by_them, "trees read from .bt");
    assert_eq!(
        common::leaf_map_ours(&read_by_us),
        common::leaf_map_theirs(&read_by_them)
    );
}

#[test]
fn ot_files_are_byte_identical_and_cross_readable() {
    let scans = room_scans(2, 10_000);
    let (ours, theirs) = insert_both(0.1, &scans, None);
    let our_ot = ours.to_ot_bytes();
    let their_ot = theirs.write_bytes().expect("liboctomap .ot");
    assert!(
        our_ot == their_ot,
        ".ot bytes differ ({} vs {} bytes)",
        our_ot.len(),
        their_ot.len()
    );
    let read_by_them = octomap_sys::OcTree::read_bytes(&our_ot).expect("liboctomap reads our .ot");
    assert_agree(&ours, &read_by_them, "tree read by liboctomap from our .ot");
    let read_by_us = OcTree::from_ot_bytes(&their_ot, "liboctomap.ot", OccupancyParams::default())
        .expect("read");
    assert_eq!(
        common::leaf_map_ours(&read_by_us),
        common::leaf_map_ours(&ours)
    );
}

#[test]
fn colour_trees_match_color_octree() {
    let scans = room_scans(2, 5_000);
    let mut ours = OcTree::with_color(0.05, OccupancyParams::default()).expect("tree");
    let mut theirs = octomap_sys::OcTree::new_color(0.05).expect("ColorOcTree");
    let mut rng = common::Rng::new(7);
    for s in &scans {
        let colors: Vec<Color> = s
            .points
            .iter()
            .map(|_| {
                Color::new(
                    (rng.next_u64() % 255) as u8,
                    (rng.next_u64() % 255) as u8,
                    (rng.next_u64() % 255) as u8,
                )
            })
            .collect();
        ours.insert_colored_scan(&s.points, &colors, s.origin, None);
        assert!(theirs.insert_point_cloud(
            &flat(&s.points),
            [s.origin.x, s.origin.y, s.origin.z],
            -1.0,
            false,
            false
        ));
        for (p, c) in s.points.iter().zip(&colors) {
            theirs.integrate_color(
                f64::from(p.x),
                f64::from(p.y),
                f64::from(p.z),
                [c.r, c.g, c.b],
            );
        }
        theirs.update_inner_occupancy();
    }
    assert_agree(&ours, &theirs, "colour trees");
    let ours_ot = ours.to_ot_bytes();
    let theirs_ot = theirs.write_bytes().expect(".ot");
    assert!(ours_ot == theirs_ot, "ColorOcTree .ot bytes differ");
    let back =
        OcTree::from_ot_bytes(&theirs_ot, "color.ot", OccupancyParams::default()).expect("read");
    assert!(back.has_color());
    let colours_ours: Vec<_> = ours.leaves().map(|l| (l.key, l.color)).collect();
    let colours_back: Vec<_> = back.leaves().map(|l| (l.key, l.color)).collect();
    assert_eq!(colours_ours, colours_back);
}

#[test]
fn ray_casts_match_liboctomap() {
    let scans = room_scans(2, 10_000);
    let (ours, theirs) = insert_both(0.05, &scans, None);
    let mut rng = common::Rng::new(99);
    let (mut same, mut total) = (0, 0);
    for _ in 0..500 {
        let o = Point3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(0.5, 2.0),
        );
        let d = Vector3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let (hit, end) = theirs.cast_ray(
            [o.x as f32, o.y as f32, o.z as f32],
            [d.x as f32, d.y as f32, d.z as f32],
            false,
            4.0,
        );
        let ours_hit = ours.cast_ray(o, d, false, Some(4.0));
        total += 1;
        let agree = match ours_hit {
            RayCast::Hit(p) => {
                hit && (p - Point3::new(f64::from(end[0]), f64::from(end[1]), f64::from(end[2])))
                    .norm()
                    < 1e-6
            }
            _ => !hit,
        };
        if agree {
            same += 1;
        }
    }
    assert_eq!(same, total, "ray casts agree for {same} of {total}");
}

#[test]
fn octomap_tools_accept_our_files() {
    let dir = sg_testdata::scratch_dir("sg-octree-tools");
    let scans = room_scans(1, 5_000);
    let (ours, _) = insert_both(0.05, &scans, None);
    let bt = dir.join("ours.bt");
    ours.write_bt(&bt).expect("write .bt");
    let ot = dir.join("converted.ot");
    let out = run_tool("convert_octree", &[&bt, &ot]);
    assert!(
        out.status.success(),
        "convert_octree rejected our .bt: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let converted = OcTree::read_ot(&ot).expect("read the .ot convert_octree wrote");
    let ml = OcTree::from_bt_bytes(&ours.to_bt_bytes(), "ours.bt", OccupancyParams::default())
        .expect("read");
    assert_eq!(
        common::leaf_map_ours(&converted),
        common::leaf_map_ours(&ml)
    );

    // And the other direction: our .ot through convert_octree back to .bt.
    let our_ot = dir.join("ours.ot");
    ours.write_ot(&our_ot).expect("write .ot");
    let bt2 = dir.join("converted.bt");
    let out = run_tool("convert_octree", &[&our_ot, &bt2]);
    assert!(
        out.status.success(),
        "convert_octree rejected our .ot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bt2_bytes = std::fs::read(&bt2).expect("converted .bt");
    assert!(
        bt2_bytes == ours.to_bt_bytes(),
        "convert_octree's .bt differs from ours"
    );
}

#[test]
fn files_we_reject_liboctomap_rejects_too() {
    let scans = room_scans(1, 3_000);
    let (ours, _) = insert_both(0.05, &scans, None);
    let bt = ours.to_bt_bytes();
    let wrong_header = [
        b"# Not an octomap\n".as_slice(),
        &bt[bt.iter().position(|&b| b == b'\n').unwrap_or(0) + 1..],
    ]
    .concat();
    let truncated = bt[..bt.len() - 10].to_vec();
    for (what, bytes) in [("wrong header", wrong_header), ("truncated", truncated)] {
        let e =
            OcTree::from_bt_bytes(&bytes, "bad.bt", OccupancyParams::default()).expect_err(what);
        println!("{what}: {e}");
        assert!(
            octomap_sys::OcTree::read_binary_bytes(&bytes).is_err(),
            "liboctomap accepted the {what} file"
        );
    }
}

/// Both backends behind the `OccupancyMap` trait give the same navigation grid.
#[cfg(feature = "liboctomap")]
#[test]
fn both_backends_project_the_same_grid() {
    use sg_octree::{liboctomap::LibOctomap, GridProjection, OccupancyGrid2D, OccupancyMap};
    let scans = fr1_xyz_scans(4, 120, 4);
    let mut native = LibOctomap::new(0.05).expect("liboctomap");
    let mut rust = OcTree::new(0.05).expect("tree");
    for s in &scans {
        OccupancyMap::insert_scan(&mut native, &s.points, s.origin, None);
        OccupancyMap::insert_scan(&mut rust, &s.points, s.origin, None);
    }
    assert_eq!(native.bounds(), rust.bounds());
    // TUM's motion-capture world is z-up; the desk top is about 0.7 m above the floor.
    let projection = GridProjection {
        min_height: 0.3,
        max_height: 1.5,
        ..Default::default()
    };
    let (a, _) = OccupancyGrid2D::from_map(&native, &projection).expect("grid");
    let (b, _) = OccupancyGrid2D::from_map(&rust, &projection).expect("grid");
    assert!(a.count(sg_octree::grid::OCCUPIED) > 100);
    assert_eq!(a, b);
}

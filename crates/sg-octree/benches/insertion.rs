//! Scan insertion throughput, sg-octree vs liboctomap 1.9 (octomap-sys) on identical scans,
//! and memory per leaf. Run: `cargo bench -p sg-octree --bench insertion`.
#![allow(missing_docs)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Duration;

use common::{flat, fr1_xyz_scans, Scan};
use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use nalgebra::Point3;
use sg_octree::OcTree;

/// A 320 x 240 depth image (76,800 points) of a wavy wall about 3 m in front of the sensor,
/// the setting of the reference number (liboctomap ~0.26 M points/s at 0.05 m).
fn wall_scan_3m() -> Scan {
    let (w, h, f) = (320u32, 240u32, 262.0f64);
    let mut points = Vec::with_capacity((w * h) as usize);
    for v in 0..h {
        for u in 0..w {
            let x = (f64::from(u) - 160.0) / f;
            let y = (f64::from(v) - 120.0) / f;
            let z = 3.0 + 0.15 * (4.0 * x).sin() * (3.0 * y).cos();
            points.push(Point3::new((x * z) as f32, (y * z) as f32, z as f32));
        }
    }
    Scan {
        points,
        origin: Point3::origin(),
    }
}

fn insert_ours(resolution: f64, scans: &[Scan]) -> OcTree {
    let mut tree = OcTree::new(resolution).expect("tree");
    for s in scans {
        tree.insert_scan(&s.points, s.origin, None);
    }
    tree
}

fn insert_theirs(resolution: f64, scans: &[(Vec<[f32; 3]>, [f32; 3])]) -> octomap_sys::OcTree {
    let mut tree = octomap_sys::OcTree::new(resolution).expect("tree");
    for (pts, o) in scans {
        tree.insert_point_cloud(pts, *o, -1.0, false, false);
    }
    tree
}

fn report_memory(
    name: &str,
    resolution: f64,
    scans: &[Scan],
    flat_scans: &[(Vec<[f32; 3]>, [f32; 3])],
) {
    // Real heap cost (glibc malloc statistics) of each finished tree, allocator overhead
    // included; Rust's global allocator here is the system malloc too.
    let before = octomap_sys::heap_in_use();
    let ours = insert_ours(resolution, scans);
    let ours_heap = octomap_sys::heap_in_use().saturating_sub(before);
    let before = octomap_sys::heap_in_use();
    let theirs = insert_theirs(resolution, flat_scans);
    let theirs_heap = octomap_sys::heap_in_use().saturating_sub(before);
    let (lo, lt) = (ours.num_leaves(), theirs.num_leaves());
    eprintln!(
        "[memory] {name}: sg-octree {} nodes, {lo} leaves, memory_usage() {} B ({:.1} B/leaf), heap {} B \
         ({:.1} B/leaf); liboctomap {} nodes, {lt} leaves, memoryUsage() {} B ({:.1} B/leaf, sizeof(node) {} B, \
         no allocator overhead), heap {} B ({:.1} B/leaf)",
        ours.num_nodes(),
        ours.memory_usage(),
        ours.memory_usage() as f64 / lo as f64,
        ours_heap,
        ours_heap as f64 / lo as f64,
        theirs.size(),
        theirs.memory_usage(),
        theirs.memory_usage() as f64 / lt as f64,
        theirs.memory_usage_node(),
        theirs_heap,
        theirs_heap as f64 / lt as f64,
    );
}

fn bench_inputs(c: &mut Criterion, name: &str, resolution: f64, scans: Vec<Scan>) {
    let flat_scans: Vec<(Vec<[f32; 3]>, [f32; 3])> = scans
        .iter()
        .map(|s| (flat(&s.points), [s.origin.x, s.origin.y, s.origin.z]))
        .collect();
    let points: usize = scans.iter().map(|s| s.points.len()).sum();
    report_memory(name, resolution, &scans, &flat_scans);
    let mut group = c.benchmark_group("insert_scan");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    group.throughput(Throughput::Elements(points as u64));
    group.bench_function(BenchmarkId::new("sg-octree", name), |b| {
        b.iter_batched(
            || OcTree::new(resolution).expect("tree"),
            |mut tree| {
                for s in &scans {
                    tree.insert_scan(&s.points, s.origin, None);
                }
                tree
            },
            BatchSize::LargeInput,
        )
    });
    group.bench_function(BenchmarkId::new("liboctomap", name), |b| {
        b.iter_batched(
            || octomap_sys::OcTree::new(resolution).expect("tree"),
            |mut tree| {
                for (pts, o) in &flat_scans {
                    tree.insert_point_cloud(pts, *o, -1.0, false, false);
                }
                tree
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn insertion(c: &mut Criterion) {
    // Memory of a larger, less pruned tree (synthetic room, 5 scans, ~250k leaves).
    let origins = [
        Point3::new(0.0, 0.0, 1.2),
        Point3::new(-1.0, 0.5, 1.0),
        Point3::new(1.5, -1.0, 1.6),
    ];
    let room: Vec<Scan> = origins
        .iter()
        .enumerate()
        .map(|(i, o)| common::synthetic_room_scan(*o, 30_000, 1000 + i as u64))
        .collect();
    let room_flat: Vec<(Vec<[f32; 3]>, [f32; 3])> = room
        .iter()
        .map(|s| (flat(&s.points), [s.origin.x, s.origin.y, s.origin.z]))
        .collect();
    report_memory("room-3scans-30000pts-0.05m", 0.05, &room, &room_flat);

    bench_inputs(c, "wall-3m-76800pts-0.05m", 0.05, vec![wall_scan_3m()]);
    // fr1_xyz at full resolution with pixel stride 2: 76,800 pixels per frame (minus holes).
    bench_inputs(
        c,
        "fr1_xyz-4frames-stride2-0.05m",
        0.05,
        fr1_xyz_scans(4, 150, 2),
    );
}

criterion_group!(benches, insertion);
criterion_main!(benches);

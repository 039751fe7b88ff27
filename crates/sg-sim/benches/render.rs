//! Rendering speed at 640x480: one frame of each kind (walking people in the furnished room,
//! people sitting, the empty room), colour + depth + labels, and the full frame with
//! annotations (2D boxes, visibility, mask). Run with `cargo bench -p sg-sim --bench render`;
//! frames/s = 1 / time per iteration.

// criterion's macros generate undocumented items.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use sg_sim::{Preset, SimOptions, Simulation};

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render_640x480");
    group.sample_size(20);
    for preset in [Preset::WalkingXyz, Preset::SittingStatic, Preset::Static] {
        let sim = Simulation::new(SimOptions {
            seed: 1,
            ..SimOptions::new(preset)
        })
        .expect("simulation");
        let mut index = 0;
        group.bench_function(format!("{preset}_render"), |b| {
            b.iter(|| {
                index = (index + 7) % sim.len();
                sim.render_raw(index).depth.len()
            })
        });
        group.bench_function(format!("{preset}_frame_with_ground_truth"), |b| {
            b.iter(|| {
                index = (index + 7) % sim.len();
                sim.frame(index).detections.len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);

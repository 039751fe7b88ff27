//! Renders frames of a preset and prints wall-clock and CPU time per frame (CPU time is the
//! honest number on a shared, overloaded machine: frames/s on `n` idle cores is about
//! `n / cpu_seconds_per_frame` since rendering is parallel over rows).
//!
//! `cargo run --release -p sg-sim --example render_speed -- walking_xyz 60`

use std::time::Instant;

use sg_sim::{Preset, SimOptions, Simulation};

/// User + system CPU seconds of this process (Linux `/proc/self/stat`, clock ticks of 1/100 s).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let preset: Preset = args.get(1).map_or("walking_xyz", String::as_str).parse()?;
    let frames: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(60);
    let mut sim = Simulation::new(SimOptions {
        seed: 1,
        ..SimOptions::new(preset)
    })?;
    if args.iter().any(|a| a == "--no-edge-aa") {
        sim.renderer_mut().edge_antialiasing = false;
    }
    for (name, with_ground_truth) in [("render", false), ("render + ground truth", true)] {
        let (wall, cpu) = (Instant::now(), cpu_seconds());
        for k in 0..frames {
            let index = (k * 7) % sim.len();
            if with_ground_truth {
                std::hint::black_box(sim.frame(index));
            } else {
                std::hint::black_box(sim.render_raw(index));
            }
        }
        let wall = wall.elapsed().as_secs_f64() / frames as f64;
        let cpu = (cpu_seconds() - cpu) / frames as f64;
        println!(
            "{preset} {name}: wall {:.1} ms/frame ({:.1} fps), CPU {:.1} ms/frame, {} threads",
            wall * 1e3,
            1.0 / wall,
            cpu * 1e3,
            rayon::current_num_threads()
        );
    }
    Ok(())
}

//! Renders a few frames of a preset to PNG files and prints the render time per frame.
//!
//! `cargo run --release -p sg-sim --example preview -- walking_xyz /tmp/preview 0 90 180`

use std::time::Instant;

use sg_sim::{Preset, SimOptions, Simulation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let preset: Preset = args.get(1).map_or("walking_xyz", String::as_str).parse()?;
    let out = std::path::PathBuf::from(args.get(2).map_or("/tmp/sg-sim-preview", String::as_str));
    std::fs::create_dir_all(&out)?;
    let mut options = SimOptions::new(preset);
    if let Ok(shared) = std::env::var("SG_SHARED_DIR") {
        options = options.with_shared_dir(std::path::Path::new(&shared));
    }
    let sim = Simulation::new(options)?;
    println!("trajectory: {:?}", sim.trajectory_source());
    let frames: Vec<usize> = args.iter().skip(3).filter_map(|a| a.parse().ok()).collect();
    for index in if frames.is_empty() { vec![0] } else { frames } {
        let start = Instant::now();
        let raw = sim.render_raw(index);
        let render = start.elapsed();
        let frame = sim.frame(index);
        let total = start.elapsed();
        frame
            .rgb
            .save(out.join(format!("{}_{index:04}.png", preset.name())))?;
        frame
            .dynamic_mask
            .save(out.join(format!("{}_{index:04}_mask.png", preset.name())))?;
        let covered =
            frame.dynamic_mask.pixels().filter(|p| p[0] > 0).count() as f64 / (640.0 * 480.0);
        println!(
            "frame {index}: render {:.1} ms, with annotations {:.1} ms, people cover {:.0}%, {} detections, empty {}",
            render.as_secs_f64() * 1e3,
            (total - render).as_secs_f64() * 1e3,
            covered * 100.0,
            frame.detections.len(),
            raw.empty.iter().filter(|e| **e).count()
        );
        for d in &frame.detections {
            println!(
                "   {} #{:?} [{:.1} {:.1} {:.1} {:.1}] vis {:.2}",
                d.class,
                d.instance_id,
                d.x,
                d.y,
                d.w,
                d.h,
                d.visible_fraction.unwrap_or(0.0)
            );
        }
    }
    Ok(())
}

//! How much of the image the people cover in each preset (the share of pixels where a person
//! is the nearest surface), per frame: median, 90th percentile, max, and the share of frames
//! where people cover at least a quarter / half of the image. The real fr3 walking sequences
//! have people "often covering half of the image or more" (shared/data/README.md).
//!
//! `cargo run --release -p sg-sim --example coverage -- [--step K] [--crowd fr3|light] [presets...]`

use sg_sim::{Crowd, Preset, SimOptions, Simulation};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let step = args
        .iter()
        .position(|a| a == "--step")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or(5);
    let crowd: Crowd = match args.iter().position(|a| a == "--crowd") {
        Some(i) => args.get(i + 1).map_or("", String::as_str).parse()?,
        None => Crowd::default(),
    };
    let named: Vec<Preset> = args
        .iter()
        .filter(|a| !a.starts_with("--") && a.parse::<usize>().is_err())
        .filter_map(|a| a.parse().ok())
        .collect();
    let presets = if named.is_empty() {
        vec![
            Preset::WalkingXyz,
            Preset::WalkingStatic,
            Preset::WalkingRpy,
            Preset::WalkingHalfsphere,
            Preset::SittingStatic,
        ]
    } else {
        named
    };
    println!("| preset | frames | median | p90 | max | >= 25% | >= 50% |");
    println!("|---|---|---|---|---|---|---|");
    for preset in presets {
        let mut options = SimOptions {
            crowd,
            ..SimOptions::new(preset)
        };
        if let Ok(shared) = std::env::var("SG_SHARED_DIR") {
            options = options.with_shared_dir(std::path::Path::new(&shared));
        } else {
            options = options.with_shared_dir(std::path::Path::new("../shared"));
        }
        let sim = Simulation::new(options)?;
        let mut shares: Vec<f64> = (0..sim.len())
            .step_by(step.max(1))
            .map(|i| {
                let mask = sim.frame(i).dynamic_mask;
                let on = mask.as_raw().iter().filter(|&&v| v > 0).count();
                on as f64 / mask.as_raw().len() as f64
            })
            .collect();
        shares.sort_by(f64::total_cmp);
        let n = shares.len();
        let at = |q: f64| shares[((q * n as f64) as usize).min(n - 1)];
        let above = |t: f64| shares.iter().filter(|&&s| s >= t).count() as f64 / n as f64;
        println!(
            "| {} | {n} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} |",
            preset.name(),
            at(0.5),
            at(0.9),
            shares[n - 1],
            above(0.25),
            above(0.5)
        );
    }
    Ok(())
}

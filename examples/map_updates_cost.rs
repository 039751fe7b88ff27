//! What live map updates ([`System::subscribe_map_updates`], what `sg-slam ros1/ros2 node`
//! publishes) cost the mapping thread: the same sg-sim walking_xyz sequence run by the whole
//! system without a subscriber and with one taking a snapshot (global cloud, octree, grid,
//! objects) every K keyframes, side by side. Prints the mapping thread's mean time per keyframe,
//! the tracking frame rate, and the size of the last snapshot.
//!
//! ```text
//! cargo run --release --example map_updates_cost -- [--frames N] [--every K]
//! ```
//!
//! [`System::subscribe_map_updates`]: sg_slam::system::System::subscribe_map_updates

use std::time::Instant;

use sg_detect::AnnotationDetector;
use sg_sim::{Preset, SimOptions, Simulation};
use sg_slam::system::{self, MapUpdate};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<usize>().ok())
    };
    let frames = value("--frames").unwrap_or(400);
    let every = value("--every").unwrap_or(5) as u64;
    let root = std::env::temp_dir().join(format!("sg-map-updates-cost-{}", std::process::id()));
    let sequence = root.join("sequence");
    let options = SimOptions {
        frames: Some(frames),
        seed: 3,
        ..SimOptions::new(Preset::WalkingXyz)
    };
    Simulation::new(options)?.write(&sequence)?;
    println!("sg-sim walking_xyz, {frames} frames; snapshots every {every} keyframes");
    println!("| run | keyframes | mapping ms / keyframe (mean) | tracking fps | wall s | snapshots | last snapshot |");
    println!("|---|---|---|---|---|---|---|");
    for subscribed in [false, true] {
        let detector = AnnotationDetector::open(&sequence.join("annotations.json"))?;
        let (sender, receiver) = crossbeam_channel::bounded(64);
        let consumer = std::thread::spawn(move || {
            let (mut snapshots, mut clouds, mut last) = (0usize, 0usize, String::new());
            for update in receiver {
                match update {
                    MapUpdate::KeyframeCloud(_) => clouds += 1,
                    MapUpdate::Snapshot(s) => {
                        snapshots += 1;
                        last = format!(
                            "{} cloud points, {} octree leaves, {} objects, grid {}",
                            s.cloud.len(),
                            s.octree.num_leaves(),
                            s.objects.len(),
                            s.grid
                                .as_ref()
                                .map_or("none".into(), |g| format!("{}x{}", g.width, g.height))
                        );
                    }
                }
            }
            (snapshots, clouds, last)
        });
        let start = Instant::now();
        let summary = system::run_sequence(
            &sequence,
            &root.join(if subscribed { "with" } else { "without" }),
            system::RunOptions {
                detector: Some(Box::new(detector)),
                map_updates: subscribed.then(|| (sender.clone(), every)),
                ..system::RunOptions::default()
            },
        )?;
        drop(sender);
        let wall = start.elapsed().as_secs_f64();
        let (snapshots, clouds, last) = consumer.join().expect("consumer");
        println!(
            "| {} | {} | {:.1} | {:.1} | {wall:.1} | {snapshots} ({clouds} keyframe clouds) | {} |",
            if subscribed {
                "with updates"
            } else {
                "without"
            },
            summary.keyframes,
            summary.mapping_mean_ms,
            summary.fps,
            if last.is_empty() { "-" } else { &last },
        );
    }
    std::fs::remove_dir_all(&root).ok();
    Ok(())
}

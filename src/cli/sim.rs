//! `sg-slam sim`: writes synthetic dynamic RGB-D sequences with exact ground truth, or
//! composites moving people into a real TUM sequence.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use sg_sim::{
    augment, AugmentOptions, Compositing, Crowd, DepthNoise, Placement, Preset, SimOptions,
    Simulation, TrajectorySource,
};

/// Arguments of `sg-slam sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Preset: walking_xyz, walking_static, walking_rpy, walking_halfsphere, sitting_static,
    /// static.
    #[arg(long, conflicts_with = "augment", required_unless_present = "augment")]
    pub preset: Option<String>,
    /// A real TUM sequence directory with groundtruth.txt to composite people into.
    #[arg(long, value_name = "SEQ_DIR")]
    pub augment: Option<PathBuf>,
    /// Output sequence directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of frames (default: the real sequence's length).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of people composited into an augmented sequence.
    #[arg(long, default_value_t = 2)]
    pub actors: usize,
    /// Augmented sequence: the people walk 0.8-2.5 m in front of the first camera (the TUM
    /// walking sequences' distances), drawn where nearer than the real surface. Default: they
    /// walk on floor the real scene leaves free.
    #[arg(long, requires = "augment")]
    pub in_front: bool,
    /// With --in-front: the people are pasted over the real frames with their own depth, as
    /// cut-outs of photographs would be, also where the real surface is nearer.
    #[arg(long, requires = "in_front")]
    pub paste: bool,
    /// Shared data directory (real fr3 ground truths are replayed and its photos used as
    /// posters when present). Default: $SG_SHARED_DIR, else ../shared.
    #[arg(long)]
    pub shared_dir: Option<PathBuf>,
    /// Ignore shared data: built-in analytic trajectory and procedural posters only.
    #[arg(long)]
    pub builtin: bool,
    /// Add Kinect-like depth noise (seeded by --seed); the presets with people have it (and
    /// motion blur, exposure changes) by default.
    #[arg(long)]
    pub depth_noise: bool,
    /// An ideal sensor: exact depth, no motion blur, constant exposure.
    #[arg(long)]
    pub ideal_sensor: bool,
    /// Replace a sequence already in --out (otherwise such a folder is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// How close the walkers come: `fr3` (as in the real walking sequences, the default) or
    /// `light` (farther, in and out of view).
    #[arg(long, default_value = "fr3")]
    pub crowd: Crowd,
}

/// Runs `sg-slam sim`.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let shared = args
        .shared_dir
        .clone()
        .or_else(|| std::env::var_os("SG_SHARED_DIR").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("../shared"));
    if let Some(source) = &args.augment {
        let mut options = AugmentOptions {
            actors: args.actors,
            seed: args.seed,
            frames: args.frames,
            overwrite: args.overwrite,
            placement: if args.in_front {
                Placement::in_front(if args.paste {
                    Compositing::Paste
                } else {
                    Compositing::DepthTest
                })
            } else {
                Placement::FreeFloor
            },
            ..AugmentOptions::default()
        };
        if !args.builtin {
            options.photos.shared_dir = Some(shared.clone());
        }
        let summary = augment(source, &args.out, &options).with_context(|| {
            format!(
                "augmenting {} into {}",
                source.display(),
                args.out.display()
            )
        })?;
        println!(
            "wrote {} augmented frames with {} people to {}",
            summary.frames,
            args.actors,
            summary.root.display()
        );
        return Ok(());
    }
    let name = args.preset.as_deref().unwrap_or_default();
    let preset: Preset = name.parse()?;
    let mut options = SimOptions::new(preset);
    options.frames = args.frames;
    options.seed = args.seed;
    options.crowd = args.crowd;
    options.overwrite = args.overwrite;
    if args.ideal_sensor {
        options.sensor = sg_sim::Sensor::ideal();
    }
    if args.depth_noise {
        options.depth_noise = Some(DepthNoise::kinect(args.seed));
    }
    if !args.builtin {
        options = options.with_shared_dir(&shared);
    }
    let simulation = Simulation::new(options)?;
    let bar = indicatif::ProgressBar::new(simulation.len() as u64);
    let summary = simulation
        .write_with_progress(&args.out, &|done| bar.set_position(done as u64))
        .with_context(|| format!("writing {} to {}", preset, args.out.display()))?;
    bar.finish_and_clear();
    let source = match &summary.trajectory {
        TrajectorySource::Replayed(path) => format!("replayed {}", path.display()),
        TrajectorySource::Analytic => "built-in analytic trajectory".to_string(),
    };
    println!(
        "wrote {} frames of {} ({}) to {}",
        summary.frames,
        preset,
        source,
        summary.root.display()
    );
    if summary.unreadable_posters > 0 {
        println!(
            "note: {} poster images could not be read and were replaced",
            summary.unreadable_posters
        );
    }
    Ok(())
}

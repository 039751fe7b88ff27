//! An sg-sim sequence written once per test binary into the scratch folder `name`
//! (`#[path]`-included by the end-to-end tests that run `sg-slam` on a sequence folder).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use sg_sim::{Preset, SimOptions, Simulation};

/// Writes `frames` frames of `preset` (simulation `seed`) into `<scratch>/<name>/sequence` on
/// the first call and returns that folder on every call.
pub fn sim_sequence(name: &str, preset: Preset, frames: usize, seed: u64) -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = sg_testdata::scratch_dir(name).join("sequence");
        let options = SimOptions {
            frames: Some(frames),
            seed,
            ..SimOptions::new(preset)
        }
        .with_shared_dir(&sg_testdata::shared_dir());
        Simulation::new(options)
            .expect("simulation")
            .write(&dir)
            .expect("sequence written");
        dir
    })
}

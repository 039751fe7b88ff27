#![doc = include_str!("../README.md")]

use std::path::{Path, PathBuf};

pub mod ros1;

/// Name of the environment variable that overrides the shared-data folder.
pub const SHARED_DIR_VAR: &str = "SG_SHARED_DIR";

/// The shared-data folder: `$SG_SHARED_DIR`, or `../shared` beside the workspace root.
pub fn shared_dir() -> PathBuf {
    match std::env::var_os(SHARED_DIR_VAR) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => workspace_root().join("..").join("shared"),
    }
}

/// The workspace root (two levels above this crate's manifest), canonicalised so paths built
/// from it carry no `..` components.
pub fn workspace_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("..");
    root.canonicalize().unwrap_or(root)
}

/// `relative` inside the shared-data folder (the file may not exist).
pub fn shared_path(relative: impl AsRef<Path>) -> PathBuf {
    shared_dir().join(relative)
}

/// `relative` inside the shared-data folder, or `None` when it does not exist.
pub fn find(relative: impl AsRef<Path>) -> Option<PathBuf> {
    let path = shared_path(relative);
    path.exists().then_some(path)
}

/// `relative` inside the shared-data folder; panics with a message naming the path tried and
/// the variable to set when it is missing. Meant for tests and benchmarks only.
pub fn require(relative: impl AsRef<Path>) -> PathBuf {
    let path = shared_path(relative.as_ref());
    if !path.exists() {
        panic!(
            "shared test data not found: {} does not exist. Put the shared folder beside the \
             project (../shared) or set {SHARED_DIR_VAR} to its location.",
            path.display()
        );
    }
    path
}

/// A fresh, empty scratch directory under the workspace's `target/` folder, unique per name.
/// Tests write their outputs here (never into the shared folder).
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"))
        .join("sg-test-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("cannot create scratch directory {}: {e}", dir.display());
    }
    dir
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_shared_ground_truth() {
        let gt = require("data/trajectories/groundtruth/fr1_xyz.txt");
        let text = std::fs::read_to_string(gt).unwrap();
        assert!(text.lines().filter(|l| !l.starts_with('#')).count() > 1000);
    }

    #[test]
    fn missing_files_are_none() {
        assert!(find("data/definitely-not-here.txt").is_none());
    }
}

//! The run directory and the map file as places to write to.
//!
//! [`OutputDir::prepare`] creates the run directory, checks that a file can be created in it
//! and takes an exclusive lock on it (`.sg-slam.lock`, `flock(2)`), so that two runs writing
//! into the same folder cannot leave a mixed set of outputs: the second run is refused before
//! its first frame. [`check_map_target`] does the same checks for `--save-map FILE`.
//!
//! Every output is written on its own ([`OutputDir::write`]): into a temporary file beside
//! its final name, then renamed, so a file is either the complete new version or absent. A
//! failure (full disk, a folder in the way) removes the temporary file, is recorded in the
//! [`OutputsReport`] and does not stop the other outputs.

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::{bail, Context};
use sg_geometry::trajectory::Trajectory;

/// Name of the lock file inside the run directory.
pub const LOCK_FILE: &str = ".sg-slam.lock";

/// Suffix of the temporary files outputs are written to before they are renamed.
const PARTIAL_SUFFIX: &str = ".sg-slam-partial";

/// The names of the outputs written so far in a run, shared with whoever wants to tell
/// (the second Ctrl-C of `sg-slam run` prints them).
#[derive(Debug, Clone, Default)]
pub struct OutputLog(Arc<Mutex<Vec<String>>>);

impl OutputLog {
    /// A new, empty log.
    pub fn new() -> Self {
        Self::default()
    }

    /// The outputs written so far, in order.
    pub fn written(&self) -> Vec<String> {
        self.0.lock().map(|v| v.clone()).unwrap_or_default()
    }

    fn push(&self, name: &str) {
        if let Ok(mut v) = self.0.lock() {
            v.push(name.to_string());
        }
    }
}

/// One output that could not be written.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FailedOutput {
    /// The file.
    pub file: String,
    /// Why.
    pub error: String,
}

/// What [`System::shutdown`](super::System::shutdown) wrote and what it could not write.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct OutputsReport {
    /// Files written, in order (names inside the run directory; the map file by its path).
    pub written: Vec<String>,
    /// Files that could not be written, with the reason.
    pub failed: Vec<FailedOutput>,
}

impl OutputsReport {
    /// True when every output was written.
    pub fn complete(&self) -> bool {
        self.failed.is_empty()
    }

    /// Records the result of writing `name`.
    pub fn record(&mut self, name: &str, result: anyhow::Result<()>) {
        match result {
            Ok(()) => self.written.push(name.to_string()),
            Err(e) => {
                tracing::error!("{name} not written: {e:#}");
                self.failed.push(FailedOutput {
                    file: name.to_string(),
                    error: format!("{e:#}"),
                });
            }
        }
    }
}

impl std::fmt::Display for OutputsReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let written = if self.written.is_empty() {
            "nothing".to_string()
        } else {
            self.written.join(", ")
        };
        write!(f, "written: {written}; not written:")?;
        for failed in &self.failed {
            write!(f, " {} ({})", failed.file, failed.error)?;
            if Some(failed) != self.failed.last() {
                f.write_str(";")?;
            }
        }
        Ok(())
    }
}

/// The error of a run whose outputs were not all written; it carries the run's summary (with
/// [`OutputsReport`] in `outputs`) so that a caller can still show it.
#[derive(Debug)]
pub struct IncompleteOutputs {
    /// The run's summary.
    pub summary: Box<super::RunSummary>,
}

impl std::fmt::Display for IncompleteOutputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "not every output was written into {}: {}",
            self.summary.out_dir.display(),
            self.summary.outputs
        )
    }
}

impl std::error::Error for IncompleteOutputs {}

/// The map products of a run, for [`OutputDir::write_map_files`].
pub(super) struct MapFiles<'a> {
    pub camera_trajectory: &'a Trajectory,
    pub keyframe_trajectory: &'a Trajectory,
    pub objects_json: &'a str,
    pub tree: &'a sg_octree::OcTree,
    pub cloud: &'a sg_pointcloud::PointCloud,
    /// The 2D grid, or why it could not be made.
    pub grid: anyhow::Result<sg_octree::OccupancyGrid2D>,
    pub frames_csv: String,
}

/// A locked, writable run directory.
#[derive(Debug)]
pub struct OutputDir {
    path: PathBuf,
    /// Holds the `flock` for as long as the run lives.
    _lock: File,
    log: OutputLog,
}

impl OutputDir {
    /// Creates `path` (and its parents) when missing, checks that files can be created in it
    /// and locks it against other runs. Fails when another process holds the lock.
    pub fn prepare(path: &Path) -> anyhow::Result<Self> {
        if path.exists() && !path.is_dir() {
            bail!(
                "output folder {} is a file, not a folder (--out names the folder the outputs go into)",
                path.display()
            );
        }
        std::fs::create_dir_all(path)
            .with_context(|| format!("cannot create the output folder {}", path.display()))?;
        let lock_path = path.join(LOCK_FILE);
        let mut lock = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock_path)
            .with_context(|| {
                format!(
                    "the output folder {} is not writable (creating {LOCK_FILE})",
                    path.display()
                )
            })?;
        if !try_lock_exclusive(&lock)? {
            let holder = std::fs::read_to_string(&lock_path).unwrap_or_default();
            let holder = holder.trim();
            bail!(
                "the output folder {} is in use by another sg-slam run{}; use another --out or \
                 wait for it to finish",
                path.display(),
                if holder.is_empty() {
                    String::new()
                } else {
                    format!(" (process {holder})")
                }
            );
        }
        lock.set_len(0)
            .and_then(|()| write!(lock, "{}", std::process::id()))
            .and_then(|()| lock.flush())
            .with_context(|| {
                format!(
                    "the output folder {} is not writable (writing {LOCK_FILE})",
                    path.display()
                )
            })?;
        remove_stale_partials(path);
        Ok(Self {
            path: path.to_path_buf(),
            _lock: lock,
            log: OutputLog::new(),
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Shares the log of written outputs with `log` (the caller keeps a clone).
    pub fn set_log(&mut self, log: OutputLog) {
        self.log = log;
    }

    /// Writes `name` inside the folder from `bytes` (temporary file, then rename).
    pub fn write(&self, name: &str, bytes: anyhow::Result<Vec<u8>>) -> anyhow::Result<()> {
        let bytes = bytes.with_context(|| format!("encoding {name}"))?;
        write_atomically(&self.path.join(name), &bytes)?;
        self.log.push(name);
        Ok(())
    }

    /// [`OutputDir::write`], the result recorded in `report`.
    pub fn write_recorded(
        &self,
        report: &mut OutputsReport,
        name: &str,
        bytes: anyhow::Result<Vec<u8>>,
    ) {
        report.record(name, self.write(name, bytes));
    }

    /// Writes the map products of a run (each on its own, see the [module docs](self)):
    /// `CameraTrajectory.txt`, `KeyFrameTrajectory.txt`, `objects.json`, `octomap.bt`,
    /// `cloud.ply`, `map.pgm` + `map.yaml` and `frames.csv`.
    pub(super) fn write_map_files(&self, files: MapFiles<'_>, report: &mut OutputsReport) {
        self.write_recorded(
            report,
            "CameraTrajectory.txt",
            tum_trajectory_bytes(files.camera_trajectory),
        );
        self.write_recorded(
            report,
            "KeyFrameTrajectory.txt",
            tum_trajectory_bytes(files.keyframe_trajectory),
        );
        self.write_recorded(
            report,
            "objects.json",
            Ok(files.objects_json.as_bytes().to_vec()),
        );
        self.write_recorded(report, "octomap.bt", Ok(files.tree.to_bt_bytes()));
        let mut ply = Vec::new();
        let encoded = sg_pointcloud::io::write_ply_to(
            &mut ply,
            files.cloud,
            sg_pointcloud::PlyEncoding::BinaryLittleEndian,
        );
        self.write_recorded(
            report,
            "cloud.ply",
            encoded.map(|()| ply).map_err(anyhow::Error::from),
        );
        // The grid along `map`'s axes, as the live `/map` message carries it, so map_server
        // loads the cells the node publishes (see `sg_ros::map_grid`).
        let grid = files.grid.and_then(|grid| {
            sg_ros::map_grid::grid_in_map(&grid, &sg_ros::map_from_world())
                .map_err(anyhow::Error::from)
        });
        match grid {
            Ok(in_map) => {
                self.write_recorded(report, "map.pgm", Ok(in_map.grid.to_pgm_bytes()));
                self.write_recorded(
                    report,
                    "map.yaml",
                    Ok(sg_ros::map_grid::map_server_yaml(&in_map, "map.pgm").into_bytes()),
                );
            }
            Err(e) => {
                let e = format!("{e:#}");
                for name in ["map.pgm", "map.yaml"] {
                    report.record(name, Err(anyhow::anyhow!("the 2D grid: {e}")));
                }
            }
        }
        self.write_recorded(report, "frames.csv", Ok(files.frames_csv.into_bytes()));
    }

    /// Records `name` (a file written elsewhere, e.g. the map) in the log.
    pub fn log_written(&self, name: &str) {
        self.log.push(name);
    }
}

/// Checks that `path` can receive the map file at the end of the run: not a folder, its
/// folder created when missing and writable.
pub fn check_map_target(path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!(
            "--save-map {} is a folder; give a file name (e.g. {})",
            path.display(),
            path.join("run.map").display()
        );
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).with_context(|| {
        format!(
            "--save-map {}: cannot create its folder {}",
            path.display(),
            parent.display()
        )
    })?;
    let probe = partial_path(path);
    File::create(&probe)
        .with_context(|| {
            format!(
                "--save-map {}: cannot create a file in {}",
                path.display(),
                parent.display()
            )
        })
        .map(drop)?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file beside it; on failure the temporary file
/// is removed and `path` is left as it was.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = partial_path(path);
    let result = (|| -> std::io::Result<()> {
        let mut file = File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("writing {}", path.display()));
    }
    Ok(())
}

/// A TUM trajectory file's bytes; refuses non-finite poses (no reader accepts them).
pub fn tum_trajectory_bytes(trajectory: &Trajectory) -> anyhow::Result<Vec<u8>> {
    if let Some(index) = trajectory.poses.iter().position(|p| {
        let t = p.pose.translation.vector;
        let q = p.pose.rotation.quaternion().coords;
        !(p.timestamp.is_finite()
            && t.iter().all(|v| v.is_finite())
            && q.iter().all(|v| v.is_finite()))
    }) {
        bail!("pose {index} has a non-finite value");
    }
    Ok(sg_dataset::trajectory_file::format_tum_trajectory(trajectory, None).into_bytes())
}

fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(PARTIAL_SUFFIX);
    PathBuf::from(name)
}

/// Temporary files left by a run that was killed while writing (the lock is ours, so no
/// other run is writing them).
fn remove_stale_partials(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        if entry
            .file_name()
            .to_string_lossy()
            .ends_with(PARTIAL_SUFFIX)
        {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// `flock(LOCK_EX | LOCK_NB)`: `Ok(false)` when another open file description holds it.
fn try_lock_exclusive(file: &File) -> anyhow::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: `flock` only reads the descriptor, which `file` keeps open for this call.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e).context("locking the output folder")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_folder_is_refused_and_released_on_drop() {
        let dir = sg_testdata::scratch_dir("outputs-lock");
        let first = OutputDir::prepare(&dir).expect("first");
        let err = OutputDir::prepare(&dir).expect_err("second");
        let text = format!("{err:#}");
        assert!(text.contains("in use by another sg-slam run"), "{text}");
        assert!(text.contains(&std::process::id().to_string()), "{text}");
        drop(first);
        OutputDir::prepare(&dir).expect("free again");
    }

    #[test]
    fn a_failed_write_leaves_no_partial_file_and_the_old_file_untouched() {
        let dir = sg_testdata::scratch_dir("outputs-atomic");
        let out = OutputDir::prepare(&dir).expect("prepare");
        out.write("a.txt", Ok(b"one".to_vec())).expect("write");
        std::fs::create_dir_all(dir.join("b.txt")).expect("a folder in the way");
        let err = out.write("b.txt", Ok(b"two".to_vec())).expect_err("folder");
        assert!(format!("{err:#}").contains("b.txt"), "{err:#}");
        let err = out
            .write("a.txt", Err(anyhow::anyhow!("encoder failed")))
            .expect_err("encoding");
        assert!(format!("{err:#}").contains("encoder failed"), "{err:#}");
        assert_eq!(std::fs::read(dir.join("a.txt")).expect("a"), b"one");
        let names: Vec<String> = std::fs::read_dir(&dir)
            .expect("list")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert!(
            !names.iter().any(|n| n.ends_with(PARTIAL_SUFFIX)),
            "{names:?}"
        );
        assert_eq!(out.log.written(), ["a.txt"]);
    }

    #[test]
    fn map_targets_are_checked() {
        let dir = sg_testdata::scratch_dir("outputs-map-target");
        let err = check_map_target(&dir).expect_err("a folder");
        assert!(format!("{err:#}").contains("is a folder"), "{err:#}");
        check_map_target(&dir.join("new/sub/run.map")).expect("folders created");
        assert!(dir.join("new/sub").is_dir());
        assert!(!dir.join("new/sub/run.map").exists());
        std::fs::write(dir.join("file"), "x").expect("file");
        let err = check_map_target(&dir.join("file/run.map")).expect_err("under a file");
        assert!(
            format!("{err:#}").contains("cannot create its folder"),
            "{err:#}"
        );
    }
}

//! Finding model directories: an explicit directory, then a documented default search path.
//!
//! [`ModelSearch::find`] tries, in this order, and takes the first directory that holds model
//! files (a darknet `.cfg` + `.weights` pair or an `.onnx` file):
//!
//! 1. the explicit directory (`--model DIR`), when given. If it does not exist and is a bare
//!    name without a path separator (`--model yolox-nano-coco`), that name is searched in the
//!    locations below instead of the default name;
//! 2. `$SG_MODEL_DIR` itself, then `$SG_MODEL_DIR/<name>`;
//! 3. `../shared/models/<name>` relative to the working directory (the project's shared folder
//!    beside the repository);
//! 4. `<dir>/../shared/models/<name>` for the executable's directory and its ancestors, and for
//!    the workspace this crate was built in (so `target/release/sg-slam` finds the shared folder
//!    beside its workspace from any working directory);
//! 5. `$XDG_DATA_HOME/sg-slam/models/<name>`, by default `~/.local/share/sg-slam/models/<name>`.
//!
//! When nothing matches, the error lists every directory that was tried.
//!
//! ```
//! use sg_detect::locate::ModelSearch;
//!
//! let search = ModelSearch::new("no-such-model-anywhere");
//! let err = search.find().unwrap_err();
//! assert!(err.to_string().contains("no-such-model-anywhere"));
//! ```

use std::path::{Path, PathBuf};

use crate::DetectError;

/// The default model: MobileNetV2-YOLOv3-Nano on PASCAL VOC.
pub const DEFAULT_MODEL_NAME: &str = "mobilenetv2-yolov3-nano-voc";
/// Environment variable naming a model directory or a folder of model directories.
pub const MODEL_DIR_VAR: &str = "SG_MODEL_DIR";

/// Whether `dir` holds model files: a `.cfg` + `.weights` pair or an `.onnx` file.
pub fn is_model_dir(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let (mut cfg, mut weights, mut onnx) = (false, false, false);
    for entry in entries.flatten() {
        let path = entry.path();
        match path.extension().and_then(|e| e.to_str()) {
            Some("cfg") => cfg = true,
            Some("weights") => weights = true,
            Some("onnx") => onnx = true,
            _ => {}
        }
    }
    (cfg && weights) || onnx
}

/// A model search: what to look for and where (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct ModelSearch {
    /// Model name looked for in the default locations.
    pub name: String,
    /// Explicit directory (`--model DIR`).
    pub explicit: Option<PathBuf>,
    /// Value of `$SG_MODEL_DIR`.
    pub env_dir: Option<PathBuf>,
    /// Working directory.
    pub working_dir: Option<PathBuf>,
    /// The running executable.
    pub executable: Option<PathBuf>,
    /// The workspace root this crate was built in.
    pub build_workspace: Option<PathBuf>,
    /// User data directory (`$XDG_DATA_HOME` or `~/.local/share`).
    pub user_data_dir: Option<PathBuf>,
}

impl ModelSearch {
    /// A search for model `name` with the locations taken from this process's environment.
    pub fn new(name: &str) -> Self {
        let non_empty = |v: std::ffi::OsString| (!v.is_empty()).then(|| PathBuf::from(v));
        let user_data_dir = std::env::var_os("XDG_DATA_HOME")
            .and_then(non_empty)
            .or_else(|| {
                std::env::var_os("HOME")
                    .and_then(non_empty)
                    .map(|h| h.join(".local").join("share"))
            });
        Self {
            name: name.to_string(),
            explicit: None,
            env_dir: std::env::var_os(MODEL_DIR_VAR).and_then(non_empty),
            working_dir: std::env::current_dir().ok(),
            executable: std::env::current_exe().ok(),
            build_workspace: Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("..")),
            user_data_dir,
        }
    }

    /// Sets the explicit directory (`--model DIR`).
    pub fn with_explicit(mut self, dir: Option<impl Into<PathBuf>>) -> Self {
        self.explicit = dir.map(Into::into);
        self
    }

    /// Every directory the search tries, in order (lexically normalised, duplicates removed).
    pub fn candidates(&self) -> Vec<PathBuf> {
        let mut name = self.name.clone();
        let mut out = Vec::new();
        if let Some(explicit) = &self.explicit {
            let bare_name = explicit.components().count() == 1 && !explicit.exists();
            if !bare_name {
                return vec![explicit.clone()];
            }
            name = explicit.to_string_lossy().into_owned();
        }
        let shared = |base: &Path| base.join("..").join("shared").join("models").join(&name);
        if let Some(env_dir) = &self.env_dir {
            out.push(env_dir.clone());
            out.push(env_dir.join(&name));
        }
        if let Some(cwd) = &self.working_dir {
            out.push(shared(cwd));
        }
        if let Some(exe) = &self.executable {
            for ancestor in exe.ancestors().skip(1).take(5) {
                out.push(shared(ancestor));
            }
        }
        if let Some(ws) = &self.build_workspace {
            out.push(shared(ws));
        }
        if let Some(user) = &self.user_data_dir {
            out.push(user.join("sg-slam").join("models").join(&name));
        }
        let mut unique: Vec<PathBuf> = Vec::with_capacity(out.len());
        let mut seen = std::collections::HashSet::new();
        for path in out {
            let key = normalise(&path);
            if seen.insert(key.clone()) {
                unique.push(key);
            }
        }
        unique
    }

    /// The first candidate that holds model files, or [`DetectError::ModelNotFound`] listing
    /// every candidate tried.
    pub fn find(&self) -> Result<PathBuf, DetectError> {
        let candidates = self.candidates();
        if let Some(found) = candidates.iter().find(|dir| is_model_dir(dir)) {
            return Ok(found.clone());
        }
        let name = self
            .explicit
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| self.name.clone());
        Err(DetectError::ModelNotFound {
            name,
            searched: candidates,
        })
    }
}

/// Removes `.` and resolves `..` lexically (no file-system access), so messages show
/// `/work/shared/models/x` rather than `/work/main/../shared/models/x`.
fn normalise(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for component in path.components() {
        match component {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn empty_search(name: &str) -> ModelSearch {
        ModelSearch {
            name: name.to_string(),
            explicit: None,
            env_dir: None,
            working_dir: None,
            executable: None,
            build_workspace: None,
            user_data_dir: None,
        }
    }

    fn make_model_dir(root: &Path, name: &str) -> PathBuf {
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("model.cfg"), "[net]\n").unwrap();
        std::fs::write(dir.join("model.weights"), [0u8; 4]).unwrap();
        dir
    }

    #[test]
    fn search_order_is_explicit_env_cwd_exe_user() {
        let root = sg_testdata::scratch_dir("sg-detect-locate-order");
        let mut search = empty_search("m");
        search.env_dir = Some(root.join("env"));
        search.working_dir = Some(root.join("ws"));
        search.executable = Some(root.join("ws/target/release/sg-slam"));
        search.user_data_dir = Some(root.join("home/.local/share"));
        let candidates = search.candidates();
        let expected: Vec<PathBuf> = vec![
            root.join("env"),
            root.join("env/m"),
            root.join("shared/models/m"),
            root.join("ws/target/shared/models/m"),
            root.join("ws/shared/models/m"),
            root.join("home/.local/share/sg-slam/models/m"),
        ];
        assert_eq!(&candidates[..3], &expected[..3]);
        assert_eq!(candidates.last(), expected.last());
        // Nothing exists yet: the error lists the candidates.
        let err = search.find().unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("env/m") && text.contains("sg-slam/models/m"),
            "{text}"
        );
        // The user directory is found when it is the only one with model files ...
        let user = make_model_dir(&root.join("home/.local/share/sg-slam/models"), "m");
        assert_eq!(search.find().unwrap(), normalise(&user));
        // ... and the shared folder beside the working directory wins over it.
        let shared = make_model_dir(&root.join("shared/models"), "m");
        assert_eq!(search.find().unwrap(), normalise(&shared));
        // $SG_MODEL_DIR pointing straight at a model directory wins over both.
        let env = make_model_dir(&root, "env");
        assert_eq!(search.find().unwrap(), normalise(&env));
    }

    #[test]
    fn explicit_directory_is_the_only_candidate_unless_a_bare_name() {
        let root = sg_testdata::scratch_dir("sg-detect-locate-explicit");
        let shared = make_model_dir(&root.join("shared/models"), "other");
        let mut search = empty_search(DEFAULT_MODEL_NAME);
        search.working_dir = Some(root.join("ws"));
        let missing = root.join("nope");
        let err = search
            .clone()
            .with_explicit(Some(&missing))
            .find()
            .unwrap_err();
        match err {
            DetectError::ModelNotFound { searched, .. } => assert_eq!(searched, vec![missing]),
            other => panic!("unexpected {other}"),
        }
        let found = search.with_explicit(Some("other")).find().unwrap();
        assert_eq!(found, normalise(&shared));
    }

    #[test]
    fn the_shared_default_model_is_found_from_the_workspace() {
        // The shared folder lies beside the workspace; the build-workspace location finds it
        // whatever the working directory is.
        sg_testdata::require("models/mobilenetv2-yolov3-nano-voc/model.cfg");
        let mut search = ModelSearch::new(DEFAULT_MODEL_NAME);
        search.env_dir = None;
        search.working_dir = Some(PathBuf::from("/"));
        let found = search.find().unwrap();
        assert!(found.join("model.weights").exists(), "{}", found.display());
    }
}

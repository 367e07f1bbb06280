//! The scene open in the viewer: where it came from, reloading when its files change on disk
//! (keeping the last good scene when a reload fails), and saving the live parameters back
//! atomically with a `.bak` of the previous version.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use crate::scene::{self, BehaviourMapFile, FsSource, LoadError, LoadedScene};
use crate::sim::Behaviour;

/// Why a save failed. The file on disk is untouched in every case.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    /// The built-in scene has no file of its own; export it to a folder first.
    #[error("the built-in scene has no file to save to: export it to a folder first")]
    Builtin,
    /// Serialising the scene failed.
    #[error("{path}: cannot write the scene as RON: {message}")]
    Serialize {
        /// The scene file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// What [`Document::poll`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reload {
    /// No file changed.
    Unchanged,
    /// A file changed and the scene was loaded again.
    Reloaded,
    /// A file changed but the scene did not load; the previous one stays, and the error is
    /// in [`Document::error`].
    Failed,
}

/// Modification stamp of one file: `None` when it cannot be read.
type Stamp = Option<(SystemTime, u64)>;

fn stamp(path: &Path) -> Stamp {
    let meta = fs::metadata(path).ok()?;
    Some((meta.modified().ok()?, meta.len()))
}

/// A scene being viewed.
pub struct Document {
    /// The last scene that loaded.
    pub scene: LoadedScene,
    /// Whether it is the built-in scene (which has no file to save to).
    pub builtin: bool,
    /// The error of the last failed load or reload, shown until the next good one.
    pub error: Option<LoadError>,
    stamps: Vec<(PathBuf, Stamp)>,
    /// Each mesh's per-vertex behaviours as loaded, to tell which meshes were painted.
    loaded_maps: Vec<Vec<Behaviour>>,
}

impl Document {
    /// Opens a scene file.
    pub fn open(path: &Path) -> Result<Self, LoadError> {
        Ok(Self::new(scene::load_scene(&FsSource, path)?, false))
    }

    /// Opens the scene built into the binary.
    pub fn builtin() -> Result<Self, LoadError> {
        Ok(Self::new(scene::load_builtin()?, true))
    }

    fn new(scene: LoadedScene, builtin: bool) -> Self {
        let mut d = Self {
            loaded_maps: Vec::new(),
            stamps: Vec::new(),
            scene,
            builtin,
            error: None,
        };
        d.remember_loaded();
        d
    }

    fn remember_loaded(&mut self) {
        self.loaded_maps = self
            .scene
            .world
            .meshes
            .iter()
            .map(|m| m.requested.clone())
            .collect();
        self.restamp();
    }

    fn restamp(&mut self) {
        self.stamps = if self.builtin {
            Vec::new()
        } else {
            self.scene
                .files
                .iter()
                .map(|p| (p.clone(), stamp(p)))
                .collect()
        };
    }

    /// The scene file.
    pub fn path(&self) -> &Path {
        &self.scene.path
    }

    /// Whether any file the scene read has changed since it was loaded or saved.
    pub fn changed_on_disk(&self) -> bool {
        self.stamps.iter().any(|(p, s)| stamp(p) != *s)
    }

    /// Loads the scene file again. On failure the current scene stays and the error is kept
    /// (and returned); it is not retried until a file changes again.
    pub fn reload(&mut self) -> Result<(), LoadError> {
        if self.builtin {
            return Ok(());
        }
        match scene::load_scene(&FsSource, &self.scene.path) {
            Ok(s) => {
                self.scene = s;
                self.error = None;
                self.remember_loaded();
                Ok(())
            }
            Err(e) => {
                self.error = Some(e.clone());
                self.restamp();
                Err(e)
            }
        }
    }

    /// Reloads when a file changed on disk.
    pub fn poll(&mut self) -> Reload {
        if !self.changed_on_disk() {
            return Reload::Unchanged;
        }
        match self.reload() {
            Ok(()) => Reload::Reloaded,
            Err(_) => Reload::Failed,
        }
    }

    /// Whether mesh `k`'s behaviours differ from what its files give.
    pub fn painted(&self, k: usize) -> bool {
        match (self.scene.world.meshes.get(k), self.loaded_maps.get(k)) {
            (Some(m), Some(loaded)) => m.requested != *loaded,
            _ => false,
        }
    }

    /// Copies the live simulation parameters into the scene description: each mesh's
    /// parameters and painted behaviours, the forces and the solver.
    pub fn sync_from_world(&mut self) {
        let painted: Vec<bool> = (0..self.scene.world.meshes.len())
            .map(|k| self.painted(k))
            .collect();
        let world = &self.scene.world;
        for ((desc, m), painted) in self
            .scene
            .file
            .character
            .meshes
            .iter_mut()
            .zip(&world.meshes)
            .zip(painted)
        {
            desc.params = m.params.clone();
            if painted {
                desc.painted = Some(BehaviourMapFile::encode(&m.requested));
            }
        }
        self.scene.file.forces = world.forces.clone();
        self.scene.file.solver = world.solver.clone();
    }

    /// Writes the live parameters back to the scene file atomically, keeping the previous
    /// version as `NAME.ron.bak`. Returns the path written.
    pub fn save(&mut self) -> Result<PathBuf, SaveError> {
        if self.builtin {
            return Err(SaveError::Builtin);
        }
        self.sync_from_world();
        let path = self.scene.path.clone();
        let text = scene::to_ron(&self.scene.file).map_err(|e| SaveError::Serialize {
            path: path.clone(),
            message: e.to_string(),
        })?;
        write_atomic(&path, text.as_bytes()).map_err(|source| SaveError::Io {
            path: path.clone(),
            source,
        })?;
        // What is on disk is now what is simulated: later paint compares against it, and our
        // own write must not trigger a reload.
        self.remember_loaded();
        Ok(path)
    }

    /// Writes the built-in scene and every asset it names under `dir` (keeping their
    /// relative layout), saves the live parameters into the copy of the scene, and makes
    /// that copy the open document. Returns the scene path.
    pub fn export_builtin(&mut self, dir: &Path) -> Result<PathBuf, SaveError> {
        for (rel, text) in scene::builtin().files {
            let path = dir.join(rel);
            if let Some(parent) = path.parent() {
                fs::create_dir_all(parent).map_err(|source| SaveError::Io {
                    path: parent.to_path_buf(),
                    source,
                })?;
            }
            if path.exists() && *rel != scene::BUILTIN_SCENE {
                // Never overwrite someone's edited asset; the scene itself is saved with a .bak.
                continue;
            }
            if *rel != scene::BUILTIN_SCENE {
                write_atomic(&path, text.as_bytes())
                    .map_err(|source| SaveError::Io { path, source })?;
            }
        }
        let scene_path = dir.join(scene::BUILTIN_SCENE);
        let root = dir.to_path_buf();
        self.scene.path = scene_path.clone();
        self.scene.files = self.scene.files.iter().map(|p| root.join(p)).collect();
        self.builtin = false;
        self.save()
    }
}

/// Replaces `path` with `bytes` so that a reader sees either the old file or the new one,
/// never a part: the bytes go to a temporary file in the same folder, are flushed to disk,
/// the old file is copied to `NAME.bak` (e.g. `scene.ron.bak`), and the temporary file is
/// renamed over `path`. On error the old file is left as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| std::io::Error::other("expected a file path, got a folder"))?;
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty());
    let tmp = dir
        .unwrap_or(Path::new("."))
        .join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        if path.exists() {
            fs::copy(path, backup_path(path))?;
        }
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Where [`write_atomic`] keeps the previous version of `path`.
pub fn backup_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".bak");
    PathBuf::from(s)
}

//! The scene open in the viewer: where it came from, reloading when its files change on disk
//! (keeping the last good scene when a reload fails), and saving the live parameters back
//! atomically with a `.bak` of the previous version.

use std::ffi::OsString;
use std::fs;
use std::io::{self, ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::SystemTime;

use crate::scene::{self, BehaviourMapFile, FsSource, LoadError, LoadedScene};
use crate::sim::Behaviour;

/// Why a save failed. The file on disk is untouched in every case.
///
/// `Display` already carries the I/O reason (the viewer prints only `{e}`), so
/// [`std::error::Error::source`] is `None`: reporters that walk the chain (`{e:#}`) would
/// otherwise print the OS error twice. Match [`SaveError::Io`] to reach the `io::Error`.
#[derive(Debug)]
pub enum SaveError {
    /// The built-in scene has no file of its own; export it to a folder first.
    Builtin,
    /// Serialising the scene failed.
    Serialize {
        /// The scene file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The file system refused.
    Io {
        /// The file being written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

impl std::fmt::Display for SaveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Builtin => f.write_str(
                "the built-in scene has no file to save to: export it to a folder first",
            ),
            Self::Serialize { path, message } => write!(
                f,
                "{}: cannot write the scene as RON: {message}",
                path.display()
            ),
            // The refusal already names the file.
            Self::Io { source, .. } if is_read_only_error(source) => write!(f, "{source}"),
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for SaveError {}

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
    /// A motion file played instead of the scene's own (given on the command line or
    /// dropped on the window).
    pub motion: Option<PathBuf>,
    stamps: Vec<(PathBuf, Stamp)>,
    /// Each mesh's per-vertex behaviours as loaded, to tell which meshes were painted.
    loaded_maps: Vec<Vec<Behaviour>>,
}

impl Document {
    /// Opens a scene file.
    pub fn open(path: &Path) -> Result<Self, LoadError> {
        Self::open_with(path, None)
    }

    /// Opens a scene file playing `motion` (a BVH or glTF file, say) instead of its own.
    pub fn open_with(path: &Path, motion: Option<&Path>) -> Result<Self, LoadError> {
        let mut d = Self::new(scene::load_scene_with(&FsSource, path, motion)?, false);
        d.motion = motion.map(Path::to_path_buf);
        Ok(d)
    }

    /// Opens the scene built into the binary.
    pub fn builtin() -> Result<Self, LoadError> {
        Self::builtin_with(None)
    }

    /// Opens the scene built into the binary, playing `motion` instead of its own.
    pub fn builtin_with(motion: Option<&Path>) -> Result<Self, LoadError> {
        let scene =
            scene::load_scene_with(&scene::builtin(), Path::new(scene::BUILTIN_SCENE), motion)?;
        let mut d = Self::new(scene, true);
        d.motion = motion.map(Path::to_path_buf);
        Ok(d)
    }

    /// Plays a motion file on the current character (a BVH dropped on the window); on
    /// failure the scene stays as it was.
    pub fn play_motion(&mut self, motion: &Path) -> Result<(), LoadError> {
        let scene = if self.builtin {
            scene::load_scene_with(
                &scene::builtin(),
                Path::new(scene::BUILTIN_SCENE),
                Some(motion),
            )
        } else {
            scene::load_scene_with(&FsSource, &self.scene.path, Some(motion))
        }?;
        self.scene = scene;
        self.motion = Some(motion.to_path_buf());
        self.error = None;
        self.remember_loaded();
        Ok(())
    }

    fn new(scene: LoadedScene, builtin: bool) -> Self {
        let mut d = Self {
            loaded_maps: Vec::new(),
            stamps: Vec::new(),
            scene,
            builtin,
            error: None,
            motion: None,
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
        match scene::load_scene_with(&FsSource, &self.scene.path, self.motion.as_deref()) {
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

/// Replaces `path` with `bytes` so that a reader, or a crash at any moment, sees either the
/// old file or the new one, never a part, and the previous version survives as
/// [`backup_path`]`(path)` (e.g. `scene.ron.bak`).
///
/// - The bytes go to a temporary file beside the file actually replaced, because a rename is
///   atomic only within one folder. It takes the old file's mode (and, where allowed, owner)
///   before the rename, so a save neither exposes a private scene nor locks its owner out.
/// - The `.bak` is written the same way ([`write_backup`]), so a full disk halfway through
///   leaves the previous backup whole rather than empty or cut short.
/// - A symlinked `path` is saved through: the link stays a link and its final target gets the
///   bytes, so a scene shared by links is not silently forked into a private copy. The `.bak`
///   goes beside the link, not the target, because the link is the name the user opened and
///   the one the viewer reports the backup under.
/// - A file without write permission is refused with [`ErrorKind::PermissionDenied`] before
///   anything is written. The bits are checked here rather than left to the OS because root,
///   which the OS lets write anyway, should respect the user's read-only mark too.
///
/// On error the file is as it was, no temporary file remains, and the `.bak` holds either its
/// previous content or a copy of the unchanged file. The folders are flushed after the
/// renames so that a save reported as done survives a power cut.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let target = resolve_links(path)?;
    let old = match fs::metadata(&target) {
        Ok(meta) => Some(meta),
        Err(e) if e.kind() == ErrorKind::NotFound => None,
        Err(e) => return Err(e),
    };
    if let Some(meta) = &old {
        if !meta.is_file() {
            return Err(io::Error::other(format!(
                "{} is not a regular file",
                shown(path, &target)
            )));
        }
        if meta.permissions().readonly() {
            return Err(io::Error::new(
                ErrorKind::PermissionDenied,
                ReadOnly(shown(path, &target)),
            ));
        }
    }
    let (tmp, mut file) = create_temp_beside(&target)?;
    file.write_all(bytes)?;
    if let Some(meta) = &old {
        copy_owner_and_mode(&file, meta)?;
    }
    file.sync_all()?;
    drop(file);
    if old.is_some() {
        write_backup(path)?;
    }
    tmp.rename_to(&target)?;
    sync_folder(&target)
}

/// Copies the current contents of `path` (through a symlink) to [`backup_path`]`(path)`
/// (beside the link) and returns that path. The copy goes to a temporary file that is
/// renamed over the old backup only once complete and flushed, so a full disk or a read
/// error mid-copy leaves the old backup exactly as it was.
pub fn write_backup(path: &Path) -> io::Result<PathBuf> {
    let bak = backup_path(path);
    let mut src = fs::File::open(path)?;
    let meta = src.metadata()?;
    let (tmp, mut file) = create_temp_beside(&bak)?;
    io::copy(&mut src, &mut file)?;
    // A backup of a private scene must stay private.
    copy_owner_and_mode(&file, &meta)?;
    file.sync_all()?;
    drop(file);
    tmp.rename_to(&bak)?;
    sync_folder(&bak)?;
    Ok(bak)
}

/// The payload of the refusal to save over a read-only file, told apart from the OS's own
/// `PermissionDenied` so that [`SaveError`] does not name the file twice.
#[derive(Debug)]
struct ReadOnly(String);

impl std::fmt::Display for ReadOnly {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} is read-only; nothing was saved (make it writable to save over it)",
            self.0
        )
    }
}

impl std::error::Error for ReadOnly {}

fn is_read_only_error(e: &io::Error) -> bool {
    e.get_ref().is_some_and(|inner| inner.is::<ReadOnly>())
}

/// `path`, and where it really leads when that differs.
fn shown(path: &Path, target: &Path) -> String {
    if path == target {
        path.display().to_string()
    } else {
        format!("{} (-> {})", path.display(), target.display())
    }
}

/// Follows `path` through symlinks to the file they end at, which need not exist yet.
/// Only the last component matters (a rename through a linked folder lands in the real
/// folder), and unlike `fs::canonicalize` this works for a link to a file not yet written.
fn resolve_links(path: &Path) -> io::Result<PathBuf> {
    // Linux's own limit; beyond it the links surely loop.
    const MAX_HOPS: usize = 40;
    let mut p = path.to_path_buf();
    for _ in 0..MAX_HOPS {
        match fs::symlink_metadata(&p) {
            Ok(meta) if meta.file_type().is_symlink() => {
                // A relative link is relative to the folder holding it.
                p = folder_of(&p).join(fs::read_link(&p)?);
            }
            Ok(_) => return Ok(p),
            Err(e) if e.kind() == ErrorKind::NotFound => return Ok(p),
            Err(e) => return Err(e),
        }
    }
    Err(io::Error::other(format!(
        "{}: too many levels of symbolic links",
        path.display()
    )))
}

fn folder_of(file: &Path) -> &Path {
    file.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A temporary file's name, removed when dropped unless [`TempPath::rename_to`] moved it
/// into place, so that no error (or panic) between creating and renaming leaves one behind.
struct TempPath {
    path: PathBuf,
    renamed: bool,
}

impl TempPath {
    fn rename_to(mut self, dest: &Path) -> io::Result<()> {
        fs::rename(&self.path, dest)?;
        self.renamed = true;
        Ok(())
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        if !self.renamed {
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Creates a new hidden temporary file in `file`'s folder. The name carries the process id
/// and a per-process counter so that two saves at once, from this process or another, never
/// share a file; `create_new` guards against leftovers of a crashed process with the same id.
fn create_temp_beside(file: &Path) -> io::Result<(TempPath, fs::File)> {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = file.file_name().ok_or_else(|| {
        io::Error::other(format!(
            "{}: expected a file path, got a folder",
            file.display()
        ))
    })?;
    let dir = folder_of(file);
    for _ in 0..100 {
        let mut tmp_name = OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(
            ".{}.{}.tmp",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        let path = dir.join(tmp_name);
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(f) => {
                let tmp = TempPath {
                    path,
                    renamed: false,
                };
                return Ok((tmp, f));
            }
            Err(e) if e.kind() == ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(io::Error::new(
        ErrorKind::AlreadyExists,
        format!("{}: no free temporary file name", file.display()),
    ))
}

/// Gives `file` the owner and exact mode bits of the file it will replace.
#[cfg(unix)]
fn copy_owner_and_mode(file: &fs::File, old: &fs::Metadata) -> io::Result<()> {
    use std::os::unix::fs::{fchown, MetadataExt, PermissionsExt};
    let new = file.metadata()?;
    if (new.uid(), new.gid()) != (old.uid(), old.gid()) {
        // Only root may give a file back to another user, and only a member may give it its
        // group; failing that the saver owns the new file, as with any editor.
        if fchown(file, Some(old.uid()), Some(old.gid())).is_err() {
            let _ = fchown(file, None, Some(old.gid()));
        }
    }
    // After the chown, which clears the set-id bits.
    file.set_permissions(fs::Permissions::from_mode(old.mode() & 0o7777))
}

/// Gives `file` the permissions of the file it will replace.
#[cfg(not(unix))]
fn copy_owner_and_mode(file: &fs::File, old: &fs::Metadata) -> io::Result<()> {
    file.set_permissions(old.permissions())
}

/// Makes a rename into `file`'s folder durable: until the folder itself is flushed, a power
/// cut can bring the old entry back.
#[cfg(unix)]
fn sync_folder(file: &Path) -> io::Result<()> {
    match fs::File::open(folder_of(file)).and_then(|d| d.sync_all()) {
        // Some file systems cannot flush a folder; their renames are as durable as they get.
        Err(e) if matches!(e.kind(), ErrorKind::InvalidInput | ErrorKind::Unsupported) => Ok(()),
        r => r,
    }
}

/// Folders cannot be opened as files here; the rename is as durable as the OS makes it.
#[cfg(not(unix))]
fn sync_folder(_file: &Path) -> io::Result<()> {
    Ok(())
}

/// Where [`write_atomic`] keeps the previous version of `path`: beside `path` itself, even
/// when `path` is a symlink to a file elsewhere.
pub fn backup_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".bak");
    PathBuf::from(s)
}

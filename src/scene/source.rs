//! Where asset files come from: the file system, or the copies built into the binary.

use std::path::{Component, Path, PathBuf};

use super::error::LoadError;

/// The largest asset file Drape reads, in bytes. A 1M-vertex OBJ is about 60 MB; anything
/// past this is refused by name before it is read, so a mistaken path (a disk image, a
/// device) cannot exhaust memory.
pub const MAX_FILE_BYTES: u64 = 512 * 1024 * 1024;

/// Reads asset files by path.
pub trait AssetSource {
    /// The file's text.
    fn read(&self, path: &Path) -> Result<String, LoadError>;

    /// The file's bytes (binary formats such as `.glb`).
    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, LoadError> {
        self.read(path).map(String::into_bytes)
    }

    /// The file decoded as an image (PNG), as RGBA.
    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        Err(LoadError::file(
            path,
            "images cannot be read from this source",
        ))
    }

    /// The files in `path` when it is a folder (unsorted, folders inside it left out), or
    /// `None` when it is not one (a file, or nothing: reading it then says which).
    fn list(&self, path: &Path) -> Result<Option<Vec<PathBuf>>, LoadError> {
        let _ = path;
        Ok(None)
    }
}

/// The most entries a listed folder may hold.
pub const MAX_FOLDER_ENTRIES: usize = 1 << 20;

/// The real file system. Only regular files (or links to them) no larger than
/// [`MAX_FILE_BYTES`] are read: a directory, FIFO, socket or device is refused by name, so
/// a wrong path can neither block forever nor read without end.
pub struct FsSource;

/// Reads a regular file of bounded size.
pub fn read_bounded(path: &Path) -> Result<Vec<u8>, LoadError> {
    use std::io::Read;
    log::debug!("reading {}", path.display());
    let meta = std::fs::metadata(path).map_err(|e| io_error(path, &e))?;
    let ft = meta.file_type();
    if !ft.is_file() {
        let what = if ft.is_dir() {
            "a directory"
        } else {
            kind_of_special(&ft)
        };
        return Err(LoadError::file(
            path,
            format!("is {what}: expected a regular file"),
        ));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(LoadError::file(
            path,
            format!(
                "is {} bytes: expected at most {MAX_FILE_BYTES} bytes",
                meta.len()
            ),
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| io_error(path, &e))?;
    // The file may grow between the check and the read; never read past the limit.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io_error(path, &e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(LoadError::file(
            path,
            format!("grew past {MAX_FILE_BYTES} bytes while being read"),
        ));
    }
    Ok(bytes)
}

#[cfg(unix)]
fn kind_of_special(ft: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_fifo() {
        "a FIFO (named pipe)"
    } else if ft.is_socket() {
        "a socket"
    } else if ft.is_block_device() || ft.is_char_device() {
        "a device"
    } else {
        "not a regular file"
    }
}

#[cfg(not(unix))]
fn kind_of_special(_: &std::fs::FileType) -> &'static str {
    "not a regular file"
}

/// The I/O error's own words, without Rust's "(os error N)" suffix.
fn io_error(path: &Path, e: &std::io::Error) -> LoadError {
    let msg = match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".to_string(),
        std::io::ErrorKind::PermissionDenied => "permission denied".to_string(),
        _ => {
            let s = e.to_string();
            match s.find(" (os error") {
                Some(k) => s[..k].to_string(),
                None => s,
            }
        }
    };
    LoadError::file(path, format!("cannot read file: {msg}"))
}

/// Decodes a file's bytes as UTF-8 text; invalid bytes are reported by line and column.
pub fn decode_text(path: &Path, bytes: Vec<u8>) -> Result<String, LoadError> {
    String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..valid];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        // Column in characters; the valid prefix is UTF-8 by definition.
        let col = String::from_utf8_lossy(&before[line_start..])
            .chars()
            .count()
            + 1;
        LoadError::at(
            path,
            line,
            Some(col),
            format!("invalid UTF-8 at byte offset {valid}: expected a UTF-8 text file"),
        )
    })
}

impl AssetSource for FsSource {
    fn read(&self, path: &Path) -> Result<String, LoadError> {
        decode_text(path, read_bounded(path)?)
    }

    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, LoadError> {
        read_bounded(path)
    }

    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        let bytes = read_bounded(path)?;
        decode_image(path, &bytes)
    }

    fn list(&self, path: &Path) -> Result<Option<Vec<PathBuf>>, LoadError> {
        if !std::fs::metadata(path).is_ok_and(|m| m.is_dir()) {
            return Ok(None);
        }
        let mut out = Vec::new();
        for entry in std::fs::read_dir(path).map_err(|e| io_error(path, &e))? {
            let entry = entry.map_err(|e| io_error(path, &e))?;
            if out.len() == MAX_FOLDER_ENTRIES {
                return Err(LoadError::file(
                    path,
                    format!(
                        "holds more than {MAX_FOLDER_ENTRIES} entries: expected a smaller folder"
                    ),
                ));
            }
            // Links are followed: a linked folder is still a folder.
            let p = entry.path();
            if !p.is_dir() {
                out.push(p);
            }
        }
        Ok(Some(out))
    }
}

/// The largest image side accepted, in pixels; checked from the header before decoding.
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// Decodes a PNG or JPEG, refusing absurd dimensions before any
/// pixel buffer is allocated.
pub fn decode_image(path: &Path, bytes: &[u8]) -> Result<image::RgbaImage, LoadError> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| LoadError::file(path, format!("expected a PNG or JPEG image: {e}")))?;
    let (w, h) = reader
        .into_dimensions()
        .map_err(|e| LoadError::file(path, format!("expected a PNG or JPEG image: {e}")))?;
    if w == 0 || h == 0 || w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(LoadError::file(
            path,
            format!("image is {w}x{h}: expected each side between 1 and {MAX_IMAGE_SIDE} pixels"),
        ));
    }
    image::load_from_memory(bytes)
        .map(|i| i.to_rgba8())
        .map_err(|e| LoadError::file(path, format!("expected a PNG or JPEG image: {e}")))
}

/// Files held in memory, by normalised path: for tests, the fuzz harness and tools that
/// build scenes without touching the disk.
#[derive(Clone, Debug, Default)]
pub struct MemorySource {
    files: Vec<(PathBuf, Vec<u8>)>,
}

impl MemorySource {
    /// An empty source.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) a file.
    pub fn insert(&mut self, path: impl AsRef<Path>, bytes: impl Into<Vec<u8>>) {
        let p = normalize(path.as_ref());
        let bytes = bytes.into();
        match self.files.iter_mut().find(|(q, _)| *q == p) {
            Some(slot) => slot.1 = bytes,
            None => self.files.push((p, bytes)),
        }
    }

    fn get(&self, path: &Path) -> Result<&[u8], LoadError> {
        let want = normalize(path);
        self.files
            .iter()
            .find(|(p, _)| *p == want)
            .map(|(_, b)| b.as_slice())
            .ok_or_else(|| LoadError::file(path, "cannot read file: no such file"))
    }
}

impl AssetSource for MemorySource {
    fn read(&self, path: &Path) -> Result<String, LoadError> {
        decode_text(path, self.get(path)?.to_vec())
    }

    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, LoadError> {
        Ok(self.get(path)?.to_vec())
    }

    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        decode_image(path, self.get(path)?)
    }

    fn list(&self, path: &Path) -> Result<Option<Vec<PathBuf>>, LoadError> {
        // A folder holds a file directly; one that holds nothing does not exist.
        let want = normalize(path);
        let files: Vec<PathBuf> = self
            .files
            .iter()
            .filter(|(p, _)| p.parent() == Some(want.as_path()))
            .map(|(p, _)| p.clone())
            .collect();
        Ok((!files.is_empty()).then_some(files))
    }
}

/// Files embedded at compile time, addressed by their path relative to the crate root.
pub struct EmbeddedSource {
    /// (path, contents) pairs.
    pub files: &'static [(&'static str, &'static str)],
}

impl AssetSource for EmbeddedSource {
    fn read(&self, path: &Path) -> Result<String, LoadError> {
        let want = normalize(path);
        self.files
            .iter()
            .find(|(p, _)| Path::new(p) == want)
            .map(|(_, text)| (*text).to_string())
            .ok_or_else(|| LoadError::file(path, "not among the assets built into drape"))
    }
}

/// Lexically resolves `.` and `..` so embedded lookups and error messages show clean paths.
/// A `..` that climbs above a relative path's start is kept (`../../x` stays `../../x`);
/// one above the root of an absolute path is dropped, as the file system does.
pub fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.components().next_back() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                Some(Component::RootDir | Component::Prefix(_)) => {}
                _ => out.push(".."),
            },
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// Resolves a path written inside `referrer` (relative to that file's folder).
pub fn resolve(referrer: &Path, relative: &str) -> PathBuf {
    let base = referrer.parent().unwrap_or(Path::new(""));
    normalize(&base.join(relative))
}

/// The built-in default scene and everything it names.
pub fn builtin() -> EmbeddedSource {
    EmbeddedSource {
        files: BUILTIN_FILES,
    }
}

/// Path of the built-in default scene inside [`builtin`].
pub const BUILTIN_SCENE: &str = "assets/scenes/default.ron";

static BUILTIN_FILES: &[(&str, &str)] = &[
    (
        "assets/scenes/default.ron",
        include_str!("../../assets/scenes/default.ron"),
    ),
    (
        "assets/characters/default/skeleton.ron",
        include_str!("../../assets/characters/default/skeleton.ron"),
    ),
    (
        "assets/characters/default/skin.obj",
        include_str!("../../assets/characters/default/skin.obj"),
    ),
    (
        "assets/characters/default/pants.obj",
        include_str!("../../assets/characters/default/pants.obj"),
    ),
    (
        "assets/characters/default/blouse.obj",
        include_str!("../../assets/characters/default/blouse.obj"),
    ),
    (
        "assets/characters/default/blouse.map.ron",
        include_str!("../../assets/characters/default/blouse.map.ron"),
    ),
    (
        "assets/motions/walk.ron",
        include_str!("../../assets/motions/walk.ron"),
    ),
];

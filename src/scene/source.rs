//! Where asset files come from: the file system, or the copies built into the binary.

use std::path::{Component, Path, PathBuf};

use super::error::LoadError;

/// Reads asset files by path.
pub trait AssetSource {
    /// The file's text.
    fn read(&self, path: &Path) -> Result<String, LoadError>;

    /// The file decoded as an image (PNG), as RGBA.
    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        Err(LoadError::file(
            path,
            "images cannot be read from this source",
        ))
    }
}

/// The real file system.
pub struct FsSource;

impl AssetSource for FsSource {
    fn read(&self, path: &Path) -> Result<String, LoadError> {
        std::fs::read_to_string(path)
            .map_err(|e| LoadError::file(path, format!("cannot read file: {e}")))
    }

    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        let bytes = std::fs::read(path)
            .map_err(|e| LoadError::file(path, format!("cannot read file: {e}")))?;
        image::load_from_memory(&bytes)
            .map(|i| i.to_rgba8())
            .map_err(|e| LoadError::file(path, format!("expected a PNG image: {e}")))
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
pub fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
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

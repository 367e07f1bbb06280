//! Helpers shared by the integration tests.

#![allow(clippy::unwrap_used, dead_code)]

use std::path::Path;

use drape::scene::MemorySource;

/// The shipped files under `dirs` (relative to the crate root), in memory under their real
/// relative paths, so a scene loads as it would from the checkout.
pub fn shipped(dirs: &[&str]) -> MemorySource {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut src = MemorySource::new();
    for dir in dirs {
        for entry in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = entry.unwrap().path();
            src.insert(
                Path::new(dir).join(p.file_name().unwrap()),
                std::fs::read(&p).unwrap(),
            );
        }
    }
    src
}

/// The files the default scene reads.
pub const DEFAULT_SCENE_DIRS: [&str; 3] = [
    "assets/scenes",
    "assets/characters/default",
    "assets/motions",
];

/// Loads a shipped scene from `assets/scenes` on disk, panicking with its error.
pub fn load_scene(name: &str) -> drape::scene::LoadedScene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/scenes")
        .join(name);
    match drape::scene::load_scene(&drape::scene::FsSource, &path) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

//! The viewer's interface, apart from the window: its state and actions ([`state`]) and its
//! egui panels ([`panels`]). Kept in the library so the UI's cost can be benchmarked
//! headless (`benches/ui.rs`); the binary adds the window, the surface and the GPU.

pub mod panels;
pub mod state;

use std::path::PathBuf;
use std::sync::Arc;

pub use panels::build;
pub use state::Viewer;

/// A screenshot file name in the current folder, unique per second and frame.
pub fn screenshot_name(frame: u64) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from(format!("drape-screenshot-{secs}-{frame}.png"))
}

/// Registers egui's bundled fonts by hand: egui 0.38's `default_fonts` feature needs a
/// font crate release the registry does not have (see `../shared/HEADLESS.md`).
pub fn install_fonts(ctx: &egui::Context) {
    let mut fonts = egui::FontDefinitions::empty();
    let add = |fonts: &mut egui::FontDefinitions, name: &str, bytes: &'static [u8]| {
        fonts.font_data.insert(
            name.to_owned(),
            Arc::new(egui::FontData::from_static(bytes)),
        );
    };
    add(
        &mut fonts,
        "Ubuntu-Light",
        epaint_default_fonts::UBUNTU_LIGHT,
    );
    add(&mut fonts, "Hack", epaint_default_fonts::HACK_REGULAR);
    add(&mut fonts, "egui-icons", epaint_default_fonts::EGUI_ICONS);
    let fallback = ["egui-icons"];
    let family = |first: &[&str]| -> Vec<String> {
        first
            .iter()
            .chain(&fallback)
            .map(|s| (*s).to_owned())
            .collect()
    };
    fonts
        .families
        .insert(egui::FontFamily::Proportional, family(&["Ubuntu-Light"]));
    fonts.families.insert(
        egui::FontFamily::Monospace,
        family(&["Hack", "Ubuntu-Light"]),
    );
    ctx.set_fonts(fonts);
}

//! The `drape` binary: a window playing a scene, headless frame dumps, and scene checks.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use drape::scene::{self, FsSource, LoadedScene};

mod viewer;

const USAGE: &str = "usage:
  drape                                   open a window playing the built-in default scene
  drape view [SCENE.ron] [--exit-after-frames N] [--screenshot FILE]
                                          open the viewer on SCENE (default: built-in);
                                          with --exit-after-frames, close after N frames,
                                          saving the window's last image to FILE
  drape render [SCENE.ron] --frames N --out DIR [--size WxH]
                                          render N frames offscreen into DIR
  drape check SCENE.ron [--json]          validate SCENE and print its meshes";

/// Errors in what the user gave us (exit code 2), as opposed to failures of the machine.
#[derive(Debug)]
struct BadInput(String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}

fn bad(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(BadInput(msg.into()))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("drape: {e:#}");
            if e.downcast_ref::<BadInput>().is_some()
                || e.downcast_ref::<scene::LoadError>().is_some()
            {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Loads a scene from disk, or the built-in default when no path is given.
pub fn load(path: Option<&Path>) -> Result<LoadedScene> {
    Ok(match path {
        Some(p) => scene::load_scene(&FsSource, p)?,
        None => scene::load_builtin()?,
    })
}

fn run(args: &[String]) -> Result<()> {
    let Some(cmd) = args.first() else {
        return viewer::run(viewer::ViewOptions::default());
    };
    match cmd.as_str() {
        "-h" | "--help" | "help" => {
            println!("{USAGE}");
            Ok(())
        }
        "view" => viewer::run(view_options(&args[1..])?),
        "render" => render(&args[1..]),
        "check" => check(&args[1..]),
        other if other.ends_with(".ron") => viewer::run(viewer::ViewOptions {
            scene: Some(PathBuf::from(other)),
            ..Default::default()
        }),
        other => Err(bad(format!("unknown command `{other}`\n{USAGE}"))),
    }
}

fn view_options(args: &[String]) -> Result<viewer::ViewOptions> {
    let mut opts = viewer::ViewOptions::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| bad(format!("{name} needs a value\n{USAGE}")))
        };
        match a.as_str() {
            "--exit-after-frames" => {
                let v = value("--exit-after-frames")?;
                opts.exit_after_frames = Some(parse_frames("--exit-after-frames", &v)?.into());
            }
            "--screenshot" => opts.screenshot = Some(PathBuf::from(value("--screenshot")?)),
            s if s.starts_with("--") => return Err(bad(format!("unknown option `{s}`\n{USAGE}"))),
            s => {
                if opts.scene.is_some() {
                    return Err(bad(format!("unexpected argument `{s}`\n{USAGE}")));
                }
                opts.scene = Some(PathBuf::from(s));
            }
        }
    }
    if opts.screenshot.is_some() && opts.exit_after_frames.is_none() {
        return Err(bad(
            "--screenshot needs --exit-after-frames N (during a session press F12 instead)",
        ));
    }
    Ok(opts)
}

/// A frame count given to `flag`: a whole number, at least 1.
fn parse_frames(flag: &str, v: &str) -> Result<u32> {
    let n: u32 = v
        .parse()
        .map_err(|_| bad(format!("{flag} `{v}`: expected a whole number of frames")))?;
    if n == 0 {
        return Err(bad(format!("{flag} must be at least 1")));
    }
    Ok(n)
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s.split_once('x').ok_or_else(|| {
        bad(format!(
            "--size `{s}`: expected WIDTHxHEIGHT, e.g. 1280x720"
        ))
    })?;
    let w: u32 = w
        .parse()
        .map_err(|_| bad(format!("--size `{s}`: width is not a number")))?;
    let h: u32 = h
        .parse()
        .map_err(|_| bad(format!("--size `{s}`: height is not a number")))?;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(bad(format!(
            "--size `{s}`: expected each side between 1 and 8192 pixels"
        )));
    }
    Ok((w, h))
}

fn render(args: &[String]) -> Result<()> {
    let mut scene_path = None;
    let mut frames = None;
    let mut out = None;
    let mut size = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| bad(format!("{name} needs a value\n{USAGE}")))
        };
        match a.as_str() {
            "--frames" => {
                let v = value("--frames")?;
                frames = Some(parse_frames("--frames", &v)?);
            }
            "--out" => out = Some(PathBuf::from(value("--out")?)),
            "--size" => size = Some(parse_size(&value("--size")?)?),
            s if s.starts_with("--") => return Err(bad(format!("unknown option `{s}`\n{USAGE}"))),
            s => {
                if scene_path.is_some() {
                    return Err(bad(format!("unexpected argument `{s}`\n{USAGE}")));
                }
                scene_path = Some(PathBuf::from(s));
            }
        }
    }
    let frames = frames.ok_or_else(|| bad(format!("render needs --frames N\n{USAGE}")))?;
    let out = out.ok_or_else(|| bad(format!("render needs --out DIR\n{USAGE}")))?;
    let mut scene = load(scene_path.as_deref())?;
    let size = size.unwrap_or((scene.file.render.width, scene.file.render.height));
    let ctx =
        drape::gpu::GpuContext::headless().context("no GPU adapter for offscreen rendering")?;
    eprintln!(
        "rendering {frames} frames of `{}` at {}x{} on {}",
        scene.file.name,
        size.0,
        size.1,
        ctx.describe()
    );
    let opts = drape::dump::DumpOptions {
        frames,
        out: out.clone(),
        size,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let stats = drape::dump::dump(&ctx, &mut scene, &opts)?;
    let bad_frames = stats.iter().filter(|s| s.nonfinite > 0).count();
    let worst = stats
        .iter()
        .map(|s| s.max_penetration_m)
        .fold(0.0, f32::max);
    eprintln!("wrote {} frames, contact_sheet.png and stats.csv to {} (max penetration {:.2e} m, frames with non-finite values: {bad_frames})", frames, out.display(), worst);
    Ok(())
}

fn check(args: &[String]) -> Result<()> {
    let mut path = None;
    let mut json = false;
    for a in args {
        match a.as_str() {
            "--json" => json = true,
            s if s.starts_with("--") => return Err(bad(format!("unknown option `{s}`\n{USAGE}"))),
            s => path = Some(PathBuf::from(s)),
        }
    }
    let path = path.ok_or_else(|| bad(format!("check needs a scene file\n{USAGE}")))?;
    let scene = load(Some(&path))?;
    let w = &scene.world;
    let unstable = w.unstable_meshes();
    if json {
        let meshes: Vec<String> = w
            .meshes
            .iter()
            .zip(&w.mesh_substeps)
            .map(|(m, s)| {
                let [st, fr, ge] = m.behaviour_counts();
                format!(
                    "{{\"name\":{:?},\"particles\":{},\"springs\":{},\"triangles\":{},\"sticky\":{st},\"free\":{fr},\"geometric\":{ge},\"substeps\":{s}}}",
                    m.name,
                    m.len(),
                    m.springs.len(),
                    m.triangles.len()
                )
            })
            .collect();
        println!(
            "{{\"scene\":{:?},\"name\":{:?},\"joints\":{},\"ellipsoids\":{},\"meshes\":[{}],\"unstable\":{:?}}}",
            scene.path.display().to_string(),
            scene.file.name,
            w.body.skeleton.len(),
            w.body.ellipsoids.len(),
            meshes.join(","),
            unstable
        );
    } else {
        println!("{}: `{}` is valid", scene.path.display(), scene.file.name);
        println!(
            "  skeleton: {} joints, {} ellipsoids",
            w.body.skeleton.len(),
            w.body.ellipsoids.len()
        );
        println!(
            "  {:<10} {:>9} {:>8} {:>9} {:>7} {:>5} {:>9} {:>8}",
            "mesh", "particles", "springs", "triangles", "sticky", "free", "geometric", "substeps"
        );
        for (m, s) in w.meshes.iter().zip(&w.mesh_substeps) {
            let [st, fr, ge] = m.behaviour_counts();
            println!(
                "  {:<10} {:>9} {:>8} {:>9} {:>7} {:>5} {:>9} {:>8}",
                m.name,
                m.len(),
                m.springs.len(),
                m.triangles.len(),
                st,
                fr,
                ge,
                s
            );
        }
        if let Some(f) = &w.face {
            let fit = f.sim.fit;
            println!(
                "  face: {} particles, {} springs ({} muscle), {} feature points, track {} frames; fit {} steps, residual {:.1e} m/s{}",
                f.sim.len(),
                f.sim.springs.len(),
                f.sim.springs.len() - f.sim.edge_springs,
                f.sim.points.len(),
                f.sim.track.len(),
                fit.steps,
                fit.residual,
                if fit.converged { "" } else { " (not converged)" }
            );
        }
        for u in &unstable {
            println!("  warning: mesh `{u}` needs more than max_substeps ({}) to be stable; lower its stiffness or raise max_substeps", w.solver.max_substeps);
        }
    }
    Ok(())
}

//! The `drape` binary: a window playing a scene, headless frame dumps, scene checks and
//! simulation soaks.
//!
//! Exit codes: 0 success, 1 the machine failed (no GPU, no display, a file could not be
//! written), 2 bad input (a bad argument, or a scene or asset that does not load).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{CommandFactory, Parser, Subcommand};
use drape::scene::{self, FsSource, LoadError, LoadedScene};

mod viewer;

/// Interactive preview of clothed, talking characters: ellipsoid distance fields under
/// particle-spring skin and cloth.
#[derive(Debug, Parser)]
#[command(
    name = "drape",
    version,
    about,
    after_help = "Exit codes: 0 success, 1 the machine failed (no GPU, no display, cannot write), 2 bad input.\nRUST_LOG (e.g. RUST_LOG=debug) overrides -v and -q."
)]
struct Cli {
    /// Scene to open in the viewer (the built-in default scene when none is given).
    scene: Option<PathBuf>,
    /// More log output (-v info, -vv debug, -vvv trace).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Only errors.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Open the viewer on a scene.
    View {
        /// Scene file (the built-in default scene when none is given).
        scene: Option<PathBuf>,
        /// Close after drawing this many frames (for tests and CI under Xvfb).
        #[arg(long, value_name = "N", value_parser = frames)]
        exit_after_frames: Option<u64>,
        /// With --exit-after-frames: save the window's last image here.
        #[arg(long, value_name = "FILE", requires = "exit_after_frames")]
        screenshot: Option<PathBuf>,
        /// Play this motion file (BVH, glTF, or a Drape clip) on the scene's character
        /// instead of the scene's own clip, with the import options at their defaults.
        #[arg(long, value_name = "FILE")]
        motion: Option<PathBuf>,
        /// Start in the joint editor (for a scene `drape fit` wrote): the body at rest with
        /// its joints, to drag where they belong and refit.
        #[arg(long)]
        edit_joints: bool,
    },
    /// Simulate and render frames offscreen: DIR/frame_0001.png…, contact_sheet.png, stats.csv.
    Render {
        /// Scene file (the built-in default scene when none is given).
        scene: Option<PathBuf>,
        /// Frames to simulate and render.
        #[arg(long, value_name = "N", default_value = "60", value_parser = frames)]
        frames: u64,
        /// Output folder (created when missing).
        #[arg(long, value_name = "DIR", default_value = "drape-render")]
        out: PathBuf,
        /// Image size (default: the scene's render size).
        #[arg(long, value_name = "WxH", value_parser = size)]
        size: Option<(u32, u32)>,
        /// Play this motion file (BVH, glTF, or a Drape clip) on the scene's character
        /// instead of the scene's own clip, with the import options at their defaults.
        #[arg(long, value_name = "FILE")]
        motion: Option<PathBuf>,
        /// Keep the character framed as it travels or jumps (the scene camera's `follow`).
        #[arg(long)]
        follow: bool,
    },
    /// Validate scenes and print their meshes; every scene is checked and reported.
    Check {
        /// Scene files.
        #[arg(required = true)]
        scenes: Vec<PathBuf>,
        /// One JSON object per scene, one per line.
        #[arg(long)]
        json: bool,
        /// Play this motion file (BVH, glTF, or a Drape clip) on the scene's character
        /// instead of the scene's own clip, with the import options at their defaults.
        #[arg(long, value_name = "FILE")]
        motion: Option<PathBuf>,
    },
    /// Simulate without rendering and report the simulation's quality every 600 frames.
    Soak {
        /// Scene file (the built-in default scene when none is given).
        scene: Option<PathBuf>,
        /// Frames to simulate (216000 is an hour at 60 Hz).
        #[arg(long, value_name = "N", default_value = "36000", value_parser = frames)]
        frames: u64,
        /// Print one JSON object with the whole run's numbers instead of a table.
        #[arg(long)]
        json: bool,
        /// Play this motion file (BVH, glTF, or a Drape clip) on the scene's character
        /// instead of the scene's own clip, with the import options at their defaults.
        #[arg(long, value_name = "FILE")]
        motion: Option<PathBuf>,
    },
    /// Simulate a scene and write its meshes out, frame by frame, for Blender, Maya or 3ds
    /// Max: PC2 point caches (with each mesh's OBJ), an OBJ sequence, or one glTF file.
    Export {
        /// Scene file (the built-in default scene when none is given).
        scene: Option<PathBuf>,
        /// Frames to export, from the first.
        #[arg(long, value_name = "N", value_parser = frames, conflicts_with = "range")]
        frames: Option<u64>,
        /// Frames A to B (1-based, inclusive): the run is simulated from frame 1.
        #[arg(long, value_name = "A..B", value_parser = frame_range)]
        range: Option<(u64, u64)>,
        /// Output folder (created when missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// What to write.
        #[arg(long, value_enum, default_value = "pc2")]
        format: FormatArg,
        /// Play this motion file (BVH, glTF, or a Drape clip) on the scene's character
        /// instead of the scene's own clip, with the import options at their defaults.
        #[arg(long, value_name = "FILE")]
        motion: Option<PathBuf>,
    },
    /// Fit the skeleton and its ellipsoids to a body mesh: writes OUT/skeleton.ron,
    /// skin.map.ron, walk.ron and scene.ron (a scene that plays the body), and reports how
    /// closely the ellipsoids follow the skin.
    Fit {
        /// The body mesh (OBJ, or a glTF file whose skin gives the joints), standing, facing
        /// +Z with its left along +X, arms away from the body (a T- or A-pose) unless
        /// joints are given.
        body: PathBuf,
        /// The joints: a joint-centre file (JSON: joint name → [x, y, z], in the body file's
        /// coordinates), a BVH whose rest pose is the body's pose, or a glTF skeleton (its
        /// skin's joints, or its nodes, at rest, in the body file's coordinates).
        #[arg(long, value_name = "FILE")]
        skeleton: Option<PathBuf>,
        /// Output folder (created when missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The body file's unit.
        #[arg(long, value_enum, default_value = "m")]
        units: UnitArg,
        /// The body file's up axis.
        #[arg(long, value_enum, default_value = "y")]
        up: UpArg,
        /// Turn the body about the vertical by this many degrees first (180 for a body that
        /// faces -Z).
        #[arg(
            long,
            value_name = "DEG",
            default_value = "0",
            allow_negative_numbers = true
        )]
        yaw: f32,
        /// Print the joints (name → position, metres), the ellipsoids and the report as JSON.
        #[arg(long)]
        json: bool,
        /// Replace files of the same names already in OUT.
        #[arg(long)]
        force: bool,
    },
    /// Fit the generic face to a speaker's head scan: writes OUT/mask.obj and OUT/face.ron,
    /// a face a scene uses as `face: Some(FaceDesc(file: "OUT/face.ron", ...))`, which any
    /// track then moves.
    FitFace {
        /// The head scan (OBJ), in any unit and pose.
        #[arg(long, value_name = "HEAD.obj")]
        scan: PathBuf,
        /// Its 68 landmarks (iBUG order), in the scan's coordinates: an iBUG `.pts` with
        /// `x y z` points, a menpo LJSON (`.ljson`, placed by its labels) or a JSON list of 68
        /// `[x, y, z]`.
        #[arg(long, value_name = "FILE")]
        landmarks: PathBuf,
        /// The generic face to fit.
        #[arg(long, value_name = "FACE.ron", default_value = scene::face_fit::GENERIC_FACE)]
        face: PathBuf,
        /// Output folder (created when missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Replace files of the same names already in OUT.
        #[arg(long)]
        force: bool,
    },
    /// Print a shell completion script.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

/// An export format on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum FormatArg {
    /// MESH.pc2 point caches with MESH.obj.
    Pc2,
    /// MESH/frame_0001.obj…
    Obj,
    /// animation.gltf + animation.bin (a morph target per frame).
    Gltf,
}

/// A length unit on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum UnitArg {
    /// Metres.
    M,
    /// Centimetres.
    Cm,
    /// Millimetres.
    Mm,
    /// Inches.
    In,
    /// Feet.
    Ft,
}

/// An up axis on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum UpArg {
    /// +Y up.
    Y,
    /// +Z up.
    Z,
}

/// Errors in what the user gave us (exit code 2), as opposed to failures of the machine.
#[derive(Debug)]
struct BadInput(String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}

/// An error caused by bad input: exit code 2.
fn bad(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(BadInput(msg.into()))
}

/// Stdout was closed by its reader (`drape check … | head -1`): a normal end, not an error.
#[derive(Debug)]
struct ClosedPipe;

impl std::fmt::Display for ClosedPipe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("standard output closed")
    }
}

impl std::error::Error for ClosedPipe {}

/// Writes a line to stdout; a closed pipe ends the program quietly.
fn out(line: impl std::fmt::Display) -> Result<()> {
    let mut stdout = std::io::stdout().lock();
    match writeln!(stdout, "{line}").and_then(|()| stdout.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(anyhow::Error::new(ClosedPipe)),
        Err(e) => Err(anyhow::Error::new(e).context("cannot write to standard output")),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // clap prints help and version to stdout (exit 0) and usage errors to stderr
            // (exit 2); a closed pipe while printing help is not worth a panic.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    init_logging(cli.verbose, cli.quiet);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<ClosedPipe>().is_some() => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("drape: {}", chain(&e));
            if e.downcast_ref::<BadInput>().is_some() || e.downcast_ref::<LoadError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// The error and its causes, each said once: a cause whose text its parent already
/// includes (an I/O error quoted in a load error) is not repeated.
fn chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if text.contains(&s) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&s);
    }
    text
}

/// Logs to stderr. wgpu, naga and winit are kept at warnings unless asked for, as the wgpu
/// examples do, since their info level reports every resource.
fn init_logging(verbose: u8, quiet: bool) {
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    };
    let noisy = if verbose >= 2 { level } else { "warn" };
    let filter = format!(
        "{level},wgpu_core={noisy},wgpu_hal={noisy},naga={noisy},winit={noisy},calloop={noisy},sctk={noisy},egui_wgpu={noisy}"
    );
    let env = env_logger::Env::default().default_filter_or(filter);
    let _ = env_logger::Builder::from_env(env)
        .format_timestamp(None)
        .try_init();
}

/// Parses a frame count: a whole number, at least 1.
fn frames(v: &str) -> Result<u64, String> {
    let n: u64 = v
        .parse()
        .map_err(|_| format!("`{v}`: expected a whole number of frames"))?;
    if n == 0 {
        return Err("expected at least 1 frame".into());
    }
    Ok(n)
}

/// Parses `WIDTHxHEIGHT`.
/// `A..B`: 1-based frames, A ≤ B.
fn frame_range(v: &str) -> Result<(u64, u64), String> {
    let (a, b) = v
        .split_once("..")
        .ok_or_else(|| format!("`{v}`: expected A..B, two frame numbers (1..600)"))?;
    let (a, b) = (frames(a.trim())?, frames(b.trim())?);
    if a == 0 || a > b {
        return Err(format!("`{v}`: expected 1 ≤ A ≤ B"));
    }
    Ok((a, b))
}

fn size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let w: u32 = w
        .parse()
        .map_err(|_| format!("`{s}`: width is not a whole number"))?;
    let h: u32 = h
        .parse()
        .map_err(|_| format!("`{s}`: height is not a whole number"))?;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(format!(
            "`{s}`: expected each side between 1 and 8192 pixels"
        ));
    }
    Ok((w, h))
}

/// Loads a scene from disk, or the built-in default when no path is given, playing
/// `motion` instead of its own clip when one is given.
pub fn load(path: Option<&Path>, motion: Option<&Path>) -> Result<LoadedScene> {
    let motion = motion.map(absolute);
    let scene = match path {
        Some(p) => scene::load_scene_with(&FsSource, &shipped_name(p), motion.as_deref())?,
        None => scene::load_scene_with(
            &scene::builtin(),
            Path::new(scene::BUILTIN_SCENE),
            motion.as_deref(),
        )?,
    };
    for w in &scene.warnings {
        eprintln!("drape: warning: {w}");
    }
    Ok(scene)
}

/// A scene named without a path (`drape render crowd`): the shipped scene of that name,
/// `assets/scenes/NAME.ron`, when there is no such file here.
fn shipped_name(p: &Path) -> PathBuf {
    if p.exists() || p.extension().is_some() || p.components().count() != 1 {
        return p.to_path_buf();
    }
    let shipped = Path::new("assets/scenes").join(p).with_extension("ron");
    if shipped.is_file() {
        shipped
    } else {
        p.to_path_buf()
    }
}

/// A command-line path made absolute, so it does not resolve against the scene's folder.
pub fn absolute(p: &Path) -> PathBuf {
    if p.is_absolute() {
        return p.to_path_buf();
    }
    std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p))
}

fn run(cli: Cli) -> Result<()> {
    let Some(command) = cli.command else {
        return viewer::run(viewer::ViewOptions {
            scene: cli.scene.as_deref().map(shipped_name),
            ..Default::default()
        });
    };
    match command {
        Command::View {
            scene,
            exit_after_frames,
            screenshot,
            motion,
            edit_joints,
        } => viewer::run(viewer::ViewOptions {
            scene: scene.as_deref().map(shipped_name),
            exit_after_frames,
            screenshot,
            motion: motion.as_deref().map(absolute),
            edit_joints,
        }),
        Command::Render {
            scene,
            frames,
            out,
            size,
            motion,
            follow,
        } => render(
            (scene.as_deref(), motion.as_deref()),
            frames,
            &out,
            size,
            follow,
        ),
        Command::Check {
            scenes,
            json,
            motion,
        } => check(
            &scenes.iter().map(|s| shipped_name(s)).collect::<Vec<_>>(),
            json,
            motion.as_deref(),
        ),
        Command::Soak {
            scene,
            frames,
            json,
            motion,
        } => soak(scene.as_deref(), motion.as_deref(), frames, json),
        Command::Export {
            scene,
            frames,
            range,
            out,
            format,
            motion,
        } => export(
            (scene.as_deref(), motion.as_deref()),
            range.unwrap_or((1, frames.unwrap_or(60))),
            &out,
            format,
        ),
        Command::Fit {
            body,
            skeleton,
            out,
            units,
            up,
            yaw,
            json,
            force,
        } => fit(
            &body,
            skeleton.as_deref(),
            &out,
            (units, up, yaw),
            json,
            force,
        ),
        Command::FitFace {
            scan,
            landmarks,
            face,
            out: dir,
            force,
        } => fit_face(&scan, &landmarks, &face, &dir, force),
        Command::Completions { shell } => {
            let mut cmd = Cli::command();
            let mut buf = Vec::new();
            clap_complete::generate(shell, &mut cmd, "drape", &mut buf);
            out(String::from_utf8_lossy(&buf).trim_end())
        }
    }
}

fn render(
    (scene_path, motion): (Option<&Path>, Option<&Path>),
    frames: u64,
    out_dir: &Path,
    size: Option<(u32, u32)>,
    follow: bool,
) -> Result<()> {
    let frames = u32::try_from(frames)
        .map_err(|_| bad(format!("--frames {frames}: expected at most {}", u32::MAX)))?;
    let mut scene = load(scene_path, motion)?;
    if follow {
        scene.file.camera.follow = true;
    }
    let size = size.unwrap_or((scene.file.render.width, scene.file.render.height));
    let ctx =
        drape::gpu::GpuContext::headless().context("no GPU adapter for offscreen rendering")?;
    log::info!(
        "rendering {frames} frames of `{}` at {}x{} on {}",
        scene.file.name,
        size.0,
        size.1,
        ctx.describe()
    );
    let opts = drape::dump::DumpOptions {
        frames,
        out: out_dir.to_path_buf(),
        size,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let stats = drape::dump::dump(&ctx, &mut scene, &opts)?;
    let bad_frames = stats.iter().filter(|s| s.nonfinite > 0).count();
    let worst = stats
        .iter()
        .map(|s| s.max_penetration_m)
        .fold(0.0, f32::max);
    let sound = if scene.face.as_ref().is_some_and(|f| f.audio.is_some()) {
        ", audio.wav"
    } else {
        ""
    };
    eprintln!(
        "wrote {frames} frames, contact_sheet.png{sound} and stats.csv to {} (max penetration {worst:.2e} m, frames with non-finite values: {bad_frames})",
        out_dir.display()
    );
    Ok(())
}

/// What `drape check --json` prints for one scene.
#[derive(serde::Serialize)]
struct CheckReport {
    scene: String,
    valid: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<ErrorReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    joints: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ellipsoids: Option<usize>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    meshes: Vec<MeshReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    face: Option<FaceReport>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    unstable: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    motion: Option<scene::motion::MotionReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    crowd: Option<CrowdReport>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    warnings: Vec<String>,
}

#[derive(serde::Serialize)]
struct CrowdReport {
    members: usize,
    /// Distinct starts (motion and time offset), each stepped on its own.
    simulations: usize,
    /// Members' own motions, besides the scene's.
    motions: Vec<String>,
}

#[derive(serde::Serialize)]
struct ErrorReport {
    file: String,
    line: Option<usize>,
    col: Option<usize>,
    message: String,
}

#[derive(serde::Serialize)]
struct MeshReport {
    name: String,
    particles: usize,
    springs: usize,
    triangles: usize,
    sticky: usize,
    free: usize,
    geometric: usize,
    substeps: u32,
}

#[derive(serde::Serialize)]
struct FaceReport {
    particles: usize,
    springs: usize,
    muscle_springs: usize,
    feature_points: usize,
    track_frames: usize,
    fit_steps: u32,
    fit_residual: f32,
    /// Largest distance of a fitted feature point from the speaker's, metres.
    fit_point_error_m: f32,
    /// The mask is a speaker's own head (`drape fit-face`).
    fitted_head: bool,
    fit_converged: bool,
    /// Seconds of the speech's sound, when the scene names one.
    #[serde(skip_serializing_if = "Option::is_none")]
    audio_seconds: Option<f64>,
}

fn report(path: &Path, scene: &LoadedScene) -> CheckReport {
    let w = &scene.world;
    CheckReport {
        scene: path.display().to_string(),
        valid: true,
        error: None,
        name: Some(scene.file.name.clone()),
        joints: Some(w.body.skeleton.len()),
        ellipsoids: Some(w.body.ellipsoids.len()),
        meshes: w
            .meshes
            .iter()
            .zip(&w.mesh_substeps)
            .map(|(m, &substeps)| {
                let [sticky, free, geometric] = m.behaviour_counts();
                MeshReport {
                    name: m.name.clone(),
                    particles: m.len(),
                    springs: m.springs.len(),
                    triangles: m.triangles.len(),
                    sticky,
                    free,
                    geometric,
                    substeps,
                }
            })
            .collect(),
        face: w.face.as_ref().map(|f| FaceReport {
            particles: f.sim.len(),
            springs: f.sim.springs.len(),
            muscle_springs: f.sim.springs.len() - f.sim.edge_springs,
            feature_points: f.sim.points.len(),
            track_frames: f.sim.track.len(),
            fit_steps: f.sim.fit.steps,
            fit_residual: f.sim.fit.residual,
            fit_point_error_m: f.sim.fit.max_point_error,
            fitted_head: scene.face.as_ref().is_some_and(|lf| lf.fitted),
            fit_converged: f.sim.fit.converged,
            audio_seconds: scene
                .face
                .as_ref()
                .and_then(|lf| lf.audio.as_ref())
                .map(|a| a.duration()),
        }),
        unstable: w.unstable_meshes().into_iter().map(String::from).collect(),
        motion: scene.motion.clone(),
        crowd: (!scene.file.crowd.is_empty()).then(|| {
            let mut motions: Vec<String> = Vec::new();
            for m in scene.file.crowd.iter().filter_map(|m| m.motion.as_ref()) {
                let said = format!("{} at {}×", m.clip, m.speed);
                if !motions.contains(&said) {
                    motions.push(said);
                }
            }
            CrowdReport {
                members: scene.file.crowd.len(),
                simulations: 1 + w.crowd.len(),
                motions,
            }
        }),
        warnings: scene.warnings.iter().map(|w| w.to_string()).collect(),
    }
}

fn check(paths: &[PathBuf], json: bool, motion: Option<&Path>) -> Result<()> {
    let mut failed = 0usize;
    let motion = motion.map(absolute);
    for path in paths {
        match scene::load_scene_with(&FsSource, path, motion.as_deref()) {
            Ok(scene) => {
                let r = report(path, &scene);
                if json {
                    out(serde_json::to_string(&r)?)?;
                } else {
                    print_check(&r, scene.world.solver.max_substeps)?;
                }
            }
            Err(e) => {
                failed += 1;
                if json {
                    let r = CheckReport {
                        scene: path.display().to_string(),
                        valid: false,
                        error: Some(ErrorReport {
                            file: e.path.display().to_string(),
                            line: e.line,
                            col: e.col,
                            message: e.message.clone(),
                        }),
                        name: None,
                        joints: None,
                        ellipsoids: None,
                        meshes: Vec::new(),
                        face: None,
                        unstable: Vec::new(),
                        motion: None,
                        crowd: None,
                        warnings: Vec::new(),
                    };
                    out(serde_json::to_string(&r)?)?;
                }
                if paths.len() == 1 {
                    return Err(e.into());
                }
                eprintln!("drape: {e}");
            }
        }
    }
    if failed > 0 {
        return Err(bad(format!(
            "{failed} of {} scenes did not load",
            paths.len()
        )));
    }
    Ok(())
}

fn print_check(r: &CheckReport, max_substeps: u32) -> Result<()> {
    out(format_args!(
        "{}: `{}` is valid",
        r.scene,
        r.name.as_deref().unwrap_or("")
    ))?;
    out(format_args!(
        "  skeleton: {} joints, {} ellipsoids",
        r.joints.unwrap_or(0),
        r.ellipsoids.unwrap_or(0)
    ))?;
    out(format_args!(
        "  {:<10} {:>9} {:>8} {:>9} {:>7} {:>5} {:>9} {:>8}",
        "mesh", "particles", "springs", "triangles", "sticky", "free", "geometric", "substeps"
    ))?;
    for m in &r.meshes {
        out(format_args!(
            "  {:<10} {:>9} {:>8} {:>9} {:>7} {:>5} {:>9} {:>8}",
            m.name, m.particles, m.springs, m.triangles, m.sticky, m.free, m.geometric, m.substeps
        ))?;
    }
    if let Some(f) = &r.face {
        out(format_args!(
            "  face: {} particles, {} springs ({} muscle), {} feature points, track {} frames; fit {} steps, residual {:.1e} m/s, feature points within {:.2} mm of the speaker's{}{}",
            f.particles,
            f.springs,
            f.muscle_springs,
            f.feature_points,
            f.track_frames,
            f.fit_steps,
            f.fit_residual,
            f.fit_point_error_m * 1000.0,
            if f.fit_converged { "" } else { " (not converged)" },
            if f.fitted_head { "; a speaker's own head (fitted to a scan)" } else { "" }
        ))?;
        if let Some(s) = f.audio_seconds {
            out(format_args!(
                "  face sound: {s:.2} s against the track's {:.2} s",
                f.track_frames as f64 / 60.0
            ))?;
        }
    }
    for u in &r.unstable {
        out(format_args!("  warning: mesh `{u}` needs more than max_substeps ({max_substeps}) to be stable; lower its stiffness or raise max_substeps"))?;
    }
    if let Some(m) = &r.motion {
        print_motion(m)?;
    }
    if let Some(c) = &r.crowd {
        out(format_args!(
            "  crowd: {} members in {} simulations{}",
            c.members,
            c.simulations,
            if c.motions.is_empty() {
                String::new()
            } else {
                format!("; members' own motions: {}", c.motions.join(", "))
            }
        ))?;
    }
    for w in &r.warnings {
        out(format_args!("  warning: {w}"))?;
    }
    Ok(())
}

fn print_motion(m: &scene::motion::MotionReport) -> Result<()> {
    out(format_args!(
        "  motion: {} {}: {} joints, {} frames at {:.4} fps; playing frames {}..{} as {:.2} s at 60 Hz",
        m.format,
        m.file.display(),
        m.source_joints,
        m.source_frames,
        m.source_fps,
        m.played.0,
        m.played.1,
        m.duration_s
    ))?;
    if m.animations.len() > 1 {
        out(format_args!(
            "    animations in the file: {}",
            m.animations.join(", ")
        ))?;
    }
    out(format_args!(
        "    unit {}, up {}, root travel x{:.4} (leg lengths), turned {:.1}°, feet planted {} + {} frames",
        m.unit, m.up, m.leg_scale, m.yaw_deg, m.planted_frames[0], m.planted_frames[1]
    ))?;
    out("    joints mapped (source -> character):")?;
    for (s, t) in &m.mapped {
        out(format_args!("      {s:<24} -> {t}"))?;
    }
    if !m.undriven.is_empty() {
        out(format_args!(
            "    character joints not driven (rest pose): {}",
            m.undriven.join(", ")
        ))?;
    }
    if !m.dropped.is_empty() {
        out(format_args!(
            "    source joints dropped ({}; their rotation still reaches the joints below): {}",
            m.dropped.len(),
            m.dropped.join(", ")
        ))?;
    }
    Ok(())
}

fn soak(scene_path: Option<&Path>, motion: Option<&Path>, frames: u64, json: bool) -> Result<()> {
    let mut scene = load(scene_path, motion)?;
    let name = scene.path.display().to_string();
    let opts = drape::soak::SoakOptions {
        frames,
        window: 600,
    };
    if !json && !scene.world.crowd.is_empty() {
        out(format!(
            "a crowd of {} simulations: each mesh's line is the worst of its copies",
            1 + scene.world.crowd.len()
        ))?;
    }
    let mut failed = None;
    let report = drape::soak::soak(&mut scene.world, &name, &opts, |w| {
        if !json && failed.is_none() {
            if let Err(e) = out(drape::soak::format_window(w).trim_end()) {
                failed = Some(e);
            }
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    if json {
        out(serde_json::to_string(&report)?)?;
    }
    Ok(())
}

/// `drape fit`: fits, writes the skeleton, the skin's behaviour map, the walk and a scene.
/// `drape fit-face`: fits the generic face to a scan and writes it.
fn fit_face(scan: &Path, landmarks: &Path, face: &Path, dir: &Path, force: bool) -> Result<()> {
    let outcome = scene::face_fit::fit_face_files(
        &FsSource,
        &absolute(face),
        &absolute(scan),
        &absolute(landmarks),
    )?;
    let written = match scene::face_fit::write_face_fit(&absolute(dir), &outcome, force) {
        Ok(w) => w,
        Err(e @ scene::fit::WriteError::Exists(_)) => return Err(bad(e.to_string())),
        Err(e) => return Err(e.into()),
    };
    let r = &outcome.fit.report;
    out(format!(
        "fitted the mask's {} vertices to {}: {} on its surface (largest distance {:.2} mm, mean {:.3} mm); feature points within {:.2} mm of the landmarks; landmark fit {}",
        outcome.fit.positions.len(),
        scan.display(),
        r.reached,
        r.max_surface_m * 1000.0,
        r.mean_surface_m * 1000.0,
        r.max_point_m * 1000.0,
        if r.fit.converged { "converged" } else { "not converged" }
    ))?;
    let list: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    out(format!("wrote {}", list.join(", ")))
}

fn fit(
    body: &Path,
    skeleton: Option<&Path>,
    out_dir: &Path,
    (units, up, yaw): (UnitArg, UpArg, f32),
    json: bool,
    force: bool,
) -> Result<()> {
    if !(yaw.is_finite() && yaw.abs() <= 360.0) {
        return Err(bad(format!(
            "--yaw {yaw}: expected an angle in degrees within ±360"
        )));
    }
    let transform = scene::MeshTransform {
        units: match units {
            UnitArg::M => scene::Units::Metres,
            UnitArg::Cm => scene::Units::Centimetres,
            UnitArg::Mm => scene::Units::Millimetres,
            UnitArg::In => scene::Units::Inches,
            UnitArg::Ft => scene::Units::Feet,
        },
        up: match up {
            UpArg::Y => drape::rig::UpAxis::Y,
            UpArg::Z => drape::rig::UpAxis::Z,
        },
        rotation_deg: glam::Vec3::new(0.0, yaw, 0.0),
        ..Default::default()
    };
    let body = absolute(body);
    let skeleton = skeleton.map(absolute);
    let outcome = scene::fit::fit_body_file(
        &FsSource,
        &scene::fit::FitRequest {
            body: &body,
            skeleton: skeleton.as_deref(),
            transform,
        },
    )?;
    for w in &outcome.warnings {
        eprintln!("drape: warning: {w}");
    }
    let written = match scene::fit::write_fitted(&absolute(out_dir), &outcome, &body, force) {
        Ok(w) => w,
        Err(e @ scene::fit::WriteError::Exists(_)) => return Err(bad(e.to_string())),
        Err(e) => return Err(e.into()),
    };
    if json {
        return out(serde_json::to_string_pretty(&scene::fit::fit_json(
            &outcome,
        ))?);
    }
    let f = &outcome.fit;
    let t = outcome.transform.translation;
    out(format!(
        "{}: {} vertices, moved by ({:.3}, {:.3}, {:.3}) m to stand on the floor at the origin",
        body.display(),
        f.segment.len(),
        t.x,
        t.y,
        t.z
    ))?;
    match &outcome.skeleton_note {
        Some(n) => out(format!("joints: {n}; the rest placed from the mesh"))?,
        None => out("joints: placed from the mesh's cross sections")?,
    }
    out(format!(
        "{:<12} {:<12} {:>8} {:>8} {:>8}   radii (m)",
        "ellipsoid", "joint", "vertices", "mean mm", "max mm"
    ))?;
    for e in &f.ellipsoids {
        let r = e.ellipsoid.radii;
        out(format!(
            "{:<12} {:<12} {:>8} {:>8.1} {:>8.1}   {:.3} {:.3} {:.3}",
            e.name,
            drape::rig::fit::JOINTS[e.joint].0,
            e.vertices,
            e.mean_m * 1000.0,
            e.max_m * 1000.0,
            r.x,
            r.y,
            r.z
        ))?;
    }
    out(format!(
        "{:.1}% of the skin's vertices lie within 1 cm of the ellipsoids; {} lie more than {} mm inside one",
        f.within_1cm * 100.0,
        f.inside,
        drape::rig::fit::INSIDE_TOLERANCE_M * 1000.0
    ))?;
    out(format!(
        "wrote {}: view it with `drape {}`",
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        out_dir.join("scene.ron").display()
    ))
}

/// `drape export`: simulates frames 1..=B and writes A..=B.
fn export(
    (scene_path, motion): (Option<&Path>, Option<&Path>),
    (first, last): (u64, u64),
    out_dir: &Path,
    format: FormatArg,
) -> Result<()> {
    let count = u32::try_from(last - first + 1).map_err(|_| {
        bad(format!(
            "{} frames: expected at most {}",
            last - first + 1,
            u32::MAX
        ))
    })?;
    let format = match format {
        FormatArg::Pc2 => drape::export::ExportFormat::Pc2,
        FormatArg::Obj => drape::export::ExportFormat::Obj,
        FormatArg::Gltf => drape::export::ExportFormat::Gltf,
    };
    let mut scene = load(scene_path, motion)?;
    if !scene.file.crowd.is_empty() {
        out(format!(
            "a crowd of {} members: each member's meshes are written at its place, named MESH_MEMBER (skin_000…)",
            scene.file.crowd.len()
        ))?;
    }
    let mut exporter = match drape::export::Exporter::new(&scene, out_dir, format, count, first) {
        Err(e @ drape::export::ExportError::TooManyFrames { .. }) => {
            return Err(bad(e.to_string()))
        }
        r => r?,
    };
    for frame in 1..=last {
        scene.world.step();
        if frame >= first {
            exporter.record(&scene, &scene.world)?;
        }
    }
    let files = exporter.finish()?;
    eprintln!(
        "wrote frames {first}..{last} of `{}` ({} files) to {}",
        scene.file.name,
        files.len(),
        out_dir.display()
    );
    Ok(())
}

//! Headless frame dumps: `drape render` and the CI checks. Simulates a scene at its fixed
//! step, renders every frame offscreen, and writes PNGs, a contact sheet and `stats.csv`.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::gpu::{GpuContext, GpuError};
use crate::present::{scene_camera, Presenter};
use crate::render::{image_compare, Offscreen};
use crate::scene::LoadedScene;
use crate::sim::FrameStats;

/// The exact header of `stats.csv`.
pub const STATS_HEADER: &str = "frame,t,pose_ms,geometric_ms,springs_ms,projection_ms,face_ms,render_ms,particles,max_penetration_m,max_stretch_ratio,nonfinite,max_layer_penetration_m,face_max_fold_deg,face_turned";

/// Why a dump failed.
#[derive(Debug, thiserror::Error)]
pub enum DumpError {
    /// The GPU failed.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// A file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A PNG could not be encoded.
    #[error("{path}: cannot write PNG: {source}")]
    Png {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: image::ImageError,
    },
}

/// One CSV row.
pub fn stats_row(s: &FrameStats, render_ms: f64) -> String {
    let t = &s.times;
    format!(
        "{},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{},{:.6},{:.4},{},{:.6},{:.3},{}",
        s.frame,
        s.time,
        t.pose_ms,
        t.geometric_ms,
        t.springs_ms,
        t.projection_ms,
        t.face_ms,
        render_ms,
        s.particles,
        s.max_penetration_m,
        s.max_stretch_ratio,
        s.nonfinite,
        s.max_layer_penetration_m,
        s.face_max_fold_deg,
        s.face_turned
    )
}

/// Options of a dump.
#[derive(Clone, Debug)]
pub struct DumpOptions {
    /// Frames to simulate and render.
    pub frames: u32,
    /// Output folder (created).
    pub out: PathBuf,
    /// Image size.
    pub size: (u32, u32),
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// Writes frames in the layout of `drape render`: `frame_0001.png`…, `contact_sheet.png`,
/// `stats.csv` and, when the face speaks with a sound, `audio.wav` (the sound of exactly the
/// frames written, so `ffmpeg -framerate 60 -i frame_%04d.png -i audio.wav` plays in sync).
/// Used by [`dump`] and by the viewer's Record. Frames are encoded and written on a thread
/// of their own, a few frames behind, so the simulation and the GPU need not wait for the
/// PNG encoder.
pub struct Recorder {
    out: PathBuf,
    writer: Option<PngWriter>,
    audio: Option<crate::face::audio::Audio>,
    csv: String,
    thumbs: Vec<image::RgbaImage>,
    every: u32,
    written: u32,
}

impl Recorder {
    /// Creates `out` (and its parents) for a recording of about `frames` frames.
    pub fn new(out: &Path, frames: u32) -> Result<Self, DumpError> {
        std::fs::create_dir_all(out).map_err(|source| DumpError::Write {
            path: out.to_path_buf(),
            source,
        })?;
        let mut csv = String::from(STATS_HEADER);
        csv.push('\n');
        Ok(Self {
            out: out.to_path_buf(),
            writer: Some(PngWriter::start()?),
            audio: None,
            csv,
            thumbs: Vec::new(),
            every: (frames / 12).max(1),
            written: 0,
        })
    }

    /// The sound to write with the frames: that of world frames `first..first + frames` of
    /// `scene`'s face (frame `k` of the face's track sounds from `k / fps` seconds). No-op
    /// without a face that has a sound.
    pub fn set_audio(&mut self, scene: &LoadedScene, first: u64, frames: u64) {
        let (Some(sound), Some(face)) = (
            scene.face.as_ref().and_then(|f| f.audio.as_ref()),
            scene.world.face.as_ref(),
        ) else {
            return;
        };
        let fps = f64::from(face.sim.track.fps.max(1.0));
        self.audio = Some(sound.clip(first as f64 / fps, (first + frames) as f64 / fps));
    }

    /// Frames written so far.
    pub fn written(&self) -> u32 {
        self.written
    }

    /// The output folder.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Writes the next frame's image and its stats row.
    pub fn add(
        &mut self,
        img: image::RgbaImage,
        stats: &FrameStats,
        render_ms: f64,
    ) -> Result<(), DumpError> {
        self.written += 1;
        let f = self.written;
        let path = self.out.join(format!("frame_{f:04}.png"));
        if f.is_multiple_of(self.every) || f == 1 {
            self.thumbs.push(img.clone());
        }
        match self.writer.as_mut() {
            Some(w) => w.write(path, img)?,
            None => save_png(&path, &img)?,
        }
        let _ = writeln!(self.csv, "{}", stats_row(stats, render_ms));
        Ok(())
    }

    /// Writes the contact sheet and `stats.csv`.
    pub fn finish(mut self) -> Result<(), DumpError> {
        if let Some(w) = self.writer.take() {
            w.finish()?;
        }
        let sheet = image_compare::contact_sheet(&self.thumbs, 4, 320);
        let sheet_path = self.out.join("contact_sheet.png");
        sheet.save(&sheet_path).map_err(|source| DumpError::Png {
            path: sheet_path.clone(),
            source,
        })?;
        if let Some(a) = &self.audio {
            let wav_path = self.out.join("audio.wav");
            std::fs::write(&wav_path, crate::scene::wav::write_wav(a)).map_err(|source| {
                DumpError::Write {
                    path: wav_path,
                    source,
                }
            })?;
        }
        let csv_path = self.out.join("stats.csv");
        std::fs::write(&csv_path, self.csv).map_err(|source| DumpError::Write {
            path: csv_path,
            source,
        })
    }
}

fn save_png(path: &Path, img: &image::RgbaImage) -> Result<(), DumpError> {
    img.save(path).map_err(|source| DumpError::Png {
        path: path.to_path_buf(),
        source,
    })
}

/// Frames in flight to the writer thread: enough to ride out a slow write, few enough
/// that a stalled disk stops the recording within a few frames' memory.
const FRAMES_IN_FLIGHT: usize = 4;

/// The thread that encodes and writes frames.
struct PngWriter {
    tx: Option<std::sync::mpsc::SyncSender<(PathBuf, image::RgbaImage)>>,
    thread: Option<std::thread::JoinHandle<Result<(), DumpError>>>,
}

impl PngWriter {
    fn start() -> Result<Self, DumpError> {
        let (tx, rx) =
            std::sync::mpsc::sync_channel::<(PathBuf, image::RgbaImage)>(FRAMES_IN_FLIGHT);
        let thread = std::thread::Builder::new()
            .name("drape-png".into())
            .spawn(move || {
                for (path, img) in rx {
                    save_png(&path, &img)?;
                }
                Ok(())
            })
            .map_err(|source| DumpError::Write {
                path: PathBuf::from("(PNG writer thread)"),
                source,
            })?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    /// Queues a frame; a failure of an earlier one is returned here.
    fn write(&mut self, path: PathBuf, img: image::RgbaImage) -> Result<(), DumpError> {
        let sent = self.tx.as_ref().map(|tx| tx.send((path, img)));
        match sent {
            Some(Ok(())) => Ok(()),
            // The thread stopped: it failed on an earlier frame.
            _ => self.stop(),
        }
    }

    /// Waits for every queued frame; the first failure, if any.
    fn finish(mut self) -> Result<(), DumpError> {
        self.stop()
    }

    fn stop(&mut self) -> Result<(), DumpError> {
        self.tx = None;
        match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(DumpError::Write {
                path: PathBuf::from("(PNG writer thread)"),
                source: std::io::Error::other("the PNG writer thread panicked"),
            }),
            None => Err(DumpError::Write {
                path: PathBuf::from("(PNG writer thread)"),
                source: std::io::Error::other("the PNG writer stopped earlier"),
            }),
        }
    }
}

/// Simulates and renders `opts.frames` frames of `scene` into `opts.out`.
pub fn dump(
    ctx: &GpuContext,
    scene: &mut LoadedScene,
    opts: &DumpOptions,
) -> Result<Vec<FrameStats>, DumpError> {
    let mut rec = Recorder::new(&opts.out, opts.frames)?;
    rec.set_audio(scene, scene.world.frame + 1, u64::from(opts.frames));
    let mut presenter = Presenter::new(&ctx.device, Offscreen::format(), scene);
    let mut target = Offscreen::new(ctx, opts.size.0, opts.size.1);
    let mut all = Vec::with_capacity(opts.frames as usize);
    let started = Instant::now();
    for f in 1..=opts.frames {
        let stats = scene.world.step();
        let t0 = Instant::now();
        let camera = scene_camera(&scene.file, &scene.world);
        let img = presenter.draw_offscreen(ctx, &mut target, &scene.world, camera)?;
        let render_ms = t0.elapsed().as_secs_f64() * 1e3;
        rec.add(img, &stats, render_ms)?;
        all.push(stats);
        if opts.progress {
            progress_bar(f, opts.frames, started.elapsed().as_secs_f64());
        }
    }
    if opts.progress {
        eprintln!();
    }
    rec.finish()?;
    Ok(all)
}

fn progress_bar(done: u32, total: u32, secs: f64) {
    let width = 30;
    let filled = (done as usize * width) / total.max(1) as usize;
    let fps = done as f64 / secs.max(1e-9);
    let mut err = std::io::stderr();
    let _ = write!(
        err,
        "\r[{}{}] {done}/{total} frames, {fps:.1} fps",
        "#".repeat(filled),
        " ".repeat(width - filled)
    );
    let _ = err.flush();
}

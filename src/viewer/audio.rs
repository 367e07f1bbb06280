//! The face's speech on the default output device, on the face's clock: the device plays
//! on from where it is while it agrees with the face's frame, and is moved to the face's
//! position when they drift apart (a seek, a pause, a loop, a slow frame), so the picture
//! leads: the simulation's fixed 60 Hz steps are the one clock.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{FromSample, SizedSample};

use drape::face::audio::{resync, Audio};

/// What the viewer and the device's thread share: no locks on the device's thread.
struct Shared {
    playing: AtomicBool,
    /// The play position, source frames, as `f64` bits.
    pos: AtomicU64,
}

/// A sound playing on the default output device.
pub struct AudioOut {
    /// The sound, to tell whether the scene still names it.
    pub sound: Arc<Audio>,
    /// The device's name, for the status line.
    pub device: String,
    shared: Arc<Shared>,
    _stream: cpal::Stream,
}

impl AudioOut {
    /// Opens the default output device for `sound`, paused.
    pub fn open(sound: Arc<Audio>) -> Result<Self, String> {
        let host = cpal::default_host();
        let device = host
            .default_output_device()
            .ok_or("no audio output device: the face plays silently")?;
        let name = device
            .description()
            .map(|d| d.to_string())
            .unwrap_or_else(|_| "the default output".into());
        let supported = device
            .default_output_config()
            .map_err(|e| format!("the audio device {name} has no output format: {e}"))?;
        let format = supported.sample_format();
        let config: cpal::StreamConfig = supported.into();
        let shared = Arc::new(Shared {
            playing: AtomicBool::new(false),
            pos: AtomicU64::new(0f64.to_bits()),
        });
        let stream = match format {
            cpal::SampleFormat::F32 => build::<f32>(&device, &config, &sound, &shared),
            cpal::SampleFormat::I16 => build::<i16>(&device, &config, &sound, &shared),
            cpal::SampleFormat::U16 => build::<u16>(&device, &config, &sound, &shared),
            cpal::SampleFormat::I32 => build::<i32>(&device, &config, &sound, &shared),
            other => {
                return Err(format!(
                    "the audio device {name} wants {other} samples: expected f32, i16, u16 or i32"
                ))
            }
        }
        .map_err(|e| format!("cannot open the audio device {name}: {e}"))?;
        stream
            .play()
            .map_err(|e| format!("cannot start the audio device {name}: {e}"))?;
        Ok(Self {
            sound,
            device: name,
            shared,
            _stream: stream,
        })
    }

    /// Once a redraw: the face shows its sound's `seconds`, and time runs (`playing`).
    pub fn sync(&self, seconds: f64, playing: bool) {
        let face_at = self.sound.position_at(seconds);
        let at = f64::from_bits(self.shared.pos.load(Ordering::Acquire));
        let was = self.shared.playing.load(Ordering::Acquire);
        if !playing || !was {
            // Starting or stopped: start exactly with the picture.
            self.shared.pos.store(face_at.to_bits(), Ordering::Release);
        } else if let Some(p) = resync(at, face_at, self.sound.rate) {
            self.shared.pos.store(p.to_bits(), Ordering::Release);
        }
        self.shared.playing.store(playing, Ordering::Release);
    }
}

fn build<T>(
    device: &cpal::Device,
    config: &cpal::StreamConfig,
    sound: &Arc<Audio>,
    shared: &Arc<Shared>,
) -> Result<cpal::Stream, cpal::Error>
where
    T: SizedSample + FromSample<f32>,
{
    let (sound, shared) = (sound.clone(), shared.clone());
    let rate = config.sample_rate;
    let channels = usize::from(config.channels);
    // Grown to the device's buffer once, then reused.
    let mut scratch: Vec<f32> = Vec::new();
    device.build_output_stream(
        *config,
        move |out: &mut [T], _: &cpal::OutputCallbackInfo| {
            if !shared.playing.load(Ordering::Acquire) {
                out.fill(T::from_sample(0.0));
                return;
            }
            scratch.resize(out.len(), 0.0);
            let pos = shared.pos.load(Ordering::Acquire);
            let next = sound.fill(f64::from_bits(pos), &mut scratch, rate, channels);
            for (o, s) in out.iter_mut().zip(&scratch) {
                *o = T::from_sample(*s);
            }
            // The viewer may have moved the position meanwhile: its move wins.
            let _ = shared.pos.compare_exchange(
                pos,
                next.to_bits(),
                Ordering::AcqRel,
                Ordering::Relaxed,
            );
        },
        |e| log::warn!("audio: {e}"),
        None,
    )
}

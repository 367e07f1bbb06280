//! Speech audio played with the face: decoded samples, read at any output rate and channel
//! count, so the face and its voice share one clock (the face's 60 Hz frames).

/// Decoded sound: interleaved samples in −1..1.
#[derive(Clone, Debug, PartialEq)]
pub struct Audio {
    /// Sample frames a second (a frame holds one sample per channel).
    pub rate: u32,
    /// Channels per frame (1 mono, 2 stereo, …).
    pub channels: u16,
    /// `frames() * channels` samples, frame by frame.
    pub samples: Vec<f32>,
}

impl Audio {
    /// Sample frames held.
    pub fn frames(&self) -> usize {
        self.samples.len() / usize::from(self.channels.max(1))
    }

    /// Seconds of sound.
    pub fn duration(&self) -> f64 {
        self.frames() as f64 / f64::from(self.rate.max(1))
    }

    /// The source frame at `seconds`.
    pub fn position_at(&self, seconds: f64) -> f64 {
        seconds * f64::from(self.rate)
    }

    /// Channel `c` of source frame `f`, silence outside the sound.
    fn at(&self, f: i64, c: usize) -> f32 {
        let ch = usize::from(self.channels.max(1));
        if f < 0 || f as usize >= self.frames() {
            return 0.0;
        }
        self.samples[f as usize * ch + c.min(ch - 1)]
    }

    /// What output channel `c` of `out_channels` hears of source frame `f`: mono is
    /// heard on every channel; a mono output hears the mean of the source's channels;
    /// otherwise channel for channel, with silence on channels the source lacks.
    fn heard(&self, f: i64, c: usize, out_channels: usize) -> f32 {
        let ch = usize::from(self.channels.max(1));
        if ch == 1 {
            self.at(f, 0)
        } else if out_channels == 1 {
            (0..ch).map(|k| self.at(f, k)).sum::<f32>() / ch as f32
        } else if c < ch {
            self.at(f, c)
        } else {
            0.0
        }
    }

    /// Fills `out` (interleaved, `out_channels` a frame, `out_rate` frames a second) from
    /// source frame `pos` on, interpolating linearly between source frames, and returns
    /// the source position after it. Past either end of the sound it writes silence.
    /// Allocates nothing: it runs on the audio device's thread.
    pub fn fill(&self, pos: f64, out: &mut [f32], out_rate: u32, out_channels: usize) -> f64 {
        let oc = out_channels.max(1);
        let step = f64::from(self.rate) / f64::from(out_rate.max(1));
        let mut p = pos;
        for frame in out.chunks_mut(oc) {
            let f = p.floor();
            let w = (p - f) as f32;
            let f = f as i64;
            for (c, s) in frame.iter_mut().enumerate() {
                let a = self.heard(f, c, oc);
                let b = self.heard(f + 1, c, oc);
                *s = a + (b - a) * w;
            }
            p += step;
        }
        p
    }

    /// The source frames that sound from `t0` to `t1` seconds: the samples to write with a
    /// render of those frames. Silence before the sound's start and after its end is
    /// included, so the result lasts exactly `t1 - t0`.
    pub fn clip(&self, t0: f64, t1: f64) -> Audio {
        let ch = usize::from(self.channels.max(1));
        let a = (t0 * f64::from(self.rate)).round() as i64;
        let b = (t1 * f64::from(self.rate)).round() as i64;
        let mut samples = Vec::with_capacity((b - a).max(0) as usize * ch);
        for f in a..b {
            for c in 0..ch {
                samples.push(self.at(f, c));
            }
        }
        Audio {
            rate: self.rate,
            channels: self.channels,
            samples,
        }
    }
}

/// How far the device's play position may drift from the face's clock before it is moved
/// there, seconds: well under what an audience notices as out of sync (about 45 ms of
/// sound ahead of the picture), well over the jitter of a frame's timing.
pub const MAX_DRIFT_S: f64 = 0.03;

/// Where the device should play from, given where it is (`playing_at`) and where the face
/// is (`face_at`), both in source frames at `rate`: `None` while they agree within
/// [`MAX_DRIFT_S`], else the face's position (after a seek, a pause or a slow frame).
pub fn resync(playing_at: f64, face_at: f64, rate: u32) -> Option<f64> {
    ((playing_at - face_at).abs() > MAX_DRIFT_S * f64::from(rate)).then_some(face_at)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(channels: u16) -> Audio {
        let frames = 100;
        let mut samples = Vec::new();
        for f in 0..frames {
            for c in 0..channels {
                samples.push(f as f32 / 100.0 + c as f32);
            }
        }
        Audio {
            rate: 1000,
            channels,
            samples,
        }
    }

    #[test]
    fn fill_resamples_and_maps_channels() {
        let a = ramp(2);
        // Twice the rate: halfway points between source frames.
        let mut out = [0.0f32; 8];
        let end = a.fill(10.0, &mut out, 2000, 2);
        assert!((end - 12.0).abs() < 1e-12);
        let want = [0.10, 1.10, 0.105, 1.105, 0.11, 1.11, 0.115, 1.115];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-6, "{out:?}");
        }
        // A mono output hears the mean of both channels.
        let mut mono = [0.0f32; 2];
        a.fill(20.0, &mut mono, 1000, 1);
        assert!((mono[0] - 0.70).abs() < 1e-6 && (mono[1] - 0.71).abs() < 1e-6);
        // Mono on four channels: every channel; past the end: silence.
        let m = ramp(1);
        let mut quad = [9.0f32; 8];
        m.fill(99.0, &mut quad, 1000, 4);
        assert_eq!(&quad[..4], &[0.99; 4]);
        assert_eq!(&quad[4..], &[0.0; 4]);
    }

    #[test]
    fn a_clip_lasts_its_span_with_silence_outside_the_sound() {
        let a = ramp(1);
        let c = a.clip(0.095, 0.105);
        assert_eq!(c.frames(), 10);
        assert!((c.samples[0] - 0.95).abs() < 1e-6);
        assert_eq!(c.samples[5..], [0.0; 5]);
        assert_eq!(a.clip(-0.002, 0.0).samples, vec![0.0, 0.0]);
    }

    #[test]
    fn the_device_is_moved_only_when_it_drifts() {
        assert_eq!(resync(48_000.0, 48_500.0, 48_000), None);
        assert_eq!(resync(48_000.0, 50_000.0, 48_000), Some(50_000.0));
        assert_eq!(resync(96_000.0, 0.0, 48_000), Some(0.0));
    }
}

//! The timeline: which frame is shown, at what speed, over what range. Playback shows the
//! frame for the current time; the simulation itself always advances in fixed frames of
//! `solver.frame_dt` (see [`crate::sim::seek`]).

/// Most frames one call to [`Playback::advance`] moves, so a stalled redraw cannot make the
/// viewer simulate seconds at once.
pub const MAX_FRAMES_PER_ADVANCE: u64 = 8;

/// Timeline state.
#[derive(Clone, Debug, PartialEq)]
pub struct Playback {
    /// Whether time runs.
    pub playing: bool,
    /// Whether playback wraps from `end` to `start` (otherwise it stops at `end`).
    pub looping: bool,
    /// Playback speed, multiples of real time (> 0).
    pub speed: f32,
    /// First frame of the playback range.
    pub start: u64,
    /// Last frame of the playback range (inclusive).
    pub end: u64,
    /// The frame shown.
    pub frame: u64,
    /// Fraction of a frame of real time not yet shown.
    carry: f64,
}

impl Playback {
    /// Playing from frame 0 over `0..=end`, looping, at real time.
    pub fn new(end: u64) -> Self {
        Self {
            playing: true,
            looping: true,
            speed: 1.0,
            start: 0,
            end: end.max(1),
            frame: 0,
            carry: 0.0,
        }
    }

    /// Advances by `dt` seconds of wall-clock time for frames of `frame_dt` seconds and
    /// returns the frame to show.
    pub fn advance(&mut self, dt: f64, frame_dt: f32) -> u64 {
        if !self.playing || frame_dt <= 0.0 || !dt.is_finite() || dt <= 0.0 {
            return self.frame;
        }
        self.carry += dt * f64::from(self.speed.max(0.0)) / f64::from(frame_dt);
        let whole = self.carry.floor();
        self.carry -= whole;
        let n = (whole as u64).min(MAX_FRAMES_PER_ADVANCE);
        if n > 0 {
            self.step(n as i64);
        }
        self.frame
    }

    /// Moves `delta` frames (negative is backwards) within the range, wrapping when looping
    /// and stopping at the ends otherwise.
    pub fn step(&mut self, delta: i64) {
        let (start, end) = (self.start as i64, self.end.max(self.start) as i64);
        let len = end - start + 1;
        let f = self.frame as i64 + delta;
        let next = if self.looping {
            start + (f - start).rem_euclid(len)
        } else {
            if f >= end && delta > 0 {
                self.playing = false;
            }
            f.clamp(start, end)
        };
        self.frame = next as u64;
    }

    /// Jumps to `frame`, clamped to the range.
    pub fn set_frame(&mut self, frame: u64) {
        self.frame = frame.clamp(self.start, self.end.max(self.start));
        self.carry = 0.0;
    }

    /// Sets the range, keeping the current frame inside it.
    pub fn set_range(&mut self, start: u64, end: u64) {
        self.start = start.min(end);
        self.end = end.max(start);
        self.set_frame(self.frame);
    }
}

//! Keyframed motion clips: per-joint rotations and a root translation, sampled with slerp.

use glam::{DVec3, Quat, Vec3A};

/// The most keys × joints a clip may hold (8M rotations, 128 MB).
pub const MAX_CLIP_ROTATIONS: usize = 8 * 1024 * 1024;

/// A keyframed clip. Keys are evenly spaced at `fps`; rotations are stored frame-major
/// (`rotations[frame * joints + joint]`).
#[derive(Clone, Debug)]
pub struct Clip {
    /// Key rate in frames per second (> 0).
    pub fps: f32,
    /// Whether sampling past the end wraps around.
    pub looping: bool,
    /// Number of joints per key (equal to the skeleton's joint count after retargeting).
    pub joints: usize,
    /// Local joint rotations, `frames * joints` long.
    pub rotations: Vec<Quat>,
    /// Root translation per key, in metres, added to the root's rest offset.
    pub root_translation: Vec<Vec3A>,
}

impl Clip {
    /// Number of keys.
    pub fn frames(&self) -> usize {
        self.root_translation.len()
    }

    /// Clip length in seconds. A looping clip's last key blends back into its first, so the
    /// loop period counts one key more than the last key's time.
    pub fn duration(&self) -> f32 {
        let n = self.frames().max(1) as f32;
        if self.looping {
            n / self.fps
        } else {
            (n - 1.0).max(0.0) / self.fps
        }
    }

    /// Horizontal root travel over one loop, so a looping walk moves forward instead of
    /// snapping back to its start each cycle.
    fn loop_travel(&self) -> Vec3A {
        let (Some(first), Some(last)) =
            (self.root_translation.first(), self.root_translation.last())
        else {
            return Vec3A::ZERO;
        };
        let n = self.frames() as f32;
        if n < 2.0 {
            return Vec3A::ZERO;
        }
        // The step from the last key to the first of the next loop equals the average step.
        let per_key = (*last - *first) / (n - 1.0);
        let travel = *last - *first + per_key;
        Vec3A::new(travel.x, 0.0, travel.z)
    }

    /// Samples the clip at time `t` (seconds) into `rotations` (one per joint) and returns the
    /// root translation, in f64: a looping walk travels kilometres in an hour, where f32
    /// keeps only a quarter of a millimetre. Allocates nothing.
    pub fn sample(&self, t: f64, rotations: &mut [Quat]) -> DVec3 {
        let n = self.frames();
        if n == 0 {
            rotations.fill(Quat::IDENTITY);
            return DVec3::ZERO;
        }
        // Whole cycles are taken off in f64, so the key time keeps full f32 precision however
        // long the clip has played.
        let mut cycles = 0.0f64;
        let mut key_time = t.max(0.0) * f64::from(self.fps);
        if self.looping {
            let period = n as f64;
            cycles = (key_time / period).floor();
            key_time -= cycles * period;
        } else {
            key_time = key_time.min((n - 1) as f64);
        }
        let key_time = key_time as f32;
        let k0 = (key_time.floor() as usize).min(n - 1);
        let k1 = if k0 + 1 < n {
            k0 + 1
        } else if self.looping {
            0
        } else {
            k0
        };
        let a = key_time - k0 as f32;
        let joints = self.joints.min(rotations.len());
        for (j, out) in rotations.iter_mut().enumerate().take(joints) {
            let q0 = self.rotations[k0 * self.joints + j];
            let q1 = self.rotations[k1 * self.joints + j];
            *out = q0.slerp(q1, a);
        }
        let travel = self.loop_travel();
        let p0 = self.root_translation[k0];
        let mut p1 = self.root_translation[k1];
        if k1 < k0 {
            p1 += travel;
        }
        DVec3::from(glam::Vec3::from(p0.lerp(p1, a)))
            + DVec3::from(glam::Vec3::from(travel)) * cycles
    }

    /// Keeps keys `first..last` (clamped; at least one key stays).
    pub fn trim(&mut self, first: usize, last: usize) {
        let n = self.frames();
        let last = last.min(n);
        let first = first.min(last.saturating_sub(1));
        if n == 0 || (first == 0 && last == n) {
            return;
        }
        self.rotations.truncate(last * self.joints);
        self.rotations.drain(..first * self.joints);
        self.root_translation.truncate(last);
        self.root_translation.drain(..first);
    }

    /// Cross-fades the last `k` keys of a looping clip into its first, so the wrap shows no
    /// jump: the clip becomes `k` keys shorter, its first `k` keys a blend from the old end
    /// (moved back by the travel between them) into the old start. Clips shorter than `3k`
    /// keys are left alone.
    pub fn blend_loop(&mut self, k: usize) {
        let n = self.frames();
        if k == 0 || n < 3 * k {
            return;
        }
        let tn = self.joints;
        let m = n - k;
        let shift = self.root_translation[m] - self.root_translation[0];
        let shift = Vec3A::new(shift.x, 0.0, shift.z);
        for j in 0..k {
            let w = (j as f32 + 0.5) / k as f32;
            for t in 0..tn {
                let tail = self.rotations[(m + j) * tn + t];
                let head = self.rotations[j * tn + t];
                self.rotations[j * tn + t] = tail.slerp(head, w).normalize();
            }
            let tail = self.root_translation[m + j] - shift;
            self.root_translation[j] = tail.lerp(self.root_translation[j], w);
        }
        self.rotations.truncate(m * tn);
        self.root_translation.truncate(m);
    }
}

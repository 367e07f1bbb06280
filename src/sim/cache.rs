//! A point cache of simulated frames, so playback can scrub backwards instantly and resume
//! simulating from any cached frame.
//!
//! A frame's state is the position and velocity of every particle plus the world's clock.
//! Everything else a step reads is either a parameter or a function of the clock: the pose
//! and each particle's geometric target are recomputed from the time on restore, with the
//! same arithmetic the step uses, so resuming from the cache continues bit-identically.

use glam::{Vec3, Vec3A};

use super::world::World;

/// Cached frames `0..len()` of one world; frame 0 is the state after [`World::reset`].
#[derive(Clone, Debug, Default)]
pub struct FrameCache {
    /// Particles per frame (all meshes, in mesh order).
    particles: usize,
    /// Per frame: positions of all particles, then velocities.
    data: Vec<Vec3>,
    /// Per frame: simulation time, seconds.
    times: Vec<f64>,
    /// `World::origin` of each frame: positions are stored relative to it.
    origins: Vec<glam::DVec3>,
    /// Most frames kept; later frames are simulated but not cached.
    capacity: usize,
}

impl FrameCache {
    /// An empty cache for `world`'s particle count that keeps at most `max_bytes` of state
    /// (at least one frame).
    pub fn new(world: &World, max_bytes: usize) -> Self {
        let particles = world.particle_count();
        let per_frame = (particles * 2 * std::mem::size_of::<Vec3>()).max(1);
        Self {
            particles,
            data: Vec::new(),
            times: Vec::new(),
            origins: Vec::new(),
            capacity: (max_bytes / per_frame).max(1),
        }
    }

    /// Number of cached frames; frames `0..len()` can be restored.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Most frames this cache keeps.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Memory held by the cached state, in bytes.
    pub fn bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<Vec3>()
            + self.times.len() * (std::mem::size_of::<f64>() + std::mem::size_of::<glam::DVec3>())
    }

    /// Whether `frame` can be restored.
    pub fn contains(&self, frame: u64) -> bool {
        (frame as usize) < self.len()
    }

    /// Stores the world's current frame if it is the next one the cache is missing (the
    /// cache only ever holds an unbroken run from frame 0). Returns whether it was stored.
    pub fn store(&mut self, world: &World) -> bool {
        if world.frame as usize != self.len()
            || self.len() >= self.capacity
            || world.particle_count() != self.particles
        {
            return false;
        }
        for m in &world.meshes {
            self.data.extend(m.pos.iter().map(|&p| Vec3::from(p)));
        }
        if let Some(f) = &world.face {
            self.data.extend(f.sim.pos.iter().map(|&p| Vec3::from(p)));
        }
        for m in &world.meshes {
            self.data.extend(m.vel.iter().map(|&v| Vec3::from(v)));
        }
        if let Some(f) = &world.face {
            self.data.extend(f.sim.vel.iter().map(|&v| Vec3::from(v)));
        }
        self.times.push(world.time);
        self.origins.push(world.origin);
        true
    }

    /// Puts `world` into the state of cached `frame`. Returns false (and leaves the world as
    /// it was) when that frame is not cached.
    pub fn restore(&self, frame: u64, world: &mut World) -> bool {
        let f = frame as usize;
        if f >= self.len() || world.particle_count() != self.particles {
            return false;
        }
        let n = self.particles;
        let base = f * 2 * n;
        let (pos, vel) = self.data[base..base + 2 * n].split_at(n);
        world.time = self.times[f];
        world.origin = self.origins[f];
        world.frame = frame;
        world.pose(world.time);
        let mut offset = 0;
        for m in &mut world.meshes {
            let len = m.len();
            for (d, s) in m.pos.iter_mut().zip(&pos[offset..offset + len]) {
                *d = Vec3A::from(*s);
            }
            for (d, s) in m.vel.iter_mut().zip(&vel[offset..offset + len]) {
                *d = Vec3A::from(*s);
            }
            for i in 0..len {
                m.target[i] = m.skinned(i, &world.skinning);
            }
            crate::geometry::compute_normals(&m.pos, &m.triangles, &mut m.normals);
            offset += len;
        }
        if let Some(f) = &mut world.face {
            let len = f.sim.len();
            f.sim.restore(
                frame as usize,
                &pos[offset..offset + len],
                &vel[offset..offset + len],
            );
        }
        // The frame as drawn follows from the state.
        world.press();
        world.sync_crowd();
        true
    }

    /// Forgets every frame after `frame` (frames `0..=frame` stay), as a point cache does
    /// when a parameter changes at `frame`.
    pub fn invalidate_after(&mut self, frame: u64) {
        let keep = (frame as usize + 1).min(self.len());
        self.times.truncate(keep);
        self.origins.truncate(keep);
        self.data.truncate(keep * 2 * self.particles);
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.times.clear();
        self.origins.clear();
        self.data.clear();
    }
}

/// Brings `world` to `frame`: restores it from the cache when it is cached, otherwise
/// simulates forward from the last cached frame (or from the world itself when it is
/// already past the cache and not past `frame`), caching as it goes. Returns the number of
/// frames simulated.
///
/// Simulation never starts from a frame before the end of the cache: those frames were made
/// with the parameters of their time, and re-simulating them with today's would fork the
/// history the cache holds.
pub fn seek(world: &mut World, cache: &mut FrameCache, frame: u64) -> u64 {
    if cache.restore(frame, world) {
        return 0;
    }
    let last = cache.len().saturating_sub(1) as u64;
    let world_usable = world.frame <= frame && (cache.is_empty() || world.frame >= last);
    if !world_usable && !cache.restore(last, world) {
        world.reset();
    }
    if cache.is_empty() && world.frame == 0 {
        cache.store(world);
    }
    let mut simulated = 0;
    while world.frame < frame {
        world.step();
        cache.store(world);
        simulated += 1;
    }
    simulated
}

//! Worker threads for the simulation. Work is split only where every particle's result is
//! computed by the same operations in the same order whatever the split: per-particle
//! updates over contiguous ranges, each chunk summing the forces of the springs that touch
//! it in spring order (see [`crate::sim::step::spring_pass`]), independent meshes, faces
//! and characters side by side. No reduction crosses a split, so a frame's result is the same
//! to the bit for any thread count.

use std::sync::{Arc, Mutex, PoisonError};

use glam::Vec3A;

/// Fewest particles a mesh splits into chunks for: below it, handing work to another
/// thread costs more than it saves (a chunk's wake-up is a few microseconds; a thousand
/// particles' spring pass is about ten).
pub const DEFAULT_MIN_CHUNK: usize = 4096;

/// Most particles in a chunk: its positions, velocities, forces and next state (64 bytes
/// a particle) within a core's 1 MB second-level cache.
pub const MAX_CHUNK: usize = 16384;

/// Every chunk length is a multiple of this many particles, so the projection's blocks of
/// that size (see `step::project`) never straddle two chunks and a chunk can project its
/// own blocks as soon as it has moved them.
pub const CHUNK_ALIGN: usize = 256;

/// The threads a world steps with.
#[derive(Clone)]
pub struct Workers {
    pool: Option<Arc<rayon::ThreadPool>>,
    threads: usize,
    /// A force accumulator per pool thread, and one for threads outside the pool (last),
    /// that a chunk of the spring pass sums its springs into: the same memory chunk after
    /// chunk, so it stays in the thread's cache, where one array the size of the mesh
    /// went out to main memory and back every frame (a third of a million-particle
    /// frame's traffic). Grown to the longest chunk on first use, never shrunk.
    scratch: Arc<[Mutex<Vec<Vec3A>>]>,
    /// Fewest particles in a chunk of a split mesh.
    pub min_chunk: usize,
}

impl std::fmt::Debug for Workers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workers")
            .field("threads", &self.threads)
            .field("min_chunk", &self.min_chunk)
            .finish()
    }
}

impl Default for Workers {
    fn default() -> Self {
        Self::serial()
    }
}

impl Workers {
    /// Everything on the calling thread.
    pub fn serial() -> Self {
        Self {
            pool: None,
            threads: 1,
            scratch: scratch(1),
            min_chunk: DEFAULT_MIN_CHUNK,
        }
    }

    /// `threads` threads (the calling one among them while a frame steps); 0 means one per
    /// core. If the system refuses to start threads, the world steps on one, and says so.
    pub fn new(threads: usize) -> Self {
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        };
        if threads <= 1 {
            return Self::serial();
        }
        match rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|k| format!("drape-sim-{k}"))
            .build()
        {
            Ok(pool) => Self {
                pool: Some(Arc::new(pool)),
                threads,
                scratch: scratch(threads + 1),
                min_chunk: DEFAULT_MIN_CHUNK,
            },
            Err(e) => {
                log::warn!("cannot start {threads} simulation threads ({e}): stepping on one");
                Self::serial()
            }
        }
    }

    /// Threads in use.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Runs `f` with this pool's threads available to [`Workers::chunks`] and
    /// [`Workers::join`] inside it (on the calling thread when serial).
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(pool) => pool.install(f),
            None => f(),
        }
    }

    /// Whether the calling thread is one of this pool's (inside [`Workers::install`]):
    /// only there do [`Workers::join`] and [`Workers::each`] share work, so they never wake
    /// rayon's global pool.
    fn inside(&self) -> bool {
        self.pool
            .as_ref()
            .is_some_and(|p| p.current_thread_index().is_some())
    }

    /// Runs `a` and `b`, side by side inside [`Workers::install`].
    pub fn join<A: Send, B: Send>(
        &self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        if self.inside() {
            rayon::join(a, b)
        } else {
            (a(), b())
        }
    }

    /// Whether this has threads to share work with (inside [`Workers::install`]).
    pub fn parallel(&self) -> bool {
        self.pool.is_some()
    }

    /// The chunk length for a mesh of `n` particles, or `None` when it is not worth
    /// splitting. One thread splits too, and runs the chunks in turn: a chunk's springs and
    /// particles stay in the cache between its loops. The split does not depend on where
    /// it is asked; the chunks run in parallel inside [`Workers::install`] when
    /// [`Workers::parallel`] (outside, the caller must run them in turn).
    pub fn chunk_len(&self, n: usize) -> Option<usize> {
        if n < 2 * self.min_chunk.max(1) {
            return None;
        }
        // A few chunks a thread, so a slow chunk (one touching the body) does not hold the
        // rest; never under `min_chunk`, and never over `MAX_CHUNK`, so a chunk's springs
        // and particles stay in a core's cache between its two loops.
        let min = self.min_chunk.max(1);
        let threads = self.threads.max(1);
        let len = n.div_ceil(threads * 4);
        let len = if len < min {
            // Too few particles for four chunks a thread: as many chunks of at least `min`
            // as there are, a whole number a thread where there are enough, so no thread
            // waits on another's last chunk (10,000 particles in chunks of 4,096 kept one
            // of two threads idle for a third of the pass).
            let count = n / min;
            let count = if count >= threads {
                count - count % threads
            } else {
                count
            };
            n.div_ceil(count.max(1))
        } else {
            len
        };
        Some(len.min(MAX_CHUNK.max(min)).next_multiple_of(CHUNK_ALIGN))
    }

    /// Calls `f` with the calling thread's scratch force accumulator, `len` long (its
    /// contents are left from earlier calls). A thread outside the pool takes the shared
    /// last one, so two such threads stepping with the same workers wait for each other
    /// rather than share it.
    pub fn with_scratch<R>(&self, len: usize, f: impl FnOnce(&mut [Vec3A]) -> R) -> R {
        let slot = self
            .pool
            .as_ref()
            .and_then(|p| p.current_thread_index())
            .unwrap_or(self.scratch.len() - 1);
        let mut buf = self.scratch[slot]
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if buf.len() < len {
            buf.resize(len, Vec3A::ZERO);
        }
        f(&mut buf[..len])
    }

    /// Calls `f` on every item of `items`, in parallel inside [`Workers::install`].
    pub fn each<T: Send>(&self, items: &mut [T], f: impl Fn(&mut T) + Sync + Send) {
        use rayon::prelude::*;
        if self.inside() {
            items.par_iter_mut().for_each(f);
        } else {
            items.iter_mut().for_each(f);
        }
    }
}

/// One empty scratch accumulator for each of `slots` threads.
fn scratch(slots: usize) -> Arc<[Mutex<Vec<Vec3A>>]> {
    (0..slots).map(|_| Mutex::new(Vec::new())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A thread gets its own accumulator back, as long as asked for, with what it left
    /// there; pool threads each have one, and a thread outside the pool the last.
    #[test]
    fn each_thread_keeps_its_scratch_between_calls() {
        let serial = Workers::serial();
        serial.with_scratch(5, |f| {
            assert_eq!(f.len(), 5);
            f[2] = Vec3A::splat(7.0);
        });
        serial.with_scratch(3, |f| {
            assert_eq!(f, [Vec3A::ZERO, Vec3A::ZERO, Vec3A::splat(7.0)])
        });
        let w = Workers::new(2);
        let marks = w.install(|| {
            use rayon::prelude::*;
            (0..64u32)
                .into_par_iter()
                .map(|k| {
                    w.with_scratch(1000, |f| {
                        f.fill(Vec3A::splat(k as f32));
                        // No other chunk writes this thread's accumulator meanwhile.
                        f.iter().all(|v| *v == Vec3A::splat(k as f32))
                    })
                })
                .collect::<Vec<_>>()
        });
        assert!(marks.into_iter().all(|m| m));
        w.with_scratch(2, |f| assert_eq!(f.len(), 2));
    }

    #[test]
    fn meshes_split_in_whole_blocks_a_whole_number_a_thread() {
        let mut w = Workers::new(2);
        assert_eq!(w.threads(), 2);
        // Under twice `min_chunk`, whole.
        assert_eq!(w.chunk_len(8191), None);
        // Too few for four a thread: two of 5,120 and 4,880, not three of 4,096.
        assert_eq!(w.chunk_len(10_000), Some(5120));
        // Four a thread, in multiples of 256.
        assert_eq!(w.chunk_len(100_000), Some(12_544));
        // Never over `MAX_CHUNK`.
        assert_eq!(w.chunk_len(1_000_000), Some(MAX_CHUNK));
        // Five chunks' worth on two threads: four.
        assert_eq!(w.chunk_len(5 * 4096 + 100), Some(5376));
        // One thread splits too, for the cache.
        assert_eq!(Workers::serial().chunk_len(10_000), Some(5120));
        w.min_chunk = 64;
        assert_eq!(w.chunk_len(450), Some(256));
    }
}

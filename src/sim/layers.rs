//! Layering of garments over the skin and over each other: a per-particle backstop against
//! the current surface of every inner layer, in the manner of a cloth backstop against the
//! animated body, but against the simulated inner mesh itself.
//!
//! Each particle of an outer mesh is bound, at build time, to the nearest vertex of each
//! inner mesh within [`REACH_M`]. Every frame, after the outer mesh has taken its three
//! steps, the binding slides to a nearer neighbour if the particle has moved along the
//! surface (one ring a frame), and the particle is pushed out along that vertex's normal
//! until it is at least the outer mesh's `layer_gap` in front of the inner surface's tangent
//! plane. The inner meshes are stepped first, so the surface is this frame's.

use glam::Vec3A;

use super::mesh::unique_edges;
use super::mesh::ParticleMesh;
use super::params::Behaviour;
use super::press::{blended, nearest_on};
use crate::geometry::EllipsoidFrame;

/// Farthest (metres) an outer particle may be from an inner vertex at rest to be bound to
/// it; beyond that the layers do not touch there (a hem far below the trousers).
pub const REACH_M: f32 = 0.12;

/// Farthest (metres) from a sticky particle's rest position, at rest, that its binding may
/// slide: a sticky layer moves with the body beneath it, so a binding farther off has
/// crossed a fold of the layer below (with spring damping 0, a trouser binding at the back
/// of the knee went 7.8 cm round the leg in the squat). Free particles slide freely.
pub const STICKY_SLIDE_M: f32 = 0.04;

/// Most pushes one application of a backstop gives a particle, each off the surface nearest
/// it where the last one ended (see [`Backstop::hold`]).
const PUSHES: u32 = 3;

/// How far past an open edge, in edge lengths, the edge still holds a layer above off.
const EDGE_MARGIN: f32 = 0.25;

/// Gap from the body (metres) under which an open edge of an inner layer is the rim of a
/// part lying on the body, which the layer goes on from under another part.
const RIM_M: f32 = 0.002;

/// Depth (metres) behind an inner layer, beyond the layer's own gap from the body, that still
/// counts as being between the layer and the body (see [`Backstop::room`]).
pub const ROOM_M: f32 = 0.02;

/// Squared cosine of the largest angle between a particle's offset from the nearest point
/// of an inner surface and the surface's normal there for it to count as behind the surface.
pub(crate) const SQUARELY2: f32 = 0.5;

/// Longest push (metres) one application of a backstop gives a particle. Only a binding
/// gone wrong asks for more; a sticky layer the body carries through the one beneath (a
/// waistband in a deep squat) asks for centimetres in a frame, which a smaller cap would
/// spread over several frames spent behind the layer.
pub const MAX_PUSH_M: f32 = 0.04;

/// Longest move (metres) of particle `i` along the unit direction `n` that leaves every
/// structural spring of it no longer than `cap` times its rest length (0 if one is already
/// past that and the move would not shorten it).
#[inline]
fn room_to_stretch(mesh: &ParticleMesh, i: usize, n: Vec3A, cap: f32) -> f32 {
    let p = mesh.pos[i];
    let mut room = f32::INFINITY;
    let (from, to) = (
        mesh.spring_start[i] as usize,
        mesh.spring_start[i + 1] as usize,
    );
    for &k in &mesh.particle_springs[from..to] {
        let k = k as usize;
        let [a, b] = mesh.springs[k];
        let q = mesh.pos[if a as usize == i { b } else { a } as usize];
        let limit = mesh.spring_rest[k] * cap;
        // |p + n·t − q| ≤ limit: t up to the larger root of t² + 2(d·n)t + |d|² − limit².
        let d = p - q;
        let dn = d.dot(n);
        let disc = dn * dn - d.length_squared() + limit * limit;
        let t = if disc >= 0.0 { -dn + disc.sqrt() } else { 0.0 };
        room = room.min(t.max(0.0));
    }
    room
}

/// How far (metres) `p` may move along the unit direction `n` before it enters the ellipsoid
/// `e` (its radii grown by `shell`, a shell of 0 or less): infinite if the line misses it or
/// leads away, 0 if `p` is inside already and `n` leads deeper.
#[inline]
fn room_before(e: &EllipsoidFrame, shell: f32, p: Vec3A, n: Vec3A) -> f32 {
    let inv = (e.radii + Vec3A::splat(shell))
        .max(Vec3A::splat(1e-6))
        .recip();
    let q = e.to_local(p) * inv;
    let m = (e.inv_rot * n) * inv;
    // |q + m·t|² = 1: a t² + 2 b t + c = 0.
    let (a, b, c) = (m.length_squared(), q.dot(m), q.length_squared() - 1.0);
    if c <= 0.0 {
        // Inside: moving towards the centre goes deeper.
        return if b < 0.0 { 0.0 } else { f32::INFINITY };
    }
    let disc = b * b - a * c;
    if b >= 0.0 || disc < 0.0 || a <= 0.0 {
        return f32::INFINITY;
    }
    (-b - disc.sqrt()) / a
}

/// Vertex adjacency of a mesh in compressed rows: the neighbours of `v` are
/// `list[start[v]..start[v + 1]]`.
#[derive(Clone, Debug, Default)]
pub struct Adjacency {
    /// Row starts, one more than there are vertices.
    pub start: Vec<u32>,
    /// Neighbour indices.
    pub list: Vec<u32>,
}

impl Adjacency {
    /// Adjacency of the vertices of a triangle list.
    pub fn of(vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let edges = unique_edges(triangles);
        let mut count = vec![0u32; vertices + 1];
        for &[a, b] in &edges {
            count[a as usize + 1] += 1;
            count[b as usize + 1] += 1;
        }
        for v in 0..vertices {
            count[v + 1] += count[v];
        }
        let mut fill = count.clone();
        let mut list = vec![0u32; edges.len() * 2];
        for &[a, b] in &edges {
            list[fill[a as usize] as usize] = b;
            fill[a as usize] += 1;
            list[fill[b as usize] as usize] = a;
            fill[b as usize] += 1;
        }
        Self { start: count, list }
    }

    /// The triangles around each vertex of a triangle list.
    pub fn fans(vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let mut start = vec![0u32; vertices + 1];
        for t in triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for v in 0..vertices {
            start[v + 1] += start[v];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; triangles.len() * 3];
        for (k, t) in triangles.iter().enumerate() {
            for &v in t {
                list[fill[v as usize] as usize] = k as u32;
                fill[v as usize] += 1;
            }
        }
        Self { start, list }
    }

    /// Neighbours of `v`.
    #[inline]
    pub fn of_vertex(&self, v: usize) -> &[u32] {
        &self.list[self.start[v] as usize..self.start[v + 1] as usize]
    }
}

/// One outer mesh held outside one inner mesh.
#[derive(Clone, Debug)]
pub struct Backstop {
    /// Index of the outer mesh in the world.
    pub outer: u32,
    /// Index of the inner mesh.
    pub inner: u32,
    /// Bound outer particles (all of them: a paint stroke may make any one dynamic).
    pub particle: Vec<u32>,
    /// Nearest inner vertex of each bound particle, updated as the particle slides.
    pub nearest: Vec<u32>,
    /// Squared rest distance (m²) from each bound particle to the vertex it was bound to
    /// at build: its binding may always slide that far (see [`STICKY_SLIDE_M`]).
    pub bound2: Vec<f32>,
    /// How far in front of the inner surface each bound particle was modelled, metres
    /// (negative behind it): a particle modelled in front is kept the mesh's `layer_gap`
    /// in front; one modelled behind (a part tucked inside) no deeper than it was made.
    pub fit: Vec<f32>,
    /// Per inner vertex, the square of its longest edge at rest: how far from the vertex,
    /// along its tangent plane, the plane stands for the surface. Past it (beyond the open
    /// edge of a garment, say) the vertex says nothing about what is behind.
    pub patch2: Vec<f32>,
    /// Per outer particle, its binding (index into `particle`), or `u32::MAX`.
    pub binding_of: Vec<u32>,
    /// Inner vertices a binding never rests on: the buried ones, inside the body, and those
    /// whose normal faces into it.
    pub skip: Vec<bool>,
    /// Inner vertices on an open edge (a waistband, a cuff): past the edge, their tangent
    /// plane says nothing about what is behind it.
    pub boundary: Vec<bool>,
    /// The inner mesh's vertex adjacency, for the sliding search.
    pub adjacency: Adjacency,
    /// The triangles around each inner vertex (indices into its `triangles`), where the
    /// surface nearest a particle bound to the vertex is looked for.
    pub fans: Adjacency,
    /// Per inner vertex, how deep (metres) the space behind it can be: its gap from the
    /// body at rest plus [`ROOM_M`]. A particle farther behind the vertex's tangent plane
    /// than that is not between the layer and the body, which the projection keeps it out
    /// of, but past the layer's edge or across a fold of it (a waistband rolled over in a
    /// squat, with the blouse on the skin above it).
    pub room: Vec<f32>,
    /// Per inner vertex, the ellipsoids its rest position is inside (see `hidden`).
    pub at_rest: Vec<u64>,
}

impl Backstop {
    /// Binds the dynamic particles of `outer` to the nearest vertices of `inner` at rest.
    pub fn build(
        (outer_index, outer): (u32, &ParticleMesh),
        (inner_index, inner): (u32, &ParticleMesh),
        body: &[crate::geometry::Ellipsoid],
    ) -> Self {
        let boundary = open_edges(inner);
        let mut normals = vec![Vec3A::ZERO; inner.len()];
        crate::geometry::compute_normals(&inner.rest, &inner.triangles, &mut normals);
        // Where a seam's two sides face apart (the midline walls between trouser legs),
        // there is nothing of the layer's surface to hold anything off.
        let mut wall = vec![false; inner.len()];
        for &[a, b] in &inner.seams {
            if crate::sim::mesh::faces_apart(normals[a as usize], normals[b as usize]) {
                wall[a as usize] = true;
                wall[b as usize] = true;
            }
        }
        crate::sim::mesh::weld_normals(&inner.seams, &mut normals);
        // Buried inner vertices lie inside the body, off the inner surface; one whose normal
        // faces into the body (where two tubes of a garment cross inside it) would push the
        // layer above inwards.
        let skip: Vec<bool> = (0..inner.len())
            .map(|j| {
                let facing = body
                    .get(inner.parent[j] as usize)
                    .map_or(1.0, |e| normals[j].dot(e.normal(inner.rest[j])));
                // The open edge of a part lying on the body (the top of a leg of a skin
                // made of parts, under the torso's) continues as another part's surface:
                // its tangent plane says nothing of what is over it.
                let rim = boundary[j] && inner.clearance[j] < RIM_M;
                inner.is_buried[j] || facing < 0.2 || rim || wall[j]
            })
            .collect();
        let surface: Vec<Vec3A> = inner
            .rest
            .iter()
            .zip(&skip)
            .map(|(&p, &b)| if b { Vec3A::splat(f32::INFINITY) } else { p })
            .collect();
        let grid = Grid::new(&surface, REACH_M);
        let mut particle = Vec::new();
        let mut nearest = Vec::new();
        let mut bound2 = Vec::new();
        let mut fit = Vec::new();
        let adjacency = Adjacency::of(inner.len(), &inner.triangles);
        for (i, &p) in outer.rest.iter().enumerate() {
            // A particle modelled inside the body (buried, as in an armpit crease) is held
            // at its depth by the distance force and collides with nothing; the surfaces
            // around it there are creased, and holding it off them would tear it apart.
            if outer.is_buried[i] {
                continue;
            }
            if let Some(j) = grid.nearest(&surface, p, REACH_M) {
                particle.push(i as u32);
                nearest.push(j);
                bound2.push(p.distance_squared(inner.rest[j as usize]));
                let r = p - inner.rest[j as usize];
                fit.push(r.dot(normals[j as usize]));
            }
        }
        let patch2 = (0..inner.len())
            .map(|v| {
                adjacency
                    .of_vertex(v)
                    .iter()
                    .map(|&u| inner.rest[v].distance_squared(inner.rest[u as usize]))
                    .fold(0.0f32, f32::max)
            })
            .collect();
        let fans = Adjacency::fans(inner.len(), &inner.triangles);
        let mut binding_of = vec![u32::MAX; outer.len()];
        for (b, &i) in particle.iter().enumerate() {
            binding_of[i as usize] = b as u32;
        }
        Self {
            binding_of,
            outer: outer_index,
            inner: inner_index,
            particle,
            nearest,
            bound2,
            fit,
            patch2,
            skip,
            boundary,
            adjacency,
            fans,
            room: inner
                .clearance
                .iter()
                .map(|&c| c.max(0.0) + ROOM_M)
                .collect(),
            at_rest: inside_at_rest(inner, body),
        }
    }

    /// Slides each binding to its nearest vertex and pushes every outer particle that is
    /// closer than `gap` to the inner surface (or behind it) out along the inner normal,
    /// removing the velocity that carries it inwards relative to the inner surface.
    /// `body` is the frame's posed ellipsoids.
    pub fn apply(
        &mut self,
        outer: &mut ParticleMesh,
        inner: &ParticleMesh,
        body: &[EllipsoidFrame],
    ) {
        self.apply_with_gap(outer, inner, body, f32::INFINITY);
    }

    /// [`Backstop::apply`] with the gap kept cut to `max_gap` metres (0 keeps the particles
    /// on the surface alone).
    pub fn apply_with_gap(
        &mut self,
        outer: &mut ParticleMesh,
        inner: &ParticleMesh,
        body: &[EllipsoidFrame],
        max_gap: f32,
    ) {
        for b in 0..self.particle.len() {
            self.hold(b, (outer, inner, body), (max_gap, None));
        }
    }

    /// [`Backstop::apply_with_gap`] with no gap, where no push may stretch a structural
    /// spring of the particle past `cap` times its rest length: the last look after the
    /// strain limit, which nothing mends after it. Where the inner layer leaves the outer
    /// one no room (cloth pinched between a thigh and the belly in a squat), the particle
    /// stays as far out as its springs allow rather than tearing them.
    pub fn apply_yielding(
        &mut self,
        outer: &mut ParticleMesh,
        inner: &ParticleMesh,
        body: &[EllipsoidFrame],
        cap: f32,
    ) {
        for b in 0..self.particle.len() {
            self.hold(b, (outer, inner, body), (0.0, Some(cap)));
        }
    }

    /// [`Backstop::apply`] for the particles the outer mesh's last strain-limiting pass
    /// moved (`ParticleMesh::touched`), the only ones that can have moved behind the inner
    /// surface since the last full application.
    /// The gap kept is cut to `max_gap` metres (0 keeps the particles on the surface alone).
    pub fn apply_touched(
        &mut self,
        outer: &mut ParticleMesh,
        inner: &ParticleMesh,
        body: &[EllipsoidFrame],
        (max_gap, yield_at): (f32, Option<f32>),
    ) {
        for k in 0..outer.touched.len() {
            let b = self.binding_of[outer.touched[k] as usize];
            if b != u32::MAX {
                self.hold(b as usize, (outer, inner, body), (max_gap, yield_at));
            }
        }
    }

    /// Binding `b`: slides it and pushes its particle out if needed.
    #[inline]
    fn hold(
        &mut self,
        b: usize,
        (outer, inner, body): (&mut ParticleMesh, &ParticleMesh, &[EllipsoidFrame]),
        (max_gap, yield_at): (f32, Option<f32>),
    ) {
        let i = self.particle[b] as usize;
        // Geometric particles follow the skeleton, whatever the layers.
        if outer.inv_mass[i] == 0.0 {
            return;
        }
        let p = outer.pos[i];
        // A free particle may hang and swing far from where it was made over the body.
        let range = if outer.behaviour[i] == Behaviour::Sticky {
            STICKY_SLIDE_M
        } else {
            f32::INFINITY
        };
        let j = slide(
            (&self.adjacency, &self.skip),
            (&inner.pos, &inner.rest),
            (p, outer.rest[i], (range * range).max(self.bound2[b])),
            self.nearest[b],
        );
        self.nearest[b] = j;
        let j = j as usize;
        let r = p - inner.pos[j];
        let r2 = r.length_squared();
        if r2 > REACH_M * REACH_M {
            return;
        }
        let n = inner.normals[j];
        let d = r.dot(n);
        let fit = self.fit[b];
        // Modelled in front of the inner surface, however close: kept the full gap (the
        // settling pre-roll eases it there), so the inner mesh's vertices between this
        // mesh's particles stay behind its triangles too. Modelled behind it (tucked in):
        // kept no deeper than modelled.
        let keep = if fit >= 0.0 {
            outer.params.layer_gap.min(max_gap)
        } else {
            fit
        };
        if d >= keep
            || d < -self.room[j]
            || r2 - d * d > self.patch2[j]
            || past_edge(
                (&self.adjacency, &self.boundary, self.patch2[j].sqrt()),
                inner,
                j,
                (r, n, d),
            )
        {
            return;
        }
        if hidden(inner, j, self.at_rest[j], body) {
            return;
        }
        // Behind the vertex's tangent plane is not yet behind the surface: where the layer
        // curves away from the particle the plane cuts through the surface beside the
        // vertex. The surface nearest the particle among the vertex's triangles says.
        // Where those triangles fold into a crease (the trousers between thigh and belly in
        // a deep squat), a push off one side can take the particle behind the other, so the
        // push is repeated from where it ends: the room in front of both sides is convex, and
        // pushes off each side in turn close in on it (one push left a blouse particle 6 mm
        // behind the thigh side that had been 2 mm in front).
        let mut p = p;
        // A binding gone wrong (a vertex of the far side of a thin part, a fold) could ask
        // for a long push; no real layer goes through by more than a few millimetres in a
        // frame, so the pushes are capped and a genuine one completes over the next frames.
        let mut left = MAX_PUSH_M;
        for _ in 0..PUSHES {
            let (d, n) = self.surface(inner, j, p);
            if d >= keep || d < -self.room[j] {
                return;
            }
            let mut push = (keep - d).min(left);
            // Where the inner layer folds against the particle's own part of the body (the
            // back of a knee bent as far as it goes, the calf's skin pressed on the thigh),
            // its normal points into that part: the body's surface wins, as the projection
            // before put it, and the push stops at it.
            if let Some(e) = body.get(outer.parent[i] as usize) {
                let shell = outer.shell[i].min(0.0);
                push = push.min(room_before(e, shell, p, n));
            }
            if let Some(cap) = yield_at {
                push = push.min(room_to_stretch(outer, i, n, cap));
            }
            if push <= 0.0 {
                return;
            }
            p += n * push;
            left -= push;
            outer.pos[i] = p;
            let vn = (outer.vel[i] - inner.vel[j]).dot(n);
            if vn < 0.0 {
                outer.vel[i] -= n * vn;
            }
            if left <= 0.0 {
                return;
            }
        }
    }

    /// Signed distance (metres, negative behind) of `p` from the inner surface around
    /// vertex `j`, and the surface's normal there: the point nearest `p` on the triangles
    /// around `j`, with the vertex normals blended at it (smooth across the triangles, so
    /// the side a particle is on does not flip from one triangle to the next).
    #[inline]
    fn surface(&self, inner: &ParticleMesh, j: usize, p: Vec3A) -> (f32, Vec3A) {
        let (d, n, dist2) = fan_surface(
            &self.fans,
            (&inner.pos, &inner.normals, &inner.triangles),
            j,
            p,
        );
        // Off to the side of the nearest point rather than behind it, the particle is past
        // the edge of these triangles (a waistband's, or the ring's when the binding lags):
        // they say nothing about what is behind.
        if d < 0.0 && d * d < SQUARELY2 * dist2 {
            return (f32::INFINITY, n);
        }
        (d, n)
    }

    /// Largest depth (metres) of a bound dynamic outer particle behind the inner surface
    /// (behind the tangent plane of its nearest inner vertex, within [`REACH_M`] of it),
    /// beyond the depth it was modelled at: a part made tucked inside the body is not a
    /// layer gone through.
    pub fn depth(
        &self,
        outer: &ParticleMesh,
        inner: &ParticleMesh,
        body: &[EllipsoidFrame],
    ) -> f32 {
        self.deepest(outer, inner, body).map_or(0.0, |(_, d)| d)
    }

    /// The binding behind the inner surface by the most (see [`Backstop::depth`]) and its
    /// depth in metres, if any is behind it.
    pub fn deepest(
        &self,
        outer: &ParticleMesh,
        inner: &ParticleMesh,
        body: &[EllipsoidFrame],
    ) -> Option<(usize, f32)> {
        let reach2 = REACH_M * REACH_M;
        let mut deepest = None;
        let mut most = 0.0f32;
        for (b, ((&i, &j), &fit)) in self
            .particle
            .iter()
            .zip(&self.nearest)
            .zip(&self.fit)
            .enumerate()
        {
            if outer.inv_mass[i as usize] == 0.0 {
                continue;
            }
            let r = outer.pos[i as usize] - inner.pos[j as usize];
            let d = r.dot(inner.normals[j as usize]);
            let r2 = r.length_squared();
            if r2 <= reach2
                && d >= -self.room[j as usize]
                && r2 - d * d <= self.patch2[j as usize]
                && !past_edge(
                    (
                        &self.adjacency,
                        &self.boundary,
                        self.patch2[j as usize].sqrt(),
                    ),
                    inner,
                    j as usize,
                    (r, inner.normals[j as usize], d),
                )
                && fit.min(0.0) - d > most
                && !hidden(inner, j as usize, self.at_rest[j as usize], body)
            {
                let (d, _) = self.surface(inner, j as usize, outer.pos[i as usize]);
                if fit.min(0.0) - d > most && d >= -self.room[j as usize] {
                    most = fit.min(0.0) - d;
                    deepest = Some((b, most));
                }
            }
        }
        deepest
    }
}

/// Signed distance (metres, negative behind) of `p` from the surface of a mesh's triangles
/// around vertex `j`, the normal there (the vertex normals blended at the nearest point) and
/// the squared distance to that point.
#[inline]
fn fan_surface(
    fans: &Adjacency,
    (pos, normals, triangles): (&[Vec3A], &[Vec3A], &[[u32; 3]]),
    j: usize,
    p: Vec3A,
) -> (f32, Vec3A, f32) {
    let mut best = (f32::INFINITY, Vec3A::ZERO, normals[j]);
    for &t in fans.of_vertex(j) {
        let tri = triangles[t as usize];
        let (q, w) = nearest_on(pos, tri, p);
        let d2 = p.distance_squared(q);
        if d2 < best.0 {
            best = (d2, q, blended(normals, tri, w, normals[j]));
        }
    }
    let (dist2, q, n) = best;
    ((p - q).dot(n), n, dist2)
}

/// Whether inner vertex `j` is inside a part of the body other than its own that it was not
/// inside at rest (`at_rest`: where parts overlap at a joint, the layer lies inside the
/// next part all along): the back of the calf's skin inside the thigh in a deep knee bend.
/// The layer is folded onto itself there and hidden, its normals face each other, and
/// holding the layer above off them would only tear it.
#[inline]
fn hidden(inner: &ParticleMesh, j: usize, at_rest: u64, body: &[EllipsoidFrame]) -> bool {
    let q = inner.pos[j];
    let own = inner.parent[j] as usize;
    body.iter().enumerate().any(|(k, e)| {
        k != own
            && (k >= 64 || at_rest & (1 << k) == 0)
            && (q - e.center).length_squared() < e.max_radius * e.max_radius
            && (e.to_local(q) / e.radii).length_squared() < 1.0
    })
}

/// Per vertex, the ellipsoids (the first 64) its rest position is inside.
fn inside_at_rest(inner: &ParticleMesh, body: &[crate::geometry::Ellipsoid]) -> Vec<u64> {
    let frames: Vec<EllipsoidFrame> = body.iter().map(EllipsoidFrame::from).collect();
    inner
        .rest
        .iter()
        .map(|&q| {
            frames
                .iter()
                .take(64)
                .enumerate()
                .fold(0u64, |mask, (k, e)| {
                    if (e.to_local(q) / e.radii).length_squared() < 1.0 {
                        mask | (1 << k)
                    } else {
                        mask
                    }
                })
        })
        .collect()
}

/// Whether a particle at `r` from inner vertex `j` (normal `n`, height `d` above its
/// tangent plane) lies beyond the open edge `j` is on: its offset along the plane points
/// away from the vertex's neighbours, off the cloth.
#[inline]
fn past_edge(
    (adjacency, boundary, edge): (&Adjacency, &[bool], f32),
    inner: &ParticleMesh,
    j: usize,
    (r, n, d): (Vec3A, Vec3A, f32),
) -> bool {
    if !boundary[j] {
        return false;
    }
    let around = adjacency.of_vertex(j);
    let mut centre = Vec3A::ZERO;
    for &k in around {
        centre += inner.pos[k as usize];
    }
    let inward = (centre / around.len().max(1) as f32 - inner.pos[j]).normalize_or_zero();
    // The edge itself has thickness to keep out of: a particle just past it (a quarter of
    // an edge length) is still held off, so the edge cannot poke through the layer above.
    (r - n * d).dot(inward) < -EDGE_MARGIN * edge
}

/// Which vertices lie on an open edge (an edge of one triangle only).
fn open_edges(inner: &ParticleMesh) -> Vec<bool> {
    let mut skip = vec![false; inner.len()];
    let mut edges: Vec<[u32; 2]> = Vec::with_capacity(inner.triangles.len() * 3);
    for t in &inner.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.push([a.min(b), a.max(b)]);
        }
    }
    edges.sort_unstable();
    let mut k = 0;
    while k < edges.len() {
        let mut e = k + 1;
        while e < edges.len() && edges[e] == edges[k] {
            e += 1;
        }
        if e - k == 1 {
            for v in edges[k] {
                if let Some(s) = skip.get_mut(v as usize) {
                    *s = true;
                }
            }
        }
        k = e;
    }
    skip
}

/// Moves a binding to whichever neighbour of its vertex is nearer to `p`, repeatedly for
/// a few rings: a particle slides a centimetre or two along the body in a frame at most.
/// The binding stays on inner vertices whose rest position is within `range2` (squared
/// metres) of the particle's own rest position `home`: where the inner layer folds (the
/// back of a bent knee) its far side comes nearer than the side the particle lies on, and
/// a binding that crossed the fold would hold the particle against the wrong surface.
#[inline]
fn slide(
    (adj, skip): (&Adjacency, &[bool]),
    (pos, rest): (&[Vec3A], &[Vec3A]),
    (p, home, range2): (Vec3A, Vec3A, f32),
    mut j: u32,
) -> u32 {
    let mut best = pos[j as usize].distance_squared(p);
    for _ in 0..4 {
        let mut moved = false;
        for &k in adj.of_vertex(j as usize) {
            if skip[k as usize] {
                continue;
            }
            let d = pos[k as usize].distance_squared(p);
            // Nearer is rare once a binding has settled: the range is checked only then.
            if d < best && rest[k as usize].distance_squared(home) <= range2 {
                best = d;
                j = k;
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
    j
}

/// A uniform grid over points for nearest-point queries at build time, as sorted cell keys
/// (no hash map), so binding a large garment to a large body is not quadratic.
pub(crate) struct Grid {
    cell: f32,
    origin: Vec3A,
    /// (cell key, point index), sorted by key.
    entries: Vec<(u64, u32)>,
}

impl Grid {
    pub(crate) fn new(points: &[Vec3A], cell: f32) -> Self {
        let origin = points
            .iter()
            .fold(Vec3A::splat(f32::INFINITY), |a, &p| a.min(p));
        let mut g = Self {
            cell,
            origin,
            entries: Vec::with_capacity(points.len()),
        };
        for (k, &p) in points.iter().enumerate() {
            if let Some(c) = g.coords(p) {
                g.entries.push((key(c), k as u32));
            }
        }
        g.entries.sort_unstable();
        g
    }

    fn coords(&self, p: Vec3A) -> Option<[i64; 3]> {
        let c = ((p - self.origin) / self.cell).floor();
        if !c.is_finite() || c.abs().max_element() > 1e6 {
            return None;
        }
        Some([c.x as i64, c.y as i64, c.z as i64])
    }

    /// Nearest point within `reach` of `p`, if any.
    pub(crate) fn nearest(&self, points: &[Vec3A], p: Vec3A, reach: f32) -> Option<u32> {
        let c = self.coords(p)?;
        let mut best = (reach * reach, None);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let cc = [c[0] + dx, c[1] + dy, c[2] + dz];
                    if cc.iter().any(|&v| v < 0) {
                        continue;
                    }
                    let k = key(cc);
                    let from = self.entries.partition_point(|e| e.0 < k);
                    for &(ek, i) in &self.entries[from..] {
                        if ek != k {
                            break;
                        }
                        let d = points[i as usize].distance_squared(p);
                        if d <= best.0 {
                            best = (d, Some(i));
                        }
                    }
                }
            }
        }
        best.1
    }
}

/// Packs non-negative cell coordinates (each below 2²¹) into one sortable key.
fn key(c: [i64; 3]) -> u64 {
    let m = (1u64 << 21) - 1;
    ((c[0] as u64 & m) << 42) | ((c[1] as u64 & m) << 21) | (c[2] as u64 & m)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_binding_does_not_slide_across_a_fold_past_its_range() {
        // A strip of two rows, 2 cm apart, along x at rest; bent back on itself at x = 5 cm
        // (a knee pit) so that the far side's vertices at 8-10 cm lie right under a
        // particle at home near x = 0.
        let cols = 6;
        let rest: Vec<Vec3A> = (0..2 * cols)
            .map(|v| Vec3A::new((v % cols) as f32 * 0.02, 0.0, (v / cols) as f32 * 0.02))
            .collect();
        let mut tris = Vec::new();
        for c in 0..cols as u32 - 1 {
            let (a, b) = (c, c + cols as u32);
            tris.push([a, a + 1, b]);
            tris.push([a + 1, b + 1, b]);
        }
        let adj = Adjacency::of(rest.len(), &tris);
        let skip = vec![false; rest.len()];
        let folded: Vec<Vec3A> = rest
            .iter()
            .map(|&r| {
                if r.x <= 0.05 {
                    r
                } else {
                    Vec3A::new(0.1 - r.x, -0.004, r.z)
                }
            })
            .collect();
        // The particle, made at x = 1.5 cm and bound to the near side's vertex at 4 cm, has
        // sunk just under the near side at 3.5 cm, where the far side's vertex made at 6 cm
        // (4.3 cm from its home at rest) now lies nearer to it than its own.
        let home = Vec3A::new(0.015, 0.005, 0.0);
        let p = Vec3A::new(0.035, -0.0045, 0.0);
        let free = slide((&adj, &skip), (&folded, &rest), (p, home, f32::INFINITY), 2);
        assert_eq!(free, 3, "round the fold to the far side");
        let held = slide((&adj, &skip), (&folded, &rest), (p, home, 0.04 * 0.04), 2);
        assert_eq!(held, 2, "the nearest vertex on its own side");
        // A particle whose first binding was farther than the range keeps that much.
        let far = slide((&adj, &skip), (&folded, &rest), (p, home, 0.05 * 0.05), 2);
        assert_eq!(far, 3);
    }

    #[test]
    fn a_push_stops_where_it_would_enter_the_particles_own_part() {
        let e = EllipsoidFrame::from(&crate::geometry::Ellipsoid {
            center: Vec3A::new(1.0, 0.0, 0.0),
            rotation: glam::Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
            radii: Vec3A::new(0.3, 0.1, 0.2),
        });
        // The rotation turns local x (0.3) onto world y: from 0.5 above, 0.2 of room.
        let p = Vec3A::new(1.0, 0.5, 0.0);
        assert!((room_before(&e, 0.0, p, -Vec3A::Y) - 0.2).abs() < 1e-5);
        // A shell of -1 cm leaves a centimetre more.
        assert!((room_before(&e, -0.01, p, -Vec3A::Y) - 0.21).abs() < 1e-5);
        assert_eq!(room_before(&e, 0.0, p, Vec3A::Y), f32::INFINITY);
        // Missing it: 0.15 to the side, past its half-width of 0.1 along world x.
        let beside = Vec3A::new(1.15, 0.5, 0.0);
        assert_eq!(room_before(&e, 0.0, beside, -Vec3A::Y), f32::INFINITY);
        // Inside: deeper is refused, out is free.
        let inside = Vec3A::new(1.0, 0.1, 0.0);
        assert_eq!(room_before(&e, 0.0, inside, -Vec3A::Y), 0.0);
        assert_eq!(room_before(&e, 0.0, inside, Vec3A::Y), f32::INFINITY);
        // Obliquely, onto the world-z axis of 0.2: from (1, 0, 0.5) at 45°.
        let d = Vec3A::new(0.0, -1.0, -1.0).normalize();
        let t = room_before(&e, 0.0, Vec3A::new(1.0, 0.5, 0.5), d);
        let q = e.to_local(Vec3A::new(1.0, 0.5, 0.5) + d * t) / e.radii;
        assert!((q.length() - 1.0).abs() < 1e-4, "{t} {q}");
    }

    #[test]
    fn grid_finds_the_nearest_point_like_a_search_of_all() {
        let pts: Vec<Vec3A> = (0..500)
            .map(|k| {
                let t = k as f32 * 0.37;
                Vec3A::new(t.sin() * 0.3, (t * 0.7).cos() * 0.5, (t * 1.3).sin() * 0.2)
            })
            .collect();
        let grid = Grid::new(&pts, 0.1);
        for k in 0..200 {
            let t = k as f32 * 0.91;
            let q = Vec3A::new(t.cos() * 0.3, (t * 0.3).sin() * 0.5, (t * 2.1).cos() * 0.2);
            let brute = (0..pts.len())
                .filter(|&i| pts[i].distance(q) <= 0.1)
                .min_by(|&a, &b| pts[a].distance(q).total_cmp(&pts[b].distance(q)));
            let found = grid.nearest(&pts, q, 0.1).map(|i| i as usize);
            match (brute, found) {
                (Some(a), Some(b)) => {
                    assert!((pts[a].distance(q) - pts[b].distance(q)).abs() < 1e-6)
                }
                (a, b) => assert_eq!(a, b),
            }
        }
    }

    #[test]
    fn adjacency_lists_each_edge_both_ways() {
        let adj = Adjacency::of(4, &[[0, 1, 2], [2, 1, 3]]);
        let mut n1 = adj.of_vertex(1).to_vec();
        n1.sort_unstable();
        assert_eq!(n1, vec![0, 2, 3]);
        assert_eq!(adj.of_vertex(0).len(), 2);
        assert_eq!(adj.of_vertex(3).len(), 2);
    }
}

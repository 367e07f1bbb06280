//! The skin pressed under the garments over it, in each drawn frame.
//!
//! The layer backstops ([`super::layers`]) hold every garment *particle* in front of the
//! skin. Between its particles a garment is flat triangles, and where it lies taut over a
//! convex part (a blouse drawn over the shoulder by its strain limit) each triangle is a
//! chord that cuts under the curve the skin's finer mesh follows: skin vertices between the
//! blouse's particles came 2.1 mm through it in the walk, and showed. Soft tissue gives under
//! a taut cloth, so once a frame is simulated each skin vertex under a garment is pressed
//! [`GAP_M`] behind the garment's surface, as far as its part of the body leaves room.
//! Where the inner layer's triangles are the coarser (trousers across the hip crease under
//! the blouse), vertices alone do not keep them behind: the fringe press keeps the edges
//! that leave from under a hem behind the garment, and the triangle press the inner
//! triangle under each garment vertex and under points along its edges. Where a garment's
//! edge is tucked a little behind what is seen past it, the garment is lifted instead.
//!
//! The press is the frame as drawn and exported, not the simulation: it moves a copy of
//! the positions ([`super::World::shown`]), and the next step goes on from the positions
//! the simulation left. Fed back, it would ratchet the layers into the body, since a
//! garment lying taut on the pressed skin sinks with it and the skin under it is pressed
//! again from there.

use glam::Vec3A;

use super::layers::{Adjacency, Grid, SQUARELY2};
use super::mesh::ParticleMesh;
use crate::geometry::{closest_on_triangle, Ellipsoid};

/// How far (metres) behind a garment's surface the skin under it is pressed: enough that
/// the depth buffer keeps them apart at a close-up.
pub const GAP_M: f32 = 0.002;

/// Deepest press (metres), gap and crease included.
pub const MAX_PRESS_M: f32 = 0.012;

/// Farthest (metres) in front of a garment's triangle a vertex is pressed from. A chord of
/// the garment cuts a few millimetres under the skin's curve (2.7 mm in the walk); a vertex
/// farther in front is not under the garment but in front of it, as a thigh raised in a
/// squat in front of the triangle of the blouse's hem its binding last found (15 cm), and
/// pressing it would dent what is seen.
pub const FRONT_M: f32 = 0.008;

/// Farthest (metres) a skin vertex may be from a garment's surface at rest, behind it or
/// beside its edge, to be pressed by it: past that the garment hangs clear of the body
/// there (a skirt's hem).
pub const REACH_M: f32 = 0.08;

/// How far (metres) behind a garment's triangle, measured off its first vertex's tangent
/// plane, a skin vertex may lie and still be looked at more closely: far more than the
/// triangle's sag under that plane.
const NEAR_M: f32 = 0.03;

/// Most a crease of the garment beside a vertex's triangle adds to its press (metres),
/// beyond what its own triangle asks: the plane of the next triangle, extended under the
/// vertex, lies lower the farther the vertex is from the crease, and a skin vertex a few
/// centimetres from a fold would be pressed centimetres deep for a crease its triangles
/// hardly reach across (a skin triangle came 1.2 mm through a crease in the walk).
pub const CREASE_M: f32 = 0.004;

/// Cosine of the sharpest fold between two garment triangles whose crease a skin vertex
/// next to it is kept behind (about 32°): past that the next plane is no guide to the
/// surface over the vertex.
const CREASE_COS: f32 = 0.85;

/// States of an inner vertex in [`Press::covered`].
const BESIDE: u8 = 0;
const UNDER: u8 = 1;
const IN_FRONT: u8 = 2;

/// Shortfall of the gap (metres) the triangle press lets be: less is rounding.
const SLACK_M: f32 = 1e-5;

/// Least barycentric weight of a point still inside a triangle: less is rounding.
const EDGE_W: f32 = -1e-4;

/// Farthest (metres) in front of the inner mesh both ends of a garment edge may be for
/// points along it to press the inner triangles under them (see [`Press::press_triangles`]):
/// the most a straight edge between them comes nearer a curved inner surface than its
/// ends, a 4 cm edge over a 3 cm limb sagging 6.7 mm.
const SAG_M: f32 = 0.008;

/// Deepest (metres) a garment point may lie behind an inner triangle seen beside the
/// garment for the garment to be lifted in front of it (see [`Press::press_under`]).
const SHALLOW_M: f32 = 0.003;

/// Most triangles a binding walks over in a frame, each to the neighbour across the edge
/// the nearest point lies on: the garment slides a centimetre or two over the skin in a
/// frame at most.
const WALK: u32 = 4;

/// One mesh (the skin) pressed under one garment over it.
#[derive(Clone, Debug)]
pub struct Press {
    /// Index of the garment in the world.
    pub outer: u32,
    /// Index of the pressed mesh.
    pub inner: u32,
    /// The inner vertices bound (those under the garment at rest).
    vertex: Vec<u32>,
    /// The garment triangle nearest each bound vertex, updated as the garment slides. A
    /// triangle, not a vertex: a garment's triangles are larger than the skin's, and the
    /// nearest vertex's triangles often miss the one a skin vertex lies under.
    triangle: Vec<u32>,
    /// Longest edge (metres) at rest of each bound vertex: how far across a crease of the
    /// garment the skin's triangles around it reach.
    span: Vec<f32>,
    /// Per garment triangle, its neighbours across the edges opposite each of its corners
    /// (`u32::MAX` across an open edge or into a triangle never walked onto).
    across: Vec<[u32; 3]>,
    /// The garment vertices bound to the inner mesh (those over it at rest), for the press
    /// of the inner mesh's triangles (see [`Press::press_triangles`]).
    over_vertex: Vec<u32>,
    /// The inner triangle nearest each of `over_vertex`, updated as the layers slide.
    under: Vec<u32>,
    /// [`Press::across`] for the inner mesh's triangles.
    inner_across: Vec<[u32; 3]>,
    /// The garment's edges between two of `over_vertex`, as pairs of indices into it.
    over_edges: Vec<[u32; 2]>,
    /// Height (metres) of each of `over_vertex` over its inner triangle along its normal
    /// in the last press, infinite where its normal met none.
    over_height: Vec<f32>,
    /// Per inner vertex, where the last [`Press::press`] found it: [`UNDER`] the garment
    /// (only those are moved by the fringe and triangle presses, so what is seen beside or
    /// in front of the garment is never dented), [`IN_FRONT`] of it, or beside it (also
    /// when not bound, too far from the garment at rest).
    covered: Vec<u8>,
    /// Per bound vertex, where its neighbours along the inner mesh's edges start in
    /// `ring` (one more than there are bound vertices), for [`Press::press_fringe`].
    ring_start: Vec<u32>,
    /// The neighbours of the bound vertices, in order.
    ring: Vec<u32>,
}

impl Press {
    /// Binds the vertices of `inner` that lie behind `outer` at rest, or beside its edges,
    /// within [`REACH_M`].
    pub fn build(
        (outer_index, outer): (u32, &ParticleMesh),
        (inner_index, inner): (u32, &ParticleMesh),
        body: &[Ellipsoid],
    ) -> Self {
        let mut normals = vec![Vec3A::ZERO; outer.len()];
        crate::geometry::compute_normals(&outer.rest, &outer.triangles, &mut normals);
        crate::sim::mesh::weld_normals(&outer.seams, &mut normals);
        let lookup = Lookup::of(outer, body, |[a, b, c]| {
            (normals[a as usize] + normals[b as usize] + normals[c as usize]).normalize_or_zero()
        });
        let inner_adjacency = Adjacency::of(inner.len(), &inner.triangles);
        let (mut vertex, mut triangle, mut span) = (Vec::new(), Vec::new(), Vec::new());
        for (i, &p) in inner.rest.iter().enumerate() {
            if inner.is_buried[i] {
                continue;
            }
            let Some((t, _)) = lookup.nearest(outer, p) else {
                continue;
            };
            let (d, _, dist2) =
                on_triangle((&outer.rest, &normals), outer.triangles[t as usize], p);
            // Behind the garment, or beside its edge, where the garment may come to cover it
            // as it slides (trousers below the blouse's hem at rest were covered in the squat,
            // and showed through it unpressed); not in front of it, outside it.
            let in_front = d > 0.0 && d * d >= SQUARELY2 * dist2;
            if !in_front {
                vertex.push(i as u32);
                triangle.push(t);
                span.push(
                    inner_adjacency
                        .of_vertex(i)
                        .iter()
                        .map(|&k| p.distance(inner.rest[k as usize]))
                        .fold(0.0f32, f32::max),
                );
            }
        }
        let (over_vertex, under, inner_across) = bind_over(outer, inner, body);
        let over_edges = edges_between(&outer.triangles, &over_vertex, outer.len());
        let over_height = vec![f32::INFINITY; over_vertex.len()];
        let mut ring_start = Vec::with_capacity(vertex.len() + 1);
        let mut ring = Vec::new();
        for &i in &vertex {
            ring_start.push(ring.len() as u32);
            ring.extend_from_slice(inner_adjacency.of_vertex(i as usize));
        }
        ring_start.push(ring.len() as u32);
        Self {
            outer: outer_index,
            inner: inner_index,
            vertex,
            triangle,
            span,
            across: lookup.across,
            over_vertex,
            under,
            inner_across,
            over_edges,
            over_height,
            covered: vec![BESIDE; inner.len()],
            ring_start,
            ring,
        }
    }

    /// Number of bound inner vertices.
    pub fn len(&self) -> usize {
        self.vertex.len()
    }

    /// Whether no vertex is bound.
    pub fn is_empty(&self) -> bool {
        self.vertex.is_empty() && self.over_vertex.is_empty()
    }

    /// Presses every bound vertex of `inner` that is less than [`GAP_M`] behind the garment
    /// `outer` (or in front of it) back behind it, along the garment's normal, no deeper than
    /// [`MAX_PRESS_M`]. `shown` is the inner mesh's positions as drawn, pressed in place;
    /// `over` the garment's as drawn, `normals` their vertex normals and `faces` the unit
    /// normals of its triangles (see [`drawn_normals`]). A vertex more than [`FRONT_M`] in
    /// front of the garment is left as it is.
    pub fn press(
        &mut self,
        (shown, inner): (&mut [Vec3A], &ParticleMesh),
        (over, (normals, faces), outer): (&[Vec3A], (&[Vec3A], &[Vec3A]), &ParticleMesh),
    ) {
        let surface = (over, normals);
        self.covered.fill(BESIDE);
        for b in 0..self.vertex.len() {
            let i = self.vertex[b] as usize;
            // Hands and feet move with the skeleton alone, and nothing covers them.
            if inner.inv_mass[i] == 0.0 {
                continue;
            }
            let p = shown[i];
            let mut t = self.triangle[b] as usize;
            let a = outer.triangles[t][0] as usize;
            // Far behind the garment (a loose blouse off the belly): nothing to press, and
            // the binding catches up, several triangles a frame, when the garment comes near.
            if (p - over[a]).dot(normals[a]) < -NEAR_M {
                // Hidden, and deep enough that pressing it deeper shows nothing.
                self.covered[i] = UNDER;
                continue;
            }
            let near;
            (t, near) = self.walk(surface, outer, t, p);
            self.triangle[b] = t as u32;
            let (d, n, dist2) = near.0;
            // Off to the side of the nearest point, past the garment's edge: not covered;
            // well in front of it, not under it.
            if d * d < SQUARELY2 * dist2 {
                continue;
            }
            if d > FRONT_M {
                self.covered[i] = IN_FRONT;
                continue;
            }
            self.covered[i] = UNDER;
            // Far enough behind that no crease can ask for a press.
            if d < -(GAP_M + CREASE_M) {
                continue;
            }
            let own = d + GAP_M;
            let mut want = own;
            // Where the garment creases into a valley next to the triangle (a fold at the
            // back of the shoulder), a skin triangle reaching across the crease has its other
            // corners under the next triangle, and its middle can come through the crease
            // with every corner behind the cloth (1.2 mm in the walk). Corners kept behind
            // the planes of both triangles keep the skin between them behind both, and so
            // behind the cloth; on a ridge the next plane lies above and asks nothing.
            let tri = outer.triangles[t];
            for k in 0..3 {
                let u = self.across[t][k];
                if u == u32::MAX {
                    continue;
                }
                let (e0, e1) = (
                    over[tri[(k + 1) % 3] as usize],
                    over[tri[(k + 2) % 3] as usize],
                );
                if distance_to_segment(p, e0, e1) > self.span[b] {
                    continue;
                }
                let plane = faces[u as usize];
                let px = over[outer.triangles[u as usize][0] as usize];
                let c = plane.dot(n);
                if c < CREASE_COS {
                    continue;
                }
                want = want.max(((p - px).dot(plane) + GAP_M) / c);
            }
            want = want.min(own.max(0.0) + CREASE_M);
            if want <= 0.0 {
                continue;
            }
            shown[i] = p - n * want.min(MAX_PRESS_M);
        }
    }
}

impl Press {
    /// From garment triangle `t`, the nearest to `p` a few steps across edges away: that
    /// triangle and what [`on_triangle_weights`] says of it.
    #[inline]
    fn walk(
        &self,
        surface: (&[Vec3A], &[Vec3A]),
        outer: &ParticleMesh,
        t: usize,
        p: Vec3A,
    ) -> (usize, Nearest) {
        walk_across(&self.across, t, |u| {
            let near = on_triangle_weights(surface, outer.triangles[u], p);
            (near.0 .2, near.1, near)
        })
    }

    /// The fringe of the press, after [`Press::press`]: an inner edge from a covered vertex
    /// to one beside the garment (past its hem) can come through the garment on
    /// its way out, with each end on its own side (a trouser edge from the hip under the
    /// blouse to the thigh raised in front of its hem, 2.4 mm through the blouse a quarter
    /// of the way along, in the squat). Points a quarter, half and three quarters along
    /// such an edge that lie under the garment are pressed [`GAP_M`] behind it by moving
    /// the covered end, which is hidden, no deeper than [`MAX_PRESS_M`] in all.
    pub fn press_fringe(
        &mut self,
        (shown, inner): (&mut [Vec3A], &ParticleMesh),
        (over, normals, outer): (&[Vec3A], &[Vec3A], &ParticleMesh),
    ) {
        let surface = (over, normals);
        for b in 0..self.vertex.len() {
            let i = self.vertex[b] as usize;
            if self.covered[i] != UNDER {
                continue;
            }
            let (from, to) = (self.ring_start[b] as usize, self.ring_start[b + 1] as usize);
            // Most vertices under the garment have none of their neighbours beside it.
            if self.ring[from..to]
                .iter()
                .all(|&k| self.covered[k as usize] != BESIDE)
            {
                continue;
            }
            let tri = outer.triangles[self.triangle[b] as usize];
            let (q, _) = nearest_on(over, tri, shown[i]);
            let n_i = normals[tri[0] as usize];
            for r in from..to {
                let k = self.ring[r] as usize;
                // An edge that stays behind the garment's plane at its covered end goes out
                // under the hem, not through it.
                if self.covered[k] != BESIDE || (shown[k] - q).dot(n_i) < -GAP_M {
                    continue;
                }
                let mut t = self.triangle[b] as usize;
                for s in [0.25f32, 0.5, 0.75] {
                    let x = shown[i] + (shown[k] - shown[i]) * s;
                    let (d, n, dist2);
                    (t, ((d, n, dist2), _)) = self.walk(surface, outer, t, x);
                    // Out from under the garment, or well behind it already.
                    if d * d < SQUARELY2 * dist2 || d > FRONT_M || d <= SLACK_M - GAP_M {
                        continue;
                    }
                    let at = shown[i] - n * ((d + GAP_M) / (1.0 - s));
                    shown[i] = inner.pos[i] + (at - inner.pos[i]).clamp_length_max(MAX_PRESS_M);
                }
            }
        }
    }

    /// The second half of the press, for what [`Press::press`] cannot see: an inner triangle
    /// larger than the garment's folds, across a valley of the garment, with all three
    /// corners behind the cloth and its middle in front of it (the trousers' 11 cm triangle
    /// across the hip crease in the squat, its corners 21–25 mm behind the blouse, came
    /// through the blouse's fold into the crease). Each garment vertex less than [`GAP_M`] in
    /// front of the inner triangle nearest it (or behind it) presses that triangle back to
    /// the gap, its corners moving along the triangle's normal by the least that does it
    /// (each in proportion to its barycentric weight under the vertex), no more than
    /// [`MAX_PRESS_M`]. So do points a quarter, half and three quarters along each garment
    /// edge whose ends are both within [`SAG_M`] of the inner mesh: a straight edge over a
    /// curved inner surface comes nearest it between its ends, and an inner ridge crossing
    /// it there can come through with every vertex of both meshes on its own side (a skin
    /// edge across the shoulder, 0.56 mm through a blouse fold at its middle, corners
    /// 1.9–7.1 mm behind, in the squat). Run after [`Press::press`], on the same drawn
    /// positions.
    pub fn press_triangles(
        &mut self,
        (shown, inner): (&mut [Vec3A], &ParticleMesh),
        (over, normals): (&mut [Vec3A], &[Vec3A]),
    ) {
        for b in 0..self.over_vertex.len() {
            let j = self.over_vertex[b] as usize;
            let (t, h, lift) =
                self.press_under((shown, inner), (over[j], normals[j]), self.under[b]);
            self.under[b] = t;
            self.over_height[b] = h;
            over[j] += normals[j] * lift;
        }
        for e in 0..self.over_edges.len() {
            let [b0, b1] = self.over_edges[e].map(|b| b as usize);
            let near = |h: f32| (-NEAR_M..=SAG_M).contains(&h);
            if !near(self.over_height[b0]) || !near(self.over_height[b1]) {
                continue;
            }
            let (j0, j1) = (self.over_vertex[b0] as usize, self.over_vertex[b1] as usize);
            let shallow = self.over_height[b0].min(self.over_height[b1]) >= -SHALLOW_M;
            let mut t = self.under[b0];
            for s in [0.25f32, 0.5, 0.75] {
                let g = over[j0] + (over[j1] - over[j0]) * s;
                let m = (normals[j0] + (normals[j1] - normals[j0]) * s).normalize_or(normals[j0]);
                let lift;
                (t, _, lift) = self.press_under((shown, inner), (g, m), t);
                // The least move of the two ends that lifts the point by as much; not where
                // an end is deep behind the inner mesh, raised through the garment there.
                if !shallow {
                    continue;
                }
                let norm = (1.0 - s) * (1.0 - s) + s * s;
                over[j0] += m * (lift * (1.0 - s) / norm);
                over[j1] += m * (lift * s / norm);
            }
        }
    }

    /// Presses the inner triangle that the garment's normal `m` at its point `g` meets back
    /// to [`GAP_M`] behind `g` (see [`Press::press_triangles`]), looking from inner triangle
    /// `t`. Returns the triangle that normal meets (the nearest to `g` where it meets none
    /// there), the height of `g` over it along `m` (infinite where it meets none), and how
    /// far (metres) to lift the garment at `g` along `m` where the triangle is what is seen
    /// beside the garment and is not pressed.
    fn press_under(
        &self,
        (shown, inner): (&mut [Vec3A], &ParticleMesh),
        (g, m): (Vec3A, Vec3A),
        t: u32,
    ) -> (u32, f32, f32) {
        // The gap is measured, and made, along the garment's normal, as the vertex press
        // measures it: the two then agree where both see a vertex (the tip of a skin vertex
        // pressed 2 mm behind the cloth is 2 mm behind, not the 1.9 mm across the slope of
        // its triangles).
        let mut t = t as usize;
        // The triangle the garment's normal met last frame, most often; otherwise the
        // nearest, walking across edges, then the one of it and its neighbours that normal
        // meets.
        let mut hit = ray_hit(shown, inner.triangles[t], (g, m));
        if hit.is_none() {
            (t, _) = walk_across(&self.inner_across, t, |u| {
                let (q, w) = nearest_on(shown, inner.triangles[u], g);
                (g.distance_squared(q), w, ())
            });
            let around = self.inner_across[t];
            if let Some((u, h)) = std::iter::once(t as u32)
                .chain(around)
                .filter(|&u| u != u32::MAX)
                .find_map(|u| Some((u, ray_hit(shown, inner.triangles[u as usize], (g, m))?)))
            {
                t = u as usize;
                hit = Some(h);
            }
        }
        let Some((tri, h, w)) = hit else {
            return (t as u32, f32::INFINITY, 0.0);
        };
        // Deep behind: the point is not over this triangle but past some other part of the
        // inner mesh (the far side of a thin limb).
        if !(-NEAR_M..=GAP_M - SLACK_M).contains(&h) {
            return (t as u32, h, 0.0);
        }
        let movable = tri.map(|v| self.covered[v as usize] == UNDER);
        // Mostly over corners out from under the garment (a skin vertex raised in front of
        // it, or past its edge), the triangle is in front of the garment there, or beside
        // it: what is seen, not what the garment hides.
        let share: f32 = (0..3).filter(|&k| movable[k]).map(|k| w[k]).sum();
        if share < 0.5 {
            // The garment's edge tucked a little behind what is seen past it (a blouse's hem
            // 2 mm behind the trousers beside it, a blue notch cut into the hem in the
            // squat) is lifted in front of it instead; farther behind, the inner mesh is
            // raised through the garment there (a thigh in front of the hem) and is in front.
            let lift = if h >= -SHALLOW_M { GAP_M - h } else { 0.0 };
            return (t as u32, h, lift);
        }
        let norm: f32 = (0..3).filter(|&k| movable[k]).map(|k| w[k] * w[k]).sum();
        let want = (GAP_M - h).min(MAX_PRESS_M);
        for k in (0..3).filter(|&k| movable[k]) {
            let v = tri[k] as usize;
            // However many garment points press a corner, it goes no deeper in all.
            let at = shown[v] - m * (want * w[k] / norm);
            shown[v] = inner.pos[v] + (at - inner.pos[v]).clamp_length_max(MAX_PRESS_M);
        }
        (t as u32, h, 0.0)
    }
}

/// What a binding at rest looks a mesh up by: which of its triangles face out of the body,
/// their neighbours across edges, each vertex's triangles and neighbours, and a grid over
/// its vertices at rest (buried ones at infinity, so never nearest).
struct Lookup {
    facing_out: Vec<bool>,
    across: Vec<[u32; 3]>,
    fans: Adjacency,
    adjacency: Adjacency,
    surface: Vec<Vec3A>,
    grid: Grid,
}

impl Lookup {
    /// The triangle of `mesh` (the mesh this lookup is of) nearest `p` at rest among those
    /// around its nearest vertex and that vertex's ring, facing out of the body, and the
    /// squared distance to it; `None` farther than [`REACH_M`].
    fn nearest(&self, mesh: &ParticleMesh, p: Vec3A) -> Option<(u32, f32)> {
        let j = self.grid.nearest(&self.surface, p, REACH_M)?;
        let mut best = (u32::MAX, f32::INFINITY);
        let ring = std::iter::once(j).chain(self.adjacency.of_vertex(j as usize).iter().copied());
        for v in ring {
            for &t in self.fans.of_vertex(v as usize) {
                if !self.facing_out[t as usize] {
                    continue;
                }
                let (q, _) = nearest_on(&mesh.rest, mesh.triangles[t as usize], p);
                let d2 = p.distance_squared(q);
                if d2 < best.1 {
                    best = (t, d2);
                }
            }
        }
        (best.0 != u32::MAX && best.1 <= REACH_M * REACH_M).then_some(best)
    }

    /// The lookup of `mesh` at rest, over `body`, with `normal` the outward unit normal it
    /// gives a triangle. Triangles whose normal faces into the body (the inside of a garment
    /// folded or wound the other way, where two of its tubes meet) say nothing about what
    /// they cover; a binding neither starts nor walks on them.
    fn of(mesh: &ParticleMesh, body: &[Ellipsoid], normal: impl Fn([u32; 3]) -> Vec3A) -> Self {
        let facing_out: Vec<bool> = mesh
            .triangles
            .iter()
            .map(|&t| {
                let [a, b, c] = t.map(|v| v as usize);
                let centre = (mesh.rest[a] + mesh.rest[b] + mesh.rest[c]) / 3.0;
                body.get(mesh.parent[a] as usize)
                    .is_none_or(|e| normal(t).dot(e.normal(centre)) >= 0.2)
            })
            .collect();
        let across = neighbours_across(&mesh.triangles, &facing_out);
        let surface: Vec<Vec3A> = mesh
            .rest
            .iter()
            .zip(&mesh.is_buried)
            .map(|(&p, &buried)| {
                if buried {
                    Vec3A::splat(f32::INFINITY)
                } else {
                    p
                }
            })
            .collect();
        let grid = Grid::new(&surface, REACH_M);
        Self {
            facing_out,
            across,
            fans: Adjacency::fans(mesh.len(), &mesh.triangles),
            adjacency: Adjacency::of(mesh.len(), &mesh.triangles),
            surface,
            grid,
        }
    }
}

/// Binds each garment vertex of `outer` to the triangle of `inner` nearest it at rest,
/// within [`REACH_M`]: (the vertices, their triangles, the inner triangles' neighbours).
/// Triangles facing into the body are left out, as for the garment's own.
fn bind_over(
    outer: &ParticleMesh,
    inner: &ParticleMesh,
    body: &[Ellipsoid],
) -> (Vec<u32>, Vec<u32>, Vec<[u32; 3]>) {
    let lookup = Lookup::of(inner, body, |t| face_normal(&inner.rest, t));
    let (mut vertex, mut under) = (Vec::new(), Vec::new());
    for (i, &p) in outer.rest.iter().enumerate() {
        if outer.is_buried[i] {
            continue;
        }
        if let Some((t, _)) = lookup.nearest(inner, p) {
            vertex.push(i as u32);
            under.push(t);
        }
    }
    (vertex, under, lookup.across)
}

/// The edges of `triangles` whose ends are both in `bound` (vertex indices, distinct), each
/// once, as pairs of positions in `bound`; `n` is the number of vertices.
fn edges_between(triangles: &[[u32; 3]], bound: &[u32], n: usize) -> Vec<[u32; 2]> {
    let mut slot = vec![u32::MAX; n];
    for (b, &v) in bound.iter().enumerate() {
        slot[v as usize] = b as u32;
    }
    let mut edges: Vec<[u32; 2]> = triangles
        .iter()
        .flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]])
        .map(|[a, b]| [slot[a as usize], slot[b as usize]])
        .filter(|e| e[0] != u32::MAX && e[1] != u32::MAX)
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    edges.sort_unstable();
    edges.dedup();
    edges
}

/// Where the garment's normal `m` at its point `g` meets triangle `tri` over `pos`: the
/// triangle, the distance along `m` (negative behind) and the barycentric weights there;
/// `None` when it passes outside the triangle, or the triangle is turned more than 60° from
/// the garment (the layers are not one over the other there: a fold of the garment turned
/// across the body).
#[inline]
fn ray_hit(
    pos: &[Vec3A],
    tri: [u32; 3],
    (g, m): (Vec3A, Vec3A),
) -> Option<([u32; 3], f32, [f32; 3])> {
    let [pa, pb, pc] = tri.map(|v| pos[v as usize]);
    let n = (pb - pa).cross(pc - pa).normalize_or_zero();
    let facing = m.dot(n);
    if facing < 0.5 {
        return None;
    }
    let h = (g - pa).dot(n) / facing;
    let w = barycentric(g - m * h, (pa, pb, pc));
    w.iter()
        .all(|&x| x >= EDGE_W)
        .then(|| (tri, h, w.map(|x| x.max(0.0))))
}

/// Barycentric weights of `p`, on the plane of the triangle `a b c`, negative outside it
/// (all 0 where the triangle is degenerate).
#[inline]
fn barycentric(p: Vec3A, (a, b, c): (Vec3A, Vec3A, Vec3A)) -> [f32; 3] {
    let (e0, e1, e2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (e2.dot(e0), e2.dot(e1));
    let det = d00 * d11 - d01 * d01;
    if det <= 1e-18 {
        return [0.0; 3];
    }
    let v = (d11 * d20 - d01 * d21) / det;
    let w = (d00 * d21 - d01 * d20) / det;
    [1.0 - v - w, v, w]
}

/// Unit normal of triangle `tri` over `pos` (zero where it is degenerate).
#[inline]
fn face_normal(pos: &[Vec3A], tri: [u32; 3]) -> Vec3A {
    let [a, b, c] = tri.map(|v| v as usize);
    (pos[b] - pos[a]).cross(pos[c] - pos[a]).normalize_or_zero()
}

/// The normals of a garment's drawn positions `pos` for [`Press::press`]: area-weighted
/// vertex normals, welded across its seams, and the unit normal of each triangle.
pub fn drawn_normals(
    (pos, triangles, seams): (&[Vec3A], &[[u32; 3]], &[[u32; 2]]),
    normals: &mut [Vec3A],
    faces: &mut [Vec3A],
) {
    normals.fill(Vec3A::ZERO);
    for (t, f) in triangles.iter().zip(faces.iter_mut()) {
        let [a, b, c] = t.map(|v| v as usize);
        let n = (pos[b] - pos[a]).cross(pos[c] - pos[a]);
        normals[a] += n;
        normals[b] += n;
        normals[c] += n;
        *f = n.normalize_or_zero();
    }
    for n in normals.iter_mut() {
        *n = n.normalize_or(Vec3A::Y);
    }
    crate::sim::mesh::weld_normals(seams, normals);
}

/// Distance (metres) from `p` to the segment `a b`.
#[inline]
fn distance_to_segment(p: Vec3A, a: Vec3A, b: Vec3A) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

/// For each triangle, the triangle across the edge opposite each corner, where exactly one
/// other triangle shares that edge and both are `usable`.
fn neighbours_across(triangles: &[[u32; 3]], usable: &[bool]) -> Vec<[u32; 3]> {
    // (edge's low vertex, high vertex, triangle, corner opposite), sorted by edge.
    let mut edges: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(triangles.len() * 3);
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
            edges.push((a.min(b), a.max(b), t as u32, k as u8));
        }
    }
    edges.sort_unstable();
    let mut across = vec![[u32::MAX; 3]; triangles.len()];
    let mut k = 0;
    while k < edges.len() {
        let mut e = k + 1;
        while e < edges.len() && edges[e].0 == edges[k].0 && edges[e].1 == edges[k].1 {
            e += 1;
        }
        if e - k == 2 {
            let (x, y) = (edges[k], edges[k + 1]);
            if usable[x.2 as usize] && usable[y.2 as usize] {
                across[x.2 as usize][x.3 as usize] = y.2;
                across[y.2 as usize][y.3 as usize] = x.2;
            }
        }
        k = e;
    }
    across
}

/// The point of triangle `tri` over `pos` nearest `p`, with its barycentric weights.
#[inline]
pub(crate) fn nearest_on(pos: &[Vec3A], tri: [u32; 3], p: Vec3A) -> (Vec3A, [f32; 3]) {
    let [a, b, c] = tri.map(|v| v as usize);
    let w = closest_on_triangle(p, pos[a], pos[b], pos[c]);
    (pos[a] * w[0] + pos[b] * w[1] + pos[c] * w[2], w)
}

/// The vertex normals of triangle `tri` blended at barycentric weights `w`, normalised (or
/// `fallback` where they cancel).
#[inline]
pub(crate) fn blended(normals: &[Vec3A], tri: [u32; 3], w: [f32; 3], fallback: Vec3A) -> Vec3A {
    let [a, b, c] = tri.map(|v| v as usize);
    (normals[a] * w[0] + normals[b] * w[1] + normals[c] * w[2]).normalize_or(fallback)
}

/// From triangle `t`, at most [`WALK`] steps across edges to a triangle nearer the point
/// being looked up, stepping across an edge the nearest point lies on (a weight of 0 on the
/// corner opposite it) when the triangle there is nearer. `look(u)` is triangle `u`'s
/// squared distance, the barycentric weights of its nearest point and what the caller keeps
/// of it; `across` is [`Press::across`] or its like. The distance only falls, so the walk
/// cannot go back and forth. Returns the triangle it stops on and what `look` said of it.
#[inline]
fn walk_across<T>(
    across: &[[u32; 3]],
    mut t: usize,
    look: impl Fn(usize) -> (f32, [f32; 3], T),
) -> (usize, T) {
    let mut near = look(t);
    for _ in 0..WALK {
        let next = (0..3).find_map(|k| {
            let u = across[t][k];
            if near.1[k] > 0.0 || u == u32::MAX {
                return None;
            }
            let there = look(u as usize);
            (there.0 < near.0).then_some((u as usize, there))
        });
        let Some((u, there)) = next else {
            break;
        };
        (t, near) = (u, there);
    }
    (t, near.2)
}

/// What [`on_triangle_weights`] finds: (signed distance, normal, squared distance) and the
/// barycentric weights of the nearest point.
type Nearest = ((f32, Vec3A, f32), [f32; 3]);

/// [`on_triangle`] with the barycentric weights of the nearest point.
#[inline]
fn on_triangle_weights((pos, normals): (&[Vec3A], &[Vec3A]), tri: [u32; 3], p: Vec3A) -> Nearest {
    let (q, w) = nearest_on(pos, tri, p);
    let n = blended(normals, tri, w, normals[tri[0] as usize]);
    (((p - q).dot(n), n, p.distance_squared(q)), w)
}

/// Signed distance (metres, negative behind) of `p` from triangle `tri`, the normal at the
/// nearest point (the vertex normals blended there) and the squared distance to it.
#[inline]
fn on_triangle(surface: (&[Vec3A], &[Vec3A]), tri: [u32; 3], p: Vec3A) -> (f32, Vec3A, f32) {
    on_triangle_weights(surface, tri, p).0
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::geometry::TriMesh;
    use crate::rig::{Body, BoneEllipsoid, Skeleton};
    use crate::sim::{Behaviour, BindOptions, MeshParams};
    use glam::{Quat, Vec3};

    /// A flat grid of `nx` × `nz` vertices `step` apart in the plane at height `y`, from
    /// (`x0`, `z0`), its triangles facing up.
    fn sheet(nx: u32, nz: u32, step: f32, origin: (f32, f32, f32)) -> TriMesh {
        grid(nx, nz, (step, step), origin)
    }

    /// `nx` × `nz` vertices `sx` apart along x and `sz` along z, from `(x0, y, z0)`.
    fn grid(nx: u32, nz: u32, (sx, sz): (f32, f32), (x0, z0, y): (f32, f32, f32)) -> TriMesh {
        let positions = (0..nx * nz)
            .map(|v| Vec3::new(x0 + (v % nx) as f32 * sx, y, z0 + (v / nx) as f32 * sz))
            .collect();
        let mut triangles = Vec::new();
        for r in 0..nz - 1 {
            for c in 0..nx - 1 {
                let a = r * nx + c;
                triangles.push([a, a + nx, a + 1]);
                triangles.push([a + 1, a + nx, a + nx + 1]);
            }
        }
        TriMesh {
            positions,
            uvs: Vec::new(),
            corner_uvs: Vec::new(),
            groups: vec![("all".into(), (0..triangles.len() as u32).collect())],
            triangles,
        }
    }

    /// One joint and one ball far below the sheets, so nothing is inside the body.
    fn body() -> Body {
        Body {
            skeleton: Skeleton::new(
                vec!["root".into()],
                vec![u32::MAX],
                vec![Vec3::ZERO],
                vec![Quat::IDENTITY],
            ),
            ellipsoids: vec![BoneEllipsoid {
                name: "ball".into(),
                joint: 0,
                rest: Ellipsoid {
                    center: Vec3A::new(0.0, -1.0, 0.0),
                    rotation: Quat::IDENTITY,
                    radii: Vec3A::splat(0.1),
                },
            }],
        }
    }

    fn mesh(name: &str, tri: &TriMesh, body: &Body) -> ParticleMesh {
        let behaviour = vec![Behaviour::Free; tri.positions.len()];
        ParticleMesh::build(
            name,
            tri,
            behaviour,
            MeshParams::default(),
            body,
            &BindOptions::default(),
        )
    }

    /// Skin: 5 × 5 vertices 1 cm apart, centred on the origin; garment: 2 × 2 cells of 3 cm
    /// over it, 5 mm up.
    fn pair() -> (ParticleMesh, ParticleMesh, Press) {
        let b = body();
        let skin = mesh("skin", &sheet(5, 5, 0.01, (-0.02, -0.02, 0.0)), &b);
        let cloth = mesh("cloth", &sheet(3, 3, 0.03, (-0.03, -0.03, 0.005)), &b);
        let mut cloth = cloth;
        crate::geometry::compute_normals(&cloth.pos, &cloth.triangles, &mut cloth.normals);
        let press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        (skin, cloth, press)
    }

    /// `drawn_normals` of the garment's positions: its vertex and triangle normals.
    fn normals_of(cloth: &ParticleMesh) -> (Vec<Vec3A>, Vec<Vec3A>) {
        let mut normals = vec![Vec3A::ZERO; cloth.len()];
        let mut faces = vec![Vec3A::ZERO; cloth.triangles.len()];
        drawn_normals(
            (&cloth.pos, &cloth.triangles, &cloth.seams),
            &mut normals,
            &mut faces,
        );
        (normals, faces)
    }

    /// The skin's positions as `press` draws them under `cloth`.
    fn drawn(press: &mut Press, skin: &ParticleMesh, cloth: &ParticleMesh) -> Vec<Vec3A> {
        let mut shown = skin.pos.clone();
        let (normals, faces) = normals_of(cloth);
        press.press((&mut shown, skin), (&cloth.pos, (&normals, &faces), cloth));
        press.press_fringe((&mut shown, skin), (&cloth.pos, &normals, cloth));
        press.press_triangles((&mut shown, skin), (&mut cloth.pos.clone(), &normals));
        shown
    }

    #[test]
    fn skin_through_a_garment_is_drawn_pressed_behind_it() {
        let (mut skin, cloth, mut press) = pair();
        assert_eq!(press.len(), 25, "every skin vertex lies under the garment");
        // The centre vertex bulges 2 mm through the garment.
        skin.pos[12] = Vec3A::new(0.0, 0.007, 0.0);
        let shown = drawn(&mut press, &skin, &cloth);
        let behind = Vec3A::new(0.0, 0.005 - GAP_M, 0.0);
        assert!((shown[12] - behind).length() < 1e-6, "{}", shown[12]);
        // The rest lie 5 mm behind and stay.
        for v in (0..25).filter(|&v| v != 12) {
            assert_eq!(shown[v], skin.pos[v]);
        }
        // 7 mm through: pressed 9 mm.
        skin.pos[12] = Vec3A::new(0.0, 0.012, 0.0);
        let shown = drawn(&mut press, &skin, &cloth);
        assert!((shown[12] - behind).length() < 1e-6, "{}", shown[12]);
        // 2 cm in front: in front of the garment, not under it, and left alone.
        skin.pos[12] = Vec3A::new(0.0, 0.025, 0.0);
        assert_eq!(drawn(&mut press, &skin, &cloth), skin.pos);
    }

    #[test]
    fn skin_past_the_garments_edge_is_not_pressed() {
        let (mut skin, cloth, mut press) = pair();
        // A bound vertex carried 1.5 cm past the garment's edge at x = 3 cm, level with it:
        // beside the garment, not under it. The skin rising to it passes 1.6 mm under the
        // garment's edge, mostly over that vertex: what is seen beside the garment.
        skin.pos[14] = Vec3A::new(0.045, 0.006, 0.0);
        assert_eq!(drawn(&mut press, &skin, &cloth), skin.pos);
    }

    #[test]
    fn skin_beside_the_garment_is_pressed_once_the_garment_slides_over_it() {
        let b = body();
        // Skin 1.5 cm past the garment's edge at x = 3 cm, 5 mm under its level.
        let skin = mesh("skin", &sheet(2, 2, 0.01, (0.04, -0.005, 0.0)), &b);
        let mut cloth = mesh("cloth", &sheet(3, 3, 0.03, (-0.03, -0.03, 0.005)), &b);
        let mut press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        assert_eq!(press.len(), 4, "bound beside the edge");
        let mut skin = skin;
        skin.pos[0].y = 0.006;
        assert_eq!(
            drawn(&mut press, &skin, &cloth),
            skin.pos,
            "beside it: not covered"
        );
        // The garment slides 3 cm over the skin, which comes 1 mm through it.
        for p in &mut cloth.pos {
            p.x += 0.03;
        }
        let shown = drawn(&mut press, &skin, &cloth);
        assert!((shown[0].y - (0.005 - GAP_M)).abs() < 1e-6, "{}", shown[0]);
    }

    #[test]
    fn a_binding_walks_to_the_triangle_the_skin_has_slid_under() {
        let b = body();
        let skin = mesh("skin", &sheet(2, 2, 0.01, (-0.11, -0.005, 0.0)), &b);
        // A strip of six 3 cm cells along x, 5 mm up; the skin starts under its first cell.
        let mut cloth = mesh("cloth", &sheet(7, 2, 0.03, (-0.12, -0.015, 0.005)), &b);
        crate::geometry::compute_normals(&cloth.pos, &cloth.triangles, &mut cloth.normals);
        let mut press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        assert_eq!(press.len(), 4);
        let mut skin = skin;
        // The garment rises to the right by 1 mm a cell; the skin vertex slides 4.5 cm
        // (a cell and a half, three triangles) and comes 1 mm through it there.
        for (j, p) in cloth.pos.iter_mut().enumerate() {
            p.y = 0.005 + (j % 7) as f32 * 0.001;
        }
        crate::geometry::compute_normals(&cloth.pos, &cloth.triangles, &mut cloth.normals);
        let x = -0.11 + 0.045;
        let height = 0.005 + (x + 0.12) / 0.03 * 0.001;
        skin.pos[0] = Vec3A::new(x, height + 0.001, 0.0);
        let shown = drawn(&mut press, &skin, &cloth);
        // To the foot of the perpendicular on that triangle's plane, and the gap behind it.
        let normal = Vec3A::new(-0.001, 0.03, 0.0).normalize();
        let through = Vec3A::new(x, height + 0.001, 0.0);
        let foot = through - normal * (through - Vec3A::new(x, height, 0.0)).dot(normal);
        let expected = foot - normal * GAP_M;
        assert!(
            (shown[0] - expected).length() < 2e-5,
            "{} vs {expected}",
            shown[0]
        );
    }

    #[test]
    fn skin_across_a_crease_of_the_garment_stays_behind_it() {
        let b = body();
        // Skin: two triangles 2 cm across, each reaching over the line x = 0.
        let mut skin = mesh("skin", &sheet(2, 2, 0.02, (-0.01, -0.01, -0.01)), &b);
        // Garment: two 3 cm cells along x with the line x = 0 between them, creased into a
        // valley 8 mm deep there (each side at 15°).
        let mut cloth = mesh("cloth", &sheet(3, 2, 0.03, (-0.03, -0.015, 0.0)), &b);
        let mut press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        assert_eq!(press.len(), 4);
        let valley = |x: f32| -0.008 * (1.0 - x.abs() / 0.03);
        for p in &mut cloth.pos {
            p.y = valley(p.x);
        }
        crate::geometry::compute_normals(&cloth.pos, &cloth.triangles, &mut cloth.normals);
        // Every skin corner 1 mm through the cloth above it.
        for p in &mut skin.pos {
            p.y = valley(p.x) + 0.001;
        }
        let shown = drawn(&mut press, &skin, &cloth);
        // Each corner alone pressed the gap behind its own side would leave the middle of
        // the edges over the crease at -7.4 mm, 0.6 mm through the bottom of the valley.
        for [a, c] in [[0, 1], [2, 3], [1, 2]] {
            let mid = (shown[a] + shown[c]) * 0.5;
            assert!(
                mid.y < valley(mid.x) - 0.001,
                "edge {a}-{c}: {mid} over {}",
                valley(mid.x)
            );
        }
    }

    #[test]
    fn a_large_skin_triangle_across_a_valley_of_the_garment_is_pressed_behind_it() {
        let b = body();
        // Skin: two triangles 10 cm across, at y = 0.
        let skin = mesh("skin", &sheet(2, 2, 0.1, (-0.05, -0.05, 0.0)), &b);
        // Garment: 1 cm cells 5 mm over it, creased into a valley along x = 2 cm whose floor
        // is 3 mm behind the skin; every skin corner is 5 mm behind the cloth.
        let mut cloth = mesh("cloth", &sheet(11, 11, 0.01, (-0.05, -0.05, 0.005)), &b);
        let mut press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        assert_eq!(press.over_vertex.len(), 121);
        for p in &mut cloth.pos {
            p.y = 0.005 - 0.008 * (1.0 - (p.x - 0.02).abs() / 0.02).max(0.0);
        }
        // What the skin's drawn surface leaves in front of each garment vertex over it.
        let clearance = |shown: &[Vec3A]| {
            cloth
                .pos
                .iter()
                .map(|&g| {
                    let t = if g.x + g.z <= 0.0 {
                        [0, 2, 1]
                    } else {
                        [1, 2, 3]
                    };
                    let (q, _) = nearest_on(shown, t, g);
                    (g - q).dot(face_normal(shown, t))
                })
                .fold(f32::INFINITY, f32::min)
        };
        assert!((clearance(&skin.pos) + 0.003).abs() < 1e-6);
        // The vertex press alone leaves every corner where it is: each is 5 mm behind.
        let mut shown = skin.pos.clone();
        let (normals, faces) = normals_of(&cloth);
        press.press(
            (&mut shown, &skin),
            (&cloth.pos, (&normals, &faces), &cloth),
        );
        assert_eq!(shown, skin.pos);
        // With the triangles pressed, the valley's floor is the gap in front of the skin.
        press.press_triangles((&mut shown, &skin), (&mut cloth.pos.clone(), &normals));
        let c = clearance(&shown);
        assert!((GAP_M - 2e-4..=GAP_M + 1e-6).contains(&c), "{c}");
        // Each corner went back, along the cloth's normals over it (which lean by up to
        // 22° on the valley's sides), and no deeper than the press's limit.
        for (p, q) in shown.iter().zip(&skin.pos) {
            let by = *q - *p;
            assert!(by.length() <= MAX_PRESS_M + 1e-6, "{p} from {q}");
            assert!(by.y >= 0.92 * by.length(), "{p} from {q}");
        }
        // Lifted 2 cm clear of the skin, the garment presses nothing.
        for p in &mut cloth.pos {
            p.y += 0.02;
        }
        let mut shown = skin.pos.clone();
        press.press_triangles((&mut shown, &skin), (&mut cloth.pos.clone(), &normals));
        assert_eq!(shown, skin.pos);
    }

    #[test]
    fn a_ridge_of_the_skin_across_a_garment_edge_is_pressed_behind_its_middle() {
        let b = body();
        // Skin: 2 × 5 vertices at x = ±1 cm and z = -4 to 4 cm, its middle row raised 6 mm
        // into a ridge along x.
        let mut skin = mesh("skin", &grid(2, 5, (0.02, 0.02), (-0.01, -0.04, 0.0)), &b);
        for p in &mut skin.pos {
            if p.z.abs() < 1e-6 {
                p.y = 0.006;
            }
        }
        // Garment: x = -4, 0 and 4 cm by z = ±3 cm, creased into a valley along x = 0 whose
        // walls rise 8 mm a centimetre (too steep a fold for the vertex press's crease). Its
        // edge along the valley floor, 5 mm over the skin at both ends, runs 1 mm behind the
        // ridge at its middle; every skin vertex is 7 mm or more behind the cloth.
        let mut cloth = mesh(
            "cloth",
            &grid(3, 2, (0.04, 0.06), (-0.04, -0.03, 0.005)),
            &b,
        );
        let mut press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        assert_eq!(press.over_vertex.len(), 6);
        for p in &mut cloth.pos {
            p.y = 0.005 + 0.8 * p.x.abs();
        }
        let ridge = |shown: &[Vec3A]| (shown[4].y + shown[5].y) * 0.5;
        assert_eq!(ridge(&skin.pos), 0.006);
        let mut shown = skin.pos.clone();
        let (normals, faces) = normals_of(&cloth);
        press.press(
            (&mut shown, &skin),
            (&cloth.pos, (&normals, &faces), &cloth),
        );
        assert_eq!(shown, skin.pos);
        assert!(press.covered.iter().skip(2).take(6).all(|&c| c == UNDER));
        // The edge's middle presses the ridge back to the gap behind the valley's floor, by
        // moving the two ridge vertices straight back 3 mm; the rest stays.
        press.press_triangles((&mut shown, &skin), (&mut cloth.pos.clone(), &normals));
        let r = ridge(&shown);
        assert!((r - (0.005 - GAP_M)).abs() < 1e-5, "{r}");
        for (v, (p, q)) in shown.iter().zip(&skin.pos).enumerate() {
            let by = if v == 4 || v == 5 { 0.003 } else { 0.0 };
            assert!(p.distance(*q - Vec3A::Y * by) < 1e-5, "v{v} {p} from {q}");
        }
        // With the garment's ends more than 8 mm over the skin, the edge is not looked at.
        for p in &mut cloth.pos {
            p.y += 0.0035;
        }
        let mut shown = skin.pos.clone();
        press.press_triangles((&mut shown, &skin), (&mut cloth.pos.clone(), &normals));
        assert_eq!(shown, skin.pos);
    }

    #[test]
    fn a_garments_edge_tucked_behind_the_skin_past_it_is_lifted_in_front() {
        let (mut skin, cloth, mut press) = pair();
        // The skin rising past the garment's edge at x = 3 cm to a vertex 1.5 cm beyond it
        // passes 1 mm in front of the edge, and every vertex of the skin is beside the
        // garment (as trousers seen past a blouse's curved hem): the garment's edge is tucked
        // behind what is seen past it. The edge is lifted to the gap in front of the skin,
        // which stays.
        skin.pos[14] = Vec3A::new(0.045, 0.0105, 0.0);
        let skin_at_edge = skin.pos[13].y + (skin.pos[14].y - skin.pos[13].y) * 2.0 / 3.5;
        assert!((skin_at_edge - 0.006).abs() < 1e-6);
        let (normals, _) = normals_of(&cloth);
        let mut draw = |skin: &ParticleMesh| {
            let (mut shown, mut over) = (skin.pos.clone(), cloth.pos.clone());
            press.covered.fill(BESIDE);
            press.press_triangles((&mut shown, skin), (&mut over, &normals));
            assert_eq!(shown, skin.pos);
            over
        };
        let over = draw(&skin);
        // Vertex 5 is the garment's edge over the skin, at (3 cm, 0).
        assert!(
            (over[5].y - (skin_at_edge + GAP_M)).abs() < 1e-5,
            "{}",
            over[5]
        );
        for (j, (p, q)) in over.iter().zip(&cloth.pos).enumerate() {
            assert!(j == 5 || p == q, "{j}: {p} from {q}");
        }
        // Raised 6.4 mm through the garment's edge, the skin is in front of the garment there,
        // and the garment stays where it is.
        skin.pos[14].y = 0.02;
        assert_eq!(draw(&skin), cloth.pos);
    }

    #[test]
    fn skin_rising_past_the_garments_edge_is_pressed_behind_it_on_its_way_out() {
        let b = body();
        // Skin: two triangles 6 cm across, from under the garment (x = 0) to 3 cm past its
        // edge at x = 3 cm, where it rises 12 mm (7 mm in front of the garment's plane).
        let mut skin = mesh("skin", &sheet(2, 2, 0.06, (0.0, -0.03, 0.0)), &b);
        let cloth = mesh("cloth", &sheet(3, 3, 0.03, (-0.03, -0.03, 0.005)), &b);
        let mut press = Press::build((1, &cloth), (0, &skin), &b.rest_ellipsoids());
        for v in [1, 3] {
            skin.pos[v].y = 0.012;
        }
        // Under the garment's edge, half way out, the skin is 1 mm in front of it.
        assert!(((skin.pos[0].y + skin.pos[1].y) / 2.0 - 0.006).abs() < 1e-7);
        let shown = drawn(&mut press, &skin, &cloth);
        // The vertices under the garment go back until the skin under its edge is the gap
        // behind it: -6 mm, since the edge is half way out; those past it stay.
        for v in [0, 2] {
            let expected = Vec3A::new(skin.pos[v].x, -0.006, skin.pos[v].z);
            assert!((shown[v] - expected).length() < 1e-6, "{v}: {}", shown[v]);
        }
        for v in [1, 3] {
            assert_eq!(shown[v], skin.pos[v]);
        }
    }
}

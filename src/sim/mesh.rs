//! Particle-spring meshes: structure-of-arrays particle data, springs and skeleton binding.

use glam::{Affine3A, Vec3A};

use super::params::{Behaviour, MeshParams};
use crate::geometry::{compute_normals, TriMesh};
use crate::rig::Body;

/// Distance band (metres) over which a particle near a joint blends its two nearest bones,
/// so skin and cloth bend around joints instead of tearing.
const BLEND_BAND: f32 = 0.06;

/// Joints that may carry one particle.
pub const INFLUENCES: usize = 4;

/// Distance (metres) over which skinning weights are smoothed along the mesh: a weight that
/// changes by Δw across a spring stretches it by about Δw × joint angle × lever arm, so the
/// weights should change gradually; four joints per particle let a crotch blend the pelvis
/// with both thighs, where two would switch thighs abruptly at the middle.
const SMOOTH_RADIUS: f32 = 0.08;

/// Farthest (metres) a sticky garment particle may lie from the layer beneath at rest to
/// take that layer's binding (see [`ParticleMesh::inherit_binding`]).
pub const INHERIT_REACH_M: f32 = 0.04;

/// Depth (metres) inside an ellipsoid at rest past which a particle counts as buried.
const BURIED_DEPTH: f32 = 0.002;

/// What a mesh is bound to at build time.
#[derive(Clone, Debug, Default)]
pub struct BindOptions {
    /// Joints whose ellipsoids may carry (skin) the mesh; empty means every joint.
    pub joints: Vec<u32>,
    /// The mesh is the body's skin: a particle's parent ellipsoid is one its main bone
    /// carries where one lies nearly as close as the nearest (see `PARENT_SLACK_M`).
    pub skin: bool,
    /// Skinning given per vertex (the mesh file's own weights), replacing the derived one
    /// where `Some`; empty: derived for every vertex.
    pub weights: Vec<Option<crate::rig::retarget::VertexSkin>>,
}

/// A particle-spring mesh. Every per-particle attribute is its own array, indexed by `u32`.
#[derive(Clone, Debug)]
pub struct ParticleMesh {
    /// Mesh name (for stats and errors).
    pub name: String,
    /// Physical parameters.
    pub params: MeshParams,
    /// Rest positions in world rest space (metres).
    pub rest: Vec<Vec3A>,
    /// Current positions (metres).
    pub pos: Vec<Vec3A>,
    /// Current velocities (m/s), relative to nothing: world-space velocity of the physics.
    pub vel: Vec<Vec3A>,
    /// Scratch force accumulator (N).
    pub force: Vec<Vec3A>,
    /// Where the skeleton puts each particle this frame (the geometric target).
    pub target: Vec<Vec3A>,
    /// 1 / mass (1/kg); zero for geometric particles, which forces cannot move.
    pub inv_mass: Vec<f32>,
    /// Mass (kg) of dynamic particles, kept beside `inv_mass` so the force loop multiplies
    /// instead of dividing.
    pub mass: Vec<f32>,
    /// Behaviour per particle, as simulated: `requested`, except that buried free particles
    /// are geometric.
    pub behaviour: Vec<Behaviour>,
    /// Behaviour per particle as the scene (or a paint stroke) asked for it.
    pub requested: Vec<Behaviour>,
    /// Particles inside an ellipsoid at rest. They do not collide (projection would throw
    /// them out); a sticky one is held at its depth by the distance force, a free one only
    /// follows the skeleton.
    pub is_buried: Vec<bool>,
    /// Parent ellipsoid per particle (index into the body's ellipsoids).
    pub parent: Vec<u32>,
    /// Per particle, the ellipsoids (the first 64) it lies within `collision_offset` of at
    /// rest, besides its parent: where parts overlap at a joint, cloth lies inside the next
    /// part all along, and projecting it out of it would fight the distance force.
    pub rest_inside: Vec<u64>,
    /// Fast distance to the parent ellipsoid at rest (metres), held by the distance force.
    pub rest_distance: Vec<f32>,
    /// Up to [`INFLUENCES`] skinning joints per particle (see `bone_weight`).
    pub bones: Vec<[u32; INFLUENCES]>,
    /// Weights of the skinning joints, largest first, summing to 1 (unused slots 0).
    pub bone_weight: Vec<[f32; INFLUENCES]>,
    /// Spring end points.
    pub springs: Vec<[u32; 2]>,
    /// Spring rest lengths (metres).
    pub spring_rest: Vec<f32>,
    /// Spring stiffness (N/m).
    pub spring_k: Vec<f32>,
    /// Spring damping (N·s/m).
    pub spring_c: Vec<f32>,
    /// Number of structural springs; they come first, bend springs after.
    pub structural_springs: usize,
    /// Triangles, for normals and drawing.
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates (may be empty).
    pub uvs: Vec<glam::Vec2>,
    /// Vertex normals: refreshed every frame where the simulation needs them (wind on free
    /// particles, a mesh beneath another layer), otherwise as of the last reset. Drawing
    /// computes its own.
    pub normals: Vec<Vec3A>,
    /// Indices of particles that are not geometric, so the force and projection passes skip
    /// pinned particles without a branch per particle.
    pub dynamic: Vec<u32>,
    /// The sticky particles of `dynamic` in index order, so the force pass runs one loop
    /// per behaviour instead of a branch per particle.
    pub sticky: Vec<u32>,
    /// The free particles of `dynamic` in index order.
    pub free: Vec<u32>,
    /// The dynamic particles that collide: all but the buried ones, which were modelled
    /// inside the body (where two parts overlap at a joint) and are held there by their
    /// springs and distance force instead of being thrown out by the first projection.
    pub collide: Vec<u32>,
    /// Collision offset used for this mesh (metres), copied from params for the hot loop.
    pub collision_offset: f32,
    /// Gap (metres) between each particle and the nearest ellipsoid at rest, as authored
    /// (negative inside it, down to the depth at which a particle counts as buried).
    pub clearance: Vec<f32>,
    /// Per particle, how far outside the ellipsoids projection keeps it: the mesh's
    /// `collision_offset`, but never more than the particle's own clearance at rest, so a
    /// garment fits its shells as it was made and is not thrown outwards at the first frame
    /// where it was modelled closer to the body than the offset.
    pub shell: Vec<f32>,
    /// The field's value at each particle's rest position (see [`super::step::rest_field`]).
    pub rest_field: Vec<f32>,
    /// `shell`, cut to `rest_field`: the shell against the smooth union that
    /// `ProjectionMode::All` projects out of.
    pub field_shell: Vec<f32>,
    /// Structural springs of each particle in compressed rows: those of particle `i` are
    /// `particle_springs[spring_start[i]..spring_start[i + 1]]`.
    pub spring_start: Vec<u32>,
    /// See `spring_start`.
    pub particle_springs: Vec<u32>,
    /// The split the spring pass runs in (see [`ParticleMesh::split`]): particles in
    /// chunks of `chunk_len`, and each chunk's springs (structural and bend, every spring
    /// with an end in it, in spring order) copied in the order the chunk reads them:
    /// entries `chunk_start[c]..chunk_start[c + 1]` of `chunk_ends`, `chunk_rest`,
    /// `chunk_k` and `chunk_c` (as `springs`, `spring_rest`, `spring_k`, `spring_c`). A
    /// spring across two chunks is in both.
    pub chunk_len: usize,
    /// See `chunk_len`.
    pub chunk_start: Vec<u32>,
    /// See `chunk_len`.
    pub chunk_ends: Vec<[u32; 2]>,
    /// See `chunk_len`.
    pub chunk_rest: Vec<f32>,
    /// See `chunk_len`.
    pub chunk_k: Vec<f32>,
    /// See `chunk_len`; empty when `chunk_undamped`.
    pub chunk_c: Vec<f32>,
    /// No spring is damped: the chunks' spring pass reads no damping (`chunk_c` is empty).
    pub chunk_undamped: bool,
    /// The next positions and velocities: the spring pass reads one state and writes the
    /// other, then swaps them, so no chunk reads what another writes.
    pub pos_next: Vec<Vec3A>,
    /// See `pos_next`.
    pub vel_next: Vec<Vec3A>,
    /// Per chunk, the box around its colliding particles after the last spring pass
    /// (`[lo, hi]`), for the projection's broad phase; `bounds_fresh` says it is current.
    pub chunk_bounds: Vec<[Vec3A; 2]>,
    /// See `chunk_bounds`.
    pub bounds_fresh: bool,
    /// The ends and rest length (metres) of each spring of `particle_springs`, beside it,
    /// so the strain limit's passes read them in order instead of looking each one up.
    pub particle_spring_ends: Vec<([u32; 2], f32)>,
    /// Long-range attachments: free particles tethered to their nearest anchor (a sticky or
    /// geometric particle), by the shortest path along the structural springs at rest.
    pub tether_particle: Vec<u32>,
    /// The anchor of each tethered particle.
    pub tether_anchor: Vec<u32>,
    /// Rest length of the path from each tethered particle to its anchor, metres.
    pub tether_length: Vec<f32>,
    /// Scratch of the strain limit: the particles its last pass moved.
    pub touched: Vec<u32>,
    /// Scratch of the strain limit: the particles the pass before moved.
    pub todo: Vec<u32>,
    /// Scratch of the strain limit: pass stamps per particle and per spring, and the
    /// current stamp, so a pass marks what it has seen without clearing an array.
    pub particle_stamp: Vec<u32>,
    /// See `particle_stamp`.
    pub spring_stamp: Vec<u32>,
    /// See `particle_stamp`.
    pub stamp: u32,
    /// Whether any particle is free (and so feels the wind, which needs normals).
    pub has_free: bool,
    /// Particles found inside an ellipsoid at rest (see `is_buried`).
    pub buried: usize,
    /// Scratch for projection against every ellipsoid: bounding spheres (centre, squared
    /// inflated radius) of the ellipsoids that can reach this mesh this frame, and their
    /// indices. Sized once at build, so the step does not allocate.
    pub near_spheres: Vec<glam::Vec4>,
    /// Ellipsoid index of each entry of `near_spheres`.
    pub near_ids: Vec<u32>,
    /// Reciprocal radii of each entry of `near_spheres`, scaled to the field's reach, for
    /// a divide-free inside test; `w` is the touch threshold (see `step::near_entry`).
    pub near_inv_radii: Vec<glam::Vec4>,
    /// `near_spheres` four to a group, as the centres' x, y and z and the squared radii,
    /// for testing a point against four at once (see `step::held_spheres`).
    pub near_lanes: Vec<[glam::Vec4; 4]>,
    /// Per ellipsoid, its joint's bit in a mask of the joints it meets at a crease: its
    /// own joint, its parent and its children (see [`crate::geometry::field`]). Entry `k`
    /// is `(own, neighbours)`; two parts blend where one's `own` meets the other's
    /// `neighbours`. Joints past 63 share bit 63.
    pub crease: Vec<(u64, u64)>,
    /// Pairs of particles that lie together at rest (within [`SEAM_M`]): a seam the mesh
    /// was cut along, such as the midline walls where a pair of trousers' two leg tubes
    /// meet. Their normals are welded (see [`weld_normals`]): each wall alone faces the
    /// other leg, but the garment's surface there faces out.
    pub seams: Vec<[u32; 2]>,
}

/// How close (metres) two particles lie at rest to count as one point of a seam.
pub const SEAM_M: f32 = 5e-4;

/// The pairs of points within `reach` of each other (see [`ParticleMesh::seams`]), found
/// by a sweep along x.
pub fn coincident_pairs(points: &[Vec3A], reach: f32) -> Vec<[u32; 2]> {
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_by(|&a, &b| points[a as usize].x.total_cmp(&points[b as usize].x));
    let mut pairs = Vec::new();
    for (k, &a) in order.iter().enumerate() {
        let pa = points[a as usize];
        for &b in &order[k + 1..] {
            let pb = points[b as usize];
            if pb.x - pa.x > reach {
                break;
            }
            if pa.distance_squared(pb) <= reach * reach {
                pairs.push([a.min(b), a.max(b)]);
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// Welds the normals of each seam pair: both take the normalised sum of the two, or keep
/// their own where the two face exactly apart (an inner wall with nothing outside it).
pub fn weld_normals(seams: &[[u32; 2]], normals: &mut [Vec3A]) {
    for &[a, b] in seams {
        let (na, nb) = (normals[a as usize], normals[b as usize]);
        if !faces_apart(na, nb) {
            let n = (na + nb).normalize();
            normals[a as usize] = n;
            normals[b as usize] = n;
        }
    }
}

/// Whether the two sides of a seam, of unit normals `na` and `nb`, face more than about
/// 150 degrees apart: an inner wall, with nothing of the surface outside it.
#[inline]
pub fn faces_apart(na: Vec3A, nb: Vec3A) -> bool {
    (na + nb).length_squared() <= 0.25
}

/// Each ellipsoid's crease masks (see [`ParticleMesh::crease`]).
fn creases(body: &Body, blend: bool) -> Vec<(u64, u64)> {
    let bit = |j: u32| 1u64 << j.min(63);
    let parents = &body.skeleton.parents;
    body.ellipsoids
        .iter()
        .map(|e| {
            let j = e.joint;
            if !blend {
                return (bit(j), 0);
            }
            let mut near = bit(j);
            for (c, &p) in parents.iter().enumerate() {
                if p == j {
                    near |= bit(c as u32);
                }
            }
            if let Some(&p) = parents.get(j as usize) {
                if (p as usize) < parents.len() {
                    near |= bit(p);
                }
            }
            (bit(j), near)
        })
        .collect()
}

/// The least share of a mesh's mean particle area a particle's mass is given from a
/// [`super::params::ClothMaterial`] (see `apply_cloth`).
const MIN_AREA_SHARE: f32 = 0.3;

/// Unique undirected edges of a triangle list, sorted (in the particle core the face shares).
pub use crate::particles::unique_edges;

/// Bend springs: for each edge shared by two triangles, the two vertices opposite it.
pub fn bend_pairs(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    // (edge, opposite vertex), sorted so the two triangles of an edge sit next to each other.
    let mut half: Vec<([u32; 2], u32)> = Vec::with_capacity(triangles.len() * 3);
    for t in triangles {
        for k in 0..3 {
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            half.push(([a.min(b), a.max(b)], c));
        }
    }
    half.sort_unstable();
    let mut out = Vec::new();
    for w in half.windows(2) {
        if w[0].0 == w[1].0 && w[0].1 != w[1].1 {
            let (a, b) = (w[0].1, w[1].1);
            out.push([a.min(b), a.max(b)]);
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// A Dijkstra queue entry, nearest first.
#[derive(PartialEq)]
struct Near(f32, u32);

impl Eq for Near {}

impl PartialOrd for Near {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Near {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Skinning weights smoothed along the mesh: starting from each particle's blend across its
/// nearest joint, each round replaces a particle's weights by the mean of its own and its
/// neighbours', keeping the [`INFLUENCES`] largest. A random walk of `k` rounds spreads
/// about `edge × √k`, so the round count is chosen from the mean edge length to spread
/// over [`SMOOTH_RADIUS`] whatever the mesh's resolution. Particles without a carrier
/// (none of the allowed joints) keep their first joint and take no part.
/// How much farther than the nearest ellipsoid one of a particle's main bone may be and
/// still be its parent (metres).
const PARENT_SLACK_M: f32 = 0.03;

/// The least weight of a particle's main bone for its parent to follow that bone.
const MAIN_WEIGHT: f32 = 0.7;

fn smooth_weights(
    rest: &[Vec3A],
    adj: &crate::sim::layers::Adjacency,
    bones: &[[u32; 2]],
    weight: &[f32],
    has_bones: &[bool],
) -> Vec<([u32; INFLUENCES], [f32; INFLUENCES])> {
    let n = rest.len();
    let mut cur: Vec<([u32; INFLUENCES], [f32; INFLUENCES])> = (0..n)
        .map(|i| {
            let [a, b] = bones[i];
            let w = weight[i];
            if a == b || w >= 1.0 {
                ([a, 0, 0, 0], [1.0, 0.0, 0.0, 0.0])
            } else {
                ([a, b, 0, 0], [w, 1.0 - w, 0.0, 0.0])
            }
        })
        .collect();
    let (mut sum, mut count) = (0.0f64, 0usize);
    for v in 0..n {
        for &u in adj.of_vertex(v) {
            sum += f64::from(rest[v].distance(rest[u as usize]));
            count += 1;
        }
    }
    if count == 0 {
        return cur;
    }
    let edge = (sum / count as f64) as f32;
    // Bounded so a mesh of millions of tiny triangles costs at most ~10⁸ updates to load.
    let max_rounds = (100_000_000 / n.max(1)).clamp(1, 200) as f32;
    let rounds = if edge > 0.0 {
        (SMOOTH_RADIUS / edge).powi(2).ceil().min(max_rounds) as usize
    } else {
        0
    };
    let mut next = cur.clone();
    let mut acc: Vec<(u32, f32)> = Vec::with_capacity(64);
    for _ in 0..rounds {
        for v in 0..n {
            if !has_bones[v] {
                continue;
            }
            acc.clear();
            let mut add = |(b, w): &([u32; INFLUENCES], [f32; INFLUENCES])| {
                for k in 0..INFLUENCES {
                    if w[k] <= 0.0 {
                        break;
                    }
                    match acc.iter_mut().find(|e| e.0 == b[k]) {
                        Some(e) => e.1 += w[k],
                        None => acc.push((b[k], w[k])),
                    }
                }
            };
            add(&cur[v]);
            for &u in adj.of_vertex(v) {
                if has_bones[u as usize] {
                    add(&cur[u as usize]);
                }
            }
            acc.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
            let kept = acc.len().min(INFLUENCES);
            let total: f32 = acc[..kept].iter().map(|e| e.1).sum();
            let mut out = ([0u32; INFLUENCES], [0.0f32; INFLUENCES]);
            for (k, e) in acc[..kept].iter().enumerate() {
                out.0[k] = e.0;
                out.1[k] = e.1 / total;
            }
            next[v] = out;
        }
        std::mem::swap(&mut cur, &mut next);
    }
    cur
}

/// Damping ratio of a particle's springs (their damping over twice the square root of their
/// stiffness times its mass) under which [`ParticleMesh::stable_substep`] shortens the
/// semi-implicit step, down to half at no damping. The shipped garments and skin are at 0.2
/// or more.
pub const LIGHT_DAMPING: f32 = 0.2;

impl ParticleMesh {
    /// Builds a particle mesh from a triangle mesh in the body's rest pose, with one behaviour
    /// per vertex, binding each particle to its nearest ellipsoid.
    pub fn build(
        name: &str,
        tri: &TriMesh,
        behaviour: Vec<Behaviour>,
        params: MeshParams,
        body: &Body,
        bind: &BindOptions,
    ) -> Self {
        let n = tri.positions.len();
        let rest: Vec<Vec3A> = tri.positions.iter().map(|&p| p.into()).collect();
        let ellipsoids = body.rest_ellipsoids();
        let carriers: Vec<usize> = (0..ellipsoids.len())
            .filter(|&i| bind.joints.is_empty() || bind.joints.contains(&body.ellipsoids[i].joint))
            .collect();

        let requested = behaviour;
        let mut is_buried = vec![false; n];
        let mut buried = 0;
        let mut parent = vec![0u32; n];
        let mut clearance = vec![0.0f32; n];
        let mut rest_distance = vec![0.0f32; n];
        let mut bones = vec![[0u32; 2]; n];
        let mut bone_weight = vec![1.0f32; n];
        let mut has_bones = vec![false; n];
        for (i, &p) in rest.iter().enumerate() {
            // Parent: the nearest ellipsoid of the whole body, for the distance force and
            // collision. Carrier bones: the nearest allowed ellipsoids, for the geometric move.
            let mut best = (f32::INFINITY, 0usize);
            for (k, e) in ellipsoids.iter().enumerate() {
                let d = e.exact_distance(p);
                if d < best.0 {
                    best = (d, k);
                }
            }
            parent[i] = if best.0.is_finite() { best.1 as u32 } else { 0 };
            // A particle modelled a little inside (short of buried) keeps that depth.
            clearance[i] = if best.0.is_finite() {
                best.0.max(-BURIED_DEPTH)
            } else {
                0.0
            };
            // A particle that starts inside an ellipsoid (the hidden inner side of a part that
            // overlaps another, a crease at a joint) would be thrown out by the first
            // projection: it is buried, and keeps to its depth instead of colliding.
            if best.0 < -BURIED_DEPTH {
                is_buried[i] = true;
                if requested[i] != Behaviour::Geometric {
                    buried += 1;
                }
            }
            // Measured as the distance force measures it (fast mode), so rest is equilibrium.
            rest_distance[i] = ellipsoids.get(parent[i] as usize).map_or(0.0, |e| {
                crate::geometry::ellipsoid::local_level_distance(e.to_local(p), e.radii)
            });

            let mut first = (f32::INFINITY, usize::MAX);
            for &k in &carriers {
                let d = ellipsoids[k].exact_distance(p).max(0.0);
                if d < first.0 {
                    first = (d, k);
                }
            }
            if first.1 == usize::MAX {
                continue;
            }
            has_bones[i] = true;
            let j0 = body.ellipsoids[first.1].joint;
            // Blend only across a joint (parent and child bones): blending with whatever is
            // second nearest would glue the inside of one leg to the other.
            let parents = &body.skeleton.parents;
            let mut second = (f32::INFINITY, usize::MAX);
            for &k in &carriers {
                let j = body.ellipsoids[k].joint;
                let adjacent = j != j0 && (parents[j as usize] == j0 || parents[j0 as usize] == j);
                if adjacent {
                    let d = ellipsoids[k].exact_distance(p).max(0.0);
                    if d < second.0 {
                        second = (d, k);
                    }
                }
            }
            if second.1 == usize::MAX {
                bones[i] = [j0, j0];
                bone_weight[i] = 1.0;
            } else {
                let j1 = body.ellipsoids[second.1].joint;
                let gap = (second.0 - first.0) / BLEND_BAND;
                let w1 = (0.5 * (1.0 - gap)).clamp(0.0, 0.5);
                bones[i] = [j0, j1];
                bone_weight[i] = 1.0 - w1;
            }
        }

        let adjacency = crate::sim::layers::Adjacency::of(n, &tri.triangles);
        let weights = smooth_weights(&rest, &adjacency, &bones, &bone_weight, &has_bones);
        let bones: Vec<[u32; INFLUENCES]> = weights
            .iter()
            .enumerate()
            .map(|(i, w)| bind.weights.get(i).copied().flatten().map_or(w.0, |g| g.0))
            .collect();
        let bone_weight: Vec<[f32; INFLUENCES]> = weights
            .iter()
            .enumerate()
            .map(|(i, w)| bind.weights.get(i).copied().flatten().map_or(w.1, |g| g.1))
            .collect();
        // A skin particle held off an ellipsoid that another bone carries is dragged
        // whenever that bone moves relative to its own: at an armpit, skin that follows the
        // chest but is held off the upper arm tears when the arm swings. Where an ellipsoid
        // of the particle's main bone lies nearly as close, that one is its parent.
        // (Garments keep the nearest: cloth lies on whatever it is nearest to.)
        for (i, &p) in rest.iter().enumerate() {
            if !bind.skin || !has_bones[i] {
                continue;
            }
            let main = bones[i][0];
            let own = body.ellipsoids[parent[i] as usize].joint;
            if own == main || bone_weight[i][0] < MAIN_WEIGHT {
                continue;
            }
            let nearest = ellipsoids[parent[i] as usize].exact_distance(p);
            let mut best = (f32::INFINITY, usize::MAX);
            for (k, e) in ellipsoids.iter().enumerate() {
                if body.ellipsoids[k].joint == main {
                    let d = e.exact_distance(p);
                    if d < best.0 {
                        best = (d, k);
                    }
                }
            }
            if best.1 != usize::MAX && best.0 - nearest < PARENT_SLACK_M {
                parent[i] = best.1 as u32;
                rest_distance[i] = crate::geometry::ellipsoid::local_level_distance(
                    ellipsoids[best.1].to_local(p),
                    ellipsoids[best.1].radii,
                );
            }
        }
        // A skin's seams join separately modelled parts of the body, and the layers above
        // are held off each part by its own normals: welded, the trousers' knee in the
        // squat tore to 1.34 in one frame of ten minutes (1.13 unwelded).
        let seams = if bind.skin {
            Vec::new()
        } else {
            coincident_pairs(&rest, SEAM_M)
        };
        let mut normals = vec![Vec3A::Y; n];
        compute_normals(&rest, &tri.triangles, &mut normals);
        weld_normals(&seams, &mut normals);
        let mut mesh = Self {
            name: name.to_string(),
            collision_offset: params.collision_offset,
            clearance,
            shell: Vec::new(),
            rest_field: Vec::new(),
            field_shell: Vec::new(),
            params,
            pos: rest.clone(),
            vel: vec![Vec3A::ZERO; n],
            force: vec![Vec3A::ZERO; n],
            target: rest.clone(),
            rest,
            inv_mass: Vec::new(),
            mass: Vec::new(),
            behaviour: Vec::new(),
            requested,
            is_buried,
            parent,
            rest_inside: Vec::new(),
            rest_distance,
            bones,
            bone_weight,
            springs: Vec::new(),
            spring_rest: Vec::new(),
            spring_k: Vec::new(),
            spring_c: Vec::new(),
            structural_springs: 0,
            triangles: tri.triangles.clone(),
            uvs: tri.uvs.clone(),
            normals,
            dynamic: Vec::new(),
            sticky: Vec::new(),
            free: Vec::new(),
            collide: Vec::new(),
            buried,
            has_free: false,
            spring_start: Vec::new(),
            particle_springs: Vec::new(),
            chunk_len: 0,
            chunk_start: Vec::new(),
            chunk_ends: Vec::new(),
            chunk_rest: Vec::new(),
            chunk_k: Vec::new(),
            chunk_c: Vec::new(),
            chunk_undamped: false,
            pos_next: Vec::new(),
            vel_next: Vec::new(),
            chunk_bounds: Vec::new(),
            bounds_fresh: false,
            particle_spring_ends: Vec::new(),
            touched: Vec::new(),
            todo: Vec::new(),
            tether_particle: Vec::new(),
            tether_anchor: Vec::new(),
            tether_length: Vec::new(),
            particle_stamp: Vec::new(),
            spring_stamp: Vec::new(),
            stamp: 0,
            near_spheres: Vec::with_capacity(body.ellipsoids.len()),
            near_ids: Vec::with_capacity(body.ellipsoids.len()),
            near_inv_radii: Vec::with_capacity(body.ellipsoids.len()),
            near_lanes: Vec::with_capacity(body.ellipsoids.len().div_ceil(4)),
            // The skin is the body's surface, creases and all; cloth bridges them.
            crease: creases(body, !bind.skin),
            seams,
        };
        mesh.rest_inside = mesh
            .rest
            .iter()
            .map(|&p| {
                ellipsoids
                    .iter()
                    .take(64)
                    .enumerate()
                    .fold(0u64, |mask, (k, e)| {
                        let inflated = e.radii + Vec3A::splat(mesh.collision_offset);
                        if (e.to_local(p) / inflated).length_squared() < 1.0 {
                            mask | (1 << k)
                        } else {
                            mask
                        }
                    })
            })
            .collect();
        mesh.measure_rest_field(body);
        mesh.derive();
        mesh
    }

    /// Measures [`Self::rest_field`] for the current parents.
    fn measure_rest_field(&mut self, body: &Body) {
        let frames: Vec<crate::geometry::EllipsoidFrame> = body
            .rest_ellipsoids()
            .iter()
            .map(crate::geometry::EllipsoidFrame::from)
            .collect();
        self.rest_field = super::step::rest_field(self, &frames);
    }

    /// Binds the sticky particles that lie on the layer `beneath` (the skin) as that layer
    /// is bound where they lie on it: each takes the parent ellipsoid, skinning joints and
    /// weights of the nearest vertex of `beneath` within [`INHERIT_REACH_M`], and holds its
    /// own distance from that ellipsoid. Bound on their own, a waistband held off the pelvis
    /// over skin held off the abdomen sinks through the skin whenever the spine bends; bound
    /// alike, the two layers move alike and keep their gap. (As garment tools transfer the
    /// body's weights onto clothing.) Free particles keep their own binding: a hem is pushed
    /// by the thigh, not carried by it. Returns how many particles took the binding.
    pub fn inherit_binding(&mut self, beneath: &ParticleMesh, body: &Body) -> usize {
        let ellipsoids = body.rest_ellipsoids();
        // Buried vertices of the layer beneath lie off its surface.
        let surface: Vec<Vec3A> = beneath
            .rest
            .iter()
            .zip(&beneath.is_buried)
            .map(|(&p, &b)| if b { Vec3A::splat(f32::INFINITY) } else { p })
            .collect();
        let grid = crate::sim::layers::Grid::new(&surface, INHERIT_REACH_M);
        let mut taken = 0;
        for i in 0..self.len() {
            if self.requested[i] != Behaviour::Sticky || self.is_buried[i] {
                continue;
            }
            let p = self.rest[i];
            let Some(j) = grid.nearest(&surface, p, INHERIT_REACH_M) else {
                continue;
            };
            let j = j as usize;
            let Some(e) = ellipsoids.get(beneath.parent[j] as usize) else {
                continue;
            };
            self.parent[i] = beneath.parent[j];
            self.clearance[i] = e.exact_distance(p).max(-BURIED_DEPTH);
            self.rest_distance[i] =
                crate::geometry::ellipsoid::local_level_distance(e.to_local(p), e.radii);
            self.bones[i] = beneath.bones[j];
            self.bone_weight[i] = beneath.bone_weight[j];
            taken += 1;
        }
        self.measure_rest_field(body);
        self.derive();
        taken
    }

    /// Applies new parameters and requested behaviours (one per particle) without binding
    /// the mesh to the skeleton again: masses, springs and the dynamic list are rebuilt,
    /// positions and velocities are kept, so an edit takes effect mid-simulation. Buried
    /// particles stay geometric whatever is asked.
    pub fn reconfigure(&mut self, params: MeshParams, requested: &[Behaviour]) {
        for (r, &b) in self.requested.iter_mut().zip(requested) {
            *r = b;
        }
        self.collision_offset = params.collision_offset;
        self.params = params;
        self.derive();
    }

    /// Everything that follows from parameters, behaviours and triangles.
    fn derive(&mut self) {
        let n = self.rest.len();
        let params = &self.params;
        self.behaviour.clear();
        self.behaviour.extend(
            self.requested
                .iter()
                .zip(&self.is_buried)
                .map(|(&b, &buried)| {
                    // A buried free particle does not collide, and gravity would pull it
                    // through the body: it is held at its depth by the distance force, as
                    // a sticky one. Moving it geometrically instead would make it an
                    // anchor on one bone that the cloth around it cannot give way to.
                    if buried && b == Behaviour::Free {
                        Behaviour::Sticky
                    } else {
                        b
                    }
                }),
        );
        self.shell.clear();
        self.shell.extend(
            self.clearance
                .iter()
                .map(|&c| c.min(self.params.collision_offset)),
        );
        self.field_shell.clear();
        self.field_shell.extend(
            self.shell
                .iter()
                .zip(&self.rest_field)
                .map(|(&s, &f)| s.min(f.max(-BURIED_DEPTH))),
        );
        let behaviour = &self.behaviour;
        self.has_free = behaviour.contains(&Behaviour::Free);
        let mut springs = unique_edges(&self.triangles);
        // Mass grows with a particle's spring count (`particle_mass` is for six springs, a
        // regular grid vertex), so a pole with many springs is no stiffer per kilogram than
        // the rest and does not force the whole mesh onto a smaller time step.
        let mut valence = vec![0u32; n];
        for &[a, b] in &springs {
            valence[a as usize] += 1;
            valence[b as usize] += 1;
        }
        self.inv_mass = behaviour
            .iter()
            .zip(&valence)
            .map(|(b, &v)| match b {
                Behaviour::Geometric => 0.0,
                _ => 1.0 / (params.particle_mass * (v.max(1) as f32 / 6.0).max(1.0)),
            })
            .collect();
        self.mass = self
            .inv_mass
            .iter()
            .map(|&w| if w > 0.0 { 1.0 / w } else { 0.0 })
            .collect();
        self.dynamic = (0..n as u32)
            .filter(|&i| behaviour[i as usize] != Behaviour::Geometric)
            .collect();
        let of = |kind: Behaviour| -> Vec<u32> {
            (0..n as u32)
                .filter(|&i| behaviour[i as usize] == kind)
                .collect()
        };
        self.sticky = of(Behaviour::Sticky);
        self.free = of(Behaviour::Free);
        self.collide = self
            .dynamic
            .iter()
            .copied()
            .filter(|&i| !self.is_buried[i as usize])
            .collect();

        let structural_springs = springs.len();
        let mut spring_k = vec![params.stiffness; structural_springs];
        let mut spring_c = vec![params.damping; structural_springs];
        if params.bend {
            let bends = bend_pairs(&self.triangles);
            spring_k.extend(std::iter::repeat_n(params.bend_stiffness, bends.len()));
            // Bend springs share the structural damping ratio.
            let ratio = if params.stiffness > 0.0 {
                params.damping / params.stiffness
            } else {
                0.0
            };
            spring_c.extend(std::iter::repeat_n(
                params.bend_stiffness * ratio,
                bends.len(),
            ));
            springs.extend(bends);
        }
        self.spring_rest = springs
            .iter()
            .map(|&[a, b]| self.rest[a as usize].distance(self.rest[b as usize]))
            .collect();
        self.springs = springs;
        self.spring_k = spring_k;
        self.spring_c = spring_c;
        self.structural_springs = structural_springs;
        if let Some(cloth) = self.params.cloth {
            self.apply_cloth(&cloth);
        }
        self.index_springs();
        self.tethers();
    }

    /// Derives masses, spring stiffness and damping and the per-particle forces from a
    /// cloth given per area (see [`super::params::ClothMaterial`]), and shows the means in
    /// the mesh's parameters.
    fn apply_cloth(&mut self, cloth: &super::params::ClothMaterial) {
        let n = self.rest.len();
        let mut vertex_area = vec![0.0f32; n];
        // Each edge's strip: a third of each triangle beside it; bend springs (across an
        // edge) take the same of the two triangles they span.
        let mut edge_area: Vec<(u32, u32, f32)> = Vec::with_capacity(self.triangles.len() * 3);
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.rest[i as usize]);
            let third = (b - a).cross(c - a).length() / 6.0;
            for k in 0..3 {
                vertex_area[t[k] as usize] += third;
                let (p, q) = (t[k], t[(k + 1) % 3]);
                edge_area.push((p.min(q), p.max(q), third));
            }
        }
        edge_area.sort_unstable_by_key(|e| (e.0, e.1));
        let area_of = |a: u32, b: u32| -> f32 {
            let key = (a.min(b), a.max(b));
            let start = edge_area.partition_point(|e| (e.0, e.1) < key);
            edge_area[start..]
                .iter()
                .take_while(|e| (e.0, e.1) == key)
                .map(|e| e.2)
                .sum()
        };
        for s in 0..self.springs.len() {
            let [a, b] = self.springs[s];
            let l2 = self.spring_rest[s].max(1e-6).powi(2);
            let area = if s < self.structural_springs {
                area_of(a, b)
            } else {
                // A bend spring spans two triangles: its strip is the pair's shared edge's.
                vertex_area[a as usize].min(vertex_area[b as usize])
            };
            let k = if s < self.structural_springs {
                cloth.stretch
            } else {
                cloth.bend
            };
            self.spring_k[s] = k * area / l2;
        }
        let area_sum: f32 = self.dynamic.iter().map(|&i| vertex_area[i as usize]).sum();
        let mean_area = if self.dynamic.is_empty() {
            0.0
        } else {
            area_sum / self.dynamic.len() as f32
        };
        // A particle far smaller than the mesh's mean (a dense patch: fingers, a face) is
        // given at least MIN_AREA_SHARE of the mean's mass, so its springs and damping do not
        // force the whole mesh onto a tiny time step. An evenly refined mesh never reaches
        // the floor, so this leaves its resolution independence alone.
        for &i in &self.dynamic {
            let i = i as usize;
            let area = vertex_area[i].max(MIN_AREA_SHARE * mean_area);
            let m = (cloth.density * area).max(1e-7);
            self.mass[i] = m;
            self.inv_mass[i] = 1.0 / m;
        }
        for s in 0..self.springs.len() {
            let [a, b] = self.springs[s];
            let (ma, mb) = (self.mass[a as usize], self.mass[b as usize]);
            // The reduced mass of the ends; a pinned end (mass 0 here) leaves the other's.
            let m = match (ma > 0.0, mb > 0.0) {
                (true, true) => ma * mb / (ma + mb),
                (true, false) => ma,
                (false, true) => mb,
                (false, false) => 0.0,
            };
            let l2 = self.spring_rest[s].max(1e-6).powi(2);
            let area = if s < self.structural_springs {
                area_of(a, b)
            } else {
                vertex_area[a as usize].min(vertex_area[b as usize])
            };
            self.spring_c[s] = 2.0 * cloth.damping_ratio * (self.spring_k[s] * m).sqrt()
                + cloth.stretch_damping * area / l2;
        }
        // The derived values stay inside the ranges the fields accept, so the parameters
        // still validate when the viewer edits them (the arrays keep the exact values).
        use crate::range::*;
        let clamp = |v: f32, l: &Limit| (v as f64).clamp(l.min, l.max) as f32;
        let p = &mut self.params;
        p.particle_mass = clamp(cloth.density * mean_area, &PARTICLE_MASS);
        p.distance_stiffness = clamp(cloth.distance * mean_area, &STIFFNESS);
        p.distance_damping = clamp(cloth.distance_damping * mean_area, &DISTANCE_DAMPING);
        p.attract = clamp(cloth.attract * mean_area, &STIFFNESS);
        p.hold = clamp(cloth.hold * mean_area, &STIFFNESS);
        p.wind_drag = clamp(cloth.wind_drag * mean_area, &WIND_DRAG);
        let structural = self.structural_springs.max(1) as f32;
        let mean_k = self.spring_k[..self.structural_springs].iter().sum::<f32>() / structural;
        let mean_c = self.spring_c[..self.structural_springs].iter().sum::<f32>() / structural;
        p.stiffness = clamp(mean_k, &STIFFNESS);
        p.damping = clamp(mean_c, &SPRING_DAMPING);
    }

    /// Each particle's structural springs in compressed rows, and the strain limit's
    /// scratch, sized once here so its passes allocate nothing.
    fn index_springs(&mut self) {
        // The springs changed: the next spring pass splits them anew.
        self.chunk_len = 0;
        let n = self.len();
        let structural_springs = self.structural_springs;
        let springs = &self.springs;
        let mut start = vec![0u32; n + 1];
        for &[a, b] in &springs[..structural_springs] {
            start[a as usize + 1] += 1;
            start[b as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut list = vec![0u32; 2 * structural_springs];
        for (k, &[a, b]) in springs[..structural_springs].iter().enumerate() {
            for v in [a, b] {
                list[fill[v as usize] as usize] = k as u32;
                fill[v as usize] += 1;
            }
        }
        self.particle_spring_ends = list
            .iter()
            .map(|&k| (springs[k as usize], self.spring_rest[k as usize]))
            .collect();
        self.spring_start = start;
        self.particle_springs = list;
        self.touched = Vec::with_capacity(n);
        self.todo = Vec::with_capacity(n);
        self.particle_stamp = vec![0; n];
        self.spring_stamp = vec![0; structural_springs];
        self.stamp = 0;
    }

    /// Makes the spring pass's split for chunks of `chunk_len` particles (see
    /// [`ParticleMesh::chunk_len`]), unless it is made already: the work of a change of
    /// thread count or of springs, not of a frame.
    pub fn split(&mut self, chunk_len: usize) {
        let n = self.len();
        let chunk_len = chunk_len.clamp(1, n.max(1));
        if self.pos_next.len() != n {
            self.pos_next = self.pos.clone();
            self.vel_next = self.vel.clone();
        }
        if self.chunk_len == chunk_len {
            return;
        }
        let chunks = n.div_ceil(chunk_len);
        let mut start = vec![0u32; chunks + 1];
        let of = |i: u32| i as usize / chunk_len;
        for &[a, b] in &self.springs {
            start[of(a) + 1] += 1;
            if of(b) != of(a) {
                start[of(b) + 1] += 1;
            }
        }
        for c in 0..chunks {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let total = start[chunks] as usize;
        let mut list = vec![0u32; total];
        for (k, &[a, b]) in self.springs.iter().enumerate() {
            // Once in each chunk it touches: the first end's, then the second's.
            list[fill[of(a)] as usize] = k as u32;
            fill[of(a)] += 1;
            if of(b) != of(a) {
                list[fill[of(b)] as usize] = k as u32;
                fill[of(b)] += 1;
            }
        }
        let copy = |from: &[f32]| list.iter().map(|&k| from[k as usize]).collect();
        self.chunk_rest = copy(&self.spring_rest);
        self.chunk_k = copy(&self.spring_k);
        // Undamped cloth (damped by drag alone) reads no damping.
        self.chunk_undamped = self.spring_c.iter().all(|&c| c == 0.0);
        self.chunk_c = if self.chunk_undamped {
            Vec::new()
        } else {
            copy(&self.spring_c)
        };
        self.chunk_ends = list.iter().map(|&k| self.springs[k as usize]).collect();
        self.chunk_start = start;
        self.chunk_bounds = vec![[Vec3A::ZERO; 2]; chunks];
        self.bounds_fresh = false;
        self.chunk_len = chunk_len;
    }

    /// Long-range attachments (as game cloth solvers use against sagging): every free
    /// particle is tethered to the anchor (a sticky or geometric particle) nearest to it
    /// along the structural springs at rest, found by one Dijkstra search from all anchors
    /// at once. A tether cannot make cloth hang farther from where it is held than the
    /// cloth's own length allows, however many springs lie between: the stretch of a long
    /// hanging column is mended in one pass instead of one spring per pass.
    fn tethers(&mut self) {
        self.tether_particle.clear();
        self.tether_anchor.clear();
        self.tether_length.clear();
        if self.params.max_stretch.is_none() {
            return;
        }
        let n = self.len();
        let mut dist = vec![f32::INFINITY; n];
        let mut anchor = vec![u32::MAX; n];
        let mut heap = std::collections::BinaryHeap::new();
        for i in 0..n {
            if self.behaviour[i] != Behaviour::Free {
                dist[i] = 0.0;
                anchor[i] = i as u32;
                heap.push(Near(0.0, i as u32));
            }
        }
        while let Some(Near(d, v)) = heap.pop() {
            let v = v as usize;
            if d > dist[v] {
                continue;
            }
            let (from, to) = (
                self.spring_start[v] as usize,
                self.spring_start[v + 1] as usize,
            );
            for &k in &self.particle_springs[from..to] {
                let [a, b] = self.springs[k as usize];
                let u = if a as usize == v { b } else { a } as usize;
                let du = d + self.spring_rest[k as usize];
                if du < dist[u] {
                    dist[u] = du;
                    anchor[u] = anchor[v];
                    heap.push(Near(du, u as u32));
                }
            }
        }
        for i in 0..n {
            if self.behaviour[i] == Behaviour::Free && anchor[i] != u32::MAX {
                self.tether_particle.push(i as u32);
                self.tether_anchor.push(anchor[i]);
                self.tether_length.push(dist[i]);
            }
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the mesh has no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Counts of (sticky, free, geometric) particles.
    pub fn behaviour_counts(&self) -> [usize; 3] {
        let mut c = [0usize; 3];
        for b in &self.behaviour {
            c[*b as usize] += 1;
        }
        c
    }

    /// Puts every particle at its geometric target for the given skinning matrices, at rest.
    pub fn reset(&mut self, skinning: &[Affine3A]) {
        for i in 0..self.len() {
            let t = self.skinned(i, skinning);
            self.target[i] = t;
            self.pos[i] = t;
            self.vel[i] = Vec3A::ZERO;
        }
        compute_normals(&self.pos, &self.triangles, &mut self.normals);
        weld_normals(&self.seams, &mut self.normals);
    }

    /// The skinned (geometric) position of particle `i`.
    #[inline(always)]
    pub fn skinned(&self, i: usize, skinning: &[Affine3A]) -> Vec3A {
        skin_point(self.rest[i], self.bones[i], self.bone_weight[i], skinning)
    }

    /// Per-particle stability bound on the substep (seconds) for the given integrator, from
    /// the stiffness and damping that act on each particle (a Gershgorin bound on the
    /// highest mode). See `ARCHITECTURE.md` for the derivation.
    pub fn stable_substep(&self, integrator: super::params::Integrator) -> f32 {
        let n = self.len();
        let mut k_sum = vec![0.0f32; n];
        let mut c_sum = vec![0.0f32; n];
        for (s, &[a, b]) in self.springs.iter().enumerate() {
            for i in [a, b] {
                k_sum[i as usize] += self.spring_k[s];
                c_sum[i as usize] += self.spring_c[s];
            }
        }
        let mut h = f32::INFINITY;
        for &i in &self.dynamic {
            let i = i as usize;
            let m = 1.0 / self.inv_mass[i];
            // Forces on the particle alone (not relative to its neighbours): they act on the
            // modes where the whole mesh moves together, which spring damping cannot reach.
            // A sticky particle's distance force and damping act along the body's normal and
            // the hold's brake across it, so the two directions are bounded apart: summed, the
            // brake's damping was counted against the normal mode it cannot reach (too loose a
            // bound for forward Euler there) and added to the normal damping in the
            // overshoot bound (a second substep for the skin that nothing needed).
            let drag = self.params.drag * m;
            let own: [(f32, f32); 2] = match self.behaviour[i] {
                Behaviour::Sticky => {
                    let hold = self.params.hold;
                    [
                        // The hold lifts along the normal too, but brakes only across it.
                        (
                            self.params.distance_stiffness + hold,
                            drag + self.params.distance_damping,
                        ),
                        (hold, drag + 2.0 * (hold * m).sqrt()),
                    ]
                }
                Behaviour::Free => [(self.params.attract, drag + self.params.wind_drag); 2],
                Behaviour::Geometric => [(0.0, drag); 2],
            };
            for (k_own, c_own) in own {
                h = h.min(mode_substep(
                    integrator,
                    m,
                    (k_sum[i], c_sum[i]),
                    (k_own, c_own),
                ));
            }
        }
        // Safety margin for the bound's approximations.
        h * 0.9
    }
}

/// Linear blend skinning of rest point `r` by `bones` with `weights` (which sum to 1, the
/// largest first, unused ones 0) under this frame's skinning matrices.
#[inline(always)]
pub fn skin_point(
    r: Vec3A,
    bones: [u32; INFLUENCES],
    weights: [f32; INFLUENCES],
    skinning: &[Affine3A],
) -> Vec3A {
    let p0 = skinning[bones[0] as usize].transform_point3a(r);
    if weights[0] >= 1.0 {
        return p0;
    }
    let mut p = p0 * weights[0];
    for k in 1..INFLUENCES {
        if weights[k] <= 0.0 {
            break;
        }
        p += skinning[bones[k] as usize].transform_point3a(r) * weights[k];
    }
    p
}

/// The substep bound (seconds) of one direction of a particle of mass `m` (kg): its springs'
/// total stiffness (N/m) and damping (N·s/m), and its own along that direction.
fn mode_substep(
    integrator: super::params::Integrator,
    m: f32,
    (k_springs, c_springs): (f32, f32),
    (k_own, c_own): (f32, f32),
) -> f32 {
    let k = k_springs + k_own;
    let c = c_springs + c_own;
    match integrator {
        // Forward Euler on a mode with stiffness ω² and damping γ is stable when
        // h < γ/ω² and h < 2/γ. Check the highest spring mode (Gershgorin: twice the
        // particle's total) and the rigid mode (own forces only).
        super::params::Integrator::ExplicitEuler => {
            let ratio = |c: f32, k: f32| if k > 0.0 { c / k } else { f32::INFINITY };
            let over = if c > 0.0 { m / c } else { f32::INFINITY };
            ratio(c, k).min(ratio(c_own, k_own)).min(over)
        }
        super::params::Integrator::SemiImplicitEuler => {
            let omega2 = 2.0 * k / m;
            // Stable is not yet good: on an undamped mode at h·ω near 2 the positions
            // overshoot the true motion 1/√(1 − h²ω²/4) times (2.3 at the margin below),
            // and with no spring damping to take that ringing out, the springs shake
            // the cloth through the layers (damping 0 in the squat: layers 16 mm
            // apart, stretch 1.48). Lightly damped particles take up to half the step,
            // where the overshoot is 12%.
            let zeta = if k_springs > 0.0 {
                c_springs / (2.0 * (k_springs * m).sqrt())
            } else {
                1.0
            };
            let shrink = 0.5 + 0.5 * (zeta / LIGHT_DAMPING).min(1.0);
            let a = if omega2 > 0.0 {
                2.0 * shrink / omega2.sqrt()
            } else {
                f32::INFINITY
            };
            let b = if c > 0.0 { m / c } else { f32::INFINITY };
            a.min(b)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coincident_points_pair_up_once_each() {
        let p = [
            Vec3A::new(0.0, 0.0, 0.0),
            Vec3A::new(0.1, 0.0, 0.0),
            Vec3A::new(0.0, 0.0, 0.0002),
            Vec3A::new(0.1004, 0.0, 0.0),
            Vec3A::new(0.0, 0.001, 0.0),
        ];
        assert_eq!(coincident_pairs(&p, SEAM_M), vec![[0, 2], [1, 3]]);
    }

    #[test]
    fn a_seam_takes_the_mean_normal_and_an_inner_wall_keeps_its_own() {
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let mut n = vec![
            Vec3A::new(-s, 0.0, -s),
            Vec3A::new(s, 0.0, -s),
            Vec3A::X,
            Vec3A::NEG_X,
        ];
        weld_normals(&[[0, 1], [2, 3]], &mut n);
        assert!((n[0] - Vec3A::NEG_Z).length() < 1e-6, "{}", n[0]);
        assert_eq!(n[0], n[1]);
        assert_eq!((n[2], n[3]), (Vec3A::X, Vec3A::NEG_X));
    }
}

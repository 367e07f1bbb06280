//! Fitting the character's skeleton and its ellipsoids to a body mesh.
//!
//! The paper's anatomy is a set of ellipsoids that lie just inside the skin, each carried by a
//! bone. Given a standing body (Y up, facing +Z, its left along +X, arms away from the body in
//! a T- or A-pose), [`place_joints`] finds Drape's seventeen joints from horizontal cross
//! sections of the mesh (the crotch where the legs part, the neck where the torso is thinnest,
//! the limbs' centres) and anthropometric proportions along each limb; [`fit_body`] then splits
//! the vertices by bone (nearest bone relative to its thickness, cleaned by connectivity) and
//! fits each bone's ellipsoid: axes along the bone and its section's principal directions, and
//! the largest radii that keep the skin outside it.
//!
//! Everything here is in the mesh's units, which must be metres (the tolerances are).

use glam::{Mat3, Quat, Vec2, Vec3, Vec3A};

use crate::geometry::Ellipsoid;

/// The character's joints, parents before children, with their parents: the same names and
/// hierarchy as the shipped character, so every clip and retargeted motion plays on a fit.
pub const JOINTS: [(&str, Option<&str>); 17] = [
    ("pelvis", None),
    ("spine", Some("pelvis")),
    ("chest", Some("spine")),
    ("neck", Some("chest")),
    ("head", Some("neck")),
    ("upperarm_l", Some("chest")),
    ("forearm_l", Some("upperarm_l")),
    ("hand_l", Some("forearm_l")),
    ("thigh_l", Some("pelvis")),
    ("calf_l", Some("thigh_l")),
    ("foot_l", Some("calf_l")),
    ("upperarm_r", Some("chest")),
    ("forearm_r", Some("upperarm_r")),
    ("hand_r", Some("forearm_r")),
    ("thigh_r", Some("pelvis")),
    ("calf_r", Some("thigh_r")),
    ("foot_r", Some("calf_r")),
];

const PELVIS: usize = 0;
const SPINE: usize = 1;
const CHEST: usize = 2;
const NECK: usize = 3;
const HEAD: usize = 4;
/// First joint of each side's chain: upper arm, forearm, hand, thigh, calf, foot.
const LEFT: usize = 5;
const RIGHT: usize = 11;

/// Index of a joint in [`JOINTS`].
pub fn joint_index(name: &str) -> Option<usize> {
    JOINTS.iter().position(|(n, _)| *n == name)
}

/// Why a body could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Too few vertices or triangles to measure a body.
    #[error("the mesh has {vertices} vertices and {triangles} triangles: expected a closed body of at least 100 vertices")]
    TooSmall {
        /// Vertex count.
        vertices: usize,
        /// Triangle count.
        triangles: usize,
    },
    /// Not a standing body in metres.
    #[error("the mesh is {height:.3} m tall (Y up): expected a standing body 0.5 to 2.5 m tall (is it in centimetres, or Z up?)")]
    Height {
        /// Extent along Y.
        height: f32,
    },
    /// The legs never part.
    #[error("found no gap between the legs below the hips: expected a standing body with its legs apart, facing +Z (or give the joints with a skeleton file)")]
    NoLegs,
    /// No leg cross-section on one side.
    #[error("found no {side} leg at height {height:.3} m: expected a standing body with its legs apart (or give the joints with a skeleton file)")]
    NoLeg {
        /// "left" (+X) or "right" (-X).
        side: &'static str,
        /// The height measured.
        height: f32,
    },
    /// The arms hang against the body.
    #[error("the {side} hand reaches only {reach:.3} m from the body's midline: expected the arms away from the body in a T- or A-pose (or give the joints with a skeleton file)")]
    NoArm {
        /// "left" (+X) or "right" (-X).
        side: &'static str,
        /// Lateral reach of the hand.
        reach: f32,
    },
    /// Given joints that cannot be a skeleton.
    #[error("joint `{joint}` at ({x:.3}, {y:.3}, {z:.3}) coincides with its parent `{parent}`: expected distinct joint positions")]
    Coincident {
        /// The joint.
        joint: &'static str,
        /// Its parent.
        parent: &'static str,
        /// Position.
        x: f32,
        /// Position.
        y: f32,
        /// Position.
        z: f32,
    },
    /// Nothing to fit an ellipsoid to.
    #[error(
        "no skin vertices lie around bone `{bone}`: check the joint positions against the mesh"
    )]
    EmptyBone {
        /// The bone's joint.
        bone: &'static str,
    },
}

/// The joints of a body and the ends of its end bones, in the mesh's space (metres).
#[derive(Clone, Debug, PartialEq)]
pub struct Joints {
    /// One position per entry of [`JOINTS`].
    pub positions: [Vec3; 17],
    /// Top of the head, the left and right fingertips, and the left and right toe tips: where
    /// the head, hand and foot bones end.
    pub tips: Tips,
}

/// Where the end bones end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tips {
    /// The highest point of the head.
    pub head: Vec3,
    /// Left and right fingertips.
    pub fingers: [Vec3; 2],
    /// Left and right toe tips.
    pub toes: [Vec3; 2],
}

/// One fitted ellipsoid, with how well it follows the skin.
#[derive(Clone, Debug)]
pub struct FittedEllipsoid {
    /// Name (the bone's, or `shoulder_l` / `shoulder_r`).
    pub name: String,
    /// Carrying joint (index into [`JOINTS`]).
    pub joint: usize,
    /// The ellipsoid in rest space.
    pub ellipsoid: Ellipsoid,
    /// Skin vertices it was fitted to.
    pub vertices: usize,
    /// Mean distance from those vertices to its surface, metres.
    pub mean_m: f32,
    /// Largest distance from those vertices to its surface, metres.
    pub max_m: f32,
}

/// A fitted body.
#[derive(Clone, Debug)]
pub struct BodyFit {
    /// The joints used.
    pub joints: Joints,
    /// Whether each joint was placed from the mesh (`true`) or given.
    pub placed: [bool; 17],
    /// The ellipsoids: one per bone, then the two shoulders.
    pub ellipsoids: Vec<FittedEllipsoid>,
    /// The bone (joint index) of every vertex.
    pub segment: Vec<u32>,
    /// Share of the vertices within 1 cm of the union of the ellipsoids.
    pub within_1cm: f32,
    /// Vertices deeper than [`INSIDE_TOLERANCE_M`] inside some ellipsoid (skin the field
    /// would push out at load).
    pub inside: usize,
}

/// How deep (metres) a skin vertex may lie inside a fitted ellipsoid: the triangles between
/// vertices are flat, so a vertex a few millimetres in is noise, not a bulge.
pub const INSIDE_TOLERANCE_M: f32 = 0.002;
/// Share of a bone's vertices that may lie deeper than [`INSIDE_TOLERANCE_M`]: concave creases
/// (the armpit, the back of the knee) would otherwise shrink a whole limb's ellipsoid.
const INSIDE_SHARE: f32 = 0.005;

/// Mean distance (share of the height) from a ring's centre to its vertices beyond which a
/// ring of the arm has reached the torso.
const ARM_RING_MAX: f32 = 0.055;

/// A ring this many times wider than the median of the arm's rings so far is the armpit's.
const ARM_RING_GROWTH: f32 = 1.3;

/// A skin vertex this close (metres) to the ellipsoids is followed by them.
const NEAR_M: f32 = 0.01;
/// The most ellipsoids added where the skin lies far from the first ones.
const EXTRA_ELLIPSOIDS: usize = 96;

/// The most cells the inside grid may have.
const GRID_CELLS: f32 = 16e6;
/// The most triangle–row tests building the inside grid may take.
const GRID_WORK: f64 = 4e7;
/// The most vertices the ellipsoid fit tests against (a finer mesh is sampled evenly).
const FIT_VERTICES: usize = 50_000;

// ---------------------------------------------------------------------------------------
// Cross sections.

/// One closed loop of a horizontal cross section.
#[derive(Clone, Copy, Debug)]
struct Ring {
    /// Length-weighted centroid of the loop.
    centroid: Vec3,
    min: Vec3,
    max: Vec3,
    perimeter: f32,
}

impl Ring {
    fn spans(&self, x: f32) -> bool {
        self.min.x < x && self.max.x > x
    }
}

/// Horizontal slicing of a triangle mesh, with edges shared between triangles so that the
/// segments of one loop join up.
struct Slicer<'a> {
    positions: &'a [Vec3],
    triangles: &'a [[u32; 3]],
    /// Edge id of each triangle edge (ab, bc, ca).
    tri_edges: Vec<[u32; 3]>,
    edges: usize,
}

impl<'a> Slicer<'a> {
    fn new(positions: &'a [Vec3], triangles: &'a [[u32; 3]]) -> Self {
        let mut keyed: Vec<(u32, u32, u32)> = Vec::with_capacity(triangles.len() * 3);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                keyed.push((a.min(b), a.max(b), (t * 3 + k) as u32));
            }
        }
        keyed.sort_unstable();
        let mut tri_edges = vec![[0u32; 3]; triangles.len()];
        let mut id = 0u32;
        for (i, &(a, b, slot)) in keyed.iter().enumerate() {
            if i > 0 && (keyed[i - 1].0, keyed[i - 1].1) != (a, b) {
                id += 1;
            }
            tri_edges[slot as usize / 3][slot as usize % 3] = id;
        }
        Self {
            positions,
            triangles,
            tri_edges,
            edges: if keyed.is_empty() { 0 } else { id as usize + 1 },
        }
    }

    /// The loops of the cross section at height `y`.
    fn slice(&self, y: f32) -> Vec<Ring> {
        let mut parent: Vec<u32> = (0..self.edges as u32).collect();
        let mut segs: Vec<(u32, Vec3, Vec3)> = Vec::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            let mut pts = [Vec3::ZERO; 2];
            let mut ids = [0u32; 2];
            let mut n = 0;
            for k in 0..3 {
                let a = self.positions[tri[k] as usize];
                let b = self.positions[tri[(k + 1) % 3] as usize];
                if (a.y >= y) != (b.y >= y) && n < 2 {
                    let s = (y - a.y) / (b.y - a.y);
                    pts[n] = a + (b - a) * s;
                    ids[n] = self.tri_edges[t][k];
                    n += 1;
                }
            }
            if n == 2 {
                union(&mut parent, ids[0], ids[1]);
                segs.push((ids[0], pts[0], pts[1]));
            }
        }
        let mut rings: Vec<(u32, Ring, Vec3)> = Vec::new();
        for (id, a, b) in segs {
            let root = find(&mut parent, id);
            let len = a.distance(b);
            let mid = (a + b) * 0.5;
            match rings.iter_mut().find(|r| r.0 == root) {
                Some(r) => {
                    r.1.min = r.1.min.min(a.min(b));
                    r.1.max = r.1.max.max(a.max(b));
                    r.1.perimeter += len;
                    r.2 += mid * len;
                }
                None => rings.push((
                    root,
                    Ring {
                        centroid: Vec3::ZERO,
                        min: a.min(b),
                        max: a.max(b),
                        perimeter: len,
                    },
                    mid * len,
                )),
            }
        }
        rings
            .into_iter()
            .filter(|r| r.1.perimeter > 0.0)
            .map(|(_, mut ring, sum)| {
                ring.centroid = sum / ring.perimeter;
                ring
            })
            .collect()
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

// ---------------------------------------------------------------------------------------
// Joint placement.

/// Vertical extent of a mesh: (floor, height).
fn extent(positions: &[Vec3]) -> (f32, f32) {
    let (lo, hi) = positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    (lo, hi - lo)
}

fn check_size(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<(f32, f32), FitError> {
    if positions.len() < 100 || triangles.len() < 100 {
        return Err(FitError::TooSmall {
            vertices: positions.len(),
            triangles: triangles.len(),
        });
    }
    let (floor, height) = extent(positions);
    if !(0.5..=2.5).contains(&height) {
        return Err(FitError::Height { height });
    }
    Ok((floor, height))
}

/// Places Drape's seventeen joints inside a standing body from its cross sections.
pub fn place_joints(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Joints, FitError> {
    let (floor, h) = check_size(positions, triangles)?;
    let slicer = Slicer::new(positions, triangles);
    let at = |f: f32| floor + f * h;
    // The midline from the head, the one part a symmetric pose leaves on it.
    let head_rings = slicer.slice(at(0.93));
    let mid = head_rings
        .iter()
        .max_by(|a, b| a.perimeter.total_cmp(&b.perimeter))
        .map(|r| r.centroid.x)
        .unwrap_or_else(|| {
            let (lo, hi) = positions
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |a, p| {
                    (a.0.min(p.x), a.1.max(p.x))
                });
            (lo + hi) * 0.5
        });
    let central = |y: f32| -> Option<Ring> {
        slicer
            .slice(y)
            .into_iter()
            .filter(|r| r.spans(mid))
            .max_by(|a, b| a.perimeter.total_cmp(&b.perimeter))
    };

    // The crotch: scanning down from the waist, the first section with nothing on the
    // midline. Scanning down rather than up lets feet or knees that touch still count.
    let mut crotch = None;
    let mut f = 0.62;
    while f > 0.25 {
        if central(at(f)).is_none() {
            crotch = Some(at(f + 0.004));
            break;
        }
        f -= 0.004;
    }
    let crotch = crotch.ok_or(FitError::NoLegs)?;

    let leg = |y: f32, side: f32| -> Result<Ring, FitError> {
        slicer
            .slice(y)
            .into_iter()
            .filter(|r| {
                let dx = (r.centroid.x - mid) * side;
                !r.spans(mid) && dx > 0.0 && dx < 0.25 * h
            })
            .max_by(|a, b| a.perimeter.total_cmp(&b.perimeter))
            .ok_or(FitError::NoLeg {
                side: side_name(side),
                height: y,
            })
    };

    let hip_y = crotch + 0.05 * h;
    let ankle_y = at(0.045);
    let knee_y = ankle_y + 0.5 * (hip_y - ankle_y);
    let mut positions_out = [Vec3::ZERO; 17];
    let mut toes = [Vec3::ZERO; 2];
    for (s, side) in [(LEFT, 1.0f32), (RIGHT, -1.0)] {
        let top = leg(crotch - 0.03 * h, side)?;
        let knee = leg(knee_y, side)?;
        let ankle = leg(at(0.07), side)?;
        positions_out[s + 3] = Vec3::new(top.centroid.x, hip_y, top.centroid.z);
        positions_out[s + 4] = Vec3::new(knee.centroid.x, knee_y, knee.centroid.z);
        positions_out[s + 5] = Vec3::new(ankle.centroid.x, ankle_y, ankle.centroid.z);
    }

    // The torso up the midline; the neck where the section is thinnest below the head.
    let torso_z = |y: f32, fallback: f32| central(y).map_or(fallback, |r| r.centroid.z);
    let mut neck_min = (at(0.865), f32::INFINITY);
    let mut f = 0.78;
    while f <= 0.93 {
        if let Some(r) = central(at(f)) {
            if r.perimeter < neck_min.1 {
                neck_min = (at(f), r.perimeter);
            }
        }
        f += 0.005;
    }
    let hips_z = 0.5 * (positions_out[LEFT + 3].z + positions_out[RIGHT + 3].z);
    let pelvis_y = hip_y + 0.03 * h;
    let neck_y = neck_min.0 - 0.02 * h;
    let head_y = neck_min.0 + 0.045 * h;
    let pelvis_z = torso_z(pelvis_y, hips_z);
    positions_out[PELVIS] = Vec3::new(mid, pelvis_y, pelvis_z);
    for (j, frac) in [(SPINE, 0.21), (CHEST, 0.56)] {
        let y = pelvis_y + frac * (neck_y - pelvis_y);
        positions_out[j] = Vec3::new(mid, y, torso_z(y, pelvis_z));
    }
    positions_out[NECK] = Vec3::new(mid, neck_y, torso_z(neck_y, pelvis_z));
    positions_out[HEAD] = Vec3::new(mid, head_y, torso_z(neck_min.0, pelvis_z));

    // The arms: shoulder from the chest's width under the armpits, the fingertip as the
    // farthest point out, elbow and wrist at the limb's proportions along the line between,
    // centred in the arm's section there.
    let chest_hw = central(at(0.72))
        .map(|r| 0.5 * (r.max.x - r.min.x))
        .filter(|&w| w < 0.14 * h)
        .unwrap_or(0.1 * h);
    let shoulder_y = at(0.81);
    let shoulder_z = torso_z(shoulder_y, pelvis_z);
    let mut fingers = [Vec3::ZERO; 2];
    let adj = adjacency(positions.len(), triangles);
    for (k, (s, side)) in [(LEFT, 1.0f32), (RIGHT, -1.0)].into_iter().enumerate() {
        let tip = positions
            .iter()
            .copied()
            .max_by(|a, b| ((a.x - mid) * side).total_cmp(&((b.x - mid) * side)))
            .unwrap_or(Vec3::ZERO);
        let reach = (tip.x - mid) * side;
        if reach < 0.2 * h {
            return Err(FitError::NoArm {
                side: side_name(side),
                reach,
            });
        }
        // Up the arm along the surface: the centres of rings of equal distance from the
        // fingertip follow the arm however it is held, until a ring spreads over the torso.
        let tip_index = positions.iter().position(|p| *p == tip).unwrap_or_default();
        let rings = arm_centreline(positions, triangles, &adj, tip_index, h);
        let (shoulder, elbow, wrist) = if rings.len() >= 6 {
            let line: Vec<Vec3> = rings.iter().map(|r| r.0).collect();
            let mut len = vec![0.0f32; line.len()];
            for i in (0..line.len() - 1).rev() {
                len[i] = len[i + 1] + line[i].distance(line[i + 1]);
            }
            // `len[i]`: the path from ring i up to the shoulder (the last ring).
            let total = len[0];
            let at_len = |target: f32| -> Vec3 {
                for i in 0..line.len() - 1 {
                    if len[i] >= target && len[i + 1] <= target {
                        let span = (len[i] - len[i + 1]).max(1e-9);
                        return line[i + 1].lerp(line[i], (target - len[i + 1]) / span);
                    }
                }
                line[0]
            };
            // The wrist is the arm's thinnest ring between the hand and the forearm (15–50%
            // of the way up from the fingertip); the elbow divides the rest as a forearm
            // and an upper arm do (0.146 : 0.186 of the height, Drillis and Contini).
            let wrist = (0..line.len())
                .filter(|&i| (0.5..=0.85).contains(&(len[i] / total.max(1e-9))))
                .min_by(|&a, &b| rings[a].1.total_cmp(&rings[b].1))
                .map_or(total * 0.755, |i| len[i]);
            (line[line.len() - 1], at_len(wrist * 0.56), at_len(wrist))
        } else {
            let shoulder = Vec3::new(mid + side * chest_hw, shoulder_y, shoulder_z);
            let axis = tip - shoulder;
            let centred = |frac: f32| -> Vec3 {
                let p = shoulder + axis * frac;
                section_centroid(positions, p, axis.normalize(), 0.015 * h, 0.07 * h).unwrap_or(p)
            };
            (shoulder, centred(0.423), centred(0.755))
        };
        positions_out[s] = shoulder;
        positions_out[s + 1] = elbow;
        positions_out[s + 2] = wrist;
        fingers[k] = tip;
    }
    for (k, (s, side)) in [(LEFT, 1.0f32), (RIGHT, -1.0)].into_iter().enumerate() {
        let ankle = positions_out[s + 5];
        toes[k] = positions
            .iter()
            .copied()
            .filter(|p| p.y < ankle.y + 0.02 * h && (p.x - mid) * side > 0.0)
            .filter(|p| Vec2::new(p.x - ankle.x, p.z - ankle.z).length() < 0.2 * h)
            .max_by(|a, b| a.z.total_cmp(&b.z))
            .unwrap_or(ankle + Vec3::new(0.0, -0.03 * h, 0.1 * h));
    }
    let top = positions
        .iter()
        .copied()
        .max_by(|a, b| a.y.total_cmp(&b.y))
        .unwrap_or(positions_out[HEAD]);
    Ok(Joints {
        positions: positions_out,
        tips: Tips {
            head: top,
            fingers,
            toes,
        },
    })
}

/// Centres (and mean radii) of the rings of the surface at equal geodesic distance from
/// vertex `tip` (bands 1% of the height wide, measured on area samples), the tip first, for
/// as long as they stay limb-sized: the arm's centre line from the fingertip to the shoulder.
fn arm_centreline(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    adj: &(Vec<u32>, Vec<u32>),
    tip: usize,
    h: f32,
) -> Vec<(Vec3, f32)> {
    use std::cmp::Reverse;
    let (start, nbr) = adj;
    let n = positions.len();
    let limit = 0.6 * h;
    let mut dist = vec![f32::INFINITY; n];
    let mut heap = std::collections::BinaryHeap::new();
    dist[tip] = 0.0;
    heap.push(Reverse((0u32, tip as u32)));
    while let Some(Reverse((d, v))) = heap.pop() {
        let (d, v) = (f32::from_bits(d), v as usize);
        if d > dist[v] || d > limit {
            continue;
        }
        for &w in &nbr[start[v] as usize..start[v + 1] as usize] {
            let w = w as usize;
            let nd = d + positions[v].distance(positions[w]);
            if nd < dist[w] {
                dist[w] = nd;
                // Non-negative floats order as their bits do.
                heap.push(Reverse((nd.to_bits(), w as u32)));
            }
        }
    }
    // The rings are measured over the surface, not the vertices: points spread over each
    // triangle by area, with the distance interpolated, so that a coarse forearm of a few
    // long triangles and a dense hand weigh as their skin does.
    let step = 0.01 * h;
    let bins = (limit / step) as usize + 1;
    // Samples a ring apart, or sparser where that would be more than a million of them.
    let area: f32 = triangles
        .iter()
        .filter(|t| t.iter().any(|&i| dist[i as usize] <= limit))
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let spacing = step.max((area / 1e6).sqrt());
    let mut samples: Vec<(Vec3, f32, f32)> = Vec::new();
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let [da, db, dc] = t.map(|i| dist[i as usize]);
        if da.min(db).min(dc) > limit {
            continue;
        }
        let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
        let m = ((longest / spacing).ceil() as usize).clamp(1, 64);
        let area = 0.5 * (b - a).cross(c - a).length() / (m * m) as f32;
        for i in 0..m {
            for j in 0..m - i {
                for flip in [false, true] {
                    if flip && i + j + 1 >= m {
                        continue;
                    }
                    let (u, v) = if flip {
                        (
                            (i as f32 + 2.0 / 3.0) / m as f32,
                            (j as f32 + 2.0 / 3.0) / m as f32,
                        )
                    } else {
                        (
                            (i as f32 + 1.0 / 3.0) / m as f32,
                            (j as f32 + 1.0 / 3.0) / m as f32,
                        )
                    };
                    let w = 1.0 - u - v;
                    samples.push((a * w + b * u + c * v, da * w + db * u + dc * v, area));
                }
            }
        }
    }
    let mut sum = vec![Vec3::ZERO; bins];
    let mut weight = vec![0.0f32; bins];
    for &(p, d, w) in &samples {
        if d <= limit {
            let b = ((d / step) as usize).min(bins - 1);
            sum[b] += p * w;
            weight[b] += w;
        }
    }
    let centre: Vec<Option<Vec3>> = sum
        .iter()
        .zip(&weight)
        .map(|(s, &w)| (w > 0.0).then(|| *s / w))
        .collect();
    let mut spread = vec![0.0f32; bins];
    for &(p, d, w) in &samples {
        if d <= limit {
            let b = ((d / step) as usize).min(bins - 1);
            if let Some(c) = centre[b] {
                spread[b] += p.distance(c) * w / weight[b];
            }
        }
    }
    let mut out = Vec::new();
    let mut arm: Vec<f32> = Vec::new();
    for b in 0..bins {
        let Some(c) = centre[b] else {
            continue;
        };
        // Past the hand, a ring clearly wider than the arm's rings so far has reached the
        // armpit and spreads over the torso.
        if b as f32 * step > 0.15 * h {
            arm.push(spread[b]);
            let mut sorted = arm.clone();
            let base = percentile(&mut sorted, 0.5);
            if arm.len() > 3 && spread[b] > ARM_RING_GROWTH * base || spread[b] > ARM_RING_MAX * h {
                break;
            }
        }
        out.push((c, spread[b]));
    }
    out
}

fn side_name(side: f32) -> &'static str {
    if side > 0.0 {
        "left"
    } else {
        "right"
    }
}

/// Centroid of the vertices in a slab across `axis` at `p`, within `radius` of the axis.
fn section_centroid(
    positions: &[Vec3],
    p: Vec3,
    axis: Vec3,
    half: f32,
    radius: f32,
) -> Option<Vec3> {
    let (mut sum, mut n) = (Vec3::ZERO, 0u32);
    for &v in positions {
        let d = v - p;
        let along = d.dot(axis);
        if along.abs() < half && (d - axis * along).length() < radius {
            sum += v;
            n += 1;
        }
    }
    (n >= 4).then(|| {
        let c = sum / n as f32;
        // Keep the point on the axis's plane through `p`: only its offset across the limb.
        c - axis * (c - p).dot(axis)
    })
}

/// Tips for given joints, measured from the mesh near the end joints.
pub fn find_tips(positions: &[Vec3], joints: &[Vec3; 17]) -> Tips {
    let (_, h) = extent(positions);
    let head = joints[HEAD];
    let top = positions
        .iter()
        .copied()
        .filter(|p| p.distance(head) < 0.25 * h)
        .max_by(|a, b| a.y.total_cmp(&b.y))
        .unwrap_or(head + Vec3::Y * 0.1 * h);
    let mut fingers = [Vec3::ZERO; 2];
    let mut toes = [Vec3::ZERO; 2];
    for (k, s) in [LEFT, RIGHT].into_iter().enumerate() {
        let (elbow, wrist) = (joints[s + 1], joints[s + 2]);
        let dir = (wrist - elbow).normalize_or(Vec3::X);
        fingers[k] = positions
            .iter()
            .copied()
            .filter(|p| p.distance(wrist) < 0.15 * h)
            .max_by(|a, b| (*a - wrist).dot(dir).total_cmp(&(*b - wrist).dot(dir)))
            .unwrap_or(wrist + dir * 0.1 * h);
        let ankle = joints[s + 5];
        let side = (joints[s + 3].x - joints[PELVIS].x).signum();
        toes[k] = positions
            .iter()
            .copied()
            .filter(|p| p.y < ankle.y + 0.02 * h && (p.x - joints[PELVIS].x) * side > 0.0)
            .filter(|p| Vec2::new(p.x - ankle.x, p.z - ankle.z).length() < 0.2 * h)
            .max_by(|a, b| a.z.total_cmp(&b.z))
            .unwrap_or(ankle + Vec3::new(0.0, -0.03 * h, 0.1 * h));
    }
    Tips {
        head: top,
        fingers,
        toes,
    }
}

// ---------------------------------------------------------------------------------------
// Segmentation and fitting.

/// A bone as a segment, for splitting the skin.
#[derive(Clone, Copy)]
struct Bone {
    a: Vec3,
    b: Vec3,
    /// Typical thickness (metres), the scale its distances are measured in.
    radius: f32,
}

impl Bone {
    fn distance(&self, p: Vec3) -> f32 {
        let ab = self.b - self.a;
        let t = ((p - self.a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
        p.distance(self.a + ab * t)
    }
}

/// Each joint's bone: from the joint to its child (or its tip), thickness guessed from
/// proportions of the body's height.
fn bones(j: &Joints, h: f32) -> [Bone; 17] {
    let p = &j.positions;
    let hips = Vec3::new(
        p[PELVIS].x,
        0.5 * (p[LEFT + 3].y + p[RIGHT + 3].y),
        p[PELVIS].z,
    );
    let mut out = [Bone {
        a: Vec3::ZERO,
        b: Vec3::Y,
        radius: 0.05,
    }; 17];
    out[PELVIS] = Bone {
        a: hips - Vec3::Y * 0.03 * h,
        b: p[SPINE],
        radius: 0.09 * h,
    };
    out[SPINE] = Bone {
        a: p[SPINE],
        b: p[CHEST],
        radius: 0.08 * h,
    };
    out[CHEST] = Bone {
        a: p[CHEST],
        b: p[NECK],
        radius: 0.09 * h,
    };
    out[NECK] = Bone {
        a: p[NECK],
        b: p[HEAD],
        radius: 0.035 * h,
    };
    out[HEAD] = Bone {
        a: p[HEAD],
        b: p[HEAD].lerp(j.tips.head, 0.6),
        radius: 0.055 * h,
    };
    for (k, s) in [LEFT, RIGHT].into_iter().enumerate() {
        out[s] = Bone {
            a: p[s],
            b: p[s + 1],
            radius: 0.028 * h,
        };
        out[s + 1] = Bone {
            a: p[s + 1],
            b: p[s + 2],
            radius: 0.022 * h,
        };
        out[s + 2] = Bone {
            a: p[s + 2],
            b: p[s + 2].lerp(j.tips.fingers[k], 0.7),
            radius: 0.018 * h,
        };
        out[s + 3] = Bone {
            a: p[s + 3],
            b: p[s + 4],
            radius: 0.048 * h,
        };
        out[s + 4] = Bone {
            a: p[s + 4],
            b: p[s + 5],
            radius: 0.032 * h,
        };
        out[s + 5] = Bone {
            a: p[s + 5],
            b: p[s + 5].lerp(j.tips.toes[k], 0.8),
            radius: 0.025 * h,
        };
    }
    out
}

/// Vertex neighbours from the triangles (compressed rows).
fn adjacency(n: usize, triangles: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>) {
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(triangles.len() * 6);
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            pairs.push((a, b));
            pairs.push((b, a));
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut start = vec![0u32; n + 1];
    for &(a, _) in &pairs {
        start[a as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    (start, pairs.into_iter().map(|p| p.1).collect())
}

/// The bones of each chain, root first: the torso, the arms and the legs.
const CHAINS: [&[usize]; 5] = [
    &[PELVIS, SPINE, CHEST, NECK, HEAD],
    &[LEFT, LEFT + 1, LEFT + 2],
    &[RIGHT, RIGHT + 1, RIGHT + 2],
    &[LEFT + 3, LEFT + 4, LEFT + 5],
    &[RIGHT + 3, RIGHT + 4, RIGHT + 5],
];

/// Splits the vertices by bone. First by chain (torso, each arm, each leg): the nearest
/// bone relative to its thickness, re-measured from the split twice, decides. Then within a
/// chain, by the planes that bisect each joint's angle, so that a thick bone cannot claim the
/// thin one beyond its end (the chest the neck). Last, every piece cut off from its bone's
/// main part goes to the bone it touches most.
fn segment(positions: &[Vec3], triangles: &[[u32; 3]], bones: &mut [Bone; 17]) -> Vec<u32> {
    let n = positions.len();
    let mut label = vec![0u32; n];
    for round in 0..3 {
        for (i, p) in positions.iter().enumerate() {
            let mut best = (f32::INFINITY, 0usize);
            for (c, chain) in CHAINS.iter().enumerate() {
                for &b in chain.iter() {
                    let d = bones[b].distance(*p) / bones[b].radius;
                    if d < best.0 {
                        best = (d, c);
                    }
                }
            }
            label[i] = within_chain(CHAINS[best.1], bones, *p) as u32;
        }
        if round == 2 {
            break;
        }
        for (b, bone) in bones.iter_mut().enumerate() {
            let mut d: Vec<f32> = positions
                .iter()
                .zip(&label)
                .filter(|(_, &l)| l == b as u32)
                .map(|(p, _)| bone.distance(*p))
                .collect();
            if d.len() >= 8 {
                // Blend towards the measurement so one round cannot run away.
                bone.radius = 0.5 * bone.radius + 0.5 * percentile(&mut d, 0.5).max(1e-3);
            }
        }
    }
    let (start, nbr) = adjacency(n, triangles);
    for _ in 0..4 {
        let mut comp = vec![u32::MAX; n];
        let mut sizes: Vec<(u32, usize)> = Vec::new();
        let mut stack = Vec::new();
        for s in 0..n {
            if comp[s] != u32::MAX {
                continue;
            }
            let id = sizes.len() as u32;
            comp[s] = id;
            stack.push(s);
            let mut size = 0;
            while let Some(v) = stack.pop() {
                size += 1;
                for &w in &nbr[start[v] as usize..start[v + 1] as usize] {
                    let w = w as usize;
                    if comp[w] == u32::MAX && label[w] == label[s] {
                        comp[w] = id;
                        stack.push(w);
                    }
                }
            }
            sizes.push((label[s], size));
        }
        let mut main = [u32::MAX; 17];
        let mut main_size = [0usize; 17];
        for (id, &(l, size)) in sizes.iter().enumerate() {
            if size > main_size[l as usize] {
                main_size[l as usize] = size;
                main[l as usize] = id as u32;
            }
        }
        let mut changed = false;
        let mut next = label.clone();
        for v in 0..n {
            if comp[v] == main[label[v] as usize] {
                continue;
            }
            let mut votes = [0u32; 17];
            for &w in &nbr[start[v] as usize..start[v + 1] as usize] {
                if label[w as usize] != label[v] {
                    votes[label[w as usize] as usize] += 1;
                }
            }
            if let Some((b, _)) = votes
                .iter()
                .enumerate()
                .filter(|(_, &c)| c > 0)
                .max_by_key(|(_, &c)| c)
            {
                next[v] = b as u32;
                changed = true;
            }
        }
        label = next;
        if !changed {
            break;
        }
    }
    label
}

/// The bone of a chain on whose side of every joint's bisecting plane `p` lies.
fn within_chain(chain: &[usize], bones: &[Bone; 17], p: Vec3) -> usize {
    let mut bone = chain[0];
    for pair in chain.windows(2) {
        let (parent, child) = (&bones[pair[0]], &bones[pair[1]]);
        let normal = ((parent.b - parent.a).normalize_or(Vec3::Y)
            + (child.b - child.a).normalize_or(Vec3::Y))
        .normalize_or(Vec3::Y);
        // The jaw hangs in front of and below the head's joint: the head's plane leans
        // forward by 45° so that the chin is the head's and the throat the neck's.
        let normal = if pair[1] == HEAD {
            (normal + Vec3::Z).normalize_or(Vec3::Y)
        } else {
            normal
        };
        if (p - child.a).dot(normal) > 0.0 {
            bone = pair[1];
        } else {
            break;
        }
    }
    bone
}

fn percentile(v: &mut [f32], q: f32) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f32 * q).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k.min(v.len() - 1), |a, b| a.total_cmp(b));
    *x
}

/// Which cells of a grid over the body lie inside it. Each axis casts a line through every
/// row of cells and fills between pairs of crossings; a cell is inside when two of the three
/// axes say so, so that a line grazing a surface along its length (an arm held out along X)
/// or a row through a hole in the mesh (an odd count, filled whole) cannot decide alone.
struct InsideGrid {
    origin: Vec3,
    cell: f32,
    dims: [usize; 3],
    /// `x + dims.x * (y + dims.y * z)` → inside.
    inside: Vec<bool>,
}

impl InsideGrid {
    fn new(positions: &[Vec3], triangles: &[[u32; 3]], height: f32) -> Self {
        let (lo, hi) = positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let extent = (hi - lo).max(Vec3::splat(1e-3));
        // A few millimetres for a body; coarser for bounds or triangles that would ask for
        // more than GRID_CELLS cells or GRID_WORK row crossings (a hostile file).
        let mut cell = (height / 400.0)
            .max(0.002)
            .max((extent.x * extent.y * extent.z / GRID_CELLS).cbrt())
            .max(extent.max_element() / 1000.0);
        loop {
            let mut work = 0.0f64;
            for t in triangles {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let span = (a.max(b).max(c) - a.min(b).min(c)) / cell + 2.0;
                work += (span.x * span.y + span.y * span.z + span.z * span.x) as f64;
            }
            if work <= GRID_WORK {
                break;
            }
            cell *= 1.5;
        }
        // Symmetric about the bounds' centre in X, so a symmetric body's sides fit alike.
        let half_x = ((0.5 * extent.x) / cell).ceil() + 2.0;
        let origin = Vec3::new(
            0.5 * (lo.x + hi.x) - half_x * cell,
            lo.y - 2.0 * cell,
            lo.z - 2.0 * cell,
        );
        let size = Vec3::new(2.0 * half_x, extent.y / cell + 4.0, extent.z / cell + 4.0);
        let dims = [
            (size.x.ceil() as usize).clamp(1, 1100),
            (size.y.ceil() as usize).clamp(1, 1100),
            (size.z.ceil() as usize).clamp(1, 1100),
        ];
        let mut votes = vec![0u8; dims[0] * dims[1] * dims[2]];
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let stride = |k: usize| match k {
                0 => 1,
                1 => dims[0],
                _ => dims[0] * dims[1],
            };
            let mut hits: Vec<(u32, f32)> = Vec::new();
            let row = |x: f32, k: usize| {
                (((x - origin[k]) / cell - 0.5).max(0.0) as usize).min(dims[k] - 1)
            };
            for t in triangles {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
                for jv in row(lo[v], v)..=(row(hi[v], v) + 1).min(dims[v] - 1) {
                    for ju in row(lo[u], u)..=(row(hi[u], u) + 1).min(dims[u] - 1) {
                        let pu = origin[u] + (ju as f32 + 0.5) * cell;
                        let pv = origin[v] + (jv as f32 + 0.5) * cell;
                        let along = |p: Vec3| Vec3::new(p[u], p[v], p[axis]);
                        if let Some(x) = ray_cross(along(a), along(b), along(c), pu, pv) {
                            hits.push(((ju + dims[u] * jv) as u32, x));
                        }
                    }
                }
            }
            hits.sort_unstable_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)));
            let mut start = 0;
            while start < hits.len() {
                let r = hits[start].0 as usize;
                let end = start
                    + hits[start..]
                        .iter()
                        .take_while(|h| h.0 as usize == r)
                        .count();
                let xs = &hits[start..end];
                let (ju, jv) = (r % dims[u], r / dims[u]);
                let base = ju * stride(u) + jv * stride(v);
                let n = dims[axis];
                let mut fill = |i0: usize, i1: usize| {
                    for i in i0..=i1 {
                        votes[base + i * stride(axis)] += 1;
                    }
                };
                if xs.len() % 2 == 1 {
                    fill(0, n - 1);
                } else {
                    for pair in xs.chunks(2) {
                        let i0 = ((pair[0].1 - origin[axis]) / cell - 0.5).ceil().max(0.0) as usize;
                        let i1 = ((pair[1].1 - origin[axis]) / cell - 0.5).floor();
                        if i1 >= 0.0 {
                            let i1 = (i1 as usize).min(n - 1);
                            if i0 <= i1 {
                                fill(i0, i1);
                            }
                        }
                    }
                }
                start = end;
            }
        }
        Self {
            origin,
            cell,
            dims,
            inside: votes.into_iter().map(|v| v >= 2).collect(),
        }
    }

    fn contains(&self, p: Vec3) -> bool {
        let q = (p - self.origin) / self.cell - 0.5;
        let idx = |v: f32, n: usize| {
            let r = v.round();
            (r >= 0.0 && (r as usize) < n).then_some(r as usize)
        };
        match (
            idx(q.x, self.dims[0]),
            idx(q.y, self.dims[1]),
            idx(q.z, self.dims[2]),
        ) {
            (Some(i), Some(j), Some(k)) => self.inside[i + self.dims[0] * (j + self.dims[1] * k)],
            _ => false,
        }
    }
}

/// Where the line through (u, v) along the third coordinate crosses a triangle given as
/// (u, v, along) points, if it does (half-open edges, so a line through a shared edge
/// counts once).
fn ray_cross(a: Vec3, b: Vec3, c: Vec3, u: f32, v: f32) -> Option<f32> {
    let (a2, b2, c2) = (a.truncate(), b.truncate(), c.truncate());
    let p = Vec2::new(u, v);
    let area = (b2 - a2).perp_dot(c2 - a2);
    if area.abs() < 1e-14 {
        return None;
    }
    let w0 = (b2 - p).perp_dot(c2 - p) / area;
    let w1 = (c2 - p).perp_dot(a2 - p) / area;
    let w2 = 1.0 - w0 - w1;
    (w0 >= 0.0 && w1 >= 0.0 && w2 > 0.0).then_some(w0 * a.z + w1 * b.z + w2 * c.z)
}

/// Points spread evenly over the unit sphere (a Fibonacci lattice).
fn sphere_points() -> Vec<Vec3> {
    const N: usize = 160;
    let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
    (0..N)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / N as f32;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let a = golden * i as f32;
            Vec3::new(r * a.cos(), y, r * a.sin())
        })
        .collect()
}

/// What an ellipsoid must respect to lie inside the skin.
struct Skin<'a> {
    positions: &'a [Vec3],
    /// The vertices the constraints test: all, or an even sample of a very fine mesh.
    sample: Vec<u32>,
    grid: InsideGrid,
    sphere: Vec<Vec3>,
}

impl Skin<'_> {
    /// Of a lattice of points around `center` (±half `shape` along the frame's axes), the
    /// one inside the body farthest from any vertex; `center` if none is inside.
    fn deepest(&self, center: Vec3, frame: Mat3, shape: Vec3, reach: f32) -> Vec3 {
        let near: Vec<Vec3> = self
            .sample
            .iter()
            .map(|&i| self.positions[i as usize])
            .filter(|p| p.distance(center) < 2.0 * reach)
            .collect();
        let mut best = (f32::NEG_INFINITY, center);
        for a in -2..=2 {
            for b in -2..=2 {
                for c in -2..=2 {
                    let p =
                        center + frame * (Vec3::new(a as f32, b as f32, c as f32) * 0.25 * shape);
                    if !self.grid.contains(p) {
                        continue;
                    }
                    let d = near
                        .iter()
                        .map(|v| v.distance_squared(p))
                        .fold(f32::INFINITY, f32::min);
                    // Prefer the centre itself among near-equals, so a good start stays.
                    let d = d - (a * a + b * b + c * c) as f32 * 1e-7;
                    if d > best.0 {
                        best = (d, p);
                    }
                }
            }
        }
        best.1
    }

    /// Whether an ellipsoid lies inside the skin: at most `allowed` of the `near` vertices
    /// deeper in it than [`INSIDE_TOLERANCE_M`] (the vertices stay outside), and at most 3%
    /// of its surface outside the body (it does not show between fingers or through a flat
    /// triangle, which its vertices cannot tell).
    fn holds(&self, e: &Ellipsoid, near: &[u32], allowed: usize) -> bool {
        let mut deep = 0usize;
        for &i in near {
            if e.fast_distance(self.positions[i as usize].into()) < -INSIDE_TOLERANCE_M {
                deep += 1;
                if deep > allowed {
                    return false;
                }
            }
        }
        let frame = Mat3::from_quat(e.rotation);
        let radii = Vec3::from(e.radii);
        // Test a point a little inside the surface: the grid is a few millimetres coarse.
        let inset = (0.5 * self.grid.cell).max(INSIDE_TOLERANCE_M);
        let mut out = 0usize;
        let limit = self.sphere.len() * 2 / 100;
        for u in &self.sphere {
            let normal = (frame * (*u / radii)).normalize_or(Vec3::Y);
            let p = Vec3::from(e.center) + frame * (*u * radii) - normal * inset;
            if !self.grid.contains(p) {
                out += 1;
                if out > limit {
                    return false;
                }
            }
        }
        true
    }
}

/// The ellipsoid of the given frame (its columns are the axes) inscribed in the skin near
/// `center`. It starts from the deepest point near `center`; its radii grow one axis at a
/// time (12% steps, then 3%) while it stays inside the skin, from a seed a fifth of `shape`
/// until no axis can grow or each reaches 1.3 × `shape`. Then, up to `moves` times, the
/// centre steps along an axis (a tenth of that radius) and the radii regrow, while that
/// brings the ellipsoid 1% closer to the `fit` vertices on average.
fn fit_ellipsoid(
    skin: &Skin,
    fit: &[u32],
    center: Vec3,
    frame: Mat3,
    shape: Vec3,
    moves: usize,
) -> Ellipsoid {
    let positions = skin.positions;
    let rotation = Quat::from_mat3(&frame).normalize();
    // Allowed in proportion to the vertices tested, which may be a sample.
    let allowed = (fit.len() as f32 * INSIDE_SHARE * skin.sample.len() as f32
        / positions.len().max(1) as f32) as usize;
    let stride = fit.len().div_ceil(FIT_VERTICES / 10).max(1);
    let fit: Vec<u32> = fit.iter().copied().step_by(stride).collect();
    let fit = fit.as_slice();
    let cap = shape * 1.3;
    let reach = cap.max_element() * 1.2 + INSIDE_TOLERANCE_M;
    // The vertices any placement tried here can touch: the centre moves a few steps at
    // most, so a ball twice the reach holds them all.
    let pool: Vec<u32> = skin
        .sample
        .iter()
        .copied()
        .filter(|&i| positions[i as usize].distance(center) < 2.0 * reach + 0.05)
        .collect();
    let mut near: Vec<u32> = Vec::new();
    let mut grow = |c: Vec3, start: Vec3| -> Option<Vec3> {
        near.clear();
        near.extend(
            pool.iter()
                .copied()
                .filter(|&i| positions[i as usize].distance(c) < reach),
        );
        let mut radii = start.min(cap);
        if !skin.holds(&Ellipsoid::new(c, rotation, radii), &near, allowed) {
            return None;
        }
        // Coarse steps of 12% until an axis is blocked, then 3% steps from there.
        for factor in [1.12f32, 1.03] {
            let mut grown = [true; 3];
            while grown.iter().any(|&g| g) {
                for axis in 0..3 {
                    if !grown[axis] {
                        continue;
                    }
                    let mut next = radii;
                    next[axis] = (radii[axis] * factor).min(cap[axis]);
                    if next[axis] > radii[axis]
                        && skin.holds(&Ellipsoid::new(c, rotation, next), &near, allowed)
                    {
                        radii = next;
                    } else {
                        grown[axis] = false;
                    }
                }
            }
        }
        Some(radii)
    };
    // How closely an ellipsoid follows its bone's vertices: their mean distance to it.
    let score = |c: Vec3, r: Vec3| -> f32 {
        let e = Ellipsoid::new(c, rotation, r);
        fit.iter()
            .map(|&i| e.fast_distance(positions[i as usize].into()).abs())
            .sum::<f32>()
            / fit.len().max(1) as f32
    };
    // Start from the deepest point near the centre: the middle of the vertices' range can
    // lie outside a bent or forked part (between a thumb and the fingers, under the chin).
    let center = skin.deepest(center, frame, shape, reach);
    let Some(mut radii) = [0.2f32, 0.1, 0.05]
        .into_iter()
        .find_map(|k| grow(center, shape * k))
    else {
        return Ellipsoid::new(center, rotation, shape * 0.05);
    };
    let mut c = center;
    let mut now = score(c, radii);
    for _ in 0..moves {
        let mut best: Option<(Vec3, Vec3, f32)> = None;
        for axis in 0..3 {
            for sign in [1.0f32, -1.0] {
                let moved = c + frame.col(axis) * (sign * (0.1 * radii[axis]).max(0.002));
                if let Some(r) = grow(moved, radii * 0.8) {
                    let s = score(moved, r);
                    if s < best.map_or(now * 0.99, |b| b.2) {
                        best = Some((moved, r, s));
                    }
                }
            }
        }
        match best {
            Some((moved, r, s)) => {
                c = moved;
                radii = r;
                now = s;
            }
            None => break,
        }
    }
    Ellipsoid::new(c, rotation, radii)
}

/// Fits the skeleton and its ellipsoids to a body. `given` joints (index into [`JOINTS`],
/// position) replace the placed ones; when all seventeen are given, the body need not be in
/// a T- or A-pose.
pub fn fit_body(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    given: &[(usize, Vec3)],
) -> Result<BodyFit, FitError> {
    let (_, h) = check_size(positions, triangles)?;
    let mut placed = [true; 17];
    for &(j, _) in given {
        if j < 17 {
            placed[j] = false;
        }
    }
    let mut joints = if placed.iter().any(|&p| p) {
        place_joints(positions, triangles)?
    } else {
        Joints {
            positions: [Vec3::ZERO; 17],
            tips: Tips {
                head: Vec3::ZERO,
                fingers: [Vec3::ZERO; 2],
                toes: [Vec3::ZERO; 2],
            },
        }
    };
    for &(j, p) in given {
        if j < 17 {
            joints.positions[j] = p;
        }
    }
    if !given.is_empty() {
        joints.tips = find_tips(positions, &joints.positions);
    }
    for (j, (name, parent)) in JOINTS.iter().enumerate() {
        if let Some(parent) = parent.and_then(joint_index) {
            let p = joints.positions[j];
            if p.distance(joints.positions[parent]) < 1e-3 {
                return Err(FitError::Coincident {
                    joint: name,
                    parent: JOINTS[parent].0,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                });
            }
        }
    }

    let skin = Skin {
        positions,
        sample: (0..positions.len() as u32)
            .step_by(positions.len().div_ceil(FIT_VERTICES).max(1))
            .collect(),
        grid: InsideGrid::new(positions, triangles, h),
        sphere: sphere_points(),
    };
    let mut bone = bones(&joints, h);
    let segment = segment(positions, triangles, &mut bone);
    let mut ellipsoids = Vec::with_capacity(19);
    for (j, b) in bone.iter().enumerate() {
        let fit: Vec<u32> = (0..positions.len() as u32)
            .filter(|&i| segment[i as usize] == j as u32)
            .collect();
        if fit.len() < 4 {
            return Err(FitError::EmptyBone { bone: JOINTS[j].0 });
        }
        let axis = (b.b - b.a).normalize_or(Vec3::Y);
        let central = j <= HEAD || j == PELVIS;
        // Across the bone: the torso keeps its width along X (the body is symmetric); a limb
        // takes its section's principal direction.
        let across = if central {
            (Vec3::X - axis * Vec3::X.dot(axis)).normalize_or(Vec3::X)
        } else {
            principal_across(positions, &fit, b.a, axis)
        };
        let depth = across.cross(axis).normalize();
        let frame = Mat3::from_cols(across, axis, depth);
        let local: Vec<Vec3> = fit
            .iter()
            .map(|&i| frame.transpose() * (positions[i as usize] - b.a))
            .collect();
        let mut ys: Vec<f32> = local.iter().map(|q| q.y).collect();
        let (mut lo, mut hi) = (percentile(&mut ys, 0.02), percentile(&mut ys, 0.98));
        // A bone between two joints spans them, so that neighbouring ellipsoids meet at the
        // joint (a sparse mesh may have few vertices near either end).
        let bone_len = (b.b - b.a).length();
        if !matches!(
            JOINTS[j].0,
            "head" | "hand_l" | "hand_r" | "foot_l" | "foot_r"
        ) {
            lo = lo.min(0.05 * bone_len);
            hi = hi.max(0.95 * bone_len);
        }
        // Mid-range, not the mean: meshes are denser at the face and hands than elsewhere.
        let mut xs: Vec<f32> = local.iter().map(|q| q.x).collect();
        let mut zs: Vec<f32> = local.iter().map(|q| q.z).collect();
        // A limb's joints are centred in it, so its bone runs down the middle; the torso's
        // joints sit on the midline, which a belly or buttocks can leave off-centre.
        let (cx, cz) = if central {
            (
                0.5 * (percentile(&mut xs, 0.03) + percentile(&mut xs, 0.97)),
                0.5 * (percentile(&mut zs, 0.03) + percentile(&mut zs, 0.97)),
            )
        } else {
            (0.0, 0.0)
        };
        let mut xs: Vec<f32> = local.iter().map(|q| (q.x - cx).abs()).collect();
        let mut zs: Vec<f32> = local.iter().map(|q| (q.z - cz).abs()).collect();
        let shape = Vec3::new(
            percentile(&mut xs, 0.9).max(0.005),
            ((hi - lo) * 0.5).max(0.005),
            percentile(&mut zs, 0.9).max(0.005),
        );
        let center = b.a + frame * Vec3::new(cx, 0.5 * (lo + hi), cz);
        let e = fit_ellipsoid(&skin, &fit, center, frame, shape, 24);
        ellipsoids.push(measured(JOINTS[j].0.to_string(), j, e, positions, &fit));
    }
    for (s, side, name) in [(LEFT, 1.0f32, "shoulder_l"), (RIGHT, -1.0, "shoulder_r")] {
        let sh = joints.positions[s];
        let mid = joints.positions[CHEST].x;
        let fit: Vec<u32> = (0..positions.len() as u32)
            .filter(|&i| {
                let p = positions[i as usize];
                let l = segment[i as usize] as usize;
                (l == CHEST || l == NECK || l == s)
                    && p.distance(sh) < 0.07 * h
                    && p.y > sh.y - 0.02 * h
                    && (p.x - mid) * side > 0.04 * h
            })
            .collect();
        if fit.len() < 8 {
            continue;
        }
        let (lo, hi) = fit.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &i| (lo.min(positions[i as usize]), hi.max(positions[i as usize])),
        );
        let center = 0.5 * (lo + hi) - Vec3::Y * 0.25 * (hi.y - lo.y);
        let shape = 0.5 * (hi - lo);
        let e = fit_ellipsoid(&skin, &fit, center, Mat3::IDENTITY, shape, 24);
        ellipsoids.push(measured(name.to_string(), CHEST, e, positions, &fit));
    }

    cover(&skin, &segment, h, &mut ellipsoids);

    let rest: Vec<Ellipsoid> = ellipsoids.iter().map(|e| e.ellipsoid).collect();
    let mut near = 0usize;
    let mut inside = 0usize;
    for p in positions {
        let p = Vec3A::from(*p);
        let d = union_distance(&rest, p);
        if d.abs() <= 0.01 {
            near += 1;
        }
        if d < -INSIDE_TOLERANCE_M {
            inside += 1;
        }
    }
    Ok(BodyFit {
        joints,
        placed,
        ellipsoids,
        segment,
        within_1cm: near as f32 / positions.len() as f32,
        inside,
    })
}

/// The least exact signed distance from `p` to any of `es` (negative inside one). An
/// ellipsoid is measured only if its bounding sphere could beat the best so far: the exact
/// distance is at least the distance to the centre less the largest radius.
pub fn union_distance(es: &[Ellipsoid], p: Vec3A) -> f32 {
    let mut best = f32::INFINITY;
    for e in es {
        if p.distance(e.center) - e.radii.max_element() < best {
            best = best.min(e.exact_distance(p));
        }
    }
    best
}

/// Distance from `p` to the surface of the union of `es` (its depth, inside one).
fn union_gap(es: &[FittedEllipsoid], p: Vec3) -> f32 {
    es.iter()
        .map(|e| e.ellipsoid.fast_distance(p.into()))
        .fold(f32::INFINITY, f32::min)
        .abs()
}

/// Adds ellipsoids where the skin lies farther than [`NEAR_M`] from the ones there are, as
/// many as [`EXTRA_ELLIPSOIDS`]: each round takes the far vertex with the most far vertices
/// around it, fits an ellipsoid inside the skin to those (in the frame of their bone's first
/// ellipsoid, carried by that bone), and keeps it when it brings enough of them near. The
/// rounds stop when few vertices are far or no region gains.
fn cover(skin: &Skin, segment: &[u32], h: f32, ellipsoids: &mut Vec<FittedEllipsoid>) {
    let positions = skin.positions;
    let n = positions.len();
    let scales = [0.06 * h, 0.04 * h, 0.025 * h, 0.015 * h];
    let mut scale = 0;
    let min_gain = (n / 400).max(4);
    let mut far: Vec<bool> = positions
        .iter()
        .map(|p| union_gap(ellipsoids, *p) > NEAR_M)
        .collect();
    let mut tried = vec![false; n];
    let mut added = vec![0u32; JOINTS.len()];
    for _ in 0..EXTRA_ELLIPSOIDS * 4 {
        if added.iter().sum::<u32>() as usize >= EXTRA_ELLIPSOIDS {
            break;
        }
        let open: Vec<u32> = (0..n as u32)
            .filter(|&i| far[i as usize] && !tried[i as usize])
            .collect();
        if open.len() < min_gain {
            // Everything far has been tried at this size: smaller regions next.
            scale += 1;
            if scale == scales.len() {
                break;
            }
            tried.fill(false);
            continue;
        }
        let reach = scales[scale];
        // Seeds: an even sample of the far vertices; the one with the most far around it.
        let far_all: Vec<u32> = (0..n as u32).filter(|&i| far[i as usize]).collect();
        // Counted on even samples of both, so a fine mesh costs no more than a coarse one.
        let stride = open.len().div_ceil(64).max(1);
        let count_stride = far_all.len().div_ceil(2000).max(1);
        let Some(seed) = open.iter().step_by(stride).copied().max_by_key(|&s| {
            let p = positions[s as usize];
            far_all
                .iter()
                .step_by(count_stride)
                .filter(|&&j| positions[j as usize].distance_squared(p) < reach * reach)
                .count()
        }) else {
            break;
        };
        let sp = positions[seed as usize];
        let cluster: Vec<u32> = far_all
            .iter()
            .copied()
            .filter(|&j| positions[j as usize].distance(sp) < reach)
            .collect();
        for &j in &cluster {
            tried[j as usize] = true;
        }
        if cluster.len() < min_gain {
            continue;
        }
        let mut votes = [0u32; 17];
        for &j in &cluster {
            votes[segment[j as usize] as usize] += 1;
        }
        let bone = (0..17).max_by_key(|&b| votes[b]).unwrap_or(0);
        let frame = Mat3::from_quat(ellipsoids[bone].ellipsoid.rotation);
        let local: Vec<Vec3> = cluster
            .iter()
            .map(|&j| frame.transpose() * positions[j as usize])
            .collect();
        let (lo, hi) = local.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), q| (lo.min(*q), hi.max(*q)),
        );
        let shape = (0.5 * (hi - lo)).max(Vec3::splat(0.01));
        let center = frame * (0.5 * (lo + hi));
        let e = fit_ellipsoid(skin, &cluster, center, frame, shape, 6);
        let near_now: Vec<u32> = far_all
            .iter()
            .copied()
            .filter(|&j| e.fast_distance(positions[j as usize].into()).abs() <= NEAR_M)
            .collect();
        if near_now.len() < min_gain {
            continue;
        }
        for &j in &near_now {
            far[j as usize] = false;
        }
        added[bone] += 1;
        let name = format!("{}_{}", JOINTS[bone].0, added[bone] + 1);
        ellipsoids.push(measured(name, bone, e, positions, &cluster));
    }
}

/// The principal direction of a limb's section: of the vertices projected across `axis`.
fn principal_across(positions: &[Vec3], fit: &[u32], origin: Vec3, axis: Vec3) -> Vec3 {
    let u = axis.any_orthonormal_vector();
    let w = axis.cross(u);
    let pts: Vec<Vec2> = fit
        .iter()
        .map(|&i| {
            let d = positions[i as usize] - origin;
            Vec2::new(d.dot(u), d.dot(w))
        })
        .collect();
    let n = pts.len().max(1) as f32;
    let m = pts.iter().copied().sum::<Vec2>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0f32, 0.0f32, 0.0f32);
    for p in &pts {
        let d = *p - m;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = (u * angle.cos() + w * angle.sin()).normalize_or(u);
    // Point it towards +X (or +Z) so that left and right fits mirror each other.
    if dir.x.abs() > 0.3 {
        dir * dir.x.signum()
    } else {
        dir * if dir.z < 0.0 { -1.0 } else { 1.0 }
    }
}

fn measured(
    name: String,
    joint: usize,
    e: Ellipsoid,
    positions: &[Vec3],
    fit: &[u32],
) -> FittedEllipsoid {
    let (mut sum, mut max) = (0.0f32, 0.0f32);
    for &i in fit {
        let d = e.exact_distance(positions[i as usize].into()).abs();
        sum += d;
        max = max.max(d);
    }
    FittedEllipsoid {
        name,
        joint,
        ellipsoid: e,
        vertices: fit.len(),
        mean_m: sum / fit.len().max(1) as f32,
        max_m: max,
    }
}

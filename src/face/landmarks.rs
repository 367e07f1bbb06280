//! Landmark tracks from real face trackers (the 68-point iBUG layout of OpenFace and dlib,
//! MediaPipe's 478 points), turned into the paper's feature-point track: each layout's
//! points mapped to MPEG-4 feature points, the head's motion removed, the face scaled onto
//! the mask, tracker jitter filtered and the frames resampled to the face's rate.
//!
//! Steps, in order:
//! 1. Frames the tracker lost (`valid` false) are left out; the track's time is kept, so
//!    the resampling bridges them by interpolation (and holds the nearest good frame
//!    before the first and after the last).
//! 2. Head pose: each good frame is aligned to the first good one (the neutral) on the
//!    layout's stable points (eye corners, nose bridge and base), rigidly for metric 3D
//!    tracks and with a scale for image-space ones (the face's size in the image changes as
//!    the head nears the camera).
//! 3. Feature points: each MPEG-4 point is one landmark or the mean of a few (a lid's
//!    middle from its two middle landmarks).
//! 4. Onto the mask: one similarity (rotation, translation, uniform scale) takes the
//!    neutral's stable feature points onto the mask's, and is applied to every frame.
//! 5. Jitter: a one-euro filter (Casiez et al. 2012) run forward and then backward over
//!    each coordinate, so it adds no lag (the track is filtered as a whole, not live).
//! 6. Resampling to the output rate by linear interpolation in time.
//!
//! Coordinates in are in the face frame's orientation (+x the face's own left, +y up, +z
//! out of the face), in any unit; the parsers in `scene::landmarks` turn each tracker's
//! camera or image space into it.

use glam::{DMat3, DQuat, DVec3, Vec3};

use super::fdp::FpId;
use super::sim::Track;

/// A landmark layout: how many points a frame has and what each one marks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// The 68 points of the iBUG 300-W annotation (OpenFace 2.0, dlib, menpo): 0–16 the jaw
    /// line from the face's right to its left, 17–21 and 22–26 the right and left brows,
    /// 27–30 the nose bridge down to the tip, 31–35 the nose base, 36–41 and 42–47 the
    /// right and left eyes, 48–59 the outer lips, 60–67 the inner lips.
    Ibug68,
    /// MediaPipe Face Landmarker: the 468 points of the canonical face mesh, plus the ten
    /// iris points (468–472 the right iris, 473–477 the left, the centre first) when given.
    MediaPipe,
}

/// One MPEG-4 feature point as the mean of some landmarks of a layout.
#[derive(Clone, Copy, Debug)]
pub struct PointMap {
    pub fp: FpId,
    /// Landmark indices averaged.
    pub landmarks: &'static [u16],
}

const fn m(group: u8, index: u8, landmarks: &'static [u16]) -> PointMap {
    PointMap {
        fp: FpId::new(group, index),
        landmarks,
    }
}

/// iBUG 68 → MPEG-4. Left and right are the face's own, as in MPEG-4 (iBUG's points 0–7,
/// 17–21, 36–41, 48 are on the face's right). The chin boss (2.10), cheeks (5.x), ears (10.x)
/// and hairline (11.x) have no iBUG point: the face keeps its own there. Nor have the
/// pupils (the eye's landmarks move with the lids, not the gaze): the eyes keep still.
pub const IBUG68_POINTS: &[PointMap] = &[
    m(2, 1, &[8]),      // bottom of the chin: menton
    m(2, 2, &[62]),     // upper inner lip, middle
    m(2, 3, &[66]),     // lower inner lip, middle
    m(2, 4, &[64]),     // inner lip, left corner
    m(2, 5, &[60]),     // inner lip, right corner
    m(2, 6, &[63]),     // upper inner lip, left of middle
    m(2, 7, &[61]),     // upper inner lip, right of middle
    m(2, 8, &[65]),     // lower inner lip, left of middle
    m(2, 9, &[67]),     // lower inner lip, right of middle
    m(2, 11, &[10]),    // left of the chin
    m(2, 12, &[6]),     // right of the chin
    m(2, 13, &[13]),    // left jaw angle
    m(2, 14, &[3]),     // right jaw angle
    m(3, 1, &[43, 44]), // left upper eyelid, middle
    m(3, 2, &[37, 38]), // right upper eyelid, middle
    m(3, 3, &[46, 47]), // left lower eyelid, middle
    m(3, 4, &[40, 41]), // right lower eyelid, middle
    m(3, 7, &[45]),     // left eye, outer corner
    m(3, 8, &[36]),     // right eye, outer corner
    m(3, 9, &[46]),     // left lower eyelid, outer
    m(3, 10, &[41]),    // right lower eyelid, outer
    m(3, 11, &[42]),    // left eye, inner corner
    m(3, 12, &[39]),    // right eye, inner corner
    m(3, 13, &[44]),    // left upper eyelid, outer
    m(3, 14, &[37]),    // right upper eyelid, outer
    m(4, 1, &[22]),     // left brow, inner
    m(4, 2, &[21]),     // right brow, inner
    m(4, 3, &[24]),     // left brow, middle
    m(4, 4, &[19]),     // right brow, middle
    m(4, 5, &[26]),     // left brow, outer
    m(4, 6, &[17]),     // right brow, outer
    m(8, 1, &[51]),     // upper outer lip, middle
    m(8, 2, &[57]),     // lower outer lip, middle
    m(8, 3, &[54]),     // outer lip, left corner
    m(8, 4, &[48]),     // outer lip, right corner
    m(8, 5, &[53]),     // upper outer lip, left of middle
    m(8, 6, &[49]),     // upper outer lip, right of middle
    m(8, 7, &[55, 56]), // lower outer lip, left of middle
    m(8, 8, &[58, 59]), // lower outer lip, right of middle
    m(8, 9, &[52]),     // left peak of the upper lip
    m(8, 10, &[50]),    // right peak of the upper lip
    m(9, 1, &[35]),     // left nostril wing
    m(9, 2, &[31]),     // right nostril wing
    m(9, 3, &[30]),     // nose tip
    m(9, 4, &[34]),     // left nostril, bottom
    m(9, 5, &[32]),     // right nostril, bottom
    m(9, 12, &[27]),    // top of the nose bridge
    m(9, 15, &[33]),    // below the nose
];

/// MediaPipe → MPEG-4, by the canonical face mesh's vertex numbers (its left and right are
/// the face's own: landmark 263, the left eye's outer corner, lies at +x). The pupils (the
/// gaze) need the iris points (468, 473); a track without them does not move the eyes.
pub const MEDIAPIPE_POINTS: &[PointMap] = &[
    m(2, 1, &[152]),  // bottom of the chin
    m(2, 2, &[13]),   // upper inner lip, middle
    m(2, 3, &[14]),   // lower inner lip, middle
    m(2, 4, &[308]),  // inner lip, left corner
    m(2, 5, &[78]),   // inner lip, right corner
    m(2, 6, &[311]),  // upper inner lip, left of middle
    m(2, 7, &[81]),   // upper inner lip, right of middle
    m(2, 8, &[402]),  // lower inner lip, left of middle
    m(2, 9, &[178]),  // lower inner lip, right of middle
    m(2, 10, &[199]), // chin boss
    m(2, 11, &[400]), // left of the chin
    m(2, 12, &[176]), // right of the chin
    m(2, 13, &[397]), // left jaw angle
    m(2, 14, &[172]), // right jaw angle
    m(3, 1, &[386]),  // left upper eyelid, middle
    m(3, 2, &[159]),  // right upper eyelid, middle
    m(3, 3, &[374]),  // left lower eyelid, middle
    m(3, 4, &[145]),  // right lower eyelid, middle
    m(3, 7, &[263]),  // left eye, outer corner
    m(3, 8, &[33]),   // right eye, outer corner
    m(3, 9, &[373]),  // left lower eyelid, outer
    m(3, 10, &[144]), // right lower eyelid, outer
    m(3, 11, &[362]), // left eye, inner corner
    m(3, 12, &[133]), // right eye, inner corner
    m(3, 13, &[387]), // left upper eyelid, outer
    m(3, 14, &[160]), // right upper eyelid, outer
    m(4, 1, &[336]),  // left brow, inner
    m(4, 2, &[107]),  // right brow, inner
    m(4, 3, &[334]),  // left brow, middle
    m(4, 4, &[105]),  // right brow, middle
    m(4, 5, &[300]),  // left brow, outer
    m(4, 6, &[70]),   // right brow, outer
    m(5, 1, &[425]),  // left cheek
    m(5, 2, &[205]),  // right cheek
    m(5, 3, &[345]),  // left cheekbone
    m(5, 4, &[116]),  // right cheekbone
    m(8, 1, &[0]),    // upper outer lip, middle
    m(8, 2, &[17]),   // lower outer lip, middle
    m(8, 3, &[291]),  // outer lip, left corner
    m(8, 4, &[61]),   // outer lip, right corner
    m(8, 5, &[270]),  // upper outer lip, left of middle
    m(8, 6, &[40]),   // upper outer lip, right of middle
    m(8, 7, &[314]),  // lower outer lip, left of middle
    m(8, 8, &[84]),   // lower outer lip, right of middle
    m(8, 9, &[267]),  // left peak of the upper lip
    m(8, 10, &[37]),  // right peak of the upper lip
    m(9, 1, &[358]),  // left nostril wing
    m(9, 2, &[129]),  // right nostril wing
    m(9, 3, &[4]),    // nose tip
    m(9, 4, &[294]),  // left nostril, bottom
    m(9, 5, &[64]),   // right nostril, bottom
    m(9, 12, &[168]), // top of the nose bridge
    m(9, 15, &[2]),   // below the nose
    m(11, 1, &[10]),  // middle of the hairline
];

/// The pupils from MediaPipe's iris centres (478-point tracks only).
pub const MEDIAPIPE_IRIS_POINTS: &[PointMap] = &[m(3, 5, &[473]), m(3, 6, &[468])];

/// Landmarks that move with the skull, not with expression: the head's pose is found on
/// these.
pub const IBUG68_STABLE: &[u16] = &[0, 16, 27, 28, 29, 30, 31, 33, 35, 36, 39, 42, 45];
/// MediaPipe's stable landmarks (eye corners, nose bridge and base, the face's sides).
pub const MEDIAPIPE_STABLE: &[u16] = &[33, 133, 263, 362, 168, 6, 4, 1, 98, 327, 2, 234, 454];
/// Feature points that move with the skull: the track is put onto the mask on these.
pub const STABLE_POINTS: &[FpId] = &[
    FpId::new(3, 7),
    FpId::new(3, 8),
    FpId::new(3, 11),
    FpId::new(3, 12),
    FpId::new(9, 3),
    FpId::new(9, 12),
    FpId::new(9, 15),
    FpId::new(9, 1),
    FpId::new(9, 2),
];

impl Layout {
    /// The fewest landmarks a frame of this layout has.
    pub fn min_points(self) -> usize {
        match self {
            Layout::Ibug68 => 68,
            Layout::MediaPipe => 468,
        }
    }

    /// The most landmarks a frame of this layout has.
    pub fn max_points(self) -> usize {
        match self {
            Layout::Ibug68 => 68,
            Layout::MediaPipe => 478,
        }
    }

    /// The feature points a frame of `points` landmarks gives.
    pub fn point_map(self, points: usize) -> Vec<PointMap> {
        match self {
            Layout::Ibug68 => IBUG68_POINTS.to_vec(),
            Layout::MediaPipe => {
                let mut v = MEDIAPIPE_POINTS.to_vec();
                if points >= 478 {
                    v.extend_from_slice(MEDIAPIPE_IRIS_POINTS);
                }
                v
            }
        }
    }

    /// The stable landmarks.
    pub fn stable(self) -> &'static [u16] {
        match self {
            Layout::Ibug68 => IBUG68_STABLE,
            Layout::MediaPipe => MEDIAPIPE_STABLE,
        }
    }

    /// Every landmark a track of `points` landmarks is read for (feature points and the
    /// stable ones), sorted, each once.
    pub fn used(self, points: usize) -> Vec<u16> {
        let mut v: Vec<u16> = self
            .point_map(points)
            .iter()
            .flat_map(|p| p.landmarks.iter().copied())
            .chain(self.stable().iter().copied())
            .filter(|&l| (l as usize) < points)
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// A tracker's landmarks over time, in the face frame's orientation (see the module docs).
#[derive(Clone, Debug)]
pub struct LandmarkTrack {
    pub layout: Layout,
    /// How many landmarks the tracker gave a frame (the layout's count, or MediaPipe's
    /// 468 without the irises).
    pub count: usize,
    /// Which of the layout's landmarks each frame keeps, in the order it keeps them (the
    /// ones [`Layout::used`] names: a track need not hold the points nothing reads).
    pub kept: Vec<u16>,
    /// Seconds, increasing.
    pub times: Vec<f64>,
    /// Per frame, the kept landmarks' positions, in `kept`'s order.
    pub frames: Vec<Vec<Vec3>>,
    /// Per frame, whether the tracker found the face (success, confidence).
    pub valid: Vec<bool>,
    /// Whether the coordinates are metric 3D (OpenFace's camera space): the head's pose is
    /// then rigid. Image-space landmarks (pixels, normalised) are aligned with a scale.
    pub metric: bool,
}

/// How a landmark track is turned into a feature-point track.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackOptions {
    /// The one-euro filter's cutoff at rest, hertz: jitter above it is removed.
    pub min_cutoff_hz: f64,
    /// How fast the cutoff rises with speed, hertz per (mask metre per second).
    pub beta: f64,
    /// Cutoff of the speed estimate the filter adapts on, hertz.
    pub d_cutoff_hz: f64,
    /// Frames per second of the track made.
    pub fps: f32,
}

/// Gentle by default: ±0.5 mm of frame-to-frame jitter at 30 fps comes out as ±0.1 mm,
/// and lip motion is followed within 0.1 mm at 1 Hz and 0.3 mm at 3 Hz (4 mm strokes).
impl Default for TrackOptions {
    fn default() -> Self {
        Self {
            min_cutoff_hz: 6.0,
            beta: 400.0,
            d_cutoff_hz: 3.0,
            fps: 60.0,
        }
    }
}

/// The rotation, uniform scale and translation `p ↦ s R p + t` that best takes `from` onto
/// `to` in least squares (Horn's quaternion method); `scale` false keeps `s` = 1. `None`
/// when the points are too few or degenerate (all in one place).
pub fn similarity(from: &[DVec3], to: &[DVec3], scale: bool) -> Option<(DQuat, f64, DVec3)> {
    let n = from.len().min(to.len());
    if n < 3 {
        return None;
    }
    let cf = from[..n].iter().copied().sum::<DVec3>() / n as f64;
    let ct = to[..n].iter().copied().sum::<DVec3>() / n as f64;
    let mut s = DMat3::ZERO;
    let mut var = 0.0;
    for (a, b) in from[..n].iter().zip(&to[..n]) {
        let a = *a - cf;
        let b = *b - ct;
        var += a.length_squared();
        s += DMat3::from_cols(a * b.x, a * b.y, a * b.z);
    }
    if var.is_nan() || var <= 1e-30 {
        return None;
    }
    // s[i][j] = Σ a_i b_j; Horn's symmetric 4×4 matrix, whose top eigenvector is the
    // rotation (w, x, y, z).
    let e = |i: usize, j: usize| s.col(j)[i];
    let (sxx, sxy, sxz) = (e(0, 0), e(0, 1), e(0, 2));
    let (syx, syy, syz) = (e(1, 0), e(1, 1), e(1, 2));
    let (szx, szy, szz) = (e(2, 0), e(2, 1), e(2, 2));
    let k = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = top_eigenvector(k)?;
    let r = DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize();
    let s = if scale {
        let mut num = 0.0;
        for (a, b) in from[..n].iter().zip(&to[..n]) {
            num += (*b - ct).dot(r * (*a - cf));
        }
        let s = num / var;
        if !(s.is_finite() && s > 0.0) {
            return None;
        }
        s
    } else {
        1.0
    };
    Some((r, s, ct - r * cf * s))
}

/// The eigenvector of the largest eigenvalue of a symmetric 4×4 matrix (cyclic Jacobi).
fn top_eigenvector(mut a: [[f64; 4]; 4]) -> Option<[f64; 4]> {
    let mut v = [[0.0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..64 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        if off < 1e-24 {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum().max(0.0).mul_add(2.0, -1.0)
                    / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                for (k, (apk, aqk)) in rp.iter().zip(&rq).enumerate() {
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let best = (0..4).max_by(|&i, &j| a[i][i].total_cmp(&a[j][j]))?;
    let out = [v[0][best], v[1][best], v[2][best], v[3][best]];
    out.iter().all(|x| x.is_finite()).then_some(out)
}

/// One-euro filter over samples at `times` (seconds), forward then backward.
pub fn one_euro_both_ways(times: &[f64], x: &mut [f64], o: &TrackOptions) {
    one_euro(times, x, o, false);
    one_euro(times, x, o, true);
}

fn one_euro(times: &[f64], x: &mut [f64], o: &TrackOptions, backward: bool) {
    let n = x.len().min(times.len());
    if n < 2 {
        return;
    }
    let alpha = |cutoff: f64, dt: f64| {
        let tau = 1.0 / (std::f64::consts::TAU * cutoff.max(1e-6));
        1.0 / (1.0 + tau / dt)
    };
    let idx = |k: usize| if backward { n - 1 - k } else { k };
    let mut prev = x[idx(0)];
    let mut dprev = 0.0;
    for k in 1..n {
        let (i, j) = (idx(k), idx(k - 1));
        let dt = (times[i] - times[j]).abs();
        if dt.is_nan() || dt <= 0.0 {
            x[i] = prev;
            continue;
        }
        let d = (x[i] - prev) / dt;
        dprev += alpha(o.d_cutoff_hz, dt) * (d - dprev);
        let cutoff = o.min_cutoff_hz + o.beta * dprev.abs();
        prev += alpha(cutoff, dt) * (x[i] - prev);
        x[i] = prev;
    }
}

/// The feature-point track of a landmark track (see the module docs), put onto the mask
/// whose neutral feature points are `neutral`. `None` when no frame is valid or the
/// frames' stable points are degenerate (all in one place).
pub fn to_track(lt: &LandmarkTrack, neutral: &[(FpId, Vec3)], o: &TrackOptions) -> Option<Track> {
    let good: Vec<usize> = (0..lt.frames.len())
        .filter(|&f| lt.valid.get(f).copied().unwrap_or(false))
        .collect();
    let &first = good.first()?;
    // Where each of the layout's landmarks is kept in a frame.
    let slot = |l: u16| lt.kept.iter().position(|&k| k == l);
    let map: Vec<(FpId, Vec<usize>)> = lt
        .layout
        .point_map(lt.count)
        .into_iter()
        .filter_map(|p| {
            let at: Option<Vec<usize>> = p.landmarks.iter().map(|&l| slot(l)).collect();
            Some((p.fp, at?))
        })
        .collect();
    let stable: Vec<usize> = lt.layout.stable().iter().filter_map(|&l| slot(l)).collect();
    let count = lt.kept.len();
    let d = |p: Vec3| p.as_dvec3();
    let reference: Vec<DVec3> = stable.iter().map(|&l| d(lt.frames[first][l])).collect();
    // 1–3: pose removed, feature points taken.
    let mut times = Vec::with_capacity(good.len());
    let mut fps_frames: Vec<Vec<DVec3>> = Vec::with_capacity(good.len());
    for &f in &good {
        let frame = &lt.frames[f];
        if frame.len() != count {
            continue;
        }
        let here: Vec<DVec3> = stable.iter().map(|&l| d(frame[l])).collect();
        // A frame whose stable points are degenerate is as good as lost.
        let Some((r, s, t)) = similarity(&here, &reference, !lt.metric) else {
            continue;
        };
        let aligned = |p: Vec3| r * d(p) * s + t;
        times.push(lt.times[f]);
        fps_frames.push(
            map.iter()
                .map(|(_, at)| {
                    at.iter().map(|&l| aligned(frame[l])).sum::<DVec3>() / at.len() as f64
                })
                .collect(),
        );
    }
    if fps_frames.is_empty() {
        return None;
    }
    // 4: onto the mask, on the stable feature points both have.
    let mut from = Vec::new();
    let mut to = Vec::new();
    for id in STABLE_POINTS {
        let (Some(k), Some((_, q))) = (
            map.iter().position(|p| p.0 == *id),
            neutral.iter().find(|(n, _)| n == id),
        ) else {
            continue;
        };
        from.push(fps_frames[0][k]);
        to.push(d(*q));
    }
    let (r, s, t) = similarity(&from, &to, true)?;
    for frame in &mut fps_frames {
        for p in frame.iter_mut() {
            *p = r * *p * s + t;
        }
    }
    // 5: jitter.
    let mut column = vec![0.0; fps_frames.len()];
    for k in 0..map.len() {
        for axis in 0..3 {
            for (c, f) in column.iter_mut().zip(&fps_frames) {
                *c = f[k][axis];
            }
            one_euro_both_ways(&times, &mut column, o);
            for (c, f) in column.iter().zip(fps_frames.iter_mut()) {
                f[k][axis] = *c;
            }
        }
    }
    // 6: resampled over the whole track's time, lost frames bridged.
    let (&t0, &t1) = (lt.times.first()?, lt.times.last()?);
    let fps = f64::from(o.fps.max(1.0));
    let frames_out = ((t1 - t0) * fps).floor() as usize + 1;
    let mut frames = Vec::with_capacity(frames_out);
    let mut j = 0;
    for k in 0..frames_out {
        let t = t0 + k as f64 / fps;
        while j + 1 < times.len() && times[j + 1] <= t {
            j += 1;
        }
        let frame: Vec<Vec3> = if t <= times[0] || j + 1 >= times.len() {
            let at = if t <= times[0] { 0 } else { times.len() - 1 };
            fps_frames[at].iter().map(|p| p.as_vec3()).collect()
        } else {
            let (ta, tb) = (times[j], times[j + 1]);
            let w = if tb > ta { (t - ta) / (tb - ta) } else { 0.0 };
            fps_frames[j]
                .iter()
                .zip(&fps_frames[j + 1])
                .map(|(a, b)| (*a + (*b - *a) * w).as_vec3())
                .collect()
        };
        frames.push(frame);
    }
    Some(Track {
        head: Vec::new(),
        fps: o.fps,
        points: map.iter().map(|p| p.0).collect(),
        frames,
    })
}

/// A track for a mask that keeps its own shape (a speaker's fitted head): each point's
/// motion from the track's first frame, turned and scaled by the similarity that takes the
/// track's neutral stable points onto the mask's, added to the mask's own neutral point.
/// Frame 0 is then the mask's neutral exactly. Points the mask lacks are left out; without
/// three stable points in common the motion is only moved, not turned or scaled.
pub fn retarget(track: &Track, neutral: &[(FpId, Vec3)]) -> Track {
    let Some(first) = track.frames.first() else {
        return track.clone();
    };
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for id in STABLE_POINTS {
        if let (Some(k), Some((_, q))) = (
            track.points.iter().position(|p| p == id),
            neutral.iter().find(|(n, _)| n == id),
        ) {
            from.push(first[k].as_dvec3());
            to.push(q.as_dvec3());
        }
    }
    let (r, s, _) = similarity(&from, &to, true).unwrap_or((DQuat::IDENTITY, 1.0, DVec3::ZERO));
    let keep: Vec<(usize, Vec3)> = track
        .points
        .iter()
        .enumerate()
        .filter_map(|(k, id)| neutral.iter().find(|(n, _)| n == id).map(|(_, q)| (k, *q)))
        .collect();
    Track {
        head: track.head.clone(),
        fps: track.fps,
        points: keep.iter().map(|&(k, _)| track.points[k]).collect(),
        frames: track
            .frames
            .iter()
            .map(|f| {
                keep.iter()
                    .map(|&(k, q)| {
                        let d = f[k].as_dvec3() - first[k].as_dvec3();
                        (q.as_dvec3() + r * d * s).as_vec3()
                    })
                    .collect()
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn similarity_recovers_a_known_transform() {
        let pts: Vec<DVec3> = (0..7)
            .map(|i| {
                let f = i as f64;
                DVec3::new(f.sin(), (2.0 * f).cos(), 0.3 * f - 1.0)
            })
            .collect();
        let r = DQuat::from_euler(glam::EulerRot::YXZ, 0.5, -0.3, 0.2);
        let (s, t) = (1.7, DVec3::new(0.1, -2.0, 3.0));
        let moved: Vec<DVec3> = pts.iter().map(|p| r * *p * s + t).collect();
        // Rotations compared by what they do (an angle near 0 from acos is too coarse).
        let same = |a: DQuat, b: DQuat| {
            [DVec3::X, DVec3::Y, DVec3::Z]
                .iter()
                .all(|v| (a * *v - b * *v).length() < 1e-9)
        };
        let (r2, s2, t2) = similarity(&pts, &moved, true).unwrap();
        assert!((s2 - s).abs() < 1e-9);
        assert!(same(r2, r));
        assert!((t2 - t).length() < 1e-9);
        let (r3, s3, _) = similarity(&pts, &moved, false).unwrap();
        assert_eq!(s3, 1.0);
        assert!(same(r3, r));
        // Half-turns are found too.
        let half = DQuat::from_rotation_x(std::f64::consts::PI);
        let flipped: Vec<DVec3> = pts.iter().map(|p| half * *p).collect();
        let (r4, _, _) = similarity(&pts, &flipped, false).unwrap();
        assert!(same(r4, half));
        assert!(similarity(&pts[..2], &moved[..2], true).is_none());
        assert!(similarity(&[DVec3::ONE; 4], &[DVec3::ZERO; 4], true).is_none());
    }

    #[test]
    fn the_filter_removes_jitter_without_lag() {
        let times: Vec<f64> = (0..300).map(|k| k as f64 / 30.0).collect();
        let clean: Vec<f64> = times
            .iter()
            .map(|t| 0.005 * (std::f64::consts::TAU * t).sin())
            .collect();
        // ±0.5 mm of alternating jitter.
        let mut x: Vec<f64> = clean
            .iter()
            .enumerate()
            .map(|(k, c)| c + if k % 2 == 0 { 5e-4 } else { -5e-4 })
            .collect();
        one_euro_both_ways(&times, &mut x, &TrackOptions::default());
        let worst = x[10..290]
            .iter()
            .zip(&clean[10..290])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Jitter and motion together: within 0.3 mm of the clean 1 Hz motion.
        assert!(worst < 3e-4, "{worst}");
        // A 3 Hz stroke of 4 mm, as lips make, sampled at 30 fps, is followed within 0.3 mm.
        let stroke: Vec<f64> = times
            .iter()
            .map(|t| 0.004 * (3.0 * std::f64::consts::TAU * t).sin())
            .collect();
        let mut y = stroke.clone();
        one_euro_both_ways(&times, &mut y, &TrackOptions::default());
        let worst = y[10..290]
            .iter()
            .zip(&stroke[10..290])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 3e-4, "{worst}");
    }
}

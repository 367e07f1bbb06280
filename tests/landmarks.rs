#![allow(clippy::unwrap_used)]
//! Face tracks from real trackers: OpenFace, MediaPipe and iBUG files written here from a
//! known moving face (expressions, a head turning 30°, lost and dropped frames, 30 and
//! 25 fps), read back as the face's 60 Hz feature-point track, and compared with the known
//! motion after pose removal; and each malformed file refused at its line and column.

use std::f64::consts::TAU;
use std::path::Path;

use drape::face::fdp::FpId;
use drape::face::landmarks::{similarity, Layout, PointMap, STABLE_POINTS};
use drape::scene::landmarks::{load_track, TrackFormat};
use drape::scene::{self, FsSource};
use glam::{DQuat, DVec3, Vec3};

fn neutral() -> Vec<(FpId, Vec3)> {
    let s = scene::load_scene(
        &FsSource,
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/face.ron"),
    )
    .unwrap();
    s.face.unwrap().model.neutral()
}

/// A speaker's face in its own frame (metres, +x its left, +y up, +z out): every landmark
/// of `layout` at rest, and where expression moves it at time `t`.
struct Speaker {
    layout: Layout,
    rest: Vec<DVec3>,
}

impl Speaker {
    fn map(&self) -> Vec<PointMap> {
        self.layout.point_map(self.rest.len())
    }

    /// The 68 iBUG points: each feature point's landmarks around the mask's neutral point
    /// (scaled 1.1: the speaker is bigger than the mask), the rest on a shell around it.
    fn ibug(neutral: &[(FpId, Vec3)]) -> Self {
        let mut rest = vec![None; 68];
        for pm in drape::face::landmarks::IBUG68_POINTS {
            let Some((_, q)) = neutral.iter().find(|(id, _)| *id == pm.fp) else {
                continue;
            };
            let c = q.as_dvec3() * 1.1;
            let n = pm.landmarks.len();
            for (k, &l) in pm.landmarks.iter().enumerate() {
                if rest[l as usize].is_some() {
                    continue;
                }
                // Spread around the point so their mean is the point.
                let a = TAU * k as f64 / n as f64;
                let off = if n == 1 {
                    DVec3::ZERO
                } else {
                    DVec3::new(a.cos(), a.sin(), 0.0) * 0.004
                };
                rest[l as usize] = Some(c + off);
            }
        }
        let rest = rest
            .into_iter()
            .enumerate()
            .map(|(k, p)| {
                p.unwrap_or_else(|| {
                    let a = k as f64 * 0.7;
                    DVec3::new(
                        0.07 * a.cos(),
                        0.08 * (1.3 * a).sin(),
                        0.03 + 0.01 * a.sin(),
                    )
                })
            })
            .collect();
        Self {
            layout: Layout::Ibug68,
            rest,
        }
    }

    /// MediaPipe's canonical face (the real mesh, centimetres), in metres.
    fn mediapipe() -> Self {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/fixtures/realdata/mediapipe_canonical_face_468.obj"),
        )
        .unwrap();
        let rest: Vec<DVec3> = text
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|l| {
                let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                DVec3::new(v[0], v[1], v[2]) * 0.01
            })
            .collect();
        assert_eq!(rest.len(), 468);
        Self {
            layout: Layout::MediaPipe,
            rest,
        }
    }

    /// Jaw opening, a smile and a blink, each smooth and slow enough to sample at 25 fps.
    /// Of MediaPipe's 468 only the landmarks that give feature points move.
    fn at(&self, t: f64) -> Vec<DVec3> {
        let jaw = 0.008 * (1.0 - (TAU * 0.6 * t).cos()) / 2.0;
        let smile = 0.004 * (TAU * 0.3 * t).sin().powi(2);
        let blink = 0.003 * (-((t - 1.5) / 0.15).powi(2)).exp();
        let (lower, corners, lids): (&[u16], &[u16], &[u16]) = match self.layout {
            Layout::Ibug68 => (
                &[6, 7, 8, 9, 10, 55, 56, 57, 58, 59, 65, 66, 67],
                &[48, 54, 60, 64],
                &[37, 38, 43, 44],
            ),
            Layout::MediaPipe => (
                &[14, 17, 84, 314, 178, 402, 152, 176, 400, 199],
                &[61, 291, 78, 308],
                &[159, 386, 160, 387],
            ),
        };
        let mut p = self.rest.clone();
        for &l in lower {
            p[l as usize] += DVec3::new(0.0, -jaw, -0.3 * jaw);
        }
        // The corners of the mouth go down half as far as the lower lip when the jaw opens.
        for &l in corners {
            let side = p[l as usize].x.signum();
            p[l as usize] += DVec3::new(side * smile, 0.5 * smile - 0.5 * jaw, -0.15 * jaw);
        }
        for &l in lids {
            p[l as usize].y -= blink;
        }
        p
    }

    /// The head's pose at `t`: turning to 30° and back, nodding a little, moving.
    fn pose(t: f64) -> (DQuat, DVec3) {
        let yaw = 30f64.to_radians() * (TAU * 0.25 * t).sin();
        let pitch = 8f64.to_radians() * (TAU * 0.4 * t).sin();
        let r = DQuat::from_rotation_y(yaw) * DQuat::from_rotation_x(pitch);
        (r, DVec3::new(0.02 * t, 0.01 * (TAU * 0.2 * t).sin(), 0.0))
    }

    /// Each feature point at `t` (no head motion), as the map makes it.
    fn points_at(&self, t: f64) -> Vec<(FpId, DVec3)> {
        let p = self.at(t);
        self.map()
            .iter()
            .map(|pm| {
                let sum: DVec3 = pm.landmarks.iter().map(|&l| p[l as usize]).sum();
                (pm.fp, sum / pm.landmarks.len() as f64)
            })
            .collect()
    }
}

/// Checks a track read from a file against the speaker's known motion over `seconds`:
/// every feature point within `tol` metres at every 60 Hz frame, once put onto the mask the
/// way the reader does (on the stable points of the neutral).
fn check(
    track: &drape::face::Track,
    speaker: &Speaker,
    neutral: &[(FpId, Vec3)],
    seconds: f64,
    tol: f64,
) {
    assert_eq!(track.fps, 60.0);
    assert_eq!(track.len(), (seconds * 60.0).floor() as usize + 1);
    let rest = speaker.points_at(0.0);
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for id in STABLE_POINTS {
        if let (Some((_, a)), Some((_, b))) = (
            rest.iter().find(|(i, _)| i == id),
            neutral.iter().find(|(i, _)| i == id),
        ) {
            from.push(*a);
            to.push(b.as_dvec3());
        }
    }
    let (r, s, t) = similarity(&from, &to, true).unwrap();
    let mut worst = (0.0, FpId::new(0, 0), 0);
    for (k, frame) in track.frames.iter().enumerate() {
        let want = speaker.points_at(k as f64 / 60.0);
        for (id, got) in track.points.iter().zip(frame) {
            let (_, w) = want.iter().find(|(i, _)| i == id).unwrap();
            let d = (r * *w * s + t - got.as_dvec3()).length();
            if d > worst.0 {
                worst = (d, *id, k);
            }
        }
    }
    eprintln!(
        "worst {:.3} mm at {} in frame {} of {}",
        worst.0 * 1000.0,
        worst.1,
        worst.2,
        track.len()
    );
    assert!(
        worst.0 < tol,
        "{} mm off at {} in frame {}",
        worst.0 * 1000.0,
        worst.1,
        worst.2
    );
}

/// Plays `track` on the generic face: at no frame may the mask crease more than 35° across
/// an edge from its neutral or turn a triangle past 60°.
fn assert_unfolded(track: &drape::face::Track, what: &str) {
    let s = scene::load_scene(
        &FsSource,
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/face.ron"),
    )
    .unwrap();
    let face = s.face.unwrap();
    if let Ok(dir) = std::env::var("DRAPE_DUMP_TRACKS") {
        let name = what.replace(' ', "_");
        std::fs::write(
            Path::new(&dir).join(format!("{name}.csv")),
            drape::scene::face::write_track(track),
        )
        .unwrap();
    }
    let mut sim = drape::face::FaceSim::new(&face.model, face.params.clone(), track.clone());
    let mut worst = (0.0f32, 0);
    for frame in 1..track.len() {
        sim.step();
        let fold = sim.fold();
        assert_eq!(fold.turned, 0, "{what}: a triangle turned at frame {frame}");
        if fold.max_fold_deg > worst.0 {
            worst = (fold.max_fold_deg, frame);
        }
    }
    eprintln!("{what}: largest fold {:.1}° at frame {}", worst.0, worst.1);
    assert!(
        worst.0 <= 35.0,
        "{what}: {:.1}° at frame {}",
        worst.0,
        worst.1
    );
}

/// An OpenFace CSV of the speaker at `fps` for `seconds`: 3D landmarks in millimetres in
/// camera space, 60 cm in front of the camera, with frames lost by the tracker (success 0,
/// zeros), a frame of low confidence and frames missing (dropped by the video).
fn openface(speaker: &Speaker, fps: f64, seconds: f64) -> String {
    let mut cols = vec![
        "frame".to_string(),
        "face_id".into(),
        "timestamp".into(),
        "confidence".into(),
        "success".into(),
    ];
    for g in [
        "gaze_0_x", "gaze_0_y", "gaze_0_z", "pose_Tx", "pose_Ty", "pose_Tz", "pose_Rx", "pose_Ry",
        "pose_Rz",
    ] {
        cols.push(g.into());
    }
    for a in ["x", "y", "X", "Y", "Z"] {
        for i in 0..68 {
            cols.push(format!("{a}_{i}"));
        }
    }
    cols.push("AU01_r".into());
    let mut out = cols.join(", ") + "\n";
    let frames = (seconds * fps).round() as usize;
    for f in 0..=frames {
        let t = f as f64 / fps;
        if f % 37 == 20 {
            continue; // dropped
        }
        let lost = f % 29 == 11;
        let conf = if f % 31 == 17 { 0.3 } else { 0.97 };
        let (r, tr) = Speaker::pose(t);
        let cam: Vec<DVec3> = speaker
            .at(t)
            .iter()
            .map(|p| {
                let q = r * *p + tr;
                DVec3::new(q.x, -q.y, 0.6 - q.z) * 1000.0
            })
            .collect();
        let mut row = vec![
            (f + 1).to_string(),
            "0".into(),
            format!("{t:.3}"),
            format!("{conf}"),
            if lost { "0" } else { "1" }.into(),
        ];
        row.extend(std::iter::repeat_n("0.1".to_string(), 9));
        for a in 0..5 {
            for p in &cam {
                let v = if lost {
                    0.0
                } else {
                    match a {
                        0 => 320.0 + p.x,
                        1 => 240.0 + p.y,
                        2 => p.x,
                        3 => p.y,
                        _ => p.z,
                    }
                };
                row.push(format!("{v:.4}"));
            }
        }
        row.push("0.5".into());
        out += &(row.join(", ") + "\n");
    }
    out
}

#[test]
fn openface_tracks_at_30_and_25_fps_give_the_known_motion_within_a_millimetre() {
    let neutral = neutral();
    let speaker = Speaker::ibug(&neutral);
    for fps in [30.0, 25.0] {
        let text = openface(&speaker, fps, 4.0);
        let path = Path::new("face_openface.csv");
        assert_eq!(TrackFormat::of(path, &text), TrackFormat::OpenFace);
        let (track, format, warnings) = load_track(path, &text, &neutral, 60.0).unwrap();
        assert_eq!(format, TrackFormat::OpenFace);
        assert!(warnings.is_empty(), "{warnings:?}");
        // Every mapped point of iBUG's layout: no cheeks, ears, hairline or chin boss.
        assert_eq!(
            track.points.len(),
            drape::face::landmarks::IBUG68_POINTS.len()
        );
        assert!(!track.points.contains(&FpId::new(5, 1)));
        check(&track, &speaker, &neutral, 4.0, 0.001);
        assert_unfolded(&track, &format!("OpenFace at {fps} fps"));
    }
}

#[test]
fn openface_rows_of_a_second_face_are_skipped_with_a_warning() {
    let neutral = neutral();
    let speaker = Speaker::ibug(&neutral);
    let text = openface(&speaker, 30.0, 1.0);
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    // A second face in the same frames, somewhere else in the picture.
    let extra: Vec<String> = lines[1..]
        .iter()
        .map(|l| l.replacen(", 0, ", ", 1, ", 1).replace("0.97", "0.99"))
        .collect();
    lines.extend(extra);
    let text = lines.join("\n");
    let (track, _, warnings) = load_track(Path::new("two.csv"), &text, &neutral, 60.0).unwrap();
    assert_eq!(warnings.len(), 1);
    assert!(
        warnings[0].message.contains("rows of other faces"),
        "{}",
        warnings[0]
    );
    check(&track, &speaker, &neutral, 1.0, 0.001);
}

/// A MediaPipe CSV of the speaker: weak perspective into a 1280×720 image, the face nearer
/// and farther, frames with no face (empty fields) and one of low presence.
fn mediapipe(speaker: &Speaker, fps: f64, seconds: f64) -> String {
    let (w, h) = (1280.0, 720.0);
    let mut out = format!(
        "# MediaPipe Face Landmarker, written by a script\n# image: {w}x{h}\ntimestamp_ms,presence"
    );
    for i in 0..468 {
        out += &format!(",x_{i},y_{i},z_{i}");
    }
    out += "\n";
    let frames = (seconds * fps).round() as usize;
    for f in 0..=frames {
        let t = f as f64 / fps;
        let (r, tr) = Speaker::pose(t);
        // Pixels per metre: the face comes nearer and goes back.
        let scale = 2500.0 * (1.0 + 0.15 * (TAU * 0.2 * t).sin());
        out += &format!("{:.1},{}", t * 1000.0, if f == 13 { 0.2 } else { 0.95 });
        if f % 23 == 9 {
            out += &",".repeat(468 * 3);
            out += "\n";
            continue;
        }
        for p in speaker.at(t) {
            let q = r * p + tr;
            let (px, py) = (w / 2.0 + q.x * scale, h / 2.0 - q.y * scale);
            out += &format!(",{:.6},{:.6},{:.6}", px / w, py / h, -q.z * scale / w);
        }
        out += "\n";
    }
    out
}

#[test]
fn mediapipe_tracks_give_the_known_motion_within_a_millimetre() {
    let neutral = neutral();
    let speaker = Speaker::mediapipe();
    let text = mediapipe(&speaker, 30.0, 4.0);
    let path = Path::new("mp.csv");
    assert_eq!(TrackFormat::of(path, &text), TrackFormat::MediaPipe);
    let (track, _, _) = load_track(path, &text, &neutral, 60.0).unwrap();
    // Without the irises there is no gaze (no pupils); the cheeks are there.
    assert!(!track.points.contains(&FpId::new(3, 5)));
    assert!(track.points.contains(&FpId::new(5, 1)));
    check(&track, &speaker, &neutral, 4.0, 0.001);
    assert_unfolded(&track, "MediaPipe");
}

/// The speaker's neutral as a `.pts` file: image space (y down), 3D.
fn pts(speaker: &Speaker) -> String {
    let mut out = String::from("version: 1\nn_points:  68\n{\n");
    for p in &speaker.rest {
        out += &format!(
            "{:.3} {:.3} {:.3}\n",
            500.0 + p.x * 3000.0,
            400.0 - p.y * 3000.0,
            -p.z * 3000.0
        );
    }
    out + "}\n"
}

#[test]
fn an_ibug_pts_neutral_gives_the_speakers_proportions_on_the_mask() {
    let neutral = neutral();
    let speaker = Speaker::ibug(&neutral);
    let text = pts(&speaker);
    let (track, format, _) = load_track(Path::new("neutral.pts"), &text, &neutral, 60.0).unwrap();
    assert_eq!(format, TrackFormat::Pts);
    assert_eq!(track.len(), 1);
    check(&track, &speaker, &neutral, 0.0, 0.0005);
}

/// The speaker at `fps` for `seconds` as a folder of `.pts` files, one a frame, as 300-VW
/// writes them (`000001.pts`, …; pixels, y down; `three`: with depth), the head turning
/// and moving; every 23rd frame dropped (its number missing). Returns (name, text) pairs.
fn pts_frames(speaker: &Speaker, fps: f64, seconds: f64, three: bool) -> Vec<(String, String)> {
    let frames = (seconds * fps).round() as usize;
    let mut out = Vec::new();
    for f in 0..=frames {
        if f % 23 == 12 {
            continue;
        }
        let t = f as f64 / fps;
        let (r, tr) = Speaker::pose(t);
        let mut text = String::from("version: 1\nn_points:  68\n{\n");
        for p in speaker.at(t) {
            let q = r * p + tr;
            let (x, y) = (640.0 + q.x * 3000.0, 360.0 - q.y * 3000.0);
            text += &if three {
                format!("{x:.3} {y:.3} {:.3}\n", -q.z * 3000.0)
            } else {
                format!("{x:.3} {y:.3}\n")
            };
        }
        out.push((format!("{:06}.pts", f + 1), text + "}\n"));
    }
    out
}

fn pts_source(frames: &[(String, String)]) -> drape::scene::MemorySource {
    let mut src = drape::scene::MemorySource::new();
    for (name, text) in frames {
        src.insert(format!("clip/annot/{name}"), text.as_bytes());
    }
    // 300-VW keeps the video beside the annotations; other files in the folder are skipped.
    src.insert("clip/annot/notes.txt", "annotated by hand");
    src
}

#[test]
fn a_folder_of_pts_frames_at_30_fps_gives_the_known_motion_within_a_millimetre() {
    use drape::scene::landmarks::load_track_from;
    let neutral = neutral();
    let speaker = Speaker::ibug(&neutral);
    let frames = pts_frames(&speaker, 30.0, 3.0, true);
    let src = pts_source(&frames);
    let (track, format, warnings, files) =
        load_track_from(&src, Path::new("clip/annot"), &neutral, 60.0, Some(30.0)).unwrap();
    assert_eq!(format, TrackFormat::PtsFrames);
    assert!(warnings.is_empty());
    assert_eq!(files.len(), frames.len());
    assert_eq!(files[0], Path::new("clip/annot/000001.pts"));
    check(&track, &speaker, &neutral, 3.0, 0.001);
    assert_unfolded(&track, "pts frames");

    // Names in another order on disk are still played in frame order; names without
    // numbers are played in name order, one frame each.
    let mut reversed = frames.clone();
    reversed.reverse();
    let (again, ..) = load_track_from(
        &pts_source(&reversed),
        Path::new("clip/annot"),
        &neutral,
        60.0,
        Some(30.0),
    )
    .unwrap();
    assert_eq!(again.frames, track.frames);
}

#[test]
fn a_folder_of_2d_pts_frames_plays_the_face_in_the_image_plane() {
    use drape::scene::landmarks::load_track_from;
    let neutral = neutral();
    // Without the head's motion, the 2D landmarks give the expression's motion across the
    // image: the known motion's x and y within a millimetre.
    let speaker = Speaker::ibug(&neutral);
    let mut frames = Vec::new();
    for f in 0..=50usize {
        let t = f as f64 / 25.0;
        let mut text = String::from("version: 1\nn_points: 68\n{\n");
        for p in speaker.at(t) {
            text += &format!("{:.3} {:.3}\n", 640.0 + p.x * 3000.0, 360.0 - p.y * 3000.0);
        }
        frames.push((format!("frame_{f}.pts"), text + "}\n"));
    }
    let (track, ..) = load_track_from(
        &pts_source(&frames),
        Path::new("clip/annot"),
        &neutral,
        60.0,
        Some(25.0),
    )
    .unwrap();
    assert_eq!(track.len(), 121);
    let rest = speaker.points_at(0.0);
    let chin = FpId::new(2, 1);
    let k = track.points.iter().position(|id| *id == chin).unwrap();
    let (_, c0) = rest.iter().find(|(i, _)| *i == chin).unwrap();
    // The jaw's drop at 1/1.2 s (the cosine's peak), scaled onto the mask.
    let want = speaker.points_at(1.0 / 1.2);
    let (_, c1) = want.iter().find(|(i, _)| *i == chin).unwrap();
    let scale = {
        let n = |id: FpId| neutral.iter().find(|(i, _)| *i == id).unwrap().1.as_dvec3();
        let r = |id: FpId| rest.iter().find(|(i, _)| *i == id).unwrap().1;
        let (a, b) = (FpId::new(3, 12), FpId::new(3, 7));
        (n(a) - n(b)).truncate().length() / (r(a) - r(b)).truncate().length()
    };
    let got = (track.frames[50][k] - track.frames[0][k]).as_dvec3();
    let expected = (*c1 - *c0) * scale;
    assert!(
        (got.y - expected.y).abs() < 0.001 && (got.x - expected.x).abs() < 0.001,
        "chin moved {got:?}, expected {expected:?}"
    );
}

#[test]
fn malformed_pts_folders_are_refused_by_file_and_line() {
    use drape::scene::landmarks::load_track_from;
    let neutral = neutral();
    let speaker = Speaker::ibug(&neutral);
    let frames = pts_frames(&speaker, 30.0, 0.3, true);
    let load = |src: &drape::scene::MemorySource, fps: Option<f32>| {
        load_track_from(src, Path::new("clip/annot"), &neutral, 60.0, fps).unwrap_err()
    };
    // No rate for a folder.
    let e = load(&pts_source(&frames), None);
    assert_eq!(e.path, Path::new("clip/annot"));
    assert!(e.message.contains("`track_fps`"), "{e}");
    // A bad number in the fourth frame: that file, its line and column.
    let mut bad = frames.clone();
    let mut lines: Vec<String> = bad[3].1.lines().map(str::to_string).collect();
    lines[5] = "640.0 x 1".into();
    bad[3].1 = lines.join("\n") + "\n";
    let e = load(&pts_source(&bad), Some(30.0));
    assert_eq!(e.path, Path::new("clip/annot/000004.pts"));
    assert_eq!(at(&e), (Some(6), Some(7)), "{e}");
    // Two files of one frame.
    let mut twice = frames.clone();
    twice.push(("frame_000002.pts".into(), frames[1].1.clone()));
    let e = load(&pts_source(&twice), Some(30.0));
    assert!(e.message.contains("is frame 2 as"), "{e}");
    // A 2D frame among 3D ones.
    let mut mixed = frames.clone();
    let flat = pts_frames(&speaker, 30.0, 0.3, false);
    mixed[2].1 = flat[2].1.clone();
    let e = load(&pts_source(&mixed), Some(30.0));
    assert_eq!(e.path, Path::new("clip/annot/000003.pts"));
    assert_eq!(at(&e), (Some(4), Some(1)), "{e}");
    assert!(e.message.contains("has 2D points but"), "{e}");
    // No .pts files at all.
    let mut src = drape::scene::MemorySource::new();
    src.insert("clip/annot/readme.txt", "nothing");
    let e = load(&src, Some(30.0));
    assert!(e.message.contains("holds no .pts files"), "{e}");
    // A rate for a file.
    let mut src = drape::scene::MemorySource::new();
    src.insert("n.pts", pts(&speaker));
    let e = load_track_from(&src, Path::new("n.pts"), &neutral, 60.0, Some(30.0)).unwrap_err();
    assert!(e.message.contains("only for a folder"), "{e}");
    // Frame numbers hours apart: refused before anything is resampled.
    let mut far = frames.clone();
    far[4].0 = "099999999.pts".into();
    let e = load(&pts_source(&far), Some(30.0));
    assert!(e.message.contains("expected at most"), "{e}");
}

fn err(name: &str, text: &str) -> drape::scene::LoadError {
    load_track(Path::new(name), text, &neutral(), 60.0).unwrap_err()
}

fn at(e: &drape::scene::LoadError) -> (Option<usize>, Option<usize>) {
    (e.line, e.col)
}

#[test]
fn malformed_tracker_files_are_refused_at_their_line_and_column() {
    let neutral = neutral();
    let speaker = Speaker::ibug(&neutral);
    let good = openface(&speaker, 30.0, 0.5);
    let lines: Vec<&str> = good.lines().collect();

    // A bad number: the line and the column of the field.
    let row: Vec<&str> = lines[3].split(", ").collect();
    let mut bad = row.clone();
    bad[2] = "soon";
    let text = format!(
        "{}\n{}\n{}\n{}\n",
        lines[0],
        lines[1],
        lines[2],
        bad.join(", ")
    );
    let e = err("a.csv", &text);
    let col = bad[0].len() + bad[1].len() + 2 * 2 + 1;
    assert_eq!(at(&e), (Some(4), Some(col)), "{e}");
    assert!(e.message.contains("`soon` in column `timestamp`"), "{e}");

    // A row cut short.
    let short = lines[2].rsplit_once(", ").unwrap().0;
    let text = format!("{}\n{}\n{short}\n", lines[0], lines[1]);
    let e = err("a.csv", &text);
    assert_eq!(at(&e), (Some(3), Some(short.chars().count() + 1)), "{e}");
    assert!(
        e.message
            .contains("expected 355 columns, as the header has, found 354"),
        "{e}"
    );

    // Time going back.
    let text = format!("{}\n{}\n{}\n", lines[0], lines[2], lines[1]);
    let e = err("a.csv", &text);
    assert_eq!(e.line, Some(3));
    assert!(
        e.message
            .contains("does not come after the previous frame's"),
        "{e}"
    );

    // A header with X_0 … but Y_5 missing.
    let text = good.replacen(", Y_5,", ", Q_5,", 1);
    let e = err("a.csv", &text);
    assert_eq!(at(&e), (Some(1), Some(1)));
    assert!(e.message.contains("has `Y_0` but no `Y_5`"), "{e}");

    // No frame found the face.
    let text = good
        .lines()
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                l.to_string()
            } else {
                l.replacen(", 0.97, 1, ", ", 0.97, 0, ", 1)
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let e = err("a.csv", &text);
    assert!(e.message.contains("no frame found the face"), "{e}");

    // MediaPipe without the image size; with a bad one; frames without a rate.
    let mp = mediapipe(&Speaker::mediapipe(), 30.0, 0.2);
    let e = err("m.csv", &mp.replacen("# image: 1280x720\n", "", 1));
    assert_eq!(at(&e), (Some(2), Some(1)), "{e}");
    assert!(e.message.contains("no image size"), "{e}");
    let e = err(
        "m.csv",
        &mp.replacen("# image: 1280x720", "  # image: wide", 1),
    );
    assert_eq!(at(&e), (Some(2), Some(3)), "{e}");
    assert!(e.message.contains("image size `wide`"), "{e}");
    let e = err("m.csv", &mp.replacen("timestamp_ms,", "frame,", 1));
    assert!(e.message.contains("no `# fps: N` line"), "{e}");

    // iBUG .pts: the wrong count, a 69th point, a bad number, no closing brace.
    let p = pts(&speaker);
    let e = err("n.pts", &p.replacen("n_points:  68", "n_points:  67", 1));
    assert_eq!(at(&e), (Some(2), Some(1)), "{e}");
    assert!(e.message.contains("expected 68"), "{e}");
    let e = err("n.pts", &p.replacen("}\n", "1 2\n}\n", 1));
    assert_eq!(at(&e), (Some(72), Some(1)), "{e}");
    assert!(e.message.contains("a 69th point"), "{e}");
    let mut lines: Vec<String> = p.lines().map(str::to_string).collect();
    lines[9] = "  12.5 nan 3".into();
    let e = err("n.pts", &lines.join("\n"));
    assert_eq!(at(&e), (Some(10), Some(8)), "{e}");
    let e = err("n.pts", p.trim_end().trim_end_matches('}'));
    assert!(e.message.contains("ends after 68 points"), "{e}");
}

#[test]
fn a_scene_plays_an_openface_track_on_its_face() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let neutral = neutral();
    let dir = std::env::temp_dir().join(format!("drape-landmarks-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("speaker.csv"),
        openface(&Speaker::ibug(&neutral), 30.0, 2.0),
    )
    .unwrap();
    let text = std::fs::read_to_string(root.join("assets/scenes/face.ron")).unwrap();
    let scenes = root.join("assets/scenes");
    let text = text
        .replace("\"../", &format!("\"{}/../", scenes.display()))
        .replacen(
            &format!(
                "track: Some(\"{}/../face/hello.track.csv\")",
                scenes.display()
            ),
            &format!("track: Some(\"{}\")", dir.join("speaker.csv").display()),
            1,
        );
    assert!(text.contains("speaker.csv"));
    std::fs::write(dir.join("scene.ron"), &text).unwrap();
    let mut s = scene::load_scene(&FsSource, &dir.join("scene.ron")).unwrap();
    let f = s.world.face.as_ref().unwrap();
    assert!(f.sim.fit.converged, "{:?}", f.sim.fit);
    // The fitted mask has the speaker's feature points where the track starts them.
    assert!(f.sim.fit.max_point_error < 0.002, "{:?}", f.sim.fit);
    for _ in 0..120 {
        s.world.step();
    }
    let f = s.world.face.as_ref().unwrap();
    assert!(f.sim.pos.iter().all(|p| p.is_finite()));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_scene_plays_a_folder_of_pts_frames_at_its_rate() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let neutral = neutral();
    let dir = std::env::temp_dir().join(format!("drape-pts-frames-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("annot")).unwrap();
    let frames = pts_frames(&Speaker::ibug(&neutral), 30.0, 1.0, false);
    for (name, text) in &frames {
        std::fs::write(dir.join("annot").join(name), text).unwrap();
    }
    let text = std::fs::read_to_string(root.join("assets/scenes/face.ron")).unwrap();
    let scenes = root.join("assets/scenes");
    let text = text.replace("\"../", &format!("\"{}/../", scenes.display()));
    let old = format!(
        "track: Some(\"{}/../face/hello.track.csv\")",
        scenes.display()
    );
    assert!(text.contains(&old));
    let with = |track: &str| {
        std::fs::write(dir.join("scene.ron"), text.replacen(&old, track, 1)).unwrap();
        scene::load_scene(&FsSource, &dir.join("scene.ron"))
    };
    let s = with("track: Some(\"annot\"), track_fps: Some(30.0)").unwrap();
    let f = s.world.face.as_ref().unwrap();
    // One second at 30 fps, played at 60.
    assert_eq!(f.sim.track.len(), 61);
    assert!(s.files.iter().any(|p| p.ends_with("annot/000001.pts")));
    // Without its rate, the scene's line that names the folder.
    let e = with("track: Some(\"annot\")").err().unwrap();
    let line = text
        .lines()
        .position(|l| l.contains("hello.track.csv"))
        .unwrap()
        + 1;
    assert_eq!(e.line, Some(line), "{e}");
    assert!(
        e.message
            .contains("expected a track file, or a folder of .pts frames"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

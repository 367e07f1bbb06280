#![allow(clippy::unwrap_used)]
//! Bad face files, tracks and FAP files are errors at the exact line and column of the bad
//! value, quickly and without allocating what a number in the file asks for: FAP frame
//! counts and rates, track rows and coordinates, and every face parameter and number of a
//! face description.

use std::path::Path;
use std::time::{Duration, Instant};

use drape::face::model::limits;
use drape::face::FaceParams;
use drape::scene::face::{
    fap_to_track, load_face_with, parse_fap, parse_track, resampled_len, FapFile, MAX_FRAMES,
};
use drape::scene::{LoadError, MemorySource};
use glam::Vec3;

/// Each bad input must be refused this fast (they used to hang, abort or ask for 48 GB).
const QUICK: Duration = Duration::from_secs(1);

/// A track of `MAX_FRAMES` rows is 13 MB of real work (about half a second on one core),
/// so its refusal at the row past the bound gets more room on a loaded machine.
const BULK: Duration = Duration::from_secs(5);

/// Runs `f`, which must fail quickly, and checks the error's file, line, column and message.
fn expect(
    what: &str,
    limit: Duration,
    file: &str,
    f: impl FnOnce() -> Result<(), LoadError>,
    line: usize,
    col: Option<usize>,
    fragment: &str,
) {
    let start = Instant::now();
    let result = f();
    let took = start.elapsed();
    let e = match result {
        Ok(()) => panic!("{what}: accepted, expected an error containing `{fragment}`"),
        Err(e) => e,
    };
    assert!(took < limit, "{what}: took {took:?}");
    assert_eq!(e.path, Path::new(file), "{what}: {e}");
    assert_eq!(
        (e.line, e.col),
        (Some(line), col),
        "{what}: wrong position in `{e}`"
    );
    assert!(
        e.message.contains(fragment),
        "{what}: `{e}` lacks `{fragment}`"
    );
}

// ---------------------------------------------------------------------------------------
// FAP files

/// A mask line with the FAPs in `on` (1-based) switched on.
fn mask(on: &[usize]) -> String {
    (1..=68)
        .map(|k| if on.contains(&k) { "1" } else { "0" })
        .collect::<Vec<_>>()
        .join(" ")
}

/// `n` frames with every FAP masked out.
fn empty_frames(n: usize) -> String {
    (0..n).map(|k| format!("{}\n{k}\n", mask(&[]))).collect()
}

fn check_fap(text: &str, line: usize, col: Option<usize>, fragment: &str) {
    let what = format!("FAP {:?}", text.chars().take(60).collect::<String>());
    expect(
        &what,
        QUICK,
        "t.fap",
        || parse_fap(Path::new("t.fap"), text).map(|_| ()),
        line,
        col,
        fragment,
    );
}

#[test]
fn fap_headers_are_bounded_at_their_tokens() {
    let two = empty_frames(2);
    let cases: Vec<(String, usize, Option<usize>, &str)> = vec![
        // Frame counts: the count token is column 7.
        (
            "1 k 5 923372036854775807\n".into(),
            1,
            Some(7),
            "frame count 923372036854775807 is out of range",
        ),
        (
            "1 k 5 200000000\n".into(),
            1,
            Some(7),
            "expected from 1 to 1080000 frames",
        ),
        (
            "1 k 5 2000000000\n".into(),
            1,
            Some(7),
            "expected from 1 to 1080000 frames",
        ),
        (
            "1 k 5 18446744073709551616\n".into(),
            1,
            Some(7),
            "expected a whole number",
        ),
        ("1 k 5 -3\n".into(), 1, Some(7), "expected a whole number"),
        (
            format!("1 k 5 0\n{two}"),
            1,
            Some(7),
            "frame count 0 is out of range",
        ),
        // In range, but 1,079,999 s resampled to 60 Hz is far past 5 hours.
        (
            "1 k 1 1080000\n".into(),
            1,
            Some(7),
            "expected at most 18000 s",
        ),
        (
            "1 k 1 18001\n".into(),
            1,
            Some(7),
            "expected at most 18000 s",
        ),
        // Frame rates: the rate token is column 5.
        (
            format!("1 k 0.0001 2\n{two}"),
            1,
            Some(5),
            "expected a frame rate in frames per second from 1 to 1000",
        ),
        (format!("1 k 1e-30 2\n{two}"), 1, Some(5), "from 1 to 1000"),
        (format!("1 k 0 2\n{two}"), 1, Some(5), "from 1 to 1000"),
        (format!("1 k -25 2\n{two}"), 1, Some(5), "from 1 to 1000"),
        (format!("1 k 1001 2\n{two}"), 1, Some(5), "from 1 to 1000"),
        (format!("1 k NaN 2\n{two}"), 1, Some(5), "from 1 to 1000"),
        (format!("1 k inf 2\n{two}"), 1, Some(5), "from 1 to 1000"),
        (
            format!("1 k zero 2\n{two}"),
            1,
            Some(5),
            "frame rate `zero` is not a number",
        ),
        // Columns count from the raw line: leading blanks, comments above.
        (
            format!("   1 k 0.0001 2\n{two}"),
            1,
            Some(8),
            "from 1 to 1000",
        ),
        (
            "# a comment\n\n1 k 5 200000000 # frames\n".into(),
            3,
            Some(7),
            "out of range",
        ),
        // Field counts.
        ("2.1 t 25\n".into(), 1, Some(9), "found 3 fields"),
        ("2.1 t 25 2 extra\n".into(), 1, Some(12), "found 5 fields"),
    ];
    for (text, line, col, fragment) in cases {
        check_fap(&text, line, col, fragment);
    }
    // The shortest file is no error.
    let ok = parse_fap(Path::new("t.fap"), &format!("1 k 25 2\n{two}")).unwrap();
    assert_eq!(ok.frames.len(), 2);
}

#[test]
fn fap_frame_counts_must_match_the_frames_present() {
    let z = mask(&[]);
    let cases: Vec<(String, usize, Option<usize>, &str)> = vec![
        // Fewer frames: at the line where they run out.
        (
            format!("1 k 25 3\n{}", empty_frames(2)),
            5,
            Some(1),
            "the header (line 1) promises 3 frames but the file has 2",
        ),
        (
            format!("1 k 25 100000\n{}", empty_frames(2)),
            5,
            Some(1),
            "promises 100000 frames",
        ),
        // More frames: at the first frame too many.
        (
            format!("1 k 25 1\n{}", empty_frames(2)),
            4,
            Some(1),
            "promises 1 frames but the file has more",
        ),
        // A mask line without its values line.
        (
            format!("1 k 25 2\n{z}\n0\n{z}\n"),
            4,
            Some(136),
            "truncated",
        ),
    ];
    for (text, line, col, fragment) in cases {
        check_fap(&text, line, col, fragment);
    }
}

#[test]
fn fap_mask_and_value_lines_are_checked_at_their_fields() {
    let z = mask(&[]);
    let head = "1 k 25 1\n";
    let with_mask = |m: &str, v: &str| format!("{head}{m}\n{v}\n");
    let cases: Vec<(String, usize, Option<usize>, &str)> = vec![
        // 67 fields end at column 133; 69 put the extra at column 137.
        (
            with_mask(&z[2..], "0"),
            2,
            Some(134),
            "zeros and ones, found 67 fields",
        ),
        (
            with_mask(&format!("{z} 0"), "0"),
            2,
            Some(137),
            "found 69 fields",
        ),
        (
            with_mask(&z.replacen("0 0 0", "0 0 2", 1), "0"),
            2,
            Some(5),
            "mask field `2`: expected 0 or 1",
        ),
        (
            with_mask(&z.replacen("0", "x", 1), "0"),
            2,
            Some(1),
            "mask field `x`",
        ),
        // FAP 3 on: the frame number and one value.
        (
            with_mask(&mask(&[3]), "0"),
            3,
            Some(2),
            "1 values for the 1 masked FAPs, found 1 fields",
        ),
        (
            with_mask(&mask(&[3]), "0 1 2"),
            3,
            Some(5),
            "found 3 fields",
        ),
        (
            with_mask(&mask(&[3]), "0 x"),
            3,
            Some(3),
            "FAP 3 value `x` is not an integer",
        ),
        (
            with_mask(&mask(&[3]), "0 1.5"),
            3,
            Some(3),
            "not an integer",
        ),
        (
            with_mask(&mask(&[3]), "0 99999999999"),
            3,
            Some(3),
            "FAP 3 value",
        ),
        (
            with_mask(&mask(&[3]), "0 1000000"),
            3,
            Some(3),
            "from -100000 to 100000",
        ),
        (
            with_mask(&mask(&[3, 4]), "0   12    y"),
            3,
            Some(11),
            "FAP 4 value `y`",
        ),
        // FAP 1 takes four values, FAP 2 six: all must be integers.
        (
            with_mask(&mask(&[1]), "0 1 2 x 4"),
            3,
            Some(7),
            "FAP 1 value `x`",
        ),
        (
            with_mask(&mask(&[2, 3]), "0 1 2 3 4 5 6 x"),
            3,
            Some(15),
            "FAP 3 value `x`",
        ),
        // Frame numbers.
        (
            with_mask(&z, "a"),
            3,
            Some(1),
            "frame number `a` is not a whole number",
        ),
        (with_mask(&z, "5"), 3, Some(1), "frame number 5: expected 0"),
        (
            with_mask(&z, "5000000000"),
            3,
            Some(1),
            "frame number 5000000000: expected 0",
        ),
        (
            with_mask(&z, "  7 # comment"),
            3,
            Some(3),
            "frame number 7: expected 0",
        ),
    ];
    for (text, line, col, fragment) in cases {
        check_fap(&text, line, col, fragment);
    }
}

#[test]
fn huge_fap_lines_are_refused_without_splitting_them_whole() {
    let long = "0 ".repeat(5_000_000);
    check_fap(
        &format!("1 k 25 1\n{long}\n0\n"),
        2,
        Some(137),
        "found 5000000 fields",
    );
    check_fap(
        &format!("1 k 25 1\n{}\n0 5 {long}\n", mask(&[3])),
        3,
        Some(5),
        "found 5000002 fields",
    );
    check_fap(
        &format!("1 k 25 {long}\n"),
        1,
        Some(10),
        "found 5000003 fields",
    );
}

#[test]
fn resampling_is_bounded() {
    // What `parse_fap` accepts resamples within the bound...
    assert_eq!(resampled_len(100, 25.0, 60.0), Some(238));
    assert_eq!(resampled_len(MAX_FRAMES, 60.0, 60.0), Some(MAX_FRAMES));
    assert_eq!(resampled_len(18_000, 1.0, 60.0), Some(1_079_941));
    assert_eq!(resampled_len(18_001, 1.0, 60.0), None);
    assert_eq!(resampled_len(2, 1e-30, 60.0), None);
    assert_eq!(resampled_len(2, f32::NAN, 60.0), None);
    let start = Instant::now();
    let ok = parse_fap(
        Path::new("t.fap"),
        &format!("1 k 1000 {MAX_FRAMES}\n{}", empty_frames(3)),
    );
    assert!(ok.is_err() && start.elapsed() < QUICK);
    // ...and the conversion, which cannot fail, clamps whatever it is handed.
    let neutral = [(drape::face::fdp::JAW_CHIN, Vec3::ZERO)];
    let fapu = drape::face::fdp::Fapu {
        es: 1e-4,
        ens: 1e-4,
        mns: 1e-4,
        mw: 1e-4,
        irisd: 1e-4,
    };
    for fps in [1e-30, 0.0, -5.0, f32::NAN] {
        let f = FapFile {
            version: "1".into(),
            name: "k".into(),
            fps,
            frames: vec![vec![None; 68]; 2],
        };
        let t = fap_to_track(&f, &neutral, &fapu, 60.0);
        assert!((1..=MAX_FRAMES).contains(&t.frames.len()), "{fps} Hz");
    }
    let none = FapFile {
        version: "1".into(),
        name: "k".into(),
        fps: 25.0,
        frames: Vec::new(),
    };
    assert_eq!(fap_to_track(&none, &neutral, &fapu, 60.0).frames.len(), 1);
}

// ---------------------------------------------------------------------------------------
// Tracks

const HEAD: &str = "# fps: 60\nframe,fp,x,y,z\n";

fn check_track(text: &str, line: usize, col: Option<usize>, fragment: &str) {
    check_track_within(QUICK, text, line, col, fragment);
}

fn check_track_within(
    limit: Duration,
    text: &str,
    line: usize,
    col: Option<usize>,
    fragment: &str,
) {
    let what = format!("track {:?}", text.chars().take(60).collect::<String>());
    expect(
        &what,
        limit,
        "t.csv",
        || parse_track(Path::new("t.csv"), text, 60.0).map(|_| ()),
        line,
        col,
        fragment,
    );
}

#[test]
fn track_rows_are_checked_at_their_fields() {
    let row = |r: &str| format!("{HEAD}{r}\n");
    let cases: Vec<(String, usize, Option<usize>, &str)> = vec![
        (
            row("0,2.1,0,0"),
            3,
            Some(10),
            "expected 5 columns (frame, fp, x, y, z), found 4",
        ),
        (row("0,2.1,0,0,0,0"), 3, Some(13), "found 6"),
        (
            row("0,7.7,0,0,0"),
            3,
            Some(3),
            "unknown feature point `7.7`",
        ),
        (
            row("0,2.1,x,0,0"),
            3,
            Some(7),
            "coordinate `x` is not a finite number",
        ),
        (row("0,2.1,0,inf,0"), 3, Some(9), "not a finite number"),
        (row("0,2.1,0,0,NaN"), 3, Some(11), "not a finite number"),
        (row("0,2.1,0,0,1e39"), 3, Some(11), "from -10 to 10"),
        (
            row("0,2.1,0,0,11"),
            3,
            Some(11),
            "expected a face-space coordinate in metres from -10 to 10",
        ),
        (row("0,2.1,-10.5,0,0"), 3, Some(7), "from -10 to 10"),
        (row("0,2.1, 0, 0,20.5"), 3, Some(13), "`20.5`"),
        (row("  0 , 2.1 ,\t0 , é, 0"), 3, Some(17), "`é`"),
        (
            row("x,2.1,0,0,0"),
            3,
            Some(1),
            "frame `x` is not a whole number",
        ),
        (row("-1,2.1,0,0,0"), 3, Some(1), "not a whole number"),
        (
            row("18446744073709551616,2.1,0,0,0"),
            3,
            Some(1),
            "not a whole number",
        ),
        // Frame numbers that jump cannot make it allocate: they are out of order.
        (
            row("5000000000,2.1,0,0,0"),
            3,
            Some(1),
            "frame 5000000000 out of order: expected frame 0",
        ),
        (
            row("0,2.1,0,0,0\n5000000000,2.1,0,0,0"),
            4,
            Some(1),
            "expected frame 1",
        ),
        (
            row("0,2.1,0,0,0\n1,2.1,0,0,0\n0,2.1,0,0,0"),
            5,
            Some(1),
            "frame 0 out of order",
        ),
        (
            row("0,2.1,0,0,0\n0,2.1,0,0,0"),
            4,
            Some(3),
            "feature point 2.1 appears twice in frame 0",
        ),
        // A frame missing points is reported where the next frame (or the file) starts.
        (
            row("0,2.1,0,0,0\n0,2.2,0,0,0\n1,2.1,0,0,0\n2,2.1,0,0,0"),
            6,
            None,
            "frame 1 is missing feature points 2.2",
        ),
        (
            row("0,2.1,0,0,0\n0,2.2,0,0,0\n1,2.1,0,0,0"),
            5,
            None,
            "missing feature points 2.2",
        ),
        (
            row("0,2.1,0,0,0\n0,2.2,0,0,0\n1,2.2,0,0,0\n1,2.1,0,0,0"),
            6,
            None,
            "differently",
        ),
    ];
    for (text, line, col, fragment) in cases {
        check_track(&text, line, col, fragment);
    }
}

#[test]
fn track_headers_and_rates_are_checked_where_written() {
    let cases: Vec<(String, usize, Option<usize>, &str)> = vec![
        (
            "# fps: 1001\nframe,fp,x,y,z\n0,2.1,0,0,0\n".into(),
            1,
            Some(8),
            "frame rate 1001 is out of range: expected a frame rate in frames per second",
        ),
        (
            "#fps:NaN\nframe,fp,x,y,z\n0,2.1,0,0,0\n".into(),
            1,
            Some(6),
            "frame rate NaN",
        ),
        (
            "  #  fps:   1e-30\nframe,fp,x,y,z\n".into(),
            1,
            Some(13),
            "is out of range: expected a frame rate",
        ),
        (
            "# fps: sixty\nframe,fp,x,y,z\n".into(),
            1,
            Some(8),
            "frame rate `sixty`: expected `# fps: N`, such as `# fps: 60`",
        ),
        (
            "frame,fp,x,y,z\n0,2.1,0,0,0\n".into(),
            1,
            Some(1),
            "no `# fps:` line",
        ),
        (
            "# fps: 60\n  frame,fp,x,y\n0,2.1,0,0,0\n".into(),
            2,
            Some(3),
            "expected the header `frame,fp,x,y,z`",
        ),
        ("# fps: 60\n\n".into(), 2, Some(1), "ends before its header"),
        (HEAD.into(), 2, Some(1), "the track has no frames"),
        (
            format!("{HEAD}# only comments\n\n"),
            4,
            Some(1),
            "no frames",
        ),
    ];
    for (text, line, col, fragment) in cases {
        check_track(&text, line, col, fragment);
    }
}

#[test]
fn tracks_are_bounded_in_frames_and_line_length() {
    // One frame past the bound, a point a frame: refused at the frame that passes it.
    let mut text = String::from(HEAD);
    for k in 0..=MAX_FRAMES {
        text.push_str(&format!("{k},2.1,0,0,0\n"));
    }
    check_track_within(
        BULK,
        &text,
        MAX_FRAMES + 3,
        Some(1),
        "frame 1080000: expected at most 1080000 frames",
    );
    // A line of ten million fields costs six.
    let long = format!("{HEAD}0,2.1,0,0,0{}\n", ",0".repeat(10_000_000));
    check_track(&long, 3, Some(13), "found 10000005");
    // A huge token is shown shortened.
    let e = parse_track(
        Path::new("t.csv"),
        &format!("{HEAD}0,2.1,{},0,0\n", "y".repeat(1_000_000)),
        60.0,
    )
    .unwrap_err();
    assert_eq!((e.line, e.col), (Some(3), Some(7)));
    assert!(e.message.len() < 200, "{}", e.message.len());
}

// ---------------------------------------------------------------------------------------
// Face descriptions

const FACE: &str = "assets/face/face.ron";

/// The shipped face's files in memory under their real relative paths, with face.ron
/// replaced by `face_text`.
fn face_source(face_text: &str) -> MemorySource {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/face");
    let mut src = MemorySource::new();
    for name in ["mask.obj", "parts.obj", "skin.png"] {
        src.insert(
            format!("assets/face/{name}"),
            std::fs::read(dir.join(name)).unwrap(),
        );
    }
    src.insert(FACE, face_text);
    src
}

fn shipped_face() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(FACE)).unwrap()
}

/// 1-based line and column of byte `offset`.
fn position(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[start..].chars().count() + 1)
}

/// Applies `edits` (each replacing the first occurrence) to the shipped face; the one `|`
/// in a replacement marks where the error must be. Loads it from memory and checks.
fn check_face(edits: &[(&str, &str)], fragment: &str) {
    let mut text = shipped_face();
    let mut mark = None;
    for (from, to) in edits {
        let k = text
            .find(from)
            .unwrap_or_else(|| panic!("`{from}` not in face.ron"));
        text.replace_range(k..k + from.len(), to);
        if let Some(m) = to.find('|') {
            mark = Some(k + m);
        }
    }
    let mark = mark.unwrap_or_else(|| panic!("{edits:?}: no `|` marks the error"));
    text.remove(mark);
    let (line, col) = position(&text, mark);
    let src = face_source(&text);
    expect(
        &format!("face {edits:?}"),
        QUICK,
        FACE,
        || load_face_with(&src, Path::new(FACE), None).map(|_| ()),
        line,
        Some(col),
        fragment,
    );
}

#[test]
fn the_shipped_face_loads_from_memory() {
    let src = face_source(&shipped_face());
    let f = load_face_with(&src, Path::new(FACE), None).unwrap();
    assert_eq!(f.params, FaceParams::default());
    assert_eq!(f.params.check(), Ok(()));
}

#[test]
fn every_face_parameter_is_range_checked_where_written() {
    let cases: &[(&str, &str, &str)] = &[
        (
            "particle_mass: 0.025",
            "particle_mass: |0.0",
            "expected a particle mass in kg from 1e-5 to 10",
        ),
        (
            "particle_mass: 0.025",
            "particle_mass: |-1.0",
            "-1 is out of range",
        ),
        (
            "particle_mass: 0.025",
            "particle_mass: |11.0",
            "11 is out of range",
        ),
        (
            "particle_mass: 0.025",
            "particle_mass: |NaN",
            "NaN is out of range",
        ),
        (
            "particle_mass: 0.025",
            "particle_mass: |inf",
            "inf is out of range",
        ),
        (
            "stiffness: 6.0,\n        damping",
            "stiffness: |-1.0,\n        damping",
            "a stiffness in N/m from 0 to 100000",
        ),
        (
            "stiffness: 6.0,\n        damping",
            "stiffness: |1e6,\n        damping",
            "1e6 is out of range",
        ),
        (
            "damping: 0.11",
            "damping: |-0.1",
            "a damping in N·s/m from 0 to 10",
        ),
        ("damping: 0.11", "damping: |11.0", "from 0 to 10"),
        (
            "muscle_scale: 1.0",
            "muscle_scale: |-1.0",
            "a muscle stiffness factor from 0 to 100",
        ),
        ("muscle_scale: 1.0", "muscle_scale: |101.0", "from 0 to 100"),
        (
            "drag: 4.0",
            "drag: |-1.0",
            "a damping rate in 1/s from 0 to 100",
        ),
        ("drag: 4.0", "drag: |1e9", "from 0 to 100"),
        (
            "influence_radius: 0.032",
            "influence_radius: |0.0",
            "an influence radius in metres from 0.0001 to 1",
        ),
        (
            "influence_radius: 0.032",
            "influence_radius: |2.0",
            "from 0.0001 to 1",
        ),
        (
            "substeps: 1",
            "substeps: |0",
            "a whole number of substeps per frame from 1 to 256",
        ),
        ("substeps: 1", "substeps: |257", "from 1 to 256"),
        ("substeps: 1", "substeps: -|1", "-1 is out of range"),
        ("substeps: 1", "substeps: |4000000000", "from 1 to 256"),
        (
            "fit_steps: 8",
            "fit_steps: |0",
            "a whole number of fitting steps from 1 to 16",
        ),
        ("fit_steps: 8", "fit_steps: |17", "from 1 to 16"),
        (
            "fit_tolerance: 0.0002",
            "fit_tolerance: |1e-30",
            "a residual speed in m/s from 1e-7 to 1",
        ),
        (
            "fit_tolerance: 0.0002",
            "fit_tolerance: |0.0",
            "from 1e-7 to 1",
        ),
        (
            "fit_tolerance: 0.0002",
            "fit_tolerance: |2.0",
            "from 1e-7 to 1",
        ),
        (
            "fit_max_iterations: 3000",
            "fit_max_iterations: |4000000000",
            "a whole number of relaxation iterations per fitting step from 1 to 10000",
        ),
        (
            "fit_max_iterations: 3000",
            "fit_max_iterations: |5000000000",
            "from 1 to 10000",
        ),
        (
            "fit_max_iterations: 3000",
            "fit_max_iterations: |0",
            "from 1 to 10000",
        ),
        (
            "fit_max_iterations: 3000",
            "fit_max_iterations: |10001",
            "from 1 to 10000",
        ),
        (
            "collision_offset: 0.001",
            "collision_offset: |-0.001",
            "an offset in metres from 0 to 0.1",
        ),
        (
            "collision_offset: 0.001",
            "collision_offset: |0.2",
            "from 0 to 0.1",
        ),
    ];
    for (from, to, fragment) in cases {
        check_face(&[(from, to)], fragment);
    }
    // The hang that was: the first bad value in the file is named.
    check_face(
        &[
            ("fit_tolerance: 0.0002", "fit_tolerance: |1e-30"),
            ("fit_max_iterations: 3000", "fit_max_iterations: 4000000000"),
        ],
        "from 1e-7 to 1",
    );
    // Each in range, but too many iterations in all: at the field.
    check_face(
        &[
            ("fit_steps: 8", "fit_steps: 16"),
            ("fit_max_iterations: 3000", "|fit_max_iterations: 10000"),
        ],
        "160000 iterations: expected at most 100000",
    );
    check_face(
        &[("collision_offset: 0.001", "|colision_offset: 0.001")],
        "colision_offset",
    );
}

#[test]
fn the_fit_stays_within_its_budget() {
    let src = face_source(&shipped_face());
    let f = load_face_with(&src, Path::new(FACE), None).unwrap();
    let neutral = f.model.neutral();
    let track = drape::face::Track {
        fps: 60.0,
        points: neutral.iter().map(|p| p.0).collect(),
        frames: vec![neutral.iter().map(|p| p.1).collect()],
        head: Vec::new(),
    };
    // Parameters built in code are bounded too: the sim clamps what `check` refuses.
    let params = FaceParams {
        fit_steps: u32::MAX,
        fit_max_iterations: u32::MAX,
        fit_tolerance: 1e-30,
        ..FaceParams::default()
    };
    assert!(params.check().is_err());
    // The bound is on the work, not on the clock: a timed assertion failed on a loaded
    // machine (5.26 s against 5).
    let sim = drape::face::FaceSim::new(&f.model, params, track);
    assert!(sim.fit.iterations <= limits::FIT_ITERATION_BUDGET);
}

#[test]
fn face_numbers_and_indices_are_checked_where_written() {
    let cases: &[(&str, &str, &str)] = &[
        // Vertex indices past the 468-vertex mask, named where they are written.
        ("(\"2.1\", 152)", "(\"2.1\", |100000)", "vertex 100000 is out of range: expected a vertex of the 468-vertex mask, from 0 to 467"),
        ("(\"2.1\", 152)", "(\"2.1\", |468)", "vertex 468"),
        ("(\"2.1\", 152)", "(\"2.1\", -|1)", "vertex -1 is out of range"),
        ("(\"2.1\", 152)", "(\"2.1\", |99999999999)", "vertex 99999999999"),
        ("(11, \"8.1\")", "(|600, \"8.1\")", "vertex 600"),
        ("jaw_vertices: [\n        14,", "jaw_vertices: [\n        |9000,", "vertex 9000"),
        ("border: [\n        1,", "border: [\n        |182000,", "vertex 182000"),
        ("                273,", "                |1410,", "vertex 1410"),
        // Feature point ids.
        ("(\"2.1\", 152)", "(\"|7.7\", 12)", "unknown feature point `7.7`"),
        ("(\"2.1\", 152)", "(\"|chin\", 12)", "`chin` is not a feature point id"),
        ("(\"2.2\", 13)", "(\"|2.1\", 13)", "feature point `2.1` is listed twice"),
        ("(\"3.6\", Vec3", "(|\"3.7\", Vec3", "`3.7` also has a vertex"),
        ("(11, \"8.1\")", "(11, \"|8.44\")", "unknown feature point `8.44`"),
        ("head: Some(\"5.3\")", "head: Some(\"|5.33\")", "unknown feature point `5.33`"),
        // Positions, radii, rotations, directions.
        ("(\"3.5\", Vec3(0.0316, 0.01643, 0.07086))", "(\"3.5\", |Vec3(0.0316, 0.01643, 11.0))", "a face-space coordinate in metres from -10 to 10"),
        ("center: Vec3(0.0, 0.005, -0.005)", "center: |Vec3(0.0, 1e9, -0.005)", "from -10 to 10"),
        ("radii: Vec3(0.06412, 0.09218, 0.07775)", "radii: |Vec3(0.06412, 0.0, 0.07775)", "a semi-axis in metres from 0.0001 to 10"),
        ("radii: Vec3(0.06412, 0.09218, 0.07775)", "radii: |Vec3(0.06412, -1.0, 0.07775)", "semi-axis"),
        ("radii: Vec3(0.06412, 0.09218, 0.07775)", "radii: |Vec3(0.06412, 20.0, 0.07775)", "semi-axis"),
        ("radii: Vec3(0.02392, 0.01548, 0.02814)", "radii: |Vec3(NaN, 0.01548, 0.02814)", "semi-axis"),
        ("rotation: Quat(0.0, 0.0, 0.0, 1.0)", "rotation: |Quat(0.0, 0.0, 0.0, 0.0)", "a zero quaternion"),
        ("jaw_pivot: Vec3(0.0, -0.012, 0.008)", "jaw_pivot: |Vec3(0.0, -0.012, -12.0)", "from -10 to 10"),
        ("jaw_axis: Vec3(1.0, 0.0, 0.0)", "jaw_axis: |Vec3(0.0, 0.0, 0.0)", "not a direction"),
        // Muscles and parts.
        ("stiffness: 3.0", "stiffness: |-3.0", "a stiffness in N/m from 0 to 100000"),
        ("stiffness: 3.0", "stiffness: |1e12", "from 0 to 100000"),
        ("roughness: 0.2", "roughness: |2.0", "a fraction from 0 to 1"),
        ("color: (0.92, 0.92, 0.9)", "color: |(0.92, 5.0, 0.9)", "a linear RGB channel"),
        ("group: \"eye_l\"", "group: |\"eye_left\"", "has no group `eye_left`"),
        // Files it names.
        ("mask: \"mask.obj\"", "mask: |\"nose.obj\"", "cannot read file"),
    ];
    for (from, to, fragment) in cases {
        check_face(&[(from, to)], fragment);
    }
}

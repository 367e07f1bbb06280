//! A mutation fuzzer over every Drape loader, on stable Rust and with no extra crates.
//!
//! Run it for an hour:
//!
//! ```sh
//! cargo run --release --example fuzz -- --seconds 3600
//! ```
//!
//! CI's short pass (deterministic: the same `--seed` gives the same inputs and counts):
//!
//! ```sh
//! cargo run --release --example fuzz -- --execs 3000 --seed 1
//! ```
//!
//! Options:
//!
//! | option | meaning |
//! | --- | --- |
//! | `--seconds N` | stop after N seconds (default 60 when `--execs` is not given) |
//! | `--execs N` | stop after N executions, seeds included |
//! | `--seed S` | PRNG seed (default 1) |
//! | `--target NAME[,NAME…]` | only these targets (repeatable): `scene`, `scene_deps`, `skeleton`, `clip`, `behaviour_map`, `obj`, `face`, `track`, `fap`, `bvh`, `gltf`, `joints`, `wav` |
//! | `--corpus DIR` | extra seeds (named like `tests/fuzz/`), and where kept inputs are written |
//! | `--crashes DIR` | where failing inputs are saved (default `target/fuzz-crashes/`); the first input of each error without a line number goes to `DIR/noline/` (not a failure) |
//! | `--timeout-ms N` | deadline per input in the worker's CPU time (default 1000; wall time is capped at 30×); a missed deadline is retried once in a fresh worker with 4× the time before it counts as a hang |
//! | `--mem-mb N` | the worker's data limit (default 256) |
//! | `--steps N` | world steps after a scene loads (default 1: a loaded scene must also step) |
//! | `--max-len N` | largest input in bytes (default 1 MiB) |
//! | `--root DIR` | the project root holding `assets/` and `tests/fuzz/` |
//! | `--replay FILE` | run one saved input in this process and print what happened (`--target`, `--scene`, `--slot` or the `FILE.txt` written next to a saved input say how) |
//!
//! Targets and what each runs:
//!
//! - `scene`: a mutated scene file loaded with `load_scene`, every shipped file beside it in a
//!   `MemorySource` under its real path, so the whole load path runs; then `--steps` steps.
//! - `scene_deps`: a shipped scene loaded with one of the files it reads (skeleton, clip, an
//!   OBJ, a behaviour map, the face files, the track) mutated; the face's texture is also
//!   seeded as a JPEG.
//! - `skeleton` (`build_body`), `clip` (`build_clip` against the shipped skeleton), `obj`
//!   (`parse_obj`).
//! - `behaviour_map`: `load_behaviour_map` against the vertex count of the mesh the map
//!   belongs to (the blouse for inputs that do not say); `scene_deps` also runs maps inside
//!   their scenes.
//! - `face`: `face.ron` through `load_face_with`, then fitted to the sample track
//!   (`FaceSim::new`), as a scene does.
//! - `track` (`load_track`: Drape, OpenFace, MediaPipe and iBUG `.pts` tracks, seeded with
//!   the shipped tracks and a small file of each tracker's; a slot in a folder `annot` is
//!   one frame of a folder of `.pts` frames, read by `load_track_from`) and `fap` (`parse_fap`,
//!   `fap_to_track`), each then fitted.
//! - `bvh` (`parse_bvh`): seeded with a small BVH written here and the first frames of the
//!   two real BVH files in `tests/fixtures/realdata/` (their `Frames:` lines made to match).
//! - `gltf` (`load_gltf_skeleton`, then `load_gltf_motion`, the first and the last
//!   animation): seeded with a small glTF written here, as JSON with a base64 buffer and as
//!   a `.glb`.
//! - `wav` (`parse_wav`, then read as the viewer's device does and written back as
//!   `drape render` does): seeded with 8, 16 and 24-bit PCM, float, extensible and
//!   streamed files written here.
//!
//! Isolation: the fuzzer runs each input in a worker (this binary with `--worker`) that
//! reads inputs on stdin, runs the loader inside `catch_unwind` under a data limit
//! (`setrlimit`), and answers a status byte (ok, error, panic) with a short message. One
//! input is in flight at a time and the worker lives across inputs. A missed deadline, a
//! dead worker (abort, out of memory, signal) or a panic is a finding: the input is saved
//! with a `.txt` note (target, scene, slot, message, the mutations that made it), the worker
//! is restarted, and the run exits with code 1. Saved inputs are named like the regression
//! inputs in `tests/fuzz/` (`map_crash_…ron`), so one copied there becomes a regression
//! test of `tests/fuzz_regressions.rs`.
//!
//! Coverage proxy: an input is kept in the in-memory corpus when it gives a result not seen
//! before for its target: a new error (file name and the first 40 characters of the
//! message, digits stripped) or a new shape of success (counts in powers of two).

use std::collections::{BTreeMap, HashSet};
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use drape::scene::source::{decode_image, decode_text, normalize};
use drape::scene::{self, AssetSource, LoadError, MemorySource};

// ---------------------------------------------------------------------------------------
// Targets

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
enum Target {
    Scene,
    SceneDeps,
    Skeleton,
    Clip,
    BehaviourMap,
    Obj,
    Face,
    Track,
    Fap,
    Bvh,
    Gltf,
    Joints,
    Wav,
}

const TARGETS: [Target; 13] = [
    Target::Scene,
    Target::SceneDeps,
    Target::Skeleton,
    Target::Clip,
    Target::BehaviourMap,
    Target::Obj,
    Target::Face,
    Target::Track,
    Target::Fap,
    Target::Bvh,
    Target::Gltf,
    Target::Joints,
    Target::Wav,
];

/// Where a mutated scene goes: beside the shipped scenes, so their relative paths resolve.
const SCENE_SLOT: &str = "assets/scenes/fuzz.ron";
/// The mesh a behaviour map is checked against when its input does not say.
const MAP_MESH: &str = "assets/characters/default/blouse.obj";
/// Where a behaviour map input is read from.
const MAP_SLOT: &str = "fuzz/behaviour.map.ron";
/// The shipped face description; a mutated one replaces it so its mask and parts resolve.
const FACE_SLOT: &str = "assets/face/face.ron";
const SKELETON: &str = "assets/characters/default/skeleton.ron";
const TRACK: &str = "assets/face/hello.track.csv";
/// Where a joint-centre file (`drape fit --skeleton`) is read from.
const JOINTS_SLOT: &str = "fuzz/joints.json";
/// The real body `drape fit` is tried on, under the project root.
const REAL_BODY: &str = "tests/fixtures/realdata/mh_body_1229.obj";
/// Where a glTF input is read from (a `.glb` is told by its magic, not its name).
const GLTF_SLOT: &str = "fuzz/motion.gltf";

impl Target {
    fn name(self) -> &'static str {
        match self {
            Target::Scene => "scene",
            Target::SceneDeps => "scene_deps",
            Target::Skeleton => "skeleton",
            Target::Clip => "clip",
            Target::BehaviourMap => "behaviour_map",
            Target::Obj => "obj",
            Target::Face => "face",
            Target::Track => "track",
            Target::Fap => "fap",
            Target::Bvh => "bvh",
            Target::Gltf => "gltf",
            Target::Joints => "joints",
            Target::Wav => "wav",
        }
    }

    /// File name prefix of this target's inputs in `tests/fuzz/` and saved findings.
    fn prefix(self) -> &'static str {
        match self {
            Target::SceneDeps => "deps",
            Target::BehaviourMap => "map",
            t => t.name(),
        }
    }

    fn ext(self) -> &'static str {
        match self {
            Target::Obj => "obj",
            Target::Track => "csv",
            Target::Fap => "fap",
            Target::Bvh => "bvh",
            Target::Gltf => "gltf",
            Target::Joints => "json",
            Target::Wav => "wav",
            _ => "ron",
        }
    }

    fn id(self) -> u8 {
        self as u8
    }

    fn from_id(id: u8) -> Option<Self> {
        TARGETS.get(id as usize).copied()
    }

    fn from_name(s: &str) -> Option<Self> {
        TARGETS
            .iter()
            .copied()
            .find(|t| t.name() == s || t.prefix() == s)
    }

    /// The target a file belongs to by its name (`map_run_u32max.ron` → `behaviour_map`).
    fn of_file(name: &str) -> Option<Self> {
        let (prefix, _) = name.split_once('_')?;
        let t = Self::from_name(prefix)?;
        (t.prefix() == prefix).then_some(t)
    }

    /// The scene it loads and the path its input is read from, when not told otherwise.
    fn default_scene_slot(self) -> (&'static str, &'static str) {
        match self {
            Target::Scene => (SCENE_SLOT, SCENE_SLOT),
            Target::SceneDeps => ("assets/scenes/default.ron", SKELETON),
            Target::Skeleton => ("", "fuzz/skeleton.ron"),
            Target::Clip => ("", "fuzz/clip.ron"),
            Target::BehaviourMap => (MAP_MESH, MAP_SLOT),
            Target::Obj => ("", "fuzz/mesh.obj"),
            Target::Face => ("", FACE_SLOT),
            Target::Track => ("", "fuzz/track.csv"),
            Target::Fap => ("", "fuzz/sequence.fap"),
            Target::Bvh => ("", "fuzz/motion.bvh"),
            Target::Gltf => ("", GLTF_SLOT),
            Target::Joints => ("", JOINTS_SLOT),
            Target::Wav => ("", "fuzz/speech.wav"),
        }
    }

    /// Relative share of executions.
    fn weight(self) -> u64 {
        match self {
            Target::Scene | Target::SceneDeps => 1,
            Target::Face => 2,
            _ => 4,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Command line

struct Args {
    worker: bool,
    seconds: Option<f64>,
    execs: Option<u64>,
    seed: u64,
    targets: Vec<Target>,
    corpus: Option<PathBuf>,
    crashes: Option<PathBuf>,
    timeout_ms: u64,
    mem_mb: u64,
    steps: u32,
    max_len: usize,
    root: PathBuf,
    replay: Option<PathBuf>,
    scene: Option<String>,
    slot: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        worker: false,
        seconds: None,
        execs: None,
        seed: 1,
        targets: Vec::new(),
        corpus: None,
        crashes: None,
        timeout_ms: 1000,
        mem_mb: 256,
        steps: 1,
        max_len: 1 << 20,
        root: PathBuf::from(env!("CARGO_MANIFEST_DIR")),
        replay: None,
        scene: None,
        slot: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |what: &str| it.next().ok_or_else(|| format!("{flag} needs {what}"));
        fn num<T: std::str::FromStr>(flag: &str, s: String) -> Result<T, String> {
            s.parse()
                .map_err(|_| format!("{flag}: `{s}` is not a valid number"))
        }
        match flag.as_str() {
            "--worker" => a.worker = true,
            "--seconds" => a.seconds = Some(num(&flag, value("a number of seconds")?)?),
            "--execs" => a.execs = Some(num(&flag, value("a number of executions")?)?),
            "--seed" => a.seed = num(&flag, value("a number")?)?,
            "--target" => {
                for name in value("a target name")?.split(',') {
                    let t = Target::from_name(name.trim()).ok_or_else(|| {
                        let names: Vec<&str> = TARGETS.iter().map(|t| t.name()).collect();
                        format!(
                            "unknown target `{name}`: expected one of {}",
                            names.join(", ")
                        )
                    })?;
                    if !a.targets.contains(&t) {
                        a.targets.push(t);
                    }
                }
            }
            "--corpus" => a.corpus = Some(PathBuf::from(value("a folder")?)),
            "--crashes" => a.crashes = Some(PathBuf::from(value("a folder")?)),
            "--timeout-ms" => a.timeout_ms = num(&flag, value("milliseconds")?)?,
            "--mem-mb" => a.mem_mb = num(&flag, value("MiB")?)?,
            "--steps" => a.steps = num(&flag, value("a number of steps")?)?,
            "--max-len" => a.max_len = num(&flag, value("bytes")?)?,
            "--root" => a.root = PathBuf::from(value("a folder")?),
            "--replay" => a.replay = Some(PathBuf::from(value("a file")?)),
            "--scene" => a.scene = Some(value("a path")?),
            "--slot" => a.slot = Some(value("a path")?),
            "-h" | "--help" => {
                return Err(
                    "usage: fuzz [--seconds N | --execs N] [--seed S] [--target NAME] \
                     [--corpus DIR] [--crashes DIR] [--timeout-ms N] [--mem-mb N] [--steps N] \
                     [--max-len N] [--root DIR] [--replay FILE [--scene P] [--slot P]]"
                        .to_string(),
                )
            }
            other => return Err(format!("unknown option `{other}` (try --help)")),
        }
    }
    if a.timeout_ms == 0 || a.max_len == 0 || a.mem_mb == 0 {
        return Err("--timeout-ms, --max-len and --mem-mb must be above zero".to_string());
    }
    if a.targets.is_empty() {
        a.targets = TARGETS.to_vec();
    }
    Ok(a)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("fuzz: {e}");
            std::process::exit(2);
        }
    };
    let code = if args.worker {
        worker_main(&args)
    } else if let Some(file) = &args.replay {
        replay(&args, file)
    } else {
        match fuzz(&args) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("fuzz: {e}");
                2
            }
        }
    };
    std::process::exit(code);
}

// ---------------------------------------------------------------------------------------
// Deterministic randomness (SplitMix64)

struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (0 when `n` is 0).
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }

    fn chance(&mut self, one_in: u64) -> bool {
        self.next().is_multiple_of(one_in.max(1))
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

// ---------------------------------------------------------------------------------------
// Mutations

const INTERESTING_NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1e-45",
    "1e-30",
    "3.4e38",
    "1e19",
    "4294967295",
    "9223372036854775807",
    "18446744073709551616",
    "NaN",
    "inf",
    "-0",
    "1e308",
    "-inf",
    "1",
    "2147483648",
    "4294967296",
    "18446744073709551615",
    "-9223372036854775808",
    "65536",
    "1e-38",
    "0.0",
    "-3.4e38",
    "1e400",
    "0x10",
    "1_000",
    "00000000000000000001",
];

const TOKENS: &[&str] = &[
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "\"",
    "'",
    "\n",
    " ",
    "#",
    "//",
    "/*",
    "*/",
    "Some(",
    "None",
    "true",
    "false",
    "r#\"",
    "\\u{0}",
    "\\",
    "f 1 2 3\n",
    "v 0 0 0\n",
    "vt 0 0\n",
    "vn 0 0 1\n",
    "g x\n",
    "# fps: 60\n",
    "frame,fp,x,y,z\n",
    "0,2.1,0,0,0\n",
    "Sticky",
    "Free",
    "Geometric",
    "Vec3(",
    "Quat(",
    "1/1/1",
    "//1",
    "/",
    "-",
    ".",
    "e",
    "e+",
    "\t",
    "\r",
    "\r\n",
    "\u{feff}",
    "é",
    "\u{0}",
    "JOINT j\n{\n",
    "End Site\n{\nOFFSET 0 1 0\n}\n",
    "OFFSET 0 0 0\n",
    "CHANNELS 3 Zrotation Xrotation Yrotation\n",
    "ROOT r\n{\n",
    "MOTION\n",
    "Frames: ",
    "Frame Time: ",
    "Xposition",
    "Yrotation",
    "\"bufferView\":0,",
    "\"byteStride\":12,",
    "\"byteOffset\":4,",
    "\"normalized\":true,",
    "\"children\":[0],",
    "\"interpolation\":\"CUBICSPLINE\",",
    "\"matrix\":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1],",
    "\"uri\":\"../x.bin\",",
    "glTF",
];

const NON_UTF8: &[&[u8]] = &[
    &[0xff],
    &[0xfe, 0xff],
    &[0xc3],
    &[0x80],
    &[0xed, 0xa0, 0x80],
    &[0xf4, 0x90, 0x80, 0x80],
    &[0xc0, 0x80],
    &[0xe2, 0x82],
];

const PUNCT: &[u8] = b"()[],:\"'\n 0123456789.-+eE/#;_abcxyzSF";

/// Bounds of the line around `pos`: `[start, end)`, `end` past its newline.
fn line_bounds(data: &[u8], pos: usize) -> (usize, usize) {
    let pos = pos.min(data.len());
    let start = data[..pos]
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let end = data[pos..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(data.len(), |p| pos + p + 1);
    (start, end)
}

/// A number token at or after `pos` (wrapping to the start): `[start, end)`.
fn number_at(data: &[u8], pos: usize) -> Option<(usize, usize)> {
    let n = data.len();
    if n == 0 {
        return None;
    }
    let pos = pos % n;
    let first = data[pos..]
        .iter()
        .position(u8::is_ascii_digit)
        .map(|p| pos + p)
        .or_else(|| data[..pos].iter().position(u8::is_ascii_digit))?;
    let mut start = first;
    while start > 0 && (data[start - 1].is_ascii_digit() || data[start - 1] == b'.') {
        start -= 1;
    }
    if start > 0 && data[start - 1] == b'-' {
        start -= 1;
    }
    let mut end = first;
    while end < n && (data[end].is_ascii_digit() || data[end] == b'.') {
        end += 1;
    }
    if end < n && (data[end] == b'e' || data[end] == b'E') {
        let mut e = end + 1;
        if e < n && (data[e] == b'+' || data[e] == b'-') {
            e += 1;
        }
        if e < n && data[e].is_ascii_digit() {
            while e < n && data[e].is_ascii_digit() {
                e += 1;
            }
            end = e;
        }
    }
    Some((start, end))
}

fn show(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(&bytes[..bytes.len().min(24)]).into_owned();
    let s = s.replace('\n', "\\n");
    if bytes.len() > 24 {
        format!("{s}…")
    } else {
        s
    }
}

/// Applies one random mutation to `data`, describing it in `log`. `partner` is another
/// input of the same kind, for splicing.
fn mutate(
    data: &mut Vec<u8>,
    partner: &[u8],
    rng: &mut Rng,
    max_len: usize,
    log: &mut Vec<String>,
) {
    let len = data.len();
    let op = if len == 0 { 4 } else { rng.below(20) };
    match op {
        0 => {
            let p = rng.below(len);
            data[p] ^= 1 << rng.below(8);
            log.push(format!("flip@{p}"));
        }
        1 => {
            let p = rng.below(len);
            data[p] = if rng.chance(2) {
                *rng.pick(PUNCT)
            } else {
                rng.next() as u8
            };
            log.push(format!("byte@{p}={:#04x}", data[p]));
        }
        2 => {
            let p = rng.below(len + 1);
            let n = 1 + rng.below(8);
            let bytes: Vec<u8> = (0..n).map(|_| *rng.pick(PUNCT)).collect();
            log.push(format!("insert@{p} '{}'", show(&bytes)));
            data.splice(p..p, bytes);
        }
        3 => {
            let p = rng.below(len);
            let n = if rng.chance(8) {
                1 + rng.below(len - p)
            } else {
                1 + rng.below((len - p).min(32))
            };
            log.push(format!("delete@{p}+{n}"));
            data.drain(p..p + n);
        }
        4 => {
            let p = rng.below(len + 1);
            let t = rng.pick(TOKENS);
            log.push(format!("token@{p} '{}'", show(t.as_bytes())));
            data.splice(p..p, t.bytes());
        }
        5 => {
            let a = rng.below(len);
            let span = if rng.chance(4) { 4096 } else { 64 };
            let n = 1 + rng.below((len - a).min(span));
            let b = rng.below(len + 1);
            let chunk = data[a..a + n].to_vec();
            log.push(format!("dup@{a}+{n}->{b}"));
            data.splice(b..b, chunk);
        }
        6 if !partner.is_empty() => {
            let a = rng.below(len + 1);
            let b = rng.below(partner.len());
            if rng.chance(2) {
                data.truncate(a);
                data.extend_from_slice(&partner[b..]);
                log.push(format!("splice@{a} partner[{b}..]"));
            } else {
                let n = 1 + rng.below((partner.len() - b).min(512));
                data.splice(a..a, partner[b..b + n].iter().copied());
                log.push(format!("splice-insert@{a} partner[{b}..+{n}]"));
            }
        }
        7..=10 => {
            if let Some((s, e)) = number_at(data, rng.below(len)) {
                let new = rng.pick(INTERESTING_NUMBERS);
                log.push(format!("num@{s} '{}'->'{new}'", show(&data[s..e])));
                data.splice(s..e, new.bytes());
            }
        }
        11 => {
            if let Some((s, e)) = number_at(data, rng.below(len)) {
                let old = String::from_utf8_lossy(&data[s..e]).into_owned();
                let new = match rng.below(6) {
                    0 => format!("{old}0000000000"),
                    1 if old.starts_with('-') => old[1..].to_string(),
                    1 => format!("-{old}"),
                    2 => format!("{old}e30"),
                    3 => format!("{old}e-30"),
                    4 => old
                        .parse::<i64>()
                        .map_or_else(|_| format!("{old}1"), |v| v.wrapping_add(1).to_string()),
                    _ => old
                        .parse::<i64>()
                        .map_or_else(|_| format!("1{old}"), |v| v.wrapping_sub(1).to_string()),
                };
                log.push(format!(
                    "arith@{s} '{}'->'{}'",
                    show(old.as_bytes()),
                    show(new.as_bytes())
                ));
                data.splice(s..e, new.into_bytes());
            }
        }
        12 => {
            let p = rng.below(len);
            log.push(format!("truncate@{p}"));
            data.truncate(p);
        }
        13 | 14 => {
            let (s, e) = line_bounds(data, rng.below(len));
            let mut line = data[s..e].to_vec();
            if line.last() != Some(&b'\n') {
                line.push(b'\n');
            }
            let wanted = *rng.pick(&[2usize, 16, 256, 4096, 65536, 1 << 20]);
            let room = max_len.saturating_sub(len) / line.len().max(1);
            let times = wanted.min(room);
            if times > 0 {
                log.push(format!("repeat-line@{s} x{times} '{}'", show(&line)));
                let rep = line.repeat(times);
                data.splice(e..e, rep);
            }
        }
        15 => {
            let a = line_bounds(data, rng.below(len));
            let b = line_bounds(data, rng.below(len));
            let (a, b) = if a.0 <= b.0 { (a, b) } else { (b, a) };
            if a.1 <= b.0 && a != b {
                let mut out = Vec::with_capacity(len);
                out.extend_from_slice(&data[..a.0]);
                out.extend_from_slice(&data[b.0..b.1]);
                out.extend_from_slice(&data[a.1..b.0]);
                out.extend_from_slice(&data[a.0..a.1]);
                out.extend_from_slice(&data[b.1..]);
                log.push(format!("swap-lines@{}<->{}", a.0, b.0));
                *data = out;
            }
        }
        16 => {
            // Drop one character: back up to a UTF-8 boundary first.
            let mut p = rng.below(len);
            while p > 0 && data[p] & 0xc0 == 0x80 {
                p -= 1;
            }
            let mut e = p + 1;
            while e < len && data[e] & 0xc0 == 0x80 {
                e += 1;
            }
            log.push(format!("drop-char@{p} '{}'", show(&data[p..e])));
            data.drain(p..e);
        }
        17 => {
            let p = rng.below(len + 1);
            let bad = rng.pick(NON_UTF8);
            log.push(format!("non-utf8@{p} {bad:02x?}"));
            data.splice(p..p, bad.iter().copied());
        }
        18 => {
            // Drop a whole line.
            let (s, e) = line_bounds(data, rng.below(len));
            log.push(format!("drop-line@{s} '{}'", show(&data[s..e])));
            data.drain(s..e);
        }
        _ => {
            // Structural byte: delete or double a bracket, comma or quote.
            let p = rng.below(len);
            if let Some(q) = data[p..]
                .iter()
                .position(|b| b"()[],\"".contains(b))
                .map(|q| p + q)
            {
                if rng.chance(2) {
                    log.push(format!("drop-punct@{q} '{}'", data[q] as char));
                    data.remove(q);
                } else {
                    log.push(format!("double-punct@{q} '{}'", data[q] as char));
                    data.insert(q, data[q]);
                }
            }
        }
    }
    if data.len() > max_len {
        data.truncate(max_len);
    }
}

// ---------------------------------------------------------------------------------------
// Running one input (in the worker, or in this process for --replay)

/// The shipped files and what the loaders need besides the input.
struct Env {
    base: MemorySource,
    skeleton: drape::rig::Skeleton,
    /// The shipped character, for retargeting imported motion onto it.
    body: drape::rig::Body,
    face: scene::face::LoadedFace,
    track: drape::face::Track,
    /// (OBJ path, vertex count) of every shipped mesh.
    vertices: Vec<(String, usize)>,
    /// A real body (a MakeHuman mesh) as its file has it, for fitting with joint files.
    real_body: drape::geometry::TriMesh,
    steps: u32,
}

/// Every file under `root/assets`, by its path relative to `root`, sorted.
fn shipped_files(root: &Path) -> io::Result<Vec<(String, Vec<u8>)>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) -> io::Result<()> {
        for entry in std::fs::read_dir(dir)? {
            let path = entry?.path();
            if path.is_dir() {
                walk(root, &path, out)?;
            } else if path.is_file() {
                let rel = path.strip_prefix(root).unwrap_or(&path);
                out.push((
                    rel.to_string_lossy().replace('\\', "/"),
                    std::fs::read(&path)?,
                ));
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(root, &root.join("assets"), &mut out)?;
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

impl Env {
    fn new(root: &Path, steps: u32) -> Result<Self, String> {
        let mut base = MemorySource::new();
        for (p, bytes) in shipped_files(root).map_err(|e| format!("reading assets: {e}"))? {
            base.insert(p, bytes);
        }
        // Vertex counts of the shipped meshes, for behaviour maps.
        let mut vertices = Vec::new();
        for (p, bytes) in shipped_files(root).map_err(|e| format!("reading assets: {e}"))? {
            if p.ends_with(".obj") {
                let text = String::from_utf8_lossy(&bytes);
                let m = scene::obj::parse_obj(Path::new(&p), &text).map_err(|e| e.to_string())?;
                vertices.push((p, m.positions.len()));
            }
        }
        let sk = Path::new(SKELETON);
        let body = base
            .read(sk)
            .and_then(|t| scene::build_body(sk, &t))
            .map_err(|e| e.to_string())?;
        let skeleton = body.skeleton.clone();
        let face =
            scene::face::load_face(&base, Path::new(FACE_SLOT)).map_err(|e| e.to_string())?;
        let tp = Path::new(TRACK);
        let track = base
            .read(tp)
            .and_then(|t| scene::face::parse_track(tp, &t, 60.0))
            .map_err(|e| e.to_string())?;
        let rp = root.join(REAL_BODY);
        let real_body = std::fs::read_to_string(&rp)
            .map_err(|e| format!("{}: {e}", rp.display()))
            .and_then(|t| scene::obj::parse_obj(&rp, &t).map_err(|e| e.to_string()))?;
        Ok(Self {
            base,
            skeleton,
            body,
            face,
            track,
            vertices,
            real_body,
            steps,
        })
    }
}

/// The shipped files with one replaced by the input.
struct Overlay<'a> {
    base: &'a MemorySource,
    slot: PathBuf,
    bytes: &'a [u8],
}

impl AssetSource for Overlay<'_> {
    fn read(&self, path: &Path) -> Result<String, LoadError> {
        if normalize(path) == self.slot {
            decode_text(path, self.bytes.to_vec())
        } else {
            self.base.read(path)
        }
    }

    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        if normalize(path) == self.slot {
            decode_image(path, self.bytes)
        } else {
            self.base.read_image(path)
        }
    }

    fn list(&self, path: &Path) -> Result<Option<Vec<PathBuf>>, LoadError> {
        self.base.list(path)
    }
}

/// Rounds a count to a power of two, for the success signature.
fn bucket(n: usize) -> u32 {
    usize::BITS - n.leading_zeros()
}

fn fit_summary(sim: &drape::face::FaceSim) -> String {
    format!(
        "frames={} points={} converged={}",
        bucket(sim.track.len()),
        bucket(sim.track.points.len()),
        sim.fit.converged
    )
}

/// Runs one input; `Ok` carries a short description of what loaded.
fn run_input(
    env: &Env,
    target: Target,
    scene_path: &str,
    slot: &str,
    data: &[u8],
) -> Result<String, LoadError> {
    let slot = normalize(Path::new(slot));
    let src = Overlay {
        base: &env.base,
        slot: slot.clone(),
        bytes: data,
    };
    match target {
        Target::Scene | Target::SceneDeps => {
            let mut s = scene::load_scene(&src, Path::new(scene_path))?;
            for _ in 0..env.steps {
                s.world.step();
            }
            let particles: usize = s.world.meshes.iter().map(|m| m.len()).sum();
            Ok(format!(
                "meshes={} particles={} face={}",
                s.world.meshes.len(),
                bucket(particles),
                s.face.is_some()
            ))
        }
        Target::BehaviourMap => {
            // `scene_path` names the mesh the map belongs to.
            let (obj, vertices) = env
                .vertices
                .iter()
                .find(|(p, _)| p == scene_path)
                .or_else(|| env.vertices.iter().find(|(p, _)| p == MAP_MESH))
                .map_or(("mesh.obj", 0), |(p, n)| (p.as_str(), *n));
            let mesh = Path::new(obj)
                .file_stem()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
            let text = src.read(&slot)?;
            let map = scene::load_behaviour_map(&slot, &text, &mesh, vertices)?;
            Ok(format!("vertices={}", bucket(map.len())))
        }
        Target::Skeleton => {
            let text = src.read(&slot)?;
            let b = scene::build_body(&slot, &text)?;
            Ok(format!(
                "joints={} ellipsoids={}",
                bucket(b.skeleton.len()),
                bucket(b.ellipsoids.len())
            ))
        }
        Target::Clip => {
            let text = src.read(&slot)?;
            let c = scene::build_clip(&slot, &text, &env.skeleton)?;
            Ok(format!(
                "keys={} looping={}",
                bucket(c.root_translation.len()),
                c.looping
            ))
        }
        Target::Obj => {
            let text = src.read(&slot)?;
            let m = scene::obj::parse_obj(&slot, &text)?;
            // `drape fit` on it: a refusal is an outcome, a panic or a hang a finding.
            let fit = fit_summary_of(drape::rig::fit::fit_body(&m.positions, &m.triangles, &[]));
            Ok(format!(
                "v={} t={} groups={} uv={} {fit}",
                bucket(m.positions.len()),
                bucket(m.triangles.len()),
                bucket(m.groups.len()),
                !m.uvs.is_empty()
            ))
        }
        Target::Joints => {
            let text = src.read(&slot)?;
            let (joints, warnings) = scene::fit::parse_joint_centres(&slot, &text)?;
            let b = &env.real_body;
            let fit = fit_summary_of(drape::rig::fit::fit_body(
                &b.positions,
                &b.triangles,
                &joints,
            ));
            Ok(format!(
                "joints={} warnings={} {fit}",
                bucket(joints.len()),
                bucket(warnings.len())
            ))
        }
        Target::Face => {
            let lf = scene::face::load_face_with(&src, &slot, None)?;
            let sim = drape::face::FaceSim::new(&lf.model, lf.params.clone(), env.track.clone());
            Ok(fit_summary(&sim))
        }
        Target::Track if slot.parent().is_some_and(|p| p.ends_with("annot")) => {
            // One frame of a folder of .pts frames, between two good ones.
            let mut frames = MemorySource::new();
            frames.insert("fuzz/annot/000001.pts", pts_frame(0));
            frames.insert("fuzz/annot/000004.pts", pts_frame(3));
            frames.insert(&slot, data);
            let neutral = env.face.model.neutral();
            let (track, ..) = scene::landmarks::load_track_from(
                &frames,
                Path::new("fuzz/annot"),
                &neutral,
                60.0,
                Some(30.0),
            )?;
            if track.frames.iter().any(|f| f.len() != track.points.len()) {
                panic!("load_track_from returned frames of unequal length");
            }
            let sim = drape::face::FaceSim::new(&env.face.model, env.face.params.clone(), track);
            Ok(fit_summary(&sim))
        }
        Target::Track => {
            // Any track format, as a scene reads it (by the slot's extension and the header).
            let text = src.read(&slot)?;
            let ext = slot.extension().and_then(|e| e.to_str()).unwrap_or("");
            if matches!(ext, "ljson" | "json" | "pts") {
                // A head scan's landmarks, as `drape fit-face` reads them.
                let r = scene::landmarks::parse_scan_landmarks(&slot, &text);
                if let Ok(p) = &r {
                    if p.len() != 68 || p.iter().any(|q| !q.is_finite()) {
                        panic!("parse_scan_landmarks returned {} points", p.len());
                    }
                }
                if ext != "pts" {
                    return r.map(|p| format!("landmarks={}", p.len()));
                }
            }
            let neutral = env.face.model.neutral();
            let (track, _, _) = scene::landmarks::load_track(&slot, &text, &neutral, 60.0)?;
            if track.frames.iter().any(|f| f.len() != track.points.len()) {
                panic!("load_track returned frames of unequal length");
            }
            let sim = drape::face::FaceSim::new(&env.face.model, env.face.params.clone(), track);
            Ok(fit_summary(&sim))
        }
        Target::Wav => {
            let a = scene::wav::parse_wav(&slot, data)?;
            if a.samples.len() % usize::from(a.channels) != 0
                || a.samples.iter().any(|s| !s.is_finite() || s.abs() > 1.0)
            {
                panic!("parse_wav returned samples out of range or a partial frame");
            }
            // What the viewer's device thread and `drape render` do with it.
            let mut out = [0.0f32; 512];
            a.fill(0.0, &mut out, 48_000, 2);
            let clip = a.clip(0.0, a.duration().min(1.0));
            let back = scene::wav::parse_wav(&slot, &scene::wav::write_wav(&clip))?;
            if back.frames() != clip.frames() {
                panic!("write_wav did not round-trip");
            }
            Ok(format!(
                "channels={} rate={} frames={}",
                a.channels,
                a.rate,
                bucket(a.frames())
            ))
        }
        Target::Fap => {
            let text = src.read(&slot)?;
            let fap = scene::face::parse_fap(&slot, &text)?;
            let model = &env.face.model;
            let track = scene::face::fap_to_track(&fap, &model.neutral(), &model.fapu(), 60.0);
            let sim = drape::face::FaceSim::new(model, env.face.params.clone(), track);
            Ok(fit_summary(&sim))
        }
        Target::Gltf if data.len() > 4 && body_seed_marker(data) => {
            // A body (`drape fit` on a glTF file): its meshes and skin, then the fit.
            let b = scene::gltf_motion::load_gltf_body(&src, &slot, data)?;
            let m = &b.mesh;
            let n = m.positions.len();
            if (!b.weights.is_empty() && b.weights.len() != n)
                || (!m.corner_uvs.is_empty() && m.corner_uvs.len() != m.triangles.len())
                || m.triangles.iter().flatten().any(|&i| i as usize >= n)
            {
                panic!("load_gltf_body returned a mesh whose weights, UVs or triangles disagree with its vertices");
            }
            let fit = fit_summary_of(drape::rig::fit::fit_body(
                &b.mesh.positions,
                &b.mesh.triangles,
                &[],
            ));
            Ok(format!(
                "body v={} t={} joints={} warnings={} {fit}",
                bucket(b.mesh.positions.len()),
                bucket(b.mesh.triangles.len()),
                bucket(b.joint_names.len()),
                b.warnings.len()
            ))
        }
        Target::Gltf => {
            use scene::gltf_motion::{load_gltf_motion, load_gltf_skeleton, AnimationChoice};
            // The same file as `drape fit --skeleton` reads it: its joints only.
            let skeleton = match load_gltf_skeleton(&slot, data) {
                Ok(k) if k.names.len() != k.parents.len() || k.names.len() != k.positions.len() => {
                    panic!("load_gltf_skeleton returned joints of unequal counts")
                }
                Ok(k) => format!("skeleton={}", bucket(k.names.len())),
                Err(_) => "skeleton=err".to_string(),
            };
            // The bytes as given; buffer URIs resolve beside the slot among shipped files.
            let g = load_gltf_motion(&src, &slot, data, AnimationChoice::First, 60.0)?;
            let last = g.animations.len().saturating_sub(1);
            let l = load_gltf_motion(&src, &slot, data, AnimationChoice::Index(last), 60.0)?;
            if !g.motion.is_consistent() || !l.motion.is_consistent() {
                panic!("load_gltf_motion returned an inconsistent motion");
            }
            let fit = retarget_summary(&g.motion, &env.body);
            Ok(format!(
                "{skeleton} joints={} frames={}/{} animations={} warnings={} {fit}",
                bucket(g.motion.joints()),
                bucket(g.motion.frames()),
                bucket(l.motion.frames()),
                bucket(g.animations.len()),
                g.warnings.len() + l.warnings.len()
            ))
        }
        Target::Bvh => {
            let text = src.read(&slot)?;
            let (m, warnings) = scene::bvh::parse_bvh(&slot, &text)?;
            if !m.is_consistent() {
                // Not a loader error: the fuzzer reports it as a finding.
                panic!("parse_bvh returned an inconsistent motion");
            }
            let fit = retarget_summary(&m, &env.body);
            Ok(format!(
                "joints={} frames={} roots={} warnings={} {fit}",
                bucket(m.joints()),
                bucket(m.frames()),
                bucket(
                    m.parents
                        .iter()
                        .filter(|&&p| p == drape::rig::NO_PARENT)
                        .count()
                ),
                warnings.len()
            ))
        }
    }
}

/// Whether a glTF input is a body (it has meshes): those go to the body loader, the rest to
/// the animation loader.
fn body_seed_marker(data: &[u8]) -> bool {
    data.windows(9).any(|w| w == b"\"meshes\":")
}

/// How a fit ended, for the fuzzer's outcome signature; a non-finite ellipsoid is a finding.
fn fit_summary_of(r: Result<drape::rig::fit::BodyFit, drape::rig::fit::FitError>) -> String {
    match r {
        Ok(f) => {
            if f.ellipsoids.iter().any(|e| !e.ellipsoid.is_valid()) {
                panic!("fit_body returned an invalid ellipsoid");
            }
            format!("fit={}", bucket(f.ellipsoids.len()))
        }
        Err(e) => {
            let msg = e.to_string();
            format!("fit_refused={}", msg.split(':').next().unwrap_or("").len())
        }
    }
}

/// Retargets an imported motion onto the shipped character, as a scene naming it would: a
/// clip with a non-finite value is a finding; a motion that cannot be retargeted (no
/// joint to drive the root) is an ordinary outcome.
fn retarget_summary(m: &drape::rig::SourceMotion, body: &drape::rig::Body) -> String {
    if m.frames() > 20_000 {
        return "retarget=skipped".into();
    }
    match drape::rig::retarget::retarget(m, body, &Default::default()) {
        Ok(r) => {
            let c = &r.clip;
            let finite = c.rotations.iter().all(|q| q.is_finite())
                && c.root_translation.iter().all(|t| t.is_finite());
            if !finite {
                panic!("retarget produced a non-finite clip");
            }
            format!("mapped={}", bucket(r.mapped.len()))
        }
        Err(e) => format!(
            "retarget_error={}",
            e.to_string().split(':').next().unwrap_or("")
        ),
    }
}

/// An error as the worker reports it: `file|line|message`.
fn error_report(e: &LoadError) -> String {
    let file = e
        .path
        .file_name()
        .map_or_else(String::new, |f| f.to_string_lossy().into_owned());
    let line = e.line.map_or_else(|| "-".to_string(), |l| l.to_string());
    format!("{file}|{line}|{}", e.message)
}

static PANIC_MESSAGE: Mutex<Option<String>> = Mutex::new(None);

/// Keeps panic messages (with their location) for the reply instead of printing them.
fn capture_panics() {
    panic::set_hook(Box::new(|info| {
        if let Ok(mut m) = PANIC_MESSAGE.lock() {
            *m = Some(info.to_string().replace('\n', " "));
        }
    }));
}

fn take_panic_message() -> String {
    PANIC_MESSAGE
        .lock()
        .ok()
        .and_then(|mut m| m.take())
        .unwrap_or_else(|| "panic without a message".to_string())
}

/// Caps this process's data segment (heap and private mappings) at `mb` MiB, so a runaway
/// allocation fails here (and aborts this process) instead of exhausting the machine.
#[cfg(unix)]
fn limit_memory(mb: u64) -> Result<(), String> {
    use rustix::process::{getrlimit, setrlimit, Resource, Rlimit};
    let bytes = mb.saturating_mul(1 << 20);
    let old = getrlimit(Resource::Data);
    let current = old.maximum.map_or(bytes, |m| m.min(bytes));
    setrlimit(
        Resource::Data,
        Rlimit {
            current: Some(current),
            maximum: old.maximum,
        },
    )
    .map_err(|e| format!("setrlimit(RLIMIT_DATA): {e}"))
}

#[cfg(not(unix))]
fn limit_memory(_mb: u64) -> Result<(), String> {
    Err("no memory limit on this platform".to_string())
}

// ---------------------------------------------------------------------------------------
// The worker

const STATUS_OK: u8 = 0;
const STATUS_ERROR: u8 = 1;
const STATUS_PANIC: u8 = 2;
const STATUS_READY: u8 = 3;
const MAX_REPLY: usize = 400;

fn write_reply(out: &mut impl Write, status: u8, msg: &str) -> io::Result<()> {
    let mut end = msg.len().min(MAX_REPLY);
    while !msg.is_char_boundary(end) {
        end -= 1;
    }
    let msg = &msg.as_bytes()[..end];
    out.write_all(&[status])?;
    out.write_all(&(msg.len() as u16).to_le_bytes())?;
    out.write_all(msg)?;
    out.flush()
}

fn read_exact_or_eof(r: &mut impl Read, buf: &mut [u8]) -> io::Result<bool> {
    match r.read_exact(buf) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => Ok(false),
        Err(e) => Err(e),
    }
}

fn read_string(r: &mut impl Read) -> io::Result<String> {
    let mut n = [0u8; 2];
    r.read_exact(&mut n)?;
    let mut s = vec![0u8; u16::from_le_bytes(n) as usize];
    r.read_exact(&mut s)?;
    String::from_utf8(s).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

fn worker_main(args: &Args) -> i32 {
    if let Err(e) = limit_memory(args.mem_mb) {
        eprintln!("fuzz worker: {e}");
    }
    capture_panics();
    let env = match Env::new(&args.root, args.steps) {
        Ok(env) => env,
        Err(e) => {
            eprintln!("fuzz worker: cannot set up: {e}");
            return 3;
        }
    };
    let stdin = io::stdin();
    let mut input = BufReader::new(stdin.lock());
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    if write_reply(&mut out, STATUS_READY, "").is_err() {
        return 0;
    }
    loop {
        let mut head = [0u8; 1];
        match read_exact_or_eof(&mut input, &mut head) {
            Ok(true) => {}
            _ => return 0,
        }
        let (Ok(scene_path), Ok(slot)) = (read_string(&mut input), read_string(&mut input)) else {
            return 0;
        };
        let mut n = [0u8; 4];
        if input.read_exact(&mut n).is_err() {
            return 0;
        }
        let mut data = vec![0u8; u32::from_le_bytes(n) as usize];
        if input.read_exact(&mut data).is_err() {
            return 0;
        }
        let Some(target) = Target::from_id(head[0]) else {
            return 4;
        };
        let r = panic::catch_unwind(AssertUnwindSafe(|| {
            run_input(&env, target, &scene_path, &slot, &data)
        }));
        let sent = match r {
            Ok(Ok(summary)) => write_reply(&mut out, STATUS_OK, &summary),
            Ok(Err(e)) => write_reply(&mut out, STATUS_ERROR, &error_report(&e)),
            Err(_) => write_reply(&mut out, STATUS_PANIC, &take_panic_message()),
        };
        if sent.is_err() {
            return 0;
        }
    }
}

// ---------------------------------------------------------------------------------------
// The parent's side of the worker

enum Reply {
    Done(u8, String),
    Timeout,
    Died(String),
}

struct Worker {
    child: Child,
    stdin: Option<BufWriter<ChildStdin>>,
    replies: Receiver<(u8, String)>,
    stderr: Arc<Mutex<Vec<u8>>>,
    threads: Vec<JoinHandle<()>>,
    pid: u32,
    peak_kb: u64,
}

/// CPU time (user + system) a process has used, in ms, from `/proc/PID/stat` (Linux's clock
/// ticks are 100 a second on every architecture Drape builds for).
fn cpu_ms(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name may hold spaces; fields count from after its closing parenthesis.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) * 10)
}

/// The worker's peak resident set (VmHWM), in kB.
fn vm_hwm_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn describe_exit(status: Option<ExitStatus>) -> String {
    let Some(status) = status else {
        return "worker vanished".to_string();
    };
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = status.signal() {
            let name = match sig {
                4 => "SIGILL",
                6 => "SIGABRT",
                7 => "SIGBUS",
                8 => "SIGFPE",
                9 => "SIGKILL",
                11 => "SIGSEGV",
                _ => "signal",
            };
            return format!("worker killed by {name} ({sig})");
        }
    }
    format!("worker exited with {status}")
}

impl Worker {
    fn spawn(args: &Args) -> Result<Self, String> {
        let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
        let mut child = Command::new(exe)
            .arg("--worker")
            .arg("--root")
            .arg(&args.root)
            .arg("--mem-mb")
            .arg(args.mem_mb.to_string())
            .arg("--steps")
            .arg(args.steps.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start the worker: {e}"))?;
        let pid = child.id();
        let (Some(stdin), Some(stdout), Some(mut stderr_pipe)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            return Err("the worker has no pipes".to_string());
        };
        let (tx, replies) = mpsc::channel();
        let reader = std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            loop {
                let mut head = [0u8; 3];
                if r.read_exact(&mut head).is_err() {
                    return;
                }
                let mut msg = vec![0u8; u16::from_le_bytes([head[1], head[2]]) as usize];
                if r.read_exact(&mut msg).is_err() {
                    return;
                }
                let msg = String::from_utf8_lossy(&msg).into_owned();
                if tx.send((head[0], msg)).is_err() {
                    return;
                }
            }
        });
        let stderr = Arc::new(Mutex::new(Vec::new()));
        let tail = Arc::clone(&stderr);
        let err_reader = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            loop {
                match stderr_pipe.read(&mut buf) {
                    Ok(0) | Err(_) => return,
                    Ok(n) => {
                        if let Ok(mut t) = tail.lock() {
                            t.extend_from_slice(&buf[..n]);
                            let excess = t.len().saturating_sub(8192);
                            t.drain(..excess);
                        }
                    }
                }
            }
        });
        let mut w = Worker {
            child,
            stdin: Some(BufWriter::new(stdin)),
            replies,
            stderr,
            threads: vec![reader, err_reader],
            pid,
            peak_kb: 0,
        };
        match w.replies.recv_timeout(Duration::from_secs(120)) {
            Ok((STATUS_READY, _)) => Ok(w),
            _ => {
                let why = w.finish(true);
                Err(format!("the worker did not start: {why}"))
            }
        }
    }

    fn sample_rss(&mut self) {
        if let Some(kb) = vm_hwm_kb(self.pid) {
            self.peak_kb = self.peak_kb.max(kb);
        }
    }

    fn send(&mut self, input: &Input) -> io::Result<()> {
        let Some(w) = self.stdin.as_mut() else {
            return Err(io::Error::new(io::ErrorKind::BrokenPipe, "worker stopped"));
        };
        w.write_all(&[input.target.id()])?;
        for s in [&input.scene, &input.slot] {
            w.write_all(&(s.len() as u16).to_le_bytes())?;
            w.write_all(s.as_bytes())?;
        }
        w.write_all(&(input.data.len() as u32).to_le_bytes())?;
        w.write_all(&input.data)?;
        w.flush()
    }

    fn run(&mut self, input: &Input, timeout: Duration) -> Reply {
        if self.send(input).is_err() {
            return Reply::Died(self.finish(false));
        }
        // The deadline is on the worker's own CPU time: on a machine busy with builds, a
        // worker that was merely waiting for a core is not hung. Wall time is still capped
        // (at 30 times the deadline) so a worker blocked in the kernel is caught too.
        let cpu0 = cpu_ms(self.pid);
        let wall0 = Instant::now();
        loop {
            match self.replies.recv_timeout(timeout) {
                Ok((status, msg)) => return Reply::Done(status, msg),
                Err(RecvTimeoutError::Disconnected) => return Reply::Died(self.finish(false)),
                Err(RecvTimeoutError::Timeout) => {
                    let used = match (cpu0, cpu_ms(self.pid)) {
                        (Some(a), Some(b)) => b.saturating_sub(a),
                        _ => u64::MAX,
                    };
                    if used as u128 >= timeout.as_millis() || wall0.elapsed() >= timeout * 30 {
                        return Reply::Timeout;
                    }
                }
            }
        }
    }

    /// Stops the worker (killing it when `kill`) and says how it ended, with the end of
    /// what it wrote to stderr.
    fn finish(&mut self, kill: bool) -> String {
        self.sample_rss();
        // Closing stdin tells a live worker to exit.
        self.stdin = None;
        if kill {
            let _ = self.child.kill();
        }
        let status = self.child.wait().ok();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        let tail = self
            .stderr
            .lock()
            .map(|t| String::from_utf8_lossy(&t).trim().to_string())
            .unwrap_or_default();
        // The line that says why (allocation failure, stack overflow, panic) if there is
        // one, else the last.
        let telling = [
            "memory allocation",
            "overflow",
            "panicked",
            "fatal",
            "abort",
        ];
        let last = tail
            .lines()
            .find(|l| telling.iter().any(|t| l.contains(t)))
            .or_else(|| tail.lines().last())
            .unwrap_or("")
            .to_string();
        if last.is_empty() {
            describe_exit(status)
        } else {
            format!("{}: {last}", describe_exit(status))
        }
    }
}

// ---------------------------------------------------------------------------------------
// The fuzzing loop

#[derive(Clone)]
struct Input {
    target: Target,
    /// The scene loaded (scene targets), or the mesh a behaviour map belongs to.
    scene: String,
    /// The path the input is read from.
    slot: String,
    data: Vec<u8>,
    /// Where it came from (seed file or `mutant of …`).
    origin: String,
    /// Whether it loaded (parents are drawn from these half the time).
    ok: bool,
}

impl Input {
    /// File extension for saving it: its slot's for `scene_deps`, else its target's.
    fn ext(&self) -> String {
        match self.target {
            Target::Gltf if self.data.starts_with(b"glTF") => "glb".to_string(),
            Target::SceneDeps => Path::new(&self.slot)
                .extension()
                .map_or_else(|| "txt".to_string(), |e| e.to_string_lossy().into_owned()),
            t => t.ext().to_string(),
        }
    }
}

#[derive(Default, Clone)]
struct Counts {
    execs: u64,
    ok: u64,
    err: u64,
    panics: u64,
    crashes: u64,
    hangs: u64,
    slow: u64,
    nanos: u128,
}

struct Finding {
    kind: &'static str,
    target: Target,
    message: String,
    count: u64,
    saved: Vec<PathBuf>,
}

struct Fuzzer<'a> {
    args: &'a Args,
    crashes_dir: PathBuf,
    worker: Option<Worker>,
    counts: BTreeMap<Target, Counts>,
    findings: BTreeMap<String, Finding>,
    seen: HashSet<String>,
    /// Errors without a line: how often, and the first input that gave each.
    no_line: BTreeMap<String, (u64, PathBuf)>,
    corpus: BTreeMap<Target, Vec<Input>>,
    kept: u64,
    peak_kb: u64,
    restarts: u64,
    execs: u64,
}

/// An error's signature: file name and the first 40 characters of the message, digits
/// stripped.
fn error_signature(report: &str) -> (String, bool) {
    let mut parts = report.splitn(3, '|');
    let file = parts.next().unwrap_or("");
    let line = parts.next().unwrap_or("-");
    let msg = parts.next().unwrap_or("");
    let head: String = msg
        .chars()
        .filter(|c| !c.is_ascii_digit())
        .take(40)
        .collect();
    // Extensions, not names: `fuzz.ron` and `default.ron` are the same kind of file.
    let kind = file.rsplit('.').next().unwrap_or(file);
    (format!("{kind}: {head}"), line != "-")
}

impl<'a> Fuzzer<'a> {
    fn worker(&mut self) -> Result<&mut Worker, String> {
        if self.worker.is_none() {
            self.worker = Some(Worker::spawn(self.args)?);
            self.restarts += 1;
        }
        self.worker.as_mut().ok_or_else(|| "no worker".to_string())
    }

    fn stop_worker(&mut self, kill: bool) -> String {
        match self.worker.take() {
            Some(mut w) => {
                let why = w.finish(kill);
                self.peak_kb = self.peak_kb.max(w.peak_kb);
                why
            }
            None => String::new(),
        }
    }

    /// Runs one input; returns whether it was worth keeping.
    /// Runs one input; says whether its result was new for its target and whether it
    /// loaded.
    fn exec(&mut self, input: &Input, log: &[String]) -> Result<(bool, bool), String> {
        let timeout = Duration::from_millis(self.args.timeout_ms);
        let t0 = Instant::now();
        let mut reply = self.worker()?.run(input, timeout);
        if matches!(reply, Reply::Timeout) {
            // Maybe only a busy machine: retry once in a fresh worker with more time.
            self.stop_worker(true);
            reply = self.worker()?.run(input, timeout * 4);
            if matches!(reply, Reply::Done(..)) {
                self.counts.entry(input.target).or_default().slow += 1;
            }
        }
        let elapsed = t0.elapsed();
        self.execs += 1;
        let c = self.counts.entry(input.target).or_default();
        c.execs += 1;
        c.nanos += elapsed.as_nanos();
        let ok = matches!(reply, Reply::Done(STATUS_OK, _));
        let keep = match reply {
            Reply::Done(STATUS_OK, summary) => {
                c.ok += 1;
                self.seen
                    .insert(format!("{} ok {summary}", input.target.name()))
            }
            Reply::Done(STATUS_ERROR, report) => {
                c.err += 1;
                let (sig, has_line) = error_signature(&report);
                if !has_line {
                    match self.no_line.get_mut(&sig) {
                        Some(e) => e.0 += 1,
                        None => {
                            let dir = self.crashes_dir.join("noline");
                            let msg = report.replace('|', ": ");
                            let path = save_input(&dir, "noline", input, &msg, log, elapsed)?;
                            self.no_line.insert(sig.clone(), (1, path));
                        }
                    }
                }
                self.seen.insert(format!("{} {sig}", input.target.name()))
            }
            Reply::Done(_, msg) => {
                c.panics += 1;
                self.record("PANIC", input, msg, log, elapsed)?;
                false
            }
            Reply::Timeout => {
                c.hangs += 1;
                let why = format!(
                    "no answer within {} ms, nor {} ms in a fresh worker",
                    self.args.timeout_ms,
                    self.args.timeout_ms * 4
                );
                self.stop_worker(true);
                self.record("HANG", input, why, log, elapsed)?;
                false
            }
            Reply::Died(why) => {
                c.crashes += 1;
                self.stop_worker(false);
                self.record("CRASH", input, why, log, elapsed)?;
                false
            }
        };
        if self.execs.is_multiple_of(32) {
            if let Some(w) = self.worker.as_mut() {
                w.sample_rss();
                self.peak_kb = self.peak_kb.max(w.peak_kb);
            }
        }
        Ok((keep, ok))
    }

    fn record(
        &mut self,
        kind: &'static str,
        input: &Input,
        message: String,
        log: &[String],
        elapsed: Duration,
    ) -> Result<(), String> {
        // Group by kind, target and message without numbers (sizes, addresses).
        let first = message.lines().next().unwrap_or("").to_string();
        let key_msg: String = if kind == "PANIC" {
            first.clone()
        } else {
            first.chars().filter(|c| !c.is_ascii_digit()).collect()
        };
        let key = format!("{kind} {} {key_msg}", input.target.name());
        let f = self.findings.entry(key).or_insert_with(|| Finding {
            kind,
            target: input.target,
            message: message.clone(),
            count: 0,
            saved: Vec::new(),
        });
        f.count += 1;
        if f.saved.len() >= 3 {
            return Ok(());
        }
        let path = save_input(&self.crashes_dir, kind, input, &message, log, elapsed)?;
        eprintln!(
            "fuzz: {kind} in {}: {} → {}",
            input.target.name(),
            first,
            path.display()
        );
        f.saved.push(path);
        Ok(())
    }

    fn keep(&mut self, input: Input) -> Result<(), String> {
        if let Some(dir) = &self.args.corpus {
            let name = format!(
                "{}_{:016x}.{}",
                input.target.prefix(),
                fnv1a(&input.data),
                input.ext()
            );
            let path = dir.join(name);
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            std::fs::write(&path, &input.data).map_err(|e| format!("{}: {e}", path.display()))?;
            if input.target == Target::SceneDeps {
                let mut note = path.into_os_string();
                note.push(".txt");
                std::fs::write(
                    &note,
                    format!("scene: {}\nslot: {}\n", input.scene, input.slot),
                )
                .map_err(|e| format!("corpus note: {e}"))?;
            }
        }
        self.kept += 1;
        let entries = self.corpus.entry(input.target).or_default();
        if entries.len() < 2000 {
            entries.push(input);
        } else {
            // Replace a kept (not seed) input; seeds come first.
            let k = entries.len() / 2 + (fnv1a(&input.data) as usize) % (entries.len() / 2);
            entries[k] = input;
        }
        Ok(())
    }

    fn status_line(&self, elapsed: f64) -> String {
        let total = |f: fn(&Counts) -> u64| self.counts.values().map(f).sum::<u64>();
        let per: Vec<String> = self
            .counts
            .iter()
            .map(|(t, c)| format!("{} {}", t.name(), c.execs))
            .collect();
        format!(
            "[{elapsed:6.0}s] execs {} ({:.0}/s) | {} | ok {} err {} | crashes {} panics {} hangs {} | corpus {} | worker peak {} MiB",
            self.execs,
            self.execs as f64 / elapsed.max(1e-9),
            per.join(" "),
            total(|c| c.ok),
            total(|c| c.err),
            total(|c| c.crashes),
            total(|c| c.panics),
            total(|c| c.hangs),
            self.corpus.values().map(Vec::len).sum::<usize>(),
            self.peak_kb / 1024
        )
    }
}

/// Writes `input` to `dir` as `PREFIX_KIND_HASH.EXT` with a `.txt` note beside it that
/// says how to replay it; returns the input's path.
fn save_input(
    dir: &Path,
    kind: &str,
    input: &Input,
    message: &str,
    log: &[String],
    elapsed: Duration,
) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let name = format!(
        "{}_{}_{:016x}.{}",
        input.target.prefix(),
        kind.to_lowercase(),
        fnv1a(&input.data),
        input.ext()
    );
    let path = dir.join(name);
    let note = format!(
        "kind: {kind}\ntarget: {}\nscene: {}\nslot: {}\norigin: {}\nafter: {} ms\nmessage: {}\nmutations:\n{}\nreplay: cargo run --release --example fuzz -- --replay {}\n",
        input.target.name(),
        input.scene,
        input.slot,
        input.origin,
        elapsed.as_millis(),
        message.replace('\n', "\n  "),
        log.iter().map(|l| format!("  {l}\n")).collect::<String>(),
        path.display()
    );
    std::fs::write(&path, &input.data).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut note_path = path.clone().into_os_string();
    note_path.push(".txt");
    std::fs::write(&note_path, note).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

/// A seed file's target, scene and slot: from a `FILE.txt` note (`target:`, `scene:`,
/// `slot:` lines) or from its name.
fn classify(path: &Path) -> Option<(Target, String, String)> {
    let name = path.file_name()?.to_string_lossy().into_owned();
    let mut note = path.as_os_str().to_owned();
    note.push(".txt");
    let note = std::fs::read_to_string(&note).unwrap_or_default();
    let field = |k: &str| {
        note.lines()
            .find_map(|l| l.strip_prefix(k).map(|v| v.trim().to_string()))
    };
    let target = field("target:")
        .and_then(|t| Target::from_name(&t))
        .or_else(|| Target::of_file(&name))?;
    let (scene, slot) = target.default_scene_slot();
    Some((
        target,
        field("scene:").unwrap_or_else(|| scene.to_string()),
        field("slot:").unwrap_or_else(|| slot.to_string()),
    ))
}

/// A small BVH of the shapes tools write: two roots, six and three channels in different
/// orders, an End Site, braces after keywords, a name with spaces and a colon.
const SMALL_BVH: &str = "HIERARCHY
ROOT Hips
{
	OFFSET 0 0 0
	CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
	JOINT mixamorig:Left Up Leg {
		OFFSET 1.5 -2 0.25
		CHANNELS 3 Zrotation Yrotation Xrotation
		End Site
		{
			OFFSET 0 -4 0
		}
	}
}
ROOT Prop
{
	OFFSET 10 0 0
	CHANNELS 2 Yposition Xrotation
}
MOTION
Frames: 3
Frame Time: 0.0333333
1 2 3 10 20 30 -5 .5 1e-5 7 -1.2E+02
1.5 2 3 11 21 31 -5 .5 0 7 0

2 2 3 12 22 32 -5 .5 0 7 90
";

/// The BVH seeds: [`SMALL_BVH`] and the first `frames` frames of each real BVH fixture.
fn bvh_seeds(root: &Path) -> Vec<Input> {
    let seed = |data: Vec<u8>, origin: String| Input {
        target: Target::Bvh,
        scene: String::new(),
        slot: Target::Bvh.default_scene_slot().1.to_string(),
        data,
        origin,
        ok: false,
    };
    let mut seeds = vec![seed(SMALL_BVH.as_bytes().to_vec(), "SMALL_BVH".to_string())];
    for (name, frames) in [("test_mocapbank.bvh", 20), ("01_01.bvh", 8)] {
        let path = root.join("tests/fixtures/realdata").join(name);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        // Keep the hierarchy, `Frames:` (set to the frames kept), `Frame Time:` and the
        // first frames.
        let mut out = String::new();
        let mut frame_lines = None;
        for line in text.split_inclusive('\n') {
            match frame_lines {
                None => {
                    if line.trim_start().starts_with("Frames:") {
                        let eol = if line.ends_with("\r\n") { "\r\n" } else { "\n" };
                        out.push_str(&format!("Frames: {frames}{eol}"));
                        continue;
                    }
                    if line.trim_start().starts_with("Frame Time:") {
                        frame_lines = Some(0);
                    }
                    out.push_str(line);
                }
                Some(n) if n < frames => {
                    out.push_str(line);
                    frame_lines = Some(n + 1);
                }
                Some(_) => break,
            }
        }
        seeds.push(seed(
            out.into_bytes(),
            format!("{} (first {frames} frames)", path.display()),
        ));
    }
    seeds
}

/// Accessors over one binary buffer, for the glTF seeds.
#[derive(Default)]
struct GltfSeed {
    bin: Vec<u8>,
    views: Vec<String>,
    accessors: Vec<String>,
}

impl GltfSeed {
    /// Adds `bytes` as a buffer view (with `stride` when not 0) and an accessor over it
    /// (`accessor` is its JSON with `{view}` where the view's index goes).
    fn add(&mut self, bytes: &[u8], stride: usize, accessor: &str) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let stride = if stride > 0 {
            format!(",\"byteStride\":{stride}")
        } else {
            String::new()
        };
        self.views.push(format!(
            "{{\"buffer\":0,\"byteOffset\":{},\"byteLength\":{}{stride}}}",
            self.bin.len(),
            bytes.len()
        ));
        self.bin.extend_from_slice(bytes);
        self.accessors
            .push(accessor.replace("{view}", &(self.views.len() - 1).to_string()));
        self.accessors.len() - 1
    }

    /// FLOAT values of type `ty` (`SCALAR`, `VEC3`, `VEC4`).
    fn floats(&mut self, v: &[f32], ty: &str) -> usize {
        let comps = match ty {
            "SCALAR" => 1,
            "VEC3" => 3,
            _ => 4,
        };
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let acc = format!(
            "{{\"bufferView\":{{view}},\"componentType\":5126,\"count\":{},\"type\":\"{ty}\"}}",
            v.len() / comps
        );
        self.add(&bytes, 0, &acc)
    }
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let at = |k: usize| u32::from(c.get(k).copied().unwrap_or(0));
        let n = (at(0) << 16) | (at(1) << 8) | at(2);
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// A small glTF of the shape Blender writes: an `Armature` node (-90° about X, scale 0.01)
/// above a three-joint skin, and two animations with LINEAR, STEP and CUBICSPLINE
/// channels, normalized SHORT rotations in an interleaved view, a sparse accessor, and
/// scale and weights channels. Returns the JSON (one line per top-level member, so line
/// mutations have something to work on) and the buffer.
fn gltf_seed(uri: Option<&str>) -> (String, Vec<u8>) {
    let mut g = GltfSeed::default();
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let t0 = g.floats(&[0.0, 1.0 / 30.0, 2.0 / 30.0, 3.0 / 30.0], "SCALAR");
    let q0 = g.floats(
        &[
            0.0, 0.0, 0.0, 1.0, 0.0, 0.17, 0.0, 0.985, 0.0, -0.42, 0.0, -0.906, 0.0, s, 0.0, s,
        ],
        "VEC4",
    );
    let t1 = g.floats(&[0.0, 0.1, 0.2], "SCALAR");
    let v1 = g.floats(&[0.0, 0.0, 100.0, 5.0, 0.0, 102.0, 10.0, 0.0, 98.0], "VEC3");
    let t2 = g.floats(&[0.0, 0.5], "SCALAR");
    let c2 = g.floats(
        &[
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.05, 0.9987, 0.3, 0.0, 0.1, -0.05, //
            -0.2, 0.1, 0.0, 0.0, 0.2955, 0.0, 0.0, 0.9553, 0.0, 0.0, 0.0, 0.0,
        ],
        "VEC4",
    );
    let t3 = g.floats(&[1.0, 1.5], "SCALAR");
    // Two normalized SHORT quaternions, 8 bytes each, 12 bytes apart.
    let mut shorts = Vec::new();
    for q in [[0.0f32, 0.087, 0.0, 0.996], [0.0, -0.259, 0.0, 0.966]] {
        for c in q {
            shorts.extend(((c * 32767.0).round() as i16).to_le_bytes());
        }
        shorts.extend([0u8; 4]);
    }
    let q3 = g.add(
        &shorts,
        12,
        "{\"bufferView\":{view},\"componentType\":5122,\"normalized\":true,\"count\":2,\"type\":\"VEC4\"}",
    );
    // Sparse: zeros, element 1 replaced.
    let idx = g.add(
        &1u16.to_le_bytes(),
        0,
        "{\"bufferView\":{view},\"componentType\":5123,\"count\":1,\"type\":\"SCALAR\"}",
    );
    let vals = g.floats(&[0.0, 10.0, 0.0], "VEC3");
    let idx_view = idx;
    let vals_view = vals;
    g.accessors.push(format!(
        "{{\"componentType\":5126,\"count\":2,\"type\":\"VEC3\",\"sparse\":{{\"count\":1,\"indices\":{{\"bufferView\":{idx_view},\"componentType\":5123}},\"values\":{{\"bufferView\":{vals_view}}}}}}}"
    ));
    let sp = g.accessors.len() - 1;
    let sc = g.floats(&[1.0, 1.0, 1.0, 1.0, 1.2, 1.0], "VEC3");
    let w = g.floats(&[0.0, 1.0], "SCALAR");
    let buffer = match uri {
        Some(u) => format!("{{\"byteLength\":{},\"uri\":\"{u}\"}}", g.bin.len()),
        None => format!("{{\"byteLength\":{}}}", g.bin.len()),
    };
    let json = format!(
        "{{\n\"asset\":{{\"version\":\"2.0\",\"generator\":\"drape fuzz seed\"}},\n\
\"scene\":0,\n\
\"scenes\":[{{\"nodes\":[1,3]}}],\n\
\"nodes\":[\n\
{{\"name\":\"Head\",\"translation\":[0,30,0],\"rotation\":[-0.0998,0,0,0.995]}},\n\
{{\"name\":\"Armature\",\"rotation\":[-{s},0,0,{s}],\"scale\":[0.01,0.01,0.01],\"children\":[4]}},\n\
{{\"name\":\"Spine\",\"translation\":[0,20,0],\"children\":[0]}},\n\
{{\"name\":\"Body\",\"matrix\":[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]}},\n\
{{\"name\":\"Hips\",\"translation\":[0,0,100],\"children\":[2]}}\n\
],\n\
\"skins\":[{{\"joints\":[0,4,2],\"skeleton\":4}}],\n\
\"animations\":[\n\
{{\"name\":\"Walk\",\"channels\":[\n\
{{\"sampler\":0,\"target\":{{\"node\":4,\"path\":\"rotation\"}}}},\n\
{{\"sampler\":1,\"target\":{{\"node\":4,\"path\":\"translation\"}}}},\n\
{{\"sampler\":2,\"target\":{{\"node\":2,\"path\":\"rotation\"}}}}\n\
],\"samplers\":[\n\
{{\"input\":{t0},\"output\":{q0},\"interpolation\":\"LINEAR\"}},\n\
{{\"input\":{t1},\"output\":{v1},\"interpolation\":\"STEP\"}},\n\
{{\"input\":{t2},\"output\":{c2},\"interpolation\":\"CUBICSPLINE\"}}\n\
]}},\n\
{{\"name\":\"Jump\",\"channels\":[\n\
{{\"sampler\":0,\"target\":{{\"node\":0,\"path\":\"rotation\"}}}},\n\
{{\"sampler\":1,\"target\":{{\"node\":0,\"path\":\"translation\"}}}},\n\
{{\"sampler\":2,\"target\":{{\"node\":2,\"path\":\"scale\"}}}},\n\
{{\"sampler\":3,\"target\":{{\"node\":3,\"path\":\"weights\"}}}}\n\
],\"samplers\":[\n\
{{\"input\":{t3},\"output\":{q3}}},\n\
{{\"input\":{t3},\"output\":{sp},\"interpolation\":\"STEP\"}},\n\
{{\"input\":{t3},\"output\":{sc}}},\n\
{{\"input\":{t3},\"output\":{w}}}\n\
]}}\n\
],\n\
\"buffers\":[{buffer}],\n\
\"bufferViews\":[\n{}\n],\n\
\"accessors\":[\n{}\n]\n}}\n",
        g.views.join(",\n"),
        g.accessors.join(",\n"),
    );
    (json, g.bin)
}

/// A skinned body for `drape fit`: a box standing 1.7 m tall on two joints, its mesh under
/// a Z-up `Armature` node, as a rig exporter writes one.
fn body_seed() -> String {
    let mut pos = Vec::new();
    for &(x, y, z) in &[
        (-0.2f32, -0.1f32, 0.0f32),
        (0.2, -0.1, 0.0),
        (0.2, 0.1, 0.0),
        (-0.2, 0.1, 0.0),
        (-0.2, -0.1, 1.7),
        (0.2, -0.1, 1.7),
        (0.2, 0.1, 1.7),
        (-0.2, 0.1, 1.7),
    ] {
        pos.extend([x, y, z]);
    }
    let idx: [u16; 36] = [
        0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4, 1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6,
        3, 0, 4, 3, 4, 7,
    ];
    let joints: [u8; 32] = [
        0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0,
        0, 0,
    ];
    let weights: Vec<f32> = (0..8).flat_map(|_| [1.0f32, 0.0, 0.0, 0.0]).collect();
    let mut bin: Vec<u8> = pos.iter().flat_map(|f| f.to_le_bytes()).collect();
    bin.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
    bin.extend(joints);
    bin.extend(weights.iter().flat_map(|f| f.to_le_bytes()));
    format!(
        "{{\"asset\":{{\"version\":\"2.0\"}},\"nodes\":[\
{{\"name\":\"Armature\",\"rotation\":[-0.70710677,0,0,0.70710677],\"children\":[1,2]}},\
{{\"name\":\"Body\",\"mesh\":0,\"skin\":0}},\
{{\"name\":\"Hips\",\"translation\":[0,0,0.9],\"children\":[3]}},\
{{\"name\":\"Head\",\"translation\":[0,0,0.7]}}],\
\"meshes\":[{{\"primitives\":[{{\"attributes\":{{\"POSITION\":0,\"JOINTS_0\":2,\"WEIGHTS_0\":3}},\"indices\":1}}]}}],\
\"skins\":[{{\"joints\":[2,3]}}],\
\"buffers\":[{{\"byteLength\":{},\"uri\":\"data:application/octet-stream;base64,{}\"}}],\
\"bufferViews\":[{{\"buffer\":0,\"byteOffset\":0,\"byteLength\":96}},{{\"buffer\":0,\"byteOffset\":96,\"byteLength\":72}},\
{{\"buffer\":0,\"byteOffset\":168,\"byteLength\":32}},{{\"buffer\":0,\"byteOffset\":200,\"byteLength\":128}}],\
\"accessors\":[{{\"bufferView\":0,\"componentType\":5126,\"count\":8,\"type\":\"VEC3\"}},\
{{\"bufferView\":1,\"componentType\":5123,\"count\":36,\"type\":\"SCALAR\"}},\
{{\"bufferView\":2,\"componentType\":5121,\"count\":8,\"type\":\"VEC4\"}},\
{{\"bufferView\":3,\"componentType\":5126,\"count\":8,\"type\":\"VEC4\"}}]}}\n",
        bin.len(),
        base64(&bin)
    )
}

/// The glTF seeds: [`gltf_seed`] with its buffer embedded as base64, and as a `.glb`.
fn gltf_seeds() -> Vec<Input> {
    let seed = |data: Vec<u8>, slot: &str, origin: &str| Input {
        target: Target::Gltf,
        scene: String::new(),
        slot: slot.to_string(),
        data,
        origin: origin.to_string(),
        ok: false,
    };
    let (_, bin) = gltf_seed(None);
    let uri = format!("data:application/octet-stream;base64,{}", base64(&bin));
    let (text, _) = gltf_seed(Some(&uri));
    let (json, mut bin) = gltf_seed(None);
    let mut json = json.into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut glb = Vec::with_capacity(total);
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(total as u32).to_le_bytes());
    glb.extend_from_slice(&(json.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json);
    glb.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin);
    vec![
        seed(text.into_bytes(), GLTF_SLOT, "gltf_seed (base64 buffer)"),
        seed(glb, "fuzz/motion.glb", "gltf_seed (.glb)"),
        seed(
            body_seed().into_bytes(),
            GLTF_SLOT,
            "body_seed (skinned box)",
        ),
    ]
}

/// Tracker seeds: an OpenFace CSV, a MediaPipe CSV and an iBUG `.pts`, a few frames each of
/// landmarks spread over a face-sized patch.
fn tracker_seeds() -> Vec<Input> {
    let seed = |text: String, slot: &str, origin: &str| Input {
        target: Target::Track,
        scene: String::new(),
        slot: slot.to_string(),
        data: text.into_bytes(),
        origin: origin.to_string(),
        ok: false,
    };
    let spot = |i: usize, f: usize| {
        let a = i as f64 * 2.399;
        let r = (i as f64 / 68.0).sqrt();
        (
            r * a.cos() + 0.001 * f as f64,
            r * a.sin(),
            0.1 * (3.0 * a).sin(),
        )
    };
    let mut of = String::from("frame, face_id, timestamp, confidence, success");
    for a in ["x", "y", "X", "Y", "Z"] {
        for i in 0..68 {
            of += &format!(", {a}_{i}");
        }
    }
    of += "\n";
    for f in 0..4 {
        of += &format!(
            "{}, 0, {:.3}, {}, {}",
            f + 1,
            f as f64 / 30.0,
            0.98,
            u8::from(f != 2)
        );
        for a in 0..5 {
            for i in 0..68 {
                let (x, y, z) = spot(i, f);
                let v = match a {
                    0 | 2 => 300.0 + 80.0 * x,
                    1 | 3 => 200.0 + 80.0 * y,
                    _ => 600.0 + 80.0 * z,
                };
                of += &format!(", {v:.3}");
            }
        }
        of += "\n";
    }
    let mut mp = String::from("# image: 640x480\ntimestamp_ms,presence");
    for i in 0..468 {
        mp += &format!(",x_{i},y_{i},z_{i}");
    }
    mp += "\n";
    for f in 0..3 {
        mp += &format!("{},0.9", f * 40);
        for i in 0..468 {
            let (x, y, z) = spot(i % 97 + i / 97, f);
            mp += &format!(",{:.5},{:.5},{:.5}", 0.5 + 0.2 * x, 0.5 + 0.2 * y, 0.05 * z);
        }
        mp += "\n";
    }
    let pts = pts_frame(0);
    let mut pts3 = String::from("version: 1\nn_points: 68\n{\n");
    let mut list = Vec::new();
    for i in 0..68 {
        let (x, y, z) = spot(i, 0);
        pts3 += &format!("{:.3} {:.3} {:.3}\n", 80.0 * x, 80.0 * y, 80.0 * z);
        list.push(format!(
            "[{:.3}, {:.3}, {:.3}]",
            80.0 * x,
            80.0 * y,
            80.0 * z
        ));
    }
    pts3 += "}\n";
    // The seven parts that cover the 68 points once (not the mouth's halves as well).
    let labels: Vec<String> = scene::landmarks::LJSON_PARTS[..7]
        .iter()
        .map(|(n, a, len)| {
            let m: Vec<String> = (*a..a + len)
                .map(|i| ((i * 29 + 7) % 68).to_string())
                .collect();
            format!("{{\"label\": \"{n}\", \"mask\": [{}]}}", m.join(", "))
        })
        .collect();
    let mut shuffled = vec![String::new(); 68];
    for (i, p) in list.iter().enumerate() {
        shuffled[(i * 29 + 7) % 68] = p.clone();
    }
    let ljson = format!(
        "{{\"version\": 2, \"groups\": {{\"face\": {{\"landmarks\": {{\"points\": [{}]}}, \"labels\": [{}]}}}}}}",
        shuffled.join(", "),
        labels.join(", ")
    );
    vec![
        seed(pts3, "fuzz/head.pts", "tracker_seeds (iBUG .pts, 3D)"),
        seed(ljson, "fuzz/head.ljson", "tracker_seeds (menpo LJSON)"),
        seed(
            format!("[{}]", list.join(",\n")),
            "fuzz/head.json",
            "tracker_seeds (JSON list)",
        ),
        seed(of, "fuzz/openface.csv", "tracker_seeds (OpenFace)"),
        seed(mp, "fuzz/mediapipe.csv", "tracker_seeds (MediaPipe)"),
        seed(
            pts_frame(1),
            "fuzz/annot/000002.pts",
            "tracker_seeds (iBUG .pts frames)",
        ),
        seed(pts, "fuzz/neutral.pts", "tracker_seeds (iBUG .pts)"),
    ]
}

/// WAV seeds as recorders and editors write them: 16-bit mono, 24-bit stereo with a `LIST`
/// chunk of odd length, 32-bit float extensible, 8-bit, and a streamed file whose `data`
/// size is unknown (`0xFFFFFFFF`).
fn wav_seeds() -> Vec<Input> {
    let wav = |tag: u16, channels: u16, bits: u16, extra: &[u8], streamed: bool, frames: usize| {
        let width = usize::from(bits / 8);
        let mut data = Vec::new();
        for f in 0..frames {
            for c in 0..channels {
                let v = ((f as f64 * 0.07).sin() * 0.5) * if c == 0 { 1.0 } else { -1.0 };
                match (tag, bits) {
                    (3, 32) | (0xFFFE, 32) => data.extend_from_slice(&(v as f32).to_le_bytes()),
                    (_, 8) => data.push((128.0 + v * 127.0) as u8),
                    _ => {
                        let i = (v * f64::from(1u32 << (bits - 1))) as i32;
                        data.extend_from_slice(&i.to_le_bytes()[..width]);
                    }
                }
            }
        }
        let mut fmt = Vec::new();
        fmt.extend_from_slice(&tag.to_le_bytes());
        fmt.extend_from_slice(&channels.to_le_bytes());
        fmt.extend_from_slice(&16_000u32.to_le_bytes());
        fmt.extend_from_slice(&(16_000 * u32::from(channels) * u32::from(bits / 8)).to_le_bytes());
        fmt.extend_from_slice(&(channels * bits / 8).to_le_bytes());
        fmt.extend_from_slice(&bits.to_le_bytes());
        if tag == 0xFFFE {
            fmt.extend_from_slice(&22u16.to_le_bytes());
            fmt.extend_from_slice(&bits.to_le_bytes());
            fmt.extend_from_slice(&3u32.to_le_bytes());
            // KSDATAFORMAT_SUBTYPE_IEEE_FLOAT.
            fmt.extend_from_slice(&[
                3, 0, 0, 0, 0, 0, 0x10, 0, 0x80, 0, 0, 0xAA, 0, 0x38, 0x9B, 0x71,
            ]);
        }
        let mut body = b"WAVEfmt ".to_vec();
        body.extend_from_slice(&(fmt.len() as u32).to_le_bytes());
        body.extend_from_slice(&fmt);
        body.extend_from_slice(extra);
        body.extend_from_slice(b"data");
        let size = if streamed {
            u32::MAX
        } else {
            data.len() as u32
        };
        body.extend_from_slice(&size.to_le_bytes());
        body.extend_from_slice(&data);
        let mut out = b"RIFF".to_vec();
        out.extend_from_slice(&(body.len() as u32).to_le_bytes());
        out.extend_from_slice(&body);
        out
    };
    let list = b"LIST\x05\x00\x00\x00INFOx\x00";
    let seed = |data: Vec<u8>, origin: &str| Input {
        target: Target::Wav,
        scene: String::new(),
        slot: "fuzz/speech.wav".to_string(),
        data,
        origin: origin.to_string(),
        ok: false,
    };
    vec![
        seed(wav(1, 1, 16, &[], false, 200), "wav_seeds (16-bit mono)"),
        seed(
            wav(1, 2, 24, list, false, 120),
            "wav_seeds (24-bit stereo, LIST)",
        ),
        seed(
            wav(0xFFFE, 2, 32, &[], false, 100),
            "wav_seeds (float, extensible)",
        ),
        seed(wav(1, 1, 8, &[], false, 150), "wav_seeds (8-bit)"),
        seed(wav(3, 1, 32, &[], true, 90), "wav_seeds (float, streamed)"),
    ]
}

/// A crowd scene with its first three members only, the third with a motion of its own.
fn trim_crowd(data: &[u8]) -> Vec<u8> {
    let text = String::from_utf8_lossy(data);
    let mut kept = 0;
    let mut out = String::new();
    for l in text.lines() {
        if l.trim_start().starts_with("CrowdMember(") {
            kept += 1;
            if kept > 3 {
                continue;
            }
            if kept == 3 {
                if let Some(head) = l.trim_end().strip_suffix("),") {
                    out += head;
                    out +=
                        ", motion: Some(MotionDesc(clip: \"../motions/idle.ron\", speed: 0.9))),\n";
                    continue;
                }
            }
        }
        out += l;
        out.push('\n');
    }
    out.into_bytes()
}

/// Frame `f` of a 2D iBUG `.pts` sequence: landmarks spread over a face-sized patch.
fn pts_frame(f: usize) -> String {
    let mut pts = String::from("version: 1\nn_points: 68\n{\n");
    for i in 0..68 {
        let a = i as f64 * 2.399;
        let r = (i as f64 / 68.0).sqrt();
        let (x, y) = (r * a.cos() + 0.001 * f as f64, r * a.sin());
        pts += &format!("{:.3} {:.3}\n", 300.0 + 80.0 * x, 200.0 + 80.0 * y);
    }
    pts + "}\n"
}

/// Joint-centre seeds: the real body's joints as a rig tool names them, one file flat and one
/// under `"joints"` with a few joints only.
/// The face scene's skin texture as a JPEG (what a textured scan or a photograph often
/// is), a `scene_deps` seed in the PNG's slot: textures are decoded by their content.
fn jpeg_seeds(root: &Path) -> Vec<Input> {
    let slot = "assets/face/skin.png";
    let Ok(img) = image::open(root.join(slot)) else {
        return Vec::new();
    };
    let small = img.thumbnail(64, 64).to_rgb8();
    let mut data = Vec::new();
    let encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut data, 80);
    if small.write_with_encoder(encoder).is_err() {
        return Vec::new();
    }
    vec![Input {
        target: Target::SceneDeps,
        scene: "assets/scenes/face.ron".to_string(),
        slot: slot.to_string(),
        data,
        origin: "skin.png as a 64 px JPEG".to_string(),
        ok: false,
    }]
}

fn joints_seeds() -> Vec<Input> {
    let seed = |text: &str, origin: &str| Input {
        target: Target::Joints,
        scene: String::new(),
        slot: JOINTS_SLOT.to_string(),
        data: text.as_bytes().to_vec(),
        origin: origin.to_string(),
        ok: false,
    };
    vec![
        seed(JOINTS_SEED, "JOINTS_SEED"),
        seed(
            "{\"joints\": {\"mixamorig:LeftUpLeg\": [0.11, 0.04, 0.03], \"RightLeg\": [-0.15, -0.35, 0.03], \"Spine2\": [0.0, 0.37, 0.06], \"LeftToeBase\": [0.2, -0.8, 0.15]}}\n",
            "joints (partial, rig names)",
        ),
    ]
}

/// The real body's joints (the file's coordinates, metres), as `drape fit` places them.
const JOINTS_SEED: &str = r#"{
  "pelvis": [0.0, 0.095, 0.023],
  "spine": [0.0, 0.198, 0.052],
  "chest": [0.0, 0.368, 0.062],
  "neck": [0.0, 0.581, 0.009],
  "head": [0.0, 0.690, 0.027],
  "upperarm_l": [0.202, 0.483, 0.013],
  "forearm_l": [0.326, 0.338, 0.042],
  "hand_l": [0.409, 0.258, 0.148],
  "thigh_l": [0.115, 0.046, 0.030],
  "calf_l": [0.152, -0.348, 0.026],
  "foot_l": [0.220, -0.742, 0.001],
  "upperarm_r": [-0.202, 0.483, 0.013],
  "forearm_r": [-0.326, 0.338, 0.042],
  "hand_r": [-0.409, 0.258, 0.148],
  "thigh_r": [-0.115, 0.046, 0.030],
  "calf_r": [-0.152, -0.348, 0.026],
  "foot_r": [-0.220, -0.742, 0.001]
}
"#;

/// Seeds from a folder named like `tests/fuzz/` (notes and other files are skipped).
fn folder_seeds(dir: &Path) -> Vec<Input> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|e| e != "txt" && e != "md"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .filter_map(|p| {
            let (target, scene, slot) = classify(&p)?;
            let data = std::fs::read(&p).ok()?;
            Some(Input {
                target,
                scene,
                slot,
                data,
                origin: p.display().to_string(),
                ok: false,
            })
        })
        .collect()
}

/// Seeds from the shipped assets: each file of a target's kind, and for `scene_deps` every
/// file each shipped scene reads.
fn shipped_seeds(root: &Path) -> Result<Vec<Input>, String> {
    let files =
        shipped_files(root).map_err(|e| format!("reading {}/assets: {e}", root.display()))?;
    let mut base = MemorySource::new();
    for (p, b) in &files {
        base.insert(p, b.clone());
    }
    let mut seeds = Vec::new();
    let mut add = |target: Target, scene: &str, slot: &str, data: &[u8], origin: &str| {
        seeds.push(Input {
            target,
            scene: scene.to_string(),
            slot: slot.to_string(),
            data: data.to_vec(),
            origin: origin.to_string(),
            ok: false,
        })
    };
    for (p, data) in &files {
        // A crowd's seed keeps three members: each is a simulation settled at load.
        let trimmed;
        let data = if p.ends_with("/crowd.ron") {
            trimmed = trim_crowd(data);
            &trimmed
        } else {
            data
        };
        let (target, scene_path, slot) = if p.starts_with("assets/scenes/") && p.ends_with(".ron") {
            (Target::Scene, SCENE_SLOT, SCENE_SLOT)
        } else if p.ends_with("/skeleton.ron") {
            (Target::Skeleton, "", "fuzz/skeleton.ron")
        } else if p.starts_with("assets/motions/") && p.ends_with(".ron") {
            (Target::Clip, "", "fuzz/clip.ron")
        } else if p.ends_with(".map.ron") {
            let obj = p.replace(".map.ron", ".obj");
            add(Target::BehaviourMap, &obj, MAP_SLOT, data, p);
            continue;
        } else if p.ends_with(".obj") {
            (Target::Obj, "", "fuzz/mesh.obj")
        } else if p.starts_with("assets/face/") && p.ends_with(".ron") {
            (Target::Face, "", FACE_SLOT)
        } else if p.ends_with(".csv") {
            (Target::Track, "", "fuzz/track.csv")
        } else if p.ends_with(".fap") {
            (Target::Fap, "", "fuzz/sequence.fap")
        } else {
            continue;
        };
        add(target, scene_path, slot, data, p);
        if target == Target::Scene {
            // The files this scene reads, each one a seed of `scene_deps`.
            match scene::load_scene(&base, Path::new(p)) {
                Ok(s) => {
                    for f in &s.files {
                        let f = f.to_string_lossy().replace('\\', "/");
                        if f == *p {
                            continue;
                        }
                        if let Some((_, bytes)) = files.iter().find(|(q, _)| *q == f) {
                            add(Target::SceneDeps, p, &f, bytes, &format!("{f} of {p}"));
                        }
                    }
                }
                Err(e) => {
                    eprintln!("fuzz: shipped scene does not load, no scene_deps seeds from it: {e}")
                }
            }
        }
    }
    Ok(seeds)
}

fn fuzz(args: &Args) -> Result<i32, String> {
    let start = Instant::now();
    let crashes_dir = args
        .crashes
        .clone()
        .unwrap_or_else(|| args.root.join("target/fuzz-crashes"));
    let mut seeds = shipped_seeds(&args.root)?;
    seeds.extend(bvh_seeds(&args.root));
    seeds.extend(gltf_seeds());
    seeds.extend(joints_seeds());
    seeds.extend(jpeg_seeds(&args.root));
    seeds.extend(tracker_seeds());
    seeds.extend(wav_seeds());
    seeds.extend(folder_seeds(&args.root.join("tests/fuzz")));
    if let Some(dir) = &args.corpus {
        seeds.extend(folder_seeds(dir));
    }
    seeds.retain(|s| args.targets.contains(&s.target) && s.data.len() <= args.max_len);
    if seeds.is_empty() {
        return Err("no seeds for the chosen targets".to_string());
    }
    let limit = match (args.seconds, args.execs) {
        (None, None) => Some(60.0),
        (s, _) => s,
    };
    let mut fz = Fuzzer {
        args,
        crashes_dir,
        worker: None,
        counts: BTreeMap::new(),
        findings: BTreeMap::new(),
        seen: HashSet::new(),
        no_line: BTreeMap::new(),
        corpus: BTreeMap::new(),
        kept: 0,
        peak_kb: 0,
        restarts: 0,
        execs: 0,
    };
    let mut rng = Rng::new(args.seed);
    let out_of_time = |fz: &Fuzzer| {
        limit.is_some_and(|s| start.elapsed().as_secs_f64() >= s)
            || args.execs.is_some_and(|n| fz.execs >= n)
    };
    println!(
        "fuzz: {} seeds, targets {}, seed {}, timeout {} ms, worker data limit {} MiB",
        seeds.len(),
        args.targets
            .iter()
            .map(|t| t.name())
            .collect::<Vec<_>>()
            .join(","),
        args.seed,
        args.timeout_ms,
        args.mem_mb
    );
    // Every seed runs once; a seed that crashes or hangs is a finding and is not mutated.
    for mut s in seeds {
        if out_of_time(&fz) {
            break;
        }
        let before = fz.findings.values().map(|f| f.count).sum::<u64>();
        s.ok = fz.exec(&s, &["(seed, not mutated)".to_string()])?.1;
        if fz.findings.values().map(|f| f.count).sum::<u64>() == before {
            fz.corpus.entry(s.target).or_default().push(s);
        }
    }
    let targets: Vec<Target> = args
        .targets
        .iter()
        .copied()
        .filter(|t| fz.corpus.get(t).is_some_and(|c| !c.is_empty()))
        .collect();
    let weights: Vec<u64> = targets.iter().map(|t| t.weight()).collect();
    let weight_sum: u64 = weights.iter().sum();
    let mut last_status = Instant::now();
    let mut log = Vec::new();
    while !targets.is_empty() && !out_of_time(&fz) {
        let mut r = rng.next() % weight_sum.max(1);
        let mut target = targets[0];
        for (t, w) in targets.iter().zip(&weights) {
            if r < *w {
                target = *t;
                break;
            }
            r -= w;
        }
        let entries = fz.corpus.get(&target).map(Vec::as_slice).unwrap_or(&[]);
        if entries.is_empty() {
            continue;
        }
        // Half the time the parent is an input that loads, so mutations reach past parsing.
        let loading: Vec<&Input> = entries.iter().filter(|e| e.ok).collect();
        let parent = if !loading.is_empty() && rng.chance(2) {
            loading[rng.below(loading.len())]
        } else {
            &entries[rng.below(entries.len())]
        };
        // Splice partners: inputs read from the same kind of path.
        let ext = |s: &str| s.rsplit('.').next().unwrap_or("").to_string();
        let same: Vec<&Input> = entries
            .iter()
            .filter(|e| ext(&e.slot) == ext(&parent.slot))
            .collect();
        let partner = same[rng.below(same.len())];
        let mut input = Input {
            target,
            scene: parent.scene.clone(),
            slot: parent.slot.clone(),
            data: parent.data.clone(),
            origin: format!(
                "mutant of {}",
                parent.origin.trim_start_matches("mutant of ")
            ),
            ok: false,
        };
        log.clear();
        let rounds = match rng.below(8) {
            0..=3 => 1,
            4..=6 => 2 + rng.below(3),
            _ => 1 + rng.below(8),
        };
        for _ in 0..rounds {
            mutate(
                &mut input.data,
                &partner.data,
                &mut rng,
                args.max_len,
                &mut log,
            );
        }
        let (new, ok) = fz.exec(&input, &log)?;
        if new {
            input.ok = ok;
            fz.keep(input)?;
        }
        if last_status.elapsed() >= Duration::from_secs(10) {
            last_status = Instant::now();
            println!("{}", fz.status_line(start.elapsed().as_secs_f64()));
        }
    }
    fz.stop_worker(false);
    let elapsed = start.elapsed().as_secs_f64();
    println!("{}", fz.status_line(elapsed));
    println!();
    println!(
        "{:<14} {:>8} {:>8} {:>8} {:>6} {:>6} {:>5} {:>5} {:>9}",
        "target", "execs", "ok", "err", "panic", "crash", "hang", "slow", "ms/exec"
    );
    for (t, c) in &fz.counts {
        println!(
            "{:<14} {:>8} {:>8} {:>8} {:>6} {:>6} {:>5} {:>5} {:>9.3}",
            t.name(),
            c.execs,
            c.ok,
            c.err,
            c.panics,
            c.crashes,
            c.hangs,
            c.slow,
            c.nanos as f64 / 1e6 / c.execs.max(1) as f64
        );
    }
    println!(
        "\n{} execs in {elapsed:.1} s ({:.0}/s), {} inputs kept, {} distinct results, {} worker starts, worker peak RSS {} MiB (data limit {} MiB)",
        fz.execs,
        fz.execs as f64 / elapsed.max(1e-9),
        fz.kept,
        fz.seen.len(),
        fz.restarts,
        fz.peak_kb / 1024,
        args.mem_mb
    );
    if !fz.no_line.is_empty() {
        println!(
            "\nerrors without a line number ({} kinds):",
            fz.no_line.len()
        );
        let mut v: Vec<(&String, &(u64, PathBuf))> = fz.no_line.iter().collect();
        v.sort_by(|a, b| b.1 .0.cmp(&a.1 .0).then(a.0.cmp(b.0)));
        for (sig, (n, path)) in v.iter().take(25) {
            println!("  {n:>7}x  {sig}\n            e.g. {}", path.display());
        }
    }
    if fz.findings.is_empty() {
        println!("\nno crashes, panics or hangs");
        return Ok(0);
    }
    println!("\nfindings ({} kinds):", fz.findings.len());
    for f in fz.findings.values() {
        println!(
            "  {} {} x{}: {}",
            f.kind,
            f.target.name(),
            f.count,
            f.message.lines().next().unwrap_or("")
        );
        for p in &f.saved {
            println!("      {}", p.display());
        }
    }
    Ok(1)
}

// ---------------------------------------------------------------------------------------
// Replaying one input in this process

fn replay(args: &Args, file: &Path) -> i32 {
    let data = match std::fs::read(file) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("fuzz: {}: {e}", file.display());
            return 2;
        }
    };
    let classified = classify(file);
    let target = match args.targets.as_slice() {
        [t] => Some(*t),
        _ => classified.as_ref().map(|c| c.0),
    };
    let Some(target) = target else {
        eprintln!(
            "fuzz: cannot tell the target of {}: name it with --target",
            file.display()
        );
        return 2;
    };
    let (ds, dl) = target.default_scene_slot();
    let (scene_path, slot) = match classified.filter(|c| c.0 == target) {
        Some((_, s, l)) => (s, l),
        None => (ds.to_string(), dl.to_string()),
    };
    let scene_path = args.scene.clone().unwrap_or(scene_path);
    let slot = args.slot.clone().unwrap_or(slot);
    let env = match Env::new(&args.root, args.steps) {
        Ok(env) => env,
        Err(e) => {
            eprintln!("fuzz: cannot set up: {e}");
            return 2;
        }
    };
    if let Err(e) = limit_memory(args.mem_mb) {
        eprintln!("fuzz: {e}");
    }
    println!(
        "replay {} as {} (scene {scene_path}, slot {slot}), data limit {} MiB",
        file.display(),
        target.name(),
        args.mem_mb
    );
    let t0 = Instant::now();
    let r = panic::catch_unwind(AssertUnwindSafe(|| {
        run_input(&env, target, &scene_path, &slot, &data)
    }));
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    match r {
        Ok(Ok(summary)) => {
            println!("ok after {ms:.1} ms: {summary}");
            0
        }
        Ok(Err(e)) => {
            println!("error after {ms:.1} ms: {e}");
            0
        }
        Err(_) => {
            println!("panic after {ms:.1} ms");
            1
        }
    }
}

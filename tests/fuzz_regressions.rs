//! The fuzzer's regression inputs (`tests/fuzz/`): every one must be refused with an error,
//! not accepted and not a panic, within a second, in the file it was put in, at a line.
//!
//! A file's name says which loader reads it and how:
//!
//! | prefix | loaded as |
//! | --- | --- |
//! | `scene_*.ron` | a scene beside the shipped ones (`assets/scenes/`), through `load_scene` with every shipped file available |
//! | `skeleton_*.ron` | `build_body` |
//! | `clip_*.ron` | `build_clip` against the shipped skeleton |
//! | `map_*.ron` | `load_behaviour_map` for the blouse (450 vertices) |
//! | `obj_*.obj` | `parse_obj` |
//! | `bvh_*.bvh` | `parse_bvh` |
//! | `joints_*.json` | `parse_joint_centres` (`drape fit --skeleton`) |
//! | `gltf_*.gltf`, `gltf_*.glb` | `load_gltf_motion` (first animation, no other files); a `.glb` error need not have a line |
//! | `face_*.ron` | in place of `assets/face/face.ron`, through `load_scene` of the talking-head scene (so the face is also fitted) |
//! | `fap_*.fap`, `track_*.csv` | the talking-head scene's `fap` or `track`, through `load_scene` |
//! | `deps_*` | with a `NAME.txt` note (`scene: PATH`, `slot: PATH`): the shipped scene `scene` with the file at `slot` replaced |
//!
//! `*.txt` and `*.md` files are notes. Each input runs on its own thread so that a hang
//! fails this test after a second instead of stalling it; the test process's data segment
//! is capped so a runaway allocation aborts it instead of exhausting the machine. To find
//! which input aborted a run: `cargo run --release --example fuzz -- --replay tests/fuzz/FILE`
//! (or the fuzzer's seed pass, which runs each input in its own process).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use drape::scene::source::normalize;
use drape::scene::{self, AssetSource, LoadError, MemorySource};

const LIMIT: Duration = Duration::from_secs(1);
const FACE_SCENE: &str = "assets/scenes/face.ron";
const FACE_TRACK_LINE: &str = "track: Some(\"../face/hello.track.csv\")";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every shipped file under `assets/`, by its path relative to the crate root.
fn shipped() -> MemorySource {
    fn walk(root: &Path, dir: &Path, src: &mut MemorySource) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .expect("read assets folder")
            .map(|e| e.expect("assets entry").path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(root, &p, src);
            } else {
                let rel = p.strip_prefix(root).expect("under the root").to_path_buf();
                src.insert(rel, std::fs::read(&p).expect("read asset"));
            }
        }
    }
    let root = root();
    let mut src = MemorySource::new();
    walk(&root, &root.join("assets"), &mut src);
    src
}

/// How one regression input is loaded: the path its bytes are read from (the error must
/// name it) and the call.
struct Case {
    slot: PathBuf,
    run: Box<dyn FnOnce() -> Result<(), LoadError> + Send>,
}

fn note_field(path: &Path, key: &str) -> Option<String> {
    let mut note = path.as_os_str().to_owned();
    note.push(".txt");
    std::fs::read_to_string(note).ok()?.lines().find_map(|l| {
        l.strip_prefix(key)
            .map(|v| v.trim().to_string())
            .filter(|v| !v.is_empty())
    })
}

/// A scene load with `bytes` at `slot` among the shipped files.
fn scene_case(mut src: MemorySource, scene: &str, slot: &str, bytes: Vec<u8>) -> Case {
    src.insert(slot, bytes);
    let scene = PathBuf::from(scene);
    Case {
        slot: normalize(Path::new(slot)),
        run: Box::new(move || scene::load_scene(&src, &scene).map(|_| ())),
    }
}

/// The talking-head scene with its track replaced by `replacement` (a `fap:` or `track:`
/// field naming `name` in `assets/face/`).
fn face_scene_case(
    src: MemorySource,
    field: &str,
    name: &str,
    bytes: Vec<u8>,
) -> Result<Case, String> {
    let text = src
        .read(Path::new(FACE_SCENE))
        .map_err(|e| format!("shipped face scene: {e}"))?;
    if !text.contains(FACE_TRACK_LINE) {
        return Err(format!(
            "{FACE_SCENE} no longer has `{FACE_TRACK_LINE}` to replace"
        ));
    }
    let scene_text = text.replace(
        FACE_TRACK_LINE,
        &format!("{field}: Some(\"../face/{name}\")"),
    );
    let scene = "assets/scenes/fuzz_regression.ron";
    let mut src = src;
    src.insert(scene, scene_text);
    Ok(scene_case(
        src,
        scene,
        &format!("assets/face/{name}"),
        bytes,
    ))
}

/// A direct loader call on the input's text (decoding it as the loaders do).
fn text_case<F>(name: &str, bytes: Vec<u8>, load: F) -> Case
where
    F: FnOnce(&Path, &str) -> Result<(), LoadError> + Send + 'static,
{
    let slot = normalize(&Path::new("tests/fuzz").join(name));
    let path = slot.clone();
    Case {
        slot,
        run: Box::new(move || {
            let text = scene::source::decode_text(&path, bytes)?;
            load(&path, &text)
        }),
    }
}

fn case_for(path: &Path) -> Result<Case, String> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
    let prefix = name.split_once('_').map_or("", |(p, _)| p);
    let src = shipped();
    Ok(match prefix {
        "scene" => scene_case(src, &format!("assets/scenes/{name}"), &format!("assets/scenes/{name}"), bytes),
        "face" => scene_case(src, FACE_SCENE, "assets/face/face.ron", bytes),
        "fap" => face_scene_case(src, "fap", &name, bytes)?,
        "track" => face_scene_case(src, "track", &name, bytes)?,
        "deps" => {
            let (Some(scene), Some(slot)) = (note_field(path, "scene:"), note_field(path, "slot:")) else {
                return Err("a deps_ input needs a NAME.txt note with `scene:` and `slot:`".to_string());
            };
            scene_case(src, &scene, &slot, bytes)
        }
        "skeleton" => text_case(&name, bytes, |p, t| scene::build_body(p, t).map(|_| ())),
        "clip" => {
            let sk = Path::new("assets/characters/default/skeleton.ron");
            let body = src
                .read(sk)
                .and_then(|t| scene::build_body(sk, &t))
                .map_err(|e| format!("shipped skeleton: {e}"))?;
            text_case(&name, bytes, move |p, t| {
                scene::build_clip(p, t, &body.skeleton).map(|_| ())
            })
        }
        "map" => {
            let obj = Path::new("assets/characters/default/blouse.obj");
            let vertices = src
                .read(obj)
                .and_then(|t| scene::obj::parse_obj(obj, &t))
                .map_err(|e| format!("shipped blouse: {e}"))?
                .positions
                .len();
            text_case(&name, bytes, move |p, t| {
                scene::load_behaviour_map(p, t, "blouse", vertices).map(|_| ())
            })
        }
        "obj" => text_case(&name, bytes, |p, t| scene::obj::parse_obj(p, t).map(|_| ())),
        "bvh" => text_case(&name, bytes, |p, t| scene::bvh::parse_bvh(p, t).map(|_| ())),
        "joints" => text_case(&name, bytes, |p, t| {
            scene::fit::parse_joint_centres(p, t).map(|_| ())
        }),
        "gltf" => {
            use scene::gltf_motion::{load_gltf_motion, AnimationChoice};
            let slot = normalize(&Path::new("tests/fuzz").join(&name));
            let path = slot.clone();
            Case {
                slot,
                run: Box::new(move || {
                    let none = MemorySource::new();
                    load_gltf_motion(&none, &path, &bytes, AnimationChoice::First, 60.0)
                        .map(|_| ())
                }),
            }
        }
        _ => {
            return Err(
                "unknown prefix: expected scene_, skeleton_, clip_, map_, obj_, bvh_, gltf_, face_, fap_, track_ or deps_"
                    .to_string(),
            )
        }
    })
}

/// Caps the data segment so a runaway allocation aborts this test instead of the machine.
#[cfg(unix)]
fn limit_memory() {
    use rustix::process::{getrlimit, setrlimit, Resource, Rlimit};
    let cap: u64 = 3 << 30;
    let old = getrlimit(Resource::Data);
    if old.current.is_some_and(|c| c <= cap) {
        return;
    }
    let _ = setrlimit(
        Resource::Data,
        Rlimit {
            current: Some(old.maximum.map_or(cap, |m| m.min(cap))),
            maximum: old.maximum,
        },
    );
}

#[cfg(not(unix))]
fn limit_memory() {}

#[test]
fn regression_inputs_are_refused_quickly_at_a_line() {
    limit_memory();
    let dir = root().join("tests/fuzz");
    let mut inputs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/fuzz exists")
        .map(|e| e.expect("tests/fuzz entry").path())
        .filter(|p| p.is_file() && !p.extension().is_some_and(|e| e == "txt" || e == "md"))
        .collect();
    inputs.sort();
    assert!(
        !inputs.is_empty(),
        "no regression inputs in {}",
        dir.display()
    );

    let mut failures = String::new();
    for path in &inputs {
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let case = match case_for(path) {
            Ok(c) => c,
            Err(e) => {
                let _ = writeln!(failures, "{name}: {e}");
                continue;
            }
        };
        let slot = case.slot;
        let run = case.run;
        let (tx, rx) = mpsc::channel();
        // A panic drops `tx` without sending, which `recv_timeout` reports as disconnected.
        std::thread::spawn(move || {
            let t0 = Instant::now();
            let r = run();
            let _ = tx.send((r, t0.elapsed()));
        });
        let verdict = match rx.recv_timeout(LIMIT) {
            Err(mpsc::RecvTimeoutError::Timeout) => Err(format!(
                "no result within {LIMIT:?}: a hang (the loader is still running)"
            )),
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                Err("the loader panicked (see the panic message above)".to_string())
            }
            Ok((Ok(()), t)) => Err(format!("loaded without an error in {t:?}: expected Err")),
            Ok((Err(e), t)) => {
                let mut why = Vec::new();
                if t > LIMIT {
                    why.push(format!("took {t:?}, more than {LIMIT:?}"));
                }
                if normalize(&e.path) != slot {
                    why.push(format!(
                        "the error names {} instead of the input (read as {})",
                        e.path.display(),
                        slot.display()
                    ));
                }
                // A binary .glb has no lines to point at.
                if e.line.is_none() && !name.ends_with(".glb") {
                    why.push("the error has no line".to_string());
                }
                if why.is_empty() {
                    eprintln!("{name}: refused in {t:?}: {e}");
                    Ok(())
                } else {
                    Err(format!("{} (error: {e})", why.join("; ")))
                }
            }
        };
        if let Err(why) = verdict {
            let _ = writeln!(failures, "{name}: {why}");
        }
    }
    assert!(
        failures.is_empty(),
        "regression inputs not refused as they should be:\n{failures}"
    );
}

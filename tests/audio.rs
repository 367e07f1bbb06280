#![allow(clippy::unwrap_used)]
//! The face's speech sound: WAV files in the variants recorders and editors write, decoded
//! to their samples; malformed ones refused at the byte that is wrong; a scene that names
//! one, and the sound written beside a render's frames, sample for sample.

use std::path::Path;

use drape::scene::wav::{parse_wav, write_wav};
use drape::scene::{self, FsSource};

/// A test signal: a different slow sine on each channel, in −0.5..0.5.
fn signal(f: usize, c: u16) -> f64 {
    0.5 * (f as f64 * 0.05 * f64::from(c + 1)).sin()
}

/// A WAV file: `tag` 1 (PCM), 3 (float) or 0xFFFE (extensible, `sub` its format), `extra`
/// chunks between `fmt ` and `data`, the data size written as 0xFFFFFFFF when `streamed`.
#[allow(clippy::too_many_arguments)]
fn wav(
    tag: u16,
    sub: u16,
    channels: u16,
    rate: u32,
    bits: u16,
    extra: &[u8],
    streamed: bool,
    frames: usize,
) -> Vec<u8> {
    let width = usize::from(bits / 8);
    let float = tag == 3 || (tag == 0xFFFE && sub == 3);
    let mut data = Vec::new();
    for f in 0..frames {
        for c in 0..channels {
            let v = signal(f, c);
            match (float, bits) {
                (true, 32) => data.extend_from_slice(&(v as f32).to_le_bytes()),
                (true, _) => data.extend_from_slice(&v.to_le_bytes()),
                (false, 8) => data.push((128.0 + v * 128.0).round() as u8),
                (false, _) => {
                    let i = (v * f64::from(1u32 << (bits - 1))).round() as i32;
                    data.extend_from_slice(&i.to_le_bytes()[..width]);
                }
            }
        }
    }
    let mut fmt = Vec::new();
    fmt.extend_from_slice(&tag.to_le_bytes());
    fmt.extend_from_slice(&channels.to_le_bytes());
    fmt.extend_from_slice(&rate.to_le_bytes());
    fmt.extend_from_slice(&(rate * u32::from(channels) * u32::from(bits / 8)).to_le_bytes());
    fmt.extend_from_slice(&(channels * bits / 8).to_le_bytes());
    fmt.extend_from_slice(&bits.to_le_bytes());
    if tag == 0xFFFE {
        fmt.extend_from_slice(&22u16.to_le_bytes());
        fmt.extend_from_slice(&bits.to_le_bytes());
        fmt.extend_from_slice(&3u32.to_le_bytes());
        fmt.extend_from_slice(&sub.to_le_bytes());
        fmt.extend_from_slice(&[0, 0, 0, 0, 0x10, 0, 0x80, 0, 0, 0xAA, 0, 0x38, 0x9B, 0x71]);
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
}

#[test]
fn wav_files_as_tools_write_them_decode_to_their_samples() {
    // An odd-sized LIST chunk (padded) and a `fact` chunk, as editors add them.
    let mut extra = b"LIST\x05\x00\x00\x00INFOx\x00".to_vec();
    extra.extend_from_slice(b"fact\x04\x00\x00\x00\x10\x00\x00\x00");
    let cases: [(&str, Vec<u8>, u16, f64); 7] = [
        (
            "16-bit mono 44.1 kHz",
            wav(1, 0, 1, 44_100, 16, &[], false, 500),
            1,
            1.0 / 32768.0,
        ),
        (
            "24-bit stereo with LIST and fact",
            wav(1, 0, 2, 48_000, 24, &extra, false, 400),
            2,
            1e-6,
        ),
        (
            "32-bit integer",
            wav(1, 0, 2, 16_000, 32, &[], false, 300),
            2,
            1e-6,
        ),
        (
            "8-bit",
            wav(1, 0, 1, 8_000, 8, &[], false, 300),
            1,
            1.0 / 128.0,
        ),
        (
            "32-bit float, extensible",
            wav(0xFFFE, 3, 2, 48_000, 32, &[], false, 300),
            2,
            1e-7,
        ),
        (
            "64-bit float",
            wav(3, 0, 1, 22_050, 64, &[], false, 300),
            1,
            1e-7,
        ),
        (
            "16-bit PCM, extensible, streamed",
            wav(0xFFFE, 1, 2, 48_000, 16, &[], true, 300),
            2,
            1.0 / 32768.0,
        ),
    ];
    for (what, bytes, channels, tol) in cases {
        let a = parse_wav(Path::new("s.wav"), &bytes).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(a.channels, channels, "{what}");
        let frames = a.frames();
        assert!(frames >= 300, "{what}: {frames} frames");
        for f in 0..frames {
            for c in 0..channels {
                let got = f64::from(a.samples[f * usize::from(channels) + usize::from(c)]);
                let want = signal(f, c);
                assert!(
                    (got - want).abs() <= tol,
                    "{what}: frame {f} channel {c}: {got} for {want}"
                );
            }
        }
    }
    // 44.1 kHz: 500 frames last 500/44100 s.
    let a = parse_wav(
        Path::new("s.wav"),
        &wav(1, 0, 1, 44_100, 16, &[], false, 500),
    )
    .unwrap();
    assert_eq!(a.rate, 44_100);
    assert!((a.duration() - 500.0 / 44_100.0).abs() < 1e-12);
    // Written back as 16-bit PCM: the same samples within its step.
    let back = parse_wav(Path::new("b.wav"), &write_wav(&a)).unwrap();
    assert_eq!((back.rate, back.channels, back.frames()), (44_100, 1, 500));
    for (x, y) in back.samples.iter().zip(&a.samples) {
        assert!((x - y).abs() <= 1.0 / 32767.0);
    }
}

#[test]
fn malformed_wav_files_name_the_byte_that_is_wrong() {
    let good = wav(1, 0, 1, 16_000, 16, &[], false, 100);
    let err = |bytes: &[u8]| {
        parse_wav(Path::new("v.wav"), bytes)
            .unwrap_err()
            .to_string()
    };
    assert_eq!(
        err(b"ID3\x03 an mp3"),
        "v.wav: at byte 0: no `RIFF`…`WAVE` header: expected a WAV file"
    );
    // MP3 in a WAV wrapper (format tag 0x55) at the format's first byte, 20.
    let mut mp3 = good.clone();
    mp3[20] = 0x55;
    assert!(
        err(&mp3).starts_with(
            "v.wav: at byte 20: format tag 0x0055: expected PCM (1) or IEEE float (3)"
        ),
        "{}",
        err(&mp3)
    );
    // 12-bit samples: the bits field at byte 34.
    let mut bits = good.clone();
    bits[34] = 12;
    assert!(
        err(&bits).starts_with("v.wav: at byte 34: 12-bit samples"),
        "{}",
        err(&bits)
    );
    // No channels: byte 22.
    let mut mute = good.clone();
    mute[22] = 0;
    assert!(
        err(&mute).starts_with("v.wav: at byte 22: 0 channels: expected 1 to 8"),
        "{}",
        err(&mute)
    );
    // A rate of 100 Hz: byte 24.
    let mut slow = good.clone();
    slow[24..28].copy_from_slice(&100u32.to_le_bytes());
    assert!(
        err(&slow).starts_with("v.wav: at byte 24: 100 frames a second"),
        "{}",
        err(&slow)
    );
    // Cut short: the data chunk's size field at byte 40 says more than follows.
    let cut = &good[..good.len() - 10];
    assert_eq!(
        err(cut),
        "v.wav: at byte 40: the `data` chunk says 200 bytes but 190 follow: the file is cut short"
    );
    // The data before the format.
    let mut swapped = b"RIFF\x00\x00\x00\x00WAVE".to_vec();
    swapped.extend_from_slice(&good[36..]);
    assert!(err(&swapped).starts_with("v.wav: at byte 12: a `data` chunk before any `fmt ` chunk"));
    // A format and no data.
    assert!(err(&good[..36]).contains("ends without a `data` chunk"));
}

#[test]
fn a_scene_plays_its_sound_and_a_render_writes_the_sound_of_its_frames() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("drape-audio-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Two seconds of stereo at 48 kHz.
    std::fs::write(
        dir.join("speech.wav"),
        wav(1, 0, 2, 48_000, 16, &[], false, 96_000),
    )
    .unwrap();
    let text = std::fs::read_to_string(root.join("assets/scenes/face.ron")).unwrap();
    let scenes = root.join("assets/scenes");
    let text = text.replace("\"../", &format!("\"{}/../", scenes.display()));
    let track = format!(
        "track: Some(\"{}/../face/hello.track.csv\")",
        scenes.display()
    );
    assert!(text.contains(&track));
    let with = |extra: &str| {
        let t = text.replacen(&track, &format!("{track}, {extra}"), 1);
        std::fs::write(dir.join("scene.ron"), &t).unwrap();
        scene::load_scene(&FsSource, &dir.join("scene.ron"))
    };
    let mut s = with("audio: Some(\"speech.wav\")").unwrap();
    let sound = s.face.as_ref().unwrap().audio.clone().unwrap();
    assert_eq!(
        (sound.rate, sound.channels, sound.frames()),
        (48_000, 2, 96_000)
    );
    assert!(s.files.iter().any(|p| p.ends_with("speech.wav")));

    // A render of world frames 1..=60: exactly one second of sound, from 1/60 s on.
    let out = dir.join("render");
    let mut rec = drape::dump::Recorder::new(&out, 60).unwrap();
    rec.set_audio(&s, s.world.frame + 1, 60);
    s.world.step();
    rec.finish().unwrap();
    let written = parse_wav(
        &out.join("audio.wav"),
        &std::fs::read(out.join("audio.wav")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        (written.rate, written.channels, written.frames()),
        (48_000, 2, 48_000)
    );
    for f in [0usize, 1, 777, 47_999] {
        for c in 0..2u16 {
            let got = f64::from(written.samples[f * 2 + usize::from(c)]);
            let want = signal(f + 800, c);
            assert!(
                (got - want).abs() < 2.0 / 32768.0,
                "frame {f}: {got} for {want}"
            );
        }
    }

    // A missing sound: the scene's line that names it.
    let e = with("audio: Some(\"nowhere.wav\")").err().unwrap();
    let line = text
        .lines()
        .position(|l| l.contains("hello.track.csv"))
        .unwrap()
        + 1;
    assert_eq!(e.line, Some(line), "{e}");
    assert!(e.message.contains("no such file"), "{e}");
    // A file that is not a WAV: its own name and byte.
    std::fs::write(dir.join("notes.wav"), "some notes").unwrap();
    let e = with("audio: Some(\"notes.wav\")").err().unwrap();
    assert!(
        e.to_string()
            .ends_with("notes.wav: at byte 0: no `RIFF`…`WAVE` header: expected a WAV file"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

//! WAV (RIFF `WAVE`) files: the speech a face plays with. Read: integer PCM of 8, 16, 24
//! or 32 bits, IEEE float of 32 or 64 bits, plain or `WAVE_FORMAT_EXTENSIBLE`, 1 to 8
//! channels at 1 kHz to 384 kHz; chunks other than `fmt ` and `data` (`LIST`, `fact`,
//! `bext`, …) are skipped. A `data` chunk whose size is `0xFFFFFFFF` or 0 (as a writer
//! streaming to a pipe leaves it) runs to the end of the file. Written: 16-bit PCM.
//! Errors name the byte offset where the file went wrong.

use std::path::Path;

use super::LoadError;
use crate::face::audio::Audio;

/// The longest sound read, seconds: an hour, as the longest face track.
pub const MAX_SECONDS: f64 = 3600.0;
/// The most samples held (all channels), 512 MB of them: 23 minutes of 48 kHz stereo.
pub const MAX_SAMPLES: usize = 1 << 27;
/// Channels accepted.
pub const MAX_CHANNELS: u16 = 8;
/// Sample rates accepted, frames a second.
pub const RATES: std::ops::RangeInclusive<u32> = 1000..=384_000;

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn at(path: &Path, byte: usize, what: impl std::fmt::Display) -> LoadError {
    LoadError::file(path, format!("at byte {byte}: {what}"))
}

/// The sample encoding of a `fmt ` chunk.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Int,
    Float,
}

/// Decodes a WAV file's bytes.
pub fn parse_wav(path: &Path, bytes: &[u8]) -> Result<Audio, LoadError> {
    if bytes.len() < 12 || &bytes[0..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        let what = if bytes.len() >= 4 && &bytes[0..4] == b"RF64" {
            "an RF64 file (a WAV over 4 GB)"
        } else {
            "no `RIFF`…`WAVE` header"
        };
        return Err(at(path, 0, format!("{what}: expected a WAV file")));
    }
    let mut fmt: Option<(Encoding, u16, u32, u16)> = None;
    let mut pos = 12;
    while pos + 8 <= bytes.len() {
        let id = &bytes[pos..pos + 4];
        let size = u32_at(bytes, pos + 4) as usize;
        let body = pos + 8;
        let left = bytes.len() - body;
        if id == b"data" {
            let Some((enc, channels, rate, bits)) = fmt else {
                return Err(at(
                    path,
                    pos,
                    "a `data` chunk before any `fmt ` chunk: expected the format first",
                ));
            };
            let len = if size == 0xFFFF_FFFF || size == 0 {
                left
            } else if size > left {
                return Err(at(
                    path,
                    pos + 4,
                    format!(
                        "the `data` chunk says {size} bytes but {left} follow: the file is cut short"
                    ),
                ));
            } else {
                size
            };
            return decode(path, &bytes[body..body + len], enc, channels, rate, bits);
        }
        if id == b"fmt " {
            if size < 16 || size > left {
                return Err(at(
                    path,
                    pos + 4,
                    format!("a `fmt ` chunk of {size} bytes: expected 16 to 40, within the file"),
                ));
            }
            let f = &bytes[body..body + size];
            let mut tag = u16_at(f, 0);
            let channels = u16_at(f, 2);
            let rate = u32_at(f, 4);
            let align = u16_at(f, 12);
            let bits = u16_at(f, 14);
            if tag == 0xFFFE {
                // WAVE_FORMAT_EXTENSIBLE: the real format is the sub-format GUID's first two
                // bytes.
                if size < 40 {
                    return Err(at(
                        path,
                        body,
                        format!("an extensible `fmt ` chunk of {size} bytes: expected 40"),
                    ));
                }
                tag = u16_at(f, 24);
            }
            let enc = match (tag, bits) {
                (1, 8 | 16 | 24 | 32) => Encoding::Int,
                (3, 32 | 64) => Encoding::Float,
                (1 | 3, _) => {
                    return Err(at(
                        path,
                        body + 14,
                        format!(
                            "{bits}-bit samples: expected 8, 16, 24 or 32-bit PCM or 32 or 64-bit float"
                        ),
                    ))
                }
                _ => {
                    return Err(at(
                        path,
                        body,
                        format!(
                            "format tag {tag:#06x}: expected PCM (1) or IEEE float (3); a compressed WAV must be converted first"
                        ),
                    ))
                }
            };
            if channels == 0 || channels > MAX_CHANNELS {
                return Err(at(
                    path,
                    body + 2,
                    format!("{channels} channels: expected 1 to {MAX_CHANNELS}"),
                ));
            }
            if !RATES.contains(&rate) {
                return Err(at(
                    path,
                    body + 4,
                    format!(
                        "{rate} frames a second: expected {} to {}",
                        RATES.start(),
                        RATES.end()
                    ),
                ));
            }
            if u32::from(align) != u32::from(channels) * u32::from(bits) / 8 {
                return Err(at(
                    path,
                    body + 12,
                    format!(
                        "a block of {align} bytes: expected {} ({channels} channels of {bits} bits)",
                        u32::from(channels) * u32::from(bits) / 8
                    ),
                ));
            }
            fmt = Some((enc, channels, rate, bits));
        }
        // Chunks are padded to an even size.
        pos = body.saturating_add(size).saturating_add(size & 1);
    }
    Err(at(
        path,
        bytes.len(),
        if fmt.is_some() {
            "the file ends without a `data` chunk: expected the samples"
        } else {
            "the file ends without a `fmt ` chunk: expected the format and the samples"
        },
    ))
}

fn decode(
    path: &Path,
    data: &[u8],
    enc: Encoding,
    channels: u16,
    rate: u32,
    bits: u16,
) -> Result<Audio, LoadError> {
    let width = usize::from(bits / 8);
    let block = width * usize::from(channels);
    let frames = data.len() / block;
    let seconds = frames as f64 / f64::from(rate);
    if seconds > MAX_SECONDS {
        return Err(LoadError::file(
            path,
            format!("{seconds:.0} s of sound: expected at most {MAX_SECONDS} s"),
        ));
    }
    if frames * usize::from(channels) > MAX_SAMPLES {
        return Err(LoadError::file(
            path,
            format!(
                "{} samples: expected at most {MAX_SAMPLES} (resample or split the sound)",
                frames * usize::from(channels)
            ),
        ));
    }
    let mut samples = Vec::with_capacity(frames * usize::from(channels));
    for s in data[..frames * block].chunks_exact(width) {
        let v = match (enc, width) {
            (Encoding::Int, 1) => (f32::from(s[0]) - 128.0) / 128.0,
            (Encoding::Int, 2) => f32::from(i16::from_le_bytes([s[0], s[1]])) / 32768.0,
            (Encoding::Int, 3) => {
                (i32::from_le_bytes([0, s[0], s[1], s[2]]) >> 8) as f32 / 8_388_608.0
            }
            (Encoding::Int, _) => {
                i32::from_le_bytes([s[0], s[1], s[2], s[3]]) as f32 / 2_147_483_648.0
            }
            (Encoding::Float, 4) => f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
            (Encoding::Float, _) => {
                f64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]) as f32
            }
        };
        // A float file may hold anything; what the device is given stays in range.
        samples.push(if v.is_finite() {
            v.clamp(-1.0, 1.0)
        } else {
            0.0
        });
    }
    Ok(Audio {
        rate,
        channels,
        samples,
    })
}

/// `audio` as a 16-bit PCM WAV file.
pub fn write_wav(audio: &Audio) -> Vec<u8> {
    let ch = audio.channels.max(1);
    let data = audio.samples.len() * 2;
    let mut out = Vec::with_capacity(44 + data);
    out.extend_from_slice(b"RIFF");
    out.extend_from_slice(&(36 + data as u32).to_le_bytes());
    out.extend_from_slice(b"WAVEfmt ");
    out.extend_from_slice(&16u32.to_le_bytes());
    out.extend_from_slice(&1u16.to_le_bytes());
    out.extend_from_slice(&ch.to_le_bytes());
    out.extend_from_slice(&audio.rate.to_le_bytes());
    out.extend_from_slice(&(audio.rate * u32::from(ch) * 2).to_le_bytes());
    out.extend_from_slice(&(ch * 2).to_le_bytes());
    out.extend_from_slice(&16u16.to_le_bytes());
    out.extend_from_slice(b"data");
    out.extend_from_slice(&(data as u32).to_le_bytes());
    for s in &audio.samples {
        let v = (s.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

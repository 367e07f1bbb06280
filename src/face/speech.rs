//! Speech without captured data: a sentence becomes a plausible 60 Hz feature-point track.
//! Words become phones by Drape's pronunciation dictionary (`pronunciations.txt`: common
//! English words in ARPAbet, CMUdict's format), words it does not list by spelling rules;
//! phones become MPEG-4 visemes (a diphthong two), each viseme has articulation
//! targets (jaw opening, lip width, rounding, closure), and Cohen and Massaro's dominance
//! functions blend neighbouring targets so each sound is coarticulated with the next.
//! Blinks come every few seconds; the brows lift a little on some vowels.

use glam::{Quat, Vec3};

use super::fdp::{self, FpId};
use super::sim::Track;

/// MPEG-4 visemes (FAP 1's table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Viseme {
    /// Silence / neutral.
    Rest = 0,
    /// p, b, m.
    Pbm = 1,
    /// f, v.
    Fv = 2,
    /// th.
    Th = 3,
    /// t, d.
    Td = 4,
    /// k, g.
    Kg = 5,
    /// ch, j, sh.
    Ch = 6,
    /// s, z.
    Sz = 7,
    /// n, l.
    Nl = 8,
    /// r.
    R = 9,
    /// a.
    A = 10,
    /// e.
    E = 11,
    /// i.
    I = 12,
    /// o.
    O = 13,
    /// u.
    U = 14,
}

impl Viseme {
    fn vowel(self) -> bool {
        matches!(
            self,
            Viseme::A | Viseme::E | Viseme::I | Viseme::O | Viseme::U
        )
    }

    /// (jaw opening at the chin m, lip widening m, rounding 0..1, closure 0..1, lip tuck 0..1)
    fn targets(self) -> [f32; 5] {
        match self {
            Viseme::Rest => [0.0, 0.0, 0.0, 0.0, 0.0],
            Viseme::Pbm => [0.003, 0.0, 0.0, 1.0, 0.0],
            Viseme::Fv => [0.005, 0.001, 0.0, 0.0, 1.0],
            Viseme::Th => [0.008, 0.001, 0.0, 0.0, 0.0],
            Viseme::Td => [0.007, 0.001, 0.0, 0.0, 0.0],
            Viseme::Kg => [0.009, 0.0, 0.0, 0.0, 0.0],
            Viseme::Ch => [0.006, -0.002, 0.6, 0.0, 0.0],
            Viseme::Sz => [0.004, 0.003, 0.0, 0.0, 0.0],
            Viseme::Nl => [0.008, 0.001, 0.0, 0.0, 0.0],
            Viseme::R => [0.007, -0.002, 0.5, 0.0, 0.0],
            Viseme::A => [0.021, 0.002, 0.0, 0.0, 0.0],
            Viseme::E => [0.014, 0.004, 0.0, 0.0, 0.0],
            Viseme::I => [0.009, 0.006, 0.0, 0.0, 0.0],
            Viseme::O => [0.016, -0.004, 0.8, 0.0, 0.0],
            Viseme::U => [0.009, -0.006, 1.0, 0.0, 0.0],
        }
    }

    /// How strongly the sound holds each target against its neighbours (dominance height).
    fn dominance(self) -> [f32; 5] {
        match self {
            // Lip closure and the f/v tuck must happen; the jaw may coarticulate.
            Viseme::Pbm => [0.6, 0.5, 0.5, 4.0, 0.5],
            Viseme::Fv => [0.6, 0.5, 0.5, 0.5, 4.0],
            Viseme::Ch | Viseme::R | Viseme::O | Viseme::U => [1.0, 1.0, 2.0, 1.0, 1.0],
            v if v.vowel() => [1.5, 1.0, 1.0, 1.0, 1.0],
            Viseme::Rest => [0.8, 0.8, 0.8, 0.8, 0.8],
            _ => [0.7, 0.6, 0.6, 0.6, 0.6],
        }
    }
}

/// A viseme with its start time and duration, seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// The mouth shape.
    pub viseme: Viseme,
    /// Start, seconds.
    pub start: f32,
    /// Duration, seconds.
    pub duration: f32,
}

/// Drape's pronunciation dictionary, embedded: `WORD  PHONE PHONE …` lines, sorted.
const DICTIONARY: &str = include_str!("pronunciations.txt");

/// A word's ARPAbet phones (vowels with their stress digit) from the dictionary, in any
/// letter case; `None` when it is not listed.
pub fn pronounce(word: &str) -> Option<Vec<&'static str>> {
    let key = word.to_uppercase();
    DICTIONARY
        .lines()
        .filter(|l| !l.starts_with(";;;"))
        .find_map(|l| {
            let (w, phones) = l.split_once("  ")?;
            (w == key).then(|| phones.split_whitespace().collect())
        })
}

/// The visemes of one ARPAbet phone with their durations, seconds: a vowel lasts longer
/// stressed, a diphthong is two mouth shapes, `HH` none.
fn phone_visemes(phone: &str) -> Vec<(Viseme, f32)> {
    let base = phone.trim_end_matches(|c: char| c.is_ascii_digit());
    let stress = phone.chars().last().and_then(|c| c.to_digit(10));
    let vowel = match stress {
        Some(1) => 0.14,
        Some(2) => 0.12,
        _ => 0.08,
    };
    let one = |v: Viseme, d: f32| vec![(v, d)];
    let two = |a: Viseme, b: Viseme| vec![(a, vowel * 0.6), (b, vowel * 0.4)];
    match base {
        "P" | "B" | "M" => one(Viseme::Pbm, 0.075),
        "F" | "V" => one(Viseme::Fv, 0.075),
        "TH" | "DH" => one(Viseme::Th, 0.07),
        "T" | "D" => one(Viseme::Td, 0.065),
        "K" | "G" | "NG" => one(Viseme::Kg, 0.07),
        "CH" | "JH" | "SH" | "ZH" => one(Viseme::Ch, 0.08),
        "S" | "Z" => one(Viseme::Sz, 0.075),
        "N" | "L" => one(Viseme::Nl, 0.065),
        "R" => one(Viseme::R, 0.065),
        "ER" => one(Viseme::R, vowel),
        "W" => one(Viseme::U, 0.06),
        "Y" => one(Viseme::I, 0.05),
        // The unstressed schwa is a lax, half-open mouth.
        "AH" if stress == Some(0) => one(Viseme::E, vowel),
        "AA" | "AE" | "AH" => one(Viseme::A, vowel),
        "EH" => one(Viseme::E, vowel),
        "IH" | "IY" => one(Viseme::I, vowel),
        "AO" => one(Viseme::O, vowel),
        "UH" | "UW" => one(Viseme::U, vowel),
        "AY" => two(Viseme::A, Viseme::I),
        "AW" => two(Viseme::A, Viseme::U),
        "EY" => two(Viseme::E, Viseme::I),
        "OW" => two(Viseme::O, Viseme::U),
        "OY" => two(Viseme::O, Viseme::I),
        _ => Vec::new(),
    }
}

/// The visemes of a sentence with durations: each word by the dictionary, or by spelling
/// rules when it is not listed; pauses at punctuation.
pub fn visemes(text: &str) -> Vec<Segment> {
    let chars: Vec<char> = text.to_lowercase().chars().collect();
    let mut out: Vec<Segment> = Vec::new();
    let mut t = 0.0;
    let mut push = |v: Viseme, d: f32, t: &mut f32| {
        out.push(Segment {
            viseme: v,
            start: *t,
            duration: d,
        });
        *t += d;
    };
    // A breath of silence first: the track's first frame is the speaker's neutral face,
    // which fitting reads.
    push(Viseme::Rest, 0.3, &mut t);
    let in_word = |c: char| c.is_alphabetic() || c == '\'';
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_alphabetic() {
            let start = i;
            while i < chars.len() && in_word(chars[i]) {
                i += 1;
            }
            let word = &chars[start..i];
            let key: String = word.iter().filter(|c| c.is_alphabetic()).collect();
            match pronounce(&key) {
                Some(phones) => {
                    for (v, d) in phones.iter().flat_map(|p| phone_visemes(p)) {
                        push(v, d, &mut t);
                    }
                }
                None => spell(word, &mut |v, d| push(v, d, &mut t)),
            }
            continue;
        }
        match c {
            ',' | ';' | ':' => push(Viseme::Rest, 0.22, &mut t),
            '.' | '!' | '?' => push(Viseme::Rest, 0.4, &mut t),
            ' ' => t += 0.04,
            _ => {}
        }
        i += 1;
    }
    push(Viseme::Rest, 0.4, &mut t);
    out
}

/// A word the dictionary does not list, by spelling rules: letter pairs first (`th`, `ch`,
/// `ee`, …), then single letters; a silent final e only lengthens the word.
fn spell(word: &[char], push: &mut dyn FnMut(Viseme, f32)) {
    let mut i = 0;
    while i < word.len() {
        let c = word[i];
        let next = word.get(i + 1).copied().unwrap_or(' ');
        let word_end = !next.is_alphabetic();
        let pair: String = [c, next].iter().collect();
        let two = match pair.as_str() {
            "th" => Some(Viseme::Th),
            "ch" | "sh" => Some(Viseme::Ch),
            "ph" => Some(Viseme::Fv),
            "ng" | "ck" => Some(Viseme::Kg),
            "ee" | "ea" => Some(Viseme::I),
            "oo" => Some(Viseme::U),
            "ou" | "ow" => Some(Viseme::O),
            _ => None,
        };
        if let Some(v) = two {
            push(v, if v.vowel() { 0.16 } else { 0.08 });
            i += 2;
            continue;
        }
        let v = match c {
            'a' => Some(Viseme::A),
            'e' if word_end && i > 0 && word[i - 1].is_alphabetic() => None,
            'e' => Some(Viseme::E),
            'i' | 'y' => Some(Viseme::I),
            'o' => Some(Viseme::O),
            'u' | 'w' => Some(Viseme::U),
            'b' | 'p' | 'm' => Some(Viseme::Pbm),
            'f' | 'v' => Some(Viseme::Fv),
            't' | 'd' => Some(Viseme::Td),
            'k' | 'c' | 'g' | 'q' | 'x' => Some(Viseme::Kg),
            'j' => Some(Viseme::Ch),
            's' | 'z' => Some(Viseme::Sz),
            'n' | 'l' => Some(Viseme::Nl),
            'r' => Some(Viseme::R),
            _ => None,
        };
        if let Some(v) = v {
            push(v, if v.vowel() { 0.12 } else { 0.075 });
        }
        i += 1;
    }
}

/// Blended articulation parameters at time `t` (Cohen–Massaro): each segment's target
/// weighted by a dominance that peaks at its centre and decays exponentially with distance.
fn articulation(segments: &[Segment], t: f32) -> [f32; 5] {
    let mut num = [0.0f32; 5];
    let mut den = [1e-6f32; 5];
    for s in segments {
        let centre = s.start + 0.5 * s.duration;
        let dt = (t - centre).abs();
        // Faster decay for short consonants, so they do not smear over whole words.
        let rate = 1.0 / (0.6 * s.duration + 0.03);
        let target = s.viseme.targets();
        let height = s.viseme.dominance();
        for k in 0..5 {
            let d = height[k] * (-(dt * rate)).exp();
            num[k] += d * target[k];
            den[k] += d;
        }
    }
    let mut out = [0.0; 5];
    for k in 0..5 {
        out[k] = num[k] / den[k];
    }
    out
}

/// Lid closure 0..1 at time `t`: blinks of 150 ms every 2.5–4.5 s (a fixed pseudo-random
/// sequence, so tracks are reproducible).
fn blink(t: f32, duration: f32) -> f32 {
    let mut seed = 0x9e37_79b9u32;
    let mut at = 0.8;
    while at < duration + 1.0 {
        let dt = t - at;
        if (0.0..0.15).contains(&dt) {
            return (dt / 0.15 * std::f32::consts::PI).sin();
        }
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        at += 2.5 + 2.0 * (seed >> 8) as f32 / (1u32 << 24) as f32;
    }
    0.0
}

/// A speech track for `text`: the tracked feature points of the speaker's neutral face
/// (`neutral`, face space) moved by the blended articulation each 1/`fps` s. The jaw
/// rotates about `jaw_pivot` around `jaw_axis`, so the chin and lower lip move as a real
/// jaw carries them.
pub fn speech_track(
    text: &str,
    neutral: &[(FpId, Vec3)],
    jaw_pivot: Vec3,
    jaw_axis: Vec3,
    fps: f32,
) -> Track {
    let segments = visemes(text);
    let duration = segments.last().map_or(1.0, |s| s.start + s.duration);
    let n = (duration * fps).ceil() as usize + 1;
    let points: Vec<FpId> = fdp::TRACKED
        .iter()
        .copied()
        .filter(|id| neutral.iter().any(|(p, _)| p == id))
        .collect();
    let at = |id: FpId| {
        neutral
            .iter()
            .find(|(p, _)| *p == id)
            .map_or(Vec3::ZERO, |(_, q)| *q)
    };
    let chin = at(fdp::JAW_CHIN);
    let chin_radius = (chin - jaw_pivot).length().max(0.02);
    // Eyelid travel to close: from the upper lid down to the lower one.
    let lid = |up: FpId, down: FpId| (at(up).y - at(down).y).max(0.0);
    let lid_l = lid(FpId::new(3, 1), FpId::new(3, 3));
    let lid_r = lid(FpId::new(3, 2), FpId::new(3, 4));
    let mut frames = Vec::with_capacity(n);
    let mut vowel_count = 0;
    let mut brow_lift = vec![0.0f32; n];
    for s in &segments {
        if s.viseme.vowel() {
            vowel_count += 1;
            if vowel_count % 3 == 1 {
                let c = ((s.start + s.duration * 0.5) * fps) as usize;
                for (k, b) in brow_lift.iter_mut().enumerate() {
                    let d = (k as f32 - c as f32) / (0.12 * fps);
                    *b = b.max((-d * d).exp());
                }
            }
        }
    }
    for (f, lift) in brow_lift.iter().enumerate() {
        let t = f as f32 / fps;
        // Fade in from exactly neutral at frame 0.
        let fade = {
            let x = (t / 0.25).clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        };
        let [jaw, width, round, closure, tuck] = articulation(&segments, t).map(|a| a * fade);
        let angle = jaw / chin_radius;
        let q = Quat::from_axis_angle(jaw_axis.normalize_or(Vec3::X), angle);
        let on_jaw = |p: Vec3| q * (p - jaw_pivot) + jaw_pivot;
        let blink = blink(t, duration);
        let frame: Vec<Vec3> = points
            .iter()
            .map(|&id| {
                let p0 = at(id);
                let side = if p0.x >= 0.0 { 1.0 } else { -1.0 };
                let (g, i) = (id.group, id.index);
                let lower_lip = matches!((g, i), (2, 3) | (2, 8) | (2, 9) | (8, 2));
                let upper_lip = matches!((g, i), (2, 2) | (2, 6) | (2, 7) | (8, 1));
                let corner = matches!((g, i), (2, 4) | (2, 5) | (8, 3) | (8, 4));
                let mut p = p0;
                if matches!((g, i), (2, 1) | (2, 10)) || lower_lip {
                    p = on_jaw(p0);
                }
                if corner {
                    // Corners ride halfway with the jaw, widen or pull in, and round forward.
                    p = p0.lerp(on_jaw(p0), 0.5);
                    p.x += side * (0.5 * width - 0.004 * round);
                    p.z += 0.002 * round;
                }
                if lower_lip {
                    // Closure brings the lower lip back up to the upper one; the f/v tuck
                    // lifts it to the upper teeth and draws it in.
                    let drop = p0.y - p.y;
                    p.y += drop * closure.clamp(0.0, 1.0) + tuck * (drop + 0.001);
                    p.z -= 0.003 * tuck;
                    p.z += 0.005 * round;
                    p.x *= 1.0 - 0.25 * round;
                }
                if upper_lip {
                    p.y += 0.08 * jaw - 0.0008 * closure;
                    p.z += 0.005 * round;
                    p.x *= 1.0 - 0.25 * round;
                }
                match (g, i) {
                    (3, 1) => p.y -= 0.95 * lid_l * blink,
                    (3, 2) => p.y -= 0.95 * lid_r * blink,
                    (3, 3) | (3, 4) => p.y += 0.1 * lid_l.max(lid_r) * blink,
                    (4, _) => p.y += 0.0025 * lift * fade,
                    (5, 1) | (5, 2) => p.x += side * 0.3 * width.max(0.0),
                    _ => {}
                }
                p
            })
            .collect();
        frames.push(frame);
    }
    Track {
        head: Vec::new(),
        fps,
        points,
        frames,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn of(text: &str) -> Vec<Viseme> {
        visemes(text).iter().map(|s| s.viseme).collect()
    }

    #[test]
    fn words_are_pronounced_by_the_dictionary_and_blinks_happen() {
        use Viseme::*;
        // MAMA: M AA1 M AH0 (the last a a schwa); THIS: DH IH1 S.
        assert_eq!(
            of("mama, this"),
            [Rest, Pbm, A, Pbm, E, Rest, Th, I, Sz, Rest]
        );
        // Spelling would say o for "one" and end "through" in o-u-g-h; the dictionary
        // says W AH1 N and TH R UW1.
        assert_eq!(of("One"), [Rest, U, A, Nl, Rest]);
        assert_eq!(of("through"), [Rest, Th, R, U, Rest]);
        // A diphthong is two mouth shapes: MY is M AY1.
        assert_eq!(of("my"), [Rest, Pbm, A, I, Rest]);
        let s = visemes("I");
        assert!((s[1].duration - 0.14 * 0.6).abs() < 1e-6 && s[1].start == 0.3);
        assert_eq!(pronounce("hello"), Some(vec!["HH", "AH0", "L", "OW1"]));
        assert_eq!(pronounce("Zorblax"), None);
        // Words the dictionary lacks are spelled: "zorb" is z-o-r-b.
        assert_eq!(of("zorb"), [Rest, Sz, O, R, Pbm, Rest]);
        // Every line parses into known phones.
        for l in DICTIONARY.lines().filter(|l| !l.starts_with(";;;")) {
            let (w, phones) = l.split_once("  ").unwrap();
            assert!(w.chars().all(|c| c.is_ascii_uppercase()), "{l}");
            for p in phones.split_whitespace() {
                let base = p.trim_end_matches(|c: char| c.is_ascii_digit());
                assert!(
                    base == "HH" || !phone_visemes(p).is_empty(),
                    "{w}: unknown phone {p}"
                );
            }
        }
        let closed = (0..600)
            .filter(|&k| blink(k as f32 / 60.0, 10.0) > 0.9)
            .count();
        assert!(closed >= 2, "{closed}");
    }

    #[test]
    fn bilabials_close_the_mouth_and_vowels_open_it() {
        let s = visemes("papa");
        let open = articulation(&s, s[2].start + 0.5 * s[2].duration);
        let shut = articulation(&s, s[3].start + 0.5 * s[3].duration);
        assert!(open[0] > 0.012, "{open:?}");
        assert!(shut[3] > 0.7, "{shut:?}");
    }
}

//! BVH (Biovision Hierarchy) motion capture files, parsed in one pass into a
//! [`SourceMotion`], with the line and column of every problem.
//!
//! A BVH file is a joint hierarchy followed by one line of numbers per frame:
//!
//! ```text
//! HIERARCHY
//! ROOT Hips
//! {
//!     OFFSET 0 0 0
//!     CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
//!     JOINT Chest
//!     {
//!         OFFSET 0 10 0
//!         CHANNELS 3 Zrotation Xrotation Yrotation
//!         End Site
//!         {
//!             OFFSET 0 8 0
//!         }
//!     }
//! }
//! MOTION
//! Frames: 2
//! Frame Time: 0.033333
//! 0 90 0 0 0 0 0 0 0
//! 0 91 0 0 5 0 0 0 0
//! ```
//!
//! What is read, as tools write it:
//! - Keywords in any case (`End Site`, `End site`, `END SITE`); braces on their own lines or
//!   after a keyword; tabs, spaces, blank lines, a UTF-8 byte order mark; lines ended by LF,
//!   CRLF or a lone CR (classic Mac OS).
//! - A joint's name is the rest of its `ROOT`/`JOINT` line (up to a `{`), trimmed, so names
//!   may hold spaces and colons (`Bip01 L Thigh`, `mixamorig:LeftUpLeg`). Names are unique.
//!   Several `ROOT`s are several roots.
//! - `CHANNELS n` and n channel names on its line, in any order and any subset, each at most
//!   once. A joint without `CHANNELS` has none. The frame data holds each joint's channels
//!   in joint order (the order of the `ROOT`/`JOINT` lines).
//! - Rotations are in degrees, applied in the listed order as intrinsic rotations:
//!   `Zrotation Xrotation Yrotation` is local = Rz·Rx·Ry (column vectors, parent ← child),
//!   composed in f64.
//! - A joint with position channels takes them as its local translation each frame (an axis
//!   it does not list keeps its `OFFSET` component); any other joint keeps its `OFFSET`.
//! - `End Site { OFFSET x y z }` gives its joint an end point (the first one, if several);
//!   End Sites are not joints.
//! - `Frames:` is advisory: a count that disagrees with the frame lines is a warning (real
//!   files are off by one) and the frames present are played. Nothing is allocated from it.
//!
//! Every count is bounded before it grows: [`MAX_JOINTS`] joints, [`MAX_DEPTH`] nesting
//! levels, [`MAX_CLIP_ROTATIONS`] rotations in all (counted from the frame lines present,
//! before the arrays are reserved). The parser is linear in the file's size.

use std::collections::HashMap;
use std::path::Path;

use glam::{DQuat, Quat, Vec3};

use super::error::LoadError;
use super::{MAX_CLIP_ROTATIONS, MAX_JOINTS};
use crate::range::Limit;
use crate::rig::{SourceMotion, NO_PARENT};

/// The deepest a hierarchy may nest (joints and End Sites).
pub const MAX_DEPTH: usize = 1024;

/// An `OFFSET` component or a position channel, in the file's units (a kilometre in
/// millimetres fits; anything larger is a broken file).
pub const BVH_POSITION: Limit = Limit {
    min: -1e7,
    max: 1e7,
    what: "a position in the file's units",
};

/// A rotation channel (unwrapped angles of a long spin fit).
pub const BVH_ANGLE: Limit = Limit {
    min: -1e7,
    max: 1e7,
    what: "an angle in degrees",
};

/// `Frame Time:`, seconds per frame: from 10 kHz capture to one frame per 10 s.
pub const BVH_FRAME_TIME: Limit = Limit {
    min: 1e-4,
    max: 10.0,
    what: "seconds per frame",
};

/// Parses a BVH file. Returns the motion and warnings (non-fatal problems, each a LoadError
/// naming the file and line, e.g. a `Frames:` count that disagrees with the data).
pub fn parse_bvh(path: &Path, text: &str) -> Result<(SourceMotion, Vec<LoadError>), LoadError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut p = Parser {
        path,
        text,
        cur: Cursor {
            text,
            pos: 0,
            line: 1,
            line_start: 0,
        },
        joints: Vec::new(),
        index: HashMap::new(),
    };
    p.hierarchy()?;
    p.motion()
}

// ---------------------------------------------------------------------------------------
// Tokens

/// Whitespace inside a line.
fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | 0x0b | 0x0c)
}

/// Length of the line break at byte `i`: `\n`, `\r\n` or a lone `\r` (classic Mac OS), or 0.
fn line_break(bytes: &[u8], i: usize) -> usize {
    match (bytes.get(i), bytes.get(i + 1)) {
        (Some(b'\n'), _) => 1,
        (Some(b'\r'), Some(b'\n')) => 2,
        (Some(b'\r'), _) => 1,
        _ => 0,
    }
}

/// 1-based column (in characters) of byte `at` on the line starting at byte `line_start`.
fn column(text: &str, line_start: usize, at: usize) -> usize {
    text.get(line_start..at)
        .map_or(1, |s| s.chars().count() + 1)
}

/// A token as the file wrote it, shortened for a message.
fn shown(s: &str) -> String {
    const MAX: usize = 32;
    match s.char_indices().nth(MAX) {
        Some((k, _)) => format!("{}…", s.get(..k).unwrap_or("")),
        None => s.to_string(),
    }
}

/// A word of the hierarchy and where it starts.
#[derive(Clone, Copy)]
struct Tok<'a> {
    s: &'a str,
    line: usize,
    line_start: usize,
    start: usize,
}

impl Tok<'_> {
    fn is(&self, keyword: &str) -> bool {
        self.s.eq_ignore_ascii_case(keyword)
    }
}

/// Reads the hierarchy word by word; `{` and `}` are words of their own.
#[derive(Clone, Copy)]
struct Cursor<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
    line_start: usize,
}

impl<'a> Cursor<'a> {
    fn skip_space(&mut self, newlines: bool) {
        let bytes = self.text.as_bytes();
        while let Some(&b) = bytes.get(self.pos) {
            let nl = line_break(bytes, self.pos);
            if nl > 0 {
                if !newlines {
                    break;
                }
                self.pos += nl;
                self.line += 1;
                self.line_start = self.pos;
            } else if is_space(b) {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    /// The word at the cursor (not a line break).
    fn take(&mut self) -> Option<Tok<'a>> {
        let bytes = self.text.as_bytes();
        let start = self.pos;
        let first = *bytes.get(start)?;
        let end = if first == b'{' || first == b'}' {
            start + 1
        } else {
            let mut e = start;
            while let Some(&b) = bytes.get(e) {
                if b == b'\n' || is_space(b) || b == b'{' || b == b'}' {
                    break;
                }
                e += 1;
            }
            e
        };
        // Both ends are at ASCII bytes or the end, so on character boundaries.
        let s = self.text.get(start..end)?;
        self.pos = end;
        Some(Tok {
            s,
            line: self.line,
            line_start: self.line_start,
            start,
        })
    }

    /// The next word, across lines.
    fn token(&mut self) -> Option<Tok<'a>> {
        self.skip_space(true);
        self.take()
    }

    /// The next word on this line, stopping at its end or at a brace.
    fn token_on_line(&mut self) -> Option<Tok<'a>> {
        self.skip_space(false);
        match self.text.as_bytes().get(self.pos) {
            None | Some(b'\n' | b'\r' | b'{' | b'}') => None,
            Some(_) => self.take(),
        }
    }

    /// The rest of this line up to a `{` (which is left for the next word), trimmed.
    fn rest_of_line(&mut self) -> Tok<'a> {
        let rest = self.text.get(self.pos..).unwrap_or("");
        let len = rest.find(['\n', '\r', '{']).unwrap_or(rest.len());
        let piece = rest.get(..len).unwrap_or("");
        let lead = piece.len() - piece.trim_start().len();
        let tok = Tok {
            s: piece.trim(),
            line: self.line,
            line_start: self.line_start,
            start: self.pos + lead,
        };
        self.pos += len;
        tok
    }
}

/// Words of one line with their byte offsets.
struct Words<'a> {
    s: &'a str,
    i: usize,
}

impl<'a> Iterator for Words<'a> {
    type Item = (usize, &'a str);

    fn next(&mut self) -> Option<(usize, &'a str)> {
        let bytes = self.s.as_bytes();
        while bytes.get(self.i).is_some_and(|&b| is_space(b)) {
            self.i += 1;
        }
        let start = self.i;
        while bytes.get(self.i).is_some_and(|&b| !is_space(b)) {
            self.i += 1;
        }
        if start == self.i {
            return None;
        }
        Some((start, self.s.get(start..self.i)?))
    }
}

/// One line of the motion section, without its line break.
#[derive(Clone, Copy)]
struct Line<'a> {
    s: &'a str,
    line: usize,
    line_start: usize,
    /// Byte offset of `s` (past `line_start` on the line that holds `MOTION`).
    start: usize,
}

impl<'a> Line<'a> {
    fn is_blank(&self) -> bool {
        self.s.bytes().all(is_space)
    }

    fn words(&self) -> Words<'a> {
        Words { s: self.s, i: 0 }
    }

    /// Column of byte `at` of `s`.
    fn col(&self, text: &str, at: usize) -> usize {
        column(text, self.line_start, self.start + at)
    }
}

/// The lines from a byte offset on.
#[derive(Clone, Copy)]
struct Lines<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
    line_start: usize,
    done: bool,
}

impl<'a> Iterator for Lines<'a> {
    type Item = Line<'a>;

    fn next(&mut self) -> Option<Line<'a>> {
        if self.done {
            return None;
        }
        let rest = self.text.get(self.pos..)?;
        let bytes = rest.as_bytes();
        let (s, step) = match bytes.iter().position(|&b| b == b'\n' || b == b'\r') {
            Some(k) => (rest.get(..k)?, k + line_break(bytes, k)),
            None => {
                self.done = true;
                (rest, rest.len())
            }
        };
        let line = Line {
            s,
            line: self.line,
            line_start: self.line_start,
            start: self.pos,
        };
        self.pos += step;
        self.line += 1;
        self.line_start = self.pos;
        Some(line)
    }
}

// ---------------------------------------------------------------------------------------
// The hierarchy

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Axis {
    X,
    Y,
    Z,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Channel {
    Position(Axis),
    Rotation(Axis),
}

const CHANNEL_NAMES: [(&str, Channel); 6] = [
    ("Xposition", Channel::Position(Axis::X)),
    ("Yposition", Channel::Position(Axis::Y)),
    ("Zposition", Channel::Position(Axis::Z)),
    ("Xrotation", Channel::Rotation(Axis::X)),
    ("Yrotation", Channel::Rotation(Axis::Y)),
    ("Zrotation", Channel::Rotation(Axis::Z)),
];

fn channel_of(name: &str) -> Option<Channel> {
    CHANNEL_NAMES
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case(name))
        .map(|&(_, c)| c)
}

/// Words that start a statement: a list of values or channel names on a line stops there.
fn is_keyword(s: &str) -> bool {
    [
        "OFFSET", "CHANNELS", "JOINT", "End", "EndSite", "ROOT", "MOTION",
    ]
    .iter()
    .any(|k| k.eq_ignore_ascii_case(s))
}

struct Joint {
    name: String,
    parent: u32,
    line: usize,
    offset: Option<Vec3>,
    /// Channels in the file's order; the first `count` are used.
    channels: [Channel; 6],
    count: usize,
    has_channels: bool,
    end_site: Option<Vec3>,
}

/// An open `{ … }` block.
#[derive(Clone, Copy)]
enum Block {
    Joint(usize),
    /// An End Site of a joint: whether it has had its OFFSET.
    EndSite {
        joint: usize,
        line: usize,
        offset: bool,
    },
}

struct Parser<'a> {
    path: &'a Path,
    text: &'a str,
    cur: Cursor<'a>,
    joints: Vec<Joint>,
    /// Joint index by name.
    index: HashMap<&'a str, usize>,
}

impl<'a> Parser<'a> {
    fn at(&self, t: &Tok, msg: impl Into<String>) -> LoadError {
        LoadError::at(
            self.path,
            t.line,
            Some(column(self.text, t.line_start, t.start)),
            msg,
        )
    }

    /// An error at the end of the file.
    fn at_end(&self, msg: impl Into<String>) -> LoadError {
        let bytes = self.text.as_bytes();
        let (mut line, mut line_start, mut i) = (1, 0, 0);
        while i < bytes.len() {
            match line_break(bytes, i) {
                0 => i += 1,
                n => {
                    i += n;
                    line += 1;
                    line_start = i;
                }
            }
        }
        LoadError::at(
            self.path,
            line,
            Some(column(self.text, line_start, bytes.len())),
            msg,
        )
    }

    /// Joint `j`'s name for a message.
    fn joint_name(&self, j: usize) -> String {
        self.joints
            .get(j)
            .map_or_else(String::new, |j| shown(&j.name))
    }

    fn number(&self, t: &Tok, limit: &Limit) -> Result<f64, LoadError> {
        let v: f64 = t.s.parse().map_err(|_| {
            self.at(
                t,
                format!("`{}` is not a number: expected {}", shown(t.s), limit.what),
            )
        })?;
        if !v.is_finite() {
            return Err(self.at(
                t,
                format!(
                    "`{}` is not a finite number: expected {}",
                    shown(t.s),
                    limit.what
                ),
            ));
        }
        limit.check(v).map_err(|e| self.at(t, e))?;
        Ok(v)
    }

    fn hierarchy(&mut self) -> Result<(), LoadError> {
        match self.cur.token() {
            Some(t) if t.is("HIERARCHY") => {}
            Some(t) => {
                return Err(self.at(
                    &t,
                    format!(
                        "`{}`: expected HIERARCHY, the first word of a BVH file",
                        shown(t.s)
                    ),
                ))
            }
            None => return Err(self.at_end("empty file: expected a BVH file starting HIERARCHY")),
        }
        let mut stack: Vec<Block> = Vec::new();
        loop {
            let Some(t) = self.cur.token() else {
                return Err(match stack.last() {
                    Some(&Block::Joint(j)) => self.at_end(format!(
                        "the file ends inside joint `{}` (line {}): expected `}}` and then MOTION",
                        self.joint_name(j),
                        self.joints.get(j).map_or(0, |j| j.line)
                    )),
                    Some(&Block::EndSite { joint, line, .. }) => self.at_end(format!(
                        "the file ends inside the End Site of `{}` (line {line}): expected `}}` and then MOTION",
                        self.joint_name(joint)
                    )),
                    None if self.joints.is_empty() => {
                        self.at_end("the file ends after HIERARCHY: expected `ROOT name`")
                    }
                    None => self.at_end(
                        "the file ends after the hierarchy: expected MOTION and the frames",
                    ),
                });
            };
            match stack.last().copied() {
                None => {
                    if t.is("ROOT") {
                        let j = self.joint(&t, NO_PARENT, stack.len())?;
                        stack.push(Block::Joint(j));
                    } else if t.is("MOTION") {
                        if self.joints.is_empty() {
                            return Err(self.at(
                                &t,
                                "MOTION before any joint: expected `ROOT name` and its block first",
                            ));
                        }
                        return Ok(());
                    } else if t.s == "}" {
                        return Err(self.at(
                            &t,
                            "`}` closes nothing (unbalanced braces): expected ROOT or MOTION",
                        ));
                    } else {
                        return Err(
                            self.at(&t, format!("`{}`: expected ROOT or MOTION", shown(t.s)))
                        );
                    }
                }
                Some(Block::Joint(j)) => {
                    if t.is("OFFSET") {
                        if self.joints.get(j).is_some_and(|jt| jt.offset.is_some()) {
                            return Err(self.at(
                                &t,
                                format!(
                                    "a second OFFSET in joint `{}`: expected one",
                                    self.joint_name(j)
                                ),
                            ));
                        }
                        let v = self.offset(&t)?;
                        if let Some(jt) = self.joints.get_mut(j) {
                            jt.offset = Some(v);
                        }
                    } else if t.is("CHANNELS") {
                        self.channels(&t, j)?;
                    } else if t.is("JOINT") {
                        let child = self.joint(&t, j as u32, stack.len())?;
                        stack.push(Block::Joint(child));
                    } else if t.is("End") || t.is("EndSite") {
                        self.end_site(&t, stack.len())?;
                        stack.push(Block::EndSite {
                            joint: j,
                            line: t.line,
                            offset: false,
                        });
                    } else if t.s == "}" {
                        if self.joints.get(j).is_some_and(|jt| jt.offset.is_none()) {
                            return Err(self.at(
                                &t,
                                format!(
                                    "joint `{}` (line {}) has no OFFSET: expected `OFFSET x y z` in its block",
                                    self.joint_name(j),
                                    self.joints.get(j).map_or(0, |j| j.line)
                                ),
                            ));
                        }
                        stack.pop();
                    } else if t.is("MOTION") {
                        return Err(self.at(
                            &t,
                            format!(
                                "MOTION inside joint `{}` (line {}), unbalanced braces: expected `}}` first",
                                self.joint_name(j),
                                self.joints.get(j).map_or(0, |j| j.line)
                            ),
                        ));
                    } else {
                        return Err(self.at(
                            &t,
                            format!(
                                "`{}` in joint `{}`: expected OFFSET, CHANNELS, JOINT, End Site or `}}`",
                                shown(t.s),
                                self.joint_name(j)
                            ),
                        ));
                    }
                }
                Some(Block::EndSite {
                    joint,
                    line,
                    offset,
                }) => {
                    if t.is("OFFSET") {
                        if offset {
                            return Err(self.at(
                                &t,
                                "a second OFFSET in an End Site: expected one".to_string(),
                            ));
                        }
                        let v = self.offset(&t)?;
                        if let Some(jt) = self.joints.get_mut(joint) {
                            jt.end_site.get_or_insert(v);
                        }
                        if let Some(top) = stack.last_mut() {
                            *top = Block::EndSite {
                                joint,
                                line,
                                offset: true,
                            };
                        }
                    } else if t.s == "}" {
                        if !offset {
                            return Err(self.at(
                                &t,
                                format!(
                                    "the End Site of `{}` (line {line}) has no OFFSET: expected `OFFSET x y z` in its block",
                                    self.joint_name(joint)
                                ),
                            ));
                        }
                        stack.pop();
                    } else {
                        return Err(self.at(
                            &t,
                            format!(
                                "`{}` in the End Site of `{}`: expected OFFSET or `}}`",
                                shown(t.s),
                                self.joint_name(joint)
                            ),
                        ));
                    }
                }
            }
        }
    }

    /// A `ROOT` or `JOINT` (the keyword `kw` read) with its name and opening brace; returns
    /// its index.
    fn joint(&mut self, kw: &Tok, parent: u32, depth: usize) -> Result<usize, LoadError> {
        let name = self.cur.rest_of_line();
        if name.s.is_empty() {
            return Err(self.at(
                kw,
                format!("`{}` without a name: expected `{} name`", kw.s, kw.s),
            ));
        }
        if self.joints.len() >= MAX_JOINTS {
            return Err(self.at(
                kw,
                format!(
                    "joint `{}` would be joint {}: expected at most {MAX_JOINTS} joints",
                    shown(name.s),
                    MAX_JOINTS + 1
                ),
            ));
        }
        if depth >= MAX_DEPTH {
            return Err(self.at(
                kw,
                format!(
                    "joint `{}` is nested {depth} deep: expected at most {MAX_DEPTH} levels",
                    shown(name.s)
                ),
            ));
        }
        if let Some(&other) = self.index.get(name.s) {
            return Err(self.at(
                &name,
                format!(
                    "joint `{}` is defined twice (first at line {}): expected unique joint names",
                    shown(name.s),
                    self.joints.get(other).map_or(0, |j| j.line)
                ),
            ));
        }
        self.open(&name, &format!("`{} {}`", kw.s, shown(name.s)))?;
        let j = self.joints.len();
        self.index.insert(name.s, j);
        self.joints.push(Joint {
            name: name.s.to_string(),
            parent,
            line: kw.line,
            offset: None,
            channels: [Channel::Position(Axis::X); 6],
            count: 0,
            has_channels: false,
            end_site: None,
        });
        Ok(j)
    }

    /// The `{` after `what`.
    fn open(&mut self, after: &Tok, what: &str) -> Result<(), LoadError> {
        match self.cur.token() {
            Some(t) if t.s == "{" => Ok(()),
            Some(t) => Err(self.at(&t, format!("`{}` after {what}: expected `{{`", shown(t.s)))),
            None => Err(self.at(after, format!("the file ends after {what}: expected `{{`"))),
        }
    }

    /// `End Site` (the `End` read) and its opening brace.
    fn end_site(&mut self, kw: &Tok, depth: usize) -> Result<(), LoadError> {
        if kw.is("End") {
            match self.cur.token_on_line() {
                Some(t) if t.is("Site") => {}
                Some(t) => {
                    return Err(self.at(&t, format!("`End {}`: expected `End Site`", shown(t.s))))
                }
                None => return Err(self.at(kw, "`End` alone: expected `End Site`")),
            }
        }
        if depth >= MAX_DEPTH {
            return Err(self.at(
                kw,
                format!("an End Site nested {depth} deep: expected at most {MAX_DEPTH} levels"),
            ));
        }
        // Some tools name the end point after the keyword; the name is not kept.
        let _ = self.cur.rest_of_line();
        self.open(kw, "`End Site`")
    }

    /// The three values of an `OFFSET` (the keyword read).
    fn offset(&mut self, kw: &Tok) -> Result<Vec3, LoadError> {
        let mut v = [0.0f32; 3];
        for (k, c) in v.iter_mut().enumerate() {
            let Some(t) = self.cur.token_on_line() else {
                return Err(self.at(
                    kw,
                    format!("OFFSET has {k} values: expected 3 (x y z) on its line"),
                ));
            };
            *c = self.number(&t, &BVH_POSITION)? as f32;
        }
        let before = self.cur;
        if let Some(t) = self.cur.token_on_line() {
            if is_keyword(t.s) {
                self.cur = before;
            } else {
                return Err(self.at(
                    &t,
                    format!(
                        "`{}` after the 3 OFFSET values: expected only x y z",
                        shown(t.s)
                    ),
                ));
            }
        }
        Ok(Vec3::from_array(v))
    }

    /// `CHANNELS n` and its names (the keyword read) for joint `j`.
    fn channels(&mut self, kw: &Tok, j: usize) -> Result<(), LoadError> {
        if self.joints.get(j).is_some_and(|jt| jt.has_channels) {
            return Err(self.at(
                kw,
                format!(
                    "a second CHANNELS in joint `{}`: expected one",
                    self.joint_name(j)
                ),
            ));
        }
        let Some(nt) = self.cur.token_on_line() else {
            return Err(self.at(
                kw,
                "CHANNELS without a count: expected `CHANNELS n` and n channel names",
            ));
        };
        let n = match nt.s.parse::<u64>() {
            Ok(n) if n <= 6 => n as usize,
            Ok(_) => {
                return Err(self.at(
                    &nt,
                    format!(
                        "CHANNELS {}: expected at most 6 (each of X/Y/Z position and rotation once)",
                        shown(nt.s)
                    ),
                ))
            }
            Err(_) if !nt.s.is_empty() && nt.s.bytes().all(|b| b.is_ascii_digit()) => {
                return Err(self.at(
                    &nt,
                    format!(
                        "CHANNELS {}: expected at most 6 (each of X/Y/Z position and rotation once)",
                        shown(nt.s)
                    ),
                ))
            }
            Err(_) => {
                return Err(self.at(
                    &nt,
                    format!(
                        "`{}` is not a channel count: expected a whole number from 0 to 6",
                        shown(nt.s)
                    ),
                ))
            }
        };
        let mut channels = [Channel::Position(Axis::X); 6];
        let mut count = 0;
        loop {
            let before = self.cur;
            let Some(t) = self.cur.token_on_line() else {
                break;
            };
            if is_keyword(t.s) {
                self.cur = before;
                break;
            }
            let Some(c) = channel_of(t.s) else {
                return Err(self.at(
                    &t,
                    format!(
                        "unknown channel `{}`: expected one of Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation",
                        shown(t.s)
                    ),
                ));
            };
            if channels.get(..count).is_some_and(|seen| seen.contains(&c)) {
                return Err(self.at(
                    &t,
                    format!(
                        "channel `{}` is listed twice: expected each channel at most once",
                        t.s
                    ),
                ));
            }
            // Six distinct channels fill the array; a seventh is unknown or listed twice.
            let Some(slot) = channels.get_mut(count) else {
                return Err(self.at(&t, "more than 6 channels: expected at most 6"));
            };
            *slot = c;
            count += 1;
        }
        if count != n {
            return Err(self.at(
                &nt,
                format!(
                    "CHANNELS {n} but {count} channel name{} follow{}: expected {n} names on the line",
                    if count == 1 { "" } else { "s" },
                    if count == 1 { "s" } else { "" }
                ),
            ));
        }
        if let Some(jt) = self.joints.get_mut(j) {
            jt.channels = channels;
            jt.count = count;
            jt.has_channels = true;
        }
        Ok(())
    }

    // -----------------------------------------------------------------------------------
    // The motion

    fn motion(self) -> Result<(SourceMotion, Vec<LoadError>), LoadError> {
        let text = self.text;
        let path = self.path;
        let at = |l: &Line, byte: usize, msg: String| {
            LoadError::at(path, l.line, Some(l.col(text, byte)), msg)
        };
        let mut lines = Lines {
            text,
            pos: self.cur.pos,
            line: self.cur.line,
            line_start: self.cur.line_start,
            done: false,
        };

        // `Frames: N`.
        let Some(frames_line) = lines.by_ref().find(|l| !l.is_blank()) else {
            return Err(self.at_end("the file ends after MOTION: expected `Frames: N`"));
        };
        let (k, count_s) = header(&frames_line, "frames", "`Frames: N` after MOTION")
            .map_err(|(k, msg)| at(&frames_line, k, msg))?;
        if !(count_s.bytes().all(|b| b.is_ascii_digit())) {
            return Err(at(
                &frames_line,
                k,
                format!(
                    "`{}` is not a frame count: expected a whole number",
                    shown(count_s)
                ),
            ));
        }
        // Advisory only, so a count past u64 is just a very large count.
        let said = count_s.parse::<u64>().unwrap_or(u64::MAX);

        // `Frame Time: T`.
        let Some(time_line) = lines.by_ref().find(|l| !l.is_blank()) else {
            return Err(self.at_end("the file ends after `Frames:`: expected `Frame Time: T`"));
        };
        let (k, time_s) = header(
            &time_line,
            "frametime",
            "`Frame Time: T` (seconds per frame) after `Frames:`",
        )
        .map_err(|(k, msg)| at(&time_line, k, msg))?;
        let frame_time: f64 = time_s.parse().map_err(|_| {
            at(
                &time_line,
                k,
                format!(
                    "`{}` is not a number: expected {}",
                    shown(time_s),
                    BVH_FRAME_TIME.what
                ),
            )
        })?;
        BVH_FRAME_TIME
            .check(frame_time)
            .map_err(|e| at(&time_line, k, format!("Frame Time: {e}")))?;

        // Channel layout: each joint's channels, in joint order.
        let joints = self.joints.len();
        let values: usize = self.joints.iter().map(|j| j.count).sum();

        // Count the frame lines first, so the arrays are sized by the data present.
        let mut frames = 0usize;
        for l in lines {
            if l.is_blank() {
                continue;
            }
            frames += 1;
            if frames.saturating_mul(joints) > MAX_CLIP_ROTATIONS {
                return Err(LoadError::at(
                    path,
                    l.line,
                    Some(1),
                    format!(
                        "frame {frames} of {joints} joints passes {MAX_CLIP_ROTATIONS} rotations: expected at most {} frames",
                        MAX_CLIP_ROTATIONS / joints.max(1)
                    ),
                ));
            }
        }
        if frames == 0 {
            let msg = if values == 0 {
                "no frame lines, and the hierarchy has no channels: expected CHANNELS and one line of values per frame".to_string()
            } else {
                format!(
                    "no frame lines after `Frame Time:`: expected lines of {values} values (the channels of {joints} joints)"
                )
            };
            return Err(LoadError::at(path, time_line.line + 1, Some(1), msg));
        }

        let mut warnings = Vec::new();
        if said != frames as u64 {
            warnings.push(LoadError::at(
                path,
                frames_line.line,
                None,
                format!(
                    "Frames: says {} but {frames} frame line{} follow{}; playing the {frames} there {}",
                    shown(count_s),
                    if frames == 1 { "" } else { "s" },
                    if frames == 1 { "s" } else { "" },
                    if frames == 1 { "is" } else { "are" }
                ),
            ));
        }

        // Which joint and channel each value of a frame line is, for building and messages.
        let mut layout: Vec<(usize, Channel)> = Vec::with_capacity(values);
        for (j, jt) in self.joints.iter().enumerate() {
            for &c in jt.channels.get(..jt.count).unwrap_or(&[]) {
                layout.push((j, c));
            }
        }
        let offsets: Vec<Vec3> = self
            .joints
            .iter()
            .map(|j| j.offset.unwrap_or(Vec3::ZERO))
            .collect();
        let mut rotations = Vec::with_capacity(frames * joints);
        let mut translations = Vec::with_capacity(frames * joints);
        let mut frame_rot = vec![DQuat::IDENTITY; joints];
        let mut frame_pos = offsets.clone();

        let mut frame = 0usize;
        for l in lines {
            if l.is_blank() {
                continue;
            }
            frame += 1;
            frame_rot.fill(DQuat::IDENTITY);
            frame_pos.clone_from(&offsets);
            let mut n = 0usize;
            for (k, w) in l.words() {
                let Some(&(j, c)) = layout.get(n) else {
                    let extra = 1 + l.words().skip(n + 1).count();
                    return Err(at(
                        &l,
                        k,
                        format!(
                            "frame {frame} has {} values: expected {values} (the channels of {joints} joints)",
                            n + extra
                        ),
                    ));
                };
                let limit = match c {
                    Channel::Position(_) => &BVH_POSITION,
                    Channel::Rotation(_) => &BVH_ANGLE,
                };
                let v: f64 = match w.parse::<f64>() {
                    Ok(v) if limit.contains(v) => v,
                    r => {
                        let what = format!(
                            "{} of joint `{}` (value {} of frame {frame})",
                            channel_name(c),
                            self.joint_name(j),
                            n + 1
                        );
                        let msg = match r {
                            Ok(v) if !v.is_finite() => {
                                format!("`{}` is not a finite number: expected {what}", shown(w))
                            }
                            Ok(_) => format!(
                                "{} is out of range: expected {what}, {} from {} to {}",
                                shown(w),
                                limit.what,
                                crate::range::num(limit.min),
                                crate::range::num(limit.max)
                            ),
                            Err(_) => {
                                format!("`{}` is not a number: expected {what}", shown(w))
                            }
                        };
                        return Err(at(&l, k, msg));
                    }
                };
                match c {
                    Channel::Rotation(axis) => {
                        if let Some(q) = frame_rot.get_mut(j) {
                            let r = v.to_radians();
                            *q *= match axis {
                                Axis::X => DQuat::from_rotation_x(r),
                                Axis::Y => DQuat::from_rotation_y(r),
                                Axis::Z => DQuat::from_rotation_z(r),
                            };
                        }
                    }
                    Channel::Position(axis) => {
                        if let Some(t) = frame_pos.get_mut(j) {
                            match axis {
                                Axis::X => t.x = v as f32,
                                Axis::Y => t.y = v as f32,
                                Axis::Z => t.z = v as f32,
                            }
                        }
                    }
                }
                n += 1;
            }
            if n != values {
                return Err(LoadError::at(
                    path,
                    l.line,
                    Some(1),
                    format!(
                        "frame {frame} has {n} values: expected {values} (the channels of {joints} joints)"
                    ),
                ));
            }
            rotations.extend(frame_rot.iter().map(|q| q.normalize().as_quat()));
            translations.extend_from_slice(&frame_pos);
        }

        let mut names = Vec::with_capacity(joints);
        let mut parents = Vec::with_capacity(joints);
        let mut end_sites = Vec::with_capacity(joints);
        for j in self.joints {
            names.push(j.name);
            parents.push(j.parent);
            end_sites.push(j.end_site);
        }
        Ok((
            SourceMotion {
                names,
                parents,
                offsets,
                rest_rotations: vec![Quat::IDENTITY; joints],
                end_sites,
                fps: 1.0 / frame_time,
                rotations,
                translations,
                metres_per_unit: None,
                up: None,
            },
            warnings,
        ))
    }
}

fn channel_name(c: Channel) -> &'static str {
    CHANNEL_NAMES
        .iter()
        .find(|(_, k)| *k == c)
        .map_or("a channel", |(n, _)| n)
}

/// A header line `KEY: value` (the key's words in any case and spacing, `frames` or
/// `frametime` joined): the value's byte offset and text, or where the line goes wrong and
/// a message saying it should be `expected`.
fn header<'a>(
    l: &Line<'a>,
    key: &str,
    expected: &str,
) -> Result<(usize, &'a str), (usize, String)> {
    let first = l.words().next();
    let wrong = || {
        let (k, w) = first.unwrap_or((0, ""));
        (k, format!("`{}`: expected {expected}", shown(w)))
    };
    let Some(colon) = l.s.find(':') else {
        return Err(wrong());
    };
    let written = l.s.get(..colon).unwrap_or("");
    let mut want = key.bytes();
    for b in written.bytes().filter(|&b| !is_space(b)) {
        if want.next() != Some(b.to_ascii_lowercase()) {
            return Err(wrong());
        }
    }
    if want.next().is_some() {
        return Err(wrong());
    }
    let mut values = Words {
        s: l.s,
        i: colon + 1,
    };
    let Some((k, v)) = values.next() else {
        return Err((
            l.s.len(),
            format!("nothing after the colon: expected {expected}"),
        ));
    };
    if let Some((extra, w)) = values.next() {
        return Err((
            extra,
            format!("`{}` after the value: expected {expected}", shown(w)),
        ));
    }
    Ok((k, v))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use glam::{DVec3, Vec3};

    /// One root with the given channels and one frame of values.
    fn one_joint(channels: &str, values: &str) -> SourceMotion {
        let n = channels.split_whitespace().count();
        let text = format!(
            "HIERARCHY\nROOT A\n{{\n OFFSET 1 2 3\n CHANNELS {n} {channels}\n End Site\n {{\n  OFFSET 0 1 0\n }}\n}}\nMOTION\nFrames: 1\nFrame Time: 0.5\n{values}\n"
        );
        let (m, warnings) = parse_bvh(Path::new("t.bvh"), &text).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        m
    }

    /// A rotation about a principal axis by `deg` degrees, written out (x, y, z, w).
    fn axis_quat(axis: usize, deg: f64) -> [f64; 4] {
        let h = deg.to_radians() / 2.0;
        let mut q = [0.0, 0.0, 0.0, h.cos()];
        q[axis] = h.sin();
        q
    }

    /// The Hamilton product a·b, written out.
    fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        let [ax, ay, az, aw] = a;
        let [bx, by, bz, bw] = b;
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    }

    /// The rotation matrix about a principal axis (column vectors), written out.
    fn axis_matrix(axis: usize, deg: f64) -> [[f64; 3]; 3] {
        let (s, c) = deg.to_radians().sin_cos();
        match axis {
            0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
            1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
            _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    fn apply(m: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
    }

    fn assert_quat(got: Quat, want: [f64; 4]) {
        let g = [got.x as f64, got.y as f64, got.z as f64, got.w as f64];
        let same = g.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-5);
        let flipped = g.iter().zip(&want).all(|(a, b)| (a + b).abs() < 1e-5);
        assert!(same || flipped, "got {g:?}, want {want:?}");
    }

    #[test]
    fn zyx_90_0_0_turns_x_into_y() {
        let m = one_joint("Zrotation Yrotation Xrotation", "90 0 0");
        let v = m.rotations[0] * Vec3::X;
        assert!((v - Vec3::Y).length() < 1e-6, "{v}");
        assert_quat(m.rotations[0], axis_quat(2, 90.0));
    }

    #[test]
    fn channel_order_is_the_order_of_intrinsic_rotations() {
        let (a, b, c) = (30.0, -45.0, 60.0);
        // Xrotation Yrotation Zrotation: Rx·Ry·Rz.
        let xyz = one_joint("Xrotation Yrotation Zrotation", "30 -45 60").rotations[0];
        let want = mul(mul(axis_quat(0, a), axis_quat(1, b)), axis_quat(2, c));
        assert_quat(xyz, want);
        // Zrotation Xrotation Yrotation with the same numbers: Rz(30)·Rx(-45)·Ry(60).
        let zxy = one_joint("Zrotation Xrotation Yrotation", "30 -45 60").rotations[0];
        let want = mul(mul(axis_quat(2, a), axis_quat(0, b)), axis_quat(1, c));
        assert_quat(zxy, want);
        assert!(xyz.angle_between(zxy) > 0.1, "orders must differ");
        // The same through matrices: local = Rz·Rx·Ry applied to a child-frame vector.
        let v = [0.3, -0.5, 0.8];
        let m = apply(
            axis_matrix(2, a),
            apply(axis_matrix(0, b), apply(axis_matrix(1, c), v)),
        );
        let got = zxy.as_dquat() * DVec3::from_array(v);
        assert!(
            (got - DVec3::from_array(m)).length() < 1e-5,
            "{got} vs {m:?}"
        );
    }

    #[test]
    fn positions_replace_offset_axes_they_name() {
        let m = one_joint("Xposition Zposition Yrotation", "7 9 0");
        assert_eq!(m.translations[0], Vec3::new(7.0, 2.0, 9.0));
        assert_eq!(m.offsets[0], Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(m.end_sites[0], Some(Vec3::Y));
        let m = one_joint("Zrotation", "5");
        assert_eq!(m.translations[0], Vec3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn channel_names_in_any_case_and_numbers_in_any_spelling() {
        let m = one_joint("xPOSITION yposition ZPosition", ".5 -0.00000 -1.2E+02");
        assert_eq!(m.translations[0], Vec3::new(0.5, 0.0, -120.0));
        let m = one_joint("Xrotation", "1e-5");
        assert!(m.rotations[0].is_normalized());
    }

    #[test]
    fn words_report_byte_offsets() {
        let w: Vec<(usize, &str)> = Words {
            s: " a\tbb  c ",
            i: 0,
        }
        .collect();
        assert_eq!(w, vec![(1, "a"), (3, "bb"), (7, "c")]);
    }
}

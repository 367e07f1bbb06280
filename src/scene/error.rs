//! Errors for everything read from disk: they name the file, the line and column where one
//! exists, and what was expected.

use std::fmt;
use std::path::{Path, PathBuf};

/// A file could not be read, parsed or accepted.
#[derive(Clone, Debug, thiserror::Error)]
pub struct LoadError {
    /// The file at fault.
    pub path: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// 1-based column, when known.
    pub col: Option<usize>,
    /// What was wrong and what was expected.
    pub message: String,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some(col) = self.col {
                write!(f, ":{col}")?;
            }
        }
        write!(f, ": {}", self.message)
    }
}

impl LoadError {
    /// An error about the whole file.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            line: None,
            col: None,
            message: message.into(),
        }
    }

    /// An error at a line (and optionally column).
    pub fn at(path: &Path, line: usize, col: Option<usize>, message: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            line: Some(line),
            col,
            message: message.into(),
        }
    }

    /// An error at the first line of `text` containing `needle`, or about the whole file.
    pub fn near(path: &Path, text: &str, needle: &str, message: impl Into<String>) -> Self {
        match line_of(text, needle) {
            Some((line, col)) => Self::at(path, line, Some(col), message),
            None => Self::file(path, message),
        }
    }

    /// Converts a RON parse or type error into a located error.
    pub fn ron(path: &Path, e: &ron::error::SpannedError) -> Self {
        let pos = e.span.start;
        Self::at(path, pos.line, Some(pos.col), format!("{}", e.code))
    }

    /// Like [`LoadError::ron`], with the source at hand: a value rejected by a range check
    /// (a custom error) that spans several tokens, such as `Vec3(0, 1e9, 0)`, is reported
    /// where the value starts rather than at its closing parenthesis, where the parser stands.
    pub fn ron_in(path: &Path, text: &str, e: &ron::error::SpannedError) -> Self {
        let mut err = Self::ron(path, e);
        if let ron::Error::Message(_) = e.code {
            if let Some(start) = offset_of(text, e.span.start.line, e.span.start.col)
                .and_then(|o| value_start(text, o))
            {
                let (line, col) = position(text, start);
                err.line = Some(line);
                err.col = Some(col);
            }
        }
        err
    }
}

/// 1-based line and column of the first occurrence of `needle`.
pub fn line_of(text: &str, needle: &str) -> Option<(usize, usize)> {
    let offset = text.find(needle)?;
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = offset - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    Some((line, col))
}

/// 1-based line and column of the first `field:` in `text` written as a RON field (the name
/// standing alone, followed by a colon), so `substeps` does not match `max_substeps` and
/// `drag` does not match `wind_drag`.
pub fn field_of(text: &str, field: &str) -> Option<(usize, usize)> {
    field_offset(text, field).map(|o| position(text, o))
}

/// Byte offset of the first `field:` in `text`, as [`field_of`] finds it.
pub fn field_offset(text: &str, field: &str) -> Option<usize> {
    let bytes = text.as_bytes();
    let ident = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
    let mut from = 0;
    while let Some(k) = text[from..].find(field) {
        let start = from + k;
        let end = start + field.len();
        let before_ok = start == 0 || !ident(bytes[start - 1]);
        let after = text[end..].trim_start();
        let after_ok = (end == bytes.len() || !ident(bytes[end]))
            && after.starts_with(':')
            && !after.starts_with("::");
        if before_ok && after_ok {
            return Some(start);
        }
        from = end;
    }
    None
}

/// 1-based line and column (in characters) of a byte offset.
pub fn position(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// Byte offset of a 1-based line and column (in characters).
pub fn offset_of(text: &str, line: usize, col: usize) -> Option<usize> {
    let mut start = 0;
    for _ in 1..line {
        start += text[start..].find('\n')? + 1;
    }
    let rest = &text[start..];
    let k = rest
        .char_indices()
        .nth(col.checked_sub(1)?)
        .map_or(rest.len(), |(k, _)| k);
    Some(start + k)
}

/// When `close` is a value's closing `)` or `]`, the offset where that value starts (its
/// type name, if any, before the opening bracket); `None` otherwise.
fn value_start(text: &str, close: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let (open_b, close_b) = match bytes.get(close)? {
        b')' => (b'(', b')'),
        b']' => (b'[', b']'),
        _ => return None,
    };
    let mut depth = 0usize;
    let mut k = close + 1;
    while k > 0 {
        k -= 1;
        let b = bytes[k];
        if b == close_b {
            depth += 1;
        } else if b == open_b {
            depth -= 1;
            if depth == 0 {
                let mut s = k;
                while s > 0 && (bytes[s - 1].is_ascii_alphanumeric() || bytes[s - 1] == b'_') {
                    s -= 1;
                }
                return Some(s);
            }
        }
    }
    None
}

/// Byte offset of the `k`-th (0-based) list opened directly inside the first list that
/// starts at or after `from`: key `k` of `rotations: [[…], […]]`. Strings and `//` comments
/// are skipped.
pub fn nth_inner_list(text: &str, from: usize, k: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut i = from + text[from..].find('[')? + 1;
    let mut depth = 1usize;
    let mut seen = 0usize;
    while i < bytes.len() && depth > 0 {
        match bytes[i] {
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    i += if bytes[i] == b'\\' { 2 } else { 1 };
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'[' | b'(' => {
                if depth == 1 && bytes[i] == b'[' {
                    if seen == k {
                        return Some(i);
                    }
                    seen += 1;
                }
                depth += 1;
            }
            b']' | b')' => depth -= 1,
            _ => {}
        }
        i += 1;
    }
    None
}

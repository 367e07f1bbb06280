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
}

/// 1-based line and column of the first occurrence of `needle`.
pub fn line_of(text: &str, needle: &str) -> Option<(usize, usize)> {
    let offset = text.find(needle)?;
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = offset - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    Some((line, col))
}

//! Errors of the scene reader: every variant knows the file and line it came from.

use std::fmt;
use std::path::PathBuf;

/// Where a command stands in a scene file (1-based line).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Span {
    pub file: PathBuf,
    pub line: u32,
}

impl fmt::Display for Span {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// What went wrong with one command.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SceneErrorKind {
    #[error("unknown command `{0}`")]
    UnknownCommand(String),
    #[error("expected {expected} parameter{}, found {found}", if .expected == "1" { "" } else { "s" })]
    ParameterCount { expected: String, found: usize },
    #[error("parameter {index} `{text}` is not a number")]
    NotANumber { index: usize, text: String },
    #[error("parameter {index} `{text}` is not a whole number")]
    NotAnInteger { index: usize, text: String },
    #[error("parameter {index} `{text}` is not finite")]
    NotFinite { index: usize, text: String },
    #[error("{what} index {index} is not defined yet (there are {count} so far)")]
    IndexOutOfRange {
        what: &'static str,
        index: i64,
        count: usize,
    },
    #[error("popTransform with only the base matrix left")]
    StackUnderflow,
    #[error("{0}")]
    Invalid(String),
    #[error("image of {width}x{height} pixels would need {bytes} bytes ({}); the limit is {limit} pixels", human_bytes(*.bytes))]
    ImageTooLarge {
        width: u64,
        height: u64,
        bytes: u64,
        limit: u64,
    },
    #[error("{0}")]
    Missing(String),
}

/// One error at one place in a scene file.
///
/// Displays as `file:line: command: what was wrong`; an error about the whole file (line 0, no
/// command) as `file: what was wrong`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct SceneError {
    pub span: Span,
    /// The command as written (empty for errors about the whole file).
    pub command: String,
    pub kind: SceneErrorKind,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.span.line == 0 {
            write!(f, "{}: {}", self.span.file.display(), self.kind)
        } else {
            write!(f, "{}: {}: {}", self.span, self.command, self.kind)
        }
    }
}

/// Everything the reader found wrong with a scene: one run reports every error it can find.
#[derive(Debug, thiserror::Error)]
pub enum SceneErrors {
    #[error("cannot read scene file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}", list(.0))]
    Parse(Vec<SceneError>),
}

fn list(errors: &[SceneError]) -> String {
    let lines: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
    lines.join("\n")
}

/// Byte counts as a person reads them: 1.5 GiB.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

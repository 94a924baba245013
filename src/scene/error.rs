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
    /// The command is not part of the format; `suggestion` is a known command it may be a typo of.
    #[error("unknown command{}", match .suggestion {
        Some(s) => format!(" (did you mean `{s}`?)"),
        None => String::new(),
    })]
    UnknownCommand { command: String, suggestion: Option<&'static str> },
    /// `signature` names the parameters, e.g. `x y z radius`.
    #[error("expected {}, found {found}", parameters(*.expected, .signature))]
    ParameterCount { expected: usize, signature: &'static str, found: usize },
    #[error("parameter {index} ({name}) `{text}` is not a number")]
    NotANumber { index: usize, name: &'static str, text: String },
    #[error("parameter {index} ({name}) `{text}` is not an integer")]
    NotAnInteger { index: usize, name: &'static str, text: String },
    /// `nan`, `inf`, `infinity` as written.
    #[error("parameter {index} ({name}) `{text}` is not a finite number")]
    NotFinite { index: usize, name: &'static str, text: String },
    /// A number beyond the range of its type (f32: about ±3.4e38; integers: i64).
    #[error("parameter {index} ({name}) `{text}` is too large (at most {max})")]
    TooLarge { index: usize, name: &'static str, text: String, max: &'static str },
    #[error("{what} index {index} is not defined yet ({}){}", so_far(*.count), .note)]
    IndexOutOfRange {
        what: &'static str,
        index: i64,
        count: usize,
        /// Extra advice, starting with `; ` (or empty).
        note: &'static str,
    },
    #[error("{what} index {index} is negative (indices count from 0)")]
    NegativeIndex { what: &'static str, index: i64 },
    #[error("no pushTransform to match (only the base matrix is left)")]
    StackUnderflow,
    #[error("{0}")]
    Invalid(String),
    #[error(
        "image of {width}x{height} pixels would need {bytes} bytes ({}) of memory; the limit is \
         {limit} pixels ({})",
        crate::util::fs::human_bytes(*.bytes),
        crate::util::fs::human_bytes(u128::from(*.limit) * u128::from(*.bytes_per_pixel))
    )]
    ImageTooLarge { width: u64, height: u64, bytes: u128, limit: u64, bytes_per_pixel: u64 },
    #[error("{0}")]
    Missing(String),
    /// A `model` mesh that could not be loaded.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// A `model` texture that could not be loaded.
    #[error(transparent)]
    Texture(#[from] crate::texture::TextureError),
}

fn parameters(n: usize, signature: &str) -> String {
    match n {
        0 => "no parameters".to_string(),
        1 => format!("1 parameter ({signature})"),
        _ => format!("{n} parameters ({signature})"),
    }
}

fn so_far(count: usize) -> String {
    match count {
        0 => "none so far".to_string(),
        1 => "1 so far, numbered 0".to_string(),
        _ => format!("{count} so far, numbered 0 to {}", count - 1),
    }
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

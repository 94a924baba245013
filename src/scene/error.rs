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
    #[error("parameter {index} ({name}) `{}` is not a number", echo(.text))]
    NotANumber { index: usize, name: &'static str, text: String },
    #[error("parameter {index} ({name}) `{}` is not an integer", echo(.text))]
    NotAnInteger { index: usize, name: &'static str, text: String },
    /// `nan`, `inf`, `infinity` as written.
    #[error("parameter {index} ({name}) `{}` is not a finite number", echo(.text))]
    NotFinite { index: usize, name: &'static str, text: String },
    /// A number beyond the range of its type (f32: about ±3.4e38; integers: i64).
    #[error("parameter {index} ({name}) `{}` is too large (at most {max})", echo(.text))]
    TooLarge { index: usize, name: &'static str, text: String, max: &'static str },
    /// An integer below the range of `i64`.
    #[error("parameter {index} ({name}) `{}` is too small (at least {min})", echo(.text))]
    TooSmall { index: usize, name: &'static str, text: String, min: &'static str },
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
        "image of {width}x{height} pixels would need {} of memory ({bytes_per_pixel} bytes per \
         pixel); the limit is {limit} pixels ({})",
        image_bytes(*.width, *.height, *.bytes_per_pixel),
        crate::util::fs::human_bytes(u128::from(*.limit) * u128::from(*.bytes_per_pixel))
    )]
    ImageTooLarge { width: u64, height: u64, limit: u64, bytes_per_pixel: u64 },
    #[error("{0}")]
    Missing(String),
    /// A `model` mesh that could not be loaded.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// A `model` texture that could not be loaded.
    #[error(transparent)]
    Texture(#[from] crate::texture::TextureError),
    /// An error on a line that goes on with a `#` word after the command: rt has no end-of-line
    /// comments, so the comment is most likely what made the line wrong.
    #[error("{0}; a `#` comment takes a line of its own (`#` starts a comment only as a line's first word)")]
    CommentAfterCommand(Box<SceneErrorKind>),
    /// The errors past the first [`MAX_ERRORS`], counted but not kept.
    #[error("and {} more error{} (rt lists the first {MAX_ERRORS})", .0, if *.0 == 1 { "" } else { "s" })]
    More(u64),
}

/// The most errors one read keeps: the rest are counted (see [`SceneErrorKind::More`]), so that
/// a file of junk costs no more memory than this many messages.
pub const MAX_ERRORS: usize = 100;

/// The most characters of a token or line of the file an error message repeats.
pub const MAX_ECHO_CHARS: usize = 64;

/// Text from the file as an error repeats it: control characters escaped (`\x1b`, `\u{85}`),
/// so that nothing in a scene can reach a terminal as a command, and cut after
/// [`MAX_ECHO_CHARS`] characters with the length of the rest.
pub fn echo(text: &str) -> String {
    let mut out = String::new();
    for (count, c) in text.chars().enumerate() {
        if count == MAX_ECHO_CHARS {
            let rest = text.char_indices().nth(count).map_or(0, |(i, _)| text.len() - i);
            out.push_str(&format!("… ({rest} more bytes)"));
            break;
        }
        push_escaped(&mut out, c);
    }
    out
}

/// `text` with its control characters escaped as [`echo`] does, whatever its length.
pub fn echo_controls(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        push_escaped(&mut out, c);
    }
    out
}

fn push_escaped(out: &mut String, c: char) {
    if c.is_control() {
        match u32::from(c) {
            n @ 0..=0xff => out.push_str(&format!("\\x{n:02x}")),
            n => out.push_str(&format!("\\u{{{n:x}}}")),
        }
    } else {
        out.push(c);
    }
}

/// Memory for a `width × height` image at `bytes_per_pixel`, as a person reads it, without
/// overflow for any pair of `i64` sizes.
fn image_bytes(width: u64, height: u64, bytes_per_pixel: u64) -> String {
    let bytes = u128::from(width) * u128::from(height);
    match bytes.checked_mul(u128::from(bytes_per_pixel)) {
        Some(bytes) => format!("{bytes} bytes ({})", crate::util::fs::human_bytes(bytes)),
        None => format!("about {:.1e} bytes", width as f64 * height as f64 * bytes_per_pixel as f64),
    }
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
            write!(f, "{}: {}: {}", self.span, echo(&self.command), self.kind)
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

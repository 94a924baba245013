//! Scene files are UTF-8 (ASCII in practice). A file in another encoding gets one clear error
//! with a hint, instead of a list of "unknown command" errors with NUL bytes in them.

use super::error::{MAX_ERRORS, SceneError, SceneErrorKind, SceneErrors, Span, echo};
use std::borrow::Cow;
use std::path::Path;

/// The text of a scene file: its bytes as UTF-8. UTF-16 (a byte order mark, or NUL bytes) is an
/// error about the whole file; bytes that are not UTF-8 are an error on each line that holds
/// them, unless the line is a comment (read with the bad bytes replaced).
pub fn decode<'a>(bytes: &'a [u8], path: &Path) -> Result<Cow<'a, str>, SceneErrors> {
    let whole = |message: String| {
        let kind = SceneErrorKind::Invalid(message);
        SceneErrors::Parse(vec![SceneError {
            span: Span { file: path.to_path_buf(), line: 0 },
            command: String::new(),
            kind,
        }])
    };
    let bom = match bytes {
        [0xff, 0xfe, ..] => Some("UTF-16 (little-endian byte order mark FF FE)"),
        [0xfe, 0xff, ..] => Some("UTF-16 (big-endian byte order mark FE FF)"),
        _ if bytes.iter().take(4096).any(|&b| b == 0) => Some("UTF-16 or binary (it holds NUL bytes)"),
        _ => None,
    };
    if let Some(what) = bom {
        return Err(whole(format!(
            "is {what}, not UTF-8 text; rt reads scene files as UTF-8: convert it, e.g. with \
             `iconv -f UTF-16 -t UTF-8 {} > converted.test`",
            echo(&path.display().to_string())
        )));
    }
    let mut errors = Vec::new();
    let mut offset = 0;
    loop {
        let e = match std::str::from_utf8(&bytes[offset..]) {
            // All of it is UTF-8: borrowed, without a second pass.
            Ok(text) if offset == 0 => return Ok(Cow::Borrowed(text)),
            Ok(_) => break,
            Err(e) => e,
        };
        let at = offset + e.valid_up_to();
        let line_start = bytes[..at].iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let line_end = bytes[at..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |i| at + i);
        let line = &bytes[line_start..line_end];
        let is_comment = line.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'#');
        if !is_comment && errors.len() < MAX_ERRORS {
            let number = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
            let text = String::from_utf8_lossy(line);
            let command = text.split_whitespace().next().unwrap_or("").to_string();
            errors.push(SceneError {
                span: Span { file: path.to_path_buf(), line: u32::try_from(number).unwrap_or(u32::MAX) },
                command,
                kind: SceneErrorKind::Invalid(format!(
                    "byte 0x{:02X} at column {} is not UTF-8; rt reads scene files as UTF-8: convert \
                     the file, e.g. with `iconv -f LATIN1 -t UTF-8`",
                    bytes[at],
                    at - line_start + 1
                )),
            });
        }
        // Go on after the bad bytes of this line.
        offset = line_end.max(at + 1).min(bytes.len());
    }
    if !errors.is_empty() {
        return Err(SceneErrors::Parse(errors));
    }
    Ok(String::from_utf8_lossy(bytes))
}

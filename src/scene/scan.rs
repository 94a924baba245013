//! The first, parallel half of reading a scene: the text is cut at line ends into one chunk per
//! thread, and each chunk is scanned on its own into a [`Chunk`]. The bulk of a big scene
//! (`vertex`, `vertexnormal`, `tri`, `trinormal` lines with well-formed numbers) is decoded here
//! straight into flat arrays, without a `String` per line or per token, and recorded as runs of
//! lines of one kind; every other line, and any of those four that is not plainly well formed,
//! is kept as a byte range for the serial half ([`super::parser`]), which reads it exactly as
//! the serial reader always has. So the stateful commands are applied in file order, and every
//! error and its line come out as a serial read gives them.
//!
//! Numbers are read from the bytes by fast-float2 (Clinger's exact fast path, then Eisel–Lemire:
//! Lemire, "Number parsing at a gigabyte per second", SPE 2021), which accepts the grammar of
//! the standard library's `str::parse` and rounds correctly as it does, so the two halves agree
//! on every number (tested below against `str::parse`).

use glam::Vec3;

/// The four commands the scanner decodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    /// `vertex x y z`, three finite numbers.
    Vertex,
    /// `vertexnormal x y z nx ny nz`, six finite numbers.
    VertexNormal,
    /// `tri a b c`, three indices that fit `u32`.
    Tri,
    /// `trinormal a b c`.
    TriNormal,
}

/// Lines of a chunk in file order. Lines are 0-based within the chunk; blank and comment lines
/// are left out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Run {
    /// `count` decoded lines of one kind with nothing but blank or comment lines between them:
    /// the next `count` items of the chunk's array of that kind. The first starts at byte
    /// `start` of the whole text, on `line`. `max_index` is the largest corner of a `tri` or
    /// `trinormal` run (0 for vertices).
    Decoded { kind: Kind, count: u32, start: u32, line: u32, max_index: u32 },
    /// Any other command line: bytes `start..end` of the whole text, read by the serial half.
    Other { start: u32, end: u32, line: u32 },
}

/// A decoded `tri` or `trinormal` line: its corners and its line within the chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Tri {
    pub corners: [u32; 3],
    pub line: u32,
}

/// One chunk's lines: the runs in order, and the decoded items they count off.
#[derive(Debug, Default)]
pub(super) struct Chunk {
    pub runs: Vec<Run>,
    pub vertices: Vec<Vec3>,
    pub vertex_normals: Vec<(Vec3, Vec3)>,
    /// `tri` and `trinormal` lines alike, in order.
    pub tris: Vec<Tri>,
    /// Line ends (`\n`) in the chunk: the first line of the next chunk is this many lines on.
    pub newlines: u32,
}

/// Scene text smaller than this is scanned on one thread (a thread costs more than it saves).
pub(super) const MIN_PARALLEL_BYTES: usize = 1 << 20;

/// Scans `text` in `chunks` pieces of about equal size, cut after a `\n`, on as many threads
/// (the calling thread scans the last). `text` must be shorter than 4 GiB (scene files are at
/// most 1 GiB).
pub(super) fn scan(text: &str, chunks: usize) -> Vec<Chunk> {
    let bounds = split(text.as_bytes(), chunks.max(1));
    if bounds.len() == 2 {
        return vec![scan_chunk(text, 0, text.len(), true)];
    }
    let pieces: Vec<(usize, usize)> = bounds.windows(2).map(|w| (w[0], w[1])).collect();
    let (&last, rest) = pieces.split_last().expect("two chunks or more");
    std::thread::scope(|s| {
        // A chunk whose thread cannot be started is scanned here, after the others started.
        let handles: Vec<_> = rest
            .iter()
            .map(|&(start, end)| {
                let spawned = std::thread::Builder::new()
                    .name("rt-scan".to_string())
                    .spawn_scoped(s, move || scan_chunk(text, start, end, true));
                (start, end, spawned.ok())
            })
            .collect();
        let last = scan_chunk(text, last.0, last.1, true);
        let mut chunks: Vec<Chunk> = handles
            .into_iter()
            .map(|(start, end, h)| match h {
                Some(h) => h.join().expect("scene scanner panicked"),
                None => scan_chunk(text, start, end, true),
            })
            .collect();
        chunks.push(last);
        chunks
    })
}

/// Every line of `text` as [`Run::Other`], on one thread: the plain serial reader, kept as the
/// oracle that the parallel read is tested against.
pub(super) fn scan_serial(text: &str) -> Vec<Chunk> {
    vec![scan_chunk(text, 0, text.len(), false)]
}

/// Chunk boundaries: `0`, cut points each just after a `\n`, `bytes.len()`; without empty chunks.
fn split(bytes: &[u8], chunks: usize) -> Vec<usize> {
    let mut bounds = vec![0];
    for k in 1..chunks {
        let at = (bytes.len() as u128 * k as u128 / chunks as u128) as usize;
        let from = (*bounds.last().expect("starts with 0")).max(at);
        let Some(nl) = bytes[from..].iter().position(|&b| b == b'\n') else { break };
        let cut = from + nl + 1;
        if cut < bytes.len() && cut > *bounds.last().expect("starts with 0") {
            bounds.push(cut);
        }
    }
    bounds.push(bytes.len());
    bounds
}

/// The bytes `str::split_whitespace` splits ASCII text at: `\t \n \x0b \x0c \r` and space.
#[inline]
fn is_space(b: u8) -> bool {
    b == b' ' || (b'\t'..=b'\r').contains(&b)
}

/// What one line says.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Line {
    /// Blank, or a comment that is not a camera position.
    Skip,
    Vertex(Vec3),
    VertexNormal(Vec3, Vec3),
    Tri(Kind, [u32; 3]),
    /// Left to the serial half.
    Other,
}

/// Scans `text[start..end]`; with `fast` off, every line is left to the serial half.
fn scan_chunk(text: &str, start: usize, end: usize, fast: bool) -> Chunk {
    let bytes = &text.as_bytes()[..end];
    // A decoded line is at least 10 bytes (`tri 0 0 0\n`); vertices at least 13.
    let room = (end - start) / 32;
    let mut chunk = Chunk {
        runs: Vec::new(),
        vertices: Vec::with_capacity(if fast { room } else { 0 }),
        vertex_normals: Vec::new(),
        tris: Vec::with_capacity(if fast { room } else { 0 }),
        newlines: 0,
    };
    let mut line = 0u32;
    let mut at = start;
    while at < end {
        let (what, stop) = if fast { scan_line(bytes, at) } else { (Line::Other, line_end(bytes, at)) };
        let kind = match what {
            Line::Skip => None,
            Line::Vertex(v) => {
                chunk.vertices.push(v);
                Some((Kind::Vertex, 0))
            }
            Line::VertexNormal(p, n) => {
                chunk.vertex_normals.push((p, n));
                Some((Kind::VertexNormal, 0))
            }
            Line::Tri(kind, corners) => {
                chunk.tris.push(Tri { corners, line });
                Some((kind, corners[0].max(corners[1]).max(corners[2])))
            }
            Line::Other => {
                chunk.runs.push(Run::Other { start: at as u32, end: stop as u32, line });
                None
            }
        };
        if let Some((kind, index)) = kind {
            match chunk.runs.last_mut() {
                Some(Run::Decoded { kind: k, count, max_index, .. }) if *k == kind => {
                    *count += 1;
                    *max_index = (*max_index).max(index);
                }
                _ => {
                    chunk.runs.push(Run::Decoded { kind, count: 1, start: at as u32, line, max_index: index })
                }
            }
        }
        if stop < end {
            line += 1;
        }
        at = stop + 1;
    }
    chunk.newlines = line;
    chunk
}

/// The `\n` that ends the line starting at `at`, or the end of `bytes`.
#[inline]
fn line_end(bytes: &[u8], at: usize) -> usize {
    bytes[at..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |i| at + i)
}

/// The line decoded items of `kind` in the run starting at byte `start` on `line` are on, the
/// first `count` of them (the slow path of a run that holds an error).
pub(super) fn run_lines(text: &str, start: usize, line: u32, kind: Kind, count: usize) -> Vec<u32> {
    let bytes = text.as_bytes();
    let mut lines = Vec::with_capacity(count);
    let (mut at, mut line) = (start, line);
    while lines.len() < count && at < bytes.len() {
        let (what, stop) = scan_line(bytes, at);
        let k = match what {
            Line::Vertex(_) => Some(Kind::Vertex),
            Line::VertexNormal(..) => Some(Kind::VertexNormal),
            Line::Tri(k, _) => Some(k),
            Line::Skip | Line::Other => None,
        };
        debug_assert!(k.is_none_or(|k| k == kind), "a run holds one kind");
        if k == Some(kind) {
            lines.push(line);
        }
        line += 1;
        at = stop + 1;
    }
    lines
}

/// Reads the line starting at `at` (up to its `\n` or the end of `bytes`): what it says and
/// where it ends.
#[inline]
fn scan_line(bytes: &[u8], at: usize) -> (Line, usize) {
    let mut i = at;
    while i < bytes.len() && is_space(bytes[i]) && bytes[i] != b'\n' {
        i += 1;
    }
    if i == bytes.len() || bytes[i] == b'\n' {
        return (Line::Skip, i);
    }
    let rest = &bytes[i..];
    let (kind, after) = if rest.starts_with(b"vertexnormal") {
        (Some(Kind::VertexNormal), i + 12)
    } else if rest.starts_with(b"vertex") {
        (Some(Kind::Vertex), i + 6)
    } else if rest.starts_with(b"trinormal") {
        (Some(Kind::TriNormal), i + 9)
    } else if rest.starts_with(b"tri") {
        (Some(Kind::Tri), i + 3)
    } else {
        (None, i)
    };
    let decoded = match kind {
        Some(Kind::Vertex) => {
            floats::<3>(bytes, after).map(|(v, stop)| (Line::Vertex(Vec3::from_array(v)), stop))
        }
        Some(Kind::VertexNormal) => floats::<6>(bytes, after).map(|(v, stop)| {
            (Line::VertexNormal(Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5])), stop)
        }),
        Some(k) => indices(bytes, after).map(|(c, stop)| (Line::Tri(k, c), stop)),
        None => None,
    };
    if let Some(decoded) = decoded {
        return decoded;
    }
    let stop = line_end(bytes, i);
    if bytes[i] == b'#' && !is_camera_comment(&bytes[i..stop]) {
        return (Line::Skip, stop);
    }
    (Line::Other, stop)
}

/// A comment line (from its `#`) that the serial half records as a camera position: `#camera`
/// or `# camera` as its first words. Lines with other than ASCII are left to the serial half.
fn is_camera_comment(line: &[u8]) -> bool {
    if !line.is_ascii() {
        // Unicode white space splits words too: the serial half knows it.
        return true;
    }
    let mut words = line.split(|&b| is_space(b)).filter(|w| !w.is_empty());
    match words.next() {
        Some(b"#camera") => true,
        Some(b"#") => words.next() == Some(b"camera"),
        _ => false,
    }
}

/// The next token from `at`: it starts after at least one space and runs to the next ASCII
/// white space; `None` if there is no space or no token before the line's end.
#[inline]
fn token(bytes: &[u8], at: usize) -> Option<(&[u8], usize)> {
    let mut i = at;
    while i < bytes.len() && bytes[i] != b'\n' && is_space(bytes[i]) {
        i += 1;
    }
    if i == at || i == bytes.len() || bytes[i] == b'\n' {
        return None;
    }
    let from = i;
    while i < bytes.len() && !is_space(bytes[i]) {
        i += 1;
    }
    Some((&bytes[from..i], i))
}

/// The end of the line if only white space is left on it from `at`.
#[inline]
fn line_done(bytes: &[u8], at: usize) -> Option<usize> {
    let mut i = at;
    while i < bytes.len() && bytes[i] != b'\n' {
        if !is_space(bytes[i]) {
            return None;
        }
        i += 1;
    }
    Some(i)
}

/// Exactly `N` finite numbers after the command ending at `at`, with the line's end.
#[inline]
fn floats<const N: usize>(bytes: &[u8], at: usize) -> Option<([f32; N], usize)> {
    tokens(bytes, at, float)
}

/// Exactly three indices that fit `u32` after the command ending at `at`, with the line's end.
#[inline]
fn indices(bytes: &[u8], at: usize) -> Option<([u32; 3], usize)> {
    tokens(bytes, at, index)
}

/// Exactly `N` tokens that `read` accepts after the command ending at `at`, and nothing else
/// on the line; with the line's end.
#[inline]
fn tokens<T: Copy + Default, const N: usize>(
    bytes: &[u8],
    at: usize,
    read: impl Fn(&[u8]) -> Option<T>,
) -> Option<([T; N], usize)> {
    let mut out = [T::default(); N];
    let mut i = at;
    for v in &mut out {
        let (t, next) = token(bytes, i)?;
        *v = read(t)?;
        i = next;
    }
    Some((out, line_done(bytes, i)?))
}

/// A token as `str::parse::<f32>` reads it, if finite; `None` if that fails or is not finite.
/// fast-float2 reads the same grammar and rounds the same way as the standard library, from
/// bytes, so a token needs no UTF-8 check.
#[inline]
pub(super) fn float(t: &[u8]) -> Option<f32> {
    fast_float2::parse::<f32, _>(t).ok().filter(|v| v.is_finite())
}

/// A token as `str::parse::<u32>` reads it.
#[inline]
fn index(t: &[u8]) -> Option<u32> {
    if t.len() <= 9 && !t.is_empty() {
        let mut v = 0u32;
        for &b in t {
            if !b.is_ascii_digit() {
                return index_slow(t);
            }
            v = v * 10 + u32::from(b - b'0');
        }
        return Some(v);
    }
    index_slow(t)
}

#[cold]
fn index_slow(t: &[u8]) -> Option<u32> {
    std::str::from_utf8(t).ok()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_white_space_is_what_split_whitespace_splits_at() {
        for b in 0u8..128 {
            let s = format!("a{}b", b as char);
            let split = s.split_whitespace().count() == 2;
            assert_eq!(is_space(b), split, "byte {b}");
        }
    }

    #[test]
    fn chunks_cut_after_line_ends_and_cover_the_text() {
        let text = "vertex 0 0 0\n\n# c\nvertex 1 2 3\ntri 0 1 2\nsize 1 1";
        for n in 1..12 {
            let b = split(text.as_bytes(), n);
            assert_eq!((b[0], *b.last().unwrap()), (0, text.len()));
            for w in b.windows(2) {
                assert!(w[0] < w[1]);
                assert!(w[0] == 0 || text.as_bytes()[w[0] - 1] == b'\n');
            }
        }
    }

    #[test]
    fn fast_lines_runs_and_the_rest() {
        let text = "vertex 1 2.5 -3e2\n\nvertex 0 0 0\ntri 0 1 2\n  # x\n\ntri 0 1 1\ntri 0 -1 2\n\
                    vertex nan 0 0\nsize 4 4\r\n#camera 0 0 1 0 0 0 0 1 0 45\ntrinormal 3 4 5";
        let c = scan(text, 1).pop().unwrap();
        assert_eq!(c.vertices, [Vec3::new(1.0, 2.5, -300.0), Vec3::ZERO]);
        assert_eq!(
            c.tris,
            [
                Tri { corners: [0, 1, 2], line: 3 },
                Tri { corners: [0, 1, 1], line: 6 },
                Tri { corners: [3, 4, 5], line: 11 }
            ]
        );
        let kinds: Vec<_> = c
            .runs
            .iter()
            .map(|r| match *r {
                Run::Decoded { kind, count, line, max_index, .. } => {
                    format!("{kind:?}{count}@{line}<{max_index}")
                }
                Run::Other { start, end, line } => {
                    format!("{:?}@{line}", &text[start as usize..end as usize])
                }
            })
            .collect();
        assert_eq!(
            kinds,
            [
                "Vertex2@0<0",
                "Tri2@3<2",
                "\"tri 0 -1 2\"@7",
                "\"vertex nan 0 0\"@8",
                "\"size 4 4\\r\"@9",
                "\"#camera 0 0 1 0 0 0 0 1 0 45\"@10",
                "TriNormal1@11<5",
            ]
        );
        assert_eq!(c.newlines, 11);
        let Run::Decoded { start, line, .. } = c.runs[1] else { unreachable!() };
        assert_eq!(run_lines(text, start as usize, line, Kind::Tri, 2), [3, 6]);
    }

    #[test]
    fn numbers_are_read_as_the_standard_library_reads_them() {
        // Decimals of every shape around the fast path's limits, both signs.
        let mut tokens: Vec<String> = Vec::new();
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let digits = 1 + (x % 12) as usize;
            let mantissa = (x >> 8) % 10u64.pow(digits as u32);
            let mut s = format!("{mantissa:0digits$}");
            let point = ((x >> 40) % (digits as u64 + 2)) as usize;
            if point <= digits {
                s.insert(point, '.');
            }
            if x >> 63 == 1 {
                s.insert(0, '-');
            }
            tokens.push(s);
        }
        tokens.extend(
            [
                "16777216",
                "16777217",
                "0.16777217",
                "1.0000001",
                "0.0000000001",
                "1e5",
                ".",
                "-",
                "+.5",
                "5.",
                "1.2.3",
                "1e39",
                "1e-46",
                "inf",
                "-infinity",
                "NaN",
                "0x10",
                "1_0",
                "1e",
                "+-1",
            ]
            .map(str::to_string),
        );
        for t in &tokens {
            let std = t.parse::<f32>().ok().filter(|v| v.is_finite());
            let fast = float(t.as_bytes());
            assert_eq!(fast.map(f32::to_bits), std.map(f32::to_bits), "{t}");
        }
        for t in ["0", "007", "123456789", "4294967295", "4294967296", "+5", "-1", "1a", ""] {
            assert_eq!(index(t.as_bytes()), t.parse::<u32>().ok(), "{t}");
        }
    }
}

//! The first, parallel half of reading a scene: the text is cut at line ends into one chunk per
//! thread, and each chunk is scanned on its own into [`Scanned`] lines. The bulk of a big scene
//! (`vertex`, `vertexnormal`, `tri`, `trinormal` lines with well-formed numbers) is decoded here,
//! without a `String` per line or per token; every other line, and any of those four that is not
//! plainly well formed, is kept as a byte range for the serial half ([`super::parser`]), which
//! reads it exactly as the serial reader always has. So the stateful commands are applied in file
//! order, and every error and its line come out as a serial read gives them.
//!
//! Numbers are read by the standard library's `str::parse` (Eisel–Lemire since Rust 1.55,
//! Lemire, "Number parsing at a gigabyte per second", SPE 2021), so the parallel and the serial
//! halves agree on every number by construction.

/// What a scanned line asks for. Line numbers are 1-based within the chunk's first line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Op {
    /// `vertex x y z`, three finite numbers.
    Vertex([f32; 3]),
    /// `vertexnormal x y z nx ny nz`, six finite numbers.
    VertexNormal([f32; 6]),
    /// `tri a b c`, three indices that fit `u32`.
    Tri([u32; 3]),
    /// `trinormal a b c`.
    TriNormal([u32; 3]),
    /// Any other command line: bytes `start..end` of the whole text, read by the serial half.
    Other { start: u32, end: u32 },
}

/// One chunk's lines, in order, with what the serial half needs to place them in the file.
#[derive(Debug, Default)]
pub(super) struct Chunk {
    /// (line within the chunk, 0-based; what it says). Blank and comment lines are left out.
    pub ops: Vec<(u32, Op)>,
    /// Line ends (`\n`) in the chunk: the first line of the next chunk is this many lines on.
    pub newlines: u32,
}

/// Scene text smaller than this is scanned on one thread (a thread costs more than it saves).
pub(super) const MIN_PARALLEL_BYTES: usize = 1 << 20;

/// Scans `text` in `chunks` pieces of about equal size, cut after a `\n`, on as many threads.
/// `text` must be shorter than 4 GiB (scene files are at most 1 GiB).
pub(super) fn scan(text: &str, chunks: usize) -> Vec<Chunk> {
    let bounds = split(text.as_bytes(), chunks.max(1));
    if bounds.len() == 2 {
        return vec![scan_chunk(text, 0, text.len(), true)];
    }
    std::thread::scope(|s| {
        // A chunk whose thread cannot be started is scanned here, after the others started.
        let handles: Vec<_> = bounds
            .windows(2)
            .map(|w| {
                let (start, end) = (w[0], w[1]);
                let spawned = std::thread::Builder::new()
                    .name("rt-scan".to_string())
                    .spawn_scoped(s, move || scan_chunk(text, start, end, true));
                (start, end, spawned.ok())
            })
            .collect();
        handles
            .into_iter()
            .map(|(start, end, h)| match h {
                Some(h) => h.join().expect("scene scanner panicked"),
                None => scan_chunk(text, start, end, true),
            })
            .collect()
    })
}

/// Every line of `text` as [`Op::Other`], on one thread: the plain serial reader, kept as the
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

/// Scans `text[start..end]`; with `fast` off, every line is left to the serial half.
fn scan_chunk(text: &str, start: usize, end: usize, fast: bool) -> Chunk {
    let bytes = text.as_bytes();
    // Lines are at least 2 bytes with their `\n`; room reserved and not touched costs no memory.
    let mut chunk = Chunk { ops: Vec::with_capacity((end - start) / 8), newlines: 0 };
    let mut line = 0u32;
    let mut at = start;
    while at < end {
        let stop = bytes[at..end].iter().position(|&b| b == b'\n').map_or(end, |i| at + i);
        let op = if fast {
            scan_line(text, at, stop)
        } else {
            Some(Op::Other { start: at as u32, end: stop as u32 })
        };
        if let Some(op) = op {
            chunk.ops.push((line, op));
        }
        if stop < end {
            line += 1;
        }
        at = stop + 1;
    }
    chunk.newlines = line;
    chunk
}

/// Most tokens a fast-path line has (`vertexnormal` and its six numbers).
const MAX_TOKENS: usize = 7;

/// One line (`text[start..end]`, without its `\n`); `None` for a blank or comment line.
fn scan_line(text: &str, start: usize, end: usize) -> Option<Op> {
    let line = &text.as_bytes()[start..end];
    let other = Op::Other { start: start as u32, end: end as u32 };
    if !line.is_ascii() {
        // Unicode white space splits tokens too: the serial half knows it.
        return Some(other);
    }
    let mut tokens: [&str; MAX_TOKENS] = [""; MAX_TOKENS];
    let mut n = 0;
    let mut i = 0;
    while i < line.len() {
        if is_space(line[i]) {
            i += 1;
            continue;
        }
        let from = i;
        while i < line.len() && !is_space(line[i]) {
            i += 1;
        }
        if n == MAX_TOKENS {
            return Some(other);
        }
        // ASCII only, so every index is a character boundary.
        tokens[n] = &text[start + from..start + i];
        n += 1;
    }
    let tokens = &tokens[..n];
    let (&command, args) = tokens.split_first()?;
    if command.starts_with('#') {
        // `#camera` lines are camera positions the serial half records; other comments are not.
        let camera = command == "#camera" || (command == "#" && args.first() == Some(&"camera"));
        return camera.then_some(other);
    }
    let op = match command {
        "vertex" => floats(args).map(Op::Vertex),
        "vertexnormal" => floats(args).map(Op::VertexNormal),
        "tri" => indices(args).map(Op::Tri),
        "trinormal" => indices(args).map(Op::TriNormal),
        _ => None,
    };
    Some(op.unwrap_or(other))
}

/// Exactly `N` finite numbers, or `None` (the serial half then says what is wrong).
#[inline]
fn floats<const N: usize>(args: &[&str]) -> Option<[f32; N]> {
    let args: &[&str; N] = args.try_into().ok()?;
    let mut out = [0.0; N];
    for (v, t) in out.iter_mut().zip(args) {
        *v = t.parse::<f32>().ok().filter(|v| v.is_finite())?;
    }
    Some(out)
}

/// Exactly three indices that fit `u32`.
#[inline]
fn indices(args: &[&str]) -> Option<[u32; 3]> {
    let [a, b, c]: &[&str; 3] = args.try_into().ok()?;
    Some([a.parse().ok()?, b.parse().ok()?, c.parse().ok()?])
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
    fn fast_lines_and_the_rest() {
        let text = "vertex 1 2.5 -3e2\ntri 0 1 2\n  # x\n\ntri 0 -1 2\nvertex nan 0 0\nsize 4 4\r\n";
        let c = scan(text, 1);
        let ops: Vec<_> = c[0].ops.iter().map(|&(l, op)| (l, op)).collect();
        assert_eq!(ops[0], (0, Op::Vertex([1.0, 2.5, -300.0])));
        assert_eq!(ops[1], (1, Op::Tri([0, 1, 2])));
        assert!(matches!(ops[2], (4, Op::Other { .. })));
        assert!(matches!(ops[3], (5, Op::Other { .. })));
        let (6, Op::Other { start, end }) = ops[4] else { panic!("{:?}", ops[4]) };
        assert_eq!(&text[start as usize..end as usize], "size 4 4\r");
        assert_eq!(c[0].newlines, 7);
    }
}

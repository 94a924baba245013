//! Triangle meshes from Wavefront OBJ files, loaded with `tobj`: triangulated, one index per
//! corner, with the file's normals and texture coordinates where it has them for every vertex.
//!
//! Every model of a file is merged into one mesh (the `model` command makes one object of it);
//! materials (`mtllib`, `usemtl`) are ignored, as the scene's material applies. Elements without
//! a surface make no triangles: polylines (`l`) and faces of one or two corners.

use crate::util::fs::{human_bytes, read_regular};
use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};

/// Why a mesh could not be loaded.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The file is missing or unreadable; `reason` is the system's message.
    #[error("cannot read model {}: {reason}", .path.display())]
    Read { path: PathBuf, reason: String },
    /// `tobj` rejected the file (a bad number, a face index beyond the vertices, ...).
    #[error("cannot load model {}: {source}", .path.display())]
    Obj {
        path: PathBuf,
        #[source]
        source: tobj::LoadError,
    },
    /// A line of the file that tobj rejects, or that refers to elements the file lacks, found
    /// by `first_bad_line`; `line` counts from 1.
    #[error("{}:{line}: {message}", .path.display())]
    Line { path: PathBuf, line: u32, message: String },
    #[error("model {} has no triangles", .path.display())]
    Empty { path: PathBuf },
    /// A coordinate that is NaN or infinite.
    #[error("model {} has a vertex that is not finite", .path.display())]
    NotFinite { path: PathBuf },
    #[error("model {} has {count} triangles; the limit is {limit}", .path.display())]
    TooLarge { path: PathBuf, count: usize, limit: usize },
    /// Loading would need more memory than the budget leaves; counted from the file's `f`, `v`,
    /// `o` and `g` lines before anything is built.
    #[error(
        "model {} has {triangles} triangles and {vertices} vertices{}: loading it would need {}; \
         the memory budget leaves {} (see --max-memory)",
        .path.display(),
        if *.objects > 0 { format!(" in {} objects (o, g)", .objects) } else { String::new() },
        human_bytes(*.bytes),
        human_bytes(*.limit)
    )]
    OverBudget { path: PathBuf, triangles: u64, vertices: u64, objects: u64, bytes: u64, limit: u64 },
}

/// Bytes loading takes per triangle, at most: tobj's face lists (24 bytes a corner) and indices,
/// and the mesh's own corners.
pub const LOAD_BYTES_PER_TRIANGLE: u64 = 128;

/// Bytes loading takes per `v`, `vt` or `vn` line, at most: tobj's arrays (a vertex of each
/// kind per corner, at most) and the mesh's copies.
pub const LOAD_BYTES_PER_VERTEX: u64 = 64;

/// Bytes loading takes per corner of a face that gives texture coordinates or normals
/// (`f 1/2/3 …`), at most: each distinct triple of indices becomes a vertex of its own, in tobj's
/// arrays, its index map and the mesh (a million triangles of distinct triples took 310 MB at
/// peak, against 129 MB for a million triangles on three vertices).
pub const LOAD_BYTES_PER_SPLIT_CORNER: u64 = 128;

/// Bytes loading takes per object or group line (`o`, `g`) beyond its name, at most: tobj makes
/// a model of each, with its own arrays (a million one-triangle objects took 287–526 bytes each
/// more than the same triangles in one).
pub const LOAD_BYTES_PER_OBJECT: u64 = 1024;

/// Triangles (`f` lines with n corners make n − 2) and vertex lines (`v`, `vt`, `vn`) of OBJ
/// text, counted without building anything. Lines are split into words as tobj splits them, so
/// that the count bounds what it builds.
pub fn count(bytes: &[u8]) -> (u64, u64) {
    let counts = Counts::of(bytes);
    (counts.triangles, counts.vertices)
}

/// What loading OBJ text will build, counted from its lines ([`count`]).
#[derive(Clone, Copy, Debug, Default)]
struct Counts {
    triangles: u64,
    vertices: u64,
    /// Corners of faces that give texture coordinates or normals.
    split_corners: u64,
    /// Object and group lines, and the bytes of those lines (a bound on their names).
    objects: u64,
    object_bytes: u64,
    /// Whether there is a line element (`l`).
    polylines: bool,
    /// `vt` and `vn` lines, and whether some face corner has a `vt` or a `vn` index.
    texcoords: u64,
    normals: u64,
    texcoord_refs: bool,
    normal_refs: bool,
}

impl Counts {
    fn of(bytes: &[u8]) -> Counts {
        let mut counts = Counts::default();
        let ascii = plain_ascii(bytes);
        for line in bytes.split(|&b| b == b'\n') {
            let Some(words) = Words::of(line, ascii) else { continue };
            match words.first {
                b"f" => {
                    let corners = words.rest_count() as u64;
                    if corners >= 3 {
                        counts.triangles += corners - 2;
                        if words.rest.contains(&b'/') {
                            counts.split_corners += corners;
                            let (vt, vn) = index_kinds(words.rest);
                            counts.texcoord_refs |= vt;
                            counts.normal_refs |= vn;
                        }
                    }
                }
                b"v" => counts.vertices += 1,
                b"vt" => {
                    counts.vertices += 1;
                    counts.texcoords += 1;
                }
                b"vn" => {
                    counts.vertices += 1;
                    counts.normals += 1;
                }
                b"o" | b"g" => {
                    counts.objects += 1;
                    counts.object_bytes += line.len() as u64;
                }
                b"l" => counts.polylines = true,
                _ => {}
            }
        }
        counts
    }

    /// Bytes loading takes, at most, for text of `len` bytes.
    fn bytes(&self, len: usize) -> u64 {
        self.triangles
            .saturating_mul(LOAD_BYTES_PER_TRIANGLE)
            .saturating_add(self.vertices.saturating_mul(LOAD_BYTES_PER_VERTEX))
            .saturating_add(self.split_corners.saturating_mul(LOAD_BYTES_PER_SPLIT_CORNER))
            .saturating_add(self.objects.saturating_mul(LOAD_BYTES_PER_OBJECT))
            .saturating_add(self.object_bytes)
            .saturating_add(if self.polylines { len as u64 } else { 0 })
    }
}

/// Whether the corners of a face line (after `f`) have `vt` indices and `vn` indices: some
/// character other than white space or `/` after a corner's first and second `/`.
fn index_kinds(rest: &[u8]) -> (bool, bool) {
    let (mut vt, mut vn, mut slashes) = (false, false, 0);
    for &b in rest {
        match b {
            b'/' => slashes += 1,
            b if b.is_ascii_whitespace() => slashes = 0,
            _ => match slashes {
                1 => vt = true,
                2 => vn = true,
                _ => {}
            },
        }
    }
    (vt, vn)
}

/// Whether `text` is ASCII without a vertical tab, so that its white space is what
/// `u8::is_ascii_whitespace` says (the scanned meshes: checked once per file).
fn plain_ascii(text: &[u8]) -> bool {
    text.is_ascii() && !text.contains(&0x0b)
}

/// One OBJ line split into words as tobj splits it (`str::split_whitespace`: Unicode white
/// space, such as a vertical tab or a no-break space, separates words too).
struct Words<'a> {
    /// The byte offset of the first word, the first word, and what follows it.
    start: usize,
    first: &'a [u8],
    rest: &'a [u8],
    /// Whether the line is [`plain_ascii`].
    ascii: bool,
}

impl<'a> Words<'a> {
    /// `None` for a line that is not UTF-8, at which tobj stops with an error. `ascii`: the
    /// line is known to be [`plain_ascii`].
    fn of(line: &'a [u8], ascii: bool) -> Option<Words<'a>> {
        let ascii = ascii || plain_ascii(line);
        let (start, end) = if ascii {
            let start = line.iter().position(|b| !b.is_ascii_whitespace()).unwrap_or(line.len());
            let len =
                line[start..].iter().position(|b| b.is_ascii_whitespace()).unwrap_or(line.len() - start);
            (start, start + len)
        } else {
            let text = std::str::from_utf8(line).ok()?;
            let start = text.find(|c: char| !c.is_whitespace()).unwrap_or(text.len());
            let len = text[start..].find(char::is_whitespace).unwrap_or(text.len() - start);
            (start, start + len)
        };
        Some(Words { start, first: &line[start..end], rest: &line[end..], ascii })
    }

    /// The words after the first (as text: `of` checked that a line that is not
    /// [`plain_ascii`] is UTF-8).
    fn rest_words(&self) -> Vec<&'a str> {
        std::str::from_utf8(self.rest).map_or(Vec::new(), |text| text.split_whitespace().collect())
    }

    /// The number of words after the first.
    fn rest_count(&self) -> usize {
        if self.ascii {
            self.rest.split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty()).count()
        } else {
            // `of` checked that the line is UTF-8 and cut it at a character.
            std::str::from_utf8(self.rest).map_or(0, |text| text.split_whitespace().count())
        }
    }
}

/// The first line of OBJ text that tobj rejects or that refers to elements the file does not
/// have, with what is wrong: a line that is not UTF-8; a `v` or `vn` without three numbers, a
/// `vt` without one, or a coordinate beyond `f32`; a face corner not of the form `v`, `v/vt`,
/// `v//vn` or `v/vt/vn`, or an index that is 0 or beyond the elements of its kind (negative
/// indices count back from the last element before the face). Only run where something is
/// known to be wrong, or for faces with `vt` or `vn` indices in a file without those lines
/// (which tobj ignores): a pass over the file.
fn first_bad_line(bytes: &[u8], counts: &Counts) -> Option<(u32, String)> {
    let ascii = plain_ascii(bytes);
    let mut seen = [0u64; 3];
    let totals = [counts.vertices - counts.texcoords - counts.normals, counts.texcoords, counts.normals];
    const KINDS: [(&str, &str); 3] = [("vertex", "v"), ("texture coordinate", "vt"), ("normal", "vn")];
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let n = u32::try_from(n + 1).unwrap_or(u32::MAX);
        let Some(words) = Words::of(line, ascii) else {
            return Some((n, "the line is not UTF-8 text (an OBJ file is text)".to_string()));
        };
        let numbers = |least: usize, what: &str| -> Option<String> {
            let rest = words.rest_words();
            if rest.len() < least {
                return Some(format!(
                    "`{}` needs {what}, found {}",
                    String::from_utf8_lossy(words.first),
                    rest.len()
                ));
            }
            for w in rest {
                match w.parse::<f32>() {
                    Ok(x) if x.is_finite() => {}
                    Ok(_) if w.parse::<f64>().is_ok_and(f64::is_finite) => {
                        return Some(format!("`{w}` is beyond the range of f32 (about ±3.4e38)"));
                    }
                    Ok(_) => return Some(format!("`{w}` is not a finite number")),
                    Err(_) => return Some(format!("`{w}` is not a number")),
                }
            }
            None
        };
        let kind = match words.first {
            b"v" => Some((0, numbers(3, "3 numbers (x y z)"))),
            b"vt" => Some((1, numbers(1, "a number (u [v])"))),
            b"vn" => Some((2, numbers(3, "3 numbers (x y z)"))),
            _ => None,
        };
        if let Some((k, bad)) = kind {
            if let Some(message) = bad {
                return Some((n, message));
            }
            seen[k] += 1;
            continue;
        }
        if words.first != b"f" {
            continue;
        }
        for corner in words.rest_words() {
            let parts: Vec<&str> = corner.split('/').collect();
            let form = parts.len() <= 3 && !parts[0].is_empty() && parts.get(2).is_none_or(|p| !p.is_empty());
            if !form {
                return Some((
                    n,
                    format!("face corner `{corner}` is not of the form v, v/vt, v//vn or v/vt/vn"),
                ));
            }
            for (k, part) in parts.iter().enumerate() {
                if part.is_empty() {
                    continue;
                }
                let (what, element) = KINDS[k];
                let Ok(index) = part.parse::<i64>() else {
                    return Some((
                        n,
                        format!("face corner `{corner}`: {what} index `{part}` is not an integer"),
                    ));
                };
                // Positive indices refer to the whole file, as tobj reads them; negative ones
                // back from the last element so far.
                let (within, count) = match index {
                    0 => {
                        return Some((
                            n,
                            format!("face corner `{corner}`: {what} index 0 (OBJ indices count from 1)"),
                        ));
                    }
                    i if i > 0 => (i.unsigned_abs() <= totals[k], totals[k]),
                    i => (i.unsigned_abs() <= seen[k], seen[k]),
                };
                if !within {
                    let lines = if count == 1 { "line" } else { "lines" };
                    let before = if index < 0 { " before it" } else { "" };
                    return Some((
                        n,
                        format!(
                            "face corner `{corner}`: {what} index {index} is out of range: the file has {count} `{element}` {lines}{before}"
                        ),
                    ));
                }
            }
        }
    }
    None
}

/// `bytes` with every line element (`l`, a polyline, which has no surface) turned into a
/// comment, copied only if there is one (the copy is in the memory budget): tobj reads `l`
/// lines as faces and would fill each polyline as a polygon.
fn without_polylines(bytes: &[u8]) -> std::borrow::Cow<'_, [u8]> {
    let mut out = std::borrow::Cow::Borrowed(bytes);
    let (mut at, ascii) = (0, plain_ascii(bytes));
    for line in bytes.split(|&b| b == b'\n') {
        if let Some(Words { start, first: b"l", .. }) = Words::of(line, ascii) {
            out.to_mut()[at + start] = b'#';
        }
        at += line.len() + 1;
    }
    out
}

/// An indexed triangle mesh in object space.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    /// One normal per position, if the file gives one for every corner.
    pub normals: Option<Vec<Vec3>>,
    /// One texture coordinate per position, if the file gives one for every corner.
    pub uvs: Option<Vec<Vec2>>,
    /// Counter-clockwise corners, indices into `positions` (all checked in range).
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Loads an OBJ file; `max_triangles` bounds its size.
    pub fn load(path: &Path, max_triangles: usize) -> Result<Mesh, ModelError> {
        Mesh::load_within(path, max_triangles, u64::MAX)
    }

    /// Loads an OBJ file within `max_triangles` and `max_bytes` of memory (the file's own bytes
    /// included), both checked from a count of its lines before anything is built.
    pub fn load_within(path: &Path, max_triangles: usize, max_bytes: u64) -> Result<Mesh, ModelError> {
        let bytes = read_regular(path)
            .map_err(|e| ModelError::Read { path: path.to_path_buf(), reason: e.to_string() })?;
        Mesh::parse_within(&bytes, path, max_triangles, max_bytes.saturating_sub(bytes.len() as u64))
    }

    /// Parses OBJ text; `path` names it in errors.
    pub fn parse(bytes: &[u8], path: &Path, max_triangles: usize) -> Result<Mesh, ModelError> {
        Mesh::parse_within(bytes, path, max_triangles, u64::MAX)
    }

    /// [`Mesh::parse`] within `max_bytes` of memory.
    pub fn parse_within(
        bytes: &[u8],
        path: &Path,
        max_triangles: usize,
        max_bytes: u64,
    ) -> Result<Mesh, ModelError> {
        let counts = Counts::of(bytes);
        let Counts { triangles, vertices, objects, polylines, .. } = counts;
        if triangles > max_triangles as u64 {
            let count = usize::try_from(triangles).unwrap_or(usize::MAX);
            return Err(ModelError::TooLarge { path: path.to_path_buf(), count, limit: max_triangles });
        }
        let need = counts.bytes(bytes.len());
        if need > max_bytes {
            let path = path.to_path_buf();
            let limit = max_bytes;
            return Err(ModelError::OverBudget { path, triangles, vertices, objects, bytes: need, limit });
        }
        // tobj ignores `vt` and `vn` indices in a file without such lines.
        let at_line = |source: ModelError| match first_bad_line(bytes, &counts) {
            Some((line, message)) => ModelError::Line { path: path.to_path_buf(), line, message },
            None => source,
        };
        if (counts.texcoord_refs && counts.texcoords == 0) || (counts.normal_refs && counts.normals == 0) {
            if let Some((line, message)) = first_bad_line(bytes, &counts) {
                return Err(ModelError::Line { path: path.to_path_buf(), line, message });
            }
        }
        let bytes = if polylines { without_polylines(bytes) } else { std::borrow::Cow::Borrowed(bytes) };
        // A face of one or two corners (a point or a line) makes no triangle.
        let options = tobj::LoadOptions {
            single_index: true,
            triangulate: true,
            ignore_points: true,
            ignore_lines: true,
        };
        let mut reader = std::io::BufReader::new(&*bytes);
        // Materials are the scene's: never open an .mtl file.
        let (models, _) = tobj::load_obj_buf(&mut reader, &options, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|source| at_line(ModelError::Obj { path: path.to_path_buf(), source }))?;
        let mut mesh = Mesh { positions: Vec::new(), normals: None, uvs: None, triangles: Vec::new() };
        let total: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
        if total > max_triangles {
            return Err(ModelError::TooLarge {
                path: path.to_path_buf(),
                count: total,
                limit: max_triangles,
            });
        }
        let mut normals = Vec::new();
        let mut uvs = Vec::new();
        let (mut all_normals, mut all_uvs) = (true, true);
        for model in &models {
            let m = &model.mesh;
            let base = mesh.positions.len() as u32;
            let count = m.positions.len() / 3;
            mesh.positions.extend(m.positions.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])));
            all_normals &= m.normals.len() == 3 * count;
            all_uvs &= m.texcoords.len() == 2 * count;
            if all_normals {
                normals.extend(m.normals.chunks_exact(3).map(|n| Vec3::new(n[0], n[1], n[2])));
            }
            if all_uvs {
                uvs.extend(m.texcoords.chunks_exact(2).map(|t| Vec2::new(t[0], t[1])));
            }
            for t in m.indices.chunks_exact(3) {
                if t.iter().any(|&i| i as usize >= count) {
                    return Err(at_line(ModelError::Obj {
                        path: path.to_path_buf(),
                        source: tobj::LoadError::FaceVertexOutOfBounds,
                    }));
                }
                mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
        if mesh.triangles.is_empty() {
            return Err(ModelError::Empty { path: path.to_path_buf() });
        }
        if !mesh.positions.iter().all(|p| p.is_finite()) {
            return Err(at_line(ModelError::NotFinite { path: path.to_path_buf() }));
        }
        mesh.normals = (all_normals && normals.iter().all(|n| n.is_finite())).then_some(normals);
        mesh.uvs = (all_uvs && uvs.iter().all(|t| t.is_finite())).then_some(uvs);
        Ok(mesh)
    }

    /// Bytes the mesh takes.
    pub fn bytes(&self) -> u64 {
        let per_vertex = 12 + self.normals.as_ref().map_or(0, |_| 12) + self.uvs.as_ref().map_or(0, |_| 8);
        (self.positions.len() * per_vertex + self.triangles.len() * 12) as u64
    }

    /// The smallest and largest coordinates of the vertices the triangles use.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in &self.triangles {
            for &i in t {
                lo = lo.min(self.positions[i as usize]);
                hi = hi.max(self.positions[i as usize]);
            }
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
                        vn 0 0 1\nf 1/1/1 2/2/1 3/3/1 4/4/1\n";

    #[test]
    fn a_quad_is_two_triangles_with_normals_and_uvs() {
        let mesh = Mesh::parse(QUAD.as_bytes(), Path::new("quad.obj"), 100).unwrap();
        assert_eq!(mesh.triangles.len(), 2);
        assert_eq!(mesh.bounds(), (Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
        assert!(mesh.normals.as_ref().unwrap().iter().all(|&n| n == Vec3::Z));
        assert_eq!(mesh.uvs.as_ref().unwrap().len(), mesh.positions.len());
    }

    #[test]
    fn missing_normals_and_uvs_are_none() {
        let mesh = Mesh::parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", Path::new("t.obj"), 100).unwrap();
        assert_eq!((mesh.normals, mesh.uvs), (None, None));
    }

    #[test]
    fn polylines_points_and_two_corner_faces_make_no_triangles() {
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nl 1 2 3 4\n  l 4 3 2\nf 1 2\nf 3\nl 1 2\nf 1 2 3\n";
        let mesh = Mesh::parse(obj.as_bytes(), Path::new("t.obj"), 100).unwrap();
        assert_eq!(mesh.triangles, [[0, 1, 2]]);
        let lines_only = "v 0 0 0\nv 1 0 0\nv 1 1 0\nl 1 2 3 1\n";
        let e = Mesh::parse(lines_only.as_bytes(), Path::new("l.obj"), 100).unwrap_err();
        assert_eq!(e, ModelError::Empty { path: "l.obj".into() });
    }

    #[test]
    fn a_face_split_by_unicode_white_space_counts_toward_the_budget() {
        // tobj splits words at any Unicode white space; the count before loading must too.
        for space in ["\u{a0}", "\u{2003}", "\u{b}"] {
            let corners: Vec<String> = (0..1000).map(|i| (i % 4 + 1).to_string()).collect();
            let obj = format!("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n{space}f{space}{}\n", corners.join(space));
            assert_eq!(count(obj.as_bytes()), (998, 4));
            let budget = 998 * LOAD_BYTES_PER_TRIANGLE + 4 * LOAD_BYTES_PER_VERTEX;
            let e = Mesh::parse_within(obj.as_bytes(), Path::new("u.obj"), 10_000, budget - 1).unwrap_err();
            assert!(matches!(e, ModelError::OverBudget { triangles: 998, vertices: 4, .. }), "{e}");
            let mesh = Mesh::parse_within(obj.as_bytes(), Path::new("u.obj"), 10_000, budget).unwrap();
            assert_eq!(mesh.triangles.len(), 998);
        }
    }

    #[test]
    fn objects_count_toward_the_budget() {
        // tobj makes a model, with arrays of its own, of every object or group.
        let mut obj = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
        for k in 0..1000 {
            obj += &format!("{} part{k}\nf 1 2 3\n", ["o", "g"][k % 2]);
        }
        let counts = Counts::of(obj.as_bytes());
        assert_eq!((counts.triangles, counts.vertices, counts.objects), (1000, 3, 1000));
        let names = obj.lines().filter(|l| l.starts_with(['o', 'g'])).map(str::len).sum::<usize>() as u64;
        let need =
            1000 * (LOAD_BYTES_PER_TRIANGLE + LOAD_BYTES_PER_OBJECT) + 3 * LOAD_BYTES_PER_VERTEX + names;
        assert_eq!(counts.bytes(obj.len()), need);
        let e = Mesh::parse_within(obj.as_bytes(), Path::new("o.obj"), 10_000, need - 1).unwrap_err();
        assert!(
            e.to_string().starts_with("model o.obj has 1000 triangles and 3 vertices in 1000 objects (o, g)"),
            "{e}"
        );
        assert_eq!(
            Mesh::parse_within(obj.as_bytes(), Path::new("o.obj"), 10_000, need).unwrap().triangles.len(),
            1000
        );
    }

    #[test]
    fn corners_with_their_own_uvs_or_normals_count_toward_the_budget() {
        // Each distinct `v/vt/vn` triple is a vertex of its own, so those corners are counted.
        let mut obj = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvn 0 0 1\n");
        for k in 0..500 {
            obj += &format!("f 1/{}/1 2/1/1 3/2/1\nf 1//1 2//1 3//1 1//1\nf 1 2 3\n", k % 2 + 1);
        }
        let counts = Counts::of(obj.as_bytes());
        assert_eq!((counts.triangles, counts.vertices, counts.split_corners), (2000, 6, 3500));
        let need =
            2000 * LOAD_BYTES_PER_TRIANGLE + 6 * LOAD_BYTES_PER_VERTEX + 3500 * LOAD_BYTES_PER_SPLIT_CORNER;
        assert_eq!(counts.bytes(obj.len()), need);
        let e = Mesh::parse_within(obj.as_bytes(), Path::new("s.obj"), 10_000, need - 1).unwrap_err();
        assert!(matches!(e, ModelError::OverBudget { triangles: 2000, vertices: 6, .. }), "{e}");
        assert_eq!(
            Mesh::parse_within(obj.as_bytes(), Path::new("s.obj"), 10_000, need).unwrap().triangles.len(),
            2000
        );
    }

    #[test]
    fn bad_index_and_size_are_errors() {
        let e = Mesh::parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", Path::new("t.obj"), 100).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.obj:4: face corner `9`: vertex index 9 is out of range: the file has 3 `v` lines"
        );
        let e = Mesh::parse(QUAD.as_bytes(), Path::new("quad.obj"), 1).unwrap_err();
        assert!(matches!(e, ModelError::TooLarge { count: 2, limit: 1, .. }), "{e}");
    }
}

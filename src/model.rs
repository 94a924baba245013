//! Triangle meshes from Wavefront OBJ files, loaded with `tobj`: triangulated, one index per
//! corner, with the file's normals and texture coordinates where it has them for every vertex.
//!
//! Every model of a file is merged into one mesh (the `model` command makes one object of it);
//! materials (`mtllib`, `usemtl`) are ignored, as the scene's material applies.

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
    #[error("model {} has no triangles", .path.display())]
    Empty { path: PathBuf },
    /// A coordinate that is NaN or infinite.
    #[error("model {} has a vertex that is not finite", .path.display())]
    NotFinite { path: PathBuf },
    #[error("model {} has {count} triangles; the limit is {limit}", .path.display())]
    TooLarge { path: PathBuf, count: usize, limit: usize },
    /// Loading would need more memory than the budget leaves; counted from the file's `f` and
    /// `v` lines before anything is built.
    #[error(
        "model {} has {triangles} triangles and {vertices} vertices: loading it would need {}; the \
         memory budget leaves {} (see --max-memory)",
        .path.display(),
        human_bytes(*.bytes),
        human_bytes(*.limit)
    )]
    OverBudget { path: PathBuf, triangles: u64, vertices: u64, bytes: u64, limit: u64 },
}

/// Bytes loading takes per triangle, at most: tobj's face lists (24 bytes a corner) and indices,
/// and the mesh's own corners.
pub const LOAD_BYTES_PER_TRIANGLE: u64 = 128;

/// Bytes loading takes per `v`, `vt` or `vn` line, at most: tobj's arrays (a vertex of each
/// kind per corner, at most) and the mesh's copies.
pub const LOAD_BYTES_PER_VERTEX: u64 = 64;

/// Triangles (`f` lines with n corners make n − 2) and vertex lines (`v`, `vt`, `vn`) of OBJ
/// text, counted without building anything.
pub fn count(bytes: &[u8]) -> (u64, u64) {
    let (mut triangles, mut vertices) = (0u64, 0u64);
    for line in bytes.split(|&b| b == b'\n') {
        let mut words = line.split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty());
        match words.next() {
            Some(b"f") => triangles += (words.count() as u64).saturating_sub(2),
            Some(b"v" | b"vt" | b"vn") => vertices += 1,
            _ => {}
        }
    }
    (triangles, vertices)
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
        let (triangles, vertices) = count(bytes);
        if triangles > max_triangles as u64 {
            let count = usize::try_from(triangles).unwrap_or(usize::MAX);
            return Err(ModelError::TooLarge { path: path.to_path_buf(), count, limit: max_triangles });
        }
        let need = triangles
            .saturating_mul(LOAD_BYTES_PER_TRIANGLE)
            .saturating_add(vertices.saturating_mul(LOAD_BYTES_PER_VERTEX));
        if need > max_bytes {
            let path = path.to_path_buf();
            return Err(ModelError::OverBudget { path, triangles, vertices, bytes: need, limit: max_bytes });
        }
        let options = tobj::LoadOptions { single_index: true, triangulate: true, ..Default::default() };
        let mut reader = std::io::BufReader::new(bytes);
        // Materials are the scene's: never open an .mtl file.
        let (models, _) = tobj::load_obj_buf(&mut reader, &options, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|source| ModelError::Obj { path: path.to_path_buf(), source })?;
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
                    return Err(ModelError::Obj {
                        path: path.to_path_buf(),
                        source: tobj::LoadError::FaceVertexOutOfBounds,
                    });
                }
                mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
        if mesh.triangles.is_empty() {
            return Err(ModelError::Empty { path: path.to_path_buf() });
        }
        if !mesh.positions.iter().all(|p| p.is_finite()) {
            return Err(ModelError::NotFinite { path: path.to_path_buf() });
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
    fn bad_index_and_size_are_errors() {
        let e = Mesh::parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", Path::new("t.obj"), 100).unwrap_err();
        assert!(e.to_string().contains("t.obj") && e.to_string().contains("out of bounds"), "{e}");
        let e = Mesh::parse(QUAD.as_bytes(), Path::new("quad.obj"), 1).unwrap_err();
        assert!(matches!(e, ModelError::TooLarge { count: 2, limit: 1, .. }), "{e}");
    }
}

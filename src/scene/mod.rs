//! The scene description: text → [`SceneDesc`], a typed, untransformed record of what the file says.
//!
//! Geometry is kept in object space with the index of the matrix that was current when it was
//! declared (`world_from_object`); the compiler applies the transforms. Every item keeps the line it
//! came from, so later stages can still point at the file.

mod encoding;
mod error;
mod parser;
mod scan;

pub use error::{
    MAX_ECHO_CHARS, MAX_ERRORS, SceneError, SceneErrorKind, SceneErrors, Span, echo, echo_controls,
};
pub use parser::{
    BYTES_PER_PRIMITIVE, Chunks, Limits, check_camera, parse_bytes, parse_bytes_digesting, parse_bytes_with,
    parse_chunked, parse_file, parse_file_with, parse_str, parse_str_with,
};

use crate::model::Mesh;
use crate::texture::Texture;
use glam::{DMat4, DVec3, Vec3};
use std::path::PathBuf;

/// Default recursion depth of the course format: a ray tree of 5 levels (the primary ray and up to 4
/// mirror bounces).
pub const DEFAULT_MAX_DEPTH: u32 = 5;

/// The camera as written: `camera eye center up fovy`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraDesc {
    pub eye: Vec3,
    pub center: Vec3,
    pub up: Vec3,
    /// Vertical field of view in degrees, in (0, 180).
    pub fovy_deg: f32,
}

/// A camera position of the file: a `camera` line, or a comment line `#camera` followed by the
/// same ten numbers (the course files list their other camera positions that way: scene1.test
/// says "This file has 4 camera positions"). `--camera N` picks the N-th of them in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraLine {
    pub camera: CameraDesc,
    pub line: u32,
    /// A `#camera` comment, not a command.
    pub commented: bool,
    /// Why a commented camera cannot be used (the same checks as a `camera` command), if so.
    pub invalid: Option<String>,
}

/// Surface properties current when a primitive was declared. Colours are linear RGB in [0, ∞).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub ambient: Vec3,
    pub diffuse: Vec3,
    pub specular: Vec3,
    pub emission: Vec3,
    /// Blinn-Phong exponent (`shininess`).
    pub shininess: f32,
}

impl Default for Material {
    /// The course defaults: ambient 0.2, everything else 0.
    fn default() -> Self {
        Material {
            ambient: Vec3::splat(0.2),
            diffuse: Vec3::ZERO,
            specular: Vec3::ZERO,
            emission: Vec3::ZERO,
            shininess: 0.0,
        }
    }
}

/// What the format's extension adds to a material: how much light passes through a surface and
/// how it bends. Current when a primitive is declared, like [`Material`]; `optics[i]` of a
/// [`SceneDesc`] goes with `materials[i]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Optics {
    /// `translucency t`: the share of light that passes through, in [0, 1]; the course's terms
    /// are weighted by `1 - t`.
    pub translucency: f32,
    /// `dielectric n`: the index of refraction of the passing light; 0 (the default) lets it pass
    /// straight on.
    pub ior: f32,
}

impl Default for Optics {
    /// Opaque: nothing passes through.
    fn default() -> Self {
        Optics { translucency: 0.0, ior: 0.0 }
    }
}

impl Optics {
    /// Whether the surface is plain course material.
    pub fn is_opaque(&self) -> bool {
        self.translucency == 0.0
    }
}

/// Default number of shadow samples of an area light (`areasamples`, `--area-samples`).
pub const DEFAULT_AREA_SAMPLES: u32 = 16;

/// `area x y z radius [r g b]`: a spherical light, world space, with the `attenuation` current
/// then. The 4-parameter form is a white light (colour 1 1 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AreaLightDesc {
    /// World space, in `f64` (the compiler stores it relative to the camera).
    pub center: DVec3,
    pub radius: f32,
    pub color: Vec3,
    pub attenuation: Vec3,
    pub line: u32,
}

/// `model texture mesh`: a loaded OBJ mesh placed under a transform and material, textured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelDesc {
    /// Index into [`SceneDesc::meshes`] (a file used twice is loaded once).
    pub mesh: u32,
    /// Index into [`SceneDesc::textures`].
    pub texture: u32,
    pub transform: u32,
    pub material: u32,
    pub object: u32,
    pub line: u32,
}

/// A triangle in object space: three corners of [`SceneDesc::vertices`] (`tri`), or of
/// [`SceneDesc::vertex_normals`] when `smooth` (`trinormal`). 32 bytes, where the vertices
/// themselves would take 36 (and their normals 40 more).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TriangleDesc {
    pub corners: [u32; 3],
    pub smooth: bool,
    /// Index into [`SceneDesc::transforms`].
    pub transform: u32,
    /// Index into [`SceneDesc::materials`].
    pub material: u32,
    /// Index into [`SceneDesc::objects`].
    pub object: u32,
    pub line: u32,
}

/// A sphere in object space; under a non-uniform transform it is an ellipsoid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereDesc {
    pub center: Vec3,
    pub radius: f32,
    pub transform: u32,
    pub material: u32,
    pub object: u32,
    pub line: u32,
}

/// A light source. Positions and directions are in world space (transformed by the matrix current
/// at the declaration, which is the identity in every course scene).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightDesc {
    /// `directional x y z r g b`: `direction` points toward the light (not normalised yet).
    Directional { direction: Vec3, color: Vec3 },
    /// `point x y z r g b` with the `attenuation` (constant, linear, quadratic) current then.
    /// `position` is in world space, in `f64` (the compiler stores it relative to the camera).
    Point { position: DVec3, color: Vec3, attenuation: Vec3 },
}

/// An object: the primitives declared under one transform between push/pop (or one sphere, or one
/// model). The packet engine bounds each object with a sphere.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObjectDesc {
    pub transform: u32,
    pub first_line: u32,
}

/// The whole scene file, typed and checked, geometry still in object space.
#[derive(Clone, Debug)]
pub struct SceneDesc {
    /// The scene file (or a name given to a string scene).
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Depth of the ray tree, counting the primary ray: 1 means no reflection rays.
    pub max_depth: u32,
    /// The line of the `maxdepth` command (0 if the scene has none), for messages.
    pub max_depth_line: u32,
    /// `output` as written, relative to the scene file's folder, with its line.
    pub output: Option<(String, u32)>,
    pub camera: CameraDesc,
    /// Every camera position of the file in file order, `camera` lines and `#camera` comments
    /// (see [`CameraLine`]); `camera` is the last `camera` line among them.
    pub cameras: Vec<CameraLine>,
    /// `vertex` positions in object space, in file order (a bad `vertex` line holds 0 0 0).
    pub vertices: Vec<Vec3>,
    /// `vertexnormal` positions and normals in object space, in file order.
    pub vertex_normals: Vec<(Vec3, Vec3)>,
    /// `world_from_object` matrices, composed in `f64` from the file's numbers read as `f64`;
    /// index 0 is the identity.
    pub transforms: Vec<DMat4>,
    pub materials: Vec<Material>,
    pub objects: Vec<ObjectDesc>,
    pub triangles: Vec<TriangleDesc>,
    pub spheres: Vec<SphereDesc>,
    pub lights: Vec<LightDesc>,
    /// Extension: the optics of each material (same indices as `materials`).
    pub optics: Vec<Optics>,
    /// Extension: spherical lights, in declaration order (after `lights` when shading).
    pub area_lights: Vec<AreaLightDesc>,
    /// Extension: `areasamples n` with its line, if given.
    pub area_samples: Option<(u32, u32)>,
    /// Extension: OBJ meshes and images, each loaded once, and the models that place them.
    pub meshes: Vec<Mesh>,
    pub textures: Vec<Texture>,
    pub models: Vec<ModelDesc>,
    /// Every file the scene was read from, each once: the scene file first (when it was read from
    /// a file), then the meshes and textures in the order they were loaded.
    pub inputs: Vec<InputFile>,
}

/// A file a scene read, with a digest of the bytes read ([`crate::util::hash::digest`]), so that
/// partial images of one render can be told from those rendered after a file changed.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InputFile {
    /// The name as the scene gives it (relative to the scene's folder), or the scene file's name.
    pub name: String,
    pub bytes: u64,
    /// The digest as 16 hexadecimal digits; empty when the parse took none
    /// ([`parse_bytes_digesting`]).
    pub digest: String,
}

impl InputFile {
    pub fn new(name: &str, bytes: &[u8]) -> InputFile {
        let digest = format!("{:016x}", crate::util::hash::digest(bytes));
        InputFile { name: name.to_string(), bytes: bytes.len() as u64, digest }
    }

    /// A file of `bytes` bytes read without a digest (the digest is empty).
    pub fn undigested(name: &str, bytes: usize) -> InputFile {
        InputFile { name: name.to_string(), bytes: bytes as u64, digest: String::new() }
    }
}

impl SceneDesc {
    /// Primitives the compiled scene will hold: triangles (the scene's own and every model's)
    /// and spheres.
    pub fn primitive_count(&self) -> usize {
        let model_triangles: usize =
            self.models.iter().map(|m| self.meshes[m.mesh as usize].triangles.len()).sum();
        self.triangles.len() + model_triangles + self.spheres.len()
    }

    /// The object-space corners of a triangle.
    #[inline]
    pub fn triangle_vertices(&self, t: &TriangleDesc) -> [Vec3; 3] {
        if t.smooth {
            t.corners.map(|i| self.vertex_normals[i as usize].0)
        } else {
            t.corners.map(|i| self.vertices[i as usize])
        }
    }

    /// The object-space vertex normals of a `trinormal` triangle, `None` for a `tri`.
    #[inline]
    pub fn triangle_normals(&self, t: &TriangleDesc) -> Option<[Vec3; 3]> {
        t.smooth.then(|| t.corners.map(|i| self.vertex_normals[i as usize].1))
    }
}

//! The reader of the `.test` format: one command per line, parameters split on any white space,
//! `#` comment lines, blank lines and `\r` ignored.
//!
//! The reader never stops at the first error: it reports every bad line it finds, each with the
//! file, the line, the command and what was expected, and checks limits before anything is
//! allocated from a number in the file.

use super::error::{SceneError, SceneErrorKind, SceneErrors, Span};
use super::{
    AreaLightDesc, CameraDesc, CameraLine, DEFAULT_MAX_DEPTH, LightDesc, Material, ModelDesc, ObjectDesc,
    Optics, SceneDesc, SphereDesc, TriangleDesc,
};
use crate::model::Mesh;
use crate::texture::Texture;
use crate::util::fs::{human_bytes, open_regular, read_regular};
use glam::{DVec3, Mat4, Vec3};
use std::collections::HashMap;
use std::num::IntErrorKind;
use std::path::{Path, PathBuf};

/// Bounds checked before anything is allocated from a number in the file.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Largest image, in pixels.
    pub max_pixels: u64,
    /// Largest `maxdepth`.
    pub max_depth: u32,
    /// Largest number of vertices plus vertex normals; also the most triangles all `model`s
    /// may hold together.
    pub max_vertices: u64,
    /// Largest `areasamples`.
    pub max_area_samples: u32,
    /// Most `tri`, `trinormal` and `sphere` primitives together.
    pub max_primitives: u64,
}

/// Bytes a render holds per pixel: an f32 RGB accumulator and the 8-bit image.
pub const BYTES_PER_PIXEL: u64 = 12 + 3;

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_pixels: 1 << 28,
            max_depth: 64,
            max_vertices: 1 << 28,
            max_area_samples: 1 << 16,
            max_primitives: 1 << 28,
        }
    }
}

/// Reads and parses a scene file (a regular file only: see [`open_regular`]).
pub fn parse_file(path: &Path, limits: &Limits) -> std::result::Result<SceneDesc, SceneErrors> {
    let bytes = read_regular(path).map_err(|source| SceneErrors::Io { path: path.to_path_buf(), source })?;
    let text = String::from_utf8_lossy(&bytes);
    parse_str(&text, path, limits)
}

/// Parses scene text; `path` names it in errors and anchors relative paths.
pub fn parse_str(text: &str, path: &Path, limits: &Limits) -> std::result::Result<SceneDesc, SceneErrors> {
    let mut parser = Parser::new(path, *limits);
    // A byte order mark, as some Windows editors write, is not part of the first command.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (index, raw) in text.lines().enumerate() {
        let line = u32::try_from(index + 1).unwrap_or(u32::MAX);
        let tokens: Vec<&str> = raw.split_whitespace().collect();
        let Some((&command, args)) = tokens.split_first() else {
            continue;
        };
        if command.starts_with('#') {
            parser.comment(&tokens, line);
            continue;
        }
        if let Err(kind) = parser.command(command, args, line) {
            parser.error(line, command, kind);
        }
    }
    parser.finish()
}

/// The matrix stack entry: the matrix and, once a primitive needed it, its index in the scene's
/// transform list.
#[derive(Clone, Copy)]
struct StackEntry {
    matrix: Mat4,
    index: Option<u32>,
}

struct Parser {
    path: std::path::PathBuf,
    limits: Limits,
    errors: Vec<SceneError>,
    size: Option<(u32, u32)>,
    /// A `size` line was seen, good or bad (a bad one is reported on its line, not as missing).
    size_seen: bool,
    max_depth: u32,
    output: Option<(String, u32)>,
    camera: Option<CameraDesc>,
    camera_seen: bool,
    cameras: Vec<CameraLine>,
    vertices: Vec<Vec3>,
    vertex_normals: Vec<(Vec3, Vec3)>,
    stack: Vec<StackEntry>,
    transforms: Vec<Mat4>,
    material: Material,
    material_index: Option<u32>,
    materials: Vec<Material>,
    attenuation: Vec3,
    object: Option<u32>,
    objects: Vec<ObjectDesc>,
    triangles: Vec<TriangleDesc>,
    spheres: Vec<SphereDesc>,
    lights: Vec<LightDesc>,
    optics: Optics,
    optics_list: Vec<Optics>,
    area_lights: Vec<AreaLightDesc>,
    area_samples: Option<(u32, u32)>,
    meshes: Vec<Mesh>,
    /// Index of each mesh and texture by the path it was loaded from.
    mesh_index: HashMap<PathBuf, u32>,
    textures: Vec<Texture>,
    texture_index: HashMap<PathBuf, u32>,
    models: Vec<ModelDesc>,
    /// Triangles of all models so far.
    model_triangles: u64,
}

type KindResult<T> = std::result::Result<T, SceneErrorKind>;

impl Parser {
    fn new(path: &Path, limits: Limits) -> Self {
        Parser {
            path: path.to_path_buf(),
            limits,
            errors: Vec::new(),
            size: None,
            size_seen: false,
            max_depth: DEFAULT_MAX_DEPTH,
            output: None,
            camera: None,
            camera_seen: false,
            cameras: Vec::new(),
            vertices: Vec::new(),
            vertex_normals: Vec::new(),
            stack: vec![StackEntry { matrix: Mat4::IDENTITY, index: Some(0) }],
            transforms: vec![Mat4::IDENTITY],
            material: Material::default(),
            material_index: None,
            materials: Vec::new(),
            attenuation: Vec3::new(1.0, 0.0, 0.0),
            object: None,
            objects: Vec::new(),
            triangles: Vec::new(),
            spheres: Vec::new(),
            lights: Vec::new(),
            optics: Optics::default(),
            optics_list: Vec::new(),
            area_lights: Vec::new(),
            area_samples: None,
            meshes: Vec::new(),
            mesh_index: HashMap::new(),
            textures: Vec::new(),
            texture_index: HashMap::new(),
            models: Vec::new(),
            model_triangles: 0,
        }
    }

    fn error(&mut self, line: u32, command: &str, kind: SceneErrorKind) {
        let span = Span { file: self.path.clone(), line };
        self.errors.push(SceneError { span, command: command.to_string(), kind });
    }

    fn command(&mut self, command: &str, args: &[&str], line: u32) -> KindResult<()> {
        let Some(signature) = signature(command) else {
            return Err(SceneErrorKind::UnknownCommand {
                command: command.to_string(),
                suggestion: suggest(command),
            });
        };
        match command {
            "size" => {
                self.size_seen = true;
                let [w, h] = integers(args, signature)?;
                self.size = Some(self.check_size(w, h)?);
            }
            "maxdepth" => {
                let [d] = integers(args, signature)?;
                let max = i64::from(self.limits.max_depth);
                if !(1..=max).contains(&d) {
                    return Err(invalid(format!("maxdepth must be from 1 to {max}, found {d}")));
                }
                self.max_depth = d as u32;
            }
            "output" => {
                let [name] = count(args, signature)?;
                self.output = Some((name.to_string(), line));
            }
            "camera" => {
                self.camera_seen = true;
                let v: [f32; 10] = numbers(args, signature)?;
                let camera = CameraDesc {
                    eye: Vec3::new(v[0], v[1], v[2]),
                    center: Vec3::new(v[3], v[4], v[5]),
                    up: Vec3::new(v[6], v[7], v[8]),
                    fovy_deg: v[9],
                };
                check_camera(&camera).map_err(invalid)?;
                self.camera = Some(camera);
                self.cameras.push(CameraLine { camera, line, commented: false, invalid: None });
            }
            "sphere" => {
                let [x, y, z, r] = numbers(args, signature)?;
                if r <= 0.0 {
                    return Err(invalid(format!("radius must be positive, found {r}")));
                }
                self.check_primitive_count()?;
                let transform = self.transform_index();
                let object = self.new_object(transform, line);
                let material = self.material_index();
                let center = Vec3::new(x, y, z);
                self.spheres.push(SphereDesc { center, radius: r, transform, material, object, line });
            }
            "maxverts" | "maxvertnorms" => {
                let [n] = integers(args, signature)?;
                if n > 0 && n as u64 > self.limits.max_vertices {
                    let bytes = u128::from(n as u64) * size_of::<(Vec3, Vec3)>() as u128;
                    return Err(invalid(format!(
                        "{command} {n} would need {} of memory; the limit is {} ({})",
                        human_bytes(bytes),
                        self.limits.max_vertices,
                        human_bytes(u128::from(self.limits.max_vertices) * size_of::<(Vec3, Vec3)>() as u128),
                    )));
                }
                if n < 0 {
                    return Err(invalid(format!(
                        "{command} must be from 0 to {}, found {n}",
                        self.limits.max_vertices
                    )));
                }
            }
            "vertex" => {
                self.check_vertex_count()?;
                // A bad vertex still takes its number, so later `tri` lines are not misreported.
                let parsed = numbers(args, signature);
                let [x, y, z] = *parsed.as_ref().unwrap_or(&[0.0; 3]);
                self.vertices.push(Vec3::new(x, y, z));
                parsed?;
            }
            "vertexnormal" => {
                self.check_vertex_count()?;
                let parsed = numbers(args, signature);
                let [x, y, z, nx, ny, nz] = *parsed.as_ref().unwrap_or(&[0.0; 6]);
                self.vertex_normals.push((Vec3::new(x, y, z), Vec3::new(nx, ny, nz)));
                parsed?;
            }
            "tri" => {
                let indices = integers::<3>(args, signature)?;
                let [a, b, c] = lookup(&self.vertices, indices, "vertex", "")?;
                self.check_primitive_count()?;
                self.push_triangle([*a, *b, *c], None, line);
            }
            "trinormal" => {
                let indices = integers::<3>(args, signature)?;
                let note =
                    if indices.iter().all(|&i| usize::try_from(i).is_ok_and(|i| i < self.vertices.len())) {
                        "; trinormal indexes the vertexnormal list, not the vertex list"
                    } else {
                        ""
                    };
                let [a, b, c] = lookup(&self.vertex_normals, indices, "vertexnormal", note)?;
                self.check_primitive_count()?;
                let normals = Some([a.1, b.1, c.1]);
                self.push_triangle([a.0, b.0, c.0], normals, line);
            }
            "translate" => {
                let [x, y, z] = numbers(args, signature)?;
                self.multiply(Mat4::from_translation(Vec3::new(x, y, z)));
            }
            "rotate" => {
                let [x, y, z, deg] = numbers(args, signature)?;
                // In f64 so that a long but finite axis (1e30 0 0) does not overflow to infinity.
                let axis = DVec3::new(f64::from(x), f64::from(y), f64::from(z));
                let length = axis.length();
                if length == 0.0 {
                    return Err(invalid(format!("rotation axis must not be zero, found {x} {y} {z}")));
                }
                let axis = (axis / length).as_vec3();
                self.multiply(Mat4::from_axis_angle(axis, deg.to_radians()));
            }
            "scale" => {
                let [x, y, z] = numbers(args, signature)?;
                if x == 0.0 || y == 0.0 || z == 0.0 {
                    return Err(invalid(format!("scale factors must be non-zero, found {x} {y} {z}")));
                }
                self.multiply(Mat4::from_scale(Vec3::new(x, y, z)));
            }
            "pushTransform" => {
                // Push even when the line has stray parameters, so the later popTransform matches.
                let top = *self.stack.last().expect("the stack always holds the base matrix");
                self.stack.push(top);
                self.object = None;
                let [] = count(args, signature)?;
            }
            "popTransform" => {
                if self.stack.len() == 1 {
                    return Err(SceneErrorKind::StackUnderflow);
                }
                self.stack.pop();
                self.object = None;
                let [] = count(args, signature)?;
            }
            "directional" => {
                let [x, y, z, r, g, b] = numbers(args, signature)?;
                let direction = self.top().transform_vector3(Vec3::new(x, y, z));
                // In f64: the squared length of a finite f32 vector can overflow f32.
                let length = direction.as_dvec3().length();
                if !(length > 0.0 && (direction.as_dvec3() / length).as_vec3().is_finite()) {
                    return Err(invalid(format!("light direction must not be zero, found {x} {y} {z}")));
                }
                let color = colour(r, g, b)?;
                self.lights.push(LightDesc::Directional { direction, color });
            }
            "point" => {
                let [x, y, z, r, g, b] = numbers(args, signature)?;
                let position = self.top().transform_point3(Vec3::new(x, y, z));
                let color = colour(r, g, b)?;
                let attenuation = self.attenuation;
                self.lights.push(LightDesc::Point { position, color, attenuation });
            }
            "attenuation" => {
                let [c0, c1, c2] = numbers(args, signature)?;
                if c0 < 0.0 || c1 < 0.0 || c2 < 0.0 || c0 + c1 + c2 == 0.0 {
                    return Err(invalid(format!(
                        "attenuation must be non-negative and not all zero, found {c0} {c1} {c2}"
                    )));
                }
                self.attenuation = Vec3::new(c0, c1, c2);
            }
            "ambient" => self.set_material(|m, v| m.ambient = v, args, signature)?,
            "diffuse" => self.set_material(|m, v| m.diffuse = v, args, signature)?,
            "specular" => self.set_material(|m, v| m.specular = v, args, signature)?,
            "emission" => self.set_material(|m, v| m.emission = v, args, signature)?,
            "shininess" => {
                let [s] = numbers(args, signature)?;
                if s < 0.0 {
                    return Err(invalid(format!("shininess must be non-negative, found {s}")));
                }
                self.material.shininess = s;
                self.material_index = None;
            }
            "area" => {
                // `area x y z r` (white) or `area x y z r  R G B`.
                let v: [f32; 7] = match args.len() {
                    4 => {
                        let [x, y, z, r] = numbers(args, signature)?;
                        [x, y, z, r, 1.0, 1.0, 1.0]
                    }
                    7 => numbers(args, signature)?,
                    n => {
                        return Err(invalid(format!(
                            "expected 4 parameters (x y z radius) or 7 ({signature}), found {n}"
                        )));
                    }
                };
                if v[3] <= 0.0 {
                    return Err(invalid(format!("radius must be positive, found {}", v[3])));
                }
                let center = self.top().transform_point3(Vec3::new(v[0], v[1], v[2]));
                let color = colour(v[4], v[5], v[6])?;
                let attenuation = self.attenuation;
                self.area_lights.push(AreaLightDesc { center, radius: v[3], color, attenuation, line });
            }
            "areasamples" => {
                let [n] = integers(args, signature)?;
                let max = self.limits.max_area_samples;
                if !(1..=i64::from(max)).contains(&n) {
                    let work = if n > 0 {
                        " (that many shadow rays per area light at every shading point)".to_string()
                    } else {
                        String::new()
                    };
                    return Err(invalid(format!("areasamples must be from 1 to {max}, found {n}{work}")));
                }
                self.area_samples = Some((n as u32, line));
            }
            "dielectric" => {
                let [n] = numbers(args, signature)?;
                if n < 0.0 {
                    return Err(invalid(format!("index of refraction must be non-negative, found {n}")));
                }
                self.optics.ior = n;
                self.material_index = None;
            }
            "translucency" => {
                let [t] = numbers(args, signature)?;
                if !(0.0..=1.0).contains(&t) {
                    return Err(invalid(format!("translucency must be from 0 to 1, found {t}")));
                }
                self.optics.translucency = t;
                self.material_index = None;
            }
            "model" => {
                let [texture, mesh] = count(args, signature)?;
                self.model(texture, mesh, line)?;
            }
            _ => {
                return Err(SceneErrorKind::UnknownCommand {
                    command: command.to_string(),
                    suggestion: None,
                });
            }
        }
        Ok(())
    }

    fn check_size(&self, w: i64, h: i64) -> KindResult<(u32, u32)> {
        if w <= 0 || h <= 0 {
            return Err(invalid(format!("width and height must be positive, found {w} {h}")));
        }
        let (w, h) = (w as u64, h as u64);
        // Both are below 2^63, so the pixel count fits u128 exactly.
        let pixels = u128::from(w) * u128::from(h);
        if pixels > u128::from(self.limits.max_pixels) || w > u64::from(u32::MAX) || h > u64::from(u32::MAX) {
            return Err(SceneErrorKind::ImageTooLarge {
                width: w,
                height: h,
                bytes: pixels.saturating_mul(u128::from(BYTES_PER_PIXEL)),
                limit: self.limits.max_pixels,
                bytes_per_pixel: BYTES_PER_PIXEL,
            });
        }
        Ok((w as u32, h as u32))
    }

    fn check_vertex_count(&self) -> KindResult<()> {
        let total = (self.vertices.len() + self.vertex_normals.len()) as u64;
        if total >= self.limits.max_vertices {
            return Err(invalid(format!(
                "more than {} vertices and vertex normals",
                self.limits.max_vertices
            )));
        }
        Ok(())
    }

    fn check_primitive_count(&self) -> KindResult<()> {
        let count = (self.triangles.len() + self.spheres.len()) as u64;
        if count >= self.limits.max_primitives {
            let per = size_of::<TriangleDesc>().max(size_of::<SphereDesc>()) as u128;
            return Err(invalid(format!(
                "more than {} triangles and spheres (at {per} bytes each, already {} of memory)",
                self.limits.max_primitives,
                human_bytes(u128::from(count) * per)
            )));
        }
        Ok(())
    }

    fn top(&self) -> Mat4 {
        self.stack.last().expect("the stack always holds the base matrix").matrix
    }

    /// Right-multiplies the top of the stack, as OpenGL does.
    fn multiply(&mut self, m: Mat4) {
        let top = self.stack.last_mut().expect("the stack always holds the base matrix");
        top.matrix *= m;
        top.index = None;
        self.object = None;
    }

    fn transform_index(&mut self) -> u32 {
        let top = self.stack.last_mut().expect("the stack always holds the base matrix");
        *top.index.get_or_insert_with(|| {
            self.transforms.push(top.matrix);
            (self.transforms.len() - 1) as u32
        })
    }

    fn material_index(&mut self) -> u32 {
        *self.material_index.get_or_insert_with(|| {
            self.materials.push(self.material);
            self.optics_list.push(self.optics);
            (self.materials.len() - 1) as u32
        })
    }

    /// A path in the scene relative to the scene file's folder.
    fn resolve(&self, name: &str) -> PathBuf {
        self.path.parent().unwrap_or(Path::new("")).join(name)
    }

    /// `model texture mesh`: loads both (once per file), and makes the model one object.
    fn model(&mut self, texture: &str, mesh: &str, line: u32) -> KindResult<()> {
        let texture_path = self.resolve(texture);
        let mesh_path = self.resolve(mesh);
        // Both files are checked, so that one run reports both when both are bad.
        let texture = match self.texture_index.get(&texture_path) {
            Some(&i) => Ok(i),
            // Only a regular file, opened read-only, is handed to the image decoder.
            None => open_regular(&texture_path)
                .map_err(|e| crate::texture::TextureError::Read {
                    path: texture_path.clone(),
                    reason: e.to_string(),
                })
                .and_then(|_| Texture::load(&texture_path))
                .map(|t| {
                    self.textures.push(t);
                    let i = (self.textures.len() - 1) as u32;
                    self.texture_index.insert(texture_path, i);
                    i
                }),
        };
        let mesh = match self.mesh_index.get(&mesh_path) {
            Some(&i) => Ok(i),
            None => {
                let room = self.limits.max_vertices.saturating_sub(self.model_triangles);
                Mesh::load(&mesh_path, usize::try_from(room).unwrap_or(usize::MAX)).map(|m| {
                    self.meshes.push(m);
                    let i = (self.meshes.len() - 1) as u32;
                    self.mesh_index.insert(mesh_path, i);
                    i
                })
            }
        };
        let (texture, mesh) = match (texture, mesh) {
            (Ok(t), Ok(m)) => (t, m),
            (Err(t), Err(m)) => {
                self.error(line, "model", SceneErrorKind::Texture(t));
                return Err(SceneErrorKind::Model(m));
            }
            (Err(t), _) => return Err(SceneErrorKind::Texture(t)),
            (_, Err(m)) => return Err(SceneErrorKind::Model(m)),
        };
        let triangles = self.meshes[mesh as usize].triangles.len() as u64;
        if self.model_triangles + triangles > self.limits.max_vertices {
            return Err(invalid(format!(
                "models would hold more than {} triangles together",
                self.limits.max_vertices
            )));
        }
        self.model_triangles += triangles;
        let transform = self.transform_index();
        let object = self.new_object(transform, line);
        // Triangles after the model are another object.
        self.object = None;
        let material = self.material_index();
        self.models.push(ModelDesc { mesh, texture, transform, material, object, line });
        Ok(())
    }

    fn new_object(&mut self, transform: u32, first_line: u32) -> u32 {
        self.objects.push(ObjectDesc { transform, first_line });
        (self.objects.len() - 1) as u32
    }

    fn push_triangle(&mut self, vertices: [Vec3; 3], normals: Option<[Vec3; 3]>, line: u32) {
        let transform = self.transform_index();
        let object = match self.object {
            Some(object) => object,
            None => {
                let object = self.new_object(transform, line);
                self.object = Some(object);
                object
            }
        };
        let material = self.material_index();
        self.triangles.push(TriangleDesc { vertices, normals, transform, material, object, line });
    }

    /// A comment line `#camera` (or `# camera`) followed by exactly ten numbers is a camera position
    /// the file offers (see [`CameraLine`]); any other comment is ignored.
    fn comment(&mut self, tokens: &[&str], line: u32) {
        let rest = match tokens {
            ["#camera", rest @ ..] | ["#", "camera", rest @ ..] => rest,
            _ => return,
        };
        let Ok(v) = numbers::<10>(rest, "") else { return };
        let camera = CameraDesc {
            eye: Vec3::new(v[0], v[1], v[2]),
            center: Vec3::new(v[3], v[4], v[5]),
            up: Vec3::new(v[6], v[7], v[8]),
            fovy_deg: v[9],
        };
        let invalid = check_camera(&camera).err();
        self.cameras.push(CameraLine { camera, line, commented: true, invalid });
    }

    fn set_material(
        &mut self,
        set: impl Fn(&mut Material, Vec3),
        args: &[&str],
        signature: &'static str,
    ) -> KindResult<()> {
        let [r, g, b] = numbers(args, signature)?;
        set(&mut self.material, colour(r, g, b)?);
        self.material_index = None;
        Ok(())
    }

    fn finish(mut self) -> std::result::Result<SceneDesc, SceneErrors> {
        if !self.size_seen {
            self.error(0, "", SceneErrorKind::Missing("no `size w h` command".to_string()));
        }
        if !self.camera_seen {
            self.error(0, "", SceneErrorKind::Missing("no `camera eye center up fovy` command".to_string()));
        }
        if !self.errors.is_empty() {
            return Err(SceneErrors::Parse(self.errors));
        }
        // Without errors, a `size` and a `camera` line were seen and both were good.
        let (width, height) = self.size.expect("checked above");
        Ok(SceneDesc {
            path: self.path,
            width,
            height,
            max_depth: self.max_depth,
            output: self.output,
            camera: self.camera.expect("checked above"),
            cameras: self.cameras,
            transforms: self.transforms,
            materials: self.materials,
            objects: self.objects,
            triangles: self.triangles,
            spheres: self.spheres,
            lights: self.lights,
            optics: self.optics_list,
            area_lights: self.area_lights,
            area_samples: self.area_samples,
            meshes: self.meshes,
            textures: self.textures,
            models: self.models,
        })
    }
}

fn invalid(message: String) -> SceneErrorKind {
    SceneErrorKind::Invalid(message)
}

/// Every command of the format with the names of its parameters.
const COMMANDS: [(&str, &str); 29] = [
    ("size", "width height"),
    ("maxdepth", "depth"),
    ("output", "file name"),
    ("camera", "eyex eyey eyez centerx centery centerz upx upy upz fovy"),
    ("sphere", "x y z radius"),
    ("maxverts", "count"),
    ("maxvertnorms", "count"),
    ("vertex", "x y z"),
    ("vertexnormal", "x y z nx ny nz"),
    ("tri", "v1 v2 v3"),
    ("trinormal", "v1 v2 v3"),
    ("translate", "x y z"),
    ("rotate", "x y z angle"),
    ("scale", "x y z"),
    ("pushTransform", ""),
    ("popTransform", ""),
    ("directional", "x y z r g b"),
    ("point", "x y z r g b"),
    ("attenuation", "const linear quadratic"),
    ("ambient", "r g b"),
    ("diffuse", "r g b"),
    ("specular", "r g b"),
    ("emission", "r g b"),
    ("shininess", "exponent"),
    // The extension: area lights, refraction, translucency, textured OBJ models.
    ("area", "x y z radius r g b"),
    ("areasamples", "count"),
    ("dielectric", "index"),
    ("translucency", "share"),
    ("model", "texture mesh"),
];

/// The parameter names of a command, `None` for an unknown command.
fn signature(command: &str) -> Option<&'static str> {
    COMMANDS.iter().find(|(name, _)| *name == command).map(|(_, signature)| *signature)
}

/// A known command that `command` is probably a misspelling of: the same but for letter case, or
/// at most two edits away.
fn suggest(command: &str) -> Option<&'static str> {
    let names = COMMANDS.iter().map(|(name, _)| *name);
    if let Some(name) = names.clone().find(|n| n.eq_ignore_ascii_case(command)) {
        return Some(name);
    }
    if command.len() > 40 {
        return None;
    }
    names
        .map(|n| (edit_distance(command, n), n))
        .filter(|&(d, _)| d <= 2 && d < command.chars().count())
        .min_by_key(|&(d, _)| d)
        .map(|(_, n)| n)
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1).min(row[j] + 1).min(diagonal + usize::from(ca != cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

fn count<'a, const N: usize>(args: &[&'a str], signature: &'static str) -> KindResult<[&'a str; N]> {
    <[&str; N]>::try_from(args).map_err(|_| SceneErrorKind::ParameterCount {
        expected: N,
        signature,
        found: args.len(),
    })
}

/// The name of parameter `i` (0-based) in a signature.
fn name(signature: &'static str, i: usize) -> &'static str {
    signature.split_whitespace().nth(i).unwrap_or("")
}

fn numbers<const N: usize>(args: &[&str], signature: &'static str) -> KindResult<[f32; N]> {
    let tokens: [&str; N] = count(args, signature)?;
    let mut values = [0.0; N];
    for (i, (value, text)) in values.iter_mut().zip(tokens).enumerate() {
        let (index, name, text) = (i + 1, name(signature, i), text.to_string());
        let Ok(parsed) = text.parse::<f32>() else {
            return Err(SceneErrorKind::NotANumber { index, name, text });
        };
        if !parsed.is_finite() {
            // `nan`, `inf` and `infinity` are words; anything else that parses to infinity is a
            // number too large for f32 (1e40).
            let word = text.trim_start_matches(['+', '-']).to_ascii_lowercase();
            if parsed.is_nan() || word.starts_with("inf") {
                return Err(SceneErrorKind::NotFinite { index, name, text });
            }
            return Err(SceneErrorKind::TooLarge { index, name, text, max: "about 3.4e38" });
        }
        *value = parsed;
    }
    Ok(values)
}

fn integers<const N: usize>(args: &[&str], signature: &'static str) -> KindResult<[i64; N]> {
    let tokens: [&str; N] = count(args, signature)?;
    let mut values = [0; N];
    for (i, (value, text)) in values.iter_mut().zip(tokens).enumerate() {
        let (index, name, text) = (i + 1, name(signature, i), text.to_string());
        *value = match text.parse::<i64>() {
            Ok(v) => v,
            Err(e) if matches!(e.kind(), IntErrorKind::PosOverflow | IntErrorKind::NegOverflow) => {
                return Err(SceneErrorKind::TooLarge { index, name, text, max: "9223372036854775807" });
            }
            Err(_) => return Err(SceneErrorKind::NotAnInteger { index, name, text }),
        };
    }
    Ok(values)
}

fn lookup<'a, T>(
    pile: &'a [T],
    indices: [i64; 3],
    what: &'static str,
    note: &'static str,
) -> KindResult<[&'a T; 3]> {
    let get = |index: i64| {
        if index < 0 {
            return Err(SceneErrorKind::NegativeIndex { what, index });
        }
        usize::try_from(index).ok().and_then(|i| pile.get(i)).ok_or(SceneErrorKind::IndexOutOfRange {
            what,
            index,
            count: pile.len(),
            note,
        })
    };
    Ok([get(indices[0])?, get(indices[1])?, get(indices[2])?])
}

fn colour(r: f32, g: f32, b: f32) -> KindResult<Vec3> {
    if r < 0.0 || g < 0.0 || b < 0.0 {
        return Err(invalid(format!("colour components must be non-negative, found {r} {g} {b}")));
    }
    Ok(Vec3::new(r, g, b))
}

/// Checks a camera as the `camera` command does: eye and center apart, `up` not zero nor parallel
/// to the view direction, `fovy` in (0, 180) degrees. The message says what is wrong.
pub fn check_camera(camera: &CameraDesc) -> Result<(), String> {
    // In f64, so that large but finite coordinates do not overflow.
    let eye = camera.eye.as_dvec3();
    let center = camera.center.as_dvec3();
    let up = camera.up.as_dvec3();
    let view = center - eye;
    if view.length_squared() == 0.0 {
        return Err(format!("eye and center are the same point ({})", triple(camera.eye)));
    }
    if up.length_squared() == 0.0 {
        return Err("up must not be zero".to_string());
    }
    let side = up.normalize().cross(view.normalize());
    if side.length_squared() <= 1e-12 {
        return Err(format!(
            "up ({}) is parallel to the view direction from eye to center ({})",
            triple(camera.up),
            triple(camera.center - camera.eye)
        ));
    }
    if !(camera.fovy_deg > 0.0 && camera.fovy_deg < 180.0) {
        return Err(format!("fovy must be more than 0 and less than 180 degrees, found {}", camera.fovy_deg));
    }
    Ok(())
}

fn triple(v: Vec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

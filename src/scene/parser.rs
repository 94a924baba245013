//! The reader of the `.test` format: one command per line, parameters split on any white space,
//! `#` comment lines, blank lines and `\r` ignored.
//!
//! The reader never stops at the first error: it reports every bad line it finds, each with the
//! file, the line, the command and what was expected, and checks limits before anything is
//! allocated from a number in the file.
//!
//! Big scenes are read in two halves: [`super::scan`] decodes the bulk of the lines on every
//! thread, then [`Parser`] applies all lines in file order, reading any line the scanner left
//! alone with the same code as a one-thread read. The result and the error list do not depend on
//! the number of threads.

use super::error::{MAX_ERRORS, SceneError, SceneErrorKind, SceneErrors, Span};
use super::scan::{self, Chunk, Kind, Run, Tri};
use super::{
    AreaLightDesc, CameraDesc, CameraLine, DEFAULT_MAX_DEPTH, InputFile, LightDesc, Material, ModelDesc,
    ObjectDesc, Optics, SceneDesc, SphereDesc, TriangleDesc,
};
use crate::model::Mesh;
use crate::texture::Texture;
use crate::util::fs::{human_bytes, read_regular, read_regular_on};
use glam::{DMat4, DVec3, Vec3};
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
    /// The memory budget in bytes (`--max-memory`): what `model` meshes and textures may take
    /// together, checked before each is built or decoded; [`Limits::for_memory`] also derives
    /// the counts above from it.
    pub max_memory: u64,
}

/// Bytes a render holds per pixel at its peak: the tiles' f32 RGB results, the assembled f32
/// image they are copied into, and the 8-bit image.
pub const BYTES_PER_PIXEL: u64 = 12 + 12 + 3;

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_pixels: 1 << 28,
            max_depth: 64,
            max_vertices: 1 << 28,
            max_area_samples: 1 << 16,
            max_primitives: 1 << 28,
            max_memory: crate::util::memory::default_budget(),
        }
    }
}

impl Limits {
    /// The default limits, tightened so that no count can ask for more than `bytes` of memory:
    /// pixels at `BYTES_PER_PIXEL`, primitives and vertices at the bytes each takes from the
    /// file to the compiled scene ([`BYTES_PER_PRIMITIVE`], `BYTES_PER_VERTEX`).
    pub fn for_memory(bytes: u64) -> Limits {
        let d = Limits::default();
        Limits {
            max_pixels: d.max_pixels.min(bytes / BYTES_PER_PIXEL),
            max_vertices: d.max_vertices.min(bytes / BYTES_PER_VERTEX),
            max_primitives: d.max_primitives.min(bytes / BYTES_PER_PRIMITIVE),
            max_memory: bytes,
            ..d
        }
    }
}

/// Bytes a primitive takes from the file to the render, at most: its description (32 bytes for
/// a triangle, 48 for a sphere), the compiled arrays and BVH (about 70 bytes per triangle
/// measured on scene7), shading data and the build's scratch; a round upper bound.
pub const BYTES_PER_PRIMITIVE: u64 = 256;

/// Bytes a sphere takes from the file to the render, at most, where [`BYTES_PER_PRIMITIVE`]
/// bounds a triangle: 300,000 spheres took 517 bytes each at the peak of a render (a
/// hostile-input probe found 161 MB of them admitted under a budget of 80 MiB).
pub const BYTES_PER_SPHERE: u64 = 640;

/// Bytes each transform that primitives are placed under takes from the file to the render, at
/// most: the description's matrix and the compiled scene's (320 bytes more a sphere, measured on
/// 300,000 spheres each after its own `translate`).
pub const BYTES_PER_TRANSFORM: u64 = 384;

/// Bytes each level of `pushTransform` takes while it is open: its matrix and index (136 bytes),
/// and the stack's growth by doubling.
pub const BYTES_PER_STACK_LEVEL: u64 = 272;

/// Bytes a `vertex` or `vertexnormal` takes in the description.
pub const BYTES_PER_VERTEX: u64 = 24;

/// Reads and parses a scene file (a regular file only: see [`crate::util::fs::open_regular`]) on
/// one thread per core.
pub fn parse_file(path: &Path, limits: &Limits) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_file_with(path, limits, crate::util::pool::cores())
}

/// [`parse_file`] on `threads` threads (the result is the same for any number).
pub fn parse_file_with(
    path: &Path,
    limits: &Limits,
    threads: usize,
) -> std::result::Result<SceneDesc, SceneErrors> {
    let bytes = read_regular_on(path, threads)
        .map_err(|source| SceneErrors::Io { path: path.to_path_buf(), source })?;
    parse_bytes_with(&bytes, path, limits, threads)
}

/// Parses the bytes of a scene file read by the caller (see [`parse_file`]).
pub fn parse_bytes(
    bytes: &[u8],
    path: &Path,
    limits: &Limits,
) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_bytes_with(bytes, path, limits, crate::util::pool::cores())
}

/// [`parse_bytes`] on `threads` threads (the result is the same for any number).
pub fn parse_bytes_with(
    bytes: &[u8],
    path: &Path,
    limits: &Limits,
    threads: usize,
) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_bytes_digesting(bytes, path, limits, threads, true)
}

/// [`parse_bytes_with`], taking the digests of the files read only when `digests` is set;
/// without them [`SceneDesc::inputs`] still names every file and its size, with an empty
/// digest. A render needs the digests only for a partial image (`--tile`, `--crop`), and they
/// cost a pass over every byte read: 0.44 ms for scene7's 3.7 MB.
pub fn parse_bytes_digesting(
    bytes: &[u8],
    path: &Path,
    limits: &Limits,
    threads: usize,
    digests: bool,
) -> std::result::Result<SceneDesc, SceneErrors> {
    let text = super::encoding::decode(bytes, path)?;
    let name =
        path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let chunks = chunks_for(&text, threads);
    let (desc, input) = if digests {
        // The file's digest is taken beside the serial half of the read, on a core it leaves idle.
        let (desc, input) =
            parse_then(&text, path, limits, chunks, true, Some(|| InputFile::new(&name, bytes)));
        (desc, input.expect("the digest was taken"))
    } else {
        (parse_alone(&text, path, limits, chunks, false), InputFile::undigested(&name, bytes.len()))
    };
    let mut desc = desc?;
    desc.inputs.insert(0, input);
    Ok(desc)
}

/// Parses scene text on one thread per core; `path` names it in errors and anchors relative
/// paths.
pub fn parse_str(text: &str, path: &Path, limits: &Limits) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_str_with(text, path, limits, crate::util::pool::cores())
}

/// [`parse_str`] on `threads` threads. Text under a megabyte is read on one.
pub fn parse_str_with(
    text: &str,
    path: &Path,
    limits: &Limits,
    threads: usize,
) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_chunked(text, path, limits, chunks_for(text, threads))
}

/// `result`, and when it failed on text with a carriage return that ends no line (the line
/// breaks of classic Mac OS, which make the whole file one line), a first error that says so.
/// Good text is never searched for one.
fn with_line_end_note(
    result: std::result::Result<SceneDesc, SceneErrors>,
    text: &str,
    path: &Path,
) -> std::result::Result<SceneDesc, SceneErrors> {
    let Err(SceneErrors::Parse(mut errors)) = result else { return result };
    let bytes = text.as_bytes();
    let lone =
        text.match_indices('\r').map(|(i, _)| i).find(|&i| bytes.get(i + 1).is_some_and(|&b| b != b'\n'));
    if let Some(at) = lone {
        let line = 1 + bytes[..at].iter().filter(|&&b| b == b'\n').count();
        let kind = SceneErrorKind::Invalid(format!(
            "line {line} holds a carriage return (CR) that is not followed by a line feed: lines \
             must end in LF or CR LF (a file whose lines end in CR alone reads as one line)"
        ));
        let span = Span { file: path.to_path_buf(), line: 0 };
        errors.insert(0, SceneError { span, command: String::new(), kind });
    }
    Err(SceneErrors::Parse(errors))
}

/// One chunk per thread, or one for text under [`scan::MIN_PARALLEL_BYTES`].
fn chunks_for(text: &str, threads: usize) -> Chunks {
    Chunks::Parallel(if text.len() < scan::MIN_PARALLEL_BYTES { 1 } else { threads })
}

/// How [`parse_chunked`] reads: the text cut into so many chunks, each scanned on a thread of its
/// own (whatever its size), or every line by the plain serial reader.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chunks {
    Parallel(usize),
    Serial,
}

/// [`parse_str`] with a chosen cut of the text, for the tests that hold the parallel read to the
/// serial one.
#[doc(hidden)]
pub fn parse_chunked(
    text: &str,
    path: &Path,
    limits: &Limits,
    chunks: Chunks,
) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_alone(text, path, limits, chunks, true)
}

/// [`parse_then`] with nothing beside the serial half.
fn parse_alone(
    text: &str,
    path: &Path,
    limits: &Limits,
    chunks: Chunks,
    digests: bool,
) -> std::result::Result<SceneDesc, SceneErrors> {
    parse_then(text, path, limits, chunks, digests, None::<fn()>).0
}

/// [`parse_chunked`] (meshes and textures digested when `digests` is set), running `side`, if
/// any, on a thread of its own while the serial half applies the lines (on the calling thread
/// when the text is read in one chunk).
fn parse_then<R: Send>(
    text: &str,
    path: &Path,
    limits: &Limits,
    chunks: Chunks,
    digests: bool,
    side: Option<impl FnOnce() -> R + Send>,
) -> (std::result::Result<SceneDesc, SceneErrors>, Option<R>) {
    // A byte order mark, as some Windows editors write, is not part of the first command.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    if text.len() > u32::MAX as usize {
        // Files are capped at 1 GiB before they get here; a string this long has no line numbers
        // that fit either.
        let mut parser = Parser::new(path, *limits, digests);
        parser.error(0, "", SceneErrorKind::Invalid("scene text over 4 GiB".to_string()));
        return (parser.finish(), side.map(|f| f()));
    }
    let scanned = match chunks {
        Chunks::Serial => scan::scan_serial(text),
        Chunks::Parallel(n) => scan::scan(text, n),
    };
    let apply = move || {
        let mut parser = Parser::new(path, *limits, digests);
        if let Chunks::Parallel(n) = chunks {
            parser.fill = Filler::new(n);
        }
        parser.reserve(&scanned);
        let mut first_line = 1u32;
        for chunk in scanned {
            let newlines = chunk.newlines;
            parser.apply_chunk(text, chunk, first_line);
            first_line = first_line.saturating_add(newlines);
        }
        with_line_end_note(parser.finish(), text, path)
    };
    let Some(side) = side else { return (apply(), None) };
    if !matches!(chunks, Chunks::Parallel(n) if n > 1) {
        return (apply(), Some(side()));
    }
    let (mut side, mut out) = (Some(side), None);
    let desc = std::thread::scope(|s| {
        let (side, out) = (&mut side, &mut out);
        // If no thread can be started, `side` runs below, after the lines.
        let _ = std::thread::Builder::new()
            .name("rt-read".to_string())
            .spawn_scoped(s, move || *out = side.take().map(|f| f()));
        apply()
    });
    let out = match out {
        Some(out) => out,
        None => side.take().expect("side ran on no thread")(),
    };
    (desc, Some(out))
}

/// Copies runs of scanned lines into the description's arrays, a long run on several threads:
/// the arrays' pages are new, and the first write to each costs about as much as the copy
/// (copies-beast's 969k triangles, 31 MB, took 21 ms on one thread in a slow spell of the
/// machine; docs/performance-log.md, "The description filled on the threads").
struct Filler {
    threads: usize,
    pool: std::cell::OnceCell<Option<rayon::ThreadPool>>,
}

/// Items from which a run is copied on several threads.
const FILL_ON_THREADS_FROM: usize = 1 << 15;

impl Filler {
    fn new(threads: usize) -> Filler {
        Filler { threads: threads.clamp(1, crate::util::pool::cores()), pool: std::cell::OnceCell::new() }
    }

    /// Appends `f` of each of `src` to `dst`, in order.
    fn extend<S: Sync, T: Send>(&self, dst: &mut Vec<T>, src: &[S], f: impl Fn(&S) -> T + Sync + Send) {
        use rayon::prelude::*;
        if self.threads > 1 && src.len() >= FILL_ON_THREADS_FROM {
            let pool = self.pool.get_or_init(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(self.threads)
                    .thread_name(|i| format!("rt-parse-{i}"))
                    .build()
                    .ok()
            });
            if let Some(pool) = pool {
                return pool.install(|| dst.par_extend(src.par_iter().map(f)));
            }
        }
        dst.extend(src.iter().map(f));
    }
}

/// The matrix stack entry: the matrix and, once a primitive needed it, its index in the scene's
/// transform list.
#[derive(Clone, Copy)]
struct StackEntry {
    matrix: DMat4,
    index: Option<u32>,
}

struct Parser {
    path: std::path::PathBuf,
    limits: Limits,
    /// Whether meshes and textures are digested as they load ([`InputFile`]).
    digests: bool,
    errors: Vec<SceneError>,
    size: Option<(u32, u32)>,
    /// A `size` line was seen, good or bad (a bad one is reported on its line, not as missing).
    size_seen: bool,
    max_depth: u32,
    max_depth_line: u32,
    output: Option<(String, u32)>,
    camera: Option<CameraDesc>,
    camera_seen: bool,
    cameras: Vec<CameraLine>,
    vertices: Vec<Vec3>,
    vertex_normals: Vec<(Vec3, Vec3)>,
    stack: Vec<StackEntry>,
    transforms: Vec<DMat4>,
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
    inputs: Vec<InputFile>,
    /// Triangles of all models so far.
    model_triangles: u64,
    /// Threads that long runs of lines are copied into the description on ([`Filler`]).
    fill: Filler,
    /// Bytes the meshes and textures loaded so far take.
    loaded_bytes: u64,
    /// Errors past [`MAX_ERRORS`], counted only.
    more_errors: u64,
}

type KindResult<T> = std::result::Result<T, SceneErrorKind>;

/// The families of commands, each applied by its own method of [`Parser`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Family {
    /// `size`, `maxdepth`, `output`, `camera`.
    Image,
    /// `sphere`, `maxverts`, `maxvertnorms`, `vertex`, `vertexnormal`, `tri`, `trinormal`, `model`.
    Geometry,
    /// `translate`, `rotate`, `scale`, `pushTransform`, `popTransform`.
    Transform,
    /// `directional`, `point`, `attenuation`, `area`, `areasamples`.
    Light,
    /// `ambient`, `diffuse`, `specular`, `emission`, `shininess`, `dielectric`, `translucency`.
    Material,
}

impl Parser {
    fn new(path: &Path, limits: Limits, digests: bool) -> Self {
        Parser {
            path: path.to_path_buf(),
            limits,
            digests,
            errors: Vec::new(),
            size: None,
            size_seen: false,
            max_depth: DEFAULT_MAX_DEPTH,
            max_depth_line: 0,
            output: None,
            camera: None,
            camera_seen: false,
            cameras: Vec::new(),
            vertices: Vec::new(),
            vertex_normals: Vec::new(),
            fill: Filler::new(1),
            stack: vec![StackEntry { matrix: DMat4::IDENTITY, index: Some(0) }],
            transforms: vec![DMat4::IDENTITY],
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
            inputs: Vec::new(),
            models: Vec::new(),
            model_triangles: 0,
            loaded_bytes: 0,
            more_errors: 0,
        }
    }

    /// Records an error; past [`MAX_ERRORS`] only counts it.
    fn error(&mut self, line: u32, command: &str, kind: SceneErrorKind) {
        if self.errors.len() >= MAX_ERRORS {
            self.more_errors += 1;
            return;
        }
        let span = Span { file: self.path.clone(), line };
        self.errors.push(SceneError { span, command: command.to_string(), kind });
    }

    /// Room for the decoded items of every chunk, within the limits (so the lists grow once).
    fn reserve(&mut self, chunks: &[Chunk]) {
        let within = |n: usize, max: u64| n.min(usize::try_from(max).unwrap_or(usize::MAX));
        let vertices: usize = chunks.iter().map(|c| c.vertices.len()).sum();
        let normals: usize = chunks.iter().map(|c| c.vertex_normals.len()).sum();
        let tris: usize = chunks.iter().map(|c| c.tris.len()).sum();
        self.vertices.reserve_exact(within(vertices, self.limits.max_vertices));
        self.vertex_normals.reserve_exact(within(normals, self.limits.max_vertices));
        self.triangles.reserve_exact(within(tris, self.limits.max_primitives));
    }

    /// Applies a scanned chunk whose first line is `first_line` of the file, run by run.
    fn apply_chunk(&mut self, text: &str, chunk: Chunk, first_line: u32) {
        let (mut vertices, mut normals, mut tris) = (0, 0, 0);
        for &run in &chunk.runs {
            let (kind, count, start, line, max_index) = match run {
                Run::Other { start, end, line } => {
                    self.apply_line(&text[start as usize..end as usize], first_line.saturating_add(line));
                    continue;
                }
                Run::Decoded { kind, count, start, line, max_index } => {
                    (kind, count as usize, start as usize, first_line.saturating_add(line), max_index)
                }
            };
            match kind {
                Kind::Vertex => {
                    let items = &chunk.vertices[vertices..vertices + count];
                    vertices += count;
                    if self.vertex_room() >= count as u64 {
                        self.fill.extend(&mut self.vertices, items, |v| *v);
                        continue;
                    }
                    // Past the limit: a line at a time, for the errors and their lines.
                    for (v, line) in items.iter().zip(scan::run_lines(text, start, line, kind, count)) {
                        if let Err(kind) = self.vertex(Ok(v.to_array())) {
                            self.error(line, "vertex", kind);
                        }
                    }
                }
                Kind::VertexNormal => {
                    let items = &chunk.vertex_normals[normals..normals + count];
                    normals += count;
                    if self.vertex_room() >= count as u64 {
                        self.vertex_normals.extend_from_slice(items);
                        continue;
                    }
                    for (&(p, n), line) in items.iter().zip(scan::run_lines(text, start, line, kind, count)) {
                        if let Err(kind) = self.vertex_normal(Ok([p.x, p.y, p.z, n.x, n.y, n.z])) {
                            self.error(line, "vertexnormal", kind);
                        }
                    }
                }
                Kind::Tri | Kind::TriNormal => {
                    let items = &chunk.tris[tris..tris + count];
                    tris += count;
                    self.tri_run(kind == Kind::TriNormal, items, first_line, max_index);
                }
            }
        }
    }

    /// Vertices and vertex normals that may still be added.
    fn vertex_room(&self) -> u64 {
        self.limits.max_vertices.saturating_sub((self.vertices.len() + self.vertex_normals.len()) as u64)
    }

    /// A run of `tri` (or, if `smooth`, `trinormal`) lines with no other command between them:
    /// if every corner is in its list and the run fits the limit, one transform, object and
    /// material for all; otherwise a line at a time.
    fn tri_run(&mut self, smooth: bool, tris: &[Tri], first_line: u32, max_index: u32) {
        let corners = if smooth { self.vertex_normals.len() } else { self.vertices.len() };
        let primitives = (self.triangles.len() + self.spheres.len()) as u64;
        if (max_index as usize) < corners
            && primitives + tris.len() as u64 <= self.limits.max_primitives
            && self.check_primitive_bytes(tris.len() as u64, 0).is_ok()
        {
            let Some(first) = tris.first() else { return };
            let transform = self.transform_index();
            let object = self.current_object(transform, first_line.saturating_add(first.line));
            let material = self.material_index();
            self.fill.extend(&mut self.triangles, tris, |t| TriangleDesc {
                corners: t.corners,
                smooth,
                transform,
                material,
                object,
                line: first_line.saturating_add(t.line),
            });
            return;
        }
        for t in tris {
            let (indices, line) = (t.corners.map(i64::from), first_line.saturating_add(t.line));
            let (command, result) = if smooth {
                ("trinormal", self.tri_normal(indices, line))
            } else {
                ("tri", self.tri(indices, line))
            };
            if let Err(kind) = result {
                self.error(line, command, kind);
            }
        }
    }

    /// Applies one line the scanner left to this half (`raw`, without its `\n`), recording its
    /// error if it has one.
    fn apply_line(&mut self, raw: &str, line: u32) {
        let tokens: Vec<&str> = raw.split_whitespace().collect();
        let Some((&command, args)) = tokens.split_first() else { return };
        if command.starts_with('#') {
            self.comment(&tokens, line);
            return;
        }
        let result = self.command(command, args, line);
        // A `# note` after the command: say why the line went wrong.
        let result = match result {
            Err(kind)
                if !matches!(kind, SceneErrorKind::UnknownCommand { .. })
                    && args.iter().any(|a| a.starts_with('#')) =>
            {
                Err(SceneErrorKind::CommentAfterCommand(Box::new(kind)))
            }
            other => other,
        };
        if let Err(kind) = result {
            self.error(line, command, kind);
        }
    }

    fn command(&mut self, command: &str, args: &[&str], line: u32) -> KindResult<()> {
        let Some((family, signature)) = lookup_command(command) else {
            // Past the kept errors, the suggestion would only be counted: not worth computing.
            let suggestion = if self.errors.len() < MAX_ERRORS { suggest(command) } else { None };
            return Err(SceneErrorKind::UnknownCommand { command: command.to_string(), suggestion });
        };
        match family {
            Family::Image => self.image_command(command, args, signature, line),
            Family::Geometry => self.geometry_command(command, args, signature, line),
            Family::Transform => self.transform_command(command, args, signature),
            Family::Light => self.light_command(command, args, signature, line),
            Family::Material => self.material_command(command, args, signature),
        }
    }

    fn image_command(
        &mut self,
        command: &str,
        args: &[&str],
        signature: &'static str,
        line: u32,
    ) -> KindResult<()> {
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
                self.max_depth_line = line;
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
                check_camera(&camera).map_err(|why| invalid(fovy_as_written(why, args[9])))?;
                self.camera = Some(camera);
                self.cameras.push(CameraLine { camera, line, commented: false, invalid: None });
            }
            _ => unreachable!("not an image command: {command}"),
        }
        Ok(())
    }

    fn geometry_command(
        &mut self,
        command: &str,
        args: &[&str],
        signature: &'static str,
        line: u32,
    ) -> KindResult<()> {
        match command {
            "sphere" => {
                let [x, y, z, r] = numbers(args, signature)?;
                if r <= 0.0 {
                    return Err(invalid(format!(
                        "radius must be positive, found {}",
                        as_written(&args[3..])
                    )));
                }
                self.check_primitive_count(0, 1)?;
                let transform = self.transform_index();
                let object = self.new_object(transform, line);
                let material = self.material_index();
                let center = Vec3::new(x, y, z);
                self.spheres.push(SphereDesc { center, radius: r, transform, material, object, line });
            }
            "maxverts" | "maxvertnorms" => {
                // Only checked: rt reserves nothing from it (the lists grow as lines come).
                let [n] = integers(args, signature)?;
                let max = self.limits.max_vertices;
                if n < 0 || n as u64 > max {
                    return Err(invalid(format!(
                        "{command} must be from 0 to {max}, the most vertex and vertexnormal lines \
                         a scene may have (the limit follows --max-memory), found {n}"
                    )));
                }
            }
            "vertex" => self.vertex(numbers(args, signature))?,
            "vertexnormal" => self.vertex_normal(numbers(args, signature))?,
            "tri" => self.tri(integers::<3>(args, signature)?, line)?,
            "trinormal" => self.tri_normal(integers::<3>(args, signature)?, line)?,
            "model" => {
                let [texture, mesh] = count(args, signature)?;
                self.model(texture, mesh, line)?;
            }
            _ => unreachable!("not a geometry command: {command}"),
        }
        Ok(())
    }

    /// `vertex`: a bad vertex still takes its number, so later `tri` lines are not misreported.
    fn vertex(&mut self, parsed: KindResult<[f32; 3]>) -> KindResult<()> {
        self.check_vertex_count()?;
        let [x, y, z] = *parsed.as_ref().unwrap_or(&[0.0; 3]);
        self.vertices.push(Vec3::new(x, y, z));
        parsed.map(|_| ())
    }

    fn vertex_normal(&mut self, parsed: KindResult<[f32; 6]>) -> KindResult<()> {
        self.check_vertex_count()?;
        let [x, y, z, nx, ny, nz] = *parsed.as_ref().unwrap_or(&[0.0; 6]);
        self.vertex_normals.push((Vec3::new(x, y, z), Vec3::new(nx, ny, nz)));
        parsed.map(|_| ())
    }

    fn tri(&mut self, indices: [i64; 3], line: u32) -> KindResult<()> {
        let corners = lookup(self.vertices.len(), indices, "vertex", "")?;
        self.check_primitive_count(1, 0)?;
        self.push_triangle(corners, false, line);
        Ok(())
    }

    fn tri_normal(&mut self, indices: [i64; 3], line: u32) -> KindResult<()> {
        let note = if indices.iter().all(|&i| usize::try_from(i).is_ok_and(|i| i < self.vertices.len())) {
            "; trinormal indexes the vertexnormal list, not the vertex list"
        } else {
            ""
        };
        let corners = lookup(self.vertex_normals.len(), indices, "vertexnormal", note)?;
        self.check_primitive_count(1, 0)?;
        self.push_triangle(corners, true, line);
        Ok(())
    }

    fn transform_command(&mut self, command: &str, args: &[&str], signature: &'static str) -> KindResult<()> {
        match command {
            "translate" => {
                let [x, y, z] = numbers64(args, signature)?;
                self.multiply(DMat4::from_translation(DVec3::new(x, y, z)));
            }
            "rotate" => {
                let [x, y, z, deg] = numbers64(args, signature)?;
                // In f64 (as every transform) so that a long but finite axis (1e30 0 0) does not
                // overflow to infinity.
                let axis = DVec3::new(x, y, z);
                let length = axis.length();
                if length == 0.0 {
                    let [x, y, z] = [x, y, z].map(|v| v as f32);
                    return Err(invalid(format!("rotation axis must not be zero, found {x} {y} {z}")));
                }
                self.multiply(DMat4::from_axis_angle(axis / length, deg.to_radians()));
            }
            "scale" => {
                let [x, y, z] = numbers64(args, signature)?;
                if x == 0.0 || y == 0.0 || z == 0.0 {
                    return Err(invalid(format!(
                        "scale factors must be non-zero, found {}",
                        as_written(args)
                    )));
                }
                self.multiply(DMat4::from_scale(DVec3::new(x, y, z)));
            }
            "pushTransform" => {
                let levels = self.limits.max_memory / BYTES_PER_STACK_LEVEL;
                if self.stack.len() as u64 > levels {
                    return Err(invalid(format!(
                        "more than {levels} levels of pushTransform open at once ({BYTES_PER_STACK_LEVEL} \
                         bytes each: {}; the memory budget is {}, see --max-memory)",
                        human_bytes(u128::from(levels) * u128::from(BYTES_PER_STACK_LEVEL)),
                        human_bytes(u128::from(self.limits.max_memory))
                    )));
                }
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
            _ => unreachable!("not a transform command: {command}"),
        }
        Ok(())
    }

    fn light_command(
        &mut self,
        command: &str,
        args: &[&str],
        signature: &'static str,
        line: u32,
    ) -> KindResult<()> {
        match command {
            "directional" => {
                let [x, y, z, r, g, b] = numbers(args, signature)?;
                let direction =
                    self.top().transform_vector3(DVec3::new(x.into(), y.into(), z.into())).as_vec3();
                // In f64: the squared length of a finite f32 vector can overflow f32.
                let length = direction.as_dvec3().length();
                if !direction.is_finite() {
                    return Err(invalid(format!(
                        "light direction {x} {y} {z} is not finite under the current transform ({})",
                        triple(direction)
                    )));
                }
                if !(length > 0.0 && (direction.as_dvec3() / length).as_vec3().is_finite()) {
                    return Err(invalid(format!("light direction must not be zero, found {x} {y} {z}")));
                }
                let color = colour(r, g, b)?;
                self.lights.push(LightDesc::Directional { direction, color });
            }
            "point" => {
                let [x, y, z, r, g, b] = numbers(args, signature)?;
                let position = self.top().transform_point3(position64(args, [x, y, z]));
                if !position.as_vec3().is_finite() {
                    return Err(invalid(format!(
                        "light position {x} {y} {z} is not finite under the current transform ({})",
                        triple(position.as_vec3())
                    )));
                }
                let color = colour(r, g, b)?;
                let attenuation = self.attenuation;
                self.lights.push(LightDesc::Point { position, color, attenuation });
            }
            "attenuation" => {
                let [c0, c1, c2] = numbers(args, signature)?;
                if c0 < 0.0 || c1 < 0.0 || c2 < 0.0 || c0 + c1 + c2 == 0.0 {
                    return Err(invalid(format!(
                        "attenuation must be non-negative and not all zero, found {}",
                        as_written(args)
                    )));
                }
                self.attenuation = Vec3::new(c0, c1, c2);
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
                    return Err(invalid(format!(
                        "radius must be positive, found {}",
                        as_written(&args[3..4])
                    )));
                }
                let center = self.top().transform_point3(position64(args, [v[0], v[1], v[2]]));
                if !center.as_vec3().is_finite() {
                    return Err(invalid(format!(
                        "light centre {} {} {} is not finite under the current transform ({})",
                        v[0],
                        v[1],
                        v[2],
                        triple(center.as_vec3())
                    )));
                }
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
            _ => unreachable!("not a light command: {command}"),
        }
        Ok(())
    }

    fn material_command(&mut self, command: &str, args: &[&str], signature: &'static str) -> KindResult<()> {
        match command {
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
            _ => unreachable!("not a material command: {command}"),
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

    /// Whether `triangles` and `spheres` more primitives (one in all) fit the count limit and the
    /// memory budget.
    fn check_primitive_count(&self, triangles: u64, spheres: u64) -> KindResult<()> {
        let count = (self.triangles.len() + self.spheres.len()) as u64;
        if count >= self.limits.max_primitives {
            let max = self.limits.max_primitives;
            return Err(invalid(format!(
                "more than {max} triangles and spheres (up to {BYTES_PER_PRIMITIVE} bytes each from the \
                 file to the render: {} of memory; the limit follows --max-memory)",
                human_bytes(u128::from(max) * u128::from(BYTES_PER_PRIMITIVE))
            )));
        }
        self.check_primitive_bytes(triangles, spheres)
    }

    /// Whether the primitives so far, `triangles` and `spheres` more, and the transforms they
    /// are placed under fit the memory budget at [`BYTES_PER_PRIMITIVE`], [`BYTES_PER_SPHERE`]
    /// and [`BYTES_PER_TRANSFORM`] each, the first transform free (so that for triangles under
    /// one transform [`Limits::max_primitives`], the same bound, is met first).
    fn check_primitive_bytes(&self, triangles: u64, spheres: u64) -> KindResult<()> {
        let (t, s, k) = (
            self.triangles.len() as u64 + triangles,
            self.spheres.len() as u64 + spheres,
            self.transforms.len() as u64,
        );
        let bytes = u128::from(t) * u128::from(BYTES_PER_PRIMITIVE)
            + u128::from(s) * u128::from(BYTES_PER_SPHERE)
            + u128::from(k.saturating_sub(1)) * u128::from(BYTES_PER_TRANSFORM);
        if bytes > u128::from(self.limits.max_memory) {
            let counted = |n: u64, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
            return Err(invalid(format!(
                "{}, {} and {} would take {} from the file to the render ({BYTES_PER_PRIMITIVE}, \
                 {BYTES_PER_SPHERE} and {BYTES_PER_TRANSFORM} bytes each, the first transform free); the memory \
                 budget is {} (see --max-memory)",
                counted(t, "triangle"),
                counted(s, "sphere"),
                counted(k, "transform"),
                human_bytes(bytes),
                human_bytes(u128::from(self.limits.max_memory))
            )));
        }
        Ok(())
    }

    fn top(&self) -> DMat4 {
        self.stack.last().expect("the stack always holds the base matrix").matrix
    }

    /// Right-multiplies the top of the stack, as OpenGL does.
    fn multiply(&mut self, m: DMat4) {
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

    /// The record of a loaded file, digested when the parse takes digests.
    fn input(&self, name: &str, bytes: &[u8]) -> InputFile {
        if self.digests { InputFile::new(name, bytes) } else { InputFile::undigested(name, bytes.len()) }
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
            // Only a regular file is read, once; the decoder gets its bytes, within what the
            // meshes and textures loaded so far leave of the budget.
            None => read_regular(&texture_path)
                .map_err(|e| crate::texture::TextureError::Read {
                    path: texture_path.clone(),
                    reason: e.to_string(),
                })
                .and_then(|bytes| {
                    self.inputs.push(self.input(texture, &bytes));
                    let room = self.limits.max_memory.saturating_sub(self.loaded_bytes + bytes.len() as u64);
                    Texture::decode(&bytes, &texture_path, room)
                })
                .map(|t| {
                    self.loaded_bytes += t.bytes();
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
                read_regular(&mesh_path)
                    .map_err(|e| crate::model::ModelError::Read {
                        path: mesh_path.clone(),
                        reason: e.to_string(),
                    })
                    .and_then(|bytes| {
                        self.inputs.push(self.input(mesh, &bytes));
                        let budget =
                            self.limits.max_memory.saturating_sub(self.loaded_bytes + bytes.len() as u64);
                        Mesh::parse_within(
                            &bytes,
                            &mesh_path,
                            usize::try_from(room).unwrap_or(usize::MAX),
                            budget,
                        )
                    })
                    .map(|m| {
                        self.loaded_bytes += m.bytes();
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

    /// Errors for the primitives that leave the range of `f32` under their transform, which the
    /// `f32` engines would never hit: a triangle corner, a sphere's extent or a model's vertex
    /// beyond ±`f32::MAX`, an ellipsoid flattened beyond [`MAX_FLATTENING`]. Merged into
    /// the errors in line order. Only transforms that could reach that far are looked at: for
    /// scenes within range, a pass over the vertices and one bound per transform.
    fn check_range(&mut self) {
        const REACH: f64 = f32::MAX as f64;
        // How far transform `m` can take a point within `v` of the origin on each axis.
        let reach = |m: &DMat4, v: f64| {
            (0..3)
                .map(|i| (0..3).map(|j| m.col(j)[i].abs()).sum::<f64>() * v + m.col(3)[i].abs())
                .fold(0.0, f64::max)
        };
        let mut found: Vec<(u32, &'static str, String)> = Vec::new();
        // The identity takes every finite vertex to itself: flat scenes skip the vertices.
        let moved = self.transforms.iter().any(|m| *m != DMat4::IDENTITY);
        let largest =
            |points: &mut dyn Iterator<Item = Vec3>| points.fold(0.0f32, |a, p| a.max(p.abs().max_element()));
        let far_vertex = if moved {
            f64::from(largest(&mut self.vertices.iter().copied()))
                .max(f64::from(largest(&mut self.vertex_normals.iter().map(|(p, _)| *p))))
        } else {
            0.0
        };
        let risky: Vec<bool> =
            self.transforms.iter().map(|m| moved && reach(m, far_vertex) > REACH).collect();
        if risky.iter().any(|&r| r) {
            for t in self.triangles.iter().filter(|t| risky[t.transform as usize]) {
                let m = &self.transforms[t.transform as usize];
                for (k, &c) in t.corners.iter().enumerate() {
                    let p =
                        if t.smooth { self.vertex_normals[c as usize].0 } else { self.vertices[c as usize] };
                    let q = m.transform_point3(p.as_dvec3()).as_vec3();
                    if !q.is_finite() {
                        let command = if t.smooth { "trinormal" } else { "tri" };
                        let message = format!(
                            "corner {} (vertex {c}: {}) is not finite under the current transform ({})",
                            k + 1,
                            triple(p),
                            triple(q)
                        );
                        found.push((t.line, command, message));
                        break;
                    }
                }
            }
        }
        // Each transform's flattening, the most any ellipsoid under it takes, once.
        let flattening: Vec<f64> = self
            .transforms
            .iter()
            .map(|m| {
                let linear = glam::DMat3::from_mat4(*m);
                let map = linear.inverse() * linear.determinant().abs().cbrt();
                [map.x_axis, map.y_axis, map.z_axis].iter().fold(0.0f64, |a, c| a.max(c.abs().max_element()))
            })
            .collect();
        for s in &self.spheres {
            let m = &self.transforms[s.transform as usize];
            let centre = m.transform_point3(s.center.as_dvec3());
            if reach(&DMat4::from_cols(m.x_axis, m.y_axis, m.z_axis, centre.extend(1.0)), f64::from(s.radius))
                > REACH
            {
                let message = format!(
                    "it reaches beyond the range of f32 (about ±3.4e38) under the current transform (centre {})",
                    triple(centre.as_vec3())
                );
                found.push((s.line, "sphere", message));
                continue;
            }
            let most = flattening[s.transform as usize];
            if most.is_nan() || most > MAX_FLATTENING {
                let message = format!(
                    "the current transform flattens it too far to trace in f32 (its axes in a ratio of \
                     {:.1e}, at most {:.0e})",
                    most.powf(1.5),
                    MAX_FLATTENING.powf(1.5)
                );
                found.push((s.line, "sphere", message));
            }
        }
        for model in &self.models {
            let mesh = &self.meshes[model.mesh as usize];
            let (lo, hi) = mesh.bounds();
            let far = f64::from(lo.abs().max(hi.abs()).max_element());
            let m = &self.transforms[model.transform as usize];
            // The bound first; the vertices only where it does not hold.
            if reach(m, far) > REACH
                && mesh.positions.iter().any(|p| !m.transform_point3(p.as_dvec3()).as_vec3().is_finite())
            {
                let message =
                    "the mesh reaches beyond the range of f32 (about ±3.4e38) under the current transform"
                        .to_string();
                found.push((model.line, "model", message));
            }
        }
        if found.is_empty() {
            return;
        }
        let path = self.path.clone();
        let mut all: Vec<SceneError> = std::mem::take(&mut self.errors);
        all.extend(found.into_iter().map(|(line, command, message)| SceneError {
            span: Span { file: path.clone(), line },
            command: command.to_string(),
            kind: SceneErrorKind::Invalid(message),
        }));
        // Errors about the whole file (line 0) stay last.
        all.sort_by_key(|e| if e.span.line == 0 { u32::MAX } else { e.span.line });
        if all.len() > MAX_ERRORS {
            self.more_errors += (all.len() - MAX_ERRORS) as u64;
            all.truncate(MAX_ERRORS);
        }
        self.errors = all;
    }

    fn new_object(&mut self, transform: u32, first_line: u32) -> u32 {
        self.objects.push(ObjectDesc { transform, first_line });
        (self.objects.len() - 1) as u32
    }

    /// A triangle over `corners` of the vertex list, or of the vertex-normal list if `smooth`.
    fn push_triangle(&mut self, corners: [u32; 3], smooth: bool, line: u32) {
        let transform = self.transform_index();
        let object = self.current_object(transform, line);
        let material = self.material_index();
        self.triangles.push(TriangleDesc { corners, smooth, transform, material, object, line });
    }

    /// The object triangles join: the current one, or a new one under `transform` starting on
    /// `line`.
    fn current_object(&mut self, transform: u32, line: u32) -> u32 {
        match self.object {
            Some(object) => object,
            None => {
                let object = self.new_object(transform, line);
                self.object = Some(object);
                object
            }
        }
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
        self.check_range();
        if !self.size_seen {
            self.error(0, "", SceneErrorKind::Missing("no `size w h` command".to_string()));
        }
        if !self.camera_seen {
            self.error(0, "", SceneErrorKind::Missing("no `camera eye center up fovy` command".to_string()));
        }
        if self.more_errors > 0 {
            let span = Span { file: self.path.clone(), line: 0 };
            let kind = SceneErrorKind::More(self.more_errors);
            self.errors.push(SceneError { span, command: String::new(), kind });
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
            max_depth_line: self.max_depth_line,
            output: self.output,
            camera: self.camera.expect("checked above"),
            cameras: self.cameras,
            vertices: self.vertices,
            vertex_normals: self.vertex_normals,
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
            inputs: self.inputs,
        })
    }
}

/// The largest entry of an ellipsoid's unit-determinant map `L` (`compile`'s `world_from_unit`
/// inverted) that its kernels trace: `|L·d|²` must stay within `f32` for every unit direction
/// and for origins up to 10⁴ away, so the ellipsoid's axes may differ by a factor of up to
/// 10^22.5 (a scale of 1e-30 on one axis is refused, 1e-20 is traced).
const MAX_FLATTENING: f64 = 1e15;

/// `why` ([`check_camera`]'s answer), with the fovy as written where it is about the fovy and
/// the text reads as another number in `f32` (`179.999999999` is 180).
fn fovy_as_written(why: String, text: &str) -> String {
    match why.strip_prefix(FOVY_RANGE) {
        Some(found) if text.parse::<f64>().ok() != found.parse::<f64>().ok() => {
            format!("{FOVY_RANGE}{text} ({found} in f32)")
        }
        Some(_) => format!("{FOVY_RANGE}{text}"),
        None => why,
    }
}

/// The start of [`check_camera`]'s message about the fovy, before the value found.
const FOVY_RANGE: &str = "fovy must be more than 0 and less than 180 degrees, found ";

/// Parameters as read, for a message about their values: as written, and a number that is not
/// zero but reads as 0 (under about 1.4e-45 in `f32`, 4.9e-324 in `f64`) says so.
#[cold]
fn as_written(texts: &[&str]) -> String {
    // A number whose digits before the exponent are not all zero, read as 0 (1e-46, 1e-400).
    let underflows = |t: &&str| {
        let mantissa = t.split(['e', 'E']).next().unwrap_or("");
        t.parse::<f32>() == Ok(0.0) && mantissa.bytes().any(|b| (b'1'..=b'9').contains(&b))
    };
    let written = super::error::echo(&texts.join(" "));
    if texts.iter().any(underflows) {
        format!("{written} (a number too small to hold: it reads as 0)")
    } else {
        written
    }
}

fn invalid(message: String) -> SceneErrorKind {
    SceneErrorKind::Invalid(message)
}

/// Every command of the format with its family and the names of its parameters.
const COMMANDS: [(&str, Family, &str); 29] = [
    ("size", Family::Image, "width height"),
    ("maxdepth", Family::Image, "depth"),
    ("output", Family::Image, "file name"),
    ("camera", Family::Image, "eyex eyey eyez centerx centery centerz upx upy upz fovy"),
    ("sphere", Family::Geometry, "x y z radius"),
    ("maxverts", Family::Geometry, "count"),
    ("maxvertnorms", Family::Geometry, "count"),
    ("vertex", Family::Geometry, "x y z"),
    ("vertexnormal", Family::Geometry, "x y z nx ny nz"),
    ("tri", Family::Geometry, "v1 v2 v3"),
    ("trinormal", Family::Geometry, "v1 v2 v3"),
    ("translate", Family::Transform, "x y z"),
    ("rotate", Family::Transform, "x y z angle"),
    ("scale", Family::Transform, "x y z"),
    ("pushTransform", Family::Transform, ""),
    ("popTransform", Family::Transform, ""),
    ("directional", Family::Light, "x y z r g b"),
    ("point", Family::Light, "x y z r g b"),
    ("attenuation", Family::Light, "const linear quadratic"),
    ("ambient", Family::Material, "r g b"),
    ("diffuse", Family::Material, "r g b"),
    ("specular", Family::Material, "r g b"),
    ("emission", Family::Material, "r g b"),
    ("shininess", Family::Material, "exponent"),
    // The extension: area lights, refraction, translucency, textured OBJ models.
    ("area", Family::Light, "x y z radius r g b"),
    ("areasamples", Family::Light, "count"),
    ("dielectric", Family::Material, "index"),
    ("translucency", Family::Material, "share"),
    ("model", Family::Geometry, "texture mesh"),
];

/// The family and the parameter names of a command, `None` for an unknown command.
fn lookup_command(command: &str) -> Option<(Family, &'static str)> {
    COMMANDS.iter().find(|(name, ..)| *name == command).map(|&(_, family, signature)| (family, signature))
}

/// A known command that `command` is probably a misspelling of: the same but for letter case, or
/// at most two edits away.
fn suggest(command: &str) -> Option<&'static str> {
    let names = COMMANDS.iter().map(|(name, ..)| *name);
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
        match text.parse::<f32>() {
            Ok(parsed) if parsed.is_finite() => *value = parsed,
            parsed => return Err(not_a_finite_number(parsed.ok(), i, signature, text)),
        }
    }
    Ok(values)
}

/// [`numbers`] read as `f64` (for transforms, which are composed in `f64`): the same checks and
/// messages, a value being too large when it is too large for `f32`.
fn numbers64<const N: usize>(args: &[&str], signature: &'static str) -> KindResult<[f64; N]> {
    let checked: [f32; N] = numbers(args, signature)?;
    let tokens: [&str; N] = count(args, signature)?;
    let mut values = checked.map(f64::from);
    for (value, text) in values.iter_mut().zip(tokens) {
        if let Ok(parsed) = text.parse::<f64>() {
            *value = parsed;
        }
    }
    Ok(values)
}

/// The first three parameters as `f64` (a light's position), given that [`numbers`] accepted
/// them as `xyz`.
fn position64(args: &[&str], xyz: [f32; 3]) -> DVec3 {
    let at = |i: usize| args[i].parse::<f64>().unwrap_or(f64::from(xyz[i]));
    DVec3::new(at(0), at(1), at(2))
}

/// The error of parameter `i` (0-based), `text`, that is not a finite number (`parsed` is what
/// it parsed to, if anything).
#[cold]
fn not_a_finite_number(parsed: Option<f32>, i: usize, signature: &'static str, text: &str) -> SceneErrorKind {
    let (index, name, text) = (i + 1, name(signature, i), text.to_string());
    let Some(parsed) = parsed else {
        return SceneErrorKind::NotANumber { index, name, text };
    };
    // `nan`, `inf` and `infinity` are words; anything else that parses to infinity is a number
    // too large for f32 (1e40).
    let word = text.trim_start_matches(['+', '-']).to_ascii_lowercase();
    if parsed.is_nan() || word.starts_with("inf") {
        return SceneErrorKind::NotFinite { index, name, text };
    }
    SceneErrorKind::TooLarge { index, name, text, max: "about 3.4e38" }
}

fn integers<const N: usize>(args: &[&str], signature: &'static str) -> KindResult<[i64; N]> {
    let tokens: [&str; N] = count(args, signature)?;
    let mut values = [0; N];
    for (i, (value, text)) in values.iter_mut().zip(tokens).enumerate() {
        *value = match text.parse::<i64>() {
            Ok(v) => v,
            Err(e) => {
                let (index, name, text) = (i + 1, name(signature, i), text.to_string());
                if matches!(e.kind(), IntErrorKind::PosOverflow) {
                    return Err(SceneErrorKind::TooLarge { index, name, text, max: "9223372036854775807" });
                }
                if matches!(e.kind(), IntErrorKind::NegOverflow) {
                    return Err(SceneErrorKind::TooSmall { index, name, text, min: "-9223372036854775808" });
                }
                return Err(SceneErrorKind::NotAnInteger { index, name, text });
            }
        };
    }
    Ok(values)
}

/// Checks three indices into a list of `len` items (vertices or vertex normals).
fn lookup(len: usize, indices: [i64; 3], what: &'static str, note: &'static str) -> KindResult<[u32; 3]> {
    let get = |index: i64| {
        if index < 0 {
            return Err(SceneErrorKind::NegativeIndex { what, index });
        }
        // The lists never hold more than u32::MAX items (`max_vertices` is at most that).
        u32::try_from(index).ok().filter(|&i| (i as usize) < len).ok_or(SceneErrorKind::IndexOutOfRange {
            what,
            index,
            count: len,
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
        return Err(format!("{FOVY_RANGE}{}", camera.fovy_deg));
    }
    // The camera frame as the renderer derives it, in single precision (compile::Camera::new):
    // every vector finite and of unit length, or the image would be black or NaN.
    let offset = camera.eye - camera.center;
    if !offset.is_finite() {
        return Err(format!(
            "eye minus center ({} minus {}) overflows single precision (about ±3.4e38); bring the \
             two points closer together",
            triple(camera.eye),
            triple(camera.center)
        ));
    }
    let unit = |v: Vec3| v.is_finite() && (v.length() - 1.0).abs() < 1e-3;
    let w = offset.normalize();
    if !unit(w) {
        return Err(format!(
            "eye and center ({} and {}) are too close to give a view direction in single precision",
            triple(camera.eye),
            triple(camera.center)
        ));
    }
    if !unit(camera.up.normalize()) {
        return Err(format!(
            "up ({}) is too short to give a direction in single precision",
            triple(camera.up)
        ));
    }
    let u = camera.up.cross(w).normalize();
    if !unit(u) || !unit(w.cross(u)) {
        return Err(format!(
            "up ({}) and the view direction ({}) give no camera frame in single precision (nearly \
             parallel, or too short)",
            triple(camera.up),
            triple(-offset)
        ));
    }
    let tan = (camera.fovy_deg.to_radians() * 0.5).tan();
    if !(tan.is_finite() && tan > 0.0) {
        return Err(format!("fovy {} gives no finite field of view", camera.fovy_deg));
    }
    Ok(())
}

fn triple(v: Vec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

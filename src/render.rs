//! The whole render in one place: parse → compile → tiles → shade → image.

use crate::compile::{CompileOptions, CompiledScene, compile};
use crate::image_io::{self, ImageIoError};
use crate::scene::{CameraDesc, Limits, SceneDesc, SceneErrors};
use crate::shade::{PixelSample, RayCounts, TileScratch, shade_tile, shadow_rays_per_point};
use crate::trace::stream::{Engine, Packings, Tracer};
use crate::util::fs::{ConfineError, OutputDir, OverInput, human_bytes, read_regular_on};
use crate::util::pool::run_pinned;
use crate::util::rect::{PixelRect, TileWriter, tiles_in};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// How to render.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Worker threads, each pinned to a core (round robin when there are more threads than cores).
    pub threads: usize,
    pub engine: Engine,
    /// How the packet engine packs each ray kind.
    pub packings: Packings,
    /// Tile edge in pixels; `None` (the default): the edge [`tile_size`] picks for the scene.
    pub tile_size: Option<u32>,
    /// How to compile, with every pixel-changing setting ([`CompileOptions::settings`]).
    pub compile: CompileOptions,
    /// Render only this part of the image (`--tile K/N`, `--crop`) into a partial image.
    pub part: Option<Part>,
    /// Which camera of the scene to render from (`--camera`, `--all-cameras`, `--view`).
    pub camera: CameraChoice,
    /// Render at another resolution than the scene's `size` (`--scale`, `--size`), with the same
    /// vertical field of view; tiles and crops are parts of the new image.
    pub resolution: Option<Resolution>,
    /// The memory budget in bytes (`--max-memory`; default [`crate::util::memory::default_budget`]):
    /// the scene's counts, meshes, textures and the image are checked against it before they are
    /// allocated ([`Limits::for_memory`]).
    pub max_memory: Option<u64>,
}

/// A preview's resolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Resolution {
    /// The scene's size times this factor, each side rounded and at least 1 (`--scale F`).
    Scale(f64),
    /// Exactly this width and height (`--size W H`).
    Size(u32, u32),
}

impl Resolution {
    /// The image size for a scene of `width × height`, or why it is refused (empty, or more than
    /// `max_pixels`).
    pub fn size(&self, width: u32, height: u32, max_pixels: u64) -> Result<(u32, u32), String> {
        let (w, h) = match *self {
            Resolution::Scale(f) => {
                let side = |n: u32| (f64::from(n) * f).round().max(1.0);
                (side(width), side(height))
            }
            Resolution::Size(w, h) => (f64::from(w), f64::from(h)),
        };
        if w < 1.0 || h < 1.0 {
            return Err(format!("--size {w} {h}: the image needs at least one pixel each way"));
        }
        if w * h > max_pixels as f64 {
            return Err(format!(
                "a {w}x{h} image ({}) is over the limit of {max_pixels} pixels",
                match self {
                    Resolution::Scale(f) => format!("--scale {f} of {width}x{height}"),
                    Resolution::Size(..) => "--size".to_string(),
                }
            ));
        }
        Ok((w as u32, h as u32))
    }
}

/// Which camera a render looks through.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum CameraChoice {
    /// The scene's camera: its last `camera` line, as in the course.
    #[default]
    Scene,
    /// Camera position `n` (1-based) of [`SceneDesc::cameras`], in file order, `#camera`
    /// comments included (`--camera N`).
    Index(u32),
    /// Every camera position of the file, one image each, named `<stem>.camera-N.<ext>`
    /// (`--all-cameras`).
    All,
    /// A camera given on the command line (`--view`), already checked with
    /// [`crate::scene::check_camera`].
    View(CameraDesc),
}

/// A part of the image for distributed rendering.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// Band `index` (1-based) of `count` horizontal bands of (nearly) equal height.
    Band { index: u32, count: u32 },
    /// Columns `x0..x1`, rows `y0..y1`.
    Rect(PixelRect),
}

impl Part {
    /// The pixels of this part in a `width × height` image, or why it has none.
    pub fn rect(&self, width: u32, height: u32) -> Result<PixelRect, String> {
        match *self {
            Part::Band { index, count } => {
                if count == 0 || index == 0 || index > count {
                    return Err(format!("tile {index}/{count}: K must be from 1 to N"));
                }
                if count > height {
                    return Err(format!("tile {index}/{count}: the image has only {height} rows"));
                }
                let row = |k: u32| (u64::from(height) * u64::from(k) / u64::from(count)) as u32;
                Ok(PixelRect { x0: 0, y0: row(index - 1), x1: width, y1: row(index) })
            }
            Part::Rect(t) => {
                if t.x0 >= t.x1 || t.y0 >= t.y1 || t.x1 > width || t.y1 > height {
                    return Err(format!(
                        "crop {} {} {} {} is not a non-empty rectangle inside the {width}x{height} image \
                         (x0 < x1 <= {width}, y0 < y1 <= {height})",
                        t.x0, t.y0, t.x1, t.y1
                    ));
                }
                Ok(t)
            }
        }
    }

    /// The default file name of the partial image, beside the full image `full`.
    pub fn file_name(&self, full: &Path) -> PathBuf {
        let stem = full.file_stem().map_or("out".into(), |s| s.to_string_lossy());
        let name = match *self {
            Part::Band { index, count } => format!("{stem}.part-{index}-of-{count}.png"),
            Part::Rect(t) => format!("{stem}.crop-{}-{}-{}-{}.png", t.x0, t.y0, t.x1, t.y1),
        };
        full.with_file_name(name)
    }
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            threads: crate::util::pool::cores(),
            engine: Engine::Packet,
            packings: Packings::default(),
            tile_size: None,
            compile: CompileOptions::default(),
            part: None,
            camera: CameraChoice::Scene,
            resolution: None,
            max_memory: None,
        }
    }
}

/// A finished render: linear RGB, row-major from the top left of `region`.
pub struct Rendered {
    /// Size of the pixels held: the region's, which is the whole image unless a part was asked for.
    pub width: u32,
    pub height: u32,
    /// The pixels rendered, in the full image's coordinates.
    pub region: PixelRect,
    pub pixels: Vec<Vec3>,
    pub counts: RayCounts,
    pub time: Duration,
    /// The tile edge rendered with, in pixels ([`tile_size`]).
    pub tile_size: u32,
}

pub use crate::util::pool::MAX_THREADS;

/// Why [`render`] returned no image.
#[derive(Debug, thiserror::Error)]
pub enum Stopped {
    #[error("cancelled")]
    Cancelled,
    /// [`RenderOptions::part`] does not fit the image.
    #[error("{0}")]
    BadPart(String),
    /// A worker thread could not be started (the system's thread or memory limits).
    #[error("cannot start a render thread: {0}")]
    Spawn(std::io::Error),
}

/// Renders a compiled scene. `progress` is called with (tiles done, tiles in all) as tiles finish;
/// `cancel`, when set, stops the workers at the next tile and the result is [`Stopped::Cancelled`].
/// `options.threads` is clamped to 1 ..= [`MAX_THREADS`] and to the number of tiles.
pub fn render(
    scene: &CompiledScene,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(usize, usize) + Sync)>,
    cancel: Option<&AtomicBool>,
) -> Result<Rendered, Stopped> {
    let start = Instant::now();
    let region = match options.part.map(|p| p.rect(scene.width, scene.height)) {
        None => PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height },
        Some(r) => r.map_err(Stopped::BadPart)?,
    };
    // The full image's tile grid, clipped to the region; a pixel's value depends only on the
    // pixel, so any grid gives the same image.
    let tile_size = tile_size(scene, options.tile_size);
    let tiles = tiles_in(scene.width, scene.height, tile_size, &region);
    let done = AtomicUsize::new(0);
    let cancelled = || cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    let spp = scene.settings.spp.max(1);
    // Each worker writes its tiles straight into the image.
    let mut pixels = vec![Vec3::ZERO; region.pixel_count()];
    let image = TileWriter::new(&mut pixels, region, &tiles, tile_size);
    let outs = run_pinned(
        options.threads,
        tiles.len(),
        |_| (Tracer::new(scene, options.engine), TileScratch::default(), Vec::new(), Vec::new()),
        |(tracer, scratch, out, sample_out), t| {
            if cancelled() {
                return None;
            }
            let mut counts = RayCounts::default();
            for index in 0..spp {
                let sample = PixelSample { index, count: spp };
                let into = if index == 0 { &mut *out } else { &mut *sample_out };
                counts.add(&shade_tile(tracer, &options.packings, &tiles[t], sample, scratch, into));
                if index > 0 {
                    for (sum, c) in out.iter_mut().zip(sample_out.iter()) {
                        *sum += *c;
                    }
                }
            }
            if spp > 1 {
                let scale = 1.0 / spp as f32;
                for c in out.iter_mut() {
                    *c *= scale;
                }
            }
            image.write(t, out);
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = progress {
                p(n, tiles.len());
            }
            Some(counts)
        },
    )
    .map_err(Stopped::Spawn)?;
    if cancelled() {
        return Err(Stopped::Cancelled);
    }
    let mut counts = RayCounts::default();
    for done in outs {
        counts.add(&done.expect("every tile is rendered unless cancelled"));
    }
    Ok(Rendered {
        width: region.width(),
        height: region.height(),
        region,
        pixels,
        counts,
        time: start.elapsed(),
        tile_size,
    })
}

/// Bytes a worker holds per shadow ray it queues (the ray, its pixel and contribution, and the
/// light sample position of translucent scenes).
const SHADOW_RAY_BYTES: u64 =
    (size_of::<crate::trace::Ray>() + size_of::<(u32, Vec3)>() + size_of::<Option<Vec3>>()) as u64;

/// What one worker may hold for the shadow rays of one tile.
pub const SHADOW_BUDGET_BYTES: u64 = 256 << 20;

/// Rays of one pixel's ray tree at its widest depth: 1 without translucency (a hit spawns at
/// most one secondary ray), else `2^(maxdepth − 1)` up to [`crate::shade::MAX_LEVEL_WIDTH`].
fn tree_width(scene: &CompiledScene) -> u64 {
    if !scene.features.translucency {
        return 1;
    }
    let doubling = 1u64.checked_shl(scene.max_depth.saturating_sub(1)).unwrap_or(u64::MAX);
    doubling.min(crate::shade::MAX_LEVEL_WIDTH)
}

/// The tile edge a render of `scene` uses: `asked`, else [`TILE_EDGE`] where a tile's widest
/// level of rays takes at most [`TILE_RAY_BYTES`] at that edge and [`TILE_EDGE_HEAVY`] where it
/// takes more; at least 1, and never more than the edge whose shadow rays fit
/// [`SHADOW_BUDGET_BYTES`]. Pixels do not depend on it: it sets how many rays a stream holds
/// (a 32×32 tile's mirror rays fill whole groups of [`crate::trace::stream::GROUP`] packets,
/// a 16×16 tile's at most half of one) and how much a worker holds at once.
pub fn tile_size(scene: &CompiledScene, asked: Option<u32>) -> u32 {
    let edge = asked.unwrap_or_else(|| {
        let tile_rays = u64::from(TILE_EDGE * TILE_EDGE).saturating_mul(pixel_rays(scene));
        if tile_rays.saturating_mul(SHADOW_RAY_BYTES) <= TILE_RAY_BYTES { TILE_EDGE } else { TILE_EDGE_HEAVY }
    });
    edge.max(1).min(tile_size_for(scene).unwrap_or(1))
}

/// The tile edge of scenes whose pixels queue few rays. Render stage against 16×16 tiles (two
/// threads, eight alternated runs, median, over two or three batches): scene7 −7.3% to −9.4%,
/// scene5 −5.9% to −8.6%, models-ogre −6.8% to −7.0%, bumpy-1m −4.6% to −7.5%, scene6 −3.3% to
/// −4.5%, copies-ogre −2.6% to −3.0%, copies-beast −1.5% and +1.9%; on one thread scene7 −5.3%,
/// bumpy-1m −4.0%, copies-beast −2.4%. Edges of 24, 48 and 64 did no better than 32
/// (docs/performance.md, "Tiles of 32×32 pixels").
pub const TILE_EDGE: u32 = 32;

/// The tile edge of scenes whose pixels queue many rays (area-light samples, translucent ray
/// trees): dice and table rendered 0.7–1.1% slower in 32×32 tiles and peaked at 46–57 MiB
/// instead of 26 MiB.
pub const TILE_EDGE_HEAVY: u32 = 16;

/// Bytes of queued rays (the widest level of every pixel's tree, each pixel's shadow rays
/// included) up to which a tile is [`TILE_EDGE`] wide: half of a 1 MiB L2, eight rays a pixel
/// at 32×32.
pub const TILE_RAY_BYTES: u64 = 512 << 10;

/// Rays of one pixel at the widest level of its tree, each with its shading points' shadow
/// rays, up to the ray cap ([`crate::shade::MAX_RAYS_PER_PIXEL`]).
fn pixel_rays(scene: &CompiledScene) -> u64 {
    let point = shadow_rays_per_point(scene).max(1);
    tree_width(scene).saturating_mul(1 + point).min(crate::shade::MAX_RAYS_PER_PIXEL + point)
}

/// The largest tile edge whose shadow rays fit [`SHADOW_BUDGET_BYTES`] at the widest depth of
/// the ray tree (pixels do not depend on the tile size, so many area-light samples and deep
/// translucent trees shrink the tiles, not the image), or `None` if not even the rays of one
/// shading point fit.
fn tile_size_for(scene: &CompiledScene) -> Option<u32> {
    let point = shadow_rays_per_point(scene).max(1);
    if point.saturating_mul(SHADOW_RAY_BYTES) > SHADOW_BUDGET_BYTES {
        return None;
    }
    // The ray cap bounds what one pixel holds, however wide its tree.
    let rays = pixel_rays(scene);
    let pixels = (SHADOW_BUDGET_BYTES / rays.saturating_mul(SHADOW_RAY_BYTES)).max(1);
    Some((pixels as f64).sqrt().floor().clamp(1.0, 4096.0) as u32)
}

/// The lines that make shading points expensive, each after `; `: `areasamples` (or
/// `--area-samples`) and the area lights.
fn sample_lines(desc: &SceneDesc, override_samples: Option<u32>) -> String {
    let mut parts = Vec::new();
    match (override_samples, desc.area_samples) {
        (Some(n), _) => parts.push(format!("--area-samples {n}")),
        (None, Some((n, line))) => parts.push(format!("areasamples {n} at line {line}")),
        (None, None) => {}
    }
    let lines: Vec<String> = desc.area_lights.iter().take(8).map(|l| l.line.to_string()).collect();
    if !lines.is_empty() {
        let more = if desc.area_lights.len() > 8 { ", …" } else { "" };
        let (noun, at) = if lines.len() == 1 { ("area light", "line") } else { ("area lights", "lines") };
        parts.push(format!("{noun} at {at} {}{more}", lines.join(", ")));
    }
    parts.iter().map(|p| format!("; {p}")).collect()
}

/// Errors of a whole render run.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{0}")]
    Scene(#[from] SceneErrors),
    #[error("{0}")]
    Image(#[from] ImageIoError),
    #[error("render interrupted; {0} left untouched")]
    Cancelled(PathBuf),
    /// So many lights and area-light samples that one pixel's shadow rays exceed the budget.
    #[error(
        "{}: {rays} shadow rays per shading point ({lights} lights, {samples} samples per area light{lines}) \
         would need {} of memory per pixel; the limit is {}",
        .scene.display(),
        human_bytes(*.bytes),
        human_bytes(SHADOW_BUDGET_BYTES)
    )]
    TooManySamples { scene: PathBuf, rays: u64, lights: usize, samples: u32, bytes: u64, lines: String },
    /// One shading point alone would trace more rays than a pixel may.
    #[error(
        "{}: {rays} shadow rays per shading point ({lights} lights, {samples} samples per area light{lines}) \
         are over the cap of {} rays per pixel",
        .scene.display(),
        crate::shade::MAX_RAYS_PER_PIXEL
    )]
    TooManyRays { scene: PathBuf, rays: u64, lights: usize, samples: u32, lines: String },
    /// A worker thread could not be started.
    #[error("cannot start {threads} render threads: {source} (try fewer with --threads)")]
    Spawn {
        threads: usize,
        #[source]
        source: std::io::Error,
    },
    /// An image that would replace the scene it is rendered from.
    #[error("{0}")]
    OverInput(#[from] OverInput),
    /// A `--tile` or `--crop` that does not fit the image.
    #[error("{}: {message}", .scene.display())]
    Part { scene: PathBuf, message: String },
    /// The image's folder is missing or not a folder, or the image's name is a folder: found before
    /// the render, not after it.
    #[error("{}: {message}", .path.display())]
    OutputPlace { path: PathBuf, message: String },
    /// A `--scale` or `--size` that gives no image or too large a one.
    #[error("{}: {message}", .scene.display())]
    Resolution { scene: PathBuf, message: String },
    /// A `--camera N` the scene does not have.
    #[error("{}: {message}", .scene.display())]
    Camera { scene: PathBuf, message: String },
}

/// Where the image of a scene goes: `override_path` if given, else the scene's `output` relative to
/// the scene file's folder, else the scene's name with `.png` beside it.
pub fn output_path(desc: &SceneDesc, override_path: Option<&Path>) -> PathBuf {
    if let Some(p) = override_path {
        return p.to_path_buf();
    }
    let dir = desc.path.parent().unwrap_or(Path::new(""));
    match &desc.output {
        Some((name, _)) => dir.join(name),
        None => {
            let stem = desc.path.file_stem().map_or("out".into(), |s| s.to_string_lossy());
            dir.join(format!("{stem}.png"))
        }
    }
}

/// Where a scene may write: its `output` must name a file in the scene's folder or below it.
/// `-o` on the command line lifts the check (the person running rt chose the place).
pub fn checked_output_path(desc: &SceneDesc, override_path: Option<&Path>) -> Result<PathBuf, SceneErrors> {
    let refused = match (&desc.output, override_path) {
        (Some((name, line)), None) => {
            check_inside(Path::new(name)).err().map(|why| (name, line, why.to_string()))
        }
        _ => None,
    };
    if let Some((name, line, why)) = refused {
        let span = crate::scene::Span { file: desc.path.clone(), line: *line };
        let kind = crate::scene::SceneErrorKind::Invalid(format!(
            "`{name}` {why}; a scene may only write inside its own folder (name the file with -o to \
             write elsewhere)"
        ));
        return Err(SceneErrors::Parse(vec![crate::scene::SceneError {
            span,
            command: "output".to_string(),
            kind,
        }]));
    }
    Ok(output_path(desc, override_path))
}

/// The folder the images of a scene go into, opened now and used for every write of the run (see
/// [`OutputDir`]). A scene's own `output` is opened below the scene's folder component by
/// component, refusing a symbolic link anywhere on the way or as the file itself (a scene error
/// at the `output` line); `-o`, or no `output`, opens the folder as named. Fails with a write
/// error (status 1) when the folder cannot be opened.
fn output_dir(
    desc: &SceneDesc,
    override_path: Option<&Path>,
    output: &Path,
) -> Result<OutputDir, RenderError> {
    let io_err = |source| RenderError::Image(ImageIoError::Write { path: output.to_path_buf(), source });
    let (Some((name, line)), None) = (&desc.output, override_path) else {
        return OutputDir::of(output).map_err(io_err);
    };
    let refuse = |why: String| {
        let span = crate::scene::Span { file: desc.path.clone(), line: *line };
        let kind = crate::scene::SceneErrorKind::Invalid(format!(
            "`{}` {why}; a scene may only write inside its own folder, through no symbolic link \
             (name the file with -o to write elsewhere)",
            crate::scene::echo(name)
        ));
        RenderError::Scene(SceneErrors::Parse(vec![crate::scene::SceneError {
            span,
            command: "output".to_string(),
            kind,
        }]))
    };
    let scene_dir = desc.path.parent().unwrap_or(Path::new(""));
    let relative = Path::new(name).parent().unwrap_or(Path::new(""));
    let dir = match OutputDir::open_confined(scene_dir, relative) {
        Ok(dir) => dir,
        Err(ConfineError::Link(at)) => {
            return Err(refuse(format!("goes through the symbolic link `{}`", at.display())));
        }
        Err(ConfineError::Io(source)) => return Err(io_err(source)),
    };
    if let Some(file) = Path::new(name).file_name().filter(|f| dir.is_link(f)) {
        return Err(refuse(format!("is the symbolic link `{}`", Path::new(file).display())));
    }
    Ok(dir)
}

/// `Ok` if `path` is relative and never climbs above its starting folder (`a/../b` is fine,
/// `../b` and `a/../../b` are not).
pub fn check_inside(path: &Path) -> Result<(), &'static str> {
    use std::path::Component;
    let mut depth = 0usize;
    for c in path.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => return Err("is an absolute path"),
            Component::ParentDir => {
                depth = depth.checked_sub(1).ok_or("climbs out of the scene's folder with `..`")?
            }
            Component::CurDir => {}
            Component::Normal(_) => depth += 1,
        }
    }
    if depth == 0 {
        return Err("names the scene's folder, not a file");
    }
    Ok(())
}

/// Figures of one run, for the summary line and `--stats-json`.
pub struct Summary {
    pub output: PathBuf,
    /// Size of the full image.
    pub width: u32,
    pub height: u32,
    /// The pixels rendered when only a part was (`--tile`, `--crop`).
    pub part: Option<PixelRect>,
    /// Time to encode and write the image.
    pub write: Duration,
    pub triangles: usize,
    pub spheres: usize,
    pub parse: Duration,
    /// The whole compile: transforms, arrays, the BVH and the rest.
    pub compile: Duration,
    /// The BVH build alone (part of `compile`).
    pub bvh: Duration,
    pub render: Duration,
    pub counts: RayCounts,
    /// When some pixels reached [`crate::shade::MAX_RAYS_PER_PIXEL`]: what in the scene made
    /// their ray trees so large, with lines.
    pub capped_by: Option<String>,
    /// The scene file rendered.
    pub scene: PathBuf,
    /// Everything the render was asked for.
    pub settings: Settings,
    /// Peak RSS per stage and the traversal's bytes (`memory` of `--stats-json`).
    pub memory: Memory,
}

/// Memory of a run: the process's peak resident set at the end of each stage (the peak so far,
/// so each is at least the one before; 0 where the system does not say), and the bytes the
/// traversal reads.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Memory {
    /// Peak RSS in bytes once the scene is parsed (text, description, meshes and textures).
    pub peak_rss_parse: u64,
    /// Peak RSS in bytes once the scene is compiled (the BVH build's peak included).
    pub peak_rss_compile: u64,
    /// Peak RSS in bytes once this image is rendered and written.
    pub peak_rss_render: u64,
    /// Bytes of the BVH nodes and primitive arrays the traversal reads.
    pub trace_bytes: u64,
    /// `trace_bytes` per primitive (triangles and spheres).
    pub bytes_per_primitive: f64,
}

/// The settings of a render as they took effect: the options, with the scene's own values where
/// the options left them to it.
#[derive(Clone, Debug)]
pub struct Settings {
    pub options: RenderOptions,
    /// Shadow samples per area light: `--area-samples`, else the scene's `areasamples`.
    pub area_samples: u32,
    pub max_depth: u32,
    /// The camera position's number in the file (`--camera`, `--all-cameras`), if chosen by number.
    pub camera_number: Option<u32>,
    pub camera: CameraDesc,
    /// The preset the BVH was built with: `--bvh`, or the one `auto` picked.
    pub bvh_preset: crate::compile::BvhQuality,
    /// The bound on the run's rays that `--bvh auto` chose from ([`crate::compile::expected_rays`]
    /// of every image rendered).
    pub expected_rays: u64,
    /// The tile edge rendered with, in pixels ([`tile_size`]).
    pub tile_size: u32,
}

/// A unit enum variant as its command-line value: `VeryFast` → `very-fast`.
fn kebab(debug: impl std::fmt::Debug) -> String {
    let mut out = String::new();
    for (i, c) in format!("{debug:?}").chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('-');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

impl Settings {
    /// The settings as a JSON object (`settings` of `--stats-json`).
    pub fn json(&self) -> serde_json::Value {
        let o = &self.options;
        let c = &self.camera;
        let resolution = match o.resolution {
            None => serde_json::Value::Null,
            Some(Resolution::Scale(f)) => serde_json::json!({ "scale": f }),
            Some(Resolution::Size(w, h)) => serde_json::json!({ "size": [w, h] }),
        };
        serde_json::json!({
            "threads": o.threads,
            "engine": kebab(o.engine),
            "packing": {
                "primary": kebab(o.packings.primary),
                "shadow": kebab(o.packings.shadow),
                "reflection": kebab(o.packings.reflection),
            },
            "bvh": kebab(o.compile.bvh_quality),
            "bvh_preset": kebab(self.bvh_preset),
            "expected_rays": self.expected_rays,
            "intersection": kebab(o.compile.settings.intersection),
            "object_culling": o.compile.object_culling,
            "instancing": kebab(o.compile.instancing),
            "spp": o.compile.settings.spp.max(1),
            "area_samples": self.area_samples,
            "area_sampling": kebab(o.compile.settings.area_sampling),
            "max_depth": self.max_depth,
            "resolution": resolution,
            "camera": {
                "number": self.camera_number,
                "view": matches!(o.camera, CameraChoice::View(_)),
                "eye": c.eye.to_array(),
                "center": c.center.to_array(),
                "up": c.up.to_array(),
                "fovy": c.fovy_deg,
            },
            "tile_size": self.tile_size,
        })
    }
}

/// What built rt and what it runs on (`rt` of `--stats-json`).
pub fn build_json() -> serde_json::Value {
    use crate::util::build;
    serde_json::json!({
        "version": build::VERSION,
        "commit": build::COMMIT,
        "features": build::features(),
        "isa": { "compiled": build::compiled_isa(), "cpu": build::cpu_isa() },
        "cpu_model": build::cpu_model(),
        "cores": crate::util::pool::cores(),
    })
}

impl Summary {
    /// The warning to print when pixels reached the ray cap.
    pub fn warning(&self) -> Option<String> {
        self.capped_by.as_ref().map(|cause| {
            format!(
                "{} pixel{} reached the cap of {} rays per pixel ({cause}); their deepest rays were \
                 not traced",
                self.counts.capped,
                if self.counts.capped == 1 { "" } else { "s" },
                crate::shade::MAX_RAYS_PER_PIXEL
            )
        })
    }

    pub fn mrays_per_s(&self) -> f64 {
        self.counts.total() as f64 / self.render.as_secs_f64().max(1e-9) / 1e6
    }

    /// The summary as one JSON object (`--stats-json`): times in seconds per stage, rays per kind.
    pub fn json(&self) -> String {
        #[derive(serde::Serialize)]
        struct Stats<'a> {
            rt: serde_json::Value,
            scene: String,
            settings: serde_json::Value,
            output: String,
            width: u32,
            height: u32,
            part: Option<PixelRect>,
            triangles: usize,
            spheres: usize,
            seconds: Seconds,
            rays: Rays<'a>,
            mrays_per_s: f64,
            memory: Memory,
        }
        #[derive(serde::Serialize)]
        struct Seconds {
            parse: f64,
            compile: f64,
            bvh: f64,
            render: f64,
            write: f64,
        }
        #[derive(serde::Serialize)]
        struct Rays<'a> {
            #[serde(flatten)]
            counts: &'a RayCounts,
            total: u64,
        }
        let stats = Stats {
            rt: build_json(),
            scene: self.scene.display().to_string(),
            settings: self.settings.json(),
            output: self.output.display().to_string(),
            width: self.width,
            height: self.height,
            part: self.part,
            triangles: self.triangles,
            spheres: self.spheres,
            seconds: Seconds {
                parse: self.parse.as_secs_f64(),
                compile: self.compile.as_secs_f64(),
                bvh: self.bvh.as_secs_f64(),
                render: self.render.as_secs_f64(),
                write: self.write.as_secs_f64(),
            },
            rays: Rays { counts: &self.counts, total: self.counts.total() },
            mrays_per_s: self.mrays_per_s(),
            memory: self.memory,
        };
        serde_json::to_string(&stats).expect("the summary serialises") + "\n"
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let part = match self.part {
            Some(t) => format!(" (part: columns {}..{}, rows {}..{})", t.x0, t.x1, t.y0, t.y1),
            None => String::new(),
        };
        write!(
            f,
            "{}: {}x{}{part}, {}, {}; parse {:.3} s, compile {:.3} s (BVH {:.3} s), render {:.3} s; \
             {} rays ({} primary, {} shadow, {} reflection), {:.2} Mrays/s",
            self.output.display(),
            self.width,
            self.height,
            plural(self.triangles, "triangle"),
            plural(self.spheres, "sphere"),
            self.parse.as_secs_f64(),
            self.compile.as_secs_f64(),
            self.bvh.as_secs_f64(),
            self.render.as_secs_f64(),
            self.counts.total(),
            self.counts.primary,
            self.counts.shadow,
            self.counts.reflection,
            self.mrays_per_s(),
        )
    }
}

/// `1 sphere`, `2 spheres`, `0 spheres`.
fn plural(n: usize, noun: &str) -> String {
    if n == 1 { format!("1 {noun}") } else { format!("{n} {noun}s") }
}

/// Checks, before any rendering, that `output` can be created: its folder exists and is a
/// folder, and `output` itself is not a folder.
pub fn check_output_folder(output: &Path) -> Result<(), RenderError> {
    let place = |message: String| RenderError::OutputPlace { path: output.to_path_buf(), message };
    if output.is_dir() {
        return Err(place("is a folder; name an image file (.png, .ppm, .exr or .pfm)".to_string()));
    }
    let dir = output.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(place(format!("{} is not a folder", dir.display()))),
        Err(e) => Err(place(format!("cannot write into folder {}: {e}", dir.display()))),
    }
}

/// The cameras a choice renders from: each with its 1-based number among the file's camera
/// positions when chosen by number (`--camera`, `--all-cameras`), or why the choice fails.
pub fn chosen_cameras(
    desc: &SceneDesc,
    choice: CameraChoice,
) -> Result<Vec<(Option<u32>, CameraDesc)>, RenderError> {
    let pick = |n: u32| -> Result<CameraDesc, RenderError> {
        let count = desc.cameras.len();
        let Some(c) = n.checked_sub(1).and_then(|i| desc.cameras.get(i as usize)) else {
            let lines: Vec<String> = desc.cameras.iter().map(|c| c.line.to_string()).collect();
            return Err(RenderError::Camera {
                scene: desc.path.clone(),
                message: format!(
                    "--camera {n}: the scene has {count} camera position{} (`camera` and `#camera` \
                     lines {}), numbered from 1 in file order",
                    if count == 1 { "" } else { "s" },
                    lines.join(", ")
                ),
            });
        };
        if let Some(why) = &c.invalid {
            let span = crate::scene::Span { file: desc.path.clone(), line: c.line };
            let kind = crate::scene::SceneErrorKind::Invalid(format!("{why} (chosen with --camera {n})"));
            return Err(SceneErrors::Parse(vec![crate::scene::SceneError {
                span,
                command: "#camera".to_string(),
                kind,
            }])
            .into());
        }
        Ok(c.camera)
    };
    Ok(match choice {
        CameraChoice::Scene => vec![(None, desc.camera)],
        CameraChoice::View(c) => vec![(None, c)],
        CameraChoice::Index(n) => vec![(Some(n), pick(n)?)],
        CameraChoice::All => (1..=desc.cameras.len() as u32)
            .map(|n| pick(n).map(|c| (Some(n), c)))
            .collect::<Result<_, _>>()?,
    })
}

/// `dir/stem.camera-N.ext` for image `path` (`--all-cameras`).
pub fn camera_file_name(path: &Path, n: u32) -> PathBuf {
    let stem = path.file_stem().map_or("out".into(), |s| s.to_string_lossy());
    match path.extension() {
        Some(ext) => path.with_file_name(format!("{stem}.camera-{n}.{}", ext.to_string_lossy())),
        None => path.with_file_name(format!("{stem}.camera-{n}")),
    }
}

/// `compile` on the render's threads, without the wide tree when the scalar or reference
/// engine, which read only the binary one, traces the rays, and with the `f64` geometry only for
/// the reference engine.
pub fn compile_for_engine(compile: CompileOptions, options: &RenderOptions) -> CompileOptions {
    CompileOptions {
        threads: options.threads,
        skip_wide_tree: options.engine != Engine::Packet,
        settings: crate::compile::Settings {
            reference: options.engine == Engine::Reference,
            ..compile.settings
        },
        ..compile
    }
}

/// Parses, compiles and renders a scene file and writes its image (one per camera with
/// [`CameraChoice::All`]); one summary per image written.
pub fn render_file(
    scene_path: &Path,
    override_output: Option<&Path>,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(usize, usize) + Sync)>,
    cancel: Option<&AtomicBool>,
) -> Result<Vec<Summary>, RenderError> {
    let start = Instant::now();
    let limits = Limits::for_memory(options.max_memory.unwrap_or_else(crate::util::memory::default_budget));
    // The scene is read once (and hashed, for partial images, from the same bytes).
    let bytes = read_regular_on(scene_path, options.threads)
        .map_err(|source| SceneErrors::Io { path: scene_path.to_path_buf(), source })?;
    // Only a partial image carries the input files' digests.
    let digests = options.part.is_some();
    let mut desc =
        crate::scene::parse_bytes_digesting(&bytes, scene_path, &limits, options.threads, digests)?;
    drop(bytes);
    let full_output = checked_output_path(&desc, override_output)?;
    let cameras = chosen_cameras(&desc, options.camera)?;
    if let Some(resolution) = options.resolution {
        (desc.width, desc.height) = resolution
            .size(desc.width, desc.height, limits.max_pixels)
            .map_err(|message| RenderError::Resolution { scene: scene_path.to_path_buf(), message })?;
    }
    let part = match options.part {
        Some(p) => Some(
            p.rect(desc.width, desc.height)
                .map_err(|message| RenderError::Part { scene: scene_path.to_path_buf(), message })?,
        ),
        None => None,
    };
    // Every name is checked before any work.
    let outputs = output_paths(&cameras, &full_output, override_output, options)?;
    // The folder is opened once, now; every image of the run is written relative to it.
    let dir = output_dir(&desc, override_output, &full_output)?;
    for output in &outputs {
        if output.file_name().is_some_and(|name| dir.holds(name, scene_path)) {
            return Err(OverInput { path: output.clone(), input: "the scene file" }.into());
        }
    }
    let parse = start.elapsed();
    let peak_rss_parse = crate::util::rss::peak();
    let mut compile_options = options.compile;
    if options.camera != CameraChoice::Scene {
        compile_options.settings.camera = Some(cameras[0].1);
    }
    // `--bvh auto` picks the preset from the rays of every image this run renders.
    let pixels = match part {
        Some(r) => u64::from(r.width()) * u64::from(r.height()),
        None => u64::from(desc.width) * u64::from(desc.height),
    };
    let expected_rays = crate::compile::expected_rays(&desc, &compile_options.settings, pixels)
        .saturating_mul(cameras.len() as u64);
    compile_options.expected_rays = Some(expected_rays);
    let mut scene = compile(&desc, &compile_for_engine(compile_options, options));
    // What messages and partial images quote of the description; nothing else of it is kept
    // after the compile.
    let area_samples = options.compile.settings.area_samples;
    let (samples_at, max_depth_line) = (sample_lines(&desc, area_samples), desc.max_depth_line);
    let inputs = desc.inputs.clone();
    drop(desc);
    let peak_rss_compile = crate::util::rss::peak();
    let trace_bytes = scene.trace_bytes() as u64;
    check_shadow_rays(&scene, scene_path, &samples_at)?;
    let mut summaries = Vec::with_capacity(cameras.len());
    for (index, (&(camera_number, camera), output)) in cameras.iter().zip(outputs).enumerate() {
        if index > 0 {
            scene.look_through(camera);
        }
        let rendered = match render(&scene, options, progress, cancel) {
            Ok(r) => r,
            Err(Stopped::Cancelled) => return Err(RenderError::Cancelled(output)),
            Err(Stopped::Spawn(source)) => {
                return Err(RenderError::Spawn { threads: options.threads, source });
            }
            Err(Stopped::BadPart(message)) => {
                return Err(RenderError::Part { scene: scene_path.to_path_buf(), message });
            }
        };
        let written = Instant::now();
        write_rendered(&dir, &output, &scene, part, &inputs, &rendered)?;
        let memory = Memory {
            peak_rss_parse,
            peak_rss_compile,
            peak_rss_render: crate::util::rss::peak(),
            trace_bytes,
            bytes_per_primitive: trace_bytes as f64 / scene.primitive_count().max(1) as f64,
        };
        summaries.push(Summary {
            memory,
            output,
            width: scene.width,
            height: scene.height,
            part,
            write: written.elapsed(),
            triangles: scene.triangle_count(),
            spheres: scene.sphere_count(),
            parse,
            compile: scene.compile_time,
            bvh: scene.bvh_build_time,
            render: rendered.time,
            counts: rendered.counts,
            capped_by: (rendered.counts.capped > 0).then(|| tree_lines(&scene, max_depth_line, &samples_at)),
            scene: scene_path.to_path_buf(),
            settings: Settings {
                options: options.clone(),
                area_samples: scene.area_samples,
                max_depth: scene.max_depth,
                camera_number,
                camera,
                bvh_preset: scene.bvh_quality,
                expected_rays,
                tile_size: rendered.tile_size,
            },
        });
    }
    Ok(summaries)
}

/// The image file of each camera the run renders: the scene's (or `-o`'s) name, a camera's
/// number with `--all-cameras`, a part's name with `--tile`/`--crop`; each checked (folder,
/// extension) before any work.
fn output_paths(
    cameras: &[(Option<u32>, CameraDesc)],
    full_output: &Path,
    override_output: Option<&Path>,
    options: &RenderOptions,
) -> Result<Vec<PathBuf>, RenderError> {
    let all = options.camera == CameraChoice::All;
    let outputs: Vec<PathBuf> = cameras
        .iter()
        .map(|(n, _)| {
            let full = match n {
                Some(n) if all => camera_file_name(full_output, *n),
                _ => full_output.to_path_buf(),
            };
            match (options.part, override_output) {
                (Some(p), None) => p.file_name(&full),
                (Some(p), Some(_)) if all => p.file_name(&full),
                _ => full,
            }
        })
        .collect();
    for output in &outputs {
        check_output_folder(output)?;
        if options.part.is_some() {
            image_io::check_partial_name(output)?;
        } else {
            image_io::format_for(output)?;
        }
    }
    Ok(outputs)
}

/// Refuses a scene whose shading points would each queue more shadow rays than a tile's
/// buffers or a pixel's ray cap allow, naming the lines that set the samples.
fn check_shadow_rays(scene: &CompiledScene, scene_path: &Path, samples_at: &str) -> Result<(), RenderError> {
    let rays = shadow_rays_per_point(scene);
    if tile_size_for(scene).is_none() {
        return Err(RenderError::TooManySamples {
            scene: scene_path.to_path_buf(),
            rays,
            lights: scene.lights.len(),
            samples: scene.area_samples,
            bytes: rays.saturating_mul(SHADOW_RAY_BYTES),
            lines: samples_at.to_string(),
        });
    }
    if rays >= crate::shade::MAX_RAYS_PER_PIXEL {
        return Err(RenderError::TooManyRays {
            scene: scene_path.to_path_buf(),
            rays,
            lights: scene.lights.len(),
            samples: scene.area_samples,
            lines: samples_at.to_string(),
        });
    }
    Ok(())
}

/// Writes one camera's render: the whole image, or a part with what `rt merge` checks.
fn write_rendered(
    dir: &OutputDir,
    output: &Path,
    scene: &CompiledScene,
    part: Option<PixelRect>,
    inputs: &[crate::scene::InputFile],
    rendered: &Rendered,
) -> Result<(), RenderError> {
    match part {
        Some(region) => {
            let rgb = image_io::to_rgb8(&rendered.pixels);
            let info = image_io::PartInfo {
                version: image_io::PARTIAL_VERSION,
                width: scene.width,
                height: scene.height,
                region,
                settings: scene.settings,
                inputs: inputs.to_vec(),
            };
            image_io::write_partial_in(dir, output, &info, &rgb)?
        }
        None => image_io::write_image_in(dir, output, rendered.width, rendered.height, &rendered.pixels)?,
    }
    Ok(())
}

/// The lines that make ray trees large: `maxdepth`, the first translucent and the first
/// reflective primitive, and what makes shading points expensive (`samples_at`, from
/// [`sample_lines`]). Read from the compiled scene, and only for a render that capped some
/// pixel: the search goes over every primitive, which on a million triangles took 6 ms of serial
/// time when every run made this message.
fn tree_lines(scene: &CompiledScene, max_depth_line: u32, samples_at: &str) -> String {
    let mut parts = vec![match max_depth_line {
        0 => format!("maxdepth {} by default", scene.max_depth),
        line => format!("maxdepth {} at line {line}", scene.max_depth),
    }];
    // (material, line) of every primitive: each flattened one, and each instance for its
    // triangles (an instance has its `model` line's material).
    let first = |pick: &dyn Fn(u32) -> bool| {
        let flat = scene.flat_material.iter().copied().zip(scene.flat_line.iter().copied());
        let instanced = scene.instances.list.iter().map(|i| (i.material, i.line));
        flat.chain(instanced).filter(|&(m, _)| pick(m)).map(|(_, line)| line).min()
    };
    let translucent =
        |m: u32| scene.optics.as_ref().and_then(|o| o.get(m as usize)).is_some_and(|o| !o.is_opaque());
    if let Some(line) = first(&translucent) {
        parts.push(format!("translucent surfaces from line {line}"));
    }
    let reflective = |m: u32| scene.materials.get(m as usize).is_some_and(|m| m.specular != Vec3::ZERO);
    if let Some(line) = first(&reflective) {
        parts.push(format!("mirrors from line {line}"));
    }
    if !samples_at.is_empty() {
        parts.push(samples_at.trim_start_matches("; ").to_string());
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::Instancing;

    /// The ray cap's message names the lines of the description, whether its meshes are
    /// flattened or instanced: chess's board (line 40) is its first mirror, after two plain
    /// triangles (lines 32 and 33) that reflect nothing.
    #[test]
    fn tree_lines_name_the_same_lines_flattened_or_instanced() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/chess.test");
        let desc = crate::scene::parse_file(&path, &Limits::default()).unwrap();
        let lines = |instancing| {
            let scene = compile(&desc, &CompileOptions { instancing, ..CompileOptions::default() });
            assert_eq!(scene.instances.is_empty(), instancing == Instancing::Off);
            tree_lines(&scene, desc.max_depth_line, &sample_lines(&desc, None))
        };
        let expected = "maxdepth 3 at line 9, mirrors from line 40, areasamples 16 at line 10; \
                        area lights at lines 14, 15";
        assert_eq!(lines(Instancing::Off), expected);
        assert_eq!(lines(Instancing::On), expected);
    }
}

//! The render stage: a compiled scene's pixels traced tile by tile on the pinned workers
//! ([`render`]), and the whole run around it, file to image ([`render_file`]).
//!
//! - `mod.rs`: what to render ([`RenderOptions`]), the tile loop and the tile edge, the errors;
//! - `run.rs`: a scene file parsed, compiled, rendered and written, once per camera;
//! - `output.rs`: where the image goes, checked before any work, and the write;
//! - `summary.rs`: the figures of a run, for the summary line and `--stats-json`.

mod output;
mod run;
mod summary;

pub use output::{
    camera_file_name, check_file_place, check_inside, check_output_folder, checked_output_path, output_path,
};
pub use run::{chosen_cameras, render_file};
pub use summary::{Memory, Settings, Summary, build_json};

use crate::compile::{CompileOptions, CompiledScene};
use crate::image_io::ImageIoError;
use crate::scene::{CameraDesc, SceneErrors};
use crate::shade::{PixelSample, RayCounts, TileScratch, shade_tile, shadow_rays_per_point};
use crate::trace::stream::{Engine, Packings, Tracer};
use crate::util::fs::{OverInput, human_bytes};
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
    /// allocated ([`crate::scene::Limits::for_memory`]).
    pub max_memory: Option<u64>,
    /// A file the run writes besides its images (`--stats-json`): an image of the run named as
    /// it is refused before any work.
    pub stats_file: Option<PathBuf>,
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
    /// Camera position `n` (1-based) of [`crate::scene::SceneDesc::cameras`], in file order, `#camera`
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
            stats_file: None,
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
                    // Samples of `f32::MAX` can sum to ∞ (crate::shade::finite).
                    *c = crate::shade::finite(*c * scale);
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
/// (docs/performance-log.md, "Tiles of 32×32 pixels").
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
    /// An image of the run named as the `--stats-json` file: found before the render.
    #[error("{}: names both an image of this run and its --stats-json file; name another file for one of them", .path.display())]
    OverStats { path: PathBuf },
    /// A `--camera N` the scene does not have.
    #[error("{}: {message}", .scene.display())]
    Camera { scene: PathBuf, message: String },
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

//! The whole render in one place: parse → compile → tiles → shade → image.

use crate::compile::{CompileOptions, CompiledScene, compile};
use crate::image_io::{self, ImageIoError};
use crate::scene::{Limits, SceneDesc, SceneErrors, parse_file};
use crate::shade::camera::{Tile, tiles};
use crate::shade::{RayCounts, TileScratch, shade_tile};
use crate::trace::stream::{Engine, Packings, Tracer};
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
    /// Tile edge in pixels.
    pub tile_size: u32,
    pub compile: CompileOptions,
    /// Shadow samples per area light, overriding the scene's `areasamples` (`--area-samples`).
    pub area_samples: Option<u32>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            engine: Engine::Packet,
            packings: Packings::default(),
            tile_size: 16,
            compile: CompileOptions::default(),
            area_samples: None,
        }
    }
}

/// A finished render: linear RGB, row-major from the top left.
pub struct Rendered {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
    pub counts: RayCounts,
    pub time: Duration,
}

/// Renders a compiled scene. `progress` is called with (tiles done, tiles in all) as tiles finish;
/// `cancel`, when set, stops the workers at the next tile and the result is `None`.
pub fn render(
    scene: &CompiledScene,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(usize, usize) + Sync)>,
    cancel: Option<&AtomicBool>,
) -> Option<Rendered> {
    let start = Instant::now();
    let tiles = tiles(scene.width, scene.height, options.tile_size.max(1));
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let threads = options.threads.clamp(1, tiles.len().max(1));
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let worker = |index: usize| {
        if let Some(core) = (!cores.is_empty()).then(|| cores[index % cores.len()]) {
            core_affinity::set_for_current(core);
        }
        let mut tracer = Tracer::new(scene, options.engine);
        let mut scratch = TileScratch::default();
        let mut finished: Vec<(usize, Vec<Vec3>)> = Vec::new();
        let mut counts = RayCounts::default();
        loop {
            if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                break;
            }
            let t = next.fetch_add(1, Ordering::Relaxed);
            let Some(tile) = tiles.get(t) else { break };
            let mut out = Vec::new();
            counts.add(&shade_tile(&mut tracer, &options.packings, tile, &mut scratch, &mut out));
            finished.push((t, out));
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = progress {
                p(n, tiles.len());
            }
        }
        (finished, counts)
    };
    let results: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads).map(|i| s.spawn(move || worker(i))).collect();
        handles.into_iter().map(|h| h.join().expect("render worker panicked")).collect()
    });
    if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
        return None;
    }
    let mut pixels = vec![Vec3::ZERO; scene.width as usize * scene.height as usize];
    let mut counts = RayCounts::default();
    for (finished, c) in results {
        counts.add(&c);
        for (t, out) in finished {
            blit(&mut pixels, scene.width, &tiles[t], &out);
        }
    }
    Some(Rendered { width: scene.width, height: scene.height, pixels, counts, time: start.elapsed() })
}

fn blit(image: &mut [Vec3], width: u32, tile: &Tile, out: &[Vec3]) {
    let w = tile.width() as usize;
    for (row, src) in out.chunks(w).enumerate() {
        let start = (tile.y0 as usize + row) * width as usize + tile.x0 as usize;
        image[start..start + w].copy_from_slice(src);
    }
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

/// Figures of one run, for the summary line.
pub struct Summary {
    pub output: PathBuf,
    pub width: u32,
    pub height: u32,
    pub triangles: usize,
    pub spheres: usize,
    pub parse: Duration,
    pub build: Duration,
    pub render: Duration,
    pub counts: RayCounts,
}

impl Summary {
    pub fn mrays_per_s(&self) -> f64 {
        self.counts.total() as f64 / self.render.as_secs_f64().max(1e-9) / 1e6
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {}x{}, {} triangles, {} spheres; parse {:.3} s, BVH {:.3} s, render {:.3} s; \
             {} rays ({} primary, {} shadow, {} reflection), {:.2} Mrays/s",
            self.output.display(),
            self.width,
            self.height,
            self.triangles,
            self.spheres,
            self.parse.as_secs_f64(),
            self.build.as_secs_f64(),
            self.render.as_secs_f64(),
            self.counts.total(),
            self.counts.primary,
            self.counts.shadow,
            self.counts.reflection,
            self.mrays_per_s(),
        )
    }
}

/// Parses, compiles and renders a scene file and writes its image.
pub fn render_file(
    scene_path: &Path,
    override_output: Option<&Path>,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(usize, usize) + Sync)>,
    cancel: Option<&AtomicBool>,
) -> Result<Summary, RenderError> {
    let start = Instant::now();
    let desc = parse_file(scene_path, &Limits::default())?;
    let output = output_path(&desc, override_output);
    image_io::format_for(&output)?;
    let parse = start.elapsed();
    let mut scene = compile(&desc, &options.compile);
    if let Some(n) = options.area_samples {
        scene.area_samples = n;
    }
    let Some(rendered) = render(&scene, options, progress, cancel) else {
        return Err(RenderError::Cancelled(output));
    };
    let rgb = image_io::to_rgb8(&rendered.pixels);
    image_io::write_rgb8(&output, rendered.width, rendered.height, &rgb)?;
    Ok(Summary {
        output,
        width: rendered.width,
        height: rendered.height,
        triangles: scene.triangle_count(),
        spheres: scene.sphere_count(),
        parse,
        build: scene.build_time,
        render: rendered.time,
        counts: rendered.counts,
    })
}

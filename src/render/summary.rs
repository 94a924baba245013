//! The figures of one run: the summary line, and the object `--stats-json` writes.

use super::{CameraChoice, RenderOptions, Resolution};
use crate::scene::CameraDesc;
use crate::shade::RayCounts;
use crate::util::rect::PixelRect;
use std::path::PathBuf;
use std::time::Duration;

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
    /// The tile edge rendered with, in pixels ([`super::tile_size`]).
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

//! Helpers shared by the integration tests.
#![allow(dead_code)]

use rt::compile::{CompileOptions, CompiledScene, compile};
use rt::render::{RenderOptions, render};
use rt::scene::{Limits, SceneDesc, parse_str};
use rt::trace::stream::Engine;
use std::path::{Path, PathBuf};

pub fn conformance_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/conformance")
}

/// The text of a conformance scene.
pub fn scene_text(name: &str) -> String {
    std::fs::read_to_string(conformance_dir().join("scenes").join(format!("{name}.test")))
        .expect("conformance scene")
}

/// The scene text with the `k`-th camera line (1-based, commented or not) active and the others
/// commented out.
pub fn with_camera(text: &str, k: usize) -> String {
    let mut seen = 0;
    text.lines()
        .map(|line| {
            let bare = line.trim_start().trim_start_matches('#').trim_start();
            if bare.starts_with("camera ") {
                seen += 1;
                if seen == k { bare.to_string() } else { format!("#{bare}") }
            } else {
                line.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

pub fn parse(text: &str, name: &str) -> SceneDesc {
    parse_str(text, Path::new(name), &Limits::default()).unwrap_or_else(|e| panic!("{e}"))
}

pub fn compile_text(text: &str) -> CompiledScene {
    compile(&parse(text, "test.test"), &CompileOptions::default())
}

/// [`compile_text`] with pixel-changing settings.
pub fn compile_with(text: &str, settings: rt::compile::Settings) -> CompiledScene {
    compile(&parse(text, "test.test"), &CompileOptions { settings, ..CompileOptions::default() })
}

/// Renders with the given engine and thread count; 8-bit RGB.
pub fn render_rgb8(scene: &CompiledScene, engine: Engine, threads: usize) -> Vec<u8> {
    let options = RenderOptions { threads, engine, ..RenderOptions::default() };
    let rendered = render(scene, &options, None, None).expect("not cancelled");
    assert_all_finite(&rendered.pixels, "render_rgb8");
    rt::image_io::to_rgb8(&rendered.pixels)
}

/// The NaN counter of the test suite: every render made through these helpers must have finite
/// pixels only (a NaN would vanish in the clamp to 8 bits).
pub fn assert_all_finite(pixels: &[glam::Vec3], what: &str) {
    let bad = pixels.iter().filter(|p| !p.is_finite()).count();
    assert_eq!(bad, 0, "{what}: {bad} of {} pixels are NaN or infinite", pixels.len());
}

/// A small deterministic generator (PCG-XSH-RR 64/32) so that tests need no extra crate.
pub struct Pcg(u64);

impl Pcg {
    pub fn new(seed: u64) -> Pcg {
        let mut p = Pcg(seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407));
        p.next_u32();
        p
    }

    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 / (1u32 << 24) as f32
    }

    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// A direction uniform on the sphere.
    pub fn direction(&mut self) -> glam::Vec3 {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f32::consts::TAU);
        let r = (1.0 - z * z).max(0.0).sqrt();
        glam::Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// All conformance scene names.
pub const SCENES: [&str; 10] = [
    "scene1",
    "scene2",
    "scene3",
    "scene4-ambient",
    "scene4-diffuse",
    "scene4-emission",
    "scene4-specular",
    "scene5",
    "scene6",
    "scene7",
];

/// Random rays for a scene: camera rays through random image points, and rays between random
/// points of a box 20% larger than the scene's bounds, with random `t_max` on some.
pub fn random_rays(scene: &CompiledScene, n: usize, seed: u64) -> Vec<rt::trace::Ray> {
    use glam::Vec3;
    let mut rng = Pcg::new(seed);
    let root = &scene.nodes[0];
    let (lo, hi) = if scene.primitive_count() > 0 {
        (Vec3::from(root.min), Vec3::from(root.max))
    } else {
        (Vec3::splat(-1.0), Vec3::splat(1.0))
    };
    let pad = (hi - lo) * 0.2 + Vec3::splat(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let mut rays = Vec::with_capacity(n);
    for i in 0..n {
        let ray = if i % 2 == 0 {
            let x = rng.range(0.0, scene.width as f32);
            let y = rng.range(0.0, scene.height as f32);
            rt::trace::Ray {
                origin: scene.camera.eye,
                dir: scene.camera.direction(x, y),
                t_min: 0.0,
                t_max: f32::INFINITY,
            }
        } else {
            let p = Vec3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z));
            let t_max = if i % 3 == 0 { rng.range(0.0, (hi - lo).length()) } else { f32::INFINITY };
            rt::trace::Ray { origin: p, dir: rng.direction(), t_min: 0.0, t_max }
        };
        rays.push(ray);
    }
    rays
}

/// A fresh folder under the system's temporary folder, removed when dropped. `name` makes it
/// recognisable; the process id and a counter make it unique among parallel tests and runs.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("rt-test-{}-{n}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// The path of `name` in the folder.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.0.join(name)
    }

    /// The path of `name` in the folder as a command-line argument.
    pub fn arg(&self, name: &str) -> String {
        self.0.join(name).display().to_string()
    }

    /// Writes `contents` to `name` (folders created as needed); returns its path.
    pub fn write(&self, name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
        let path = self.0.join(name);
        std::fs::create_dir_all(path.parent().expect("a file in the folder")).expect("create folders");
        std::fs::write(&path, contents).unwrap_or_else(|e| panic!("{name}: {e}"));
        path
    }

    pub fn read(&self, name: &str) -> Vec<u8> {
        std::fs::read(self.0.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    /// File names in the folder, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .expect("read temp dir")
            .map(|e| e.expect("dir entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    /// Asserts that no temporary image (`.name.rt-<pid>.tmp`) was left behind.
    pub fn assert_no_temporaries(&self) {
        let names = self.names();
        assert!(
            !names.iter().any(|n| n.starts_with('.') && n.ends_with(".tmp")),
            "temporary file left behind: {names:?}"
        );
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

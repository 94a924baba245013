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

/// A bumpy sphere of `2·n·(n/2)` triangles as OBJ text, with a normal and a texture coordinate
/// at every vertex: a small curved mesh whose triangles share edges and vertices.
pub fn bumpy_obj(n: usize) -> String {
    let rows = n / 2;
    let mut s = String::new();
    for i in 0..=rows {
        for j in 0..=n {
            let (th, ph) =
                (std::f32::consts::PI * i as f32 / rows as f32, std::f32::consts::TAU * j as f32 / n as f32);
            let r = 1.0 + 0.1 * (3.0 * ph).sin() * (2.0 * th).sin();
            let p = glam::Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            s += &format!(
                "v {} {} {}\nvn {} {} {}\nvt {} {}\n",
                r * p.x,
                r * p.y,
                r * p.z,
                p.x,
                p.y,
                p.z,
                j as f32 / n as f32,
                i as f32 / rows as f32
            );
        }
    }
    let at = |i: usize, j: usize| i * (n + 1) + j + 1;
    for i in 0..rows {
        for j in 0..n {
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
            s += &format!("f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}\nf {a}/{a}/{a} {c}/{c}/{c} {d}/{d}/{d}\n");
        }
    }
    s
}

/// A scene of `model` lines for instancing tests, in `dir`: a bumpy mesh (normals, texture
/// coordinates) placed eight times under rotations, non-uniform scales, nested transforms and
/// one bare translation; a mesh without normals (a tetrahedron, face normals) placed twice;
/// two coplanar overlapping quads (exact ties); a `tri` floor and a sphere. Everything is
/// scaled by `s` and moved by `offset` (camera included), to test huge and tiny coordinates.
/// Lit by a point and an area light, with reflection.
pub fn instanced_scene(dir: &TempDir, name: &str, s: f64, offset: [f64; 3], size: u32) -> PathBuf {
    dir.write("bumpy.obj", bumpy_obj(12));
    dir.write("tetra.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    dir.write("quad.obj", "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n");
    dir.write("tex.ppm", "P3\n2 2\n255\n255 0 0  0 255 0\n0 0 255  255 255 255\n");
    let [ox, oy, oz] = offset;
    let eye = [ox + 0.5 * s, oy - 9.0 * s, oz + 5.0 * s];
    let text = format!(
        "size {size} {size}\nmaxdepth 3\ncamera {} {} {} {ox} {oy} {oz} 0 0 1 45\n\
         point {} {} {} 1 1 1\narea {} {} {} {} 0.5 0.5 0.5\n\
         translate {ox} {oy} {oz}\nscale {s} {s} {s}\n\
         ambient .1 .1 .1\ndiffuse .6 .6 .6\nspecular .3 .3 .3\nshininess 20\n\
         vertex -6 -6 -1\nvertex 6 -6 -1\nvertex 6 6 -1\nvertex -6 6 -1\ntri 0 1 2\ntri 0 2 3\n\
         sphere 3 3 0 .7\n\
         model tex.ppm bumpy.obj\n\
         pushTransform\ntranslate 2.5 0 0\nrotate 1 1 0 30\nscale 1 .5 1.5\nmodel tex.ppm bumpy.obj\npopTransform\n\
         pushTransform\ntranslate -2.5 0 0\nrotate 0 0 1 77\npushTransform\ntranslate 0 1.5 .3\nscale .4 .4 .4\nmodel tex.ppm bumpy.obj\npopTransform\nmodel tex.ppm bumpy.obj\npopTransform\n\
         pushTransform\ntranslate 0 2.5 0\nrotate 1 0 0 90\nscale 1e-3 1e-3 1e-3\nscale 700 700 700\nmodel tex.ppm bumpy.obj\npopTransform\n\
         pushTransform\ntranslate 0.125 -2.5 0.25\nmodel tex.ppm bumpy.obj\npopTransform\n\
         pushTransform\ntranslate -3 -3 0\nrotate .3 .2 .9 123\nscale 2 .1 .7\nmodel tex.ppm bumpy.obj\npopTransform\n\
         pushTransform\ntranslate 3 -2 -.5\nrotate 0 1 0 180\nmodel tex.ppm bumpy.obj\npopTransform\n\
         pushTransform\ntranslate -1 -4 -1\nrotate 1 2 3 40\nscale 1.5 1.5 1.5\nmodel tex.ppm tetra.obj\npopTransform\n\
         pushTransform\ntranslate 1 -4.5 -1\nscale -1 1 1\nmodel tex.ppm tetra.obj\npopTransform\n\
         pushTransform\ntranslate 0 -1 -.5\nrotate 1 0 0 90\nmodel tex.ppm quad.obj\npopTransform\n\
         pushTransform\ntranslate .5 -1 -.5\nrotate 1 0 0 90\nscale .75 .75 1\nmodel tex.ppm quad.obj\npopTransform\n",
        eye[0],
        eye[1],
        eye[2],
        ox + 4.0 * s,
        oy - 4.0 * s,
        oz + 6.0 * s,
        ox - 3.0 * s,
        oy - 2.0 * s,
        oz + 7.0 * s,
        s,
    );
    dir.write(name, text)
}

/// scenes/chess.test at `size`×`3size/4` pixels with 4 area samples, as a file beside its assets.
pub fn small_chess(size: u32) -> (String, PathBuf) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/chess.test");
    let text = std::fs::read_to_string(&path).expect("scenes/chess.test");
    let text = text
        .replace("size 640 480", &format!("size {size} {}", size * 3 / 4))
        .replace("areasamples 16", "areasamples 4");
    assert!(text.contains(&format!("size {size}")), "chess's size line moved");
    (text, path)
}

/// Compiles a scene file with `options`.
pub fn compile_file(path: &Path, options: &CompileOptions) -> CompiledScene {
    let desc = rt::scene::parse_file(path, &Limits::default()).unwrap_or_else(|e| panic!("{e}"));
    compile(&desc, options)
}

/// Compiles scene text as if it were the file `path` (models and textures beside it).
pub fn compile_text_at(text: &str, path: &Path, options: &CompileOptions) -> CompiledScene {
    let desc = parse_str(text, path, &Limits::default()).unwrap_or_else(|e| panic!("{e}"));
    compile(&desc, options)
}

/// The instruction sets of the packet kernels that this CPU runs: the portable path and, where
/// the CPU has it, AVX-512.
pub fn isas() -> Vec<rt::simd::Isa> {
    use rt::simd::Isa;
    [Isa::V3, Isa::Avx512].into_iter().filter(|i| i.available()).collect()
}

//! The format's extension: area lights, refraction, translucency, textured OBJ models, and that
//! scenes without them render exactly as before.

mod common;

use common::*;
use glam::Vec3;
use rt::compile::{CompileOptions, CompiledScene, compile};
use rt::render::{RenderOptions, render};
use rt::scene::{Limits, parse_file};
use rt::shade::optics::{critical_angle, interface};
use rt::shade::{PathState, Scatter, Surface, scatter};
use rt::trace::stream::{Engine, Packing, Tracer};
use rt::trace::{Hit, Ray};
use std::path::Path;

fn linear(scene: &CompiledScene, engine: Engine, threads: usize) -> Vec<Vec3> {
    let options = RenderOptions { threads, engine, ..RenderOptions::default() };
    let pixels = render(scene, &options, None, None).expect("not cancelled").pixels;
    assert_all_finite(&pixels, "extensions");
    pixels
}

// ---------------------------------------------------------------------------------------------
// Refraction

/// A slab of glass between z = -h and z = 0, 200 wide, every surface fully translucent with
/// index `n` and no specular colour.
fn slab(h: f32, n: f32) -> CompiledScene {
    let text = format!(
        "size 8 8\ncamera 0 0 5 0 0 0 0 1 0 45\ntranslucency 1\ndielectric {n}\n\
         vertex -100 -100 0\nvertex 100 -100 0\nvertex 100 100 0\nvertex -100 100 0\n\
         vertex -100 -100 -{h}\nvertex 100 -100 -{h}\nvertex 100 100 -{h}\nvertex -100 100 -{h}\n\
         tri 0 1 2\ntri 0 2 3\ntri 4 6 5\ntri 4 7 6\n"
    );
    compile_text(&text)
}

/// Traces one ray and scatters it at its hit, as the shader does.
fn step(tracer: &mut Tracer, ray: Ray, path: PathState) -> Option<(Hit, Scatter)> {
    let mut hits = Vec::new();
    tracer.intersect(&[ray], Packing::Plain, &mut hits);
    let hit = hits[0];
    if !hit.is_hit() {
        return None;
    }
    let surface = Surface::at(tracer.scene, &ray, &hit);
    Some((hit, scatter(tracer.scene, &surface, ray.dir.normalize(), &path, true)))
}

fn outside(throughput: Vec3) -> PathState {
    PathState { pixel: 0, throughput, medium: 1.0 }
}

#[test]
fn a_ray_through_a_glass_slab_leaves_parallel_and_displaced() {
    let (h, n) = (0.5f32, 1.5f32);
    let scene = slab(h, n);
    for engine in [Engine::Scalar, Engine::Packet] {
        let mut tracer = Tracer::new(&scene, engine);
        for theta_deg in [0.0f32, 10.0, 30.0, 45.0, 60.0, 75.0] {
            let theta = theta_deg.to_radians();
            let d = Vec3::new(theta.sin(), 0.0, -theta.cos());
            let o = Vec3::new(0.0, 0.0, 1.0);
            let ray = Ray { origin: o, dir: d, t_min: 0.0, t_max: f32::INFINITY };
            let (_, entry) = step(&mut tracer, ray, outside(Vec3::ONE)).expect("hits the top");
            let (inner, inside) = entry.transmitted.expect("refracts into the slab");
            assert_eq!(inside.medium, n, "the refracted ray is inside the glass");
            let (_, exit) = step(&mut tracer, inner, inside).expect("hits the bottom");
            let (out, after) = exit.transmitted.expect("leaves the slab");
            assert_eq!(after.medium, 1.0, "the ray is outside again");
            // Parallel to the incident ray.
            let out_dir = out.dir.normalize();
            assert!((out_dir - d).length() < 2e-6, "{theta_deg}°: leaves along {out_dir}, came along {d}");
            // Displaced sideways by h · sin(θ − θₜ) / cos θₜ.
            let theta_t = (theta.sin() / n).asin();
            let expected = h * (theta - theta_t).sin() / theta_t.cos();
            let shift = (out.origin - o).cross(d).length();
            assert!(
                (shift - expected).abs() < 2e-5,
                "{theta_deg}°: displaced by {shift}, analytic {expected}"
            );
            // The Fresnel split: what is not reflected at each boundary passes.
            let f1 = interface(d, Vec3::Z, 1.0 / n).reflectance;
            let f2 = interface(inner.dir.normalize(), Vec3::Z, n).reflectance;
            let expected_t = (1.0 - f1) * (1.0 - f2);
            assert!((after.throughput - Vec3::splat(expected_t)).abs().max_element() < 1e-6);
            let (_, reflected) = entry.reflected.expect("a Fresnel reflection");
            assert!((reflected.throughput - Vec3::splat(f1)).abs().max_element() < 1e-6);
            assert_eq!(reflected.medium, 1.0);
        }
    }
}

#[test]
fn total_internal_reflection_beyond_the_critical_angle() {
    let n = 1.5f32;
    let scene = slab(1.0, n);
    let critical = critical_angle(n, 1.0).unwrap();
    assert!((critical - (1.0 / n).asin()).abs() < 1e-6);
    let mut tracer = Tracer::new(&scene, Engine::Packet);
    for (angle, tir) in [(critical - 0.02, false), (critical + 0.02, true), (1.2, true)] {
        // From the middle of the slab, up toward its top face, inside the glass.
        let d = Vec3::new(angle.sin(), 0.0, angle.cos());
        let ray = Ray { origin: Vec3::new(0.0, 0.0, -0.5), dir: d, t_min: 0.0, t_max: f32::INFINITY };
        let path = PathState { pixel: 0, throughput: Vec3::ONE, medium: n };
        let (_, sc) = step(&mut tracer, ray, path).expect("hits the top from inside");
        assert_eq!(sc.transmitted.is_none(), tir, "at {angle} rad (critical {critical})");
        let (r, rp) = sc.reflected.expect("reflects");
        assert_eq!(rp.medium, n, "a reflected ray stays inside");
        let want = Vec3::new(angle.sin(), 0.0, -angle.cos());
        assert!((r.dir.normalize() - want).length() < 1e-6);
        if tir {
            assert_eq!(rp.throughput, Vec3::ONE, "all the light is reflected");
        } else {
            let (t, tp) = sc.transmitted.unwrap();
            assert_eq!(tp.medium, 1.0);
            let sin_t = t.dir.normalize().x;
            assert!((sin_t - n * angle.sin()).abs() < 1e-5, "Snell: {sin_t} vs {}", n * angle.sin());
            assert!((rp.throughput + tp.throughput - Vec3::ONE).abs().max_element() < 1e-6);
        }
    }
}

#[test]
fn index_one_changes_nothing() {
    let scene = slab(0.5, 1.0);
    let mut tracer = Tracer::new(&scene, Engine::Packet);
    let d = Vec3::new(0.6, 0.0, -0.8);
    let o = Vec3::new(0.0, 0.0, 1.0);
    let ray = Ray { origin: o, dir: d, t_min: 0.0, t_max: f32::INFINITY };
    let (_, entry) = step(&mut tracer, ray, outside(Vec3::ONE)).unwrap();
    assert!(entry.reflected.is_none(), "no Fresnel reflection at matched indices");
    let (inner, inside) = entry.transmitted.unwrap();
    assert_eq!((inner.dir, inside.throughput), (d, Vec3::ONE));
    let (_, exit) = step(&mut tracer, inner, inside).unwrap();
    let (out, _) = exit.transmitted.unwrap();
    assert_eq!(out.dir, d);
    assert!((out.origin - o).cross(d).length() < 1e-5);

    // A translucent sphere of index 1 renders as one that lets light straight through.
    let body = "size 64 48\ncamera 0 -4 1 0 0 0.5 0 0 1 45\npoint 2 -3 4 1 1 1\n\
                diffuse .6 .6 .6\nvertex -3 -3 0\nvertex 3 -3 0\nvertex 3 3 0\nvertex -3 3 0\n\
                tri 0 1 2\ntri 0 2 3\nspecular .3 .3 .3\nshininess 20\ntranslucency .7\n";
    let straight = compile_text(&format!("{body}dielectric 0\nsphere 0 0 0.8 0.7\n"));
    let index_one = compile_text(&format!("{body}dielectric 1\nsphere 0 0 0.8 0.7\n"));
    assert!(index_one.features.refraction && !straight.features.refraction);
    assert!(linear(&straight, Engine::Packet, 2) == linear(&index_one, Engine::Packet, 2));
}

#[test]
fn translucent_occluders_pass_their_share_of_the_light() {
    // A floor under a point light; over its left half, a translucent sheet.
    let text = |t: &str| {
        format!(
            "size 40 20\ncamera 0 0 0.5 0 0 0 0 1 0 60\npoint 0 0 4 1 1 1\nambient 0 0 0\n\
             diffuse 1 1 1\nvertex -50 -50 0\nvertex 50 -50 0\nvertex 50 50 0\nvertex -50 50 0\n\
             tri 0 1 2\ntri 0 2 3\ntranslucency {t}\nvertex -50 -50 1\nvertex 0 -50 1\n\
             vertex 0 50 1\nvertex -50 50 1\ntri 4 5 6\ntri 4 6 7\n"
        )
    };
    let clear = linear(&compile_text(&text("1")), Engine::Packet, 2);
    for t in [0.25f32, 0.5] {
        let scene = compile_text(&text(&t.to_string()));
        assert!(scene.features.translucency);
        let lit = linear(&scene, Engine::Packet, 2);
        assert!(lit == linear(&scene, Engine::Scalar, 1), "scalar and packet differ");
        // Far left of the image: floor points whose light crosses the sheet once.
        let (i, j) = (20 * 40 / 2 + 2, 20 * 40 / 2 + 37);
        assert!(
            (lit[i] / clear[i] - Vec3::splat(t)).abs().max_element() < 1e-6,
            "{} vs {}",
            lit[i],
            clear[i]
        );
        assert_eq!(lit[j], clear[j], "no sheet on the right");
    }
    let opaque = compile_text(&text("0"));
    assert!(!opaque.features.translucency, "translucency 0 is opaque");
}

// ---------------------------------------------------------------------------------------------
// Area lights

/// A floor at z = 0 seen from straight above at height 0.5 (the camera is below the occluder), an
/// occluding half-plane x < 0 at height `h` (or none), and a sphere light of radius `r` at height
/// `big_h` over the origin. Pixel column i of 400 sees floor x = 0.6 · (i + 0.5 − 200) / 200 · 0.5.
fn penumbra_scene(occluder: bool, samples: u32, h: f32, big_h: f32, r: f32) -> CompiledScene {
    let mut text = format!(
        "size 400 20\n# tan(fovy/2) = 0.6 / 20\ncamera 0 0 0.5 0 0 0 0 1 0 {fovy}\n\
         areasamples {samples}\narea 0 0 {big_h} {r}\nambient 0 0 0\ndiffuse 1 1 1\n\
         vertex -50 -50 0\nvertex 50 -50 0\nvertex 50 50 0\nvertex -50 50 0\ntri 0 1 2\ntri 0 2 3\n",
        fovy = 2.0 * (0.6f32 / 20.0).atan().to_degrees()
    );
    if occluder {
        text += &format!(
            "vertex -50 -50 {h}\nvertex 0 -50 {h}\nvertex 0 50 {h}\nvertex -50 50 {h}\ntri 4 5 6\ntri 4 6 7\n"
        );
    }
    compile_text(&text)
}

/// The share of the light that reaches each pixel: lit over unoccluded.
fn visibility(samples: u32) -> Vec<f32> {
    let (h, big_h, r) = (1.0, 5.0, 0.5);
    let open = linear(&penumbra_scene(false, samples, h, big_h, r), Engine::Packet, 2);
    let shadowed = linear(&penumbra_scene(true, samples, h, big_h, r), Engine::Packet, 2);
    shadowed.iter().zip(&open).map(|(s, o)| s.x / o.x).collect()
}

fn floor_x(column: usize) -> f32 {
    0.5 * 0.6 * (column as f32 + 0.5 - 200.0) / 200.0
}

#[test]
fn the_penumbra_of_a_sphere_light_has_its_analytic_width() {
    // Floor points x whose plane through the occluder's edge is tangent to the light bound the
    // penumbra: x = ±R·h / sqrt((H − h)² − R²).
    let (h, big_h, r) = (1.0f32, 5.0f32, 0.5f32);
    let half = r * h / ((big_h - h).powi(2) - r * r).sqrt();
    let v = visibility(256);
    let pixel = 0.5 * 0.6 / 200.0;
    for row in [0, 10, 19] {
        let line = &v[row * 400..(row + 1) * 400];
        let partial: Vec<usize> = (0..400).filter(|&i| line[i] > 1e-6 && line[i] < 1.0 - 1e-6).collect();
        let (first, last) = (floor_x(partial[0]), floor_x(*partial.last().unwrap()));
        // Umbra left of the penumbra, full light right of it.
        assert!(line[..partial[0]].iter().all(|&x| x <= 1e-6));
        assert!(line[partial.last().unwrap() + 1..].iter().all(|&x| x >= 1.0 - 1e-6));
        // Stated tolerance: the measured extent lies inside the analytic one (plus a pixel) and
        // covers at least 90% of it (its very ends are reached by few samples).
        let width = last - first;
        assert!(first >= -half - pixel && last <= half + pixel, "penumbra {first}..{last}, analytic ±{half}");
        assert!(width >= 0.9 * 2.0 * half, "penumbra {width} wide, analytic {}", 2.0 * half);
        // Half the light arrives above the edge's shadow line (x = 0), by symmetry.
        assert!(
            (line[199] - 0.5).abs() < 0.05 && (line[200] - 0.5).abs() < 0.05,
            "{} {}",
            line[199],
            line[200]
        );
    }
}

#[test]
fn area_light_noise_falls_as_samples_grow() {
    let reference = visibility(4096);
    let rms = |v: &[f32]| {
        let sq: f32 = v.iter().zip(&reference).map(|(a, b)| (a - b) * (a - b)).sum();
        (sq / v.len() as f32).sqrt()
    };
    let errors: Vec<f32> = [4, 16, 64, 256].iter().map(|&n| rms(&visibility(n))).collect();
    println!("rms error of the visible share at 4, 16, 64, 256 samples: {errors:?}");
    for w in errors.windows(2) {
        assert!(w[1] < w[0] * 0.75, "noise did not fall: {errors:?}");
    }
    // Stratified sampling does better than the 1/sqrt(N) of independent samples.
    assert!(errors[3] < errors[0] / 8.0, "{errors:?}");
}

#[test]
fn area_light_images_do_not_depend_on_threads_or_engine() {
    let text = "size 96 64\ncamera 0 -5 3 0 0 0.5 0 0 1 45\nareasamples 9\narea 2 -2 5 0.8\n\
                area -3 1 4 0.5 .3 .2 .1\npoint 0 -3 3 .2 .2 .2\ndiffuse .7 .7 .7\nspecular .2 .2 .2\n\
                shininess 30\nvertex -4 -4 0\nvertex 4 -4 0\nvertex 4 4 0\nvertex -4 4 0\n\
                tri 0 1 2\ntri 0 2 3\nsphere 0 0 0.8 0.8\ntranslucency .6\ndielectric 1.4\n\
                sphere 1.5 0 0.5 0.5\n";
    let scene = compile_text(text);
    assert!(scene.features.area_lights && scene.features.refraction);
    assert_eq!(scene.area_samples, 9);
    let one = linear(&scene, Engine::Packet, 1);
    for threads in [2, 3] {
        assert!(one == linear(&scene, Engine::Packet, threads), "{threads} threads differ from 1");
    }
    assert!(one == linear(&scene, Engine::Scalar, 2), "scalar and packet images differ");
    for p in [Packing::Group, Packing::Sorted, Packing::Plain] {
        let packings = rt::trace::stream::Packings { primary: p, shadow: p, reflection: p };
        let options = RenderOptions { threads: 2, packings, ..Default::default() };
        assert!(one == render(&scene, &options, None, None).unwrap().pixels, "{p:?} differs");
    }
}

#[test]
fn area_light_forms_and_sample_counts() {
    let scene = compile_text(
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\narea 1 2 3 0.5\nattenuation 1 0 1\narea 0 0 1 2 .1 .2 .3\n",
    );
    assert_eq!(scene.area_samples, rt::scene::DEFAULT_AREA_SAMPLES);
    match (scene.lights[0], scene.lights[1]) {
        (
            rt::compile::Light::Area { center, radius, color, attenuation },
            rt::compile::Light::Area { color: c2, attenuation: a2, .. },
        ) => {
            assert_eq!(
                (center, radius, color, attenuation),
                (Vec3::new(1.0, 2.0, 3.0), 0.5, Vec3::ONE, Vec3::X)
            );
            assert_eq!((c2, a2), (Vec3::new(0.1, 0.2, 0.3), Vec3::new(1.0, 0.0, 1.0)));
        }
        other => panic!("{other:?}"),
    }
    let bad = |line: &str| {
        let text = format!("size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\n{line}\n");
        rt::scene::parse_str(&text, Path::new("bad.test"), &Limits::default()).unwrap_err().to_string()
    };
    assert_eq!(
        bad("area 0 0 0 1 1"),
        "bad.test:3: area: expected 4 parameters (x y z radius) or 7 (x y z radius r g b), found 5"
    );
    assert_eq!(bad("area 0 0 0 0"), "bad.test:3: area: radius must be positive, found 0");
    assert_eq!(bad("areasamples 0"), "bad.test:3: areasamples: areasamples must be from 1 to 65536, found 0");
    assert_eq!(
        bad("translucency 1.5"),
        "bad.test:3: translucency: translucency must be from 0 to 1, found 1.5"
    );
    assert_eq!(
        bad("dielectric -1"),
        "bad.test:3: dielectric: index of refraction must be non-negative, found -1"
    );
    assert_eq!(bad("arealight 0 0 0 1"), "bad.test:3: arealight: unknown command");
}

#[test]
fn the_area_samples_flag_overrides_the_scene() {
    let dir = TempDir::new("flag");
    let scene = dir.write(
        "a.test",
        "size 16 16\ncamera 0 0 5 0 0 0 0 1 0 45\nareasamples 3\narea 0 0 4 1\ndiffuse 1 1 1\n\
         vertex -9 -9 0\nvertex 9 -9 0\nvertex 9 9 0\nvertex -9 9 0\ntri 0 1 2\ntri 0 2 3\n",
    );
    let shadow_rays = |extra: &[&str]| {
        let out =
            std::process::Command::new(env!("CARGO_BIN_EXE_rt")).args(extra).arg(&scene).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let before = text.split(" shadow").next().unwrap();
        before.rsplit(' ').next().unwrap().parse::<u64>().unwrap_or_else(|_| panic!("{text}"))
    };
    assert_eq!(shadow_rays(&[]), 3 * 256);
    assert_eq!(shadow_rays(&["--area-samples", "8"]), 8 * 256);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rt"))
        .args(["--area-samples", "0"])
        .arg(&scene)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "0 samples is a usage error");
}

// ---------------------------------------------------------------------------------------------
// Models and textures

/// A cube [-1, 1]³ as six quads with normals and texture coordinates: 12 triangles.
const CUBE: &str = "\
v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
vn 0 0 -1\nvn 0 0 1\nvn 0 -1 0\nvn 0 1 0\nvn -1 0 0\nvn 1 0 0\n\
f 1/1/1 4/4/1 3/3/1 2/2/1\nf 5/1/2 6/2/2 7/3/2 8/4/2\nf 1/1/3 2/2/3 6/3/3 5/4/3\n\
f 4/1/4 8/4/4 7/3/4 3/2/4\nf 1/1/5 5/2/5 8/3/5 4/4/5\nf 2/1/6 3/2/6 7/3/6 6/4/6\n";

/// A 2 × 2 ASCII PPM: red, green on top; blue, white below.
const PPM: &str = "P3\n2 2\n255\n255 0 0  0 255 0\n0 0 255  255 255 255\n";

const HEADER: &str = "size 64 64\ncamera 0 0 6 0 0 0 0 1 0 40\n";

#[test]
fn a_known_model_loads_with_its_triangles_and_bounds() {
    let dir = TempDir::new("cube");
    dir.write("cube.obj", CUBE);
    dir.write("tex.ppm", PPM);
    let scene_path = dir.write(
        "s.test",
        format!("{HEADER}pushTransform\ntranslate 1 2 3\nscale 2 1 0.5\nmodel tex.ppm cube.obj\npopTransform\nsphere 0 0 0 1\nmodel tex.ppm cube.obj\n"),
    );
    let desc = parse_file(&scene_path, &Limits::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(desc.meshes.len(), 1, "a file used twice is loaded once");
    assert_eq!(desc.textures.len(), 1);
    assert_eq!(desc.models.len(), 2);
    let mesh = &desc.meshes[0];
    assert_eq!(mesh.triangles.len(), 12);
    assert_eq!(mesh.bounds(), (Vec3::splat(-1.0), Vec3::ONE));
    assert!(mesh.normals.is_some() && mesh.uvs.is_some());
    assert_eq!((desc.textures[0].width, desc.textures[0].height), (2, 2));
    // Each model is one object of its own; the sphere between them is another.
    assert_eq!(desc.objects.len(), 3);
    assert_ne!(desc.models[0].object, desc.models[1].object);

    let scene = compile(&desc, &CompileOptions::default());
    assert_eq!(scene.triangle_count(), 24);
    assert!(scene.features.textures && scene.features.vertex_normals);
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for i in 0..scene.triangle_count() {
        if scene.line_of(i) == 6 {
            for v in scene.triangles.vertices(i) {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    assert_eq!((lo, hi), (Vec3::new(-1.0, 1.0, 2.5), Vec3::new(3.0, 3.0, 3.5)), "under the transform");
}

#[test]
fn textures_are_sampled_bilinearly_at_interpolated_coordinates() {
    let dir = TempDir::new("tex");
    dir.write(
        "quad.obj",
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n",
    );
    dir.write("tex.ppm", PPM);
    // The quad fills the view exactly: tan(20°) · 6 ≈ 2.18 > 1, so scale it up to fill it.
    let s = dir.write("s.test", format!("{HEADER}ambient 1 1 1\nscale 3 3 1\nmodel tex.ppm quad.obj\n"));
    let scene = compile(&parse_file(&s, &Limits::default()).unwrap(), &CompileOptions::default());
    assert!(!scene.features.vertex_normals, "the quad has no normals");
    let image = linear(&scene, Engine::Packet, 2);
    let at = |u: f32, v: f32| {
        // Texture coordinate → world → pixel.
        let (x, y) = (3.0 * (2.0 * u - 1.0), 3.0 * (2.0 * v - 1.0));
        let half = 6.0 * 20f32.to_radians().tan();
        let px = ((x / half + 1.0) * 32.0) as usize;
        let py = ((1.0 - y / half) * 32.0) as usize;
        image[py * 64 + px]
    };
    // Texel centres are the texels; half-way between them, the mean.
    // (A pixel centre is up to a pixel from the point asked for: 0.02 in texel units.)
    let close = |a: Vec3, b: Vec3| (a - b).abs().max_element() < 0.05;
    assert!(close(at(0.25, 0.75), Vec3::X), "{}", at(0.25, 0.75));
    assert!(close(at(0.75, 0.75), Vec3::Y), "{}", at(0.75, 0.75));
    assert!(close(at(0.25, 0.25), Vec3::Z), "{}", at(0.25, 0.25));
    assert!(close(at(0.75, 0.25), Vec3::ONE), "{}", at(0.75, 0.25));
    assert!(close(at(0.5, 0.75), Vec3::new(0.5, 0.5, 0.0)), "{}", at(0.5, 0.75));
}

fn model_error(files: &[(&str, &[u8])], line: &str) -> String {
    let dir = TempDir::new(&format!("err{}", files.len() + line.len()));
    for (name, contents) in files {
        dir.write(name, contents);
    }
    let s = dir.write("scene.test", format!("{HEADER}diffuse 1 1 1\n{line}\n"));
    parse_file(&s, &Limits::default())
        .unwrap_err()
        .to_string()
        .replace(&dir.path().display().to_string(), "DIR")
}

#[test]
fn a_model_beyond_the_range_of_f32_under_its_transform_is_an_error_on_its_line() {
    // The f32 engines saw nothing of it; the f64 reference engine rendered it.
    let e = model_error(
        &[("c.obj", CUBE.as_bytes()), ("t.ppm", PPM.as_bytes())],
        "scale 1e20 1e20 1e20\nscale 1e20 1 1\nmodel t.ppm c.obj",
    );
    assert_eq!(
        e,
        "DIR/scene.test:6: model: the mesh reaches beyond the range of f32 (about ±3.4e38) under the \
         current transform"
    );
    let files = [("c.obj", CUBE.as_bytes()), ("t.ppm", PPM.as_bytes())];
    let dir = TempDir::new("model-in-range");
    for (name, contents) in files {
        dir.write(name, contents);
    }
    let s = dir.write("scene.test", format!("{HEADER}scale 1e37 1e37 1e37\nmodel t.ppm c.obj\n"));
    parse_file(&s, &Limits::default()).expect("1e37 times the cube stays within f32");
}

#[test]
fn model_errors_name_the_scene_line_and_the_file() {
    let ppm = PPM.as_bytes();
    let e = model_error(&[("t.ppm", ppm)], "model t.ppm missing.obj");
    assert!(
        e.starts_with("DIR/scene.test:4: model: cannot read model DIR/missing.obj: ")
            && e.contains("No such file"),
        "{e}"
    );
    let e = model_error(
        &[("t.ppm", ppm), ("bad.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")],
        "model t.ppm bad.obj",
    );
    assert_eq!(
        e,
        "DIR/scene.test:4: model: DIR/bad.obj:4: face corner `7`: vertex index 7 is out of range: the file has 3 \
         `v` lines"
    );
    let e = model_error(&[("t.ppm", ppm), ("bad.obj", b"v 0 0 zero\nf 1 1 1\n")], "model t.ppm bad.obj");
    assert_eq!(e, "DIR/scene.test:4: model: DIR/bad.obj:1: `zero` is not a number");
    // Each error names the OBJ line and what was expected (found by a hostile-input probe:
    // tobj's messages name neither, and it ignores `vt` and `vn` indices in a file without
    // such lines).
    let tri = "v -1 -1 0\nv 1 -1 0\nv 0 1 0\n";
    for (body, expected) in [
        (
            "f 1/5 2/5 3/5\n",
            "4: face corner `1/5`: texture coordinate index 5 is out of range: the file has 0 `vt` lines",
        ),
        (
            "vn 0 0 1\nf 1//1 2//1 3//9\n",
            "5: face corner `3//9`: normal index 9 is out of range: the file has 1 `vn` line",
        ),
        (
            "f 1//9 2//9 3//9\n",
            "4: face corner `1//9`: normal index 9 is out of range: the file has 0 `vn` lines",
        ),
        ("f 0 1 2\n", "4: face corner `0`: vertex index 0 (OBJ indices count from 1)"),
        (
            "f -1 -2 -4\n",
            "4: face corner `-4`: vertex index -4 is out of range: the file has 3 `v` lines before it",
        ),
        ("f 1 2 3 x\n", "4: face corner `x`: vertex index `x` is not an integer"),
        ("f 1/2/3/4 2 3\n", "4: face corner `1/2/3/4` is not of the form v, v/vt, v//vn or v/vt/vn"),
        ("v 1\nf 1 2 3\n", "4: `v` needs 3 numbers (x y z), found 1"),
        ("v 1e39 0 0\nf 1 2 4\n", "4: `1e39` is beyond the range of f32 (about ±3.4e38)"),
    ] {
        let obj = format!("{tri}{body}");
        let e = model_error(&[("t.ppm", ppm), ("bad.obj", obj.as_bytes())], "model t.ppm bad.obj");
        assert_eq!(e, format!("DIR/scene.test:4: model: DIR/bad.obj:{expected}"), "{obj:?}");
    }
    let e = model_error(&[("t.ppm", ppm), ("bad.obj", b"v 0 0 0\n\xff\n")], "model t.ppm bad.obj");
    assert_eq!(e, "DIR/scene.test:4: model: DIR/bad.obj:2: the line is not UTF-8 text (an OBJ file is text)");
    let e =
        model_error(&[("c.obj", CUBE.as_bytes()), ("t.ppm", b"P3\n2 2\n255\n1 2 3\n")], "model t.ppm c.obj");
    assert!(e.starts_with("DIR/scene.test:4: model: cannot read texture DIR/t.ppm: "), "{e}");
    let e = model_error(&[("c.obj", CUBE.as_bytes()), ("t.png", b"not a png")], "model t.png c.obj");
    assert!(e.starts_with("DIR/scene.test:4: model: cannot read texture DIR/t.png: "), "{e}");
    let e = model_error(&[], "model nothing.png nothing.obj");
    let lines: Vec<&str> = e.lines().collect();
    assert_eq!(lines.len(), 2, "both files are reported: {e}");
    assert!(
        lines[0].contains("cannot read texture DIR/nothing.png")
            && lines[1].contains("cannot read model DIR/nothing.obj")
    );
    let e = model_error(&[], "model only-one.obj");
    assert_eq!(e, "DIR/scene.test:4: model: expected 2 parameters (texture mesh), found 1");
}

#[test]
fn the_showcase_scenes_parse() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    for name in ["chess", "spheres", "dice", "table"] {
        let desc = parse_file(&dir.join(format!("{name}.test")), &Limits::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let scene = compile(&desc, &CompileOptions::default());
        assert!(scene.features.area_lights, "{name}: soft shadows");
        assert!(scene.features.textures, "{name}: textured models");
    }
}

// ---------------------------------------------------------------------------------------------
// Nothing changes for scenes without the extension

/// FNV-1a of the 8-bit image of each course scene, as rendered before the extension existed;
/// the four scenes with spheres (scene4-diffuse, scene4-specular, scene5, scene6) re-pinned when
/// the sphere test moved from unit-sphere space to the sphere's own scale (issue #16: rounding
/// only, scene5 RMSE 0.011; every conformance figure unchanged to the shown digit), and scene6
/// again when transforms were composed in f64 (RMSE 0.007, no pixel off by more than 16).
const BEFORE: [(&str, u64); 10] = [
    ("scene1", 0x1c3b445dfd145060),
    ("scene2", 0x7e4b935ab8ec0985),
    ("scene3", 0x71fdcbcb8eb373db),
    ("scene4-ambient", 0x71fdcbcb8eb373db),
    ("scene4-diffuse", 0x0fe18800e08ab0bf),
    ("scene4-emission", 0x71fdcbcb8eb373db),
    ("scene4-specular", 0x8813d641c2cf06ea),
    ("scene5", 0x870d41be1bd2e523),
    ("scene6", 0x5c8d46ef94e8f0fa),
    ("scene7", 0xfa214a69d48951c0),
];

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf29ce484222325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100000001b3))
}

#[test]
fn scenes_without_the_extension_render_exactly_as_before() {
    let mut changed = Vec::new();
    for (name, hash) in BEFORE {
        // The hashes were taken with the Möller–Trumbore kernel, the only one then; the watertight
        // default moves some hits by an ulp (docs/accuracy.md).
        let settings = rt::compile::Settings {
            intersection: rt::compile::Intersection::MollerTrumbore,
            ..Default::default()
        };
        let options = CompileOptions { settings, ..CompileOptions::default() };
        let scene = compile(&parse(&scene_text(name), "test.test"), &options);
        let f = scene.features;
        assert!(!(f.area_lights || f.translucency || f.refraction || f.textures), "{name}: {f:?}");
        assert!(scene.optics.is_none() && scene.texturing.is_none(), "{name}: extension data compiled");
        let got = fnv1a(&render_rgb8(&scene, Engine::Packet, 2));
        if got != hash {
            changed.push(format!("{name}: 0x{got:016x}"));
        }
    }
    assert!(changed.is_empty(), "images changed: {}", changed.join(", "));
}

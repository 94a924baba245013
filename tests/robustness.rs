//! Numerics at the extremes: watertight meshes, scale and translation invariance, tiny, degenerate
//! and needle triangles, in-plane rays, near occluders, facing mirrors, camera extremes and
//! degenerate ray directions, on the scalar oracle and every packet path alike.

mod common;

use common::*;
use glam::{DVec3, Vec3};
use rt::compile::Intersection;
use rt::compile::{CompileOptions, CompiledScene, NO_HIT, compile};
use rt::render::{RenderOptions, render};
use rt::shade::Surface;
use rt::trace::packet::{Hit8, Ray8};
use rt::trace::stream::Engine;
use rt::trace::{Hit, Ray, scalar, traverse, wide};

fn compile_with(text: &str, intersection: Intersection) -> CompiledScene {
    compile(
        &parse(text, "robustness.test"),
        &CompileOptions {
            settings: rt::compile::Settings { intersection, ..Default::default() },
            ..CompileOptions::default()
        },
    )
}

/// A closed UV sphere of `rings × segments` quads (fans at the poles), centred at `c`, radius `r`,
/// as scene commands (vertices shared by index).
fn uv_sphere(c: Vec3, r: f32, rings: usize, segments: usize) -> (String, Vec<Vec3>, Vec<[usize; 3]>) {
    let mut v = vec![c + Vec3::new(0.0, r, 0.0)];
    for i in 1..rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            v.push(c + r * Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()));
        }
    }
    v.push(c - Vec3::new(0.0, r, 0.0));
    let ring = |i: usize, j: usize| 1 + (i - 1) * segments + j % segments;
    let south = v.len() - 1;
    let mut t = Vec::new();
    for j in 0..segments {
        t.push([0, ring(1, j + 1), ring(1, j)]);
        t.push([south, ring(rings - 1, j), ring(rings - 1, j + 1)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            t.push([ring(i, j), ring(i, j + 1), ring(i + 1, j + 1)]);
            t.push([ring(i, j), ring(i + 1, j + 1), ring(i + 1, j)]);
        }
    }
    let mut s = format!("maxverts {}\n", v.len());
    for p in &v {
        s += &format!("vertex {:e} {:e} {:e}\n", p.x, p.y, p.z);
    }
    for tri in &t {
        s += &format!("tri {} {} {}\n", tri[0], tri[1], tri[2]);
    }
    (s, v, t)
}

fn header(eye: Vec3, center: Vec3, fovy: f32, size: (u32, u32)) -> String {
    format!(
        "size {} {}\ncamera {:e} {:e} {:e} {:e} {:e} {:e} 0 1 0 {}\noutput robustness.png\n",
        size.0, size.1, eye.x, eye.y, eye.z, center.x, center.y, center.z, fovy
    )
}

/// World point `p` in the render space of `scene` (world − origin, as the compiler rounds it).
fn in_render(scene: &CompiledScene, p: Vec3) -> Vec3 {
    (p.as_dvec3() - scene.origin).as_vec3()
}

/// Every path's answers for `rays` (the groups on every instruction set the CPU runs), checked
/// against the scalar oracle (same primitive, same `t` bits) and returned as the scalar closest
/// hits.
fn all_paths(scene: &CompiledScene, rays: &[Ray]) -> Vec<Hit> {
    let expect: Vec<Hit> = rays.iter().map(|r| scalar::intersect(scene, r)).collect();
    let blocked: Vec<bool> = rays.iter().map(|r| scalar::occluded(scene, r)).collect();
    for (i, ray) in rays.iter().enumerate() {
        assert_eq!(wide::intersect1(scene, ray), expect[i], "single ray {i} {ray:?}");
        assert_eq!(wide::occluded1(scene, ray), blocked[i], "single occluded {i} {ray:?}");
    }
    for (p, chunk) in rays.chunks(8).enumerate() {
        let packet = Ray8::from_rays(chunk);
        let hits = traverse::intersect8(scene, &packet);
        let b = traverse::occluded8(scene, &packet);
        for lane in 0..chunk.len() {
            let e = expect[p * 8 + lane];
            assert_eq!(hits.lane(lane).prim, e.prim, "packet {p} lane {lane}");
            if e.is_hit() {
                assert_eq!(hits.lane(lane), e, "packet {p} lane {lane}");
            }
            assert_eq!(b & (1 << lane) != 0, blocked[p * 8 + lane], "packet occluded {p} lane {lane}");
        }
    }
    // Groups with the kernels of every instruction set the CPU runs.
    for isa in isas() {
        for (g, group) in rays.chunks(8 * 32).enumerate() {
            let packets: Vec<Ray8> = group.chunks(8).map(Ray8::from_rays).collect();
            let mut hits = vec![Hit8::miss(rt::simd::F8::ZERO); packets.len()];
            let mut b = vec![0u32; packets.len()];
            traverse::intersect_group_on(isa, scene, &packets, &mut hits);
            traverse::occluded_group_on(isa, scene, &packets, &mut b);
            for (k, ray_hit) in expect[g * 256..g * 256 + group.len()].iter().enumerate() {
                let got = hits[k / 8].lane(k % 8);
                assert_eq!(got.prim, ray_hit.prim, "{isa:?} group {g} ray {k}");
                if ray_hit.is_hit() {
                    assert_eq!(got, *ray_hit, "{isa:?} group {g} ray {k}");
                }
                let blocked_here = blocked[g * 256 + k];
                assert_eq!(
                    b[k / 8] & (1 << (k % 8)) != 0,
                    blocked_here,
                    "{isa:?} group occluded {g} ray {k}"
                );
            }
        }
    }
    expect
}

/// Rays at every vertex and edge midpoint of the mesh: from its centre, from random points
/// inside, and from outside along the outward normal.
fn mesh_rays(c: Vec3, r: f32, v: &[Vec3], t: &[[usize; 3]], seed: u64) -> Vec<Ray> {
    let mut targets: Vec<Vec3> = v.to_vec();
    for tri in t {
        for k in 0..3 {
            targets.push((v[tri[k]] + v[tri[(k + 1) % 3]]) * 0.5);
        }
    }
    let mut rng = Pcg::new(seed);
    let mut rays = Vec::new();
    for &p in &targets {
        let inside = c + (rng.direction() * rng.range(0.0, 0.5 * r));
        let outside = c + (p - c) * 3.0;
        for o in [c, inside, outside] {
            rays.push(Ray { origin: o, dir: p - o, t_min: 0.0, t_max: f32::INFINITY });
        }
    }
    rays
}

#[test]
fn closed_mesh_has_no_leaks_at_vertices_and_edges() {
    for (c, r) in [(Vec3::ZERO, 1.0), (Vec3::new(1e3, -2e3, 5e2), 3.0), (Vec3::new(0.3, 0.1, -0.2), 1e-3)] {
        let (mesh, v, t) = uv_sphere(c, r, 24, 48);
        let text = header(c + Vec3::new(0.0, 0.0, 5.0 * r), c, 45.0, (8, 8)) + &mesh;
        let wt = compile_with(&text, Intersection::Watertight);
        // Aimed at the vertices as stored, in render space.
        let v: Vec<Vec3> = v.iter().map(|&p| in_render(&wt, p)).collect();
        let rays = mesh_rays(in_render(&wt, c), r, &v, &t, 3);
        let hits = all_paths(&wt, &rays);
        let leaks = hits.iter().filter(|h| !h.is_hit()).count();
        assert_eq!(leaks, 0, "watertight: {leaks} of {} rays leak at centre {c} radius {r}", rays.len());
        // Möller–Trumbore, for the record (it is allowed to leak); its paths must agree too.
        let mt = compile_with(&text, Intersection::MollerTrumbore);
        let mt_leaks = all_paths(&mt, &rays).iter().filter(|h| !h.is_hit()).count();
        eprintln!(
            "centre {c} radius {r}: {} rays, leaks: watertight 0, Möller–Trumbore {mt_leaks}",
            rays.len()
        );
    }
}

#[test]
fn camera_inside_a_closed_mesh_sees_only_the_mesh() {
    let c = Vec3::new(1e3, 7.0, -3e2);
    let (mesh, ..) = uv_sphere(c, 2.0, 16, 32);
    let text = header(c, c + Vec3::new(0.3, 0.2, -1.0), 120.0, (96, 64)) + "ambient 1 1 1\n" + &mesh;
    for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
        let scene = compile_with(&text, mode);
        let tile = rt::util::rect::PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height };
        let (mut rays, mut pixels) = (Vec::new(), Vec::new());
        rt::compile::camera::primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
        // And random rays from random points inside, in every direction.
        let mut rng = Pcg::new(9);
        for _ in 0..20_000 {
            let o = in_render(&scene, c) + rng.direction() * rng.range(0.0, 1.9);
            rays.push(Ray { origin: o, dir: rng.direction(), t_min: 0.0, t_max: f32::INFINITY });
        }
        let leaks = all_paths(&scene, &rays).iter().filter(|h| !h.is_hit()).count();
        if mode == Intersection::Watertight {
            assert_eq!(leaks, 0, "{leaks} of {} rays from inside leak", rays.len());
        }
        eprintln!("{mode:?}: {leaks} of {} rays from inside leak", rays.len());
        // The rendered image is white everywhere (ambient 1).
        let image = render_rgb8(&scene, Engine::Packet, 2);
        if mode == Intersection::Watertight {
            assert!(image.iter().all(|&b| b == 255), "a pixel of the inside view is not the mesh");
        }
    }
}

/// A small scene: a tessellated sphere, an analytic sphere, an ellipsoid and a floor quad, a
/// point and a directional light, mirrors at depth 3; every length scaled by `s` and moved by `d`.
fn scene_at(s: f32, d: Vec3) -> String {
    let p = |v: Vec3| v * s + d;
    let (mesh, ..) = uv_sphere(p(Vec3::new(-0.9, 0.0, 0.0)), 0.8 * s, 12, 24);
    let eye = p(Vec3::new(0.0, 1.5, 4.0));
    let center = p(Vec3::new(0.0, 0.0, 0.0));
    let light = p(Vec3::new(2.0, 4.0, 3.0));
    let q = [
        p(Vec3::new(-3.0, -0.8, -3.0)),
        p(Vec3::new(3.0, -0.8, -3.0)),
        p(Vec3::new(3.0, -0.8, 3.0)),
        p(Vec3::new(-3.0, -0.8, 3.0)),
    ];
    let sph = p(Vec3::new(0.9, 0.0, 0.0));
    let ell = p(Vec3::new(0.0, 0.2, -1.5));
    let mut t = header(eye, center, 40.0, (96, 72));
    t += "maxdepth 3\nambient 0.05 0.05 0.05\nspecular 0.3 0.3 0.3\nshininess 20\n";
    t += &format!(
        "point {:e} {:e} {:e} 0.7 0.7 0.7\ndirectional 0.3 1 0.5 0.3 0.3 0.3\n",
        light.x, light.y, light.z
    );
    t += "diffuse 0.2 0.5 0.8\n";
    t += &mesh;
    t += "diffuse 0.8 0.3 0.2\n";
    t += &format!("sphere {:e} {:e} {:e} {:e}\n", sph.x, sph.y, sph.z, 0.7 * s);
    t += &format!(
        "pushTransform\ntranslate {:e} {:e} {:e}\nscale {:e} {:e} {:e}\nsphere 0 0 0 1\npopTransform\n",
        ell.x,
        ell.y,
        ell.z,
        1.2 * s,
        0.4 * s,
        0.6 * s
    );
    t += "diffuse 0.6 0.6 0.6\nspecular 0 0 0\n";
    t += "maxverts 4\n";
    for v in q {
        t += &format!("vertex {:e} {:e} {:e}\n", v.x, v.y, v.z);
    }
    t += &format!("tri {} {} {}\ntri {} {} {}\n", 0, 2, 1, 0, 3, 2);
    t
}

#[test]
fn scaled_and_translated_scenes_render_the_same() {
    let reference = render_rgb8(&compile_text(&scene_at(1.0, Vec3::ZERO)), Engine::Packet, 2);
    // (scale, translation): the tolerance below holds for each.
    let cases = [
        (1e-6, Vec3::ZERO),
        (1e6, Vec3::ZERO),
        (1.0, Vec3::splat(100.0)),
        (1e-3, Vec3::new(1.0, -2.0, 0.5)),
        (1e6, Vec3::splat(1e6)),
        (1e-6, Vec3::splat(1e-6)),
    ];
    for (s, d) in cases {
        let scene = compile_text(&scene_at(s, d));
        for engine in [Engine::Packet, Engine::Scalar] {
            let image = render_rgb8(&scene, engine, 2);
            let c = rt::compare::compare(&reference, &image, scene.width, scene.height, 16, false);
            eprintln!(
                "scale {s:e} offset {d}: {engine:?} rmse {:.3} max {} over-16 {:.4}",
                c.rmse,
                c.max_diff,
                c.over_fraction()
            );
            // Scaling changes the rounding of every input, so silhouettes may move by a pixel.
            assert!(c.rmse < 4.0 && c.over_fraction() < 0.01, "scale {s:e} offset {d}: {c:?}");
        }
    }
}

/// scene6 moved by `d` (camera, lights and geometry together: a `translate` before everything,
/// which carries the lights too, and the camera's eye and centre moved by `d`).
fn scene6_moved(d: DVec3) -> String {
    let text = scene_text("scene6");
    let mut out = String::new();
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        if words.first() == Some(&"camera") {
            let v: Vec<f64> = words[1..].iter().map(|w| w.parse().unwrap()).collect();
            let (eye, center) = (DVec3::new(v[0], v[1], v[2]) + d, DVec3::new(v[3], v[4], v[5]) + d);
            // The camera's numbers are read as f32: the moves below keep them exact.
            assert_eq!(eye.as_vec3().as_dvec3(), eye, "eye {eye} is not an f32");
            assert_eq!(center.as_vec3().as_dvec3(), center, "center {center} is not an f32");
            out += &format!(
                "camera {} {} {} {} {} {} {}\ntranslate {} {} {}\n",
                eye.x,
                eye.y,
                eye.z,
                center.x,
                center.y,
                center.z,
                words[7..].join(" "),
                d.x,
                d.y,
                d.z
            );
        } else {
            out += line;
            out += "\n";
        }
    }
    out
}

#[test]
fn scene6_moved_far_from_the_origin_renders_the_same() {
    // Targets of issue #16: under 0.1 % of pixels off by more than 16 for moves up to 1e5, under
    // 0.5 % at 1e6 (before render space
    // was relative to the camera, for these moves: 0.019 %, 0.16 %, 1.6 %, 9.2 %).
    let reference = render_rgb8(&compile_text(&scene_text("scene6")), Engine::Packet, 2);
    let mut report = Vec::new();
    for (s, limit) in [(1e3, 0.001), (1e4, 0.001), (1e5, 0.001), (1e6, 0.005)] {
        // Integer components (exact in f32), not multiples of the origin's grid.
        let d = DVec3::new(1.0, -0.7, 0.3) * s + DVec3::new(7.0, 3.0, -5.0);
        let scene = compile_text(&scene6_moved(d));
        for (engine, threads) in [(Engine::Packet, 2), (Engine::Scalar, 1)] {
            let image = render_rgb8(&scene, engine, threads);
            let c = rt::compare::compare(&reference, &image, scene.width, scene.height, 16, false);
            report.push(format!("{s:e} {engine:?}: {:.3}% (rmse {:.3})", 100.0 * c.over_fraction(), c.rmse));
            assert!(c.over_fraction() < limit, "moved by {d}: {engine:?}: {c:?}");
        }
    }
    eprintln!("scene6 moved, pixels over 16: {}", report.join(", "));
}

/// A scene from `body`, with a camera that does not matter.
fn bare(body: &str) -> CompiledScene {
    compile_text(&(header(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, 45.0, (16, 16)) + body))
}

fn ray(o: Vec3, d: Vec3) -> Ray {
    Ray { origin: o, dir: d, t_min: 0.0, t_max: f32::INFINITY }
}

#[test]
fn tiny_degenerate_and_needle_triangles() {
    // Degenerate: a point, collinear vertices, a repeated vertex. Needle: 1 long, 1e-7 wide.
    // Tiny: 1e-6 across.
    let body = "maxverts 12\n\
        vertex 0 0 0\nvertex 0 0 0\nvertex 0 0 0\n\
        vertex 1 1 0\nvertex 2 2 0\nvertex 3 3 0\n\
        vertex -1 2 0\nvertex -1 2 0\nvertex -2 3 0\n\
        vertex 2 -1 0\nvertex 3 -1 0\nvertex 2 -0.9999999 0\n\
        tri 0 1 2\ntri 3 4 5\ntri 6 7 8\ntri 9 10 11\n";
    let scene = bare(body);
    let z = Vec3::new(0.0, 0.0, 1.0);
    let mut rays = vec![];
    for target in [
        Vec3::ZERO,
        Vec3::new(1.5, 1.5, 0.0),
        Vec3::new(2.0, 2.0, 0.0),
        Vec3::new(-1.0, 2.0, 0.0),
        Vec3::new(-1.5, 2.5, 0.0),
    ] {
        for k in 0..16 {
            let o = target + z + Vec3::new(0.01 * k as f32, -0.02 * k as f32, 0.0);
            rays.push(ray(o, target - o));
        }
    }
    let n_degenerate = rays.len();
    for k in 0..64 {
        let target = Vec3::new(2.0 + k as f32 / 64.0, -1.0 + 0.5e-7 * (1.0 - k as f32 / 64.0), 0.0);
        rays.push(ray(target + z * 3.0, -z));
    }
    let hits = all_paths(&scene, &rays);
    for (i, h) in hits.iter().enumerate() {
        if i < n_degenerate {
            assert!(!h.is_hit(), "degenerate triangle hit by ray {i}: {h:?}");
        } else if h.is_hit() {
            assert!(h.t.is_finite() && h.u.is_finite() && h.v.is_finite(), "needle hit {h:?}");
        }
    }
    let needle_hits = hits[n_degenerate..].iter().filter(|h| h.is_hit()).count();
    eprintln!("needle: {needle_hits} of 64 rays hit");

    // Triangles 1e-6 across, far from the origin too.
    for offset in [Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0)] {
        let (a, b, c) = (offset, offset + Vec3::new(1e-6, 0.0, 0.0), offset + Vec3::new(0.0, 1e-6, 0.0));
        let body = format!(
            "maxverts 3\nvertex {:e} {:e} {:e}\nvertex {:e} {:e} {:e}\nvertex {:e} {:e} {:e}\ntri 0 1 2\n",
            a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z
        );
        let scene = bare(&body);
        let inside = offset + Vec3::new(2.5e-7, 2.5e-7, 0.0);
        let outside = offset + Vec3::new(1e-6, 1e-6, 0.0);
        let rays = [ray(inside + z, -z), ray(outside + z, -z), ray(inside + z * 1e-5, -z)];
        let hits = all_paths(&scene, &rays);
        assert!(hits[0].is_hit() && hits[2].is_hit(), "tiny triangle at {offset} missed: {hits:?}");
        assert!(!hits[1].is_hit(), "tiny triangle at {offset} hit outside: {hits:?}");
    }
    // And a render of the degenerate scene is finite (checked by render_rgb8).
    render_rgb8(&scene, Engine::Packet, 1);
    render_rgb8(&scene, Engine::Scalar, 1);
}

#[test]
fn rays_in_the_plane_of_a_triangle_and_parallel_to_it() {
    // Axis-aligned (z = 0) and tilted triangles.
    let body = "maxverts 6\nvertex -1 -1 0\nvertex 1 -1 0\nvertex 0 1 0\n\
        vertex 2 0 0\nvertex 4 0 1\nvertex 3 1 0.5\ntri 0 1 2\ntri 3 4 5\n";
    let scene = bare(body);
    let mut rays = Vec::new();
    for k in 0..32 {
        let a = k as f32 * 0.2;
        let d = Vec3::new(a.cos(), a.sin(), 0.0);
        rays.push(ray(-3.0 * d, d)); // in the plane z = 0, through the triangle
        rays.push(ray(-3.0 * d + Vec3::new(0.0, 0.0, 1e-6), d)); // parallel, just above
        rays.push(ray(-3.0 * d - Vec3::new(0.0, 0.0, 1e-30), d)); // parallel, just below
    }
    let hits = all_paths(&scene, &rays);
    for (i, h) in hits.iter().enumerate() {
        assert!(!h.is_hit() || h.prim != 0, "ray {i} in or parallel to the plane z = 0 hit it: {h:?}");
    }
    // The tilted triangle: rays in its plane, from a vertex along an edge and across it.
    let (a, b, c) = (Vec3::new(2.0, 0.0, 0.0), Vec3::new(4.0, 0.0, 1.0), Vec3::new(3.0, 1.0, 0.5));
    let n = (b - a).cross(c - a).normalize();
    let mut rays = Vec::new();
    for (p, q) in [(a, b), (a, c), (b, c), (a, (b + c) * 0.5)] {
        let d = q - p;
        rays.push(ray(p - 2.0 * d, d));
        rays.push(ray(p - 2.0 * d + n * 1e-4, d));
    }
    let hits = all_paths(&scene, &rays);
    for (i, h) in hits.iter().enumerate() {
        // In-plane hits are measure zero: allowed on an edge, but never with a non-finite value.
        assert!(h.t.is_finite() || !h.is_hit(), "ray {i}: {h:?}");
        if i % 2 == 1 {
            assert!(!h.is_hit(), "parallel ray {i} above the tilted triangle hit it: {h:?}");
        }
    }
}

/// The surface point of the closest hit, and a shadow ray from it to `light`.
fn shadow_ray(scene: &CompiledScene, r: &Ray, light: Vec3) -> Ray {
    let hit = scalar::intersect(scene, r);
    assert!(hit.is_hit(), "{r:?} missed");
    let surface = Surface::at(scene, r, &hit);
    let o = surface.offset_origin(light - surface.p);
    Ray { origin: o, dir: light - o, t_min: 0.0, t_max: rt::shade::light::SHADOW_END }
}

#[test]
fn an_occluder_just_above_a_surface_still_shadows_and_nothing_self_shadows() {
    for (scale, offset) in
        [(1.0, Vec3::ZERO), (1.0, Vec3::new(1e3, 0.0, -1e3)), (1e-3, Vec3::ZERO), (1e3, Vec3::splat(1e4))]
    {
        let p = |v: Vec3| v * scale + offset;
        let quad = |y: f32, h: f32| -> Vec<Vec3> {
            vec![
                p(Vec3::new(-h, y, -h)),
                p(Vec3::new(h, y, -h)),
                p(Vec3::new(h, y, h)),
                p(Vec3::new(-h, y, h)),
            ]
        };
        let mut body = String::from("maxverts 8\n");
        for v in quad(0.0, 1.0).into_iter().chain(quad(1e-5, 0.5)) {
            body += &format!("vertex {:e} {:e} {:e}\n", v.x, v.y, v.z);
        }
        let floor = "tri 0 1 2\ntri 0 2 3\n";
        let occluder = "tri 4 5 6\ntri 4 6 7\n";
        let light = p(Vec3::new(0.1, 2.0, 0.2));
        let with = bare(&(body.clone() + floor + occluder));
        let without = bare(&(body + floor));
        let mut rng = Pcg::new(4);
        let (mut blocked_rays, mut free_rays) = (Vec::new(), Vec::new());
        for _ in 0..256 {
            // From below the floor, up through it at a point under the occluder.
            let target = p(Vec3::new(rng.range(-0.3, 0.3), 0.0, rng.range(-0.3, 0.3)));
            let o = target - Vec3::new(rng.range(-0.2, 0.2), 1.0, rng.range(-0.2, 0.2)) * scale;
            let r = ray(o, target - o);
            blocked_rays.push(shadow_ray(&with, &r, light));
            free_rays.push(shadow_ray(&without, &r, light));
        }
        for (k, r) in blocked_rays.iter().enumerate() {
            assert!(
                scalar::occluded(&with, r),
                "scale {scale}: shadow ray {k} passes an occluder 1e-5 above"
            );
        }
        for (k, r) in free_rays.iter().enumerate() {
            assert!(!scalar::occluded(&without, r), "scale {scale}: shadow ray {k} hits its own surface");
        }
        all_paths(&with, &blocked_rays);
        all_paths(&without, &free_rays);
    }
    // Spheres, small and huge, near and far: a ray leaving the outside never hits the sphere.
    for (c, r) in [(Vec3::ZERO, 1.0), (Vec3::new(1e4, -3e3, 2e3), 0.5), (Vec3::new(0.0, -1e6, 0.0), 1e6)] {
        let scene = bare(&format!("sphere {:e} {:e} {:e} {:e}\n", c.x, c.y, c.z, r));
        let mut rng = Pcg::new(6);
        let mut rays = Vec::new();
        for _ in 0..512 {
            let n = rng.direction();
            let target = c + n * r;
            let o = target + (n + rng.direction() * 0.5) * r.min(10.0);
            let primary = ray(o, target - o);
            let hit = scalar::intersect(&scene, &primary);
            if !hit.is_hit() {
                continue;
            }
            let s = Surface::at(&scene, &primary, &hit);
            let w = (rng.direction() + s.ng * 1.01).normalize();
            rays.push(ray(s.offset_origin(w), w));
        }
        assert!(rays.len() > 400, "only {} of 512 rays hit the sphere at {c}", rays.len());
        let hits = all_paths(&scene, &rays);
        let again = hits.iter().filter(|h| h.is_hit()).count();
        assert_eq!(again, 0, "sphere at {c} radius {r}: {again} rays leaving it hit it again");
    }
}

#[test]
fn shadow_rays_stop_short_of_a_light_on_a_surface() {
    // A point light exactly on a wall: the wall does not shadow the floor from it.
    let body = "maxverts 7\nvertex -1 0 -1\nvertex 1 0 -1\nvertex 1 0 1\nvertex -1 0 1\n\
        vertex -1 -1 -1\nvertex 1 -1 -1\nvertex 0 2 -1\ntri 0 1 2\ntri 0 2 3\ntri 4 5 6\n";
    let scene = bare(body);
    let light = Vec3::new(0.0, 0.5, -1.0);
    let r = ray(Vec3::new(0.2, 1.0, 0.5), Vec3::new(0.0, -1.0, 0.0));
    let s = shadow_ray(&scene, &r, light);
    assert!(!scalar::occluded(&scene, &s), "the wall under the light shadows");
    all_paths(&scene, &[s]);
}

#[test]
fn distant_and_huge_spheres_are_accurate() {
    // (centre, radius, origin, target on the sphere): t is checked against f64.
    let cases = [
        (DVec3::new(0.0, 0.0, -1e6), 1.0, DVec3::ZERO),
        // A ground sphere of radius 1e6, 1e3 below the origin (closer: see the next test).
        (DVec3::new(0.0, -1e6, 0.0), 1e6 - 1e3, DVec3::ZERO),
        (DVec3::new(3e5, 2e5, -7e5), 1e3, DVec3::new(1.0, 2.0, 3.0)),
        (DVec3::new(0.0, 0.0, 0.0), 1e-4, DVec3::new(0.0, 0.0, 5.0)),
    ];
    for (c, radius, o) in cases {
        let cf = c.as_vec3();
        let scene = bare(&format!("sphere {:e} {:e} {:e} {:e}\n", cf.x, cf.y, cf.z, radius));
        let mut rng = Pcg::new(8);
        let mut rays = Vec::new();
        let mut exact = Vec::new();
        for _ in 0..256 {
            let n = rng.direction().as_dvec3();
            let p = c + n * radius;
            let d = (p - o).as_vec3();
            let (d64, o64) = (d.as_dvec3(), o.as_vec3().as_dvec3());
            // The f64 near root of |o + t d − c|² = r² for the f32 ray.
            let (l, cc) = (o64 - c, radius * radius);
            let (a, b) = (d64.dot(d64), l.dot(d64));
            let disc = b * b - a * (l.dot(l) - cc);
            // Rays near the silhouette are left out: at 1e6 radii the f32 centre alone is
            // uncertain by a few per cent of the radius.
            if disc <= 0.25 * b * b {
                continue;
            }
            let q = -b - disc.sqrt().copysign(b);
            let (t0, t1) = ((l.dot(l) - cc) / q, q / a);
            exact.push(t0.min(t1));
            rays.push(ray(o.as_vec3(), d));
        }
        let hits = all_paths(&scene, &rays);
        let mut worst: f64 = 0.0;
        for (h, &t) in hits.iter().zip(&exact) {
            if t > 0.0 {
                assert!(h.is_hit(), "sphere at {c} r {radius}: ray missed, exact t {t}");
                worst = worst.max(((h.t as f64 - t) / t).abs());
            }
        }
        eprintln!("sphere at {c} radius {radius}: worst relative t error {worst:e}");
        assert!(worst < 1e-3, "sphere at {c} radius {radius}: relative t error {worst:e}");
    }
}

/// `t` of the nearest hit of the f32 ray `(o, d)` on the sphere of radius `r` centred at
/// `(0, −r, 0)`, in f64 from a form that has no cancellation for origins near its top:
/// `|o − C|² − r² = o_y·(o_y + 2r) + o_x² + o_z²`.
fn ground_sphere_t(r: f64, o: Vec3, d: Vec3) -> Option<f64> {
    let (o, d) = (o.as_dvec3(), d.as_dvec3());
    let p = DVec3::new(o.x, o.y + r, o.z);
    let c = o.y * (o.y + 2.0 * r) + o.x * o.x + o.z * o.z;
    let (a, beta) = (d.dot(d), p.dot(d));
    let disc = beta * beta - a * c;
    // Grazing rays (closest approach beyond 0.995 r) are left out: there the f32 direction
    // itself decides hit or miss.
    if disc <= 0.01 * a * r * r || beta >= 0.0 {
        return None;
    }
    let q = -(beta + disc.sqrt().copysign(beta));
    Some((c / q).min(q / a))
}

#[test]
fn huge_spheres_seen_from_close_are_exact() {
    // A ground sphere of radius r with its top at the origin, rays from heights h above it:
    // straight down, and in a cone about it. (Before the f64
    // constant term, t was 7 % off at r = 1e6, h = 1.)
    let mut rng = Pcg::new(16);
    let mut report = Vec::new();
    for r in [1e2f32, 1e4, 1e6, 1e8] {
        let scene = bare(&format!("sphere 0 {:e} 0 {:e}\n", -r, r));
        let r64 = f64::from(r);
        for h in [1e-3f32, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3] {
            let mut rays = Vec::new();
            let mut exact = Vec::new();
            let o0 = Vec3::new(0.0, h, 0.0);
            rays.push(ray(o0, Vec3::new(0.0, -1.0, 0.0)));
            exact.push(f64::from(h));
            // Directions in a cone about straight down that stays inside the sphere's outline.
            let cone = (0.9 * (r / (r + h)).asin()).min(1.0);
            for _ in 0..200 {
                let w = 0.1 * h.min(r);
                let o = Vec3::new(rng.range(-w, w), h, rng.range(-w, w));
                let (alpha, phi) = (cone * rng.range(0.0, 1.0).sqrt(), rng.range(0.0, std::f32::consts::TAU));
                let d = Vec3::new(alpha.sin() * phi.cos(), -alpha.cos(), alpha.sin() * phi.sin());
                if let Some(t) = ground_sphere_t(r64, o, d) {
                    rays.push(ray(o, d));
                    exact.push(t);
                }
            }
            assert!(rays.len() > 100, "r {r:e} h {h:e}: {} rays", rays.len());
            let hits = all_paths(&scene, &rays);
            let mut worst: f64 = 0.0;
            for (i, (hit, &t)) in hits.iter().zip(&exact).enumerate() {
                assert!(hit.is_hit(), "r {r:e} h {h:e}: ray {i} {:?} missed, exact t {t}", rays[i]);
                worst = worst.max(((f64::from(hit.t) - t) / t).abs());
            }
            report.push(format!("r {r:e} h {h:e}: {worst:.1e}"));
            assert!(worst < 2e-6, "r {r:e} h {h:e}: relative t error {worst:e}");
        }
    }
    eprintln!("worst relative t error: {}", report.join(", "));
}

#[test]
fn facing_mirrors_terminate_at_maxdepth() {
    for depth in [5, 50] {
        let body = format!(
            "maxdepth {depth}\nambient 0.1 0.1 0.1\nspecular 0.9 0.9 0.9\npoint 0 0 0 1 1 1\n\
             maxverts 8\nvertex -1e4 -1e4 -1\nvertex 1e4 -1e4 -1\nvertex 1e4 1e4 -1\nvertex -1e4 1e4 -1\n\
             vertex -1e4 -1e4 1\nvertex 1e4 -1e4 1\nvertex 1e4 1e4 1\nvertex -1e4 1e4 1\n\
             tri 0 1 2\ntri 0 2 3\ntri 4 6 5\ntri 4 7 6\n"
        );
        let text = header(Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.1, 0.0, -1.0), 30.0, (16, 16)) + &body;
        let scene = compile_text(&text);
        let options = RenderOptions { threads: 2, ..RenderOptions::default() };
        let r = render(&scene, &options, None, None).expect("renders");
        assert_all_finite(&r.pixels, "facing mirrors");
        assert_eq!(r.counts.primary, 256);
        assert_eq!(
            r.counts.reflection,
            256 * (depth as u64 - 1),
            "every ray bounces to maxdepth, no further"
        );
    }
}

#[test]
fn camera_extremes() {
    let body = "ambient 0.2 0.2 0.2\nsphere 0 0 0 1\n";
    for fovy in ["1e-6", "179.9", "0.001", "90"] {
        let text = format!("size 32 24\ncamera 0 0 5 0 0 0 0 1 0 {fovy}\n{body}");
        let scene = compile_text(&text);
        render_rgb8(&scene, Engine::Packet, 1);
        render_rgb8(&scene, Engine::Scalar, 1);
    }
    let bad = [
        "camera 0 0 5 0 0 0 0 1 0 180",
        "camera 0 0 5 0 0 0 0 1 0 200",
        "camera 0 0 5 0 0 0 0 1 0 0",
        "camera 0 0 5 0 0 0 0 1 0 -10",
        "camera 0 0 5 0 0 0 0 1 0 nan",
        "camera 0 0 5 0 0 0 0 1 0 inf",
        "camera 0 0 5 0 0 5 0 1 0 45",
        "camera 0 0 5 0 0 0 0 0 1 45",
        "camera 0 0 5 0 0 0 0 0 0 45",
        "camera nan 0 5 0 0 0 0 1 0 45",
    ];
    for camera in bad {
        let text = format!("size 32 24\n{camera}\n{body}");
        let result =
            rt::scene::parse_str(&text, std::path::Path::new("cam.test"), &rt::scene::Limits::default());
        assert!(result.is_err(), "`{camera}` must be an error");
    }
}

#[test]
fn extreme_directions_and_bad_lanes_on_a_closed_mesh() {
    let c = Vec3::new(0.25, -0.5, 0.125);
    let (mesh, ..) = uv_sphere(c, 1.0, 12, 24);
    for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
        let scene = compile_with(&(header(Vec3::new(0.0, 0.0, 5.0), c, 45.0, (8, 8)) + &mesh), mode);
        let others = [0.0f32, -0.0, 1e-20, -1e-20, 1e-40, -1e-45, f32::MIN_POSITIVE];
        let mut rays = Vec::new();
        let mut rng = Pcg::new(12);
        for i in 0..1200 {
            let axis = i % 3;
            let mut dir = Vec3::ZERO;
            dir[axis] = if (i / 3) % 2 == 0 { 1.0 } else { -1e-30 };
            dir[(axis + 1) % 3] = others[(i / 6) % others.len()];
            dir[(axis + 2) % 3] = others[(i / 42) % others.len()];
            let o = c + rng.direction() * rng.range(0.0, 0.9);
            rays.push(ray(o, dir));
        }
        let hits = all_paths(&scene, &rays);
        if mode == Intersection::Watertight {
            let leaks = hits.iter().filter(|h| !h.is_hit()).count();
            assert_eq!(leaks, 0, "{leaks} axis-parallel rays from inside leak");
        }
        // Bad rays in every lane beside good ones.
        let bad = [
            Ray { origin: Vec3::new(f32::NAN, 0.0, 0.0), dir: Vec3::X, t_min: 0.0, t_max: f32::INFINITY },
            Ray {
                origin: Vec3::new(f32::INFINITY, 0.0, 0.0),
                dir: Vec3::X,
                t_min: 0.0,
                t_max: f32::INFINITY,
            },
            Ray { origin: c, dir: Vec3::new(f32::NEG_INFINITY, 0.0, 0.0), t_min: 0.0, t_max: 1.0 },
            Ray { origin: c, dir: Vec3::new(0.0, f32::NAN, 1.0), t_min: 0.0, t_max: 1.0 },
            Ray { origin: c, dir: Vec3::ZERO, t_min: 0.0, t_max: f32::INFINITY },
            Ray { origin: c, dir: Vec3::new(-0.0, 0.0, -0.0), t_min: 0.0, t_max: f32::INFINITY },
            Ray { origin: c, dir: Vec3::X, t_min: f32::NAN, t_max: 1.0 },
            Ray { origin: c, dir: Vec3::X, t_min: 1.0, t_max: 1.0 },
        ];
        for (k, b) in bad.iter().enumerate() {
            for lane in 0..8 {
                let mut chunk = rays[k * 8..k * 8 + 8].to_vec();
                chunk[lane] = *b;
                let hits = all_paths(&scene, &chunk);
                assert_eq!(hits[lane].prim, NO_HIT, "bad ray {k} hit");
            }
        }
    }
}

#[test]
fn both_kernels_agree_on_clear_hits_and_bound_their_t() {
    use rt::trace::triangle::{Tri, intersect1};
    let mut rng = Pcg::new(21);
    let mut worst: f32 = 0.0;
    let mut rel = [Vec::new(), Vec::new()];
    for _ in 0..10_000 {
        let v = [0; 3].map(|_| (rng.direction() * rng.range(0.5, 2.0)).to_array());
        let (b1, b2) = (rng.range(0.05, 0.45), rng.range(0.05, 0.45));
        let p: [f32; 3] =
            std::array::from_fn(|a| v[0][a] + b1 * (v[1][a] - v[0][a]) + b2 * (v[2][a] - v[0][a]));
        let o = (rng.direction() * 5.0).to_array();
        let d: [f32; 3] = std::array::from_fn(|a| p[a] - o[a]);
        let wt = Tri { mode: Intersection::Watertight, v0: v[0], v1: v[1], v2: v[2] };
        let mt = Tri { mode: Intersection::MollerTrumbore, ..wt };
        let (Some(a), Some(b)) =
            (intersect1(&wt, o, d, 0.0, f32::INFINITY), intersect1(&mt, o, d, 0.0, f32::INFINITY))
        else {
            panic!(
                "a clear hit missed: wt {:?} mt {:?} tri {v:?} o {o:?} d {d:?}",
                intersect1(&wt, o, d, 0.0, f32::INFINITY),
                intersect1(&mt, o, d, 0.0, f32::INFINITY)
            );
        };
        worst = worst.max((a.t - b.t).abs() / b.t).max((a.u - b.u).abs()).max((a.v - b.v).abs());
        assert!((a.u - b1).abs() < 1e-3 && (a.v - b2).abs() < 1e-3, "barycentrics {a:?} vs ({b1}, {b2})");
        // Each kernel's far end bounds the exact distance (the plane's, in f64) from above.
        for (k, h) in [a, b].into_iter().enumerate() {
            assert_far_end_holds_the_plane(&h, v, o, d);
            assert!(h.t_far >= h.t, "{h:?}");
            rel[k].push((h.t_far - h.t) / h.t);
        }
    }
    assert!(worst < 2e-3, "kernels differ by {worst}");
    // Half the bounds are within 2⁻¹⁵ of t (the boxes' own margin), so culling stays tight:
    // medians 1.1e-5 (watertight) and 2.3e-6 (Möller–Trumbore) when written.
    for (r, kernel) in rel.iter_mut().zip(["watertight", "Möller–Trumbore"]) {
        r.sort_by(f32::total_cmp);
        assert!(r[r.len() / 2] < 1.0 / 32768.0, "{kernel}: median bound {} of t", r[r.len() / 2]);
    }
}

/// `h.t_far` is at least the distance along `(o, d)` to the plane of triangle `v`, computed in
/// `f64` from the `f32` inputs.
fn assert_far_end_holds_the_plane(
    h: &rt::trace::triangle::TriHit,
    v: [[f32; 3]; 3],
    o: [f32; 3],
    d: [f32; 3],
) {
    let [v0, v1, v2] = v.map(|p| glam::Vec3::from(p).as_dvec3());
    let (o64, d64) = (glam::Vec3::from(o).as_dvec3(), glam::Vec3::from(d).as_dvec3());
    let n = (v1 - v0).cross(v2 - v0);
    let exact = n.dot(v0 - o64) / n.dot(d64);
    assert!(f64::from(h.t_far) >= exact, "{h:?}: exact t {exact}, tri {v:?} o {o:?} d {d:?}");
}

#[test]
fn shadow_rays_from_a_large_floor_seen_at_a_grazing_angle_do_not_find_it_again() {
    // The floor of scenes/spheres.test: 60 × 60, seen from 3.6 above.
    let body = "maxverts 4\nvertex -30 -30 0\nvertex 30 -30 0\nvertex 30 30 0\nvertex -30 30 0\ntri 0 1 2\ntri 0 2 3\n";
    for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
        let scene = compile_with(&(header(Vec3::new(0.0, -9.0, 3.6), Vec3::ZERO, 42.0, (8, 8)) + body), mode);
        let mut rng = Pcg::new(31);
        let mut rays = Vec::new();
        for _ in 0..20_000 {
            let target = Vec3::new(rng.range(-29.0, 29.0), rng.range(-29.0, 29.0), 0.0);
            let o = Vec3::new(0.0, -9.0, 3.6);
            let light = Vec3::new(-6.0, -8.0, 12.0) + rng.direction() * 1.6;
            rays.push(shadow_ray(&scene, &ray(o, target - o), light));
        }
        let again = all_paths(&scene, &rays).iter().filter(|h| h.is_hit()).count();
        assert_eq!(again, 0, "{mode:?}: {again} of {} shadow rays hit the floor they leave", rays.len());
    }
}

#[test]
fn rt_diff_reports_every_measure_and_writes_a_heatmap() {
    let dir = TempDir::new("diff");
    let (w, h) = (64u32, 48u32);
    let a: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
    let mut b = a.clone();
    for px in b.iter_mut().step_by(7) {
        *px = px.wrapping_add(40);
    }
    let (pa, pb, heat) = (dir.join("a.png"), dir.join("b.png"), dir.join("heat.png"));
    image::RgbImage::from_raw(w, h, a.clone()).unwrap().save(&pa).unwrap();
    image::RgbImage::from_raw(w, h, b.clone()).unwrap().save(&pb).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rt"))
        .args(["diff", pa.to_str().unwrap(), pb.to_str().unwrap(), "--heatmap", heat.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text} {}", String::from_utf8_lossy(&out.stderr));
    for key in ["rmse", "psnr", "rel_mse", "flip", "over"] {
        assert!(text.contains(key), "no {key} in {text}");
    }
    let c = rt::compare::compare(&a, &b, w, h, 8, false);
    assert!(text.contains(&format!("{:.4}", c.rmse)), "{text}");
    assert!(rt::compare::flip_mean(&a, &a, w, h) == 0.0 && rt::compare::flip_mean(&a, &b, w, h) > 0.0);
    let map = image::open(&heat).unwrap().to_rgb8();
    assert_eq!(map.dimensions(), (w, h));
    // Identical images: zero error; different sizes: an error.
    let same = std::process::Command::new(env!("CARGO_BIN_EXE_rt"))
        .args(["diff", pa.to_str().unwrap(), pa.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&same.stdout).contains("rmse        0.0000"));
    image::RgbImage::new(8, 8).save(dir.join("small.png")).unwrap();
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_rt"))
        .args(["diff", pa.to_str().unwrap(), dir.join("small.png").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}

/// [`bare`], also compiled with the `f64` geometry of the reference engine.
fn bare_with_reference(body: &str) -> CompiledScene {
    let text = header(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, 45.0, (16, 16)) + body;
    compile(
        &parse(&text, "reference.test"),
        &rt::compile::CompileOptions {
            settings: rt::compile::Settings { reference: true, ..Default::default() },
            ..Default::default()
        },
    )
}

/// The `f32` oracle's and the `f64` reference's `t` for `ray` (`None`: a miss).
fn both_t(scene: &CompiledScene, ray: &Ray) -> (Option<f64>, Option<f64>) {
    use rt::trace::reference::{DRay, intersect_f64};
    let f32_hit = scalar::intersect(scene, ray);
    let f64_hit = intersect_f64(scene, &DRay::from(ray));
    (f32_hit.is_hit().then_some(f64::from(f32_hit.t)), f64_hit.is_hit().then_some(f64_hit.t))
}

#[test]
fn the_f64_reference_is_closer_to_the_exact_answer_where_f32_loses() {
    // Far from the origin, without render space (the camera at 0 keeps the origin at 0): a unit
    // triangle in the plane x = 0.03 moved by 10⁶, where f32 keeps steps of 1/16. The exact
    // plane is at 10⁶ + 0.03 (0.03 as f32, the translation exact), and its lower edge at
    // y = 10⁶ + 0.03: a ray along y = 10⁶ passes 0.03 below it.
    let plane = bare_with_reference(
        "maxverts 3\nvertex 0.03 -1 -1\nvertex 0.03 1 -1\nvertex 0.03 0 1\ntranslate 1e6 0 0\ntri 0 1 2\n",
    );
    assert_eq!(plane.origin, DVec3::ZERO, "render space kept the world origin");
    let exact = 1e6 + f64::from(0.03f32);
    let (t32, t64) = both_t(&plane, &ray(Vec3::ZERO, Vec3::X));
    let (e32, e64) = ((t32.expect("f32 hits") - exact).abs(), (t64.expect("f64 hits") - exact).abs());
    eprintln!("plane at 1e6 + 0.03: t error f32 {e32:.1e}, f64 {e64:.1e}");
    assert!(e32 > 1e-2 && e64 < 1e-9, "t error f32 {e32:e}, f64 {e64:e}");
    let edge = bare_with_reference(
        "maxverts 3\nvertex 5 0.03 -1\nvertex 5 0.03 1\nvertex 5 1 0\ntranslate 0 1e6 0\ntri 0 1 2\n",
    );
    let (t32, t64) = both_t(&edge, &ray(Vec3::new(0.0, 1e6, 0.0), Vec3::X));
    assert!(t32.is_some(), "f32 rounds the edge onto the ray and hits it");
    assert!(t64.is_none(), "f64 sees the ray 0.03 below the edge and misses: {t64:?}");

    // Grazing rays: a tilted plane (normal ≈ (0, −1, 2000)/|·|) seen at angles down to 10⁻⁵ rad;
    // the exact t from the plane equation, whose products of f32 values are exact in f64.
    let (a, b, c) = (Vec3::new(-1e3, -1e3, -0.5), Vec3::new(1e3, -1e3, -0.5), Vec3::new(0.0, 1e3, 0.5));
    let tilted = bare_with_reference(&format!(
        "maxverts 3\nvertex {:e} {:e} {:e}\nvertex {:e} {:e} {:e}\nvertex {:e} {:e} {:e}\ntri 0 1 2\n",
        a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z
    ));
    let n = (b - a).as_dvec3().cross((c - a).as_dvec3());
    let mut rng = Pcg::new(61);
    let (mut worst32, mut worst64) = (0f64, 0f64);
    for k in 0..400 {
        // A point of the triangle, and a ray that reaches it 400 units on, at `angle` to the
        // plane (whose slope along y is 1/2000), from above or below.
        let angle = 10f32.powf(rng.range(-5.0, -2.0));
        let (x, y) = (rng.range(-200.0, 200.0), rng.range(-500.0, 0.0));
        let p = Vec3::new(x, y, y / 2000.0);
        let d = Vec3::new(rng.range(-0.1, 0.1), 1.0, 5e-4 + if k % 2 == 0 { angle } else { -angle });
        let r = ray(p - 400.0 * d, d);
        let o = r.origin;
        let exact = n.dot(a.as_dvec3() - o.as_dvec3()) / n.dot(d.as_dvec3());
        assert!((exact - 400.0).abs() < 1.0, "ray {k}: exact t {exact}");
        let (t32, t64) = both_t(&tilted, &r);
        let (Some(t32), Some(t64)) = (t32, t64) else {
            panic!("grazing ray {k} {r:?} missed: {t32:?} {t64:?}")
        };
        worst32 = worst32.max(((t32 - exact) / exact).abs());
        worst64 = worst64.max(((t64 - exact) / exact).abs());
    }
    eprintln!("grazing rays: worst relative t error f32 {worst32:.1e}, f64 {worst64:.1e}");
    assert!(worst64 < 1e-9 && worst64 * 1e4 < worst32, "f32 {worst32:e}, f64 {worst64:e}");

    // Huge spheres seen from close: the cases of `huge_spheres_seen_from_close_are_exact`.
    for r in [1e6f32, 1e8] {
        let scene = bare_with_reference(&format!("sphere 0 {:e} 0 {:e}\n", -r, r));
        let (mut worst32, mut worst64) = (0f64, 0f64);
        for h in [1e-3f32, 1.0, 1e3] {
            for _ in 0..100 {
                let w = 0.1 * h;
                let o = Vec3::new(rng.range(-w, w), h, rng.range(-w, w));
                let (alpha, phi) = (0.5 * rng.range(0.0, 1.0).sqrt(), rng.range(0.0, std::f32::consts::TAU));
                let d = Vec3::new(alpha.sin() * phi.cos(), -alpha.cos(), alpha.sin() * phi.sin());
                let Some(exact) = ground_sphere_t(f64::from(r), o, d) else { continue };
                let (Some(t32), Some(t64)) = both_t(&scene, &ray(o, d)) else {
                    panic!("r {r:e} h {h:e}: missed")
                };
                worst32 = worst32.max(((t32 - exact) / exact).abs());
                worst64 = worst64.max(((t64 - exact) / exact).abs());
            }
        }
        eprintln!("sphere r {r:e}: worst relative t error f32 {worst32:.1e}, f64 {worst64:.1e}");
        assert!(worst64 < 1e-12 && worst64 * 1e4 < worst32, "r {r:e}: f32 {worst32:e}, f64 {worst64:e}");
    }
}

/// The far end of every hit ([`rt::trace::triangle::TriHit::t_far`]) holds the exact distance to
/// the triangle's plane (in `f64` from the `f32` inputs), for triangles from 10⁻³ to 10³ across,
/// seen from 10⁻² to 10⁴ away, head-on and at grazing angles, off the origin and 10³ from it: the
/// cases where the weights' error dominates the bound (small triangles far away, near the
/// horizon) and where the vertices' `z` does (large triangles close by).
#[test]
fn far_ends_hold_the_exact_distance() {
    use rt::trace::triangle::{Tri, intersect1};
    let mut rng = Pcg::new(43);
    let mut hits = 0;
    for _ in 0..40_000 {
        let size = 10f32.powf(rng.range(-3.0, 3.0));
        let dist = 10f32.powf(rng.range(-2.0, 4.0));
        let centre = if rng.f32() < 0.5 { Vec3::ZERO } else { rng.direction() * 1e3 };
        let v = [0; 3].map(|_| (centre + rng.direction() * size).to_array());
        let (b1, b2) = (rng.range(0.0, 0.5), rng.range(0.0, 0.5));
        let p: [f32; 3] =
            std::array::from_fn(|a| v[0][a] + b1 * (v[1][a] - v[0][a]) + b2 * (v[2][a] - v[0][a]));
        // Towards the plane, from a random side, or almost along it.
        let n = (Vec3::from(v[1]) - Vec3::from(v[0])).cross(Vec3::from(v[2]) - Vec3::from(v[0])).normalize();
        let mut dir = rng.direction();
        if rng.f32() < 0.3 {
            dir = (dir - n * dir.dot(n)).normalize() + n * rng.range(-1e-3, 1e-3);
        }
        let o = (Vec3::from(p) - dir * dist).to_array();
        let d = dir.to_array();
        for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
            let tri = Tri { mode, v0: v[0], v1: v[1], v2: v[2] };
            if let Some(h) = intersect1(&tri, o, d, 0.0, f32::INFINITY) {
                assert_far_end_holds_the_plane(&h, v, o, d);
                hits += 1;
            }
        }
    }
    assert!(hits > 40_000, "only {hits} hits");
}

/// Rays with a zero direction component, of either sign, from an origin exactly on a plane where
/// boxes have a face: the ray runs along that plane, and triangles with an edge in it are hit on
/// the edge. A triangle below the plane (its box's top face in it) and one above (bottom face),
/// each among eight fillers on its own side, far apart so that they get boxes of their own. Under
/// every preset, every path must find what brute force finds. With a finite stand-in for `1/0`,
/// such a face's distance came out `0` and the box was culled for every `t > 0`: the scalar
/// oracle itself missed the edge, in some trees and not others (found by an engine fuzzer on a
/// mutated scene6, whose camera row at `y = 0` ran along its boxes' faces).
#[test]
fn axis_parallel_rays_along_a_box_face_find_what_brute_force_finds() {
    let mut body = String::from("maxverts 54\n");
    let mut tris = 0;
    let mut tri = |body: &mut String, v: [[f32; 3]; 3]| {
        for p in v {
            body.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        body.push_str(&format!("tri {} {} {}\n", 3 * tris, 3 * tris + 1, 3 * tris + 2));
        tris += 1;
    };
    for side in [-1.0f32, 1.0] {
        // The edge on y = 0, from x = 12 to 20 on its side, the apex 4 away from the plane.
        tri(
            &mut body,
            [[side * 12.0, 0.0, -10.0], [side * 20.0, 0.0, -10.0], [side * 16.0, side * 4.0, -10.0]],
        );
        for k in 0..8 {
            let (x, y) = (side * (12.0 + k as f32), side * (5.0 + k as f32 * 0.5));
            tri(&mut body, [[x, y, -11.0], [x + side, y, -11.0], [x, y + side, -11.0]]);
        }
    }
    let text = header(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, 45.0, (16, 16)) + &body;
    let desc = parse(&text, "along-a-face.test");
    use rt::compile::BvhQuality::*;
    for preset in [Fastest, VeryFast, Fast, Medium, Slow] {
        let scene = compile(&desc, &CompileOptions { bvh_quality: preset, ..CompileOptions::default() });
        let mut rays = Vec::new();
        for x0 in [-3.0f32, 0.0, 2.5] {
            for xe in [-18.0f32, -16.0, -13.0, 13.0, 16.0, 18.0] {
                for dy in [0.0f32, -0.0] {
                    let o = in_render(&scene, Vec3::new(x0, 0.0, 0.0));
                    let target = in_render(&scene, Vec3::new(xe, 0.0, -10.0));
                    let d = Vec3::new(target.x - o.x, dy, target.z - o.z);
                    assert_eq!((o.y, target.y), (0.0, 0.0), "the plane y = 0 is exact in render space");
                    rays.push(ray(o, d));
                }
            }
        }
        let hits = all_paths(&scene, &rays);
        for (i, (r, h)) in rays.iter().zip(&hits).enumerate() {
            let brute = scalar::intersect_brute(&scene, r);
            assert!(brute.is_hit(), "{preset:?}: ray {i} along y = 0 hits the edge: {r:?}");
            assert_eq!(*h, brute, "{preset:?}: ray {i} {r:?}");
            assert!(scalar::occluded(&scene, r) && scalar::occluded_brute(&scene, r), "{preset:?}: ray {i}");
        }
    }
}

#[test]
fn moller_trumbore_on_slivers_gives_every_tree_the_brute_force_answer() {
    // The course's scene2 cube with one corner moved to z = 2³¹ (and to 2³¹ in x, in a second
    // scene), the pips as spheres, a floor: triangles 2·10⁹ long, whose Möller–Trumbore
    // barycentrics carry errors far larger than the distance of the rays that cross their planes
    // beside them. Found by the engine fuzzer (docs/accuracy.md, "Limits that remain"): a tree whose
    // leaf box around a sliver was tight culled those rays and a looser one reported a hit.
    let cube = "maxverts 12\nvertex -1 -1 -1\nvertex +1 -1 -1\nvertex +1 +1 -1\nvertex -1 +1 -1\n\
                vertex -1 -1 +1\nvertex +1 -1 +1\nvertex +1 +1 +1\nvertex -1 +1 +1\n\
                vertex -20 -20 -1.001\nvertex 20 -20 -1.001\nvertex 20 20 -1.001\nvertex -20 20 -1.001\n\
                ambient .2 .2 .2\ndiffuse .6 .1 .1\n\
                tri 0 1 5\ntri 0 5 4\ntri 3 7 6\ntri 3 6 2\ntri 1 2 6\ntri 1 6 5\n\
                tri 0 7 3\ntri 0 4 7\ntri 0 3 2\ntri 0 2 1\ntri 4 5 6\ntri 4 6 7\n\
                tri 8 9 10\ntri 8 10 11\n\
                sphere 1 0 0 0.15\nsphere -1 -.5 +.5 0.15\nsphere 0 0 1 0.15\nsphere -.5 -1 -.5 0.15\n\
                point 4 -3 6 1 1 1\n";
    let camera = "size 48 36\ncamera -2 -2 2 0 0 0 1 1 2 60\noutput slivers.png\n";
    for (corner, moved) in [
        ("vertex -1 -1 -1\n", "vertex -1 -1 2147483648\n"),
        ("vertex +1 +1 +1\n", "vertex 2147483648 +1 +1\n"),
    ] {
        let text = format!("{camera}{}", cube.replacen(corner, moved, 1));
        let desc = parse(&text, "slivers.test");
        let mut images = Vec::new();
        use rt::compile::BvhQuality::*;
        for preset in [Fastest, VeryFast, Fast, Medium, Slow] {
            let settings =
                rt::compile::Settings { intersection: Intersection::MollerTrumbore, ..Default::default() };
            let scene = compile(
                &desc,
                &CompileOptions { settings, bvh_quality: preset, ..CompileOptions::default() },
            );
            let tile = rt::util::rect::PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height };
            let (mut rays, mut pixels) = (Vec::new(), Vec::new());
            rt::compile::camera::primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
            let hits = all_paths(&scene, &rays);
            for (i, (r, h)) in rays.iter().zip(&hits).enumerate() {
                assert_eq!(*h, scalar::intersect_brute(&scene, r), "{moved:?} {preset:?}: ray {i} {r:?}");
                assert_eq!(
                    scalar::occluded(&scene, r),
                    scalar::occluded_brute(&scene, r),
                    "{preset:?}: ray {i}"
                );
            }
            images.push((preset, render_rgb8(&scene, Engine::Packet, 2)));
        }
        for (preset, image) in &images[1..] {
            let differ = image.iter().zip(&images[0].1).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{moved:?}: {preset:?} against {:?}: {differ} bytes differ", images[0].0);
        }
    }
}

#[test]
fn a_point_light_beyond_the_range_of_its_squared_distance_lights_without_nan() {
    // Found by fuzzing: the course's scene4-specular with its point light moved to z = −10³⁸ and a
    // triangle repeated. The distance's square overflowed, `r` was ∞, and the attenuation
    // `1 + 0·r + 0·r²` was NaN: 42 of the 108 pixels. Under Möller–Trumbore with object culling
    // on the packet engine (as the fuzzer drew it), against the unculled scalar engine.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/conformance/scenes/scene4-specular.test");
    let original = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<&str> = original.lines().collect();
    assert_eq!((lines[9], lines[132]), ("point 1 1 3 1 1 1", "tri 0 2 1"), "the course file as copied");
    lines[9] = "point 1 1 -1e38 1 1 1";
    lines.insert(133, "tri 0 2 1");
    let mut desc = parse(&lines.join("\n"), "culling.test");
    (desc.width, desc.height) = (12, 9);
    let settings = rt::compile::Settings { intersection: Intersection::MollerTrumbore, ..Default::default() };
    let plain = compile(&desc, &CompileOptions { settings, ..CompileOptions::default() });
    let culled =
        compile(&desc, &CompileOptions { settings, object_culling: true, ..CompileOptions::default() });
    assert!(culled.object_culling, "{} objects", culled.objects.len());
    let expected = render_rgb8(&plain, Engine::Scalar, 1);
    let got = render_rgb8(&culled, Engine::Packet, 2);
    let differ = got.iter().zip(&expected).filter(|(a, b)| a != b).count();
    assert_eq!(differ, 0, "{differ} bytes differ from the unculled scene's");
}

#[test]
fn light_and_paths_beyond_the_range_of_f32_give_no_nan() {
    // Found by a hostile-input probe: a light's colour over its attenuation overflowed to ∞
    // (3e38 / 0.5, and 1 / 1e-45), and ∞ times the zero green and blue of a red diffuse colour
    // was NaN, which the 8-bit image showed as 0 instead of the ambient 0.2 (51). Mirrors of
    // specular 1e30 overflowed the path's throughput the same way.
    let sphere = "size 4 4\ncamera 0 0 4 0 0 0 0 1 0 30\ndiffuse 1 0 0\n";
    for light in
        ["attenuation 0.5 0 0\npoint 0 0 4 3e38 3e38 3e38", "attenuation 1e-45 0 0\npoint 0 0 4 1 1 1"]
    {
        let scene = compile_text(&format!("{sphere}{light}\nsphere 0 0 0 1\n"));
        for engine in [Engine::Packet, Engine::Scalar] {
            let image = render_rgb8(&scene, engine, 1);
            // Pixel (1, 1) is on the sphere, facing the light.
            assert_eq!(image[3 * (4 + 1)..][..3], [255, 51, 51], "{light:?}, {engine:?}");
        }
    }
    let mirrors = "size 8 8\nmaxdepth 5\ncamera 0 0 4 0 0 0 0 1 0 30\nambient 0.1 0 0\npoint 0 0 4 1 1 1\n\
                   diffuse 1 0 0\nspecular 1e30 1e30 1e30\nsphere 0 0 -3 2.5\nsphere 0 0 3 2.5\nsphere 0 0 0 0.5\n";
    let scene = compile_text(mirrors);
    let packet = render_rgb8(&scene, Engine::Packet, 2);
    assert_eq!(packet, render_rgb8(&scene, Engine::Scalar, 1), "engines agree");
    let options = RenderOptions { threads: 1, ..RenderOptions::default() };
    let mut scene = scene;
    scene.settings.spp = 4;
    let rendered = render(&scene, &options, None, None).expect("not cancelled");
    common::assert_all_finite(&rendered.pixels, "four samples of f32::MAX");
}

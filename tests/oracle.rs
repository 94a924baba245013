//! The oracles: BVH traversal against brute force over every primitive, and the packet engine
//! against the scalar path, on random rays through every conformance scene.

mod common;

use common::*;
use glam::Vec3;
use rt::simd::Isa;
use rt::trace::packet::Ray8;
use rt::trace::{Ray, scalar, traverse};

#[test]
fn bvh_closest_and_any_hit_equal_brute_force() {
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let n = if scene.primitive_count() > 10_000 { 600 } else { 4000 };
        let rays = random_rays(&scene, n, 7);
        let mut hits = 0;
        for (i, ray) in rays.iter().enumerate() {
            let bvh = scalar::intersect(&scene, ray);
            let brute = scalar::intersect_brute(&scene, ray);
            assert_eq!(bvh, brute, "{name}: ray {i} {ray:?}");
            hits += bvh.is_hit() as usize;
            assert_eq!(
                scalar::occluded(&scene, ray),
                scalar::occluded_brute(&scene, ray),
                "{name}: occluded, ray {i} {ray:?}"
            );
        }
        // The rays must exercise both outcomes, or the comparison says little.
        assert!(hits > n / 20 && hits < n, "{name}: {hits} of {n} rays hit");
    }
}

/// Packs `rays` eight at a time, with lane `skip` of every packet left inactive when given.
fn check_packets(scene: &rt::compile::CompiledScene, rays: &[Ray], name: &str) {
    for (p, chunk) in rays.chunks(8).enumerate() {
        let packet = Ray8::from_rays(chunk);
        let hits = traverse::intersect8(scene, &packet);
        let blocked = traverse::occluded8(scene, &packet);
        for (lane, ray) in chunk.iter().enumerate() {
            let expect = scalar::intersect(scene, ray);
            let got = hits.lane(lane);
            assert_eq!(got.prim, expect.prim, "{name}: packet {p} lane {lane} {ray:?}");
            if expect.is_hit() {
                // The same hit to the bit: t, u and v.
                assert_eq!(got, expect, "{name}: packet {p} lane {lane} {ray:?}");
            }
            assert_eq!(
                blocked & (1 << lane) != 0,
                scalar::occluded(scene, ray),
                "{name}: occluded, packet {p} lane {lane} {ray:?}"
            );
        }
        for lane in chunk.len()..8 {
            assert_eq!(hits.lane(lane).prim, rt::compile::NO_HIT, "{name}: empty lane {lane}");
            assert_eq!(blocked & (1 << lane), 0, "{name}: empty lane {lane} blocked");
        }
    }
}

#[test]
fn packets_equal_scalar_on_random_rays() {
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let rays = random_rays(&scene, 4000, 11);
        check_packets(&scene, &rays, name);
        // Partial packets: every length from 1 to 7.
        for len in 1..8 {
            check_packets(&scene, &rays[..len], name);
        }
    }
}

#[test]
fn packets_equal_scalar_on_every_primary_ray() {
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let (mut rays, mut pixels) = (Vec::new(), Vec::new());
        let tile = rt::util::rect::PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height };
        rt::compile::camera::primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
        check_packets(&scene, &rays, name);
    }
}

#[test]
fn bad_lanes_do_not_poison_good_ones() {
    let scene = compile_text(&scene_text("scene5"));
    let good = random_rays(&scene, 64, 3);
    let bad = [
        Ray { origin: Vec3::new(f32::NAN, 0.0, 0.0), dir: Vec3::X, t_min: 0.0, t_max: f32::INFINITY },
        Ray { origin: Vec3::ZERO, dir: Vec3::new(f32::INFINITY, 0.0, 0.0), t_min: 0.0, t_max: 1.0 },
        Ray { origin: Vec3::ZERO, dir: Vec3::new(0.0, f32::NAN, 1.0), t_min: 0.0, t_max: 1.0 },
        Ray { origin: Vec3::ZERO, dir: Vec3::ZERO, t_min: 0.0, t_max: f32::INFINITY },
        Ray { origin: Vec3::ZERO, dir: Vec3::X, t_min: 0.0, t_max: f32::NAN },
        Ray { origin: Vec3::ZERO, dir: Vec3::X, t_min: 2.0, t_max: 1.0 },
    ];
    for (k, b) in bad.iter().enumerate() {
        for lane in 0..8 {
            let mut chunk: Vec<Ray> = good[k * 8..k * 8 + 8].to_vec();
            chunk[lane] = *b;
            let packet = Ray8::from_rays(&chunk);
            assert_eq!(packet.active & (1 << lane), 0, "bad ray {k} must be inactive");
            let hits = traverse::intersect8(&scene, &packet);
            let blocked = traverse::occluded8(&scene, &packet);
            assert_eq!(hits.lane(lane).prim, rt::compile::NO_HIT);
            for (l, ray) in chunk.iter().enumerate().filter(|(l, _)| *l != lane) {
                assert_eq!(hits.lane(l), scalar::intersect(&scene, ray), "bad {k} in lane {lane}, lane {l}");
                assert_eq!(blocked & (1 << l) != 0, scalar::occluded(&scene, ray));
            }
        }
    }
}

#[test]
fn axis_parallel_and_signed_zero_directions() {
    for name in ["scene3", "scene6", "scene7"] {
        let scene = compile_text(&scene_text(name));
        let mut rng = Pcg::new(5);
        let root = &scene.nodes[0];
        let (lo, hi) = (Vec3::from(root.min), Vec3::from(root.max));
        let mut rays = Vec::new();
        for i in 0..2000 {
            let axis = i % 3;
            let sign = if (i / 3) % 2 == 0 { 1.0 } else { -1.0 };
            let mut dir = Vec3::ZERO;
            dir[axis] = sign;
            // The other components: +0, −0, tiny and subnormal.
            let others = [0.0f32, -0.0, 1e-20, -1e-40];
            dir[(axis + 1) % 3] = others[(i / 6) % 4];
            dir[(axis + 2) % 3] = others[(i / 24) % 4];
            let p = Vec3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z));
            // Start outside the bounds along the axis so the ray crosses the whole scene.
            let mut origin = p;
            origin[axis] = if sign > 0.0 { lo[axis] - 1.0 } else { hi[axis] + 1.0 };
            rays.push(Ray { origin, dir, t_min: 0.0, t_max: f32::INFINITY });
        }
        let hits = rays.iter().filter(|r| scalar::intersect(&scene, r).is_hit()).count();
        assert!(hits > 100, "{name}: only {hits} axis-parallel rays hit");
        for ray in &rays {
            assert_eq!(
                scalar::intersect(&scene, ray),
                scalar::intersect_brute(&scene, ray),
                "{name} {ray:?}"
            );
        }
        check_packets(&scene, &rays, name);
    }
}

#[test]
fn single_ray_wide_bvh_equals_scalar() {
    use rt::trace::wide;
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let mut rays = random_rays(&scene, 4000, 13);
        rays.push(Ray { origin: Vec3::new(f32::NAN, 0.0, 0.0), dir: Vec3::X, t_min: 0.0, t_max: 1.0 });
        rays.push(Ray {
            origin: Vec3::ZERO,
            dir: Vec3::new(0.0, -0.0, 1e-40),
            t_min: 0.0,
            t_max: f32::INFINITY,
        });
        for (i, ray) in rays.iter().enumerate() {
            assert_eq!(
                wide::intersect1(&scene, ray),
                scalar::intersect(&scene, ray),
                "{name}: ray {i} {ray:?}"
            );
            assert_eq!(
                wide::occluded1(&scene, ray),
                scalar::occluded(&scene, ray),
                "{name}: occluded ray {i}"
            );
        }
    }
}

/// Rays walked in turn (`wide::intersect_interleaved`, every count up to `INTERLEAVE`), and the
/// unpacked stream that uses it on a scene big enough to prefetch, against the scalar path.
#[test]
fn interleaved_single_rays_equal_scalar() {
    use rt::trace::stream::{Engine, Packing, Tracer};
    use rt::trace::wide::{self, INTERLEAVE};
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let rays: Vec<Ray> = random_rays(&scene, 1500, 41).into_iter().filter(Ray::is_valid).collect();
        let mut stack = vec![(0, 0, 0.0); wide::interleaved_stack(&scene)];
        let (mut hits, mut blocked) = ([rt::trace::Hit::miss(0.0); INTERLEAVE], [false; INTERLEAVE]);
        let mut at = 0;
        for n in (0..=INTERLEAVE).cycle().take(rays.len() / 4) {
            let chunk = &rays[at..(at + n).min(rays.len())];
            at += chunk.len();
            wide::intersect_interleaved(&scene, chunk, &mut hits[..chunk.len()], &mut stack);
            wide::occluded_interleaved(&scene, chunk, &mut blocked[..chunk.len()], &mut stack);
            for ((ray, hit), b) in chunk.iter().zip(&hits).zip(blocked) {
                assert_eq!(*hit, scalar::intersect(&scene, ray), "{name}: {n} walks, {ray:?}");
                assert_eq!(b, scalar::occluded(&scene, ray), "{name}: {n} walks, occluded {ray:?}");
            }
        }
    }
    let scene = compile_text(&rt::bench::rays::generated_mesh(300_000));
    assert!(traverse::prefetches(&scene));
    let mut rays = random_rays(&scene, 2000, 43);
    rays[5].dir = Vec3::NAN;
    rays[6].t_max = -1.0;
    let (mut hits, mut blocked) = (Vec::new(), Vec::new());
    let mut tracer = Tracer::new(&scene, Engine::Packet);
    tracer.intersect(&rays, Packing::Unpacked, &mut hits);
    tracer.occluded(&rays, Packing::Unpacked, &mut blocked);
    for (i, ray) in rays.iter().enumerate() {
        if ray.is_valid() {
            assert_eq!(hits[i], scalar::intersect(&scene, ray), "generated mesh: ray {i}");
        } else {
            assert!(!hits[i].is_hit(), "generated mesh: invalid ray {i} hit");
        }
        assert_eq!(blocked[i], scalar::occluded(&scene, ray), "generated mesh: occluded ray {i}");
    }
}

/// Groups of packets (as coherent streams are traced) against the scalar path, lane by lane, with
/// the kernels of every instruction set the CPU runs.
fn check_groups(scene: &rt::compile::CompiledScene, rays: &[Ray], name: &str) {
    for isa in isas() {
        check_groups_on(isa, scene, rays, &format!("{name} ({})", isa.name()));
    }
}

fn check_groups_on(isa: Isa, scene: &rt::compile::CompiledScene, rays: &[Ray], name: &str) {
    for (g, chunk) in rays.chunks(8 * 32).enumerate() {
        let packets: Vec<Ray8> = chunk.chunks(8).map(Ray8::from_rays).collect();
        let mut hits = vec![rt::trace::packet::Hit8::miss(rt::simd::F8::ZERO); packets.len()];
        let mut blocked = vec![0u32; packets.len()];
        traverse::intersect_group_on(isa, scene, &packets, &mut hits);
        traverse::occluded_group_on(isa, scene, &packets, &mut blocked);
        for (p, rays8) in chunk.chunks(8).enumerate() {
            for (lane, ray) in rays8.iter().enumerate() {
                let expect = scalar::intersect(scene, ray);
                if ray.is_valid() {
                    assert_eq!(
                        hits[p].lane(lane),
                        expect,
                        "{name}: group {g} packet {p} lane {lane} {ray:?}"
                    );
                } else {
                    // An invalid ray hits nothing; the t of a miss is not specified.
                    assert!(!hits[p].lane(lane).is_hit() && !expect.is_hit(), "{name}: {g}/{p}/{lane}");
                }
                assert_eq!(
                    blocked[p] & (1 << lane) != 0,
                    scalar::occluded(scene, ray),
                    "{name}: occluded {g}/{p}/{lane}"
                );
            }
        }
    }
}

#[test]
fn packet_groups_equal_scalar() {
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let (mut rays, mut pixels) = (Vec::new(), Vec::new());
        let tile = rt::util::rect::PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height };
        rt::compile::camera::primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
        check_groups(&scene, &rays, name);
        // Incoherent groups, and groups of every size up to 33 packets with a partial last packet.
        let random = random_rays(&scene, 3000, 17);
        check_groups(&scene, &random, name);
        for len in [1, 7, 9, 63, 65, 255, 257] {
            check_groups(&scene, &random[..len], name);
        }
        // One good lane per packet, in turn at each position (the others NaN): every leaf is
        // then tested one ray at a time (`traverse::LEAF_LANES_ALONE`).
        let lone: Vec<Ray> = random[..600]
            .iter()
            .enumerate()
            .flat_map(|(i, r)| {
                (0..8).map(move |l| if l == i % 8 { *r } else { Ray { dir: glam::Vec3::NAN, ..*r } })
            })
            .collect();
        check_groups(&scene, &lone, name);
        // Groups whose rays share one origin (the traversal subtracts it once per node), with
        // incoherent and axis-parallel directions and NaN lanes that must not break the sharing.
        let origin = random[1].origin;
        let shared: Vec<Ray> = random
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut dir = r.dir;
                if i % 11 == 0 {
                    dir.x = 0.0;
                }
                if i % 97 == 5 {
                    dir = glam::Vec3::NAN;
                }
                Ray { origin, dir, ..*r }
            })
            .collect();
        check_groups(&scene, &shared, name);
        // Groups whose rays share every direction sign (each axis's entry plane is then chosen
        // once per node), with and without a shared origin, with +0 components among them.
        for octant in [[1.0, 1.0, 1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, -1.0]] {
            let signed = |(i, r): (usize, &Ray)| {
                let mut dir = glam::Vec3::from(octant) * r.dir.abs();
                if i % 13 == 0 && octant[1] > 0.0 {
                    dir.y = 0.0;
                }
                Ray { dir, ..*r }
            };
            let one_octant: Vec<Ray> = random.iter().enumerate().map(signed).collect();
            check_groups(&scene, &one_octant, name);
            let from_one_point: Vec<Ray> = shared.iter().enumerate().map(signed).collect();
            check_groups(&scene, &from_one_point, name);
        }
    }
}

/// A scene big enough that the group traversals prefetch the children they push
/// (`traverse::PREFETCH_FROM_BYTES`) and that its build collapses leaves at the large trees'
/// cost (`bvh::LARGE_COLLAPSE_FROM`): a valid tree, and the same answers as the scalar path, on
/// every ISA.
#[test]
fn packet_groups_that_prefetch_equal_scalar() {
    let scene = compile_text(&rt::bench::rays::generated_mesh(300_000));
    assert!(scene.trace_bytes() >= traverse::PREFETCH_FROM_BYTES, "{} bytes", scene.trace_bytes());
    assert!(scene.triangle_count() >= rt::compile::bvh::LARGE_COLLAPSE_FROM);
    assert_eq!(scene.validate(), Ok(()));
    let (mut rays, mut pixels) = (Vec::new(), Vec::new());
    let (cx, cy) = (scene.width / 2, scene.height / 2);
    let tile = rt::util::rect::PixelRect { x0: cx - 32, y0: cy - 24, x1: cx + 32, y1: cy + 24 };
    rt::compile::camera::primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
    check_groups(&scene, &rays, "generated mesh, primary");
    check_groups(&scene, &random_rays(&scene, 3000, 29), "generated mesh, random");
}

/// `text` compiled with `--object-culling`: every primary ray and 3000 random rays (from `seed`),
/// through every group case, equal the scalar oracle. Returns whether culling was on.
fn culled_groups_equal_scalar(text: &str, name: &str, seed: u64) -> bool {
    use rt::compile::{CompileOptions, compile};
    let scene = compile(&parse(text, name), &CompileOptions { object_culling: true, ..Default::default() });
    let (mut rays, mut pixels) = (Vec::new(), Vec::new());
    let tile = rt::util::rect::PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height };
    rt::compile::camera::primary_rays(&scene.camera, &tile, &mut rays, &mut pixels);
    check_groups(&scene, &rays, name);
    check_groups(&scene, &random_rays(&scene, 3000, seed), name);
    scene.object_culling
}

#[test]
fn object_culling_changes_no_answer() {
    let mut culled = 0;
    for name in SCENES {
        culled += culled_groups_equal_scalar(&scene_text(name), name, 19) as usize;
    }
    // Scenes of 2 to 64 objects are culled: scene1 (1 object) and scene5 (1000) are not.
    assert!(culled >= 5, "object culling was enabled for only {culled} scenes");
}

/// Object culling is conservative where its sphere test overflows: scene4's cube with one vertex
/// moved to x = 3.4e38 (a fuzzed scene; 1.7e38 under the cube's `scale 2 1 .25`, since a corner
/// beyond `f32` is an error since 8782bdf) has a bounding sphere whose squared terms are infinite,
/// and the packet test, which asked whether the ray came within the radius, found NaN and culled
/// the object for every ray (packet and scalar images differed by an RMSE of 56 of 255).
#[test]
fn object_culling_keeps_objects_whose_sphere_test_overflows() {
    let text = scene_text("scene4-ambient").replacen("vertex +1 +1 -1", "vertex 1.7e38 +1 -1", 1);
    assert!(text.contains("1.7e38"), "the vertex is moved");
    let culled = culled_groups_equal_scalar(&text, "scene4-ambient, a vertex at 3.4e38", 31);
    assert!(culled, "culling is on for the scene's objects");
}

/// Rays that leave sphere surfaces (where the sphere test takes its `f64` constant term, lane by
/// lane in packets) interleaved with random rays (which do not), in the course's sphere scenes
/// and in a scene of huge spheres seen from close by: every path equals the scalar one.
#[test]
fn rays_from_sphere_surfaces_take_the_same_near_term_on_every_path() {
    use rt::trace::wide;
    let huge = "size 64 48\ncamera 0 0.01 0 3 -0.5 -2 0 1 0 60\noutput huge.png\n\
                sphere 0 -1e6 0 1e6\nsphere 5 -1 -3 1\npushTransform\ntranslate 0 -2e7 0\n\
                scale 3e7 2e7 3e7\nsphere 0 0 0 1\npopTransform\n";
    let scenes = [
        ("scene5", compile_text(&scene_text("scene5"))),
        ("scene6", compile_text(&scene_text("scene6"))),
        ("huge", compile_text(huge)),
    ];
    for (name, scene) in &scenes {
        let base = scene.triangle_count() as u32;
        let mut rng = Pcg::new(23);
        let random = random_rays(scene, 4000, 29);
        let mut rays = Vec::new();
        let mut on_surface = 0;
        for r in &random {
            let h = scalar::intersect(scene, r);
            if h.is_hit() && h.prim >= base && rng.f32() < 0.7 {
                let p = r.origin + h.t * r.dir;
                // On the surface as rounded, or nudged off it by up to a few ulps of p.
                let nudge = rng.direction() * (p.abs().max_element() * 1e-7 * rng.range(0.0, 4.0));
                let t_min = if rng.f32() < 0.5 { 0.0 } else { 1e-4 };
                rays.push(Ray { origin: p + nudge, dir: rng.direction(), t_min, t_max: f32::INFINITY });
                on_surface += 1;
            } else {
                rays.push(*r);
            }
        }
        assert!(on_surface > 50, "{name}: only {on_surface} rays leave a sphere");
        check_packets(scene, &rays, name);
        check_groups(scene, &rays, name);
        for (i, ray) in rays.iter().enumerate() {
            assert_eq!(wide::intersect1(scene, ray), scalar::intersect(scene, ray), "{name}: ray {i}");
            assert_eq!(wide::occluded1(scene, ray), scalar::occluded(scene, ray), "{name}: ray {i}");
        }
    }
}

/// The BVH invariants hold on every scene (compile checks them in debug builds too), and
/// `validate` notices when one is broken.
#[test]
fn bvh_invariants_hold_and_validate_notices_broken_ones() {
    let mut scenes: Vec<(String, rt::compile::CompiledScene)> =
        SCENES.iter().map(|name| (name.to_string(), compile_text(&scene_text(name)))).collect();
    scenes.push(("empty".to_string(), compile_text("size 8 8\ncamera 0 0 1 0 0 0 0 1 0 45\n")));
    let mesh = rt::bench::generated_mesh(20_000);
    scenes.push(("mesh".to_string(), compile_text(&mesh)));
    for (name, scene) in &scenes {
        assert_eq!(scene.validate(), Ok(()), "{name}");
    }
    let (_, scene) = scenes.iter_mut().find(|(n, _)| n == "scene7").expect("scene7");
    let (nodes, wide) = (scene.nodes.clone(), scene.wide.clone());
    let inner = scene.nodes.iter().position(|n| !n.is_leaf()).expect("an inner node");
    let leaf = scene.nodes.iter().position(|n| n.is_leaf()).expect("a leaf");
    let valid = |w: &rt::compile::WideNode, l: usize| w.valid() & (1 << l) != 0;
    let leaf_lane = |w: &rt::compile::WideNode| (0..4).find(|&l| valid(w, l) && !w.is_inner(l));
    let (at, lane) =
        scene.wide.iter().enumerate().find_map(|(i, w)| leaf_lane(w).map(|l| (i, l))).expect("a wide leaf");
    let inner_at = scene.wide.iter().position(|w| (0..4).any(|l| valid(w, l) && w.is_inner(l)));
    let inner_at = inner_at.expect("a wide inner node");
    let inner_lane = (0..4).find(|&l| scene.wide[inner_at].is_inner(l)).expect("an inner lane");
    #[allow(clippy::type_complexity)] // a table of labelled breakages, read once
    let breakages: [(&str, &dyn Fn(&mut rt::compile::CompiledScene)); 7] = [
        ("not inside", &|s| {
            // Collapse the box to its centre plane: the centroid order of its parent still holds.
            let mid = 0.5 * (s.nodes[leaf].min[0] + s.nodes[leaf].max[0]);
            (s.nodes[leaf].min[0], s.nodes[leaf].max[0]) = (mid, mid);
        }),
        ("ordered by centroid", &|s| {
            let first = s.nodes[inner].first as usize;
            s.nodes.swap(first, first + 1);
        }),
        ("beyond", &|s| s.nodes[inner].first = u32::MAX - 1),
        ("in no leaf", &|s| {
            let two =
                |k: rt::compile::NodeKind| matches!(k, rt::compile::NodeKind::Triangles { count: 2.., .. });
            let big = s.nodes.iter().position(|x| two(x.kind())).expect("a leaf of two triangles");
            s.nodes[big].packed -= 1;
        }),
        ("not inside its box", &|s| s.wide[at].max[0][lane] = s.wide[at].min[0][lane] - 1.0),
        ("beyond", &|s| s.wide[inner_at].child[inner_lane] = u32::MAX >> 4),
        ("reached twice", &|s| {
            let w = &mut s.wide[inner_at];
            let other = (0..4).find(|&l| l != inner_lane && valid(w, l)).expect("a second lane");
            w.child[other] = w.child[inner_lane];
            w.meta[other] = w.meta[inner_lane];
        }),
    ];
    for (what, breakage) in breakages {
        breakage(scene);
        let e = scene.validate().expect_err(what);
        assert!(e.contains(what), "{what}: {e}");
        (scene.nodes, scene.wide) = (nodes.clone(), wide.clone());
    }
    assert_eq!(scene.validate(), Ok(()));
}

/// The `f64` reference engine against the `f32` oracle on every conformance scene: the same
/// primitive on all but at most 1 ray in 500 (printed; with these seeds one, in scene1, that
/// starts 1.5·10⁻⁷ above the quad, within the `f32` test's error bound, where `f32` takes the hit
/// for the surface the ray leaves and `f64` does not), the same occlusion likewise, hit points within
/// 10⁻⁵ of the size of the coordinates where both agree (a few hundred `f32` ulps).
#[test]
fn the_f64_reference_agrees_with_the_f32_oracle() {
    use rt::trace::reference::{self, DRay};
    for name in SCENES {
        let desc = parse(&scene_text(name), "test.test");
        let scene = rt::compile::compile(
            &desc,
            &rt::compile::CompileOptions {
                settings: rt::compile::Settings { reference: true, ..Default::default() },
                ..Default::default()
            },
        );
        // The f64 vertices round to the f32 arrays exactly: the same geometry, unrounded.
        let geometry = scene.reference.as_ref().expect("compiled with the reference");
        assert_eq!(geometry.triangles.len(), scene.triangle_count(), "{name}");
        for (i, tri) in geometry.triangles.iter().enumerate() {
            let rounded = tri.map(|v| v.as_vec3());
            assert_eq!(rounded, scene.triangles.vertices(i), "{name}: triangle {i}");
        }
        let n = if scene.primitive_count() > 10_000 { 1000 } else { 4000 };
        let rays = random_rays(&scene, n, 23);
        let (mut hits, mut differ, mut worst_t, mut blocked_differ) = (0, 0, 0f64, 0);
        for ray in &rays {
            let f32_hit = scalar::intersect(&scene, ray);
            let f64_hit = reference::intersect_f64(&scene, &DRay::from(ray));
            hits += f32_hit.is_hit() as usize;
            if f32_hit.prim != f64_hit.prim {
                eprintln!("{name}: {ray:?}: f32 {f32_hit:?}, f64 {f64_hit:?}");
                differ += 1;
            } else if f32_hit.is_hit() {
                // The distance between the two hit points, relative to the size of the
                // coordinates involved (the origin's and the hit point's).
                let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
                let scale = o.length().max((o + d * f64_hit.t).length()).max(f64::MIN_POSITIVE);
                let error = (f64::from(f32_hit.t) - f64_hit.t).abs() * d.length() / scale;
                worst_t = worst_t.max(error);
            }
            blocked_differ += (scalar::occluded(&scene, ray) != reference::occluded(&scene, ray)) as usize;
        }
        eprintln!(
            "{name}: {hits} of {n} hit, {differ} differ in primitive, {blocked_differ} in occlusion, worst relative t {worst_t:.1e}"
        );
        assert!(hits > n / 20, "{name}: {hits} of {n} rays hit");
        assert!(differ * 500 <= n, "{name}: {differ} of {n} rays hit another primitive");
        assert!(blocked_differ * 500 <= n, "{name}: {blocked_differ} of {n} rays differ in occlusion");
        assert!(worst_t < 1e-5, "{name}: relative t difference {worst_t:e}");
    }
}

/// The instanced scenes of tests/instancing.rs (chess and a synthetic scene of rotated, scaled,
/// nested placements), compiled with every `model` line an instance.
fn instanced_scenes(dir: &TempDir) -> Vec<(&'static str, rt::compile::CompiledScene)> {
    use rt::compile::{CompileOptions, Instancing};
    let on = CompileOptions { instancing: Instancing::On, ..CompileOptions::default() };
    let (chess, chess_path) = small_chess(64);
    vec![
        ("chess (instanced)", compile_text_at(&chess, &chess_path, &on)),
        ("synthetic (instanced)", compile_file(&instanced_scene(dir, "a.test", 1.0, [0.0; 3], 32), &on)),
        ("far (instanced)", compile_file(&instanced_scene(dir, "b.test", 50.0, [3e5, 0.0, -1e4], 32), &on)),
    ]
}

#[test]
fn every_engine_equals_the_scalar_oracle_on_instanced_scenes() {
    use rt::trace::wide;
    let dir = TempDir::new("oracle-instanced");
    for (name, scene) in instanced_scenes(&dir) {
        assert!(!scene.instances.is_empty(), "{name}");
        let random = random_rays(&scene, 2000, 29);
        // The BVH against brute force over the placed triangles.
        for (i, ray) in random.iter().enumerate().step_by(if scene.triangle_count() > 10_000 { 8 } else { 1 })
        {
            assert_eq!(
                scalar::intersect(&scene, ray),
                scalar::intersect_brute(&scene, ray),
                "{name}: ray {i}"
            );
            assert_eq!(scalar::occluded(&scene, ray), scalar::occluded_brute(&scene, ray), "{name}: ray {i}");
        }
        // Single rays through the 4-wide tree (the unpacked path and the hybrid's last lanes).
        for (i, ray) in random.iter().enumerate() {
            assert_eq!(wide::intersect1(&scene, ray), scalar::intersect(&scene, ray), "{name}: ray {i}");
            assert_eq!(wide::occluded1(&scene, ray), scalar::occluded(&scene, ray), "{name}: ray {i}");
        }
        // Packets alone and in groups, coherent (every primary ray) and incoherent, on every ISA.
        let (mut primary, mut pixels) = (Vec::new(), Vec::new());
        let tile = rt::util::rect::PixelRect { x0: 0, y0: 0, x1: scene.width, y1: scene.height };
        rt::compile::camera::primary_rays(&scene.camera, &tile, &mut primary, &mut pixels);
        check_packets(&scene, &random, name);
        check_packets(&scene, &primary, name);
        check_groups(&scene, &primary, name);
        check_groups(&scene, &random, name);
        for len in [1, 7, 9, 65] {
            check_groups(&scene, &random[..len], name);
        }
    }
}

/// Under every preset and both triangle kernels: the scalar and single-ray wide paths equal brute
/// force on every ray of `rays`, and packets and groups equal the scalar path. Returns how many
/// hits satisfy `count`.
fn every_path_equals_brute_force(
    text: &str,
    rays: &[Ray],
    count: impl Fn(&Ray, &rt::trace::Hit) -> bool,
) -> usize {
    use rt::compile::{BvhQuality::*, CompileOptions, Intersection, Settings, compile};
    use rt::trace::wide;
    let desc = parse(text, "test.test");
    let mut counted = 0;
    for intersection in [Intersection::Watertight, Intersection::MollerTrumbore] {
        for bvh_quality in [Fastest, VeryFast, Fast, Medium, Slow, VerySlow] {
            let settings = Settings { intersection, ..Settings::default() };
            let scene = compile(&desc, &CompileOptions { bvh_quality, settings, ..Default::default() });
            let name = format!("{intersection:?}, {bvh_quality:?}");
            for (i, ray) in rays.iter().enumerate() {
                let brute = scalar::intersect_brute(&scene, ray);
                assert_eq!(scalar::intersect(&scene, ray), brute, "{name}: ray {i} {ray:?}");
                assert_eq!(wide::intersect1(&scene, ray), brute, "{name}: ray {i} {ray:?}");
                counted += count(ray, &brute) as usize;
            }
            check_packets(&scene, rays, &name);
            check_groups(&scene, rays, &name);
        }
    }
    counted
}

/// Two coincident copies of a large floor (a fuzzed scene: scenes/spheres.test with its ground
/// model given twice) among small triangles, and rays that start close above it. Seen from
/// there, the floor's vertices lie hundreds of times farther than the hit, so the rounding error
/// of its `t` is larger than the boxes' relative margin, and a copy's computed `t` can lie below
/// the computed entry into its own box. Every path must still find the tie between the copies and
/// give it to the same copy: the traversals cull beyond the hit's far end
/// ([`rt::trace::Closest::t_far`]), not beyond its `t`. Under `--bvh fastest`, culling at `t`
/// gave the packets' tie winner on 222 of 200,000 random rays and the single-ray paths the other
/// copy.
#[test]
fn coincident_large_triangles_tie_the_same_way_on_every_path() {
    let mut text = String::from("size 32 24\ncamera 0 2 6 0 0 0 0 1 0 45\noutput tie.png\n");
    let floor = "vertex -30 0 -30\nvertex 30 0 -30\nvertex 30 0 30\nvertex -30 0 30\n";
    text += floor;
    text += "tri 0 1 2\ntri 0 2 3\n";
    // Small triangles above the floor, so that the build puts the copies in different leaves.
    let mut rng = Pcg::new(41);
    for i in 0..200 {
        let c = Vec3::new(rng.range(-20.0, 20.0), rng.range(0.2, 3.0), rng.range(-20.0, 20.0));
        for _ in 0..3 {
            let v = c + rng.direction() * 0.3;
            text += &format!("vertex {} {} {}\n", v.x, v.y, v.z);
        }
        text += &format!("tri {} {} {}\n", 4 + 3 * i, 5 + 3 * i, 6 + 3 * i);
    }
    text += floor;
    text += "tri 604 605 606\ntri 604 606 607\n";
    // From up to half a unit above the floor, looking down at it.
    let rays: Vec<Ray> = (0..3000)
        .map(|_| {
            let origin = Vec3::new(rng.range(-25.0, 25.0), rng.range(1e-3, 0.5), rng.range(-25.0, 25.0));
            let mut dir = rng.direction();
            dir.y = -dir.y.abs();
            Ray { origin, dir, t_min: 0.0, t_max: f32::INFINITY }
        })
        .collect();
    // A hit on the floor is a tie: the copies' `t` are computed from the same bits.
    let on_floor = |r: &Ray, h: &rt::trace::Hit| h.is_hit() && (r.origin.y + h.t * r.dir.y).abs() < 1e-4;
    let floor = every_path_equals_brute_force(&text, &rays, on_floor);
    // Most rays must end on the floor, in a tie, for the test to say much.
    assert!(floor > 12 * 1500, "only {floor} floor hits in 12 × 3000 rays");
}

/// A floor 3,600 units wide under spheres flattened to ellipsoids 72 units tall (a fuzzed scene:
/// scenes/spheres.test with two `popTransform` lines deleted), and rays from within a few units:
/// the floor's computed `t` can lie below its box's entry by more than a sphere hit's own error,
/// so a sphere hit that culled the floor's box at its far end returned the sphere where brute force
/// (and any path that visited the floor first) returned the floor. Every path agrees once each
/// far end carries the ray's pad ([`rt::trace::culling_pad`]); without it, 2,092 of 200,000 random
/// rays of this scene's tree differed between the packets and the scalar path.
#[test]
fn a_huge_floor_under_close_hits_is_found_on_every_path() {
    let text = "size 32 24\ncamera 0 -9 3.6 0 0 0.9 0 0 1 42\noutput floor.test.png\n\
                pushTransform\nscale 1800 1800 60\n\
                vertex -1 -1 0\nvertex 1 -1 0\nvertex 1 1 0\nvertex -1 1 0\ntri 0 1 2\ntri 0 2 3\n\
                sphere 0 0 1.2 1.2\nsphere 2.6 0.6 0.8 0.8\nsphere -1.5 2.9 0.8 0.8\npopTransform\n";
    let mut rng = Pcg::new(47);
    let rays: Vec<Ray> = (0..3000)
        .map(|_| {
            let origin = Vec3::new(rng.range(-4.0, 4.0), rng.range(-4.0, 4.0), rng.range(-0.5, 2.5));
            Ray { origin, dir: rng.direction(), t_min: 0.0, t_max: f32::INFINITY }
        })
        .collect();
    let on_floor = |r: &Ray, h: &rt::trace::Hit| h.is_hit() && (r.origin.z + h.t * r.dir.z).abs() < 1e-2;
    let floor = every_path_equals_brute_force(text, &rays, on_floor);
    assert!(floor > 12 * 200, "only {floor} floor hits in 12 × 3000 rays");
}

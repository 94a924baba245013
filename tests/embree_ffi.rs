//! Tests of the hand-written Embree FFI (`rt::embree`) against analytic answers.
#![cfg(feature = "embree")]

use glam::Vec3;
use rt::embree::{Device, EmbreeError, LANES, Quality, Scene, SphereFn};

const EPS: f32 = 1e-6;

fn device() -> Device {
    Device::new("threads=1").expect("Embree device")
}

/// Unit quad [0,1]^2 at z = 0 as two triangles: 0 = (0,1,2) (below the diagonal y = x),
/// 1 = (0,2,3) (above it).
fn quad() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    (
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// Analytic spheres for the user-geometry callback.
struct Spheres(Vec<(Vec3, f32)>);

impl Spheres {
    fn bounds(&self) -> Vec<(Vec3, Vec3)> {
        self.0.iter().map(|&(c, r)| (c - Vec3::splat(r), c + Vec3::splat(r))).collect()
    }

    /// Closest root of |o + t d - c|^2 = r^2 in (t_min, t_max].
    fn hit(&self, index: u32, o: Vec3, d: Vec3, t_min: f32, t_max: f32) -> Option<f32> {
        let (c, r) = self.0[index as usize];
        let oc = o - c;
        let a = d.dot(d);
        let b = oc.dot(d);
        let cc = oc.dot(oc) - r * r;
        let disc = b * b - a * cc;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        [(-b - s) / a, (-b + s) / a].into_iter().find(|&t| t > t_min && t <= t_max)
    }
}

fn down(x: f32, y: f32, z: f32) -> (Vec3, Vec3) {
    (Vec3::new(x, y, z), Vec3::new(0.0, 0.0, -1.0))
}

#[test]
fn device_reports_version_and_isa() {
    let dev = device();
    let (major, minor, _patch) = dev.version();
    assert_eq!((major, minor), (3, 13));
    assert!(dev.version_string().starts_with("Embree 3.13."), "{}", dev.version_string());
    assert!(!dev.isa_name().is_empty());
    let description = dev.description();
    assert!(description.starts_with(&dev.version_string()), "{description}");
    assert!(description.contains("threads=1"), "{description}");
}

#[test]
fn config_with_nul_is_an_error() {
    assert!(matches!(Device::new("threads=1\0"), Err(EmbreeError::InvalidConfig(_))));
}

#[test]
fn quad_hits_at_t_one() {
    let dev = device();
    let (p, i) = quad();
    let scene = Scene::new(&dev, &p, &i, &[], None, Quality::High, false).unwrap();
    assert_eq!(scene.triangle_count(), 2);
    assert_eq!(scene.sphere_count(), 0);

    let (o, d) = down(0.3, 0.6, 1.0);
    let (prim, t) = scene.intersect1(o, d, 0.0, f32::INFINITY).expect("hit");
    assert_eq!(prim, 1, "point above the diagonal is in triangle 1");
    assert!((t - 1.0).abs() < EPS, "t = {t}");

    let (o, d) = down(0.7, 0.2, 1.0);
    let (prim, t) = scene.intersect1(o, d, 0.0, f32::INFINITY).expect("hit");
    assert_eq!(prim, 0, "point below the diagonal is in triangle 0");
    assert!((t - 1.0).abs() < EPS, "t = {t}");

    // Non-unit direction: t scales.
    let (prim, t) =
        scene.intersect1(Vec3::new(0.5, 0.25, 3.0), Vec3::new(0.0, 0.0, -2.0), 0.0, 10.0).unwrap();
    assert_eq!(prim, 0);
    assert!((t - 1.5).abs() < EPS, "t = {t}");
}

#[test]
fn quad_misses() {
    let dev = device();
    let (p, i) = quad();
    let scene = Scene::new(&dev, &p, &i, &[], None, Quality::Medium, false).unwrap();
    // Beside the quad.
    let (o, d) = down(2.0, 2.0, 1.0);
    assert_eq!(scene.intersect1(o, d, 0.0, f32::INFINITY), None);
    // Pointing away from it.
    assert_eq!(scene.intersect1(Vec3::new(0.5, 0.5, 1.0), Vec3::Z, 0.0, f32::INFINITY), None);
    // Segment ends before it / starts after it.
    let (o, d) = down(0.5, 0.4, 1.0);
    assert_eq!(scene.intersect1(o, d, 0.0, 0.5), None);
    assert_eq!(scene.intersect1(o, d, 1.5, 10.0), None);
    // Rays Embree does not define are misses, not UB.
    assert_eq!(scene.intersect1(Vec3::new(f32::NAN, 0.5, 1.0), d, 0.0, 10.0), None);
    assert_eq!(scene.intersect1(o, d, -1.0, 10.0), None);
    assert_eq!(scene.intersect1(o, d, 2.0, 1.0), None);
    assert!(!scene.occluded1(o, Vec3::new(0.0, f32::INFINITY, -1.0), 0.0, 10.0));
}

#[test]
fn occluded_respects_t_max() {
    let dev = device();
    let (p, i) = quad();
    let scene = Scene::new(&dev, &p, &i, &[], None, Quality::Low, false).unwrap();
    let (o, d) = down(0.5, 0.4, 1.0);
    assert!(!scene.occluded1(o, d, 0.0, 0.9));
    assert!(scene.occluded1(o, d, 0.0, 1.1));
    assert!(scene.occluded1(o, d, 0.0, f32::INFINITY));
    assert!(!scene.occluded1(o, d, 1.1, f32::INFINITY));
    let (o, d) = down(1.5, 0.4, 1.0);
    assert!(!scene.occluded1(o, d, 0.0, f32::INFINITY));
}

#[test]
fn every_quality_and_robust_flag_build_the_same_scene() {
    let dev = device();
    let (p, i) = quad();
    for quality in [Quality::Low, Quality::Medium, Quality::High] {
        for robust in [false, true] {
            let scene = Scene::new(&dev, &p, &i, &[], None, quality, robust).unwrap();
            let (o, d) = down(0.3, 0.6, 1.0);
            let (prim, t) = scene.intersect1(o, d, 0.0, f32::INFINITY).unwrap();
            assert_eq!(prim, 1, "{quality:?} robust={robust}");
            assert!((t - 1.0).abs() < EPS);
        }
    }
}

/// SoA packet arguments: (org, dir, t_min, t_max).
type Packet = ([[f32; LANES]; 3], [[f32; LANES]; 3], [f32; LANES], [f32; LANES]);

/// Packs per-lane rays into the SoA layout of the 8-wide calls.
fn pack(rays: &[(Vec3, Vec3, f32, f32)]) -> Packet {
    let mut org = [[0.0; LANES]; 3];
    let mut dir = [[0.0; LANES]; 3];
    let mut t_min = [0.0; LANES];
    let mut t_max = [0.0; LANES];
    for (lane, &(o, d, lo, hi)) in rays.iter().enumerate() {
        for axis in 0..3 {
            org[axis][lane] = o[axis];
            dir[axis][lane] = d[axis];
        }
        t_min[lane] = lo;
        t_max[lane] = hi;
    }
    (org, dir, t_min, t_max)
}

/// intersect8 / occluded8 must agree lane by lane with intersect1 / occluded1, for both
/// context flags, with inactive lanes reporting nothing.
fn check_packets_agree(scene: &Scene<'_>, rays: &[(Vec3, Vec3, f32, f32)], valid: &[bool; LANES]) {
    assert_eq!(rays.len(), LANES);
    let (org, dir, t_min, t_max) = pack(rays);
    for coherent in [false, true] {
        let hits = scene.intersect8(valid, &org, &dir, &t_min, &t_max, coherent);
        let occluded = scene.occluded8(valid, &org, &dir, &t_min, &t_max, coherent);
        for lane in 0..LANES {
            let (o, d, lo, hi) = rays[lane];
            if !valid[lane] {
                assert_eq!(hits[lane], None, "inactive lane {lane}");
                assert!(!occluded[lane], "inactive lane {lane}");
                continue;
            }
            let single = scene.intersect1(o, d, lo, hi);
            match (hits[lane], single) {
                (None, None) => {}
                (Some((p8, t8)), Some((p1, t1))) => {
                    assert_eq!(p8, p1, "lane {lane} coherent={coherent}");
                    assert!((t8 - t1).abs() < EPS, "lane {lane}: {t8} vs {t1}");
                }
                other => {
                    panic!("lane {lane} coherent={coherent}: packet/single disagree {other:?}")
                }
            }
            assert_eq!(occluded[lane], scene.occluded1(o, d, lo, hi), "lane {lane} coherent={coherent}");
            assert_eq!(occluded[lane], single.is_some(), "lane {lane}: occluded iff hit");
        }
    }
}

#[test]
fn packets_agree_with_single_rays_on_quad() {
    let dev = device();
    let (p, i) = quad();
    let scene = Scene::new(&dev, &p, &i, &[], None, Quality::High, false).unwrap();
    let rays: Vec<_> = [
        (0.3, 0.6, 1.0, 0.0, f32::INFINITY),
        (0.7, 0.2, 1.0, 0.0, f32::INFINITY),
        (2.0, 2.0, 1.0, 0.0, f32::INFINITY), // miss
        (0.5, 0.4, 1.0, 0.0, 0.9),           // short
        (0.5, 0.4, 1.0, 0.0, 1.1),
        (0.1, 0.9, 5.0, 0.0, f32::INFINITY),
        (0.9, 0.1, 5.0, 4.5, 6.0),
        (0.55, 0.5, 2.0, 0.0, f32::INFINITY),
    ]
    .iter()
    .map(|&(x, y, z, lo, hi)| {
        let (o, d) = down(x, y, z);
        (o, d, lo, hi)
    })
    .collect();
    let all = [true; LANES];
    check_packets_agree(&scene, &rays, &all);
    let some = [true, false, true, true, false, false, true, false];
    check_packets_agree(&scene, &rays, &some);
    let none = [false; LANES];
    check_packets_agree(&scene, &rays, &none);
    // Spot-check actual values, not only agreement.
    let (org, dir, t_min, t_max) = pack(&rays);
    let hits = scene.intersect8(&some, &org, &dir, &t_min, &t_max, false);
    assert_eq!(hits[0].map(|h| h.0), Some(1));
    assert!((hits[0].unwrap().1 - 1.0).abs() < EPS);
    assert_eq!(hits[1], None, "inactive");
    assert_eq!(hits[2], None, "miss");
    assert_eq!(hits[3], None, "short");
    assert_eq!(hits[6].map(|h| h.0), Some(0));
    assert!((hits[6].unwrap().1 - 5.0).abs() < EPS);
}

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A 16x16 height-field-ish mesh and random rays, traced in packets and singly.
#[test]
fn packets_agree_with_single_rays_on_random_mesh() {
    let dev = device();
    let n = 16u32;
    let mut positions = Vec::new();
    for y in 0..=n {
        for x in 0..=n {
            let (fx, fy) = (x as f32 / n as f32, y as f32 / n as f32);
            positions.push(Vec3::new(fx, fy, 0.1 * (7.0 * fx).sin() * (5.0 * fy).cos()));
        }
    }
    let mut indices = Vec::new();
    for y in 0..n {
        for x in 0..n {
            let v = y * (n + 1) + x;
            indices.push([v, v + 1, v + n + 2]);
            indices.push([v, v + n + 2, v + n + 1]);
        }
    }
    let spheres = Spheres(vec![(Vec3::new(0.5, 0.5, 0.3), 0.15), (Vec3::new(0.2, 0.8, 0.2), 0.1)]);
    let f = |i, o, d, lo, hi| spheres.hit(i, o, d, lo, hi);
    let scene =
        Scene::new(&dev, &positions, &indices, &spheres.bounds(), Some(&f), Quality::High, false).unwrap();
    let mut rng = Lcg(12345);
    let mut hits = 0;
    let mut sphere_hits = 0;
    for packet in 0..200 {
        let rays: Vec<_> = (0..LANES)
            .map(|_| {
                let o = Vec3::new(rng.next() * 1.4 - 0.2, rng.next() * 1.4 - 0.2, 1.0 + rng.next());
                let target = Vec3::new(rng.next(), rng.next(), 0.0);
                (o, (target - o).normalize(), 0.0, f32::INFINITY)
            })
            .collect();
        let valid: [bool; LANES] = std::array::from_fn(|lane| (packet + lane) % 5 != 0);
        check_packets_agree(&scene, &rays, &valid);
        for (lane, &(o, d, lo, hi)) in rays.iter().enumerate() {
            if valid[lane] {
                if let Some((prim, _)) = scene.intersect1(o, d, lo, hi) {
                    hits += 1;
                    sphere_hits += (prim >= scene.triangle_count()) as u32;
                }
            }
        }
    }
    assert!(hits > 1000, "rays aim at the mesh: {hits}");
    assert!(sphere_hits > 10, "some rays hit the spheres: {sphere_hits}");
}

#[test]
fn user_geometry_spheres_hit_and_occlude() {
    let dev = device();
    let (p, i) = quad();
    let spheres = Spheres(vec![
        (Vec3::new(5.0, 0.0, 0.0), 1.0),
        (Vec3::new(-5.0, 0.0, 0.0), 0.5),
        (Vec3::new(0.6, 0.4, 0.5), 0.25), // floats above triangle 0
    ]);
    let f = |i, o, d, lo, hi| spheres.hit(i, o, d, lo, hi);
    let sphere_fn: &SphereFn = &f;
    let scene = Scene::new(&dev, &p, &i, &spheres.bounds(), Some(sphere_fn), Quality::High, false).unwrap();
    assert_eq!(scene.sphere_count(), 3);
    let tri = scene.triangle_count();
    assert_eq!(tri, 2);

    let (o, d) = down(5.0, 0.0, 5.0);
    let (prim, t) = scene.intersect1(o, d, 0.0, f32::INFINITY).expect("hits sphere 0");
    assert_eq!(prim, tri);
    assert!((t - 4.0).abs() < EPS, "t = {t}");

    let (o, d) = down(-5.0, 0.0, 5.0);
    let (prim, t) = scene.intersect1(o, d, 0.0, f32::INFINITY).expect("hits sphere 1");
    assert_eq!(prim, tri + 1);
    assert!((t - 4.5).abs() < EPS, "t = {t}");

    // Sphere 2 is in front of the quad: the closest hit is the sphere, not triangle 0/1.
    let (o, d) = down(0.6, 0.4, 2.0);
    let (prim, t) = scene.intersect1(o, d, 0.0, f32::INFINITY).expect("hits sphere 2");
    assert_eq!(prim, tri + 2);
    assert!((t - 1.25).abs() < EPS, "t = {t}");
    // Starting past the sphere's far side, the quad is next.
    let (prim, t) = scene.intersect1(o, d, 1.8, f32::INFINITY).expect("hits quad");
    assert_eq!(prim, 0);
    assert!((t - 2.0).abs() < EPS, "t = {t}");
    // From inside sphere 0, the exit point is hit.
    let (prim, t) = scene.intersect1(Vec3::new(5.0, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY).unwrap();
    assert_eq!(prim, tri);
    assert!((t - 1.0).abs() < EPS, "t = {t}");
    // Missing all spheres.
    assert_eq!(scene.intersect1(Vec3::new(5.0, 1.5, 5.0), -Vec3::Z, 0.0, f32::INFINITY), None);

    // Occlusion by the sphere.
    let (o, d) = down(5.0, 0.0, 5.0);
    assert!(!scene.occluded1(o, d, 0.0, 3.9));
    assert!(scene.occluded1(o, d, 0.0, 4.1));
    assert!(!scene.occluded1(Vec3::new(5.0, 1.5, 5.0), -Vec3::Z, 0.0, f32::INFINITY));

    // Packets through the user geometry (Embree calls the N-wide callbacks here).
    let rays: Vec<_> = [
        (5.0, 0.0, 5.0, 0.0, f32::INFINITY),
        (-5.0, 0.0, 5.0, 0.0, f32::INFINITY),
        (0.6, 0.4, 2.0, 0.0, f32::INFINITY),
        (0.6, 0.4, 2.0, 1.8, f32::INFINITY),
        (5.0, 0.0, 5.0, 0.0, 3.9),
        (5.0, 0.0, 5.0, 0.0, 4.1),
        (5.0, 1.5, 5.0, 0.0, f32::INFINITY),
        (5.3, 0.2, 5.0, 0.0, f32::INFINITY),
    ]
    .iter()
    .map(|&(x, y, z, lo, hi)| {
        let (o, d) = down(x, y, z);
        (o, d, lo, hi)
    })
    .collect();
    check_packets_agree(&scene, &rays, &[true; LANES]);
    check_packets_agree(&scene, &rays, &[false, true, true, false, true, true, false, true]);
    let (org, dir, t_min, t_max) = pack(&rays);
    let hits = scene.intersect8(&[true; LANES], &org, &dir, &t_min, &t_max, true);
    assert_eq!(hits[0].unwrap().0, tri);
    assert!((hits[0].unwrap().1 - 4.0).abs() < EPS);
    assert_eq!(hits[1].unwrap().0, tri + 1);
    assert_eq!(hits[2].unwrap().0, tri + 2);
    assert_eq!(hits[3].unwrap().0, 0);
    assert!((hits[3].unwrap().1 - 2.0).abs() < EPS);
    assert_eq!(hits[4], None);
    assert_eq!(hits[5].unwrap().0, tri);
    assert_eq!(hits[6], None);
    let occ = scene.occluded8(&[true; LANES], &org, &dir, &t_min, &t_max, false);
    assert_eq!(occ, [true, true, true, true, false, true, false, true]);
}

#[test]
fn spheres_only_scene_numbers_from_zero() {
    let dev = device();
    let spheres = Spheres(vec![(Vec3::ZERO, 1.0), (Vec3::new(3.0, 0.0, 0.0), 1.0)]);
    let f = |i, o, d, lo, hi| spheres.hit(i, o, d, lo, hi);
    let scene = Scene::new(&dev, &[], &[], &spheres.bounds(), Some(&f), Quality::Medium, true).unwrap();
    assert_eq!(scene.triangle_count(), 0);
    let (prim, t) = scene.intersect1(Vec3::new(3.0, 0.0, 5.0), -Vec3::Z, 0.0, f32::INFINITY).unwrap();
    assert_eq!(prim, 1);
    assert!((t - 4.0).abs() < EPS);
    assert!(scene.occluded1(Vec3::new(0.0, 0.0, 5.0), -Vec3::Z, 0.0, 100.0));
}

#[test]
fn empty_scene_misses() {
    let dev = device();
    let scene = Scene::new(&dev, &[], &[], &[], None, Quality::Low, false).unwrap();
    assert_eq!(scene.intersect1(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY), None);
    assert!(!scene.occluded1(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY));
}

#[test]
fn invalid_input_is_rejected() {
    let dev = device();
    let (p, _) = quad();
    let bad = Scene::new(&dev, &p, &[[0, 1, 4]], &[], None, Quality::Low, false);
    assert!(matches!(bad, Err(EmbreeError::InvalidInput(_))), "{bad:?}");
    let bounds = [(Vec3::ZERO, Vec3::ONE)];
    let no_fn = Scene::new(&dev, &p, &[[0, 1, 2]], &bounds, None, Quality::Low, false);
    assert!(matches!(no_fn, Err(EmbreeError::InvalidInput(_))), "{no_fn:?}");
    let f = |_: u32, _: Vec3, _: Vec3, _: f32, _: f32| -> Option<f32> { None };
    let inverted = [(Vec3::ONE, Vec3::ZERO)];
    let inv = Scene::new(&dev, &p, &[[0, 1, 2]], &inverted, Some(&f), Quality::Low, false);
    assert!(matches!(inv, Err(EmbreeError::InvalidInput(_))), "{inv:?}");
}

#[test]
fn scene_is_shared_across_threads() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Device>();
    assert_send_sync::<Scene<'static>>();

    let dev = device();
    let (p, i) = quad();
    let spheres = Spheres(vec![(Vec3::new(5.0, 0.0, 0.0), 1.0)]);
    let f = |i, o, d, lo, hi| spheres.hit(i, o, d, lo, hi);
    let scene = Scene::new(&dev, &p, &i, &spheres.bounds(), Some(&f), Quality::High, false).unwrap();
    let scene = &scene;
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|_| {
                s.spawn(move || {
                    let mut total = 0.0f64;
                    for k in 0..2000 {
                        let (o, d) = if k % 2 == 0 { down(0.25, 0.1, 3.0) } else { down(5.0, 0.0, 3.0) };
                        total += scene.intersect1(o, d, 0.0, f32::INFINITY).unwrap().1 as f64;
                    }
                    total
                })
            })
            .collect();
        for w in workers {
            assert!((w.join().unwrap() - (1000.0 * 3.0 + 1000.0 * 2.0)).abs() < 1e-3);
        }
    });
}

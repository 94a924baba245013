//! Ray and hit packets: eight rays in SoA lanes with an active mask.

use super::triangle::Shear8;
use super::{Closest, Hit, Ray};
use crate::compile::NO_HIT;
use crate::simd::{self, F8, I8, LANES, V3x8, bits, mask_from_bits, safe_recip};

/// Eight rays. Lanes whose bit is clear in `active` are ignored by every kernel; a lane with a NaN
/// or infinite component, or an empty interval, is never active.
#[derive(Clone, Copy, Debug)]
pub struct Ray8 {
    pub origin: V3x8,
    pub dir: V3x8,
    /// `1 / dir` for the slab tests ([`simd::safe_recip`]): `+∞` for zero components, subnormal
    /// ones raised to the smallest normal number of the same sign.
    pub inv_dir: V3x8,
    pub t_min: F8,
    pub t_max: F8,
    /// Bit `i` set when lane `i` carries a ray.
    pub active: u32,
    /// The watertight triangle test's per-packet constants.
    pub shear: Shear8,
}

/// [`Ray8::active`] with every lane set.
pub const FULL: u32 = (1 << LANES) - 1;

impl Ray8 {
    /// Packs up to eight rays; missing lanes are inactive. Inlined into its callers' loops: out
    /// of line, its result (a `Ray8` of several hundred bytes) was copied by `memcpy` (scene7's
    /// primary rays, +4.2% instructions).
    #[inline(always)]
    pub fn from_rays(rays: &[Ray]) -> Ray8 {
        debug_assert!(rays.len() <= LANES);
        // One row per ray (missing rays are zeros), transposed into one vector per component.
        let mut rows = [F8::ZERO; LANES];
        for (row, r) in rows.iter_mut().zip(rays) {
            *row = F8::new([r.origin.x, r.origin.y, r.origin.z, r.dir.x, r.dir.y, r.dir.z, r.t_min, r.t_max]);
        }
        let [ox, oy, oz, dx, dy, dz, t_min, t_max] = F8::transpose(rows);
        let origin = V3x8 { x: ox, y: oy, z: oz };
        let dir = V3x8 { x: dx, y: dy, z: dz };
        // The lanes that `Ray::is_valid` accepts: finite origin and direction (x − x is 0 only
        // for finite x), a non-zero direction, and t_min < t_max (false when either is NaN).
        let zero = F8::ZERO;
        #[allow(clippy::eq_op)] // x - x is 0 only for finite x
        let finite = |v: F8| simd::eq(v - v, zero);
        let valid = finite(origin.x)
            & finite(origin.y)
            & finite(origin.z)
            & finite(dir.x)
            & finite(dir.y)
            & finite(dir.z)
            & !(simd::eq(dir.x, zero) & simd::eq(dir.y, zero) & simd::eq(dir.z, zero))
            & simd::lt(t_min, t_max);
        let active = bits(valid) & ((1u32 << rays.len()) - 1);
        let (mut origin, mut dir, mut t_min, mut t_max) = (origin, dir, t_min, t_max);
        if active != FULL {
            // Inactive lanes get a harmless ray so that no kernel computes with garbage.
            let m = mask_from_bits(active);
            let keep = |v: V3x8, other: F8| V3x8 {
                x: simd::select(m, v.x, other),
                y: simd::select(m, v.y, other),
                z: simd::select(m, v.z, other),
            };
            (origin, dir) = (keep(origin, zero), keep(dir, F8::ONE));
            (t_min, t_max) = (simd::select(m, t_min, zero), simd::select(m, t_max, zero));
        }
        Ray8 {
            origin,
            shear: Shear8::new(&dir, active),
            dir,
            inv_dir: V3x8 { x: safe_recip(dir.x), y: safe_recip(dir.y), z: safe_recip(dir.z) },
            t_min,
            t_max,
            active,
        }
    }
}

impl Ray8 {
    /// The ray of lane `lane` (as it was packed, for an active lane).
    #[inline(always)]
    pub fn lane(&self, lane: usize) -> Ray {
        let v = |c: &V3x8| glam::Vec3::new(c.x.as_array()[lane], c.y.as_array()[lane], c.z.as_array()[lane]);
        Ray {
            origin: v(&self.origin),
            dir: v(&self.dir),
            t_min: self.t_min.as_array()[lane],
            t_max: self.t_max.as_array()[lane],
        }
    }
}

/// Closest hits of a packet; `prim` is [`NO_HIT`] (as i32, −1) on lanes that hit nothing.
#[derive(Clone, Copy, Debug)]
pub struct Hit8 {
    pub t: F8,
    pub prim: I8,
    pub u: F8,
    pub v: F8,
}

impl Hit8 {
    #[inline(always)]
    pub fn miss(t_max: F8) -> Hit8 {
        Hit8 { t: t_max, prim: I8::splat(NO_HIT as i32), u: F8::ZERO, v: F8::ZERO }
    }

    /// The traversal state of one lane, with `t_far` and `pad` the packet's far ends and pads
    /// ([`Closest`]).
    #[inline]
    pub fn closest(&self, t_far: &F8, pad: &F8, lane: usize) -> Closest {
        Closest { hit: self.lane(lane), t_far: t_far.as_array()[lane], pad: pad.as_array()[lane] }
    }

    /// Sets the traversal state of one lane.
    #[inline(always)]
    pub fn set_closest(&mut self, t_far: &mut F8, lane: usize, closest: Closest) {
        self.set_lane(lane, closest.hit);
        bytemuck::cast_mut::<F8, [f32; LANES]>(t_far)[lane] = closest.t_far;
    }

    /// The hits of the first `out.len()` lanes.
    #[inline]
    pub fn write(&self, out: &mut [Hit]) {
        // Transposed so that lane `i` becomes row `i`: (t, prim bits, u, v, 0, 0, 0, 0).
        let prim: F8 = bytemuck::cast(self.prim);
        let zero = F8::ZERO;
        let rows = F8::transpose([self.t, prim, self.u, self.v, zero, zero, zero, zero]);
        let hit = |r: &F8| {
            let r = r.as_array();
            Hit { t: r[0], prim: r[1].to_bits(), u: r[2], v: r[3] }
        };
        match <&mut [Hit; LANES]>::try_from(&mut *out) {
            Ok(full) => *full = rows.each_ref().map(hit),
            Err(_) => out.iter_mut().zip(&rows).for_each(|(o, r)| *o = hit(r)),
        }
    }

    /// Sets the hit of one lane.
    #[inline(always)]
    pub fn set_lane(&mut self, lane: usize, hit: Hit) {
        bytemuck::cast_mut::<F8, [f32; LANES]>(&mut self.t)[lane] = hit.t;
        bytemuck::cast_mut::<I8, [i32; LANES]>(&mut self.prim)[lane] = hit.prim as i32;
        bytemuck::cast_mut::<F8, [f32; LANES]>(&mut self.u)[lane] = hit.u;
        bytemuck::cast_mut::<F8, [f32; LANES]>(&mut self.v)[lane] = hit.v;
    }

    /// The hit of one lane.
    #[inline]
    pub fn lane(&self, lane: usize) -> Hit {
        Hit {
            t: self.t.as_array()[lane],
            prim: self.prim.as_array()[lane] as u32,
            u: self.u.as_array()[lane],
            v: self.v.as_array()[lane],
        }
    }
}

//! Ray and hit packets: eight rays in SoA lanes with an active mask.

use super::{Hit, Ray};
use crate::compile::NO_HIT;
use crate::simd::{F8, I8, LANES, V3x8, safe_recip};

/// Eight rays. Lanes whose bit is clear in `active` are ignored by every kernel; a lane with a NaN
/// or infinite component, or an empty interval, is never active.
#[derive(Clone, Copy, Debug)]
pub struct Ray8 {
    pub origin: V3x8,
    pub dir: V3x8,
    /// `1 / dir` with zero components replaced by the smallest normal number of the same sign.
    pub inv_dir: V3x8,
    pub t_min: F8,
    pub t_max: F8,
    /// Bit `i` set when lane `i` carries a ray.
    pub active: u32,
}

impl Ray8 {
    /// Packs up to eight rays; missing lanes are inactive.
    #[inline]
    pub fn from_rays(rays: &[Ray]) -> Ray8 {
        debug_assert!(rays.len() <= LANES);
        let mut o = [[0.0f32; LANES]; 3];
        let mut d = [[1.0f32; LANES]; 3];
        let mut t_min = [0.0f32; LANES];
        let mut t_max = [0.0f32; LANES];
        let mut active = 0;
        for (lane, ray) in rays.iter().enumerate() {
            if !ray.is_valid() {
                continue;
            }
            for a in 0..3 {
                o[a][lane] = ray.origin[a];
                d[a][lane] = ray.dir[a];
            }
            t_min[lane] = ray.t_min;
            t_max[lane] = ray.t_max;
            active |= 1 << lane;
        }
        let v = |a: [[f32; LANES]; 3]| V3x8 { x: F8::new(a[0]), y: F8::new(a[1]), z: F8::new(a[2]) };
        let dir = v(d);
        Ray8 {
            origin: v(o),
            dir,
            inv_dir: V3x8 { x: safe_recip(dir.x), y: safe_recip(dir.y), z: safe_recip(dir.z) },
            t_min: F8::new(t_min),
            t_max: F8::new(t_max),
            active,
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

//! The one place that knows the instruction set: 8-lane helpers over `wide::f32x8`.
//!
//! Everything here is plain IEEE arithmetic with the same operation order as the scalar kernels
//! (no fused multiply-add, no approximate reciprocals), so that the packet path reproduces the
//! scalar oracle bit for bit.

use wide::{f32x8, i32x8};

pub use wide::f32x4 as F4;
pub use wide::f32x8 as F8;
/// Four `f64` lanes, for the few terms that `f32` cannot hold (the sphere test near the surface).
pub use wide::f64x4 as D4;
pub use wide::i32x8 as I8;

/// The instruction sets the packet kernels are compiled for. Every build runs [`Isa::V3`]; the
/// same kernels are also compiled with AVX-512 enabled (32 vector registers and mask registers for
/// the same 8-wide arithmetic, so every lane's result is the same bit for bit), run where the CPU
/// has it and `RT_ISA=avx512` asks for it. Not the default: it has not been measured to pay
/// (docs/performance.md), and its code uses some 512-bit registers, which lower the clock of
/// some Xeons.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX2 and FMA (x86-64-v3): the portable path.
    V3,
    /// AVX-512 F, VL, BW and DQ (Skylake-SP, Ice Lake, Zen 4 and later).
    Avx512,
}

impl Isa {
    /// The instruction set the packet kernels run: [`Isa::Avx512`] when the environment variable
    /// `RT_ISA` is `avx512` and the CPU has it, else [`Isa::V3`]. Decided once.
    pub fn best() -> Isa {
        static BEST: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| {
            let asked = std::env::var("RT_ISA").is_ok_and(|v| v.eq_ignore_ascii_case("avx512"));
            if asked && Isa::Avx512.available() { Isa::Avx512 } else { Isa::V3 }
        })
    }

    /// Whether this CPU runs it.
    pub fn available(self) -> bool {
        match self {
            Isa::V3 => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                use std::arch::is_x86_feature_detected as has;
                has!("avx512f") && has!("avx512vl") && has!("avx512bw") && has!("avx512dq")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx512 => false,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::V3 => "x86-64-v3",
            Isa::Avx512 => "avx512",
        }
    }
}

/// Defines `$name` as `$body` compiled twice, for [`Isa::V3`] and with AVX-512 enabled, with an
/// extra first argument `isa: Isa` that picks one. `$body` must be `#[inline(always)]` so that
/// the whole kernel is compiled for each, and so must everything it calls on its hot path,
/// closures included (`#[inline(always)]` on the closure): a function left out of line is
/// compiled once, for x86-64-v3, and shared by both copies.
#[macro_export]
macro_rules! per_isa {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),*) $(-> $ret:ty)? => $body:path) => {
        $(#[$meta])*
        $vis fn $name(isa: $crate::simd::Isa, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq")]
            fn avx512($($arg: $ty),*) $(-> $ret)? {
                $body($($arg),*)
            }
            match isa {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `Isa::Avx512` is only chosen where `Isa::available` detected its features.
                $crate::simd::Isa::Avx512 if isa.available() => unsafe { avx512($($arg),*) },
                _ => $body($($arg),*),
            }
        }
    };
}

/// Rays per packet.
pub const LANES: usize = 8;

/// A lane mask as produced by comparisons: all ones (true) or all zeros per lane.
pub type M8 = f32x8;

/// Three f32x8 in SoA form: one vector per lane.
#[derive(Clone, Copy, Debug)]
pub struct V3x8 {
    pub x: F8,
    pub y: F8,
    pub z: F8,
}

impl V3x8 {
    #[inline(always)]
    pub fn splat(v: [f32; 3]) -> Self {
        V3x8 { x: F8::splat(v[0]), y: F8::splat(v[1]), z: F8::splat(v[2]) }
    }

    #[allow(clippy::should_implement_trait)] // a plain method, beside the other lane-wise helpers
    #[inline(always)]
    pub fn sub(self, o: Self) -> Self {
        V3x8 { x: self.x - o.x, y: self.y - o.y, z: self.z - o.z }
    }

    /// `x·x' + y·y' + z·z'`, summed left to right as the scalar `dot3`.
    #[inline(always)]
    pub fn dot(self, o: Self) -> F8 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The cross product in the component order of the scalar `cross3`.
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        V3x8 {
            x: self.y * o.z - self.z * o.y,
            y: self.z * o.x - self.x * o.z,
            z: self.x * o.y - self.y * o.x,
        }
    }
}

/// Lanes as a bit mask, lane 0 in bit 0.
#[inline(always)]
pub fn bits(m: M8) -> u32 {
    m.to_bitmask()
}

/// Bit `i` set where `a[i] != b`.
#[inline(always)]
pub fn ne4_bits(a: [u32; 4], b: u32) -> u32 {
    let eq = wide::i32x4::new(bytemuck::cast(a)).simd_eq(wide::i32x4::splat(b as i32));
    !bytemuck::cast::<_, F4>(eq).to_bitmask() & 0xf
}

/// The mask with lane `i` set where bit `i` of `bits` is set.
#[inline(always)]
pub fn mask_from_bits(bits: u32) -> M8 {
    let lanes = i32x8::new([1, 2, 4, 8, 16, 32, 64, 128]);
    let set = (lanes & i32x8::splat(bits as i32)).simd_eq(lanes);
    bytemuck::cast(set)
}

#[inline(always)]
pub fn select(m: M8, if_true: F8, if_false: F8) -> F8 {
    m.select(if_true, if_false)
}

#[inline(always)]
pub fn select_i(m: M8, if_true: I8, if_false: I8) -> I8 {
    m.select(if_true, if_false)
}

/// `a < b ? a : b` per lane (the x86 `minps` rule: the second operand wins on NaN).
#[inline(always)]
pub fn min(a: F8, b: F8) -> F8 {
    a.fast_min(b)
}

/// `a > b ? a : b` per lane.
#[inline(always)]
pub fn max(a: F8, b: F8) -> F8 {
    a.fast_max(b)
}

/// Eight colour channels to 8 bits, each as [`crate::image_io::to_u8`] does it: clamped to
/// [0, 1] (NaN to 0), times 255, truncated.
#[inline]
pub fn to_u8_lanes(c: [f32; 8]) -> [u8; 8] {
    // `max` puts 0 for NaN (its second operand wins); the clamped value times 255 fits an i32.
    let unit = min(max(F8::from(c), F8::ZERO), F8::ONE);
    (unit * F8::splat(255.0)).trunc_int().to_array().map(|v| v as u8)
}

#[inline(always)]
pub fn lt(a: F8, b: F8) -> M8 {
    a.simd_lt(b)
}

#[inline(always)]
pub fn gt(a: F8, b: F8) -> M8 {
    a.simd_gt(b)
}

#[inline(always)]
pub fn ge(a: F8, b: F8) -> M8 {
    a.simd_ge(b)
}

#[inline(always)]
pub fn le(a: F8, b: F8) -> M8 {
    a.simd_le(b)
}

#[inline(always)]
pub fn eq(a: F8, b: F8) -> M8 {
    a.simd_eq(b)
}

/// Signed 32-bit `a < b` per lane, as a float mask.
#[inline(always)]
pub fn lt_i(a: I8, b: I8) -> M8 {
    bytemuck::cast(a.simd_lt(b))
}

/// [`min`] over four lanes (one ray against the four children of a node).
#[inline(always)]
pub fn min4(a: F4, b: F4) -> F4 {
    a.fast_min(b)
}

/// [`max`] over four lanes.
#[inline(always)]
pub fn max4(a: F4, b: F4) -> F4 {
    a.fast_max(b)
}

/// Lanes of `a <= b`, as bits.
#[inline(always)]
pub fn le4_bits(a: F4, b: F4) -> u32 {
    a.simd_le(b).to_bitmask()
}

/// The scalar counterparts, with the same NaN rule as the vector ones.
#[inline(always)]
pub fn min1(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

#[inline(always)]
pub fn max1(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// One axis of a slab test: from the distances `t0` and `t1` to the box's min and max planes,
/// the entry and exit distances, in the operand order that lets a NaN (an origin on a plane of
/// an axis the ray runs along, [`safe_recip1`]) through as NaN, which the caller's
/// `max(entry, near)` and `min(exit, far)` then ignore.
#[inline(always)]
pub fn slab_axis1(t0: f32, t1: f32) -> (f32, f32) {
    (min1(t1, t0), max1(t0, t1))
}

/// [`slab_axis1`] over four lanes.
#[inline(always)]
pub fn slab_axis4(t0: F4, t1: F4) -> (F4, F4) {
    (min4(t1, t0), max4(t0, t1))
}

/// [`slab_axis1`] over eight lanes.
#[inline(always)]
pub fn slab_axis(t0: F8, t1: F8) -> (F8, F8) {
    (min(t1, t0), max(t0, t1))
}

/// The reciprocal a slab test multiplies by: `+∞` for `d = ±0` (a ray parallel to the axis, of
/// either sign), else `1 / d` with `|d|` raised to at least `f32::MIN_POSITIVE` (sign kept), so
/// that a subnormal gives a finite value.
///
/// With `+∞`, `(plane − o) · inv` is `±∞` off the plane and NaN for an origin exactly on it, a
/// ray that runs along the box's face. Every slab test takes each axis's entry and exit with
/// [`slab_axis1`] (or its vector forms), whose operand order passes such a NaN on, and folds
/// them in as the first operand of [`max1`]/[`min1`] (which return their second operand when
/// either is NaN), so the NaN leaves the interval as it was: the face is inside the closed box.
/// The per-octant form (`slab8_planes`) gets the same from folding each plane in first. A finite
/// stand-in for `1/0` made that distance `0` instead, and the box was culled for every `t > 0`
/// (tests/robustness.rs, `axis_parallel_rays_along_a_box_face_find_what_brute_force_finds`).
#[inline(always)]
pub fn safe_recip1(d: f32) -> f32 {
    if d == 0.0 { f32::INFINITY } else { 1.0 / d.abs().max(f32::MIN_POSITIVE).copysign(d) }
}

/// [`safe_recip1`] of each lane.
#[inline(always)]
pub fn safe_recip(d: F8) -> F8 {
    let sign = d & F8::splat(-0.0);
    let magnitude = d.abs().fast_max(F8::splat(f32::MIN_POSITIVE));
    select(eq(d, F8::ZERO), F8::splat(f32::INFINITY), F8::ONE / (magnitude | sign))
}

#[inline(always)]
pub fn dot3(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn cross3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
pub fn sub3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Hints that the cache line at `p` will be read soon (no effect on results).
#[inline(always)]
pub fn prefetch<T>(p: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing architecturally and `p` is a valid reference.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>((p as *const T).cast());
    }
}

//! The vocabulary below the stages, used by any of them and using none: floating-point error
//! bounds ([`float`]), the ray segment ([`ray`]), pixel rectangles ([`rect`]), safe file reading
//! ([`fs`]), file digests ([`hash`]) and what the build is ([`build`]), as pbrt-v4's `util/` holds
//! what its stages share.

pub mod build;
pub mod float;
pub mod fs;
pub mod hash;
pub mod pool;
pub mod ray;
pub mod rect;

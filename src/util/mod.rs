//! The vocabulary below the stages, used by any of them and using none: floating-point error
//! bounds ([`float`]), the ray segment ([`ray`]), pixel rectangles ([`rect`]), safe file reading
//! and writing ([`fs`]), file digests ([`hash`]), what the build is ([`build`]), the memory
//! budget ([`memory`]), the worker pool ([`pool`]) and the process's resident memory
//! ([`rss`]), as pbrt-v4's `util/` holds what its stages share.

pub mod build;
pub mod float;
pub mod fs;
pub mod hash;
pub mod memory;
pub mod pool;
pub mod ray;
pub mod rect;
pub mod rss;

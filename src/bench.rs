//! Benchmarks: placeholder until the packet engine lands.
use std::path::Path;
pub struct BenchOptions {
    pub threads: usize,
    pub repeats: usize,
    pub bvh: crate::compile::BvhQuality,
    pub embree: bool,
}
pub struct Report;
impl Report {
    pub fn json(&self) -> String {
        String::new()
    }
    pub fn table(&self) -> String {
        String::new()
    }
}
pub fn run(_scene: &Path, _o: &BenchOptions) -> Result<Report, crate::scene::SceneErrors> {
    Ok(Report)
}

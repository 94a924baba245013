//! What a benchmark reports: a table for people and JSON lines for scripts (docs/perf_table.py).

use super::rays::Kind;
use crate::compile::BvhQuality;
use std::fmt::Write as _;
use std::time::Duration;

/// One line of the report.
#[derive(Clone, Debug)]
pub struct Measurement {
    pub engine: &'static str,
    pub kind: Kind,
    pub rays: usize,
    pub threads: usize,
    pub best: f64,
    pub median: f64,
    /// Timed rounds the best and median are taken over ([`super::engine::Rounds`]).
    pub rounds: usize,
    /// Best and median Mrays/s on one thread, timed in the same rounds (`--scaling`).
    pub one_thread: Option<(f64, f64)>,
    /// Fraction of rays agreeing with the reference engine (Embree's single-ray path when
    /// measured, else rt's scalar path), counting shared-edge ties as agreement.
    pub agreement: Option<f64>,
    /// The same without the allowance for ties.
    pub strict_agreement: Option<f64>,
    /// Against Embree's faster 8-wide flag, when measured (the mode paired with rt's test).
    pub embree8_ratio: Option<f64>,
    /// Against Embree's faster 16-wide flag in the paired mode, when measured.
    pub embree16_ratio: Option<f64>,
    /// Against the faster 8-wide and 16-wide flags of Embree's other mode (`embree-default-*`
    /// when rt is watertight, `embree-robust-*` when not), when measured.
    pub other8_ratio: Option<f64>,
    pub other16_ratio: Option<f64>,
}

impl Measurement {
    /// Speed-up over one thread, best over best and median over median (`--scaling`).
    pub fn scaling(&self) -> Option<(f64, f64)> {
        self.one_thread.map(|(best, median)| (self.best / best, self.median / median))
    }
}

/// A whole benchmark report.
pub struct Report {
    pub scene: String,
    pub triangles: usize,
    pub spheres: usize,
    pub objects: usize,
    pub object_culling: bool,
    pub threads: usize,
    pub bvh: BvhQuality,
    /// rt's BVH build (obvhs and flattening), without the rest of compile.
    pub bvh_build: Duration,
    /// Embree's high-quality BVH build over the same primitives, when measured.
    pub embree_build: Option<Duration>,
    /// Embree's medium-quality build over the same primitives (timed, not traced).
    pub embree_medium_build: Option<Duration>,
    /// Bytes of the arrays the traversal reads, per primitive (triangles and spheres).
    pub bytes_per_primitive: f64,
    pub notes: Vec<String>,
    pub lines: Vec<Measurement>,
}

/// What the rays of a benchmark are, printed above its table (`rt bench --help` says the same).
pub const FIRST_BOUNCE: &str = "rays of the first bounce only: primary (one per pixel centre), shadow (each primary \
     hit to each light, an area light's centre), reflection (one mirror ray per primary hit); no deeper \
     bounces, area-light samples or --spp";

/// `1 sphere`, `2 spheres`.
fn counted(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

pub(crate) fn mrays(rays: usize, t: Duration) -> f64 {
    rays as f64 / t.as_secs_f64().max(1e-12) / 1e6
}

/// Best and median Mrays/s of a list of times.
pub(crate) fn best_median(rays: usize, mut times: Vec<Duration>) -> (f64, f64) {
    times.sort();
    (mrays(rays, times[0]), mrays(rays, times[times.len() / 2]))
}

impl Report {
    /// A table for people.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{}: {}, {}, {} (culling {}); BVH ({:?}) {:.1} ms, {:.1} bytes per primitive; {} thread{}",
            self.scene,
            counted(self.triangles, "triangle"),
            counted(self.spheres, "sphere"),
            counted(self.objects, "object"),
            if self.object_culling { "on" } else { "off" },
            self.bvh,
            self.bvh_build.as_secs_f64() * 1e3,
            self.bytes_per_primitive,
            self.threads,
            if self.threads == 1 { "" } else { "s" }
        );
        for n in &self.notes {
            let _ = writeln!(s, "  {n}");
        }
        let _ = writeln!(s, "  {FIRST_BOUNCE}");
        // The ratio columns to Embree, only those measured (none without --embree).
        #[allow(clippy::type_complexity)] // a table of labelled accessors, read once
        let ratios: [(&str, fn(&Measurement) -> Option<f64>); 4] = [
            ("vs e8", |m| m.embree8_ratio),
            ("vs e16", |m| m.embree16_ratio),
            ("vs o8", |m| m.other8_ratio),
            ("vs o16", |m| m.other16_ratio),
        ];
        let mut ratios: Vec<_> =
            ratios.into_iter().filter(|(_, r)| self.lines.iter().any(|m| r(m).is_some())).collect();
        if self.lines.iter().any(|m| m.one_thread.is_some()) {
            ratios.push(("vs 1T", |m| m.scaling().map(|(best, _)| best)));
        }
        let _ = write!(
            s,
            "{:<11} {:>8}  {:<28} {:>10} {:>10} {:>6} {:>9}",
            "kind", "rays", "engine", "best Mr/s", "median", "rounds", "vs scalar"
        );
        for (title, _) in &ratios {
            let _ = write!(s, " {title:>8}");
        }
        let _ = writeln!(s, " {:>10}", "agreement");
        for m in &self.lines {
            let scalar = self
                .lines
                .iter()
                .find(|o| o.kind == m.kind && o.engine == "rt-scalar")
                .map_or(f64::NAN, |o| m.best / o.best);
            let agree = m.agreement.map_or("".to_string(), |a| format!("{:.4}%", 100.0 * a));
            let _ = write!(
                s,
                "{:<11} {:>8}  {:<28} {:>10.2} {:>10.2} {:>6} {:>8.2}x",
                m.kind.name(),
                m.rays,
                m.engine,
                m.best,
                m.median,
                m.rounds,
                scalar,
            );
            for (_, ratio) in &ratios {
                let _ = write!(s, " {:>8}", ratio(m).map_or("".to_string(), |r| format!("{r:.2}x")));
            }
            let _ = writeln!(s, " {agree:>10}");
        }
        s
    }

    /// One JSON object per line, one line per measurement.
    pub fn json(&self) -> String {
        let mut s = String::new();
        for m in &self.lines {
            let line = JsonLine {
                scene: &self.scene,
                engine: m.engine,
                kind: m.kind.name(),
                rays: m.rays,
                threads: m.threads,
                mrays_per_s: m.best,
                median_mrays_per_s: m.median,
                rounds: m.rounds,
                bvh: format!("{:?}", self.bvh),
                bvh_build_ms: self.bvh_build.as_secs_f64() * 1e3,
                bytes_per_primitive: self.bytes_per_primitive,
                embree_bvh_build_ms: self.embree_build.map(|b| b.as_secs_f64() * 1e3),
                embree_medium_bvh_build_ms: self.embree_medium_build.map(|b| b.as_secs_f64() * 1e3),
                embree8_ratio: m.embree8_ratio,
                embree16_ratio: m.embree16_ratio,
                other8_ratio: m.other8_ratio,
                other16_ratio: m.other16_ratio,
                one_thread_mrays_per_s: m.one_thread.map(|(best, _)| best),
                one_thread_median_mrays_per_s: m.one_thread.map(|(_, median)| median),
                scaling: m.scaling().map(|(best, _)| best),
                median_scaling: m.scaling().map(|(_, median)| median),
                agreement: m.agreement,
                strict_agreement: m.strict_agreement,
            };
            s += &serde_json::to_string(&line).expect("a report line serialises");
            s.push('\n');
        }
        s
    }
}

/// One line of [`Report::json`].
#[derive(serde::Serialize)]
struct JsonLine<'a> {
    scene: &'a str,
    engine: &'a str,
    kind: &'a str,
    rays: usize,
    threads: usize,
    mrays_per_s: f64,
    median_mrays_per_s: f64,
    rounds: usize,
    bvh: String,
    bvh_build_ms: f64,
    bytes_per_primitive: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    embree_bvh_build_ms: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    embree_medium_bvh_build_ms: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    embree8_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    embree16_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    other8_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    other16_ratio: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    one_thread_mrays_per_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    one_thread_median_mrays_per_s: Option<f64>,
    /// Best on `threads` over best on one thread (`--scaling`).
    #[serde(skip_serializing_if = "Option::is_none")]
    scaling: Option<f64>,
    /// Median over median.
    #[serde(skip_serializing_if = "Option::is_none")]
    median_scaling: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    agreement: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    strict_agreement: Option<f64>,
}

/// Adds the summary lines of Embree's engines, when measured, and sets rt's ratios against them:
/// `embree-8` is Embree's 8-wide path with the faster of its two context flags; likewise
/// `embree-16` and the other mode's `embree-default-8` (or `embree-robust-8`) and `-16`.
pub(crate) fn add_embree_summaries(measured: &mut Vec<Measurement>) {
    #[allow(clippy::type_complexity)] // a table of labelled accessors, read once
    let summaries: [(&str, &'static str, fn(&mut Measurement) -> &mut Option<f64>); 6] = [
        ("embree-8-", "embree-8", |m| &mut m.embree8_ratio),
        ("embree-16-", "embree-16", |m| &mut m.embree16_ratio),
        ("embree-default-8-", "embree-default-8", |m| &mut m.other8_ratio),
        ("embree-default-16-", "embree-default-16", |m| &mut m.other16_ratio),
        ("embree-robust-8-", "embree-robust-8", |m| &mut m.other8_ratio),
        ("embree-robust-16-", "embree-robust-16", |m| &mut m.other16_ratio),
    ];
    for (prefix, name, ratio) in summaries {
        let best = measured
            .iter()
            .filter(|m| m.engine.starts_with(prefix))
            .max_by(|a, b| a.best.total_cmp(&b.best))
            .cloned();
        if let Some(e) = best {
            for m in measured.iter_mut().filter(|m| m.engine.starts_with("rt-")) {
                *ratio(m) = Some(m.best / e.best);
            }
            measured.push(Measurement { engine: name, ..e });
        }
    }
}

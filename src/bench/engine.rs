//! The engines a benchmark runs, behind one interface ([`TileTracer`]), and the timed run of one
//! engine over a ray set on the pinned worker pool.

use super::agreement::Answer;
use super::rays::{Kind, RaySet};
use crate::compile::CompiledScene;
use crate::simd::Isa;
use crate::trace::Ray;
use crate::trace::stream::{Engine, Packing, Packings, Tracer};
use crate::util::pool::run_pinned_timed;
use std::time::Duration;

/// The engines a benchmark can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchEngine {
    /// rt's packet engine with one packing for every kind.
    RtPacket(Packing),
    /// rt's packet engine with its default packings and the AVX-512 kernels, measured beside the
    /// default (x86-64-v3) ones where the CPU has AVX-512.
    RtPacketAvx512,
    RtScalar,
    /// Embree `rtcIntersect1` / `rtcOccluded1`.
    Embree1,
    /// Embree `rtcIntersect8` / `rtcOccluded8` on rt's packets, with the coherent flag or not.
    Embree8 {
        coherent: bool,
    },
    /// Embree `rtcIntersect16` / `rtcOccluded16` on two of rt's packets at a time.
    Embree16 {
        coherent: bool,
    },
    /// [`BenchEngine::Embree8`] or [`BenchEngine::Embree16`] (`wide`) on the scene built in the
    /// other mode than the one rt's test pairs with: Embree's default mode when rt is watertight,
    /// its robust mode when rt runs Möller–Trumbore.
    EmbreeOther {
        wide: u8,
        coherent: bool,
        robust: bool,
    },
}

impl BenchEngine {
    /// The engine's name in reports; the packet engine with the packing a render uses for `kind`
    /// is plain `rt-packet`.
    pub fn name(self, kind: Kind) -> &'static str {
        let default = Packings::default();
        let rendered = match kind {
            Kind::Primary => default.primary,
            Kind::Shadow => default.shadow,
            Kind::Reflection => default.reflection,
        };
        match self {
            BenchEngine::RtPacket(p) if p == rendered => "rt-packet",
            BenchEngine::RtPacket(Packing::Group) => "rt-packet-group",
            BenchEngine::RtPacket(Packing::Sorted) => "rt-packet-sorted",
            BenchEngine::RtPacket(Packing::Plain) => "rt-packet-plain",
            BenchEngine::RtPacket(Packing::Unpacked) => "rt-unpacked",
            BenchEngine::RtPacketAvx512 => "rt-packet-avx512",
            BenchEngine::RtScalar => "rt-scalar",
            BenchEngine::Embree1 => "embree-1",
            BenchEngine::Embree8 { coherent: true } => "embree-8-coherent",
            BenchEngine::Embree8 { coherent: false } => "embree-8-incoherent",
            BenchEngine::Embree16 { coherent: true } => "embree-16-coherent",
            BenchEngine::Embree16 { coherent: false } => "embree-16-incoherent",
            BenchEngine::EmbreeOther { wide, coherent, robust } => match (wide, coherent, robust) {
                (8, true, false) => "embree-default-8-coherent",
                (8, false, false) => "embree-default-8-incoherent",
                (8, true, true) => "embree-robust-8-coherent",
                (8, false, true) => "embree-robust-8-incoherent",
                (_, true, false) => "embree-default-16-coherent",
                (_, false, false) => "embree-default-16-incoherent",
                (_, true, true) => "embree-robust-16-coherent",
                (_, false, true) => "embree-robust-16-incoherent",
            },
        }
    }
}

/// Traces one tile's rays with one engine.
pub trait TileTracer: Sync {
    /// The answers for `rays` into `out` (cleared first).
    fn trace(&self, kind: Kind, rays: &[Ray], out: &mut Vec<Answer>) {
        self.worker()(kind, rays, Some(out))
    }

    /// The tracer of one worker thread, which keeps its buffers from tile to tile. It converts
    /// its results to answers only when given somewhere to put them: timed runs measure the
    /// tracing, not the bench's bookkeeping.
    fn worker(&self) -> Box<Worker<'_>>;
}

/// A worker's tracer: traces one tile, and writes the answers when given a buffer.
pub type Worker<'a> = dyn FnMut(Kind, &[Ray], Option<&mut Vec<Answer>>) + 'a;

/// The engines of one run, each with its tracer, in the order they are measured and reported.
pub type Engines<'a> = Vec<(BenchEngine, Box<dyn TileTracer + 'a>)>;

/// rt's engines: the packet engine with each packing, the scalar oracle, and the packet engine
/// with the AVX-512 kernels beside the default ones, in the same run, where the CPU has them.
pub fn rt_engines(scene: &CompiledScene) -> Engines<'_> {
    let rt = |engine, packing| -> Box<dyn TileTracer + '_> {
        Box::new(RtTracer { scene, engine, packing, isa: None })
    };
    let mut engines: Engines<'_> = vec![
        (BenchEngine::RtPacket(Packing::Group), rt(Engine::Packet, Packing::Group)),
        (BenchEngine::RtPacket(Packing::Sorted), rt(Engine::Packet, Packing::Sorted)),
        (BenchEngine::RtPacket(Packing::Plain), rt(Engine::Packet, Packing::Plain)),
        (BenchEngine::RtPacket(Packing::Unpacked), rt(Engine::Packet, Packing::Unpacked)),
        (BenchEngine::RtScalar, rt(Engine::Scalar, Packing::Plain)),
    ];
    if Isa::Avx512.available() && Isa::best() != Isa::Avx512 {
        let tracer =
            RtTracer { scene, engine: Engine::Packet, packing: Packing::Group, isa: Some(Isa::Avx512) };
        engines.push((BenchEngine::RtPacketAvx512, Box::new(tracer)));
    }
    engines
}

/// rt as a bench engine.
pub struct RtTracer<'a> {
    pub scene: &'a CompiledScene,
    pub engine: Engine,
    pub packing: Packing,
    /// The packet kernels' instruction set; `None`: [`Isa::best`].
    pub isa: Option<Isa>,
}

impl TileTracer for RtTracer<'_> {
    fn worker(&self) -> Box<Worker<'_>> {
        // One tracer and one result buffer per worker, reused from tile to tile as in a render.
        let mut tracer = Tracer::new(self.scene, self.engine);
        if let Some(isa) = self.isa {
            tracer.isa = isa;
        }
        let (mut hits, mut blocked) = (Vec::new(), Vec::new());
        Box::new(move |kind, rays, out| {
            if kind.any_hit() {
                tracer.occluded(rays, self.packing, &mut blocked);
                if let Some(out) = out {
                    out.clear();
                    out.extend(blocked.iter().map(|&b| Answer::blocked(b)));
                }
            } else {
                tracer.intersect(rays, self.packing, &mut hits);
                if let Some(out) = out {
                    out.clear();
                    out.extend(hits.iter().map(Answer::from_hit));
                }
            }
        })
    }
}

/// Times `tracer` over every tile of `set` on `threads` pinned threads; returns the time from all
/// workers ready to the last tile traced ([`run_pinned_timed`]) and,
/// when `keep`, the answers in tile order; fails only when a thread cannot be started.
pub fn run_once(
    tracer: &dyn TileTracer,
    set: &RaySet,
    threads: usize,
    keep: bool,
) -> std::io::Result<(Duration, Vec<Vec<Answer>>)> {
    let (time, answers) = run_pinned_timed(
        threads,
        set.tiles.len(),
        |_| tracer.worker(),
        |trace, t| {
            if keep {
                let mut out = Vec::new();
                trace(set.kind, &set.tiles[t], Some(&mut out));
                Some(out)
            } else {
                trace(set.kind, &set.tiles[t], None);
                Some(Vec::new())
            }
        },
    )?;
    let answers = if keep {
        answers.into_iter().map(|a| a.expect("every tile is traced")).collect()
    } else {
        Vec::new()
    };
    Ok((time, answers))
}

/// How many timed rounds a measurement runs, every engine once per round: at least `least`, and
/// on until the rounds have taken `seconds` in all (at most [`MAX_ROUNDS`]), so that by default
/// a ray set that traces in milliseconds still gets enough rounds for its best to land in the
/// machine's quiet moments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rounds {
    pub least: usize,
    pub seconds: f64,
}

impl Rounds {
    /// Exactly `n` rounds (`--repeats`).
    pub const fn exactly(n: usize) -> Rounds {
        Rounds { least: n, seconds: 0.0 }
    }
}

/// The default rounds of `rt bench`: at least 5, for at least 4 s of timing per ray kind.
/// scene7's primary rays (about 0.3 s a round for every engine with Embree's, by their rates)
/// then get a dozen rounds or so; in a slow spell of the 2-core machine, 5 rounds gave
/// rt-packet 20.9 Mrays/s and 20 gave it 36.2 (docs/performance-log.md, "Rounds by time").
pub const DEFAULT_ROUNDS: Rounds = Rounds { least: 5, seconds: 4.0 };

/// The most rounds a measurement by time ([`Rounds::seconds`]) runs.
pub const MAX_ROUNDS: usize = 1000;

/// The times of every engine over `set` on each of `thread_counts` (answers not kept), one run
/// each per round, the engines and thread counts alternating within each round, and each round
/// starting one engine later than the one before, so that drift on a shared machine (even drift
/// in step with the rounds) affects all alike; by engine, then thread count, then round.
pub fn time_engines(
    engines: &Engines<'_>,
    set: &RaySet,
    thread_counts: &[usize],
    rounds: Rounds,
) -> std::io::Result<Vec<Vec<Vec<Duration>>>> {
    let Rounds { least, seconds } = rounds;
    let mut times = vec![vec![Vec::with_capacity(least.min(MAX_ROUNDS)); thread_counts.len()]; engines.len()];
    let start = std::time::Instant::now();
    let mut round = 0;
    while round < least || (round < MAX_ROUNDS && start.elapsed().as_secs_f64() < seconds) {
        for j in 0..engines.len() {
            let i = (j + round) % engines.len();
            for (k, &threads) in thread_counts.iter().enumerate() {
                times[i][k].push(run_once(engines[i].1.as_ref(), set, threads, false)?.0);
            }
        }
        round += 1;
    }
    Ok(times)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// An engine that only notes, each time a run starts its worker, which engine it is.
    struct Noting<'a> {
        id: usize,
        log: &'a Mutex<Vec<usize>>,
    }

    impl TileTracer for Noting<'_> {
        fn worker(&self) -> Box<Worker<'_>> {
            self.log.lock().unwrap().push(self.id);
            Box::new(|_, _, _| {})
        }
    }

    fn engines(log: &Mutex<Vec<usize>>) -> Engines<'_> {
        (0..3)
            .map(|id| (BenchEngine::RtScalar, Box::new(Noting { id, log }) as Box<dyn TileTracer>))
            .collect()
    }

    /// Each round runs every engine once, starting one engine later than the round before.
    #[test]
    fn rounds_rotate_the_engines() {
        let log = Mutex::new(Vec::new());
        let set = RaySet { kind: Kind::Primary, tiles: vec![Vec::new()] };
        let times = time_engines(&engines(&log), &set, &[1], Rounds::exactly(4)).unwrap();
        assert!(times.iter().all(|by_threads| by_threads[0].len() == 4));
        assert_eq!(*log.lock().unwrap(), [0, 1, 2, 1, 2, 0, 2, 0, 1, 0, 1, 2]);
    }

    /// Rounds by time run their least, then go on until the time is up.
    #[test]
    fn rounds_by_time_go_on_until_the_time_is_up() {
        let log = Mutex::new(Vec::new());
        let set = RaySet { kind: Kind::Primary, tiles: vec![Vec::new()] };
        let start = std::time::Instant::now();
        let rounds = Rounds { least: 2, seconds: 0.05 };
        let times = time_engines(&engines(&log), &set, &[1], rounds).unwrap();
        let n = times[0][0].len();
        assert!(start.elapsed().as_secs_f64() >= 0.05 || n == MAX_ROUNDS, "{n} rounds");
        assert!(n > 2 && times.iter().all(|t| t[0].len() == n), "{n} rounds");
        let quick = time_engines(&engines(&log), &set, &[1], Rounds { least: 3, seconds: 0.0 });
        assert!(quick.unwrap().iter().all(|t| t[0].len() == 3));
    }
}

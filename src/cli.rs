//! The command line: `rt [OPTIONS] SCENE` renders; `rt bench` measures the tracers.

use clap::{Args, Parser, Subcommand};
use rt::compile::BvhQuality;
use rt::trace::stream::{Engine, Packing, Packings};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "rt",
    version,
    about = "A packet ray tracer for the .test scene format",
    args_conflicts_with_subcommands = true,
    after_help = "Examples:\n  rt --threads 2 scenes/spheres.test\n  rt -o out.png scene.test\n  rt bench --json scenes/scene7.test"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub render: RenderArgs,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Trace each ray kind of a scene with each engine and report Mrays/s.
    Bench(BenchArgs),
}

/// Options shared by rendering and benchmarking.
#[derive(Args, Debug, Clone)]
pub struct TraceArgs {
    /// Worker threads (default: one per core).
    #[arg(long, short = 't')]
    pub threads: Option<usize>,
    /// BVH build preset of obvhs.
    #[arg(long, value_enum, default_value_t = BvhQuality::Medium)]
    pub bvh: BvhQuality,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The scene file.
    pub scene: Option<PathBuf>,
    /// Write the image here instead of the scene's `output` (.png or .ppm).
    #[arg(long, short = 'o')]
    pub output: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Tracer: the packet engine or the scalar oracle.
    #[arg(long, value_enum, default_value_t = Engine::Packet)]
    pub engine: Engine,
    /// Packing of primary rays in the packet engine.
    #[arg(long, value_enum, default_value_t = Packings::default().primary)]
    pub primary_packing: Packing,
    /// Packing of shadow rays in the packet engine.
    #[arg(long, value_enum, default_value_t = Packings::default().shadow)]
    pub shadow_packing: Packing,
    /// Packing of reflection rays in the packet engine.
    #[arg(long, value_enum, default_value_t = Packings::default().reflection)]
    pub reflection_packing: Packing,
    /// Shadow samples per area light (overrides the scene's `areasamples`; default 16).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub area_samples: Option<u32>,
    #[command(flatten)]
    pub trace: TraceArgs,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The scene file.
    #[arg(required_unless_present = "mesh")]
    pub scene: Option<PathBuf>,
    /// Benchmark a generated mesh of about this many triangles instead of a scene file.
    #[arg(long, value_name = "TRIANGLES", conflicts_with = "scene")]
    pub mesh: Option<usize>,
    /// Print one JSON object per line instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Timed repeats of each measurement (best and median are reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Also trace the rays through Embree (needs the `embree` feature).
    #[arg(long)]
    pub embree: bool,
    /// Write every ray on which an engine disagrees with the reference (Embree's single-ray
    /// path with --embree, else rt's scalar path) to this file.
    #[arg(long, value_name = "FILE")]
    pub dump: Option<PathBuf>,
    #[command(flatten)]
    pub trace: TraceArgs,
}

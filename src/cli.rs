//! The command line: `rt [OPTIONS] SCENE` renders; `rt bench` measures the tracers.

use clap::{Args, Parser, Subcommand, ValueEnum};
use rt::trace::stream::Packings;
use std::path::PathBuf;

/// A command-line mirror of a library enum: the library stays free of clap, and each variant
/// converts both ways (the library's defaults become the command line's).
macro_rules! value_enum {
    ($(#[$meta:meta])* $name:ident => $lib:path { $($(#[$vmeta:meta])* $variant:ident),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
        pub enum $name {
            $($(#[$vmeta])* $variant),+
        }

        impl From<$name> for $lib {
            fn from(v: $name) -> $lib {
                match v {
                    $($name::$variant => <$lib>::$variant),+
                }
            }
        }

        impl From<$lib> for $name {
            fn from(v: $lib) -> $name {
                match v {
                    $(<$lib>::$variant => $name::$variant),+
                }
            }
        }
    };
}

value_enum!(
    /// `--bvh`: the obvhs build preset.
    BvhArg => rt::compile::BvhQuality {
        /// Picked from the rays the render will trace per primitive (`rt bench`: medium).
        Auto,
        Fastest,
        VeryFast,
        Fast,
        Medium,
        Slow,
        VerySlow,
    }
);

value_enum!(
    /// `--instancing`: which `model` lines share their mesh's tree.
    InstancingArg => rt::compile::Instancing {
        /// Every `model` line flattened into render-space triangles (one-level tree).
        Off,
        /// Meshes placed by two or more `model` lines are built once and instanced.
        Auto,
        /// Every `model` line is an instance of its mesh.
        On,
    }
);

value_enum!(
    /// `--intersection`: the ray–triangle test.
    IntersectionArg => rt::compile::Intersection {
        /// Woop, Benthin and Wald (JCGT 2013): no ray passes between triangles that share an edge.
        Watertight,
        /// Möller–Trumbore (JGT 1997): fewer operations, not watertight.
        #[value(alias = "mt")]
        MollerTrumbore,
    }
);

value_enum!(
    /// `--area-sampling`: how an area light's samples are spent.
    AreaSamplingArg => rt::compile::AreaSampling {
        /// Every sample traced at every hit.
        Fixed,
        /// About √N samples first (one per row and column of the pattern), the rest traced only
        /// where their shadow rays disagree (a penumbra), elsewhere given their visibility.
        Adaptive,
    }
);

value_enum!(
    /// `--engine`: which tracer runs the rays.
    EngineArg => rt::trace::stream::Engine {
        /// One ray at a time: the oracle.
        Scalar,
        /// Eight-ray packets.
        Packet,
        /// The scalar path in double precision on double-precision geometry: the reference
        /// that measures the error of `f32` (1.3 to 2.7 times the scalar engine's time).
        Reference,
    }
);

value_enum!(
    /// `--*-packing`: how the packet engine packs a stream.
    PackingArg => rt::trace::stream::Packing {
        /// Packets of eight consecutive rays, 64 packets traversed together.
        Group,
        /// The stream sorted by direction octant and origin, then packed in eights.
        Sorted,
        /// Packets of eight consecutive rays, each traversed alone.
        Plain,
        /// No packets: each ray alone through the 4-wide BVH (on big scenes, eight rays walked
        /// in turn).
        #[value(alias = "single")]
        Unpacked,
    }
);

#[derive(Parser, Debug)]
#[command(
    name = "rt",
    version = rt::util::build::LONG_VERSION,
    about = "A packet ray tracer for the .test scene format",
    args_conflicts_with_subcommands = true,
    after_help = "Examples:\n  rt --threads 2 scenes/spheres.test\n  rt -o out.png scene.test\n  rt --quiet --stats-json stats.json scene.test\n  rt --area-samples 64 scenes/chess.test\n  rt --tile 2/4 scene.test      # band 2 of 4 -> scene.part-2-of-4.png\n  rt --crop 0 0 320 240 scene.test\n  rt merge -o scene.png scene.part-*-of-4.png\n  rt diff a.png reference.png --heatmap err.png\n  rt diff a.png reference.png --max-share-over 16:0.5   # exit 1 past the limit\n  rt --all-cameras --spp 4 scene.test   # scene.camera-N.png, antialiased\n  rt --scale 0.25 -o preview.exr scene.test\n  rt completions bash > rt.bash\n  rt bench --json tests/conformance/scenes/scene7.test\n  rt bench --threads 2 --scaling scene.test   # the speed-up over one thread, timed in the same run\n  rt --engine scalar --bvh fast scene.test\n  rt --engine reference -o f64.png scene.test   # traced in f64: rt diff shows the error of f32\n  rt --primary-packing plain --shadow-packing sorted --reflection-packing unpacked scene.test\n  rt --object-culling --intersection moller-trumbore scene.test\n\nA progress bar is drawn on standard error when it is a terminal (not with --quiet).\nCtrl-C stops a render and leaves the old image untouched (exit status 130)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub render: RenderArgs,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Trace each ray kind of a scene with each engine and report Mrays/s. The rays are those of
    /// the first bounce only: primary rays (one per pixel centre), shadow rays (from each primary
    /// hit to each light, an area light's centre) and reflection rays (one mirror ray from each primary hit); deeper
    /// bounces, area-light samples and --spp are not part of it.
    Bench(BenchArgs),
    /// Assemble partial images (from --tile or --crop) into the full image.
    Merge(MergeArgs),
    /// Compare image A with reference B: RMSE, PSNR, relative MSE, share of pixels over a threshold.
    /// Reads PNG, PPM, JPEG, EXR and PFM (a float image as its 8-bit image, as rt writes PNG).
    /// With --max-rmse, --max-share-over or --min-psnr: exit status 1 when a limit is exceeded,
    /// 0 otherwise; 2 for usage and I/O errors.
    Diff(DiffArgs),
    /// Print a shell completion script for rt, generated from its options
    /// (e.g. `rt completions bash > ~/.local/share/bash-completion/completions/rt`).
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print rt's man page (roff), generated from its options (e.g. `rt man > rt.1; man ./rt.1`).
    Man,
}

#[derive(Args, Debug)]
pub struct DiffArgs {
    /// The image to judge.
    pub a: PathBuf,
    /// The reference image.
    pub b: PathBuf,
    /// Write an error heatmap here (black = equal, white = 4 × threshold or more); the extension
    /// picks the format, as for renders.
    #[arg(long, value_name = "FILE")]
    pub heatmap: Option<PathBuf>,
    /// Channel difference (8-bit units) above which a pixel counts as differing.
    #[arg(long, default_value_t = 8)]
    pub threshold: u8,
    /// Memory budget, e.g. 512M or 4G (default: half of physical memory, at most half of
    /// `ulimit -v`): each image's size is checked against it from its header, before decoding.
    #[arg(long, value_name = "SIZE", value_parser = rt::util::memory::parse_size)]
    pub max_memory: Option<u64>,
    /// Exit with status 1 if the RMSE (8-bit units) is above this.
    #[arg(long, value_name = "RMSE", value_parser = parse_non_negative)]
    pub max_rmse: Option<f64>,
    /// Exit with status 1 if more than P percent of pixels differ by more than T (8-bit units) in
    /// some channel; may be given several times.
    #[arg(long, value_name = "T:P", value_parser = parse_share_over)]
    pub max_share_over: Vec<(u8, f64)>,
    /// Exit with status 1 if the PSNR (dB) is below this.
    #[arg(long, value_name = "DB", value_parser = parse_non_negative)]
    pub min_psnr: Option<f64>,
    /// Print the measures and the gates as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn parse_non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v >= 0.0 && v.is_finite() => Ok(v),
        _ => Err(format!("expected a non-negative number, found `{s}`")),
    }
}

/// `T:P`: channel threshold T (0 to 255), share P in percent (0 to 100).
fn parse_share_over(s: &str) -> Result<(u8, f64), String> {
    let (t, p) = s.split_once(':').ok_or("expected T:P, e.g. 16:0.5 (threshold 16, at most 0.5%)")?;
    let t: u8 =
        t.trim().parse().map_err(|_| format!("threshold `{t}` is not a whole number from 0 to 255"))?;
    let p = parse_non_negative(p.trim().trim_end_matches('%'))?;
    if p > 100.0 {
        return Err(format!("P is a percentage from 0 to 100, found {p}"));
    }
    Ok((t, p))
}

/// Options shared by rendering and benchmarking.
#[derive(Args, Debug, Clone)]
pub struct TraceArgs {
    /// Worker threads, 1 or more (default: one per core; more than 256 run as 256).
    #[arg(long, short = 't', value_parser = parse_at_least_one)]
    pub threads: Option<usize>,
    /// BVH build preset of obvhs; auto picks very-fast, fast or medium from the rays the render
    /// will trace per primitive (docs/performance.md), and medium for `rt bench`.
    #[arg(long, value_enum, default_value_t = BvhArg::from(rt::compile::BvhQuality::default()))]
    pub bvh: BvhArg,
    /// Test packets against each object's bounding sphere and skip the leaves of objects they
    /// miss (flattened scenes of 2 to 64 objects), and with --instancing each ray against an
    /// instance's bounding sphere before its mesh (docs/performance.md for what they gain).
    #[arg(long)]
    pub object_culling: bool,
    /// Build each `model` mesh once and place it as instances (a two-level tree): less memory
    /// and build time for meshes used many times, slower tracing; the image is the same
    /// (docs/performance-log.md, "Instancing").
    #[arg(long, value_enum, default_value_t = InstancingArg::from(rt::compile::Instancing::default()))]
    pub instancing: InstancingArg,
    /// Ray–triangle test: watertight (Woop, Benthin and Wald 2013) or Möller–Trumbore.
    #[arg(long, value_enum, default_value_t = IntersectionArg::from(rt::compile::Intersection::default()))]
    pub intersection: IntersectionArg,
    /// Memory budget for what grows with the input (image, primitives, meshes, textures), e.g.
    /// 512M or 4G (default: half of physical memory, at most half of `ulimit -v`).
    #[arg(long, value_name = "SIZE", value_parser = rt::util::memory::parse_size)]
    pub max_memory: Option<u64>,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The scene files: each is rendered in turn, one summary line per image.
    #[arg(value_name = "SCENE")]
    pub scenes: Vec<PathBuf>,
    /// Write the image here instead of the scene's `output`: .png or .ppm (8-bit, the course's
    /// truncation), .exr or .pfm (linear 32-bit float, unclamped).
    #[arg(long, short = 'o')]
    pub output: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Tracer: the packet engine, the scalar oracle, or the scalar path in f64 (reference).
    #[arg(long, value_enum, default_value_t = EngineArg::Packet)]
    pub engine: EngineArg,
    /// Packing of primary rays in the packet engine.
    #[arg(long, value_enum, default_value_t = PackingArg::from(Packings::default().primary))]
    pub primary_packing: PackingArg,
    /// Packing of shadow rays in the packet engine.
    #[arg(long, value_enum, default_value_t = PackingArg::from(Packings::default().shadow))]
    pub shadow_packing: PackingArg,
    /// Packing of reflection rays in the packet engine.
    #[arg(long, value_enum, default_value_t = PackingArg::from(Packings::default().reflection))]
    pub reflection_packing: PackingArg,
    /// Shadow samples per area light (overrides the scene's `areasamples`; default 16).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub area_samples: Option<u32>,
    /// How those samples are spent: fixed (all traced everywhere) or adaptive (a pilot of about
    /// √N, the rest traced only in penumbrae); docs/accuracy.md has the trade.
    #[arg(long, value_enum, default_value_t = AreaSamplingArg::from(rt::compile::AreaSampling::default()))]
    pub area_sampling: AreaSamplingArg,
    /// Samples per pixel, stratified (correlated multi-jittered per pixel) and the same for every
    /// thread count and engine; 1 (the default) traces through pixel centres, the course's image.
    /// Area lights take their samples per pixel sample.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub spp: u32,
    /// Render a preview at F times the scene's size (each side rounded), same field of view; tiles,
    /// crops and merge work on the scaled image.
    #[arg(long, value_name = "F", value_parser = parse_scale, conflicts_with = "size")]
    pub scale: Option<f64>,
    /// Render at W×H pixels instead of the scene's size, same vertical field of view.
    #[arg(long, num_args = 2, value_names = ["W", "H"], value_parser = clap::value_parser!(u32).range(1..))]
    pub size: Option<Vec<u32>>,
    /// Render only horizontal band K of N (1-based) into a partial PNG for `rt merge`
    /// (default name: the output's stem + `.part-K-of-N.png`).
    #[arg(long, value_name = "K/N", value_parser = parse_tile, conflicts_with = "crop")]
    pub tile: Option<(u32, u32)>,
    /// Render only columns x0..x1, rows y0..y1 into a partial PNG for `rt merge`
    /// (default name: the output's stem + `.crop-x0-y0-x1-y1.png`).
    #[arg(long, num_args = 4, value_names = ["X0", "Y0", "X1", "Y1"])]
    pub crop: Option<Vec<u32>>,
    /// Edge of the square tiles the workers take, in pixels (default: 32, or 16 where pixels
    /// queue many rays: area-light samples, translucent ray trees). The image does not change;
    /// speed and memory do (docs/performance-log.md, "Tiles of 32×32 pixels").
    #[arg(long, value_name = "PIXELS", value_parser = parse_tile_size)]
    pub tile_size: Option<u32>,
    /// Look through this camera instead of the scene's: the ten numbers of a `camera` line,
    /// "EYEX EYEY EYEZ CENTERX CENTERY CENTERZ UPX UPY UPZ FOVY".
    #[arg(long, value_name = "CAMERA", value_parser = parse_view, allow_hyphen_values = true,
          conflicts_with_all = ["camera", "all_cameras"])]
    pub view: Option<rt::scene::CameraDesc>,
    /// Render from camera position N (1-based, in file order) of the scene's `camera` lines and
    /// `#camera` comment lines; default: the last `camera` line.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..),
          conflicts_with = "all_cameras")]
    pub camera: Option<u32>,
    /// Render one image per camera position of the scene (`camera` and `#camera` lines), named
    /// `<output stem>.camera-N.<ext>`.
    #[arg(long)]
    pub all_cameras: bool,
    /// Write the run's figures to FILE as JSON, one object per image: rt's version, commit,
    /// features and ISA, the CPU, the scene, every setting, times per stage, rays per kind,
    /// Mrays/s. `-` writes them to standard output instead of the summary lines.
    #[arg(long, value_name = "FILE")]
    pub stats_json: Option<PathBuf>,
    #[command(flatten)]
    pub trace: TraceArgs,
}

#[derive(Args, Debug)]
#[command(after_help = "Example:\n  rt merge -o scene.png scene.part-*-of-4.png")]
pub struct MergeArgs {
    /// The full image to write (.png or .ppm); byte-identical to a single render.
    #[arg(long, short = 'o', value_name = "FILE")]
    pub output: PathBuf,
    /// The partial images; together they must cover the image exactly once.
    #[arg(required = true, value_name = "PART.png")]
    pub parts: Vec<PathBuf>,
}

/// `--view`: the ten numbers of a `camera` line, separated by spaces or commas, checked like one.
fn parse_view(s: &str) -> Result<rt::scene::CameraDesc, String> {
    let words: Vec<&str> =
        s.split(|c: char| c.is_whitespace() || c == ',').filter(|w| !w.is_empty()).collect();
    if words.len() != 10 {
        return Err(format!(
            "expected the ten numbers of a camera line (eye, center, up, fovy), found {}",
            words.len()
        ));
    }
    let mut v = [0.0f32; 10];
    for (value, word) in v.iter_mut().zip(&words) {
        *value = word
            .parse()
            .ok()
            .filter(|x: &f32| x.is_finite())
            .ok_or(format!("`{word}` is not a finite number"))?;
    }
    let camera = rt::scene::CameraDesc {
        eye: glam::Vec3::new(v[0], v[1], v[2]),
        center: glam::Vec3::new(v[3], v[4], v[5]),
        up: glam::Vec3::new(v[6], v[7], v[8]),
        fovy_deg: v[9],
    };
    rt::scene::check_camera(&camera)?;
    Ok(camera)
}

/// A whole number of `unit` from `lo` to `hi`, or the message that says so.
fn whole_number_in(s: &str, lo: usize, hi: usize, unit: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (lo..=hi).contains(&n) => Ok(n),
        _ => Err(format!("expected a whole number of {unit} from {lo} to {hi}, found `{s}`")),
    }
}

/// `--tile-size`: a whole number of pixels from 1 to 4096.
fn parse_tile_size(s: &str) -> Result<u32, String> {
    whole_number_in(s, 1, 4096, "pixels").map(|n| n as u32)
}

/// `--repeats`: 1 to [`MAX_ROUNDS`](rt::bench::engine::MAX_ROUNDS) rounds, the most a run by
/// time takes (a count of billions made the times' vector abort the process).
fn parse_repeats(s: &str) -> Result<usize, String> {
    whole_number_in(s, 1, rt::bench::engine::MAX_ROUNDS, "rounds")
}

/// `--threads`, `--mesh`: a whole number of 1 or more (0 is refused, not changed).
fn parse_at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("expected a whole number of 1 or more, found `{s}`")),
    }
}

/// `--scale F`: a finite factor above 0.
fn parse_scale(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(f) if f > 0.0 && f.is_finite() => Ok(f),
        _ => Err(format!("expected a factor above 0, such as 0.25, found `{s}`")),
    }
}

/// `K/N`: band K (1-based) of N.
fn parse_tile(s: &str) -> Result<(u32, u32), String> {
    let (k, n) = s.split_once('/').ok_or("expected K/N, e.g. 2/8")?;
    let k: u32 = k.trim().parse().map_err(|_| format!("K `{k}` is not a whole number"))?;
    let n: u32 = n.trim().parse().map_err(|_| format!("N `{n}` is not a whole number"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("K must be from 1 to N, found {k}/{n}"));
    }
    Ok((k, n))
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The scene file.
    #[arg(required_unless_present = "mesh")]
    pub scene: Option<PathBuf>,
    /// Benchmark a generated mesh of about this many triangles (1 or more; at least 8 are
    /// generated) instead of a scene file.
    #[arg(long, value_name = "TRIANGLES", conflicts_with = "scene", value_parser = parse_at_least_one)]
    pub mesh: Option<usize>,
    /// Print one JSON object per line instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Timed rounds of each measurement, every engine once a round, 1 to 1000 (best and median
    /// are reported). Without it: at least 5 rounds, and more until a ray kind's rounds have
    /// taken 4 s, so that a fast ray set still gets enough rounds on a busy machine.
    #[arg(long, value_parser = parse_repeats)]
    pub repeats: Option<usize>,
    /// Also time every engine on one thread, alternating with --threads in each round, and
    /// report the speed-up (the "vs 1T" column; `scaling` in JSON).
    #[arg(long)]
    pub scaling: bool,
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

impl TraceArgs {
    /// `--threads`, else one per core; from 1 to [`rt::render::MAX_THREADS`].
    pub fn threads(&self) -> usize {
        self.threads.unwrap_or_else(rt::util::pool::cores).clamp(1, rt::render::MAX_THREADS)
    }
}

impl From<&RenderArgs> for rt::render::RenderOptions {
    fn from(args: &RenderArgs) -> Self {
        use rt::render::{CameraChoice, Part, Resolution};
        rt::render::RenderOptions {
            threads: args.trace.threads(),
            engine: args.engine.into(),
            packings: Packings {
                primary: args.primary_packing.into(),
                shadow: args.shadow_packing.into(),
                reflection: args.reflection_packing.into(),
            },
            compile: rt::compile::CompileOptions {
                bvh_quality: args.trace.bvh.into(),
                object_culling: args.trace.object_culling,
                instancing: args.trace.instancing.into(),
                settings: rt::compile::Settings {
                    intersection: args.trace.intersection.into(),
                    area_samples: args.area_samples,
                    area_sampling: args.area_sampling.into(),
                    camera: None,
                    spp: args.spp,
                    reference: args.engine == EngineArg::Reference,
                },
                ..rt::compile::CompileOptions::default()
            },
            resolution: match (args.scale, args.size.as_deref()) {
                (Some(f), _) => Some(Resolution::Scale(f)),
                (None, Some(&[w, h])) => Some(Resolution::Size(w, h)),
                _ => None,
            },
            part: match (args.tile, args.crop.as_deref()) {
                (Some((index, count)), _) => Some(Part::Band { index, count }),
                (None, Some(&[x0, y0, x1, y1])) => {
                    Some(Part::Rect(rt::util::rect::PixelRect { x0, y0, x1, y1 }))
                }
                _ => None,
            },
            camera: match (args.view, args.camera, args.all_cameras) {
                (Some(view), _, _) => CameraChoice::View(view),
                (None, Some(n), _) => CameraChoice::Index(n),
                (None, None, true) => CameraChoice::All,
                (None, None, false) => CameraChoice::Scene,
            },
            stats_file: args.stats_json.clone().filter(|p| p.as_os_str() != "-"),
            max_memory: args.trace.max_memory,
            tile_size: args.tile_size,
        }
    }
}

impl From<&BenchArgs> for rt::bench::BenchOptions {
    fn from(args: &BenchArgs) -> Self {
        rt::bench::BenchOptions {
            threads: args.trace.threads(),
            rounds: args
                .repeats
                .map_or(rt::bench::engine::DEFAULT_ROUNDS, rt::bench::engine::Rounds::exactly),
            bvh: args.trace.bvh.into(),
            object_culling: args.trace.object_culling,
            instancing: args.trace.instancing.into(),
            intersection: args.trace.intersection.into(),
            scaling: args.scaling,
            embree: args.embree,
            dump: args.dump.clone(),
            max_memory: args.trace.max_memory,
        }
    }
}

//! Measures the trade of speed against accuracy for docs/accuracy.md: for each knob (intersection
//! mode, BVH preset, area-light samples fixed and adaptive, samples per pixel, the precision of
//! the tracer: `f32` engines against the `f64` reference engine) and scene, the
//! render time against the error relative to a high-quality reference render, as Markdown tables
//! on stdout (with adaptive area sampling's speed-up at equal error), a CSV, and a log–log SVG
//! plot of error against time. Also prints what each compiled scene contains.
//!
//! `cargo run --release --bin accuracy [-- --threads N --scale F --out docs/images/accuracy.svg]`
//! (`--scale` renders every scene at F times its size, same field of view, for a quicker run).

use rt::compile::{AreaSampling, Intersection};
use rt::compile::{BvhQuality, CompileOptions, CompiledScene, Settings, compile};
use rt::render::{RenderOptions, compile_for_engine, render};
use rt::scene::{Limits, parse_file};
use rt::trace::stream::Engine;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One setting of the knobs.
#[derive(Clone, Copy, Debug)]
struct Setting {
    intersection: Intersection,
    bvh: BvhQuality,
    area_samples: Option<u32>,
    area_sampling: AreaSampling,
    spp: u32,
    engine: Engine,
}

const DEFAULT: Setting = Setting {
    intersection: Intersection::Watertight,
    bvh: BvhQuality::Medium,
    area_samples: None,
    area_sampling: AreaSampling::Fixed,
    spp: 1,
    engine: Engine::Packet,
};

struct Measured {
    scene: String,
    knob: &'static str,
    value: String,
    seconds: f64,
    rmse: f64,
    psnr: f64,
    rel_mse: f64,
    flip: f32,
    over: f64,
}

fn compile_with(path: &Path, s: Setting, scale: f64, threads: usize) -> CompiledScene {
    let mut desc = parse_file(path, &Limits::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // As --scale: each side rounded, the vertical field of view kept.
    desc.width = ((f64::from(desc.width) * scale).round() as u32).max(1);
    desc.height = ((f64::from(desc.height) * scale).round() as u32).max(1);
    let settings = Settings {
        intersection: s.intersection,
        area_samples: s.area_samples,
        area_sampling: s.area_sampling,
        spp: s.spp,
        ..Settings::default()
    };
    let options = CompileOptions { bvh_quality: s.bvh, settings, ..CompileOptions::default() };
    compile(&desc, &compile_for_engine(options, &render_options(s, threads)))
}

fn render_options(s: Setting, threads: usize) -> RenderOptions {
    RenderOptions { threads, engine: s.engine, ..RenderOptions::default() }
}

/// Best wall time of `repeats` renders (compile excluded), and the 8-bit image.
fn run(path: &Path, s: Setting, scale: f64, threads: usize, repeats: usize) -> (f64, Vec<u8>, u32, u32) {
    let scene = compile_with(path, s, scale, threads);
    let options = render_options(s, threads);
    let mut best = f64::INFINITY;
    let mut image = Vec::new();
    for _ in 0..repeats {
        let r = render(&scene, &options, None, None).expect("not cancelled");
        let bad = r.pixels.iter().filter(|p| !p.is_finite()).count();
        assert_eq!(bad, 0, "{}: {bad} non-finite pixels", path.display());
        best = best.min(r.time.as_secs_f64());
        image = rt::image_io::to_rgb8(&r.pixels);
    }
    (best, image, scene.width, scene.height)
}

fn contents(name: &str, scene: &CompiledScene) -> String {
    let f = &scene.features;
    let mut kernels = Vec::new();
    if f.triangles {
        kernels.push(format!("triangle ({:?})", scene.triangles.mode));
    }
    if f.spheres {
        kernels.push("sphere/ellipsoid".to_string());
    }
    let mut streams = vec!["primary"];
    if f.shadows {
        streams.push(if f.area_lights { "shadow (area samples)" } else { "shadow" });
    }
    if f.reflection {
        streams.push("mirror");
    }
    if f.translucency {
        streams.push(if f.refraction { "refraction" } else { "pass-through" });
    }
    let prims = scene.primitive_count().max(1);
    format!(
        "| {name} | {} | {} | {} | {} | {} | {:.1} | {} |",
        scene.triangle_count(),
        scene.sphere_count(),
        kernels.join(", "),
        streams.join(", "),
        if f.vertex_normals { "yes" } else { "no" },
        scene.trace_bytes() as f64 / prims as f64,
        scene.nodes.len(),
    )
}

fn main() {
    let mut threads = 2;
    let mut scale = 1.0;
    let mut out = PathBuf::from("docs/images/accuracy.svg");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => threads = args.next().and_then(|v| v.parse().ok()).expect("--threads N"),
            "--scale" => scale = args.next().and_then(|v| v.parse().ok()).expect("--scale F"),
            "--out" => out = PathBuf::from(args.next().expect("--out FILE")),
            other => panic!("unknown argument {other}"),
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // (name, file, has area lights, spp of the reference for the --spp rows and the rows' spp).
    let scenes: [(&str, PathBuf, bool, u32, &[u32]); 5] = [
        ("scene7", root.join("tests/conformance/scenes/scene7.test"), false, 64, &[1, 2, 4, 8, 16]),
        ("chess", root.join("scenes/chess.test"), true, 16, &[1, 2, 4]),
        ("spheres", root.join("scenes/spheres.test"), true, 0, &[]),
        ("table", root.join("scenes/table.test"), true, 0, &[]),
        ("dice", root.join("scenes/dice.test"), true, 0, &[]),
    ];
    let mut rows: Vec<Measured> = Vec::new();
    let mut inventory = Vec::new();
    for (name, path, area, ref_spp, spps) in &scenes {
        inventory.push(contents(name, &compile_with(path, DEFAULT, scale, threads)));
        // The reference: watertight, slowest BVH build, 1024 fixed area samples.
        let reference = Setting { bvh: BvhQuality::VerySlow, area_samples: area.then_some(1024), ..DEFAULT };
        let (_, ref_image, w, h) = run(path, reference, scale, threads, 1);
        // The --spp rows against an antialiased reference (scene's own area samples).
        let spp_ref =
            (*ref_spp > 0).then(|| run(path, Setting { spp: *ref_spp, ..DEFAULT }, scale, threads, 1).1);
        // The precision rows against the f64 reference engine at the default settings.
        let f64_setting = Setting { engine: Engine::Reference, ..DEFAULT };
        let f64_ref = run(path, f64_setting, scale, threads, 1).1;
        let mut measure = |knob: &'static str, value: String, s: Setting| {
            let (seconds, image, ..) = run(path, s, scale, threads, 2);
            let reference = match knob {
                "spp" => spp_ref.as_ref().expect("an spp reference"),
                "precision" => &f64_ref,
                _ => &ref_image,
            };
            let c = rt::compare::compare(&image, reference, w, h, 8, false);
            let flip = rt::compare::flip_mean(&image, reference, w, h);
            eprintln!("{name} {knob} {value}: {seconds:.3} s, rmse {:.3}, flip {flip:.5}", c.rmse);
            rows.push(Measured {
                scene: name.to_string(),
                knob,
                value,
                seconds,
                rmse: c.rmse,
                psnr: c.psnr(),
                rel_mse: c.rel_mse,
                flip,
                over: c.over_fraction(),
            });
        };
        for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
            measure("intersection", format!("{mode:?}"), Setting { intersection: mode, ..DEFAULT });
        }
        for bvh in [BvhQuality::Fastest, BvhQuality::Fast, BvhQuality::Medium, BvhQuality::VerySlow] {
            measure("bvh", format!("{bvh:?}"), Setting { bvh, ..DEFAULT });
        }
        if *area {
            for n in [1, 2, 4, 8, 16, 32, 64, 256] {
                measure("area-samples", n.to_string(), Setting { area_samples: Some(n), ..DEFAULT });
            }
            for n in [16, 64, 256] {
                let s = Setting { area_samples: Some(n), area_sampling: AreaSampling::Adaptive, ..DEFAULT };
                measure("area-adaptive", n.to_string(), s);
            }
        }
        for &n in spps.iter() {
            measure("spp", n.to_string(), Setting { spp: n, ..DEFAULT });
        }
        for (value, engine) in [("f32 packet", Engine::Packet), ("f32 scalar", Engine::Scalar)] {
            measure("precision", value.to_string(), Setting { engine, ..DEFAULT });
        }
        measure("precision", "f64 reference".to_string(), f64_setting);
    }

    let mut md = String::new();
    writeln!(
        md,
        "| scene | triangles | spheres | kernels | streams | vertex normals | bytes/prim | BVH nodes |"
    )
    .unwrap();
    writeln!(md, "| --- | ---: | ---: | --- | --- | --- | ---: | ---: |").unwrap();
    for line in &inventory {
        writeln!(md, "{line}").unwrap();
    }
    writeln!(md).unwrap();
    writeln!(md, "| scene | knob | value | render s | RMSE | PSNR dB | relMSE | mean FLIP | pixels > 8 |")
        .unwrap();
    writeln!(md, "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |").unwrap();
    let mut csv = String::from("scene,knob,value,seconds,rmse,psnr,rel_mse,flip,over\n");
    for r in &rows {
        writeln!(
            md,
            "| {} | {} | {} | {:.3} | {:.3} | {:.1} | {:.2e} | {:.4} | {:.2}% |",
            r.scene,
            r.knob,
            r.value,
            r.seconds,
            r.rmse,
            r.psnr,
            r.rel_mse,
            r.flip,
            100.0 * r.over
        )
        .unwrap();
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            r.scene, r.knob, r.value, r.seconds, r.rmse, r.psnr, r.rel_mse, r.flip, r.over
        )
        .unwrap();
    }
    writeln!(md).unwrap();
    md += &equal_error(&rows);
    print!("{md}");
    std::fs::write(out.with_extension("csv"), csv).expect("write csv");
    std::fs::write(&out, plot(&rows)).expect("write svg");
    eprintln!("wrote {} and {}", out.display(), out.with_extension("csv").display());
}

/// The time fixed-count sampling needs for the error of each adaptive row, interpolated
/// log–log between the fixed rows around it (for FLIP and for RMSE), and the speed-up.
fn equal_error(rows: &[Measured]) -> String {
    let mut md = String::from(
        "| scene | adaptive N | render s | FLIP | fixed s at that FLIP | speed-up | RMSE | fixed s at that RMSE | speed-up |\n\
         | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    let at = |fixed: &[&Measured], error: f64, of: fn(&Measured) -> f64| -> Option<f64> {
        fixed.windows(2).find_map(|w| {
            let (e0, e1) = (of(w[0]).max(1e-9), of(w[1]).max(1e-9));
            if !(e1 <= error && error <= e0) || e0 == e1 {
                return None;
            }
            let s = (error.ln() - e0.ln()) / (e1.ln() - e0.ln());
            Some((w[0].seconds.ln() + s * (w[1].seconds.ln() - w[0].seconds.ln())).exp())
        })
    };
    let show = |t: Option<f64>, own: f64| match t {
        Some(t) => (format!("{t:.3}"), format!("{:.2}x", t / own)),
        None => ("out of range".to_string(), "–".to_string()),
    };
    for r in rows.iter().filter(|r| r.knob == "area-adaptive") {
        let fixed: Vec<&Measured> =
            rows.iter().filter(|f| f.scene == r.scene && f.knob == "area-samples").collect();
        let (tf, sf) = show(at(&fixed, f64::from(r.flip), |m| f64::from(m.flip)), r.seconds);
        let (tr, sr) = show(at(&fixed, r.rmse, |m| m.rmse), r.seconds);
        writeln!(
            md,
            "| {} | {} | {:.3} | {:.4} | {tf} | {sf} | {:.3} | {tr} | {sr} |",
            r.scene, r.value, r.seconds, r.flip, r.rmse
        )
        .unwrap();
    }
    md
}

/// Mean FLIP against render time, log–log, one polyline per (scene, knob). Zero errors sit on the
/// bottom axis (at the floor of the plot).
fn plot(rows: &[Measured]) -> String {
    let (w, h, ml, mr, mt, mb) = (760.0, 520.0, 70.0, 220.0, 30.0, 50.0);
    let pw = w - ml - mr;
    let ph = h - mt - mb;
    let floor = 1e-4f64;
    let xs: Vec<f64> = rows.iter().map(|r| r.seconds.max(1e-3)).collect();
    let ys: Vec<f64> = rows.iter().map(|r| (r.flip as f64).max(floor)).collect();
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min).log10().floor(),
        xs.iter().copied().fold(0.0, f64::max).log10().ceil(),
    );
    let (y0, y1) = (floor.log10(), ys.iter().copied().fold(0.0, f64::max).log10().ceil().max(-1.0));
    let px = |x: f64| ml + (x.log10() - x0) / (x1 - x0).max(1.0) * pw;
    let py = |y: f64| mt + ph - (y.log10() - y0) / (y1 - y0) * ph;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for e in x0 as i32..=x1 as i32 {
        let x = px(10f64.powi(e));
        s += &format!("<line x1=\"{x}\" y1=\"{mt}\" x2=\"{x}\" y2=\"{}\" stroke=\"#ddd\"/>\n", mt + ph);
        s += &format!("<text x=\"{x}\" y=\"{}\" text-anchor=\"middle\">1e{e}</text>\n", mt + ph + 16.0);
    }
    for e in y0 as i32..=y1 as i32 {
        let y = py(10f64.powi(e));
        s += &format!("<line x1=\"{ml}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/>\n", ml + pw);
        s += &format!("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">1e{e}</text>\n", ml - 6.0, y + 4.0);
    }
    s += &format!(
        "<rect x=\"{ml}\" y=\"{mt}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n\
         <text x=\"{}\" y=\"{}\" text-anchor=\"middle\">render time, s (2 threads)</text>\n\
         <text x=\"16\" y=\"{}\" transform=\"rotate(-90 16 {})\" text-anchor=\"middle\">mean FLIP against the reference (floor 1e-4 = identical)</text>\n",
        ml + pw / 2.0,
        h - 10.0,
        mt + ph / 2.0,
        mt + ph / 2.0
    );
    let colours =
        ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#7f7f7f"];
    let mut series: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let key = format!("{} · {}", r.scene, r.knob);
        match series.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(i),
            None => series.push((key, vec![i])),
        }
    }
    for (k, (key, idx)) in series.iter().enumerate() {
        let c = colours[k % colours.len()];
        let pts: Vec<String> = idx.iter().map(|&i| format!("{:.1},{:.1}", px(xs[i]), py(ys[i]))).collect();
        s += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"1.5\"/>\n",
            pts.join(" ")
        );
        for &i in idx {
            s += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"{c}\"><title>{} {}={}: {:.3} s, FLIP {:.5}</title></circle>\n",
                px(xs[i]),
                py(ys[i]),
                rows[i].scene,
                rows[i].knob,
                rows[i].value,
                rows[i].seconds,
                rows[i].flip
            );
        }
        let ly = mt + 10.0 + 18.0 * k as f64;
        s += &format!(
            "<rect x=\"{}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{c}\"/><text x=\"{}\" y=\"{}\">{key}</text>\n",
            ml + pw + 14.0,
            ly - 10.0,
            ml + pw + 32.0,
            ly
        );
    }
    s += "</svg>\n";
    s
}

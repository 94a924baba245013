//! The whole run of one scene file: read, parse, compile, render each camera, write each image.

use super::output::{checked_output_path, output_dir, output_paths, write_rendered};
use super::summary::{Memory, Settings, Summary};
use super::{
    CameraChoice, RenderError, RenderOptions, SHADOW_RAY_BYTES, Stopped, compile_for_engine, render,
    tile_size_for,
};
use crate::compile::{CompiledScene, compile};
use crate::scene::{CameraDesc, Limits, SceneDesc, SceneErrors};
use crate::shade::shadow_rays_per_point;
use crate::util::fs::{OverInput, read_regular_on};
use glam::Vec3;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// The lines that make shading points expensive, each after `; `: `areasamples` (or
/// `--area-samples`) and the area lights.
fn sample_lines(desc: &SceneDesc, override_samples: Option<u32>) -> String {
    let mut parts = Vec::new();
    match (override_samples, desc.area_samples) {
        (Some(n), _) => parts.push(format!("--area-samples {n}")),
        (None, Some((n, line))) => parts.push(format!("areasamples {n} at line {line}")),
        (None, None) => {}
    }
    let lines: Vec<String> = desc.area_lights.iter().take(8).map(|l| l.line.to_string()).collect();
    if !lines.is_empty() {
        let more = if desc.area_lights.len() > 8 { ", …" } else { "" };
        let (noun, at) = if lines.len() == 1 { ("area light", "line") } else { ("area lights", "lines") };
        parts.push(format!("{noun} at {at} {}{more}", lines.join(", ")));
    }
    parts.iter().map(|p| format!("; {p}")).collect()
}

/// The cameras a choice renders from: each with its 1-based number among the file's camera
/// positions when chosen by number (`--camera`, `--all-cameras`), or why the choice fails.
pub fn chosen_cameras(
    desc: &SceneDesc,
    choice: CameraChoice,
) -> Result<Vec<(Option<u32>, CameraDesc)>, RenderError> {
    let pick = |n: u32| -> Result<CameraDesc, RenderError> {
        let count = desc.cameras.len();
        let Some(c) = n.checked_sub(1).and_then(|i| desc.cameras.get(i as usize)) else {
            let lines: Vec<String> = desc.cameras.iter().map(|c| c.line.to_string()).collect();
            return Err(RenderError::Camera {
                scene: desc.path.clone(),
                message: format!(
                    "--camera {n}: the scene has {count} camera position{} (`camera` and `#camera` \
                     lines {}), numbered from 1 in file order",
                    if count == 1 { "" } else { "s" },
                    lines.join(", ")
                ),
            });
        };
        if let Some(why) = &c.invalid {
            let span = crate::scene::Span { file: desc.path.clone(), line: c.line };
            let how = if choice == CameraChoice::All {
                format!("camera {n}, rendered by --all-cameras")
            } else {
                format!("chosen with --camera {n}")
            };
            let kind = crate::scene::SceneErrorKind::Invalid(format!("{why} ({how})"));
            return Err(SceneErrors::Parse(vec![crate::scene::SceneError {
                span,
                command: "#camera".to_string(),
                kind,
            }])
            .into());
        }
        Ok(c.camera)
    };
    Ok(match choice {
        CameraChoice::Scene => vec![(None, desc.camera)],
        CameraChoice::View(c) => vec![(None, c)],
        CameraChoice::Index(n) => vec![(Some(n), pick(n)?)],
        CameraChoice::All => (1..=desc.cameras.len() as u32)
            .map(|n| pick(n).map(|c| (Some(n), c)))
            .collect::<Result<_, _>>()?,
    })
}

/// Parses, compiles and renders a scene file and writes its image (one per camera with
/// [`CameraChoice::All`]); one summary per image written.
pub fn render_file(
    scene_path: &Path,
    override_output: Option<&Path>,
    options: &RenderOptions,
    progress: Option<&(dyn Fn(usize, usize) + Sync)>,
    cancel: Option<&AtomicBool>,
) -> Result<Vec<Summary>, RenderError> {
    let start = Instant::now();
    let limits = Limits::for_memory(options.max_memory.unwrap_or_else(crate::util::memory::default_budget));
    // The scene is read once (and hashed, for partial images, from the same bytes).
    let bytes = read_regular_on(scene_path, options.threads)
        .map_err(|source| SceneErrors::Io { path: scene_path.to_path_buf(), source })?;
    // Only a partial image carries the input files' digests.
    let digests = options.part.is_some();
    let mut desc =
        crate::scene::parse_bytes_digesting(&bytes, scene_path, &limits, options.threads, digests)?;
    drop(bytes);
    let full_output = checked_output_path(&desc, override_output)?;
    let cameras = chosen_cameras(&desc, options.camera)?;
    if let Some(resolution) = options.resolution {
        (desc.width, desc.height) = resolution
            .size(desc.width, desc.height, limits.max_pixels)
            .map_err(|message| RenderError::Resolution { scene: scene_path.to_path_buf(), message })?;
    }
    let part = match options.part {
        Some(p) => Some(
            p.rect(desc.width, desc.height)
                .map_err(|message| RenderError::Part { scene: scene_path.to_path_buf(), message })?,
        ),
        None => None,
    };
    // Every name is checked before any work.
    let outputs = output_paths(&cameras, &full_output, override_output, options)?;
    // The folder is opened once, now; every image of the run is written relative to it.
    let dir = output_dir(&desc, override_output, &full_output)?;
    for output in &outputs {
        if output.file_name().is_some_and(|name| dir.holds(name, scene_path)) {
            return Err(OverInput { path: output.clone(), input: "the scene file" }.into());
        }
        if options.stats_file.as_deref().is_some_and(|stats| crate::util::fs::same_place(output, stats)) {
            return Err(RenderError::OverStats { path: output.clone() });
        }
    }
    let parse = start.elapsed();
    let peak_rss_parse = crate::util::rss::peak();
    let mut compile_options = options.compile;
    if options.camera != CameraChoice::Scene {
        compile_options.settings.camera = Some(cameras[0].1);
    }
    // `--bvh auto` picks the preset from the rays of every image this run renders.
    let pixels = match part {
        Some(r) => u64::from(r.width()) * u64::from(r.height()),
        None => u64::from(desc.width) * u64::from(desc.height),
    };
    let expected_rays = crate::compile::expected_rays(&desc, &compile_options.settings, pixels)
        .saturating_mul(cameras.len() as u64);
    compile_options.expected_rays = Some(expected_rays);
    let mut scene = compile(&desc, &compile_for_engine(compile_options, options));
    // What messages and partial images quote of the description; nothing else of it is kept
    // after the compile.
    let area_samples = options.compile.settings.area_samples;
    let (samples_at, max_depth_line) = (sample_lines(&desc, area_samples), desc.max_depth_line);
    let inputs = desc.inputs.clone();
    drop(desc);
    let peak_rss_compile = crate::util::rss::peak();
    let trace_bytes = scene.trace_bytes() as u64;
    check_shadow_rays(&scene, scene_path, &samples_at)?;
    let mut summaries = Vec::with_capacity(cameras.len());
    for (index, (&(camera_number, camera), output)) in cameras.iter().zip(outputs).enumerate() {
        if index > 0 {
            scene.look_through(camera);
        }
        let rendered = match render(&scene, options, progress, cancel) {
            Ok(r) => r,
            Err(Stopped::Cancelled) => return Err(RenderError::Cancelled(output)),
            Err(Stopped::Spawn(source)) => {
                return Err(RenderError::Spawn { threads: options.threads, source });
            }
            Err(Stopped::BadPart(message)) => {
                return Err(RenderError::Part { scene: scene_path.to_path_buf(), message });
            }
        };
        let written = Instant::now();
        write_rendered(&dir, &output, &scene, part, &inputs, &rendered)?;
        let memory = Memory {
            peak_rss_parse,
            peak_rss_compile,
            peak_rss_render: crate::util::rss::peak(),
            trace_bytes,
            bytes_per_primitive: trace_bytes as f64 / scene.primitive_count().max(1) as f64,
        };
        summaries.push(Summary {
            memory,
            output,
            width: scene.width,
            height: scene.height,
            part,
            write: written.elapsed(),
            triangles: scene.triangle_count(),
            spheres: scene.sphere_count(),
            parse,
            compile: scene.compile_time,
            bvh: scene.bvh_build_time,
            render: rendered.time,
            counts: rendered.counts,
            capped_by: (rendered.counts.capped > 0).then(|| tree_lines(&scene, max_depth_line, &samples_at)),
            scene: scene_path.to_path_buf(),
            settings: Settings {
                options: options.clone(),
                area_samples: scene.area_samples,
                max_depth: scene.max_depth,
                camera_number,
                camera,
                bvh_preset: scene.bvh_quality,
                expected_rays,
                tile_size: rendered.tile_size,
            },
        });
    }
    Ok(summaries)
}

/// Refuses a scene whose shading points would each queue more shadow rays than a tile's
/// buffers or a pixel's ray cap allow, naming the lines that set the samples.
fn check_shadow_rays(scene: &CompiledScene, scene_path: &Path, samples_at: &str) -> Result<(), RenderError> {
    let rays = shadow_rays_per_point(scene);
    if tile_size_for(scene).is_none() {
        return Err(RenderError::TooManySamples {
            scene: scene_path.to_path_buf(),
            rays,
            lights: scene.lights.len(),
            samples: scene.area_samples,
            bytes: rays.saturating_mul(SHADOW_RAY_BYTES),
            lines: samples_at.to_string(),
        });
    }
    if rays >= crate::shade::MAX_RAYS_PER_PIXEL {
        return Err(RenderError::TooManyRays {
            scene: scene_path.to_path_buf(),
            rays,
            lights: scene.lights.len(),
            samples: scene.area_samples,
            lines: samples_at.to_string(),
        });
    }
    Ok(())
}

/// The lines that make ray trees large: `maxdepth`, the first translucent and the first
/// reflective primitive, and what makes shading points expensive (`samples_at`, from
/// [`sample_lines`]). Read from the compiled scene, and only for a render that capped some
/// pixel: the search goes over every primitive, which on a million triangles took 6 ms of serial
/// time when every run made this message.
fn tree_lines(scene: &CompiledScene, max_depth_line: u32, samples_at: &str) -> String {
    let mut parts = vec![match max_depth_line {
        0 => format!("maxdepth {} by default", scene.max_depth),
        line => format!("maxdepth {} at line {line}", scene.max_depth),
    }];
    // (material, line) of every primitive: each flattened one, and each instance for its
    // triangles (an instance has its `model` line's material).
    let first = |pick: &dyn Fn(u32) -> bool| {
        let flat = scene.flat_material.iter().copied().zip(scene.flat_line.iter().copied());
        let instanced = scene.instances.list.iter().map(|i| (i.material, i.line));
        flat.chain(instanced).filter(|&(m, _)| pick(m)).map(|(_, line)| line).min()
    };
    let translucent =
        |m: u32| scene.optics.as_ref().and_then(|o| o.get(m as usize)).is_some_and(|o| !o.is_opaque());
    if let Some(line) = first(&translucent) {
        parts.push(format!("translucent surfaces from line {line}"));
    }
    let reflective = |m: u32| scene.materials.get(m as usize).is_some_and(|m| m.specular != Vec3::ZERO);
    if let Some(line) = first(&reflective) {
        parts.push(format!("mirrors from line {line}"));
    }
    if !samples_at.is_empty() {
        parts.push(samples_at.trim_start_matches("; ").to_string());
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::CompileOptions;
    use crate::compile::Instancing;

    /// The ray cap's message names the lines of the description, whether its meshes are
    /// flattened or instanced: chess's board (line 40) is its first mirror, after two plain
    /// triangles (lines 32 and 33) that reflect nothing.
    #[test]
    fn tree_lines_name_the_same_lines_flattened_or_instanced() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/chess.test");
        let desc = crate::scene::parse_file(&path, &Limits::default()).unwrap();
        let lines = |instancing| {
            let scene = compile(&desc, &CompileOptions { instancing, ..CompileOptions::default() });
            assert_eq!(scene.instances.is_empty(), instancing == Instancing::Off);
            tree_lines(&scene, desc.max_depth_line, &sample_lines(&desc, None))
        };
        let expected = "maxdepth 3 at line 9, mirrors from line 40, areasamples 16 at line 10; \
                        area lights at lines 14, 15";
        assert_eq!(lines(Instancing::Off), expected);
        assert_eq!(lines(Instancing::On), expected);
    }
}

//! Where a run's images go, checked before any work (the folder, the name, the format, never over
//! an input, a scene's own `output` only inside its folder), and the write of each.

use super::{CameraChoice, RenderError, RenderOptions, Rendered};
use crate::compile::CompiledScene;
use crate::image_io::{self, ImageIoError};
use crate::scene::{CameraDesc, SceneDesc, SceneErrors};
use crate::util::fs::{ConfineError, OutputDir};
use crate::util::rect::PixelRect;
use std::path::{Path, PathBuf};

/// Where the image of a scene goes: `override_path` if given, else the scene's `output` relative to
/// the scene file's folder, else the scene's name with `.png` beside it.
pub fn output_path(desc: &SceneDesc, override_path: Option<&Path>) -> PathBuf {
    if let Some(p) = override_path {
        return p.to_path_buf();
    }
    let dir = desc.path.parent().unwrap_or(Path::new(""));
    match &desc.output {
        Some((name, _)) => dir.join(name),
        None => {
            let stem = desc.path.file_stem().map_or("out".into(), |s| s.to_string_lossy());
            dir.join(format!("{stem}.png"))
        }
    }
}

/// Where a scene may write: its `output` must name a file in the scene's folder or below it.
/// `-o` on the command line lifts the check (the person running rt chose the place).
pub fn checked_output_path(desc: &SceneDesc, override_path: Option<&Path>) -> Result<PathBuf, SceneErrors> {
    let refused = match (&desc.output, override_path) {
        (Some((name, line)), None) => {
            check_inside(Path::new(name)).err().map(|why| (name, line, why.to_string()))
        }
        _ => None,
    };
    if let Some((name, line, why)) = refused {
        let span = crate::scene::Span { file: desc.path.clone(), line: *line };
        let kind = crate::scene::SceneErrorKind::Invalid(format!(
            "`{name}` {why}; a scene may only write inside its own folder (name the file with -o to \
             write elsewhere)"
        ));
        return Err(SceneErrors::Parse(vec![crate::scene::SceneError {
            span,
            command: "output".to_string(),
            kind,
        }]));
    }
    Ok(output_path(desc, override_path))
}

/// The folder the images of a scene go into, opened now and used for every write of the run (see
/// [`OutputDir`]). A scene's own `output` is opened below the scene's folder component by
/// component, refusing a symbolic link anywhere on the way or as the file itself (a scene error
/// at the `output` line); `-o`, or no `output`, opens the folder as named. Fails with a write
/// error (status 1) when the folder cannot be opened.
pub(super) fn output_dir(
    desc: &SceneDesc,
    override_path: Option<&Path>,
    output: &Path,
) -> Result<OutputDir, RenderError> {
    let io_err = |source| RenderError::Image(ImageIoError::Write { path: output.to_path_buf(), source });
    let (Some((name, line)), None) = (&desc.output, override_path) else {
        return OutputDir::of(output).map_err(io_err);
    };
    let refuse = |why: String| {
        let span = crate::scene::Span { file: desc.path.clone(), line: *line };
        let kind = crate::scene::SceneErrorKind::Invalid(format!(
            "`{}` {why}; a scene may only write inside its own folder, through no symbolic link \
             (name the file with -o to write elsewhere)",
            crate::scene::echo(name)
        ));
        RenderError::Scene(SceneErrors::Parse(vec![crate::scene::SceneError {
            span,
            command: "output".to_string(),
            kind,
        }]))
    };
    let scene_dir = desc.path.parent().unwrap_or(Path::new(""));
    let relative = Path::new(name).parent().unwrap_or(Path::new(""));
    let dir = match OutputDir::open_confined(scene_dir, relative) {
        Ok(dir) => dir,
        Err(ConfineError::Link(at)) => {
            return Err(refuse(format!("goes through the symbolic link `{}`", at.display())));
        }
        Err(ConfineError::Io(source)) => return Err(io_err(source)),
    };
    if let Some(file) = Path::new(name).file_name().filter(|f| dir.is_link(f)) {
        return Err(refuse(format!("is the symbolic link `{}`", Path::new(file).display())));
    }
    Ok(dir)
}

/// `Ok` if `path` is relative and never climbs above its starting folder (`a/../b` is fine,
/// `../b` and `a/../../b` are not).
pub fn check_inside(path: &Path) -> Result<(), &'static str> {
    use std::path::Component;
    let mut depth = 0usize;
    for c in path.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => return Err("is an absolute path"),
            Component::ParentDir => {
                depth = depth.checked_sub(1).ok_or("climbs out of the scene's folder with `..`")?
            }
            Component::CurDir => {}
            Component::Normal(_) => depth += 1,
        }
    }
    if depth == 0 {
        return Err("names the scene's folder, not a file");
    }
    Ok(())
}

/// Checks, before any rendering, that `output` can be created: its folder exists and is a
/// folder, and `output` itself is not a folder.
pub fn check_output_folder(output: &Path) -> Result<(), RenderError> {
    check_file_place(output, "name an image file (.png, .ppm, .exr or .pfm)")
}

/// Checks that file `path` can be created: its folder exists and is a folder, and `path` itself
/// is not a folder (the error then says `is a folder; {name_a_file}`).
pub fn check_file_place(path: &Path, name_a_file: &str) -> Result<(), RenderError> {
    let place = |message: String| RenderError::OutputPlace { path: path.to_path_buf(), message };
    if path.is_dir() {
        return Err(place(format!("is a folder; {name_a_file}")));
    }
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(place(format!("{} is not a folder", dir.display()))),
        Err(e) => Err(place(format!("cannot write into folder {}: {e}", dir.display()))),
    }
}

/// `dir/stem.camera-N.ext` for image `path` (`--all-cameras`).
pub fn camera_file_name(path: &Path, n: u32) -> PathBuf {
    let stem = path.file_stem().map_or("out".into(), |s| s.to_string_lossy());
    match path.extension() {
        Some(ext) => path.with_file_name(format!("{stem}.camera-{n}.{}", ext.to_string_lossy())),
        None => path.with_file_name(format!("{stem}.camera-{n}")),
    }
}

/// The image file of each camera the run renders: the scene's (or `-o`'s) name, a camera's
/// number with `--all-cameras`, a part's name with `--tile`/`--crop`; each checked (folder,
/// extension) before any work.
pub(super) fn output_paths(
    cameras: &[(Option<u32>, CameraDesc)],
    full_output: &Path,
    override_output: Option<&Path>,
    options: &RenderOptions,
) -> Result<Vec<PathBuf>, RenderError> {
    let all = options.camera == CameraChoice::All;
    let outputs: Vec<PathBuf> = cameras
        .iter()
        .map(|(n, _)| {
            let full = match n {
                Some(n) if all => camera_file_name(full_output, *n),
                _ => full_output.to_path_buf(),
            };
            match (options.part, override_output) {
                (Some(p), None) => p.file_name(&full),
                (Some(p), Some(_)) if all => p.file_name(&full),
                _ => full,
            }
        })
        .collect();
    for output in &outputs {
        check_output_folder(output)?;
        if options.part.is_some() {
            image_io::check_partial_name(output)?;
        } else {
            image_io::format_for(output)?;
        }
    }
    Ok(outputs)
}

/// Writes one camera's render: the whole image, or a part with what `rt merge` checks.
pub(super) fn write_rendered(
    dir: &OutputDir,
    output: &Path,
    scene: &CompiledScene,
    part: Option<PixelRect>,
    inputs: &[crate::scene::InputFile],
    rendered: &Rendered,
) -> Result<(), RenderError> {
    match part {
        Some(region) => {
            let rgb = image_io::to_rgb8(&rendered.pixels);
            let info = image_io::PartInfo {
                version: image_io::PARTIAL_VERSION,
                width: scene.width,
                height: scene.height,
                region,
                settings: scene.settings,
                inputs: inputs.to_vec(),
            };
            image_io::write_partial_in(dir, output, &info, &rgb)?
        }
        None => image_io::write_image_in(dir, output, rendered.width, rendered.height, &rendered.pixels)?,
    }
    Ok(())
}

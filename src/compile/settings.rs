//! The one owner of every setting that changes pixels.
//!
//! [`Settings`] holds what a run chooses beyond the scene file (`--intersection`,
//! `--area-samples`, `--area-sampling`, `--camera`/`--view`, `--spp`, and whether `--engine
//! reference` traces in `f64`), and nothing that leaves pixels as they are (threads, the `f32`
//! engines, packing, BVH quality, object culling, tile size: tests/render.rs checks that images
//! are bit-identical across those). [`compile`](super::compile) takes it; a partial image records
//! it beside the digest of every file the scene read ([`crate::scene::InputFile`]), so that
//! `rt merge` refuses parts that differ in any of them and says which. A new pixel-changing option
//! belongs here, and is then hashed and compared with no other change.

use super::Intersection;
use crate::scene::CameraDesc;

/// How the `N` samples of an area light are spent at each shading point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AreaSampling {
    /// All `N` samples traced everywhere.
    #[default]
    Fixed,
    /// A pilot of about `√N` of the `N` samples, one per row and per column of the pattern's
    /// coarse grid, is traced first. Where its shadow rays agree (all free, all blocked, or all
    /// passing the same share through translucent surfaces) the other samples take that
    /// visibility untraced, their unshadowed light still evaluated; where they disagree (a
    /// penumbra) the other samples are traced. The image equals the fixed one (up to the order of
    /// the sums) wherever the pilot's agreement holds for all `N` samples; elsewhere a light's term
    /// is off by at most the share of its samples whose visibility the pilot missed times its
    /// unshadowed term.
    Adaptive,
}

/// The settings that change pixels; `None` means the scene file's own choice.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// The ray–triangle test (`--intersection`): the two kernels round differently.
    pub intersection: Intersection,
    /// Shadow samples per area light and shading point (`--area-samples`), instead of the
    /// scene's `areasamples`.
    pub area_samples: Option<u32>,
    /// How those samples are spent (`--area-sampling`): all of them everywhere, or the rest of a
    /// pilot only where the pilot's shadow rays disagree. Missing in a part written before the
    /// option existed: fixed, what those parts used.
    #[serde(default)]
    pub area_sampling: AreaSampling,
    /// The camera to look through (`--camera N`, `--view`), instead of the scene's last `camera`.
    pub camera: Option<CameraDesc>,
    /// Samples per pixel (`--spp`), at least 1; 1 traces through pixel centres (the course's
    /// image). Read by the renderer, not by compile.
    pub spp: u32,
    /// Traced in `f64` by the reference engine (`--engine reference`), whose images differ from
    /// the `f32` engines' in the last bits; compile then also builds
    /// [`CompiledScene::reference`](super::CompiledScene::reference). Missing in a part written
    /// before the engine existed: `f32`, what those parts used.
    #[serde(default)]
    pub reference: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            intersection: Intersection::default(),
            area_samples: None,
            area_sampling: AreaSampling::Fixed,
            camera: None,
            spp: 1,
            reference: false,
        }
    }
}

impl Settings {
    /// Each setting that differs between `self` and `other`, by name, with its two values as
    /// JSON (`None` as "the scene's own"). Generic over the fields, so a new one needs no code here.
    pub fn differences(&self, other: &Settings) -> Vec<(String, String, String)> {
        let object = |s: &Settings| match serde_json::to_value(s) {
            Ok(serde_json::Value::Object(map)) => map,
            _ => unreachable!("Settings serialises to a JSON object"),
        };
        let text = |v: Option<&serde_json::Value>| match v {
            None | Some(serde_json::Value::Null) => "the scene's own".to_string(),
            Some(v) => v.to_string(),
        };
        let (a, b) = (object(self), object(other));
        a.iter()
            .filter(|(k, v)| b.get(*k) != Some(*v))
            .map(|(k, v)| (k.clone(), text(Some(v)), text(b.get(k))))
            .collect()
    }
}

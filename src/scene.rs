//! Scenes: everything that fixes an image, read from TOML (`scenes/*.toml`, or built-in presets by
//! name) and overridden from the command line, then prepared once — volume loaded, tree built,
//! selection made, camera placed — into a [`Prepared`] scene ([`crate::prepared`]) that every
//! renderer takes unchanged.
//!
//! Datasets are named by folder name and found on the data path ([`crate::io::data_search_path`]),
//! so one scene file works on any machine that has the data. Every table rejects unknown keys: a typo
//! must not silently render another image. Lengths are in voxel units (see [`crate::transfer`]).

use crate::camera::{CameraParams, Projection};
use crate::io;
use crate::optics::{GradientSource, Integrator, DEFAULT_TOLERANCE};
use crate::piecewise::PiecewiseLinear;
use crate::transfer::TransferFunction;
use crate::volume::synthetic::Synthetic;
use crate::volume::Volume;
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub use crate::prepared::{Prepared, WorldFrame};

/// Built-in scenes, by name (the files under `scenes/`).
pub const PRESETS: [(&str, &str); 5] = [
    ("default", include_str!("../scenes/default.toml")),
    ("hipip", include_str!("../scenes/hipip.toml")),
    ("neghip", include_str!("../scenes/neghip.toml")),
    ("cthead", include_str!("../scenes/cthead.toml")),
    ("cthead-bone", include_str!("../scenes/cthead-bone.toml")),
];

/// A scene that could not be read or prepared.
#[derive(Debug, Error)]
pub enum SceneError {
    #[error("{path}: {msg}")]
    Parse { path: String, msg: String },
    #[error("scene: {0}")]
    Invalid(String),
    #[error("{0}")]
    Load(#[from] io::LoadError),
    #[error("{0}")]
    Synthetic(#[from] crate::volume::synthetic::SyntheticError),
    #[error("{0}")]
    Volume(#[from] crate::volume::VolumeError),
    #[error(transparent)]
    Transfer(#[from] crate::transfer::TransferError),
    #[error("importance function: {0}")]
    Importance(#[from] crate::piecewise::PiecewiseError),
}

/// Rewrites every float (all scene numbers are `f32`, widened to f64 by serialisation) as the f64
/// of the f32's shortest decimal, which prints as that decimal and parses back to the same f32.
fn shortest_floats(v: &mut toml::Value) {
    match v {
        toml::Value::Float(f) => {
            let narrow = *f as f32;
            if narrow as f64 == *f {
                *f = narrow.to_string().parse().unwrap_or(*f);
            }
        }
        toml::Value::Array(a) => a.iter_mut().for_each(shortest_floats),
        toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| shortest_floats(v)),
        _ => {}
    }
}

/// A scene as written.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    pub data: DataSpec,
    pub transfer: Option<TransferSpec>,
    pub importance: Option<ImportanceSpec>,
    pub selection: SelectionSpec,
    pub camera: CameraSpec,
    pub image: ImageSpec,
    pub render: RenderSpec,
    pub shading: ShadingSpec,
}

/// Which volume: a dataset (folder name or path) or a synthetic one.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSpec {
    pub dataset: Option<String>,
    /// The DICOM series (SeriesInstanceUID) to read where the dataset folder holds several.
    pub series: Option<String>,
    pub synthetic: Option<String>,
    pub time_step: usize,
    /// Average 2×2 in-plane (x, y) before use, as the paper made its 128×128×113 CT head.
    pub downsample_xy: bool,
}

/// Transfer-function control points `[value, r, g, b, opacity per voxel unit]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TransferSpec {
    pub points: Vec<[f32; 5]>,
    /// Values are fractions of the data range rather than data units.
    #[serde(default)]
    pub normalized: bool,
}

/// Importance control points `[value, weight]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ImportanceSpec {
    pub points: Vec<[f32; 2]>,
    #[serde(default)]
    pub normalized: bool,
}

/// How the selection judges whether a region's model is good enough.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ErrorModel {
    /// Data error weighted by what the transfer function makes visible, against a target image
    /// RMS (`max_error`; see [`crate::error_model`]).
    #[default]
    Optical,
    /// The paper's rule: RMS data error within `tolerance · σ · √f`.
    Paper,
}

impl ErrorModel {
    pub fn name(self) -> &'static str {
        match self {
            ErrorModel::Optical => "optical",
            ErrorModel::Paper => "paper",
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SelectionSpec {
    pub error_model: ErrorModel,
    /// The optical model's target: the largest predicted image RMS (channels in [0, 1]).
    pub max_error: f32,
    /// The paper's rule: a fraction of σ.
    pub tolerance: f32,
    /// Use the importance function (when the scene has one).
    pub use_importance: bool,
    /// Clip box in sample-index coordinates `[x0, y0, z0, x1, y1, z1]`.
    pub clip: Option<[f32; 6]>,
}

impl SelectionSpec {
    /// Selects by the paper's rule at tolerance `t` (a fraction of σ).
    pub fn use_paper_rule(&mut self, t: f32) {
        (self.error_model, self.tolerance, self.max_error) = (ErrorModel::Paper, t, 0.0);
    }

    /// Selects by the optical error model with target image RMS `e`.
    pub fn use_optical_target(&mut self, e: f32) {
        (self.error_model, self.tolerance, self.max_error) = (ErrorModel::Optical, 0.0, e);
    }

    /// The error model and its setting, as reports print it: `optical E ≤ 0.003`, `paper τ = 10 %`.
    pub fn label(&self) -> String {
        match self.error_model {
            ErrorModel::Optical => format!("optical E ≤ {}", self.max_error),
            ErrorModel::Paper => format!("paper τ = {} %", self.tolerance * 100.0),
        }
    }
}

impl Default for SelectionSpec {
    fn default() -> Self {
        SelectionSpec {
            error_model: ErrorModel::Optical,
            max_error: 0.0,
            tolerance: 0.0,
            use_importance: true,
            clip: None,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    pub projection: Projection,
    pub azimuth: f32,
    pub elevation: f32,
    pub zoom: f32,
    pub fov: f32,
    pub roll: f32,
    pub distance: Option<f32>,
}

impl Default for CameraSpec {
    fn default() -> Self {
        let d = CameraParams::default();
        CameraSpec {
            projection: d.projection,
            azimuth: d.azimuth_deg,
            elevation: d.elevation_deg,
            zoom: d.zoom,
            fov: d.fov_y_deg,
            roll: d.roll_deg,
            distance: d.distance,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImageSpec {
    pub width: u32,
    pub height: u32,
    pub background: [f32; 3],
}

impl Default for ImageSpec {
    fn default() -> Self {
        ImageSpec { width: 256, height: 256, background: [0.0; 3] }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSpec {
    pub integrator: Integrator,
    /// Accurate integrator tolerance (RGBA per voxel unit).
    pub tolerance: f32,
    /// Early ray termination at this accumulated opacity: what is behind is dropped, so a pixel is
    /// off by at most `1 − termination` per channel (premultiplied colour and opacity in [0, 1]).
    pub termination: f32,
    /// Depth attenuation: emitted colour × (1 − depth_cue · relative depth in the bounding sphere).
    pub depth_cue: f32,
}

impl Default for RenderSpec {
    fn default() -> Self {
        RenderSpec { integrator: Integrator::Fast, tolerance: DEFAULT_TOLERANCE, termination: 0.999, depth_cue: 0.0 }
    }
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShadingSpec {
    pub enabled: bool,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    pub opacity: f32,
    /// Shaded data range; `None` = everything.
    pub range: Option<[f32; 2]>,
    pub min_gradient: f32,
    pub gradient: GradientSource,
    /// Toward the light in camera space (x right, y up, z toward the viewer).
    pub light: [f32; 3],
    pub light_colour: [f32; 3],
}

impl Default for ShadingSpec {
    fn default() -> Self {
        ShadingSpec {
            enabled: false,
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.3,
            shininess: 24.0,
            opacity: 1.0,
            range: None,
            min_gradient: 0.0,
            gradient: GradientSource::Trilinear,
            light: [0.3, 0.5, 1.0],
            light_colour: [1.0; 3],
        }
    }
}

impl Scene {
    /// Parses scene TOML; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(text)
            .map_err(|e| SceneError::Parse { path: origin.to_string(), msg: e.message().replace('\n', " ") })?;
        // Check what can be checked without the data now, so errors name the file.
        let named = |e: SceneError| SceneError::Parse { path: origin.to_string(), msg: e.to_string() };
        validate(&scene).map_err(named)?;
        if let Some(t) = &scene.transfer {
            TransferFunction::new(&t.points).map_err(|e| named(e.into()))?;
        }
        if let Some(i) = &scene.importance {
            PiecewiseLinear::non_negative(i.points.clone()).map_err(|e| named(e.into()))?;
        }
        Ok(scene)
    }

    /// The scene as TOML that [`Scene::parse`] reads back to the same scene (`bonvol view` saves it
    /// beside a framebuffer, so `bonvol render` can redo the view). Numbers are written as the
    /// shortest decimal that reads back to the same `f32` (0.9, not 0.8999999761581421).
    pub fn to_toml(&self) -> String {
        let mut value = toml::Value::try_from(self).expect("a scene is plain data");
        shortest_floats(&mut value);
        toml::to_string(&value).expect("a scene is plain data")
    }

    /// The same view with zero error: the paper's rule at τ = 0 (only exact fits are coarse), no
    /// importance, the accurate integrator, no early ray termination (a ray stops only when its
    /// opacity rounds to 1 in f32, transmittance below 6e−8) — what the `cpu` method renders as the
    /// reference every comparison (sweep, viewer, tests) is measured against.
    pub fn reference(&self) -> Scene {
        let mut s = self.clone();
        s.selection.use_paper_rule(0.0);
        s.selection.use_importance = false;
        s.render.integrator = crate::optics::Integrator::Accurate;
        s.render.termination = 1.0;
        s
    }

    pub fn load(spec: &str) -> Result<Scene, SceneError> {
        if let Some((name, text)) = PRESETS.iter().find(|p| p.0 == spec) {
            return Scene::parse(text, &format!("preset {name}"));
        }
        let path = Path::new(spec);
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Parse {
            path: spec.to_string(),
            msg: format!("{e} (not a file, nor a preset: {})", PRESETS.map(|p| p.0).join(", ")),
        })?;
        Scene::parse(&text, spec)
    }

    /// Loads the volume, builds the tree and selection, places the camera.
    pub fn prepare(&self) -> Result<Prepared, SceneError> {
        let (volume, label) = self.load_volume()?;
        Prepared::new(self.clone(), volume, label)
    }

    /// The volume the scene names, loaded (or generated), and its label.
    pub fn load_volume(&self) -> Result<(Volume, String), SceneError> {
        let (v, label) = match (&self.data.dataset, &self.data.synthetic) {
            (Some(_), Some(_)) => return Err(SceneError::Invalid("[data] has both dataset and synthetic".into())),
            (Some(d), None) => {
                let path: PathBuf = io::resolve(d)?;
                (io::load_series(&path, self.data.series.as_deref())?, d.clone())
            }
            (None, s) => {
                let syn = Synthetic::parse(s.as_deref().unwrap_or("hipip-like"))?;
                (syn.generate()?, syn.to_string())
            }
        };
        if self.data.downsample_xy {
            return Ok((downsample_xy(&v)?, format!("{label} (2×2 in-plane average)")));
        }
        Ok((v, label))
    }
}

/// 2×2 averaging in x and y (the paper's 128×128×113 CT head from the 256×256×113 one).
pub fn downsample_xy(v: &Volume) -> Result<Volume, crate::volume::VolumeError> {
    let [nx, ny, nz] = v.dims();
    let (mx, my) = (nx / 2, ny / 2);
    let mut data = Vec::with_capacity(mx * my * nz * v.time_steps());
    for t in 0..v.time_steps() {
        let f = v.frame(t)?;
        for z in 0..nz {
            for y in 0..my {
                for x in 0..mx {
                    let at = |dx, dy| f.get(v.index(2 * x + dx, 2 * y + dy, z));
                    data.push(0.25 * (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1)));
                }
            }
        }
    }
    let sp = v.spacing();
    Volume::new([mx, my, nz], v.time_steps(), [sp[0] * 2.0, sp[1] * 2.0, sp[2]], crate::volume::VoxelType::F32, data)
}

/// Range checks the TOML types cannot express.
pub(crate) fn validate(s: &Scene) -> Result<(), SceneError> {
    let bad = |m: String| Err(SceneError::Invalid(m));
    let finite = |v: f32| v.is_finite();
    let sel = &s.selection;
    if !(finite(sel.tolerance) && sel.tolerance >= 0.0) {
        return bad(format!("selection.tolerance {} must be ≥ 0", sel.tolerance));
    }
    if !(finite(sel.max_error) && (0.0..=1.0).contains(&sel.max_error)) {
        return bad(format!("selection.max_error {} must be in [0, 1]", sel.max_error));
    }
    match sel.error_model {
        ErrorModel::Optical if sel.tolerance > 0.0 => {
            return bad(format!(
                "selection.tolerance {} is the paper rule's: set selection.error_model = \"paper\", or give the \
                 optical model a target image RMS with selection.max_error",
                sel.tolerance
            ))
        }
        ErrorModel::Paper if sel.max_error > 0.0 => {
            return bad(format!(
                "selection.max_error {} is the optical model's: set selection.error_model = \"optical\"",
                sel.max_error
            ))
        }
        _ => {}
    }
    let im = &s.image;
    if im.width == 0 || im.height == 0 || im.width > 16384 || im.height > 16384 {
        return bad(format!("image size {}x{} must be 1..=16384 per side", im.width, im.height));
    }
    if !im.background.iter().all(|c| (0.0..=1.0).contains(c)) {
        return bad(format!("image.background {:?} must be in [0, 1]", im.background));
    }
    let c = &s.camera;
    if !(finite(c.zoom) && c.zoom > 0.0) {
        return bad(format!("camera.zoom {} must be > 0", c.zoom));
    }
    if !(finite(c.fov) && c.fov > 0.0 && c.fov < 179.0) {
        return bad(format!("camera.fov {} must be in (0, 179) degrees", c.fov));
    }
    if !(finite(c.azimuth) && finite(c.elevation) && finite(c.roll)) {
        return bad("camera angles must be finite".into());
    }
    if let Some(d) = c.distance {
        if !(finite(d) && d > 0.0) {
            return bad(format!("camera.distance {d} must be > 0"));
        }
    }
    let r = &s.render;
    if !(finite(r.tolerance) && r.tolerance > 0.0) {
        return bad(format!("render.tolerance {} must be > 0", r.tolerance));
    }
    if !(r.termination > 0.0 && r.termination <= 1.0) {
        return bad(format!("render.termination {} must be in (0, 1]", r.termination));
    }
    if !(finite(r.depth_cue) && (0.0..=1.0).contains(&r.depth_cue)) {
        return bad(format!("render.depth_cue {} must be in [0, 1]", r.depth_cue));
    }
    if let Some(clip) = s.selection.clip {
        if !clip.iter().all(|v| v.is_finite()) || (0..3).any(|a| clip[a] > clip[a + 3]) {
            return bad(format!("selection.clip {clip:?} must be finite with lo ≤ hi"));
        }
    }
    let sh = &s.shading;
    let unit = [sh.ambient, sh.diffuse, sh.specular, sh.opacity];
    let ok = unit.iter().all(|v| finite(*v) && *v >= 0.0)
        && finite(sh.shininess)
        && sh.shininess >= 0.0
        && finite(sh.min_gradient);
    if !ok {
        return bad("shading coefficients must be finite and ≥ 0".into());
    }
    if !sh.light.iter().all(|v| v.is_finite()) || Vec3::from(sh.light).length() == 0.0 {
        return bad(format!("shading.light {:?} must be a non-zero direction", sh.light));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `scenes/reference.toml` read as it stands is the default scene, and it names every key a
    /// scene has (with each optional one set), as a setting or a commented-out line.
    #[test]
    fn the_reference_scene_documents_every_key() {
        let text = include_str!("../scenes/reference.toml");
        assert_eq!(Scene::parse(text, "reference.toml").unwrap().to_toml(), Scene::default().to_toml());
        let mut full = Scene::default();
        (full.data.dataset, full.data.series, full.data.synthetic) =
            (Some("x".into()), Some("1.2".into()), Some("sphere".into()));
        full.transfer = Some(TransferSpec { points: vec![[0.0; 5]], normalized: false });
        full.importance = Some(ImportanceSpec { points: vec![[0.0, 1.0]], normalized: false });
        (full.selection.clip, full.camera.distance, full.shading.range) = (Some([0.0; 6]), Some(3.0), Some([0.0, 1.0]));
        let keys: toml::Table = toml::from_str(&full.to_toml()).unwrap();
        // Commented-out settings (`# key = …`, `# [table]`) taken in; prose stays a comment.
        let is_name = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_lowercase() || c == '_');
        let uncommented: Vec<&str> = text
            .lines()
            .map(|l| match l.strip_prefix("# ") {
                Some(r) if r.strip_prefix('[').and_then(|r| r.strip_suffix(']')).is_some_and(is_name) => r,
                Some(r) if r.split_once(" = ").is_some_and(|(k, _)| is_name(k)) => r,
                _ => l,
            })
            .collect();
        let documented: toml::Table = toml::from_str(&uncommented.join("\n")).unwrap();
        for (table, entries) in &keys {
            let doc = documented.get(table).and_then(|t| t.as_table());
            let doc = doc.unwrap_or_else(|| panic!("[{table}] is not in scenes/reference.toml"));
            for key in entries.as_table().unwrap().keys() {
                assert!(doc.contains_key(key), "{table}.{key} is not in scenes/reference.toml");
            }
        }
    }

    /// Saved scenes carry short numbers and read back to the same scene, number for number.
    #[test]
    fn saved_scenes_are_short_and_exact() {
        for name in ["default", "neghip", "hipip", "cthead", "cthead-bone"] {
            let mut s = Scene::load(name).unwrap();
            s.camera.azimuth = 0.9;
            s.camera.zoom = 1.3;
            s.shading.specular = 0.1;
            let text = s.to_toml();
            assert!(!text.contains("9999") && !text.contains("0000001"), "{name}: long numbers in\n{text}");
            assert!(text.contains("azimuth = 0.9"), "{name}:\n{text}");
            let back = Scene::parse(&text, "saved").unwrap();
            assert_eq!(back.to_toml(), text, "{name}: not a fixed point");
            assert_eq!((back.camera.azimuth, back.camera.zoom, back.shading.specular), (0.9, 1.3, 0.1));
            let points = |s: &Scene| s.transfer.as_ref().map(|t| t.points.clone());
            assert_eq!(points(&back), points(&s), "{name}: transfer function changed");
        }
    }
}

//! A scene prepared to render: the volume loaded, the transfer function and importance resolved,
//! the tree built, the selection made and the camera placed — the same inputs for every method —
//! and the changes a viewer makes to it afterwards (a new camera, a new selection) without loading
//! again. [`WorldFrame`] maps sample indices to world space.

use crate::camera::{Camera, CameraParams, Projection};
use crate::distributed::shared::SharedTop;
use crate::error_model::{ImageErrorModel, Sensitivity, ShadingBound};
use crate::optics::{Optics, Shading};
use crate::piecewise::{PiecewiseLinear, ZeroTable};
use crate::scene::{validate, CameraSpec, ErrorModel, ImageSpec, Scene, SceneError, SelectionSpec, ShadingSpec};
use crate::selection::{ClipBox, Selection, SelectionParams};
use crate::transfer::TransferFunction;
use crate::tree::BonTree;
use crate::volume::{SampleSlice, Stats, Volume};
use glam::Vec3;
use std::sync::Arc;
use std::time::Instant;

/// Maps between sample indices and world space (see [`crate::camera`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldFrame {
    /// Spacing ÷ the smallest spacing: world units per index step.
    pub scale: Vec3,
    /// World position of sample index 0.
    pub origin: Vec3,
}

impl WorldFrame {
    pub fn of(v: &Volume) -> WorldFrame {
        let sp = Vec3::from(v.spacing());
        let scale = sp / sp.min_element();
        let extent = Vec3::from(v.cells().map(|c| c as f32)) * scale;
        WorldFrame { scale, origin: -0.5 * extent }
    }

    pub fn to_index(&self, w: Vec3) -> Vec3 {
        (w - self.origin) / self.scale
    }

    pub fn to_world(&self, i: Vec3) -> Vec3 {
        self.origin + i * self.scale
    }

    /// Half the world diagonal of the volume.
    pub fn radius(&self) -> f32 {
        self.origin.length()
    }
}

/// A scene ready to render: the same inputs for every method.
#[derive(Debug)]
pub struct Prepared {
    pub scene: Scene,
    pub label: String,
    pub volume: Volume,
    pub tree: BonTree,
    pub selection: Selection,
    pub camera: Camera,
    pub optics: Optics,
    pub world: WorldFrame,
    /// The frame the camera orbits: the volume's, or for a part of a distributed volume the whole's.
    pub orbit: WorldFrame,
    /// For a part of a distributed volume, the shared nodes above it (and the whole's statistics).
    pub part: Option<Arc<SharedTop>>,
    pub time_step: usize,
    pub background: [f32; 3],
    /// Seconds to build the tree and the selection.
    pub tree_seconds: f64,
    /// What the camera's zoom is multiplied by: with the derived default transfer function, the
    /// zoom that frames the part of the volume it shows ([`crate::framing::framing_zoom`]); 1 with a
    /// scene's own.
    pub framing: f32,
}

/// What a rank of a distributed volume knows of the whole when it prepares its part
/// ([`Prepared::part`]).
pub struct WholeVolume<'a> {
    /// The whole volume's frame, which the camera orbits.
    pub world: WorldFrame,
    /// The whole volume's statistics (σ for the tolerance, the range a normalised transfer function
    /// or importance spans).
    pub stats: Stats,
    /// The part's first sample in the whole volume.
    pub offset: [u32; 3],
    /// Makes the shared nodes from the part's tree (collective over the ranks).
    pub shared: &'a dyn Fn(&BonTree) -> Result<SharedTop, SceneError>,
    /// For a scene without its own transfer function: the one derived from the whole volume, and
    /// the samples it shows per plane of the whole (what the default view is framed by).
    pub derived: Option<(TransferFunction, [Vec<u64>; 3])>,
}

impl Prepared {
    pub fn new(scene: Scene, volume: Volume, label: String) -> Result<Prepared, SceneError> {
        Prepared::build(scene, volume, label, None)
    }

    /// One rank's part of a distributed volume: its tree, the selection of its regions under the
    /// shared nodes, the camera and transfer function of the whole and no background (the ranks'
    /// images are composited before it is added).
    pub fn part(scene: Scene, volume: Volume, label: String, whole: WholeVolume) -> Result<Prepared, SceneError> {
        Prepared::build(scene, volume, label, Some(whole))
    }

    fn build(scene: Scene, volume: Volume, label: String, whole: Option<WholeVolume>) -> Result<Prepared, SceneError> {
        let step = scene.data.time_step;
        let frame = volume.frame(step)?;
        let stats = whole.as_ref().map_or_else(|| crate::volume::stats_of(frame), |w| w.stats);
        let tf = match whole.as_ref().and_then(|w| w.derived.as_ref()) {
            Some((tf, _)) if scene.transfer.is_none() => tf.clone(),
            _ => resolve_transfer(&scene, &volume, step, &stats)?,
        };
        let importance = importance_of(&scene, &stats)?;
        validate(&scene)?;
        if let (Some(c), None) = (scene.selection.clip, &whole) {
            let cells = volume.cells();
            if (0..3).any(|a| c[a + 3] <= 0.0 || c[a] >= cells[a] as f32) {
                return Err(SceneError::Invalid(format!(
                    "selection.clip {c:?} leaves nothing of the volume, which spans sample indices [0, 0, 0]–{cells:?}"
                )));
            }
        }
        let (world, orbit, framing) = frames(&scene, &volume, frame, &tf, whole.as_ref());
        let camera = place_camera(&scene.camera, &scene.image, &orbit, framing);
        let start = Instant::now();
        let tree = BonTree::build(&volume, step, importance.as_ref())?;
        let part = match &whole {
            None => None,
            Some(w) => Some(Arc::new((w.shared)(&tree)?)),
        };
        let view = (&camera, &world, &scene.shading);
        let selection = select(&tree, frame, volume.dims(), &scene.selection, &tf, view, part.clone());
        let tree_seconds = start.elapsed().as_secs_f64();
        let optics = make_optics(&scene, tf, &camera);
        Ok(Prepared {
            background: if part.is_some() { [0.0; 3] } else { scene.image.background },
            scene,
            label,
            volume,
            tree,
            selection,
            camera,
            optics,
            world,
            orbit,
            part,
            time_step: step,
            tree_seconds,
            framing,
        })
    }

    /// The volume's cells in sample-index space (cell `i` spans `[i, i+1]`), cut by the clip box:
    /// what every renderer draws.
    pub fn clipped_box(&self) -> (Vec3, Vec3) {
        let c = self.tree.cells();
        let (mut lo, mut hi) = (Vec3::ZERO, Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32));
        if let Some(clip) = &self.selection.params().clip {
            lo = lo.max(Vec3::from(clip.lo));
            hi = hi.min(Vec3::from(clip.hi));
        }
        (lo, hi)
    }

    /// Takes a new camera and image size. The selection is made again only when the image covers
    /// another area of the volume (a zoom): the optical error model's budget depends on that alone.
    pub fn set_camera(&mut self, camera: CameraSpec, image: ImageSpec) {
        self.camera = place_camera(&camera, &image, &self.orbit, self.framing);
        self.background = if self.part.is_some() { [0.0; 3] } else { image.background };
        self.scene.camera = camera;
        self.scene.image = image;
        // The light is given in camera space: it turns with the camera.
        if let Some(sh) = &mut self.optics.shading {
            sh.light_dir = light_dir(&self.scene.shading, &self.camera);
        }
        let area = self.selection.params().image_error.as_ref().map(|m| m.view_area);
        if area.is_some_and(|a| a != view_area(&self.camera)) {
            self.set_selection(self.scene.selection.clone());
        }
    }

    /// Takes the scene's transfer function, integrator and shading (a viewer's edit): new optics
    /// and a new selection over the same volume and tree. A scene that names its transfer function
    /// is not framed by the derived one's extent (as `Prepared::new` would not frame it), so the
    /// camera is placed again.
    pub fn set_optics(&mut self, scene: &Scene) -> Result<(), SceneError> {
        // The tree's are the rendered step's samples' (no pass over them per edit).
        let stats = self.part.as_ref().map_or(self.tree.stats(), |p| p.stats);
        let tf = resolve_transfer(scene, &self.volume, self.time_step, &stats)?;
        validate(scene)?;
        self.scene.transfer = scene.transfer.clone();
        self.scene.render = scene.render.clone();
        self.scene.shading = scene.shading.clone();
        if scene.transfer.is_some() && self.framing != 1.0 {
            self.framing = 1.0;
            self.camera = place_camera(&self.scene.camera, &self.scene.image, &self.orbit, self.framing);
        }
        self.optics = make_optics(&self.scene, tf, &self.camera);
        self.set_selection(self.scene.selection.clone());
        Ok(())
    }

    /// Takes a new error model and target, importance use and clip box: a new selection over the
    /// same tree.
    pub fn set_selection(&mut self, spec: SelectionSpec) {
        let view = (&self.camera, &self.world, &self.scene.shading);
        let dims = self.volume.dims();
        self.selection = select(&self.tree, self.samples(), dims, &spec, &self.optics.tf, view, self.part.clone());
        self.scene.selection = spec;
    }

    /// The samples of the rendered time step.
    pub fn samples(&self) -> SampleSlice<'_> {
        self.volume.frame(self.time_step).expect("time step validated in Prepared::new")
    }
}

/// The scene's importance function, its points mapped onto the data range `stats` spans when they
/// are fractions of it.
fn importance_of(scene: &Scene, stats: &Stats) -> Result<Option<PiecewiseLinear>, SceneError> {
    let Some(i) = &scene.importance else { return Ok(None) };
    let f = PiecewiseLinear::non_negative(i.points.clone())?;
    if !i.normalized {
        return Ok(Some(f));
    }
    let span = (stats.max - stats.min).max(f32::MIN_POSITIVE);
    Ok(Some(PiecewiseLinear::non_negative(f.points().iter().map(|p| [stats.min + p[0] * span, p[1]]).collect())?))
}

/// The volume's world frame, the frame the camera orbits (the whole volume's, for a part) and the
/// default view's zoom: with the derived transfer function, the one that frames what it shows.
fn frames(
    scene: &Scene,
    volume: &Volume,
    frame: SampleSlice,
    tf: &TransferFunction,
    whole: Option<&WholeVolume>,
) -> (WorldFrame, WorldFrame, f32) {
    let (world, orbit) = match whole {
        None => (WorldFrame::of(volume), WorldFrame::of(volume)),
        Some(w) => {
            let offset = Vec3::from(w.offset.map(|v| v as f32));
            (WorldFrame { scale: w.world.scale, origin: w.world.origin + offset * w.world.scale }, w.world)
        }
    };
    let unframed = || place_camera(&scene.camera, &scene.image, &orbit, 1.0);
    let framing = match (&scene.transfer, whole) {
        (Some(_), _) => 1.0,
        (None, None) => crate::framing::framing_zoom(volume, frame, tf, &world, &unframed()),
        (None, Some(w)) => w.derived.as_ref().map_or(1.0, |d| crate::framing::framing_from(&d.1, &orbit, &unframed())),
    };
    (world, orbit, framing)
}

/// The transfer function a scene asks for on time step `step`: its own (rescaled from fractions
/// of the data range when it says so), or the one derived from the data's histogram.
fn resolve_transfer(
    scene: &Scene,
    volume: &Volume,
    step: usize,
    stats: &Stats,
) -> Result<TransferFunction, SceneError> {
    Ok(match &scene.transfer {
        None => TransferFunction::default_for(volume, step),
        Some(t) => {
            let tf = TransferFunction::new(&t.points)?;
            if t.normalized {
                tf.rescaled(stats.min, stats.max)
            } else {
                tf
            }
        }
    })
}

/// The optical model of a scene's transfer function, integrator and shading, lit for `camera`.
fn make_optics(scene: &Scene, tf: TransferFunction, camera: &Camera) -> Optics {
    let sh = &scene.shading;
    let shading = sh.enabled.then(|| Shading {
        ambient: sh.ambient,
        diffuse: sh.diffuse,
        specular: sh.specular,
        shininess: sh.shininess,
        opacity: sh.opacity,
        range: sh.range.unwrap_or([f32::NEG_INFINITY, f32::INFINITY]),
        min_gradient: sh.min_gradient,
        gradient: sh.gradient,
        light_dir: light_dir(sh, camera),
        light_colour: sh.light_colour,
    });
    let mut optics = Optics::new(tf, scene.render.integrator, shading);
    optics.tolerance = scene.render.tolerance;
    optics.termination = scene.render.termination;
    optics
}

/// The selection a scene asks for (importance only where the tree has an importance function). The
/// image error model is always given, so every selection predicts its image RMS.
fn select(
    tree: &BonTree,
    samples: SampleSlice,
    dims: [usize; 3],
    spec: &SelectionSpec,
    tf: &TransferFunction,
    (camera, world, shading): (&Camera, &WorldFrame, &ShadingSpec),
    part: Option<Arc<SharedTop>>,
) -> Selection {
    // A part's clip box in its own sample indices.
    let offset = part.as_ref().map_or([0.0; 3], |p| p.offset.map(|v| v as f32));
    let at = |c: &[f32; 6], i: usize| [0, 1, 2].map(|a| c[i + a] - offset[a]);
    let clip = spec.clip.map(|c| ClipBox { lo: at(&c, 0), hi: at(&c, 3) });
    let stats = part.as_ref().map_or(tree.stats(), |p| p.stats);
    let image_error = ImageErrorModel {
        sensitivity: Arc::new(Sensitivity::new(tf, stats.min, stats.max)),
        view_area: view_area(camera),
        scale: world.scale.to_array(),
        shading: shading.enabled.then(|| ShadingBound {
            range: shading.range.unwrap_or([f32::NEG_INFINITY, f32::INFINITY]),
            span: shading.diffuse + shading.specular,
        }),
    };
    let params = SelectionParams {
        tolerance: spec.tolerance,
        max_error: (spec.error_model == ErrorModel::Optical).then_some(spec.max_error),
        use_importance: spec.use_importance && tree.importance().is_some(),
        clip,
        opacity: Some(ZeroTable::of(&tf.opacity())),
        image_error: Some(image_error),
        part,
    };
    Selection::new(tree, samples, dims, params)
}

/// The direction toward the light in world space, from the scene's (camera space: x right, y up,
/// z toward the viewer).
fn light_dir(sh: &ShadingSpec, camera: &Camera) -> Vec3 {
    let l = Vec3::from(sh.light).normalize_or(Vec3::Z);
    (camera.right * l.x + camera.up * l.y - camera.forward * l.z).normalize()
}

/// The area of the image plane the image covers, in world units², at the volume's centre.
fn view_area(camera: &Camera) -> f64 {
    let half = match camera.projection {
        Projection::Ortho => camera.half_height,
        Projection::Persp => camera.half_height * camera.eye.length(),
    } as f64;
    let aspect = camera.width as f64 / camera.height.max(1) as f64;
    4.0 * half * half * aspect
}

/// The camera a scene asks for, around the volume's bounding sphere.
fn place_camera(c: &CameraSpec, image: &ImageSpec, world: &WorldFrame, framing: f32) -> Camera {
    let params = CameraParams {
        projection: c.projection,
        azimuth_deg: c.azimuth,
        elevation_deg: c.elevation,
        zoom: c.zoom * framing,
        fov_y_deg: c.fov,
        roll_deg: c.roll,
        distance: c.distance,
    };
    Camera::orbit(&params, world.radius(), image.width, image.height)
}

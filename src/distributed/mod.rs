//! Sort-last distributed rendering: the volume divided among ranks along the BON tree's own split
//! planes ([`partition`]), each rank holding, fitting and drawing only its box, the nodes above the
//! boxes fitted from all ranks' sums and decided alike on every rank ([`shared`]), and the ranks'
//! images composited in visibility order by binary swap or direct send ([`composite`]).

pub mod comm;
pub mod composite;
#[cfg(feature = "mpi")]
pub mod mpi_ranks;
pub mod partition;
pub mod shared;

use crate::cpu;
use crate::framebuffer::Framebuffer;
use crate::prepared::{Prepared, WholeVolume, WorldFrame};
use crate::scene::{ErrorModel, Scene, SceneError};
use crate::selection::SelectionCounts;
use crate::transfer::{SamplePasses, TransferFunction};
use crate::volume::{SampleSlice, Stats, Volume};
use crate::with_samples;
use comm::{Communicator, Reduce};
use partition::{low_side_first, PartBox, Partition, PartitionError};
use shared::SharedTop;
use std::time::Instant;

/// Why a distributed frame could not be made.
#[derive(Debug, thiserror::Error)]
pub enum DistributedError {
    #[error("{0}")]
    Scene(#[from] SceneError),
    #[error("{0}")]
    Partition(#[from] PartitionError),
    /// A scene the ranks cannot render apart as one process would.
    #[error("--distributed: {0}")]
    Unsupported(String),
    /// The method failed on this rank's part.
    #[error("{0}")]
    Render(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// Draws one rank's part: its image (premultiplied, over no background), work counters and seconds.
pub type DrawPart<'a> = &'a mut dyn FnMut(&Prepared) -> Result<(Framebuffer, cpu::Counts, f64), DistributedError>;

/// One distributed frame: the image on rank 0, and the work and times of all ranks.
#[derive(Debug)]
pub struct DistributedFrame {
    /// The composited image over the background (rank 0 only).
    pub image: Option<Framebuffer>,
    pub label: String,
    pub ranks: usize,
    /// This rank's box of cells.
    pub part: PartBox,
    /// The selection's counts summed over the ranks (a shared node counted once).
    pub counts: SelectionCounts,
    /// The ray casters' counters summed over the ranks.
    pub work: cpu::Counts,
    /// The predicted image RMS of the whole selection.
    pub predicted_rms: Option<f64>,
    /// Slowest rank's seconds: loading its part, building its tree and selection (shared nodes
    /// included), casting its rays, waiting for the slowest rank's rays (load imbalance), and
    /// compositing (with the gather to rank 0).
    pub load_seconds: f64,
    pub tree_seconds: f64,
    pub render_seconds: f64,
    pub wait_seconds: f64,
    pub composite_seconds: f64,
    /// The frame: rays, the wait and compositing, the slowest rank's sum.
    pub seconds: f64,
}

/// Refuses what the ranks would draw differently from one process: shading (its gradients need
/// samples across the parts' faces) and the optical rule at a non-zero target (it ranks every
/// region against every other).
pub fn check_scene(scene: &Scene) -> Result<(), DistributedError> {
    let unsupported = |m: &str| Err(DistributedError::Unsupported(m.into()));
    if scene.shading.enabled {
        return unsupported("shaded scenes are not rendered distributed (gradients need samples across the parts' faces): use --shading off");
    }
    if scene.selection.error_model == ErrorModel::Optical && scene.selection.max_error > 0.0 {
        return unsupported(
            "the optical rule ranks all regions together: use --max-error 0 or the paper rule (--tolerance)",
        );
    }
    Ok(())
}

/// Renders `scene` on every rank of `comm`, each drawing its part of the volume with `draw`, and
/// composites the images on rank 0. Collective.
pub fn render(scene: &Scene, comm: &dyn Communicator, draw: DrawPart) -> Result<DistributedFrame, DistributedError> {
    check_scene(scene)?;
    let start = Instant::now();
    let loaded = load_part(scene, comm)?;
    let load_seconds = start.elapsed().as_secs_f64();
    let (partition, me, stats) = (&loaded.partition, loaded.me, loaded.stats);
    let shared = |tree: &crate::tree::BonTree| {
        SharedTop::build(partition, comm, tree, stats).map_err(|e| SceneError::Invalid(e.to_string()))
    };
    let mut part_scene = scene.clone();
    part_scene.data.time_step = 0;
    let whole = WholeVolume { world: loaded.world, stats, offset: me.lo, shared: &shared, derived: loaded.derived };
    let p = Prepared::part(part_scene, loaded.volume, loaded.label.clone(), whole)?;

    let (fb, work, render_seconds) = draw(&p)?;
    // The ranks wait for the slowest before they composite: what that costs is load imbalance, not
    // compositing, and is reported apart.
    let t = Instant::now();
    comm.all_reduce(&mut [0.0], Reduce::Sum);
    let wait_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let image = composite_image(&p, partition, comm, fb, scene.image.background);
    let composite_seconds = t.elapsed().as_secs_f64();

    let levels = crate::tree::BonNode::new([0; 3], partition.cells()).level() as usize + 1;
    let counts = sum_counts(p.selection.counts(), levels, comm);
    let mut sums = [work.rays, work.segments, work.cells, work.regions].map(|v| v as f64);
    comm.all_reduce(&mut sums, Reduce::Sum);
    let [rays, segments, cells, regions] = sums.map(|v| v as u64);
    let mut total = [p.selection.predicted_total().unwrap_or(0.0)];
    comm.all_reduce(&mut total, Reduce::Sum);
    let predicted_rms = p.selection.params().image_error.as_ref().map(|m| m.rms(total[0]));
    let frame = render_seconds + wait_seconds + composite_seconds;
    let mut times = [load_seconds, p.tree_seconds, render_seconds, wait_seconds, composite_seconds, frame];
    comm.all_reduce(&mut times, Reduce::Max);
    Ok(DistributedFrame {
        image,
        label: loaded.label,
        ranks: comm.size(),
        part: me,
        counts,
        work: cpu::Counts { rays, segments, cells, regions },
        predicted_rms,
        load_seconds: times[0],
        tree_seconds: times[1],
        render_seconds: times[2],
        wait_seconds: times[3],
        composite_seconds: times[4],
        seconds: times[5],
    })
}

/// This rank's part of the scene's volume, with what it knows of the whole.
struct LoadedPart {
    partition: Partition,
    me: PartBox,
    /// The part's samples (its box's cells' samples, one time step), the range widened to the
    /// whole's so the tables the methods make over it are the ones one process makes.
    volume: Volume,
    world: WorldFrame,
    stats: Stats,
    derived: Option<(TransferFunction, [Vec<u64>; 3])>,
    label: String,
}

/// Loads the volume for parts (raw data mapped and not scanned whole: this rank reads its part of
/// the file only), divides it, cuts this rank's part and reduces the whole's statistics (and, for a
/// scene without its own, the derived transfer function) over the ranks. Collective.
fn load_part(scene: &Scene, comm: &dyn Communicator) -> Result<LoadedPart, DistributedError> {
    let (volume, label) = {
        let _parts = crate::io::raw::PartLoads::begin();
        scene.load_volume()?
    };
    let cells = volume.cells().map(|c| c as u32);
    if let Some(c) = scene.selection.clip {
        if (0..3).any(|a| c[a + 3] <= 0.0 || c[a] >= cells[a] as f32) {
            return Err(SceneError::Invalid(format!("selection.clip {c:?} leaves nothing of the volume")).into());
        }
    }
    let partition = Partition::new(cells, comm.size())?;
    let me = partition.part(comm.rank());
    let (lo, n) = (me.lo.map(|v| v as usize), me.cells().map(|c| c as usize + 1));
    let mut part = volume.part(scene.data.time_step, lo, n).map_err(SceneError::from)?;
    let (world, grid) = (WorldFrame::of(&volume), (volume.dims(), volume.spacing()));
    drop(volume);
    let owned = Owned::new(&part, me, cells, comm);
    let (stats, count) = owned.stats();
    let derived = scene.transfer.is_none().then(|| owned.derived((stats, count), grid, me.lo));
    part.widen_range(stats.min, stats.max);
    Ok(LoadedPart { partition, me, volume: part, world, stats, derived, label })
}

/// Composites every rank's image of its part in the view's front-to-back order; rank 0 gets the
/// whole image over `background`. Collective.
fn composite_image(
    p: &Prepared,
    partition: &Partition,
    comm: &dyn Communicator,
    fb: Framebuffer,
    background: [f32; 3],
) -> Option<Framebuffer> {
    let cam = &p.camera;
    let eye = (cam.projection == crate::camera::Projection::Persp).then(|| p.orbit.to_index(cam.eye));
    let forward = cam.forward / p.orbit.scale;
    let order = partition.front_to_back(|a, plane| low_side_first(eye, forward, a, plane));
    let (w, h) = (fb.width, fb.height);
    let rects: Vec<composite::Rect> = (0..partition.ranks()).map(|r| screen_rect(p, partition.part(r))).collect();
    let flat: Vec<f32> = fb.pixels.iter().flatten().copied().collect();
    composite::composite(comm, partition, &order, flat, w as usize, &rects).map(|px| {
        let bg = background;
        let pixels = px
            .chunks_exact(4)
            .map(|c| [c[0] + (1.0 - c[3]) * bg[0], c[1] + (1.0 - c[3]) * bg[1], c[2] + (1.0 - c[3]) * bg[2], c[3]])
            .collect();
        Framebuffer { width: w, height: h, pixels }
    })
}

/// The pixels a part of the volume can cover in the view: the bounding rectangle of its corners'
/// projections and a pixel more (the whole image when a corner is behind a perspective eye).
fn screen_rect(p: &Prepared, b: PartBox) -> composite::Rect {
    let cam = &p.camera;
    let (w, h) = (cam.width as f32, cam.height as f32);
    let whole = composite::Rect { x0: 0, y0: 0, x1: cam.width, y1: cam.height };
    let aspect = w / h;
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for corner in 0..8 {
        let at = glam::Vec3::from([0, 1, 2].map(|a| if corner >> a & 1 == 1 { b.hi[a] } else { b.lo[a] } as f32));
        let d = p.orbit.to_world(at) - cam.eye;
        // Where `Camera::ray` puts it: screen x and y in units of the half height.
        let depth = match cam.projection {
            crate::camera::Projection::Ortho => 1.0,
            crate::camera::Projection::Persp => d.dot(cam.forward),
        };
        if depth <= 1e-6 {
            return whole;
        }
        let (sx, sy) = (d.dot(cam.right) / depth / cam.half_height, d.dot(cam.up) / depth / cam.half_height);
        let px = [(sx / aspect + 1.0) * w / 2.0 - 0.5, (1.0 - sy) * h / 2.0 - 0.5];
        for k in 0..2 {
            lo[k] = lo[k].min(px[k]);
            hi[k] = hi[k].max(px[k]);
        }
    }
    let clamp = |v: f32, n: u32| v.clamp(0.0, n as f32) as u32;
    composite::Rect {
        x0: clamp(lo[0].floor() - 1.0, cam.width),
        y0: clamp(lo[1].floor() - 1.0, cam.height),
        x1: clamp(hi[0].ceil() + 2.0, cam.width),
        y1: clamp(hi[1].ceil() + 2.0, cam.height),
    }
}

/// The samples of a part its rank owns — its cells' lower samples, and the last plane where its
/// box ends at the volume's end — so that every sample of the volume is counted once over the ranks.
struct Owned<'a> {
    frame: SampleSlice<'a>,
    dims: [usize; 3],
    take: [usize; 3],
    comm: &'a dyn Communicator,
}

impl<'a> Owned<'a> {
    fn new(part: &'a Volume, me: PartBox, cells: [u32; 3], comm: &'a dyn Communicator) -> Owned<'a> {
        let take = [0, 1, 2].map(|a| (me.cells()[a] + u32::from(me.hi[a] == cells[a])) as usize);
        Owned { frame: part.data(), dims: part.dims(), take, comm }
    }

    /// Calls `f` on each row of owned samples.
    fn rows(&self, f: &mut dyn FnMut(SampleSlice)) {
        for z in 0..self.take[2] {
            for y in 0..self.take[1] {
                let start = self.dims[0] * (y + self.dims[1] * z);
                f(self.frame.sub(start..start + self.take[0]));
            }
        }
    }

    /// The whole volume's statistics: the count, sum and range, then the squared deviations from
    /// the mean — the two passes [`crate::volume::stats_of`] makes, each summed over the ranks.
    fn stats(&self) -> (Stats, usize) {
        let (mut n, mut sum, mut lo, mut hi) = (0.0f64, 0.0f64, f64::INFINITY, f64::NEG_INFINITY);
        self.rows(&mut |r| {
            with_samples!(r, s => for v in s {
                let v = crate::volume::Sample::value(*v) as f64;
                sum += v;
                lo = lo.min(v);
                hi = hi.max(v);
            });
            n += r.len() as f64;
        });
        let mut add = [n, sum];
        self.comm.all_reduce(&mut add, Reduce::Sum);
        let (mut min, mut max) = ([lo], [hi]);
        self.comm.all_reduce(&mut min, Reduce::Min);
        self.comm.all_reduce(&mut max, Reduce::Max);
        let mean = add[1] / add[0].max(1.0);
        let mut ss = [0.0f64];
        self.rows(&mut |r| r.for_each(|v| ss[0] += (v as f64 - mean).powi(2)));
        self.comm.all_reduce(&mut ss, Reduce::Sum);
        let stats = Stats { min: min[0] as f32, max: max[0] as f32, mean, std: (ss[0] / add[0].max(1.0)).sqrt() };
        (stats, add[0] as usize)
    }

    /// The transfer function one process derives from the whole volume ([`TransferFunction::default_from`]),
    /// and the shown samples per plane its framing needs ([`crate::framing::shown_per_plane`]).
    fn derived(
        &self,
        (stats, count): (Stats, usize),
        (dims, spacing): ([usize; 3], [f32; 3]),
        offset: [u32; 3],
    ) -> (TransferFunction, [Vec<u64>; 3]) {
        let tf = TransferFunction::default_from(self, (stats.min, stats.max), count, (dims, spacing));
        let offset = offset.map(|v| v as usize);
        let mut planes =
            crate::framing::shown_per_plane(self.frame, (self.dims, self.take, offset), &tf, (stats.min, stats.max));
        for (p, n) in planes.iter_mut().zip(dims) {
            p.resize(n, 0);
            let mut all: Vec<f64> = p.iter().map(|&c| c as f64).collect();
            self.comm.all_reduce(&mut all, Reduce::Sum);
            *p = all.into_iter().map(|c| c as u64).collect();
        }
        (tf, planes)
    }
}

impl SamplePasses for Owned<'_> {
    fn histogram(&self, bins: usize, bin: &dyn Fn(f32) -> usize) -> Vec<u64> {
        let mut hist = vec![0.0f64; bins];
        self.rows(&mut |r| r.for_each(|v| hist[bin(v)] += 1.0));
        self.comm.all_reduce(&mut hist, Reduce::Sum);
        hist.into_iter().map(|n| n as u64).collect()
    }

    fn sum(&self, f: &dyn Fn(f32) -> f64) -> f64 {
        let mut total = [0.0f64];
        self.rows(&mut |r| r.for_each(|v| total[0] += f(v)));
        self.comm.all_reduce(&mut total, Reduce::Sum);
        total[0]
    }
}

/// The selection counts summed over the ranks, level by level up to the whole tree's `levels`.
fn sum_counts(c: &SelectionCounts, levels: usize, comm: &dyn Communicator) -> SelectionCounts {
    let mut v = vec![0.0f64; 1 + 4 * levels];
    v[0] = c.coarse_cells as f64;
    for l in &c.by_level {
        let i = 1 + 4 * l.level as usize;
        v[i..i + 4].copy_from_slice(&[l.constant, l.trilinear, l.cells, l.skipped].map(|x| x as f64));
    }
    comm.all_reduce(&mut v, Reduce::Sum);
    let by_level = (0..levels)
        .map(|l| {
            let g = |k: usize| v[1 + 4 * l + k] as u64;
            crate::selection::LevelRegions {
                level: l as u32,
                constant: g(0),
                trilinear: g(1),
                cells: g(2),
                skipped: g(3),
            }
        })
        .collect();
    let mut out = SelectionCounts { coarse_cells: v[0] as u64, by_level, ..Default::default() };
    out.finish();
    out
}

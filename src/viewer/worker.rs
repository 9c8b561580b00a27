//! The viewer's render thread: it owns the [`Renderers`] (so the GPU context) and the prepared scene,
//! renders each job with exactly the code `bonvol render` runs, and hands frames back, so a slow
//! frame (a CPU method on a big volume) never freezes the window. Jobs queued while a frame renders
//! are merged: only the newest view is drawn. It also answers probes of the last frame's pixels
//! ([`crate::probe`]), which need the prepared scene it owns.

use super::transfer_editor::Histogram;
use crate::camera::Camera;
use crate::compare::{compare, Metrics};
use crate::framebuffer::Framebuffer;
use crate::gpu::driver::Messages;
use crate::gpu::ContextOptions;
use crate::prepared::WorldFrame;
use crate::probe::{probe, Probe};
use crate::render::{Method, Renderers};
use crate::scene::{Prepared, Scene};
use crate::transfer::TransferFunction;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// How much of the prepared scene a job invalidates (ordered: a larger change covers a smaller).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Change {
    /// Same scene: just render (another method).
    Nothing,
    Camera,
    Selection,
    /// Transfer function, integrator, shading: new optics and selection on the same volume.
    Optics,
    /// Data (another time step) or importance (the tree's weights): prepared again, from the
    /// volume in memory where the scene reads the same source.
    All,
}

/// What the interface shows of the data and the functions in force, made when they change.
#[derive(Debug, Clone, PartialEq)]
pub struct DataInfo {
    pub histogram: Histogram,
    /// The transfer function drawn, in data units (the derived one where the scene has none).
    pub transfer: Vec<[f32; 5]>,
    /// The function derived from the histogram (the `default` preset).
    pub derived: Vec<[f32; 5]>,
    /// The importance function in force, in data units.
    pub importance: Option<Vec<[f32; 2]>>,
    /// What the scene's zoom is multiplied by (the derived function's framing).
    pub framing: f32,
    /// Index space to world space, and the volume's cells (for boxes and the clip sliders).
    pub world: WorldFrame,
    pub cells: [u32; 3],
}

impl DataInfo {
    /// What `p` shows; the histogram and derived function are taken from `same_data` (made for
    /// the same samples) where given, as each is a pass over the samples.
    fn of(p: &Prepared, same_data: Option<&DataInfo>) -> DataInfo {
        let stats = p.tree.stats();
        let range = (stats.min, stats.max);
        let importance = p.tree.importance().map(|f| f.points().to_vec());
        let (histogram, derived) = match same_data {
            Some(d) => (d.histogram.clone(), d.derived.clone()),
            None => (Histogram::of(p.samples(), range), TransferFunction::default_for(&p.volume, p.time_step).points()),
        };
        DataInfo {
            histogram,
            transfer: p.optics.tf.points(),
            derived,
            importance,
            framing: p.framing,
            world: p.world,
            cells: p.tree.cells(),
        }
    }
}

pub struct Job {
    pub scene: Scene,
    pub change: Change,
    /// Index into [`Method::NAMES`].
    pub method: usize,
    /// Also render the zero-error CPU reference of this view and compare.
    pub reference: bool,
}

/// A finished frame.
pub struct Done {
    /// The frame, or why there is none (the previous one stays on screen).
    pub image: Result<Framebuffer, String>,
    /// The scene that produced it.
    pub scene: Scene,
    pub method: usize,
    /// The frame's recurring cost, and the one-off work it did first that later frames reuse.
    pub seconds: f64,
    pub setup_seconds: f64,
    pub regions: u64,
    /// The selection's predicted image RMS (0 for the methods without one).
    pub predicted_rms: f64,
    /// Segments the CPU methods integrated (0 for the GPU methods, which do not count).
    pub segments: u64,
    /// Time steps of the volume shown (1 for a 3-D one).
    pub time_steps: usize,
    pub against_reference: Option<Metrics>,
    /// What the interface shows of the data (shared until it changes).
    pub info: Option<Arc<DataInfo>>,
    /// The camera the frame was made with.
    pub camera: Option<Camera>,
}

/// What the render thread is asked for.
#[allow(clippy::large_enum_variant)] // one a frame, and the job is moved, not copied around
enum Request {
    Render(Job),
    /// What lies under this pixel of the frame last rendered.
    Probe([u32; 2]),
}

/// What the render thread hands back.
pub enum Reply {
    Frame(Box<Done>),
    /// The probe of the pixel asked for, and the pixel.
    Probe([u32; 2], Option<Probe>),
}

pub struct Worker {
    jobs: Option<Sender<Request>>,
    pub done: Receiver<Reply>,
    thread: Option<JoinHandle<Option<Arc<Messages>>>>,
}

impl Worker {
    /// Starts the thread; `wake` is called after each frame (to wake the event loop).
    pub fn spawn(gpu: ContextOptions, wake: impl Fn() + Send + 'static) -> Worker {
        let (jobs, rx) = channel::<Request>();
        let (tx, done) = channel();
        let thread = std::thread::spawn(move || {
            let mut renderers = Renderers::new(gpu, None);
            let mut prepared: Option<Prepared> = None;
            let mut info: Option<Arc<DataInfo>> = None;
            let answer =
                |p: &Option<Prepared>, px: [u32; 2]| Reply::Probe(px, p.as_ref().and_then(|p| probe(p, px[0], px[1])));
            while let Ok(request) = rx.recv() {
                let mut job = match request {
                    Request::Render(job) => job,
                    Request::Probe(px) => {
                        if tx.send(answer(&prepared, px)).is_err() {
                            break;
                        }
                        wake();
                        continue;
                    }
                };
                // Only the newest view is drawn; a probe asked meanwhile is answered after it.
                let mut asked = None;
                while let Ok(newer) = rx.try_recv() {
                    match newer {
                        Request::Render(newer) => {
                            let change = job.change.max(newer.change);
                            let reference = job.reference || newer.reference;
                            job = Job { change, reference, ..newer };
                        }
                        Request::Probe(px) => asked = Some(px),
                    }
                }
                let mut result = render(&mut renderers, &mut prepared, &job);
                if let Some(p) = prepared.as_ref().filter(|_| job.change >= Change::Optics || info.is_none()) {
                    let same_data = info.as_deref().filter(|_| job.change == Change::Optics);
                    info = Some(Arc::new(DataInfo::of(p, same_data)));
                }
                result.info = info.clone();
                if tx.send(Reply::Frame(Box::new(result))).is_err() {
                    break;
                }
                if let Some(px) = asked {
                    if tx.send(answer(&prepared, px)).is_err() {
                        break;
                    }
                }
                wake();
            }
            let messages = renderers.messages();
            drop(renderers);
            messages
        });
        Worker { jobs: Some(jobs), done, thread: Some(thread) }
    }

    pub fn submit(&self, job: Job) {
        if let Some(j) = &self.jobs {
            let _ = j.send(Request::Render(job));
        }
    }

    /// Asks what lies under pixel `px` of the last frame (answered as [`Reply::Probe`]).
    pub fn probe(&self, px: [u32; 2]) {
        if let Some(j) = &self.jobs {
            let _ = j.send(Request::Probe(px));
        }
    }

    /// Stops the thread after its current frame; returns its GPU context's validation messages.
    pub fn finish(mut self) -> Vec<String> {
        self.jobs = None;
        let messages = self.thread.take().and_then(|t| t.join().ok()).flatten();
        messages.map(|m| m.texts()).unwrap_or_default()
    }
}

/// Whether two scenes read the same volume (all its time steps are in memory).
fn same_source(a: &Scene, b: &Scene) -> bool {
    let (a, b) = (&a.data, &b.data);
    a.dataset == b.dataset && a.series == b.series && a.synthetic == b.synthetic && a.downsample_xy == b.downsample_xy
}

fn render(renderers: &mut Renderers, prepared: &mut Option<Prepared>, job: &Job) -> Done {
    let mut done = Done {
        image: Err(String::new()),
        scene: job.scene.clone(),
        method: job.method,
        seconds: 0.0,
        setup_seconds: 0.0,
        regions: 0,
        predicted_rms: 0.0,
        segments: 0,
        time_steps: 1,
        against_reference: None,
        info: None,
        camera: None,
    };
    let fail = |mut d: Done, e: String| {
        d.image = Err(e);
        d
    };
    match (prepared.as_mut(), job.change) {
        (Some(p), Change::Nothing) => p.scene = job.scene.clone(),
        (Some(p), Change::Camera) => p.set_camera(job.scene.camera.clone(), job.scene.image.clone()),
        (Some(p), Change::Selection) => {
            p.set_selection(job.scene.selection.clone());
            p.set_camera(job.scene.camera.clone(), job.scene.image.clone());
        }
        (Some(p), Change::Optics) => {
            p.set_camera(job.scene.camera.clone(), job.scene.image.clone());
            p.scene.selection = job.scene.selection.clone();
            if let Err(e) = p.set_optics(&job.scene) {
                return fail(done, e.to_string());
            }
        }
        (Some(p), Change::All) if same_source(&p.scene, &job.scene) => {
            // Another time step or importance function of the volume in memory: made again
            // from its samples, nothing read again.
            let old = prepared.take().expect("checked above");
            match Prepared::new(job.scene.clone(), old.volume, old.label) {
                Ok(p) => *prepared = Some(p),
                Err(e) => return fail(done, e.to_string()),
            }
        }
        _ => match job.scene.prepare() {
            Ok(p) => *prepared = Some(p),
            Err(e) => return fail(done, e.to_string()),
        },
    }
    let p = prepared.as_ref().expect("prepared above");
    done.time_steps = p.volume.time_steps();
    done.camera = Some(p.camera);
    let method = Method::parse(Method::NAMES[job.method]).expect("a known method");
    match renderers.render(p, &method) {
        Ok(frame) => {
            done.seconds = frame.seconds;
            done.setup_seconds = frame.setup_seconds;
            done.segments = frame.counts.segments;
            done.regions = if method.uses_selection() { p.selection.counts().regions } else { 0 };
            done.predicted_rms = if method.uses_selection() { p.selection.predicted_rms().unwrap_or(0.0) } else { 0.0 };
            if job.reference {
                let reference = job
                    .scene
                    .reference()
                    .prepare()
                    .map_err(|e| e.to_string())
                    .and_then(|r| renderers.render(&r, &Method::Cpu).map_err(|e| e.to_string()));
                match reference {
                    Ok(r) => done.against_reference = compare(&r.image, &frame.image).ok(),
                    Err(e) => return fail(done, format!("reference: {e}")),
                }
            }
            done.image = Ok(frame.image);
        }
        Err(e) => return fail(done, e.to_string()),
    }
    done
}

//! The default view's framing: with no transfer function of its own, a scene shows what the
//! derived default makes visible, and the camera zooms so that part fills the view instead of the
//! whole volume's bounding sphere (an MR head inside a box of noise, a CT head above its table).

use crate::camera::Camera;
use crate::piecewise::ZeroTable;
use crate::scene::WorldFrame;
use crate::transfer::TransferFunction;
use crate::volume::{SampleSlice, Volume};
use glam::Vec3;

/// The zoom at which the part of the volume that `tf` does not make transparent fills `camera`'s
/// view (placed at zoom 1): the box holding 99 % of its samples, projected with the camera about the
/// centre it orbits (so an off-centre object stays in view), at least 1 and at most 4. Data that is
/// transparent everywhere keeps zoom 1.
pub fn framing_zoom(
    volume: &Volume,
    samples: SampleSlice,
    tf: &TransferFunction,
    world: &WorldFrame,
    camera: &Camera,
) -> f32 {
    let stats = crate::volume::stats_of(samples);
    let zero = ZeroTable::new(&tf.opacity(), stats.min, stats.max, 4096);
    let dims = volume.dims();
    let [nx, ny, _] = dims;
    // Per axis, how many shown samples each index plane holds; the box keeps the middle 99 % of
    // them, so stray voxels (a CT table's edge, noise around an MR head) do not set the frame.
    let mut planes: [Vec<u64>; 3] = dims.map(|n| vec![0; n]);
    let mut i = 0;
    samples.for_each(|v| {
        if !zero.is_zero_over(v, v) {
            planes[0][i % nx] += 1;
            planes[1][(i / nx) % ny] += 1;
            planes[2][i / (nx * ny)] += 1;
        }
        i += 1;
    });
    let shown: u64 = planes[0].iter().sum();
    if shown == 0 {
        return 1.0;
    }
    let cut = shown / 200;
    let bound = |counts: &[u64], from_top: bool| -> usize {
        let mut seen = 0;
        let n = counts.len();
        for k in 0..n {
            let i = if from_top { n - 1 - k } else { k };
            seen += counts[i];
            if seen > cut {
                return i;
            }
        }
        if from_top {
            0
        } else {
            n - 1
        }
    };
    let a = [0, 1, 2].map(|k| bound(&planes[k], false));
    let b = [0, 1, 2].map(|k| bound(&planes[k], true));
    // The view's half height at zoom 1 is the bounding radius; its half width that times the aspect.
    let aspect = camera.width as f32 / camera.height as f32;
    let mut reach = 0.0f32;
    for corner in 0..8 {
        let c = [0, 1, 2].map(|k| if corner >> k & 1 == 1 { b[k] } else { a[k] } as f32);
        let w = world.to_world(Vec3::from(c));
        reach = reach.max(w.dot(camera.up).abs()).max(w.dot(camera.right).abs() / aspect);
    }
    // 5 % of margin around the box.
    (world.radius() / (1.05 * reach).max(f32::MIN_POSITIVE)).clamp(1.0, 4.0)
}

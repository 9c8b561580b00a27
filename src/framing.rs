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
    let dims = volume.dims();
    let planes = shown_per_plane(samples, (dims, dims, [0; 3]), tf, (stats.min, stats.max));
    framing_from(&planes, world, camera)
}

/// Per axis, how many samples `tf` shows on each index plane of the volume: of the first `take`
/// samples per axis of `samples` (a box of `dims` samples whose first is at `offset` in the volume),
/// counted on the volume's planes (`planes[a]` as long as the box reaches), the data spanning `range`.
pub fn shown_per_plane(
    samples: SampleSlice,
    (dims, take, offset): ([usize; 3], [usize; 3], [usize; 3]),
    tf: &TransferFunction,
    (lo, hi): (f32, f32),
) -> [Vec<u64>; 3] {
    let zero = ZeroTable::new(&tf.opacity(), lo, hi, 4096);
    let mut planes: [Vec<u64>; 3] = [0, 1, 2].map(|a| vec![0; offset[a] + take[a]]);
    for z in 0..take[2] {
        for y in 0..take[1] {
            let start = dims[0] * (y + dims[1] * z);
            let mut x = 0;
            samples.sub(start..start + take[0]).for_each(|v| {
                if !zero.is_zero_over(v, v) {
                    planes[0][offset[0] + x] += 1;
                    planes[1][offset[1] + y] += 1;
                    planes[2][offset[2] + z] += 1;
                }
                x += 1;
            });
        }
    }
    planes
}

/// [`framing_zoom`] from the shown samples per plane ([`shown_per_plane`], the whole volume's).
/// The box keeps the middle 99 % of them, so stray voxels (a CT table's edge, noise around an MR
/// head) do not set the frame.
pub fn framing_from(planes: &[Vec<u64>; 3], world: &WorldFrame, camera: &Camera) -> f32 {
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

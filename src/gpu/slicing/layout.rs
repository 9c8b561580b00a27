//! Where slicing draws: the volume's cells split into bricks (one texture each, as large as the
//! device and the texture budget allow) and tiled by a lattice of blocks (geometry only: each
//! block's slices are drawn clipped to its box, so a block the transfer function makes transparent
//! costs no fragments). This module is plain geometry and sample ranges; no Vulkan.
//!
//! Blocks share one lattice of `side` cells from index 0 and every brick is a whole number of
//! blocks. Visible blocks next to each other along x in one brick are drawn as one run (fewer draws
//! and polygons: a CPU rasteriser pays for each). Runs are ordered back to front by their lattice
//! row (y, z) first and their x second: along a ray every index coordinate moves one way, away from
//! the eye, so the rows it passes come in increasing row key — the depth of the lattice centre's
//! y and z (orthographic), or its distance from the eye along y plus along z (perspective) — and
//! within a row the runs come in increasing x key the same way. [`BlockOrder`] computes both keys.

use crate::camera::{Camera, Projection};
use crate::prepared::WorldFrame;
use crate::volume::SampleSlice;
use glam::Vec3;

/// A brick: cells `[lo, hi)`, its texture's samples `[tex_lo, tex_lo + tex_dims)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Brick {
    pub lo: [u32; 3],
    pub hi: [u32; 3],
    pub tex_lo: [u32; 3],
    pub tex_dims: [u32; 3],
}

/// The bricks over the cells and the side of the block lattice that tiles them.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Layout {
    pub bricks: Vec<Brick>,
    /// Cells per block side.
    pub side: u32,
}

/// Blocks per volume the lattice aims at: few enough that a frame's draw calls stay cheap on a
/// CPU rasteriser, many enough to leave out the empty space around an object.
const TARGET_BLOCKS: u64 = 1 << 16;

impl Layout {
    /// Bricks whose textures (cells plus `border` samples on every side) fit `max_dim` and the
    /// budget, each a whole number of blocks.
    pub fn new(cells: [u32; 3], texel_bytes: u64, max_dim: u32, budget_bytes: Option<u64>, border: u32) -> Layout {
        let dims = cells.map(|c| c + 1);
        let count = |side: u32| cells.iter().map(|&c| c.div_ceil(side) as u64).product::<u64>();
        let mut side = 4;
        while count(side) > TARGET_BLOCKS {
            side *= 2;
        }
        let mut size = cells;
        loop {
            let tex = size.map(|s| s + 1 + 2 * border);
            let bytes = tex.iter().map(|&t| t as u64).product::<u64>() * texel_bytes;
            if !(tex.iter().any(|&t| t > max_dim) || budget_bytes.is_some_and(|b| bytes > b)) {
                break;
            }
            if size.iter().all(|&s| s <= side) {
                if side == 1 {
                    break;
                }
                side /= 2;
                continue;
            }
            // Halve the longest axis, to a whole number of blocks (always shorter: it exceeds `side`).
            let a = (0..3).max_by_key(|&a| size[a]).expect("three axes");
            size[a] = size[a].div_ceil(2).div_ceil(side) * side;
        }
        let mut bricks = Vec::new();
        for z in (0..cells[2]).step_by(size[2] as usize) {
            for y in (0..cells[1]).step_by(size[1] as usize) {
                for x in (0..cells[0]).step_by(size[0] as usize) {
                    let lo = [x, y, z];
                    let hi = [0, 1, 2].map(|a| (lo[a] + size[a]).min(cells[a]));
                    let tex_lo = lo.map(|l| l.saturating_sub(border));
                    let tex_hi = [0, 1, 2].map(|a| (hi[a] + border).min(dims[a] - 1));
                    bricks.push(Brick { lo, hi, tex_lo, tex_dims: [0, 1, 2].map(|a| tex_hi[a] - tex_lo[a] + 1) });
                }
            }
        }
        Layout { bricks, side }
    }

    /// Every block, with the range of the samples a fragment inside it may read: its own, and
    /// `margin` more on every side (pre-integration's slab reaches past the fragment).
    pub fn blocks(&self, samples: SampleSlice, dims: [usize; 3], margin: u32) -> Vec<Block> {
        let mut out = Vec::new();
        for (brick, b) in self.bricks.iter().enumerate() {
            for z in (b.lo[2]..b.hi[2]).step_by(self.side as usize) {
                for y in (b.lo[1]..b.hi[1]).step_by(self.side as usize) {
                    for x in (b.lo[0]..b.hi[0]).step_by(self.side as usize) {
                        let lo = [x, y, z];
                        let hi = [0, 1, 2].map(|a| (lo[a] + self.side).min(b.hi[a]));
                        let range = sample_range(samples, dims, lo, hi, margin);
                        out.push(Block { brick, lo, hi, range });
                    }
                }
            }
        }
        out
    }
}

/// A block of cells `[lo, hi)` in brick `brick`, and the range of the samples drawing it reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Block {
    pub brick: usize,
    pub lo: [u32; 3],
    pub hi: [u32; 3],
    pub range: (f32, f32),
}

/// Smallest and largest sample of `lo − margin ..= hi + margin` (clamped to the volume).
fn sample_range(samples: SampleSlice, dims: [usize; 3], lo: [u32; 3], hi: [u32; 3], margin: u32) -> (f32, f32) {
    let lo = lo.map(|l| l.saturating_sub(margin) as usize);
    let hi = [0, 1, 2].map(|a| (hi[a] as usize + margin as usize).min(dims[a] - 1));
    let mut range = (f32::INFINITY, f32::NEG_INFINITY);
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            let row = dims[0] * (y + dims[1] * z);
            samples.sub(row + lo[0]..row + hi[0] + 1).for_each(|v| range = (range.0.min(v), range.1.max(v)));
        }
    }
    range
}

/// The back-to-front order of blocks for one camera (see the module doc for why it is exact).
pub(super) struct BlockOrder {
    projection: Projection,
    eye: Vec3,
    forward: Vec3,
    world: WorldFrame,
    side: f32,
}

impl BlockOrder {
    pub fn new(camera: &Camera, world: &WorldFrame, side: u32) -> BlockOrder {
        BlockOrder {
            projection: camera.projection,
            eye: camera.eye,
            forward: camera.forward,
            world: *world,
            side: side as f32,
        }
    }

    /// The row key and the x key of the block (or run starting) at `lo`; larger is farther: draw
    /// in decreasing order, by row, then x.
    pub fn key(&self, lo: [u32; 3]) -> (f32, f32) {
        let centre = self.world.to_world(Vec3::from(lo.map(|l| l as f32)) + 0.5 * self.side);
        let along = match self.projection {
            Projection::Ortho => (centre - self.eye) * self.forward,
            Projection::Persp => (centre - self.eye).abs(),
        };
        (along.y + along.z, along.x)
    }
}

/// Blocks of one brick next to each other along x, drawn as one box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Run {
    pub brick: usize,
    pub lo: [u32; 3],
    pub hi: [u32; 3],
}

/// The runs of the blocks `visible` selects (blocks in the order [`Layout::blocks`] lists them: x
/// fastest within a brick).
pub(super) fn runs<'a>(blocks: impl Iterator<Item = &'a Block>) -> Vec<Run> {
    let mut out: Vec<Run> = Vec::new();
    for b in blocks {
        if let Some(r) = out.last_mut() {
            if r.brick == b.brick && r.hi[0] == b.lo[0] && r.lo[1..] == b.lo[1..] {
                r.hi[0] = b.hi[0];
                continue;
            }
        }
        out.push(Run { brick: b.brick, lo: b.lo, hi: b.hi });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraParams;

    #[test]
    fn bricks_are_whole_blocks_and_cover_the_cells() {
        let cells = [100, 37, 64];
        for budget in [None, Some(200_000), Some(20_000)] {
            let l = Layout::new(cells, 2, 4096, budget, 2);
            let mut covered = 0u64;
            for b in &l.bricks {
                for (a, &c) in cells.iter().enumerate() {
                    assert_eq!(b.lo[a] % l.side, 0, "{budget:?}: brick {b:?} off the lattice of {}", l.side);
                    assert!(b.tex_lo[a] + b.tex_dims[a] <= c + 1);
                }
                if let Some(budget) = budget {
                    let bytes = b.tex_dims.iter().map(|&t| t as u64).product::<u64>() * 2;
                    assert!(bytes <= budget, "{budget}: brick {b:?} is {bytes} bytes");
                }
                covered += (0..3).map(|a| (b.hi[a] - b.lo[a]) as u64).product::<u64>();
            }
            assert_eq!(covered, cells.iter().map(|&c| c as u64).product::<u64>(), "{budget:?}");
        }
        assert_eq!(Layout::new(cells, 2, 4096, None, 1).bricks.len(), 1);
    }

    /// Along every ray, the runs it crosses come in increasing (row, x) key: drawing in decreasing
    /// key is back to front. Checked by marching rays of both projections through a lattice with a
    /// short last block per axis, cut into runs of up to three blocks along x that start at different
    /// x in different rows.
    #[test]
    fn block_order_follows_every_ray() {
        let cells = [21u32, 16, 13];
        let world = WorldFrame { scale: Vec3::new(1.0, 1.0, 2.0), origin: Vec3::new(-10.5, -8.0, -13.0) };
        let side = 4;
        for projection in [Projection::Ortho, Projection::Persp] {
            for (azimuth, elevation) in [(0.0, 0.0), (30.0, 20.0), (-135.0, 60.0), (90.0, -89.0), (200.0, 10.0)] {
                let params = CameraParams {
                    projection,
                    azimuth_deg: azimuth,
                    elevation_deg: elevation,
                    zoom: 1.0,
                    fov_y_deg: 40.0,
                    roll_deg: 0.0,
                    distance: None,
                };
                let cam = Camera::orbit(&params, world.radius(), 16, 16);
                let order = BlockOrder::new(&cam, &world, side);
                for j in 0..16 {
                    for i in 0..16 {
                        let ray = cam.ray(i, j);
                        let mut last: Option<([u32; 3], (f32, f32))> = None;
                        for step in 0..6000 {
                            let p = world.to_index(ray.origin + ray.dir * (step as f32 * 0.02));
                            if (0..3).any(|a| p[a] < 0.0 || p[a] >= cells[a] as f32) {
                                continue;
                            }
                            // Runs of three blocks along x, staggered from row to row.
                            let block = [0, 1, 2].map(|a| p[a] as u32 / side);
                            let stagger = (block[1] + 2 * block[2]) % 3;
                            let first = ((block[0] + stagger) / 3 * 3).saturating_sub(stagger);
                            let run = [first * side, block[1] * side, block[2] * side];
                            let key = order.key(run);
                            if let Some((prev, k)) = last {
                                if prev != run {
                                    assert!(
                                        key.0 > k.0 || (key.0 == k.0 && key.1 > k.1),
                                        "{projection:?} {azimuth} {elevation}: {prev:?} {k:?} then {run:?} {key:?}"
                                    );
                                }
                            }
                            last = Some((run, key));
                        }
                    }
                }
            }
        }
    }
}

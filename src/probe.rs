//! What lies under a pixel, for the viewer's probe: the first region the ray through it meets that
//! the selection draws and the transfer function does not leave transparent there, with the data
//! value at that point and the value the region's model gives it. Ray marching at a quarter of a
//! voxel is plenty for one pixel, and it needs nothing of the renderers.

use crate::cpu::ray::box_span;
use crate::optics::patch::trilinear;
use crate::prepared::Prepared;
use crate::selection::Decision;
use glam::Vec3;

/// One probed point.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Sample-index coordinates of the point.
    pub position: [f32; 3],
    /// The data there (trilinear between the samples).
    pub value: f32,
    /// What the drawn model gives there (equal to `value` for a cell).
    pub model_value: f32,
    /// The region: its node (`None` for a cell under a level-1 node), level and model.
    pub node: Option<usize>,
    pub level: u32,
    pub decision: Decision,
}

/// The probe of pixel `(i, j)` of the prepared view, or `None` where the ray meets nothing drawn.
pub fn probe(p: &Prepared, i: u32, j: u32) -> Option<Probe> {
    if i >= p.camera.width || j >= p.camera.height {
        return None;
    }
    let ray = p.camera.ray(i, j);
    let (o, d) = (p.world.to_index(ray.origin), ray.dir / p.world.scale);
    let (lo, hi) = p.clipped_box();
    let (t0, t1) = box_span(o, d, Vec3::ONE / d, lo, hi)?;
    let step = 0.25 / d.length();
    let mut t = t0;
    while t <= t1 {
        let x = o + d * t;
        if let Some(hit) = region_at(p, x).filter(|h| p.optics.tf.eval(h.model_value)[3] > 0.0) {
            return Some(hit);
        }
        t += step;
    }
    None
}

/// The selected region holding index-space point `x` and the values there, unless it is skipped.
fn region_at(p: &Prepared, x: Vec3) -> Option<Probe> {
    let (tree, decisions) = (&p.tree, p.selection.decisions());
    let cells = tree.cells();
    let x = x.clamp(Vec3::ZERO, Vec3::from(cells.map(|c| c as f32)) - Vec3::splat(1e-4));
    let value = data_at(p, x);
    let mut i = 0;
    loop {
        let n = &tree.node(i);
        let hit = |model_value, node, decision| Probe {
            position: x.to_array(),
            value,
            model_value,
            node,
            level: n.level(),
            decision,
        };
        match decisions[i] {
            Decision::Empty | Decision::Clipped | Decision::Unreached => return None,
            Decision::Constant => return Some(hit(tree.fit(i).mean, Some(i), Decision::Constant)),
            Decision::Trilinear => {
                let size = Vec3::from(n.hi().map(|h| h as f32)) - Vec3::from(n.lo().map(|l| l as f32));
                let u = (x - Vec3::from(n.lo().map(|l| l as f32))) / size;
                return Some(hit(trilinear(&tree.fit(i).corners, u), Some(i), Decision::Trilinear));
            }
            Decision::Cell => return Some(hit(value, Some(i), Decision::Cell)),
            Decision::Descend if n.level() == 1 => {
                return Some(Probe { level: 0, ..hit(value, None, Decision::Cell) });
            }
            Decision::Descend => i = tree.child_containing(i, x.to_array()),
        }
    }
}

/// The data at index-space point `x` (inside the volume).
fn data_at(p: &Prepared, x: Vec3) -> f32 {
    let dims = p.volume.dims();
    let c = x.floor();
    let base = [c.x as usize, c.y as usize, c.z as usize].map(|v| v as u32);
    let s = p.samples();
    let at = |k: usize| {
        let (dx, dy, dz) = (k & 1, (k >> 1) & 1, k >> 2);
        let (xi, yi, zi) = (
            (base[0] as usize + dx).min(dims[0] - 1),
            (base[1] as usize + dy).min(dims[1] - 1),
            (base[2] as usize + dz).min(dims[2] - 1),
        );
        s.get(xi + dims[0] * (yi + dims[1] * zi))
    };
    trilinear(&std::array::from_fn(at), x - c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// On the neghip preset's centre pixel the probe finds a drawn point whose data value is the
    /// trilinear sample there and, at τ = 0, a cell (the model is the data).
    #[test]
    fn the_centre_pixel_finds_a_visible_cell_of_the_exact_selection() {
        let mut scene = Scene::load("neghip").unwrap();
        scene.image.width = 64;
        scene.image.height = 64;
        let p = scene.prepare().unwrap();
        let hit = probe(&p, 32, 32).expect("the molecule covers the centre");
        assert_eq!(hit.decision, Decision::Cell);
        assert_eq!(hit.model_value, hit.value);
        assert!(p.optics.tf.eval(hit.value)[3] > 0.0, "a visible value: {hit:?}");
        let x = Vec3::from(hit.position);
        assert!(x.cmpge(Vec3::ZERO).all() && x.cmple(Vec3::splat(63.0)).all(), "{x}");
        assert!(probe(&p, 0, 0).is_none(), "the corner pixel meets nothing drawn");
        assert!(probe(&p, 64, 0).is_none(), "outside the image");
    }

    /// Where the selection draws a coarse region, the probe reports its model's value there.
    #[test]
    fn a_coarse_region_reports_its_model() {
        let mut scene = Scene::load("neghip").unwrap();
        scene.image.width = 64;
        scene.image.height = 64;
        scene.selection.use_optical_target(0.3);
        let p = scene.prepare().unwrap();
        let hits: Vec<Probe> = (0..64)
            .step_by(4)
            .flat_map(|i| (0..64).step_by(4).map(move |j| (i, j)))
            .filter_map(|(i, j)| probe(&p, i, j))
            .collect();
        let coarse: Vec<&Probe> =
            hits.iter().filter(|h| matches!(h.decision, Decision::Constant | Decision::Trilinear)).collect();
        assert!(!coarse.is_empty(), "E = 0.3 draws coarse regions under some pixel");
        for h in coarse {
            let i = h.node.unwrap();
            let (n, f) = (&p.tree.node(i), &p.tree.fit(i));
            assert!(
                h.level >= 1 && (0..3).all(|a| h.position[a] >= n.lo()[a] as f32 && h.position[a] <= n.hi()[a] as f32),
                "{h:?} outside node {i}"
            );
            match h.decision {
                Decision::Constant => assert_eq!(h.model_value, f.mean, "{h:?}"),
                _ => {
                    // A trilinear value is a convex combination of the corners.
                    let (lo, hi) = f.corners.iter().fold((f32::MAX, f32::MIN), |(a, b), &c| (a.min(c), b.max(c)));
                    assert!(h.model_value >= lo - 1e-3 && h.model_value <= hi + 1e-3, "{h:?} outside [{lo}, {hi}]");
                }
            }
        }
    }
}

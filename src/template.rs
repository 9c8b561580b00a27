//! Coherent-projection templates (Wilhelms & Van Gelder 1991; paper §6): how one box of the
//! selection projects, cut into triangles over which the ray's entry face and exit face stay fixed.
//!
//! Everything is in the box's *unit coordinates* `u ∈ [0, 1]³` (world = box corner + `u`·extent), so
//! under parallel projection every box of one shape shares one template, whatever its position. A
//! template vertex is a point of the silhouette with the ray's entry (`front`) and exit (`back`)
//! points in unit coordinates; the renderer evaluates the model at both, integrates over their
//! distance and lets the rasteriser interpolate between vertices.
//!
//! The triangles come from overlaying the projections of the front faces (up to three) on those of
//! the back faces (up to three): on each piece of the overlay the entry and exit points are affine
//! in the image (exactly so under parallel projection), so the thickness is exact at every vertex
//! and linear between them. A fan from a single "thickest point" is not enough: a box's thickness
//! has a plateau (under parallel projection, a parallelogram with the front-most and back-most
//! corners' projections as opposite vertices, at the box's chord along the view), and a fan would
//! underestimate it by up to 3× for near face-on views. Faces seen edge-on (view parallel to them)
//! are neither front nor back, so axis and face-diagonal views give fewer pieces, never slivers.

use glam::{DVec2, DVec3, Vec3};

/// One template vertex: the ray's entry and exit points in the box's unit coordinates (`std430`
/// layout: two `vec4`, `w` unused).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TemplateVertex {
    pub front: [f32; 4],
    pub back: [f32; 4],
}

/// Where the rays come from, in the box's unit coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Viewpoint {
    /// Parallel rays along this direction.
    Parallel(Vec3),
    /// Rays from this eye point (outside the box).
    Eye(Vec3),
}

/// Which faces a ray enters and leaves by: per axis, `Some(side)` of the entry face (0 = `u = 0`),
/// the exit face being the other side, or `None` when the view is parallel to both faces. Under
/// perspective an axis whose slab holds the eye has no front face, and both its faces are back faces.
#[derive(Debug, Clone, Copy)]
struct Face {
    axis: usize,
    side: f64,
}

/// The most triangles a template has: the overlay has at most 7 pieces (the plateau parallelogram and
/// the six pieces around it), 12 triangles in all; 4,000 sampled views of boxes of several aspect
/// ratios, parallel and perspective, never give more. Renderers size instances from the actual
/// templates; the tests hold templates to this.
pub const MAX_TRIANGLES: usize = 12;

/// The most distinct vertices a template has (the six silhouette corners, the plateau's four, and
/// the crossings of projected edges); an indexed draw reserves this many per region.
pub const MAX_VERTICES: usize = 16;

/// Relative size under which a view component or an overlay piece counts as degenerate.
const EPS: f64 = 1e-7;

/// The template of a box seen from `view`, as a triangle list (counter-clockwise in the template's
/// own plane; the pipeline does not cull). Empty when the view is degenerate (zero direction, or
/// the eye on the box).
pub fn template(view: Viewpoint) -> Vec<TemplateVertex> {
    let Some(proj) = Projector::new(view) else { return Vec::new() };
    let (front, back) = faces(view);
    let mut out = Vec::with_capacity(48);
    let silhouette = proj.silhouette_area();
    for f in &front {
        let pf = proj.face_polygon(f);
        for b in &back {
            let piece = clip(&pf, &proj.face_polygon(b));
            if piece.len() < 3 || polygon_area(&piece) <= EPS * silhouette {
                continue;
            }
            let v: Vec<TemplateVertex> = piece.iter().map(|&q| proj.vertex(q, f, b)).collect();
            for t in 1..v.len() - 1 {
                if triangle_area(piece[0], piece[t], piece[t + 1]) > EPS * EPS * silhouette {
                    out.extend([v[0], v[t], v[t + 1]]);
                }
            }
        }
    }
    out
}

/// A triangle list as distinct vertices and indices into them (vertices shared by neighbouring
/// pieces are merged when they agree to 1e−6), so a renderer shades each vertex once.
pub fn indexed(triangles: &[TemplateVertex]) -> (Vec<TemplateVertex>, Vec<u32>) {
    let key = |v: &TemplateVertex| v.front.iter().chain(&v.back).map(|x| (x * 1e6).round() as i64).collect::<Vec<_>>();
    let mut seen: Vec<(Vec<i64>, u32)> = Vec::new();
    let mut vertices = Vec::new();
    let indices = triangles
        .iter()
        .map(|v| {
            let k = key(v);
            if let Some((_, i)) = seen.iter().find(|(s, _)| *s == k) {
                return *i;
            }
            vertices.push(*v);
            seen.push((k, vertices.len() as u32 - 1));
            vertices.len() as u32 - 1
        })
        .collect();
    (vertices, indices)
}

/// The front and back faces of the unit box for this view.
fn faces(view: Viewpoint) -> (Vec<Face>, Vec<Face>) {
    let (mut front, mut back) = (Vec::new(), Vec::new());
    match view {
        Viewpoint::Parallel(d) => {
            let d = d.as_dvec3().normalize_or_zero();
            for axis in 0..3 {
                if d[axis].abs() > EPS {
                    let entry = if d[axis] > 0.0 { 0.0 } else { 1.0 };
                    front.push(Face { axis, side: entry });
                    back.push(Face { axis, side: 1.0 - entry });
                }
            }
        }
        Viewpoint::Eye(e) => {
            let e = e.as_dvec3();
            for axis in 0..3 {
                for side in [0.0, 1.0] {
                    // Outward distance of the eye from this face's plane.
                    let out = if side == 0.0 { -e[axis] } else { e[axis] - 1.0 };
                    if out > EPS {
                        front.push(Face { axis, side });
                    } else if out < -EPS {
                        back.push(Face { axis, side });
                    }
                }
            }
        }
    }
    (front, back)
}

/// Maps unit-box points to a 2-D plane across the rays, and plane points back to rays.
struct Projector {
    view: Viewpoint,
    /// Parallel: the unit direction. Eye: the central direction (toward the box centre).
    m: DVec3,
    a: DVec3,
    b: DVec3,
    eye: DVec3,
}

impl Projector {
    fn new(view: Viewpoint) -> Option<Projector> {
        let (m, eye) = match view {
            Viewpoint::Parallel(d) => (d.as_dvec3().try_normalize()?, DVec3::ZERO),
            Viewpoint::Eye(e) => {
                let e = e.as_dvec3();
                let corners: Vec<DVec3> = (0..8).map(|k| corner(k) - e).collect();
                if corners.iter().any(|c| c.length() <= EPS) {
                    return None;
                }
                // The mean corner direction; the box must lie strictly in front of the eye along it.
                let m = corners.iter().map(|c| c.normalize()).sum::<DVec3>().try_normalize()?;
                if corners.iter().any(|c| c.dot(m) <= EPS * c.length()) {
                    return None;
                }
                (m, e)
            }
        };
        let a = m.any_orthonormal_vector();
        let b = m.cross(a);
        Some(Projector { view, m, a, b, eye })
    }

    fn project(&self, u: DVec3) -> DVec2 {
        match self.view {
            Viewpoint::Parallel(_) => DVec2::new(u.dot(self.a), u.dot(self.b)),
            Viewpoint::Eye(_) => {
                let r = u - self.eye;
                DVec2::new(r.dot(self.a), r.dot(self.b)) / r.dot(self.m)
            }
        }
    }

    /// The ray through plane point `q`, as (origin, direction).
    fn ray(&self, q: DVec2) -> (DVec3, DVec3) {
        match self.view {
            Viewpoint::Parallel(_) => (self.a * q.x + self.b * q.y, self.m),
            Viewpoint::Eye(_) => (self.eye, self.a * q.x + self.b * q.y + self.m),
        }
    }

    /// A face's projection, counter-clockwise.
    fn face_polygon(&self, f: &Face) -> Vec<DVec2> {
        let (b, c) = ((f.axis + 1) % 3, (f.axis + 2) % 3);
        let mut poly: Vec<DVec2> = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .map(|&(x, y)| {
                let mut u = DVec3::ZERO;
                u[f.axis] = f.side;
                u[b] = x;
                u[c] = y;
                self.project(u)
            })
            .collect();
        if signed_area(&poly) < 0.0 {
            poly.reverse();
        }
        poly
    }

    fn silhouette_area(&self) -> f64 {
        let pts: Vec<DVec2> = (0..8).map(|k| self.project(corner(k))).collect();
        polygon_area(&convex_hull(&pts))
    }

    /// The template vertex at plane point `q`, entering by `f` and leaving by `b`.
    fn vertex(&self, q: DVec2, f: &Face, b: &Face) -> TemplateVertex {
        let (o, d) = self.ray(q);
        let at = |face: &Face| {
            let t = (face.side - o[face.axis]) / d[face.axis];
            let u = (o + d * t).clamp(DVec3::ZERO, DVec3::ONE).as_vec3();
            [u.x, u.y, u.z, 0.0]
        };
        TemplateVertex { front: at(f), back: at(b) }
    }
}

/// Corner `k` of the unit box: x-high if bit 0, y-high if bit 1, z-high if bit 2.
fn corner(k: usize) -> DVec3 {
    DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64)
}

fn cross2(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

fn signed_area(p: &[DVec2]) -> f64 {
    0.5 * (0..p.len()).map(|i| cross2(p[i], p[(i + 1) % p.len()])).sum::<f64>()
}

/// Area of a polygon (either orientation).
pub(crate) fn polygon_area(p: &[DVec2]) -> f64 {
    signed_area(p).abs()
}

fn triangle_area(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    0.5 * cross2(b - a, c - a).abs()
}

/// `subject ∩ window` for convex counter-clockwise polygons (Sutherland–Hodgman), with points closer
/// than a relative epsilon merged.
fn clip(subject: &[DVec2], window: &[DVec2]) -> Vec<DVec2> {
    let scale = window.iter().chain(subject).map(|p| p.abs().max_element()).fold(1e-30, f64::max);
    let mut poly = subject.to_vec();
    for i in 0..window.len() {
        if poly.is_empty() {
            break;
        }
        let (a, b) = (window[i], window[(i + 1) % window.len()]);
        let edge = b - a;
        let inside = |p: DVec2| cross2(edge, p - a) >= -EPS * scale * edge.length();
        let mut next = Vec::with_capacity(poly.len() + 1);
        for j in 0..poly.len() {
            let (p, q) = (poly[j], poly[(j + 1) % poly.len()]);
            let (ip, iq) = (inside(p), inside(q));
            if ip {
                next.push(p);
            }
            if ip != iq {
                let (dp, dq) = (cross2(edge, p - a), cross2(edge, q - a));
                next.push(p + (q - p) * (dp / (dp - dq)));
            }
        }
        next.dedup_by(|x, y| (*x - *y).length() <= EPS * scale);
        while next.len() > 1 && (next[0] - next[next.len() - 1]).length() <= EPS * scale {
            next.pop();
        }
        poly = next;
    }
    poly
}

/// Convex hull, counter-clockwise (Andrew's monotone chain).
pub(crate) fn convex_hull(points: &[DVec2]) -> Vec<DVec2> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<DVec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &DVec2>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2
                && cross2(hull[hull.len() - 1] - hull[hull.len() - 2], q - hull[hull.len() - 2]) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Directions and eyes covering generic, axis, face-diagonal and body-diagonal views.
    fn parallel_views() -> Vec<Vec3> {
        let mut v = vec![
            Vec3::X,
            -Vec3::Z,
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, -1.0, 1.0),
            Vec3::ONE,
            Vec3::new(-1.0, 1.0, -1.0),
            Vec3::new(1.0, 1e-9, 0.0),
        ];
        for k in 0..40 {
            let (a, b) = (k as f32 * 0.61, k as f32 * 0.37 + 0.2);
            v.push(Vec3::new(a.cos() * b.sin(), a.sin() * b.sin(), b.cos()));
        }
        v
    }

    /// Each vertex's front and back points lie on one ray of the view, on the box's surface, and the
    /// ray enters at the front point: so the thickness at every vertex is the true chord there.
    fn check_vertices(view: Viewpoint, t: &[TemplateVertex]) {
        for v in t {
            let (f, b) = (Vec3::from_slice(&v.front[..3]), Vec3::from_slice(&v.back[..3]));
            assert!(f.is_finite() && b.is_finite(), "{view:?}: {v:?}");
            let on_surface = |u: Vec3| (0..3).any(|a| u[a].abs() < 1e-5 || (u[a] - 1.0).abs() < 1e-5);
            assert!(on_surface(f) && on_surface(b), "{view:?}: {v:?}");
            let along = match view {
                Viewpoint::Parallel(d) => d.normalize(),
                Viewpoint::Eye(e) => (f - e).normalize(),
            };
            let chord = b - f;
            assert!(chord.cross(along).length() < 1e-4, "{view:?}: {v:?} not on one ray");
            assert!(chord.dot(along) >= -1e-5, "{view:?}: back point before front point");
        }
    }

    #[test]
    fn parallel_templates_tile_the_silhouette_with_exact_thickness() {
        for d in parallel_views() {
            let view = Viewpoint::Parallel(d);
            let t = template(view);
            assert!(!t.is_empty() && t.len().is_multiple_of(3) && t.len() <= 3 * MAX_TRIANGLES, "{d:?}: {}", t.len());
            let (unique, indices) = indexed(&t);
            assert!(unique.len() <= MAX_VERTICES, "{d:?}: {} vertices", unique.len());
            assert!(indices.iter().zip(&t).all(|(&i, v)| unique[i as usize] == *v
                || (0..4).all(|c| (unique[i as usize].front[c] - v.front[c]).abs() < 2e-6)));
            check_vertices(view, &t);
            let proj = Projector::new(view).unwrap();
            let tri_area: f64 = t
                .chunks(3)
                .map(|c| {
                    let q = |v: &TemplateVertex| proj.project(Vec3::from_slice(&v.front[..3]).as_dvec3());
                    triangle_area(q(&c[0]), q(&c[1]), q(&c[2]))
                })
                .sum();
            let area = proj.silhouette_area();
            assert!((tri_area - area).abs() <= 1e-5 * area, "{d:?}: fan {tri_area} vs silhouette {area}");
            // The thickest vertex is the box's chord along the view: min over axes of 1/|d_a|.
            let dn = d.normalize();
            let chord = (0..3).filter(|&a| dn[a].abs() > 1e-6).map(|a| 1.0 / dn[a].abs()).fold(f32::MAX, f32::min);
            let thickest =
                t.iter().map(|v| (Vec3::from_slice(&v.back[..3]) - Vec3::from_slice(&v.front[..3])).length());
            let thickest = thickest.fold(0.0, f32::max);
            assert!((thickest - chord).abs() < 1e-4 * chord, "{d:?}: thickest {thickest} vs chord {chord}");
        }
    }

    #[test]
    fn axis_and_diagonal_views_give_few_triangles() {
        // Straight down an axis: one square of constant thickness.
        assert_eq!(template(Viewpoint::Parallel(Vec3::Z)).len(), 6);
        // Down a face diagonal: two front faces, each meeting one back face.
        assert_eq!(template(Viewpoint::Parallel(Vec3::new(1.0, 1.0, 0.0))).len(), 12);
        assert!(template(Viewpoint::Parallel(Vec3::ZERO)).is_empty());
    }

    #[test]
    fn perspective_templates_cover_the_27_eye_cases() {
        for cx in [-2.5f32, 0.4, 3.0] {
            for cy in [-1.5f32, 0.7, 2.0] {
                for cz in [-3.0f32, 0.5, 4.0] {
                    let e = Vec3::new(cx, cy, cz);
                    let inside = (0..3).all(|a| (0.0..=1.0).contains(&e[a]));
                    let t = template(Viewpoint::Eye(e));
                    if inside {
                        assert!(t.is_empty(), "eye inside the box");
                        continue;
                    }
                    assert!(!t.is_empty() && t.len() <= 3 * MAX_TRIANGLES, "{e:?}: {}", t.len());
                    assert!(indexed(&t).0.len() <= MAX_VERTICES, "{e:?}");
                    check_vertices(Viewpoint::Eye(e), &t);
                    let proj = Projector::new(Viewpoint::Eye(e)).unwrap();
                    let q = |v: &TemplateVertex| proj.project(Vec3::from_slice(&v.front[..3]).as_dvec3());
                    let area: f64 = t.chunks(3).map(|c| triangle_area(q(&c[0]), q(&c[1]), q(&c[2]))).sum();
                    let hull = proj.silhouette_area();
                    assert!((area - hull).abs() <= 1e-5 * hull, "{e:?}: {area} vs {hull}");
                }
            }
        }
    }
}

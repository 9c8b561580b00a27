//! The one camera every method uses: rays for the ray casters, matrices for the raster pipelines.
//!
//! **World space**: sample index × spacing ÷ the smallest spacing (so lengths are in voxel units),
//! centred on the volume: the box is `[−E/2, E/2]` with `E = (dims − 1)·spacing/min(spacing)`.
//! Right-handed. The camera orbits the centre: at azimuth 0 and elevation 0 it sits on −y looking
//! toward +y, image right = world +x, image up = world +z; azimuth turns it about +z (counter-clockwise
//! seen from above), elevation lifts it toward +z, roll turns the image about the view direction.
//!
//! **Image space**: pixel `(i, j)` has its centre at `(i + 0.5, j + 0.5)`, `i` to the right, `j`
//! *down* (row 0 is the top row, as in PNG). [`Camera::view_projection`] maps world to Vulkan clip
//! space (y down, depth 0..1), so a world point lands at pixel `((x_ndc + 1)/2·W, (y_ndc + 1)/2·H)` —
//! the same pixel whose ray passes through it. Orthographic: the view's half height is the volume's
//! bounding radius ÷ zoom. Perspective: the eye is `distance` bounding radii from the centre (default:
//! just far enough to see the whole bounding sphere with the field of view) and zoom narrows the field.

use glam::{Mat4, Vec3, Vec4};

/// Parallel or central projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    Ortho,
    Persp,
}

/// How the camera is placed, as a scene states it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraParams {
    pub projection: Projection,
    pub azimuth_deg: f32,
    pub elevation_deg: f32,
    pub zoom: f32,
    pub fov_y_deg: f32,
    /// Rotation of the image about the view direction (counter-clockwise on screen).
    pub roll_deg: f32,
    /// Eye distance from the centre in bounding radii (perspective); `None` = fit the bounding sphere.
    pub distance: Option<f32>,
}

impl Default for CameraParams {
    fn default() -> Self {
        CameraParams {
            projection: Projection::Ortho,
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
            zoom: 1.0,
            fov_y_deg: 30.0,
            roll_deg: 0.0,
            distance: None,
        }
    }
}

/// A ray in world space; `dir` is a unit vector, so `t` is a length in voxel units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

/// A placed camera for an image of `width × height` pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
    /// Eye (perspective) or the centre of the image plane (orthographic), world space.
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// Orthographic: half the view height in world units. Perspective: tan(half the vertical field).
    pub half_height: f32,
    pub near: f32,
    pub far: f32,
}

impl Camera {
    /// Places the camera around a volume whose bounding sphere has `radius` (world units).
    pub fn orbit(p: &CameraParams, radius: f32, width: u32, height: u32) -> Camera {
        let (az, el) = (p.azimuth_deg.to_radians(), p.elevation_deg.to_radians());
        let to_eye = Vec3::new(el.cos() * az.sin(), -el.cos() * az.cos(), el.sin());
        let forward = -to_eye;
        // Looking straight up or down: use the azimuth's "back" direction as up instead of +z.
        let world_up =
            if forward.z.abs() > 0.9999 { Vec3::new(-az.sin(), az.cos(), 0.0) * -forward.z.signum() } else { Vec3::Z };
        let right0 = forward.cross(world_up).normalize();
        let up0 = right0.cross(forward);
        let (sr, cr) = p.roll_deg.to_radians().sin_cos();
        let (right, up) = (right0 * cr + up0 * sr, up0 * cr - right0 * sr);
        let zoom = p.zoom.max(1e-6);
        // Eye distance, view half height (world units or tan of the half field) and near plane.
        let (d, half_height, near) = match p.projection {
            Projection::Ortho => (2.0 * radius, radius / zoom, radius),
            Projection::Persp => {
                let half = (0.5 * p.fov_y_deg.to_radians()).clamp(1e-3, 1.55);
                let d = radius * p.distance.unwrap_or(1.0 / half.sin());
                (d, half.tan() / zoom, (d - radius).max(1e-3 * radius))
            }
        };
        Camera {
            projection: p.projection,
            width,
            height,
            eye: to_eye * d,
            forward,
            right,
            up,
            half_height,
            near,
            far: d + radius,
        }
    }

    fn aspect(&self) -> f32 {
        self.width as f32 / self.height.max(1) as f32
    }

    /// The ray through the centre of pixel `(i, j)`.
    #[inline]
    pub fn ray(&self, i: u32, j: u32) -> Ray {
        let sx = (2.0 * (i as f32 + 0.5) / self.width as f32 - 1.0) * self.aspect();
        let sy = 1.0 - 2.0 * (j as f32 + 0.5) / self.height as f32;
        match self.projection {
            Projection::Ortho => {
                Ray { origin: self.eye + (self.right * sx + self.up * sy) * self.half_height, dir: self.forward }
            }
            Projection::Persp => Ray {
                origin: self.eye,
                dir: (self.forward + (self.right * sx + self.up * sy) * self.half_height).normalize(),
            },
        }
    }

    /// World → camera (right-handed, looking down −z).
    pub fn view(&self) -> Mat4 {
        let (r, u, f, e) = (self.right, self.up, self.forward, self.eye);
        Mat4::from_cols(
            Vec4::new(r.x, u.x, -f.x, 0.0),
            Vec4::new(r.y, u.y, -f.y, 0.0),
            Vec4::new(r.z, u.z, -f.z, 0.0),
            Vec4::new(-r.dot(e), -u.dot(e), f.dot(e), 1.0),
        )
    }

    /// Camera → Vulkan clip space: depth 0..1 from near to far, y down so row 0 is the top.
    pub fn projection_matrix(&self) -> Mat4 {
        let (n, f, h) = (self.near, self.far, self.half_height);
        let w = h * self.aspect();
        match self.projection {
            Projection::Ortho => Mat4::from_cols(
                Vec4::new(1.0 / w, 0.0, 0.0, 0.0),
                Vec4::new(0.0, -1.0 / h, 0.0, 0.0),
                Vec4::new(0.0, 0.0, -1.0 / (f - n), 0.0),
                Vec4::new(0.0, 0.0, -n / (f - n), 1.0),
            ),
            Projection::Persp => Mat4::from_cols(
                Vec4::new(1.0 / w, 0.0, 0.0, 0.0),
                Vec4::new(0.0, -1.0 / h, 0.0, 0.0),
                Vec4::new(0.0, 0.0, -f / (f - n), -1.0),
                Vec4::new(0.0, 0.0, -f * n / (f - n), 0.0),
            ),
        }
    }

    /// World → Vulkan clip space.
    pub fn view_projection(&self) -> Mat4 {
        self.projection_matrix() * self.view()
    }

    /// The pixel coordinates (not rounded) a world point projects to.
    pub fn project(&self, p: Vec3) -> (f32, f32) {
        let c = self.view_projection() * p.extend(1.0);
        let (x, y) = (c.x / c.w, c.y / c.w);
        ((x + 1.0) * 0.5 * self.width as f32, (y + 1.0) * 0.5 * self.height as f32)
    }

    /// Unit vector from a point toward the eye along the ray (for shading).
    pub fn view_dir(&self, ray: &Ray) -> Vec3 {
        -ray.dir
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_and_matrices_agree_on_every_pixel() {
        for projection in [Projection::Ortho, Projection::Persp] {
            for (az, el, roll) in
                [(0.0, 0.0, 0.0), (30.0, 20.0, 180.0), (-120.0, 75.0, 33.0), (10.0, 90.0, 0.0), (200.0, -90.0, -90.0)]
            {
                let p = CameraParams {
                    projection,
                    azimuth_deg: az,
                    elevation_deg: el,
                    roll_deg: roll,
                    zoom: 1.3,
                    ..Default::default()
                };
                let cam = Camera::orbit(&p, 40.0, 37, 23);
                for (i, j) in [(0, 0), (36, 22), (18, 11), (5, 17)] {
                    let r = cam.ray(i, j);
                    let point = r.origin + r.dir * 50.0;
                    let (x, y) = cam.project(point);
                    assert!(
                        (x - (i as f32 + 0.5)).abs() < 1e-3 && (y - (j as f32 + 0.5)).abs() < 1e-3,
                        "{projection:?} az {az} el {el}: pixel ({i},{j}) -> ({x},{y})"
                    );
                    assert!((r.dir.length() - 1.0).abs() < 1e-5);
                }
            }
        }
    }

    #[test]
    fn conventions() {
        let cam =
            Camera::orbit(&CameraParams { azimuth_deg: 0.0, elevation_deg: 0.0, ..Default::default() }, 10.0, 64, 64);
        assert!((cam.forward - Vec3::Y).length() < 1e-6, "looks toward +y");
        assert!((cam.right - Vec3::X).length() < 1e-6);
        assert!((cam.up - Vec3::Z).length() < 1e-6);
        // A point up (+z) lands in the top half of the image.
        assert!(cam.project(Vec3::new(0.0, 0.0, 5.0)).1 < 32.0);
        assert!(cam.project(Vec3::new(5.0, 0.0, 0.0)).0 > 32.0);
        // The whole bounding sphere fits in a perspective view at zoom 1.
        let p = Camera::orbit(&CameraParams { projection: Projection::Persp, ..Default::default() }, 10.0, 64, 64);
        let (x, y) = p.project(p.up * 10.0 * 0.99);
        assert!((0.0..=64.0).contains(&x) && (0.0..=64.0).contains(&y));
    }
}

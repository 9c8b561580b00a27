//! What the viewer draws over the frame, never into it (a saved frame is the renderer's alone):
//! the volume's bounding box, the clip box when there is one, and orientation axes in the
//! lower-left corner, all from the camera that made the frame shown.

use crate::camera::Camera;
use crate::prepared::WorldFrame;
use egui::{Color32, Pos2, Stroke};
use glam::Vec3;

/// The axes' colours: x red, y green, z blue (as VTK's and ParaView's orientation axes).
pub const AXIS_COLOURS: [Color32; 3] =
    [Color32::from_rgb(230, 50, 50), Color32::from_rgb(50, 200, 70), Color32::from_rgb(80, 130, 255)];

const BOX_COLOUR: Color32 = Color32::from_gray(200);
const CLIP_COLOUR: Color32 = Color32::from_rgb(255, 190, 60);

/// Where the frame is on screen (points; what is drawn is cut to it) and points per frame pixel.
pub struct Placement {
    pub rect: egui::Rect,
    pub scale: f32,
}

/// Draws the boxes and the axes for a frame made with `camera`.
pub fn draw(
    painter: &egui::Painter,
    at: &Placement,
    camera: &Camera,
    world: &WorldFrame,
    cells: [u32; 3],
    clip: Option<[f32; 6]>,
) {
    let painter = &painter.with_clip_rect(at.rect);
    let whole = [Vec3::ZERO, Vec3::from(cells.map(|c| c as f32))];
    draw_box(painter, at, camera, world, whole, BOX_COLOUR);
    if let Some(c) = clip {
        let lo = Vec3::new(c[0], c[1], c[2]).max(whole[0]);
        let hi = Vec3::new(c[3], c[4], c[5]).min(whole[1]);
        draw_box(painter, at, camera, world, [lo, hi], CLIP_COLOUR);
    }
    draw_axes(painter, at, camera);
}

/// A screen position (points) of a world point, or `None` behind a perspective camera.
fn screen(at: &Placement, camera: &Camera, p: Vec3) -> Option<Pos2> {
    let c = camera.view_projection() * p.extend(1.0);
    if c.w <= 1e-6 {
        return None;
    }
    let (x, y) = ((c.x / c.w + 1.0) * 0.5 * camera.width as f32, (c.y / c.w + 1.0) * 0.5 * camera.height as f32);
    Some(at.rect.min + egui::vec2(x, y) * at.scale)
}

/// The 12 edges of an index-space box `[lo, hi]`.
fn draw_box(
    painter: &egui::Painter,
    at: &Placement,
    camera: &Camera,
    world: &WorldFrame,
    [lo, hi]: [Vec3; 2],
    colour: Color32,
) {
    let corner = |k: usize| {
        let i = Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        screen(at, camera, world.to_world(i))
    };
    let corners: Vec<Option<Pos2>> = (0..8).map(corner).collect();
    for a in 0..8 {
        for bit in [1, 2, 4] {
            let b = a | bit;
            if b == a {
                continue;
            }
            if let (Some(p), Some(q)) = (corners[a], corners[b]) {
                painter.line_segment([p, q], Stroke::new(1.0, colour));
            }
        }
    }
}

/// The world axes as seen by the camera, 30 points long, in the frame's lower-left corner.
fn draw_axes(painter: &egui::Painter, at: &Placement, camera: &Camera) {
    let centre = Pos2::new(at.rect.left() + 40.0, at.rect.top() + camera.height as f32 * at.scale - 40.0);
    for (axis, colour) in AXIS_COLOURS.iter().enumerate() {
        let e = Vec3::AXES[axis];
        let dir = egui::vec2(e.dot(camera.right), -e.dot(camera.up));
        painter.line_segment([centre, centre + dir * 30.0], Stroke::new(2.0, *colour));
        let label = ["x", "y", "z"][axis];
        let font = egui::FontId::proportional(12.0);
        painter.text(centre + dir * 38.0, egui::Align2::CENTER_CENTER, label, font, *colour);
    }
}

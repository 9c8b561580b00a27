//! The SPIR-V that `build.rs` compiles from `shaders/`, embedded in the binary.

macro_rules! spirv {
    ($name:literal) => {
        include_bytes!(concat!(env!("OUT_DIR"), "/", $name, ".spv"))
    };
}

/// The compute ray caster.
pub static RAYCAST_COMP: &[u8] = spirv!("raycast.comp");
/// Driver self-test: instanced rectangles with premultiplied colour or a texture through a LUT.
pub static BLEND_TEST_VERT: &[u8] = spirv!("blend_test.vert");
pub static BLEND_TEST_FRAG: &[u8] = spirv!("blend_test.frag");
/// 3-D texture slicing.
pub static SLICE_VERT: &[u8] = spirv!("slice.vert");
pub static SLICE_FRAG: &[u8] = spirv!("slice.frag");
/// Coherent projection (paper integrator at the vertices, or pre-integrated per fragment).
pub static PROJECTION_VERT: &[u8] = spirv!("projection.vert");
pub static PROJECTION_FRAG: &[u8] = spirv!("projection.frag");
pub static PROJECTION_PREINT_FRAG: &[u8] = spirv!("projection_preint.frag");
/// Test harness: the optical model on one segment per invocation.
pub static SEGMENT_PIN_COMP: &[u8] = spirv!("segment_pin.comp");

//! bonvol: volume rendering with controlled error.
//!
//! A branch-on-need octree ([`tree::BonTree`]) fits every region of a [`volume::Volume`] with a
//! least-squares trilinear model; an error target and a data-importance function pick the coarsest regions
//! that are good enough ([`selection::Selection`]); the renderers draw exactly that selection. This
//! crate's CPU core (volume, io, tree, selection) has no GPU dependency. The method is that of
//! Van Gelder, Kim & Wilhelms, "Hierarchically Accelerated Ray Casting for Volume Rendering with
//! Controlled Error" (UCSC-CRL-95-31, 1995).

pub mod camera;
pub mod compare;
pub mod cpu;
pub mod distributed;
pub mod error_model;
pub mod framebuffer;
pub mod framing;
pub mod gpu;
pub mod io;
pub mod memory;
pub mod optics;
pub mod piecewise;
pub mod prepared;
pub mod probe;
pub mod progress;
pub mod render;
pub mod scene;
pub mod scratch_heap;
pub mod selection;
pub mod template;
pub mod transfer;
pub mod tree;
pub mod viewer;
pub mod volume;

//! Render tests: real frames through wgpu (lavapipe on machines without a GPU), read back and
//! compared with colours predicted from geometry and the `optics` module.
//!
//! Run with one test thread: every test builds its own small app on the one adapter.

// Loops over the six cube faces by index: the index is the face (its direction, its colour).
#![allow(clippy::needless_range_loop)]

mod bake;
mod budget;
mod common;
#[cfg(feature = "eval")]
mod evaluation;
mod examples;
mod exit;
mod light;
mod lookup;
mod memory;
mod neighbour;
mod planar;
mod probe_capture;
mod probe_lifecycle;
mod refraction;
mod rough;
mod showcase;
mod skybox;
#[cfg(feature = "eval")]
mod speckles;
mod stability;
#[cfg(feature = "gltf")]
mod tagging;
mod textures;

//! What the tools share: command-line parsing, the method flags of the measuring instrument,
//! the checker texture, the small probe scene and the showcase's scene.

// Each tool uses a part of this module.
#![allow(dead_code)]

// The checker texture is the showcase scene's module (one copy of the file in each tool).
pub use showcase::checker;
pub mod cli;
#[cfg(feature = "eval")]
pub mod method_args;
pub mod probe_scene;
#[path = "../../showcase/scene.rs"]
pub mod showcase;

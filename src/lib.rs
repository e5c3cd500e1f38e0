//! # bevy_prism
//!
//! Real-time dynamic reflections and refractions for [Bevy](https://bevyengine.org) 0.19.
//!
//! A [`ReflectionProbe`] renders the scene from its entity into an HDR cubemap (six 90° views)
//! every frame, or every n-th, or when what it sees changes, within a global
//! [`CaptureBudget`] of faces per frame that skips faces nothing samples, with the distance to
//! what each texel sees in its alpha; a
//! [`RefractiveMaterial`] searches that cubemap along each reflected and refracted ray (so
//! nearby objects appear where they are), follows refracted light through the object to its
//! exit surface and internal reflections, with exact or Schlick Fresnel weighting, chromatic
//! dispersion and Beer–Lambert absorption. Probes see each other's cubemaps *as they were at the end of the previous
//! frame*, so reflections of reflections build up one bounce per frame, deterministically.
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_prism::prelude::*;
//!
//! fn main() {
//!     App::new()
//!         .add_plugins((DefaultPlugins, PrismPlugin::default()))
//!         .add_systems(Startup, setup)
//!         .run();
//! }
//!
//! fn setup(
//!     mut commands: Commands,
//!     mut meshes: ResMut<Assets<Mesh>>,
//!     mut materials: ResMut<Assets<RefractiveMaterial>>,
//! ) {
//!     commands.spawn((
//!         Mesh3d(meshes.add(Sphere::new(1.0))),
//!         MeshMaterial3d(materials.add(RefractiveMaterial::mirror())),
//!         ReflectionProbe::default(),
//!         Transform::from_xyz(0.0, 1.0, 0.0),
//!     ));
//!     commands.spawn((Camera3d::default(), Transform::from_xyz(0.0, 1.0, 5.0)));
//! }
//! ```
//!
//! ## How it works
//!
//! The data path reads in one direction, one module per step:
//!
//! 1. [`probe`]: a [`ReflectionProbe`] component gets six capture cameras (one per cube face,
//!    oriented by the [`cubemap`] conventions) that follow the entity's position, and six HDR
//!    face images they render into. The probe's own entity and its descendants are removed
//!    from its own captures. Which faces render each frame is decided by their update mode,
//!    by how much of what the cameras see samples them, and by the budget. In the render
//!    world, after every capture view of the frame has
//!    rendered and before any other camera renders, each face's distances are written into its
//!    alpha and the face images are copied into the probe's cubemap ([`ProbeCubemap`]).
//! 2. [`material`]: a [`RefractiveMaterial`] on the probe entity (or on its descendants, or on
//!    an entity that names the probe with [`UseProbe`]) is bound to that cubemap and reflects
//!    and refracts it; [`optics`] holds the CPU twin of every formula its shaders use.
//!
//! 3. [`light`]: a [`ProbeLight`] on a probe makes its cubemap a Bevy reflection probe, so
//!    `StandardMaterial` meshes in its volume reflect the live scene (filtered by Bevy's GGX
//!    filter only on the frame after the cubemap changed).
//!
//! [`skybox`] turns equirectangular HDR images into cubemaps for Bevy's `Skybox` (and so for
//! the probes' backgrounds).
//!
//! Because captures read cubemaps that are only written between the captures and the main
//! views, every capture in frame *t* sees the other probes as they were at the end of frame
//! *t − 1*, whatever the spawn or camera order, and the main view sees frame *t*.
//!
//! ## Features
//! - `headless`: `headless`, a windowless render harness with GPU readback (the tests,
//!   examples and benchmarks use it);
//! - `eval` (implies `headless`): `eval`, the measuring instrument against a Mitsuba 3 path
//!   tracer: scene files both render, image metrics (PSNR, SSIM, FLIP) and frame timings;
//! - `inspector`: `inspector`, a live egui panel for probes and materials.

pub mod bake;
pub mod cubemap;
#[cfg(feature = "eval")]
pub mod eval;
#[cfg(feature = "headless")]
pub mod headless;
#[cfg(feature = "inspector")]
pub mod inspector;
pub mod light;
pub mod material;
pub mod optics;
pub mod probe;
pub mod skybox;

use bevy::prelude::*;

pub use light::{LightVolume, ProbeLight};
pub use material::{RefractiveMaterial, UseProbe};
pub use optics::{DispersionSampling, FresnelModel};
pub use probe::{
    AutoResolution, CaptureBudget, ProbeBackground, ProbeCubemap, ProbeReady, ProbeSystems, ProbeUpdate,
    ReflectionProbe,
};

// The README's Rust blocks compile as doc tests: its quick start builds as written.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

/// Everything a user needs, for `use bevy_prism::prelude::*;`.
pub mod prelude {
    pub use crate::PrismPlugin;
    pub use crate::bake::BakeProbe;
    pub use crate::light::{LightVolume, ProbeLight};
    pub use crate::material::{CaptureShading, RefractiveMaterial, UseProbe};
    pub use crate::optics::{CubeLookup, DispersionSampling, ExitSurface, FresnelModel};
    pub use crate::probe::{
        AutoResolution, BakedCubemap, CaptureBudget, LightClustering, ProbeBackground, ProbeCubemap, ProbeReady,
        ProbeSystems, ProbeUpdate, ReflectionProbe,
    };
    pub use crate::skybox::EquirectSkybox;
}

/// Adds reflection probes and the refractive material. Add it after `DefaultPlugins`.
///
/// It also has Bevy cluster lights on the CPU: Bevy's GPU clusterer runs five passes in every
/// camera view, and each probe adds six views (see [`probe::LightClustering`] to keep it).
#[derive(Default)]
pub struct PrismPlugin;

impl Plugin for PrismPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins((
            probe::ProbePlugin,
            material::RefractiveMaterialPlugin,
            light::ProbeLightPlugin,
            bake::BakePlugin,
            skybox::SkyboxPlugin,
        ));
    }
}

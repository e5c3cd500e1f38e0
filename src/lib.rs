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
//! The data path reads in one direction:
//!
//! 1. **Probe → captures.** A [`ReflectionProbe`] gets six capture cameras (one per cube face,
//!    oriented by the [`cubemap`] conventions; they carry [`ProbeFaceCamera`]) that follow the
//!    entity's position, and six HDR face images they render into. The probe's own entity and
//!    its descendants are left out of its captures. Which faces render each frame is decided by
//!    their [`ProbeUpdate`] mode, by how much of what the cameras see samples them, and by the
//!    [`CaptureBudget`].
//! 2. **Captures → cubemap.** In the render world, after every capture view of the frame has
//!    rendered and before any other camera renders, each face's distances are written into its
//!    alpha and the faces are copied into the probe's cubemap ([`ProbeCubemap`]).
//! 3. **Cubemap → material.** A [`RefractiveMaterial`] on the probe entity (or on its
//!    descendants, or on an entity that names the probe with [`UseProbe`]) is bound to that
//!    cubemap and reflects and refracts it, searching the cubemap's distances along each ray.
//! 4. **Cubemap → Bevy's lights.** A [`ProbeLight`] on a probe makes its cubemap a Bevy
//!    reflection probe, so `StandardMaterial` meshes in its volume reflect the live scene
//!    (filtered by Bevy's GGX filter only on the frame after the cubemap changed).
//!
//! [`EquirectSkybox`] turns equirectangular HDR images into cubemaps for Bevy's `Skybox` (and
//! so for the probes' backgrounds); [`BakeProbe`] writes a probe's cubemap to a KTX2 file that
//! [`BakedCubemap`] loads back.
//!
//! Because captures read cubemaps that are only written between the captures and the main
//! views, every capture in frame *t* sees the other probes as they were at the end of frame
//! *t − 1*, whatever the spawn or camera order, and the main view sees frame *t*.
//!
//! ## Features
//! - `ktx2` (default): Bevy's KTX2 loader, to load baked probes ([`BakedCubemap`]);
//! - `gltf` (default): glTF glass and mirrors load as [`RefractiveMaterial`]s ([`GltfMaterials`]);
//! - `exr`, `hdr`: Bevy's EXR and Radiance HDR loaders, for [`EquirectSkybox`] files;
//! - `inspector`: a live egui panel for probes and materials;
//! - `gizmos`: [`PrismGizmoPlugin`](gizmos::PrismGizmoPlugin), Bevy gizmos of probes, their
//!   faces, links and light volumes;
//! - `headless`: a windowless render harness with GPU readback (the tests and tools use it);
//! - `eval` (implies `headless`): the measuring instrument against a Mitsuba 3 path tracer:
//!   scene files both render, image metrics (PSNR, SSIM, FLIP) and frame timings.

#![warn(missing_docs)]
// Bevy systems take one parameter per resource and query, and their queries are long types.
#![allow(clippy::too_many_arguments, clippy::type_complexity)]
// `!(x > 0.0)` is meant where it stands: a NaN must take the branch a valid value would not.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod bake;
pub mod cubemap;
#[cfg(feature = "eval")]
pub mod eval;
#[cfg(feature = "gizmos")]
pub mod gizmos;
#[cfg(feature = "gltf")]
mod gltf;
#[cfg(feature = "headless")]
pub mod headless;
#[cfg(feature = "inspector")]
pub mod inspector;
mod light;
mod material;
#[doc(hidden)]
pub mod optics;
mod planar;
mod probe;
mod skybox;

use bevy::prelude::*;

pub use api::*;

pub use light::{LightStats, environment_light};
pub use material::{DEFAULT_INTERNAL_BOUNCES, MAX_INTERNAL_BOUNCES, check_cube_texture};
pub use planar::{MAX_PLANAR_DEPTH, MAX_PLANAR_VIEWS};
pub use probe::{ProbeSampler, ProbeSchedule, ProbeSky, ProbeStats, RecaptureProbes};
pub use skybox::{ConversionReport, EquirectSkyboxCubemap, MAX_FACE_SIZE, equirect_to_cubemap};

/// What the prelude holds, listed once: the root re-exports it too.
mod api {
    pub use crate::bake::{BakeProbe, ProbeBaked};
    #[cfg(feature = "gizmos")]
    pub use crate::gizmos::{PrismGizmoPlugin, ProbeGizmoConfigGroup, ShowProbeGizmo};
    #[cfg(feature = "gltf")]
    pub use crate::gltf::GltfMaterials;
    pub use crate::light::{LightVolume, ProbeLight};
    pub use crate::material::{AutoProbe, AutoProbes, CaptureShading, RefractiveMaterial, UseProbe};
    pub use crate::optics::{CubeLookup, DispersionSampling, ExitSurface, FresnelModel};
    pub use crate::planar::{PlanarMode, PlanarReflection, PlanarViewCamera};
    pub use crate::probe::{
        AutoResolution, BakedCubemap, CaptureBudget, LightClustering, ProbeBackground, ProbeCubemap,
        ProbeFaceCamera, ProbeReady, ProbeSystems, ProbeUpdate, ReflectionProbe,
    };
    pub use crate::skybox::EquirectSkybox;
}

/// Everything a user needs, for `use bevy_prism::prelude::*;`.
pub mod prelude {
    pub use crate::PrismPlugin;
    pub use crate::api::*;
}

/// What the crate's own tests, examples and tools reach of its internals. Not API: it may
/// change in any release.
#[doc(hidden)]
pub mod internal {
    pub use crate::bake::{ktx2_cubemap, read_ktx2};
    pub use crate::material::{CAPTURE_MIRROR_SEARCH, MaterialBinding};
    pub use crate::planar::{MeshPlane, PlanarRow};
    pub use crate::probe::{DEMAND_GAIN, check_cubemap};
    pub use crate::skybox::equirect_uv;
}

// The README's Rust blocks compile as doc tests: its quick start builds as written.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

/// Adds reflection probes, the refractive material, probe lights, baking and HDRI skies. Add
/// it after `DefaultPlugins`.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// App::new()
///     .add_plugins((DefaultPlugins, PrismPlugin { light_clustering: LightClustering::Gpu, ..default() }))
///     .run();
/// ```
///
/// Objects without a probe get one ([`AutoProbes`], a resource); glTF glass (and, if asked,
/// mirrors) load as [`RefractiveMaterial`]s (`gltf`).
#[derive(Clone, Debug, Default)]
pub struct PrismPlugin {
    /// How Bevy clusters lights, for every view of the app. This changes Bevy's own
    /// `GlobalClusterSettings` at startup: the default, [`LightClustering::Cpu`], turns Bevy's
    /// GPU light clustering off, because it runs five passes in every camera view and each probe
    /// adds six views.
    pub light_clustering: LightClustering,
    /// Which glTF materials load as [`RefractiveMaterial`]s (the `gltf` feature): the loader
    /// reads this, so it is a plugin setting rather than a resource.
    #[cfg(feature = "gltf")]
    pub gltf: GltfMaterials,
}

impl Plugin for PrismPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.light_clustering).add_plugins((
            probe::ProbePlugin,
            material::RefractiveMaterialPlugin,
            light::ProbeLightPlugin,
            bake::BakePlugin,
            skybox::SkyboxPlugin,
        ));
        planar::plugin(app);
    }

    fn finish(&self, app: &mut App) {
        #[cfg(feature = "gltf")]
        gltf::plugin(app, self.gltf);
        #[cfg(not(feature = "gltf"))]
        let _ = app;
    }
}

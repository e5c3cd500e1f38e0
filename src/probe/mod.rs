//! Dynamic cube-map reflection probes.
//!
//! A [`ReflectionProbe`] renders the scene around its entity into an HDR cubemap: six capture
//! cameras with a 90° field of view, one per cube face, placed at the entity's world position and
//! oriented as Bevy's [`CUBE_MAP_FACES`] (face order +X, −X, +Y, −Y, +Z, −Z of the cube-map
//! lookup direction, which is the world direction with Z negated: cube maps are left-handed,
//! Bevy's world is right-handed, and Bevy's shaders flip Z when they sample). This is the classic
//! dynamic environment map (Greene, "Environment Mapping and Other Applications of World
//! Projections", IEEE CG&A 1986), the technique the seed report and GTA V use.
//!
//! Modules, in the order data flows:
//! - [`capture`]: the capture cameras and face images of each probe, their life cycle,
//!   validation of the probe's settings, and self-exclusion;
//! - [`schedule`]: which faces render this frame ([`ProbeUpdate`]); the home of a later
//!   per-frame face budget;
//! - [`copy`]: the render-world copy of the freshly rendered faces into the sampled cubemap,
//!   placed after all captures and before every other camera, which makes multi-bounce
//!   reflections deterministic.
//!
//! ## Self-exclusion and render layers
//! The capture cameras see the probe's [`ReflectionProbe::capture_layers`] (by default the
//! probe entity's own [`RenderLayers`], layer 0 if it has none). Independently of layers, the
//! probe entity and all its descendants are removed from its *own* capture views after Bevy
//! computes visibility, so an object never captures its own inside. Your `RenderLayers` are
//! never changed. The probe's meshes still cast shadows into its own captures (a real object
//! would shadow the floor around it).
//!
//! [`CUBE_MAP_FACES`]: bevy::camera::primitives::CUBE_MAP_FACES

pub mod capture;
pub mod copy;
pub mod schedule;

use bevy::camera::visibility::RenderLayers;
use bevy::prelude::*;

pub use capture::{CAPTURE_ORDER, ProbeCubemap, ProbeFaceCamera};
pub use schedule::{ProbeStats, ProbeUpdate};

/// Renders the scene around this entity into a cubemap, every frame by default.
///
/// The cubemap ([`ProbeCubemap`], added by the plugin) is what a
/// [`RefractiveMaterial`](crate::RefractiveMaterial) on this entity, on its descendants or on
/// any entity with [`UseProbe`](crate::UseProbe) pointing here samples.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// fn spawn(mut commands: Commands) {
///     commands.spawn((
///         ReflectionProbe { resolution: 256, ..default() },
///         Transform::from_xyz(0.0, 1.0, 0.0),
///     ));
/// }
/// ```
///
/// Invalid settings never panic: a resolution of 0, a non-finite or non-positive `near`, or
/// `far <= near` disable the probe with an error naming the entity and value; a resolution
/// that is not a power of two is rounded up to one and a resolution above the adapter's
/// limit is clamped to it, with a warning. A probe whose transform is not finite skips its
/// captures (keeping its last cubemap) until the transform is finite again.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default, Debug, Clone)]
#[require(Transform, Visibility)]
pub struct ReflectionProbe {
    /// Width and height of each cube face, in texels. A power of two; default 128 (what GTA V
    /// used for its car reflections).
    pub resolution: u32,
    /// Near plane of the capture views, in world units (> 0). Geometry closer to the probe
    /// centre than this is not captured.
    pub near: f32,
    /// Far plane of the capture views, in world units (> `near`).
    pub far: f32,
    /// What the captures show where no geometry is.
    pub background: ProbeBackground,
    /// When the probe re-renders.
    pub update: ProbeUpdate,
    /// Render layers the capture views see; `None` uses the probe entity's own layers.
    pub capture_layers: Option<RenderLayers>,
}

impl Default for ReflectionProbe {
    fn default() -> Self {
        Self {
            resolution: 128,
            near: 0.05,
            far: 1000.0,
            background: ProbeBackground::Scene,
            update: ProbeUpdate::EveryFrame,
            capture_layers: None,
        }
    }
}

/// What a probe's captures show behind all geometry.
#[derive(Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Default, Debug, Clone)]
pub enum ProbeBackground {
    /// The scene's background: the [`Skybox`](bevy::core_pipeline::Skybox), clear colour and
    /// exposure of the scene camera (the active non-capture 3D camera with the lowest order).
    /// Falls back to [`ClearColor`] when there is no such camera.
    #[default]
    Scene,
    /// A solid colour (linear HDR values above 1 are kept).
    Color(Color),
    /// A cubemap image of its own.
    Skybox {
        /// A cubemap (`TextureViewDimension::Cube`) image.
        image: Handle<Image>,
        /// Brightness in cd/m², as Bevy's `Skybox::brightness`.
        brightness: f32,
    },
}

/// Sets up probe capture; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct ProbePlugin;

impl Plugin for ProbePlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<ReflectionProbe>().register_type::<ProbeCubemap>().add_plugins((
            capture::plugin,
            schedule::plugin,
            copy::plugin,
        ));
    }
}

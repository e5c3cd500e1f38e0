//! Dynamic cube-map reflection probes.
//!
//! A [`ReflectionProbe`] renders the scene around its entity into an HDR cubemap: six capture
//! cameras with a 90° field of view, one per cube face, placed at the entity's world position and
//! oriented by the crate's [cubemap conventions](crate::cubemap). This is the classic dynamic
//! environment map (Greene, "Environment Mapping and Other Applications of World Projections",
//! IEEE CG&A 1986), the technique the seed report and GTA V use.
//!
//! Data flows through the submodules in this order, each depending only on the types here:
//! - `capture` (main world): the capture cameras and face images of each probe, their life
//!   cycle, validation of the probe's settings, and self-exclusion;
//! - `update` (main world): which faces render this frame: each probe's [`ProbeUpdate`]
//!   mode, what the cameras sample of it ([`ProbeSampler`]), what changed, and the global
//!   [`CaptureBudget`] ([`ProbeSchedule`], [`ProbeStats`], [`ProbeReady`]); the face size an
//!   [`AutoResolution`] probe wants (applied by `capture` in the next frame); which shadow
//!   casters the capture views draw ([`ReflectionProbe::shadows`]);
//! - `render` (render world): the distance pass that stores each texel's distance in its alpha
//!   channel, and the copy of the freshly rendered faces into the sampled [`ProbeCubemap`],
//!   placed after all captures and before every other camera, which makes multi-bounce
//!   reflections deterministic.
//!
//! `clustering` has Bevy cluster lights on the CPU ([`LightClustering`]): its GPU clusterer
//! runs five passes in every camera view, and a probe adds six.
//!
//! Their systems run in the [`ProbeSystems`] sets, ordered once by [`ProbePlugin`]; order your
//! own systems against those sets.
//!
//! ## Self-exclusion and render layers
//! The capture cameras see the probe's [`ReflectionProbe::capture_layers`] (by default the
//! probe entity's own [`RenderLayers`], layer 0 if it has none). Independently of layers, the
//! probe entity and all its descendants are removed from its *own* capture views after Bevy
//! computes visibility, so an object never captures its own inside. Your `RenderLayers` are
//! never changed. The probe's meshes still cast shadows into its own captures (a real object
//! would shadow the floor around it).
//!
//! ## Changing resolution
//! A probe whose resolution changes (by hand or through [`AutoResolution`]) gets new capture
//! views and a new cubemap, but its [`ProbeCubemap`] keeps the old image until every face the
//! new one needs has been captured (in an earlier frame, so other probes never see a black
//! face either): materials never flash black, under any budget. The old image is then dropped.

mod baked;
mod capture;
mod clustering;
mod render;
mod update;

use bevy::camera::visibility::{RenderLayers, VisibilitySystems};
use bevy::light::SimulationLightSystems;
use bevy::prelude::*;
use bevy::render::extract_component::ExtractComponent;
use bevy::render::render_resource::ShaderType;
use bevy::transform::TransformSystems;

pub(crate) use baked::BakedState;
pub use baked::{BakedCubemap, check_cubemap};
pub(crate) use capture::same_skybox;
pub use clustering::LightClustering;
pub(crate) use update::FilterDebt;
pub use update::{
    CaptureBudget, DEMAND_GAIN, ProbeReady, ProbeSampler, ProbeSchedule, ProbeStats, ProbeUpdate,
    RecaptureProbes, WholeCubemapRead,
};
pub(crate) use update::{CapturesOnly, box_corners};

/// Camera order of every capture view: far below any user camera, so that captures render
/// first and every other camera sees this frame's cubemaps.
pub const CAPTURE_ORDER: isize = -1_000_000;

/// Renders the scene around this entity into a cubemap, every frame by default, within the
/// global [`CaptureBudget`] (faces nothing samples are skipped; see [`ProbeUpdate`]).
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
#[require(Transform, Visibility, ProbeSchedule)]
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
    /// When the probe re-renders (within the global [`CaptureBudget`]).
    pub update: ProbeUpdate,
    /// Render layers the capture views see; `None` uses the probe entity's own layers.
    pub capture_layers: Option<RenderLayers>,
    /// Whether shadowed directional lights cast shadows in the captures (default `true`).
    ///
    /// Bevy 0.19 renders a shadowed directional light's cascades (4 by default) once more for
    /// every camera view, capture faces included; with `false` the capture views draw no
    /// shadow casters into their cascades, so the captured scene is lit as if nothing cast a
    /// shadow (Bevy still clears those cascades). Point and spot light shadows are shared by
    /// all views and stay.
    pub shadows: bool,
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
            shadows: true,
        }
    }
}

/// On a [`ReflectionProbe`]: choose its face size from how large the objects that sample it
/// appear on screen, instead of [`ReflectionProbe::resolution`] (which is then only the size
/// of the first capture, clamped to `min..=max`).
///
/// The size is `π·D/8` rounded up to a power of two, where `D` is the largest on-screen
/// extent, in pixels, of the bounding box of an object that samples the probe
/// ([`ProbeSampler`]), over all active non-capture cameras: the centre of a mirror sphere of that diameter then shows
/// about one cube texel per pixel (its reflected direction turns 4/D radians per pixel there,
/// a face spans π/2 radians), the rest of it more; a glass object's extent counts twice (its
/// lens magnifies what stands near it). Boxes are clipped just in front of the eye
/// and to the viewport, so an object around the camera counts as filling the view; an object
/// no camera sees gets `min`; a probe that no `ProbeSampler` names keeps its own resolution
/// (clamped), and so does every probe while no active perspective camera can measure it.
/// The size grows as soon as it is needed and shrinks only when `π·D/8` falls below 0.4 of
/// the current size, so objects near a threshold do not flip between sizes; a change never
/// flashes black (materials keep the old cubemap until the new size's faces are captured). `Paused` probes and converged `Once` probes keep
/// their size; the size never exceeds what fits one face in
/// [`CaptureBudget::texels_per_frame`] (a larger face would never render).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// # use bevy_prism::AutoResolution;
/// fn spawn(mut commands: Commands) {
///     commands.spawn((
///         ReflectionProbe::default(),
///         AutoResolution { min: 32, max: 256 },
///         Transform::from_xyz(0.0, 1.0, 0.0),
///     ));
/// }
/// ```
///
/// `min` and `max` are rounded to powers of two (`min` up, `max` down; a size above the
/// adapter's limit is clamped to it, as for [`ReflectionProbe::resolution`]); `min` 0 counts
/// as 1, and `min > max` swaps them, with a warning naming the entity.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq, Eq)]
#[reflect(Component, Default, Debug, Clone)]
pub struct AutoResolution {
    /// Smallest face size, in texels.
    pub min: u32,
    /// Largest face size, in texels.
    pub max: u32,
}

impl Default for AutoResolution {
    fn default() -> Self {
        Self { min: 32, max: 256 }
    }
}

impl AutoResolution {
    /// `min..=max` as used: powers of two (`min` up, `max` down; 0 counts as 1; swapped if
    /// reversed).
    pub fn range(&self) -> (u32, u32) {
        let (lo, hi) = (self.min.min(self.max).max(1), self.min.max(self.max).max(1));
        let hi = 1u32 << (31 - hi.leading_zeros());
        (lo.checked_next_power_of_two().unwrap_or(hi).min(hi), hi)
    }
}

/// The face size `update` chose for an [`AutoResolution`] probe; `capture` applies it.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct WantedResolution(pub u32);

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

/// The cubemap a probe renders into, added to the probe entity by the plugin.
///
/// `image` is a 6-layer cube image in the crate's [`cubemap::FORMAT`](crate::cubemap::FORMAT)
/// (`Rgba16Float`), faces in [layer order](crate::cubemap), usable wherever Bevy takes a
/// cubemap (a material's `texture_cube`, a `Skybox`). Before its first capture it is black.
///
/// **RGB** is the linear radiance the capture saw (scaled by the scene camera's exposure, as
/// Bevy's own views are). **Alpha** is the distance, in world units, from the probe centre to
/// the surface that texel sees, or
/// [`BACKGROUND_DISTANCE`](crate::cubemap::BACKGROUND_DISTANCE) where only the background
/// (sky or clear colour) was seen: a distance map in the sense of Szirmay-Kalos et al. 2005.
/// Half-float precision: relative error ≤ 2⁻¹¹ (0.05 %, 5 mm at 10 m). Bilinear filtering
/// blends distances across silhouettes into surfaces that are not there: read distances with
/// a nearest-texel sampler, as the material's search does.
///
/// The image has a full mip chain: after each frame's faces are copied in, the render world
/// rebuilds every level below the first from the one above (2×2 means, alpha included, which
/// below level 0 is a mean distance and no distance map), except the last (1 × 1), which
/// holds the mean over all six faces in every face: the environment's mean, which the
/// material reads for light leaving a glass mesh after its last internal bounce (exact for
/// power-of-two sizes; odd levels drop their last row and column).
#[derive(Component, Clone, Debug, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct ProbeCubemap {
    /// The cubemap image.
    pub image: Handle<Image>,
    /// Its face size in texels (the validated [`ReflectionProbe::resolution`], or the size
    /// [`AutoResolution`] chose; while a new size is being captured, the old one's).
    pub resolution: u32,
}

/// What a probe's captures show behind all geometry, resolved from its
/// [`ProbeBackground`] and the scene camera, kept up to date by the plugin on the probe entity.
///
/// A cubemap texel that saw only this background is `clear` or, with a `skybox`, the skybox
/// in direction `rotation⁻¹ · d` (Bevy's convention) times `brightness`. Materials use it for
/// rays that leave everything the probe captured: exact for a background at infinity.
#[derive(Component, Clone, Debug, PartialEq, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct ProbeSky {
    /// The skybox cubemap, if there is one (it covers the clear colour everywhere).
    pub skybox: Option<Handle<Image>>,
    /// Skybox brightness times the capture views' exposure: the factor from skybox texels to
    /// cubemap texels.
    pub brightness: f32,
    /// The skybox's rotation.
    pub rotation: Quat,
    /// The clear colour (linear), where there is no skybox.
    pub clear: LinearRgba,
    /// The capture views' exposure (Bevy's `Exposure::exposure()` of the scene camera): a
    /// cubemap texel's RGB is the radiance it saw times this.
    pub exposure: f32,
}

/// Marks one of a probe's six capture cameras.
#[derive(Component, Clone, Copy, Debug, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct ProbeFaceCamera {
    /// The probe entity this camera captures for.
    pub probe: Entity,
    /// Face index in [layer order](crate::cubemap).
    pub face: u8,
}

/// The probe systems, in the order they run in `PostUpdate` (ordered by [`PrismPlugin`](crate::PrismPlugin)).
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ProbeSystems {
    /// Builds, rebuilds and removes capture views from the probes' settings and moves them to
    /// the probes' positions (after transform propagation, before frusta are computed).
    Capture,
    /// Decides which capture faces render this frame (before visibility is checked). Systems
    /// that read [`ProbeCubemap`]s or [`ProbeStats`] of this frame run after it.
    Update,
    /// Removes each probe's own meshes from its capture views (after visibility).
    ExcludeSelf,
}

/// Validated settings of a probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ProbeSettings {
    /// Face size in texels: a power of two within the adapter's limit.
    pub resolution: u32,
    /// Near plane.
    pub near: f32,
    /// Far plane.
    pub far: f32,
}

/// Plugin-internal state of a probe with live capture views: written by `capture`, read by
/// `update`.
#[derive(Component, Clone)]
pub(crate) struct ProbeCapture {
    /// The six capture cameras; their render targets hold the face images.
    pub cameras: [Entity; 6],
    /// The cubemap the views write into; [`ProbeCubemap`] points at it once its needed faces
    /// are captured (see "Changing resolution" in the module docs).
    pub cube: Handle<Image>,
    pub settings: ProbeSettings,
    /// Whether the last transform was finite; captures are skipped while it is not.
    pub transform_ok: bool,
}

impl ProbeCapture {
    /// Bytes of GPU texture memory the probe's own images take (six faces and the cubemap).
    pub fn texture_bytes(&self) -> u64 {
        2 * cubemap_bytes(self.settings.resolution)
    }
}

/// Bytes of six `resolution`² faces in [`cubemap::FORMAT`](crate::cubemap::FORMAT) (8 bytes a
/// texel): one cubemap, or one probe's six face images.
pub(crate) fn cubemap_bytes(resolution: u32) -> u64 {
    (resolution as u64).pow(2) * 8 * 6
}

/// On a capture camera: where its face image goes (extracted to the render world, where the
/// copy reads it).
#[derive(Component, Clone, Copy, Debug, ExtractComponent)]
pub(crate) struct ProbeFaceTarget {
    /// The probe's cubemap.
    pub cube: AssetId<Image>,
    /// The face image the camera renders into.
    pub face: AssetId<Image>,
    /// Cube layer (face index).
    pub layer: u32,
}

/// On a capture camera: what the distance pass needs (extracted, and uploaded as a uniform).
#[derive(Component, Clone, Copy, Debug, ExtractComponent, ShaderType)]
pub(crate) struct CaptureDistance {
    /// Near plane of the view.
    pub near: f32,
}

/// Sets up probe capture; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct ProbePlugin;

impl Plugin for ProbePlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<ReflectionProbe>()
            .register_type::<ProbeCubemap>()
            .register_type::<ProbeFaceCamera>()
            .register_type::<ProbeSky>()
            .register_type::<AutoResolution>()
            .register_type::<BakedCubemap>()
            .configure_sets(
                PostUpdate,
                (
                    ProbeSystems::Capture
                        .after(TransformSystems::Propagate)
                        .before(VisibilitySystems::UpdateFrusta),
                    // Before cascades are built: Bevy builds a directional light's cascades only
                    // for the cameras active then, and panics when rendering an active view
                    // that has none.
                    ProbeSystems::Update
                        .after(ProbeSystems::Capture)
                        .before(VisibilitySystems::CheckVisibility)
                        .before(SimulationLightSystems::UpdateDirectionalLightCascades),
                    ProbeSystems::ExcludeSelf
                        .after(VisibilitySystems::CheckVisibility)
                        .before(SimulationLightSystems::CheckLightVisibility),
                ),
            )
            .add_plugins((capture::plugin, clustering::plugin, update::plugin, render::plugin));
    }
}

//! Probes as Bevy light probes: live image-based lighting for `StandardMaterial`.
//!
//! A [`ProbeLight`] on a [`ReflectionProbe`] turns the probe's cubemap into a Bevy reflection
//! probe (a `LightProbe` with an `EnvironmentMapLight`), so every `StandardMaterial` mesh in
//! its volume — rough metal, car paint, a glossy floor — reflects the live scene, not only the
//! objects with a [`RefractiveMaterial`](crate::RefractiveMaterial).
//!
//! Bevy's PBR shades image-based light with the split-sum approximation (Karis, "Real Shading
//! in Unreal Engine 4", SIGGRAPH 2013): a mip chain of the environment prefiltered with the GGX
//! lobe of increasing roughness (sampled by roughness), and a diffuse irradiance cubemap. The
//! filtering is this module's own compute prefilter (`prefilter`: GGX and cosine lobes read
//! from the cubemap's mip chain by filtered importance sampling), run once after the probe's
//! cubemap was rewritten — once every face it needs was captured since the last pass (a
//! [`CaptureBudget`](crate::CaptureBudget) spreads a probe's faces over frames), or
//! [`MAX_FILTER_DELAY`] frames after the first of them, and after a change of resolution: a
//! `Paused`, converged `Once` or unchanged `OnChange` probe costs no filtering at all. Each
//! pass counts in the [`CaptureBudget`](crate::CaptureBudget) as
//! [`CaptureBudget::faces_per_filter`](crate::CaptureBudget::faces_per_filter) faces.
//! [`LightStats`] counts the filter passes that ran.
//!
//! ## Rough materials
//! The same filtered mip chain is what a rough [`RefractiveMaterial`](crate::RefractiveMaterial)
//! reads ([`optics::rough`](crate::optics::rough)): a probe that rough materials sample
//! ([`RoughReaders`]) is filtered on the same frames as a probe light — one pass per refreshed
//! cubemap serves both — and, without a [`ProbeLight`], lights nothing. Its chain is published
//! on the probe as [`GgxChain`] once a pass has filled it. A probe nothing rough reads and with
//! no light costs no filtering.
//!
//! ## Timing
//! The filter runs before this frame's captures, so `StandardMaterial` sees the cubemap as it
//! was at the end of frame *t − 1* (one frame later than a `RefractiveMaterial` on the probe,
//! which sees frame *t*). Captures see the lit `StandardMaterial`s as of the previous filter,
//! the same one-bounce-per-frame rule as probes seeing each other.
//!
//! ## Submodules
//! - `filter`: which filter entities owe a pass this frame, checked in the render world to
//!   have run, also serving [`EquirectSkybox`](crate::skybox::EquirectSkybox)'s environment
//!   light ([`environment_light`]);
//! - `prefilter` (with `prefilter.wgsl`): the passes, in the render world;
//! - `cameras`: the fallback that gives a probe's light to the cameras' own
//!   `EnvironmentMapLight` ([`LightVolume::Cameras`]).
//!
//! ## No feedback
//! The probe's own entity and its descendants never appear in its own captures (see
//! [`probe`](crate::probe)), so a `StandardMaterial` sphere carrying its own probe does not
//! reflect its own inside.

mod cameras;
mod filter;
mod prefilter;

use bevy::camera::visibility::{RenderLayers, VisibilitySystems};
use bevy::light::{EnvironmentMapLight, LightProbe, ParallaxCorrection};
use bevy::prelude::*;
use bevy::render::RenderApp;
use bevy::render::renderer::RenderDevice;
use bevy::render::settings::WgpuFeatures;

pub use filter::environment_light;
use filter::{EnvironmentFilter, FilterLog};

use crate::probe::{
    BakedCubemap, ProbeCubemap, ProbeSchedule, ProbeSky, ProbeSystems, ReflectionProbe, WholeCubemapRead,
};

/// On a [`ReflectionProbe`]: also light Bevy's `StandardMaterial` meshes with the probe's live
/// cubemap (GGX-prefiltered specular and diffuse irradiance, filtered only when the cubemap
/// changed), in a cube around the probe or through the cameras ([`LightVolume`]).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// fn spawn(mut commands: Commands) {
///     // Every StandardMaterial within 4 m of (0, 1, 0) reflects what this probe sees.
///     commands.spawn((
///         ReflectionProbe::default(),
///         ProbeLight { volume: LightVolume::Cube(8.0), ..default() },
///         Transform::from_xyz(0.0, 1.0, 0.0),
///     ));
/// }
/// ```
///
/// Invalid settings (a cube size that is not finite and positive, a negative or non-finite
/// intensity, falloff outside `0..=1`, a parallax box that is not finite and positive) switch
/// the light off with a warning naming the entity and value; the probe itself keeps working.
#[derive(Component, Reflect, Clone, Debug, PartialEq)]
#[reflect(Component, Default, Debug, Clone)]
#[require(ReflectionProbe)]
pub struct ProbeLight {
    /// Which meshes the light reaches.
    pub volume: LightVolume,
    /// Parallax correction of a [`LightVolume::Cube`]: `None` takes everything captured as infinitely far (a lookup by
    /// direction, like [`CubeLookup::Centre`](crate::CubeLookup::Centre));
    /// `Some(half_extents)` takes it as the walls of that box around the probe (world units;
    /// Bevy's parallax-corrected cubemaps, right for a probe in the middle of a box room).
    pub parallax: Option<Vec3>,
    /// Fraction of a [`LightVolume::Cube`], per axis, over which the light fades out towards
    /// its faces (Bevy's `LightProbe::falloff`).
    pub falloff: Vec3,
    /// Scale on the captured radiance (1: physically right).
    pub intensity: f32,
}

impl Default for ProbeLight {
    fn default() -> Self {
        Self { volume: LightVolume::Cube(10.0), parallax: None, falloff: Vec3::ZERO, intensity: 1.0 }
    }
}

/// Which meshes a [`ProbeLight`] lights.
#[derive(Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Debug, Clone)]
pub enum LightVolume {
    /// A Bevy reflection probe (`LightProbe` + `EnvironmentMapLight`): the meshes inside a cube
    /// of this edge length (world units) centred on the probe and aligned with the world axes
    /// (the cubemap is captured along them). Meshes in several volumes blend them by Bevy's
    /// rules (at most 8 per view).
    ///
    /// Bevy 0.19 disables reflection probes on adapters without texture binding arrays
    /// (WebGL 2, many mobile GPUs, Mesa's lavapipe); there the light falls back to
    /// [`LightVolume::Cameras`], with a warning.
    Cube(f32),
    /// The cameras' `EnvironmentMapLight` (no volume, no parallax correction): every mesh a
    /// camera renders, captures included. A camera takes the nearest such probe, in place of
    /// an `EnvironmentMapLight` of its own (a sky's), which it gets back when no such probe is
    /// left. The probe's cubemap shows the sky too, so nothing of the sky's light is lost.
    Cameras,
}

impl ProbeLight {
    /// Why these settings cannot light anything, if they cannot.
    pub fn validate(&self) -> Result<(), String> {
        if let LightVolume::Cube(size) = self.volume
            && !(size.is_finite() && size > 0.0)
        {
            return Err(format!("cube size {size} must be finite and > 0"));
        }
        if !(self.intensity.is_finite() && self.intensity >= 0.0) {
            return Err(format!("intensity {} must be finite and >= 0", self.intensity));
        }
        if !self.falloff.cmpge(Vec3::ZERO).all() || !self.falloff.cmple(Vec3::ONE).all() {
            return Err(format!("falloff {} must be within 0..=1 on each axis", self.falloff));
        }
        if let Some(p) = self.parallax
            && !(p.is_finite() && p.cmpgt(Vec3::ZERO).all())
        {
            return Err(format!("parallax box {p} must be finite and > 0 on each axis"));
        }
        Ok(())
    }
}

/// Filter passes of probe lights, for stats panels, tests and benchmarks.
#[derive(Resource, Default, Debug, Clone, Reflect)]
#[reflect(Resource, Default, Debug, Clone)]
pub struct LightStats {
    /// Probe lights alive.
    pub lights: u32,
    /// Filter passes requested this frame (they run in this frame's render).
    pub filtering: u32,
    /// Filter passes requested and seen to run since startup (in the render world), for probe
    /// lights and rough materials.
    pub filtered: u64,
    /// Probes filtered only because rough materials read them (no [`ProbeLight`]).
    pub rough_only: u32,
}

/// On a probe with a [`ProbeLight`] or [`RoughReaders`] whose light-probe entity exists.
#[derive(Component, Clone, Copy, Debug)]
struct LitBy;

/// On a probe whose cubemap rough materials read (set by the material module): its cubemap
/// is filtered with the GGX lobe whenever it changes, as a [`ProbeLight`]'s is.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct RoughReaders;

/// On a probe filtered for a light or rough materials: the GGX-prefiltered mip chain of its
/// cubemap (Bevy's specular map: level `k` at perceptual roughness `k / (levels − 1)`),
/// present once a filter pass has filled it.
#[derive(Component, Clone, Debug, PartialEq)]
pub(crate) struct GgxChain(pub Handle<Image>);

/// A probe filtered for either reason.
type Filtered = Or<(With<ProbeLight>, With<RoughReaders>)>;

/// Frames a rewritten face waits for the rest of its cubemap before the light is filtered
/// anyway.
pub const MAX_FILTER_DELAY: u32 = 6;

/// On a light-probe entity: whom it lights for.
#[derive(Component, Debug)]
struct ProbeLightState {
    probe: Entity,
    /// The faces the probe rendered in the previous frame (in its cubemap now).
    rendered_last: [bool; 6],
    /// Faces rewritten since the last filter pass was owed.
    unfiltered: [bool; 6],
    /// Frames since the first of them.
    waiting: u32,
    /// The light's Bevy components follow the current settings.
    configured: bool,
    /// Lighting through the cameras' environment maps ([`LightVolume::Cameras`]).
    cameras: bool,
    /// Valid settings and a cubemap: the light shines.
    lit: bool,
    /// The probe's last finite position.
    position: Vec3,
    /// The filter job making maps for a cubemap of a new size, and that cubemap.
    swap: Option<(Entity, AssetId<Image>)>,
    /// A filter pass owed while the job runs.
    owed: bool,
    /// Filtered for rough materials only: no light (as configured).
    filter_only: bool,
}

/// Adds [`ProbeLight`]; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct ProbeLightPlugin;

impl Plugin for ProbeLightPlugin {
    fn build(&self, app: &mut App) {
        let log = FilterLog::default();
        app.register_type::<ProbeLight>()
            .register_type::<LightStats>()
            .init_resource::<LightStats>()
            .insert_resource(log.clone())
            .add_systems(
                PostUpdate,
                (
                    despawn_orphans,
                    spawn_lights,
                    update_lights,
                    filter::run_filters,
                    publish_chains,
                    cameras::light_cameras,
                )
                    .chain()
                    .after(ProbeSystems::Update)
                    .before(VisibilitySystems::CheckVisibility),
            )
            .add_systems(PostUpdate, read_whole_cubemaps.before(ProbeSystems::Update));
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app.insert_resource(log);
        }
        app.add_plugins(prefilter::plugin);
    }
}

/// A light (and a chain) is filtered from every face of its probe's cubemap, seen or not by
/// the cameras.
fn read_whole_cubemaps(lights: Query<Entity, Filtered>, mut whole: MessageWriter<WholeCubemapRead>) {
    whole.write_batch(lights.iter().map(WholeCubemapRead));
}

/// Removes the light of a probe that lost its [`ProbeLight`] (and its rough readers) or was
/// despawned.
fn despawn_orphans(
    mut commands: Commands,
    lights: Query<(Entity, &ProbeLightState)>,
    probes: Query<(), Filtered>,
) {
    for (light, state) in &lights {
        if probes.get(state.probe).is_err() {
            commands.entity(light).despawn();
            if let Some((job, _)) = state.swap {
                commands.entity(job).despawn();
            }
            if let Ok(mut probe) = commands.get_entity(state.probe) {
                probe.try_remove::<(LitBy, GgxChain)>();
            }
        }
    }
}

/// Gives each new [`ProbeLight`] its light-probe entity (lit once its cubemap exists).
fn spawn_lights(mut commands: Commands, probes: Query<Entity, (Filtered, Without<LitBy>)>) {
    for probe in &probes {
        commands.spawn((
            Name::new("probe light"),
            LightProbe::default(),
            Visibility::Hidden,
            ProbeLightState {
                probe,
                rendered_last: [false; 6],
                unfiltered: [false; 6],
                waiting: 0,
                configured: false,
                cameras: false,
                lit: false,
                position: Vec3::ZERO,
                swap: None,
                owed: false,
                filter_only: false,
            },
        ));
        commands.entity(probe).insert(LitBy);
    }
}

type LightItem<'a> = (
    Entity,
    &'a mut ProbeLightState,
    &'a mut Transform,
    &'a mut GlobalTransform,
    &'a mut Visibility,
    Option<&'a mut EnvironmentMapLight>,
    Option<&'a mut EnvironmentFilter>,
    Option<&'a RenderLayers>,
);

/// Places each light on its probe, (re)makes its filter targets when the cubemap changes size,
/// and owes a filter pass for the frame after the cubemap was written.
#[allow(clippy::type_complexity)]
fn update_lights(
    mut commands: Commands,
    mut images: ResMut<Assets<Image>>,
    mut stats: ResMut<LightStats>,
    probes: Query<
        (
            Option<Ref<ProbeLight>>,
            &GlobalTransform,
            Option<&ProbeCubemap>,
            Option<&ProbeSchedule>,
            Option<&ProbeSky>,
            Option<&RenderLayers>,
            Has<BakedCubemap>,
        ),
        Without<ProbeLightState>,
    >,
    mut lights: Query<LightItem>,
    jobs: Query<
        (&EnvironmentFilter, &EnvironmentMapLight),
        (With<filter::Replaces>, Without<ProbeLightState>),
    >,
    device: Option<Res<RenderDevice>>,
    mut probes_supported: Local<Option<bool>>,
) {
    let probes_supported =
        probes_supported.get_or_insert_with(|| device.is_some_and(|d| reflection_probes_supported(&d)));
    stats.lights = 0;
    stats.rough_only = 0;
    for (light, mut state, mut transform, mut global, mut visibility, env, filter, light_layers) in
        &mut lights
    {
        let Ok((settings, probe_global, cube, schedule, sky, layers, baked)) = probes.get(state.probe) else {
            continue;
        };
        // Without a ProbeLight the probe is filtered for its rough readers only: no light.
        let filter_only = settings.is_none();
        let changed = settings.as_ref().is_some_and(|s| s.is_changed()) || filter_only != state.filter_only;
        let settings = settings.map_or_else(
            || ProbeLight { volume: LightVolume::Cameras, ..default() },
            |s| ProbeLight::clone(&s),
        );
        if filter_only {
            stats.rough_only += 1;
        } else {
            stats.lights += 1;
        }
        let valid = settings.validate();
        if let Err(why) = &valid
            && changed
        {
            warn!("ProbeLight on {}: {why}; the probe lights nothing", state.probe);
        }
        let translation = probe_global.translation();
        state.lit = false;
        let (Ok(()), Some(cube)) = (valid, cube) else {
            visibility.set_if_neq(Visibility::Hidden);
            continue;
        };
        let size = match settings.volume {
            LightVolume::Cube(size) if *probes_supported => Some(size),
            LightVolume::Cube(_) => {
                if changed {
                    warn!(
                        "ProbeLight on {}: this adapter has no texture binding arrays, so Bevy 0.19 \
                         disables reflection probes; lighting through the cameras instead",
                        state.probe
                    );
                }
                None
            }
            LightVolume::Cameras => None,
        };
        if translation.is_finite() {
            state.position = translation;
            // World-aligned: the cubemap is captured along the world axes, and Bevy's lookup
            // goes through the light's transform. Set the global transform too, so the light
            // is where the probe is in this frame's visibility and extraction.
            let placed =
                Transform::from_translation(translation).with_scale(Vec3::splat(size.unwrap_or(1.0)));
            transform.set_if_neq(placed);
            global.set_if_neq(GlobalTransform::from(placed));
        }
        let wanted_layers = layers.map_or_else(RenderLayers::default, |l| l.clone());
        if !state.configured || changed || light_layers != Some(&wanted_layers) {
            let mut entity = commands.entity(light);
            entity.insert(wanted_layers);
            if let Some(size) = size {
                entity.insert((
                    LightProbe { falloff: settings.falloff },
                    match settings.parallax {
                        None => ParallaxCorrection::None,
                        Some(half) => ParallaxCorrection::Custom(half / size),
                    },
                ));
            } else {
                entity.remove::<(LightProbe, ParallaxCorrection)>();
            }
            state.cameras = size.is_none() && !filter_only;
            state.filter_only = filter_only;
            state.configured = true;
        }
        state.lit = true;
        let intensity = settings.intensity / sky.map_or(1.0, |s| s.exposure).max(f32::MIN_POSITIVE);

        let rewritten =
            std::mem::replace(&mut state.rendered_last, schedule.map_or([false; 6], |s| s.rendering));
        for (unfiltered, rewritten) in state.unfiltered.iter_mut().zip(rewritten) {
            *unfiltered |= rewritten;
        }
        let mut refilter = false;
        if state.unfiltered.contains(&true) {
            state.waiting += 1;
            // One pass per refreshed cubemap: once every needed face was rewritten (a budget
            // spreads a probe's faces over frames), or when the first has waited long enough.
            let complete = (0..6).all(|f| state.unfiltered[f] || schedule.is_some_and(|s| !s.needed(f)));
            if complete || state.waiting >= MAX_FILTER_DELAY {
                refilter = true;
                state.unfiltered = [false; 6];
                state.waiting = 0;
            }
        }
        match filter {
            Some(mut filter) if filter.source == cube.image => {
                filter.pending |= refilter;
                if let Some(mut env) = env
                    && env.intensity != intensity
                {
                    env.intensity = intensity;
                }
            }
            // A new cubemap of the same size: filter it into the same maps.
            Some(mut filter) if filter.size == cube.resolution => {
                if let Some((job, _)) = state.swap.take() {
                    commands.entity(job).despawn();
                }
                filter.source = cube.image.clone();
                filter.pending = true;
            }
            // A new size: the old maps stay lit while the new ones are filtered on a job entity,
            // then take over (no black frame).
            Some(_) => match state.swap {
                Some((job, id)) if id == cube.image.id() => {
                    state.owed |= refilter;
                    if let Ok((job_filter, job_light)) = jobs.get(job)
                        && job_filter.done
                    {
                        let light_maps = EnvironmentMapLight { intensity, ..job_light.clone() };
                        let taken = EnvironmentFilter {
                            pending: state.owed,
                            once: false,
                            ran: true,
                            ..EnvironmentFilter::new(cube.image.clone(), cube.resolution)
                        };
                        commands.entity(light).insert((light_maps, taken));
                        commands.entity(job).despawn();
                        state.swap = None;
                        state.owed = false;
                    }
                }
                previous_job => {
                    if let Some((job, _)) = previous_job {
                        commands.entity(job).despawn();
                    }
                    let (job_light, job_filter) =
                        filter::filtered_light(&mut images, cube.image.clone(), cube.resolution, intensity);
                    let job = commands
                        .spawn((Name::new("probe light filter"), job_light, job_filter, filter::Replaces))
                        .id();
                    state.swap = Some((job, cube.image.id()));
                    state.owed = false;
                }
            },
            None => {
                let (maps, targets) =
                    filter::filtered_light(&mut images, cube.image.clone(), cube.resolution, intensity);
                // A cubemap captured before (a baked file, a light added late) needs
                // filtering; a fresh one is black, as the new maps are.
                let captured = baked || schedule.is_some_and(|s| s.captures.iter().any(|&c| c > 0));
                commands
                    .entity(light)
                    .insert((maps, EnvironmentFilter { pending: captured, once: false, ..targets }));
            }
        }
        visibility.set_if_neq(if filter_only { Visibility::Hidden } else { Visibility::Inherited });
    }
}

/// Puts each filtered probe's current chain on it ([`GgxChain`]) once a pass has filled it.
fn publish_chains(
    mut commands: Commands,
    lights: Query<(&ProbeLightState, Option<&EnvironmentMapLight>, Option<&EnvironmentFilter>)>,
    probes: Query<Option<&GgxChain>, With<LitBy>>,
) {
    for (state, env, filter) in &lights {
        let Ok(current) = probes.get(state.probe) else { continue };
        let chain = match (env, filter) {
            (Some(env), Some(filter)) if filter.ran => Some(GgxChain(env.specular_map.clone())),
            _ => None,
        };
        if current != chain.as_ref() {
            match chain {
                Some(chain) => commands.entity(state.probe).insert(chain),
                None => commands.entity(state.probe).remove::<GgxChain>(),
            };
        }
    }
}

/// Whether Bevy 0.19 renders reflection probes on this device: it needs texture binding
/// arrays with non-uniform indexing and room for 8 probes beyond the material's own 16 textures
/// (`bevy_pbr::light_probe::binding_arrays_are_usable`; its Adreno ≤ 610 exclusion is left
/// out, where Bevy also draws nothing).
fn reflection_probes_supported(device: &RenderDevice) -> bool {
    let needed = 16 + bevy::pbr::MAX_VIEW_LIGHT_PROBES as u32;
    device.features().contains(
        WgpuFeatures::TEXTURE_BINDING_ARRAY
            | WgpuFeatures::SAMPLED_TEXTURE_AND_STORAGE_BUFFER_ARRAY_NON_UNIFORM_INDEXING,
    ) && device.limits().max_binding_array_elements_per_shader_stage >= needed
        && device.limits().max_binding_array_sampler_elements_per_shader_stage >= needed
}

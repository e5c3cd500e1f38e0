//! Capture views: the six cameras and face images of each probe.
//!
//! Each face camera is a plain `Camera3d` rendering into an `Rgba16Float` face image with HDR on,
//! no MSAA, no tone mapping and no dithering, so the face holds linear scene radiance. The
//! cameras are root entities (not children of the probe) because a cubemap is aligned with the
//! world axes whatever the probe's rotation; they follow the probe's world *position* only.
//!
//! Settings are validated whenever the component changes ([`validate`]); problems are reported
//! once, naming the entity and the value.

use core::any::TypeId;
use core::f32::consts::FRAC_PI_2;

use bevy::asset::RenderAssetUsages;
use bevy::camera::primitives::CUBE_MAP_FACES;
use bevy::camera::visibility::{RenderLayers, VisibilitySystems, VisibleEntities};
use bevy::camera::{Exposure, Hdr, RenderTarget};
use bevy::core_pipeline::Skybox;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::ecs::entity::EntityHashSet;
use bevy::light::SimulationLightSystems;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_resource::{
    Extent3d, TextureDimension, TextureFormat, TextureUsages, TextureViewDescriptor, TextureViewDimension,
};
use bevy::render::renderer::RenderDevice;
use bevy::transform::TransformSystems;

use super::copy::ProbeFaceTarget;
use super::{ProbeBackground, ReflectionProbe};

/// Camera order of every capture view: far below any user camera, so that captures render
/// first and every other camera sees this frame's cubemaps.
pub const CAPTURE_ORDER: isize = -1_000_000;

/// Texel format of face images and cubemaps: half-float HDR, filterable everywhere.
pub const CUBEMAP_FORMAT: TextureFormat = TextureFormat::Rgba16Float;

/// Names of the faces in [`CUBE_MAP_FACES`] order, for logs and debugging.
pub const FACE_NAMES: [&str; 6] = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"];

/// The cubemap a probe renders into, added to the probe entity by the plugin.
///
/// `image` is a 6-layer `Rgba16Float` image with a cube view, usable wherever Bevy takes a
/// cubemap (a material's `texture_cube`, a `Skybox`). Before its first capture it is black.
#[derive(Component, Clone, Debug, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct ProbeCubemap {
    /// The cubemap image.
    pub image: Handle<Image>,
    /// Its face size in texels (the validated [`ReflectionProbe::resolution`]).
    pub resolution: u32,
}

/// Marks one of a probe's six capture cameras.
#[derive(Component, Clone, Copy, Debug, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct ProbeFaceCamera {
    /// The probe entity this camera captures for.
    pub probe: Entity,
    /// Face index in [`CUBE_MAP_FACES`] order.
    pub face: u8,
}

/// Validated settings of a probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeSettings {
    /// Face size in texels: a power of two within the adapter's limit.
    pub resolution: u32,
    /// Near plane.
    pub near: f32,
    /// Far plane.
    pub far: f32,
}

/// Checks a probe's settings. `Err` disables the probe; the warnings accompany adjusted values.
/// `max_resolution` is the adapter's `max_texture_dimension_2d`.
pub fn validate(
    probe: &ReflectionProbe,
    max_resolution: u32,
) -> Result<(ProbeSettings, Vec<String>), String> {
    let mut warnings = Vec::new();
    if probe.resolution == 0 {
        return Err("resolution 0 is invalid (it must be at least 1)".into());
    }
    if !probe.near.is_finite() || probe.near <= 0.0 {
        return Err(format!("near plane {} is invalid (it must be finite and > 0)", probe.near));
    }
    if !probe.far.is_finite() || probe.far <= probe.near {
        return Err(format!(
            "far plane {} is invalid (it must be finite and greater than near = {})",
            probe.far, probe.near
        ));
    }
    // The largest power of two the adapter allows.
    let max = 1u32 << (31 - max_resolution.max(1).leading_zeros());
    let mut resolution = probe.resolution;
    if !resolution.is_power_of_two() {
        let rounded = resolution.checked_next_power_of_two().unwrap_or(max).min(max);
        warnings.push(format!("resolution {resolution} is not a power of two; using {rounded}"));
        resolution = rounded;
    }
    if resolution > max {
        warnings.push(format!("resolution {resolution} is above the adapter's limit of {max}; using {max}"));
        resolution = max;
    }
    Ok((ProbeSettings { resolution, near: probe.near, far: probe.far }, warnings))
}

/// World rotation of the capture camera of `face`: looking along the face's world direction
/// with the face's up vector, so that Bevy's Z-flipped cube lookup lands on the texel the camera
/// rendered.
pub fn face_rotation(face: usize) -> Quat {
    let f = &CUBE_MAP_FACES[face];
    Transform::IDENTITY.looking_at(f.target, f.up).rotation
}

/// Marks a probe whose settings were rejected, so they are checked again only when they change.
#[derive(Component)]
pub(crate) struct ProbeRejected;

/// Plugin-internal state of a probe with live capture views.
#[derive(Component, Clone)]
pub(crate) struct ProbeCapture {
    /// The six capture cameras; their render targets hold the face images.
    pub cameras: [Entity; 6],
    pub settings: ProbeSettings,
    /// Whether the last transform was finite; captures are skipped while it is not.
    pub transform_ok: bool,
}

impl ProbeCapture {
    /// Bytes of GPU texture memory the probe's own images take (six faces and the cubemap).
    pub fn texture_bytes(&self) -> u64 {
        let face = (self.settings.resolution as u64).pow(2) * 8;
        face * 6 * 2
    }
}

pub(super) fn plugin(app: &mut App) {
    app.register_type::<ProbeFaceCamera>()
        .add_systems(
            PostUpdate,
            (sync_probe_settings, follow_probes)
                .chain()
                .after(TransformSystems::Propagate)
                .before(VisibilitySystems::UpdateFrusta)
                .before(super::schedule::schedule_faces),
        )
        .add_systems(
            PostUpdate,
            exclude_probe_from_own_views
                .after(VisibilitySystems::CheckVisibility)
                .before(SimulationLightSystems::CheckLightVisibility),
        )
        .add_observer(teardown_on_remove);
}

fn face_image(resolution: u32, layers: u32) -> Image {
    let mut image = Image::new_uninit(
        Extent3d { width: resolution, height: resolution, depth_or_array_layers: layers },
        TextureDimension::D2,
        CUBEMAP_FORMAT,
        RenderAssetUsages::default(),
    );
    image.texture_descriptor.usage = TextureUsages::TEXTURE_BINDING
        | TextureUsages::COPY_SRC
        | TextureUsages::COPY_DST
        | TextureUsages::RENDER_ATTACHMENT;
    image
}

fn cube_image(resolution: u32) -> Image {
    let mut image = face_image(resolution, 6);
    image.texture_descriptor.usage &= !TextureUsages::RENDER_ATTACHMENT;
    image.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    image
}

fn despawn_capture(commands: &mut Commands, probe: Entity, capture: &ProbeCapture) {
    for camera in capture.cameras {
        commands.entity(camera).try_despawn();
    }
    commands.entity(probe).try_remove::<(ProbeCapture, ProbeCubemap, ProbeRejected)>();
}

fn teardown_on_remove(
    remove: On<Remove, ReflectionProbe>,
    captures: Query<&ProbeCapture>,
    mut commands: Commands,
) {
    if let Ok(capture) = captures.get(remove.entity) {
        despawn_capture(&mut commands, remove.entity, capture);
    }
}

/// (Re)builds capture views when a probe is added or its settings change.
fn sync_probe_settings(
    mut commands: Commands,
    probes: Query<
        (Entity, Ref<ReflectionProbe>, Option<Ref<RenderLayers>>, Option<&ProbeCapture>, Has<ProbeRejected>),
        Without<ProbeFaceCamera>,
    >,
    mut cameras: Query<(&mut Projection, &mut RenderLayers), With<ProbeFaceCamera>>,
    mut images: ResMut<Assets<Image>>,
    device: Option<Res<RenderDevice>>,
) {
    let max = device.map_or(2048, |d| d.limits().max_texture_dimension_2d);
    for (entity, probe, layers, capture, rejected) in &probes {
        let layers_changed = layers.as_ref().is_some_and(|l| l.is_changed());
        if (capture.is_some() || rejected) && !probe.is_changed() && !layers_changed {
            continue;
        }
        let settings = match validate(&probe, max) {
            Ok((settings, warnings)) => {
                for w in warnings {
                    warn!("ReflectionProbe on {entity}: {w}");
                }
                settings
            }
            Err(e) => {
                error!("ReflectionProbe on {entity}: {e}; the probe is disabled");
                if let Some(capture) = capture {
                    despawn_capture(&mut commands, entity, capture);
                }
                commands.entity(entity).insert(ProbeRejected);
                continue;
            }
        };
        if rejected {
            commands.entity(entity).remove::<ProbeRejected>();
        }
        let view_layers = probe
            .capture_layers
            .clone()
            .or_else(|| layers.map(|l| RenderLayers::clone(&l)))
            .unwrap_or_default();
        let projection = Projection::Perspective(PerspectiveProjection {
            fov: FRAC_PI_2,
            aspect_ratio: 1.0,
            near: settings.near,
            far: settings.far,
            ..default()
        });

        if let Some(capture) = capture
            && capture.settings.resolution == settings.resolution
        {
            // Same textures; update the views in place.
            for camera in capture.cameras {
                if let Ok((mut p, mut l)) = cameras.get_mut(camera) {
                    *p = projection.clone();
                    *l = view_layers.clone();
                }
            }
            commands.entity(entity).insert(ProbeCapture { settings, ..capture.clone() });
            continue;
        }
        if let Some(capture) = capture {
            despawn_capture(&mut commands, entity, capture);
        }

        let cube = images.add(cube_image(settings.resolution));
        let face_images: [Handle<Image>; 6] =
            core::array::from_fn(|_| images.add(face_image(settings.resolution, 1)));
        let cameras: [Entity; 6] = core::array::from_fn(|face| {
            commands
                .spawn((
                    Name::new(format!("ReflectionProbe {entity} face {}", FACE_NAMES[face])),
                    ProbeFaceCamera { probe: entity, face: face as u8 },
                    Camera3d::default(),
                    Camera { order: CAPTURE_ORDER, is_active: false, ..default() },
                    RenderTarget::Image(face_images[face].clone().into()),
                    Hdr,
                    Msaa::Off,
                    Tonemapping::None,
                    DebandDither::Disabled,
                    projection.clone(),
                    Transform::from_rotation(face_rotation(face)),
                    view_layers.clone(),
                    ProbeFaceTarget { cube: cube.id(), face: face_images[face].id(), layer: face as u32 },
                ))
                .id()
        });
        commands.entity(entity).insert((
            ProbeCubemap { image: cube, resolution: settings.resolution },
            ProbeCapture { cameras, settings, transform_ok: true },
        ));
    }
}

/// The background the scene camera shows, resolved once per frame.
#[derive(Clone)]
struct SceneBackground {
    clear: Color,
    skybox: Option<Skybox>,
    exposure: Exposure,
}

/// Moves the capture cameras to their probe and applies its background.
fn follow_probes(
    mut commands: Commands,
    mut probes: Query<(Entity, &ReflectionProbe, &GlobalTransform, &mut ProbeCapture)>,
    mut cameras: Query<
        (&mut Transform, &mut GlobalTransform, &mut Camera, &mut Exposure, Option<&Skybox>),
        (With<ProbeFaceCamera>, Without<ProbeCapture>),
    >,
    scene_cameras: Query<
        (Entity, &Camera, Option<&Skybox>, Option<&Exposure>),
        (With<Camera3d>, Without<ProbeFaceCamera>),
    >,
    clear_color: Res<ClearColor>,
) {
    let scene = scene_cameras
        .iter()
        .filter(|(_, c, ..)| c.is_active)
        .min_by_key(|(e, c, ..)| (c.order, *e))
        .map(|(_, camera, skybox, exposure)| SceneBackground {
            clear: match camera.clear_color {
                ClearColorConfig::Custom(c) => c,
                _ => clear_color.0,
            },
            skybox: skybox.filter(|s| s.image.is_some()).cloned(),
            exposure: exposure.copied().unwrap_or_default(),
        })
        .unwrap_or(SceneBackground { clear: clear_color.0, skybox: None, exposure: default() });

    for (entity, probe, transform, mut capture) in &mut probes {
        let position = transform.translation();
        let finite = position.is_finite() && transform.affine().is_finite();
        if finite != capture.transform_ok {
            if finite {
                info!("ReflectionProbe on {entity}: transform is finite again; capturing resumes");
            } else {
                warn!(
                    "ReflectionProbe on {entity}: transform is not finite (translation {position}); \
                     captures are skipped until it is"
                );
            }
            capture.transform_ok = finite;
        }
        let background = match &probe.background {
            ProbeBackground::Scene => scene.clone(),
            ProbeBackground::Color(c) => SceneBackground { clear: *c, ..scene.clone() },
            ProbeBackground::Skybox { image, brightness } => SceneBackground {
                skybox: Some(Skybox { image: Some(image.clone()), brightness: *brightness, ..default() }),
                ..scene.clone()
            },
        };
        for (face, &camera) in capture.cameras.iter().enumerate() {
            let Ok((mut t, mut gt, mut cam, mut exposure, skybox)) = cameras.get_mut(camera) else {
                continue;
            };
            if finite {
                let new = Transform::from_translation(position).with_rotation(face_rotation(face));
                if *t != new {
                    *t = new;
                    *gt = GlobalTransform::from(new);
                }
            }
            if !matches!(cam.clear_color, ClearColorConfig::Custom(c) if c == background.clear) {
                cam.clear_color = ClearColorConfig::Custom(background.clear);
            }
            if exposure.ev100 != background.exposure.ev100 {
                *exposure = background.exposure;
            }
            if !same_skybox(skybox, background.skybox.as_ref()) {
                match &background.skybox {
                    Some(s) => commands.entity(camera).insert(s.clone()),
                    None => commands.entity(camera).remove::<Skybox>(),
                };
            }
        }
    }
}

fn same_skybox(a: Option<&Skybox>, b: Option<&Skybox>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.image == b.image && a.brightness == b.brightness && a.rotation == b.rotation,
        _ => false,
    }
}

/// Removes each probe's own entity and descendants from its own capture views.
fn exclude_probe_from_own_views(
    mut cameras: Query<(&ProbeFaceCamera, &Camera, &mut VisibleEntities)>,
    children: Query<&Children>,
    mut hidden: Local<HashMap<Entity, EntityHashSet>>,
) {
    hidden.clear();
    for (face, camera, mut visible) in &mut cameras {
        if !camera.is_active {
            continue;
        }
        let set = hidden.entry(face.probe).or_insert_with(|| {
            let mut set: EntityHashSet = children.iter_descendants(face.probe).collect();
            set.insert(face.probe);
            set
        });
        if let Some(list) = visible.entities.get_mut(&TypeId::of::<Mesh3d>()) {
            list.retain(|e| !set.contains(e));
        }
    }
}

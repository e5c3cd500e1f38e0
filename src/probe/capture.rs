//! Capture views: the six cameras and face images of each probe.
//!
//! Each face camera is a plain `Camera3d` rendering into a face image in
//! [`cubemap::FORMAT`](crate::cubemap::FORMAT) with HDR on, no MSAA, no tone mapping and no
//! dithering, so the face holds linear scene radiance. The cameras are root entities (not
//! children of the probe) because a cubemap is aligned with the world axes whatever the probe's
//! rotation; they follow the probe's world *position* only.
//!
//! Settings are validated whenever the component changes ([`validate`]); problems are reported
//! once, naming the entity and the value.

use core::any::TypeId;
use core::f32::consts::FRAC_PI_2;

use bevy::camera::visibility::{CascadesVisibleEntities, RenderLayers, VisibleEntities};
use bevy::camera::{Exposure, Hdr, RenderTarget};
use bevy::core_pipeline::Skybox;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::ecs::entity::EntityHashSet;
use bevy::light::SimulationLightSystems;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_resource::{TextureUsages, TextureViewDescriptor, TextureViewDimension};
use bevy::render::renderer::RenderDevice;

use super::{
    AutoResolution, CAPTURE_ORDER, CaptureDistance, ProbeBackground, ProbeCapture, ProbeCubemap,
    ProbeFaceCamera, ProbeFaceTarget, ProbeSettings, ProbeSky, ProbeSystems, ReflectionProbe,
    WantedResolution,
};
use crate::cubemap::{self, FACE_NAMES, face_rotation};

pub(super) fn plugin(app: &mut App) {
    app.add_systems(PostUpdate, (sync_probe_settings, follow_probes).chain().in_set(ProbeSystems::Capture))
        .add_systems(PostUpdate, exclude_probe_from_own_views.in_set(ProbeSystems::ExcludeSelf))
        .add_systems(PostUpdate, drop_capture_shadows.after(SimulationLightSystems::CheckLightVisibility))
        .add_observer(teardown_on_remove);
}

/// Checks a probe's settings. `Err` disables the probe; the warnings accompany adjusted values.
/// `max_resolution` is the adapter's `max_texture_dimension_2d`.
pub(crate) fn validate(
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

/// Marks a probe whose settings were rejected, so they are checked again only when they change.
#[derive(Component)]
struct ProbeRejected;

fn face_image(resolution: u32, layers: u32) -> Image {
    cubemap::view_target(resolution, resolution, layers)
}

fn cube_image(resolution: u32) -> Image {
    let mut image = face_image(resolution, 6);
    // A full mip chain, written by the render world after each copy (probe/render/mips.rs).
    image.texture_descriptor.mip_level_count = resolution.max(1).ilog2() + 1;
    image.texture_descriptor.usage =
        (image.texture_descriptor.usage & !TextureUsages::RENDER_ATTACHMENT) | TextureUsages::STORAGE_BINDING;
    image.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    image
}

fn despawn_capture(commands: &mut Commands, probe: Entity, capture: &ProbeCapture) {
    despawn_views(commands, capture);
    commands.entity(probe).try_remove::<(ProbeCapture, ProbeCubemap, ProbeSky, ProbeRejected)>();
}

fn despawn_views(commands: &mut Commands, capture: &ProbeCapture) {
    for camera in capture.cameras {
        commands.entity(camera).try_despawn();
    }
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

type ProbeSettingsItem<'a> = (
    Entity,
    Ref<'a, ReflectionProbe>,
    Option<Ref<'a, RenderLayers>>,
    Option<&'a ProbeCapture>,
    Has<ProbeRejected>,
    Option<Ref<'a, AutoResolution>>,
    Option<Ref<'a, WantedResolution>>,
);

/// Capture views for validated settings: rejects bad settings, updates the views in place when
/// the textures can stay, and rebuilds them otherwise (a new size keeps the old cubemap bound
/// until the new one is captured).
fn sync_probe_settings(
    mut commands: Commands,
    probes: Query<ProbeSettingsItem, Without<ProbeFaceCamera>>,
    mut cameras: Query<(&mut Projection, &mut RenderLayers, &mut CaptureDistance), With<ProbeFaceCamera>>,
    mut images: ResMut<Assets<Image>>,
    device: Option<Res<RenderDevice>>,
    mut removed_auto: RemovedComponents<AutoResolution>,
    mut removed_wanted: RemovedComponents<WantedResolution>,
    mut resized: Local<EntityHashSet>,
) {
    let max = device.map_or(2048, |d| d.limits().max_texture_dimension_2d);
    // A size that stops being automatic, or stops being wanted, goes back to the probe's own.
    resized.clear();
    resized.extend(removed_auto.read().chain(removed_wanted.read()));
    for (entity, probe, layers, capture, rejected, auto, wanted) in &probes {
        let layers_changed = layers.as_ref().is_some_and(|l| l.is_changed());
        let size_changed = auto.as_ref().is_some_and(|a| a.is_changed())
            || wanted.as_ref().is_some_and(|w| w.is_changed())
            || (auto.is_none() && wanted.is_some())
            || resized.contains(&entity);
        if (capture.is_some() || rejected) && !probe.is_changed() && !layers_changed && !size_changed {
            continue;
        }
        if auto.is_none() && wanted.is_some() {
            commands.entity(entity).remove::<WantedResolution>();
        }
        // An automatic size: the one `update` chose, or the probe's own size clamped to the range.
        let sized;
        let probe = match &auto {
            Some(auto) => {
                let (min, max) = auto.range();
                let resolution = wanted.map_or(probe.resolution, |w| w.0).clamp(min, max);
                sized = ReflectionProbe { resolution, ..ReflectionProbe::clone(&probe) };
                &sized
            }
            None => &*probe,
        };
        let settings = match validate(probe, max) {
            Ok((settings, warnings)) => {
                for w in warnings {
                    warn!("ReflectionProbe on {entity}: {w}");
                }
                settings
            }
            Err(e) => {
                reject(&mut commands, entity, capture, &e);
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
        let projection = capture_projection(&settings);
        match capture {
            Some(capture) if capture.settings.resolution == settings.resolution => {
                update_views(&mut cameras, capture, &settings, &projection, &view_layers);
                commands.entity(entity).insert(ProbeCapture { settings, ..capture.clone() });
            }
            _ => {
                // A probe that had views keeps its cubemap bound until the new one is captured.
                if let Some(capture) = capture {
                    despawn_views(&mut commands, capture);
                }
                let first = capture.is_none();
                build_views(&mut commands, &mut images, entity, settings, projection, view_layers, first);
            }
        }
    }
}

fn reject(commands: &mut Commands, entity: Entity, capture: Option<&ProbeCapture>, error: &str) {
    error!("ReflectionProbe on {entity}: {error}; the probe is disabled");
    if let Some(capture) = capture {
        despawn_capture(commands, entity, capture);
    }
    commands.entity(entity).insert(ProbeRejected);
}

fn capture_projection(settings: &ProbeSettings) -> Projection {
    Projection::Perspective(PerspectiveProjection {
        fov: FRAC_PI_2,
        aspect_ratio: 1.0,
        near: settings.near,
        far: settings.far,
        ..default()
    })
}

/// Same textures: new planes and layers on the existing views.
fn update_views(
    cameras: &mut Query<(&mut Projection, &mut RenderLayers, &mut CaptureDistance), With<ProbeFaceCamera>>,
    capture: &ProbeCapture,
    settings: &ProbeSettings,
    projection: &Projection,
    layers: &RenderLayers,
) {
    for camera in capture.cameras {
        if let Ok((mut p, mut l, mut d)) = cameras.get_mut(camera) {
            *p = projection.clone();
            *l = layers.clone();
            d.near = settings.near;
        }
    }
}

/// A new cubemap, six face images and their cameras; `first`: also bind the cubemap.
fn build_views(
    commands: &mut Commands,
    images: &mut Assets<Image>,
    probe: Entity,
    settings: ProbeSettings,
    projection: Projection,
    layers: RenderLayers,
    first: bool,
) {
    let cube = images.add(cube_image(settings.resolution));
    let face_images: [Handle<Image>; 6] =
        core::array::from_fn(|_| images.add(face_image(settings.resolution, 1)));
    let cameras: [Entity; 6] = core::array::from_fn(|face| {
        commands
            .spawn((
                Name::new(format!("ReflectionProbe {probe} face {}", FACE_NAMES[face])),
                ProbeFaceCamera { probe, face: face as u8 },
                // The distance pass reads the depth buffer.
                Camera3d {
                    depth_texture_usages: (TextureUsages::RENDER_ATTACHMENT | TextureUsages::TEXTURE_BINDING)
                        .into(),
                    ..default()
                },
                CaptureDistance { near: settings.near },
                Camera { order: CAPTURE_ORDER, is_active: false, ..default() },
                RenderTarget::Image(face_images[face].clone().into()),
                Hdr,
                Msaa::Off,
                Tonemapping::None,
                DebandDither::Disabled,
                projection.clone(),
                Transform::from_rotation(face_rotation(face)),
                layers.clone(),
                ProbeFaceTarget { cube: cube.id(), face: face_images[face].id(), layer: face as u32 },
            ))
            .id()
    });
    if first {
        commands.entity(probe).insert(ProbeCubemap { image: cube.clone(), resolution: settings.resolution });
    }
    commands.entity(probe).insert(ProbeCapture { cameras, cube, settings, transform_ok: true });
}

/// The background a probe's captures show, resolved once per frame.
#[derive(Clone)]
struct Background {
    clear: Color,
    skybox: Option<Skybox>,
    exposure: Exposure,
}

impl Background {
    /// The scene camera's (the active non-capture 3D camera with the lowest order).
    fn of_scene<'a>(
        cameras: impl Iterator<Item = (Entity, &'a Camera, Option<&'a Skybox>, Option<&'a Exposure>)>,
        clear_color: &ClearColor,
    ) -> Self {
        cameras
            .filter(|(_, c, ..)| c.is_active)
            .min_by_key(|(e, c, ..)| (c.order, *e))
            .map(|(_, camera, skybox, exposure)| Background {
                clear: match camera.clear_color {
                    ClearColorConfig::Custom(c) => c,
                    _ => clear_color.0,
                },
                skybox: skybox.filter(|s| s.image.is_some()).cloned(),
                exposure: exposure.copied().unwrap_or_default(),
            })
            .unwrap_or(Background { clear: clear_color.0, skybox: None, exposure: default() })
    }

    /// What `probe` shows, given the scene's.
    /// What the material needs of it.
    fn sky(&self) -> ProbeSky {
        ProbeSky {
            skybox: self.skybox.as_ref().and_then(|s| s.image.clone()),
            brightness: self.skybox.as_ref().map_or(0.0, |s| s.brightness) * self.exposure.exposure(),
            rotation: self.skybox.as_ref().map_or(Quat::IDENTITY, |s| s.rotation),
            clear: self.clear.to_linear(),
            exposure: self.exposure.exposure(),
        }
    }

    fn of_probe(probe: &ReflectionProbe, scene: &Background) -> Self {
        match &probe.background {
            ProbeBackground::Scene => scene.clone(),
            ProbeBackground::Color(c) => Background { clear: *c, ..scene.clone() },
            ProbeBackground::Skybox { image, brightness } => Background {
                skybox: Some(Skybox { image: Some(image.clone()), brightness: *brightness, ..default() }),
                ..scene.clone()
            },
        }
    }
}

type FaceCameraItem<'a> =
    (&'a mut Transform, &'a mut GlobalTransform, &'a mut Camera, &'a mut Exposure, Option<&'a Skybox>);
type FaceView<'a> =
    (Mut<'a, Transform>, Mut<'a, GlobalTransform>, Mut<'a, Camera>, Mut<'a, Exposure>, Option<&'a Skybox>);

/// Moves the capture cameras to their probe and applies its background.
fn follow_probes(
    mut commands: Commands,
    mut probes: Query<(Entity, &ReflectionProbe, &GlobalTransform, &mut ProbeCapture, Option<&ProbeSky>)>,
    mut cameras: Query<FaceCameraItem, (With<ProbeFaceCamera>, Without<ProbeCapture>)>,
    scene_cameras: Query<
        (Entity, &Camera, Option<&Skybox>, Option<&Exposure>),
        (With<Camera3d>, Without<ProbeFaceCamera>, Without<crate::planar::PlanarViewCamera>),
    >,
    clear_color: Res<ClearColor>,
) {
    let scene = Background::of_scene(scene_cameras.iter(), &clear_color);
    for (entity, probe, transform, mut capture, sky) in &mut probes {
        let position = transform.translation();
        let finite = position.is_finite() && transform.affine().is_finite();
        if finite != capture.transform_ok {
            report_transform(entity, finite, position);
            capture.transform_ok = finite;
        }
        let background = Background::of_probe(probe, &scene);
        let new_sky = background.sky();
        if sky != Some(&new_sky) {
            commands.entity(entity).insert(new_sky);
        }
        for (face, &camera) in capture.cameras.iter().enumerate() {
            let Ok(view) = cameras.get_mut(camera) else { continue };
            apply_to_view(&mut commands, camera, view, face, finite.then_some(position), &background);
        }
    }
}

fn report_transform(entity: Entity, finite: bool, position: Vec3) {
    if finite {
        info!("ReflectionProbe on {entity}: transform is finite again; capturing resumes");
    } else {
        warn!(
            "ReflectionProbe on {entity}: transform is not finite (translation {position}); \
             captures are skipped until it is"
        );
    }
}

/// Places one capture view at `position` (unless `None`) and gives it `background`, changing
/// only what differs (so an unchanged probe triggers no change detection).
fn apply_to_view(
    commands: &mut Commands,
    camera: Entity,
    (mut t, mut gt, mut cam, mut exposure, skybox): FaceView,
    face: usize,
    position: Option<Vec3>,
    background: &Background,
) {
    if let Some(position) = position {
        let new = Transform::from_translation(position).with_rotation(face_rotation(face));
        if *t != new {
            *t = new;
            // Transforms were already propagated this frame (this runs after propagation so
            // that it sees the probe's final position): set the global transform too, or the
            // view would render from last frame's position.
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

/// Whether two optional skyboxes draw the same sky (`Skybox` has no `PartialEq`).
pub(crate) fn same_skybox(a: Option<&Skybox>, b: Option<&Skybox>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.image == b.image && a.brightness == b.brightness && a.rotation == b.rotation,
        _ => false,
    }
}

/// Removes each probe's own entity and descendants from its own capture views, and the objects
/// that sample it ([`ProbeSampler`](super::ProbeSampler): a `UseProbe` elsewhere) whose bounds
/// hold its centre, with their descendants: a probe never captures the inside of an object
/// that samples it.
fn exclude_probe_from_own_views(
    mut cameras: Query<(&ProbeFaceCamera, &Camera, &mut VisibleEntities)>,
    children: Query<&Children>,
    users: Query<(Entity, &super::ProbeSampler, &GlobalTransform, &bevy::camera::primitives::Aabb)>,
    probes: Query<&GlobalTransform, With<ReflectionProbe>>,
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
            let centre = probes.get(face.probe).map(|t| t.translation());
            for (user, sampler, transform, aabb) in &users {
                let Ok(centre) = centre else { break };
                let local = transform.affine().inverse().transform_point3(centre);
                let inside = (Vec3A::from(local) - aabb.center).abs().cmple(aabb.half_extents).all();
                if sampler.probe == face.probe && inside {
                    set.insert(user);
                    set.extend(children.iter_descendants(user));
                }
            }
            set
        });
        // Meshes are listed under the visibility class of `Mesh3d` (Bevy's 3D mesh renderer
        // registers that class); other classes (lights, gizmos) are left alone.
        if let Some(list) = visible.entities.get_mut(&TypeId::of::<Mesh3d>()) {
            list.retain(|e| !set.contains(e));
        }
    }
}

/// Empties the shadow cascades of the capture views of probes with `shadows: false`: Bevy
/// still renders those cascades (it keeps one set per view), but with nothing in them.
fn drop_capture_shadows(
    mut lights: Query<&mut CascadesVisibleEntities>,
    cameras: Query<(Entity, &ProbeFaceCamera, &Camera)>,
    probes: Query<&ReflectionProbe>,
    mut shadowless: Local<Vec<Entity>>,
) {
    shadowless.clear();
    shadowless.extend(
        cameras
            .iter()
            .filter(|(_, face, camera)| camera.is_active && probes.get(face.probe).is_ok_and(|p| !p.shadows))
            .map(|(e, ..)| e),
    );
    if shadowless.is_empty() {
        return;
    }
    for mut cascades in &mut lights {
        for view in shadowless.iter() {
            if let Some(lists) = cascades.entities.get_mut(view) {
                for list in lists.iter_mut() {
                    list.entities.clear();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_are_validated_with_clear_messages() {
        let probe = |resolution, near, far| ReflectionProbe { resolution, near, far, ..default() };
        let err = validate(&probe(0, 0.1, 10.0), 8192).unwrap_err();
        assert!(err.contains("resolution 0"), "{err}");
        let err = validate(&probe(64, 1.0, 1.0), 8192).unwrap_err();
        assert!(err.contains("far plane 1") && err.contains("near = 1"), "{err}");
        let err = validate(&probe(64, f32::NAN, 10.0), 8192).unwrap_err();
        assert!(err.contains("near plane NaN"), "{err}");
        let err = validate(&probe(64, 0.1, f32::INFINITY), 8192).unwrap_err();
        assert!(err.contains("far plane inf"), "{err}");
        let (s, w) = validate(&probe(100, 0.1, 10.0), 8192).unwrap();
        assert_eq!(s.resolution, 128);
        assert!(w[0].contains("100") && w[0].contains("128"), "{w:?}");
        let (s, w) = validate(&probe(1 << 20, 0.1, 10.0), 8192).unwrap();
        assert_eq!(s.resolution, 8192);
        assert!(w.iter().any(|w| w.contains("limit of 8192")), "{w:?}");
        let (s, w) = validate(&probe(64, 0.1, 10.0), 8192).unwrap();
        assert_eq!((s.resolution, w.len()), (64, 0));
    }
}

//! Gizmos that show where probes are and what they capture, as Bevy's `LightGizmoPlugin` does
//! for lights.
//!
//! [`PrismGizmoPlugin`] draws, for every probe with [`ShowProbeGizmo`] (or every probe while
//! [`ProbeGizmoConfigGroup::draw_all`]):
//! - its centre (a cross) and its near and far planes (spheres of those radii: the captured
//!   shell; a far plane beyond [`ProbeGizmoConfigGroup::max_far`] is not drawn);
//! - its six faces as squares around the centre, bright where the face rendered this frame
//!   and dim where the budget or its update mode skipped it;
//! - a line from each object that samples it (its own entity's descendants, [`UseProbe`]
//!   and automatic probes' objects) to its centre;
//! - the cube of a [`ProbeLight`] with [`LightVolume::Cube`].
//!
//! Turn the group on or off as any gizmo group (`GizmoConfigStore`), or from the inspector.
//! Bevy draws gizmos in every view whose layers they share, probe captures and planar views
//! included, so a probe's cubemap shows the gizmos near it: to keep them out of reflections,
//! give the group's `GizmoConfig::render_layers` a layer only your camera has.

use bevy::gizmos::config::{GizmoConfigGroup, GizmoConfigStore};
use bevy::prelude::*;
use bevy::transform::TransformSystems;

use crate::cubemap::face_direction;
use crate::light::{LightVolume, ProbeLight};
use crate::probe::{ProbeSampler, ProbeSchedule, ProbeSystems, ReflectionProbe};

/// Draws probe gizmos (see the [module docs](self)); add it beside
/// [`PrismPlugin`](crate::PrismPlugin).
pub struct PrismGizmoPlugin;

impl Plugin for PrismGizmoPlugin {
    fn build(&self, app: &mut App) {
        app.init_gizmo_group::<ProbeGizmoConfigGroup>().register_type::<ShowProbeGizmo>().add_systems(
            PostUpdate,
            draw_probes.after(ProbeSystems::Update).after(TransformSystems::Propagate),
        );
    }
}

/// The gizmo group of [`PrismGizmoPlugin`].
#[derive(Clone, Reflect, GizmoConfigGroup)]
#[reflect(Clone, Default)]
pub struct ProbeGizmoConfigGroup {
    /// Draws every probe, not only those with [`ShowProbeGizmo`] (off by default).
    pub draw_all: bool,
    /// Colour of probes without one of their own.
    pub color: Color,
    /// Far planes beyond this distance are not drawn (a default probe's far plane is a sphere
    /// far outside any view).
    pub max_far: f32,
    /// Distance from the centre to the face squares (and half their size), world units.
    pub face_size: f32,
}

impl Default for ProbeGizmoConfigGroup {
    fn default() -> Self {
        Self { draw_all: false, color: Color::srgb(0.2, 0.9, 1.0), max_far: 50.0, face_size: 0.2 }
    }
}

/// On a probe: draw its gizmo (with `color`, or the group's).
#[derive(Component, Reflect, Clone, Copy, Debug, Default)]
#[reflect(Component, Default, Debug, Clone)]
pub struct ShowProbeGizmo {
    /// Its colour; the group's if `None`.
    pub color: Option<Color>,
}

type ProbeItem<'a> = (
    Entity,
    &'a ReflectionProbe,
    &'a GlobalTransform,
    &'a ProbeSchedule,
    Option<&'a ProbeLight>,
    Option<&'a ShowProbeGizmo>,
);

fn draw_probes(
    mut gizmos: Gizmos<ProbeGizmoConfigGroup>,
    store: Res<GizmoConfigStore>,
    probes: Query<ProbeItem>,
    samplers: Query<(&ProbeSampler, &GlobalTransform)>,
) {
    let (config, group) = store.config::<ProbeGizmoConfigGroup>();
    if !config.enabled {
        return;
    }
    // The drawn probes' centres and colours, for the sampler lines.
    let mut drawn: bevy::platform::collections::HashMap<Entity, (Vec3, Color)> = default();
    for (entity, probe, transform, schedule, light, show) in &probes {
        if !(group.draw_all || show.is_some()) {
            continue;
        }
        let color = show.and_then(|s| s.color).unwrap_or(group.color);
        let centre = transform.translation();
        gizmos.cross(Isometry3d::from_translation(centre), group.face_size, color);
        gizmos.sphere(Isometry3d::from_translation(centre), probe.near, color.with_alpha(0.5));
        if probe.far <= group.max_far {
            gizmos.sphere(Isometry3d::from_translation(centre), probe.far, color.with_alpha(0.25));
        }
        // The faces, on a small cube about the centre: bright if rendered this frame.
        let half = group.face_size;
        for face in 0..6 {
            let normal = face_direction(face, 0.5, 0.5).normalize();
            let shade = if schedule.rendering[face] { color } else { color.with_alpha(0.2) };
            let rotation = Quat::from_rotation_arc(Vec3::Z, normal);
            gizmos.rect(Isometry3d::new(centre + normal * half, rotation), Vec2::splat(1.6 * half), shade);
        }
        drawn.insert(entity, (centre, color));
        if let Some(ProbeLight { volume: LightVolume::Cube(size), .. }) = light {
            let box_transform = Transform::from_translation(centre).with_scale(Vec3::splat(*size));
            gizmos.cube(box_transform, color.with_alpha(0.4));
        }
    }
    for (sampler, object) in &samplers {
        if let Some(&(centre, color)) = drawn.get(&sampler.probe)
            && object.translation() != centre
        {
            gizmos.line(object.translation(), centre, color.with_alpha(0.6));
        }
    }
}

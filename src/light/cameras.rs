//! The camera fallback of probe lights ([`LightVolume::Cameras`](super::LightVolume::Cameras)):
//! a probe's filtered light as the cameras' own `EnvironmentMapLight`.

use bevy::image::Image;
use bevy::light::EnvironmentMapLight;
use bevy::prelude::*;

use super::ProbeLightState;

/// On a camera whose `EnvironmentMapLight` this module set: the one it had before (given back
/// when no [`LightVolume::Cameras`] light is left) and the specular map it applied.
#[derive(Component)]
pub(super) struct LitCamera {
    own: Option<EnvironmentMapLight>,
    applied: AssetId<Image>,
}

/// Gives every 3D camera the nearest [`LightVolume::Cameras`] light, in place of its own
/// `EnvironmentMapLight` (capture views included, so captured `StandardMaterial`s are lit the
/// same way), and gives the camera's own back when no such light is left.
#[allow(clippy::type_complexity)]
pub(super) fn light_cameras(
    mut commands: Commands,
    lights: Query<(&ProbeLightState, &EnvironmentMapLight)>,
    cameras: Query<
        (Entity, &GlobalTransform, Option<&EnvironmentMapLight>, Option<&LitCamera>),
        (With<Camera3d>, Without<ProbeLightState>),
    >,
) {
    let candidates: Vec<_> = lights.iter().filter(|(s, _)| s.cameras && s.lit).collect();
    for (camera, global, current, lit) in &cameras {
        let eye = global.translation();
        let nearest = candidates
            .iter()
            .min_by(|(a, _), (b, _)| {
                a.position.distance_squared(eye).total_cmp(&b.position.distance_squared(eye))
            })
            .map(|(_, env)| *env);
        let ours = |c: &EnvironmentMapLight| lit.is_some_and(|l| c.specular_map.id() == l.applied);
        match nearest {
            Some(env) => {
                if current.is_some_and(|c| c.specular_map == env.specular_map && c.intensity == env.intensity)
                {
                    continue;
                }
                // What the camera had of its own: kept from before, or set since by someone else.
                let own = match current {
                    Some(c) if ours(c) => lit.and_then(|l| l.own.clone()),
                    c => c.cloned(),
                };
                commands
                    .entity(camera)
                    .insert((env.clone(), LitCamera { own, applied: env.specular_map.id() }));
            }
            None => {
                let Some(lit) = lit else { continue };
                let mut entity = commands.entity(camera);
                entity.remove::<LitCamera>();
                if current.is_some_and(ours) {
                    match &lit.own {
                        Some(own) => entity.insert(own.clone()),
                        None => entity.remove::<EnvironmentMapLight>(),
                    };
                }
            }
        }
    }
}

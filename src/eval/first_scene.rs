//! The scene a Bevy user makes first, for what the path-traced scenes do not show: a 10 m
//! `Plane3d` floor with a lit `StandardMaterial`, a red `Cuboid`, a `DirectionalLight` with
//! shadows, the default `ClearColor` and ambient light, no sky, and a mirror ball and a glass
//! ball of radius 0.5 side by side, each with its `ReflectionProbe::default()`, seen from 4 m.
//! The floor recedes to its edge at grazing angles as each probe sees it, which is where a
//! distance search is weakest, and nothing here has a Mitsuba reference: it is scored by
//! [`speckles`](super::metrics::speckles) and [`frame_change`](super::metrics::frame_change)
//! (`examples/tools/stability.rs`, and a render test at a smaller size).

use bevy::prelude::*;

use crate::headless::HeadlessRenderer;
use crate::material::RefractiveMaterial;
use crate::probe::{ProbeUpdate, ReflectionProbe};

/// The mirror ball's centre (resting on the floor).
pub const MIRROR_CENTRE: Vec3 = Vec3::new(-0.75, 0.5, 0.0);
/// The glass ball's centre.
pub const GLASS_CENTRE: Vec3 = Vec3::new(0.75, 0.5, 0.0);
/// Both balls' radius.
pub const RADIUS: f32 = 0.5;
/// What the camera looks at, and orbits about.
pub const TARGET: Vec3 = Vec3::new(0.0, 0.5, 0.0);
/// The camera's distance from [`TARGET`].
pub const CAMERA_DISTANCE: f32 = 4.0;
/// The camera's height above the floor.
pub const CAMERA_HEIGHT: f32 = 1.5;

/// The first scene at a size, with both probes at one face size.
#[derive(Clone, Debug, PartialEq)]
pub struct FirstScene {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Both probes' face size (`None`: `ReflectionProbe::default()`'s).
    pub resolution: Option<u32>,
}

impl Default for FirstScene {
    /// A 1280×720 window's worth, default probes.
    fn default() -> Self {
        Self { width: 1280, height: 720, resolution: None }
    }
}

/// The first scene on a headless renderer.
pub struct Staged {
    /// The renderer, its probes capturing.
    pub renderer: HeadlessRenderer,
    /// The main camera.
    pub camera: Entity,
    /// The mirror's and the glass ball's probes.
    pub probes: [Entity; 2],
}

impl FirstScene {
    /// The camera turned `degrees` about the vertical through [`TARGET`] from its start (on
    /// +Z, [`CAMERA_DISTANCE`] away, [`CAMERA_HEIGHT`] up).
    pub fn camera(&self, degrees: f32) -> Transform {
        let rise = CAMERA_HEIGHT - TARGET.y;
        let across = (CAMERA_DISTANCE * CAMERA_DISTANCE - rise * rise).sqrt();
        let a = degrees.to_radians();
        let eye = TARGET + Vec3::new(across * a.sin(), rise, across * a.cos());
        Transform::from_translation(eye).looking_at(TARGET, Vec3::Y)
    }

    /// Spawns the scene on a new renderer with the camera at 0°, and steps until every
    /// pipeline has compiled.
    pub fn stage(&self) -> Result<Staged, String> {
        let mut r = HeadlessRenderer::new(self.width, self.height);
        let world = r.world_mut();
        let mut meshes = world.resource_mut::<Assets<Mesh>>();
        let floor = meshes.add(Plane3d::default().mesh().size(10.0, 10.0));
        let cuboid = meshes.add(Cuboid::new(1.0, 1.0, 1.0));
        let ball = meshes.add(Sphere::new(RADIUS).mesh().uv(96, 48));
        let mut standard = world.resource_mut::<Assets<StandardMaterial>>();
        let white = standard.add(StandardMaterial::default());
        let red = standard.add(Color::srgb(0.8, 0.1, 0.1));
        let mut refractive = world.resource_mut::<Assets<RefractiveMaterial>>();
        let mirror = refractive.add(RefractiveMaterial::mirror());
        let glass = refractive.add(RefractiveMaterial::glass());
        world.spawn((Mesh3d(floor), MeshMaterial3d(white)));
        world.spawn((Mesh3d(cuboid), MeshMaterial3d(red), Transform::from_xyz(0.0, 0.5, -1.5)));
        world.spawn((
            DirectionalLight {
                illuminance: light_consts::lux::OVERCAST_DAY,
                shadow_maps_enabled: true,
                ..default()
            },
            Transform::from_xyz(4.0, 8.0, 4.0).looking_at(Vec3::ZERO, Vec3::Y),
        ));
        let probe = ReflectionProbe {
            resolution: self.resolution.unwrap_or(ReflectionProbe::default().resolution),
            ..default()
        };
        let probes = [(mirror, MIRROR_CENTRE), (glass, GLASS_CENTRE)].map(|(material, centre)| {
            world
                .spawn((
                    Mesh3d(ball.clone()),
                    MeshMaterial3d(material),
                    probe.clone(),
                    Transform::from_translation(centre),
                ))
                .id()
        });
        let camera = r.main_camera();
        let camera = r.world_mut().spawn((camera, self.camera(0.0))).id();
        r.settle_shaders(120).map_err(|e| e.to_string())?;
        Ok(Staged { renderer: r, camera, probes })
    }

    /// The pixels whose centre ray meets the mirror ball, and the glass ball, seen from
    /// `camera` (rays within 1 % of a ball's radius of its outline left out: the mesh's
    /// polygons and the analytic sphere differ there).
    pub fn masks(&self, camera: &Transform) -> [Vec<bool>; 2] {
        let fov = PerspectiveProjection::default().fov;
        let (w, h) = (self.width, self.height);
        let tan = (fov / 2.0).tan();
        let aspect = w as f32 / h as f32;
        [MIRROR_CENTRE, GLASS_CENTRE].map(|centre| {
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
                    let local = Vec3::new(
                        (2.0 * x / w as f32 - 1.0) * tan * aspect,
                        (1.0 - 2.0 * y / h as f32) * tan,
                        -1.0,
                    );
                    let d = (camera.rotation * local).normalize();
                    let oc = camera.translation - centre;
                    let b = oc.dot(d);
                    let r = 0.99 * RADIUS;
                    b * b - oc.length_squared() + r * r >= 0.0 && b < 0.0
                })
                .collect()
        })
    }
}

impl Staged {
    /// Moves the camera.
    pub fn set_camera(&mut self, transform: Transform) {
        if let Some(mut t) = self.renderer.world_mut().get_mut::<Transform>(self.camera) {
            *t = transform;
        }
    }

    /// Sets both probes' update mode.
    pub fn set_probes(&mut self, update: ProbeUpdate) {
        for p in self.probes {
            if let Some(mut probe) = self.renderer.world_mut().get_mut::<ReflectionProbe>(p) {
                probe.update = update;
            }
        }
    }
}

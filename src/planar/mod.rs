//! Planar reflections: a flat mirror reads an exact mirrored view of each camera that sees it,
//! not its probe's cubemap.
//!
//! A cubemap seen from one centre cannot hold what a large flat mirror shows: the reflection
//! depends on where on the plane the ray leaves. For a plane there is an exact answer, the
//! classic planar reflection (Diefenbach & Badler 1997, "Multi-pass pipeline rendering"): a
//! scene point `q` is seen in the mirror at `p` exactly when its mirror image `R(q)` lies on the
//! eye's ray through `p`, so a camera at the mirrored eye `R(eye)` sees `q` through `p`. Per
//! camera that sees the mirror's front, the plugin renders one **planar view**:
//!
//! - at `R(eye)`, looking along the mirrored forward and up (a proper rotation: the image is the
//!   reflection turned left to right, and no triangle's winding flips);
//! - with Bevy's oblique near plane on the mirror (Lengyel 2005, "Oblique view frustum depth
//!   projection and clipping"), so nothing behind the mirror draws;
//! - with the camera's field of view, clear colour, skybox, exposure and render layers, at its
//!   viewport's size times [`PlanarReflection::resolution_scale`];
//! - before every other camera of the frame (after the probes' captures), and copied into a
//!   layer of the mirror's array texture, which the material reads.
//!
//! The mirror's fragment at `p` projects `p` into the view of the camera drawing it (matched by
//! its eye position in a table, [`PlanarRow`]) and reads that texel: the same pixel grid as the
//! main view, in the same frame. Views that are not a mirror's own camera (probe captures,
//! other mirrors' planar views, cameras past [`MAX_PLANAR_VIEWS`]) read the cubemap as before.
//!
//! **Chosen automatically** ([`PlanarMode::Auto`]): a smooth, reflective (`reflectance > 0`),
//! not normal-mapped [`RefractiveMaterial`](crate::RefractiveMaterial) on a flat mesh (every
//! vertex within 10⁻⁴ of its extent from one plane: `Plane3d`, `Rectangle`, a flat glTF mesh).
//! The front is the side its triangles face.

mod copy;

use bevy::camera::primitives::Aabb;
use bevy::camera::visibility::{RenderLayers, VisibilitySystems, VisibleEntities};
use bevy::camera::{CameraProjection, CameraUpdateSystems, Exposure, Hdr, RenderTarget};
use bevy::core_pipeline::Skybox;
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::math::Affine3A;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;
use bevy::render::extract_component::{ExtractComponent, ExtractComponentPlugin};
use bevy::render::render_resource::{ShaderType, TextureUsages, TextureViewDescriptor, TextureViewDimension};
use bevy::render::storage::ShaderBuffer;
use bevy::shader::load_shader_library;
use bevy::transform::TransformSystems;

use crate::material::RefractiveMaterial;
use crate::probe::{CAPTURE_ORDER, CapturesOnly, ProbeFaceCamera, same_skybox};

/// Planar views one mirror keeps at most (one per camera that sees it); further cameras see
/// it with its cubemap.
pub const MAX_PLANAR_VIEWS: usize = 4;

/// The planar table every planar mirror's material binds: [`MAX_PLANAR_VIEWS`] rows per mirror.
pub(crate) const PLANAR_TABLE: Handle<ShaderBuffer> =
    bevy::asset::uuid_handle!("6a3f0e1d-94b2-4c57-8d16-2f7b9a0c5e83");

/// Mirrors the table starts with room for; it doubles when full.
const INITIAL_MIRRORS: usize = 4;

/// Camera order of the deepest planar views: after the probes' captures, before every other
/// camera (shallower views follow, [`planar_order`]).
pub(crate) const PLANAR_ORDER: isize = CAPTURE_ORDER + 1;

/// How deep planar views nest: 1 is a camera's planar view of a mirror; 2 adds, for another
/// flat mirror seen in that view, its planar view of the view. Deeper, a mirror shows its
/// cubemap (or, without a probe, what its first view shows at that point).
pub const MAX_PLANAR_DEPTH: usize = 2;

/// How a flat mirror's reflection is rendered; put it on the mirror's entity to choose (without
/// it, [`PlanarMode::Auto`] at full resolution).
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// fn spawn(mut commands: Commands, mut meshes: ResMut<Assets<Mesh>>, mut materials: ResMut<Assets<RefractiveMaterial>>) {
///     commands.spawn((
///         Mesh3d(meshes.add(Rectangle::new(2.0, 1.0))),
///         MeshMaterial3d(materials.add(RefractiveMaterial::mirror())),
///         // Half the camera's resolution: a quarter of the pixels to render.
///         PlanarReflection { resolution_scale: 0.5, ..default() },
///     ));
/// }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component, Default, Debug, Clone)]
pub struct PlanarReflection {
    /// Whether the mirror gets planar views.
    pub mode: PlanarMode,
    /// Planar view size over the camera's viewport size, in `(0, 1]`: below 1 the reflection
    /// is softer and cheaper. Values outside become 1, with a warning.
    pub resolution_scale: f32,
}

impl Default for PlanarReflection {
    fn default() -> Self {
        Self { mode: PlanarMode::Auto, resolution_scale: 1.0 }
    }
}

/// Whether a mirror gets planar views ([`PlanarReflection::mode`]).
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Default, Debug, Clone)]
pub enum PlanarMode {
    /// Planar views for a smooth reflective material on a flat mesh; the cubemap otherwise.
    #[default]
    Auto,
    /// Planar views whatever the material (glass reflects its Fresnel share from them); a mesh
    /// that is not flat, or a rough material, keeps the cubemap, with a warning.
    Always,
    /// The cubemap, always.
    Cubemap,
}

/// Marks a planar view: the camera mirrored in a mirror's plane (skip it where you look for
/// your own camera, as [`ProbeFaceCamera`]).
#[derive(Component, Clone, Copy, Debug, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct PlanarViewCamera {
    /// The mirror entity.
    pub mirror: Entity,
    /// The camera this view mirrors.
    pub camera: Entity,
}

/// On a planar view: which array layer its image is copied into (extracted for the copy).
#[derive(Component, Clone, Copy, Debug, PartialEq, ExtractComponent)]
pub(crate) struct PlanarViewTarget {
    pub image: AssetId<Image>,
    pub array: AssetId<Image>,
    pub layer: u32,
}

/// One row of the planar table, as `planar.wgsl`'s `PlanarRow`.
#[derive(ShaderType, Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanarRow {
    /// The planar view's clip space from world space.
    pub clip_from_world: Mat4,
    /// `xyz`: the world position of the camera the view mirrors; `w`: 1 when the view renders
    /// this frame.
    pub eye: Vec4,
    /// `xy`: the view's share of the array texture's extent; `z`: its layer; `w`: how far
    /// (world units) a point may be from the mirror's plane and still read the view.
    pub extent: Vec4,
    /// The mirror's plane in world space: `xyz` its unit normal (out of the mirror), `w`
    /// `−normal · point`.
    pub plane: Vec4,
}

impl PlanarRow {
    /// `planar.wgsl`'s `same_eye`: whether the camera at `eye` is the one this row mirrors.
    pub fn same_eye(&self, eye: Vec3) -> bool {
        let tolerance = 1e-4 * (1.0 + eye.abs().max_element());
        self.eye.w > 0.5 && (self.eye.truncate() - eye).abs().max_element() <= tolerance
    }

    /// `planar.wgsl`'s `on_plane`: whether a fragment at `p` with geometric normal `normal` is
    /// part of the reflecting face (not a slab's edge, nor its other face).
    pub fn on_plane(&self, p: Vec3, normal: Vec3) -> bool {
        let n = self.plane.truncate();
        (n.dot(p) + self.plane.w).abs() <= self.extent.w && normal.dot(n) >= 0.99
    }

    /// `planar.wgsl`'s `screen_uv`: where world point `p` lands in the view's texture, or
    /// `None` outside it.
    pub fn screen_uv(&self, p: Vec3) -> Option<Vec2> {
        let clip = self.clip_from_world * p.extend(1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let ndc = clip.truncate().truncate() / clip.w;
        (ndc.abs().max_element() <= 1.0)
            .then(|| Vec2::new(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5) * self.extent.truncate().truncate())
    }
}

/// A plane in a mesh's local space: a point on it and the unit normal its triangles face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshPlane {
    /// A point of the plane (the vertices' centroid).
    pub point: Vec3,
    /// Unit normal, towards the side the triangles face.
    pub normal: Vec3,
}

/// Thickness over width up to which a closed mesh counts as a slab whose two large faces are
/// planar mirrors (a mirror pane modelled as a thin box).
pub const SLAB_RATIO: f32 = 0.1;

impl MeshPlane {
    /// The reflecting planes of a triangle mesh (`positions`, `triangles` as index triples):
    /// for a flat mesh (every vertex within 10⁻⁴ of its extent from one plane), that plane,
    /// facing where its triangles face; for a slab (a closed mesh at most [`SLAB_RATIO`] as thick
    /// as it is wide across its largest faces), its two large faces, facing out. Otherwise how
    /// far off flat it is (thickness over width).
    pub fn of_mesh(
        positions: &[Vec3],
        triangles: impl Iterator<Item = [usize; 3]>,
    ) -> Result<Vec<Self>, f32> {
        if positions.is_empty() {
            return Err(f32::INFINITY);
        }
        let centroid = positions.iter().copied().sum::<Vec3>() / positions.len() as f32;
        // The area-weighted normal (zero for a closed mesh), and the direction with the most
        // triangle area, either way round.
        let mut sum = Vec3::ZERO;
        let mut areas: HashMap<IVec3, (f32, Vec3)> = HashMap::default();
        for [a, b, c] in triangles {
            let (Some(a), Some(b), Some(c)) = (positions.get(a), positions.get(b), positions.get(c)) else {
                continue;
            };
            let n2 = (*b - *a).cross(*c - *a);
            sum += n2;
            let Some(n) = n2.try_normalize() else { continue };
            let n = if n.max_element() >= -n.min_element() { n } else { -n };
            let entry = areas.entry((n * 64.0).round().as_ivec3()).or_insert((0.0, Vec3::ZERO));
            entry.0 += n2.length();
            entry.1 += n * n2.length();
        }
        let extent = positions.iter().map(|p| p.distance(centroid)).fold(0.0, f32::max);
        let Some(normal) = areas
            .values()
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .and_then(|(_, n)| n.try_normalize())
            .filter(|_| extent > 0.0)
        else {
            return Err(f32::INFINITY);
        };
        let along = |p: &Vec3| (*p - centroid).dot(normal);
        let (lo, hi) = positions
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| (lo.min(along(p)), hi.max(along(p))));
        let width = positions
            .iter()
            .map(|p| {
                let d = *p - centroid;
                (d - d.dot(normal) * normal).length()
            })
            .fold(0.0, f32::max);
        let thickness = hi - lo;
        if thickness <= 1e-4 * extent {
            // Flat: the side the triangles face.
            let normal = if sum.dot(normal) < 0.0 { -normal } else { normal };
            return Ok(vec![Self { point: centroid, normal }]);
        }
        let closed = sum.length() <= 1e-3 * extent * extent;
        if closed && thickness <= SLAB_RATIO * 2.0 * width {
            return Ok(vec![
                Self { point: centroid + hi * normal, normal },
                Self { point: centroid + lo * normal, normal: -normal },
            ]);
        }
        Err(thickness / (2.0 * width).max(1e-30))
    }

    /// The plane in world space under `transform` (the normal by the inverse transpose).
    pub fn to_world(&self, transform: &GlobalTransform) -> Self {
        let affine = transform.affine();
        let normal = (affine.matrix3.inverse().transpose() * Vec3A::from(self.normal)).normalize_or_zero();
        Self { point: transform.transform_point(self.point), normal: normal.into() }
    }

    /// `x` mirrored in the plane.
    pub fn reflect_point(&self, x: Vec3) -> Vec3 {
        x - 2.0 * (x - self.point).dot(self.normal) * self.normal
    }

    /// Direction `v` mirrored in the plane.
    pub fn reflect_dir(&self, v: Vec3) -> Vec3 {
        v - 2.0 * v.dot(self.normal) * self.normal
    }

    /// The planar view of a camera at `camera` seeing this (world) plane: its transform, at the
    /// mirrored eye looking along the mirrored forward and up, and its projection, `projection`
    /// with the oblique near plane on the mirror. `None` where the eye is not in front.
    pub fn planar_view(
        &self,
        camera: &GlobalTransform,
        projection: &PerspectiveProjection,
    ) -> Option<(Transform, PerspectiveProjection)> {
        let eye = camera.translation();
        if !((eye - self.point).dot(self.normal) > 0.0) {
            return None;
        }
        let transform = Transform::from_translation(self.reflect_point(eye))
            .looking_to(self.reflect_dir(*camera.forward()), self.reflect_dir(*camera.up()));
        // The plane in the view's space; what its normal points at is drawn.
        let view_from_world = transform.to_matrix().inverse();
        let normal = view_from_world.transform_vector3(self.normal).normalize();
        let point = view_from_world.transform_point3(self.point);
        let near_clip_plane = normal.extend(-normal.dot(point));
        Some((transform, PerspectiveProjection { near_clip_plane, ..projection.clone() }))
    }
}

pub(crate) fn plugin(app: &mut App) {
    load_shader_library!(app, "planar.wgsl");
    app.init_resource::<PlanarMirrors>()
        .register_type::<PlanarReflection>()
        .register_type::<PlanarViewCamera>()
        .add_plugins((ExtractComponentPlugin::<PlanarViewTarget>::default(), copy::plugin))
        .add_systems(
            PostUpdate,
            (
                update_planar_views
                    .in_set(PlanarSystems)
                    .after(TransformSystems::Propagate)
                    .before(CameraUpdateSystems),
                exclude_mirror_from_own_views.after(VisibilitySystems::CheckVisibility),
                count_planar_views.after(crate::probe::ProbeSystems::Update),
            ),
        );
    if let Some(mut buffers) = app.world_mut().get_resource_mut::<Assets<ShaderBuffer>>() {
        let rows = vec![PlanarRow::default(); INITIAL_MIRRORS * MAX_PLANAR_VIEWS];
        let _ = buffers.insert(PLANAR_TABLE.id(), ShaderBuffer::from(rows));
    }
}

/// The system that places the planar views (after transform propagation, before Bevy's cameras
/// compute their projections); materials bind what it decided after it.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct PlanarSystems;

/// The planar mirrors and their views (main world).
#[derive(Resource, Default)]
pub(crate) struct PlanarMirrors {
    mirrors: HashMap<Entity, Mirror>,
    rows: Vec<PlanarRow>,
    /// Each mesh's plane, or how far off one it is (forgotten when the mesh changes).
    planes: HashMap<AssetId<Mesh>, Result<Vec<MeshPlane>, f32>>,
    /// Entities already warned about, and about what.
    warned: HashSet<(Entity, Warning)>,
    /// Planar views rendering this frame.
    rendering: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Warning {
    Scale,
    NotPlanar,
    Cameras,
}

struct Mirror {
    slot: u32,
    array: Handle<Image>,
    array_size: UVec3,
    views: Vec<View>,
}

struct View {
    camera: Entity,
    view: Entity,
    image: Handle<Image>,
    size: UVec2,
    /// Whether the view existed before this frame (its image is on the GPU).
    ready: bool,
    /// Whether its entity got its components.
    spawned: bool,
}

impl PlanarMirrors {
    /// What a planar mirror's material binds: its array texture and its first table row.
    pub(crate) fn binding(&self, mirror: Entity) -> Option<(Handle<Image>, u32)> {
        self.mirrors.get(&mirror).map(|m| (m.array.clone(), m.slot * MAX_PLANAR_VIEWS as u32))
    }

    /// Whether `entity` is a planar mirror (it reads planar views where cameras see it).
    pub(crate) fn is_planar(&self, entity: Entity) -> bool {
        self.mirrors.contains_key(&entity)
    }
}

fn view_image(size: UVec3) -> Image {
    crate::cubemap::view_target(size.x, size.y, size.z)
}

fn array_image(size: UVec3) -> Image {
    let mut image = view_image(size);
    // COPY_SRC: the tests read it back.
    image.texture_descriptor.usage =
        TextureUsages::TEXTURE_BINDING | TextureUsages::COPY_DST | TextureUsages::COPY_SRC;
    image.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::D2Array), ..default() });
    image
}

/// Why a mirror has no planar view, or `Ok` with its plane.
fn planar_plane(
    material: &RefractiveMaterial,
    settings: PlanarReflection,
    plane: Option<&Result<Vec<MeshPlane>, f32>>,
) -> Result<Vec<MeshPlane>, Option<String>> {
    let forced = settings.mode == PlanarMode::Always;
    if settings.mode == PlanarMode::Cubemap {
        return Err(None);
    }
    let m = material.sanitized().0;
    if !forced && (m.reflectance <= 0.0 || m.normal_map_texture.is_some()) {
        return Err(None);
    }
    if m.is_rough() {
        return Err(forced.then(|| format!("its material is rough (roughness {})", m.roughness)));
    }
    match plane {
        Some(Ok(planes)) => Ok(planes.clone()),
        Some(Err(off)) => Err(forced.then(|| {
            format!("its mesh is neither flat nor a slab (it is {off:.3} as thick as it is wide; a slab is at most {SLAB_RATIO})")
        })),
        None => Err(None),
    }
}

type MirrorItem<'a> = (
    Entity,
    &'a GlobalTransform,
    &'a Mesh3d,
    &'a MeshMaterial3d<RefractiveMaterial>,
    Option<&'a Aabb>,
    Option<&'a PlanarReflection>,
);

type SceneCameraItem<'a> = (
    Entity,
    &'a Camera,
    &'a GlobalTransform,
    &'a Projection,
    Option<&'a RenderLayers>,
    Option<&'a Exposure>,
    Option<&'a Skybox>,
);

type ViewItem<'a> = (
    &'a mut Camera,
    &'a mut Transform,
    &'a mut GlobalTransform,
    &'a mut Projection,
    &'a mut RenderTarget,
    &'a mut PlanarViewTarget,
    (Option<&'a Skybox>, Option<&'a Exposure>, Option<&'a RenderLayers>),
);

/// A view a planar view can mirror: a scene camera (depth 0) or a planar view (depth 1 and on,
/// below [`MAX_PLANAR_DEPTH`]), as it is this frame.
#[derive(Clone)]
struct Source {
    entity: Entity,
    transform: GlobalTransform,
    projection: PerspectiveProjection,
    size: UVec2,
    clear_color: ClearColorConfig,
    layers: RenderLayers,
    exposure: Exposure,
    skybox: Option<Skybox>,
    depth: usize,
    /// The mirror whose view this is (a mirror never mirrors its own views).
    mirror: Option<Entity>,
}

/// Camera order of planar views of depth `depth`: deeper views render first, since the views
/// they are seen in read them.
fn planar_order(depth: usize) -> isize {
    PLANAR_ORDER + MAX_PLANAR_DEPTH.saturating_sub(depth) as isize
}

/// Finds the planar mirrors, places one planar view per camera that sees each mirror's front
/// (and per planar view that does, down to [`MAX_PLANAR_DEPTH`]), and writes the planar table.
fn update_planar_views(
    mut commands: Commands,
    mut state: ResMut<PlanarMirrors>,
    mirrors: Query<MirrorItem, (Without<crate::material::CaptureTwin>, Without<PlanarViewCamera>)>,
    cameras: Query<SceneCameraItem, (With<Camera3d>, Without<ProbeFaceCamera>, Without<PlanarViewCamera>)>,
    mut views: Query<ViewItem, With<PlanarViewCamera>>,
    meshes: Res<Assets<Mesh>>,
    mut mesh_events: MessageReader<AssetEvent<Mesh>>,
    mut materials: ResMut<Assets<RefractiveMaterial>>,
    mut images: ResMut<Assets<Image>>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
) {
    let state = &mut *state;
    for event in mesh_events.read() {
        if let AssetEvent::Modified { id } | AssetEvent::Removed { id } = event {
            state.planes.remove(id);
        }
    }
    // Which mirrors are planar: their world planes, bounds and view scales.
    // Per mirror: its faces in world space, transform, bounds, view scale, and how far from its
    // plane a fragment may be and still read the view (a thousandth of the mirror's size).
    let mut live: Vec<(Entity, Vec<MeshPlane>, Affine3A, Option<Aabb>, f32, f32)> = Vec::new();
    for (entity, transform, mesh, material, aabb, settings) in &mirrors {
        let Some(material) = materials.get(&material.0) else { continue };
        let mut settings = settings.copied().unwrap_or_default();
        if !(settings.resolution_scale > 0.0 && settings.resolution_scale <= 1.0) {
            if state.warned.insert((entity, Warning::Scale)) {
                warn!(
                    "PlanarReflection of {entity}: resolution_scale {} is outside (0, 1]; using 1",
                    settings.resolution_scale
                );
            }
            settings.resolution_scale = 1.0;
        }
        if !state.planes.contains_key(&mesh.id()) {
            let Some(m) = meshes.get(mesh.id()) else { continue };
            state.planes.insert(mesh.id(), plane_of(m));
        }
        match planar_plane(material, settings, state.planes.get(&mesh.id())) {
            Ok(planes) if transform.affine().is_finite() => {
                let world = planes.iter().map(|p| p.to_world(transform)).collect();
                let affine = transform.affine();
                let size =
                    aabb.map_or(1.0, |a| (Mat3::from(affine.matrix3) * Vec3::from(a.half_extents)).length());
                live.push((entity, world, affine, aabb.copied(), settings.resolution_scale, 1e-3 * size));
            }
            Ok(_) => {}
            Err(Some(why)) => {
                if state.warned.insert((entity, Warning::NotPlanar)) {
                    warn!("PlanarReflection::Always on {entity}: {why}; it keeps its cubemap");
                }
            }
            Err(None) => {}
        }
    }
    state.warned.retain(|(e, _)| mirrors.contains(*e));
    // Mirrors no longer planar give their views and slot back.
    let gone: Vec<Entity> =
        state.mirrors.keys().filter(|e| !live.iter().any(|l| l.0 == **e)).copied().collect();
    for entity in gone {
        if let Some(mirror) = state.mirrors.remove(&entity) {
            commands.entity(entity).try_remove::<CapturesOnly>();
            for view in &mirror.views {
                commands.entity(view.view).try_despawn();
            }
            let first = mirror.slot as usize * MAX_PLANAR_VIEWS;
            for row in state.rows.iter_mut().skip(first).take(MAX_PLANAR_VIEWS) {
                *row = PlanarRow::default();
            }
        }
    }
    for (entity, ..) in &live {
        if !state.mirrors.contains_key(entity) {
            // The lowest slot no mirror holds.
            let slot = (0..).find(|s| !state.mirrors.values().any(|m| m.slot == *s)).unwrap_or(0);
            // Cameras see it through its planar views: its probe renders for other captures.
            commands.entity(*entity).insert(CapturesOnly);
            state.mirrors.insert(
                *entity,
                Mirror { slot, array: Handle::default(), array_size: UVec3::ZERO, views: Vec::new() },
            );
        }
    }
    let rows_needed = state.mirrors.values().map(|m| m.slot as usize + 1).max().unwrap_or(0);
    let old_rows = state.rows.len();
    if state.rows.len() < rows_needed * MAX_PLANAR_VIEWS {
        let mirrors = rows_needed.next_power_of_two().max(INITIAL_MIRRORS);
        state.rows.resize(mirrors * MAX_PLANAR_VIEWS, PlanarRow::default());
    }

    // The scene cameras, then depth by depth the planar views they need.
    let mut sources: Vec<Source> = cameras
        .iter()
        .filter_map(|(entity, camera, transform, projection, layers, exposure, skybox)| {
            let Projection::Perspective(projection) = projection else { return None };
            let size = camera.physical_viewport_size().filter(|s| camera.is_active && s.x > 0 && s.y > 0)?;
            Some(Source {
                entity,
                transform: *transform,
                projection: projection.clone(),
                size,
                clear_color: camera.clear_color,
                layers: layers.cloned().unwrap_or_default(),
                exposure: exposure.copied().unwrap_or_default(),
                skybox: skybox.cloned(),
                depth: 0,
                mirror: None,
            })
        })
        .collect();
    // Mirror -> (source, its view's transform, projection, size) this frame.
    let mut wanted: HashMap<Entity, Vec<(Source, Transform, PerspectiveProjection, UVec2, Vec4, f32)>> =
        HashMap::default();
    let mut from = 0;
    for depth in 0..MAX_PLANAR_DEPTH {
        let to = sources.len();
        for i in from..to {
            let source = sources[i].clone();
            let frustum = source.projection.compute_frustum(&source.transform);
            for (entity, planes, affine, aabb, scale, tolerance) in &live {
                if source.mirror == Some(*entity) {
                    continue;
                }
                let list = wanted.entry(*entity).or_default();
                if list.len() >= MAX_PLANAR_VIEWS {
                    if depth == 0 && state.warned.insert((*entity, Warning::Cameras)) {
                        warn!(
                            "{entity} is a planar mirror seen by more than {MAX_PLANAR_VIEWS} views; the others see its cubemap"
                        );
                    }
                    continue;
                }
                if aabb.is_some_and(|aabb| !frustum.intersects_obb(&aabb, affine, true, true)) {
                    continue;
                }
                // The face the source is in front of (a slab has two).
                let Some((plane, (transform, mut projection))) = planes
                    .iter()
                    .find_map(|p| Some((p, p.planar_view(&source.transform, &source.projection)?)))
                else {
                    continue;
                };
                let plane_row = plane.normal.extend(-plane.normal.dot(plane.point));
                let size = (source.size.as_vec2() * scale).round().as_uvec2().max(UVec2::ONE);
                // The aspect Bevy gives the view from its image, set here so it stays unchanged.
                projection.update(size.x as f32, size.y as f32);
                // The view's entity: kept from earlier frames, or reserved now.
                let mirror = state.mirrors.get_mut(entity).unwrap();
                let view = match mirror.views.iter().find(|v| v.camera == source.entity) {
                    Some(v) => v.view,
                    None => {
                        // Full: a view whose source does not see the mirror this frame makes room.
                        if mirror.views.len() >= MAX_PLANAR_VIEWS {
                            let Some(i) = mirror
                                .views
                                .iter()
                                .position(|v| !list.iter().any(|(s, ..)| s.entity == v.camera))
                            else {
                                continue;
                            };
                            commands.entity(mirror.views.remove(i).view).try_despawn();
                        }
                        let view = commands.spawn_empty().id();
                        mirror.views.push(View {
                            camera: source.entity,
                            view,
                            image: Handle::default(),
                            size: UVec2::ZERO,
                            ready: false,
                            spawned: false,
                        });
                        view
                    }
                };
                if depth + 1 < MAX_PLANAR_DEPTH {
                    sources.push(Source {
                        entity: view,
                        transform: GlobalTransform::from(transform),
                        projection: projection.clone(),
                        size,
                        depth: depth + 1,
                        mirror: Some(*entity),
                        ..source.clone()
                    });
                }
                list.push((source.clone(), transform, projection, size, plane_row, *tolerance));
            }
        }
        from = to;
    }

    let mut rendering = 0;
    let sources_alive: HashSet<Entity> = sources.iter().map(|s| s.entity).collect();
    for (&entity, mirror) in state.mirrors.iter_mut() {
        let seen = wanted.remove(&entity).unwrap_or_default();
        // A view per source, kept (inactive) while its source lives, so one that comes back
        // into sight renders in the same frame.
        mirror.views.retain(|v| {
            let keep =
                sources_alive.contains(&v.camera) || cameras.contains(v.camera) || views.contains(v.camera);
            if !keep {
                commands.entity(v.view).try_despawn();
            }
            keep
        });
        // The array holds every view's image, one per layer.
        let need = mirror.views.iter().fold(UVec3::new(1, 1, mirror.views.len().max(1) as u32), |s, v| {
            let size = seen.iter().find(|c| c.0.entity == v.camera).map_or(v.size, |c| c.3);
            s.max(size.extend(1))
        });
        if mirror.array_size.cmplt(need).any() {
            mirror.array_size = mirror.array_size.max(need);
            mirror.array = images.add(array_image(mirror.array_size));
        }
        let first = mirror.slot as usize * MAX_PLANAR_VIEWS;
        for (layer, v) in mirror.views.iter_mut().enumerate() {
            let row = &mut state.rows[first + layer];
            let Some((source, transform, projection, size, plane, tolerance)) =
                seen.iter().find(|c| c.0.entity == v.camera)
            else {
                if let Ok((mut c, ..)) = views.get_mut(v.view) {
                    c.is_active = false;
                }
                *row = PlanarRow::default();
                continue;
            };
            if v.size != *size {
                v.image = images.add(view_image(size.extend(1)));
                v.size = *size;
                v.ready = false;
            }
            let target =
                PlanarViewTarget { image: v.image.id(), array: mirror.array.id(), layer: layer as u32 };
            let order = planar_order(source.depth + 1);
            let global = GlobalTransform::from(*transform);
            match views.get_mut(v.view) {
                Ok((mut c, mut t, mut g, mut p, mut r, mut target_now, (skybox, exposure, layers))) => {
                    c.is_active = true;
                    c.order = order;
                    c.clear_color = source.clear_color;
                    t.set_if_neq(*transform);
                    *g = global;
                    if !matches!(&*p, Projection::Perspective(old) if same_projection(old, projection)) {
                        *p = Projection::Perspective(projection.clone());
                    }
                    if !matches!(&*r, RenderTarget::Image(image) if image.handle == v.image) {
                        *r = RenderTarget::Image(v.image.clone().into());
                        v.ready = false;
                    }
                    target_now.set_if_neq(target);
                    // The source's sky, exposure and layers, set only when they differ.
                    let mut view = commands.entity(v.view);
                    if !same_skybox(skybox, source.skybox.as_ref()) {
                        match &source.skybox {
                            Some(s) => view.insert(s.clone()),
                            None => view.remove::<Skybox>(),
                        };
                    }
                    if exposure.is_none_or(|e| e.ev100 != source.exposure.ev100) {
                        view.insert(source.exposure);
                    }
                    if layers != Some(&source.layers) {
                        view.insert(source.layers.clone());
                    }
                }
                Err(_) if !v.spawned => {
                    v.spawned = true;
                    let mut view = commands.entity(v.view);
                    view.insert((
                        Name::new(format!("PlanarReflection {entity} view of {}", v.camera)),
                        PlanarViewCamera { mirror: entity, camera: v.camera },
                        Camera3d::default(),
                        Camera { order, clear_color: source.clear_color, ..default() },
                        RenderTarget::Image(v.image.clone().into()),
                        Hdr,
                        Msaa::Off,
                        Tonemapping::None,
                        DebandDither::Disabled,
                        Projection::Perspective(projection.clone()),
                        *transform,
                        global,
                        (source.exposure, source.layers.clone(), target),
                    ));
                    if let Some(s) = &source.skybox {
                        view.insert(s.clone());
                    }
                    v.ready = false;
                }
                Err(_) => {}
            }
            // The view's clip space, as Bevy computes it, so the material reads the texel the
            // view wrote; live once the view has rendered into an image on the GPU.
            *row = PlanarRow {
                clip_from_world: projection.get_clip_from_view() * transform.to_matrix().inverse(),
                eye: source.transform.translation().extend(if v.ready { 1.0 } else { 0.0 }),
                extent: (size.as_vec2() / mirror.array_size.truncate().as_vec2())
                    .extend(layer as f32)
                    .extend(*tolerance),
                plane: *plane,
            };
            rendering += 1;
            v.ready = true;
        }
        for row in &mut state.rows[first + mirror.views.len()..first + MAX_PLANAR_VIEWS] {
            *row = PlanarRow::default();
        }
    }
    state.rendering = rendering;
    // Written only when a row changed: taking the asset mutably marks it modified.
    let rows = if state.rows.is_empty() {
        vec![PlanarRow::default(); INITIAL_MIRRORS * MAX_PLANAR_VIEWS]
    } else {
        state.rows.clone()
    };
    let bytes = bytemuck_rows(&rows);
    if buffers.get(PLANAR_TABLE.id()).is_some_and(|b| b.data.as_deref() != Some(bytes.as_slice()))
        && let Some(mut buffer) = buffers.get_mut(PLANAR_TABLE.id())
    {
        buffer.set_data(rows);
    }
    if state.rows.len() > old_rows.max(INITIAL_MIRRORS * MAX_PLANAR_VIEWS) {
        crate::material::rebind(&mut materials, |m| m.binding.planar.is_some());
    }
}

/// The rows as the storage buffer holds them.
fn bytemuck_rows(rows: &[PlanarRow]) -> Vec<u8> {
    let mut buffer = bevy::render::render_resource::encase::StorageBuffer::new(Vec::new());
    let _ = buffer.write(&rows.to_vec());
    buffer.into_inner()
}

/// The reflecting planes of a triangle mesh, or how far off flat it is.
fn plane_of(mesh: &Mesh) -> Result<Vec<MeshPlane>, f32> {
    if mesh.primitive_topology() != bevy::mesh::PrimitiveTopology::TriangleList {
        return Err(f32::INFINITY);
    }
    let Ok(Some(positions)) = crate::material::mesh_positions(mesh) else { return Err(f32::INFINITY) };
    let triangles: Vec<[usize; 3]> = match mesh.indices() {
        Some(indices) => {
            let i: Vec<usize> = indices.iter().collect();
            i.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
        }
        None => (0..positions.len() / 3).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect(),
    };
    MeshPlane::of_mesh(&positions, triangles.into_iter())
}

/// Whether two projections give the same matrix (setting an equal one would have Bevy
/// recompute it).
fn same_projection(a: &PerspectiveProjection, b: &PerspectiveProjection) -> bool {
    (a.fov, a.aspect_ratio, a.near, a.far, a.near_clip_plane)
        == (b.fov, b.aspect_ratio, b.near, b.far, b.near_clip_plane)
}

/// Removes each mirror from its own planar views: it lies on their near plane, and its
/// material samples what they render.
fn exclude_mirror_from_own_views(mut views: Query<(&PlanarViewCamera, &Camera, &mut VisibleEntities)>) {
    for (view, camera, mut visible) in &mut views {
        if !camera.is_active {
            continue;
        }
        if let Some(list) = visible.entities.get_mut(&core::any::TypeId::of::<Mesh3d>()) {
            list.retain(|e| *e != view.mirror);
        }
    }
}

/// Reports the planar views in [`ProbeStats`](crate::ProbeStats).
fn count_planar_views(state: Res<PlanarMirrors>, mut stats: ResMut<crate::ProbeStats>) {
    stats.planar_views = state.rendering;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangles(mesh: &Mesh) -> impl Iterator<Item = [usize; 3]> {
        let i: Vec<usize> = mesh.indices().unwrap().iter().collect();
        i.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect::<Vec<_>>().into_iter()
    }

    fn quad() -> (Vec<Vec3>, Vec<[usize; 3]>) {
        let p = vec![
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(-1.0, 0.0, 1.0),
        ];
        // Counter-clockwise seen from +Y.
        (p, vec![[0, 2, 1], [0, 3, 2]])
    }

    #[test]
    fn a_flat_mesh_has_a_plane_facing_its_triangles_and_a_bent_one_has_none() {
        let (p, t) = quad();
        let planes = MeshPlane::of_mesh(&p, t.iter().copied()).unwrap();
        assert_eq!(planes.len(), 1);
        assert!(planes[0].normal.abs_diff_eq(Vec3::Y, 1e-6), "{planes:?}");
        let flipped: Vec<_> = t.iter().map(|[a, b, c]| [*a, *c, *b]).collect();
        assert!(
            MeshPlane::of_mesh(&p, flipped.into_iter()).unwrap()[0].normal.abs_diff_eq(Vec3::NEG_Y, 1e-6)
        );
        let mut bent = p.clone();
        bent[2].y = 0.01;
        let off = MeshPlane::of_mesh(&bent, t.iter().copied()).unwrap_err();
        assert!(off > 1e-3, "{off}");
        assert!(MeshPlane::of_mesh(&[Vec3::ZERO; 3], [[0, 1, 2]].into_iter()).is_err());
        // A thin box is a slab with two mirror faces, facing out; a cube is neither.
        let slab = Mesh::from(Cuboid::new(1.2, 0.8, 0.04));
        let positions = crate::material::mesh_positions(&slab).unwrap().unwrap();
        let faces = MeshPlane::of_mesh(&positions, triangles(&slab)).unwrap();
        assert_eq!(faces.len(), 2, "{faces:?}");
        assert!(
            faces[0].normal.abs_diff_eq(Vec3::Z, 1e-6) && (faces[0].point.z - 0.02).abs() < 1e-6,
            "{faces:?}"
        );
        assert!(
            faces[1].normal.abs_diff_eq(Vec3::NEG_Z, 1e-6) && (faces[1].point.z + 0.02).abs() < 1e-6,
            "{faces:?}"
        );
        let cube = Mesh::from(Cuboid::new(1.0, 1.0, 1.0));
        let positions = crate::material::mesh_positions(&cube).unwrap().unwrap();
        assert!(MeshPlane::of_mesh(&positions, triangles(&cube)).is_err());
        let plane = Mesh::from(Plane3d::default().mesh().size(3.0, 2.0));
        let positions = crate::material::mesh_positions(&plane).unwrap().unwrap();
        let faces = MeshPlane::of_mesh(&positions, triangles(&plane)).unwrap();
        assert!(faces.len() == 1 && faces[0].normal.abs_diff_eq(Vec3::Y, 1e-6), "{faces:?}");
    }

    /// The planar view sees a point in front of the mirror where the eye sees its reflection:
    /// the point of the plane on the segment from the mirrored eye to it.
    #[test]
    fn the_planar_view_sees_each_point_through_the_mirror_point_that_reflects_it() {
        let plane =
            MeshPlane { point: Vec3::new(0.0, 0.0, -2.0), normal: Vec3::new(0.1, 0.2, 1.0).normalize() };
        let camera = GlobalTransform::from(
            Transform::from_xyz(0.3, 0.5, 3.0).looking_at(Vec3::new(0.0, 0.0, -2.0), Vec3::Y),
        );
        let projection = PerspectiveProjection { aspect_ratio: 16.0 / 9.0, ..default() };
        let (t, p) = plane.planar_view(&camera, &projection).unwrap();
        let row = PlanarRow {
            clip_from_world: p.get_clip_from_view() * t.to_matrix().inverse(),
            eye: camera.translation().extend(1.0),
            extent: Vec4::new(1.0, 1.0, 0.0, 1e-3),
            plane: plane.normal.extend(-plane.normal.dot(plane.point)),
        };
        assert!(row.on_plane(plane.point + Vec3::new(0.3, -0.2, 0.0).cross(plane.normal), plane.normal));
        assert!(!row.on_plane(plane.point + 0.01 * plane.normal, plane.normal));
        assert!(!row.on_plane(plane.point, plane.normal.any_orthonormal_vector()));
        let mirrored_eye = plane.reflect_point(camera.translation());
        for q in [Vec3::new(0.5, 0.2, 0.0), Vec3::new(-0.7, -0.3, 1.0), Vec3::new(0.1, 0.9, -1.0)] {
            // Where the segment from the mirrored eye to q crosses the plane.
            let d = q - mirrored_eye;
            let s = (plane.point - mirrored_eye).dot(plane.normal) / d.dot(plane.normal);
            let on_mirror = mirrored_eye + s * d;
            let (a, b) = (row.screen_uv(q).unwrap(), row.screen_uv(on_mirror).unwrap());
            assert!(a.abs_diff_eq(b, 1e-4), "{q}: {a} vs {b}");
            // And the camera sees q's mirror image through that same point.
            let image = plane.reflect_point(q);
            let to_image = (image - camera.translation()).normalize();
            let to_point = (on_mirror - camera.translation()).normalize();
            assert!(to_image.abs_diff_eq(to_point, 1e-4), "{q}");
        }
        // Points behind the mirror are clipped by the oblique near plane: depth above 1.
        let behind = plane.point - 0.5 * plane.normal;
        let clip = row.clip_from_world * behind.extend(1.0);
        assert!(clip.z / clip.w > 1.0, "{}", clip.z / clip.w);
        let front = plane.point + 0.5 * plane.normal;
        let clip = row.clip_from_world * front.extend(1.0);
        assert!((0.0..1.0).contains(&(clip.z / clip.w)), "{}", clip.z / clip.w);
        // A camera behind the mirror gets no view.
        let behind_camera = GlobalTransform::from(Transform::from_xyz(0.0, 0.0, -4.0));
        assert!(plane.planar_view(&behind_camera, &projection).is_none());
    }

    #[test]
    fn only_smooth_reflective_flat_mirrors_are_chosen_and_forcing_says_why_not() {
        let flat = Ok(vec![MeshPlane { point: Vec3::ZERO, normal: Vec3::Y }]);
        let auto = PlanarReflection::default();
        let always = PlanarReflection { mode: PlanarMode::Always, ..default() };
        let mirror = RefractiveMaterial::mirror();
        assert!(planar_plane(&mirror, auto, Some(&flat)).is_ok());
        // Glass is not a mirror unless forced; a cubemap when asked.
        assert_eq!(planar_plane(&RefractiveMaterial::glass(), auto, Some(&flat)), Err(None));
        assert!(planar_plane(&RefractiveMaterial::glass(), always, Some(&flat)).is_ok());
        let cubemap = PlanarReflection { mode: PlanarMode::Cubemap, ..default() };
        assert_eq!(planar_plane(&mirror, cubemap, Some(&flat)), Err(None));
        // A curved or rough mirror: nothing said unless forced, then why.
        assert_eq!(planar_plane(&mirror, auto, Some(&Err(0.8))), Err(None));
        let why = planar_plane(&mirror, always, Some(&Err(0.8))).unwrap_err().unwrap();
        assert!(why.contains("neither flat nor a slab") && why.contains("0.800"), "{why}");
        let rough = RefractiveMaterial { roughness: 0.3, ..RefractiveMaterial::mirror() };
        assert_eq!(planar_plane(&rough, auto, Some(&flat)), Err(None));
        assert!(planar_plane(&rough, always, Some(&flat)).unwrap_err().unwrap().contains("roughness 0.3"));
    }

    #[test]
    fn the_eye_is_matched_within_a_tolerance_and_only_on_live_rows() {
        let row = PlanarRow { eye: Vec4::new(100.0, 2.0, -3.0, 1.0), ..default() };
        assert!(row.same_eye(Vec3::new(100.005, 2.0, -3.0)));
        assert!(!row.same_eye(Vec3::new(100.05, 2.0, -3.0)));
        assert!(
            !PlanarRow { eye: Vec4::new(100.0, 2.0, -3.0, 0.0), ..default() }
                .same_eye(Vec3::new(100.0, 2.0, -3.0))
        );
    }
}

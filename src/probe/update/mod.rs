//! Which capture faces render this frame: update modes, a global budget, priorities.
//!
//! Every frame [`update_faces`] turns each capture camera on or off, so the cost of probes
//! follows what changed and what is seen, not how many probes exist:
//! - each probe's [`ProbeUpdate`] says when its faces are *due* (every frame, every n-th
//!   frame, after a change, until converged once, never);
//! - a face only counts if something samples it (`demand`: the screen area of the objects
//!   that sample the probe, per face by the directions their pixels look up, through the
//!   cameras and through other probes' captures); a face no view samples is not rendered.
//!   Every face counts for a probe no sampler names, for one a [`WholeCubemapRead`] names (a
//!   light filtered from it, a bake), and for all probes while a camera the model does not
//!   know (orthographic, custom) is active;
//! - the [`CaptureBudget`] caps faces and texels per frame; the due faces with the highest
//!   priority (lateness times demand, `schedule`) render, and no face starves;
//! - a probe with [`AutoResolution`](super::AutoResolution) gets the face size its samplers'
//!   screen size asks for (`resolution`), which `capture` applies in the next frame; a probe
//!   rebuilt at a new size keeps its old [`ProbeCubemap`] until the new cubemap holds every
//!   face it needs.
//!
//! The render-world copy moves only the faces whose cameras rendered, so whatever the budget
//! picks, captures read the cubemaps of frame *t − 1* and main views those of frame *t*.
//!
//! The cost of a face is a camera view (Bevy 0.19 has no multiview): its culling, its draws
//! and, with a shadowed directional light, that light's cascades once more. A camera that is
//! turned off drops its render bins and its specialized pipelines, so turning it back on
//! re-specializes the meshes it sees; `examples/bench_budget` measures the spike this gives
//! (its p99 column).

mod changes;
mod demand;
mod resolution;
mod schedule;

use bevy::camera::primitives::Aabb;
use bevy::camera::visibility::RenderLayers;
use bevy::platform::collections::{HashMap, HashSet};
use bevy::prelude::*;

use super::{ProbeCapture, ProbeCubemap, ProbeFaceCamera, ProbeSystems, ReflectionProbe, cubemap_bytes};
pub use changes::RecaptureProbes;
pub(crate) use demand::CapturesOnly;
pub use demand::ProbeSampler;
pub(crate) use resolution::corners as box_corners;
pub use schedule::DEMAND_GAIN;

/// When a probe re-renders its faces. Under a [`CaptureBudget`], a face that is due may wait
/// (see [`CaptureBudget`] for how long at most); a face nothing samples never renders.
#[derive(Reflect, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[reflect(Default, Debug, Clone, PartialEq)]
pub enum ProbeUpdate {
    /// Every face is due every frame.
    #[default]
    EveryFrame,
    /// Every face is due every `n`-th frame (`n` ≥ 1), staggered across probes.
    Interval(u32),
    /// Faces are due when something the probe can see changed (see `changes`: transforms,
    /// meshes, visibility within its far plane and layers, lights, its sky, assets, the probes
    /// it sees), then for [`CaptureBudget::bounces`] frames while reflections settle. A static
    /// scene renders no face once it has converged.
    OnChange,
    /// Every face renders [`CaptureBudget::bounces`] times, then the cubemap freezes and a
    /// [`ProbeReady`] message is sent (for baking, or for static scenery).
    Once,
    /// No faces: the cubemap keeps what it last captured (black if it never captured).
    Paused,
}

/// The most probe faces and texels rendered in one frame, over all probes (a resource).
///
/// Faces that are due compete by priority: how late they are (frames since they last
/// rendered, over their period) times `1 + K · demand` (`K = 3`; demand
/// relative to the frame's most demanded face). With `n` faces due every frame and a budget
/// of `B` faces, every face renders at least every `⌈(1 + K) · n / B⌉ + 1` frames, and
/// every `⌈n / B⌉` frames when demands are equal. Faces that never rendered go first.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::CaptureBudget;
/// // At most 12 faces of at most 128² texels each per frame.
/// App::new().insert_resource(CaptureBudget {
///     faces_per_frame: 12,
///     texels_per_frame: 12 * 128 * 128,
///     ..default()
/// });
/// ```
///
/// A budget of 0 faces or 0 texels is replaced by 1 face or by no texel limit, with a
/// warning; `bounces` 0 by 1.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq, Reflect)]
#[reflect(Resource, Default, Debug, Clone)]
pub struct CaptureBudget {
    /// Faces rendered per frame at most (default 6: one probe's cubemap per frame; a scene of
    /// one probe keeps it at full rate, more probes share the six faces by priority).
    pub faces_per_frame: u32,
    /// Texels (face resolution squared, summed) rendered per frame at most (default
    /// 6 · 512²: one 512² probe every frame). A face larger than this renders alone, one
    /// face in a frame when its turn comes (a 2048² probe under the default budget).
    pub texels_per_frame: u64,
    /// Frames a change keeps [`ProbeUpdate::OnChange`] probes that see other probes capturing
    /// (one level of reflections of reflections builds per frame), and the captures per face
    /// of [`ProbeUpdate::Once`] (default 3).
    pub bounces: u32,
    /// Faces (of the filtered probe's size) one GGX filter pass of a probe's cubemap counts as
    /// (for a [`ProbeLight`](crate::ProbeLight) or rough materials; default 2): the frames
    /// after a pass render that many faces fewer, so filtering is GPU work within the budget,
    /// not on top of it. 0 leaves filter passes outside the budget.
    pub faces_per_filter: u32,
}

impl CaptureBudget {
    /// No limit: every due face renders.
    pub const UNLIMITED: Self =
        Self { faces_per_frame: u32::MAX, texels_per_frame: u64::MAX, bounces: 3, faces_per_filter: 0 };
}

impl Default for CaptureBudget {
    fn default() -> Self {
        Self { faces_per_frame: 6, texels_per_frame: 6 * 512 * 512, bounces: 3, faces_per_filter: 2 }
    }
}

/// Budget taken by GPU work other than faces (filter passes, `light::filter`), paid by the
/// frames after it: faces and texels.
#[derive(Resource, Default, Debug)]
pub(crate) struct FilterDebt {
    faces: u64,
    texels: u64,
}

impl FilterDebt {
    /// Owes `faces` faces of `size`² texels.
    pub(crate) fn add(&mut self, faces: u32, size: u32) {
        self.faces = self.faces.saturating_add(faces as u64);
        self.texels = self.texels.saturating_add(faces as u64 * (size as u64).pow(2));
    }

    /// Pays what one frame's `budget` can from it; returns the budget left for faces.
    fn pay(&mut self, budget: &CaptureBudget) -> (u32, u64) {
        let faces = self.faces.min(budget.faces_per_frame as u64);
        let texels = self.texels.min(budget.texels_per_frame);
        self.faces -= faces;
        self.texels -= texels;
        (budget.faces_per_frame - faces as u32, budget.texels_per_frame - texels)
    }
}

/// Sent when a [`ProbeUpdate::Once`] probe has converged and frozen: as a message, and as an
/// entity event to observers of the probe (`commands.entity(probe).observe(|ready: On<ProbeReady>| ..)`).
#[derive(Message, EntityEvent, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProbeReady {
    /// The probe entity.
    #[event_target]
    pub probe: Entity,
}

/// A probe's scheduling state, per face in [layer order](crate::cubemap) (added with
/// [`ReflectionProbe`], kept by the plugin; read it for stats panels and tests).
#[derive(Component, Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Component, Debug, Clone, Default)]
pub struct ProbeSchedule {
    /// Frames since each face last rendered (0: this frame); `None` if it never did.
    pub age: [Option<u32>; 6],
    /// How much of what the cameras see samples each face (a fraction of a view's pixels,
    /// summed over views); `None` when no [`ProbeSampler`] names the probe (every face is
    /// taken as needed).
    pub demand: Option<[f32; 6]>,
    /// Whether each face renders this frame.
    pub rendering: [bool; 6],
    /// Captures still owed after a change ([`ProbeUpdate::OnChange`]).
    pub pending: [u32; 6],
    /// Captures per face since the cubemap was created.
    pub captures: [u32; 6],
    /// A [`ProbeUpdate::Once`] probe that has converged.
    pub ready: bool,
    /// The capture cameras this state belongs to (a rebuilt probe starts over).
    #[reflect(ignore)]
    cameras: Option<[Entity; 6]>,
}

impl ProbeSchedule {
    /// Whether face `face` is sampled by anything (or nothing is known about who samples it).
    pub fn needed(&self, face: usize) -> bool {
        self.demand.is_none_or(|d| d[face] > 0.0)
    }

    /// Whether every needed face was captured in an earlier frame (so the cubemap holds it
    /// now, whatever renders this frame).
    pub fn captured_before(&self) -> bool {
        (0..6).all(|f| !self.needed(f) || self.age[f].is_some_and(|a| a >= 1))
    }

    /// Whether every needed face has been captured, in an earlier frame or in this one (a
    /// readback requested now sees this frame's captures: it runs after them).
    pub fn captured(&self) -> bool {
        (0..6).all(|f| !self.needed(f) || self.age[f].is_some())
    }

    /// The largest age among the faces that are needed (`None` if one never rendered).
    pub fn staleness(&self) -> Option<u32> {
        (0..6).filter(|&f| self.needed(f)).try_fold(0, |worst, f| self.age[f].map(|a| worst.max(a)))
    }
}

/// Figures of the current frame, for stats panels and benchmarks.
#[derive(Resource, Default, Debug, Clone, Reflect)]
#[reflect(Resource, Default, Debug, Clone)]
pub struct ProbeStats {
    /// Probes with live capture views.
    pub probes: u32,
    /// Capture faces rendering this frame.
    pub faces_rendered: u32,
    /// Texels of the faces rendering this frame.
    pub texels_rendered: u64,
    /// Faces that were due this frame (rendered or deferred by the budget).
    pub faces_due: u32,
    /// Faces that nothing samples, so not rendered whatever their mode.
    pub faces_unseen: u32,
    /// GPU memory of the probes' face images and cubemaps, in bytes (the capture views'
    /// depth and intermediate colour textures come on top; see the benchmark).
    pub texture_bytes: u64,
    /// Planar views rendering this frame (one per camera that sees a planar mirror's front;
    /// outside the [`CaptureBudget`]: a planar view shows its camera's frame).
    pub planar_views: u32,
    /// Faces of this frame's budget that went to earlier filter passes
    /// ([`CaptureBudget::faces_per_filter`]).
    pub faces_for_filters: u32,
}

/// Says that every face of the probe `0`'s cubemap is read this frame, whatever the cameras
/// see of the objects that sample it (a light filtered from the whole cubemap, a bake that
/// writes it to a file): its faces then count as sampled, as a probe's that no
/// [`ProbeSampler`] names. Write it before [`ProbeSystems::Update`].
#[derive(Message, Clone, Copy, Debug, PartialEq, Eq)]
pub struct WholeCubemapRead(pub Entity);

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<ProbeStats>()
        .init_resource::<CaptureBudget>()
        .init_resource::<FilterDebt>()
        .register_type::<ProbeStats>()
        .register_type::<CaptureBudget>()
        .register_type::<ProbeSchedule>()
        .register_type::<ProbeSampler>()
        .add_message::<ProbeReady>()
        .add_message::<RecaptureProbes>()
        .add_message::<WholeCubemapRead>()
        .add_systems(
            PostUpdate,
            ((super::baked::bind_baked, update_faces).chain(), resolution::choose_resolutions)
                .in_set(ProbeSystems::Update),
        );
}

/// A sampler's local box (`centre`, half extents); a mesh whose bounds are not computed yet
/// counts as the unit cube.
fn local_box(aabb: Option<&Aabb>) -> (Vec3, Vec3) {
    aabb.map_or((Vec3::ZERO, Vec3::ONE), |a| (Vec3::from(a.center), Vec3::from(a.half_extents)))
}

/// A sphere around the local box (`centre`, half extents `half`) under `transform`:
/// `|M · (±h)| ≤ Σ hᵢ |Mᵢ|` bounds every corner.
fn bounding_sphere(transform: &GlobalTransform, centre: Vec3, half: Vec3) -> (Vec3, f32) {
    let m = transform.affine().matrix3;
    let radius = half.x * m.x_axis.length() + half.y * m.y_axis.length() + half.z * m.z_axis.length();
    (transform.transform_point(centre), radius)
}

/// The budget with bad values replaced (warned about once per change).
fn validated(budget: &Res<CaptureBudget>) -> CaptureBudget {
    let mut b = **budget;
    let report = budget.is_changed();
    if b.faces_per_frame == 0 {
        if report {
            warn!("CaptureBudget::faces_per_frame 0 would render no probe face; using 1");
        }
        b.faces_per_frame = 1;
    }
    if b.texels_per_frame == 0 {
        if report {
            warn!("CaptureBudget::texels_per_frame 0 would render no probe face; using no texel limit");
        }
        b.texels_per_frame = u64::MAX;
    }
    if b.bounces == 0 {
        if report {
            warn!("CaptureBudget::bounces 0 is invalid; using 1");
        }
        b.bounces = 1;
    }
    b
}

/// A probe's mode with bad values replaced (warned about when the probe changes).
fn mode(entity: Entity, probe: &Ref<ReflectionProbe>) -> ProbeUpdate {
    match probe.update {
        ProbeUpdate::Interval(0) => {
            if probe.is_changed() {
                warn!("ReflectionProbe on {entity}: ProbeUpdate::Interval(0) is invalid; using Interval(1)");
            }
            ProbeUpdate::Interval(1)
        }
        mode => mode,
    }
}

type ProbeItem<'a> = (
    Entity,
    Ref<'a, ReflectionProbe>,
    &'a ProbeCapture,
    &'a GlobalTransform,
    &'a mut ProbeSchedule,
    &'a mut ProbeCubemap,
);
type SamplerItem<'a> = (
    &'a ProbeSampler,
    &'a GlobalTransform,
    Option<&'a Aabb>,
    &'a Mesh3d,
    Option<&'a RenderLayers>,
    &'a InheritedVisibility,
    Has<demand::CapturesOnly>,
);

/// Decides which faces render this frame and turns their capture cameras on, the others off.
#[allow(clippy::too_many_arguments)]
fn update_faces(
    mut commands: Commands,
    mut probes: Query<ProbeItem, Without<ProbeFaceCamera>>,
    baked: Query<&super::BakedState>,
    mut face_cameras: Query<(&mut Camera, &RenderLayers), With<ProbeFaceCamera>>,
    views: Query<(&Camera, &GlobalTransform, &Projection), (With<Camera3d>, Without<ProbeFaceCamera>)>,
    samplers: Query<SamplerItem>,
    meshes: Res<Assets<Mesh>>,
    mut mesh_patches: Local<HashMap<AssetId<Mesh>, demand::Patches>>,
    mut inputs: changes::ChangeInputs,
    mut whole: MessageReader<WholeCubemapRead>,
    budget: Res<CaptureBudget>,
    mut debt: ResMut<FilterDebt>,
    mut ready: MessageWriter<ProbeReady>,
    mut stats: ResMut<ProbeStats>,
) {
    let budget = validated(&budget);
    let changes = changes::collect(&mut inputs);
    for mesh in &changes.meshes {
        mesh_patches.remove(mesh);
    }

    // Where each probe is and what it sees.
    let places: HashMap<Entity, (Vec3, f32, RenderLayers)> = probes
        .iter()
        .map(|(e, _, capture, t, ..)| {
            let layers = face_cameras.get(capture.cameras[0]).map(|(_, l)| l.clone()).unwrap_or_default();
            (e, (t.translation(), capture.settings.far, layers))
        })
        .collect();

    // Demand from the cameras and the captures.
    let cameras: Vec<demand::CameraView> = views
        .iter()
        .filter(|(c, ..)| c.is_active)
        .filter_map(|(c, t, p)| {
            let aspect = c.logical_viewport_size().map_or(1.0, |s| if s.y > 0.0 { s.x / s.y } else { 1.0 });
            demand::CameraView::new(t, p, aspect)
        })
        .collect();
    let sphere = demand::sphere_patches();
    let mut sampled: HashSet<Entity> = HashSet::default();
    let objects: Vec<demand::Sampler> = samplers
        .iter()
        .filter(|(s, ..)| places.contains_key(&s.probe))
        .filter_map(|(s, t, aabb, mesh, layers, visibility, captures_only)| {
            sampled.insert(s.probe);
            if !visibility.get() {
                return None;
            }
            if !mesh_patches.contains_key(&mesh.id())
                && let Some(patches) = meshes.get(mesh.id()).and_then(demand::mesh_patches)
            {
                mesh_patches.insert(mesh.id(), patches);
            }
            // A mesh still loading counts as a sphere.
            let patches = mesh_patches.get(&mesh.id()).unwrap_or(&sphere);
            let sampler = demand::Sampler::new(s, t, aabb, patches, layers.cloned().unwrap_or_default());
            Some(demand::Sampler { cameras: !captures_only, ..sampler })
        })
        .collect();
    let demand = demand::face_demand(&cameras, &objects, &places);
    // The demand model knows perspective views only: with an orthographic (or custom) camera
    // active, nothing is known about which faces are sampled, so every face is.
    if views.iter().any(|(c, _, p)| c.is_active && !matches!(p, Projection::Perspective(_))) {
        sampled.clear();
    }
    for WholeCubemapRead(probe) in whole.read() {
        sampled.remove(probe);
    }

    // Changes, carried to the probes that see the objects of a changed probe.
    let sees = |viewer: Entity, probe: Entity| {
        let (eye, far, layers) = &places[&viewer];
        objects.iter().any(|s| {
            s.probe == probe && s.layers.intersects(layers) && s.centre.distance(*eye) - s.radius <= *far
        })
    };
    let mut reached: Vec<Entity> =
        places.iter().filter(|(e, (c, far, l))| changes.reaches(**e, *c, *far, l)).map(|(e, _)| *e).collect();
    let mut seen: HashSet<Entity> = reached.iter().copied().collect();
    let mut i = 0;
    while i < reached.len() {
        let probe = reached[i];
        for &viewer in places.keys() {
            if viewer != probe && !seen.contains(&viewer) && sees(viewer, probe) {
                seen.insert(viewer);
                reached.push(viewer);
            }
        }
        i += 1;
    }
    let linked = |p: Entity| places.keys().any(|&q| q != p && (sees(p, q) || sees(q, p)));

    // Due faces, listed by probe position: ties in priority go the same way whatever the
    // spawn order.
    let mut order: Vec<(Entity, Vec3)> = places.iter().map(|(e, (p, ..))| (*e, *p)).collect();
    order.sort_by(|a, b| {
        (a.1.x.total_cmp(&b.1.x))
            .then(a.1.y.total_cmp(&b.1.y))
            .then(a.1.z.total_cmp(&b.1.z))
            .then(a.0.cmp(&b.0))
    });
    let mut due = Vec::new();
    let mut keys = Vec::new();
    let mut next = ProbeStats::default();
    for &(entity, _) in &order {
        let Ok((entity, probe, capture, _, mut state, mut cubemap)) = probes.get_mut(entity) else {
            continue;
        };
        next.probes += 1;
        next.texture_bytes += capture.texture_bytes();
        let state = state.bypass_change_detection();
        // Views built this frame render nothing yet: their images reach the GPU next frame
        // (the copy skips them), so none of their faces is picked or counted.
        let built = state.cameras != Some(capture.cameras);
        if built {
            *state = ProbeSchedule { cameras: Some(capture.cameras), ..default() };
        }
        for age in state.age.iter_mut().flatten() {
            *age = age.saturating_add(1);
        }
        state.rendering = [false; 6];
        state.demand = sampled.contains(&entity).then(|| demand.get(&entity).copied().unwrap_or([0.0; 6]));
        // A rebuilt probe's new cubemap is bound once every face it needs was captured in an
        // earlier frame (so no view, captures included, ever reads a face not yet rendered).
        let is_baked = matches!(baked.get(entity), Ok(super::BakedState::Bound(_)));
        if cubemap.image != capture.cube && !is_baked {
            if state.captured_before() {
                *cubemap =
                    ProbeCubemap { image: capture.cube.clone(), resolution: capture.settings.resolution };
            } else {
                next.texture_bytes += cubemap_bytes(cubemap.resolution);
            }
        }
        // A baked probe captures nothing.
        let mode = if is_baked { ProbeUpdate::Paused } else { mode(entity, &probe) };
        if mode == ProbeUpdate::OnChange && seen.contains(&entity) {
            let owed = if linked(entity) { budget.bounces } else { 1 };
            for p in &mut state.pending {
                *p = (*p).max(owed);
            }
        }
        let texels = (capture.settings.resolution as u64).pow(2);
        for face in 0..6 {
            let needed = state.needed(face);
            let fresh = state.age[face].is_none();
            let is_due = capture.transform_ok
                && !built
                && match mode {
                    ProbeUpdate::EveryFrame => needed,
                    ProbeUpdate::Interval(n) => needed && state.age[face].is_none_or(|a| a >= n),
                    ProbeUpdate::OnChange => needed && (fresh || state.pending[face] > 0),
                    ProbeUpdate::Once => !state.ready && state.captures[face] < budget.bounces,
                    ProbeUpdate::Paused => false,
                };
            next.faces_unseen += (!needed) as u32;
            if is_due {
                let period = if let ProbeUpdate::Interval(n) = mode { n } else { 1 };
                let demand = state.demand.map_or(f32::INFINITY, |d| d[face]);
                due.push(schedule::Due { age: state.age[face], period, demand, texels });
                keys.push((entity, face, mode));
            }
        }
    }
    next.faces_due = due.len() as u32;
    // Demand relative to the most demanded due face; faces of probes nobody names count as most.
    let top = due.iter().map(|d| d.demand).filter(|d| d.is_finite()).fold(0.0f32, f32::max);
    for d in &mut due {
        d.demand = if d.demand.is_finite() && top > 0.0 { d.demand / top } else { 1.0 };
    }
    let (faces, texels) = debt.pay(&budget);
    next.faces_for_filters = budget.faces_per_frame - faces;
    let picked = schedule::pick(&due, faces, texels, budget.texels_per_frame);

    // Apply the pick.
    for &i in &picked {
        let (entity, face, mode) = keys[i];
        let Ok((_, _, _, _, mut state, _)) = probes.get_mut(entity) else { continue };
        let state = state.bypass_change_detection();
        // An interval probe's first capture sets its phase, so probes spawned together
        // spread over the interval.
        state.age[face] = match (state.age[face], mode) {
            (None, ProbeUpdate::Interval(n)) => Some(entity.index_u32() % n),
            _ => Some(0),
        };
        state.rendering[face] = true;
        state.captures[face] = state.captures[face].saturating_add(1);
        state.pending[face] = state.pending[face].saturating_sub(1);
        next.faces_rendered += 1;
        next.texels_rendered += due[i].texels;
    }
    for (entity, probe, capture, _, mut state, _) in &mut probes {
        if probe.update == ProbeUpdate::Once
            && !state.ready
            && state.captures.iter().all(|&c| c >= budget.bounces)
        {
            state.ready = true;
            ready.write(ProbeReady { probe: entity });
            commands.trigger(ProbeReady { probe: entity });
        }
        for (face, &camera) in capture.cameras.iter().enumerate() {
            if let Ok((mut camera, _)) = face_cameras.get_mut(camera) {
                let active = state.rendering[face];
                if camera.is_active != active {
                    camera.is_active = active;
                }
            }
        }
        // Inspectors and tests read the state; it changes every frame.
        state.set_changed();
    }
    *stats = next;
}

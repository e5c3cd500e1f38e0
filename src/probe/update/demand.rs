//! Demand: how much of what the cameras see samples each face of each probe.
//!
//! For every camera that is not a capture view, each object that samples a probe
//! ([`ProbeSampler`]) is split into patches of its mesh's surface, binned by normal and octant
//! (an extended Gaussian image with positions). A patch facing the camera covers
//! `area · cos θ / (d² · view area at unit distance)` of the screen; its mirror direction
//! carries the Fresnel share of that coverage, its direction out of the object (refracted in
//! and out as through a sphere: the cheapest exit model) the rest. The faces those directions
//! fall in, and those within [`EDGE_MARGIN`] of them, get the coverage; a searched lookup
//! (`parallax`) reads, from the probe centre, every direction between the ray's origin and
//! the ray's direction, so the faces along that arc get it too. A flat mirror never samples
//! the face behind it. A mirror sphere does, with its rim: normals beyond 67.5° reflect into
//! the face behind, 14.6 % of its disc, as many pixels as its centre gives the face in front.
//!
//! Captures are views too: a probe whose faces are in demand sees the other probes'
//! objects around it, so their faces get demand from its position (solid angle over 4π,
//! times the seeing probe's own demand and [`BOUNCE_SHARE`]), twice, for reflections of
//! reflections of reflections. Occlusion is ignored (demand is an upper bound).

use bevy::camera::primitives::Aabb;
use bevy::camera::visibility::RenderLayers;
use bevy::mesh::{Indices, VertexAttributeValues};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

use crate::cubemap;

/// On an object that samples a probe's cubemap: which probe, and how it samples it. The
/// material module adds it to every entity drawn with a
/// [`RefractiveMaterial`](crate::RefractiveMaterial); add it yourself to an object whose own
/// shader samples a [`ProbeCubemap`](super::super::ProbeCubemap), so the probe's faces it
/// needs keep rendering under a [`CaptureBudget`](super::CaptureBudget).
///
/// A probe that no `ProbeSampler` names is assumed to be seen in every direction.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_prism::ProbeSampler;
/// fn tag(mut commands: Commands, probe: Entity, object: Entity) {
///     commands.entity(object).insert(ProbeSampler { probe, ior: None, parallax: false });
/// }
/// ```
#[derive(Component, Clone, Copy, Debug, PartialEq, Reflect)]
#[reflect(Component, Debug, Clone)]
pub struct ProbeSampler {
    /// The probe whose cubemap the object samples.
    pub probe: Entity,
    /// The object's index of refraction if light also passes through it; `None` for a mirror.
    pub ior: Option<f32>,
    /// Whether its lookups search along the ray from the surface (they then read the faces
    /// between the surface point's direction and the ray's, as seen from the probe centre),
    /// rather than by the ray's direction alone.
    pub parallax: bool,
}

/// Directions this close to a face's edge (as a tangent, ≈ 10°) count for the face next to it.
pub(crate) const EDGE_MARGIN: f32 = 0.18;

/// The share of a capture's demand passed to the probes it sees.
pub(crate) const BOUNCE_SHARE: f32 = 0.5;

/// Normal bins per cube face side: 6 · 4² = 96 normal bins, each split by octant of position.
const BINS_PER_SIDE: usize = 4;

/// Where a searched ray is looked at from the probe centre: at these multiples of the
/// distance from the probe centre to the ray's origin along the ray, and at infinity.
const SEARCH_REACH: [f32; 4] = [0.0, 0.5, 2.0, 8.0];

/// A piece of a surface: its unit normal, area and (area-weighted mean) position.
#[derive(Clone, Copy, Debug)]
pub(super) struct Patch {
    pub normal: Vec3,
    pub area: f32,
    pub position: Vec3,
}

/// A mesh's surface binned by normal direction and octant, in local space.
pub(super) type Patches = Vec<Patch>;

/// The surface of `mesh` binned by normal and by octant (each triangle's corners and centroid
/// carry a quarter of its area each, so a large triangle spreads over its extent); `None`
/// without triangle positions.
pub(super) fn mesh_patches(mesh: &Mesh) -> Option<Patches> {
    // A mesh whose data is on the GPU only (`RenderAssetUsages::RENDER_WORLD`) has none here.
    let Ok(Some(VertexAttributeValues::Float32x3(positions))) =
        mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION)
    else {
        return None;
    };
    let p = |i: usize| positions.get(i).map(|p| Vec3::from(*p));
    let indices: Vec<usize> = match mesh.try_indices_option().ok()? {
        Some(Indices::U16(i)) => i.iter().map(|&i| i as usize).collect(),
        Some(Indices::U32(i)) => i.iter().map(|&i| i as usize).collect(),
        None => (0..positions.len()).collect(),
    };
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| (lo.min(Vec3::from(*p)), hi.max(Vec3::from(*p))));
    let centre = (lo + hi) / 2.0;
    let mut bins: HashMap<usize, (Vec3, f32, Vec3)> = HashMap::default();
    for tri in indices.chunks_exact(3) {
        let (Some(a), Some(b), Some(c)) = (p(tri[0]), p(tri[1]), p(tri[2])) else { continue };
        let cross = (b - a).cross(c - a);
        let area = 0.5 * cross.length();
        if !(area > 0.0) {
            continue;
        }
        let n = cross / (2.0 * area);
        for point in [a, b, c, (a + b + c) / 3.0] {
            let o = point - centre;
            let octant = (o.x > 0.0) as usize | ((o.y > 0.0) as usize) << 1 | ((o.z > 0.0) as usize) << 2;
            let bin = bins.entry(bin_of(n) * 8 + octant).or_insert((Vec3::ZERO, 0.0, Vec3::ZERO));
            bin.0 += n * area;
            bin.1 += 0.25 * area;
            bin.2 += point * area;
        }
    }
    // Each of a triangle's four points added its full area to the position sum.
    let mut patches: Patches = bins
        .into_values()
        .map(|(n, area, p)| Patch { normal: n.normalize_or(Vec3::Y), area, position: p / (4.0 * area) })
        .filter(|p| p.area.is_finite() && p.position.is_finite())
        .collect();
    // Deterministic order (the hash map's is not): by normal, then position.
    patches.sort_by(|a, b| {
        let key = |p: &Patch| [p.normal.x, p.normal.y, p.normal.z, p.position.x, p.position.y, p.position.z];
        key(a).iter().zip(key(b).iter()).fold(core::cmp::Ordering::Equal, |o, (x, y)| o.then(x.total_cmp(y)))
    });
    (!patches.is_empty()).then_some(patches)
}

/// A unit sphere's patches: what an object without a usable mesh is taken for.
pub(super) fn sphere_patches() -> Patches {
    let n = BINS_PER_SIDE as f32;
    let mut patches = Vec::new();
    for face in 0..6 {
        for i in 0..BINS_PER_SIDE {
            for j in 0..BINS_PER_SIDE {
                let d = cubemap::face_direction(face, (i as f32 + 0.5) / n, (j as f32 + 0.5) / n).normalize();
                patches.push(Patch {
                    normal: d,
                    area: 4.0 * core::f32::consts::PI / (6.0 * n * n),
                    position: d,
                });
            }
        }
    }
    patches
}

fn bin_of(n: Vec3) -> usize {
    bin_in(n, BINS_PER_SIDE)
}

/// The bin of direction `n` among `6 · side²`.
fn bin_in(n: Vec3, side: usize) -> usize {
    let (face, u, v) = cubemap::face_uv(n);
    let cell = |t: f32| ((t * side as f32) as usize).min(side - 1);
    (face * side + cell(u)) * side + cell(v)
}

/// Bins per cube face side of the coarse patches: 6 · 2² = 24.
const COARSE_BINS_PER_SIDE: usize = 2;

/// An object that samples a probe, placed in the world for this frame.
pub(super) struct Sampler {
    pub probe: Entity,
    pub ior: Option<f32>,
    pub parallax: bool,
    /// World centre and radius of its bounds.
    pub centre: Vec3,
    pub radius: f32,
    /// Its surface in world space.
    pub patches: Vec<Patch>,
    /// The same merged into 24 normal bins, for views from other probes.
    pub coarse: Vec<Patch>,
    pub layers: RenderLayers,
    /// Whether cameras read it from the probe (not for an object they see another way: a
    /// planar mirror, [`CapturesOnly`]); captures always do.
    pub cameras: bool,
}

/// On an object that cameras do not see through its probe (a planar mirror, which they see
/// through its planar views): only other probes' captures ask for its probe's faces.
#[derive(Component, Clone, Copy, Debug, Default)]
pub(crate) struct CapturesOnly;

impl Sampler {
    pub fn new(
        sampler: &ProbeSampler,
        transform: &GlobalTransform,
        aabb: Option<&Aabb>,
        patches: &Patches,
        layers: RenderLayers,
    ) -> Self {
        let affine = transform.affine();
        let (local_centre, local_half) = super::local_box(aabb);
        let (centre, radius) = super::bounding_sphere(transform, local_centre, local_half);
        let m3 = affine.matrix3;
        // Areas and normals under the transform: n' ∝ M⁻ᵀ n, A' = A · |det M| · |M⁻ᵀ n|.
        let m = Mat3::from(m3);
        let det = m.determinant().abs();
        let inverse_transpose = if det > 0.0 { m.inverse().transpose() } else { Mat3::IDENTITY };
        let patches = patches
            .iter()
            .map(|p| {
                let t = inverse_transpose * p.normal;
                Patch {
                    normal: t.normalize_or(p.normal),
                    area: p.area * det * t.length(),
                    position: affine.transform_point3(p.position),
                }
            })
            .filter(|p| p.normal.is_finite() && p.area.is_finite() && p.area > 0.0 && p.position.is_finite())
            .collect::<Vec<_>>();
        let mut merged: Vec<Option<Patch>> = vec![None; 6 * COARSE_BINS_PER_SIDE * COARSE_BINS_PER_SIDE];
        for p in &patches {
            let m = merged[bin_in(p.normal, COARSE_BINS_PER_SIDE)].get_or_insert(Patch {
                normal: Vec3::ZERO,
                area: 0.0,
                position: Vec3::ZERO,
            });
            m.normal += p.normal * p.area;
            m.position += p.position * p.area;
            m.area += p.area;
        }
        let coarse = merged
            .into_iter()
            .flatten()
            .map(|m| Patch {
                normal: m.normal.normalize_or(Vec3::Y),
                area: m.area,
                position: m.position / m.area,
            })
            .collect();
        Self {
            probe: sampler.probe,
            ior: sampler.ior,
            parallax: sampler.parallax,
            centre,
            radius,
            patches,
            coarse,
            layers,
            cameras: true,
        }
    }

    /// Adds to `faces` the demand of this object seen from `eye`, for the probe at
    /// `probe_centre`, where `view_area` is the area of the view at unit distance (so coverage
    /// is a fraction of the view) and `scale` weighs the view.
    pub fn add_demand(
        &self,
        eye: Vec3,
        probe_centre: Vec3,
        view_area: f32,
        scale: f32,
        faces: &mut [f32; 6],
    ) {
        self.add_demand_of(
            &self.patches,
            self.parallax,
            &SEARCH_REACH,
            eye,
            probe_centre,
            view_area,
            scale,
            faces,
        );
    }

    /// [`add_demand`](Self::add_demand) for a view from another probe, by the coarse
    /// patches and, for a search, only the arc's two ends (this runs for every pair of probes).
    pub fn add_distant_demand(
        &self,
        eye: Vec3,
        probe_centre: Vec3,
        view_area: f32,
        scale: f32,
        faces: &mut [f32; 6],
    ) {
        self.add_demand_of(&self.coarse, self.parallax, &[0.0], eye, probe_centre, view_area, scale, faces);
    }

    #[allow(clippy::too_many_arguments)]
    fn add_demand_of(
        &self,
        patches: &[Patch],
        parallax: bool,
        reach: &[f32],
        eye: Vec3,
        probe_centre: Vec3,
        view_area: f32,
        scale: f32,
        faces: &mut [f32; 6],
    ) {
        if eye.distance(self.centre) < self.radius {
            // An eye inside the object's bounds (the camera inside glass) may look through any
            // part of it, in any direction: every face, as if the object filled the view.
            for f in faces.iter_mut() {
                *f += scale / 6.0;
            }
            return;
        }
        let eta = self.ior.map(|ior| 1.0 / ior.max(1e-3));
        for patch in patches {
            let to_eye = eye - patch.position;
            let d2 = to_eye.length_squared().max(1e-8);
            let v = to_eye / d2.sqrt();
            let cos = patch.normal.dot(v);
            if !(cos > 0.0) {
                continue;
            }
            let coverage = scale * patch.area * cos / (d2 * view_area);
            let reflected = 2.0 * cos * patch.normal - v;
            let mut add = |origin: Vec3, dir: Vec3, weight: f32| {
                if parallax {
                    // The search reads the faces between the origin's direction and the ray's.
                    let offset = origin - probe_centre;
                    let length = offset.length().max(1e-3);
                    for &s in reach {
                        add_direction(offset + s * length * dir, weight, faces);
                    }
                }
                add_direction(dir, weight, faces);
            };
            match eta {
                None => add(patch.position, reflected, coverage),
                Some(eta) => {
                    let f = crate::optics::fresnel_schlick(cos, 1.0, 1.0 / eta);
                    add(patch.position, reflected, coverage * f);
                    // The ray leaves about opposite its entry point.
                    let exit = 2.0 * self.centre - patch.position;
                    add(exit, through_sphere(-v, patch.normal, eta), coverage * (1.0 - f));
                }
            }
        }
    }
}

/// The direction a ray `d` leaves a sphere in, entering where the normal is `n` (`eta` the
/// ratio of the outside to the inside index); a total internal reflection stays along the
/// first refraction, which points about the same way.
fn through_sphere(d: Vec3, n: Vec3, eta: f32) -> Vec3 {
    let Some(t1) = crate::optics::refract(d, n, eta) else { return d };
    // On a unit sphere entered at n, the chord along t1 ends at n + t1 · (−2 n·t1).
    let exit_normal = (n - 2.0 * n.dot(t1) * t1).normalize_or(-n);
    crate::optics::refract(t1, -exit_normal, 1.0 / eta).unwrap_or(t1)
}

/// Adds `weight` to the face `dir` falls in and to faces within [`EDGE_MARGIN`] of it.
fn add_direction(dir: Vec3, weight: f32, faces: &mut [f32; 6]) {
    if !(weight > 0.0) || !dir.is_finite() {
        return;
    }
    let d = dir.normalize_or(Vec3::Z);
    let (a, b) = d.any_orthonormal_pair();
    let mut hit = [false; 6];
    hit[cubemap::face_uv(d).0] = true;
    for o in [a, -a, b, -b] {
        hit[cubemap::face_uv(d + EDGE_MARGIN * o).0] = true;
    }
    for (face, hit) in faces.iter_mut().zip(hit) {
        if hit {
            *face += weight;
        }
    }
}

/// A perspective camera's area at unit distance, and whether a bounding sphere is in its view.
pub(super) struct CameraView {
    pub eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_x: f32,
    tan_y: f32,
    pub area: f32,
}

impl CameraView {
    pub fn new(transform: &GlobalTransform, projection: &Projection, aspect: f32) -> Option<Self> {
        let Projection::Perspective(p) = projection else { return None };
        let tan_y = (p.fov * 0.5).tan();
        let tan_x = tan_y * aspect;
        Some(Self {
            eye: transform.translation(),
            forward: *transform.forward(),
            right: *transform.right(),
            up: *transform.up(),
            tan_x,
            tan_y,
            area: 4.0 * tan_x * tan_y,
        })
    }

    /// Whether a sphere may be in view (a cone test with the sphere's angular radius).
    pub fn sees(&self, centre: Vec3, radius: f32) -> bool {
        let d = centre - self.eye;
        let z = d.dot(self.forward);
        if z < -radius {
            return false;
        }
        let slack = radius * (1.0 + self.tan_x.max(self.tan_y));
        d.dot(self.right).abs() <= z.max(0.0) * self.tan_x + slack
            && d.dot(self.up).abs() <= z.max(0.0) * self.tan_y + slack
    }
}

/// Demand per probe and face, from the cameras and then from captures (see the module docs).
/// `probes` holds each probe's position, far plane and capture layers; `unknown` the probes no
/// sampler names (every face fully demanded).
pub(super) fn face_demand(
    cameras: &[CameraView],
    samplers: &[Sampler],
    probes: &HashMap<Entity, (Vec3, f32, RenderLayers)>,
) -> HashMap<Entity, [f32; 6]> {
    let probe_centre = |probe: Entity| probes.get(&probe).map_or(Vec3::ZERO, |p| p.0);
    let mut demand: HashMap<Entity, [f32; 6]> = HashMap::default();
    for s in samplers {
        let faces = demand.entry(s.probe).or_insert([0.0; 6]);
        for camera in cameras.iter().filter(|_| s.cameras) {
            if camera.sees(s.centre, s.radius) {
                s.add_demand(camera.eye, probe_centre(s.probe), camera.area, 1.0, faces);
            }
        }
    }
    // Captures as views: a sphere of directions has "area" 4π at unit distance.
    let mut seen_by_captures = demand.clone();
    for _ in 0..2 {
        let mut next: HashMap<Entity, [f32; 6]> = HashMap::default();
        for (&viewer, faces) in &seen_by_captures {
            let total: f32 = faces.iter().sum();
            let Some((eye, far, layers)) = probes.get(&viewer) else { continue };
            if !(total > 0.0) {
                continue;
            }
            for s in samplers.iter().filter(|s| s.probe != viewer && s.layers.intersects(layers)) {
                if s.centre.distance(*eye) - s.radius > *far {
                    continue;
                }
                let faces = next.entry(s.probe).or_insert([0.0; 6]);
                let centre = probe_centre(s.probe);
                s.add_distant_demand(
                    *eye,
                    centre,
                    4.0 * core::f32::consts::PI,
                    BOUNCE_SHARE * total.min(1.0),
                    faces,
                );
            }
        }
        for (probe, faces) in &next {
            let d = demand.entry(*probe).or_insert([0.0; 6]);
            for (d, f) in d.iter_mut().zip(faces) {
                *d += f;
            }
        }
        seen_by_captures = next;
    }
    demand
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Layers of the world directions +Z (towards the test cameras) and −Z (behind).
    fn front_back() -> (usize, usize) {
        (cubemap::face_uv(Vec3::Z).0, cubemap::face_uv(Vec3::NEG_Z).0)
    }

    fn sampler(ior: Option<f32>, patches: &Patches, parallax: bool) -> Sampler {
        let probe = Entity::from_raw_u32(1).unwrap();
        let s = ProbeSampler { probe, ior, parallax };
        Sampler::new(&s, &GlobalTransform::IDENTITY, None, patches, RenderLayers::default())
    }

    /// A mirror sphere's rim (normals beyond 67.5°) reflects the face behind it, its centre
    /// (normals within 22.5° of the view) the face in front: 1 − sin² 67.5° = sin² 22.5° =
    /// 14.6 % of the disc each, the four side faces 17.7 % each.
    #[test]
    fn a_mirror_sphere_samples_the_face_behind_it_with_its_rim() {
        let s = sampler(None, &sphere_patches(), false);
        let mut faces = [0.0; 6];
        s.add_demand(Vec3::new(0.0, 0.0, 50.0), Vec3::ZERO, 1.0, 1.0, &mut faces);
        let (front, back) = front_back();
        let side = faces.iter().enumerate().filter(|(f, _)| *f != front && *f != back).map(|(_, d)| *d);
        let side = side.fold(f32::INFINITY, f32::min);
        assert!(faces[back] > 0.0 && faces[front] > 0.0, "{faces:?}");
        // Binned normals and the edge margin make it approximate: within a factor 2.5.
        assert!(faces[back] / faces[front] > 0.4 && faces[back] / faces[front] < 2.5, "{faces:?}");
        assert!(side > faces[front].min(faces[back]), "{faces:?}");
    }

    #[test]
    fn a_flat_mirror_never_samples_the_face_behind_it() {
        let plane = Mesh::from(Plane3d::new(Vec3::Z, Vec2::ONE));
        let s = sampler(None, &mesh_patches(&plane).unwrap(), false);
        let mut faces = [0.0; 6];
        s.add_demand(Vec3::new(0.3, 0.2, 5.0), Vec3::ZERO, 1.0, 1.0, &mut faces);
        let (front, back) = front_back();
        assert_eq!(faces[back], 0.0, "{faces:?}");
        assert!(faces[front] > 0.0, "{faces:?}");
    }

    /// A search starts at the surface: seen from the probe at the centre of a wide mirror,
    /// rays from its edges are read in the faces along the mirror too, never behind it.
    #[test]
    fn searched_lookups_read_the_faces_between_surface_and_ray() {
        let patches = mesh_patches(&Mesh::from(Plane3d::new(Vec3::Z, Vec2::splat(2.0)))).unwrap();
        let (front, back) = front_back();
        let demand = |parallax| {
            let mut faces = [0.0; 6];
            sampler(None, &patches, parallax).add_demand(
                Vec3::new(0.0, 0.0, 8.0),
                Vec3::ZERO,
                1.0,
                1.0,
                &mut faces,
            );
            faces
        };
        let (direct, searched) = (demand(false), demand(true));
        let side = cubemap::face_uv(Vec3::X).0;
        assert_eq!(direct[side], 0.0, "{direct:?}");
        assert!(searched[side] > 0.0 && searched[front] > 0.0, "{searched:?}");
        assert_eq!(searched[back], 0.0, "{searched:?}");
    }

    #[test]
    fn glass_samples_the_face_behind_it() {
        let s = sampler(Some(1.5), &sphere_patches(), false);
        let mut faces = [0.0; 6];
        s.add_demand(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, 1.0, 1.0, &mut faces);
        let (front, back) = front_back();
        assert!(faces[back] > faces[front], "{faces:?}");
    }

    #[test]
    fn cameras_see_what_is_in_front() {
        let t = GlobalTransform::from(Transform::from_xyz(0.0, 0.0, 5.0).looking_at(Vec3::ZERO, Vec3::Y));
        let view = CameraView::new(&t, &Projection::Perspective(default()), 1.0).unwrap();
        assert!(view.sees(Vec3::ZERO, 0.5));
        assert!(!view.sees(Vec3::new(0.0, 0.0, 10.0), 0.5));
        assert!(!view.sees(Vec3::new(20.0, 0.0, 0.0), 0.5));
    }
}

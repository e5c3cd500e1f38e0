//! Layered exit maps: where a ray travelling inside an arbitrary mesh leaves it, the CPU twin
//! of `exit_map_exit` in `optics/exit.wgsl`.
//!
//! A layered distance map (Umenhoffer, Patow and Szirmay-Kalos, "Robust Multiple Specular
//! Reflections and Refractions", GPU Gems 3 ch. 17, 2007): seen from the centre of the mesh's
//! bounding box, each texel of a cube map keeps *every* surface its direction crosses, up to
//! [`LAYERS`], not only the nearest. A crossing is stored as a signed distance from the centre
//! (positive where the surface is left, its outward normal along the direction; negative where
//! it is entered) with its outward normal. That classifies any point: `p` is inside when the
//! last crossing nearer than `|p|` along its direction is an entry (or, with none nearer, when
//! the first one is an exit). So an ear behind a head, which the nearest surface alone hides,
//! is inside where it should be.
//!
//! A ray leaving from a point on the surface marches [`MARCH_STEPS`] equal steps to where it
//! leaves the map's bounding sphere, stops at the first point outside, halves that bracket
//! [`BISECTIONS`] times, and puts the exit on the crossing the bracket has passed (of the
//! crossings that bound either end's interval, the one nearest in distance): on the sphere of
//! that crossing's distance, which is exact where the surface faces the centre, with that
//! crossing's normal. It breaks on parts thinner than a
//! step (a ray that crosses one between two samples does not see it) and where a direction
//! crosses the surface more than [`LAYERS`] times (the first `LAYERS − 1` crossings and the
//! last are kept).
//!
//! The map is built on the CPU from the mesh's triangles (one ray per texel from the centre,
//! through a bounding volume hierarchy), once per mesh; it holds in the mesh's local space,
//! however the object later moves, turns or scales.

use bevy::math::{Vec3, Vec3A};

use crate::cubemap::{BACKGROUND_DISTANCE, face_direction, face_uv, is_background};

use super::exit::Interior;

/// Crossings kept per texel.
pub const LAYERS: usize = 4;

/// Equal steps of the march from the ray's origin to the map's bounding sphere.
pub const MARCH_STEPS: u32 = 16;

/// Halvings of the bracket the march ends in.
pub const BISECTIONS: u32 = 4;

/// One crossing of a texel's direction with the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    /// Distance from the centre: positive where the surface is left, negative where it is
    /// entered; [`BACKGROUND_DISTANCE`] for an unused layer.
    pub distance: f32,
    /// Outward unit normal there (the mesh's interpolated vertex normal where it has one).
    pub normal: Vec3,
}

impl Crossing {
    const NONE: Crossing = Crossing { distance: BACKGROUND_DISTANCE, normal: Vec3::ZERO };
}

/// A mesh's layered distance-and-normal cube map, in its local space.
#[derive(Clone, Debug)]
pub struct LayeredExitMap {
    /// Texels per face edge.
    pub resolution: u32,
    /// Centre of the mesh's bounding box, where the map is seen from.
    pub centre: Vec3,
    /// Radius of the sphere around `centre` that holds the mesh (its farthest vertex, plus
    /// 2⁻⁹ for the half-float rounding of stored distances).
    pub radius: f32,
    /// Per texel (face, row, column in [`face_uv`] order): its crossings, nearest first.
    pub texels: Vec<[Crossing; LAYERS]>,
}

impl LayeredExitMap {
    /// The map of the triangle mesh `triangles` (indices into `positions`), with per-vertex
    /// `normals` if it has them; `None` for a mesh with no area or non-finite positions.
    pub fn build(
        positions: &[Vec3],
        normals: Option<&[Vec3]>,
        triangles: &[[u32; 3]],
        resolution: u32,
    ) -> Option<Self> {
        let tris: Vec<Triangle> =
            triangles.iter().filter_map(|t| Triangle::new(positions, normals, *t)).collect();
        let first = tris.first()?;
        let (lo, hi) = tris.iter().fold((first.p[0], first.p[0]), |(lo, hi), t| {
            t.p.iter().fold((lo, hi), |(lo, hi), p| (lo.min(*p), hi.max(*p)))
        });
        if !(lo.is_finite() && hi.is_finite()) || resolution == 0 {
            return None;
        }
        let centre = (lo + hi) / 2.0;
        // A little beyond the farthest vertex: the shader reads distances as half floats,
        // which round by up to 2⁻¹¹, and its march must end outside every stored crossing.
        let farthest = tris.iter().flat_map(|t| t.p).fold(0.0f32, |r, p| r.max(p.distance(centre)));
        let radius = farthest.max(1e-6) * (1.0 + 1.0 / 512.0);
        let bvh = Bvh::new(tris);
        let n = resolution as usize;
        let mut texels = Vec::with_capacity(6 * n * n);
        let mut hits = Vec::new();
        for face in 0..6 {
            for y in 0..n {
                for x in 0..n {
                    let u = (x as f32 + 0.5) / n as f32;
                    let v = (y as f32 + 0.5) / n as f32;
                    let dir = face_direction(face, u, v).normalize();
                    hits.clear();
                    bvh.crossings(centre, dir, &mut hits);
                    texels.push(keep_layers(&mut hits, 1e-5 * radius));
                }
            }
        }
        Some(Self { resolution, centre, radius, texels })
    }

    /// The texel index of local direction `dir` (from the centre).
    pub fn texel(&self, dir: Vec3) -> usize {
        let (face, u, v) = face_uv(dir);
        let n = self.resolution as usize;
        // `as` saturates (and maps NaN to 0), as the shader clamps.
        let x = ((u * n as f32).floor() as usize).min(n - 1);
        let y = ((v * n as f32).floor() as usize).min(n - 1);
        (face * n + y) * n + x
    }

    /// How many crossings of the texel of `p` (relative to the centre) lie nearer than `|p|`,
    /// and whether `p` is inside.
    fn classify(&self, p: Vec3) -> (usize, bool) {
        let r = p.length();
        let layers = &self.texels[self.texel(p)];
        let nearer = layers.iter().filter(|c| c.distance.abs() < r).count();
        // With none nearer, inside if the first crossing is left (none at all: outside, as from
        // a centre outside a closed mesh).
        let inside = if nearer == 0 {
            layers[0].distance >= 0.0 && !is_background(layers[0].distance)
        } else {
            layers[nearer - 1].distance < 0.0
        };
        (nearer, inside)
    }

    /// Whether local point `p` is inside the mesh, as the map sees it.
    pub fn contains(&self, p: Vec3) -> bool {
        self.classify(p - self.centre).1
    }
}

impl Interior for LayeredExitMap {
    /// The march, bisection and exit sphere of the module docs, in the mesh's local space.
    fn exit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        let o = origin - self.centre;
        let b = o.dot(dir);
        let disc = b * b - o.length_squared() + self.radius * self.radius;
        if !(disc >= 0.0) {
            return None;
        }
        let t_max = -b + disc.sqrt();
        if !(t_max > 0.0) {
            return None;
        }
        let step = t_max / MARCH_STEPS as f32;
        let (mut lo, mut hi) = (0.0, f32::NAN);
        for i in 1..=MARCH_STEPS {
            let t = step * i as f32;
            if !self.classify(o + t * dir).1 {
                hi = t;
                break;
            }
            lo = t;
        }
        if hi.is_nan() {
            return None;
        }
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if self.classify(o + mid * dir).1 { lo = mid } else { hi = mid }
        }
        // The crossing passed: of those that bound the interval of either end of the bracket
        // (the last nearer than it and the first beyond, in its texel), the one nearest the
        // exit's distance from the centre. Both ends count because a ray can leave through a
        // surface the centre sees edge-on, where the texel changes and no stored distance is
        // crossed at the outer end.
        let (p_lo, p_hi) = (o + lo * dir, o + hi * dir);
        let r = 0.5 * (p_lo.length() + p_hi.length());
        let mut best: Option<(f32, Crossing)> = None;
        for p in [p_hi, p_lo] {
            let (nearer, _) = self.classify(p);
            let layers = &self.texels[self.texel(p)];
            for k in [nearer.wrapping_sub(1), nearer] {
                let Some(c) = layers.get(k).filter(|c| !is_background(c.distance.abs())) else { continue };
                let miss = (c.distance.abs() - r).abs();
                if best.is_none_or(|(b, _)| miss < b) {
                    best = Some((miss, *c));
                }
            }
        }
        let Some((_, crossing)) = best else {
            // None there (the centre itself is outside along this direction).
            return Some((hi, p_hi.normalize_or(dir)));
        };
        // Where the ray meets the sphere of the crossing's distance, on the way it is going
        // (away from the centre or towards it).
        let rho = crossing.distance.abs();
        let disc = b * b - o.length_squared() + rho * rho;
        let inward = p_hi.dot(dir) < 0.0;
        let root = if inward { -b - disc.max(0.0).sqrt() } else { -b + disc.max(0.0).sqrt() };
        let t = if disc >= 0.0 { root.clamp(lo, hi) } else { hi };
        Some((t, crossing.normal))
    }

    /// Exits after an internal reflection are read by direction.
    fn searches_later_exits(&self) -> bool {
        false
    }

    /// One more exit would be a march: the light still inside sees the environment's mean.
    fn analytic(&self) -> bool {
        false
    }
}

/// Sorts `hits` (distance, outward normal, leaving) and keeps the first `LAYERS − 1` crossings
/// and the last (so that a direction with too many still ends outside). Two crossings closer
/// than `merge` are one: of the same kind (a ray through an edge hits both triangles), the
/// first counts; of opposite kinds (a ray that grazes a silhouette edge enters and leaves at
/// once, in either order), neither does.
fn keep_layers(hits: &mut Vec<(f32, Vec3, bool)>, merge: f32) -> [Crossing; LAYERS] {
    hits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut merged: Vec<(f32, Vec3, bool)> = Vec::with_capacity(hits.len());
    for hit in hits.drain(..) {
        match merged.last() {
            Some(last) if hit.0 - last.0 < merge => {
                if last.2 != hit.2 {
                    merged.pop();
                }
            }
            _ => merged.push(hit),
        }
    }
    *hits = merged;
    let mut out = [Crossing::NONE; LAYERS];
    let kept = hits.len().min(LAYERS);
    for (slot, hit) in out.iter_mut().zip(hits.iter().take(kept - kept.min(1))) {
        *slot = Crossing { distance: if hit.2 { hit.0 } else { -hit.0 }, normal: hit.1 };
    }
    if let Some(last) = hits.last() {
        out[kept - 1] = Crossing { distance: if last.2 { last.0 } else { -last.0 }, normal: last.1 };
    }
    out
}

#[derive(Clone, Copy, Debug)]
struct Triangle {
    p: [Vec3; 3],
    /// Vertex normals, oriented as the winding's normal where they disagree with it (zero:
    /// none, the face normal is used).
    n: [Vec3; 3],
    /// Sign that turns the winding's normal outward (the side the vertex normals face).
    side: f32,
}

impl Triangle {
    fn new(positions: &[Vec3], normals: Option<&[Vec3]>, idx: [u32; 3]) -> Option<Self> {
        let p = idx.map(|i| positions.get(i as usize).copied());
        let p = [p[0]?, p[1]?, p[2]?];
        let face = (p[1] - p[0]).cross(p[2] - p[0]);
        if !(face.length_squared() > 0.0) {
            return None;
        }
        let n = normals
            .and_then(|ns| {
                let n = idx.map(|i| ns.get(i as usize).copied().unwrap_or(Vec3::ZERO));
                n.iter().all(|n| n.is_finite() && n.length_squared() > 0.0).then_some(n)
            })
            .unwrap_or([Vec3::ZERO; 3]);
        let side = if (n[0] + n[1] + n[2]).dot(face) < 0.0 { -1.0 } else { 1.0 };
        Some(Self { p, n, side })
    }

    /// Möller–Trumbore, both faces: distance, outward normal and whether the ray leaves here.
    fn hit(&self, o: Vec3, d: Vec3) -> Option<(f32, Vec3, bool)> {
        let (e1, e2) = (self.p[1] - self.p[0], self.p[2] - self.p[0]);
        let h = d.cross(e2);
        let det = e1.dot(h);
        if det.abs() < 1e-20 {
            return None;
        }
        let s = o - self.p[0];
        let u = s.dot(h) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        if !(u >= 0.0 && v >= 0.0 && u + v <= 1.0) {
            return None;
        }
        let t = e2.dot(q) / det;
        if !(t > 0.0) {
            return None;
        }
        let geometric = self.side * e1.cross(e2).normalize();
        let smooth = (1.0 - u - v) * self.n[0] + u * self.n[1] + v * self.n[2];
        let normal = if smooth.dot(geometric) > 0.0 { smooth.normalize() } else { geometric };
        Some((t, normal, geometric.dot(d) > 0.0))
    }

    fn bounds(&self) -> (Vec3A, Vec3A) {
        let p = self.p.map(Vec3A::from);
        (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
    }
}

/// A bounding volume hierarchy over triangles (median splits), to find every crossing of a ray.
struct Bvh {
    tris: Vec<Triangle>,
    nodes: Vec<Node>,
}

struct Node {
    lo: Vec3A,
    hi: Vec3A,
    /// Leaf: triangles `start..start + count`; inner (`count == 0`): children `start`, `start + 1`.
    start: usize,
    count: usize,
}

impl Bvh {
    fn new(mut tris: Vec<Triangle>) -> Self {
        let mut nodes = Vec::with_capacity(tris.len());
        nodes.push(Node { lo: Vec3A::ZERO, hi: Vec3A::ZERO, start: 0, count: tris.len() });
        let mut todo = vec![0];
        while let Some(i) = todo.pop() {
            let (start, count) = (nodes[i].start, nodes[i].count);
            let slice = &mut tris[start..start + count];
            let (lo, hi) =
                slice.iter().map(Triangle::bounds).fold(
                    (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)),
                    |(lo, hi), (a, b)| (lo.min(a), hi.max(b)),
                );
            (nodes[i].lo, nodes[i].hi) = (lo, hi);
            if count <= 4 {
                continue;
            }
            let e = hi - lo;
            let axis = if e.x >= e.y && e.x >= e.z {
                0
            } else if e.y >= e.z {
                1
            } else {
                2
            };
            let key = |t: &Triangle| t.p[0][axis] + t.p[1][axis] + t.p[2][axis];
            slice.select_nth_unstable_by(count / 2, |a, b| key(a).total_cmp(&key(b)));
            let child = nodes.len();
            nodes.push(Node { lo, hi, start, count: count / 2 });
            nodes.push(Node { lo, hi, start: start + count / 2, count: count - count / 2 });
            (nodes[i].start, nodes[i].count) = (child, 0);
            todo.extend([child, child + 1]);
        }
        Self { tris, nodes }
    }

    /// Every crossing of the ray from `o` along `d` (t > 0).
    fn crossings(&self, o: Vec3, d: Vec3, out: &mut Vec<(f32, Vec3, bool)>) {
        let (oa, inv) = (Vec3A::from(o), Vec3A::ONE / Vec3A::from(d));
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i];
            let (a, b) = ((node.lo - oa) * inv, (node.hi - oa) * inv);
            let (near, far) = (a.min(b).max_element(), a.max(b).min_element());
            // NaN (a zero direction component on a slab's plane) keeps the node.
            if near > far || far < 0.0 {
                continue;
            }
            if node.count == 0 {
                stack.extend([node.start, node.start + 1]);
            } else {
                out.extend(self.tris[node.start..node.start + node.count].iter().filter_map(|t| t.hit(o, d)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::exit::SphereInterior;
    use bevy::mesh::{Indices, Mesh, VertexAttributeValues};
    use bevy::prelude::{Cuboid, MeshBuilder, Meshable, Sphere, Torus};

    fn map_of(mesh: &Mesh, resolution: u32) -> LayeredExitMap {
        let attr = |name| match mesh.attribute(name) {
            Some(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect::<Vec<_>>(),
            _ => unreachable!(),
        };
        let tris: Vec<[u32; 3]> = match mesh.indices() {
            Some(Indices::U32(i)) => i.chunks(3).map(|c| [c[0], c[1], c[2]]).collect(),
            Some(Indices::U16(i)) => i.chunks(3).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32]).collect(),
            None => unreachable!(),
        };
        let normals = attr(Mesh::ATTRIBUTE_NORMAL);
        LayeredExitMap::build(&attr(Mesh::ATTRIBUTE_POSITION), Some(&normals), &tris, resolution).unwrap()
    }

    /// Inside a sphere mesh the map's exits are the sphere's, to within its facets.
    #[test]
    fn a_sphere_mesh_exits_where_the_sphere_does() {
        let map = map_of(&Sphere::new(0.5).mesh().uv(64, 32), 64);
        assert!(map.centre.length() < 1e-5 && (map.radius - 0.5).abs() < 2e-3, "{map:?}");
        let sphere = SphereInterior { centre: Vec3::ZERO, radius: 0.5 };
        for (o, d) in [
            (Vec3::ZERO, Vec3::X),
            (Vec3::new(0.1, -0.2, 0.05), Vec3::new(0.3, 1.0, -0.4).normalize()),
            // From a point on the surface, inwards (as after an entry), and near grazing.
            (Vec3::new(0.0, 0.0, 0.499), Vec3::new(0.2, 0.1, -1.0).normalize()),
            (Vec3::new(0.0, 0.0, 0.499), Vec3::new(1.0, 0.0, -0.15).normalize()),
        ] {
            let (t, n) = map.exit(o, d).unwrap();
            let (t_ref, n_ref) = sphere.exit(o, d).unwrap();
            assert!((t - t_ref).abs() < 0.01, "{o} {d}: t {t} vs {t_ref}");
            assert!(n.dot(n_ref) > 0.999, "{o} {d}: normal {n} vs {n_ref}");
        }
    }

    /// Light leaving a mesh after an internal reflection is read by direction (throughput 0
    /// to the lookup), however much it carries; its first exit is searched as any ray. A
    /// diamond-index cube mesh traps light by total internal reflection, so its later exits
    /// carry more than the search's threshold.
    #[test]
    fn later_exits_of_a_mesh_are_read_by_direction() {
        use crate::optics::FresnelModel;
        use crate::optics::exit::InnerPath;
        use crate::optics::lookup::SEARCH_MIN_THROUGHPUT;
        use std::cell::RefCell;
        let map = map_of(&Cuboid::new(1.0, 1.0, 1.0).mesh().build(), 64);
        let path = InnerPath {
            ior: 2.42,
            fresnel: FresnelModel::Exact,
            bounces: 3,
            absorption: Vec3::ZERO,
            entered: true,
            environment_mean: Vec3::ONE,
        };
        // The throughput each lookup of one path through `interior` is given.
        let throughputs = |interior: &dyn Interior| {
            let seen = RefCell::new(Vec::new());
            let dir = Vec3::new(0.3, -1.0, 0.2).normalize();
            path.radiance(interior, Vec3::new(0.1, 0.499, 0.0), dir, 1.0, &|_, _, throughput| {
                seen.borrow_mut().push(throughput);
                Vec3::ONE
            });
            seen.into_inner()
        };
        let seen = throughputs(&map);
        assert!(seen.len() >= 2 && seen[0] >= SEARCH_MIN_THROUGHPUT, "{seen:?}");
        assert!(seen[1..].iter().all(|&t| t == 0.0), "{seen:?}");
        // The same path through the analytic box searches what carries enough.
        let cube = crate::optics::exit::BoxInterior {
            centre: Vec3::ZERO,
            half: Vec3::splat(0.5),
            rotation: bevy::math::Quat::IDENTITY,
        };
        let searched = throughputs(&cube);
        assert!(searched[1..].iter().any(|&t| t >= SEARCH_MIN_THROUGHPUT), "{searched:?}");
    }

    /// A torus seen from its centre (in its hole) is entered, then left: every direction in
    /// its plane crosses twice, and the ray across the tube leaves on the tube's far side,
    /// which the nearest-surface map got wrong.
    #[test]
    fn the_tube_of_a_torus_is_inside() {
        // Tube radius 0.1 around a ring of radius 0.4 in the XZ plane.
        let map = map_of(&Torus::new(0.3, 0.5).mesh().minor_resolution(32).major_resolution(96).build(), 128);
        assert!(!map.contains(Vec3::ZERO));
        assert!(map.contains(Vec3::new(0.4, 0.0, 0.0)) && map.contains(Vec3::new(0.0, 0.05, -0.4)));
        assert!(!map.contains(Vec3::new(0.4, 0.15, 0.0)) && !map.contains(Vec3::new(0.55, 0.0, 0.0)));
        // Straight up through the tube from its bottom: leaves at its top, y ≈ 0.1.
        let (t, n) = map.exit(Vec3::new(0.4, -0.099, 0.0), Vec3::Y).unwrap();
        assert!((t - 0.199).abs() < 0.01 && n.dot(Vec3::Y) > 0.95, "t {t}, normal {n}");
        // Across the tube, outwards, from its inner side: leaves at x ≈ 0.5.
        let (t, n) = map.exit(Vec3::new(0.301, 0.0, 0.0), Vec3::X).unwrap();
        assert!((t - 0.199).abs() < 0.01 && n.dot(Vec3::X) > 0.95, "t {t}, normal {n}");
    }

    /// Two boxes, one behind the other as the centre sees them: the far one is inside, and a
    /// ray through it leaves at its far wall.
    #[test]
    fn a_part_hidden_from_the_centre_is_inside() {
        let mut mesh = Cuboid::new(1.0, 1.0, 1.0).mesh().build();
        // A second box, 0.2 thick, from x = 0.7 to 0.9 (the map's centre is between them).
        let mut second = Cuboid::new(0.2, 0.6, 0.6).mesh().build();
        second.translate_by(Vec3::new(0.8, 0.0, 0.0));
        mesh.merge(&second).unwrap();
        let map = map_of(&mesh, 128);
        let c = map.centre;
        assert!(map.contains(c + Vec3::new(-0.2, 0.0, 0.0)) && map.contains(Vec3::new(0.8, 0.1, 0.0)));
        assert!(!map.contains(Vec3::new(0.6, 0.0, 0.0)));
        let (t, n) = map.exit(Vec3::new(0.701, 0.05, 0.1), Vec3::X).unwrap();
        assert!((t - 0.199).abs() < 0.01 && n.dot(Vec3::X) > 0.99, "t {t}, normal {n}");
    }

    #[test]
    fn degenerate_meshes_give_no_map() {
        assert!(LayeredExitMap::build(&[Vec3::ZERO; 3], None, &[[0, 1, 2]], 8).is_none());
        assert!(LayeredExitMap::build(&[Vec3::ZERO, Vec3::X, Vec3::NAN], None, &[[0, 1, 2]], 8).is_none());
        assert!(LayeredExitMap::build(&[Vec3::ZERO, Vec3::X, Vec3::Y], None, &[[0, 1, 5]], 8).is_none());
        let flat = LayeredExitMap::build(&[Vec3::ZERO, Vec3::X, Vec3::Y], None, &[[0, 1, 2]], 8).unwrap();
        // A ray from inside its bounding sphere: an answer or none, never a NaN.
        for d in [Vec3::X, Vec3::Z, -Vec3::Z] {
            if let Some((t, n)) = flat.exit(flat.centre, d) {
                assert!(t.is_finite() && n.is_finite());
            }
        }
    }
}

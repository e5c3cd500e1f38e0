//! The exit surface: light refracted into an object leaves it again, the CPU twin of
//! `optics/exit.wgsl`.
//!
//! The seed report refracted only the entering surface. With an [`ExitSurface`], the ray
//! refracted at the entry point is followed inside: it meets the exit surface, where Fresnel
//! splits it into a transmitted part, which leaves (and looks up the environment from the exit
//! point), and a reflected part, which stays inside for the next exit, up to
//! [`internal_bounces`](crate::RefractiveMaterial::internal_bounces) more times. Beyond the
//! critical angle everything is reflected (total internal reflection). Light keeps
//! `exp(−σ·ℓ)` along each inner segment of length `ℓ` (Beer–Lambert). Light that came in from
//! outside leaves again (run its path backwards), so what is still inside after the last
//! bounce leaves: through one more exit of a sphere or box (all of it, refracted there, read
//! by direction), and from a mesh in no particular direction, seeing the environment's mean
//! ([`InnerPath::environment_mean`]; one more exit would cost a march, and light trapped in a
//! mesh's thin parts turns at every bounce). It is placed approximately, never lost, never
//! created (the weights of the rays that leave sum to at most one). With the eye inside a path can be trapped for good, and
//! that rest is dropped.
//!
//! Exit models, from the cheapest:
//! - [`ExitSurface::None`]: one interface (the refracted ray looks up the environment from the
//!   entry point), the seed report's model;
//! - [`ExitSurface::Sphere`], [`ExitSurface::Box`]: analytic proxies in the mesh's local space,
//!   exact for spheres and boxes, the cheapest model for near-convex meshes;
//! - [`ExitSurface::Mesh`]: the object's own layered distance-and-normal cube map
//!   ([`super::exit_map`]: every surface each direction from its centre crosses, as in
//!   Umenhoffer et al., GPU Gems 3 ch. 17, 2007), built once in its local space from its
//!   triangles. It sees concavities and parts hidden from the centre (an ear behind a head);
//!   parts thinner than a march step and directions that cross the surface more than four
//!   times are where it breaks;
//! - [`ExitSurface::Auto`]: the plugin picks one of those from the entity's mesh.

use bevy::math::{Quat, Vec3};

use super::{FresnelModel, fresnel, reflect, refract};

/// How light refracted into an object leaves it.
#[derive(Clone, Copy, Debug, Default, PartialEq, bevy::reflect::Reflect)]
pub enum ExitSurface {
    /// Only the entering surface refracts.
    None,
    /// A sphere in the mesh's local space.
    Sphere {
        /// Centre (local).
        centre: Vec3,
        /// Radius (local units).
        radius: f32,
    },
    /// An axis-aligned box in the mesh's local space.
    Box {
        /// Centre (local).
        centre: Vec3,
        /// Half the size along each local axis.
        half_extents: Vec3,
    },
    /// The mesh itself, through its layered distance-and-normal cube map (every surface each
    /// direction from the mesh's centre crosses).
    Mesh,
    /// Chosen by the plugin from the entity's mesh ([`resolve`](Self::resolve)): a sphere if
    /// every vertex lies on the sphere that touches its bounding cube, a box if every vertex
    /// is a corner of its bounding box, else the mesh.
    #[default]
    Auto,
}

impl ExitSurface {
    /// The model [`Auto`](Self::Auto) picks for a mesh with these vertex positions (local
    /// space): a sphere if every vertex lies within 1 % of the sphere around its bounding box's
    /// centre that touches the box (and the box is a cube), a box if every vertex is a corner
    /// of its bounding box, else the mesh. Other models are returned as they are.
    pub fn resolve(self, positions: &[Vec3]) -> ExitSurface {
        if self != ExitSurface::Auto {
            return self;
        }
        let Some(first) = positions.first() else { return ExitSurface::None };
        let (lo, hi) = positions.iter().fold((*first, *first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let (centre, half) = ((lo + hi) / 2.0, (hi - lo) / 2.0);
        let radius = half.max_element();
        if radius <= 0.0 || !half.is_finite() {
            return ExitSurface::None;
        }
        let tolerance = 0.01 * radius;
        if half.min_element() <= tolerance {
            // No inside (a plane, a sheet): one interface.
            return ExitSurface::None;
        }
        let cube = half.max_element() - half.min_element() <= tolerance;
        if cube && positions.iter().all(|p| (p.distance(centre) - radius).abs() <= tolerance) {
            return ExitSurface::Sphere { centre, radius };
        }
        if positions.iter().all(|p| ((*p - centre).abs() - half).abs().max_element() <= tolerance) {
            return ExitSurface::Box { centre, half_extents: half };
        }
        ExitSurface::Mesh
    }

    /// The model, or [`Auto`](Self::Auto) and a message where a sphere's or box's centre is
    /// not finite or its size not finite and positive (a shape with no inside: the shader's
    /// exit would be NaN or never found).
    pub fn sanitized(self) -> (Self, Option<String>) {
        let ok = match self {
            ExitSurface::Sphere { centre, radius } => {
                centre.is_finite() && radius.is_finite() && radius > 0.0
            }
            ExitSurface::Box { centre, half_extents } => {
                centre.is_finite() && half_extents.is_finite() && half_extents.min_element() > 0.0
            }
            _ => true,
        };
        if ok {
            return (self, None);
        }
        (ExitSurface::Auto, Some(format!("exit {self:?} has no finite inside; using Auto")))
    }

    /// The model's index in the shader (`PRISM_EXIT`): 0 none, 1 sphere, 2 box, 3 mesh.
    pub fn shader_index(self) -> u32 {
        match self {
            ExitSurface::None | ExitSurface::Auto => 0,
            ExitSurface::Sphere { .. } => 1,
            ExitSurface::Box { .. } => 2,
            ExitSurface::Mesh => 3,
        }
    }
}

/// A closed shape a ray can leave: where and through which outward normal.
pub trait Interior {
    /// Distance along `dir` (unit) from `origin` (inside) to where the ray leaves, and the
    /// outward unit normal there; `None` if it never leaves (origin outside, degenerate shape).
    fn exit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)>;

    /// Distance along `dir` (unit) from `origin` (outside) to where the ray enters, and the
    /// outward unit normal there; `None` if it misses, starts inside, or the shape has no
    /// closed-form entry (what [`super::neighbour`] traces through).
    fn entry(&self, _origin: Vec3, _dir: Vec3) -> Option<(f32, Vec3)> {
        None
    }

    /// Whether a ray's exits after an internal reflection search the environment (by
    /// [`SEARCH_MIN_THROUGHPUT`](super::lookup::SEARCH_MIN_THROUGHPUT), as any ray), or read it
    /// by direction: a mesh's exit map places those exits approximately (its march and
    /// layers), and on the accuracy chart a search from there bought no accuracy while it
    /// cost a sizeable share of a mesh's shading.
    fn searches_later_exits(&self) -> bool {
        true
    }

    /// Whether an exit is computed in closed form (spheres, boxes: no search). Then the light
    /// still inside after the last bounce leaves through one more exit; otherwise it sees the
    /// environment's mean (see [`InnerPath::radiance`]).
    fn analytic(&self) -> bool {
        true
    }
}

/// A sphere in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereInterior {
    /// Centre.
    pub centre: Vec3,
    /// Radius.
    pub radius: f32,
}

impl SphereInterior {
    /// The line's two crossings `−b ∓ √disc` as `(oc, b, √disc)`, with `oc` the origin
    /// relative to the centre; `None` if it misses or the sphere is degenerate.
    fn crossings(&self, origin: Vec3, dir: Vec3) -> Option<(Vec3, f32, f32)> {
        let oc = origin - self.centre;
        let b = oc.dot(dir);
        let disc = b * b - oc.length_squared() + self.radius * self.radius;
        (disc >= 0.0 && self.radius > 0.0).then(|| (oc, b, disc.sqrt()))
    }
}

impl Interior for SphereInterior {
    fn exit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        let (oc, b, root) = self.crossings(origin, dir)?;
        let t = (-b + root).max(0.0);
        let normal = (oc + t * dir) / self.radius;
        Some((t, normal.normalize_or(dir)))
    }

    fn entry(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        let (oc, b, root) = self.crossings(origin, dir)?;
        let t = -b - root;
        (t > 0.0).then(|| (t, ((oc + t * dir) / self.radius).normalize_or(-dir)))
    }
}

/// A box turned by `rotation`, in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxInterior {
    /// Centre.
    pub centre: Vec3,
    /// Orientation.
    pub rotation: Quat,
    /// Half extents along the box's own axes.
    pub half: Vec3,
}

impl Interior for BoxInterior {
    fn exit(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        let inv = self.rotation.inverse();
        let (o, d) = (inv * (origin - self.centre), inv * dir);
        // The nearest of the three far slab planes.
        let mut best = (f32::INFINITY, Vec3::ZERO);
        for axis in 0..3 {
            if d[axis].abs() < 1e-12 {
                continue;
            }
            let wall = self.half[axis] * d[axis].signum();
            let t = (wall - o[axis]) / d[axis];
            if t < best.0 {
                let mut n = Vec3::ZERO;
                n[axis] = d[axis].signum();
                best = (t, n);
            }
        }
        (best.0.is_finite() && self.half.min_element() > 0.0)
            .then(|| (best.0.max(0.0), self.rotation * best.1))
    }

    fn entry(&self, origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        let inv = self.rotation.inverse();
        let (o, d) = (inv * (origin - self.centre), inv * dir);
        // The farthest of the three near slab planes, if before the nearest far one.
        let (mut near, mut far) = ((f32::NEG_INFINITY, Vec3::ZERO), f32::INFINITY);
        for axis in 0..3 {
            if d[axis].abs() < 1e-12 {
                if o[axis].abs() > self.half[axis] {
                    return None;
                }
                continue;
            }
            let t_near = (-self.half[axis] * d[axis].signum() - o[axis]) / d[axis];
            let t_far = (self.half[axis] * d[axis].signum() - o[axis]) / d[axis];
            if t_near > near.0 {
                let mut n = Vec3::ZERO;
                n[axis] = -d[axis].signum();
                near = (t_near, n);
            }
            far = far.min(t_far);
        }
        (near.0 > 0.0 && near.0 <= far && self.half.min_element() > 0.0)
            .then(|| (near.0, self.rotation * near.1))
    }
}

/// What follows a ray inside a medium of index `ior` (outside: 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InnerPath {
    /// Index of refraction of the medium.
    pub ior: f32,
    /// Fresnel formula at the exit.
    pub fresnel: FresnelModel,
    /// Internal reflections followed after the first exit.
    pub bounces: u32,
    /// Absorption coefficient per unit length, per channel.
    pub absorption: Vec3,
    /// Whether the light came in from outside (the eye is outside). Then what is still inside
    /// after the last bounce leaves along its ray: light that entered leaves again (run the
    /// path backwards), only where is approximate. A path from an eye inside can be trapped for
    /// good (total internal reflection between parallel faces), and its rest is dropped.
    pub entered: bool,
    /// The environment's mean radiance over all directions: what the light still inside a
    /// mesh (an interior that is not [`analytic`](Interior::analytic)) after the last bounce
    /// sees as it leaves. Such light is mostly trapped by total internal reflection in thin
    /// parts, turning at every bounce, so it leaves in no particular direction; one ray along
    /// its inner direction would pick one arbitrary texel of the environment.
    pub environment_mean: Vec3,
}

impl InnerPath {
    /// The radiance that leaves `interior` for a ray travelling inside it from `origin` along
    /// unit `dir` that carries `throughput` of the pixel's light, `env(origin, direction,
    /// throughput)` giving what a ray leaving the object sees (see
    /// [`SurfaceOptics::shade_through`](super::SurfaceOptics::shade_through)). With
    /// [`entered`](Self::entered), the light still inside after the last bounce leaves: looked
    /// up with throughput 0 (by direction) where it leaves through one more exit if the
    /// interior is [`analytic`](Interior::analytic), else as
    /// [`environment_mean`](Self::environment_mean).
    pub fn radiance(
        &self,
        interior: &dyn Interior,
        origin: Vec3,
        dir: Vec3,
        throughput: f32,
        env: &dyn Fn(Vec3, Vec3, f32) -> Vec3,
    ) -> Vec3 {
        let (mut o, mut d) = (origin, dir);
        let mut weight = Vec3::ONE;
        let mut out = Vec3::ZERO;
        for bounce in 0..=self.bounces {
            // What the ray carries, for the lookup's choice of search (none for the later
            // exits of an interior that does not search them).
            let searched = bounce == 0 || interior.searches_later_exits();
            let share = |w: Vec3| if searched { throughput * w.max_element() } else { 0.0 };
            let Some((t, normal)) = interior.exit(o, d) else {
                // No exit (a degenerate proxy): the ray goes on as if the object were not there.
                return out + weight * env(o, d, share(weight));
            };
            let p = o + t * d;
            weight *= (-self.absorption * t).exp();
            let (transmitted, f, inner) = self.split(d, normal);
            if let Some(t_out) = transmitted {
                out += weight * (1.0 - f) * env(p, t_out, share(weight) * (1.0 - f));
            }
            weight *= f;
            (o, d) = (p, inner);
        }
        if !self.entered {
            return out;
        }
        // What is still inside leaves: through one more exit of an analytic proxy, refracted
        // there (along the reflected ray under total internal reflection) and read by
        // direction (throughput 0); from a mesh in no particular direction, seeing the
        // environment's mean.
        if !interior.analytic() {
            return out + weight * self.environment_mean;
        }
        match interior.exit(o, d) {
            Some((t, normal)) => {
                let (transmitted, _, inner) = self.split(d, normal);
                out + weight
                    * (-self.absorption * t).exp()
                    * env(o + t * d, transmitted.unwrap_or(inner), 0.0)
            }
            None => out + weight * env(o, d, 0.0),
        }
    }

    /// At an exit with outward `normal`: the transmitted direction (none on total internal
    /// reflection), the reflected fraction, and the reflected (inner) direction.
    pub fn split(&self, dir: Vec3, normal: Vec3) -> (Option<Vec3>, f32, Vec3) {
        let facing = -normal;
        let inner = reflect(dir, facing);
        match refract(dir, facing, self.ior) {
            Some(t) => (Some(t), fresnel(self.fresnel, dir.dot(normal), self.ior, 1.0), inner),
            None => (None, 1.0, inner),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(ior: f32, bounces: u32) -> InnerPath {
        InnerPath {
            ior,
            fresnel: FresnelModel::Exact,
            bounces,
            absorption: Vec3::ZERO,
            entered: true,
            environment_mean: Vec3::ZERO,
        }
    }

    #[test]
    fn auto_picks_the_cheapest_exact_model() {
        use bevy::mesh::{Mesh, VertexAttributeValues};
        use bevy::prelude::{Cuboid, Cylinder, MeshBuilder, Meshable, Sphere};
        let positions = |mesh: Mesh| match mesh.attribute(Mesh::ATTRIBUTE_POSITION) {
            Some(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect::<Vec<_>>(),
            _ => unreachable!(),
        };
        let sphere = ExitSurface::Auto.resolve(&positions(Sphere::new(0.7).mesh().uv(32, 16)));
        assert!(
            matches!(sphere, ExitSurface::Sphere { radius, .. } if (radius - 0.7).abs() < 1e-4),
            "{sphere:?}"
        );
        let cuboid = ExitSurface::Auto.resolve(&positions(Cuboid::new(1.0, 0.2, 3.0).mesh().build()));
        assert!(
            matches!(cuboid, ExitSurface::Box { half_extents, .. } if half_extents.abs_diff_eq(Vec3::new(0.5, 0.1, 1.5), 1e-5))
        );
        assert_eq!(
            ExitSurface::Auto.resolve(&positions(Cylinder::new(0.5, 1.0).mesh().build())),
            ExitSurface::Mesh
        );
        assert_eq!(ExitSurface::None.resolve(&[]), ExitSurface::None);
        assert_eq!(ExitSurface::Auto.resolve(&[]), ExitSurface::None);
    }

    /// Spheres and boxes with no finite inside fall back to `Auto`, saying which values;
    /// proper ones and the other models pass unchanged.
    #[test]
    fn shapes_without_an_inside_fall_back_to_auto() {
        let sphere = |centre, radius| ExitSurface::Sphere { centre, radius };
        let cuboid = |centre, half_extents| ExitSurface::Box { centre, half_extents };
        for bad in [
            sphere(Vec3::ZERO, 0.0),
            sphere(Vec3::ZERO, -1.0),
            sphere(Vec3::ZERO, f32::NAN),
            sphere(Vec3::new(f32::INFINITY, 0.0, 0.0), 1.0),
            cuboid(Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0)),
            cuboid(Vec3::ZERO, Vec3::new(1.0, f32::NAN, 1.0)),
            cuboid(Vec3::splat(f32::NAN), Vec3::ONE),
        ] {
            let (fixed, message) = bad.sanitized();
            assert_eq!(fixed, ExitSurface::Auto, "{bad:?}");
            assert!(message.is_some_and(|m| m.contains(&format!("{bad:?}"))), "{bad:?}");
        }
        for good in [
            sphere(Vec3::X, 0.5),
            cuboid(Vec3::ZERO, Vec3::new(1.0, 0.1, 2.0)),
            ExitSurface::None,
            ExitSurface::Mesh,
            ExitSurface::Auto,
        ] {
            assert_eq!(good.sanitized(), (good, None));
        }
    }

    /// Inside a sphere every exit after the first carries at most 4/27 of the pixel's light,
    /// below the search threshold, with the eye outside or inside (exact Fresnel): the shader
    /// reads those exits by direction without a search in its code and shows what the
    /// throughput rule shows.
    #[test]
    fn later_exits_of_a_sphere_carry_too_little_to_search() {
        use crate::optics::lookup::SEARCH_MIN_THROUGHPUT;
        use std::cell::RefCell;
        let sphere = SphereInterior { centre: Vec3::ZERO, radius: 1.0 };
        let (mut most, mut most_inside): (f32, f32) = (0.0, 0.0);
        for ior in [1.2, 1.5, 2.42] {
            let inner = path(ior, 4);
            // Eye outside: entry points across the disc seen along -Z, grazing included.
            for i in 0..=400 {
                let r = i as f32 / 400.0 * 0.99999;
                let (p, dir) = (Vec3::new(r, 0.0, (1.0 - r * r).sqrt()), -Vec3::Z);
                let t = refract(dir, p, 1.0 / ior).unwrap();
                let f = fresnel(FresnelModel::Exact, -dir.dot(p), 1.0, ior);
                let seen = RefCell::new(Vec::new());
                inner.radiance(&sphere, p, t, 1.0 - f, &|_, _, throughput| {
                    seen.borrow_mut().push(throughput);
                    Vec3::ONE
                });
                for &later in seen.borrow().iter().skip(1) {
                    assert!(later < SEARCH_MIN_THROUGHPUT, "ior {ior}, r {r}: {later}");
                    most = most.max(later);
                }
            }
            // Eye inside, near the surface (so its rays meet it at every angle, total internal
            // reflection included): rays split at the surface they reach.
            for i in 0..=4000 {
                let a = i as f32 / 4000.0 * core::f32::consts::PI;
                let (eye, dir) = (Vec3::new(0.95, 0.0, 0.0), Vec3::new(a.cos(), a.sin(), 0.0));
                let (t, normal) = sphere.exit(eye, dir).unwrap();
                let (_, f, reflected) = inner.split(dir, normal);
                let seen = RefCell::new(Vec::new());
                InnerPath { bounces: 3, ..inner }.radiance(
                    &sphere,
                    eye + t * dir,
                    reflected,
                    f,
                    &|_, _, tp| {
                        seen.borrow_mut().push(tp);
                        Vec3::ONE
                    },
                );
                for &later in seen.borrow().iter().skip(1) {
                    assert!(later < SEARCH_MIN_THROUGHPUT, "ior {ior}, inside, angle {a}: {later}");
                    most_inside = most_inside.max(later);
                }
            }
        }
        // The bound is nearly reached, from outside and from inside (the rule is not vacuous).
        assert!(most > 0.14 && most_inside > 0.14, "{most}, {most_inside}");
    }

    #[test]
    fn exits_of_spheres_and_boxes() {
        let s = SphereInterior { centre: Vec3::new(1.0, 0.0, 0.0), radius: 2.0 };
        let (t, n) = s.exit(Vec3::new(1.0, 0.0, 0.0), Vec3::Y).unwrap();
        assert!((t - 2.0).abs() < 1e-6 && n.abs_diff_eq(Vec3::Y, 1e-6));
        let b = BoxInterior {
            centre: Vec3::ZERO,
            rotation: Quat::from_rotation_y(0.5),
            half: Vec3::new(1.0, 2.0, 3.0),
        };
        let (t, n) = b.exit(Vec3::ZERO, Vec3::Y).unwrap();
        assert!((t - 2.0).abs() < 1e-5 && n.abs_diff_eq(Vec3::Y, 1e-5));
        let x = Quat::from_rotation_y(0.5) * Vec3::X;
        let (t, n) = b.exit(Vec3::ZERO, x).unwrap();
        assert!((t - 1.0).abs() < 1e-5 && n.abs_diff_eq(x, 1e-5));
    }

    /// A slab: light leaves parallel to how it entered, displaced; a sphere at normal
    /// incidence passes straight through; energy never grows; IOR 1 is invisible.
    #[test]
    fn two_interfaces() {
        let env = |_: Vec3, d: Vec3, _: f32| Vec3::splat(1.0) + d * 0.0;
        let slab =
            BoxInterior { centre: Vec3::ZERO, rotation: Quat::IDENTITY, half: Vec3::new(10.0, 0.5, 10.0) };
        let incident = Vec3::new(0.6, -0.8, 0.0);
        let inside = refract(incident, Vec3::Y, 1.0 / 1.5).unwrap();
        let seen = std::cell::RefCell::new(Vec::new());
        let record = |o: Vec3, d: Vec3, _: f32| {
            seen.borrow_mut().push((o, d));
            Vec3::ONE
        };
        let light = path(1.5, 0).radiance(&slab, Vec3::new(0.0, 0.5, 0.0), inside, 1.0, &record);
        let (exit, out) = seen.borrow()[0];
        assert!(out.abs_diff_eq(incident, 1e-5), "leaves parallel: {out}");
        assert!((exit.y + 0.5).abs() < 1e-5);
        // The rest (F), reflected inside, leaves through the next exit (the top face), read by
        // direction (throughput 0): with a white world, all the light that came in.
        let (top, rest) = seen.borrow()[1];
        assert!(rest.abs_diff_eq(Vec3::new(incident.x, -incident.y, incident.z), 1e-5), "{rest}");
        assert!((top.y - 0.5).abs() < 1e-5, "{top}");
        assert_eq!(seen.borrow().len(), 2);
        assert!((light.x - 1.0).abs() < 1e-5, "1 − F out, F through the next exit: {light}");
        // More bounces: never beyond what came in.
        let more = path(1.5, 8).radiance(&slab, Vec3::new(0.0, 0.5, 0.0), inside, 1.0, &env);
        assert!(more.x <= 1.0 + 1e-5, "{more}");
        // IOR 1: straight through, all of it.
        let s = SphereInterior { centre: Vec3::ZERO, radius: 1.0 };
        let d = Vec3::new(0.3, -0.2, -1.0).normalize();
        assert!(
            path(1.0, 0).radiance(&s, Vec3::new(0.0, 0.0, 1.0), d, 1.0, &env).abs_diff_eq(Vec3::ONE, 1e-5)
        );
        // Inside a diamond sphere, beyond the critical angle, light is trapped, not created.
        let grazing = Vec3::new(1.0, 0.0, -0.2).normalize();
        let trapped = path(2.42, 16).radiance(&s, Vec3::new(0.0, -0.9, 0.0), grazing, 1.0, &env);
        assert!(trapped.max_element() <= 1.0 + 1e-5, "{trapped}");
    }
}

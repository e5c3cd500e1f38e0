//! Neighbours: a ray that meets another glass sphere or box is traced through that
//! object's exact shape and shaded from the other object's own probe. CPU twin of
//! `optics/neighbour.wgsl`.
//!
//! A probe's cubemap stores every object as the probe centre saw it. That is right from
//! anywhere for a diffuse surface, but glass and mirrors look different from every point: the
//! lens image through a glass sphere moves and changes size with the eye. So a mirror beside a
//! glass sphere showed, in its reflection, the sphere's image as the mirror's *centre* saw it
//! (a thin band where the path tracer shows a ring). No search
//! step or resolution fixes a texel that depends on the view.
//!
//! As in Szirmay-Kalos et al. 2005 ("Approximate ray-tracing on the GPU with distance
//! impostors", where each specular object has its own impostor and rays reflected off one
//! object are traced against the others'), every ray a material searches is also intersected
//! with the nearest other probe's glass object when that has a closed-form shape (a sphere or
//! box exit, [`Interior::entry`]; on by default for mirrors, whose images of glass this
//! fixes). Where the ray meets it, and the search finds nothing clearly
//! nearer ([`OCCLUDER_MARGIN`]), the ray takes what that object's own material would show
//! along it ([`Neighbour::shade`]): its Fresnel reflection and the light through it, with the
//! object's own probe cubemap for every ray that leaves it. The shading is kept short: one
//! wavelength (`n_d`), exact Fresnel, no internal reflection after the first exit (the rest
//! leaves through one more exit, by direction). One neighbour per material: others are seen
//! as their cubemap texels, as before.

use bevy::math::Vec3;

use super::exit::Interior;
use super::lookup::SEARCH_MIN_THROUGHPUT;
use super::{FresnelModel, SurfaceOptics};

/// A ray meets the neighbour unless this material's own search hits a surface nearer than
/// this fraction of the distance to the neighbour: the neighbour itself is in the cubemap,
/// and its stored distance can come out a little nearer than the exact entry (texel size,
/// half-float distances).
pub const OCCLUDER_MARGIN: f32 = 0.9;

/// Another probe's object, as rays of this material see it.
pub struct Neighbour<'a> {
    /// Its shape in world space (its [`entry`](Interior::entry) and exits).
    pub shape: &'a dyn Interior,
    /// Its optics, reduced as the shader shades it ([`Neighbour::optics_of`]).
    pub optics: SurfaceOptics,
}

impl Neighbour<'_> {
    /// The neighbour's optics as rays from elsewhere shade it: one sample at index of
    /// refraction `ior` (its `n_d`), exact Fresnel, no internal reflection after the first
    /// exit, smooth; tint, reflectance, absorption and base colour as its own.
    pub fn optics_of(optics: &SurfaceOptics, ior: f32) -> SurfaceOptics {
        SurfaceOptics {
            samples: vec![(Vec3::ONE, ior)],
            fresnel: FresnelModel::Exact,
            internal_bounces: 0,
            roughness: 0.0,
            ..optics.clone()
        }
    }

    /// What the neighbour sends back along unit `dir`, for a ray that enters it at `p` with
    /// outward `normal` carrying `throughput` of the pixel's light; `theirs(origin, direction,
    /// throughput)` is what leaves the neighbour sees (its own probe's lookups).
    pub fn shade(
        &self,
        p: Vec3,
        dir: Vec3,
        normal: Vec3,
        throughput: f32,
        theirs: &dyn Fn(Vec3, Vec3, f32) -> Vec3,
    ) -> Vec3 {
        let env = |o: Vec3, d: Vec3, t: f32| theirs(o, d, t * throughput);
        self.optics.shade_through(p, dir, normal, 0.0, Some(self.shape), &env)
    }
}

/// The `env` of a material with a neighbour: rays of at least [`SEARCH_MIN_THROUGHPUT`] that
/// meet `neighbour` before anything `own_hit` (the distance this material's search hits at,
/// `None` when it escapes) are shaded by it; every other ray takes `own`.
pub fn through_neighbour<'a>(
    neighbour: &'a Neighbour<'a>,
    own_hit: impl Fn(Vec3, Vec3) -> Option<f32> + 'a,
    own: impl Fn(Vec3, Vec3, f32) -> Vec3 + 'a,
    theirs: impl Fn(Vec3, Vec3, f32) -> Vec3 + 'a,
) -> impl Fn(Vec3, Vec3, f32) -> Vec3 + 'a {
    move |o, d, throughput| {
        if throughput >= SEARCH_MIN_THROUGHPUT
            && let Some((t, normal)) = neighbour.shape.entry(o, d)
            && own_hit(o, d).is_none_or(|hit| hit >= OCCLUDER_MARGIN * t)
        {
            return neighbour.shade(o + t * d, d, normal, throughput, &theirs);
        }
        own(o, d, throughput)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::exit::{BoxInterior, SphereInterior};
    use bevy::math::Quat;

    #[test]
    fn entries_of_spheres_and_boxes() {
        let s = SphereInterior { centre: Vec3::new(0.0, 0.0, -3.0), radius: 1.0 };
        let (t, n) = s.entry(Vec3::ZERO, Vec3::NEG_Z).unwrap();
        assert!((t - 2.0).abs() < 1e-6 && n.abs_diff_eq(Vec3::Z, 1e-6));
        assert!(s.entry(Vec3::ZERO, Vec3::Z).is_none(), "behind the origin");
        assert!(s.entry(Vec3::new(0.0, 0.0, -3.0), Vec3::Z).is_none(), "from inside");
        assert!(s.entry(Vec3::ZERO, Vec3::new(0.0, 0.6, -0.8)).is_none(), "misses");
        let b = BoxInterior {
            centre: Vec3::new(0.0, 0.0, -3.0),
            rotation: Quat::from_rotation_y(0.3),
            half: Vec3::new(0.5, 0.25, 1.0),
        };
        let (t, n) = b.entry(Vec3::new(0.0, 0.1, 0.0), Vec3::NEG_Z).unwrap();
        // The +z face, turned by 0.3 rad about y: the ray meets it where the face's plane
        // crosses the line x = 0.
        let face_n = Quat::from_rotation_y(0.3) * Vec3::Z;
        let expected = (Vec3::new(0.0, 0.0, -3.0) + face_n * 1.0 - Vec3::new(0.0, 0.1, 0.0)).dot(face_n)
            / Vec3::NEG_Z.dot(face_n);
        assert!((t - expected).abs() < 1e-5 && n.abs_diff_eq(face_n, 1e-5), "{t} {expected} {n}");
        assert!(b.entry(Vec3::new(0.0, 0.4, 0.0), Vec3::NEG_Z).is_none(), "above the box");
        assert!(b.entry(Vec3::new(0.0, 0.0, -3.0), Vec3::Z).is_none(), "from inside");
        // Every entry lies on the surface and its normal faces the ray.
        for k in 0..200 {
            let a = k as f32 * 0.37;
            let o = Vec3::new(2.0 * a.sin(), 0.7 * (1.3 * a).cos(), 0.5);
            let d = (Vec3::new(0.3 * (2.1 * a).sin(), 0.2 * a.cos(), -3.0) - o).normalize();
            for shape in [&s as &dyn Interior, &b] {
                if let Some((t, n)) = shape.entry(o, d) {
                    let (t_out, _) = shape.exit(o + (t + 1e-4) * d, d).unwrap();
                    assert!(t > 0.0 && n.dot(d) <= 0.0 && t_out >= 0.0, "{t} {n} {d}");
                }
            }
        }
    }

    fn glass(ior: f32) -> SurfaceOptics {
        SurfaceOptics {
            tint: Vec3::ONE,
            base_color: Vec3::ZERO,
            base_color_mix: 0.0,
            reflectance: 0.0,
            fresnel: FresnelModel::Schlick,
            samples: vec![(Vec3::X, ior - 0.01), (Vec3::Y, ior), (Vec3::Z, ior + 0.01)],
            absorption: Vec3::ZERO,
            thickness: 1.0,
            internal_bounces: 4,
            environment_mean: Vec3::ZERO,
            roughness: 0.0,
        }
    }

    /// Through a glass sphere a ray comes out towards the sphere's far side, inverted; the
    /// neighbour's light is the environment seen that way, and a ray the own search finds an
    /// occluder for keeps the own lookup.
    #[test]
    fn rays_that_meet_the_neighbour_see_through_it() {
        let sphere = SphereInterior { centre: Vec3::new(0.0, 0.0, -3.0), radius: 1.0 };
        let optics = Neighbour::optics_of(&glass(1.5), 1.5);
        assert_eq!((optics.samples.len(), optics.internal_bounces), (1, 0));
        assert_eq!(optics.fresnel, FresnelModel::Exact);
        let neighbour = Neighbour { shape: &sphere, optics };
        // Theirs: up is white, down black; own: grey everywhere.
        let theirs = |_: Vec3, d: Vec3, _: f32| if d.y > 0.0 { Vec3::ONE } else { Vec3::ZERO };
        let own = |_: Vec3, _: Vec3, _: f32| Vec3::splat(0.5);
        let env = through_neighbour(&neighbour, |_, _| None, own, theirs);
        // A ray aimed a little above the centre leaves through the lens pointing down.
        let up = env(Vec3::ZERO, Vec3::new(0.0, 0.2, -3.0).normalize(), 1.0);
        let down = env(Vec3::ZERO, Vec3::new(0.0, -0.2, -3.0).normalize(), 1.0);
        assert!(up.x < 0.15 && down.x > 0.8, "{up} {down}");
        assert_eq!(env(Vec3::ZERO, Vec3::Y, 1.0), Vec3::splat(0.5), "misses");
        assert_eq!(env(Vec3::ZERO, Vec3::NEG_Z, 0.1), Vec3::splat(0.5), "too faint to search");
        let occluded = through_neighbour(&neighbour, |_, _| Some(1.0), own, theirs);
        assert_eq!(occluded(Vec3::ZERO, Vec3::NEG_Z, 1.0), Vec3::splat(0.5), "occluder at 1 before 2");
        let near = through_neighbour(&neighbour, |_, _| Some(1.9), own, theirs);
        assert_ne!(near(Vec3::ZERO, Vec3::new(0.0, -0.2, -3.0).normalize(), 1.0), Vec3::splat(0.5));
    }

    /// No light is created: what the neighbour sends back is at most the brightest thing it
    /// sees, and with IOR 1 and no reflectance it is the environment behind it.
    #[test]
    fn the_neighbour_creates_no_light() {
        let sphere = SphereInterior { centre: Vec3::new(0.0, 0.0, -3.0), radius: 1.0 };
        for ior in [1.0, 1.5, 2.42] {
            let neighbour = Neighbour { shape: &sphere, optics: Neighbour::optics_of(&glass(ior), ior) };
            let theirs = |_: Vec3, _: Vec3, _: f32| Vec3::ONE;
            for k in 0..50 {
                let d = Vec3::new(0.0, -1.0 + k as f32 * 0.04, -3.0).normalize();
                if let Some((t, n)) = sphere.entry(Vec3::ZERO, d) {
                    let c = neighbour.shade(t * d, d, n, 1.0, &theirs);
                    assert!(c.max_element() <= 1.0 + 1e-5, "ior {ior}: {c}");
                    if ior == 1.0 {
                        assert!(c.abs_diff_eq(Vec3::ONE, 1e-5), "{c}");
                    }
                }
            }
        }
    }
}

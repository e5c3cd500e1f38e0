//! Cubemap lookups along a ray, the CPU twin of `optics/lookup.wgsl`.
//!
//! - [`CubeLookup::Centre`]: the classic environment map (Blinn & Newell 1976): the ray's
//!   direction alone picks the texel, as if everything captured were infinitely far away.
//! - [`CubeLookup::Search`]: the probe cubemap's alpha channel holds, per texel, the distance
//!   from the probe centre to the surface it sees (a *distance map*). The ray `p(t) = o + t·R`
//!   from the shaded point `o` (relative to the probe centre) is marched until it passes
//!   behind the stored surface, `f(t) = |p(t)| − d(p̂(t)) ≥ 0`, and the crossing is refined
//!   with secant (regula falsi) steps (bisection while the bracket's near end sees only the
//!   background, whose stand-in distance would pin the secant to the far end); the texel in
//!   direction `p̂(t)` is the hit. This is the search of Szirmay-Kalos et al., "Approximate
//!   Ray-Tracing on the GPU with Distance Impostors" (CGF 24(3), 2005) and Umenhoffer, Patow
//!   & Szirmay-Kalos, "Robust Multiple Specular Reflections and Refractions" (GPU Gems 3,
//!   ch. 17, 2007), without their fixed-point iteration, which converges to the far root on
//!   common scenes.
//!
//! The linear steps are uniform in `s ∈ (0, 1)` with `t = L·s/(1 − s)`, `L = |o|`: the
//! direction `p̂(t)` sweeps from `ô` towards `R` in steps that are roughly uniform in angle,
//! whatever the distances. Past the last step a ray still in front takes one more step, at
//! twice its `t` ([`EXTENSION_FACTOR`]), and then the surface the centre sees along `R` at
//! distance `D` bounds the search: `|o + t·R| = D`. With nearest texels a crossing of a
//! surface seen at a grazing angle ends between two texels whose distances differ by more than
//! [`HIT_TOLERANCE`]; it still holds a surface where that jump is like its neighbours'
//! ([`MAX_JUMP_RATIO`]). A ray that crosses no stored surface, or
//! ends on a background texel, has escaped: it takes the background in direction `R` (exact
//! for a background at infinity), which the caller supplies.
//!
//! On the GPU the background is filtered over the ray's pixel footprint (the derivatives of its
//! direction across the screen, read from the sky's mip chain, as a texture lookup filters over
//! a pixel; Igehy, "Tracing Ray Differentials", SIGGRAPH 1999): a curved mirror squeezes many
//! sky texels into one pixel, whose colour is their mean. These functions trace single rays,
//! the limit of a zero footprint, which is what the shader reads wherever the ray's direction
//! changes by less than a texel per pixel.

use bevy::math::{Vec3, Vec4};

use crate::cubemap::{self, is_background};

/// How a ray picks its texel in a probe cubemap.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, bevy::reflect::Reflect)]
pub enum CubeLookup {
    /// By direction alone, from the probe centre (one fetch; parallax errors for anything
    /// near the object).
    Centre,
    /// Search the distance map along the ray: `linear_steps` fetches to bracket the hit (plus
    /// up to three past the last step: the distance along the ray, one more step, the tail),
    /// then `secant_steps + 1` to refine it (and two more where the refined crossing is
    /// checked against its neighbours), twice where the first bracket straddles a silhouette.
    /// Both at most 64.
    Search {
        /// Linear steps (bracketing).
        linear_steps: u32,
        /// Secant steps (refinement).
        secant_steps: u32,
    },
}

/// Most linear or secant steps a search may take.
pub const MAX_SEARCH_STEPS: u32 = 64;

/// Steps `(linear, secant)` of the default search (glass, and every material but
/// [`CubeLookup::mirror`]'s), chosen on the accuracy chart (docs/accuracy.md); also what an exit
/// map is searched with when the environment is not.
pub const DEFAULT_SEARCH_STEPS: (u32, u32) = (8, 4);

/// Steps `(linear, secant)` of a mirror's default search ([`CubeLookup::mirror`]): a mirror
/// shows everything it reflects sharply, so four more secant steps than glass pay off there
/// (they lowered every mirror scene's error on the accuracy chart; glass gained nothing).
pub const MIRROR_SEARCH_STEPS: (u32, u32) = (8, 8);

impl Default for CubeLookup {
    /// The default search: 8 linear and 4 secant steps.
    fn default() -> Self {
        let (linear_steps, secant_steps) = DEFAULT_SEARCH_STEPS;
        CubeLookup::Search { linear_steps, secant_steps }
    }
}

impl CubeLookup {
    /// The default search of a mirror, 8 linear and 8 secant steps (what
    /// [`RefractiveMaterial::mirror`](crate::RefractiveMaterial::mirror) sets).
    pub fn mirror() -> Self {
        let (linear_steps, secant_steps) = MIRROR_SEARCH_STEPS;
        CubeLookup::Search { linear_steps, secant_steps }
    }

    /// The lookup with step counts inside `1..=MAX_SEARCH_STEPS` linear and
    /// `0..=MAX_SEARCH_STEPS` secant, and a message if they had to change.
    pub fn sanitized(self) -> (Self, Option<String>) {
        match self {
            CubeLookup::Centre => (self, None),
            CubeLookup::Search { linear_steps, secant_steps } => {
                let l = linear_steps.clamp(1, MAX_SEARCH_STEPS);
                let s = secant_steps.min(MAX_SEARCH_STEPS);
                let fixed = CubeLookup::Search { linear_steps: l, secant_steps: s };
                let message = (fixed != self).then(|| {
                    format!(
                        "lookup Search {{ linear_steps: {linear_steps}, secant_steps: {secant_steps} }} is out of \
                         range (1..={MAX_SEARCH_STEPS}, 0..={MAX_SEARCH_STEPS}); using {l} and {s}"
                    )
                });
                (fixed, message)
            }
        }
    }
}

/// A cube texture sampled with filtering: `rgb` radiance and `a` distance, in a world direction.
pub trait CubeTexture {
    /// The filtered texel in world direction `dir` (any length but zero).
    fn sample(&self, dir: Vec3) -> Vec4;
    /// The nearest texel in direction `dir`, unfiltered (what the search reads distances
    /// from); an analytic texture returns [`sample`](Self::sample).
    fn nearest(&self, dir: Vec3) -> Vec4 {
        self.sample(dir)
    }
    /// Its faces' size in texels (the search compares the distances of neighbouring texels);
    /// `None` for an analytic texture, which has no texels.
    fn face_size(&self) -> Option<u32> {
        None
    }
}

/// The direction of the centre of the texel that `dir` reads in a cube of `size`² faces (the
/// texel [`CubeImage::nearest`] reads; `texel_centre` in `lookup.wgsl` snaps the same way on
/// the face's plane).
fn texel_centre(dir: Vec3, size: u32) -> Vec3 {
    let (face, u, v) = cubemap::face_uv(dir);
    let n = size as f32;
    let centre = |c: f32| ((c * n).floor().clamp(0.0, n - 1.0) + 0.5) / n;
    cubemap::face_direction(face, centre(u), centre(v))
}

/// Six square faces of texels in [layer order](crate::cubemap), bilinearly filtered within a
/// face (the GPU also filters across face edges; predictions avoid the seams).
#[derive(Clone, Debug, PartialEq)]
pub struct CubeImage {
    /// Face size in texels.
    pub size: u32,
    /// `6 · size²` texels, face-major, rows top to bottom.
    pub texels: Vec<Vec4>,
}

impl CubeImage {
    fn texel(&self, face: usize, x: i64, y: i64) -> Vec4 {
        let n = self.size as i64;
        let (x, y) = (x.clamp(0, n - 1), y.clamp(0, n - 1));
        self.texels[face * (n * n) as usize + (y * n + x) as usize]
    }
}

impl CubeTexture for CubeImage {
    fn sample(&self, dir: Vec3) -> Vec4 {
        let (face, u, v) = cubemap::face_uv(dir);
        let n = self.size as f32;
        let (px, py) = (u * n - 0.5, v * n - 0.5);
        let (x0, y0) = (px.floor(), py.floor());
        let (fx, fy) = (px - x0, py - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = self.texel(face, x0, y0).lerp(self.texel(face, x0 + 1, y0), fx);
        let bottom = self.texel(face, x0, y0 + 1).lerp(self.texel(face, x0 + 1, y0 + 1), fx);
        top.lerp(bottom, fy)
    }

    fn nearest(&self, dir: Vec3) -> Vec4 {
        let (face, u, v) = cubemap::face_uv(dir);
        let n = self.size as f32;
        self.texel(face, (u * n).floor() as i64, (v * n).floor() as i64)
    }

    fn face_size(&self) -> Option<u32> {
        Some(self.size)
    }
}

/// Rays carrying less than this fraction of a pixel's light (a dielectric's Fresnel
/// reflection away from grazing angles, the light that leaves after an internal reflection)
/// read the cubemap by direction, like [`CubeLookup::Centre`], even when the material searches:
/// their error is scaled down by their weight, while a search costs a dozen fetches. The
/// material's reflection at normal incidence (4 % for glass) and the first transmitted exit
/// (about 90 %) fall on either side; total internal reflection keeps its search.
pub const SEARCH_MIN_THROUGHPUT: f32 = 0.15;

/// The `env` of [`SurfaceOptics::shade_through`](super::SurfaceOptics::shade_through) for a
/// material that searches: `searched(origin, direction)` for rays of at least
/// [`SEARCH_MIN_THROUGHPUT`], what the probe at `centre` sees along the direction for the
/// others (`searched` from the centre: the stored texel).
pub fn by_throughput(
    searched: impl Fn(Vec3, Vec3) -> Vec3,
    centre: Vec3,
) -> impl Fn(Vec3, Vec3, f32) -> Vec3 {
    move |o, d, throughput| {
        if throughput >= SEARCH_MIN_THROUGHPUT { searched(o, d) } else { searched(centre, d) }
    }
}

/// The direction from the probe centre to `p`, or `dir` where `p` is the centre.
fn towards(p: Vec3, dir: Vec3) -> Vec3 {
    if p.length_squared() > 1e-12 { p } else { dir }
}

/// The filtered texel at `p` (relative to the probe centre), or along `dir` where `p` is the
/// centre.
fn fetch(cube: &impl CubeTexture, p: Vec3, dir: Vec3) -> Vec4 {
    cube.sample(towards(p, dir))
}

/// The radiance `cube` shows along the ray from `origin` (relative to the probe centre) in
/// unit direction `dir`, with `lookup`; `None` when the ray escapes to the background.
pub fn lookup(cube: &impl CubeTexture, lookup: CubeLookup, origin: Vec3, dir: Vec3) -> Option<Vec3> {
    match lookup {
        CubeLookup::Centre => Some(cube.sample(dir).truncate()),
        CubeLookup::Search { linear_steps, secant_steps } => {
            search(cube, origin, dir, linear_steps, secant_steps).map(|c| c.truncate())
        }
    }
}

/// How far from the stored surface (a fraction of its distance) a refined crossing may end
/// and still count as a hit; farther, the bracket straddled a silhouette (the ray passed
/// behind an occluder, which the centre sees in front of what the ray meets), unless the
/// texels on either side show the same surface ([`MAX_JUMP_RATIO`]).
pub const HIT_TOLERANCE: f32 = 0.03;

/// A refined crossing that ends between two texels, farther from both than
/// [`HIT_TOLERANCE`], still holds a surface where the stored distance jumps across it by at
/// most this many times what it jumps across the next texel on either side: a surface seen
/// at a grazing angle from the centre (a floor receding to the horizon) changes its distance
/// from texel to texel by more than the tolerance, but evenly, while a silhouette is one jump
/// between two surfaces that each change slowly.
pub const MAX_JUMP_RATIO: f32 = 2.0;

/// How far past the last linear step the march takes one more step, as a multiple of that
/// step's ray parameter, before the tail: the last linear step leaves the last ~7° of the
/// ray's sweep towards its direction to the tail, and from a point off the centre the tail
/// lands short of a surface seen at a grazing angle (the far floor a mirror's rim reflects).
pub const EXTENSION_FACTOR: f32 = 2.0;

/// The search of [`CubeLookup::Search`]: the filtered texel (radiance, distance) the ray hits,
/// or `None` if it escapes. Mirrors `march` and `radiance_found` in `lookup.wgsl` step for
/// step: the march and the refinement read the nearest texel's exact distance
/// ([`CubeTexture::nearest`]; a filtered distance blends the two sides of a silhouette into a
/// surface that is not there), the hit's colour is filtered. The linear march refines each of
/// its first two crossings as it reaches it and stops at the first that holds a surface; past
/// the last step, if the ray is still in front and the centre sees a surface along `dir`, it
/// takes one step to [`EXTENSION_FACTOR`] times the last, then the bracket up to the surface
/// the centre sees is refined if fewer than two were. So a silhouette costs one refinement
/// more, never one per step, and a near hit stops the march early. While the bracket's near
/// end sees the background, a refinement step halves the bracket instead of taking the secant
/// (see `refine`); a refined crossing is a surface by `crossing_holds_a_surface`.
pub fn search(cube: &impl CubeTexture, origin: Vec3, dir: Vec3, linear: u32, secant: u32) -> Option<Vec4> {
    let o = origin;
    let f = |t: f32| {
        let p = o + t * dir;
        let d = cube.nearest(towards(p, dir)).w;
        (p.length() - d, d)
    };
    let scale = o.length().max(1e-3);
    // Start in front of the stored surface (the object's own point, excluded from its probe).
    let (f_0, d_0) = f(0.0);
    let (mut t_a, mut f_a, mut open_a) = (0.0, f_0.min(-1e-4), is_background(d_0));
    let hit_colour = |t: Option<f32>| t.map(|t| fetch(cube, o + t * dir, dir));
    let mut crossings = 0;
    // The distance the centre sees along `dir`, read once the linear steps are done.
    let mut far = None;
    for k in 1..=linear + 1 {
        let t = if k <= linear {
            let s = k as f32 / (linear + 1) as f32;
            scale * s / (1.0 - s)
        } else {
            // Past the last step, only a ray still in front of a surface the centre sees
            // along `dir` goes on.
            if f_a >= 0.0 {
                break;
            }
            let d_far = *far.get_or_insert_with(|| cube.nearest(dir).w);
            if is_background(d_far) {
                break;
            }
            EXTENSION_FACTOR * t_a
        };
        let (fk, dk) = f(t);
        if fk >= 0.0 && f_a < 0.0 && crossings < 2 {
            crossings += 1;
            if let Some(hit) = refine(cube, &f, o, dir, (t_a, f_a, open_a), (t, fk), secant) {
                return hit_colour(hit);
            }
        }
        (t_a, f_a, open_a) = (t, fk, is_background(dk));
    }
    // Beyond that the surface the centre sees along `dir` bounds the ray (nothing if the ray
    // is still behind an occluder, or only background lies that way).
    if f_a < 0.0 {
        let far = far.unwrap_or_else(|| cube.nearest(dir).w);
        let b = o.dot(dir);
        let disc = b * b - o.length_squared() + far * far;
        if !is_background(far) && disc >= 0.0 {
            let t = (-b + disc.sqrt()).max(t_a);
            let (ft, d) = f(t);
            if ft < 0.0 {
                return hit_colour((!is_background(d)).then_some(t));
            } else if crossings < 2 {
                return hit_colour(refine(cube, &f, o, dir, (t_a, f_a, open_a), (t, ft), secant).flatten());
            }
        }
    }
    None
}

/// Regula falsi on the bracket `a` (in front, `f < 0`; `open`: its texel is background) to `b`
/// (behind, `f ≥ 0`) of the ray from `o` along `dir`: `Some(t)` of the hit where the crossing
/// is a surface (`Some(None)`: a background texel, the ray escapes), `None` where it is a
/// silhouette.
///
/// Where the near end sees the background, `f` there is the background's huge stand-in
/// distance, and the secant would land at the far end and stay there (a ray that sweeps from
/// the sky onto an object's edge, as grazing rays off a mirror's rim do, was refined to no
/// hit and escaped): such a step halves the bracket instead, until its near end is on a
/// surface.
fn refine(
    cube: &impl CubeTexture,
    f: &impl Fn(f32) -> (f32, f32),
    o: Vec3,
    dir: Vec3,
    (mut t_a, mut f_a, mut open_a): (f32, f32, bool),
    (mut t_b, mut f_b): (f32, f32),
    secant: u32,
) -> Option<Option<f32>> {
    let step = |t_a: f32, f_a: f32, open_a: bool, t_b: f32, f_b: f32| {
        if open_a { 0.5 * (t_a + t_b) } else { secant_step(t_a, f_a, t_b, f_b) }
    };
    for _ in 0..secant {
        let t = step(t_a, f_a, open_a, t_b, f_b);
        let (ft, d) = f(t);
        if ft >= 0.0 {
            (t_b, f_b) = (t, ft);
        } else {
            (t_a, f_a, open_a) = (t, ft, is_background(d));
        }
    }
    let t = step(t_a, f_a, open_a, t_b, f_b);
    let (ft, d) = f(t);
    let (front, back) = if ft >= 0.0 { ((t_a, f_a), (t, ft)) } else { ((t, ft), (t_b, f_b)) };
    if !crossing_holds_a_surface(cube, o, dir, ft, d, front, back) {
        return None;
    }
    Some((!is_background(d)).then_some(t))
}

/// Whether a refined crossing of the ray from `o` along `dir`, whose last step read distance
/// `d` at `f = ft` and whose bracket is `front` (`(t, f)`, in front) to `back` (behind), is
/// a surface rather than a silhouette: within [`HIT_TOLERANCE`] of the stored surface, or
/// between two surface texels whose distances differ by at most [`MAX_JUMP_RATIO`] times
/// what they differ from the next texel outwards, on a side where that is not background
/// (the last texels of a floor before its edge have only one such side). With nearest
/// texels a crossing ends at a texel edge wherever the surface's distance changes between
/// texels faster than the ray's: without the second test, the far floor a mirror reflects
/// was sprinkled with escaped rays, and a dispersed ray's channels escaped one at a time.
fn crossing_holds_a_surface(
    cube: &impl CubeTexture,
    o: Vec3,
    dir: Vec3,
    ft: f32,
    d: f32,
    front: (f32, f32),
    back: (f32, f32),
) -> bool {
    if ft.abs() <= HIT_TOLERANCE * d.abs().min(1e4) {
        return true;
    }
    let (p_f, p_b) = (o + front.0 * dir, o + back.0 * dir);
    // The ends' distances (`f = |p| − d`).
    let (d_f, d_b) = (p_f.length() - front.1, p_b.length() - back.1);
    if is_background(d) || is_background(d_f) || is_background(d_b) {
        return false;
    }
    // The two texels, found 0.5 % of a texel beyond each end (away from the other): a
    // converged bracket's ends lie within rounding of the edge between their texels, and
    // farther would cross another edge where the bracket ends near a corner.
    let (u_f, u_b) = (towards(p_f, dir).normalize(), towards(p_b, dir).normalize());
    let (c_f, c_b) = match cube.face_size() {
        Some(n) => {
            let w = (u_b - u_f).normalize_or_zero() * (0.01 / n as f32);
            (texel_centre(u_f - w, n), texel_centre(u_b + w, n))
        }
        None => (u_f, u_b),
    };
    let d_ff = cube.nearest(2.0 * c_f - c_b).w;
    let d_bb = cube.nearest(2.0 * c_b - c_f).w;
    let slope = match (is_background(d_ff), is_background(d_bb)) {
        (true, true) => return false,
        (false, true) => d_ff - d_f,
        (true, false) => d_b - d_bb,
        (false, false) => (d_ff - d_f).min(d_b - d_bb),
    };
    d_f - d_b <= MAX_JUMP_RATIO * slope
}

/// Where the line through `(t_a, f_a)` and `(t_b, f_b)` crosses zero (`f_a < 0 ≤ f_b`).
fn secant_step(t_a: f32, f_a: f32, t_b: f32, f_b: f32) -> f32 {
    let df = f_b - f_a;
    if df > 0.0 { t_a - f_a * (t_b - t_a) / df } else { t_b }
}

#[cfg(test)]
mod tests {
    use bevy::math::Quat;

    use super::*;
    use crate::optics::exit::{BoxInterior, Interior};

    /// A probe at the origin inside an axis-aligned room of half-size `half`, each wall one
    /// colour, distances exact (no texels: the analytic distance map).
    struct Room {
        half: Vec3,
        centre: Vec3,
    }

    impl Room {
        fn hit(&self, o: Vec3, d: Vec3) -> (f32, usize) {
            let mut best = (f32::INFINITY, 0);
            for axis in 0..3 {
                if d[axis].abs() < 1e-9 {
                    continue;
                }
                let wall = self.centre[axis] + self.half[axis] * d[axis].signum();
                let t = (wall - o[axis]) / d[axis];
                if t > 0.0 && t < best.0 {
                    best = (t, 2 * axis + (d[axis] < 0.0) as usize);
                }
            }
            best
        }
    }

    impl CubeTexture for Room {
        fn sample(&self, dir: Vec3) -> Vec4 {
            let d = dir.normalize();
            let (t, wall) = self.hit(Vec3::ZERO, d);
            Vec4::new(wall as f32, 0.0, 0.0, t)
        }
    }

    /// In a room, the search finds the wall the ray really hits and the hit point, where the
    /// centre lookup picks the wall seen from the centre.
    #[test]
    fn search_finds_the_wall_the_ray_hits() {
        let room = Room { half: Vec3::new(2.0, 1.5, 3.0), centre: Vec3::new(0.3, -0.2, 0.1) };
        let mut worst: f32 = 0.0;
        for i in 0..200 {
            let a = i as f32 * 0.37;
            let o = Vec3::new(a.sin() * 0.9, (a * 1.3).cos() * 0.6, (a * 0.7).sin() * 1.2);
            let d = Vec3::new((a * 2.1).cos(), (a * 1.7).sin(), (a * 0.9).cos() - 0.2).normalize();
            let (t_true, wall) = room.hit(o, d);
            let hit = search(&room, o, d, 16, 8).expect("a closed room has no escape");
            assert_eq!(hit.x as usize, wall, "ray {i}");
            // The direction of the found point matches the true hit point's.
            let true_dir = (o + t_true * d).normalize();
            let (t_found, _) = room.hit(Vec3::ZERO, true_dir);
            worst = worst.max((hit.w - t_found).abs() / t_found);
        }
        assert!(worst < 1e-3, "relative distance error {worst}");
        // From off-centre, centre lookups pick other walls for some rays.
        let o = Vec3::new(1.8, 0.0, 0.0);
        let d = Vec3::new(0.3, 0.0, -1.0).normalize();
        assert_ne!(lookup(&room, CubeLookup::Centre, o, d).unwrap().x as usize, room.hit(o, d).1);
    }

    struct Open;

    impl CubeTexture for Open {
        fn sample(&self, dir: Vec3) -> Vec4 {
            // A floor at y = -1 under an open sky.
            let d = dir.normalize();
            if d.y < -1e-3 {
                Vec4::new(1.0, 1.0, 1.0, -1.0 / d.y)
            } else {
                Vec4::new(0.0, 0.0, 1.0, cubemap::BACKGROUND_DISTANCE)
            }
        }
    }

    #[test]
    fn rays_that_miss_everything_escape() {
        let o = Vec3::new(0.2, 0.0, 0.0);
        assert_eq!(search(&Open, o, Vec3::Y, 8, 4), None);
        assert_eq!(search(&Open, o, Vec3::new(1.0, 0.01, 0.0).normalize(), 8, 4), None);
        let down = search(&Open, o, Vec3::new(0.3, -1.0, 0.0).normalize(), 8, 4).unwrap();
        assert_eq!(down.truncate(), Vec3::ONE);
        // The ray's origin at the probe centre: a plain lookup.
        assert_eq!(search(&Open, Vec3::ZERO, -Vec3::Y, 4, 0).unwrap().w, 1.0);
    }

    /// Counts the distances a search reads.
    struct Counting<'a, T>(&'a T, std::cell::Cell<u32>);

    impl<T: CubeTexture> CubeTexture for Counting<'_, T> {
        fn sample(&self, dir: Vec3) -> Vec4 {
            self.0.sample(dir)
        }
        fn nearest(&self, dir: Vec3) -> Vec4 {
            self.1.set(self.1.get() + 1);
            self.0.nearest(dir)
        }
    }

    /// The search stops at its first hit: a ray that meets the floor before the first step
    /// reads 7 distances (the start, one step, 4 secant steps and the final one) where marching
    /// every step before refining read 14, and finds the floor where its geometry puts it; a
    /// ray to the sky reads 10 (the start, 8 steps, the tail's far distance). The shader's
    /// `march` is the same schedule, written so that a SIMD group stops when its rays all
    /// have their answer.
    #[test]
    fn a_near_hit_stops_the_march() {
        let count = |o: Vec3, d: Vec3| {
            let c = Counting(&Open, std::cell::Cell::new(0));
            let hit = search(&c, o, d, 8, 4);
            (hit, c.1.get())
        };
        let o = Vec3::new(0.0, -0.9, 0.0);
        let (near, near_reads) = count(o, Vec3::new(0.2, -1.0, 0.0).normalize());
        let (sky, sky_reads) = count(o, Vec3::Y);
        assert_eq!(near.unwrap().truncate(), Vec3::ONE);
        // The floor point (0.0196, -1, 0) is 1.0002 from the centre.
        assert!((near.unwrap().w - 1.0002).abs() < 1e-3, "{near:?}");
        assert_eq!(near_reads, 7);
        assert_eq!(sky, None);
        assert_eq!(sky_reads, 10);
    }

    /// A box (red) in front of an open sky (blue).
    struct Floating(BoxInterior);

    impl CubeTexture for Floating {
        fn sample(&self, dir: Vec3) -> Vec4 {
            match self.0.entry(Vec3::ZERO, dir.normalize()) {
                Some((t, _)) => Vec4::new(1.0, 0.0, 0.0, t),
                None => Vec4::new(0.0, 0.0, 1.0, cubemap::BACKGROUND_DISTANCE),
            }
        }
    }

    /// Rays that sweep from the sky onto an object, as rays grazing a mirror's rim do, find it
    /// where they meet it: their first bracket's near end sees the background, where the
    /// secant step would stay at the far end and the bracket pass for a silhouette (with the
    /// secant there, 53 of these 182 rays escaped to the sky).
    #[test]
    fn rays_from_the_sky_onto_an_edge_find_it() {
        let object = Floating(BoxInterior {
            centre: Vec3::new(-1.0, 0.0, -1.0),
            rotation: Quat::IDENTITY,
            half: Vec3::splat(0.3),
        });
        let (mut checked, mut missed, mut worst) = (0, 0, 0.0f32);
        for i in 0..400 {
            let a = i as f32 * 0.37;
            // A point on a sphere of radius 0.5 about the centre, and a ray from it across
            // the box's edges.
            let o = 0.5 * Vec3::new(a.cos() * (a * 0.3).sin(), (a * 0.3).cos(), a.sin() * (a * 0.3).sin());
            let aim = object.0.centre + 0.4 * Vec3::new((a * 1.7).sin(), (a * 2.3).cos(), (a * 1.1).sin());
            let d = (aim - o).normalize();
            let Some((t, n)) = object.0.entry(o, d) else { continue };
            // Only where the centre sees the face the ray meets (the search's premise), and the
            // ray is still behind what the centre sees at the march's next step (a ray that
            // clips a corner between two steps is missed by any march).
            let behind = |s: f32| {
                let p = o + s * d;
                p.length() >= object.sample(p).w
            };
            let next = (1..=8).map(|k| 0.5 * k as f32 / (9 - k) as f32).find(|&s| s > t);
            if n.dot(o + t * d) >= 0.0 || !next.is_some_and(behind) {
                continue;
            }
            checked += 1;
            match search(&object, o, d, 8, 8) {
                Some(hit) => worst = worst.max((hit.w - (o + t * d).length()).abs()),
                None => missed += 1,
            }
        }
        assert!(checked > 50, "{checked} rays meet the box");
        assert_eq!(missed, 0, "{missed} of {checked} rays escaped");
        assert!(worst < 0.03, "hit distance off by {worst}");
    }

    /// A 10 m floor 0.5 below the probe under an open sky, rendered into `size`² faces as a
    /// capture would (each texel the floor point its centre sees, or the background).
    fn floor_capture(size: u32) -> (CubeImage, impl Fn(Vec3, Vec3) -> Option<Vec3>) {
        let hit = |o: Vec3, d: Vec3| -> Option<Vec3> {
            if d.y >= -1e-6 {
                return None;
            }
            let p = o + (-0.5 - o.y) / d.y * d;
            (p.x.abs() <= 5.0 && p.z.abs() <= 5.0).then_some(p)
        };
        let n = size as usize;
        let texels = (0..6 * n * n)
            .map(|i| {
                let (face, x, y) = (i / (n * n), i % n, (i / n) % n);
                let d = cubemap::face_direction(
                    face,
                    (x as f32 + 0.5) / size as f32,
                    (y as f32 + 0.5) / size as f32,
                );
                match hit(Vec3::ZERO, d.normalize()) {
                    Some(p) => Vec4::new(1.0, 0.0, 0.0, p.length()),
                    None => Vec4::new(0.0, 0.0, 1.0, cubemap::BACKGROUND_DISTANCE),
                }
            })
            .collect();
        (CubeImage { size, texels }, hit)
    }

    /// The rays that speckled a user's first scene: a mirror ball of radius 0.5 (the probe at
    /// its centre) on a 10 m floor, seen from 4 m, reflects the far floor at grazing angles.
    /// Each ray whose floor point the centre sees, two texels or more inside the floor's edge,
    /// finds the floor near that point, with glass's steps and a mirror's: before, the tail
    /// past the last step fell short of the floor from the ball's rim, and a crossing at a
    /// texel edge of the receding floor was taken for a silhouette (48 and 42 of these 1 394
    /// rays escaped at 64², 16 and 13 of 1 450 at 128², as isolated dark pixels).
    #[test]
    fn rays_to_a_grazing_floor_find_it() {
        for size in [64, 128] {
            let (cube, hit) = floor_capture(size);
            let texel = 4.0 / size as f32;
            for (linear, secant) in [DEFAULT_SEARCH_STEPS, MIRROR_SEARCH_STEPS] {
                let (mut checked, mut missed, mut worst) = (0, 0, 0.0f32);
                let camera = Vec3::new(0.0, 1.0, 4.0);
                for i in 0..70 {
                    for j in 0..70 {
                        let aim = Vec3::new(
                            0.55 * ((i as f32 + 0.5) / 35.0 - 1.0),
                            0.55 * ((j as f32 + 0.5) / 35.0 - 1.0),
                            0.0,
                        );
                        let view = (aim - camera).normalize();
                        let b = camera.dot(view);
                        let disc = b * b - camera.length_squared() + 0.25;
                        if disc < 0.0 {
                            continue;
                        }
                        let o = camera + (-b - disc.sqrt()) * view;
                        let r = view.reflect(o.normalize());
                        let Some(q) = hit(o, r) else { continue };
                        let u = q.normalize();
                        let inside = [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_Z]
                            .iter()
                            .all(|e| hit(Vec3::ZERO, (u + texel * *e).normalize()).is_some());
                        if !inside {
                            continue;
                        }
                        checked += 1;
                        match search(&cube, o, r, linear, secant) {
                            Some(found) if found.x == 1.0 => {
                                // The hit's distance from the centre against the floor point's.
                                worst = worst.max((found.w - q.length()).abs() / q.length());
                            }
                            _ => missed += 1,
                        }
                    }
                }
                assert!(checked > 500, "{checked} rays checked");
                assert_eq!(
                    missed, 0,
                    "{size}², steps ({linear}, {secant}): {missed} of {checked} rays missed the floor"
                );
                assert!(worst < 0.05, "{size}², steps ({linear}, {secant}): distance off by {worst}");
            }
        }
    }

    /// A silhouette stays one: in a room with boxes standing in it, rays from a ball about the
    /// probe that meet a point the centre sees find that point's surface (at 128²: 28 of 1 482
    /// rays find another, against 36 before the jump test and the step past the last; the
    /// misses are rays that graze an edge).
    #[test]
    fn boxes_in_a_room_keep_their_silhouettes() {
        let boxes = [
            (Vec3::new(1.2, -0.2, -1.0), Vec3::splat(0.3)),
            (Vec3::new(-1.0, 0.3, 1.3), Vec3::new(0.4, 0.2, 0.3)),
            (Vec3::new(0.2, -0.3, 1.8), Vec3::splat(0.2)),
        ];
        let room = Room { half: Vec3::new(4.0, 3.0, 4.0), centre: Vec3::new(0.0, 0.0, 0.0) };
        // The surface (0..6 the walls, 6.. a box) and distance along a ray.
        let hit = |o: Vec3, d: Vec3| {
            let (mut t, mut what) = room.hit(o, d);
            for (k, (c, h)) in boxes.iter().enumerate() {
                let inside = BoxInterior { centre: *c, rotation: Quat::IDENTITY, half: *h };
                if let Some((tb, _)) = inside.entry(o, d)
                    && tb > 0.0
                    && tb < t
                {
                    (t, what) = (tb, 6 + k);
                }
            }
            (t, what)
        };
        let size = 128u32;
        let n = size as usize;
        let texels = (0..6 * n * n)
            .map(|i| {
                let (face, x, y) = (i / (n * n), i % n, (i / n) % n);
                let d = cubemap::face_direction(
                    face,
                    (x as f32 + 0.5) / size as f32,
                    (y as f32 + 0.5) / size as f32,
                );
                let (t, what) = hit(Vec3::ZERO, d.normalize());
                Vec4::new(what as f32, 0.0, 0.0, t)
            })
            .collect();
        let cube = CubeImage { size, texels };
        let (mut checked, mut wrong) = (0, 0);
        for i in 0..3000 {
            let a = i as f32 * 0.731;
            let o = 0.5 * Vec3::new(a.sin() * (a * 0.37).cos(), (a * 0.37).sin(), a.cos() * (a * 0.37).cos());
            let d = Vec3::new((a * 2.3).cos(), (a * 1.9).sin(), (a * 1.3).cos() - 0.1).normalize();
            if d.dot(o) < 0.0 {
                continue;
            }
            let (t, what) = hit(o, d);
            let q = o + t * d;
            let (tc, _) = hit(Vec3::ZERO, q.normalize());
            if (tc - q.length()).abs() > 1e-3 * q.length() {
                continue;
            }
            checked += 1;
            if search(&cube, o, d, 8, 8).is_none_or(|found| found.x as usize != what) {
                wrong += 1;
            }
        }
        assert!(checked > 1000, "{checked} rays checked");
        assert!(wrong * 100 <= checked * 2, "{wrong} of {checked} rays found the wrong surface");
    }

    #[test]
    fn step_counts_are_clamped() {
        let (l, m) = CubeLookup::Search { linear_steps: 0, secant_steps: 1000 }.sanitized();
        assert_eq!(l, CubeLookup::Search { linear_steps: 1, secant_steps: MAX_SEARCH_STEPS });
        assert!(m.unwrap().contains("linear_steps: 0"));
        assert_eq!(CubeLookup::default().sanitized().1, None);
    }
}

//! Resolution from screen size: the face size an [`AutoResolution`] probe wants.
//!
//! A cube face should hold about as much detail as the screen shows of it. The objects that
//! sample a probe ([`ProbeSampler`]) are measured by their bounding boxes projected to the
//! screen; the largest on-screen extent `D` (pixels, the wider of the box's projected width
//! and height) over the active non-capture cameras sets the size `π·D/8`, rounded up to a
//! power of two: at the centre of a mirror sphere of diameter `D`, the reflected direction
//! turns `2 · 2/D` radians per pixel and a face spans `π/2` radians, so that size is one
//! texel per pixel there (the rim, compressed, gets more). Refraction magnifies by the lens:
//! a dielectric sampler's extent counts [`LENS_FACTOR`] times. Flat mirrors magnify more
//! than spheres; `max` caps them.
//!
//! Sizes grow at once and shrink only when `π·D/8` is below `SHRINK` of the current size
//! (hysteresis), so an object near a threshold does not rebuild its probe every frame. The
//! chosen size goes into [`WantedResolution`]; `capture` builds the new views in the next
//! frame and keeps the old cubemap bound until the new one is captured.

use bevy::camera::primitives::Aabb;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

use super::super::{AutoResolution, ProbeCapture, ProbeFaceCamera, ReflectionProbe, WantedResolution};
use super::{CaptureBudget, ProbeSampler, ProbeSchedule, ProbeUpdate};

/// How much more a dielectric sampler's extent counts than a mirror's: a glass object shows
/// what stands near it through a lens, silhouettes magnified (the edge of a box beside a glass
/// ball, `examples/glass_scene` at 720p, was a staircase of texels at the mirror's size and
/// smooth at twice it).
pub(super) const LENS_FACTOR: f32 = 2.0;

/// A probe shrinks only when its ideal size is below this fraction of its current size.
pub(super) const SHRINK: f32 = 0.4;

/// The size for on-screen diameter `diameter` (pixels), given the current size and the range.
pub(super) fn size(current: u32, diameter: f32, (min, max): (u32, u32)) -> u32 {
    let ideal = diameter * core::f32::consts::PI / 8.0;
    let wanted = if ideal.is_finite() {
        (ideal.ceil().max(1.0) as u32).checked_next_power_of_two().unwrap_or(max).clamp(min, max)
    } else {
        max
    };
    let current = current.clamp(min, max);
    if wanted > current || ideal < SHRINK * current as f32 { wanted } else { current }
}

/// A perspective view, for projecting boxes.
pub(super) struct View {
    transform: GlobalTransform,
    /// Tangent of half the vertical field of view, and the aspect ratio.
    tan_y: f32,
    aspect: f32,
    /// Viewport height in pixels.
    height: f32,
}

impl View {
    pub fn new(transform: GlobalTransform, fov: f32, aspect: f32, height: f32) -> Self {
        Self { transform, tan_y: (fov * 0.5).tan(), aspect, height }
    }

    /// On-screen extent in pixels (the wider of width and height, at most the viewport's) of
    /// a world-space box given by its corners (in [`corners`] order). The box is clipped at a
    /// plane just in front of the eye, so a box reaching behind the camera (a floor, or one
    /// around the eye) counts by what is in front; 0 when nothing of it is on screen.
    pub fn extent(&self, corners: &[Vec3; 8]) -> f32 {
        const NEAR: f32 = 1e-3;
        let eye = self.transform.translation();
        let (forward, right, up) = (*self.transform.forward(), *self.transform.right(), *self.transform.up());
        let view: [Vec3; 8] = corners.map(|c| {
            let d = c - eye;
            Vec3::new(d.dot(right), d.dot(up), d.dot(forward))
        });
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        let mut add = |p: Vec3| {
            let s = p.truncate() / (p.z * self.tan_y);
            (lo, hi) = (lo.min(s), hi.max(s));
        };
        for (i, &p) in view.iter().enumerate() {
            if p.z >= NEAR {
                add(p);
            }
            // The box's edges join corners that differ in one bit; add where they cross the plane.
            for bit in [1, 2, 4] {
                let q = view[i ^ bit];
                if i & bit == 0 && (p.z - NEAR) * (q.z - NEAR) < 0.0 {
                    add(p.lerp(q, (NEAR - p.z) / (q.z - p.z)));
                }
            }
        }
        if !lo.x.is_finite() || lo.x > self.aspect || hi.x < -self.aspect || lo.y > 1.0 || hi.y < -1.0 {
            return 0.0;
        }
        // Only what is on screen counts.
        let screen = Vec2::new(self.aspect, 1.0);
        let (lo, hi) = (lo.max(-screen), hi.min(screen));
        (hi - lo).max_element() * self.height * 0.5
    }
}

/// The eight corners of a local box (`centre`, half extents `half`) under `transform`.
pub(crate) fn corners(transform: &GlobalTransform, centre: Vec3, half: Vec3) -> [Vec3; 8] {
    core::array::from_fn(|i| {
        let sign = Vec3::new(
            if i & 1 == 0 { -1.0 } else { 1.0 },
            if i & 2 == 0 { -1.0 } else { 1.0 },
            if i & 4 == 0 { -1.0 } else { 1.0 },
        );
        transform.transform_point(centre + sign * half)
    })
}

type ViewItem<'a> = (&'a Camera, &'a GlobalTransform, &'a Projection);

type AutoProbeItem<'a> = (
    Entity,
    Ref<'a, AutoResolution>,
    &'a ReflectionProbe,
    &'a ProbeSchedule,
    &'a ProbeCapture,
    Option<&'a WantedResolution>,
);

/// Writes each [`AutoResolution`] probe's size into its [`WantedResolution`] (when it differs).
/// Paused probes and converged `Once` probes keep their size (a new size would need new
/// captures), and so does every probe while no camera can measure it.
pub(super) fn choose_resolutions(
    mut commands: Commands,
    probes: Query<AutoProbeItem>,
    samplers: Query<(&ProbeSampler, &GlobalTransform, Option<&Aabb>, &InheritedVisibility)>,
    views: Query<ViewItem, (With<Camera3d>, Without<ProbeFaceCamera>)>,
    budget: Res<CaptureBudget>,
) {
    if probes.is_empty() {
        return;
    }
    // An automatic size stays within the texel budget (a larger face would render alone in
    // its frame; 0 means no limit, as in the scheduler).
    let texels = if budget.texels_per_frame == 0 { u64::MAX } else { budget.texels_per_frame };
    let fits = (1u32..=15).rev().map(|k| 1u32 << k).find(|&n| (n as u64).pow(2) <= texels).unwrap_or(1);
    let views: Vec<View> = views
        .iter()
        .filter(|(c, ..)| c.is_active)
        .filter_map(|(camera, transform, projection)| {
            let Projection::Perspective(p) = projection else { return None };
            let size = camera.physical_viewport_size()?.as_vec2();
            (size.y > 0.0).then(|| View::new(*transform, p.fov, size.x / size.y, size.y))
        })
        .collect();
    if views.is_empty() {
        return;
    }
    // The largest extent of each named probe's samplers (0 for samplers that are hidden).
    let mut largest: HashMap<Entity, f32> = HashMap::default();
    for (sampler, transform, aabb, visible) in &samplers {
        if !probes.contains(sampler.probe) {
            continue;
        }
        let extent = if visible.get() {
            let (centre, half) = super::local_box(aabb);
            let corners = corners(transform, centre, half);
            let lens = if sampler.ior.is_some() { LENS_FACTOR } else { 1.0 };
            lens * views.iter().map(|v| v.extent(&corners)).fold(0.0, f32::max)
        } else {
            0.0
        };
        let e = largest.entry(sampler.probe).or_insert(0.0);
        *e = e.max(extent);
    }
    for (entity, auto, probe, schedule, capture, wanted) in &probes {
        if auto.is_changed() && (auto.min > auto.max || auto.min == 0) {
            let (min, max) = auto.range();
            warn!(
                "AutoResolution on {entity}: min {} and max {} are not an ascending range; using {min}..={max}",
                auto.min, auto.max
            );
        }
        if probe.update == ProbeUpdate::Paused || (probe.update == ProbeUpdate::Once && schedule.ready) {
            continue;
        }
        let Some(&largest) = largest.get(&entity) else {
            // Nothing says how the probe is seen: keep its own resolution (clamped).
            if wanted.is_some() {
                commands.entity(entity).remove::<WantedResolution>();
            }
            continue;
        };
        let current = wanted.map_or(capture.settings.resolution, |w| w.0);
        let (min, max) = auto.range();
        let new = WantedResolution(size(current, largest, (min.min(fits), max.min(fits))));
        if wanted != Some(&new) {
            commands.entity(entity).insert(new);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_follow_the_diameter_with_hysteresis() {
        let r = (32, 256);
        // π·D/8: D = 100 px → 39.3 → 64.
        assert_eq!(size(32, 100.0, r), 64);
        // Growing is immediate, and capped.
        assert_eq!(size(64, 300.0, r), 128);
        assert_eq!(size(64, 10_000.0, r), 256);
        assert_eq!(size(64, f32::INFINITY, r), 256);
        // 128 stays until π·D/8 < 0.4 · 128 = 51.2 (D < 130.4), then goes to 64.
        assert_eq!(size(128, 140.0, r), 128);
        assert_eq!(size(128, 120.0, r), 64);
        // Nothing on screen: the minimum.
        assert_eq!(size(128, 0.0, r), 32);
    }

    #[test]
    fn ranges_are_powers_of_two_and_ascending() {
        let range = |min, max| AutoResolution { min, max }.range();
        assert_eq!(range(20, 300), (32, 256));
        assert_eq!(range(256, 32), (32, 256));
        assert_eq!(range(0, 0), (1, 1));
        assert_eq!(range(200, 130), (128, 128));
    }

    #[test]
    fn extents_are_projected_box_sizes() {
        let at =
            |z: f32| GlobalTransform::from(Transform::from_xyz(0.0, 0.0, z).looking_at(Vec3::ZERO, Vec3::Y));
        let view = |z| View::new(at(z), core::f32::consts::FRAC_PI_2, 1.0, 200.0);
        let unit = |x: f32| corners(&GlobalTransform::from_xyz(x, 0.0, 0.0), Vec3::ZERO, Vec3::ONE);
        // A cube of side 2 whose front face is 9 away, under a 90° field of view, 200 px high:
        // the front face spans 2/9 of the half-height tangent range on each side.
        let d = view(10.0).extent(&unit(0.0));
        assert!((d - 2.0 / 9.0 * 100.0).abs() < 1e-3, "{d}");
        assert_eq!(view(0.5).extent(&unit(0.0)), 200.0, "eye inside: the whole view");
        assert_eq!(view(10.0).extent(&unit(30.0)), 0.0, "off screen");
        let away =
            GlobalTransform::from(Transform::from_xyz(0.0, 0.0, 10.0).looking_at(Vec3::Z * 20.0, Vec3::Y));
        let away = View::new(away, core::f32::consts::FRAC_PI_2, 1.0, 200.0);
        assert_eq!(away.extent(&unit(0.0)), 0.0, "behind the eye");
        // A long slab under the eye, reaching behind it: its part in front fills the lower half.
        let slab = corners(&GlobalTransform::from_xyz(0.0, -1.0, 5.0), Vec3::ZERO, Vec3::new(1.0, 0.1, 20.0));
        let d = view(10.0).extent(&slab);
        assert!(d > 90.0 && d <= 200.0, "{d}");
    }
}

//! Where approximations break: IOR 1, grazing and normal incidence, total internal reflection
//! with the eye inside, broken normals, extreme indices, bad values, feedback between
//! refractive probes. Every readback is checked for NaN/Inf and unexpected black texels.
//!
//! What the tests check (each readback counted for NaN/Inf and black texels): IOR 1 is
//! invisible; normal incidence (4 %) and a 89.9° grazing view; the eye inside glass (total
//! internal reflection); zero and NaN mesh normals; IOR 1.0001 and 3.0, Abbe number 5;
//! out-of-range material values clamped, a sphere exit with a NaN radius falling back to `Auto`;
//! two refractive probes feeding back for 300 frames; images of your own that are not cube
//! textures as a material's `environment` (an equirectangular image, six layers without a cube
//! view, a missing file): the app keeps running, the box beside shows its colour, the balls
//! render black, and the six layers given a cube view are put back (that ball then shows the
//! cubemap's colour); meshes kept on the GPU only (a torus asking for its exit map, a ball
//! spawned after its mesh was extracted) refract at one interface as predicted instead of
//! panicking; a material whose probe is despawned lets go of its cubemap, sky and slot (also
//! once a new probe takes the slot); a scene camera's flat (2D) skybox is not bound as the
//! probes' sky (the glass shows the clear colour, the box beside its own); rough glass with the
//! eye or a point light inside stays finite and bounded.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy_prism::headless::{HeadlessRenderer, LinearImage};
use bevy_prism::optics::{self, SurfaceOptics};
use bevy_prism::prelude::*;

use crate::common::*;

fn settle(r: &mut HeadlessRenderer, name: &str) -> LinearImage {
    let view = settle_any(r, name);
    assert_eq!(bad_texels(&view), (0, 0), "NaN/Inf or black texels");
    view
}

/// [`settle`] where black texels are predicted (light trapped inside an object).
fn settle_any(r: &mut HeadlessRenderer, name: &str) -> LinearImage {
    settle_shaders(r, 20);
    r.step(2);
    assert!(r.exit_requested().is_none(), "render error");
    let view = r.read_main_view().unwrap();
    dump(name, &view);
    assert_eq!(view.non_finite_count(), 0, "NaN/Inf texels");
    view
}

/// IOR 1 without dispersion or tint: the sphere is invisible, the image equals the scene
/// without it on every pixel away from the backdrop's edges (which the cubemap's texels blur;
/// the backdrop is far, so the probe's viewpoint, the sphere centre, adds little parallax).
#[test]
fn ior_one_is_invisible() {
    let backdrop = Backdrop::quadrants(400.0, 1000.0);
    let render = |with_sphere: bool| {
        let mut r = renderer();
        backdrop.spawn(&mut r);
        if with_sphere {
            let m = RefractiveMaterial { ior: 1.0, abbe: f32::INFINITY, ..RefractiveMaterial::glass() };
            spawn_refractive_sphere(&mut r, Vec3::ZERO, 1.0, m, 128);
        }
        spawn_camera(&mut r, Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO);
        settle(&mut r, if with_sphere { "ior_one_with" } else { "ior_one_without" })
    };
    let (with, without) = (render(true), render(false));
    let (compared, bad) = compare_robust(&with, |x, y| Some(rgb(without.get(x, y))), 0.02);
    assert!(compared > with.pixels.len() * 3 / 4, "{compared} pixels compared");
    assert!(bad.is_empty(), "{} pixels differ, e.g. {:?}", bad.len(), &bad[..bad.len().min(5)]);
}

/// A glass pane seen head-on reflects exactly 4 % (exact Fresnel, n = 1.5) and transmits
/// 96 %; seen at 89.9° from its normal it reflects almost everything. No NaN at either.
#[test]
fn normal_and_grazing_incidence() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let material = RefractiveMaterial { ior: 1.5, abbe: f32::INFINITY, ..RefractiveMaterial::glass() };
    let optics = material.optics();
    for (eye, label) in [
        (Vec3::new(0.3, 0.2, 4.0), "normal"),
        (Vec3::new(0.0, 4.0 * 89.9f32.to_radians().cos(), 4.0 * 89.9f32.to_radians().sin()), "grazing"),
    ] {
        let mut r = renderer();
        backdrop.spawn(&mut r);
        // A pane through the origin: in z = 0 (normal +Z) head-on, in y = 0 (normal +Y) grazing.
        // Grazing: a larger pane, from behind the eye to short of the backdrop.
        let (normal, half) = if label == "normal" { (Vec3::Z, 1.5) } else { (Vec3::Y, 5.0) };
        let pane = Plane3d::new(normal, Vec2::splat(half));
        let m = mesh(&mut r, pane);
        let mat = refractive(&mut r, material.clone());
        r.world_mut().spawn((m, mat, ReflectionProbe { resolution: 128, ..default() }, Transform::IDENTITY));
        let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
        let view = settle(&mut r, label);
        let predict = |x, y| {
            let dir = pixel_ray(&camera, x, y, VIEW);
            let t = -eye.dot(normal) / dir.dot(normal);
            let p = eye + dir * t;
            // Closer than the camera's near plane (0.1 in depth) the pane is clipped.
            let depth = t * dir.dot(*camera.forward());
            Some(if t > 0.0 && depth > 0.1 && p.abs().max_element() <= half {
                optics.shade_at(p, dir, normal, t, |o, d| backdrop.radiance(o, d))
            } else {
                backdrop.radiance(eye, dir)
            })
        };
        if label == "normal" {
            // 0.03: the cubemap's bilinear filtering blurs the quadrant edges over one texel.
            assert_matches(&view, predict, 0.03, 2.0);
            // The centre pixel: 0.96 of what is behind, 0.04 of the sky behind the eye.
            let centre = rgb(view.get(VIEW / 2, VIEW / 2));
            let behind = backdrop.radiance(Vec3::ZERO, (Vec3::ZERO - eye).normalize());
            let f = optics::fresnel_exact(1.0, 1.0, 1.5);
            assert!((f - 0.04).abs() < 1e-6);
            assert!(near(centre, (1.0 - f) * behind + f * SKY, 0.03), "centre {centre}");
        } else {
            // The pane is a sliver around the horizon row: compare the rows it covers.
            let (compared, bad) = compare_robust(&view, predict, 0.03);
            assert!(
                compared > 0 && bad.len() * 50 <= compared,
                "{label}: {} of {compared} differ: {:?}",
                bad.len(),
                &bad[..bad.len().min(5)]
            );
        }
    }
}

/// The eye inside a glass sphere: rays hitting the surface beyond the critical angle (41.8°)
/// are totally reflected; the others refract out. Both regions match the prediction. Inside
/// a sphere a totally reflected ray meets the surface at the same angle every time: it is
/// trapped, and the view there is black, as ray tracing predicts (and reality shows).
#[test]
fn eye_inside_glass_sees_total_internal_reflection() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let material = RefractiveMaterial { ior: 1.5, abbe: f32::INFINITY, ..RefractiveMaterial::glass() };
    let optics = material.optics();
    let mut r = renderer();
    backdrop.spawn(&mut r);
    // Seen from inside, the reflections magnify the environment several times: a fine cubemap
    // keeps its texel blur within the robust radius.
    spawn_refractive_sphere(&mut r, Vec3::ZERO, 2.0, material, 512);
    // 70 % of the radius off-centre, looking along the wall: the view straight ahead meets the
    // glass at 44°, just beyond the critical angle; rays turned away from the wall meet it
    // more steeply and leave, rays turned towards it are totally reflected.
    let eye = Vec3::new(0.0, 0.0, 1.4);
    let camera = spawn_camera(&mut r, eye, Vec3::new(-2.0, 0.0, 1.4));
    let view = settle_any(&mut r, "inside");
    let critical = optics::critical_angle(1.5, 1.0).unwrap();
    let mut tir = 0;
    let predict = |x, y| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        // From inside, the exit point: the far root of the ray-sphere equation.
        let b = eye.dot(dir);
        let t = -b + (b * b - eye.length_squared() + 4.0).sqrt();
        let p = eye + dir * t;
        let interior = bevy_prism::optics::exit::SphereInterior { centre: Vec3::ZERO, radius: 2.0 };
        let env = bevy_prism::optics::lookup::by_throughput(|o, d| backdrop.radiance(o, d), Vec3::ZERO);
        Some(optics.shade_through(p, dir, p, t, Some(&interior), &env))
    };
    for y in 0..VIEW {
        for x in 0..VIEW {
            let dir = pixel_ray(&camera, x, y, VIEW);
            let b = eye.dot(dir);
            let p = eye + dir * (-b + (b * b - eye.length_squared() + 4.0).sqrt());
            tir += (dir.dot(p.normalize()).acos() > critical) as usize;
        }
    }
    assert!(tir > (VIEW * VIEW / 10) as usize && tir < (VIEW * VIEW * 9 / 10) as usize, "{tir} TIR pixels");
    // 5 %: near the critical angle the reflections magnify the backdrop's edges, and their
    // texel blur, beyond the 2-pixel allowance.
    assert_matches(&view, predict, 0.03, 5.0);
}

/// Rough glass where its approximations break: the eye inside a rough sphere (roughness 0.4,
/// total internal reflection beyond 41.8°) beside a point light inside it, and a sphere of
/// roughness 1 seen from outside with the light at its centre and rays at grazing angles on
/// its rim. No NaN; outside, no black texel; nothing brighter than the brightest radiance in
/// the scene (the backdrop's 0.9: a light inside glass lights no highlight on it, since every
/// facet faces away from it); inside, the view is not black where rays leave (more than a
/// tenth of it).
#[test]
fn rough_glass_with_the_eye_or_a_light_inside_stays_bounded() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let brightest = 0.9 + 0.02;
    for (roughness, eye, target) in [
        (0.4, Vec3::new(0.0, 0.0, 1.4), Vec3::new(-2.0, 0.0, 1.4)),
        (1.0, Vec3::new(0.0, 0.0, 6.0), Vec3::ZERO),
    ] {
        let inside = eye.length() < 2.0;
        let mut r = renderer();
        backdrop.spawn(&mut r);
        let material = RefractiveMaterial { roughness, ior: 1.5, ..RefractiveMaterial::glass() };
        spawn_refractive_sphere(&mut r, Vec3::ZERO, 2.0, material, 64);
        r.world_mut().spawn((
            PointLight { intensity: 1e6, range: 20.0, shadow_maps_enabled: true, ..default() },
            Transform::from_translation(if inside { Vec3::new(-0.5, 0.3, 0.8) } else { Vec3::ZERO }),
        ));
        spawn_camera(&mut r, eye, target);
        let view = if inside {
            settle_any(&mut r, &format!("rough_inside_{roughness}"))
        } else {
            settle(&mut r, &format!("rough_light_inside_{roughness}"))
        };
        let max = view.pixels.iter().map(|p| p.truncate().max_element()).fold(0.0, f32::max);
        assert!(max <= brightest, "roughness {roughness}: a texel of {max}");
        let lit = view.pixels.iter().filter(|p| p.truncate().max_element() > 0.02).count();
        assert!(lit * 10 > view.pixels.len(), "roughness {roughness}: only {lit} texels are not black");
    }
}

/// A mesh with zero-length and NaN normals renders finite colours: such texels shade as if
/// the surface faced the eye (straight through, the sky reflected back).
#[test]
fn broken_normals_render_finite() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let material = RefractiveMaterial { ior: 1.5, abbe: f32::INFINITY, ..RefractiveMaterial::glass() };
    let optics: SurfaceOptics = material.optics();
    let mut r = renderer();
    backdrop.spawn(&mut r);
    let quad = |x0: f32, normal: [f32; 3]| {
        let mut m = Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::default());
        let p = [[x0, -1.0, 0.0], [x0 + 1.5, -1.0, 0.0], [x0 + 1.5, 1.0, 0.0], [x0, 1.0, 0.0]];
        m.insert_attribute(Mesh::ATTRIBUTE_POSITION, p.to_vec());
        m.insert_attribute(Mesh::ATTRIBUTE_NORMAL, vec![normal; 4]);
        m.insert_indices(Indices::U32(vec![0, 1, 2, 0, 2, 3]));
        m
    };
    let probe =
        r.world_mut().spawn((ReflectionProbe { resolution: 64, ..default() }, Transform::IDENTITY)).id();
    for (x0, normal) in [(-1.6, [0.0, 0.0, 0.0]), (0.1, [f32::NAN, 0.0, f32::NAN])] {
        let m = mesh(&mut r, quad(x0, normal));
        let mat = refractive(&mut r, material.clone());
        let e = r.world_mut().spawn((m, mat, Transform::IDENTITY)).id();
        r.world_mut().entity_mut(probe).add_child(e);
    }
    let eye = Vec3::new(0.0, 0.0, 4.0);
    let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
    let view = settle(&mut r, "normals");
    let predict = |x, y| {
        let dir = pixel_ray(&camera, x, y, VIEW);
        let p = eye + dir * (-eye.z / dir.z);
        let on_quad = p.y.abs() <= 1.0 && ((-1.6..=-0.1).contains(&p.x) || (0.1..=1.6).contains(&p.x));
        Some(if on_quad {
            optics.shade_at(p, dir, Vec3::ZERO, 4.0, |o, d| backdrop.radiance(o, d))
        } else {
            backdrop.radiance(eye, dir)
        })
    };
    assert_matches(&view, predict, 0.03, 1.0);
}

/// Indices just above 1 and far above glass, and an extreme Abbe number, render as predicted.
#[test]
fn extreme_indices_and_dispersion() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    for material in [
        RefractiveMaterial { ior: 1.0001, abbe: f32::INFINITY, ..RefractiveMaterial::glass() },
        RefractiveMaterial { ior: 3.0, abbe: f32::INFINITY, ..RefractiveMaterial::glass() },
        RefractiveMaterial { ior: 1.5, abbe: 5.0, ..RefractiveMaterial::glass() },
    ] {
        let optics = material.optics();
        let mut r = renderer();
        backdrop.spawn(&mut r);
        spawn_refractive_sphere(&mut r, Vec3::ZERO, 1.0, centre_lookup(material.clone()), 128);
        let camera = spawn_camera(&mut r, Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO);
        let view = settle(&mut r, &format!("extreme_{}", material.ior));
        assert_matches(&view, predict_sphere(&backdrop, &optics, &camera, Vec3::ZERO, 1.0), 0.04, 2.5);
    }
}

/// Out-of-range material values are reported naming the value and clamped; the scene renders
/// finite colours.
#[test]
fn bad_material_values_are_clamped() {
    let cases = [
        (RefractiveMaterial { ior: -1.0, ..default() }, "ior -1"),
        (RefractiveMaterial { ior: 0.0, ..default() }, "ior 0"),
        (RefractiveMaterial { ior: f32::NAN, ..default() }, "ior NaN"),
        (RefractiveMaterial { abbe: -3.0, ..default() }, "abbe -3"),
        (RefractiveMaterial { abbe: 0.0, ..default() }, "abbe 0"),
        (RefractiveMaterial { tint: Color::linear_rgb(f32::NAN, 0.0, 0.0), ..default() }, "tint"),
        (RefractiveMaterial { reflectance: 2.0, ..default() }, "reflectance 2"),
        (RefractiveMaterial { roughness: f32::NAN, ..default() }, "roughness NaN"),
        (RefractiveMaterial { roughness: -0.5, ..default() }, "roughness -0.5"),
        (RefractiveMaterial { roughness: 3.0, ..RefractiveMaterial::mirror() }, "roughness 3"),
        (
            RefractiveMaterial {
                exit: bevy_prism::optics::ExitSurface::Sphere { centre: Vec3::ZERO, radius: f32::NAN },
                attenuation_distance: 0.5,
                ..default()
            },
            "has no finite inside",
        ),
    ];
    for (material, message) in &cases {
        let (clean, problems) = material.sanitized();
        assert!(problems.iter().any(|p| p.contains(message)), "{message}: {problems:?}");
        assert!(clean.sanitized().1.is_empty(), "sanitising twice changes nothing");
        let o = clean.optics();
        assert!(o.samples.iter().all(|(w, n)| w.is_finite() && n.is_finite() && *n >= 1.0));
        assert!(o.tint.is_finite());
    }
    let mut r = renderer();
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    backdrop.spawn(&mut r);
    for (i, (material, _)) in cases.iter().enumerate() {
        let x = i as f32 * 0.8 - 2.4;
        spawn_refractive_sphere(&mut r, Vec3::new(x, 0.0, 0.0), 0.35, material.clone(), 16);
    }
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 6.0), Vec3::ZERO);
    settle(&mut r, "bad_materials");
}

/// Two refractive probes facing each other feed back through each other's cubemaps for 300
/// frames: the image stays finite and bounded by the brightest radiance in the scene.
#[test]
fn facing_refractive_probes_stay_bounded() {
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let mut r = renderer();
    backdrop.spawn(&mut r);
    for x in [-0.6, 0.6] {
        let m = RefractiveMaterial { reflectance: 0.3, ..RefractiveMaterial::glass() };
        spawn_refractive_sphere(&mut r, Vec3::new(x, 0.0, 0.0), 0.5, m, 16);
    }
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO);
    settle_shaders(&mut r, 20);
    let brightest = 0.9 + 1e-3;
    let mut last = None;
    for frame in 0..300 {
        r.step(1);
        if frame % 50 == 49 {
            let view = r.read_main_view().unwrap();
            assert_eq!(bad_texels(&view), (0, 0), "frame {frame}");
            let max = view.pixels.iter().map(|p| p.truncate().max_element()).fold(0.0, f32::max);
            assert!(max <= brightest, "frame {frame}: {max} exceeds the scene's radiance");
            last = Some(view);
        }
    }
    // Converged: the last two frames agree.
    r.step(1);
    let again = r.read_main_view().unwrap();
    let drift = again
        .pixels
        .iter()
        .zip(&last.unwrap().pixels)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max);
    assert!(drift < 0.01, "still changing after 300 frames: {drift}");
}

/// Images of your own that are not cube textures as a material's `environment` (an
/// equirectangular image passed as it is, six layers without a cube view) and a file that does
/// not exist: the app keeps running (a wgpu validation error would quit it), the box beside
/// shows its colour and the three glass balls render black; the six layers given a cube view
/// afterwards are put back, and that ball then shows the cubemap's one colour (reflected and
/// transmitted light together: a uniform environment seen through clear glass).
#[test]
fn environments_that_are_not_cubemaps_are_set_aside() {
    use bevy::render::render_resource::{TextureViewDescriptor, TextureViewDimension};
    let colour = Vec3::new(0.6, 0.3, 0.1);
    let mut r = renderer();
    let mut flat = solid_cube(&[colour; 6], 8);
    let size = bevy::render::render_resource::Extent3d { width: 8, height: 48, depth_or_array_layers: 1 };
    flat.reinterpret_size(size).unwrap();
    flat.texture_view_descriptor = None;
    let mut layers = solid_cube(&[colour; 6], 8);
    layers.texture_view_descriptor = None;
    let (flat, layers) = {
        let mut images = r.world_mut().resource_mut::<Assets<Image>>();
        (images.add(flat), images.add(layers))
    };
    let missing = r.world().resource::<AssetServer>().load::<Image>("no/such/cube.exr");
    let eye = Vec3::new(0.0, 0.0, 5.0);
    let centres = [Vec3::new(-1.2, 0.0, 0.0), Vec3::ZERO, Vec3::new(1.2, 0.0, 0.0)];
    for (centre, environment) in centres.iter().zip([flat, layers.clone(), missing]) {
        let material = RefractiveMaterial { environment: Some(environment), ..RefractiveMaterial::glass() };
        let m = mesh(&mut r, sphere(0.4));
        let mat = refractive(&mut r, material);
        r.world_mut().spawn((m, mat, Transform::from_translation(*centre)));
    }
    let (box_centre, box_colour) = (Vec3::new(0.0, 1.1, 0.0), Vec3::new(0.2, 0.7, 0.3));
    spawn_box(&mut r, box_centre, 0.5, box_colour);
    let camera = spawn_camera(&mut r, eye, Vec3::ZERO);
    // The mean colour of the pixels whose rays pass within `radius` of `centre`.
    let seen = |view: &LinearImage, centre: Vec3, radius: f32| {
        let pixels: Vec<Vec3> = (0..VIEW * VIEW)
            .filter(|i| {
                hit_sphere(eye, pixel_ray(&camera, i % VIEW, i / VIEW, VIEW), centre, radius).is_some()
            })
            .map(|i| rgb(view.get(i % VIEW, i / VIEW)))
            .collect();
        assert!(pixels.len() >= 4, "only {} pixels near {centre}", pixels.len());
        pixels.iter().sum::<Vec3>() / pixels.len() as f32
    };

    let view = settle_any(&mut r, "environments_set_aside");
    assert!(near(seen(&view, box_centre, 0.15), box_colour, 0.02), "the box beside");
    for centre in centres {
        let ball = seen(&view, centre, 0.2);
        assert!(ball.max_element() < 0.02, "ball at {centre} shows {ball} without its environment");
    }

    r.world_mut().resource_mut::<Assets<Image>>().get_mut(&layers).unwrap().texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::Cube), ..default() });
    let view = settle_any(&mut r, "environment_put_back");
    let ball = seen(&view, centres[1], 0.2);
    assert!(near(ball, colour, 0.03), "the ball with its cube view back shows {ball}, not {colour}");
    assert!(seen(&view, centres[0], 0.2).max_element() < 0.02, "the flat image stays set aside");
}

/// Meshes whose data Bevy keeps on the GPU only (`RenderAssetUsages::RENDER_WORLD`): a glass
/// torus that asks for its mesh exit map (built a frame after the mesh left the main world;
/// on a layer no camera sees) and a glass ball spawned with such a mesh after it was
/// extracted (`Auto` cannot read its vertices) both refract at one interface, with an error,
/// instead of panicking as reading their vertices did before 2026-12-21; the ball shows what
/// one interface predicts.
#[test]
fn meshes_kept_on_the_gpu_only_refract_at_one_interface() {
    use bevy::camera::visibility::RenderLayers;
    use bevy_prism::optics::ExitSurface;
    let gpu_only = |mut m: Mesh| {
        m.asset_usage = RenderAssetUsages::RENDER_WORLD;
        m
    };
    let backdrop = Backdrop::quadrants(6.0, 20.0);
    let mut r = renderer();
    backdrop.spawn(&mut r);
    let glass = centre_lookup(RefractiveMaterial { abbe: f32::INFINITY, ..RefractiveMaterial::glass() });
    let torus_mesh = mesh(&mut r, gpu_only(Torus::new(0.2, 0.4).mesh().build()));
    let torus_material = refractive(&mut r, RefractiveMaterial { exit: ExitSurface::Mesh, ..glass.clone() });
    let torus =
        r.world_mut().spawn((torus_mesh, torus_material, RenderLayers::layer(1), Transform::IDENTITY)).id();
    let ball_mesh = mesh(&mut r, gpu_only(sphere(0.5)));
    r.step(3);
    let ball_material = refractive(&mut r, glass.clone());
    let probe = ReflectionProbe { resolution: 64, ..default() };
    let ball = r.world_mut().spawn((ball_mesh, ball_material, probe, Transform::IDENTITY)).id();
    let camera = spawn_camera(&mut r, Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO);
    let view = settle(&mut r, "gpu_only_meshes");
    let exit_of = |r: &HeadlessRenderer, e: Entity| {
        let handle = r.world().get::<MeshMaterial3d<RefractiveMaterial>>(e).unwrap();
        r.world().resource::<Assets<RefractiveMaterial>>().get(handle).unwrap().binding.exit
    };
    assert_eq!(exit_of(&r, torus), ExitSurface::None);
    assert_eq!(exit_of(&r, ball), ExitSurface::None);
    let optics = glass.optics();
    assert_matches(&view, predict_sphere_single(&backdrop, &optics, &camera, Vec3::ZERO, 0.5), 0.03, 1.0);
}

/// A material whose probe is despawned lets go of what the probe bound (its cubemap, sky and
/// probe-table slot: kept, they held the dead probe's cubemap alive and pointed at a row the
/// next probe takes), also once a new probe has taken that row; the scene goes on rendering.
#[test]
fn a_material_lets_go_of_a_despawned_probe() {
    let mut r = renderer();
    Backdrop::quadrants(6.0, 20.0).spawn(&mut r);
    let probe =
        r.world_mut().spawn((ReflectionProbe { resolution: 16, ..default() }, Transform::IDENTITY)).id();
    let m = mesh(&mut r, sphere(0.5));
    let mat = refractive(&mut r, RefractiveMaterial::glass());
    let ball = r.world_mut().spawn((m, mat, UseProbe(probe), Transform::IDENTITY)).id();
    spawn_camera(&mut r, Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO);
    let material = |r: &HeadlessRenderer| {
        let handle = r.world().get::<MeshMaterial3d<RefractiveMaterial>>(ball).unwrap();
        let m = r.world().resource::<Assets<RefractiveMaterial>>().get(handle).unwrap();
        (m.binding.environment.clone(), m.binding.sky.clone(), m.binding.probe_slot)
    };
    settle(&mut r, "probe_bound");
    assert!(material(&r).0.is_some() && material(&r).2.is_some(), "bound to its probe");
    r.world_mut().despawn(probe);
    r.step(2);
    assert_eq!(material(&r), (None, None, None), "the despawned probe's binding stays");
    let other = r
        .world_mut()
        .spawn((ReflectionProbe { resolution: 16, ..default() }, Transform::from_xyz(2.0, 0.0, 0.0)))
        .id();
    let view = settle_any(&mut r, "probe_gone");
    assert_eq!(material(&r), (None, None, None), "bound to {other}, which it does not use");
    assert_eq!(view.non_finite_count(), 0);
}

/// A scene camera's skybox that is not a cube texture (a 2D image; Bevy's skybox warns and
/// draws none) is never bound as the probes' sky: nothing quits, the box beside shows its
/// colour, and the glass ball's escaping rays show the clear colour (sky) it captured.
#[test]
fn a_flat_skybox_is_not_bound_as_a_probe_sky() {
    use bevy::core_pipeline::Skybox;
    let mut flat = solid_cube(&[Vec3::new(0.6, 0.3, 0.1); 6], 8);
    let size = bevy::render::render_resource::Extent3d { width: 8, height: 48, depth_or_array_layers: 1 };
    flat.reinterpret_size(size).unwrap();
    flat.texture_view_descriptor = None;
    let mut r = renderer();
    let flat = r.world_mut().resource_mut::<Assets<Image>>().add(flat);
    let (box_centre, box_colour) = (Vec3::new(0.0, 1.1, 0.0), Vec3::new(0.2, 0.7, 0.3));
    spawn_box(&mut r, box_centre, 0.5, box_colour);
    let material = centre_lookup(RefractiveMaterial { abbe: f32::INFINITY, ..RefractiveMaterial::glass() });
    spawn_refractive_sphere(&mut r, Vec3::ZERO, 0.4, material, 16);
    let eye = Vec3::new(0.0, 0.0, 5.0);
    let camera = Transform::from_translation(eye).looking_at(Vec3::ZERO, Vec3::Y);
    let projection = Projection::Perspective(PerspectiveProjection { fov: FOV, ..default() });
    let skybox = Skybox { image: Some(flat), brightness: 1000.0, ..default() };
    let bundle = r.main_camera();
    r.world_mut().spawn((bundle, projection, camera, skybox));
    let view = settle_any(&mut r, "flat_skybox");
    let at = |centre: Vec3, radius: f32| {
        let pixels: Vec<Vec3> = (0..VIEW * VIEW)
            .filter(|i| {
                hit_sphere(eye, pixel_ray(&camera, i % VIEW, i / VIEW, VIEW), centre, radius).is_some()
            })
            .map(|i| rgb(view.get(i % VIEW, i / VIEW)))
            .collect();
        pixels.iter().sum::<Vec3>() / pixels.len().max(1) as f32
    };
    assert!(near(at(box_centre, 0.15), box_colour, 0.02), "the box beside shows {}", at(box_centre, 0.15));
    // Straight through the ball's centre: the sky behind it (the box is above).
    assert!(near(at(Vec3::ZERO, 0.1), SKY, 0.05), "the ball's centre shows {}", at(Vec3::ZERO, 0.1));
}

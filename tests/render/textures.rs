//! Textures on a `RefractiveMaterial`: tint, base colour, roughness and a tangent-space
//! normal map, read at the mesh's UVs.
//!
//! What the tests check, on flat mirrors facing the camera with a cubemap of their own (read by
//! direction, so every pixel's colour is predicted from its reflected ray): a normal map tilts
//! each half of the mirror's reflection where `optics::mapped_normal` says, a tint texture
//! colours only its half, a base colour texture shows its texels; a roughness texture blurs a
//! checker's reflection only where its green channel says, and leaves the rest sharp.

use bevy::image::ImageSampler;
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy_prism::optics::{self, rough};
use bevy_prism::prelude::*;

use crate::common::*;

const EYE: Vec3 = Vec3::new(0.0, 0.0, 4.0);

/// A `w × h` texture of 8-bit texels (`format`: sRGB for colours, linear for data), sampled
/// nearest so that each texel covers its part of the mesh exactly.
fn texture(w: u32, h: u32, format: TextureFormat, texels: &[[u8; 3]]) -> Image {
    let data = texels.iter().flat_map(|t| [t[0], t[1], t[2], 255]).collect();
    let mut image = Image::new(
        Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        TextureDimension::D2,
        data,
        format,
        bevy::asset::RenderAssetUsages::default(),
    );
    image.sampler = ImageSampler::nearest();
    image
}

/// A tangent-space normal's texel, and the value the GPU reads back from it.
fn normal_texel(nt: Vec3) -> ([u8; 3], Vec3) {
    let q = ((nt + Vec3::ONE) * 0.5 * 255.0).round();
    ([q.x as u8, q.y as u8, q.z as u8], q / 255.0)
}

/// A cubemap with mips (`equirect_to_cubemap` of a 512 × 256 image) whose colour is
/// `colour(direction)`.
fn environment(
    r: &mut bevy_prism::headless::HeadlessRenderer,
    colour: impl Fn(Vec3) -> Vec3,
) -> Handle<Image> {
    let (w, h) = (512u32, 256u32);
    let texels = (0..w * h).map(|i| {
        let (u, v) = (((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
        let (phi, theta) = ((u - 0.5) * std::f32::consts::TAU, v * std::f32::consts::PI);
        colour(Vec3::new(theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos()))
    });
    let (cube, _) = bevy_prism::equirect_to_cubemap(&rgba32f(w, h, texels), 128).unwrap();
    r.world_mut().resource_mut::<Assets<Image>>().add(cube)
}

/// A flat rectangle of `size` facing +Z (toward the camera), centred at `centre`, with
/// tangents, mirrored left to right by a negative `scale_x`; and its tangent in world space, as
/// Bevy's `mesh_tangent_local_to_world` makes it (the sign of `w` follows the transform's
/// determinant).
fn spawn_quad(
    r: &mut bevy_prism::headless::HeadlessRenderer,
    centre: Vec3,
    size: f32,
    scale_x: f32,
    material: RefractiveMaterial,
) -> Vec4 {
    let quad = Mesh::from(Rectangle::new(size, size)).with_generated_tangents().unwrap();
    let tangent = match quad.attribute(Mesh::ATTRIBUTE_TANGENT) {
        Some(bevy::mesh::VertexAttributeValues::Float32x4(t)) => Vec4::from(t[0]),
        _ => panic!("no tangents"),
    };
    let (m, mat) = (mesh(r, quad), refractive(r, material));
    let transform = Transform::from_translation(centre).with_scale(Vec3::new(scale_x, 1.0, 1.0));
    r.world_mut().spawn((m, mat, transform));
    let world = (transform.rotation * (transform.scale * tangent.truncate())).normalize();
    world.extend(tangent.w * scale_x.signum())
}

/// Where the pixel's ray meets the plane `z = 0`: the ray and the quad's `(u, v)` there (Bevy's
/// `Rectangle` UVs: u to the right, v downwards; u to the left when `scale_x` is negative), or
/// `None` off the quad.
fn on_quad(
    camera: &Transform,
    x: u32,
    y: u32,
    centre: Vec3,
    size: f32,
    scale_x: f32,
) -> Option<(Vec3, Vec2)> {
    let dir = pixel_ray(camera, x, y, VIEW);
    let p = camera.translation + dir * (-camera.translation.z / dir.z);
    let local = (p - centre) / Vec3::new(size * scale_x, size, size) + Vec3::splat(0.5);
    let uv = Vec2::new(local.x, 1.0 - local.y);
    (uv.cmpgt(Vec2::ZERO).all() && uv.cmplt(Vec2::ONE).all()).then_some((dir, uv))
}

/// Black and white cells of 11.25° (32 around, 16 from pole to pole), in the coordinates of
/// [`environment`]'s image.
fn checker(d: Vec3) -> Vec3 {
    let d = d.normalize();
    let u = 0.5 + d.x.atan2(-d.z) / std::f32::consts::TAU;
    let v = d.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
    Vec3::splat((((u * 32.0).floor() + (v * 16.0).floor()) as i32 % 2) as f32)
}

fn linear(srgb: [u8; 3]) -> Vec3 {
    let c = Color::srgb_u8(srgb[0], srgb[1], srgb[2]).to_linear();
    Vec3::new(c.red, c.green, c.blue)
}

/// A mirror whose normal map tilts the half of its first texel by 20° toward the tangent (+u)
/// and the other half by 15° up, with a tint texture that colours its bottom half orange,
/// reflects a cubemap whose colour encodes direction: every pixel shows the direction the
/// mapped normal reflects the view to, tinted; beside it a base colour texture's two texels show
/// as they are. Then the same mirrored left to right (a negative scale: the tangent turns
/// round and its `w` changes sign, so the "up" half still tilts up).
#[test]
fn a_normal_map_tilts_the_reflection_and_textures_colour_it() {
    for scale_x in [1.0, -1.0] {
        normal_map_and_textures(scale_x);
    }
}

fn normal_map_and_textures(scale_x: f32) {
    let mut r = renderer();
    let env = environment(&mut r, |d| Vec3::splat(0.5) + 0.5 * d);
    let (tilt_x, tilt_y) = (20f32.to_radians(), 15f32.to_radians());
    let (left, left_read) = normal_texel(Vec3::new(tilt_x.sin(), 0.0, tilt_x.cos()));
    let (right, right_read) = normal_texel(Vec3::new(0.0, tilt_y.sin(), tilt_y.cos()));
    let orange = [255, 140, 60];
    let images = {
        let mut images = r.world_mut().resource_mut::<Assets<Image>>();
        [
            images.add(texture(2, 1, TextureFormat::Rgba8Unorm, &[left, right])),
            images.add(texture(1, 2, TextureFormat::Rgba8UnormSrgb, &[[255, 255, 255], orange])),
            images.add(texture(2, 1, TextureFormat::Rgba8UnormSrgb, &[[230, 30, 30], [30, 60, 230]])),
        ]
    };
    let [normal_map, tint, base] = images;
    let (mirror_at, mirror_size) = (Vec3::new(-0.45, 0.0, 0.0), 1.7);
    let (base_at, base_size) = (Vec3::new(1.05, 0.0, 0.0), 0.8);
    let tangent = spawn_quad(
        &mut r,
        mirror_at,
        mirror_size,
        scale_x,
        RefractiveMaterial {
            environment: Some(env),
            normal_map_texture: Some(normal_map),
            tint_texture: Some(tint),
            ..RefractiveMaterial::mirror()
        },
    );
    spawn_quad(
        &mut r,
        base_at,
        base_size,
        1.0,
        RefractiveMaterial {
            base_color_mix: 1.0,
            base_color_texture: Some(base),
            ..RefractiveMaterial::mirror()
        },
    );
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(3);
    let view = r.read_main_view().unwrap();
    dump(&format!("textures_normal_map_{scale_x}"), &view);
    let predict = |mapped: bool| {
        move |x: u32, y: u32| {
            if let Some((dir, uv)) = on_quad(&camera, x, y, mirror_at, mirror_size, scale_x) {
                let (normal, tint) = if mapped {
                    let texel = if uv.x < 0.5 { left_read } else { right_read };
                    let tint = if uv.y < 0.5 { Vec3::ONE } else { linear(orange) };
                    (optics::mapped_normal(Vec3::Z, tangent, texel, false), tint)
                } else {
                    (Vec3::Z, Vec3::ONE)
                };
                return Some(tint * (Vec3::splat(0.5) + 0.5 * optics::reflect(dir, normal)));
            }
            if let Some((_, uv)) = on_quad(&camera, x, y, base_at, base_size, 1.0) {
                return Some(if !mapped {
                    Vec3::ONE
                } else if uv.x < 0.5 {
                    linear([230, 30, 30])
                } else {
                    linear([30, 60, 230])
                });
            }
            Some(SKY)
        }
    };
    // The tilts are what the map says in the mesh's frame: 20° toward the tangent (±X) and,
    // for green, 15° up (+Y) whichever way the quad is turned.
    let n_first = optics::mapped_normal(Vec3::Z, tangent, left_read, false);
    assert!((n_first.x - scale_x * tilt_x.sin()).abs() < 0.01 && n_first.y.abs() < 0.01, "{n_first}");
    let n_up = optics::mapped_normal(Vec3::Z, tangent, right_read, false);
    assert!((n_up.y - tilt_y.sin()).abs() < 0.01, "{n_up}");
    assert_matches_effect(&view, predict(true), predict(false), 0.03, 2.0, 1500);
}

/// A rough mirror (roughness 1) whose roughness texture is 0 on its left half and 0.6 on its
/// right reflects a fine checker: the left half shows the checker as sharp as a smooth mirror
/// does, the right half its mean, times the albedo of roughness 0.6.
#[test]
fn a_roughness_texture_blurs_only_where_it_says() {
    let mut r = renderer();
    let env = environment(&mut r, checker);
    let green = 153u8;
    let texture = texture(2, 1, TextureFormat::Rgba8Unorm, &[[255, 0, 255], [0, green, 0]]);
    let texture = r.world_mut().resource_mut::<Assets<Image>>().add(texture);
    let size = 2.2;
    spawn_quad(
        &mut r,
        Vec3::ZERO,
        size,
        1.0,
        RefractiveMaterial {
            roughness: 1.0,
            roughness_texture: Some(texture),
            environment: Some(env),
            ..RefractiveMaterial::mirror()
        },
    );
    let camera = spawn_camera(&mut r, EYE, Vec3::ZERO);
    settle_shaders(&mut r, 20);
    r.step(3);
    let view = r.read_main_view().unwrap();
    dump("textures_roughness", &view);
    // Smooth half: the checker itself, edges allowed to move by two pixels.
    let smooth = |x, y| {
        on_quad(&camera, x, y, Vec3::ZERO, size, 1.0)
            .filter(|(_, uv)| uv.x < 0.5)
            .map(|(d, _)| checker(optics::reflect(d, Vec3::Z)))
    };
    let (compared, bad) = compare_robust(&view, smooth, 0.05);
    assert!(compared > 1000, "{compared}");
    assert!(
        bad.len() * 50 <= compared,
        "{} of {compared} smooth pixels wrong, e.g. {:?}",
        bad.len(),
        &bad[..3]
    );
    // Rough half: the mean of the checker (a half) times the albedo, with no checker left.
    let perceptual = green as f32 / 255.0;
    let (mut n, mut far) = (0, 0);
    let mut values = Vec::new();
    for y in 0..VIEW {
        for x in 0..VIEW {
            let Some((dir, uv)) = on_quad(&camera, x, y, Vec3::ZERO, size, 1.0) else { continue };
            if uv.x < 0.55 || uv.x > 0.97 || !(0.03..0.97).contains(&uv.y) {
                continue;
            }
            let kept = rough::albedo(rough::table(), perceptual, -dir.z);
            let got = rgb(view.get(x, y)).x;
            n += 1;
            far += ((got - 0.5 * kept).abs() > 0.1) as usize;
            values.push(got);
        }
    }
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    let spread = (values.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / values.len() as f32).sqrt();
    assert!(n > 800, "{n}");
    assert!(far * 20 <= n, "{far} of {n} rough pixels are more than 0.1 from half the albedo");
    assert!(spread < 0.06, "the rough half still shows the checker: standard deviation {spread}");
}

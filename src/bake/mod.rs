//! Baking probes: a probe's converged cubemap written to a KTX2 file that Bevy's loader reads
//! back (the `ktx2` feature, which this crate enables).
//!
//! Put [`BakeProbe`] on a probe: every face counts as needed while the bake waits, and once
//! the cubemap holds what the probe sees now (each face rendered since the bake was asked
//! for; for a [`ProbeUpdate::Once`] probe, once it has converged and sent
//! [`ProbeReady`](crate::ProbeReady); for a converged `OnChange` or a `Paused` one, each face
//! captured), its cubemap is read back from the GPU and written as an
//! uncompressed `Rgba16Float` cube ([`ktx2_cubemap`]): RGB the captured radiance (times the
//! capture exposure), alpha the distance map, texel for texel what the live probe holds. A
//! [`ProbeBaked`] message reports the file, or why it could not be written; the component is
//! then removed. Load the file with [`BakedCubemap`](crate::probe::BakedCubemap) on a probe.
//!
//! The file layout follows the Khronos KTX 2.0 specification (identifier, header, index, one
//! level, a basic data format descriptor for four 16-bit float channels, no supercompression).

use std::path::PathBuf;

use bevy::prelude::*;
use bevy::render::gpu_readback::{Readback, ReadbackComplete};

use crate::probe::{
    BakedState, ProbeCapture, ProbeCubemap, ProbeSchedule, ProbeSystems, ProbeUpdate, ReflectionProbe,
    WholeCubemapRead,
};

/// On a [`ReflectionProbe`]: write its cubemap to `path` (a file path, directories created)
/// as an uncompressed `Rgba16Float` KTX2 cube once every face has rendered since the bake was
/// asked for (for a `Once` probe: once it has converged); a [`ProbeBaked`] message follows and
/// the component is removed.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_prism::prelude::*;
/// # use bevy_prism::BakeProbe;
/// fn spawn(mut commands: Commands) {
///     commands.spawn((
///         ReflectionProbe { update: ProbeUpdate::Once, ..default() },
///         BakeProbe { path: "assets/probes/hall.ktx2".into() },
///         Transform::from_xyz(0.0, 1.0, 0.0),
///     ));
/// }
/// ```
#[derive(Component, Clone, Debug, PartialEq, Eq)]
#[require(ReflectionProbe)]
pub struct BakeProbe {
    /// The file to write (directories are created).
    pub path: PathBuf,
}

/// Sent when a [`BakeProbe`] finished: the file written, or why not; as a message, and as an
/// entity event to observers of the probe.
#[derive(Message, EntityEvent, Clone, Debug, PartialEq)]
pub struct ProbeBaked {
    /// The probe entity.
    #[event_target]
    pub probe: Entity,
    /// The file.
    pub path: PathBuf,
    /// `Ok` with the face size, or the error.
    pub result: Result<u32, String>,
}

/// On a readback entity: the bake it serves.
#[derive(Component, Clone, Debug)]
struct BakeJob {
    probe: Entity,
    path: PathBuf,
    size: u32,
}

/// On a probe whose bake is under way.
#[derive(Component)]
struct Baking;

/// Adds [`BakeProbe`]; added by [`PrismPlugin`](crate::PrismPlugin).
pub struct BakePlugin;

impl Plugin for BakePlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<ProbeBaked>()
            .add_systems(PostUpdate, read_whole_cubemaps.before(ProbeSystems::Update))
            .add_systems(Last, start_bakes);
    }
}

/// A bake writes every face, seen or not by the cameras.
fn read_whole_cubemaps(
    probes: Query<Entity, (With<BakeProbe>, Without<Baking>)>,
    mut whole: MessageWriter<WholeCubemapRead>,
) {
    whole.write_batch(probes.iter().map(WholeCubemapRead));
}

/// Faces of a [`BakeProbe`]'s probe rendered since the bake was asked for.
#[derive(Component, Default)]
struct RenderedSince([bool; 6]);

/// Starts a readback of every [`BakeProbe`]'s cubemap once it holds what the probe sees now:
/// a probe that renders (`EveryFrame`, `Interval`) once each face has rendered since the bake
/// was asked for (whatever the budget spreads over frames: every face is needed while a bake
/// waits), a converged one (`Once` when ready, `OnChange` with nothing owed, `Paused`) once
/// each face was captured, and not while a new cubemap (a new size) waits to be bound.
#[allow(clippy::type_complexity)]
fn start_bakes(
    mut commands: Commands,
    mut probes: Query<
        (
            Entity,
            &BakeProbe,
            &ReflectionProbe,
            &ProbeCubemap,
            &ProbeSchedule,
            Option<&ProbeCapture>,
            Option<&BakedState>,
            Option<&mut RenderedSince>,
        ),
        Without<Baking>,
    >,
) {
    for (entity, bake, probe, cube, schedule, capture, baked, since) in &mut probes {
        // A probe bound to a baked file holds it as it is; a live one must be captured.
        let bound = matches!(baked, Some(BakedState::Bound(id)) if *id == cube.image.id());
        let current = capture.is_some_and(|c| c.cube == cube.image);
        let Some(mut since) = since else {
            commands.entity(entity).insert(RenderedSince::default());
            continue;
        };
        if !current {
            since.0 = [false; 6];
        }
        for (rendered, now) in since.0.iter_mut().zip(schedule.rendering) {
            *rendered |= now;
        }
        let fresh = match probe.update {
            ProbeUpdate::EveryFrame | ProbeUpdate::Interval(_) => {
                (0..6).all(|f| !schedule.needed(f) || since.0[f])
            }
            ProbeUpdate::Once => schedule.ready && schedule.captured(),
            ProbeUpdate::OnChange => schedule.captured() && schedule.pending.iter().all(|&p| p == 0),
            ProbeUpdate::Paused => schedule.captured(),
        };
        if !(bound || current && fresh) {
            continue;
        }
        commands.entity(entity).remove::<RenderedSince>();
        let job = BakeJob { probe: entity, path: bake.path.clone(), size: cube.resolution };
        commands.spawn((Readback::texture(cube.image.clone()), job)).observe(finish_bake);
        commands.entity(entity).insert(Baking);
    }
}

/// Writes the file of a finished readback and reports it.
fn finish_bake(
    readback: On<ReadbackComplete>,
    jobs: Query<&BakeJob>,
    mut commands: Commands,
    mut baked: MessageWriter<ProbeBaked>,
) {
    let Ok(job) = jobs.get(readback.entity) else { return };
    commands.entity(readback.entity).despawn();
    let result = tight_rows(&readback.data, job.size)
        .and_then(|texels| {
            if let Some(dir) = job.path.parent() {
                std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            }
            std::fs::write(&job.path, ktx2_cubemap(job.size, &texels)?)
                .map_err(|e| format!("cannot write {}: {e}", job.path.display()))
        })
        .map(|()| job.size);
    match &result {
        Ok(size) => info!("baked probe {} ({size}² faces) to {}", job.probe, job.path.display()),
        Err(e) => error!("baking probe {}: {e}", job.probe),
    }
    if let Ok(mut probe) = commands.get_entity(job.probe) {
        probe.try_remove::<(BakeProbe, Baking)>();
    }
    let event = ProbeBaked { probe: job.probe, path: job.path.clone(), result };
    baked.write(event.clone());
    commands.trigger(event);
}

/// Decodes a KTX2 file's bytes with Bevy's loader (what the asset server does with a `.ktx2`
/// path), for tools and tests that read a baked file without an app.
pub fn read_ktx2(bytes: &[u8]) -> Result<Image, String> {
    use bevy::asset::RenderAssetUsages;
    use bevy::image::{CompressedImageFormats, ImageSampler, ImageType};
    Image::from_buffer(
        bytes,
        ImageType::Extension("ktx2"),
        CompressedImageFormats::NONE,
        false,
        ImageSampler::Default,
        RenderAssetUsages::default(),
    )
    .map_err(|e| e.to_string())
}

/// Bytes of a texel (`Rgba16Float`).
const TEXEL: usize = 8;

/// A read-back cube (six faces, rows padded to wgpu's 256-byte copy alignment) with the
/// padding removed.
fn tight_rows(data: &[u8], size: u32) -> Result<Vec<u8>, String> {
    let row = size as usize * TEXEL;
    let padded = row.div_ceil(256) * 256;
    let rows = size as usize * 6;
    if data.len() < padded * rows {
        return Err(format!("read back {} bytes, expected {}", data.len(), padded * rows));
    }
    Ok((0..rows).flat_map(|r| &data[r * padded..r * padded + row]).copied().collect())
}

/// A KTX 2.0 file of an `Rgba16Float` cube with `size`² faces, one mip level, uncompressed:
/// `texels` are the six faces in layer order, rows top to bottom, tightly packed (an error if
/// their length is not six faces of that size).
pub fn ktx2_cubemap(size: u32, texels: &[u8]) -> Result<Vec<u8>, String> {
    const IDENTIFIER: [u8; 12] = [0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A];
    const VK_FORMAT_R16G16B16A16_SFLOAT: u32 = 97;
    let expected = size as usize * size as usize * TEXEL * 6;
    if size == 0 || texels.len() != expected {
        return Err(format!(
            "{} bytes are not six {size}² Rgba16Float faces ({expected} bytes)",
            texels.len()
        ));
    }
    let u32s = |out: &mut Vec<u8>, values: &[u32]| values.iter().for_each(|v| out.extend(v.to_le_bytes()));

    // Basic data format descriptor: RGBSDA colour model, BT.709 primaries, linear transfer,
    // one 8-byte plane, four signed float samples of 16 bits (R, G, B, A = channel 15).
    let mut dfd = Vec::new();
    let block_size = 24 + 16 * 4;
    u32s(&mut dfd, &[4 + block_size, 0, 2 | (block_size << 16)]);
    dfd.extend([1, 1, 1, 0, 0, 0, 0, 0, 8, 0, 0, 0, 0, 0, 0, 0]);
    for (i, channel) in [0u32, 1, 2, 15].into_iter().enumerate() {
        let qualifiers = 0x80 | 0x40; // float, signed
        u32s(&mut dfd, &[(16 * i as u32) | (15 << 16) | ((qualifiers | channel) << 24), 0]);
        u32s(&mut dfd, &[(-1.0f32).to_bits(), 1.0f32.to_bits()]);
    }

    let dfd_offset = 12 + 9 * 4 + 4 * 4 + 2 * 8 + 3 * 8;
    let data_offset = (dfd_offset + dfd.len()).div_ceil(8) * 8;
    let mut out = IDENTIFIER.to_vec();
    // vkFormat, typeSize, width, height, depth, layers, faces, levels, supercompression.
    u32s(&mut out, &[VK_FORMAT_R16G16B16A16_SFLOAT, 2, size, size, 0, 0, 6, 1, 0]);
    // dfd offset/length, kvd offset/length, sgd offset/length (u64).
    u32s(&mut out, &[dfd_offset as u32, dfd.len() as u32, 0, 0]);
    out.extend(0u64.to_le_bytes());
    out.extend(0u64.to_le_bytes());
    // Level 0: offset, length, uncompressed length.
    for v in [data_offset as u64, texels.len() as u64, texels.len() as u64] {
        out.extend(v.to_le_bytes());
    }
    debug_assert_eq!(out.len(), dfd_offset);
    out.extend(dfd);
    out.resize(data_offset, 0);
    out.extend(texels);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::render::render_resource::{TextureFormat, TextureViewDimension};

    /// Bevy's own loader reads the file back: a cube of the right size and format, every texel
    /// in place.
    #[test]
    fn bevy_reads_the_cubemap_back() {
        let size = 4u32;
        let texels: Vec<u8> = (0..size * size * 6 * 8).map(|i| (i * 7 % 251) as u8).collect();
        let file = ktx2_cubemap(size, &texels).unwrap();
        assert!(ktx2_cubemap(size, &texels[1..]).is_err());
        let image = read_ktx2(&file).unwrap();
        assert_eq!(crate::probe::check_cubemap(&image), Ok(size));
        assert_eq!(image.texture_descriptor.format, TextureFormat::Rgba16Float);
        assert_eq!(image.texture_descriptor.size.width, size);
        assert_eq!(image.texture_descriptor.size.depth_or_array_layers, 6);
        assert_eq!(image.texture_view_descriptor.unwrap().dimension, Some(TextureViewDimension::Cube));
        assert_eq!(image.data.unwrap(), texels);
        assert!(read_ktx2(b"not a ktx2 file").is_err());
    }

    #[test]
    fn padding_is_removed() {
        let size = 16; // 128-byte rows, padded to 256
        let data: Vec<u8> = (0..256 * 16 * 6).map(|i| (i % 256 < 128) as u8).collect();
        let tight = tight_rows(&data, size).unwrap();
        assert_eq!(tight.len(), 128 * 16 * 6);
        assert!(tight.iter().all(|&b| b == 1));
        assert!(tight_rows(&data[..100], size).is_err());
    }
}

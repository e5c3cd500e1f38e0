//! Exit maps: the layered distance-and-normal cube map of a mesh, for [`ExitSurface::Mesh`].
//!
//! For every mesh that a [`RefractiveMaterial`](super::RefractiveMaterial) needs as an exit
//! surface, the plugin builds a [`LayeredExitMap`] on the CPU from the mesh's triangles (every
//! surface each texel's direction crosses, seen from the centre of its bounding box; see
//! [`crate::optics::exit_map`] for the technique and where it breaks) and uploads it as a 2D
//! array texture. It is built once per mesh, in the mesh's local space, so it holds however the
//! object later moves, turns or scales, and costs nothing per frame. A mesh that changes is
//! built again; when no entity uses a mesh any more its map is dropped.
//!
//! Texture layout (`Rgba16Float`, [`EXIT_MAP_RESOLUTION`]² per face): array layer `face` holds
//! the [`LAYERS`] signed distances of each texel, layer `6 (k + 1) + face` the outward normal
//! of crossing `k` (rgb). Faces and texels follow [`crate::cubemap::face_uv`].
//!
//! [`ExitSurface::Mesh`]: crate::optics::ExitSurface::Mesh

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Indices, PrimitiveTopology, VertexAttributeValues};
use bevy::platform::collections::HashMap;
use bevy::prelude::*;
use bevy::render::render_resource::{
    Extent3d, TextureDimension, TextureFormat, TextureViewDescriptor, TextureViewDimension,
};

use crate::optics::exit_map::{LAYERS, LayeredExitMap};

/// Face size of exit maps.
pub const EXIT_MAP_RESOLUTION: u32 = 128;

/// A built exit map: its texture, and the sphere (local centre, radius) that holds the mesh.
#[derive(Clone)]
struct Built {
    image: Handle<Image>,
    sphere: Vec4,
}

/// The exit maps, by mesh.
#[derive(Resource, Default)]
pub(super) struct ExitMaps {
    maps: HashMap<AssetId<Mesh>, Option<Built>>,
    /// Meshes the materials asked for this frame.
    wanted: HashMap<AssetId<Mesh>, Entity>,
}

impl ExitMaps {
    /// The exit map of `mesh` (its texture, and the centre and radius of the sphere holding
    /// the mesh) once it is built; asks for it otherwise (`entity` names it in errors).
    pub fn get(&mut self, mesh: &Handle<Mesh>, entity: Entity) -> Option<(Handle<Image>, Vec4)> {
        self.wanted.entry(mesh.id()).or_insert(entity);
        let built = self.maps.get(&mesh.id())?.as_ref()?;
        Some((built.image.clone(), built.sphere))
    }
}

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<ExitMaps>();
}

/// Builds the exit maps asked for last frame, forgets those of changed meshes, drops unused ones.
pub(super) fn update_exit_maps(
    mut maps: ResMut<ExitMaps>,
    meshes: Res<Assets<Mesh>>,
    mut images: ResMut<Assets<Image>>,
    mut events: MessageReader<AssetEvent<Mesh>>,
) {
    let maps = &mut *maps;
    for event in events.read() {
        if let AssetEvent::Modified { id } | AssetEvent::Removed { id } = event {
            maps.maps.remove(id);
        }
    }
    let wanted = core::mem::take(&mut maps.wanted);
    maps.maps.retain(|mesh, _| wanted.contains_key(mesh));
    for (id, entity) in wanted {
        if maps.maps.contains_key(&id) {
            continue;
        }
        // Not loaded yet: asked again next frame.
        let Some(mesh) = meshes.get(id) else { continue };
        let built = match triangles(mesh) {
            Ok((positions, normals, tris)) => {
                LayeredExitMap::build(&positions, normals.as_deref(), &tris, EXIT_MAP_RESOLUTION)
                    .ok_or_else(|| "it has no triangle of non-zero area with finite vertices".to_string())
            }
            Err(why) => Err(why),
        };
        let built = match built {
            Ok(map) => {
                debug!("exit map of mesh {id} built");
                if 2.0 * map.radius > 32_000.0 {
                    warn!(
                        "RefractiveMaterial of {entity}: mesh {id} spans {:.0} units in its local space; its exit map \
                         stores distances as half floats (the background at {}), so exits beyond about 32 000 units \
                         are lost: scale its vertices down and its Transform up",
                        2.0 * map.radius,
                        crate::cubemap::BACKGROUND_DISTANCE
                    );
                }
                Some(Built { sphere: map.centre.extend(map.radius), image: images.add(image(&map)) })
            }
            Err(why) => {
                error!(
                    "RefractiveMaterial of {entity}: ExitSurface::Mesh needs the mesh's triangles, but mesh {id} \
                     gives none ({why}); it refracts at one interface"
                );
                None
            }
        };
        maps.maps.insert(id, built);
    }
}

/// Positions, normals (if any) and triangles of a triangle-list mesh kept in the main world.
fn triangles(mesh: &Mesh) -> Result<(Vec<Vec3>, Option<Vec<Vec3>>, Vec<[u32; 3]>), String> {
    if mesh.primitive_topology() != PrimitiveTopology::TriangleList {
        return Err(format!("its topology is {:?}, not a triangle list", mesh.primitive_topology()));
    }
    let positions = super::mesh_positions(mesh)?.ok_or("it has no Float32x3 positions")?;
    let normals = match mesh.try_attribute_option(Mesh::ATTRIBUTE_NORMAL) {
        Ok(Some(VertexAttributeValues::Float32x3(n))) => Some(n.iter().map(|n| Vec3::from(*n)).collect()),
        _ => None,
    };
    let tris = match mesh.try_indices_option().map_err(|_| super::MESH_IN_RENDER_WORLD_ONLY)? {
        Some(Indices::U32(i)) => i.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Some(Indices::U16(i)) => i.chunks_exact(3).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32]).collect(),
        None => (0..positions.len() as u32 / 3).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect(),
    };
    Ok((positions, normals, tris))
}

/// The map as a texture in the layout of the module docs.
fn image(map: &LayeredExitMap) -> Image {
    let n = map.resolution as usize;
    let texel = |v: [f32; 4]| v.map(|c| half::f16::from_f32(c).to_bits());
    let mut data: Vec<u16> = Vec::with_capacity(4 * 6 * (1 + LAYERS) * n * n);
    for slot in 0..=LAYERS {
        for layers in &map.texels {
            data.extend(texel(match slot {
                0 => layers.map(|c| c.distance),
                k => layers[k - 1].normal.extend(0.0).to_array(),
            }));
        }
    }
    let bytes = data.iter().flat_map(|h| h.to_le_bytes()).collect();
    let size =
        Extent3d { width: n as u32, height: n as u32, depth_or_array_layers: (6 * (1 + LAYERS)) as u32 };
    let mut image = Image::new(
        size,
        TextureDimension::D2,
        bytes,
        TextureFormat::Rgba16Float,
        RenderAssetUsages::RENDER_WORLD,
    );
    image.texture_view_descriptor =
        Some(TextureViewDescriptor { dimension: Some(TextureViewDimension::D2Array), ..default() });
    image
}

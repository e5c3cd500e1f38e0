// RefractiveMaterial: reflection and refraction from a probe cubemap, through one interface
// or through the object (an exit surface and internal reflections). `fragment` is
// `optics::SurfaceOptics::shade_through` on the GPU; the helpers it imports (optics.wgsl,
// lookup.wgsl, exit.wgsl) have their CPU twins in src/optics/. Keep them in step.

#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings::view
#import bevy_pbr::mesh_functions
#import bevy_prism::optics
#import bevy_prism::lookup
#import bevy_prism::exit
#import bevy_prism::neighbour
#import bevy_prism::rough
#import bevy_prism::planar
#ifdef PRISM_ROUGH
#import bevy_pbr::{
    clustered_forward as clustering,
    lighting,
    mesh_bindings::mesh,
    mesh_types::MESH_FLAGS_SHADOW_RECEIVER_BIT,
    mesh_view_bindings as view_bindings,
    mesh_view_types,
    shadows,
}
#endif

// The material's discrete settings are shader definitions (`RefractiveMaterialKey`), so no
// branch or loop bound depends on the uniform buffer: PRISM_SAMPLES, PRISM_FRESNEL,
// PRISM_MAX_SAMPLES, PRISM_EXIT (0 none, 1 sphere, 2 box, 3 mesh; PRISM_HAS_EXIT above 0)
// with PRISM_BOUNCES, the search
// steps PRISM_LINEAR_STEPS and PRISM_SECANT_STEPS, and the flags PRISM_MIRROR,
// PRISM_ENVIRONMENT, PRISM_ABSORPTION, PRISM_SEARCH (the environment is searched), and
// PRISM_HAS_NEIGHBOUR with PRISM_NEIGHBOUR (1 sphere, 2 box: the neighbour traced through),
// and PRISM_ROUGH (roughness above 0: rays read the GGX-prefiltered cubemap, optics::rough).

struct RefractiveMaterial {
    base_color: vec4<f32>,
    tint: vec4<f32>,
    // xyz: absorption coefficient per unit length; w: thickness at normal incidence.
    absorption: vec4<f32>,
    reflectance: f32,
    base_color_mix: f32,
    probe_slot: u32,
    // Exit surface (local space): sphere xyz centre, w radius; box xyz centre; mesh: the
    // sphere that holds it (the exit map's centre and radius).
    exit_a: vec4<f32>,
    // Box half extents.
    exit_b: vec4<f32>,
    // Row of the probe table of the neighbour traced through.
    neighbour_slot: u32,
    // Perceptual roughness and index of refraction n_d (read by the rough variant only), and 1
    // where rough_environment has box-filtered mips (not yet the GGX chain, or your own).
    roughness: f32,
    ior: f32,
    rough_box: f32,
    // A planar mirror's first row in the planar table.
    planar_first: u32,
    // Per wavelength sample: xyz = RGB weight, w = index of refraction.
    samples: array<vec4<f32>, #{PRISM_MAX_SAMPLES}>,
}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> material: RefractiveMaterial;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var environment: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var environment_sampler: sampler;
@group(#{MATERIAL_BIND_GROUP}) @binding(3) var sky: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(4) var<storage, read> probes: array<lookup::Probe>;
@group(#{MATERIAL_BIND_GROUP}) @binding(5) var exit_map: texture_2d_array<f32>;
// Binding 6 is a placeholder texture that carries the nearest-texel sampler 7.
@group(#{MATERIAL_BIND_GROUP}) @binding(7) var nearest_sampler: sampler;
// The neighbour's probe cubemap and sky.
@group(#{MATERIAL_BIND_GROUP}) @binding(8) var neighbour_environment: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(9) var neighbour_sky: texture_cube<f32>;
// A rough material's cubemap prefiltered with the GGX lobe, the albedo table
// (optics::rough::albedo_table) and the linear sampler it carries.
@group(#{MATERIAL_BIND_GROUP}) @binding(10) var rough_environment: texture_cube<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(11) var albedo_table: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(12) var linear_sampler: sampler;
// The textures (each read only with its shader definition and the mesh's UVs).
@group(#{MATERIAL_BIND_GROUP}) @binding(13) var tint_texture: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(14) var tint_sampler: sampler;
@group(#{MATERIAL_BIND_GROUP}) @binding(15) var base_color_texture: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(16) var base_color_sampler: sampler;
@group(#{MATERIAL_BIND_GROUP}) @binding(17) var roughness_texture: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(18) var roughness_sampler: sampler;
@group(#{MATERIAL_BIND_GROUP}) @binding(19) var normal_map_texture: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(20) var normal_map_sampler: sampler;
// A planar mirror's views (one layer per camera) and the table that says which is whose.
@group(#{MATERIAL_BIND_GROUP}) @binding(21) var planar_views: texture_2d_array<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(22) var<storage, read> planar_rows: array<planar::PlanarRow>;

// This fragment's perceptual roughness: the material's times its roughness texture's green
// channel (read by the rough variant only).
var<private> surface_roughness: f32;


// The share of the pixel's light a path of RGB weight `w` carries (its strongest channel, as
// `Vec3::max_element` in the CPU twin).
fn carried(w: vec3<f32>) -> f32 {
    return max(w.x, max(w.y, w.z));
}

// What `radiance_unchecked` returns, with non-finite channels (a NaN or infinity that got into
// a cubemap) read as black: one bad texel then never spreads from probe to probe, and is gone
// when its face next renders. (The CPU twin's environments are finite by construction.)
fn radiance(origin: vec3<f32>, dir: vec3<f32>, throughput: f32, f: lookup::Footprint) -> vec3<f32> {
    return optics::finite(radiance_unchecked(origin, dir, throughput, f));
}

// The radiance arriving along the ray from world point `origin` in unit direction `dir`
// (optics::lookup::lookup, escaped rays taking the probe's background); a ray carrying less
// than SEARCH_MIN_THROUGHPUT of the pixel's light reads the cubemap by direction
// (optics::lookup::by_throughput). The background is filtered over the ray's footprint `f`.
// A ray that does not search reads nothing in the search (`lookup::march`), and both kinds
// read their colour at one site.
fn radiance_unchecked(origin: vec3<f32>, dir: vec3<f32>, throughput: f32, f: lookup::Footprint) -> vec3<f32> {
#ifdef PRISM_ENVIRONMENT
#ifdef PRISM_SEARCH
    let probe = probes[material.probe_slot];
    let o = origin - probe.centre.xyz;
    let searched = throughput >= lookup::SEARCH_MIN_THROUGHPUT;
    let found = lookup::march(environment, nearest_sampler, o, dir, searched);
#ifdef PRISM_HAS_NEIGHBOUR
    // optics::neighbour::through_neighbour: the neighbour shades the rays that meet it before
    // anything the search found (its own image in this cubemap included).
    let other = probes[material.neighbour_slot];
    let meeting = neighbour::meet(other, origin, dir);
    let meets = searched && meeting.ok && (found.escaped || found.t >= neighbour::OCCLUDER_MARGIN * meeting.t);
    // What this costs is the shading of the groups whose rays meet it: a build in which no ray
    // meets it shades as fast as one without (README, seventh run).
    if meets {
        return neighbour::shade(other, neighbour_environment, neighbour_sky, environment_sampler, nearest_sampler, meeting.p, dir, meeting.normal, throughput, f);
    }
#endif
#ifdef PRISM_ROUGH
    // The lobe around the ray, read where the search found the ray's own hit. An escaped ray
    // reads the lobe along its direction where the probe centre saw the background that way
    // too; where the centre saw an object the ray passed by (parallax), the sky alone.
    if searched && found.escaped {
        let seen = textureSampleLevel(environment, nearest_sampler, optics::lookup_direction(dir), 0.0).a;
        if !lookup::is_background(seen) {
            return rough_background(probe, dir, f.alpha);
        }
    }
    let at = select(dir, o + found.t * dir, searched && !found.escaped);
    return rough_read(lookup::towards(at, dir), f.alpha);
#else
    return lookup::radiance_found(probe, environment, sky, environment_sampler, o, dir, found, searched, f);
#endif
#else
#ifdef PRISM_ROUGH
    return rough_read(dir, f.alpha);
#else
    return by_direction(dir);
#endif
#endif
#else
    return vec3(0.0);
#endif
}

// The mean of the environment cubemap over all directions (optics::exit::InnerPath's
// `environment_mean`): the mean of its six faces' texels at the coarsest level. A probe's
// coarsest level holds the mean over all six faces in every face (probe/render/mips.rs): one
// read (decided at pipeline creation: a branch on the level count cost llvmpipe what six
// reads do). A cubemap of your own with a full mip chain (skybox::equirect_to_cubemap's)
// holds each face's mean there: all six are read (one alone gave that face's); without mips,
// the mean is of the six face centres' texels. (A baked probe's file gets a live probe's
// mip chain when it is bound, probe/baked.rs.)
fn environment_mean() -> vec3<f32> {
#ifdef PRISM_ENVIRONMENT
    let coarsest = f32(textureNumLevels(environment) - 1u);
#ifdef PRISM_PROBE_ENVIRONMENT
    return textureSampleLevel(environment, nearest_sampler, vec3(1.0, 0.0, 0.0), coarsest).rgb;
#else
    let x = vec3(1.0, 0.0, 0.0);
    let y = vec3(0.0, 1.0, 0.0);
    let z = vec3(0.0, 0.0, 1.0);
    let faces = textureSampleLevel(environment, nearest_sampler, x, coarsest).rgb
        + textureSampleLevel(environment, nearest_sampler, -x, coarsest).rgb
        + textureSampleLevel(environment, nearest_sampler, y, coarsest).rgb
        + textureSampleLevel(environment, nearest_sampler, -y, coarsest).rgb
        + textureSampleLevel(environment, nearest_sampler, z, coarsest).rgb
        + textureSampleLevel(environment, nearest_sampler, -z, coarsest).rgb;
    return faces / 6.0;
#endif
#else
    return vec3(0.0);
#endif
}

#ifdef PRISM_ROUGH
// The GGX-prefiltered cubemap in direction `dir` (from its centre), at the level of a lobe of
// GGX `alpha` (optics::rough).
// A cubemap with box-filtered mips is read at the level as wide as the lobe instead (chosen
// arithmetically: no branch depends on the uniform).
fn rough_read(dir: vec3<f32>, alpha: f32) -> vec3<f32> {
    let levels = textureNumLevels(rough_environment);
    let level = mix(
        rough::chain_level(alpha, levels),
        rough::box_level(alpha, f32(textureDimensions(rough_environment).x), levels),
        material.rough_box,
    );
    return textureSampleLevel(rough_environment, linear_sampler, optics::lookup_direction(dir), level).rgb;
}
#endif

#ifdef PRISM_ROUGH
// Bevy's lights on the rough reflection lobe at world point `p` (unit normal `n`, unit `v`
// towards the eye, fragment position `frag`): the GGX specular of every directional, point
// and spot light, through the clusters and shadow maps exactly as StandardMaterial reads them
// (bevy_pbr::lighting and ::shadows; metallic `metallic`, dielectric reflectance `f0`),
// times the view's exposure. Only rough materials get it: a perfect mirror shows no highlight
// of a delta light, as in a path tracer.
fn direct_specular(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, frag: vec4<f32>, instance: u32, metallic: f32, f0: f32) -> vec3<f32> {
    let n_dot_v = max(dot(n, v), 0.0001);
    var input: lighting::LightingInput;
    input.layers[0].N = n;
    input.layers[0].R = reflect(-v, n);
    input.layers[0].NdotV = n_dot_v;
    input.layers[0].perceptual_roughness = surface_roughness;
    input.layers[0].roughness = lighting::perceptualRoughnessToRoughness(surface_roughness);
    input.P = p;
    input.V = v;
    input.diffuse_color = vec3(0.0);
    input.metallic = metallic;
    input.F0_dielectric = vec3(f0);
    input.F0_metallic = vec3(1.0);
    input.F_ab = lighting::F_AB(surface_roughness, n_dot_v);
    let receiver = (mesh[instance].flags & MESH_FLAGS_SHADOW_RECEIVER_BIT) != 0u;
    let world = vec4(p, 1.0);
    let view_z = dot(vec4(view.view_from_world[0].z, view.view_from_world[1].z, view.view_from_world[2].z, view.view_from_world[3].z), world);
    let cluster = clustering::view_fragment_cluster_index(frag.xy, view_z, view.clip_from_view[3].w == 1.0);
    let ranges = clustering::unpack_clusterable_object_index_ranges(cluster);
    var light = vec3(0.0);
    for (var i = ranges.first_point_light_index_offset; i < ranges.first_spot_light_index_offset; i++) {
        let id = clustering::get_clusterable_object_id(i);
        var shadow = 1.0;
        if receiver && (view_bindings::clustered_lights.data[id].flags & mesh_view_types::POINT_LIGHT_FLAGS_SHADOWS_ENABLED_BIT) != 0u {
            shadow = shadows::fetch_point_shadow(id, world, n, frag.xy);
        }
        light += lighting::point_light(id, &input, false, true) * shadow;
    }
    for (var i = ranges.first_spot_light_index_offset; i < ranges.first_reflection_probe_index_offset; i++) {
        let id = clustering::get_clusterable_object_id(i);
        var shadow = 1.0;
        if receiver && (view_bindings::clustered_lights.data[id].flags & mesh_view_types::POINT_LIGHT_FLAGS_SHADOWS_ENABLED_BIT) != 0u {
            shadow = shadows::fetch_spot_shadow(id, world, n, view_bindings::clustered_lights.data[id].shadow_map_near_z, frag.xy);
        }
        light += lighting::spot_light(id, &input, false) * shadow;
    }
    for (var i = 0u; i < view_bindings::lights.n_directional_lights; i++) {
        var shadow = 1.0;
        if receiver && (view_bindings::lights.directional_lights[i].flags & mesh_view_types::DIRECTIONAL_LIGHT_FLAGS_SHADOWS_ENABLED_BIT) != 0u {
            shadow = shadows::fetch_directional_shadow(i, world, n, view_z, frag.xy);
        }
        light += lighting::directional_light(i, &input, false) * shadow;
    }
    return light * view.exposure;
}
#endif

#ifdef PRISM_ROUGH
#ifdef PRISM_SEARCH
// The probe's background (lookup::background) for a lobe of GGX `alpha` around world `dir`:
// the sky's (box-filtered) mip level whose texels are as wide as the lobe (its median angle
// is about 1.95 α radians: optics::rough::LOBE_MEDIAN_PER_ALPHA).
fn rough_background(probe: lookup::Probe, dir: vec3<f32>, alpha: f32) -> vec3<f32> {
    let level = rough::box_level(alpha, f32(textureDimensions(sky).x), textureNumLevels(sky));
    let from_sky = textureSampleLevel(sky, linear_sampler, optics::lookup_direction(probe.sky_from_world * dir), level).rgb
        * probe.sky.rgb;
    return select(probe.clear.rgb, from_sky, probe.sky.w > 0.5);
}
#endif
#endif

// The probe cubemap's texel in direction `dir` (optics::lookup's CubeLookup::Centre).
fn by_direction(dir: vec3<f32>) -> vec3<f32> {
#ifdef PRISM_ENVIRONMENT
    return textureSampleLevel(environment, environment_sampler, optics::lookup_direction(dir), 0.0).rgb;
#else
    return vec3(0.0);
#endif
}

#ifdef PRISM_HAS_EXIT
// Where the ray from `o` along unit `d` (local space) leaves the object.
fn exit_local(o: vec3<f32>, d: vec3<f32>) -> exit::Exit {
#if PRISM_EXIT == 1
    return exit::sphere_exit(o, d, material.exit_a.xyz, material.exit_a.w);
#else if PRISM_EXIT == 2
    return exit::box_exit(o, d, material.exit_a.xyz, material.exit_b.xyz);
#else
    // The object's own layered distance map (exit_map.rs), from the sphere that holds it.
    return exit::exit_map_exit(exit_map, o - material.exit_a.xyz, d, material.exit_a.w);
#endif
}

// One exit of a ray travelling inside the object (optics::exit::InnerPath::split): the ray it
// looks up, the light's weight there and the share that leaves, and the ray reflected inside.
struct InnerExit {
    // The ray this exit looks up: the transmitted one, or, with no exit (a degenerate proxy),
    // the ray going on as if the object were not there.
    ray_o: vec3<f32>,
    ray_d: vec3<f32>,
    // The light's RGB weight on arriving (after absorption) and the share that leaves.
    weight: vec3<f32>,
    share: f32,
    // Whether there was an exit; if so, the ray reflected inside and its weight.
    ok: bool,
    inner_d: vec3<f32>,
    inner_weight: vec3<f32>,
    // How far the transmitted ray turns per radian a facet tilts (optics::rough::spread; set
    // by the rough variant).
    spread: f32,
}

// The object's transforms, read once per pixel.
struct ObjectSpace {
    world_from_local: mat4x4<f32>,
    local_from_world: mat4x4<f32>,
    // Normals go from local to world with the inverse transpose.
    normal_to_world: mat3x3<f32>,
}

fn object_space(instance: u32) -> ObjectSpace {
    let local_from_world = mesh_functions::get_local_from_world(instance);
    let normal_to_world = transpose(mat3x3(local_from_world[0].xyz, local_from_world[1].xyz, local_from_world[2].xyz));
    return ObjectSpace(mesh_functions::get_world_from_local(instance), local_from_world, normal_to_world);
}

fn inner_exit(o: vec3<f32>, d: vec3<f32>, weight_in: vec3<f32>, ior: f32, space: ObjectSpace) -> InnerExit {
    let o_local = (space.local_from_world * vec4(o, 1.0)).xyz;
    let d_local = normalize((space.local_from_world * vec4(d, 0.0)).xyz);
    let e = exit_local(o_local, d_local);
    var x = InnerExit(o, d, weight_in, 1.0, e.ok, d, weight_in, 0.0);
    if e.ok {
        x.ray_o = (space.world_from_local * vec4(o_local + e.t * d_local, 1.0)).xyz;
#ifdef PRISM_ABSORPTION
        x.weight *= exp(-material.absorption.xyz * length(x.ray_o - o));
#endif
        let outward = normalize(space.normal_to_world * e.normal);
        x.inner_d = reflect(d, -outward);
        x.ray_d = refract(d, -outward, ior);
        var f = 1.0;
        x.share = 0.0;
        if dot(x.ray_d, x.ray_d) > 0.0 {
            f = optics::fresnel(dot(d, outward), ior, 1.0);
            x.share = 1.0 - f;
#ifdef PRISM_ROUGH
            x.spread = rough::spread(ior, dot(d, outward), dot(x.ray_d, outward));
#endif
        }
        x.inner_weight = x.weight * f;
    }
    return x;
}

// What leaves at an exit after the first. Inside a sphere every chord meets the surface at
// the angle of the chord before it, so every exit has the first one's exact Fresnel F and the
// light leaving after k ≥ 1 internal reflections carries at most (1 − F)²F ≤ 4/27 < 0.15 of
// the pixel's (with the eye outside; with the eye inside, at most F²(1 − F), the same bound):
// below SEARCH_MIN_THROUGHPUT, read by direction whatever the pixel. For a sphere with exact
// Fresnel that is decided here, with no search in the code: software rasterisers would run it
// (a sphere scaled unevenly, or a material with `reflectance` seen from inside, can carry
// more; they read by direction too). A mesh's later exits are read by direction too
// (optics::exit::Interior::searches_later_exits): its exit map places them approximately,
// and a search from there bought no accuracy (README, ninth run); a box's are searched.
fn later_exit_radiance(origin: vec3<f32>, dir: vec3<f32>, throughput: f32, f: lookup::Footprint) -> vec3<f32> {
#if PRISM_EXIT == 1
#if PRISM_FRESNEL == 0
    return optics::finite(by_direction(dir));
#else
    return radiance(origin, dir, throughput, f);
#endif
#else if PRISM_EXIT == 3
    return optics::finite(by_direction(dir));
#else
    return radiance(origin, dir, throughput, f);
#endif
}

// optics::exit::InnerPath::radiance: the light that leaves the object for a ray travelling
// inside it from world point `origin` along unit `dir`, carrying `throughput` of the pixel's
// light; `bounces` exits are followed. The first exit is written apart from the later ones:
// its ray takes its footprint from its own derivatives (every pixel of a quad gets there: no
// branch yet), later ones reuse it; and later exits of a sphere never search. `alpha_in` is
// the lobe the ray brought in through a rough surface (0 when smooth).
fn inner_radiance(origin: vec3<f32>, dir: vec3<f32>, ior: f32, bounces: u32, throughput: f32, entered: bool, space: ObjectSpace, alpha_in: f32) -> vec3<f32> {
    var x = inner_exit(origin, dir, vec3(1.0), ior, space);
    var f_ray = lookup::footprint(x.ray_d);
#ifdef PRISM_ROUGH
    // The lobe of the way in and of the first exit (optics::rough::combined_alpha); later
    // exits read the same width.
    let alpha = surface_roughness * surface_roughness;
    f_ray.alpha = rough::combined_alpha(alpha_in, rough::transmitted_alpha(alpha, x.spread));
#endif
    var out = vec3(0.0);
    if x.share > 0.0 {
        out += x.weight * x.share * radiance(x.ray_o, x.ray_d, throughput * carried(x.weight) * x.share, f_ray);
    }
    for (var k = 1u; k <= bounces && x.ok; k++) {
        x = inner_exit(x.ray_o, x.inner_d, x.inner_weight, ior, space);
        if x.share > 0.0 {
            out += x.weight * x.share * later_exit_radiance(x.ray_o, x.ray_d, throughput * carried(x.weight) * x.share, f_ray);
        }
    }
    // Light that came in leaves again: what is still inside after the last exit followed
    // leaves (placed approximately, not lost): through one more exit of a sphere or box,
    // refracted there (along the reflected ray under total internal reflection), read by
    // direction; from a mesh, in no particular direction (light trapped by total internal
    // reflection in a mesh's thin parts turns at every bounce, and one more exit would be a
    // march): it sees the environment's mean. From an eye inside a path can be trapped for
    // good.
    if x.ok && entered {
#if PRISM_EXIT == 3
        out += x.inner_weight * optics::finite(environment_mean());
#else
        let last = inner_exit(x.ray_o, x.inner_d, x.inner_weight, ior, space);
        out += last.weight * optics::finite(by_direction(select(last.inner_d, last.ray_d, last.share > 0.0)));
#endif
    }
    return out;
}
#endif

// optics::SurfaceOptics::shade_through
@fragment
fn fragment(in: VertexOutput, @builtin(front_facing) front_facing: bool) -> @location(0) vec4<f32> {
    // The textures, read first (in uniform control flow, for their mip levels).
    var tint = material.tint.rgb;
    var base_color = material.base_color.rgb;
    surface_roughness = material.roughness;
#ifdef VERTEX_UVS_A
#ifdef PRISM_TINT_TEXTURE
    tint *= textureSample(tint_texture, tint_sampler, in.uv).rgb;
#endif
#ifdef PRISM_BASE_COLOR_TEXTURE
    base_color *= textureSample(base_color_texture, base_color_sampler, in.uv).rgb;
#endif
#ifdef PRISM_ROUGHNESS_TEXTURE
    surface_roughness *= clamp(textureSample(roughness_texture, roughness_sampler, in.uv).g, 0.0, 1.0);
#endif
#ifdef PRISM_NORMAL_MAP
    let normal_texel = textureSample(normal_map_texture, normal_map_sampler, in.uv).rgb;
#endif
#endif
    let to_surface = in.world_position.xyz - view.world_position;
    let eye_distance = length(to_surface);
    let incident = to_surface / max(eye_distance, 1e-20);
    // A zero-length or non-finite normal (bad mesh data) counts as facing the eye.
    var n = in.world_normal;
    let len2 = dot(n, n);
    let usable_normal = len2 > 1e-12 && len2 < 1e30;
    if usable_normal {
        n = n * inverseSqrt(len2);
    } else {
        n = -incident;
    }
    // Seen from behind the surface (a back face: the eye is inside the medium). Both the
    // triangle and the interpolated normal must say so: near a silhouette a front face's
    // interpolated normal can point away from the eye, which is a shading artefact, not an eye
    // inside (such a normal is mirrored about the view plane to face the eye). A transform
    // with a negative determinant turns the triangles' winding over.
    let m = mesh_functions::get_world_from_local(in.instance_index);
    let turned_over = determinant(mat3x3(m[0].xyz, m[1].xyz, m[2].xyz)) < 0.0;
    let away = dot(n, incident) > 0.0;
    let inside = away && front_facing == turned_over;
#ifdef PRISM_NORMAL_MAP
#ifdef VERTEX_TANGENTS
#ifdef VERTEX_UVS_A
    // The mapped normal (optics::mapped_normal) of the outside; seen from inside, reversed.
    // Which side the eye is on is the mesh's to say, not the map's.
    var flip_y = false;
#ifdef PRISM_FLIP_NORMAL_MAP_Y
    flip_y = true;
#endif
    n = optics::mapped_normal(select(n, in.world_normal, usable_normal), in.world_tangent, normal_texel, flip_y);
#endif
#endif
#endif
    if inside {
        n = -n;
    }
    // A normal facing away from the eye (interpolated near a silhouette, or mapped) is mirrored
    // about the view plane to face it.
    let facing = dot(n, incident);
    if facing > 0.0 {
        n -= 2.0 * facing * incident;
    }
    let cos_i = clamp(-dot(n, incident), 0.0, 1.0);
    let position = in.world_position.xyz;
    // The mirror direction and how it turns across the pixel, taken before any branch.
    let mirrored = reflect(incident, n);
    var f_mirrored = lookup::footprint(mirrored);
    // A rough surface (optics::rough): GGX α, and the reflected lobe read along its dominant
    // direction.
    var alpha = 0.0;
    var read_mirrored = mirrored;
#ifdef PRISM_ROUGH
    alpha = surface_roughness * surface_roughness;
    read_mirrored = rough::dominant_direction(n, mirrored, alpha);
    f_mirrored.alpha = alpha;
#endif

    // The one ray read at this point besides the inner paths, and its RGB weight: the mirror
    // reflection with the eye outside; with the eye inside and one wavelength sample, the light
    // leaving here (whose reflection goes inside, so no pixel needs both: one lookup in the
    // code instead of two, which software rasterisers would both run).
    var surface_weight = vec3(0.0);
    var surface_dir = read_mirrored;
    var surface_f = f_mirrored;
    var refracted = vec3(0.0);
#ifdef PRISM_HAS_EXIT
    let space = object_space(in.instance_index);
#endif
#ifdef PRISM_MIRROR
    surface_weight = vec3(1.0);
#else
    for (var i = 0u; i < #{PRISM_SAMPLES}u; i++) {
        let weight = material.samples[i].xyz;
        let ior = material.samples[i].w;
#ifdef PRISM_HAS_EXIT
        // The light that goes inside: refracted here, or (the eye inside: this point is an
        // exit) reflected here. One inner path per sample in the code, for the reason above.
        var start = mirrored;
        var bounces = max(#{PRISM_BOUNCES}u, 1u) - 1u;
        var into = 0.0;
        var light = vec3(0.0);
        var alpha_in = 0.0;
        // The ray leaving here if the eye is inside, and its footprint, taken before the
        // branch (`inside` comes from the interpolated normal and can differ within a quad).
        let t_out = refract(incident, n, ior);
        var f_out = lookup::footprint(t_out);
#ifdef PRISM_ROUGH
        f_out.alpha = rough::transmitted_alpha(alpha, rough::spread(ior, cos_i, max(-dot(t_out, n), 0.0)));
#endif
        if inside {
            let outward = -n;
            let leaves = dot(t_out, t_out) > 0.0;
            var f = 1.0;
            if leaves {
                f = optics::fresnel(dot(incident, outward), ior, 1.0);
            }
            f = material.reflectance + (1.0 - material.reflectance) * f;
            if leaves {
#if PRISM_SAMPLES == 1
                // The one sample's weight is 1 in every channel.
                surface_weight = weight * (1.0 - f);
                surface_dir = t_out;
                surface_f = f_out;
#else
                light = (1.0 - f) * radiance(position, t_out, 1.0 - f, f_out);
#endif
            }
            into = f;
        } else {
            // WGSL refract returns the zero vector on total internal reflection.
            let t = refract(incident, n, 1.0 / ior);
            if dot(t, t) == 0.0 {
                surface_weight += weight;
                continue;
            }
            let f = material.reflectance + (1.0 - material.reflectance) * optics::fresnel(cos_i, 1.0, ior);
            surface_weight += weight * f;
            start = t;
            bounces = #{PRISM_BOUNCES}u;
            into = 1.0 - f;
#ifdef PRISM_ROUGH
            alpha_in = rough::transmitted_alpha(alpha, rough::spread(1.0 / ior, cos_i, max(-dot(t, n), 0.0)));
#endif
        }
        refracted += weight * (light + into * inner_radiance(position, start, ior, bounces, into, !inside, space, alpha_in));
#else
        let n_i = select(1.0, ior, inside);
        let n_t = select(ior, 1.0, inside);
        // WGSL refract returns the zero vector on total internal reflection.
        let t = refract(incident, n, n_i / n_t);
        // Before the branch that total internal reflection takes.
        var f_t = lookup::footprint(t);
#ifdef PRISM_ROUGH
        f_t.alpha = rough::transmitted_alpha(alpha, rough::spread(n_i / n_t, cos_i, max(-dot(t, n), 0.0)));
#endif
        if dot(t, t) == 0.0 {
            surface_weight += weight;
            continue;
        }
        let f = material.reflectance + (1.0 - material.reflectance) * optics::fresnel(cos_i, n_i, n_t);
        surface_weight += weight * f;
        var light = radiance(position, t, 1.0 - f, f_t);
#ifdef PRISM_ABSORPTION
        if !inside {
            let cos_t = max(-dot(n, t), 0.0);
            light *= exp(-material.absorption.xyz * material.absorption.w * cos_t);
        }
#endif
        refracted += weight * (1.0 - f) * light;
#endif
    }
#endif

    var surface_light = vec3(0.0);
    var from_planar_view = false;
#ifdef PRISM_PLANAR
    // A planar mirror seen by a camera with a planar view: the reflection is what that view
    // saw through this point (crate::planar). Rows match per view, so the loop is uniform
    // over the draw.
    if !inside {
        // The mesh's own normal (a slab's edges and other face are not the mirror).
        let geometric_normal = select(-incident, in.world_normal * inverseSqrt(len2), usable_normal);
        var matched = -1;
        var other = -1;
        for (var i = 0u; i < #{PRISM_MAX_PLANAR_VIEWS}u; i++) {
            let row = planar_rows[material.planar_first + i];
            if planar::same_eye(row, view.world_position) {
                let uv = planar::screen_uv(row, position);
                if uv.z > 0.0 && planar::on_plane(row, position, geometric_normal) {
                    surface_light = textureSampleLevel(planar_views, linear_sampler, uv.xy, u32(row.extent.z), 0.0).rgb;
                    from_planar_view = true;
                }
                matched = i32(i);
                break;
            }
            if other < 0 && row.eye.w > 0.5 {
                other = i32(i);
            }
        }
#ifndef PRISM_ENVIRONMENT
        // Without a probe, what another view shows of this mirror (a probe's capture, a planar
        // view deeper than MAX_PLANAR_DEPTH; a point outside its own view): the first view's
        // texel at this point, clamped to its edge. Approximate, never black.
        let pick = select(other, matched, matched >= 0);
        if !from_planar_view && pick >= 0 {
            let row = planar_rows[material.planar_first + u32(pick)];
            let uv = clamp(planar::screen_uv(row, position).xy, vec2(0.0), row.extent.xy);
            surface_light = textureSampleLevel(planar_views, linear_sampler, uv, u32(row.extent.z), 0.0).rgb;
            from_planar_view = true;
        }
#endif
    }
#endif
    if !from_planar_view {
        surface_light = radiance(position, surface_dir, carried(surface_weight), surface_f);
    }
    var color = tint * (surface_weight * surface_light + refracted);
#ifdef PRISM_ROUGH
    // Single scattering keeps this share of what the rough surface reflects and transmits
    // (the split sum's DFG term with Fresnel 1, optics::rough::albedo).
    color *= rough::albedo(albedo_table, linear_sampler, surface_roughness, cos_i);
    if !inside {
#ifdef PRISM_MIRROR
        let metallic = 1.0;
#else
        let metallic = material.reflectance;
#endif
        let f0 = pow((material.ior - 1.0) / (material.ior + 1.0), 2.0);
        color += tint * direct_specular(position, n, -incident, in.position, in.instance_index, metallic, f0);
    }
#endif
#ifdef PRISM_ABSORPTION
    if inside {
        color *= exp(-material.absorption.xyz * eye_distance);
    }
#endif
    return vec4(mix(color, base_color, material.base_color_mix), 1.0);
}

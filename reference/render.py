"""Ground truth for bevy_prism: renders a scene file (assets/scenes/*.json) with Mitsuba 3.

The scene file is the one `cargo run --example render_scene` renders with bevy_prism; its schema
is documented in assets/scenes/README.md and parsed strictly here and in `bevy_prism::eval::scene`
(unknown keys and bad values are errors naming the key).

Conventions matched to bevy_prism:
- Environment: bevy_prism's equirectangular mapping puts u = 0.5 at -Z with u growing towards +X;
  Mitsuba's envmap puts u = 0 at -Z, so the emitter is turned a further 180 degrees about +Y.
  Negative texels are clamped to 0, then to `clamp` if given, then scaled by `intensity`.
- Emissive objects are area emitters with a black diffuse BSDF (a null BSDF would let rays through);
  like Bevy's back-face-culled meshes they emit from their front side only.
- Checker planes are the same tiles as in bevy_prism: two meshes, one per colour.
- Mirror: a perfect conductor. Dielectric: smooth dielectric, exterior IOR exactly 1. With a
  `roughness` r > 0 (perceptual, as bevy_prism's): `roughconductor` / `roughdielectric` with the
  GGX distribution and alpha = r^2 (visible-normal sampling). With a finite
  Abbe number the scene is rendered once per colour channel with that channel's Cauchy IOR
  (bevy_prism's `optics::dispersed_ior` at 612 / 549 / 465 nm) and the channels are recombined.
- Camera: pinhole, vertical FOV, box pixel filter, path tracer with `max_depth` bounces and no
  Russian roulette before it (multiple internal reflections, facing mirrors).

Usage:
    python reference/render.py assets/scenes/*.json --out-dir reference/images [--spp N] [--seed S]
"""

import argparse
import json
import math
import os
import struct
import sys
import tempfile
import time

import numpy as np
import mitsuba as mi

mi.set_variant("scalar_rgb")
T = mi.ScalarTransform4f

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ASSETS = os.path.join(REPO, "assets")

# bevy_prism::optics constants (keep in step with src/optics.rs).
LAMBDA_D, LAMBDA_F, LAMBDA_C = 587.56, 486.13, 656.27
CHANNEL_WAVELENGTHS = (612.0, 549.0, 465.0)


def dispersed_ior(n_d, abbe, lam):
    """Cauchy fit n = A + B / lambda^2 through n_d with Abbe number `abbe` (optics::dispersed_ior)."""
    if abbe is None or not math.isfinite(abbe):
        return n_d
    inv2 = lambda l: 1.0 / (l * l)
    b = (n_d - 1.0) / (abbe * (inv2(LAMBDA_F) - inv2(LAMBDA_C)))
    a = n_d - b * inv2(LAMBDA_D)
    return max(a + b * inv2(lam), 1.0)


# ---------------------------------------------------------------------------------------------
# Strict reading of the scene file (the Rust side, bevy_prism::eval::scene, is the authority;
# this mirrors its keys so both renderers refuse the same files).


class SceneError(Exception):
    pass


def strict(obj, path, required, optional=()):
    if not isinstance(obj, dict):
        raise SceneError(f"{path}: expected an object")
    for key in obj:
        if key not in required and key not in optional:
            raise SceneError(f"{path}.{key}: unknown key (expected one of {', '.join(list(required) + list(optional))})")
    for key in required:
        if key not in obj:
            raise SceneError(f"{path}.{key}: missing")
    return obj


def one_of(obj, path, variants):
    if not isinstance(obj, dict) or len(obj) != 1:
        raise SceneError(f"{path}: expected exactly one of {', '.join(variants)}")
    (key, value), = obj.items()
    if key not in variants:
        raise SceneError(f"{path}.{key}: unknown variant (expected one of {', '.join(variants)})")
    return key, value


def vec3(v, path):
    if not (isinstance(v, list) and len(v) == 3 and all(not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) for x in v)):
        raise SceneError(f"{path}: expected three finite numbers, got {v!r}")
    return [float(x) for x in v]


def colour(v, path):
    c = vec3(v, path)
    if any(x < 0 for x in c):
        raise SceneError(f"{path}: colour channels must be >= 0, got {v!r}")
    return c


def number(v, path):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SceneError(f"{path}: expected a finite number, got {v!r}")
    return float(v)


def integer(v, path, lo, hi):
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise SceneError(f"{path}: expected an integer in {lo}..={hi}, got {v!r}")
    return v


def pair(v, path):
    if not (isinstance(v, list) and len(v) == 2):
        raise SceneError(f"{path}: expected two numbers, got {v!r}")
    return [positive(x, path) for x in v]


def roughness(material, path):
    """A material's perceptual roughness in [0, 1] (0 when absent)."""
    r = number(material.get("roughness", 0.0), path)
    if not 0.0 <= r <= 1.0:
        raise SceneError(f"{path}: {r} must be within 0..=1")
    return r


def positive(v, path):
    if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise SceneError(f"{path}: expected a positive number, got {v!r}")
    return float(v)


# ---------------------------------------------------------------------------------------------
# Geometry shared with bevy_prism.


def transform_of(obj, path):
    pos = vec3(obj.get("position", [0, 0, 0]), f"{path}.position")
    rot = vec3(obj.get("rotation_deg", [0, 0, 0]), f"{path}.rotation_deg")
    scale = obj.get("scale", 1.0)
    if isinstance(scale, (int, float)):
        scale = [positive(scale, f"{path}.scale")] * 3
    else:
        scale = [positive(s, f"{path}.scale") for s in vec3(scale, f"{path}.scale")]
    # R = Rx * Ry * Rz, as in bevy_prism::eval::scene::Object::transform.
    return (
        T().translate(pos)
        @ T().rotate([1, 0, 0], rot[0])
        @ T().rotate([0, 1, 0], rot[1])
        @ T().rotate([0, 0, 1], rot[2])
        @ T().scale(scale)
    )


def checker_tiles(size, tiles):
    """Two triangle lists (colour a, colour b) tiling the plane y = 0 of extent size[0] x size[1]."""
    sx, sz = size
    nx, nz = tiles
    out = ([], [])
    for i in range(nx):
        for k in range(nz):
            x0, x1 = -sx / 2 + sx * i / nx, -sx / 2 + sx * (i + 1) / nx
            z0, z1 = -sz / 2 + sz * k / nz, -sz / 2 + sz * (k + 1) / nz
            out[(i + k) % 2].append([(x0, 0, z0), (x0, 0, z1), (x1, 0, z1), (x1, 0, z0)])
    return out


def write_ply(path, positions, normals, triangles):
    with open(path, "wb") as f:
        header = (
            "ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(positions)}\nproperty float x\nproperty float y\nproperty float z\n"
            + ("property float nx\nproperty float ny\nproperty float nz\n" if normals is not None else "")
            + f"element face {len(triangles)}\nproperty list uchar int vertex_indices\nend_header\n"
        )
        f.write(header.encode())
        for i, p in enumerate(positions):
            f.write(struct.pack("<3f", *p))
            if normals is not None:
                f.write(struct.pack("<3f", *normals[i]))
        for t in triangles:
            f.write(struct.pack("<B3i", 3, *t))


def quads_ply(path, quads):
    positions, triangles = [], []
    for q in quads:
        base = len(positions)
        positions.extend(q)
        # Counter-clockwise seen from +Y, so the front face (and the emission) points up.
        triangles += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    write_ply(path, positions, [(0, 1, 0)] * len(positions), triangles)


def glb_mesh(path, mesh_index, out):
    """Positions, normals and indices of the first primitive of a glTF binary's mesh (no node
    transforms: bevy_prism loads `file#Mesh{index}/Primitive0` the same way)."""
    data = open(path, "rb").read()
    if data[:4] != b"glTF":
        raise SceneError(f"{path}: not a glTF binary")
    n = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20 : 20 + n])
    bin_start = 20 + n + 8
    prim = doc["meshes"][mesh_index]["primitives"][0]

    def accessor(i, comps):
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        start = bin_start + view.get("byteOffset", 0) + a.get("byteOffset", 0)
        dtype = np.dtype({5126: np.float32, 5125: np.uint32, 5123: np.uint16}[a["componentType"]])
        stride = view.get("byteStride", dtype.itemsize * comps)  # interleaved attributes
        return np.ndarray((a["count"], comps), dtype=dtype, buffer=data, offset=start, strides=(stride, dtype.itemsize)).copy()

    pos = accessor(prim["attributes"]["POSITION"], 3)
    nrm = accessor(prim["attributes"]["NORMAL"], 3)
    idx = accessor(prim["indices"], 1).reshape(-1, 3).astype(np.int64)
    write_ply(out, pos.tolist(), nrm.tolist(), idx.tolist())


# ---------------------------------------------------------------------------------------------


def load_environment(env, path):
    key, value = one_of(env, path, ["hdri", "color"])
    if key == "color":
        return {"type": "constant", "radiance": {"type": "rgb", "value": colour(value, f"{path}.color")}}
    strict(value, f"{path}.hdri", ["file"], ["rotation_deg", "intensity", "clamp"])
    file = os.path.join(ASSETS, value["file"])
    if not os.path.isfile(file):
        raise SceneError(f"{path}.hdri.file: {file} does not exist")
    bitmap = mi.Bitmap(file).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.Float32, False)
    pixels = np.clip(np.array(bitmap), 0.0, None)
    if "clamp" in value:
        pixels = np.minimum(pixels, positive(value["clamp"], f"{path}.hdri.clamp"))
    intensity = number(value.get("intensity", 1.0), f"{path}.hdri.intensity")
    if intensity < 0:
        raise SceneError(f"{path}.hdri.intensity: {intensity} must be >= 0")
    pixels = pixels * intensity
    rotation = number(value.get("rotation_deg", 0.0), f"{path}.hdri.rotation_deg")
    return {
        "type": "envmap",
        "bitmap": mi.Bitmap(pixels.astype(np.float32)),
        # bevy_prism's u = 0.5 at -Z, Mitsuba's u = 0 at -Z: half a turn more.
        "to_world": T().rotate([0, 1, 0], rotation + 180.0),
    }


def build(scene, tmp, channel=None):
    """A Mitsuba scene dict; `channel` picks the per-channel IOR of dispersive dielectrics."""
    strict(scene, "scene", ["environment", "camera", "objects"], ["name", "description", "reference"])
    ref = strict(scene.get("reference", {}), "reference", [], ["spp", "max_depth"])
    spp = integer(ref.get("spp", 1024), "reference.spp", 1, 1 << 24)
    depth = integer(ref.get("max_depth", 32), "reference.max_depth", 1, 1024)
    cam = strict(scene["camera"], "camera", ["position", "target", "fov_deg", "width", "height"])
    fov = positive(cam["fov_deg"], "camera.fov_deg")
    if fov >= 180:
        raise SceneError(f"camera.fov_deg: {fov} must be in (0, 180)")
    width = integer(cam["width"], "camera.width", 1, 4096)
    height = integer(cam["height"], "camera.height", 1, 4096)
    if vec3(cam["position"], "camera.position") == vec3(cam["target"], "camera.target"):
        raise SceneError("camera.target: equals camera.position")
    if not isinstance(scene["objects"], list):
        raise SceneError("objects: expected a list")
    d = {
        "type": "scene",
        "integrator": {
            "type": "path",
            "max_depth": depth,
            "rr_depth": depth,
            "hide_emitters": False,
        },
        "sensor": {
            "type": "perspective",
            "fov": fov,
            "fov_axis": "y",
            "near_clip": 0.01,
            "to_world": T().look_at(
                origin=vec3(cam["position"], "camera.position"),
                target=vec3(cam["target"], "camera.target"),
                up=[0, 1, 0],
            ),
            "film": {
                "type": "hdrfilm",
                "width": width,
                "height": height,
                "pixel_format": "rgb",
                "rfilter": {"type": "box"},
            },
            "sampler": {"type": "multijitter", "sample_count": spp},
        },
        "environment": load_environment(scene["environment"], "environment"),
    }
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0, 0, 0]}}
    for i, obj in enumerate(scene["objects"]):
        p = f"objects[{i}]"
        strict(obj, p, ["shape", "material"], ["name", "position", "rotation_deg", "scale", "probe"])
        if obj.get("probe") is not None:  # bevy_prism's settings; checked so both sides refuse the same files
            probe = strict(obj["probe"], f"{p}.probe", [], ["resolution", "near"])
            if "resolution" in probe:
                integer(probe["resolution"], f"{p}.probe.resolution", 1, 4096)
            if "near" in probe:
                positive(probe["near"], f"{p}.probe.near")
        to_world = transform_of(obj, p)
        shape, sv = one_of(obj["shape"], f"{p}.shape", ["sphere", "box", "plane", "mesh"])
        mat, mv = one_of(obj["material"], f"{p}.material", ["emissive", "checker", "mirror", "dielectric"])
        if mat == "checker":
            if shape != "plane":
                raise SceneError(f"{p}.material.checker: only a plane shape can have a checker material")
            strict(mv, f"{p}.material.checker", ["a", "b", "tiles"])
            strict(sv, f"{p}.shape.plane", ["size"])
            size = pair(sv["size"], f"{p}.shape.plane.size")
            tiles = mv["tiles"]
            if not (isinstance(tiles, list) and len(tiles) == 2):
                raise SceneError(f"{p}.material.checker.tiles: expected two integers, got {tiles!r}")
            tiles = [integer(t, f"{p}.material.checker.tiles", 1, 256) for t in tiles]
            for j, quads in enumerate(checker_tiles(size, tiles)):
                ply = os.path.join(tmp, f"object{i}_{j}.ply")
                quads_ply(ply, quads)
                c = colour(mv["ab"[j]], f"{p}.material.checker.{'ab'[j]}")
                d[f"object{i}_{j}"] = {
                    "type": "ply",
                    "filename": ply,
                    "to_world": to_world,
                    "bsdf": black,
                    "emitter": {"type": "area", "radiance": {"type": "rgb", "value": c}},
                }
            continue
        if shape == "sphere":
            strict(sv, f"{p}.shape.sphere", ["radius"])
            s = {"type": "sphere", "to_world": to_world @ T().scale(positive(sv["radius"], f"{p}.shape.sphere.radius"))}
        elif shape == "box":
            strict(sv, f"{p}.shape.box", ["size"])
            half = [positive(x, f"{p}.shape.box.size") / 2 for x in vec3(sv["size"], f"{p}.shape.box.size")]
            s = {"type": "cube", "to_world": to_world @ T().scale(half)}
        elif shape == "plane":
            strict(sv, f"{p}.shape.plane", ["size"])
            sx, sz = pair(sv["size"], f"{p}.shape.plane.size")
            # Mitsuba's rectangle is [-1, 1]^2 facing +Z; bevy's Plane3d faces +Y.
            s = {"type": "rectangle", "to_world": to_world @ T().rotate([1, 0, 0], -90) @ T().scale([sx / 2, sz / 2, 1])}
        else:
            strict(sv, f"{p}.shape.mesh", ["file"], ["mesh"])
            file = os.path.join(ASSETS, sv["file"])
            if not os.path.isfile(file):
                raise SceneError(f"{p}.shape.mesh.file: {file} does not exist")
            if not file.endswith(".glb"):
                raise SceneError(f"{p}.shape.mesh.file: {sv['file']} is not a .glb file")
            ply = os.path.join(tmp, f"object{i}.ply")
            try:
                glb_mesh(file, integer(sv.get("mesh", 0), f"{p}.shape.mesh.mesh", 0, 1 << 20), ply)
            except (IndexError, KeyError) as e:
                raise SceneError(f"{p}.shape.mesh: cannot read mesh {sv.get('mesh', 0)} of {sv['file']}: {e!r}")
            s = {"type": "ply", "filename": ply, "to_world": to_world, "face_normals": False}
        if mat == "emissive":
            strict(mv, f"{p}.material.emissive", ["color"])
            s["bsdf"] = black
            s["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": colour(mv["color"], f"{p}.material.emissive.color")}}
        elif mat == "mirror":
            strict(mv, f"{p}.material.mirror", [], ["tint", "roughness"])
            tint = colour(mv.get("tint", [1, 1, 1]), f"{p}.material.mirror.tint")
            r = roughness(mv, f"{p}.material.mirror.roughness")
            s["bsdf"] = {"type": "conductor", "material": "none", "specular_reflectance": {"type": "rgb", "value": tint}}
            if r > 0:
                s["bsdf"].update({"type": "roughconductor", "distribution": "ggx", "alpha": r * r})
        else:
            strict(mv, f"{p}.material.dielectric", ["ior"], ["abbe", "tint", "roughness"])
            ior = number(mv["ior"], f"{p}.material.dielectric.ior")
            if ior < 1:
                raise SceneError(f"{p}.material.dielectric.ior: {ior} must be >= 1 (a denser outside medium is not modelled)")
            abbe = mv.get("abbe")
            if abbe is not None and number(abbe, f"{p}.material.dielectric.abbe") < 1:
                raise SceneError(f"{p}.material.dielectric.abbe: {abbe} must be >= 1")
            if channel is not None:
                ior = dispersed_ior(ior, abbe, CHANNEL_WAVELENGTHS[channel])
            tint = colour(mv.get("tint", [1, 1, 1]), f"{p}.material.dielectric.tint")
            s["bsdf"] = {
                "type": "dielectric",
                "int_ior": ior,
                "ext_ior": 1.0,
                "specular_transmittance": {"type": "rgb", "value": tint},
            }
            r = roughness(mv, f"{p}.material.dielectric.roughness")
            if r > 0:
                s["bsdf"].update({"type": "roughdielectric", "distribution": "ggx", "alpha": r * r})
        d[f"object{i}"] = s
    return d


def no_duplicates(pairs):
    keys = [k for k, _ in pairs]
    for k in keys:
        if keys.count(k) > 1:
            raise SceneError(f"duplicate key {k!r}")
    return dict(pairs)


def no_constants(name):
    raise SceneError(f"{name} is not a JSON number")


def dispersive(scene):
    for obj in scene["objects"]:
        m = obj["material"].get("dielectric")
        if m is not None and m.get("abbe") is not None and math.isfinite(m["abbe"]):
            return True
    return False


def render(scene, spp=None, seed=0):
    if spp is not None:
        scene = dict(scene, reference=dict(scene.get("reference", {}), spp=spp))
    with tempfile.TemporaryDirectory() as tmp:
        base = build(scene, tmp)  # validates the whole file first
        if dispersive(scene):
            channels = [np.array(mi.render(mi.load_dict(build(scene, tmp, c)), seed=seed)) for c in range(3)]
            return np.stack([channels[c][:, :, c] for c in range(3)], axis=-1)
        return np.array(mi.render(mi.load_dict(base), seed=seed))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--out-dir", default=os.path.join(REPO, "reference", "images"))
    ap.add_argument("--spp", type=int, help="override the scene's reference.spp")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--suffix", default="", help="appended to the output names (e.g. .seed1)")
    args = ap.parse_args()
    os.makedirs(args.out_dir, exist_ok=True)
    for path in args.scenes:
        name = os.path.splitext(os.path.basename(path))[0]
        try:
            with open(path) as f:
                scene = json.load(f, object_pairs_hook=no_duplicates, parse_constant=no_constants)
            start = time.time()
            image = render(scene, args.spp, args.seed)
        except (SceneError, json.JSONDecodeError, OSError) as e:
            print(f"error: {path}: {e}", file=sys.stderr)
            sys.exit(2)
        seconds = time.time() - start
        out = os.path.join(args.out_dir, f"{name}{args.suffix}.exr")
        mi.Bitmap(image.astype(np.float32)).convert(component_format=mi.Struct.Type.Float16).write(out)
        spp = args.spp or scene.get("reference", {}).get("spp", 1024)
        meta = {
            "scene": os.path.relpath(os.path.abspath(path), REPO),
            "renderer": f"Mitsuba {mi.__version__} scalar_rgb, path tracer",
            "spp": spp,
            "max_depth": scene.get("reference", {}).get("max_depth", 32),
            "seed": args.seed,
            "renders": 3 if dispersive(scene) else 1,
            "seconds": round(seconds, 1),
            "date": time.strftime("%Y-%m-%d"),
        }
        with open(os.path.join(args.out_dir, f"{name}{args.suffix}.json"), "w") as f:
            json.dump(meta, f, indent=2)
            f.write("\n")
        print(f"{out}: {spp} spp x {meta['renders']} in {seconds:.1f} s")


if __name__ == "__main__":
    main()

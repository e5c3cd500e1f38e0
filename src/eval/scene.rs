//! Scene files: one JSON description that both bevy_prism ([`stage`](super::stage)) and the
//! Mitsuba 3 reference (`reference/render.py`) render. The schema is documented with examples
//! in `assets/scenes/README.md`.
//!
//! Parsing is strict: an unknown key, a missing key or a bad value is an error that names the
//! key by its path (`objects[2].material.dielectric.ior: ...`), so a typo never silently falls
//! back to a default in one renderer and not the other.

use std::path::{Path, PathBuf};

use bevy::math::{Quat, Vec3};
use bevy::transform::components::Transform;
use serde::Deserialize;

/// A scene: environment, camera and objects, plus the reference renderer's settings.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// A title.
    #[serde(default)]
    pub name: String,
    /// What the scene tests.
    #[serde(default)]
    pub description: String,
    /// What rays that hit nothing see.
    pub environment: Environment,
    /// The view.
    pub camera: CameraDesc,
    /// Everything in the scene.
    pub objects: Vec<Object>,
    /// Mitsuba's settings (ignored by bevy_prism).
    #[serde(default)]
    pub reference: ReferenceSettings,
}

/// The environment: an equirectangular HDRI or a constant colour.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Environment {
    /// An equirectangular image from `assets/` (bevy_prism's mapping: `u = 0.5` looks along
    /// −Z, `u` grows towards +X, `v = 0` is +Y).
    Hdri(Hdri),
    /// Linear RGB radiance in every direction.
    Color([f32; 3]),
}

/// An equirectangular HDRI environment.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Hdri {
    /// Path relative to `assets/`.
    pub file: String,
    /// Turn about +Y, in degrees (counter-clockwise seen from above, as Bevy's `Skybox::rotation`).
    #[serde(default)]
    pub rotation_deg: f32,
    /// Multiplies every texel.
    #[serde(default = "one")]
    pub intensity: f32,
    /// Texels above this are clamped to it (before `intensity`), to tame suns.
    #[serde(default)]
    pub clamp: Option<f32>,
}

/// A pinhole camera.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    /// Eye position.
    pub position: [f32; 3],
    /// Point looked at (up is +Y).
    pub target: [f32; 3],
    /// Vertical field of view, in degrees.
    pub fov_deg: f32,
    /// Image width, in pixels.
    pub width: u32,
    /// Image height, in pixels.
    pub height: u32,
}

/// An object: a shape, a material and a transform `T · Rx · Ry · Rz · S`.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// A label for messages.
    #[serde(default)]
    pub name: String,
    /// The geometry, in object space.
    pub shape: Shape,
    /// What the surface does.
    pub material: MaterialDesc,
    /// Translation.
    #[serde(default)]
    pub position: [f32; 3],
    /// Rotations about X, Y and Z in degrees, applied Z first (`R = Rx · Ry · Rz`).
    #[serde(default)]
    pub rotation_deg: [f32; 3],
    /// A uniform factor or one per axis.
    #[serde(default)]
    pub scale: Scale,
    /// Probe settings of a mirror or dielectric (defaults otherwise).
    #[serde(default)]
    pub probe: Option<ProbeDesc>,
}

/// Object scale.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(untagged)]
pub enum Scale {
    /// The same on every axis.
    Uniform(f32),
    /// Per axis.
    PerAxis([f32; 3]),
}

impl Default for Scale {
    fn default() -> Self {
        Self::Uniform(1.0)
    }
}

/// Object geometry.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// A sphere at the origin.
    Sphere {
        /// Radius.
        radius: f32,
    },
    /// An axis-aligned box centred on the origin.
    Box {
        /// Edge lengths along X, Y, Z.
        size: [f32; 3],
    },
    /// A rectangle in the XZ plane facing +Y. Keep its back out of view: an emissive plane's
    /// back is culled in Bevy but opaque black in Mitsuba, a mirror or dielectric plane is
    /// two-sided in bevy_prism but black from behind in Mitsuba.
    Plane {
        /// Extent along X and Z.
        size: [f32; 2],
    },
    /// The first primitive of a glTF mesh (node transforms are not applied).
    Mesh {
        /// Path of a `.glb` relative to `assets/`.
        file: String,
        /// Index of the mesh in the file.
        #[serde(default)]
        mesh: usize,
    },
}

/// Surface materials both renderers model exactly alike, except for the reflection and
/// refraction method under test.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MaterialDesc {
    /// Unlit constant radiance (linear RGB), from the front side.
    Emissive {
        /// Radiance.
        color: [f32; 3],
    },
    /// Unlit checkerboard tiles on a plane: `tiles[0] × tiles[1]` squares, colour `a` at the
    /// −X−Z corner.
    Checker {
        /// Radiance of the even tiles.
        a: [f32; 3],
        /// Radiance of the odd tiles.
        b: [f32; 3],
        /// Tiles along X and Z.
        tiles: [u32; 2],
    },
    /// A mirror: a perfect conductor, rough with a `roughness` above 0.
    Mirror {
        /// Reflectance per channel.
        #[serde(default = "white")]
        tint: [f32; 3],
        /// Perceptual roughness in `0..=1` (GGX, `α = roughness²`; Mitsuba's `roughconductor`).
        #[serde(default)]
        roughness: f32,
    },
    /// A dielectric in air, rough with a `roughness` above 0.
    Dielectric {
        /// Index of refraction at 587.6 nm (`>= 1`).
        ior: f32,
        /// Abbe number; absent means no dispersion.
        #[serde(default)]
        abbe: Option<f32>,
        /// Transmittance colour (bevy_prism applies it once, Mitsuba at each refraction).
        #[serde(default = "white")]
        tint: [f32; 3],
        /// Perceptual roughness in `0..=1` (GGX, `α = roughness²`; Mitsuba's
        /// `roughdielectric`).
        #[serde(default)]
        roughness: f32,
    },
}

impl MaterialDesc {
    /// Whether the material reflects or refracts (and so gets a probe).
    pub fn is_optical(&self) -> bool {
        matches!(self, Self::Mirror { .. } | Self::Dielectric { .. })
    }
}

/// Per-object probe settings; anything left out uses [`ReflectionProbe`](crate::ReflectionProbe)'s default.
#[derive(Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProbeDesc {
    /// Face resolution.
    #[serde(default)]
    pub resolution: Option<u32>,
    /// Near plane.
    #[serde(default)]
    pub near: Option<f32>,
}

/// Settings of the Mitsuba reference render.
#[derive(Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSettings {
    /// Samples per pixel (multi-jittered).
    #[serde(default = "default_spp")]
    pub spp: u32,
    /// Path depth.
    #[serde(default = "default_depth")]
    pub max_depth: u32,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        Self { spp: default_spp(), max_depth: default_depth() }
    }
}

fn one() -> f32 {
    1.0
}
fn white() -> [f32; 3] {
    [1.0; 3]
}
fn default_spp() -> u32 {
    1024
}
fn default_depth() -> u32 {
    32
}

impl SceneFile {
    /// Parses and checks a scene; `assets` is the folder that file paths are relative to.
    pub fn parse(json: &str, assets: &Path) -> Result<Self, String> {
        let de = &mut serde_json::Deserializer::from_str(json);
        let scene: SceneFile = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            format!("{path}: {}", e.into_inner())
        })?;
        scene.check(assets)?;
        Ok(scene)
    }

    /// Reads, parses and checks the scene file at `path`.
    pub fn load(path: impl AsRef<Path>, assets: &Path) -> Result<Self, String> {
        let path = path.as_ref();
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text, assets).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The camera transform.
    pub fn camera_transform(&self) -> Transform {
        Transform::from_translation(Vec3::from(self.camera.position))
            .looking_at(self.camera.target.into(), Vec3::Y)
    }

    fn check(&self, assets: &Path) -> Result<(), String> {
        check_environment(&self.environment, assets)?;
        check_camera(&self.camera)?;
        for (i, o) in self.objects.iter().enumerate() {
            o.check(&format!("objects[{i}]"), assets)?;
        }
        if self.reference.spp == 0 {
            return Err("reference.spp: must be >= 1".into());
        }
        Ok(())
    }
}

// Value checks; each error names the key and the value.

fn finite(key: &str, v: &[f32]) -> Result<(), String> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(format!("{key}: {v:?} is not finite")) }
}

fn positive(key: &str, v: f32) -> Result<(), String> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("{key}: {v} must be a positive number")) }
}

fn colour(key: &str, c: &[f32; 3]) -> Result<(), String> {
    if c.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(())
    } else {
        Err(format!("{key}: {c:?} is not a colour (finite channels >= 0)"))
    }
}

fn existing_file(key: &str, assets: &Path, f: &str) -> Result<PathBuf, String> {
    let p = assets.join(f);
    if p.is_file() { Ok(p) } else { Err(format!("{key}: file {} does not exist", p.display())) }
}

fn check_environment(environment: &Environment, assets: &Path) -> Result<(), String> {
    match environment {
        Environment::Hdri(h) => {
            existing_file("environment.hdri.file", assets, &h.file)?;
            finite("environment.hdri.rotation_deg", &[h.rotation_deg])?;
            if !(h.intensity.is_finite() && h.intensity >= 0.0) {
                return Err(format!("environment.hdri.intensity: {} must be >= 0", h.intensity));
            }
            if let Some(c) = h.clamp {
                positive("environment.hdri.clamp", c)?;
            }
            Ok(())
        }
        Environment::Color(c) => colour("environment.color", c),
    }
}

fn check_camera(cam: &CameraDesc) -> Result<(), String> {
    finite("camera.position", &cam.position)?;
    finite("camera.target", &cam.target)?;
    if cam.position == cam.target {
        return Err("camera.target: equals camera.position".into());
    }
    if !(cam.fov_deg > 0.0 && cam.fov_deg < 180.0) {
        return Err(format!("camera.fov_deg: {} must be in (0, 180)", cam.fov_deg));
    }
    for (key, v) in [("camera.width", cam.width), ("camera.height", cam.height)] {
        if !(1..=4096).contains(&v) {
            return Err(format!("{key}: {v} must be in 1..=4096"));
        }
    }
    Ok(())
}

impl Object {
    /// Checks the object whose key is `p` (`objects[i]`).
    fn check(&self, p: &str, assets: &Path) -> Result<(), String> {
        finite(&format!("{p}.position"), &self.position)?;
        finite(&format!("{p}.rotation_deg"), &self.rotation_deg)?;
        match self.scale {
            Scale::Uniform(s) => positive(&format!("{p}.scale"), s)?,
            Scale::PerAxis(s) => s.iter().try_for_each(|s| positive(&format!("{p}.scale"), *s))?,
        }
        self.check_shape(p, assets)?;
        self.check_material(p)?;
        if let Some(probe) = &self.probe {
            if let Some(r) = probe.resolution
                && !(1..=4096).contains(&r)
            {
                return Err(format!("{p}.probe.resolution: {r} must be in 1..=4096"));
            }
            if let Some(n) = probe.near {
                positive(&format!("{p}.probe.near"), n)?;
            }
        }
        Ok(())
    }

    fn check_shape(&self, p: &str, assets: &Path) -> Result<(), String> {
        match &self.shape {
            Shape::Sphere { radius } => positive(&format!("{p}.shape.sphere.radius"), *radius),
            Shape::Box { size } => size.iter().try_for_each(|s| positive(&format!("{p}.shape.box.size"), *s)),
            Shape::Plane { size } => {
                size.iter().try_for_each(|s| positive(&format!("{p}.shape.plane.size"), *s))
            }
            Shape::Mesh { file, .. } => {
                let path = existing_file(&format!("{p}.shape.mesh.file"), assets, file)?;
                if path.extension().and_then(|e| e.to_str()) != Some("glb") {
                    return Err(format!("{p}.shape.mesh.file: {file} is not a .glb file"));
                }
                Ok(())
            }
        }
    }

    fn check_material(&self, p: &str) -> Result<(), String> {
        match &self.material {
            MaterialDesc::Emissive { color } => colour(&format!("{p}.material.emissive.color"), color),
            MaterialDesc::Checker { a, b, tiles } => {
                colour(&format!("{p}.material.checker.a"), a)?;
                colour(&format!("{p}.material.checker.b"), b)?;
                if !matches!(self.shape, Shape::Plane { .. }) {
                    return Err(format!("{p}.material.checker: only a plane can have a checker material"));
                }
                if tiles.iter().any(|t| !(1..=256).contains(t)) {
                    return Err(format!("{p}.material.checker.tiles: {tiles:?} must be in 1..=256"));
                }
                Ok(())
            }
            MaterialDesc::Mirror { tint, roughness } => {
                rough(&format!("{p}.material.mirror.roughness"), *roughness)?;
                colour(&format!("{p}.material.mirror.tint"), tint)
            }
            MaterialDesc::Dielectric { ior, abbe, tint, roughness } => {
                rough(&format!("{p}.material.dielectric.roughness"), *roughness)?;
                if !(ior.is_finite() && *ior >= 1.0) {
                    return Err(format!(
                        "{p}.material.dielectric.ior: {ior} must be >= 1 (a denser outside medium is not modelled)"
                    ));
                }
                if let Some(v) = abbe
                    && !(v.is_finite() && *v >= 1.0)
                {
                    return Err(format!("{p}.material.dielectric.abbe: {v} must be >= 1"));
                }
                colour(&format!("{p}.material.dielectric.tint"), tint)
            }
        }
    }

    /// The object's transform (`T · Rx · Ry · Rz · S`).
    pub fn transform(&self) -> Transform {
        let [x, y, z] = self.rotation_deg.map(f32::to_radians);
        let scale = match self.scale {
            Scale::Uniform(s) => Vec3::splat(s),
            Scale::PerAxis(s) => Vec3::from(s),
        };
        Transform {
            translation: self.position.into(),
            rotation: Quat::from_rotation_x(x) * Quat::from_rotation_y(y) * Quat::from_rotation_z(z),
            scale,
        }
    }

    /// A name for messages: the object's name, or its index.
    pub fn label(&self, index: usize) -> String {
        if self.name.is_empty() {
            format!("objects[{index}]")
        } else {
            format!("objects[{index}] ({})", self.name)
        }
    }
}

/// The two sets of checker tiles (colour `a`, colour `b`) of a plane of extent `size` as quads
/// in the plane `y = 0`, corners counter-clockwise seen from +Y (`reference/render.py`'s
/// `checker_tiles` builds the same).
pub fn checker_tiles(size: [f32; 2], tiles: [u32; 2]) -> [Vec<[Vec3; 4]>; 2] {
    let [sx, sz] = size;
    let [nx, nz] = tiles;
    let mut out = [Vec::new(), Vec::new()];
    for i in 0..nx {
        for k in 0..nz {
            let x0 = -sx / 2.0 + sx * i as f32 / nx as f32;
            let x1 = -sx / 2.0 + sx * (i + 1) as f32 / nx as f32;
            let z0 = -sz / 2.0 + sz * k as f32 / nz as f32;
            let z1 = -sz / 2.0 + sz * (k + 1) as f32 / nz as f32;
            out[((i + k) % 2) as usize].push([
                Vec3::new(x0, 0.0, z0),
                Vec3::new(x0, 0.0, z1),
                Vec3::new(x1, 0.0, z1),
                Vec3::new(x1, 0.0, z0),
            ]);
        }
    }
    out
}

/// A roughness in `0..=1`, or the error naming `path`.
fn rough(path: &str, r: f32) -> Result<(), String> {
    if (0.0..=1.0).contains(&r) { Ok(()) } else { Err(format!("{path}: {r} must be within 0..=1")) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assets() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
    }

    const MINIMAL: &str = r#"{
        "environment": { "color": [0.1, 0.2, 0.3] },
        "camera": { "position": [0, 0, 3], "target": [0, 0, 0], "fov_deg": 45, "width": 64, "height": 64 },
        "objects": [
            { "shape": { "sphere": { "radius": 0.5 } }, "material": { "dielectric": { "ior": 1.5 } } }
        ]
    }"#;

    #[test]
    fn minimal_scene_and_defaults() {
        let s = SceneFile::parse(MINIMAL, &assets()).unwrap();
        assert_eq!(s.objects.len(), 1);
        assert_eq!(s.reference, ReferenceSettings { spp: 1024, max_depth: 32 });
        assert_eq!(
            s.objects[0].material,
            MaterialDesc::Dielectric { ior: 1.5, abbe: None, tint: [1.0; 3], roughness: 0.0 }
        );
        assert_eq!(s.objects[0].transform(), Transform::IDENTITY);
    }

    #[test]
    fn every_shipped_scene_parses() {
        let dir = assets().join("scenes");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "json") {
                SceneFile::load(&path, &assets()).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 7, "only {n} scenes in {}", dir.display());
    }

    fn error_of(edit: impl Fn(&str) -> String) -> String {
        SceneFile::parse(&edit(MINIMAL), &assets()).unwrap_err()
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = error_of(|s| s.replace(r#""ior": 1.5"#, r#""ior": 1.5, "iorr": 2"#));
        assert!(e.starts_with("objects[0].material.dielectric"), "{e}");
        assert!(e.contains("unknown field `iorr`"), "{e}");
        let e = error_of(|s| s.replace(r#""fov_deg""#, r#""fov""#));
        assert!(e.contains("camera") && e.contains("`fov`"), "{e}");
        let e = error_of(|s| s.replace("sphere", "ball"));
        assert!(e.contains("objects[0].shape") && e.contains("`ball`"), "{e}");
    }

    #[test]
    fn bad_values_are_named() {
        let cases = [
            (r#""ior": 1.5"#, r#""ior": 0"#, "objects[0].material.dielectric.ior: 0"),
            (r#""ior": 1.5"#, r#""ior": -1.5"#, "objects[0].material.dielectric.ior: -1.5"),
            (r#""radius": 0.5"#, r#""radius": 0"#, "objects[0].shape.sphere.radius: 0"),
            (r#""width": 64"#, r#""width": 0"#, "camera.width: 0"),
            (r#""fov_deg": 45"#, r#""fov_deg": 180"#, "camera.fov_deg: 180"),
            (r#"[0.1, 0.2, 0.3]"#, r#"[0.1, -0.2, 0.3]"#, "environment.color"),
            (r#""ior": 1.5"#, r#""ior": 1.5, "abbe": 0.5"#, "objects[0].material.dielectric.abbe: 0.5"),
            (r#""ior": 1.5"#, r#""ior": 1.5, "roughness": 2"#, "objects[0].material.dielectric.roughness: 2"),
            (
                r#""ior": 1.5"#,
                r#""ior": 1.5, "roughness": -0.1"#,
                "objects[0].material.dielectric.roughness: -0.1",
            ),
            (r#""width": 64"#, r#""width": -3"#, "camera.width"),
        ];
        for (from, to, expected) in cases {
            let e = error_of(|s| s.replace(from, to));
            assert!(e.starts_with(expected), "{to}: {e}");
        }
    }

    #[test]
    fn missing_files_and_misplaced_checkers_are_named() {
        let e = error_of(|s| {
            s.replace(r#"{ "color": [0.1, 0.2, 0.3] }"#, r#"{ "hdri": { "file": "hdri/missing.exr" } }"#)
        });
        assert!(e.starts_with("environment.hdri.file") && e.contains("missing.exr"), "{e}");
        let e = error_of(|s| {
            s.replace(r#"{ "sphere": { "radius": 0.5 } }"#, r#"{ "mesh": { "file": "nope.glb" } }"#)
        });
        assert!(e.starts_with("objects[0].shape.mesh.file") && e.contains("nope.glb"), "{e}");
        let e = error_of(|s| {
            s.replace(
                r#"{ "dielectric": { "ior": 1.5 } }"#,
                r#"{ "checker": { "a": [1,1,1], "b": [0,0,0], "tiles": [2,2] } }"#,
            )
        });
        assert!(e.starts_with("objects[0].material.checker: only a plane"), "{e}");
    }

    #[test]
    fn rotation_order_is_x_then_y_then_z() {
        let mut o = SceneFile::parse(MINIMAL, &assets()).unwrap().objects.remove(0);
        o.rotation_deg = [90.0, 90.0, 0.0];
        // Ry takes +Z to +X... then Rx leaves +X alone: R·Z = Rx·Ry·Z = +X.
        assert!((o.transform().rotation * Vec3::Z - Vec3::X).length() < 1e-5);
        // Ry·Y = Y, Rx·Y = +Z.
        assert!((o.transform().rotation * Vec3::Y - Vec3::Z).length() < 1e-5);
    }

    #[test]
    fn checker_tiles_alternate() {
        let [a, b] = checker_tiles([2.0, 2.0], [2, 2]);
        assert_eq!((a.len(), b.len()), (2, 2));
        assert_eq!(a[0][0], Vec3::new(-1.0, 0.0, -1.0));
        // Counter-clockwise from above: the normal (v1 - v0) × (v2 - v0) is +Y.
        let q = a[0];
        assert!((q[1] - q[0]).cross(q[2] - q[0]).y > 0.0);
    }
}

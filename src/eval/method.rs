//! The method under test: which technique draws mirrors and dielectrics, and every knob it has.
//! One [`Method`] is one point of the speed-vs-accuracy chart.

use crate::material::{CaptureShading, DEFAULT_INTERNAL_BOUNCES};
use crate::optics::{CubeLookup, DispersionSampling, ExitSurface, FresnelModel};
use crate::probe::LightClustering;

/// How mirrors and dielectrics are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Technique {
    /// [`RefractiveMaterial`](crate::RefractiveMaterial) with a [`ReflectionProbe`](crate::ReflectionProbe) per object.
    Prism,
    /// What a Bevy user gets without this crate: `StandardMaterial` (a metallic mirror, or
    /// specular transmission) lit by a static `EnvironmentMapLight` made from the skybox; no
    /// probes. A colour environment gives no environment light (use an HDRI).
    Standard,
    /// `StandardMaterial` lit by the same probe as the default's, through
    /// [`ProbeLight`](crate::ProbeLight) (a 4 m cube, or the cameras where reflection probes
    /// are not supported: there the camera takes the nearest probe for every object).
    StandardProbe,
}

/// Dispersion setting of dielectrics that have an Abbe number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dispersion {
    /// One IOR for all channels (the Abbe number is ignored).
    Off,
    /// As the material says.
    On(DispersionSampling),
}

/// A configuration of the renderer under test.
#[derive(Clone, Debug, PartialEq)]
pub struct Method {
    /// Technique.
    pub technique: Technique,
    /// Probe face resolution for every object (`None`: the scene's per-object value, else
    /// [`DEFAULT_RESOLUTION`]).
    pub resolution: Option<u32>,
    /// Near plane of every probe's capture views (`None`: the scene's, else the crate's 0.05).
    pub near: Option<f32>,
    /// Fresnel formula.
    pub fresnel: FresnelModel,
    /// Dispersion.
    pub dispersion: Dispersion,
    /// Frames the probes capture before the image is taken: `n` frames give `n` generations
    /// of reflections of reflections (probes see each other's previous frame).
    pub bounces: u32,
    /// How rays find their cubemap texel (`None`: each material's default,
    /// [`CubeLookup::mirror`] for mirrors and [`CubeLookup::default`] for glass).
    pub lookup: Option<CubeLookup>,
    /// How refracted light leaves dielectrics ([`ExitSurface::Auto`]: the cheapest exact model
    /// for each mesh).
    pub exit: ExitSurface,
    /// Internal reflections after the first exit.
    pub internal_bounces: u32,
    /// How probes' captures shade mirrors and glass.
    pub capture_shading: CaptureShading,
    /// Whether mirrors' searched rays trace through the nearest other glass sphere or box
    /// ([`RefractiveMaterial::trace_neighbour`](crate::RefractiveMaterial::trace_neighbour)).
    pub neighbour: bool,
    /// How Bevy clusters lights (the plugin's [`LightClustering`]; the same for every
    /// technique unless set).
    pub light_clustering: LightClustering,
    /// Whether flat mirrors get planar views ([`PlanarMode`](crate::PlanarMode) on every
    /// mirror; the plugin's default is `Auto`).
    pub planar: crate::PlanarMode,
    /// Planar view size over the camera's ([`PlanarReflection::resolution_scale`](crate::PlanarReflection::resolution_scale)).
    pub planar_scale: f32,
    /// A name for tables; [`label`](Self::label) describes the knobs when empty.
    pub name: String,
}

/// Probe face resolution when neither the method nor the scene sets one.
pub const DEFAULT_RESOLUTION: u32 = 128;

impl Default for Method {
    /// bevy_prism's defaults: 128² probes, exact Fresnel, per-channel dispersion, 4 bounces.
    fn default() -> Self {
        Self {
            technique: Technique::Prism,
            resolution: None,
            near: None,
            fresnel: FresnelModel::Exact,
            dispersion: Dispersion::On(DispersionSampling::PerChannel),
            bounces: 4,
            lookup: None,
            exit: ExitSurface::Auto,
            internal_bounces: DEFAULT_INTERNAL_BOUNCES,
            capture_shading: CaptureShading::Simplified,
            neighbour: true,
            light_clustering: LightClustering::Cpu,
            planar: crate::PlanarMode::Auto,
            planar_scale: 1.0,
            name: String::new(),
        }
    }
}

impl Method {
    /// The seed report's method: a plain cubemap lookup from the object centre, the `1 − N·V`
    /// Fresnel ratio, single refraction with per-channel dispersion, all faces every frame at
    /// the full resolution of the view (`full_resolution`: the image height as a power of two).
    pub fn seed(full_resolution: u32) -> Self {
        Self {
            resolution: Some(full_resolution.next_power_of_two()),
            fresnel: FresnelModel::Ratio,
            lookup: Some(CubeLookup::Centre),
            exit: ExitSurface::None,
            name: "seed report".into(),
            ..Self::default()
        }
    }

    /// Bevy's own materials with a static environment light (see [`Technique::Standard`]).
    pub fn standard() -> Self {
        Self {
            technique: Technique::Standard,
            bounces: 0,
            name: "Bevy StandardMaterial + env light".into(),
            ..Self::default()
        }
    }

    /// Bevy's own materials lit by each object's probe (see [`Technique::StandardProbe`]).
    pub fn standard_probe() -> Self {
        Self {
            technique: Technique::StandardProbe,
            name: "Bevy StandardMaterial + ProbeLight".into(),
            ..Self::default()
        }
    }

    /// A short description of the configuration.
    pub fn label(&self) -> String {
        if !self.name.is_empty() {
            return self.name.clone();
        }
        let res = self.resolution.map_or_else(|| "scene res".to_string(), |r| format!("{r}²"));
        let near = self.near.map_or_else(String::new, |n| format!(" near {n}"));
        let capture = if self.capture_shading == CaptureShading::Full { " capture:full" } else { "" };
        let capture = if self.neighbour { capture.to_string() } else { format!("{capture} no-neighbour") };
        let capture = match self.light_clustering {
            LightClustering::Cpu => capture,
            LightClustering::Gpu => format!("{capture} gpu-clustering"),
        };
        let capture = match self.planar {
            crate::PlanarMode::Auto => capture,
            crate::PlanarMode::Always => format!("{capture} planar:always"),
            crate::PlanarMode::Cubemap => format!("{capture} planar:cubemap"),
        };
        let capture = if self.planar_scale == 1.0 {
            capture
        } else {
            format!("{capture} planar-scale:{}", self.planar_scale)
        };
        format!(
            "prism {res}{near} {} {} {}b {} exit:{}+{}{capture}",
            fresnel_name(self.fresnel),
            dispersion_name(self.dispersion),
            self.bounces,
            lookup_name(self.lookup),
            exit_name(self.exit),
            self.internal_bounces
        )
    }

    /// Applies one command-line option (`--technique`, `--resolution`, `--near`, `--fresnel`,
    /// `--dispersion`, `--bounces`); `Ok(false)` if `flag` is not a method option.
    pub fn set_option(&mut self, flag: &str, value: &str) -> Result<bool, String> {
        let positive = || value.parse::<u32>().ok().filter(|v| *v > 0);
        match flag {
            "--technique" => {
                *self = match value {
                    "prism" => Self { technique: Technique::Prism, ..self.clone() },
                    "standard" => Self::standard(),
                    "standard-probe" => Self::standard_probe(),
                    "seed" => Self::seed(self.resolution.unwrap_or(256)),
                    _ => {
                        return Err(format!(
                            "--technique {value:?}: expected prism, standard, standard-probe or seed"
                        ));
                    }
                }
            }
            "--resolution" => {
                self.resolution =
                    Some(positive().ok_or(format!("--resolution {value:?}: expected a positive integer"))?)
            }
            "--near" => {
                self.near = Some(
                    value
                        .parse::<f32>()
                        .ok()
                        .filter(|n| n.is_finite() && *n > 0.0)
                        .ok_or(format!("--near {value:?}: expected a positive number"))?,
                )
            }
            "--fresnel" => {
                self.fresnel = match value {
                    "exact" => FresnelModel::Exact,
                    "schlick" => FresnelModel::Schlick,
                    "ratio" => FresnelModel::Ratio,
                    _ => return Err(format!("--fresnel {value:?}: expected exact, schlick or ratio")),
                }
            }
            "--dispersion" => self.dispersion = parse_dispersion(value)?,
            "--lookup" => self.lookup = Some(parse_lookup(value)?),
            "--exit" => {
                self.exit = match value {
                    "none" => ExitSurface::None,
                    "auto" => ExitSurface::Auto,
                    "mesh" => ExitSurface::Mesh,
                    _ => return Err(format!("--exit {value:?}: expected none, auto or mesh")),
                }
            }
            "--internal-bounces" => {
                self.internal_bounces = value
                    .parse()
                    .ok()
                    .filter(|b| *b <= crate::material::MAX_INTERNAL_BOUNCES)
                    .ok_or(format!("--internal-bounces {value:?}: expected an integer in 0..=8"))?
            }
            "--capture" => {
                self.capture_shading = match value {
                    "simple" => CaptureShading::Simplified,
                    "full" => CaptureShading::Full,
                    _ => return Err(format!("--capture {value:?}: expected simple or full")),
                }
            }
            "--neighbour" => {
                self.neighbour = match value {
                    "on" => true,
                    "off" => false,
                    _ => return Err(format!("--neighbour {value:?}: expected on or off")),
                }
            }
            "--light-clustering" => self.light_clustering = parse_light_clustering(value)?,
            "--planar" => {
                self.planar = match value {
                    "auto" => crate::PlanarMode::Auto,
                    "always" => crate::PlanarMode::Always,
                    "cubemap" => crate::PlanarMode::Cubemap,
                    _ => return Err(format!("--planar {value:?}: expected auto, always or cubemap")),
                }
            }
            "--planar-scale" => {
                self.planar_scale = value
                    .parse::<f32>()
                    .ok()
                    .filter(|s| *s > 0.0 && *s <= 1.0)
                    .ok_or(format!("--planar-scale {value:?}: expected a number in (0, 1]"))?
            }
            "--bounces" => {
                self.bounces =
                    value.parse().map_err(|_| format!("--bounces {value:?}: expected an integer >= 0"))?
            }
            _ => return Ok(false),
        }
        if flag != "--technique" {
            self.name.clear();
        }
        Ok(true)
    }
}

/// `cpu` or `gpu`.
pub fn parse_light_clustering(value: &str) -> Result<LightClustering, String> {
    match value {
        "cpu" => Ok(LightClustering::Cpu),
        "gpu" => Ok(LightClustering::Gpu),
        _ => Err(format!("--light-clustering {value:?}: expected cpu or gpu")),
    }
}

/// `centre` or `search:L+S` (L linear, S secant steps).
pub fn parse_lookup(value: &str) -> Result<CubeLookup, String> {
    if value == "centre" {
        return Ok(CubeLookup::Centre);
    }
    let steps = value.strip_prefix("search:").and_then(|s| s.split_once('+'));
    match steps.map(|(l, s)| (l.parse::<u32>(), s.parse::<u32>())) {
        Some((Ok(linear_steps), Ok(secant_steps))) if linear_steps >= 1 => {
            Ok(CubeLookup::Search { linear_steps, secant_steps })
        }
        _ => {
            Err(format!("--lookup {value:?}: expected centre or search:L+S (L >= 1 linear, S secant steps)"))
        }
    }
}

/// `none`, `auto`, `mesh`, `sphere` or `box`.
pub fn exit_name(e: ExitSurface) -> &'static str {
    match e {
        ExitSurface::None => "none",
        ExitSurface::Auto => "auto",
        ExitSurface::Mesh => "mesh",
        ExitSurface::Sphere { .. } => "sphere",
        ExitSurface::Box { .. } => "box",
    }
}

/// `centre` or `search:L+S`; `default` for the materials' own.
pub fn lookup_name(l: Option<CubeLookup>) -> String {
    match l {
        None => "default".into(),
        Some(CubeLookup::Centre) => "centre".into(),
        Some(CubeLookup::Search { linear_steps, secant_steps }) => {
            format!("search:{linear_steps}+{secant_steps}")
        }
    }
}

fn parse_dispersion(value: &str) -> Result<Dispersion, String> {
    Ok(match value {
        "off" => Dispersion::Off,
        "channels" => Dispersion::On(DispersionSampling::PerChannel),
        _ => match value.strip_prefix("spectral:").and_then(|n| n.parse::<u32>().ok()) {
            Some(n) if (2..=9).contains(&n) => Dispersion::On(DispersionSampling::Spectral(n)),
            _ => {
                return Err(format!(
                    "--dispersion {value:?}: expected off, channels or spectral:N with N in 2..=9"
                ));
            }
        },
    })
}

/// `exact`, `schlick` or `ratio`.
pub fn fresnel_name(f: FresnelModel) -> &'static str {
    match f {
        FresnelModel::Exact => "exact",
        FresnelModel::Schlick => "schlick",
        FresnelModel::Ratio => "ratio",
    }
}

/// `off`, `channels` or `spectral:N`.
pub fn dispersion_name(d: Dispersion) -> String {
    match d {
        Dispersion::Off => "off".into(),
        Dispersion::On(DispersionSampling::PerChannel) => "channels".into(),
        Dispersion::On(DispersionSampling::Spectral(n)) => format!("spectral:{n}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options() {
        let mut m = Method::default();
        assert!(m.set_option("--resolution", "64").unwrap());
        assert!(m.set_option("--fresnel", "schlick").unwrap());
        assert!(m.set_option("--dispersion", "spectral:5").unwrap());
        assert!(m.set_option("--bounces", "1").unwrap());
        assert!(!m.set_option("--out", "x.png").unwrap());
        assert_eq!(m.label(), "prism 64² schlick spectral:5 1b default exit:auto+2");
        assert!(m.set_option("--dispersion", "spectral:12").unwrap_err().contains("spectral:12"));
        assert!(m.set_option("--resolution", "0").unwrap_err().contains("--resolution"));
        assert!(m.set_option("--near", "-1").unwrap_err().contains("--near"));
        assert!(m.set_option("--near", "0.2").unwrap());
        assert_eq!(m.label(), "prism 64² near 0.2 schlick spectral:5 1b default exit:auto+2");
        assert!(m.set_option("--exit", "none").unwrap());
        assert!(m.set_option("--internal-bounces", "3").unwrap());
        assert_eq!((m.exit, m.internal_bounces), (ExitSurface::None, 3));
        assert!(m.set_option("--internal-bounces", "9").unwrap_err().contains("0..=8"));
        assert!(m.set_option("--lookup", "centre").unwrap());
        assert_eq!(m.lookup, Some(CubeLookup::Centre));
        assert!(m.set_option("--lookup", "search:16+8").unwrap());
        assert_eq!(m.lookup, Some(CubeLookup::Search { linear_steps: 16, secant_steps: 8 }));
        assert!(m.set_option("--capture", "full").unwrap());
        assert!(m.label().ends_with(" capture:full"), "{}", m.label());
        assert!(m.set_option("--capture", "some").unwrap_err().contains("simple or full"));
        assert!(m.set_option("--lookup", "search:0+8").unwrap_err().contains("--lookup"));
        assert!(m.set_option("--light-clustering", "gpu").unwrap());
        assert_eq!(m.light_clustering, LightClustering::Gpu);
        assert!(m.set_option("--light-clustering", "GPU").unwrap_err().contains("cpu or gpu"));
        assert!(m.set_option("--technique", "seed").unwrap());
        assert_eq!((m.fresnel, m.resolution), (FresnelModel::Ratio, Some(64)));
        assert!(m.set_option("--technique", "standard").unwrap());
        assert_eq!(m.technique, Technique::Standard);
    }
}

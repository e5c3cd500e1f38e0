//! The method options of the evaluation examples (one point of the speed-vs-accuracy chart).

use bevy_prism::eval::method::Method;

/// Method options; each one left out keeps bevy_prism's default.
#[derive(clap::Args, Debug, Clone)]
pub struct MethodArgs {
    /// Method: prism, standard (Bevy's StandardMaterial + env light) or seed (the seed
    /// report's: 1 − N·V Fresnel, all faces at full resolution, 256² unless --resolution)
    #[arg(long, value_parser = ["prism", "standard", "standard-probe", "seed"])]
    pub technique: Option<String>,
    /// Probe face resolution (default: the scene's, else 128)
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub resolution: Option<u32>,
    /// Near plane of the probes' capture views (default: the scene's, else 0.05)
    #[arg(long)]
    pub near: Option<String>,
    /// Fresnel formula
    #[arg(long, value_parser = ["exact", "schlick", "ratio"])]
    pub fresnel: Option<String>,
    /// Dispersion sampling: off, channels or spectral:N (N in 2..=9)
    #[arg(long)]
    pub dispersion: Option<String>,
    /// Frames the probes capture before the image (default 4)
    #[arg(long)]
    pub bounces: Option<String>,
    /// Cubemap lookup: centre, or search:L+S (L linear, S secant steps; default search:8+8 for mirrors, search:8+4 for glass)
    #[arg(long)]
    pub lookup: Option<String>,
    /// Exit surface of dielectrics: none (one interface), auto (sphere, box or mesh, from the
    /// mesh) or mesh (default auto)
    #[arg(long)]
    pub exit: Option<String>,
    /// Internal reflections after the first exit (default 2)
    #[arg(long)]
    pub internal_bounces: Option<String>,
    /// How probe captures shade mirrors and glass: simple (direction lookups, no internal
    /// reflections; default) or full (the materials as they are)
    #[arg(long)]
    pub capture: Option<String>,
    /// Whether mirrors' searched rays trace through the nearest other glass sphere or box:
    /// on (default) or off
    #[arg(long)]
    pub neighbour: Option<String>,
    /// How Bevy clusters lights: cpu (default; no clustering passes in the probes' capture
    /// views) or gpu (Bevy's own choice)
    #[arg(long, value_parser = ["cpu", "gpu"])]
    pub light_clustering: Option<String>,
    /// Whether flat mirrors get planar views: auto (default: flat and slab mirrors), always
    /// or cubemap (none)
    #[arg(long, value_parser = ["auto", "always", "cubemap"])]
    pub planar: Option<String>,
    /// Planar view size over the camera's, in (0, 1] (default 1)
    #[arg(long)]
    pub planar_scale: Option<String>,
}

impl MethodArgs {
    /// The method: the technique first (the seed method takes `--resolution` as its own),
    /// then every other option on top of it.
    pub fn method(&self) -> Result<Method, String> {
        let mut m = Method::default();
        let resolution = self.resolution.map(|r| r.to_string());
        let seed = self.technique.as_deref() == Some("seed");
        let options = [
            ("--resolution", resolution.as_deref().filter(|_| seed)),
            ("--technique", self.technique.as_deref()),
            ("--resolution", resolution.as_deref().filter(|_| !seed)),
            ("--near", self.near.as_deref()),
            ("--fresnel", self.fresnel.as_deref()),
            ("--dispersion", self.dispersion.as_deref()),
            ("--bounces", self.bounces.as_deref()),
            ("--lookup", self.lookup.as_deref()),
            ("--exit", self.exit.as_deref()),
            ("--internal-bounces", self.internal_bounces.as_deref()),
            ("--capture", self.capture.as_deref()),
            ("--neighbour", self.neighbour.as_deref()),
            ("--light-clustering", self.light_clustering.as_deref()),
            ("--planar", self.planar.as_deref()),
            ("--planar-scale", self.planar_scale.as_deref()),
        ];
        for (flag, value) in options {
            if let Some(value) = value {
                m.set_option(flag, value)?;
            }
        }
        Ok(m)
    }
}

//! Memory figures for leak tests and benchmarks: live GPU objects and resident memory.

use core::fmt;

use bevy::render::renderer::RenderInstance;

use super::HeadlessRenderer;

/// Live GPU objects in wgpu-core's registries: a leak that creates GPU objects every frame
/// shows here exactly, where resident memory only shows it as noise-prone growth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GpuObjectCounts {
    /// Buffers.
    pub buffers: usize,
    /// Textures.
    pub textures: usize,
    /// Texture views.
    pub texture_views: usize,
    /// Bind groups.
    pub bind_groups: usize,
    /// Samplers.
    pub samplers: usize,
    /// Render pipelines.
    pub render_pipelines: usize,
}

impl GpuObjectCounts {
    /// The counts of `renderer`'s wgpu instance now (all zero where the backend has no report).
    pub fn of(renderer: &HeadlessRenderer) -> Self {
        let Some(report) = renderer
            .render_world()
            .and_then(|w| w.get_resource::<RenderInstance>())
            .and_then(|i| i.0.generate_report())
        else {
            return Self::default();
        };
        let hub = report.hub_report();
        Self {
            buffers: hub.buffers.num_allocated,
            textures: hub.textures.num_allocated,
            texture_views: hub.texture_views.num_allocated,
            bind_groups: hub.bind_groups.num_allocated,
            samplers: hub.samplers.num_allocated,
            render_pipelines: hub.render_pipelines.num_allocated,
        }
    }

    /// All objects together.
    pub fn total(&self) -> usize {
        self.buffers
            + self.textures
            + self.texture_views
            + self.bind_groups
            + self.samplers
            + self.render_pipelines
    }
}

impl fmt::Display for GpuObjectCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} buffers, {} textures, {} views, {} bind groups, {} samplers, {} pipelines",
            self.buffers,
            self.textures,
            self.texture_views,
            self.bind_groups,
            self.samplers,
            self.render_pipelines
        )
    }
}

/// Resident memory of this process in bytes, split by what backs it (Linux
/// `/proc/self/status`; zeros elsewhere).
///
/// A leak of heap or of GPU memory on a software driver (lavapipe allocates it on the heap) is
/// *anonymous* memory. File-backed pages are the executable and libraries mapped in as code
/// runs; they come and go with the page cache, and a test binary that links Bevy maps about
/// 1.5 GB of them, so leak tests judge the anonymous part and report the other.
///
/// ```
/// let now = bevy_prism::headless::ResidentMemory::now();
/// assert!(now.anonymous <= now.total());
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ResidentMemory {
    /// Anonymous and shared-memory pages (`RssAnon` + `RssShmem`), bytes.
    pub anonymous: u64,
    /// File-backed pages (`RssFile`), bytes.
    pub file: u64,
}

impl ResidentMemory {
    /// This process's resident memory now.
    pub fn now() -> Self {
        let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
            return Self::default();
        };
        let kb = |key: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
                .map_or(0, |kb| kb * 1024)
        };
        Self { anonymous: kb("RssAnon:") + kb("RssShmem:"), file: kb("RssFile:") }
    }

    /// All resident pages, bytes.
    pub fn total(&self) -> u64 {
        self.anonymous + self.file
    }
}

/// Resident memory of this process in bytes, all pages ([`ResidentMemory::total`]; 0 off
/// Linux).
pub fn resident_bytes() -> u64 {
    ResidentMemory::now().total()
}

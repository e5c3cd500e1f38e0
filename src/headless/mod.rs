//! A headless render harness (feature `headless`): an app with no window, stepped frame by
//! frame with a fixed time step, whose images (the main view, any probe face) are read back to
//! the CPU exactly as the last frame left them.
//!
//! It runs on whatever adapter wgpu finds: a real GPU, or Mesa's lavapipe on machines without
//! one. Pipelined rendering is off, so each [`HeadlessRenderer::step`] renders the frame it
//! simulates, and reads see that frame.
//!
//! Renderers on different threads take turns: while one is alive on a thread, a renderer
//! created on another thread waits (so `cargo test` may run render tests on many threads and
//! they still share the one adapter one at a time); one thread may hold several at once.
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_prism::headless::HeadlessRenderer;
//! use bevy_prism::prelude::*;
//!
//! let mut r = HeadlessRenderer::new(128, 128);
//! let camera = r.main_camera();
//! r.world_mut().spawn((camera, Transform::from_xyz(0.0, 0.0, 5.0)));
//! r.settle(8);
//! r.step(1);
//! let image = r.read_main_view().unwrap();
//! image.save_png("out.png").unwrap();
//! ```
//!
//! - `image`: [`LinearImage`], a read-back layer, and its PNG output;
//! - `readback`: copying GPU textures to the CPU;
//! - `memory`: [`GpuObjectCounts`], [`ResidentMemory`] and [`resident_bytes`] for leak tests
//!   and benchmarks.

mod image;
mod memory;
mod readback;

use core::fmt;
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;
use std::path::Path;
use std::sync::{Condvar, Mutex};
use std::thread::{self, ThreadId};

use bevy::app::PluginsState;
use bevy::asset::RenderAssetUsages;
use bevy::camera::{Hdr, RenderTarget};
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::log::LogPlugin;
use bevy::material::descriptor::PipelineDescriptor;
use bevy::prelude::*;
use bevy::render::pipelined_rendering::PipelinedRenderingPlugin;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::{
    CachedPipelineState, Extent3d, PipelineCache, PollType, TextureDimension, TextureFormat, TextureUsages,
};
use bevy::render::renderer::{RenderAdapterInfo, RenderDevice, RenderQueue};
use bevy::render::texture::GpuImage;
use bevy::render::{RenderApp, RenderPlugin};
use bevy::shader::{ShaderCacheError, ShaderDefVal};
use bevy::time::TimeUpdateStrategy;
use bevy::window::ExitCondition;
use bevy::winit::WinitPlugin;

pub use image::LinearImage;
pub use memory::{GpuObjectCounts, ResidentMemory, resident_bytes};

use crate::PrismPlugin;
use crate::probe::ProbeCubemap;

/// Format of the main view target: linear HDR, so read-backs are scene radiance.
pub const MAIN_VIEW_FORMAT: TextureFormat = TextureFormat::Rgba16Float;

/// A harness failure, with what went wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadlessError(pub String);

impl fmt::Display for HeadlessError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for HeadlessError {}

/// Result of harness operations.
pub type Result<T> = core::result::Result<T, HeadlessError>;

/// The adapter's turn: held by every live renderer; another thread's renderer waits for it.
struct AdapterTurn;

/// Which thread holds the turn, and how many renderers it has alive.
static TURN: Mutex<Option<(ThreadId, usize)>> = Mutex::new(None);
static TURN_FREE: Condvar = Condvar::new();

impl AdapterTurn {
    fn take() -> Self {
        let me = thread::current().id();
        let mut holder = TURN.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            match *holder {
                None => *holder = Some((me, 1)),
                Some((owner, n)) if owner == me => *holder = Some((me, n + 1)),
                Some(_) => {
                    holder = TURN_FREE.wait(holder).unwrap_or_else(|e| e.into_inner());
                    continue;
                }
            }
            return AdapterTurn;
        }
    }
}

impl Drop for AdapterTurn {
    fn drop(&mut self) {
        let mut holder = TURN.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((owner, n)) = *holder {
            *holder = (n > 1).then_some((owner, n - 1));
        }
        TURN_FREE.notify_all();
    }
}

/// Only the first app of a process installs the global logger.
static LOGGER_INSTALLED: AtomicBool = AtomicBool::new(false);

/// A windowless app with [`PrismPlugin`], a fixed time step and a main view image.
pub struct HeadlessRenderer {
    app: App,
    main_view: Handle<Image>,
    frame: u64,
    // Dropped last: the app (and its device) goes before another thread may start one.
    _turn: AdapterTurn,
}

impl HeadlessRenderer {
    /// A harness whose main view is `width × height`, stepping 1/60 s per frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self::with_setup(width, height, |_| {})
    }

    /// Like [`new`](Self::new), calling `setup` (to add plugins or resources) before the app is
    /// finished.
    pub fn with_setup(width: u32, height: u32, setup: impl FnOnce(&mut App)) -> Self {
        Self::build(width, height, None, PrismPlugin::default(), setup)
    }

    /// Like [`new`](Self::new), with `plugin` instead of the default [`PrismPlugin`] (settings
    /// the glTF loader reads, say).
    pub fn with_plugin(width: u32, height: u32, plugin: PrismPlugin) -> Self {
        Self::build(width, height, None, plugin, |_| {})
    }

    /// Like [`new`](Self::new), with the asset server reading from `folder` instead of Bevy's
    /// default (`assets/` beside the executable, or under `CARGO_MANIFEST_DIR` with cargo).
    pub fn with_asset_folder(width: u32, height: u32, folder: &Path) -> Self {
        Self::build(width, height, Some(folder), PrismPlugin::default(), |_| {})
    }

    fn build(
        width: u32,
        height: u32,
        assets: Option<&Path>,
        plugin: PrismPlugin,
        setup: impl FnOnce(&mut App),
    ) -> Self {
        let turn = AdapterTurn::take();
        let mut app = App::new();
        let mut plugins = DefaultPlugins
            .set(WindowPlugin { primary_window: None, exit_condition: ExitCondition::DontExit, ..default() })
            .set(RenderPlugin { synchronous_pipeline_compilation: true, ..default() })
            .disable::<WinitPlugin>()
            .disable::<PipelinedRenderingPlugin>();
        if let Some(folder) = assets {
            plugins =
                plugins.set(AssetPlugin { file_path: folder.to_string_lossy().into_owned(), ..default() });
        }
        if LOGGER_INSTALLED.swap(true, Ordering::SeqCst) {
            plugins = plugins.disable::<LogPlugin>();
        } else {
            // Warnings and errors (bevy_prism's included); not Bevy's start-up chatter.
            plugins = plugins.set(LogPlugin {
                filter: "wgpu=error,naga=warn,bevy_app=warn,bevy_render=warn,bevy_render::renderer=error,bevy_pbr=warn".into(),
                ..default()
            });
        }
        app.add_plugins((plugins, plugin))
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)));
        setup(&mut app);
        while app.plugins_state() == PluginsState::Adding {
            bevy::tasks::tick_global_task_pools_on_main_thread();
        }
        app.finish();
        app.cleanup();

        let mut target = Image::new_uninit(
            Extent3d { width: width.max(1), height: height.max(1), depth_or_array_layers: 1 },
            TextureDimension::D2,
            MAIN_VIEW_FORMAT,
            RenderAssetUsages::default(),
        );
        target.texture_descriptor.usage |= TextureUsages::RENDER_ATTACHMENT;
        let main_view = app.world_mut().resource_mut::<Assets<Image>>().add(target);
        Self { app, main_view, frame: 0, _turn: turn }
    }

    /// The app, to add systems or resources.
    pub fn app_mut(&mut self) -> &mut App {
        &mut self.app
    }

    /// The main world.
    pub fn world_mut(&mut self) -> &mut World {
        self.app.world_mut()
    }

    /// The main world, read-only.
    pub fn world(&self) -> &World {
        self.app.world()
    }

    /// The render world (render-world resources such as `RenderAssets<GpuImage>`).
    pub fn render_world(&self) -> Option<&World> {
        self.app.get_sub_app(RenderApp).map(|r| r.world())
    }

    /// Frames rendered so far.
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// The image the main view renders into.
    pub fn main_view(&self) -> Handle<Image> {
        self.main_view.clone()
    }

    /// Components for a main camera rendering linear HDR into [`main_view`](Self::main_view):
    /// no tone mapping, dithering or MSAA, so pixels are predictable. Add a `Transform`.
    pub fn main_camera(&self) -> impl Bundle + use<> {
        (
            Camera3d::default(),
            RenderTarget::Image(self.main_view.clone().into()),
            Hdr,
            Msaa::Off,
            Tonemapping::None,
            DebandDither::Disabled,
        )
    }

    /// Name of the adapter wgpu picked (for example "llvmpipe (LLVM 15.0.6, 256 bits)").
    pub fn adapter_name(&self) -> String {
        self.app
            .world()
            .get_resource::<RenderAdapterInfo>()
            .map_or_else(|| "unknown".into(), |info| info.name.clone())
    }

    /// Renders `frames` frames, waiting for the GPU after each.
    pub fn step(&mut self, frames: u32) {
        for _ in 0..frames {
            self.app.update();
            self.frame += 1;
            if let Some(device) = self.app.world().get_resource::<RenderDevice>() {
                let _ = device.poll(PollType::wait_indefinitely());
            }
        }
    }

    /// Steps until no render pipeline is waiting for its shaders (at least one frame, at most
    /// `max_frames`); returns the frames stepped.
    pub fn settle(&mut self, max_frames: u32) -> u32 {
        let mut calm = 0;
        for i in 1..=max_frames {
            self.step(1);
            let waiting = self
                .app
                .get_sub_app(RenderApp)
                .and_then(|r| r.world().get_resource::<PipelineCache>())
                .map_or(0, |c| c.waiting_pipelines().count());
            calm = if waiting == 0 { calm + 1 } else { 0 };
            if calm >= 2 {
                return i;
            }
        }
        max_frames
    }

    /// The render and compute pipelines whose shaders failed to compile, each as its label,
    /// the crate's shader definitions it was specialized with (`PRISM_*`) and the error. Bevy
    /// only logs these and draws nothing with the pipeline, so an image can look plausible
    /// while a variant of a shader is broken; tests check this after warming up.
    pub fn pipeline_errors(&self) -> Vec<String> {
        let Some(cache) = self.render_world().and_then(|w| w.get_resource::<PipelineCache>()) else {
            return Vec::new();
        };
        cache
            .pipelines()
            .filter_map(|p| {
                let CachedPipelineState::Err(err) = &p.state else { return None };
                // These two are retried by Bevy once the shader is loaded.
                if matches!(
                    err,
                    ShaderCacheError::ShaderNotLoaded(_) | ShaderCacheError::ShaderImportNotYetAvailable
                ) {
                    return None;
                }
                let (label, defs) = match &p.descriptor {
                    PipelineDescriptor::RenderPipelineDescriptor(d) => (
                        d.label.clone(),
                        d.fragment.as_ref().map(|f| f.shader_defs.clone()).unwrap_or_default(),
                    ),
                    PipelineDescriptor::ComputePipelineDescriptor(d) => {
                        (d.label.clone(), d.shader_defs.clone())
                    }
                };
                let defs: Vec<String> = defs
                    .iter()
                    .filter_map(|d| {
                        let (name, value) = match d {
                            ShaderDefVal::Bool(n, v) => (n, v.to_string()),
                            ShaderDefVal::Int(n, v) => (n, v.to_string()),
                            ShaderDefVal::UInt(n, v) => (n, v.to_string()),
                        };
                        name.starts_with("PRISM_").then(|| format!("{name}={value}"))
                    })
                    .collect();
                Some(format!("{} [{}]: {err}", label.as_deref().unwrap_or("unlabelled"), defs.join(" ")))
            })
            .collect()
    }

    /// [`settle`](Self::settle), then an error listing the [`pipeline_errors`](Self::pipeline_errors)
    /// if any pipeline failed to compile.
    pub fn settle_shaders(&mut self, max_frames: u32) -> Result<u32> {
        let frames = self.settle(max_frames);
        let errors = self.pipeline_errors();
        if errors.is_empty() {
            Ok(frames)
        } else {
            Err(HeadlessError(format!("shaders failed to compile:\n{}", errors.join("\n"))))
        }
    }

    /// Whether the app asked to exit (Bevy does so after a fatal render error).
    pub fn exit_requested(&self) -> Option<AppExit> {
        self.app.should_exit()
    }

    /// Reads the main view as the last frame left it.
    pub fn read_main_view(&mut self) -> Result<LinearImage> {
        let handle = self.main_view.clone();
        self.read_image(&handle).map(|mut layers| layers.remove(0))
    }

    /// Reads face `face` (0..6 in cube order +X, −X, +Y, −Y, +Z, −Z) of `probe`'s cubemap.
    pub fn read_probe_face(&mut self, probe: Entity, face: usize) -> Result<LinearImage> {
        let cube = self
            .app
            .world()
            .get::<ProbeCubemap>(probe)
            .ok_or_else(|| HeadlessError(format!("entity {probe} has no live probe cubemap")))?
            .image
            .clone();
        let mut layers = self.read_image(&cube)?;
        if face >= layers.len() {
            return Err(HeadlessError(format!("face {face} out of range")));
        }
        Ok(layers.swap_remove(face))
    }

    /// Reads every layer of an `Rgba16Float` or `Rgba32Float` image from the GPU.
    pub fn read_image(&mut self, image: &Handle<Image>) -> Result<Vec<LinearImage>> {
        let render = self.app.get_sub_app(RenderApp).ok_or_else(|| HeadlessError("no render app".into()))?;
        let world = render.world();
        let gpu = world
            .resource::<RenderAssets<GpuImage>>()
            .get(image)
            .ok_or_else(|| HeadlessError(format!("image {:?} is not on the GPU yet", image.id())))?;
        readback::read_layers(gpu, world.resource::<RenderDevice>(), world.resource::<RenderQueue>())
    }
}

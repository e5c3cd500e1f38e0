//! A headless render harness: an app with no window, stepped frame by frame with a fixed time
//! step, whose images (the main view, any probe face) are read back to the CPU exactly as the
//! last frame left them.
//!
//! It runs on whatever adapter wgpu finds: a real GPU, or Mesa's lavapipe on machines without
//! one. Pipelined rendering is off, so each [`HeadlessRenderer::step`] renders the frame it
//! simulates, and reads see that frame.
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

use core::fmt;
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;
use std::path::Path;
use std::sync::mpsc;

use bevy::app::PluginsState;
use bevy::asset::RenderAssetUsages;
use bevy::camera::{Hdr, RenderTarget};
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::log::LogPlugin;
use bevy::prelude::*;
use bevy::render::pipelined_rendering::PipelinedRenderingPlugin;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::PipelineCache;
use bevy::render::render_resource::{
    BufferDescriptor, BufferUsages, CommandEncoderDescriptor, Extent3d, MapMode, PollType,
    TexelCopyBufferInfo, TexelCopyBufferLayout, TextureDimension, TextureFormat, TextureUsages,
};
use bevy::render::renderer::{RenderAdapterInfo, RenderDevice, RenderQueue};
use bevy::render::texture::GpuImage;
use bevy::render::{RenderApp, RenderPlugin};
use bevy::time::TimeUpdateStrategy;
use bevy::window::ExitCondition;
use bevy::winit::WinitPlugin;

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

/// One layer of a read-back image, as linear RGBA floats, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearImage {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width * height` texels, row-major from the top-left.
    pub pixels: Vec<Vec4>,
}

impl LinearImage {
    /// The texel at column `x`, row `y` (from the top).
    pub fn get(&self, x: u32, y: u32) -> Vec4 {
        self.pixels[(y * self.width + x) as usize]
    }

    /// The texel nearest to normalised coordinates `(u, v)` in `[0, 1]²` (v downwards).
    pub fn sample_uv(&self, u: f32, v: f32) -> Vec4 {
        let x = ((u * self.width as f32) as u32).min(self.width - 1);
        let y = ((v * self.height as f32) as u32).min(self.height - 1);
        self.get(x, y)
    }

    /// Mean colour over the texels whose centres fall in `[u0, u1] × [v0, v1]`.
    pub fn mean_uv(&self, u0: f32, v0: f32, u1: f32, v1: f32) -> Vec4 {
        let (mut sum, mut n) = (Vec4::ZERO, 0u32);
        for y in 0..self.height {
            for x in 0..self.width {
                let u = (x as f32 + 0.5) / self.width as f32;
                let v = (y as f32 + 0.5) / self.height as f32;
                if (u0..=u1).contains(&u) && (v0..=v1).contains(&v) {
                    sum += self.get(x, y);
                    n += 1;
                }
            }
        }
        if n == 0 { Vec4::ZERO } else { sum / n as f32 }
    }

    /// Number of texels with a NaN or infinite channel.
    pub fn non_finite_count(&self) -> usize {
        self.pixels.iter().filter(|p| !p.is_finite()).count()
    }

    /// Writes the image as an 8-bit sRGB PNG (values clamped to `[0, 1]`, no tone mapping).
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let data: Vec<u8> = self
            .pixels
            .iter()
            .flat_map(|p| {
                let c = LinearRgba::new(p.x, p.y, p.z, 1.0);
                Srgba::from(c).to_u8_array()
            })
            .collect();
        let image = Image::new(
            Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
            TextureDimension::D2,
            data,
            TextureFormat::Rgba8UnormSrgb,
            RenderAssetUsages::MAIN_WORLD,
        );
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| HeadlessError(format!("cannot create {}: {e}", dir.display())))?;
        }
        image
            .try_into_dynamic()
            .map_err(|e| HeadlessError(format!("cannot convert image: {e}")))?
            .to_rgba8()
            .save(path)
            .map_err(|e| HeadlessError(format!("cannot write {}: {e}", path.display())))
    }
}

/// Only the first app of a process installs the global logger.
static LOGGER_INSTALLED: AtomicBool = AtomicBool::new(false);

/// A windowless app with [`PrismPlugin`], a fixed time step and a main view image.
pub struct HeadlessRenderer {
    app: App,
    main_view: Handle<Image>,
    frame: u64,
}

impl HeadlessRenderer {
    /// A harness whose main view is `width × height`, stepping 1/60 s per frame.
    pub fn new(width: u32, height: u32) -> Self {
        Self::with_setup(width, height, |_| {})
    }

    /// Like [`new`](Self::new), calling `setup` (to add plugins or resources) before the app is
    /// finished.
    pub fn with_setup(width: u32, height: u32, setup: impl FnOnce(&mut App)) -> Self {
        Self::build(width, height, None, setup)
    }

    /// Like [`new`](Self::new), with the asset server reading from `folder` instead of Bevy's
    /// default (`assets/` beside the executable, or under `CARGO_MANIFEST_DIR` with cargo).
    pub fn with_asset_folder(width: u32, height: u32, folder: &Path) -> Self {
        Self::build(width, height, Some(folder), |_| {})
    }

    fn build(width: u32, height: u32, assets: Option<&Path>, setup: impl FnOnce(&mut App)) -> Self {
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
        app.add_plugins((plugins, PrismPlugin))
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
        Self { app, main_view, frame: 0 }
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
        let device = world.resource::<RenderDevice>();
        let queue = world.resource::<RenderQueue>();
        let size = gpu.texture.size();
        let format = gpu.texture.format();
        let texel = match format {
            TextureFormat::Rgba16Float => 8,
            TextureFormat::Rgba32Float => 16,
            other => return Err(HeadlessError(format!("cannot read {other:?} images"))),
        };
        let row = size.width as usize * texel;
        let padded = RenderDevice::align_copy_bytes_per_row(row);
        let layer_bytes = padded * size.height as usize;
        let buffer = device.create_buffer(&BufferDescriptor {
            label: Some("bevy_prism readback"),
            size: (layer_bytes * size.depth_or_array_layers as usize) as u64,
            usage: BufferUsages::COPY_DST | BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&CommandEncoderDescriptor::default());
        encoder.copy_texture_to_buffer(
            gpu.texture.as_image_copy(),
            TexelCopyBufferInfo {
                buffer: &buffer,
                layout: TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded as u32),
                    rows_per_image: Some(size.height),
                },
            },
            size,
        );
        queue.submit([encoder.finish()]);
        let slice = buffer.slice(..);
        let (tx, rx) = mpsc::channel();
        slice.map_async(MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(PollType::wait_indefinitely())
            .map_err(|e| HeadlessError(format!("GPU poll failed: {e}")))?;
        rx.recv()
            .map_err(|_| HeadlessError("readback was dropped".into()))?
            .map_err(|e| HeadlessError(format!("readback failed: {e}")))?;
        let data = slice.get_mapped_range();
        let mut layers = Vec::with_capacity(size.depth_or_array_layers as usize);
        for layer in 0..size.depth_or_array_layers as usize {
            let mut pixels = Vec::with_capacity((size.width * size.height) as usize);
            for y in 0..size.height as usize {
                let start = layer * layer_bytes + y * padded;
                for t in data[start..start + row].chunks_exact(texel) {
                    pixels.push(decode_texel(t));
                }
            }
            layers.push(LinearImage { width: size.width, height: size.height, pixels });
        }
        drop(data);
        buffer.unmap();
        Ok(layers)
    }
}

fn decode_texel(t: &[u8]) -> Vec4 {
    let mut c = [0.0f32; 4];
    if t.len() == 8 {
        for (i, v) in c.iter_mut().enumerate() {
            *v = f16_to_f32(u16::from_le_bytes([t[2 * i], t[2 * i + 1]]));
        }
    } else {
        for (i, v) in c.iter_mut().enumerate() {
            *v = f32::from_le_bytes(t[4 * i..4 * i + 4].try_into().unwrap());
        }
    }
    Vec4::from_array(c)
}

/// IEEE 754 binary16 to binary32.
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let mant = (h & 0x3ff) as u32;
    let bits = match (exp, mant) {
        (0, 0) => sign,
        (0, m) => {
            // Subnormal: normalise.
            let mut e = 127 - 15 + 1;
            let mut m = m;
            while m & 0x400 == 0 {
                m <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((m & 0x3ff) << 13)
        }
        (0x1f, m) => sign | 0x7f80_0000 | (m << 13),
        (e, m) => sign | ((e + 127 - 15) << 23) | (m << 13),
    };
    f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::f16_to_f32;

    #[test]
    fn half_floats() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x3800), 0.5);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert!(f16_to_f32(0x7c00).is_infinite());
        assert!(f16_to_f32(0x7e00).is_nan());
    }
}

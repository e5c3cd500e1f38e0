//! A live inspector for probes and refractive materials, drawn with egui (`inspector` feature).
//!
//! [`PrismInspectorPlugin`] adds one window to the primary egui context (the first window
//! camera, or the camera with `bevy_egui::PrimaryEguiContext`): frame time, probe count, faces
//! rendered this frame (and due, deferred by the budget, unseen), the [`CaptureBudget`] and
//! probe texture memory; every probe's resolution (fixed, or [`AutoResolution`] with the size
//! it chose), update mode, staleness, capture shadows and planes, and whether it lights
//! `StandardMaterial`s ([`ProbeLight`], with the filter passes run); every [`RefractiveMaterial`]
//! in use with its index of refraction, Abbe number,
//! dispersion sampling, Fresnel model, reflectance, tint and base colour; with the `gizmos`
//! feature and [`PrismGizmoPlugin`](crate::gizmos::PrismGizmoPlugin), a toggle for every
//! probe's gizmo. Values are written
//! back only when they change, so an idle inspector costs no material or probe rebuilds.
//!
//! ```no_run
//! use bevy::prelude::*;
//! use bevy_prism::inspector::PrismInspectorPlugin;
//! use bevy_prism::PrismPlugin;
//!
//! App::new().add_plugins((DefaultPlugins, PrismPlugin::default(), PrismInspectorPlugin)).run();
//! ```

use bevy::diagnostic::{DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};

use crate::RefractiveMaterial;
use crate::light::{LightStats, ProbeLight};
use crate::optics::{DispersionSampling, FresnelModel};
use crate::probe::{
    AutoResolution, CaptureBudget, ProbeCubemap, ProbeSchedule, ProbeStats, ProbeUpdate, ReflectionProbe,
};

/// Adds the inspector window (and egui and frame-time diagnostics if missing).
pub struct PrismInspectorPlugin;

impl Plugin for PrismInspectorPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<EguiPlugin>() {
            app.add_plugins(EguiPlugin::default());
        }
        if !app.is_plugin_added::<FrameTimeDiagnosticsPlugin>() {
            app.add_plugins(FrameTimeDiagnosticsPlugin::default());
        }
        app.add_systems(EguiPrimaryContextPass, inspector_window);
    }
}

const RESOLUTIONS: [u32; 7] = [16, 32, 64, 128, 256, 512, 1024];

#[allow(clippy::too_many_arguments)]
fn inspector_window(
    mut commands: Commands,
    mut contexts: EguiContexts,
    mut probes: Query<ProbeRow>,
    objects: Query<(Entity, Option<&Name>, &MeshMaterial3d<RefractiveMaterial>)>,
    mut materials: ResMut<Assets<RefractiveMaterial>>,
    stats: Res<ProbeStats>,
    light_stats: Res<LightStats>,
    mut budget: ResMut<CaptureBudget>,
    diagnostics: Res<DiagnosticsStore>,
    #[cfg(feature = "gizmos")] mut gizmos: Option<ResMut<bevy::gizmos::config::GizmoConfigStore>>,
) {
    // No primary context (no window yet, or a headless app): nothing to draw.
    let Ok(ctx) = contexts.ctx_mut() else { return };
    egui::Window::new("bevy_prism").default_width(320.0).show(ctx, |ui| {
        // With `PrismGizmoPlugin`: every probe's gizmo on or off.
        #[cfg(feature = "gizmos")]
        if let Some((_, group)) =
            gizmos.as_mut().and_then(|g| g.get_config_mut::<crate::gizmos::ProbeGizmoConfigGroup>())
        {
            let mut all = group.draw_all;
            if ui.checkbox(&mut all, "probe gizmos").changed() {
                group.draw_all = all;
            }
        }
        egui::ScrollArea::vertical().max_height(640.0).show(ui, |ui| {
            let toggled = inspector_contents(
                ui,
                &mut probes,
                &objects,
                &mut materials,
                (&stats, &light_stats),
                &mut budget,
                &diagnostics,
            );
            for (entity, toggle) in toggled {
                let mut entity = commands.entity(entity);
                match toggle {
                    Toggle::AutoSize(true) => entity.insert(AutoResolution::default()),
                    Toggle::AutoSize(false) => entity.remove::<AutoResolution>(),
                    Toggle::Light(true) => entity.insert(ProbeLight::default()),
                    Toggle::Light(false) => entity.remove::<ProbeLight>(),
                };
            }
        });
    });
}

type ProbeRow = (
    Entity,
    Option<&'static Name>,
    &'static mut ReflectionProbe,
    &'static ProbeSchedule,
    Option<&'static ProbeCubemap>,
    Has<AutoResolution>,
    Has<ProbeLight>,
);

/// A component switched on or off on a probe.
enum Toggle {
    AutoSize(bool),
    Light(bool),
}

/// Draws the window's contents; returns the components switched on the probes.
fn inspector_contents(
    ui: &mut egui::Ui,
    probes: &mut Query<ProbeRow>,
    objects: &Query<(Entity, Option<&Name>, &MeshMaterial3d<RefractiveMaterial>)>,
    materials: &mut Assets<RefractiveMaterial>,
    (stats, light_stats): (&ProbeStats, &LightStats),
    budget: &mut ResMut<CaptureBudget>,
    diagnostics: &DiagnosticsStore,
) -> Vec<(Entity, Toggle)> {
    let mut toggled = Vec::new();
    let frame_ms =
        diagnostics.get(&FrameTimeDiagnosticsPlugin::FRAME_TIME).and_then(|d| d.smoothed()).unwrap_or(0.0);
    ui.label(format!("frame {frame_ms:.1} ms ({:.0} fps)", 1000.0 / frame_ms.max(1e-3)));
    ui.label(format!(
        "{} probes · {} faces this frame · {:.1} MiB probe textures",
        stats.probes,
        stats.faces_rendered,
        stats.texture_bytes as f64 / (1024.0 * 1024.0)
    ));
    ui.label(format!(
        "{} faces due · {} deferred by the budget · {} unseen",
        stats.faces_due,
        stats.faces_due.saturating_sub(stats.faces_rendered),
        stats.faces_unseen
    ));
    ui.label(format!("{} planar views this frame (outside the budget)", stats.planar_views));
    ui.label(format!(
        "{} probe lights · {} filtering this frame · {} filter passes · {} faces of the budget to filters",
        light_stats.lights, light_stats.filtering, light_stats.filtered, stats.faces_for_filters
    ));
    budget_controls(ui, budget);
    egui::CollapsingHeader::new("Probes").default_open(true).show(ui, |ui| {
        for (entity, name, mut probe, schedule, cubemap, auto, light) in probes.iter_mut() {
            let mut edit = probe.clone();
            ui.separator();
            ui.label(name.map_or_else(|| entity.to_string(), |n| n.to_string()));
            let rendering = schedule.rendering.iter().filter(|r| **r).count();
            let stale =
                schedule.staleness().map_or("never captured".to_string(), |s| format!("{s} frames stale"));
            let size = cubemap.map_or("no cubemap".to_string(), |c| format!("{}²", c.resolution));
            ui.label(format!("{size} · {rendering}/6 faces this frame · {stale}"));
            let (mut automatic, mut lights) = (auto, light);
            probe_controls(ui, entity, &mut edit, &mut automatic);
            ui.checkbox(&mut lights, "lights StandardMaterial");
            if edit != *probe {
                *probe = edit;
            }
            if automatic != auto {
                toggled.push((entity, Toggle::AutoSize(automatic)));
            }
            if lights != light {
                toggled.push((entity, Toggle::Light(lights)));
            }
        }
    });
    egui::CollapsingHeader::new("Materials").default_open(true).show(ui, |ui| {
        let mut seen = HashSet::new();
        for (entity, name, handle) in objects.iter() {
            if !seen.insert(handle.id()) {
                continue;
            }
            let Some(material) = materials.get(&handle.0) else { continue };
            let mut edit = material.clone();
            ui.separator();
            ui.label(name.map_or_else(|| entity.to_string(), |n| n.to_string()));
            material_controls(ui, handle.id(), &mut edit);
            if edit != *material
                && let Some(mut m) = materials.get_mut(&handle.0)
            {
                *m = edit;
            }
        }
    });
    toggled
}

fn probe_controls(ui: &mut egui::Ui, entity: Entity, probe: &mut ReflectionProbe, automatic: &mut bool) {
    ui.horizontal(|ui| {
        ui.checkbox(automatic, "auto size");
        if !*automatic {
            egui::ComboBox::from_id_salt(("resolution", entity))
                .selected_text(format!("{}²", probe.resolution))
                .show_ui(ui, |ui| {
                    for r in RESOLUTIONS {
                        ui.selectable_value(&mut probe.resolution, r, format!("{r}²"));
                    }
                });
        }
        egui::ComboBox::from_id_salt(("update", entity))
            .selected_text(format!("{:?}", probe.update))
            .show_ui(ui, |ui| {
                for mode in [
                    ProbeUpdate::EveryFrame,
                    ProbeUpdate::Interval(4),
                    ProbeUpdate::OnChange,
                    ProbeUpdate::Once,
                    ProbeUpdate::Paused,
                ] {
                    ui.selectable_value(&mut probe.update, mode, format!("{mode:?}"));
                }
            });
    });
    ui.horizontal(|ui| {
        ui.checkbox(&mut probe.shadows, "shadows");
        ui.label("near");
        ui.add(egui::DragValue::new(&mut probe.near).speed(0.01).range(0.001..=10.0));
        ui.label("far");
        ui.add(egui::DragValue::new(&mut probe.far).speed(1.0).range(1.0..=10_000.0));
    });
}

fn budget_controls(ui: &mut egui::Ui, budget: &mut ResMut<CaptureBudget>) {
    let mut edit = **budget;
    ui.horizontal(|ui| {
        let mut limited = edit.faces_per_frame != u32::MAX;
        if ui.checkbox(&mut limited, "face budget").changed() {
            edit = if limited { CaptureBudget::default() } else { CaptureBudget::UNLIMITED };
        }
        if limited {
            ui.add(egui::DragValue::new(&mut edit.faces_per_frame).range(1..=384).suffix(" faces/frame"));
        }
    });
    if edit != **budget {
        **budget = edit;
    }
}

fn material_controls(ui: &mut egui::Ui, id: AssetId<RefractiveMaterial>, m: &mut RefractiveMaterial) {
    ui.add(egui::Slider::new(&mut m.ior, 1.0..=3.0).text("IOR"));
    let mut dispersive = m.abbe.is_finite();
    ui.horizontal(|ui| {
        if ui.checkbox(&mut dispersive, "dispersion").changed() {
            m.abbe = if dispersive { 40.0 } else { f32::INFINITY };
        }
        if dispersive {
            ui.add(egui::Slider::new(&mut m.abbe, 5.0..=90.0).text("Abbe"));
        }
    });
    if dispersive {
        let mut spectral = match m.dispersion {
            DispersionSampling::PerChannel => 0,
            DispersionSampling::Spectral(n) => n,
        };
        egui::ComboBox::from_id_salt(("dispersion", id))
            .selected_text(if spectral == 0 {
                "per channel".to_string()
            } else {
                format!("{spectral} wavelengths")
            })
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut spectral, 0, "per channel");
                for n in [3, 6, 9] {
                    ui.selectable_value(&mut spectral, n, format!("{n} wavelengths"));
                }
            });
        m.dispersion = if spectral == 0 {
            DispersionSampling::PerChannel
        } else {
            DispersionSampling::Spectral(spectral)
        };
    }
    egui::ComboBox::from_id_salt(("fresnel", id)).selected_text(format!("Fresnel: {:?}", m.fresnel)).show_ui(
        ui,
        |ui| {
            for model in [FresnelModel::Exact, FresnelModel::Schlick, FresnelModel::Ratio] {
                ui.selectable_value(&mut m.fresnel, model, format!("{model:?}"));
            }
        },
    );
    ui.add(egui::Slider::new(&mut m.reflectance, 0.0..=1.0).text("mirror reflectance"));
    ui.horizontal(|ui| {
        ui.label("tint");
        color_edit(ui, &mut m.tint);
        ui.label("base");
        color_edit(ui, &mut m.base_color);
    });
    ui.add(egui::Slider::new(&mut m.base_color_mix, 0.0..=1.0).text("base colour mix"));
}

fn color_edit(ui: &mut egui::Ui, color: &mut Color) {
    let c = color.to_linear();
    let mut rgb = [c.red, c.green, c.blue];
    if ui.color_edit_button_rgb(&mut rgb).changed() {
        *color = Color::linear_rgb(rgb[0], rgb[1], rgb[2]);
    }
}

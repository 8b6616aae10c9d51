//! The scene matrix of `bench --noise --matrix`: grooms nobody tuned for under
//! lights nobody tuned for, each in the configuration a user gets without asking
//! (the embedded default's look, cache and render settings), measured as
//! `noise::measure` measures a preset.
//!
//! Grooms: the talk's (paper), short and dense with a slight curl, flattened
//! (bend 0.85), long and sparse, and the bunny's concave skin. Lights: the
//! procedural sky with a sun of 0.5°, 2.5° and 5° angular radius holding 90%,
//! 75% and 50% of the irradiance on an upward-facing surface; each shipped map;
//! a map made here with a 5° sun holding 75%; and an emissive quad close to the
//! fur under a dim sky.

use std::path::{Path, PathBuf};

use glam::Vec3;

use super::noise::{self, NoiseRun};
use crate::preset::{
    EmissiveSection, EmitterShape, EnvironmentKind, EnvironmentSection, Preset, SkinShape,
};
use crate::Error;

/// The grooms of the matrix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Groom {
    Paper,
    ShortDense,
    Flattened,
    LongSparse,
    Bunny,
}

impl Groom {
    pub const ALL: [Groom; 5] = [
        Groom::Paper,
        Groom::ShortDense,
        Groom::Flattened,
        Groom::LongSparse,
        Groom::Bunny,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Groom::Paper => "paper",
            Groom::ShortDense => "short-dense",
            Groom::Flattened => "flattened",
            Groom::LongSparse => "long-sparse",
            Groom::Bunny => "bunny",
        }
    }

    /// The shipped preset whose skin, fur and camera the groom starts from.
    fn base(self) -> &'static str {
        match self {
            Groom::Paper | Groom::ShortDense => "paper.toml",
            Groom::Flattened => "flattened.toml",
            Groom::LongSparse => "default.toml",
            Groom::Bunny => "bunny.toml",
        }
    }
}

/// The lights of the matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// The procedural sky with a sun of this angular radius (degrees) holding this
    /// share of the irradiance on an upward-facing surface.
    Sun { radius_deg: f32, share: f32 },
    /// A shipped map, by its file name in `assets/`.
    Map(&'static str),
    /// The map `made_sun_map` writes: a sky gradient with a 5° sun holding 75%.
    MadeSunMap,
    /// An emissive quad 0.35 scene units off the fur, under a dim sky.
    NearEmitter,
}

impl Light {
    pub const ALL: [Light; 10] = [
        Light::Sun {
            radius_deg: 0.5,
            share: 0.9,
        },
        Light::Sun {
            radius_deg: 2.5,
            share: 0.75,
        },
        Light::Sun {
            radius_deg: 5.0,
            share: 0.5,
        },
        Light::Map("city.exr"),
        Light::Map("forest.exr"),
        Light::Map("park.exr"),
        Light::Map("studio.exr"),
        Light::Map("sunset.exr"),
        Light::MadeSunMap,
        Light::NearEmitter,
    ];

    pub fn name(self) -> String {
        match self {
            Light::Sun { radius_deg, share } => {
                format!("sun {radius_deg}° {:.0}%", 100.0 * share)
            }
            Light::Map(file) => file.trim_end_matches(".exr").to_string(),
            Light::MadeSunMap => "made map, 5° sun 75%".into(),
            Light::NearEmitter => "emitter near".into(),
        }
    }
}

/// One cell: a groom under a light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    pub groom: Groom,
    pub light: Light,
}

impl Cell {
    pub fn name(&self) -> String {
        format!("{} × {}", self.groom.name(), self.light.name())
    }

    /// Every cell, grooms outermost.
    pub fn all() -> Vec<Cell> {
        Groom::ALL
            .iter()
            .flat_map(|&groom| Light::ALL.iter().map(move |&light| Cell { groom, light }))
            .collect()
    }
}

/// Where the matrix's inputs are: the shipped presets and assets, and a folder for
/// the map it makes.
#[derive(Clone, Debug)]
pub struct Inputs {
    pub presets: PathBuf,
    pub made_map: PathBuf,
}

impl Inputs {
    /// The presets and assets of the checkout at `root`; the made map is written
    /// (once) into `scratch`.
    pub fn new(root: &Path, scratch: &Path) -> Result<Self, Error> {
        let made_map = scratch.join("matrix_sun5.exr");
        if !made_map.exists() {
            std::fs::create_dir_all(scratch).map_err(|e| output_error(scratch, e))?;
            write_made_sun_map(&made_map)?;
        }
        Ok(Self {
            presets: root.join("presets"),
            made_map,
        })
    }
}

fn output_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output(crate::render::image::OutputError {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// The direction of every sun the matrix makes (the shipped sky's).
const SUN_DIRECTION: Vec3 = Vec3::new(0.4, 0.8, 0.45);

/// Luminance irradiance on an upward-facing surface from `radiance`, by the
/// midpoint rule over the upper hemisphere in (cos θ, φ): exact to well under 1%
/// for smooth skies at this resolution.
fn upward_irradiance(radiance: impl Fn(Vec3) -> Vec3) -> f64 {
    const N: usize = 256;
    let mut e = 0.0;
    for i in 0..N {
        let mu = (i as f64 + 0.5) / N as f64;
        let s = (1.0 - mu * mu).sqrt();
        for j in 0..2 * N {
            let phi = std::f64::consts::PI * (j as f64 + 0.5) / N as f64;
            let d = Vec3::new((s * phi.cos()) as f32, mu as f32, (s * phi.sin()) as f32);
            e += crate::render::metrics::luminance(radiance(d)) * mu;
        }
    }
    // dΩ = dμ dφ: (1/N)·(π/N) a cell.
    e * std::f64::consts::PI / (N * N) as f64
}

/// The sun radiance (luminance, white) that makes a disc of `radius_deg` at
/// `SUN_DIRECTION` hold `share` of the upward irradiance over a sky giving
/// `sky_irradiance` without it.
fn sun_radiance_for_share(radius_deg: f32, share: f32, sky_irradiance: f64) -> f32 {
    let solid_angle = std::f64::consts::TAU * (1.0 - (radius_deg as f64).to_radians().cos());
    let cos_sun = SUN_DIRECTION.normalize().y as f64;
    let share = share as f64;
    (share / (1.0 - share) * sky_irradiance / (solid_angle * cos_sun)) as f32
}

/// Radiance of the made map's sky (without its sun): a gradient from the
/// horizon to a blue zenith, a darker ground.
fn made_sky(d: Vec3) -> Vec3 {
    let (zenith, horizon, ground) = (
        Vec3::new(0.3, 0.5, 1.0),
        Vec3::new(1.0, 0.95, 0.9),
        Vec3::new(0.2, 0.18, 0.15),
    );
    if d.y >= 0.0 {
        horizon.lerp(zenith, d.y.powf(0.6))
    } else {
        horizon.lerp(ground, (-d.y).sqrt().min(1.0))
    }
}

/// Writes the made map: 1024×512 equirectangular (+Y up, the project's
/// convention), the sky of `made_sky` and a 5° sun at `SUN_DIRECTION` whose
/// radiance makes it hold 75% of the upward irradiance of the map as written
/// (summed over its texels, so the disc's pixel edges are counted as they are).
pub fn write_made_sun_map(path: &Path) -> Result<(), Error> {
    const W: usize = 1024;
    const H: usize = 512;
    let sun = SUN_DIRECTION.normalize();
    let cos_radius = 5f32.to_radians().cos();
    let dir = |x: usize, y: usize| {
        crate::scene::env::uv_to_direction((x as f32 + 0.5) / W as f32, (y as f32 + 0.5) / H as f32)
    };
    // Upward irradiance of the sky and of a unit-radiance sun, over the texels.
    let (mut sky_e, mut sun_e) = (0.0f64, 0.0f64);
    for y in 0..H {
        let theta = std::f64::consts::PI * (y as f64 + 0.5) / H as f64;
        let texel_sr =
            (std::f64::consts::TAU / W as f64) * (std::f64::consts::PI / H as f64) * theta.sin();
        for x in 0..W {
            let d = dir(x, y);
            if d.y <= 0.0 {
                continue;
            }
            let w = texel_sr * d.y as f64;
            sky_e += crate::render::metrics::luminance(made_sky(d)) * w;
            if d.dot(sun) >= cos_radius {
                sun_e += w;
            }
        }
    }
    let share = 0.75;
    let sun_radiance = (share / (1.0 - share) * sky_e / sun_e) as f32;
    let pixels: Vec<Vec3> = (0..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .map(|(x, y)| {
            let d = dir(x, y);
            let sun_part = if d.dot(sun) >= cos_radius {
                Vec3::new(1.0, 0.97, 0.92) * sun_radiance
                    / crate::render::metrics::luminance(Vec3::new(1.0, 0.97, 0.92)) as f32
            } else {
                Vec3::ZERO
            };
            made_sky(d) + sun_part
        })
        .collect();
    let tmp = path.with_extension("exr.tmp");
    exr::prelude::write_rgb_file(&tmp, W, H, |x, y| {
        let p = pixels[y * W + x];
        (p.x, p.y, p.z)
    })
    .map_err(|e| output_error(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| output_error(path, e))
}

/// The cell's preset: its groom's skin, fur and camera, its light, and
/// everything else as the embedded default has it, at `width`×(¾ width).
pub fn preset(cell: Cell, inputs: &Inputs, width: u32) -> Result<Preset, Error> {
    let base = Preset::load(&inputs.presets.join(cell.groom.base()))?;
    let defaults = Preset::embedded_default()?;
    let mut p = base.clone();
    p.file.name = cell.name();
    p.file.look = defaults.file.look.clone();
    p.file.cache = defaults.file.cache;
    p.file.render = defaults.file.render.clone();
    p.file.lights.clear();
    p.file.emissive.clear();
    p.file.camera.width = width.max(8);
    p.file.camera.height = (width.max(8) * 3 / 4).max(6);
    let fur = &mut p.file.fur;
    match cell.groom {
        Groom::Paper | Groom::Flattened | Groom::Bunny => {}
        Groom::ShortDense => {
            fur.strands = Some(53_000);
            fur.density = None;
            fur.length = 0.12;
            fur.root_radius = 0.004;
            fur.tip_radius = 0.001;
            fur.bend = 0.1;
            fur.curl_radius = 0.01;
            fur.curl_turns = 1.0;
        }
        Groom::LongSparse => {
            fur.strands = fur.strands.map(|n| n / 4);
            fur.length *= 2.0;
        }
    }
    let sky = EnvironmentSection {
        kind: EnvironmentKind::Sky,
        sun_direction: SUN_DIRECTION.to_array(),
        ..EnvironmentSection::default()
    };
    p.file.environment = match cell.light {
        Light::Sun { radius_deg, share } => {
            let mut env = EnvironmentSection {
                sun_angle_deg: radius_deg,
                sun_intensity: 0.0,
                ..sky
            };
            let mut without_sun = p.clone();
            without_sun.file.environment = env.clone();
            let scene_env = without_sun.environment()?;
            let e_sky = upward_irradiance(|d| scene_env.radiance(d));
            env.sun_intensity = sun_radiance_for_share(radius_deg, share, e_sky);
            env
        }
        Light::Map(file) => EnvironmentSection {
            kind: EnvironmentKind::Map,
            map: Some(format!("../assets/{file}")),
            ..EnvironmentSection::default()
        },
        Light::MadeSunMap => EnvironmentSection {
            kind: EnvironmentKind::Map,
            map: Some(inputs.made_map.display().to_string()),
            ..EnvironmentSection::default()
        },
        Light::NearEmitter => {
            // A quad facing the skin's centre from just outside the fur, holding
            // most of the light over a sky dimmed to a tenth.
            let target = Vec3::from(p.file.camera.target);
            let reach = match p.file.skin.shape {
                SkinShape::Sphere => p.file.skin.radius + p.file.fur.length,
                _ => 1.0,
            };
            let toward = Vec3::new(-0.5, 0.7, 0.6).normalize();
            p.file.emissive.push(EmissiveSection {
                shape: EmitterShape::Quad,
                radiance: [12.0, 11.0, 10.0],
                center: (target + toward * (reach + 0.35)).to_array(),
                normal: (-toward).to_array(),
                width: 0.5,
                height: 0.5,
                mesh: None,
                scale: 1.0,
            });
            EnvironmentSection {
                intensity: 0.1,
                sun_intensity: 0.0,
                ..sky
            }
        }
    };
    p.source = None;
    p.validate()?;
    Ok(p)
}

/// One measured cell.
#[derive(Clone, Debug)]
pub struct CellRun {
    pub cell: Cell,
    pub run: NoiseRun,
}

/// Measures each cell whose name contains one of `filters` (all, if none), in
/// order, reporting each to `progress` as it is done.
pub fn measure(
    inputs: &Inputs,
    filters: &[&str],
    width: u32,
    passes: u32,
    mut progress: impl FnMut(&CellRun),
) -> Result<Vec<CellRun>, Error> {
    let mut runs = Vec::new();
    for cell in Cell::all() {
        let name = cell.name();
        if !filters.is_empty() && !filters.iter().any(|f| name.contains(f)) {
            continue;
        }
        let p = preset(cell, inputs, width)?;
        let run = noise::measure(&p, passes, None)?;
        let done = CellRun { cell, run };
        progress(&done);
        runs.push(done);
    }
    Ok(runs)
}

/// The matrix as one markdown table: per cell, error·√pass at 1, 4 and 16
/// passes, seconds a pass, setup, whole-process time to 5% and 1%, the
/// brightest 1%'s share of the squared error, and its split over silhouette,
/// rim and centre.
pub fn table(runs: &[CellRun]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| cell | error·√pass at 1 / 4 / 16 | s/pass | scene + setup s | to 5% | to 1% | brightest 1% | silhouette / rim / centre |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for CellRun { cell, run } in runs {
        let at = |k: u32| {
            run.ladder
                .iter()
                .find(|(p, _)| *p == k)
                .map_or("–".to_string(), |(p, e)| {
                    format!("{:.3}", e * (*p as f64).sqrt())
                })
        };
        let _ = writeln!(
            out,
            "| {} | {} / {} / {} | {:.3} | {:.2} + {:.2} | {:.1} s | {:.1} s | {:.1}% | {:.0}% / {:.0}% / {:.0}% |",
            cell.name(),
            at(1),
            at(4),
            at(16),
            run.secs_per_pass,
            run.scene_secs,
            run.setup_secs,
            run.secs_to(0.05),
            run.secs_to(0.01),
            100.0 * run.top_percent_share,
            100.0 * run.region_shares[0],
            100.0 * run.region_shares[1],
            100.0 * run.region_shares[2],
        );
    }
    let worst = |f: &dyn Fn(&NoiseRun) -> f64| {
        runs.iter()
            .max_by(|a, b| f(&a.run).total_cmp(&f(&b.run)))
            .map(|r| (r.cell.name(), f(&r.run)))
    };
    if let (Some((c5, t5)), Some((c1, t1)), Some((ct, top))) = (
        worst(&|r| r.secs_to(0.05)),
        worst(&|r| r.secs_to(0.01)),
        worst(&|r| r.top_percent_share),
    ) {
        let _ = writeln!(
            out,
            "\nworst: to 5% {t5:.1} s ({c5}); to 1% {t1:.1} s ({c1}); brightest 1% {:.1}% ({ct})",
            100.0 * top
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sun's share is set from quadrature of the sky that does not use the
    /// renderer: a constant sky of radiance L gives πL on an upward surface.
    #[test]
    fn upward_irradiance_of_a_constant_sky_is_pi_l() {
        let e = upward_irradiance(|_| Vec3::splat(2.0));
        assert!((e / (2.0 * std::f64::consts::PI) - 1.0).abs() < 1e-4, "{e}");
    }

    #[test]
    fn a_sun_set_for_a_share_holds_that_share() {
        let sky = 1.7;
        for (r, s) in [(0.5, 0.9), (2.5, 0.75), (5.0, 0.5)] {
            let l = sun_radiance_for_share(r, s, sky) as f64;
            let omega = std::f64::consts::TAU * (1.0 - (r as f64).to_radians().cos());
            let e_sun = l * omega * SUN_DIRECTION.normalize().y as f64;
            assert!((e_sun / (e_sun + sky) - s as f64).abs() < 1e-4);
        }
    }

    #[test]
    fn every_cell_has_its_own_name() {
        let names: std::collections::HashSet<String> = Cell::all().iter().map(Cell::name).collect();
        assert_eq!(names.len(), Groom::ALL.len() * Light::ALL.len());
    }
}

//! Validation: every value within its range and finite, each error naming the
//! key, the value and the rule. The enumerated fields need none: parsing already
//! refused a name not in their list (`schema::named`).

use std::path::Path;

use glam::Vec3;

use super::{
    EmitterShape, EnvironmentKind, Preset, PresetError, SkinShape, MAX_POINTS, MAX_SAMPLES_TOTAL,
    MAX_SEGMENTS, MAX_SIDE_PX, MAX_STRANDS,
};

impl Preset {
    pub(super) fn invalid(
        &self,
        key: &str,
        value: impl std::fmt::Display,
        rule: impl Into<String>,
    ) -> PresetError {
        PresetError::Invalid {
            file: self.origin.clone(),
            key: key.to_string(),
            value: value.to_string(),
            rule: rule.into(),
        }
    }

    fn check_range(&self, key: &str, v: f32, lo: f32, hi: f32) -> Result<(), PresetError> {
        if !v.is_finite() {
            return Err(self.invalid(key, v, "must be a finite number"));
        }
        if v < lo || v > hi {
            return Err(self.invalid(key, v, format!("must be within {lo}..={hi}")));
        }
        Ok(())
    }

    fn check_vec(&self, key: &str, v: [f32; 3], lo: f32, hi: f32) -> Result<(), PresetError> {
        for (i, c) in v.iter().enumerate() {
            if !c.is_finite() || *c < lo || *c > hi {
                return Err(self.invalid(
                    key,
                    format!("{v:?}"),
                    format!("component {i} must be a finite number within {lo}..={hi}"),
                ));
            }
        }
        Ok(())
    }

    fn check_int(&self, key: &str, v: u64, lo: u64, hi: u64) -> Result<(), PresetError> {
        if v < lo || v > hi {
            return Err(self.invalid(key, v, format!("must be within {lo}..={hi}")));
        }
        Ok(())
    }

    fn check_direction(&self, key: &str, v: [f32; 3]) -> Result<(), PresetError> {
        self.check_vec(key, v, -1e6, 1e6)?;
        if Vec3::from(v).length_squared() < 1e-12 {
            return Err(self.invalid(key, format!("{v:?}"), "must be a non-zero direction"));
        }
        Ok(())
    }

    pub fn validate(&self) -> Result<(), PresetError> {
        let f = &self.file;
        const BIG: f32 = 1e6;
        if f.skin.shape == SkinShape::Mesh && f.skin.mesh.is_none() {
            return Err(self.invalid(
                "skin.mesh",
                "(missing)",
                "shape = \"mesh\" needs a mesh file",
            ));
        }
        if let Some(prim) = &f.skin.mesh_prim {
            let usd = f.skin.shape == SkinShape::Mesh
                && f.skin
                    .mesh
                    .as_deref()
                    .is_some_and(|m| crate::scene::usd::is_usd_path(Path::new(m)));
            if !usd {
                return Err(self.invalid(
                    "skin.mesh_prim",
                    prim,
                    "names a prim of a USD skin.mesh (shape = \"mesh\", mesh = \"….usda\")",
                ));
            }
        }
        if let Some(m) = f.meters_per_unit {
            if !(1e-9..=1e9).contains(&m) {
                return Err(self.invalid(
                    "meters_per_unit",
                    m,
                    "must be a length in metres from 1e-9 to 1e9",
                ));
            }
        }
        self.check_vec("skin.center", f.skin.center, -BIG, BIG)?;
        self.check_range("skin.radius", f.skin.radius, 1e-6, BIG)?;
        self.check_int("skin.rings", f.skin.rings as u64, 3, 4096)?;
        self.check_range("skin.size", f.skin.size, 1e-6, BIG)?;
        self.check_range("skin.scale", f.skin.scale, 1e-9, BIG)?;
        self.check_range("skin.rotate_y_deg", f.skin.rotate_y_deg, -360.0, 360.0)?;

        let fur = &f.fur;
        if fur.hair_file.is_some() && fur.usd.is_some() {
            return Err(self.invalid(
                "fur.usd",
                fur.usd.as_deref().unwrap_or_default(),
                "give fur.hair_file or fur.usd, not both",
            ));
        }
        if fur.usd_prim.is_some() && fur.usd.is_none() {
            return Err(self.invalid(
                "fur.usd_prim",
                fur.usd_prim.as_deref().unwrap_or_default(),
                "names a prim of fur.usd, which is not given",
            ));
        }
        if let Some(t) = fur.curve_tolerance {
            self.check_range("fur.curve_tolerance", t, 1e-9, BIG)?;
        }
        match (fur.strands, fur.density, fur.strand_file()) {
            (Some(_), Some(_), _) => {
                return Err(self.invalid(
                    "fur.density",
                    fur.density.unwrap_or(0.0),
                    "give fur.strands or fur.density, not both",
                ))
            }
            (Some(n), None, _) => self.check_int("fur.strands", n as u64, 0, MAX_STRANDS as u64)?,
            (None, Some(d), _) => self.check_range("fur.density", d, 0.0, 1e9)?,
            (None, None, None) if f.skin.shape != SkinShape::None => {
                return Err(self.invalid(
                    "fur.strands",
                    "(missing)",
                    "give fur.strands, fur.density, fur.hair_file or fur.usd",
                ))
            }
            _ => {}
        }
        self.check_int("fur.segments", fur.segments as u64, 1, MAX_SEGMENTS as u64)?;
        if let Some(n) = fur.strands {
            let points = n as u64 * (fur.segments as u64 + 1);
            if points > MAX_POINTS {
                return Err(self.invalid(
                    "fur.strands",
                    n,
                    format!(
                        "with {} segments that is {points} points; at most {MAX_POINTS}",
                        fur.segments
                    ),
                ));
            }
        }
        self.check_range("fur.length", fur.length, 0.0, BIG)?;
        self.check_range("fur.length_variation", fur.length_variation, 0.0, 1.0)?;
        self.check_range("fur.root_radius", fur.root_radius, 0.0, BIG)?;
        self.check_range("fur.tip_radius", fur.tip_radius, 0.0, BIG)?;
        self.check_direction("fur.bend_direction", fur.bend_direction)?;
        self.check_range("fur.bend", fur.bend, 0.0, 1.0)?;
        self.check_range("fur.curl_radius", fur.curl_radius, 0.0, BIG)?;
        self.check_range("fur.curl_turns", fur.curl_turns, 0.0, 1000.0)?;
        self.check_range("fur.jitter_deg", fur.jitter_deg, 0.0, 90.0)?;
        self.check_range("fur.color_variation", fur.color_variation, 0.0, 1.0)?;

        let c = &f.camera;
        self.check_vec("camera.position", c.position, -BIG, BIG)?;
        self.check_vec("camera.target", c.target, -BIG, BIG)?;
        self.check_direction("camera.up", c.up)?;
        if Vec3::from(c.position).distance_squared(Vec3::from(c.target)) < 1e-12 {
            return Err(self.invalid(
                "camera.target",
                format!("{:?}", c.target),
                "must differ from camera.position",
            ));
        }
        self.check_range("camera.fov_deg", c.fov_deg, 0.01, 179.0)?;
        self.check_int("camera.width", c.width as u64, 1, MAX_SIDE_PX as u64)?;
        self.check_int("camera.height", c.height as u64, 1, MAX_SIDE_PX as u64)?;

        let e = &f.environment;
        if e.usd.is_some() && e.map.is_some() {
            return Err(self.invalid(
                "environment.usd",
                e.usd.as_deref().unwrap_or_default(),
                "give environment.map or environment.usd (a dome light), not both",
            ));
        }
        for (key, prim, usd) in [
            ("environment.usd_prim", &e.usd_prim, &e.usd),
            ("camera.usd_prim", &c.usd_prim, &c.usd),
        ] {
            if let (Some(prim), None) = (prim, usd) {
                return Err(self.invalid(
                    key,
                    prim,
                    "names a prim of a USD shot (usd = \"….usda\"), which is not given",
                ));
            }
        }
        if e.kind == EnvironmentKind::Map && e.map.is_none() && e.usd.is_none() {
            return Err(self.invalid(
                "environment.map",
                "(missing)",
                "kind = \"map\" needs a map file",
            ));
        }
        self.check_range("environment.rotation_deg", e.rotation_deg, -360.0, 360.0)?;
        self.check_range("environment.intensity", e.intensity, 0.0, BIG)?;
        self.check_vec("environment.color", e.color, 0.0, BIG)?;
        self.check_vec("environment.zenith", e.zenith, 0.0, BIG)?;
        self.check_vec("environment.horizon", e.horizon, 0.0, BIG)?;
        self.check_vec("environment.ground", e.ground, 0.0, BIG)?;
        self.check_direction("environment.sun_direction", e.sun_direction)?;
        self.check_range("environment.sun_angle_deg", e.sun_angle_deg, 0.0, 90.0)?;
        self.check_range("environment.sun_intensity", e.sun_intensity, 0.0, 1e9)?;

        for (i, l) in f.lights.iter().enumerate() {
            self.check_direction(&format!("lights[{i}].direction"), l.direction)?;
            self.check_vec(&format!("lights[{i}].radiance"), l.radiance, 0.0, BIG)?;
        }

        let l = &f.look;
        self.check_vec("look.hair_color", l.hair_color, 0.0, 1.0)?;
        self.check_range("look.specular", l.specular, 0.0, 1.0)?;
        self.check_range("look.specular_exponent", l.specular_exponent, 1.0, 1e5)?;
        self.check_vec("look.skin_color", l.skin_color, 0.0, 1.0)?;
        self.check_range("look.blur_diffuse_deg", l.blur_diffuse_deg, 0.0, 90.0)?;
        self.check_range("look.blur_specular_deg", l.blur_specular_deg, 0.0, 90.0)?;
        self.check_range("look.density_rho", l.density_rho, 0.0, f32::MAX)?;
        self.check_range("look.field_rho", l.field_rho, 0.0, f32::MAX)?;
        for (i, e) in f.emissive.iter().enumerate() {
            let key = |k: &str| format!("emissive[{i}].{k}");
            if e.shape == EmitterShape::Mesh && e.mesh.is_none() {
                return Err(self.invalid(
                    &key("mesh"),
                    "(missing)",
                    "shape = \"mesh\" needs a mesh file",
                ));
            }
            self.check_vec(&key("radiance"), e.radiance, 0.0, 1e9)?;
            self.check_vec(&key("center"), e.center, -BIG, BIG)?;
            self.check_direction(&key("normal"), e.normal)?;
            self.check_range(&key("width"), e.width, 1e-9, BIG)?;
            self.check_range(&key("height"), e.height, 1e-9, BIG)?;
            self.check_range(&key("scale"), e.scale, 1e-9, BIG)?;
        }

        let k = &f.cache;
        self.check_range("cache.diffuse_density", k.diffuse_density, 0.0, 1e6)?;
        self.check_range("cache.specular_density", k.specular_density, 0.0, 1e6)?;
        self.check_range("cache.min_pixel_length", k.min_pixel_length, 0.0, 1e6)?;

        let r = &f.render;
        self.check_int("render.passes", r.passes as u64, 1, 1 << 20)?;
        self.check_int("render.diffuse_rays", r.diffuse_rays as u64, 0, 4096)?;
        self.check_int("render.specular_rays", r.specular_rays as u64, 0, 4096)?;
        self.check_int("render.skin_rays", r.skin_rays as u64, 0, 4096)?;
        self.check_range("render.raise", r.raise, 1e-3, 1.0)?;
        self.check_int(
            "render.samples_per_pixel",
            r.samples_per_pixel as u64,
            1,
            4096,
        )?;
        self.check_int("render.ao_samples", r.ao_samples as u64, 1, 4096)?;
        self.check_range("render.exposure_stops", r.exposure_stops, -30.0, 30.0)?;
        self.check_sample_budget(c.width, c.height, r.samples_per_pixel)
    }

    /// Refuses a resolution × samples product too large to hold in memory.
    pub fn check_sample_budget(
        &self,
        width: u32,
        height: u32,
        spp: u32,
    ) -> Result<(), PresetError> {
        let total = width as u64 * height as u64 * spp as u64;
        if total > MAX_SAMPLES_TOTAL {
            return Err(self.invalid(
                "render.samples_per_pixel",
                spp,
                format!("{width}x{height} at {spp} samples is {total} samples; at most {MAX_SAMPLES_TOTAL}"),
            ));
        }
        Ok(())
    }
}

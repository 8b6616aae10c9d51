//! The compositing output: every layer of one render in one multi-layer OpenEXR.
//!
//! Channel names follow the convention Nuke, Blender and the OpenEXR tools read as
//! layers (`layer.channel`, the beauty unprefixed):
//!
//! | channels | what |
//! |---|---|
//! | `R G B A` | the fur and skin, premultiplied by `A` = coverage (no environment behind) |
//! | `Z` | distance from the camera to the nearest hit; +inf where nothing was hit |
//! | `tangent.X/Y/Z` | weighted mean strand tangent, world space (0 off hair) |
//! | `diffuse.RGB`, `specular.RGB`, `skin.RGB` | the light paths: they sum to `RGB` |
//! | `background.RGB` | the environment seen past the fur: `RGB + background` is the PNG |
//! | `ao.Y`, `coverage.Y`, `id` | on request: ambient occlusion of the hits, weighted by coverage (background counts open; it traces its own rays against a hair BVH, so it is not computed unless asked); coverage; the strand covering most of the pixel (u32, strand + 1; 0 for none) |
//!
//! Header: software name and version; a `furgather` text attribute with the
//! preset's content hash, passes, samples per pixel and the estimated per-pixel
//! error (`presetHash=…; passes=…; samplesPerPixel=…; estimatedError=…`); and the
//! standard `worldToCamera` and `worldToNDC` matrices (Imath row-vector layout,
//! camera looking down −Z; NDC is OpenGL's clip space before the divide by w).

use std::path::Path;
use std::time::Instant;

use glam::{Mat4, Vec3};
use rayon::prelude::*;

use super::image::{Image, OutputError};
use super::passes::FragmentSums;
use super::primary::{FragmentKind, PrimaryFrame};
use super::resolve::fragment_paths;
use super::{aov, Aov, Renderer};
use crate::cache::{CacheLayout, CacheLobe, Taps};
use crate::scene::{Camera, Scene};
use crate::shading::Look;

/// Optional layers, beyond the ones every multi-layer file has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Extras {
    pub ao: bool,
    pub coverage: bool,
    pub id: bool,
}

/// One render's layers, linear, in image order.
#[derive(Clone, Debug)]
pub struct Layers {
    pub width: u32,
    pub height: u32,
    /// Premultiplied colour (the three light paths summed) and coverage.
    pub rgb: Vec<Vec3>,
    pub alpha: Vec<f32>,
    pub depth: Vec<f32>,
    pub tangent: Vec<Vec3>,
    pub ao: Option<Vec<f32>>,
    pub diffuse: Vec<Vec3>,
    pub specular: Vec<Vec3>,
    pub skin: Vec<Vec3>,
    pub background: Vec<Vec3>,
    pub id: Option<Vec<u32>>,
    pub extras: Extras,
}

/// What the header says about the render.
#[derive(Clone, Debug)]
pub struct Metadata {
    pub preset_hash: String,
    pub passes: u32,
    pub samples_per_pixel: u32,
    pub estimated_error: Option<f64>,
    pub camera: Camera,
}

/// Per pixel, the three light paths of the fragments (each weighted by its share
/// of the pixel): hair diffuse, hair specular, skin. Their sum is what `resolve`
/// adds to the background.
pub fn light_paths(
    scene: &Scene,
    look: &Look,
    frame: &PrimaryFrame,
    layout: &CacheLayout,
    taps: &[[Taps; 2]],
    sums: &[FragmentSums],
) -> [Vec<Vec3>; 3] {
    let per_pixel: Vec<[Vec3; 3]> = (0..frame.pixel_count())
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let start = frame.first[i] as usize;
            let mut out = [Vec3::ZERO; 3];
            for (k, f) in frame.pixel(i).iter().enumerate() {
                let t = &taps[start + k];
                let read = |lobe: CacheLobe| layout.read_taps(lobe, &t[lobe as usize]);
                let paths = fragment_paths(scene, look, f, &sums[start + k], read);
                for (o, p) in out.iter_mut().zip(paths) {
                    *o += p * f.weight;
                }
            }
            out
        })
        .collect();
    let take = |j: usize| per_pixel.iter().map(|p| p[j]).collect::<Vec<Vec3>>();
    [take(0), take(1), take(2)]
}

/// Distance to the nearest hit per pixel, +inf where there is none (compositing
/// reads 0 as "at the lens").
pub fn depth_or_infinity(frame: &PrimaryFrame, eye: Vec3) -> Vec<f32> {
    (0..frame.pixel_count())
        .map(|i| {
            frame
                .pixel(i)
                .iter()
                .filter(|f| f.kind != FragmentKind::Background)
                .map(|f| f.distance(eye))
                .fold(f32::INFINITY, f32::min)
        })
        .collect()
}

/// The strand with the largest share of each pixel, as strand + 1 (0: no strand).
pub fn strand_ids(frame: &PrimaryFrame) -> Vec<u32> {
    (0..frame.pixel_count())
        .map(|i| {
            let mut best: Option<(f32, u32)> = None;
            for f in frame.pixel(i) {
                if f.kind != FragmentKind::Strand {
                    continue;
                }
                // Fragments of one strand add up; a pixel holds few strands.
                let strand = f.surface.strand;
                let share: f32 = frame
                    .pixel(i)
                    .iter()
                    .filter(|g| g.kind == FragmentKind::Strand && g.surface.strand == strand)
                    .map(|g| g.weight)
                    .sum();
                if best.is_none_or(|(w, s)| share > w || (share == w && strand < s)) {
                    best = Some((share, strand));
                }
            }
            best.map_or(0, |(_, s)| s + 1)
        })
        .collect()
}

/// `worldToCamera` and `worldToNDC` of a camera, in the Imath layout (row vectors:
/// a point p maps to p·M, so the translation is the last row).
pub fn camera_matrices(camera: &Camera) -> ([f32; 16], [f32; 16]) {
    // The frame the renderer's rays use: right, up, and −forward as camera +Z.
    let rays = camera.rays();
    let r = rays.world_from_camera;
    let rotation = Mat4::from_mat3(r.transpose());
    let view = rotation * Mat4::from_translation(-camera.position);
    // OpenGL's perspective (column vectors), near 1e-3 and far 1e4 scene units.
    let (near, far) = (1e-3f32, 1e4f32);
    let f = 1.0 / rays.half_height;
    let aspect = rays.half_width / rays.half_height;
    let proj = Mat4::from_cols(
        glam::Vec4::new(f / aspect, 0.0, 0.0, 0.0),
        glam::Vec4::new(0.0, f, 0.0, 0.0),
        glam::Vec4::new(0.0, 0.0, (far + near) / (near - far), -1.0),
        glam::Vec4::new(0.0, 0.0, 2.0 * far * near / (near - far), 0.0),
    );
    // glam is column-major with column vectors: its column-major array is the
    // row-major array of the transpose, which is Imath's row-vector matrix.
    (view.to_cols_array(), (proj * view).to_cols_array())
}

impl Layers {
    /// Writes every layer into one EXR at `path` (ZIP-compressed, f32; `id` u32),
    /// atomically.
    pub fn write_exr(&self, path: &Path, meta: &Metadata) -> Result<(), OutputError> {
        use exr::prelude::*;
        let err = |message: String| OutputError {
            path: path.display().to_string(),
            message,
        };
        let mut channels: Vec<AnyChannel<FlatSamples>> = Vec::new();
        let mut scalar = |name: &str, v: Vec<f32>| {
            channels.push(AnyChannel::new(name, FlatSamples::F32(v)));
        };
        let rgb = |v: &[Vec3], c: usize| v.iter().map(|p| p[c]).collect::<Vec<f32>>();
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            scalar(name, rgb(&self.rgb, c));
        }
        scalar("A", self.alpha.clone());
        scalar("Z", self.depth.clone());
        for (c, axis) in ["X", "Y", "Z"].iter().enumerate() {
            scalar(&format!("tangent.{axis}"), rgb(&self.tangent, c));
        }
        if let Some(ao) = &self.ao {
            scalar("ao.Y", ao.clone());
        }
        for (layer, values) in [
            ("diffuse", &self.diffuse),
            ("specular", &self.specular),
            ("skin", &self.skin),
            ("background", &self.background),
        ] {
            for (c, name) in ["R", "G", "B"].iter().enumerate() {
                scalar(&format!("{layer}.{name}"), rgb(values, c));
            }
        }
        if self.extras.coverage {
            scalar("coverage.Y", self.alpha.clone());
        }
        if let Some(ids) = &self.id {
            channels.push(AnyChannel::new("id", FlatSamples::U32(ids.clone())));
        }
        let size = (self.width as usize, self.height as usize);
        let (world_to_camera, world_to_ndc) = camera_matrices(&meta.camera);
        // What we add goes in one text attribute, `furgather`: the exr crate writes
        // extra attributes in hash-map order, which changes from run to run, and a
        // render must be the same bytes every time. It sits with the layer, where
        // readers put the attributes they do not know.
        let mut fields = vec![
            format!("presetHash={}", meta.preset_hash),
            format!("passes={}", meta.passes),
            format!("samplesPerPixel={}", meta.samples_per_pixel),
        ];
        if let Some(e) = meta.estimated_error {
            fields.push(format!("estimatedError={e:.6}"));
        }
        let mut other = std::collections::HashMap::new();
        other.insert(
            Text::from("furgather"),
            AttributeValue::Text(Text::from(fields.join("; ").as_str())),
        );
        let attributes = LayerAttributes {
            software_name: Some(Text::from(
                format!("furgather {}", env!("CARGO_PKG_VERSION")).as_str(),
            )),
            world_to_camera: Some(world_to_camera),
            world_to_normalized_device: Some(world_to_ndc),
            other,
            ..LayerAttributes::default()
        };
        let layer = Layer::new(
            size,
            attributes,
            Encoding::SMALL_LOSSLESS,
            AnyChannels::sort(SmallVec::from_vec(channels)),
        );
        let image = Image::from_layer(layer);
        let mut bytes = std::io::Cursor::new(Vec::new());
        image
            .write()
            .to_buffered(&mut bytes)
            .map_err(|e| err(e.to_string()))?;
        crate::io::write_atomically(path, bytes.get_ref()).map_err(|e| err(e.to_string()))
    }

    /// A PNG of the fur alone: straight (unpremultiplied) colour, sRGB-encoded
    /// after the exposure, and alpha = coverage.
    pub fn save_transparent_png(
        &self,
        path: &Path,
        exposure_stops: f32,
    ) -> Result<(), OutputError> {
        let err = |message: String| OutputError {
            path: path.display().to_string(),
            message,
        };
        let scale = exposure_stops.exp2();
        let mut rgba = Vec::with_capacity(4 * self.rgb.len());
        for (c, &a) in self.rgb.iter().zip(&self.alpha) {
            let straight = if a > 0.0 { *c * scale / a } else { Vec3::ZERO };
            for v in straight.to_array() {
                rgba.push((super::image::srgb_encode(v) * 255.0 + 0.5) as u8);
            }
            rgba.push((a.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
        }
        crate::io::write_png(path, self.width, self.height, 4, &rgba).map_err(err)
    }

    /// The composite over the environment, as the PNG and the viewer show it.
    pub fn over_background(&self) -> Image {
        Image {
            width: self.width,
            height: self.height,
            pixels: self
                .rgb
                .iter()
                .zip(&self.background)
                .map(|(c, b)| *c + *b)
                .collect(),
        }
    }
}

/// A 64-bit FNV-1a hash of a preset's content, as hex: it names what was rendered.
pub fn content_hash(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

impl Renderer {
    /// Every compositing layer of the passes run so far (see `layers`): the light
    /// paths from the same sums `resolve` reads, geometry from the primary frame,
    /// and, if `extras.ao`, ambient occlusion traced now (building the hair and skin
    /// BVHs if the plan had none). Only cone-shell beauty has light paths.
    pub fn layers(&mut self, extras: Extras) -> Result<Layers, String> {
        if self.settings.aov != Aov::Beauty || self.look.model != crate::shading::Model::ConeShell {
            return Err(
                "the layers need a cone-shell beauty render (--aov beauty, model = \"cone-shell\")"
                    .into(),
            );
        }
        self.resolve();
        if extras.ao && self.accel.hair.is_none() && !self.scene.fur.is_empty() {
            let t = Instant::now();
            self.accel.hair = Some(crate::accel::HairBvh::build(&self.scene.fur));
            self.stats.time("hair bvh", t.elapsed().as_secs_f64());
        }
        if extras.ao && self.accel.skin.is_none() {
            if let Some(mesh) = &self.scene.skin {
                let t = Instant::now();
                self.accel.skin = crate::accel::SkinBvh::build(mesh);
                self.stats.time("skin bvh", t.elapsed().as_secs_f64());
            }
        }
        let Some(frame) = self.frame.primary.as_ref() else {
            return Err("no primary frame".into());
        };
        let empty = CacheLayout::default();
        let layout = self.cache.layout.as_ref().unwrap_or(&empty);
        let t = Instant::now();
        let [diffuse, specular, skin] = light_paths(
            &self.scene,
            &self.look,
            frame,
            layout,
            &self.cache.taps,
            &self.sums,
        );
        let rgb = diffuse
            .iter()
            .zip(&specular)
            .zip(&skin)
            .map(|((d, s), k)| *d + *s + *k)
            .collect();
        let alpha = aov::coverage(frame).pixels.iter().map(|c| c.x).collect();
        let depth = depth_or_infinity(frame, self.scene.camera.position);
        let tangent = aov::tangent(frame).pixels;
        let id = extras.id.then(|| strand_ids(frame));
        self.stats.time("layers", t.elapsed().as_secs_f64());
        let ao = if extras.ao {
            let t = Instant::now();
            let (ao, rays) = aov::ambient_occlusion(
                &self.scene,
                &self.accel,
                frame,
                self.settings.ao_samples,
                self.settings.seed,
            );
            self.stats.rays.ao += rays;
            self.stats.time("ao", t.elapsed().as_secs_f64());
            Some(ao.pixels.iter().map(|p| p.x).collect())
        } else {
            None
        };
        Ok(Layers {
            width: frame.width,
            height: frame.height,
            rgb,
            alpha,
            depth,
            tangent,
            ao,
            diffuse,
            specular,
            skin,
            background: self.frame.background.clone(),
            id,
            extras,
        })
    }
}

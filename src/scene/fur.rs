//! Fur: strands as polylines with per-point radius, grown on a skin mesh from a seed.
//! Each strand keeps its root's skin normal (N_O of docs/model.md §4) and the normalised
//! arc length of every point (h_O, and the strand parameter t: root 0, tip 1).

use glam::Vec3;
use rayon::prelude::*;

use super::mesh::TriMesh;
use crate::rng::Rng;

/// How fur is grown. Lengths and radii are in scene units.
#[derive(Clone, Debug, PartialEq)]
pub struct GrowParams {
    pub strands: u32,
    pub segments: u32,
    pub length: f32,
    /// Relative spread of the length: each strand's is length·(1 ± variation).
    pub length_variation: f32,
    pub root_radius: f32,
    pub tip_radius: f32,
    /// Unit direction the fur bends toward (e.g. gravity) and how far, 0..=1.
    pub bend_direction: Vec3,
    pub bend: f32,
    /// Helix radius (scene units) and turns over the strand's length.
    pub curl_radius: f32,
    pub curl_turns: f32,
    /// Random turn of each segment, in radians.
    pub jitter_rad: f32,
    /// Relative spread of each strand's colour tint (brightness and hue), 0..=1.
    pub color_variation: f32,
    pub seed: u64,
}

/// Strands in structure-of-arrays form; strand s owns points
/// `first_point[s] .. first_point[s + 1]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fur {
    pub first_point: Vec<u32>,
    pub points: Vec<Vec3>,
    pub radii: Vec<f32>,
    /// Normalised arc length of each point along its strand.
    pub arc_t: Vec<f32>,
    pub root_normals: Vec<Vec3>,
    /// Per-strand colour tint around 1: the look's k_d times this is the strand's
    /// diffuse colour, so a colour change in the look never regrows fur.
    pub colors: Vec<Vec3>,
}

impl Fur {
    pub fn strand_count(&self) -> usize {
        self.root_normals.len()
    }

    pub fn segment_count(&self) -> usize {
        self.points.len() - self.strand_count()
    }

    pub fn is_empty(&self) -> bool {
        self.root_normals.is_empty()
    }

    pub fn point_range(&self, strand: usize) -> std::ops::Range<usize> {
        self.first_point[strand] as usize..self.first_point[strand + 1] as usize
    }

    /// Arc length of `strand` (0 for one not in the fur).
    pub fn strand_length(&self, strand: usize) -> f32 {
        if strand + 1 >= self.first_point.len() {
            return 0.0;
        }
        let pts = &self.points[self.point_range(strand)];
        pts.windows(2).map(|w| w[0].distance(w[1])).sum()
    }

    /// Every `stride`-th strand, each `stride` times as wide: the same fur with
    /// 1/stride of the work of drawing and shading it (stochastic simplification,
    /// Cook, Halstead, Planck and Ryu 2007). A pixel meets 1/stride of the strands,
    /// each covering `stride` times the area, so the summed coverage of its strands
    /// is kept in expectation; roots are stratified in strand order (`grow`), so the
    /// kept ones still cover the skin evenly. Arc lengths, root normals and tints are
    /// the kept strands' own, so what the volumetric model reads is unchanged.
    pub fn simplified(&self, stride: usize) -> Fur {
        let stride = stride.max(1);
        let kept: Vec<usize> = (0..self.strand_count()).step_by(stride).collect();
        let points = kept.iter().map(|&s| self.point_range(s).len()).sum();
        let mut fur = Fur {
            first_point: Vec::with_capacity(kept.len() + 1),
            points: Vec::with_capacity(points),
            radii: Vec::with_capacity(points),
            arc_t: Vec::with_capacity(points),
            root_normals: kept.iter().map(|&s| self.root_normals[s]).collect(),
            colors: kept.iter().map(|&s| self.colors[s]).collect(),
        };
        fur.first_point.push(0);
        let widen = stride as f32;
        for &s in &kept {
            let range = self.point_range(s);
            fur.points.extend_from_slice(&self.points[range.clone()]);
            fur.radii
                .extend(self.radii[range.clone()].iter().map(|r| r * widen));
            fur.arc_t.extend_from_slice(&self.arc_t[range]);
            fur.first_point.push(fur.points.len() as u32);
        }
        fur
    }

    /// Builds fur from polylines, computing arc lengths. Strands with fewer than two
    /// points are kept out by the caller (the .hair reader refuses them).
    pub fn from_polylines(strands: Vec<(Vec<Vec3>, Vec<f32>, Vec3, Vec3)>) -> Self {
        let mut fur = Fur::default();
        fur.first_point.push(0);
        for (points, radii, root_normal, color) in strands {
            fur.arc_t.extend(normalised_arc_length(&points));
            fur.points.extend(points);
            fur.radii.extend(radii);
            fur.root_normals.push(root_normal);
            fur.colors.push(color);
            fur.first_point.push(fur.points.len() as u32);
        }
        fur
    }

    /// Grows `params.strands` strands on `skin`, deterministic for a seed and
    /// independent of the thread count: each strand draws from its own stream.
    pub fn grow(skin: &TriMesh, params: &GrowParams) -> Self {
        Self::grow_every(skin, params, 1)
    }

    /// `grow(skin, params).simplified(stride)`, growing only the strands it keeps:
    /// strand i's root and shape depend only on (seed, i, strand count), so the
    /// kept strands are the whole groom's, bit for bit, for 1/stride of the work.
    pub fn grow_every(skin: &TriMesh, params: &GrowParams, stride: usize) -> Self {
        let n = params.strands as usize;
        let stride = stride.max(1);
        let kept = n.div_ceil(stride);
        let per_strand = params.segments as usize + 1;
        if n == 0 || skin.indices.is_empty() {
            return Fur {
                first_point: vec![0],
                ..Default::default()
            };
        }
        let widen = stride as f32;
        let cdf = area_cdf(skin);
        let mut points = vec![Vec3::ZERO; kept * per_strand];
        let mut radii = vec![0.0f32; kept * per_strand];
        let mut arc_t = vec![0.0f32; kept * per_strand];
        let mut root_normals = vec![Vec3::Y; kept];
        let mut colors = vec![Vec3::ZERO; kept];
        points
            .par_chunks_mut(per_strand)
            .zip(radii.par_chunks_mut(per_strand))
            .zip(arc_t.par_chunks_mut(per_strand))
            .zip(root_normals.par_iter_mut())
            .zip(colors.par_iter_mut())
            .enumerate()
            .for_each(|(j, ((((p, r), t), normal), color))| {
                let i = j * stride;
                let mut rng = Rng::for_item(params.seed, i as u64, 0x5f0_7a11, 0);
                let (root, n) = place_root(skin, &cdf, i, n, &mut rng);
                *normal = n;
                *color = strand_color(params, &mut rng);
                grow_strand(params, root, n, &mut rng, p);
                let arc = normalised_arc_length(p);
                t.copy_from_slice(&arc);
                for (ri, ti) in r.iter_mut().zip(t.iter()) {
                    *ri = (params.root_radius + (params.tip_radius - params.root_radius) * ti)
                        * widen;
                }
            });
        Fur {
            first_point: (0..=kept).map(|s| (s * per_strand) as u32).collect(),
            points,
            radii,
            arc_t,
            root_normals,
            colors,
        }
    }
}

/// Normalised arc length of each point: 0 at the root, 1 at the tip. A strand of zero
/// length gets evenly spaced parameters, so t stays a valid 0..=1 ramp.
pub fn normalised_arc_length(points: &[Vec3]) -> Vec<f32> {
    let mut acc = Vec::with_capacity(points.len());
    let mut total = 0.0f64;
    acc.push(0.0f64);
    for w in points.windows(2) {
        total += (w[1] - w[0]).length() as f64;
        acc.push(total);
    }
    let last = points.len().saturating_sub(1).max(1) as f64;
    acc.iter()
        .enumerate()
        .map(|(i, &a)| {
            if total > 0.0 {
                (a / total) as f32
            } else {
                (i as f64 / last) as f32
            }
        })
        .collect()
}

fn area_cdf(skin: &TriMesh) -> Vec<f64> {
    let mut cdf = Vec::with_capacity(skin.triangle_count());
    let mut acc = 0.0f64;
    for i in 0..skin.triangle_count() {
        acc += skin.area(i) as f64;
        cdf.push(acc);
    }
    if acc > 0.0 {
        for c in &mut cdf {
            *c /= acc;
        }
    }
    cdf
}

/// Root i of n: stratified in the area CDF (one stratum per strand), so roots cover
/// the skin evenly; the remainder within the chosen triangle is reused as one
/// barycentric coordinate to keep the stratification inside large triangles.
fn place_root(skin: &TriMesh, cdf: &[f64], i: usize, n: usize, rng: &mut Rng) -> (Vec3, Vec3) {
    let u = (i as f64 + rng.next_f64()) / n as f64;
    let tri = cdf.partition_point(|&c| c < u).min(cdf.len() - 1);
    let lo = if tri == 0 { 0.0 } else { cdf[tri - 1] };
    let width = cdf[tri] - lo;
    let local = if width > 0.0 {
        ((u - lo) / width).clamp(0.0, 1.0) as f32
    } else {
        rng.next_f32()
    };
    let r2 = rng.next_f32();
    // Uniform point in a triangle from (local, r2).
    let s = local.sqrt();
    let (bu, bv) = (s * (1.0 - r2), s * r2);
    let [a, b, c] = skin.triangle(tri);
    let p = a * (1.0 - bu - bv) + b * bu + c * bv;
    (p, skin.normal_at(tri, bu, bv))
}

fn strand_color(params: &GrowParams, rng: &mut Rng) -> Vec3 {
    let v = params.color_variation;
    let brightness = 1.0 + v * (2.0 * rng.next_f32() - 1.0);
    let hue = Vec3::new(
        1.0 + 0.25 * v * (2.0 * rng.next_f32() - 1.0),
        1.0,
        1.0 + 0.25 * v * (2.0 * rng.next_f32() - 1.0),
    );
    (brightness * hue).max(Vec3::ZERO)
}

fn grow_strand(params: &GrowParams, root: Vec3, normal: Vec3, rng: &mut Rng, out: &mut [Vec3]) {
    let segments = out.len() - 1;
    let length =
        (params.length * (1.0 + params.length_variation * (2.0 * rng.next_f32() - 1.0))).max(0.0);
    let step = length / segments as f32;
    // The bend target is the bend direction with its component into the skin kept,
    // so fur droops; a bend direction parallel to the normal just lengthens the strand.
    let bend_target = params.bend_direction;
    let (u, v) = normal.any_orthonormal_pair();
    let phase = std::f32::consts::TAU * rng.next_f32();
    let mut dir = normal;
    let mut base = root;
    out[0] = root;
    for k in 0..segments {
        let s = (k as f32 + 0.5) / segments as f32;
        let bent = normal.lerp(bend_target, params.bend * s);
        let target = bent.try_normalize().unwrap_or(normal);
        // Jitter turns the growth direction by a random small rotation each step.
        let jitter = if params.jitter_rad > 0.0 {
            let (ju, jv) = target.any_orthonormal_pair();
            let a = std::f32::consts::TAU * rng.next_f32();
            let m = params.jitter_rad * rng.next_f32().sqrt();
            (ju * a.cos() + jv * a.sin()) * m.tan()
        } else {
            Vec3::ZERO
        };
        dir = (target + jitter).try_normalize().unwrap_or(dir);
        base += dir * step;
        let sk = (k + 1) as f32 / segments as f32;
        // Curl: a helix about the growth path, ramped in from the root so the root
        // stays on the skin.
        let angle = phase + std::f32::consts::TAU * params.curl_turns * sk;
        let curl = (u * (angle.cos() - phase.cos()) + v * (angle.sin() - phase.sin()))
            * params.curl_radius
            * sk;
        out[k + 1] = base + curl;
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A groom with every growth feature on, for tests anywhere in the crate.
    pub(crate) fn params(strands: u32) -> GrowParams {
        GrowParams {
            strands,
            segments: 8,
            length: 0.25,
            length_variation: 0.2,
            root_radius: 0.003,
            tip_radius: 0.0008,
            bend_direction: Vec3::NEG_Y,
            bend: 0.4,
            curl_radius: 0.01,
            curl_turns: 1.0,
            jitter_rad: 0.1,
            color_variation: 0.2,
            seed: 11,
        }
    }

    #[test]
    fn growth_is_bit_identical_for_any_thread_count() {
        let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 32);
        let p = params(5000);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let a = one.install(|| Fur::grow(&skin, &p));
        let b = three.install(|| Fur::grow(&skin, &p));
        assert_eq!(a, b);
        let c = Fur::grow(&skin, &GrowParams { seed: 12, ..p });
        assert_ne!(a.points, c.points);
    }

    /// One strand in k, k times as wide: the kept strands are the originals', and
    /// the summed area of strands (length times mean width) is the whole fur's
    /// within five standard errors of the difference (Σ kept·k − Σ all, over
    /// roughly independent strand areas).
    #[test]
    fn simplified_fur_keeps_every_kth_strand_and_the_summed_area() {
        let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 32);
        let fur = Fur::grow(&skin, &params(3001));
        let area = |f: &Fur, s: usize| {
            let r = f.point_range(s);
            (r.start..r.end - 1)
                .map(|i| {
                    (f.points[i + 1] - f.points[i]).length() as f64
                        * (f.radii[i] + f.radii[i + 1]) as f64
                })
                .sum::<f64>()
        };
        for k in [2usize, 3] {
            let simple = fur.simplified(k);
            assert_eq!(simple.strand_count(), fur.strand_count().div_ceil(k));
            for (j, s) in (0..fur.strand_count()).step_by(k).enumerate() {
                let (a, b) = (simple.point_range(j), fur.point_range(s));
                assert_eq!(simple.points[a.clone()], fur.points[b.clone()]);
                assert_eq!(simple.arc_t[a.clone()], fur.arc_t[b.clone()]);
                assert_eq!(simple.root_normals[j], fur.root_normals[s]);
                assert_eq!(simple.colors[j], fur.colors[s]);
                for (x, y) in simple.radii[a].iter().zip(&fur.radii[b]) {
                    assert_eq!(*x, y * k as f32);
                }
            }
            let areas: Vec<f64> = (0..fur.strand_count()).map(|s| area(&fur, s)).collect();
            let whole: f64 = areas.iter().sum();
            let kept: f64 = (0..simple.strand_count()).map(|s| area(&simple, s)).sum();
            let n = areas.len() as f64;
            let mean = whole / n;
            let var = areas.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / (n - 1.0);
            // Σ kept·k − Σ all = (k − 1)·Σ kept − Σ dropped: n/k kept, n(k−1)/k dropped.
            let sd = (var
                * ((k - 1) as f64 * (k - 1) as f64 * n / k as f64 + n * (k - 1) as f64 / k as f64))
                .sqrt();
            assert!(
                (kept - whole).abs() < 5.0 * sd,
                "k {k}: summed area {kept} simplified vs {whole} (sd {sd})"
            );
            assert!((kept / whole - 1.0).abs() < 0.05);
        }
        assert_eq!(fur.simplified(1), fur);
        for k in [2usize, 3, 7] {
            assert_eq!(Fur::grow_every(&skin, &params(3001), k), fur.simplified(k));
        }
    }

    #[test]
    fn roots_sit_on_the_skin_and_keep_its_normal() {
        let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 48);
        let fur = Fur::grow(&skin, &params(2000));
        for s in 0..fur.strand_count() {
            let root = fur.points[fur.point_range(s).start];
            assert!(
                (root.length() - 1.0).abs() < 2e-3,
                "root off the skin: {root}"
            );
            assert!(fur.root_normals[s].dot(root.normalize()) > 0.999);
            let r = fur.point_range(s);
            assert_eq!(fur.arc_t[r.start], 0.0);
            assert_eq!(fur.arc_t[r.end - 1], 1.0);
            assert!((fur.radii[r.start] - 0.003).abs() < 1e-7);
        }
    }

    #[test]
    fn roots_are_area_uniform_over_the_sphere() {
        // Hemisphere counts: each strand falls in y > 0 with probability 1/2; with
        // stratification the spread is far below binomial, so 5 binomial standard
        // errors is a loose, safe bound.
        let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 48);
        let n = 20_000;
        let fur = Fur::grow(&skin, &params(n));
        let upper = (0..fur.strand_count())
            .filter(|&s| fur.points[fur.point_range(s).start].y > 0.0)
            .count() as f64;
        let se = (n as f64 * 0.25).sqrt();
        assert!((upper - n as f64 / 2.0).abs() < 5.0 * se, "upper {upper}");
    }

    #[test]
    fn zero_length_strand_keeps_a_valid_parameter_ramp() {
        let t = normalised_arc_length(&[Vec3::ONE; 4]);
        assert_eq!(t, vec![0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]);
    }
}

//! `furgather bench --noise`: where a preset's gather noise is and what it costs.
//!
//! A few renders of `passes` progressive passes in the preset's own
//! configuration, each with its own gather seed. The error is the per-pixel
//! luminance rRMSE of one render over the pixels the object covers, from the
//! replicates' spread; with a consistent estimator that is its error against its
//! own converged image. The budget splits that variance by term (skin, hair diffuse, hair specular: the
//! beauty is their sum over the background), and says how much of it the
//! brightest 1% of pixels hold, which is where fireflies show.

use std::fmt::Write;
use std::time::Instant;

use glam::Vec3;

use crate::cache::CacheLobe;
use crate::preset::Preset;
use crate::render::metrics;
use crate::render::primary::FragmentKind;
use crate::render::resolve::fragment_radiance;
use crate::render::{Image, LightSampling, Renderer};
use crate::shading::Look;
use crate::Error;

/// What one preset's noise run measured.
#[derive(Clone, Debug)]
pub struct NoiseRun {
    pub name: String,
    pub passes: u32,
    /// Building the scene from the preset: fur growth, meshes, the environment.
    pub scene_secs: f64,
    /// Primary pass, cache layout and BVHs: what a render pays before its first pass.
    pub setup_secs: f64,
    /// Median wall time of one gather pass (without the resolve).
    pub secs_per_pass: f64,
    /// rRMSE of one render after all passes (the replicates' spread), times √passes.
    pub error_sqrt_pass: f64,
    /// (passes, rRMSE) at 1, 2, 4, … passes and at the last: the error falls as
    /// 1/√passes with independent points, faster with low-discrepancy ones.
    pub ladder: Vec<(u32, f64)>,
    /// Share of the squared error held by the brightest 1% of covered pixels.
    pub top_percent_share: f64,
    /// Share of the squared error by term: skin, hair diffuse read from cache
    /// nodes, hair diffuse shaded per hit (strands too short to cache), hair
    /// specular.
    pub term_shares: [f64; 4],
    /// Share of the squared error by where it sits: the silhouette (partly
    /// covered pixels), the rim (covered, within `RIM_FRACTION` of the object's
    /// deepest inside distance from its outline: grazing views) and the centre.
    pub region_shares: [f64; 3],
    pub gather_rays_per_pass: f64,
}

/// The rim's width, as a fraction of the largest distance (in pixels) from a
/// covered pixel to the nearest uncovered one: on a sphere, the outer 30% of the
/// radius, where the view meets the skin at more than about 45°.
pub const RIM_FRACTION: f64 = 0.3;

/// Each covered pixel's region (0 silhouette, 1 rim, 2 centre) from the coverage;
/// uncovered pixels are `None`.
pub fn regions(coverage: &[f32], width: usize, height: usize) -> Vec<Option<u8>> {
    // Chessboard distance to the nearest uncovered pixel (or the image's edge),
    // by the two-pass transform.
    let covered = |i: usize| coverage[i] > 0.01;
    let mut dist = vec![0u32; coverage.len()];
    let at = |d: &[u32], x: isize, y: isize| -> u32 {
        if x < 0 || y < 0 || x >= width as isize || y >= height as isize {
            0
        } else {
            d[y as usize * width + x as usize]
        }
    };
    for y in 0..height as isize {
        for x in 0..width as isize {
            let i = y as usize * width + x as usize;
            if covered(i) {
                let m = [(-1, 0), (-1, -1), (0, -1), (1, -1)]
                    .iter()
                    .map(|(dx, dy)| at(&dist, x + dx, y + dy))
                    .min()
                    .unwrap_or(0);
                dist[i] = m + 1;
            }
        }
    }
    for y in (0..height as isize).rev() {
        for x in (0..width as isize).rev() {
            let i = y as usize * width + x as usize;
            if covered(i) {
                let m = [(1, 0), (1, 1), (0, 1), (-1, 1)]
                    .iter()
                    .map(|(dx, dy)| at(&dist, x + dx, y + dy))
                    .min()
                    .unwrap_or(0);
                dist[i] = dist[i].min(m + 1);
            }
        }
    }
    let deepest = dist.iter().copied().max().unwrap_or(0) as f64;
    (0..coverage.len())
        .map(|i| {
            if !covered(i) {
                None
            } else if coverage[i] < 0.95 {
                Some(0)
            } else if (dist[i] as f64) < RIM_FRACTION * deepest {
                Some(1)
            } else {
                Some(2)
            }
        })
        .collect()
}

impl NoiseRun {
    /// Passes to reach a relative error `target`: the first measured point at or
    /// under it, else log-log interpolation between the two points about it, else
    /// 1/√passes from the last point (no faster than independent points).
    pub fn passes_to(&self, target: f64) -> f64 {
        let mut prev: Option<(u32, f64)> = None;
        for &(p, e) in &self.ladder {
            if e <= target {
                return match prev {
                    Some((p0, e0)) if e0 > e => {
                        let f = (e0 / target).ln() / (e0 / e).ln();
                        ((p0 as f64).ln() + f * (p as f64 / p0 as f64).ln())
                            .exp()
                            .ceil()
                    }
                    _ => p as f64,
                };
            }
            prev = Some((p, e));
        }
        (self.error_sqrt_pass / target).powi(2).ceil().max(1.0)
    }

    /// Seconds to reach a relative error `target`: the whole process's, from
    /// the scene's build through the setup and the passes.
    pub fn secs_to(&self, target: f64) -> f64 {
        self.scene_secs + self.setup_secs + self.passes_to(target) * self.secs_per_pass
    }
}

/// The terms of the noise budget, in `NoiseRun::term_shares` order.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Term {
    Skin,
    DiffuseCached,
    DiffusePerHit,
    Specular,
}

const TERMS: [Term; 4] = [
    Term::Skin,
    Term::DiffuseCached,
    Term::DiffusePerHit,
    Term::Specular,
];

/// The look with only one term of the beauty left (the fragments' sums are the
/// same, so each image is that term alone).
fn term_look(look: &Look, term: Term) -> Look {
    let mut l = look.clone();
    if term != Term::Skin {
        l.skin_color = Vec3::ZERO;
    }
    if !matches!(term, Term::DiffuseCached | Term::DiffusePerHit) {
        l.hair_color = Vec3::ZERO;
    }
    if term != Term::Specular {
        l.specular = 0.0;
    }
    l
}

fn term_image(renderer: &Renderer, look: &Look, term: Term) -> Image {
    let scene = &renderer.scene;
    let Some((frame, layout, sums)) = renderer.shading_state() else {
        return Image::new(scene.camera.width, scene.camera.height);
    };
    let pixels = (0..frame.pixel_count())
        .map(|i| {
            let (start, end) = (frame.first[i] as usize, frame.first[i + 1] as usize);
            frame.fragments[start..end]
                .iter()
                .zip(&sums[start..end])
                .filter(|(f, _)| f.kind != FragmentKind::Background)
                .filter(|(f, _)| {
                    let cached = f.kind == FragmentKind::Strand
                        && layout.is_cached(f.surface.strand, CacheLobe::Diffuse);
                    match term {
                        Term::DiffuseCached => cached,
                        Term::DiffusePerHit => !cached,
                        _ => true,
                    }
                })
                .map(|(f, s)| fragment_radiance(scene, look, layout, f, s) * f.weight)
                .sum()
        })
        .collect();
    Image {
        width: frame.width,
        height: frame.height,
        pixels,
    }
}

/// The light-sampling steps `--ablation` measures, each added to the one before:
/// none (the table of the whole environment, read at cell centres, for hair
/// only; independent points), the table read at cell corners too, the sun split
/// off, the skin's gather sampling the light, emitters sampled by area,
/// low-discrepancy points, the pass's shared table draws (which make the
/// default); then each part left out of
/// the default, alone; then the default with tables oriented by the skin's normal
/// (`EnvSampler::oriented`) and with rays shared between neighbouring cache nodes
/// (`shading::pool`), neither on by default.
pub fn ablation_steps() -> [(&'static str, LightSampling); 15] {
    let none = LightSampling {
        sun_split: false,
        skin: false,
        low_discrepancy: false,
        emitters: false,
        table_corners: false,
        node_pool: 1,
        oriented_tables: false,
        env_draws: false,
    };
    let corners = LightSampling {
        table_corners: true,
        ..none
    };
    let sun = LightSampling {
        sun_split: true,
        ..corners
    };
    let skin = LightSampling { skin: true, ..sun };
    let emitters = LightSampling {
        emitters: true,
        ..skin
    };
    let low_discrepancy = LightSampling {
        low_discrepancy: true,
        ..emitters
    };
    let draws = LightSampling {
        env_draws: true,
        ..low_discrepancy
    };
    let all = LightSampling::default();
    [
        ("hair env MIS only", none),
        ("+ table cell corners", corners),
        ("+ sun cap", sun),
        ("+ skin MIS", skin),
        ("+ emitters by area", emitters),
        ("+ low discrepancy", low_discrepancy),
        ("+ shared table draws", draws),
        (
            "all but table corners",
            LightSampling {
                table_corners: false,
                ..all
            },
        ),
        (
            "all but sun cap",
            LightSampling {
                sun_split: false,
                ..all
            },
        ),
        ("all but skin MIS", LightSampling { skin: false, ..all }),
        (
            "all but emitters",
            LightSampling {
                emitters: false,
                ..all
            },
        ),
        (
            "all but low discrepancy",
            LightSampling {
                low_discrepancy: false,
                ..all
            },
        ),
        (
            "all but shared table draws",
            LightSampling {
                env_draws: false,
                ..all
            },
        ),
        (
            "all + oriented tables",
            LightSampling {
                oriented_tables: true,
                ..all
            },
        ),
        (
            "all + shared node rays",
            LightSampling {
                node_pool: crate::render::SHARED_NODE_POOL,
                ..all
            },
        ),
    ]
}

/// Per-pixel luminance sums over independent replicates of one render.
#[derive(Clone, Debug, Default)]
struct Replicates {
    sum: Vec<f64>,
    sum2: Vec<f64>,
    n: u32,
}

impl Replicates {
    fn add(&mut self, image: &Image) {
        if self.sum.len() != image.pixels.len() {
            self.sum = vec![0.0; image.pixels.len()];
            self.sum2 = vec![0.0; image.pixels.len()];
        }
        for (i, p) in image.pixels.iter().enumerate() {
            let l = metrics::luminance(*p);
            self.sum[i] += l;
            self.sum2[i] += l * l;
        }
        self.n += 1;
    }

    /// The variance of one replicate at pixel i (unbiased over the replicates).
    fn variance(&self, i: usize) -> f64 {
        let n = self.n as f64;
        ((self.sum2[i] - self.sum[i] * self.sum[i] / n) / (n - 1.0)).max(0.0)
    }

    fn mean(&self, i: usize) -> f64 {
        self.sum[i] / self.n as f64
    }
}

/// Replicates (independent gather seeds) a noise run renders.
pub const REPLICATES: u32 = 4;

/// Renders the preset `REPLICATES` times with independent gather seeds for
/// `passes` passes each and measures the noise of one render: the spread between
/// replicates, which holds for independent and low-discrepancy points alike (the
/// pass-to-pass spread that `PassVariance` reads assumes independent passes).
/// `light` replaces the default light sampling.
pub fn measure(
    preset: &Preset,
    passes: u32,
    light: Option<LightSampling>,
) -> Result<NoiseRun, Error> {
    let passes = passes.max(4);
    let mut ladder_passes: Vec<u32> = (0..)
        .map(|k| 1u32 << k)
        .take_while(|&p| p < passes)
        .collect();
    ladder_passes.push(passes);
    let t = Instant::now();
    let scene = preset.scene()?;
    let scene_secs = t.elapsed().as_secs_f64();
    let look = preset.look();
    let mut settings = preset.render_settings();
    if let Some(l) = light {
        settings.light = l;
    }
    let looks = TERMS.map(|t| term_look(&look, t));
    // The beauty at each ladder point; the beauty, then each term, at the last.
    let mut at: Vec<Replicates> = vec![Replicates::default(); ladder_passes.len()];
    let mut last: [Replicates; 5] = Default::default();
    let mut mask = Vec::new();
    let mut region = Vec::new();
    let mut pass_secs = Vec::new();
    let mut setup_secs = f64::INFINITY;
    let mut rays_first = 0;
    for r in 0..REPLICATES {
        let mut s = settings.clone();
        s.gather_seed = settings.gather_seed.wrapping_add(r as u64 * 0x9e37_79b9);
        let start = Instant::now();
        let mut renderer = Renderer::new(scene.clone(), look.clone(), s);
        if mask.is_empty() {
            let coverage = renderer.coverage();
            mask = coverage.pixels.iter().map(|c| c.x > 0.01).collect();
            let c: Vec<f32> = coverage.pixels.iter().map(|c| c.x).collect();
            region = regions(&c, coverage.width as usize, coverage.height as usize);
        }
        renderer.resolve();
        setup_secs = setup_secs.min(start.elapsed().as_secs_f64());
        let rays_before = renderer.stats().rays.total();
        for pass in 1..=passes {
            let t = Instant::now();
            renderer.run_pass();
            pass_secs.push(t.elapsed().as_secs_f64());
            if pass == 1 {
                rays_first = renderer.stats().rays.total() - rays_before;
            }
            let Some(slot) = ladder_passes.iter().position(|&p| p == pass) else {
                continue;
            };
            at[slot].add(renderer.resolve());
            if pass == passes {
                last[0].add(renderer.resolve());
                for (k, (l, t)) in looks.iter().zip(TERMS).enumerate() {
                    last[k + 1].add(&term_image(&renderer, l, t));
                }
            }
        }
    }
    pass_secs.sort_by(f64::total_cmp);
    let secs_per_pass = pass_secs[pass_secs.len() / 2];
    let covered: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
    let error = |rep: &Replicates| {
        let num: f64 = covered.iter().map(|&i| rep.variance(i)).sum();
        let den: f64 = covered.iter().map(|&i| rep.mean(i).powi(2)).sum();
        if den > 0.0 {
            (num / den).sqrt()
        } else {
            0.0
        }
    };
    let mut variances: Vec<f64> = covered.iter().map(|&i| last[0].variance(i)).collect();
    variances.sort_by(|a, b| b.total_cmp(a));
    let all: f64 = variances.iter().sum();
    let top: f64 = variances[..variances.len().div_ceil(100)].iter().sum();
    let term_shares = [1, 2, 3, 4].map(|k| {
        let v: f64 = covered.iter().map(|&i| last[k].variance(i)).sum();
        if all > 0.0 {
            v / all
        } else {
            0.0
        }
    });
    let region_shares = [0u8, 1, 2].map(|k| {
        // + 0.0: an empty sum is −0.0, which would print as "-0%".
        let v: f64 = covered
            .iter()
            .filter(|&&i| region[i] == Some(k))
            .map(|&i| last[0].variance(i))
            .sum::<f64>()
            + 0.0;
        if all > 0.0 {
            v / all
        } else {
            0.0
        }
    });
    Ok(NoiseRun {
        name: preset.file.name.clone(),
        passes,
        scene_secs,
        setup_secs,
        secs_per_pass,
        error_sqrt_pass: error(&last[0]) * (passes as f64).sqrt(),
        ladder: ladder_passes
            .iter()
            .zip(&at)
            .map(|(&p, r)| (p, error(r)))
            .collect(),
        top_percent_share: if all > 0.0 { top / all } else { 0.0 },
        term_shares,
        region_shares,
        gather_rays_per_pass: rays_first as f64,
    })
}

/// The table of `bench --noise` over several presets.
pub fn table(runs: &[NoiseRun]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| preset | s/pass | scene + setup s | error·√pass | error at 1, 2, 4, … passes | brightest 1% | skin / diffuse cached / diffuse per hit / specular | silhouette / rim / centre | to 5% | to 1% | rays/pass |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|");
    for r in runs {
        let _ = writeln!(
            out,
            "| {} | {:.3} | {:.2} + {:.2} | {:.3} | {} | {:.1}% | {:.0}% / {:.0}% / {:.0}% / {:.0}% | {:.0}% / {:.0}% / {:.0}% | {:.1} s | {:.1} s | {:.2} M |",
            r.name,
            r.secs_per_pass,
            r.scene_secs,
            r.setup_secs,
            r.error_sqrt_pass,
            r.ladder
                .iter()
                .map(|(_, e)| format!("{:.4}", e))
                .collect::<Vec<_>>()
                .join(", "),
            100.0 * r.top_percent_share,
            100.0 * r.term_shares[0],
            100.0 * r.term_shares[1],
            100.0 * r.term_shares[2],
            100.0 * r.term_shares[3],
            100.0 * r.region_shares[0],
            100.0 * r.region_shares[1],
            100.0 * r.region_shares[2],
            r.secs_to(0.05),
            r.secs_to(0.01),
            r.gather_rays_per_pass / 1e6,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc of radius 20 px with an antialiased edge: its edge pixels are the
    /// silhouette, an annulus inside them the rim, the middle the centre.
    #[test]
    fn regions_of_a_disc_are_its_edge_its_annulus_and_its_middle() {
        let (w, h, r) = (64usize, 64usize, 20.0f32);
        let coverage: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 + 0.5 - 32.0, (i / w) as f32 + 0.5 - 32.0);
                (r + 0.5 - (x * x + y * y).sqrt()).clamp(0.0, 1.0)
            })
            .collect();
        let region = regions(&coverage, w, h);
        let at = |x: usize, y: usize| region[y * w + x];
        assert_eq!(at(2, 2), None);
        assert_eq!(at(32, 32), Some(2));
        // On the horizontal radius: x = 32 + 18 is 18 px out, 2 in from the edge.
        assert_eq!(at(32 + 18, 32), Some(1));
        for (i, c) in coverage.iter().enumerate() {
            if *c > 0.01 && *c < 0.95 {
                assert_eq!(region[i], Some(0));
            }
        }
        let count = |k| region.iter().filter(|g| **g == Some(k)).count() as f32;
        // The rim is the outer 30% of the inside distance: 1 − 0.7² ≈ half the
        // disc's area in the Euclidean metric, a little less in the chessboard
        // one (its distance to the outline runs short along the diagonals).
        let rim_share = count(1) / (count(1) + count(2));
        assert!((0.3..0.6).contains(&rim_share), "{rim_share}");
    }
}

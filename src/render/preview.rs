//! The quick look after a change (docs/design.md step 4, preview): one pass over every
//! `stride`-th cache node and one skin hit per block of pixels, into scratch sums
//! that the renderer restores afterwards, so the passes that follow are exactly
//! those of a render that never previewed.

use super::passes::{run_hits, run_nodes, FragmentSums, PassContext, PassOutcome};
use super::primary::{FragmentKind, PrimaryFrame};
use super::{Image, Renderer};
use crate::cache::{CacheLayout, CacheLobe};
use crate::shading::gather::LobeSum;

/// What a preview saves the renderer's sums into, kept between previews (a fresh
/// copy would spend most of its time faulting pages in).
#[derive(Default)]
pub(super) struct Saved {
    hits: Vec<FragmentSums>,
    nodes: [Vec<LobeSum>; 2],
}

impl Renderer {
    /// A quick look after a change: one pass with at most `rays` rays per shading
    /// point that is behind, gathering only every `node_stride[lobe]`-th cache node along a
    /// strand (the others interpolate them), into a scratch copy of the sums,
    /// resolved and returned.
    /// The renderer's own sums, pass counts and image are left as they were, so the
    /// passes that follow (and the final image) are exactly those of a render that
    /// never previewed. None outside cone-shell beauty or when nothing is behind.
    pub fn preview(
        &mut self,
        rays: u32,
        node_stride: [usize; 2],
        cancel: Option<&std::sync::atomic::AtomicBool>,
    ) -> Option<Image> {
        self.ensure_layout();
        let gathering = self.gathers();
        self.ensure_skin_bounds();
        // A frame no pass has run on yet (new visibility, a regrown groom) previews
        // too: every point is behind the first pass's goal.
        let fresh = self.progress.passes_done == 0 && self.progress.pass_goal == 0;
        let n = self.frame.primary.as_ref().map_or(0, |f| f.fragments.len());
        if !gathering || n == 0 || (self.progress.behind == 0 && !fresh) {
            return None;
        }
        if self.sums.len() != n {
            self.sums = vec![FragmentSums::default(); n];
        }
        // A pass writes only the sums of the hits shaded at the hit and of the cache
        // nodes: those are saved.
        let mut saved = std::mem::take(&mut self.preview_saved);
        saved.hits.clear();
        saved
            .hits
            .extend(self.cache.shaded.iter().map(|&h| self.sums[h as usize]));
        if let Some(l) = self.cache.layout.as_ref() {
            saved.nodes[0].clone_from(&l.lobes[0].sums);
            saved.nodes[1].clone_from(&l.lobes[1].sums);
        }
        let (progress, image, settings) = (self.progress, self.image.take(), self.settings.clone());
        let s = &mut self.settings;
        s.diffuse_rays = s.diffuse_rays.min(rays);
        s.specular_rays = s.specular_rays.min(rays);
        s.skin_rays = s.skin_rays.min(rays);
        self.gather_pass(cancel, Some(node_stride));
        let preview = self.resolve().clone();
        for (&h, s) in self.cache.shaded.iter().zip(&saved.hits) {
            self.sums[h as usize] = *s;
        }
        if let Some(layout) = self.cache.layout.as_mut() {
            std::mem::swap(&mut layout.lobes[0].sums, &mut saved.nodes[0]);
            std::mem::swap(&mut layout.lobes[1].sums, &mut saved.nodes[1]);
        }
        self.preview_saved = saved;
        self.progress = progress;
        self.stats.passes = progress.passes_done;
        self.image = image;
        self.settings = settings;
        Some(preview)
    }

    /// As `preview`, on a frame `factor` times coarser per axis, enlarged to the
    /// camera's resolution (bilinearly, `Image::enlarged`), of every
    /// `strand_stride`-th strand drawn that many times as wide (`Fur::simplified`).
    /// For a fresh frame (a regrown groom), where the preview's own primary
    /// visibility, cache layout and per-node setup dominate its time: the first
    /// two scale with the pixels, and all three with the strands. The artist sees
    /// the new groom at once, and the first full pass replaces it. The fur is
    /// drawn whole where the plan traces hair (the hair BVH is the full fur's).
    /// The coarse frame is thrown away, so the passes that follow are exactly
    /// those of a render that never previewed.
    pub fn preview_coarse(
        &mut self,
        factor: u32,
        strand_stride: usize,
        rays: u32,
        node_stride: [usize; 2],
        cancel: Option<&std::sync::atomic::AtomicBool>,
    ) -> Option<Image> {
        if factor <= 1 || self.frame.primary.is_some() {
            return self.preview(rays, node_stride, cancel);
        }
        let full = self.scene.camera.clone();
        let (width, height) = (full.width, full.height);
        let mut coarse = full.clone();
        coarse.width = width.div_ceil(factor);
        coarse.height = height.div_ceil(factor);
        let simplify = strand_stride > 1 && !self.stats.plan.hair_bvh && self.accel.hair.is_none();
        let whole = simplify.then(|| {
            let simplified = self.scene.fur.simplified(strand_stride);
            std::mem::replace(&mut self.scene.fur, simplified)
        });
        self.set_camera(coarse);
        let image = self.preview(rays, node_stride, cancel);
        if let Some(fur) = whole {
            self.scene.fur = fur;
        }
        self.set_camera(full);
        image.map(|i| i.enlarged(factor, width, height))
    }
}

/// A pass for a quick look: as `run_pass`, but only every `stride[lobe]`-th cache
/// node along each strand (`CacheLayout::coarse_nodes`; the nodes left out
/// interpolate their gathered neighbours) and one skin hit per pixel (the others
/// copy it). Meant for scratch sums only.
pub fn run_coarse_pass(
    ctx: &PassContext,
    frame: &PrimaryFrame,
    layout: &mut CacheLayout,
    sums: &mut [FragmentSums],
    coarse: &CoarseHits,
    stride: [usize; 2],
) -> PassOutcome {
    let hits = run_hits(ctx, frame, layout, sums, &coarse.gathered);
    for &(to, from) in &coarse.copies {
        let (to, from) = (to as usize, from as usize);
        if sums[to].diffuse.passes < sums[from].diffuse.passes {
            sums[to].diffuse = sums[from].diffuse;
        }
    }
    let masks = CacheLobe::BOTH.map(|lobe| layout.coarse_nodes(lobe, stride[lobe as usize]));
    let nodes = run_nodes(ctx, layout, [Some(&masks[0]), Some(&masks[1])]);
    for lobe in CacheLobe::BOTH {
        layout.fill_from_coarse(lobe, &masks[lobe as usize]);
    }
    hits.merge(nodes)
}

/// Pixels per side of the blocks whose skin hits share one gather in a preview.
pub const PREVIEW_SKIN_BLOCK: u32 = 2;

/// The hits a coarse pass shades at the hit: the shaded hits less every skin hit
/// but the first of its `PREVIEW_SKIN_BLOCK`² block of pixels, and (skipped, first)
/// pairs, so the skipped hits can take the first one's sums — skin irradiance
/// barely changes over a couple of pixels, and a one-ray preview is noisier than
/// that. Follows the layout, as `shaded_hits` does.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoarseHits {
    pub gathered: Vec<u32>,
    pub copies: Vec<(u32, u32)>,
    /// How many of `gathered` are skin hits (one lobe, diffuse) rather than strand
    /// hits (both lobes), for the preview's time budget.
    pub skin: usize,
}

impl CoarseHits {
    pub fn new(frame: &PrimaryFrame, shaded: &[u32]) -> Self {
        let mut c = CoarseHits {
            gathered: Vec::with_capacity(shaded.len()),
            ..Default::default()
        };
        let block_columns = frame.width.div_ceil(PREVIEW_SKIN_BLOCK) as usize;
        let block_rows = frame.height.div_ceil(PREVIEW_SKIN_BLOCK) as usize;
        let mut first_skin: Vec<Option<u32>> = vec![None; block_columns * block_rows];
        let mut pixel = 0usize;
        for &h in shaded {
            while frame.first[pixel + 1] <= h {
                pixel += 1;
            }
            if frame.fragments[h as usize].kind != FragmentKind::Skin {
                c.gathered.push(h);
                continue;
            }
            let (x, y) = (pixel as u32 % frame.width, pixel as u32 / frame.width);
            let block = (y / PREVIEW_SKIN_BLOCK) as usize * block_columns
                + (x / PREVIEW_SKIN_BLOCK) as usize;
            match first_skin[block] {
                Some(g) => c.copies.push((h, g)),
                None => {
                    first_skin[block] = Some(h);
                    c.gathered.push(h);
                    c.skin += 1;
                }
            }
        }
        c
    }

    /// Strand hits among `gathered`.
    pub fn strands(&self) -> usize {
        self.gathered.len() - self.skin
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::primary::Fragment;

    #[test]
    fn a_coarse_pass_gathers_one_skin_hit_per_block_of_pixels() {
        let fragment = |kind| Fragment {
            kind,
            weight: 0.25,
            surface: crate::accel::SurfaceHit::NONE,
        };
        use FragmentKind::{Background, Skin, Strand};
        assert_eq!(PREVIEW_SKIN_BLOCK, 2, "the layout below assumes 2×2 blocks");
        let kinds = [
            Skin, Strand, Skin, Background, Skin, Skin, Skin, Strand, Skin,
        ];
        let frame = PrimaryFrame {
            width: 3,
            height: 2,
            // Row 0 — pixel 0: fragments 0..3, pixel 1: 3..4, pixel 2: 4..6;
            // row 1 — pixel 3: 6..8, pixel 4: none, pixel 5: 8..9.
            first: vec![0, 3, 4, 6, 8, 8, 9],
            fragments: kinds.iter().map(|&k| fragment(k)).collect(),
        };
        let shaded = [0, 1, 2, 4, 5, 6, 7, 8];
        let coarse = CoarseHits::new(&frame, &shaded);
        // Block (0, 0) holds pixels 0, 1, 3, 4; block (1, 0) pixels 2 and 5.
        assert_eq!(coarse.gathered, vec![0, 1, 4, 7]);
        assert_eq!(coarse.copies, vec![(2, 0), (5, 4), (6, 0), (8, 4)]);
        assert_eq!((coarse.skin, coarse.strands()), (2, 2));
    }
}

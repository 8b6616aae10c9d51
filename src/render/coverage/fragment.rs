//! The frame's fragments from the bands' pending ones, each built in its place in
//! the frame's list: hair from its segment and the fraction along it, and skin or
//! background from the pixel centre's ray.

use glam::Vec3;
use rayon::prelude::*;

use super::{skin, BandOutput, Pending};
use crate::accel::{SceneAccel, SurfaceHit};
use crate::render::primary::{Fragment, FragmentKind};
use crate::scene::camera::CameraRays;
use crate::scene::Scene;

/// The frame's fragment list from the bands' pending fragments, in `spare`'s
/// memory, with where each pixel's fragments start (pixels + 1 entries).
pub(super) fn build_fragments(
    scene: &Scene,
    accel: &SceneAccel,
    rays: &CameraRays,
    skin: &skin::SkinPass,
    outputs: &[BandOutput],
    spare: Vec<Fragment>,
) -> (Vec<u32>, Vec<Fragment>) {
    let fur = &scene.fur;
    // Where each band's fragments start in the frame's list.
    let mut band_start = Vec::with_capacity(outputs.len() + 1);
    band_start.push(0usize);
    for (_, pending, _) in outputs {
        band_start.push(band_start[band_start.len() - 1] + pending.len());
    }
    // Where each pixel's start: each band's running sum from where the band
    // starts, all bands at once (serially, one core would wait on the other).
    let mut first = super::par_filled(0u32, (rays.width * rays.height) as usize + 1);
    first[1..]
        .par_chunks_mut((super::BAND_ROWS * rays.width) as usize)
        .zip(outputs)
        .zip(&band_start)
        .for_each(|((starts, (counts, _, _)), &band_start)| {
            let mut next = band_start as u32;
            for (start, count) in starts.iter_mut().zip(counts) {
                next += count;
                *start = next;
            }
        });
    // Each fragment is built in its place in the frame, in parallel: the list is
    // tens of megabytes, too much for one core to fill while the other waits.
    let total = band_start[outputs.len()];
    let mut fragments = spare;
    fragments.clear();
    // Each run of fragments a thread takes is consecutive, so it keeps the band
    // of its last fragment (`map_init`) and looks a band up only on leaving it.
    let band_of = |j: usize| band_start.partition_point(|&start| start <= j) - 1;
    fragments.par_extend((0..total).into_par_iter().with_min_len(4096).map_init(
        || (0, 0..0),
        |(band, held), j| {
            if !held.contains(&j) {
                *band = band_of(j);
                *held = band_start[*band]..band_start[*band + 1];
            }
            let p = outputs[*band].1[j - held.start];
            if p.strand != u32::MAX {
                return hair_fragment(scene, rays, p);
            }
            let (dir, hit) = &skin.centre[p.point as usize];
            match hit {
                Some(hit) => Fragment {
                    kind: FragmentKind::Skin,
                    weight: p.weight,
                    surface: accel.surface(hit, rays.origin, *dir, fur, scene.skin.as_ref()),
                },
                None => Fragment::background(p.weight, *dir),
            }
        },
    ));
    (first, fragments)
}

/// The fragment a candidate becomes: the point on the strand's camera-facing side
/// nearest the pixel centre, facing the camera (as cache nodes are gathered).
fn hair_fragment(scene: &Scene, rays: &CameraRays, p: Pending) -> Fragment {
    let Pending {
        weight,
        s,
        point,
        strand,
    } = p;
    let fur = &scene.fur;
    let i = point as usize;
    let (a, b) = (fur.points[i], fur.points[i + 1]);
    let tangent = (b - a).try_normalize().unwrap_or(Vec3::Y);
    let axis_point = a.lerp(b, s);
    let radius = fur.radii[i] + s * (fur.radii[i + 1] - fur.radii[i]);
    let to_eye = rays.origin - axis_point;
    let normal = (to_eye - tangent * to_eye.dot(tangent))
        .try_normalize()
        .unwrap_or_else(|| tangent.any_orthonormal_vector());
    Fragment {
        kind: FragmentKind::Strand,
        weight,
        surface: SurfaceHit {
            position: axis_point + normal * radius,
            normal,
            tangent,
            strand,
            strand_t: fur.arc_t[i] + s * (fur.arc_t[i + 1] - fur.arc_t[i]),
            radius,
        },
    }
}

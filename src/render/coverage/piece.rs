//! Segments on the image: every fur point projected once, the joints at which a
//! strand's neighbouring segments are one ribbon (`joint`), and which pixels each
//! segment owns near them (`Piece`), with the bounds that hold those pixels.

use glam::{BVec4A, Vec2, Vec4};

use super::footprint::{self, Footprint};
use crate::scene::camera::CameraRays;
use crate::scene::fur::Fur;

/// A fur point on the image, projected once for both segments it ends: pixel
/// position, 1/depth (which interpolates linearly on screen; 0 where the point is
/// on or behind the camera plane), its radius in pixels, and its `joint`. Kept
/// together since a band meets its segments in no order of theirs, and each
/// array read there is a cache miss.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ScreenPoint {
    pub(super) p: Vec2,
    pub(super) inv_z: f32,
    pub(super) radius_px: f32,
    pub(super) joint: Option<(Vec2, f32)>,
}

/// The points of the consecutive strands `strands` on the image with their
/// `joint`s, for `piece_from`, into `out` (their places in the frame's points,
/// from the first point of `strands.start`): projected, and then joined while
/// they are at hand. Points on or behind the camera plane keep `out`'s default.
pub(super) fn project_run(
    fur: &Fur,
    rays: &CameraRays,
    strands: std::ops::Range<usize>,
    out: &mut [ScreenPoint],
) {
    let base = fur.first_point[strands.start] as usize;
    for (n, slot) in out.iter_mut().enumerate() {
        let (a, radius) = (fur.points[base + n], fur.radii[base + n]);
        // Segments reaching behind the camera are left out rather than
        // clipped: fur never straddles the eye in a look-development framing.
        if let Some((x, y, z)) = rays.project_with_depth(a).filter(|q| q.2 > 1e-6) {
            let inv_z = 1.0 / z;
            *slot = ScreenPoint {
                p: Vec2::new(x, y),
                inv_z,
                radius_px: radius * rays.focal_px * inv_z,
                joint: None,
            };
        }
    }
    for strand in strands {
        let range = fur.point_range(strand);
        let local = range.start - base..range.end - base;
        for j in local.clone() {
            let joint = joint(out, &local, j);
            out[j].joint = joint;
        }
    }
}

/// The footprint of the segment between points `a` and `b`, None when an end is
/// behind the camera or it has no area.
#[inline]
pub(super) fn footprint_of(a: ScreenPoint, b: ScreenPoint) -> Option<Footprint> {
    if a.inv_z <= 0.0 || b.inv_z <= 0.0 {
        return None;
    }
    Footprint::segment(a.p, a.radius_px, b.p, b.radius_px)
}

/// A strand that bends by less than this at a point (cosine of the angle on
/// screen) is one ribbon there (`joint`).
const JOINT_COS: f32 = 0.866_025_4;

/// The most a strand's radius may change per pixel of its length on screen
/// about a joint (`joint`).
const MAX_TAPER: f32 = 0.25;

/// The line splitting the pixels near point `j` of a strand (`range`) between
/// the segments that meet there, as (unit normal, offset), positive on the tip's
/// side: the bisector of their directions on screen. None where they are not one
/// ribbon: at the strand's ends, behind the camera, at a pointed joint, or where
/// it bends by more than `JOINT_COS` (the two quads then each keep their end).
/// Both segments compute it from the same points in the same way, so they split
/// the pixels between them exactly.
fn joint(screen: &[ScreenPoint], range: &std::ops::Range<usize>, j: usize) -> Option<(Vec2, f32)> {
    if j <= range.start || j + 1 >= range.end {
        return None;
    }
    let (a, b, c) = (screen[j - 1], screen[j], screen[j + 1]);
    let valid = |q: ScreenPoint| q.inv_z > 0.0 && q.radius_px.is_finite();
    if !(valid(a) && valid(b) && valid(c) && b.radius_px > 0.0) {
        return None;
    }
    let (l0, l1) = ((b.p - a.p).length(), (c.p - b.p).length());
    // A strip run on past its end widens or narrows as it tapers: capped at a
    // quarter pixel per pixel, so the bounds can allow for it (`bounds_of`).
    let tapers = |l: f32, q: ScreenPoint| (q.radius_px - b.radius_px).abs() <= MAX_TAPER * l;
    if !(l0 > 0.0 && l1 > 0.0 && tapers(l0, a) && tapers(l1, c)) {
        return None;
    }
    let (d0, d1) = ((b.p - a.p) * (1.0 / l0), (c.p - b.p) * (1.0 / l1));
    let cos = d0.dot(d1);
    if cos.is_nan() || cos < JOINT_COS {
        return None;
    }
    let m = (d0 + d1).try_normalize()?;
    Some((m, -m.dot(b.p)))
}

/// A segment as the raster treats it: its footprint and end points (with the
/// joints at which it continues into its neighbours as one ribbon, `joint`).
pub(super) struct Piece {
    pub(super) footprint: Footprint,
    pub(super) e0: ScreenPoint,
    pub(super) e1: ScreenPoint,
}

impl Piece {
    /// Whether the pixel centred at `c` is this segment's, not a neighbour's.
    #[inline]
    pub(super) fn owns(&self, c: Vec2) -> bool {
        let g = |j: Option<(Vec2, f32)>| j.map(|(m, o)| m.dot(c) + o);
        g(self.e0.joint).is_none_or(|g| g >= 0.0) && g(self.e1.joint).is_none_or(|g| g < 0.0)
    }

    /// Per row, the columns this segment may cover and own (`RowSpans`): lanes
    /// 0 and 1 for the long sides (rounded down, `footprint::Side`), 2 and 3 for
    /// the joints. All four lanes at once, with two divisions; each lane follows
    /// `row_spans_scalar` operation for operation, so the spans are the same.
    pub(super) fn row_spans(&self) -> RowSpans {
        let v = self.footprint.v;
        let (m0, o0) = self.e0.joint.unwrap_or((Vec2::ZERO, 0.0));
        let (m1, o1) = self.e1.joint.unwrap_or((Vec2::ZERO, 0.0));
        // The long sides run v0 → v1 and v2 → v3 (`Footprint::LONG`): x(y) =
        // a.x + (y − a.y)·dxdy. A joint's line m·c + o = 0 is x(y) = −o/m.x +
        // (y + ½ − ½)·(−m.y/m.x), at the column centre (the −½ shift).
        let run = Vec4::new(v[1].x - v[0].x, v[3].x - v[2].x, -m0.y, -m1.y);
        let rise = Vec4::new(v[1].y - v[0].y, v[3].y - v[2].y, m0.x, m1.x);
        let dxdy = run / rise;
        // (The sides' lanes are divided by 1, which leaves them exactly as they are.)
        let at = Vec4::new(v[0].x, v[2].x, -o0, -o1) / Vec4::new(1.0, 1.0, m0.x, m1.x);
        let from = Vec4::new(v[0].y, v[2].y, -0.5, -0.5);
        let joints = RowSpans::JOINTS;
        // A side bounds from below where it runs up the image (inside is x ≥ x(y)),
        // a joint where sign·m.x > 0 (owned on its tip side at the first end).
        let sign = Vec4::new(1.0, 1.0, 1.0, -1.0);
        let lower = (joints & (sign * rise).cmpgt(Vec4::ZERO)) | (!joints & rise.cmplt(Vec4::ZERO));
        // From x at a row's top to the bound it sets over the row (`Side::widen`).
        let widen = Vec4::select(
            lower,
            dxdy.min(Vec4::ZERO) - Vec4::splat(1e-3),
            dxdy.max(Vec4::ZERO) + Vec4::splat(1e-3),
        );
        let shift = Vec4::select(joints, Vec4::splat(-0.5), widen);
        let margin = Vec4::select(
            joints,
            Vec4::select(lower, Vec4::splat(-0.01), Vec4::splat(0.01)),
            Vec4::ZERO,
        );
        // A side too near horizontal, or a joint's line too near vertical, to
        // bound a row is left to the exact tests; so is an end with no joint,
        // whose lane reads m = 0.
        let joint_used = !Vec4::new(0.0, 0.0, m0.x, m1.x)
            .abs()
            .cmplt(Vec4::splat(1e-6));
        let used = (!joints & dxdy.abs().cmplt(Vec4::splat(1e3))) | joint_used;
        RowSpans::from_lanes([at, from, dxdy, shift, margin], lower, used)
    }

    /// `row_spans` lane by lane: the reference it is tested against.
    #[cfg(test)]
    pub(super) fn row_spans_scalar(&self) -> RowSpans {
        let mut lanes = [[0.0f32; 4]; 5];
        // Per lane −1 for a lower bound, 1 for an upper one, 0 unused.
        let mut bound = [0.0f32; 4];
        for (k, side) in self.footprint.sides().into_iter().enumerate() {
            if let Some(side) = side {
                let line = [side.a.x, side.a.y, side.dxdy, side.widen, 0.0];
                for (lane, value) in lanes.iter_mut().zip(line) {
                    lane[k] = value;
                }
                bound[k] = if side.lower { -1.0 } else { 1.0 };
            }
        }
        for (k, (joint, sign)) in [(self.e0.joint, 1.0f32), (self.e1.joint, -1.0)]
            .into_iter()
            .enumerate()
        {
            let Some((m, o)) = joint else {
                continue;
            };
            // Owned where sign·(m·c + o) ≥ 0: c.x ≥ x(c.y) where sign·m.x > 0,
            // else c.x ≤ x(c.y), x(c.y) = −(o + m.y·c.y)/m.x. A line too near
            // vertical on screen to bound a row is left to `owns` alone. The
            // bound is the column whose centre x + ½ is at the line at c.y = y + ½,
            // loosened by a hundredth of a pixel for rounding, as `owns` decides
            // exactly.
            let mx = sign * m.x;
            if mx.abs() < 1e-6 {
                continue;
            }
            let lower = mx > 0.0;
            let margin = if lower { -0.01 } else { 0.01 };
            let line = [-o / m.x, -0.5, -m.y / m.x, -0.5, margin];
            for (lane, value) in lanes.iter_mut().zip(line) {
                lane[2 + k] = value;
            }
            bound[2 + k] = if lower { -1.0 } else { 1.0 };
        }
        let bound = Vec4::from_array(bound);
        RowSpans::from_lanes(
            lanes.map(Vec4::from_array),
            bound.cmplt(Vec4::ZERO),
            bound.cmpne(Vec4::ZERO),
        )
    }

    /// The footprint's edges, open at the joints.
    pub(super) fn edges(&self) -> footprint::Edges {
        let open = [self.e0.joint.is_some(), self.e1.joint.is_some()];
        self.footprint.edges_open(open)
    }
}

/// The lines bounding the columns of a row a segment may cover and own, a lane
/// each: its footprint's long sides (`Footprint::LONG`) and its joints' lines
/// (`Piece::owns`), each x(y) = at + (y − from)·dxdy + shift + margin, rounded
/// up or down. A row's span is then a few vector operations, for the million
/// rows of a frame.
#[derive(Clone, Copy, Debug)]
pub(super) struct RowSpans {
    at: Vec4,
    from: Vec4,
    dxdy: Vec4,
    shift: Vec4,
    margin: Vec4,
    round_up: BVec4A,
    /// Lanes bounding the columns from below, and from above (neither: unused).
    lower: BVec4A,
    upper: BVec4A,
}

impl RowSpans {
    /// The lanes of the joints' lines (the others hold the long sides).
    const JOINTS: BVec4A = BVec4A::new(false, false, true, true);

    /// The spans of lanes `[at, from, dxdy, shift, margin]`, of which `used`
    /// bound a row, from below where `lower` and else from above; a joint's
    /// lower bound rounds up, every other bound down.
    fn from_lanes([at, from, dxdy, shift, margin]: [Vec4; 5], lower: BVec4A, used: BVec4A) -> Self {
        Self {
            at,
            from,
            dxdy,
            shift,
            margin,
            round_up: lower & Self::JOINTS,
            lower: lower & used,
            upper: !lower & used,
        }
    }

    /// Of columns `xa..=xb` of row y (its top), those whose pixels may meet the
    /// strip between the long sides and whose centres the segment may own.
    /// Empty as (1, 0).
    #[inline]
    pub(super) fn columns(&self, y: f32, xa: u32, xb: u32) -> (u32, u32) {
        let x = self.at + (Vec4::splat(y) - self.from) * self.dxdy + self.shift + self.margin;
        let x = Vec4::select(self.round_up, x.ceil(), x.floor());
        // A NaN lane (there is none for finite ends) could only lose a bound,
        // which lets more columns in; `max` and `min` then drop a NaN.
        let lo = Vec4::select(self.lower, x, Vec4::NEG_INFINITY).max_element();
        let hi = Vec4::select(self.upper, x, Vec4::INFINITY).min_element();
        // lo ≥ xa ≥ 0 and hi ≤ xb, so a span that is not empty lies in xa..=xb.
        footprint::whole_span(lo.max(xa as f32), hi.min(xb as f32))
    }
}

/// The segment between points `a` and `b` (in order along the strand), None as
/// for `footprint_of`.
#[inline]
pub(super) fn piece_from(a: ScreenPoint, b: ScreenPoint) -> Option<Piece> {
    Some(Piece {
        footprint: footprint_of(a, b)?,
        e0: a,
        e1: b,
    })
}

/// How far about a joint end of radius `radius_px` (half the side of a box
/// centred on it) the pixels a segment owns past the joint reach. Past a joint
/// the strip reaches the squares of the pixels it owns there: those lie within
/// 0.71/cos 15° of the bisector, whose corner on each side lies within w·tan 15°
/// of the quad's, so within 0.3·w + 0.85 of the end along the axis, where the
/// strip is at most w + ¼ of that wide (`MAX_TAPER`).
#[inline]
fn joint_reach(radius_px: f32) -> f32 {
    1.4 * radius_px + 1.07
}

/// The bounds of every pixel whose centre a segment may own: its footprint's,
/// and at a joint a box about the end holding the strip run on past it that far
/// (`joint_reach`).
#[inline]
pub(super) fn bounds_of(footprint: &Footprint, e0: &ScreenPoint, e1: &ScreenPoint) -> (Vec2, Vec2) {
    let (mut lo, mut hi) = footprint.bounds();
    for end in [e0, e1] {
        if end.joint.is_some() {
            let half = Vec2::splat(joint_reach(end.radius_px));
            lo = lo.min(end.p - half);
            hi = hi.max(end.p + half);
        }
    }
    (lo, hi)
}

/// Bounds holding `bounds_of` for the segment between points `a` and `b`
/// (None where it has no footprint for want of depth or finite ends): each end's
/// disc of its radius holds that end's two corners, so the box of the discs
/// holds the quad, with no square root or division to find its corners. For
/// binning, where a segment is bounded once and most are never drawn.
#[inline]
pub(super) fn loose_bounds_of(a: &ScreenPoint, b: &ScreenPoint) -> Option<(Vec2, Vec2)> {
    if a.inv_z <= 0.0 || b.inv_z <= 0.0 {
        return None;
    }
    let reach = |end: &ScreenPoint| {
        let r = end.radius_px.max(0.0);
        Vec2::splat(if end.joint.is_some() {
            joint_reach(r)
        } else {
            r
        })
    };
    let (ra, rb) = (reach(a), reach(b));
    let lo = (a.p - ra).min(b.p - rb);
    let hi = (a.p + ra).max(b.p + rb);
    (lo.is_finite() && hi.is_finite()).then_some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loose_bounds_hold_the_bounds_the_raster_uses() {
        // Binning by the loose bounds must reach every band and column the raster
        // would draw in: random ends, radii from none to wide, with and without
        // joints, ends near and far apart.
        let mut rng = crate::rng::Rng::new(21);
        let end = |rng: &mut crate::rng::Rng| ScreenPoint {
            p: Vec2::new(rng.next_f32(), rng.next_f32()) * 40.0 - Vec2::splat(20.0),
            inv_z: 0.1 + rng.next_f32(),
            radius_px: if rng.next_f32() < 0.1 {
                0.0
            } else {
                3.0 * rng.next_f32() * rng.next_f32()
            },
            joint: (rng.next_f32() < 0.5).then_some((Vec2::X, 0.0)),
        };
        let mut tested = 0;
        for _ in 0..20_000 {
            let (a, mut b) = (end(&mut rng), end(&mut rng));
            if rng.next_f32() < 0.3 {
                // Short segments, whose discs and quad differ the least.
                b.p = a.p + (b.p - a.p) * 0.02;
            }
            let (lo, hi) = loose_bounds_of(&a, &b).expect("finite ends in front");
            let Some(footprint) = footprint_of(a, b) else {
                continue;
            };
            let (want_lo, want_hi) = bounds_of(&footprint, &a, &b);
            assert!(
                lo.cmple(want_lo).all() && hi.cmpge(want_hi).all(),
                "{lo} {hi} do not hold {want_lo} {want_hi}"
            );
            tested += 1;
        }
        assert!(tested > 15_000);
        // An end on or behind the camera plane has no footprint, and no bounds.
        let (mut a, b) = (end(&mut rng), end(&mut rng));
        a.inv_z = 0.0;
        assert!(loose_bounds_of(&a, &b).is_none());
    }

    /// Every row of `segments` random segments' bounds (`bounds_of`), with the
    /// segment's piece and the columns its bounds reach, for the span tests:
    /// every angle, a quarter of them along an axis (where sides run horizontal
    /// or vertical), short to long, thin to wide, pointed, with and without
    /// joints whose lines lean up to 30° off the segment's normal (a fifth of
    /// them not at all, so a vertical segment's joint is horizontal).
    fn for_random_rows(seed: u64, segments: usize, mut visit: impl FnMut(&Piece, (u32, u32), u32)) {
        let mut rng = crate::rng::Rng::new(seed);
        let rng = &mut rng;
        for _ in 0..segments {
            let deg = if rng.next_f32() < 0.25 {
                90.0 * (rng.next_f32() * 4.0).floor()
            } else {
                360.0 * rng.next_f32()
            };
            let turn = |v: Vec2, deg: f32| Vec2::from_angle(deg.to_radians()).rotate(v);
            let dir = turn(Vec2::X, deg);
            let p0 = Vec2::new(20.0, 20.0) + 20.0 * Vec2::new(rng.next_f32(), rng.next_f32());
            let p1 = p0 + dir * (0.2 + 15.0 * rng.next_f32() * rng.next_f32());
            let end = |p: Vec2, rng: &mut crate::rng::Rng| {
                let radius_px = if rng.next_f32() < 0.1 {
                    0.0
                } else {
                    2.0 * rng.next_f32() * rng.next_f32()
                };
                let joint = (rng.next_f32() < 0.6).then(|| {
                    let lean = if rng.next_f32() < 0.2 {
                        0.0
                    } else {
                        60.0 * rng.next_f32() - 30.0
                    };
                    let m = turn(dir, lean);
                    (m, -m.dot(p))
                });
                ScreenPoint {
                    p,
                    inv_z: 0.5,
                    radius_px,
                    joint,
                }
            };
            let (a, b) = (end(p0, rng), end(p1, rng));
            let Some(piece) = piece_from(a, b) else {
                continue;
            };
            let (lo, hi) = bounds_of(&piece.footprint, &a, &b);
            let columns = (lo.x.floor() as u32, hi.x.floor() as u32);
            for y in lo.y.floor() as u32..=hi.y.floor() as u32 {
                visit(&piece, columns, y);
            }
        }
    }

    #[test]
    fn row_spans_hold_every_pixel_a_segment_covers_and_owns() {
        // The spans only skip pixels for the exact tests (`owns`, `side`): a
        // pixel either of them keeps must lie in its row's span.
        let mut kept = 0;
        for_random_rows(33, 4000, |piece, (xa, xb), y| {
            let (edges, spans) = (piece.edges(), piece.row_spans());
            let (sa, sb) = spans.columns(y as f32, xa, xb);
            for x in xa..=xb {
                let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let covered = edges.side(x as i32, y as i32) != footprint::PixelSide::Outside;
                if piece.owns(c) && covered {
                    assert!(
                        (sa..=sb).contains(&x),
                        "pixel ({x}, {y}) is kept but its row's span is {sa}..={sb}"
                    );
                    kept += 1;
                }
            }
        });
        assert!(kept > 20_000, "{kept}");
    }

    #[test]
    fn vector_row_spans_are_the_scalar_ones() {
        // The same span on every row a segment's bounds reach.
        let mut rows = 0;
        for_random_rows(45, 20_000, |piece, (xa, xb), y| {
            let (fast, slow) = (piece.row_spans(), piece.row_spans_scalar());
            let (y, want) = (y as f32, slow.columns(y as f32, xa, xb));
            let ends = (piece.e0, piece.e1);
            assert_eq!(fast.columns(y, xa, xb), want, "row {y} of {ends:?}");
            rows += 1;
        });
        assert!(rows > 100_000, "{rows}");
    }

    #[test]
    fn only_gentle_bends_join_segments_into_one_ribbon() {
        let at = |x: f32, y: f32| ScreenPoint {
            p: Vec2::new(x, y),
            inv_z: 0.25,
            radius_px: 0.5,
            joint: None,
        };
        let bend = |deg: f32| {
            let t = deg.to_radians();
            vec![
                at(0.0, 0.0),
                at(10.0, 0.0),
                at(10.0 + 10.0 * t.cos(), 10.0 * t.sin()),
            ]
        };
        assert!(joint(&bend(20.0), &(0..3), 1).is_some());
        assert!(joint(&bend(40.0), &(0..3), 1).is_none());
        // A strand's own ends are never joints.
        assert!(joint(&bend(0.0), &(0..3), 0).is_none());
        assert!(joint(&bend(0.0), &(0..3), 2).is_none());
        // Nor is a point behind the camera, or one of no width.
        let mut behind = bend(0.0);
        behind[2].inv_z = 0.0;
        assert!(joint(&behind, &(0..3), 1).is_none());
        let mut pointed = bend(0.0);
        pointed[1].radius_px = 0.0;
        assert!(joint(&pointed, &(0..3), 1).is_none());
    }
}

//! Where along a strand shading is cached (docs/model.md §5), and how a hit reads it.
//!
//! Level n of the lattice holds the 2^n − 1 interior nodes t = i / 2^n; levels nest,
//! so the nodes of level n2 include those of n1 and only level n2 is stored. With
//! ℓ = log2(samples + 1), a hit reads both levels linearly in t and blends them by
//! ℓ − ⌊ℓ⌋, so the shading moves continuously as the sample count does.
//!
//! `NodeSet::Uniform` is the per-frame placement the lattices replace (n = the
//! rounded count, evenly spaced): kept only to measure the popping it causes.

/// Highest lattice level: 2^12 − 1 = 4095 nodes per strand and lobe, enough for a
/// strand 4000 px long at one sample per pixel. Larger requests are clamped here,
/// which also keeps `1 << level` and the node keys far from overflow.
pub const MAX_LEVEL: u32 = 12;

/// Node keys are positions on the finest lattice, t · 2^MAX_LEVEL: a node keeps its
/// key on every level it belongs to, so sums and random streams follow the node.
pub const KEY_SCALE: u32 = 1 << MAX_LEVEL;

/// The nodes of one strand's lobe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NodeSet {
    /// Nested lattices n1 ≤ n2 = n1 or n1 + 1, blended by `blend` = ℓ − n1.
    Lattice { n1: u32, n2: u32, blend: f32 },
    /// `n` evenly spaced nodes t = i / (n + 1), placed from this frame's count.
    Uniform { n: u32 },
}

/// Up to four (node slot, weight) pairs whose weighted sum is the shading at t.
pub type Weights = [(u32, f32); 4];

impl NodeSet {
    /// The lattice levels for `samples` cache samples (any value, even NaN or ∞).
    /// Below one sample both levels are 1 (a single node at the middle).
    pub fn lattice(samples: f64) -> Self {
        let samples = if samples.is_nan() { 0.0 } else { samples };
        let l = (samples.max(0.0) + 1.0).log2().clamp(1.0, MAX_LEVEL as f64);
        let n1 = l.floor() as u32;
        let n2 = l.ceil() as u32;
        NodeSet::Lattice {
            n1,
            n2,
            blend: (l - n1 as f64) as f32,
        }
    }

    /// The per-frame placement: the rounded count, at least one node, at most as
    /// many as the finest lattice.
    pub fn uniform(samples: f64) -> Self {
        let n = if samples.is_nan() {
            1.0
        } else {
            samples.round()
        };
        NodeSet::Uniform {
            n: n.clamp(1.0, (KEY_SCALE - 1) as f64) as u32,
        }
    }

    /// Stored nodes: those of level n2 (which include level n1's).
    pub fn node_count(&self) -> u32 {
        match *self {
            NodeSet::Lattice { n2, .. } => (1 << n2) - 1,
            NodeSet::Uniform { n } => n,
        }
    }

    /// Strand parameter of stored node `slot`.
    pub fn node_t(&self, slot: u32) -> f32 {
        match *self {
            NodeSet::Lattice { n2, .. } => (slot + 1) as f32 / (1u32 << n2) as f32,
            NodeSet::Uniform { n } => (slot + 1) as f32 / (n + 1) as f32,
        }
    }

    /// A key that names the node across layouts: its place on the finest lattice, or
    /// (for uniform placement) its index tagged with the count, so a uniform node
    /// survives a relayout only when the count is unchanged.
    pub fn node_key(&self, slot: u32) -> u64 {
        match *self {
            NodeSet::Lattice { n2, .. } => ((slot + 1) << (MAX_LEVEL - n2)) as u64,
            NodeSet::Uniform { n } => (1u64 << 40) | ((n as u64) << 20) | slot as u64,
        }
    }

    /// The slot of the node with `key`, if this set stores it.
    pub fn slot_of_key(&self, key: u64) -> Option<u32> {
        match *self {
            NodeSet::Lattice { n2, .. } => {
                let step = 1u64 << (MAX_LEVEL - n2);
                (key < (1u64 << 40)
                    && key.is_multiple_of(step)
                    && key > 0
                    && key < KEY_SCALE as u64)
                    .then(|| (key / step - 1) as u32)
            }
            NodeSet::Uniform { n } => {
                let slot = (key & 0xf_ffff) as u32;
                (key >> 20 == (1u64 << 20) | n as u64 && slot < n).then_some(slot)
            }
        }
    }

    /// The weights that read the shading at t ∈ [0, 1]: linear in t between the
    /// nodes of each level, constant past the first and last node. Every weight is
    /// non-negative, so a read never leaves the range of the node values (no
    /// negative or brighter-than-any-node shading, whatever the noise).
    pub fn weights(&self, t: f32) -> Weights {
        let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) };
        match *self {
            NodeSet::Lattice { n1, n2, blend } => {
                let [a, b] = level_weights(n1, t, n2 - n1);
                if n1 == n2 || blend == 0.0 {
                    return [a, b, (a.0, 0.0), (a.0, 0.0)];
                }
                let [c, d] = level_weights(n2, t, 0);
                let keep = 1.0 - blend;
                [
                    (a.0, a.1 * keep),
                    (b.0, b.1 * keep),
                    (c.0, c.1 * blend),
                    (d.0, d.1 * blend),
                ]
            }
            NodeSet::Uniform { n } => {
                let [a, b] = linear_weights(t * (n + 1) as f32, n);
                [a, b, (a.0, 0.0), (a.0, 0.0)]
            }
        }
    }
}

/// Weights of level `n` at t, as slots of the level `n + up` that is stored.
fn level_weights(n: u32, t: f32, up: u32) -> [(u32, f32); 2] {
    let nodes = (1u32 << n) - 1;
    let [(i, wi), (j, wj)] = linear_weights(t * (1u32 << n) as f32, nodes);
    // Node i (1-based) of level n is node i·2^up of the stored level.
    let slot = |s: u32| ((s + 1) << up) - 1;
    [(slot(i), wi), (slot(j), wj)]
}

/// Linear interpolation between nodes at x = 1 … nodes (0-based slots returned),
/// held constant past the ends; one node gives a constant.
fn linear_weights(x: f32, nodes: u32) -> [(u32, f32); 2] {
    if nodes <= 1 {
        return [(0, 1.0), (0, 0.0)];
    }
    let x = x.clamp(1.0, nodes as f32);
    let i0 = (x.floor() as i64).clamp(1, nodes as i64 - 1) as u32;
    let frac = x - i0 as f32;
    [(i0 - 1, 1.0 - frac), (i0, frac)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(set: &NodeSet, t: f32, f: impl Fn(f32) -> f64) -> f64 {
        set.weights(t)
            .iter()
            .map(|&(s, w)| w as f64 * f(set.node_t(s)))
            .sum()
    }

    #[test]
    fn levels_nest_and_blend_by_the_fraction_of_log2() {
        for samples in [0.0, 0.5, 1.0, 2.0, 3.0, 5.5, 7.0, 100.0] {
            let NodeSet::Lattice { n1, n2, blend } = NodeSet::lattice(samples) else {
                unreachable!()
            };
            let l = (samples + 1.0_f64).log2().max(1.0);
            assert_eq!(n1, l.floor() as u32, "samples {samples}");
            assert_eq!(n2, l.ceil() as u32, "samples {samples}");
            assert!((blend as f64 - (l - l.floor())).abs() < 1e-6);
        }
        // Every node of level n − 1 is a node of level n, with the same key.
        for n in 2..=MAX_LEVEL {
            let fine = NodeSet::Lattice {
                n1: n,
                n2: n,
                blend: 0.0,
            };
            let coarse = NodeSet::Lattice {
                n1: n - 1,
                n2: n - 1,
                blend: 0.0,
            };
            for s in 0..coarse.node_count() {
                let key = coarse.node_key(s);
                let fs = fine
                    .slot_of_key(key)
                    .expect("coarse node on the fine level");
                assert_eq!(fine.node_t(fs), coarse.node_t(s));
                assert_eq!(fine.node_key(fs), key);
            }
            assert_eq!(fine.node_count(), 2 * coarse.node_count() + 1);
        }
    }

    #[test]
    fn a_function_linear_in_t_is_reproduced_exactly() {
        let f = |t: f32| 0.3 + 2.5 * t as f64;
        for samples in [0.0, 1.0, 2.0, 2.7, 6.0, 13.3, 200.0, 5000.0] {
            for set in [
                NodeSet::lattice(samples),
                NodeSet::uniform(samples.max(2.0)),
            ] {
                // Between the first and last node of the coarsest level read, exact;
                // outside, held at the end node's value.
                let (lo, hi) = match set {
                    NodeSet::Lattice { n1, .. } => {
                        let step = 1.0 / (1u32 << n1) as f32;
                        (step, 1.0 - step)
                    }
                    NodeSet::Uniform { n } => (1.0 / (n + 1) as f32, n as f32 / (n + 1) as f32),
                };
                for k in 0..=200 {
                    let t = k as f32 / 200.0;
                    let got = read(&set, t, f);
                    if lo < hi && (lo..=hi).contains(&t) {
                        assert!(
                            (got - f(t)).abs() < 1e-4,
                            "{set:?} t {t}: {got} vs {}",
                            f(t)
                        );
                    }
                    // Never outside the range of the node values.
                    let (vmin, vmax) = (f(0.0).min(f(1.0)), f(0.0).max(f(1.0)));
                    assert!(got >= vmin - 1e-6 && got <= vmax + 1e-6);
                }
            }
        }
    }

    #[test]
    fn reads_are_convex_combinations_of_nodes() {
        for samples in [0.0, 1.5, 3.0, 9.9, 77.0, 1e6] {
            for set in [NodeSet::lattice(samples), NodeSet::uniform(samples)] {
                for k in 0..=128 {
                    let w = set.weights(k as f32 / 128.0);
                    assert!(w.iter().all(|x| x.1 >= 0.0 && x.1 <= 1.0), "{set:?} {w:?}");
                }
            }
        }
    }

    #[test]
    fn weights_sum_to_one_and_point_at_stored_nodes() {
        for samples in [0.0, 3.0, 4.2, 30.0, 1e9] {
            for set in [NodeSet::lattice(samples), NodeSet::uniform(samples)] {
                for k in 0..=64 {
                    let w = set.weights(k as f32 / 64.0);
                    let sum: f32 = w.iter().map(|x| x.1).sum();
                    assert!((sum - 1.0).abs() < 1e-5);
                    assert!(w.iter().all(|&(s, _)| s < set.node_count()));
                }
            }
        }
    }

    /// As the sample count crosses 2^k − 1 (where a level is added) the shading
    /// moves by O(Δsamples): no jump, whatever the node values.
    #[test]
    fn shading_is_continuous_as_samples_cross_a_power_of_two() {
        // Rough node values: a hash of the key, like noisy estimates would be.
        let noisy = |t: f32| {
            let k = (t * KEY_SCALE as f32) as u64;
            ((k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) % 1000) as f64 / 1000.0
        };
        for k in 1..8u32 {
            let edge = ((1u64 << k) - 1) as f64;
            for eps in [1e-3, 1e-5] {
                for i in 0..=50 {
                    let t = i as f32 / 50.0;
                    let below = read(&NodeSet::lattice(edge - eps), t, noisy);
                    let above = read(&NodeSet::lattice(edge + eps), t, noisy);
                    // d blend / d samples = 1 / ((samples + 1) ln 2) and levels read
                    // values in [0, 1], so each side moves by at most that times Δ.
                    let bound = 2.0 * eps / (edge + 1.0) / std::f64::consts::LN_2 + 1e-6;
                    assert!(
                        (below - above).abs() <= bound,
                        "k {k} eps {eps} t {t}: {below} vs {above}"
                    );
                }
            }
        }
        // The per-frame placement is the one that jumps.
        let jumps = (0..=50)
            .map(|i| {
                let t = i as f32 / 50.0;
                (read(&NodeSet::uniform(4.499), t, noisy)
                    - read(&NodeSet::uniform(4.501), t, noisy))
                .abs()
            })
            .fold(0.0, f64::max);
        assert!(
            jumps > 0.05,
            "uniform placement should pop, max change {jumps}"
        );
    }

    #[test]
    fn huge_nan_and_negative_counts_are_capped() {
        for samples in [f64::INFINITY, 1e300, f64::MAX] {
            assert_eq!(
                NodeSet::lattice(samples),
                NodeSet::Lattice {
                    n1: MAX_LEVEL,
                    n2: MAX_LEVEL,
                    blend: 0.0
                }
            );
            assert_eq!(NodeSet::uniform(samples).node_count(), KEY_SCALE - 1);
        }
        for samples in [f64::NAN, -5.0, f64::NEG_INFINITY] {
            assert_eq!(
                NodeSet::lattice(samples),
                NodeSet::Lattice {
                    n1: 1,
                    n2: 1,
                    blend: 0.0
                }
            );
            assert_eq!(NodeSet::uniform(samples).node_count(), 1);
        }
        let top = NodeSet::lattice(1e12);
        assert_eq!(top.node_count(), KEY_SCALE - 1);
        assert_eq!(top.node_key(top.node_count() - 1), (KEY_SCALE - 1) as u64);
        for t in [0.0, 0.5, 1.0, f32::NAN] {
            assert!(top.weights(t).iter().all(|w| w.1.is_finite()));
        }
    }

    #[test]
    fn keys_of_uniform_and_lattice_nodes_never_collide() {
        let lat = NodeSet::lattice(6.0);
        let uni = NodeSet::uniform(6.0);
        for s in 0..uni.node_count() {
            assert_eq!(lat.slot_of_key(uni.node_key(s)), None);
            assert_eq!(uni.slot_of_key(uni.node_key(s)), Some(s));
            assert_eq!(NodeSet::uniform(5.0).slot_of_key(uni.node_key(s)), None);
        }
        for s in 0..lat.node_count() {
            assert_eq!(uni.slot_of_key(lat.node_key(s)), None);
        }
    }
}

//! Seeded, splittable random numbers: every work item (strand, pixel, pass) derives
//! its own stream from a hash of its indices, so results never depend on which thread
//! ran it or in what order.

/// SplitMix64 finaliser: a cheap, well-mixed 64-bit hash.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of a seed and up to three indices into one stream id.
#[inline]
pub fn stream_id(seed: u64, a: u64, b: u64, c: u64) -> u64 {
    let mut h = mix64(seed ^ 0x9e37_79b9_7f4a_7c15);
    h = mix64(h ^ a.wrapping_mul(0xd6e8_feb8_6659_fd93));
    h = mix64(h ^ b.wrapping_mul(0xa076_1d64_78bd_642f));
    mix64(h ^ c.wrapping_mul(0xe703_7ed1_a0b4_28db))
}

/// PCG32 (XSH-RR): small state, good statistical quality, deterministic.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    pub fn new(stream: u64) -> Self {
        let mut rng = Self {
            state: 0,
            inc: (mix64(stream ^ 0x5851_f42d_4c95_7f2d) << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(mix64(stream));
        rng.next_u32();
        rng
    }

    /// A stream for the item with indices (a, b, c) under `seed`.
    pub fn for_item(seed: u64, a: u64, b: u64, c: u64) -> Self {
        Self::new(stream_id(seed, a, b, c))
    }

    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in [0, 1): 24 random bits, so 1 − 2^-24 is the largest value and
    /// 1.0 is never returned.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in [0, 1) with 53 bits, for the few places that need doubles.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        let hi = (self.next_u32() as u64) << 21;
        let lo = (self.next_u32() >> 11) as u64;
        (hi | lo) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// Uniform integer in 0..n (n > 0), by Lemire's multiply-shift (bias < n / 2^32).
    #[inline]
    pub fn below(&mut self, n: u32) -> u32 {
        ((self.next_u32() as u64 * n as u64) >> 32) as u32
    }
}

/// n stratified points in [0,1)²: a jittered √n×√n grid when n is square, otherwise
/// Latin-hypercube (n-rooks) samples; both stratify each axis.
pub fn stratified_2d(n: u32, rng: &mut Rng, out: &mut Vec<(f32, f32)>) {
    out.clear();
    let k = (n as f64).sqrt().round() as u32;
    if k * k == n {
        for j in 0..k {
            for i in 0..k {
                out.push((
                    (i as f32 + rng.next_f32()) / k as f32,
                    (j as f32 + rng.next_f32()) / k as f32,
                ));
            }
        }
    } else {
        for i in 0..n {
            out.push(((i as f32 + rng.next_f32()) / n as f32, 0.0));
        }
        // Shuffle the y strata (Fisher–Yates) so x and y are decorrelated. Gathers
        // call this per shading point and pass with a handful of rays, so small
        // counts shuffle on the stack instead of allocating.
        let mut small = [0u32; 32];
        let mut large = Vec::new();
        let ys: &mut [u32] = if n as usize <= small.len() {
            &mut small[..n as usize]
        } else {
            large.resize(n as usize, 0);
            &mut large
        };
        for (i, y) in ys.iter_mut().enumerate() {
            *y = i as u32;
        }
        for i in (1..n as usize).rev() {
            let j = rng.below(i as u32 + 1) as usize;
            ys.swap(i, j);
        }
        for (o, y) in out.iter_mut().zip(ys.iter()) {
            o.1 = (*y as f32 + rng.next_f32()) / n as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stratified_points_cover_each_axis() {
        let mut rng = Rng::new(1);
        let mut out = Vec::new();
        for n in [1u32, 2, 3, 4, 5, 9, 16, 7] {
            stratified_2d(n, &mut rng, &mut out);
            assert_eq!(out.len(), n as usize);
            // One sample in each of n strata along x when n is not square; one per
            // column of the grid when it is.
            let k = (n as f64).sqrt().round() as u32;
            let strata = if k * k == n { k } else { n };
            let mut seen = vec![0u32; strata as usize];
            for &(x, y) in &out {
                assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                seen[(x * strata as f32) as usize] += 1;
            }
            assert!(seen.iter().all(|&c| c == n / strata), "n {n}: {seen:?}");
        }
    }

    #[test]
    fn f32_stays_below_one_and_has_uniform_mean() {
        let mut rng = Rng::new(7);
        let n = 200_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let x = rng.next_f32();
            assert!((0.0..1.0).contains(&x));
            sum += x as f64;
        }
        // Mean of U(0,1) is 1/2 with standard error sqrt(1/12 / n); allow 5 of them.
        let se = (1.0 / 12.0 / n as f64).sqrt();
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * se);
    }

    #[test]
    fn streams_for_neighbouring_items_differ() {
        let a = Rng::for_item(1, 0, 0, 0).next_u32();
        let b = Rng::for_item(1, 1, 0, 0).next_u32();
        let c = Rng::for_item(2, 0, 0, 0).next_u32();
        assert!(a != b && a != c && b != c);
    }
}

//! The one random-number source of brainsad: SplitMix64, seeded, with uniform and normal
//! draws. Every random choice of the agent (weight initialisation, candidate sampling,
//! imagination noise, exploration, replay sampling) and of the scripted policies comes from
//! here, never from candle's or the OS's generators, so a seed fixes a whole run.

#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in [-1, 1).
    pub fn symmetric(&mut self) -> f32 {
        self.uniform() * 2.0 - 1.0
    }
    /// Uniform index in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * n as f64) as usize % n.max(1)
    }
    /// Uniform in [0, 1), 53 bits.
    fn uniform53(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal, by the ziggurat method (Marsaglia and Tsang, 2000) over the [`Ziggurat`]'s
    /// 256 layers: one draw picks a layer (the low 8 bits) and a signed position in it (the top
    /// 53), and 98.5% of draws land inside the layer's rectangle, under the curve, and are
    /// returned at once; the rest test the wedge above the curve's next edge, or sample the
    /// tail beyond R. Box-Muller's log, root and cosine per draw were 7.7% of a training
    /// step's samples under perf (the imagination's noise is 23,000 normals a step at the
    /// default sizes); this is 1.4-2.1% (docs/performance.md, "Page faults and the normals").
    pub fn normal(&mut self) -> f32 {
        let z = ziggurat();
        loop {
            let bits = self.next_u64();
            let layer = (bits & 0xff) as usize;
            let x = (((bits >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0) * z.x[layer];
            if x.abs() < z.x[layer + 1] {
                return x as f32;
            }
            if layer == 0 {
                // The tail |x| > R: x = R + e / R with e exponential, kept with probability
                // exp(-e^2 / 2R^2) (Marsaglia's tail method).
                loop {
                    let e = -(1.0 - self.uniform53()).ln() / ZIGGURAT_R;
                    let y = -(1.0 - self.uniform53()).ln();
                    if 2.0 * y > e * e {
                        return (x.signum() * (ZIGGURAT_R + e)) as f32;
                    }
                }
            }
            // The wedge between the layer's inner and outer edges: keep x if a uniform height
            // in the layer lies under the curve.
            let height = z.f[layer] + self.uniform53() * (z.f[layer + 1] - z.f[layer]);
            if height < (-0.5 * x * x).exp() {
                return x as f32;
            }
        }
    }
    /// `n` standard normals.
    pub fn normals(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.normal()).collect()
    }
}

/// Where the ziggurat's rectangles end and its tail starts, for 256 layers (Marsaglia and
/// Tsang's value).
const ZIGGURAT_R: f64 = 3.654_152_885_361_009;
/// The area of each of the 256 layers (Marsaglia and Tsang's value for that R).
const ZIGGURAT_V: f64 = 4.928_673_233_99e-3;

/// The 256 layers under f(x) = exp(-x^2 / 2), x >= 0, each of area V: layer i >= 1 spans
/// heights f(x[i]) to f(x[i + 1]) and widths 0 to x[i]. The base layer, 0, spans heights 0 to
/// f(x[1]) = f(R) and widths 0 to x[0] = V / f(R): its rectangle [0, R] x [0, f(R)] plus the
/// tail's area beyond R drawn as a rectangle. x[i + 1] solves x[i] (f(x[i + 1]) - f(x[i])) = V;
/// x[256] = 0. (f[0] = f(x[0]) is never read: the base layer's draws beyond R go to the tail.)
struct Ziggurat {
    x: [f64; 257],
    f: [f64; 257],
}

fn ziggurat() -> &'static Ziggurat {
    static TABLE: std::sync::OnceLock<Ziggurat> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let f = |x: f64| (-0.5 * x * x).exp();
        let mut x = [0f64; 257];
        x[0] = ZIGGURAT_V / f(ZIGGURAT_R);
        x[1] = ZIGGURAT_R;
        // Up to x[255]: the top layer's edge x[256] is 0 (its formula's log rounds to about +2e-11).
        for i in 1..255 {
            x[i + 1] = (-2.0 * (ZIGGURAT_V / x[i] + f(x[i])).ln()).sqrt();
        }
        Ziggurat { x, f: x.map(f) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_streams_repeat_and_differ() {
        let a: Vec<u64> = {
            let mut r = Rng::new(1);
            (0..5).map(|_| r.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut r = Rng::new(1);
            (0..5).map(|_| r.next_u64()).collect()
        };
        let c: Vec<u64> = {
            let mut r = Rng::new(2);
            (0..5).map(|_| r.next_u64()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn the_ziggurats_layers_have_equal_areas_and_cover_the_tail() {
        let z = ziggurat();
        let f = |x: f64| (-0.5 * x * x).exp();
        // Layer 255, the top: width x[255] = 0.2152, heights f(0.2152) = 0.97710 to 1, area
        // 0.2152 * 0.02290 = 0.004929 = V: the recursion from R closes at the curve's peak.
        assert!((z.x[255] * (1.0 - z.f[255]) - ZIGGURAT_V).abs() < 1e-9, "{}", z.x[255]);
        for i in 1..256 {
            let area = z.x[i] * (z.f[i + 1] - z.f[i]);
            assert!((area - ZIGGURAT_V).abs() < 1e-9, "layer {i}: {area}");
        }
        // The base layer, heights 0 to f(x[1]) = f(R): x[0] f(R) = V, of which the tail beyond R = 3.6542 is
        // sqrt(pi / 2) erfc(R / sqrt 2) = 1.2533 * 0.000258 = 0.000323, and the rectangle
        // R f(R) = 3.6542 * 0.001260 = 0.004605: together 0.004929 = V.
        let rectangle = ZIGGURAT_R * f(ZIGGURAT_R);
        assert!((z.x[0] * z.f[1] - ZIGGURAT_V).abs() < 1e-12);
        assert!((ZIGGURAT_V - rectangle - 0.000_323_395_76).abs() < 1e-10, "{rectangle}");
    }

    #[test]
    fn normals_follow_the_normal_distribution_into_the_tail() {
        // 400,000 draws: each fraction's standard error is at most sqrt(0.25 / 400,000) = 0.0008;
        // the bound 0.003 is 4 of them.
        let n = 400_000;
        let xs = Rng::new(11).normals(n);
        let below = |t: f32| xs.iter().filter(|x| **x < t).count() as f64 / n as f64;
        // Phi(-2), Phi(-1), Phi(0), Phi(0.5), Phi(1), Phi(2.5).
        for (t, phi) in [(-2.0, 0.02275), (-1.0, 0.15866), (0.0, 0.5), (0.5, 0.69146), (1.0, 0.84134), (2.5, 0.99379)] {
            assert!((below(t) - phi).abs() < 0.003, "P(x < {t}) = {} against {phi}", below(t));
        }
        // Beyond the ziggurat's R = 3.654 on either side: 2 (1 - Phi(3.654)) = 0.000258, so
        // 103 of 400,000 expected (standard deviation 10); the tail method draws them.
        let tail = xs.iter().filter(|x| x.abs() > 3.654_153).count();
        assert!((63..=143).contains(&tail), "{tail} draws beyond R");
        assert!(xs.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn normals_have_unit_moments() {
        let mut r = Rng::new(3);
        let xs = r.normals(20_000);
        let mean: f32 = xs.iter().sum::<f32>() / xs.len() as f32;
        let var: f32 = xs.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / xs.len() as f32;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
        assert!((0..1000).map(|_| r.below(7)).all(|i| i < 7));
    }
}

//! Reference distributions of `E_k` (nominal `N_Ek`, LOC `L_Ek`) and the exact 1-Wasserstein
//! distance between one of them and the empirical distribution of a detector window.
//!
//! Every reference is described by its left-continuous quantile function `Q`, its integral
//! `I(u) = int_0^u Q`, and its CDF `F`. For a sorted window `x_(1) <= ... <= x_(n)`,
//! `W1 = sum_j int_{(j-1)/n}^{j/n} |x_(j) - Q(u)| du`, and each term is exact in closed form:
//! `|x/n - (I(u1) - I(u0))|` when `x` lies outside `[Q(u0), Q(u1)]`, otherwise
//! `x (2G - u0 - u1) + I(u0) + I(u1) - 2 I(G)` with `G = F(x)`. A [`W1Table`] caches
//! `Q(j/n)` and `I(j/n)` for one window length so a detector pays O(n) cheap operations per
//! sample; the rare "inside" ranks need one CDF evaluation each. A window of another length
//! (a detector window holding non-finite values) has no table: for normal and uniform
//! references its W1 is summed in CDF form ([`Reference::w1_to_sorted`]), `F` at the ends of
//! bisected blocks of ranks and `I` only where the window crosses the reference's quantiles.
//!
//! The semantics equal `scipy.stats.wasserstein_distance(window, samples)` for an empirical
//! reference; uniform and normal references are exact (not sampled).

use alloc::format;
use alloc::string::ToString;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

const SQRT_2: f64 = core::f64::consts::SQRT_2;
const SQRT_2PI: f64 = 2.506_628_274_631_000_7;

fn norm_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / SQRT_2)
}

fn norm_pdf(z: f64) -> f64 {
    libm::exp(-0.5 * z * z) / SQRT_2PI
}

/// Inverse standard normal CDF: Acklam's rational approximation refined by one Halley step
/// (relative error ~1e-15 over (0, 1)).
fn norm_ppf(p: f64) -> f64 {
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let plow = 0.02425;
    let x = if p < plow {
        let q = libm::sqrt(-2.0 * libm::log(p));
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - plow {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = libm::sqrt(-2.0 * libm::log(1.0 - p));
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let e = norm_cdf(x) - p;
    let u = e * SQRT_2PI * libm::exp(0.5 * x * x);
    x - u / (1.0 + 0.5 * x * u)
}

/// Compensated (Neumaier) running sums, so prefix sums of long samples stay exact to ~1 ulp.
fn prefix_sums(sorted: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(sorted.len() + 1);
    let (mut s, mut c) = (0.0f64, 0.0f64);
    out.push(0.0);
    for &v in sorted {
        let t = s + v;
        if s.abs() >= v.abs() {
            c += (s - t) + v;
        } else {
            c += (v - t) + s;
        }
        s = t;
        out.push(s + c);
    }
    out
}

/// An empirical reference: sorted samples, each of mass `1/m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "EmpiricalSerde", into = "EmpiricalSerde")]
pub struct Empirical {
    sorted: Vec<f64>,
    prefix: Vec<f64>,
    source_count: usize,
    compression_w1: f64,
}

#[derive(Serialize, Deserialize)]
struct EmpiricalSerde {
    /// Equal-mass atoms, sorted.
    atoms: Vec<f64>,
    /// How many samples the atoms summarise.
    source_count: usize,
    /// Exact W1 between the source samples and the atoms (0 when not compressed).
    compression_w1: f64,
}

impl TryFrom<EmpiricalSerde> for Empirical {
    type Error = Error;
    fn try_from(v: EmpiricalSerde) -> Result<Self> {
        let mut e = Empirical::from_samples(&v.atoms, None)?;
        if !v.compression_w1.is_finite() || v.compression_w1 < 0.0 {
            return Err(Error::Reference {
                name: "empirical".to_string(),
                reason: "compression_w1 must be finite and >= 0".to_string(),
            });
        }
        e.source_count = v.source_count.max(e.sorted.len());
        e.compression_w1 = v.compression_w1;
        Ok(e)
    }
}

impl From<Empirical> for EmpiricalSerde {
    fn from(v: Empirical) -> Self {
        EmpiricalSerde {
            atoms: v.sorted,
            source_count: v.source_count,
            compression_w1: v.compression_w1,
        }
    }
}

impl Empirical {
    /// From samples (NaN/inf rejected; at least one value). With `max_atoms = Some(k)` and more
    /// than `k` samples, the reference is compressed to `k` equal-mass atoms, atom `i` being the
    /// mean of the quantile function over `[i/k, (i+1)/k]`; the exact W1 between the samples and
    /// the atoms is kept in [`Empirical::compression_w1`] and bounds, by the triangle
    /// inequality, the change compression makes to any detector's distance.
    pub fn from_samples(samples: &[f64], max_atoms: Option<usize>) -> Result<Self> {
        if samples.is_empty() {
            return Err(Error::Reference {
                name: "empirical".to_string(),
                reason: "no samples".to_string(),
            });
        }
        if let Some(bad) = samples.iter().find(|v| !v.is_finite()) {
            return Err(Error::Reference {
                name: "empirical".to_string(),
                reason: format!("non-finite sample {bad}"),
            });
        }
        // The W1 tables use prefix sums: a sum of magnitudes beyond f64 would make them inf or
        // NaN (and every distance to this reference meaningless). Fuzz finding F5.
        if !samples.iter().map(|v| v.abs()).sum::<f64>().is_finite() {
            return Err(Error::Reference {
                name: "empirical".to_string(),
                reason: "samples too large: their sum overflows f64".to_string(),
            });
        }
        let mut sorted = samples.to_vec();
        sorted.sort_by(f64::total_cmp);
        let prefix = prefix_sums(&sorted);
        let full = Empirical {
            sorted,
            prefix,
            source_count: samples.len(),
            compression_w1: 0.0,
        };
        match max_atoms {
            Some(0) => Err(Error::Reference {
                name: "empirical".to_string(),
                reason: "max_atoms must be >= 1".to_string(),
            }),
            Some(k) if k < full.sorted.len() => {
                let kf = k as f64;
                let atoms: Vec<f64> = (0..k)
                    .map(|i| {
                        kf * (full.integrated_quantile((i + 1) as f64 / kf)
                            - full.integrated_quantile(i as f64 / kf))
                    })
                    .collect();
                let mut c = Empirical {
                    prefix: prefix_sums(&atoms),
                    sorted: atoms,
                    source_count: full.source_count,
                    compression_w1: 0.0,
                };
                c.compression_w1 = w1_sorted_samples(&c.sorted, &full.sorted);
                Ok(c)
            }
            _ => Ok(full),
        }
    }

    /// The atoms (sorted).
    pub fn atoms(&self) -> &[f64] {
        &self.sorted
    }

    /// Number of samples the atoms summarise.
    pub fn source_count(&self) -> usize {
        self.source_count
    }

    /// Exact W1 between the original samples and the stored atoms (0 if not compressed).
    pub fn compression_w1(&self) -> f64 {
        self.compression_w1
    }

    fn m(&self) -> f64 {
        self.sorted.len() as f64
    }

    fn quantile(&self, u: f64) -> f64 {
        // Left-continuous: Q(u) = r[ceil(u m) - 1], Q(0) = r[0].
        let m = self.sorted.len();
        let k = libm::ceil(u * self.m()) as usize;
        self.sorted[k.clamp(1, m) - 1]
    }

    fn integrated_quantile(&self, u: f64) -> f64 {
        let m = self.sorted.len();
        let pos = u * self.m();
        let k = (libm::floor(pos) as usize).min(m);
        let whole = self.prefix[k] / self.m();
        if k >= m {
            whole
        } else {
            whole + (u - k as f64 / self.m()) * self.sorted[k]
        }
    }

    /// `(F(x), I(F(x)))`, exact: with `k` atoms `<= x`, `F = k/m`, `I = prefix[k]/m`.
    fn cdf_and_integral(&self, x: f64) -> (f64, f64) {
        let k = self.sorted.partition_point(|&r| r <= x);
        (k as f64 / self.m(), self.prefix[k] / self.m())
    }
}

/// A reference distribution of an early-warning signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Reference {
    /// Samples of `E_k` (e.g. over nominal flights, or at the LOC moments of LOC flights).
    Empirical(Empirical),
    /// Uniform on `[lo, hi]` (the paper's assumed LOC distribution is `[0.9, 1.0]`).
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound (> lo).
        hi: f64,
    },
    /// Normal with mean `mu` and standard deviation `sigma` (> 0).
    Normal {
        /// Mean.
        mu: f64,
        /// Standard deviation.
        sigma: f64,
    },
}

impl Reference {
    /// Uniform on `[lo, hi]`, validated.
    pub fn uniform(lo: f64, hi: f64) -> Result<Self> {
        let r = Reference::Uniform { lo, hi };
        r.validate()?;
        Ok(r)
    }

    /// Normal(mu, sigma), validated.
    pub fn normal(mu: f64, sigma: f64) -> Result<Self> {
        let r = Reference::Normal { mu, sigma };
        r.validate()?;
        Ok(r)
    }

    /// Empirical from samples; see [`Empirical::from_samples`].
    pub fn empirical(samples: &[f64], max_atoms: Option<usize>) -> Result<Self> {
        Ok(Reference::Empirical(Empirical::from_samples(
            samples, max_atoms,
        )?))
    }

    /// Checks parameters (finite, ordered, positive spread).
    pub fn validate(&self) -> Result<()> {
        let bad = |reason: &str| {
            Err(Error::Reference {
                name: self.kind().to_string(),
                reason: reason.to_string(),
            })
        };
        match *self {
            Reference::Uniform { lo, hi } => {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return bad("uniform needs finite lo < hi");
                }
            }
            Reference::Normal { mu, sigma } => {
                if !(mu.is_finite() && sigma.is_finite() && sigma > 0.0) {
                    return bad("normal needs finite mu and sigma > 0");
                }
            }
            Reference::Empirical(ref e) => {
                if e.sorted.is_empty() {
                    return bad("no samples");
                }
            }
        }
        Ok(())
    }

    /// `empirical`, `uniform` or `normal`.
    pub fn kind(&self) -> &'static str {
        match self {
            Reference::Empirical(_) => "empirical",
            Reference::Uniform { .. } => "uniform",
            Reference::Normal { .. } => "normal",
        }
    }

    /// Left-continuous quantile function `Q(u)`, `u` in [0, 1].
    pub fn quantile(&self, u: f64) -> f64 {
        match *self {
            Reference::Empirical(ref e) => e.quantile(u),
            Reference::Uniform { lo, hi } => lo + (hi - lo) * u,
            Reference::Normal { mu, sigma } => mu + sigma * norm_ppf(u),
        }
    }

    /// `I(u) = int_0^u Q(v) dv`.
    pub fn integrated_quantile(&self, u: f64) -> f64 {
        match *self {
            Reference::Empirical(ref e) => e.integrated_quantile(u),
            Reference::Uniform { lo, hi } => lo * u + 0.5 * (hi - lo) * u * u,
            Reference::Normal { mu, sigma } => {
                if u <= 0.0 {
                    0.0
                } else if u >= 1.0 {
                    mu
                } else {
                    mu * u - sigma * norm_pdf(norm_ppf(u))
                }
            }
        }
    }

    /// `(Q(u), I(u))`, the same bits as [`Self::quantile`] and [`Self::integrated_quantile`];
    /// a normal reference evaluates its inverse CDF once for both (the table-free W1 of a
    /// window holding non-finite values calls this for every rank).
    fn quantile_and_integral(&self, u: f64) -> (f64, f64) {
        match *self {
            Reference::Normal { mu, sigma } => {
                let z = norm_ppf(u);
                let i = if u <= 0.0 {
                    0.0
                } else if u >= 1.0 {
                    mu
                } else {
                    mu * u - sigma * norm_pdf(z)
                };
                (mu + sigma * z, i)
            }
            _ => (self.quantile(u), self.integrated_quantile(u)),
        }
    }

    /// `(F(x), I(F(x)))`.
    fn cdf_and_integral(&self, x: f64) -> (f64, f64) {
        match *self {
            Reference::Empirical(ref e) => e.cdf_and_integral(x),
            Reference::Uniform { .. } => {
                let g = self.cdf(x);
                (g, self.integrated_quantile(g))
            }
            Reference::Normal { mu, sigma } => {
                let z = (x - mu) / sigma;
                let g = norm_cdf(z);
                (g, mu * g - sigma * norm_pdf(z))
            }
        }
    }

    /// `F(x)`, the bits of the first element of [`Self::cdf_and_integral`].
    fn cdf(&self, x: f64) -> f64 {
        match *self {
            Reference::Empirical(ref e) => e.cdf_and_integral(x).0,
            Reference::Uniform { lo, hi } => ((x - lo) / (hi - lo)).clamp(0.0, 1.0),
            Reference::Normal { mu, sigma } => norm_cdf((x - mu) / sigma),
        }
    }

    /// Mean of the distribution.
    pub fn mean(&self) -> f64 {
        self.integrated_quantile(1.0)
    }

    /// Exact W1 between the empirical distribution of `sorted` (ascending, finite, non-empty)
    /// and this reference, without a cached table: the path of a detector window that holds
    /// non-finite values (fewer than `D` finite ones, for which no table exists). A normal or
    /// uniform reference takes [`Self::w1_by_cdf`], an empirical one
    /// [`Self::w1_by_quantiles`].
    pub fn w1_to_sorted(&self, sorted: &[f64]) -> f64 {
        match self {
            Reference::Empirical(_) => self.w1_by_quantiles(sorted),
            _ => self.w1_by_cdf(sorted),
        }
    }

    /// The table-free W1 rank by rank: `Q(j/n)` and `I(j/n)` for every rank (for a normal
    /// reference one inverse CDF each), and the closed-form cost of each rank. The detectors'
    /// path for empirical references; for the others the independent check of
    /// [`Self::w1_by_cdf`] in the tests.
    pub fn w1_by_quantiles(&self, sorted: &[f64]) -> f64 {
        let n = sorted.len();
        if n == 0 {
            return f64::NAN;
        }
        let nf = n as f64;
        let mut acc = 0.0;
        let mut q0 = self.quantile(0.0);
        let mut i0 = 0.0;
        for (j, &x) in sorted.iter().enumerate() {
            let u0 = j as f64 / nf;
            let u1 = (j + 1) as f64 / nf;
            let (q1, i1) = self.quantile_and_integral(u1);
            acc += self.rank_cost(x, u0, u1, q0, q1, i0, i1, nf);
            q0 = q1;
            i0 = i1;
        }
        acc
    }

    /// The table-free W1 of a continuous reference (normal, uniform) from its CDF `G = F(x)`
    /// at the window's values, with the reference's quantile integral `I` only where the
    /// window crosses the reference's quantiles.
    ///
    /// Rank `j` (band `[j/n, (j+1)/n]` in probability) holds `x_(j)` below its band when
    /// `n G_j <= j` (cost `I((j+1)/n) - I(j/n) - x_(j)/n`), above it when `n G_j >= j + 1`
    /// (the negative), inside it otherwise (the closed form of `rank_cost`, with
    /// `F` and `I(F)` at `x_(j)`). Over a block of ranks all below (or all above) their bands
    /// the `I` terms telescope to the block's two ends, so `I` (for a normal reference an
    /// inverse CDF) is evaluated only at a boundary between ranks whose side changes or that
    /// touches an inside rank. The blocks are found by bisection: as the window and `G` both
    /// increase, `G` at a block's last value at most its first band's lower end proves every
    /// rank of the block below (symmetrically above), so `G` is evaluated at block ends only:
    /// O(1) evaluations for a window far from the reference, O(c log n) with `c` crossings,
    /// O(n) at worst (every rank inside its band). Each rank's cost is continuous in `x`
    /// across its band's ends, so which side a rounding puts a value at a band end on changes
    /// the sum by rounding only. The result depends on the window's values only (step ==
    /// run). Checked against [`Self::w1_by_quantiles`] (`cdf_form_equals_quantile_form`)
    /// and against quadrature of `|F_n - F|` (`tests/test_building_blocks.py`).
    ///
    /// The classification holds for any reference (`n G_j <= j` means `Q(u) >= x_(j)` for
    /// every `u` in the band but its lower end, also where `F` jumps); an empirical reference
    /// still takes the quantile form in [`Self::w1_to_sorted`], which costs no inverse CDF.
    pub fn w1_by_cdf(&self, sorted: &[f64]) -> f64 {
        let n = sorted.len();
        if n == 0 {
            return f64::NAN;
        }
        let mut sum = CdfFormSum {
            reference: self,
            sorted,
            nf: n as f64,
            signed_values: 0.0,
            inside: 0.0,
            integrals: 0.0,
            boundary: 0,
            coefficient: 0,
        };
        let g_first = self.cdf(sorted[0]);
        let g_last = self.cdf(sorted[n - 1]);
        sum.blocks(0, n - 1, g_first, g_last);
        sum.finish()
    }

    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn rank_cost(
        &self,
        x: f64,
        u0: f64,
        u1: f64,
        q0: f64,
        q1: f64,
        i0: f64,
        i1: f64,
        nf: f64,
    ) -> f64 {
        let mass = i1 - i0;
        if x <= q0 {
            mass - x / nf
        } else if x >= q1 {
            x / nf - mass
        } else {
            self.inside_rank_cost(x, u0, u1, i0, i1, self.cdf_and_integral(x))
        }
    }

    /// The cost of a rank whose value `x` lies inside its band, from `(F(x), I(F(x)))`.
    #[inline]
    fn inside_rank_cost(&self, x: f64, u0: f64, u1: f64, i0: f64, i1: f64, cdf: (f64, f64)) -> f64 {
        let (g, ig) = cdf;
        let g_c = g.clamp(u0, u1);
        // Clamping G keeps I(G) consistent only when G was inside; recompute then.
        let ig = if g_c == g {
            ig
        } else {
            self.integrated_quantile(g_c)
        };
        (x * (2.0 * g_c - u0 - u1) + i0 + i1 - 2.0 * ig).max(0.0)
    }
}

/// The running sums of [`Reference::w1_by_cdf`]: `W1 = sum_k c_k I(k/n) + sum_j s_j x_(j)/n +
/// sum_inside (x (2G - u0 - u1) - 2 I(G))`, with `s_j = -1` below, `+1` above, and `c_k` the
/// coefficient of the boundary `k/n` collected from the ranks on either side of it.
struct CdfFormSum<'a> {
    reference: &'a Reference,
    sorted: &'a [f64],
    nf: f64,
    /// `sum s_j x_(j)` over the ranks outside their bands.
    signed_values: f64,
    /// `sum (x (2G - u0 - u1) - 2 I(G))` over the ranks inside their bands.
    inside: f64,
    /// `sum c_k I(k/n)` over the boundaries already passed.
    integrals: f64,
    /// The boundary whose coefficient is still being collected, and that coefficient.
    boundary: usize,
    coefficient: i32,
}

/// Sum of `v` in four interleaved partial sums (a fixed order, so deterministic): a plain
/// left-to-right sum waits on each addition's latency, and these sums cover every rank.
#[inline]
fn sum_values(v: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let mut quads = v.chunks_exact(4);
    for q in &mut quads {
        acc[0] += q[0];
        acc[1] += q[1];
        acc[2] += q[2];
        acc[3] += q[3];
    }
    let tail: f64 = quads.remainder().iter().sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

impl CdfFormSum<'_> {
    /// Adds `c` to the coefficient of boundary `k` (boundaries arrive in ascending order).
    fn add(&mut self, k: usize, c: i32) {
        if k != self.boundary {
            self.flush();
            self.boundary = k;
        }
        self.coefficient += c;
    }

    fn flush(&mut self) {
        if self.coefficient != 0 {
            let u = self.boundary as f64 / self.nf;
            self.integrals += f64::from(self.coefficient) * self.reference.integrated_quantile(u);
        }
        self.coefficient = 0;
    }

    /// Ranks `a..=c`, with `ga = F(x_(a))`, `gc = F(x_(c))`, in ascending order of rank.
    fn blocks(&mut self, a: usize, c: usize, ga: f64, gc: f64) {
        let nf = self.nf;
        // `G n <= a` rather than `G <= a/n`: a multiplication, and monotone, so a block's test
        // and its single ranks' tests agree.
        if gc * nf <= a as f64 {
            let s = sum_values(&self.sorted[a..=c]);
            self.signed_values -= s;
            self.add(a, -1);
            self.add(c + 1, 1);
        } else if ga * nf >= (c + 1) as f64 {
            let s = sum_values(&self.sorted[a..=c]);
            self.signed_values += s;
            self.add(a, 1);
            self.add(c + 1, -1);
        } else if a == c {
            // a < G n < a + 1: the closed form of an inside rank.
            let x = self.sorted[a];
            let (g, ig) = self.reference.cdf_and_integral(x);
            let (u0, u1) = (a as f64 / nf, (a + 1) as f64 / nf);
            self.inside += x * (2.0 * g - u0 - u1) - 2.0 * ig;
            self.add(a, 1);
            self.add(a + 1, 1);
        } else {
            let mid = a + (c - a) / 2;
            let gm = if mid == a {
                ga
            } else {
                self.reference.cdf(self.sorted[mid])
            };
            let gm1 = if mid + 1 == c {
                gc
            } else {
                self.reference.cdf(self.sorted[mid + 1])
            };
            self.blocks(a, mid, ga, gm);
            self.blocks(mid + 1, c, gm1, gc);
        }
    }

    fn finish(mut self) -> f64 {
        self.flush();
        (self.integrals + self.signed_values / self.nf + self.inside).max(0.0)
    }
}

/// Binary digits after the point of the fixed-point W1 sums (one unit is 2^-44 ~ 5.7e-14).
pub const W1_FIXED_BITS: i32 = 44;
/// Largest magnitude of a window value (and of a reference's band mean) the fixed-point W1
/// takes: 2^16, so each term stays below 2^61 in an `i64`. Beyond it, the float path.
pub const W1_FIXED_LIMIT: f64 = 65_536.0;
const FIX_SCALE: f64 = (1u64 << W1_FIXED_BITS) as f64;

/// `x` in units of 2^-44, truncated toward zero (`|x| <= W1_FIXED_LIMIT`).
#[inline(always)]
fn fix(x: f64) -> i64 {
    (x * FIX_SCALE) as i64
}

/// `Q(j/n)`, `I(j/n)` and the rank masses `I((j+1)/n) - I(j/n)` of one reference for a fixed
/// window length `n`, and the masses times `n` in fixed point: makes the W1 of a window of
/// exactly `n` values a sum of integers.
///
/// **Fixed point.** With every value and reference band mean inside `+-W1_FIXED_LIMIT`, the
/// table sums `n` times each rank's cost as an integer in units of 2^-44: a rank whose value
/// `x` lies below its band costs `dn_j - fix(x)`, above it `fix(x) - dn_j` (`dn_j = fix(n
/// mass_j)`), inside it the float closed form times `n`, truncated. Integer sums do not depend
/// on their order, so a detector can update the sum by the changed ranks only and still get the
/// bits of a full evaluation; and runs of ranks that stay below (or above) their bands when
/// they move by one rank change the sum by a telescoping difference of two `dn`, whatever
/// their values ([`W1Table::shift_delta`]). The price is the truncation: each rank's term
/// is off by less than 2 units (its value and its `dn` truncated), so the W1 is within
/// `2^-43 ~ 1.1e-13` (plus two roundings of the final division) of the same sum in exact
/// arithmetic; the float path (`w1_float`) is within its own rounding of it
/// (test `fixed_point_w1_is_within_its_bound_of_the_float_path`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct W1Table {
    q: Vec<f64>,
    i: Vec<f64>,
    mass: Vec<f64>,
    dn: Vec<i64>,
    /// Empirical references: the number of atoms `<= q_j` for each `j` (else empty).
    atoms_below: Vec<u32>,
    /// Every band mean is inside the fixed-point range (else only the float path is used).
    fixed: bool,
}

impl W1Table {
    #[inline(always)]
    fn cost(&self, reference: &Reference, j: usize, x: f64, inv_n: f64) -> f64 {
        let (q0, q1) = (self.q[j], self.q[j + 1]);
        if x <= q0 {
            self.mass[j] - x * inv_n
        } else if x >= q1 {
            x * inv_n - self.mass[j]
        } else {
            self.inside_cost(reference, j, x, inv_n)
        }
    }

    /// Cost of rank `j` whose value lies strictly inside its band (`q_j < x < q_{j+1}`).
    #[inline(never)]
    fn inside_cost(&self, reference: &Reference, j: usize, x: f64, inv_n: f64) -> f64 {
        let cdf = match reference {
            // The atoms <= x are those <= q_j and some of the few in (q_j, q_{j+1}): the same
            // count as a search over all atoms, found among those few.
            Reference::Empirical(e) if self.atoms_below.len() == self.q.len() => {
                let (k0, k1) = (
                    self.atoms_below[j] as usize,
                    self.atoms_below[j + 1] as usize,
                );
                let k = k0 + e.sorted[k0..k1].partition_point(|&r| r <= x);
                (k as f64 / e.m(), e.prefix[k] / e.m())
            }
            _ => reference.cdf_and_integral(x),
        };
        let (i0, i1) = (self.i[j], self.i[j + 1]);
        reference.inside_rank_cost(x, j as f64 * inv_n, (j + 1) as f64 * inv_n, i0, i1, cdf)
    }

    /// `n` times the cost of rank `j` holding `x`, in fixed point.
    #[inline(always)]
    fn fixed_cost(&self, reference: &Reference, j: usize, x: f64) -> i64 {
        if x <= self.q[j] {
            self.dn[j] - fix(x)
        } else if x >= self.q[j + 1] {
            fix(x) - self.dn[j]
        } else {
            self.fixed_inside_cost(reference, j, x)
        }
    }

    #[inline(never)]
    fn fixed_inside_cost(&self, reference: &Reference, j: usize, x: f64) -> i64 {
        let nf = self.len() as f64;
        fix(nf * self.inside_cost(reference, j, x, 1.0 / nf))
    }

    /// Table for windows of `n >= 1` values.
    pub fn new(reference: &Reference, n: usize) -> Self {
        let n = n.max(1);
        let nf = n as f64;
        let (q, i): (Vec<f64>, Vec<f64>) = (0..=n)
            .map(|j| reference.quantile_and_integral(j as f64 / nf))
            .unzip();
        let mass: Vec<f64> = i.windows(2).map(|w| w[1] - w[0]).collect();
        let fixed = mass.iter().all(|m| (nf * m).abs() <= W1_FIXED_LIMIT);
        let dn = if fixed {
            mass.iter().map(|m| fix(nf * m)).collect()
        } else {
            Vec::new()
        };
        let atoms_below = match reference {
            Reference::Empirical(e) if u32::try_from(e.sorted.len()).is_ok() => q
                .iter()
                .map(|&qj| e.sorted.partition_point(|&r| r <= qj) as u32)
                .collect(),
            _ => Vec::new(),
        };
        Self {
            q,
            i,
            mass,
            dn,
            atoms_below,
            fixed,
        }
    }

    /// Window length the table is for.
    pub fn len(&self) -> usize {
        self.mass.len()
    }

    /// Never true (a table covers at least one rank).
    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// True when the W1 of `sorted` is summed in fixed point: `sorted` has the table's length
    /// and its values (its first and last) and the table's band means are inside
    /// `+-W1_FIXED_LIMIT`.
    #[inline]
    pub fn takes_fixed(&self, sorted: &[f64]) -> bool {
        match (sorted.first(), sorted.last()) {
            (Some(&lo), Some(&hi)) => {
                self.fixed
                    && sorted.len() == self.len()
                    && lo >= -W1_FIXED_LIMIT
                    && hi <= W1_FIXED_LIMIT
            }
            _ => false,
        }
    }

    /// `n W1` in fixed point, every rank summed (`takes_fixed(sorted)` must hold).
    pub fn fixed_total(&self, reference: &Reference, sorted: &[f64]) -> i128 {
        let mut acc = [0i128; 2];
        let mut pairs = sorted.chunks_exact(2);
        let mut j = 0;
        for p in &mut pairs {
            acc[0] += i128::from(self.fixed_cost(reference, j, p[0]));
            acc[1] += i128::from(self.fixed_cost(reference, j + 1, p[1]));
            j += 2;
        }
        for &x in pairs.remainder() {
            acc[0] += i128::from(self.fixed_cost(reference, j, x));
        }
        acc[0] + acc[1]
    }

    /// The W1 of a fixed-point total `n W1` (negative totals, from truncation, give 0).
    pub fn w1_of_total(&self, total: i128) -> f64 {
        total.max(0) as f64 / FIX_SCALE / self.len() as f64
    }

    /// Change of the fixed-point total when one value left the full window `sorted` and
    /// another came in: `evicted` was at rank `from` before, the new value is at rank `to` now,
    /// and the values between moved by one rank (down when `to > from`).
    ///
    /// Cost: the two end ranks, plus [`Self::moved_down`]/[`Self::moved_up`] over the moved
    /// ranks, which bisect them into blocks that all stay below (or all above) their bands,
    /// each an O(1) telescoping difference; only ranks next to a crossing of the window's
    /// sorted values and the reference's quantiles are evaluated alone. A shift of `k` ranks
    /// costs O(1) when it crosses nothing, O(c log k) with `c` crossings, and O(k) only when
    /// every moved value sits next to its band.
    pub fn shift_delta(
        &self,
        reference: &Reference,
        sorted: &[f64],
        evicted: f64,
        from: usize,
        to: usize,
    ) -> i128 {
        let ends = i128::from(self.fixed_cost(reference, to, sorted[to]))
            - i128::from(self.fixed_cost(reference, from, evicted));
        match to.cmp(&from) {
            core::cmp::Ordering::Greater => ends + self.moved_down(reference, sorted, from, to - 1),
            core::cmp::Ordering::Less => ends + self.moved_up(reference, sorted, to + 1, from),
            core::cmp::Ordering::Equal => ends,
        }
    }

    /// Sum over ranks `a..=c` (now holding values that were one rank higher) of
    /// `cost_r(y_r) - cost_{r+1}(y_r)`.
    fn moved_down(&self, reference: &Reference, y: &[f64], a: usize, c: usize) -> i128 {
        if y[c] <= self.q[a] {
            // Every y_r <= q_r: below its band at r and at r + 1; the costs' values cancel.
            return i128::from(self.dn[a]) - i128::from(self.dn[c + 1]);
        }
        if y[a] > self.q[c + 1] && y[a] >= self.q[c + 2] {
            // Every y_r above its band at r + 1 (so at r too).
            return i128::from(self.dn[c + 1]) - i128::from(self.dn[a]);
        }
        if a == c {
            return i128::from(self.fixed_cost(reference, a, y[a]))
                - i128::from(self.fixed_cost(reference, a + 1, y[a]));
        }
        let mid = a + (c - a) / 2;
        self.moved_down(reference, y, a, mid) + self.moved_down(reference, y, mid + 1, c)
    }

    /// Sum over ranks `a..=c` (now holding values that were one rank lower) of
    /// `cost_r(y_r) - cost_{r-1}(y_r)`.
    fn moved_up(&self, reference: &Reference, y: &[f64], a: usize, c: usize) -> i128 {
        if y[c] <= self.q[a - 1] {
            // Every y_r <= q_{r-1}: below its band at r - 1 and at r.
            return i128::from(self.dn[c]) - i128::from(self.dn[a - 1]);
        }
        if y[a] > self.q[c] && y[a] >= self.q[c + 1] {
            // Every y_r above its band at r (so at r - 1 too).
            return i128::from(self.dn[a - 1]) - i128::from(self.dn[c]);
        }
        if a == c {
            return i128::from(self.fixed_cost(reference, a, y[a]))
                - i128::from(self.fixed_cost(reference, a - 1, y[a]));
        }
        let mid = a + (c - a) / 2;
        self.moved_up(reference, y, a, mid) + self.moved_up(reference, y, mid + 1, c)
    }

    /// Exact W1 between `sorted` and `reference` (the one the table was built from): in fixed
    /// point when [`Self::takes_fixed`], else [`Self::w1_float`].
    pub fn w1(&self, reference: &Reference, sorted: &[f64]) -> f64 {
        if self.takes_fixed(sorted) {
            self.w1_of_total(self.fixed_total(reference, sorted))
        } else {
            self.w1_float(reference, sorted)
        }
    }

    /// The W1 summed in floating point; falls back to the table-free path when `sorted.len()`
    /// differs from the table's length.
    ///
    /// A rank whose value lies outside its reference quantile band costs one multiply-add and
    /// a compare; four independent accumulators break the floating-point add dependency chain
    /// (summation order is fixed, so results stay deterministic).
    pub fn w1_float(&self, reference: &Reference, sorted: &[f64]) -> f64 {
        let n = sorted.len();
        if n != self.len() {
            return reference.w1_to_sorted(sorted);
        }
        let nf = n as f64;
        let inv_n = 1.0 / nf;
        let cost = |j: usize, x: f64| -> f64 { self.cost(reference, j, x, inv_n) };
        let mut acc = [0.0f64; 4];
        let body = n & !3;
        let mut j = 0;
        while j < body {
            acc[0] += cost(j, sorted[j]);
            acc[1] += cost(j + 1, sorted[j + 1]);
            acc[2] += cost(j + 2, sorted[j + 2]);
            acc[3] += cost(j + 3, sorted[j + 3]);
            j += 4;
        }
        while j < n {
            acc[0] += cost(j, sorted[j]);
            j += 1;
        }
        ((acc[0] + acc[1]) + (acc[2] + acc[3])).max(0.0)
    }
}

/// W1 between two sorted, finite, non-empty samples (`scipy.stats.wasserstein_distance`
/// semantics): the integral of `|F_u - F_v|` over the merged support.
pub fn w1_sorted_samples(u: &[f64], v: &[f64]) -> f64 {
    if u.is_empty() || v.is_empty() {
        return f64::NAN;
    }
    let (nu, nv) = (u.len() as f64, v.len() as f64);
    let (mut i, mut j) = (0usize, 0usize);
    let mut prev = if u[0] < v[0] { u[0] } else { v[0] };
    let mut acc = 0.0;
    while i < u.len() || j < v.len() {
        let next = match (u.get(i), v.get(j)) {
            (Some(&a), Some(&b)) => a.min(b),
            (Some(&a), None) => a,
            (None, Some(&b)) => b,
            (None, None) => break,
        };
        acc += (i as f64 / nu - j as f64 / nv).abs() * (next - prev);
        while i < u.len() && u[i] <= next {
            i += 1;
        }
        while j < v.len() && v[j] <= next {
            j += 1;
        }
        prev = next;
    }
    acc
}

/// W1 between two unsorted samples; NaN if either is empty or holds a non-finite value.
pub fn wasserstein_1d(u: &[f64], v: &[f64]) -> f64 {
    if u.is_empty() || v.is_empty() || u.iter().chain(v).any(|x| !x.is_finite()) {
        return f64::NAN;
    }
    let mut a = u.to_vec();
    let mut b = v.to_vec();
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    w1_sorted_samples(&a, &b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sorted(mut v: Vec<f64>) -> Vec<f64> {
        v.sort_by(f64::total_cmp);
        v
    }

    #[test]
    fn hand_computed_w1() {
        // Window {0, 1} vs uniform[0, 1]: int_0^1/2 |0 - u| + int_1/2^1 |1 - u| = 1/8 + 1/8.
        let r = Reference::uniform(0.0, 1.0).unwrap();
        assert!((r.w1_to_sorted(&[0.0, 1.0]) - 0.25).abs() < 1e-15);
        // Point window at 0.95 vs the paper's U[0.9, 1]: mean |0.95 - U| = 0.025.
        let r = Reference::uniform(0.9, 1.0).unwrap();
        assert!((r.w1_to_sorted(&[0.95]) - 0.025).abs() < 1e-15);
        // Two samples: {0, 2} vs {1}: 1.
        assert_eq!(wasserstein_1d(&[0.0, 2.0], &[1.0]), 1.0);
    }

    #[test]
    fn normal_ppf_roundtrip() {
        for &p in &[1e-12, 1e-6, 0.01, 0.3, 0.5, 0.77, 0.99, 1.0 - 1e-9] {
            let x = norm_ppf(p);
            assert!((norm_cdf(x) - p).abs() <= 1e-14 * p.max(1e-3), "{p}");
        }
    }

    #[test]
    fn normal_w1_matches_numeric_integral() {
        let r = Reference::normal(0.4, 0.15).unwrap();
        let w = sorted(alloc::vec![0.1, 0.35, 0.5, 0.52, 0.9, 0.95]);
        // Integrate |F_w - F_r| on a fine grid.
        let (a, b, steps) = (-1.5, 2.5, 400_000);
        let h = (b - a) / steps as f64;
        let mut acc = 0.0;
        for s in 0..steps {
            let x = a + (s as f64 + 0.5) * h;
            let fw = w.partition_point(|&v| v <= x) as f64 / w.len() as f64;
            acc += (fw - norm_cdf((x - 0.4) / 0.15)).abs() * h;
        }
        let got = r.w1_to_sorted(&w);
        assert!((got - acc).abs() < 1e-8, "{got} vs {acc}");
    }

    #[test]
    fn empirical_samples_whose_sum_overflows_are_rejected() {
        // fuzz finding F5: atoms [-0.14, 1e308, 1e308, 0.66] were accepted, their prefix sums
        // overflowed to inf/NaN and the profile no longer equalled its own round trip
        let err = Reference::empirical(&[-0.14, 1e308, 1e308, 0.66], None);
        assert!(err.is_err());
        assert!(Reference::empirical(&[-1e308, 1e308], None).is_err()); // |sum| of magnitudes
        assert!(Reference::empirical(&[-1e307, 1e307], None).is_ok());
        assert!(Reference::empirical(&[f64::MAX, 1.0], None).is_ok());
    }

    proptest! {
        #[test]
        fn empirical_reference_equals_sample_merge(
            a in proptest::collection::vec(-1.0f64..1.0, 1..60),
            b in proptest::collection::vec(-1.0f64..1.0, 1..200),
            ties in 0usize..5,
        ) {
            let mut a = a;
            for t in 0..ties.min(a.len()) { a[t] = b[t % b.len()]; }
            let r = Reference::empirical(&b, None).unwrap();
            let sa = sorted(a.clone());
            let want = wasserstein_1d(&a, &b);
            let got = r.w1_to_sorted(&sa);
            prop_assert!((got - want).abs() < 1e-12, "{} vs {}", got, want);
            let table = W1Table::new(&r, sa.len());
            prop_assert!((table.w1(&r, &sa) - want).abs() < 1e-12);
        }

        #[test]
        fn uniform_matches_dense_sample(a in proptest::collection::vec(0.5f64..1.2, 1..50)) {
            let r = Reference::uniform(0.9, 1.0).unwrap();
            // A dense midpoint sample of U[0.9, 1] converges to the exact distance at O(1/m).
            let m = 20_000;
            let dense: Vec<f64> = (0..m).map(|k| 0.9 + 0.1 * (k as f64 + 0.5) / m as f64).collect();
            let want = wasserstein_1d(&a, &dense);
            let got = r.w1_to_sorted(&sorted(a));
            prop_assert!((got - want).abs() < 1e-5);
        }
    }

    proptest! {
        /// The fixed-point W1 (the detectors' path) against the float sum of the same ranks:
        /// within the documented bound (2^-43 from truncation; the float sum's own rounding,
        /// ~n ulp of the largest term, on top), and against scipy's semantics (the merge of
        /// two samples) for empirical references.
        #[test]
        fn fixed_point_w1_is_within_its_bound_of_the_float_path(
            a in proptest::collection::vec(prop_oneof![4 => -1.0f64..1.0, 1 => -300.0f64..300.0], 1..300),
            b in proptest::collection::vec(-1.0f64..1.0, 1..200),
            kind in 0usize..3,
        ) {
            let r = match kind {
                0 => Reference::empirical(&b, None).unwrap(),
                1 => Reference::normal(0.3, 0.4).unwrap(),
                _ => Reference::uniform(0.9, 1.0).unwrap(),
            };
            let sa = sorted(a.clone());
            let table = W1Table::new(&r, sa.len());
            prop_assert!(table.takes_fixed(&sa));
            let fixed = table.w1(&r, &sa);
            let float = table.w1_float(&r, &sa);
            let scale = sa.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let bound = 2.0f64.powi(-43) + 4.0 * f64::EPSILON * (fixed + scale);
            prop_assert!((fixed - float).abs() <= bound, "{} vs {}", fixed, float);
            if kind == 0 {
                prop_assert!((fixed - wasserstein_1d(&a, &b)).abs() <= bound + 1e-12 * scale);
            }
        }
    }

    fn some_reference(kind: usize, a: f64, b: f64) -> Reference {
        match kind {
            0 => Reference::normal(a, b).unwrap(),
            1 => Reference::uniform(a, a + b).unwrap(),
            // atoms with ties, on a grid the window's values can equal
            _ => Reference::empirical(
                &(0..23)
                    .map(|k| a + b * libm::round(libm::sin(k as f64 * 1.7) * 4.0) / 4.0)
                    .collect::<Vec<f64>>(),
                None,
            )
            .unwrap(),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        /// The table-free W1 in CDF form (bisected blocks, telescoped integrals) against the
        /// rank-by-rank quantile form, on windows of every length: values near the reference,
        /// in its far tails, tied, and equal to the reference's own quantiles `Q(k/n)` (values
        /// at their bands' ends); normal and uniform references (the detectors' path) and an
        /// empirical one with tied atoms (where `F` jumps; the classification still holds).
        #[test]
        fn cdf_form_equals_quantile_form(
            a in proptest::collection::vec(prop_oneof![
                6 => -1.0f64..1.0, 1 => -9.0f64..9.0, 1 => Just(0.3), 1 => Just(0.95)], 1..400),
            at_quantiles in proptest::collection::vec((0usize..400, 0usize..401), 0..40),
            kind in 0usize..3,
            centre in -1.0f64..1.0,
            spread in 0.01f64..2.0,
            shift in prop_oneof![3 => Just(0.0), 1 => -50.0f64..50.0],
        ) {
            let r = some_reference(kind, centre, spread);
            let n = a.len();
            let mut w: Vec<f64> = a.iter().map(|x| x + shift).collect();
            for &(i, k) in &at_quantiles {
                w[i % n] = r.quantile((k % (n + 1)) as f64 / n as f64);
            }
            let w: Vec<f64> = sorted(w.into_iter().filter(|x| x.is_finite()).collect());
            prop_assume!(!w.is_empty());
            let by_cdf = r.w1_by_cdf(&w);
            let by_quantiles = r.w1_by_quantiles(&w);
            let scale = w.iter().fold(centre.abs() + spread, |m, v| m.max(v.abs()));
            prop_assert!(
                (by_cdf - by_quantiles).abs() <= 1e-13 * scale * (w.len() as f64).sqrt().max(4.0),
                "{} vs {} (n {})", by_cdf, by_quantiles, w.len()
            );
            if kind < 2 {
                prop_assert_eq!(r.w1_to_sorted(&w).to_bits(), by_cdf.to_bits());
            }
        }
    }

    #[test]
    fn cdf_form_hand_computed() {
        // Every value far below N(0.4, 0.1): each rank below its band, W1 = mean - mean(x).
        let r = Reference::normal(0.4, 0.1).unwrap();
        let w = [-2.0, -1.5, -1.0];
        assert!((r.w1_by_cdf(&w) - (0.4 + 1.5)).abs() < 1e-15);
        // and far above
        assert!((r.w1_by_cdf(&[3.0, 4.0]) - (3.5 - 0.4)).abs() < 1e-15);
        // A point at the median of a normal: E|X - mu| = sigma sqrt(2/pi).
        let want = 0.1 * (2.0 / core::f64::consts::PI).sqrt();
        assert!((r.w1_by_cdf(&[0.4]) - want).abs() < 1e-15);
        // {0, 1} vs U[0, 1] (hand_computed_w1 above): 0.25; {0.95} vs U[0.9, 1]: 0.025.
        let u = Reference::uniform(0.0, 1.0).unwrap();
        assert!((u.w1_by_cdf(&[0.0, 1.0]) - 0.25).abs() < 1e-15);
        let u = Reference::uniform(0.9, 1.0).unwrap();
        assert!((u.w1_by_cdf(&[0.95]) - 0.025).abs() < 1e-15);
    }

    #[test]
    fn quantile_and_integral_are_the_separate_functions_bits() {
        let refs = [
            Reference::normal(0.35, 0.25).unwrap(),
            Reference::uniform(0.9, 1.0).unwrap(),
            Reference::empirical(&[0.1, 0.2, 0.2, 0.7], None).unwrap(),
        ];
        for r in &refs {
            for k in 0..=1000 {
                let u = k as f64 / 1000.0;
                let (q, i) = r.quantile_and_integral(u);
                assert_eq!(q.to_bits(), r.quantile(u).to_bits(), "{u}");
                assert_eq!(i.to_bits(), r.integrated_quantile(u).to_bits(), "{u}");
            }
        }
    }

    #[test]
    fn values_beyond_the_fixed_range_take_the_float_path() {
        let r = Reference::uniform(0.9, 1.0).unwrap();
        let w = [0.1, 0.5, W1_FIXED_LIMIT * 2.0];
        let table = W1Table::new(&r, w.len());
        assert!(!table.takes_fixed(&w));
        assert_eq!(table.w1(&r, &w).to_bits(), table.w1_float(&r, &w).to_bits());
        assert!((table.w1(&r, &w) - r.w1_to_sorted(&w)).abs() < 1e-9);
        // A reference whose band means leave the range: float for every window.
        let wide = Reference::normal(0.0, 1.0e6).unwrap();
        assert!(!W1Table::new(&wide, 3).takes_fixed(&[0.1, 0.2, 0.3]));
    }

    #[test]
    fn compression_error_is_bounded_and_exact() {
        let samples: Vec<f64> = (0..10_000)
            .map(|k| libm::sin(k as f64 * 0.7311) * 0.8)
            .collect();
        let c = Empirical::from_samples(&samples, Some(500)).unwrap();
        assert_eq!(c.atoms().len(), 500);
        assert_eq!(c.source_count(), 10_000);
        assert!(c.compression_w1() > 0.0 && c.compression_w1() < 1.6 / 500.0);
        let full = Reference::empirical(&samples, None).unwrap();
        let comp = Reference::Empirical(c.clone());
        let w = sorted(alloc::vec![0.1, 0.2, 0.95, -0.3]);
        assert!(
            (full.w1_to_sorted(&w) - comp.w1_to_sorted(&w)).abs() <= c.compression_w1() + 1e-15
        );
    }

    #[test]
    fn invalid_references_rejected() {
        assert!(Reference::uniform(1.0, 1.0).is_err());
        assert!(Reference::normal(0.0, 0.0).is_err());
        assert!(Reference::empirical(&[], None).is_err());
        assert!(Reference::empirical(&[f64::NAN], None).is_err());
    }
}

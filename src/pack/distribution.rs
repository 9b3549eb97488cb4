//! Particle size distributions and their seeded sampling.
//!
//! Every distribution is stated in **radius** (metres), except the grading curve, which
//! is stated the way sieve analyses are: diameter (metres) against the cumulative
//! fraction passing.
//!
//! A distribution is given on a [`Basis`]: by **number** (the fraction of particles) or
//! by **volume** (the fraction of solid volume, which is what a grading curve by mass
//! means for particles of one density). A generator needs radii by number, so a volume
//! basis is converted: if `f_v(r)` is the volume-weighted density, the number density
//! is `f_n(r) = f_v(r) r⁻³ / ∫ f_v(s) s⁻³ ds` (each particle carries volume ∝ r³).
//!
//! Continuous distributions are sampled by inverting a tabulated number CDF
//! ([`Sampler`]): 4096 log-spaced nodes between the truncation bounds (plus the nodes of
//! a grading curve), exact CDF values at the nodes (closed forms through `erf` for the
//! normal and log-normal), linear interpolation between them. The CDF error of this
//! table is below 1e-5, far below what a Kolmogorov–Smirnov test can see with 10⁵
//! samples.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::PackError;

/// On what a size distribution's fractions are counted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Basis {
    /// Fractions of the number of particles.
    #[default]
    Number,
    /// Fractions of the solid volume (= mass for one density).
    Volume,
}

/// One point of a grading curve: the fraction (0..=1) of material finer than a sieve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GradingPoint {
    /// Sieve opening = particle diameter (m).
    pub diameter_m: f64,
    /// Cumulative fraction passing (0..=1) on the distribution's basis.
    pub passing: f64,
}

/// A particle size distribution. All sizes in metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum SizeDistribution {
    /// Every particle has the same radius.
    Mono {
        /// Radius (m).
        radius_m: f64,
    },
    /// Two radii; `fraction_large` of the particles (or of the volume) is large.
    Bi {
        /// The smaller radius (m).
        small_radius_m: f64,
        /// The larger radius (m).
        large_radius_m: f64,
        /// Fraction (0..=1) of large particles, counted on `basis`.
        fraction_large: f64,
        /// Number or volume.
        #[serde(default)]
        basis: Basis,
    },
    /// Radius uniform in `[min_radius_m, max_radius_m]` on `basis`.
    Uniform {
        /// Lower bound (m).
        min_radius_m: f64,
        /// Upper bound (m).
        max_radius_m: f64,
        /// Number or volume.
        #[serde(default)]
        basis: Basis,
    },
    /// Normal in radius, truncated to `[min_radius_m, max_radius_m]`.
    Normal {
        /// Mean of the untruncated normal (m).
        mean_radius_m: f64,
        /// Standard deviation of the untruncated normal (m).
        std_dev_m: f64,
        /// Lower truncation (m), > 0.
        min_radius_m: f64,
        /// Upper truncation (m).
        max_radius_m: f64,
        /// Number or volume.
        #[serde(default)]
        basis: Basis,
    },
    /// Log-normal in radius: ln r ~ N(ln median, sigma²), truncated.
    LogNormal {
        /// Median of the untruncated distribution (m).
        median_radius_m: f64,
        /// Standard deviation of ln r (dimensionless).
        sigma_ln: f64,
        /// Lower truncation (m), > 0.
        min_radius_m: f64,
        /// Upper truncation (m).
        max_radius_m: f64,
        /// Number or volume.
        #[serde(default)]
        basis: Basis,
    },
    /// A tabulated grading curve: diameters increasing, passing non-decreasing, the
    /// first point's passing is taken as 0 and the last's as 1 (it is renormalised);
    /// the CDF is linear in diameter between points. Sieve curves are by mass, so
    /// `basis` is normally [`Basis::Volume`].
    Grading {
        /// The curve, at least two points.
        points: Vec<GradingPoint>,
        /// Number or volume.
        #[serde(default)]
        basis: Basis,
    },
}

fn bad(field: &str, value: impl std::fmt::Display, why: &str) -> PackError {
    PackError::Invalid {
        field: field.to_string(),
        value: value.to_string(),
        reason: why.to_string(),
    }
}

fn check_radius(field: &str, r: f64) -> Result<(), PackError> {
    if !r.is_finite() || r <= 0.0 {
        return Err(bad(field, r, "must be a finite radius > 0 (m)"));
    }
    Ok(())
}

fn check_bounds(min: f64, max: f64) -> Result<(), PackError> {
    check_radius("distribution.min_radius_m", min)?;
    check_radius("distribution.max_radius_m", max)?;
    if max < min {
        return Err(bad(
            "distribution.max_radius_m",
            max,
            &format!("must be ≥ min_radius_m = {min}"),
        ));
    }
    Ok(())
}

/// Standard normal CDF Φ(x) (portable: `libm::erf`).
pub fn std_normal_cdf(x: f64) -> f64 {
    0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2))
}

impl SizeDistribution {
    /// Check the parameters; the error names the field and the value.
    pub fn validate(&self) -> Result<(), PackError> {
        match self {
            Self::Mono { radius_m } => check_radius("distribution.radius_m", *radius_m),
            Self::Bi {
                small_radius_m,
                large_radius_m,
                fraction_large,
                ..
            } => {
                check_radius("distribution.small_radius_m", *small_radius_m)?;
                check_radius("distribution.large_radius_m", *large_radius_m)?;
                if large_radius_m < small_radius_m {
                    return Err(bad(
                        "distribution.large_radius_m",
                        large_radius_m,
                        "must be ≥ small_radius_m",
                    ));
                }
                if !(0.0..=1.0).contains(fraction_large) {
                    return Err(bad(
                        "distribution.fraction_large",
                        fraction_large,
                        "must be in [0, 1]",
                    ));
                }
                Ok(())
            }
            Self::Uniform {
                min_radius_m,
                max_radius_m,
                ..
            } => check_bounds(*min_radius_m, *max_radius_m),
            Self::Normal {
                mean_radius_m,
                std_dev_m,
                min_radius_m,
                max_radius_m,
                ..
            } => {
                check_bounds(*min_radius_m, *max_radius_m)?;
                if !mean_radius_m.is_finite() {
                    return Err(bad(
                        "distribution.mean_radius_m",
                        mean_radius_m,
                        "must be finite",
                    ));
                }
                if !std_dev_m.is_finite() || *std_dev_m <= 0.0 {
                    return Err(bad(
                        "distribution.std_dev_m",
                        std_dev_m,
                        "must be finite and > 0",
                    ));
                }
                Ok(())
            }
            Self::LogNormal {
                median_radius_m,
                sigma_ln,
                min_radius_m,
                max_radius_m,
                ..
            } => {
                check_bounds(*min_radius_m, *max_radius_m)?;
                check_radius("distribution.median_radius_m", *median_radius_m)?;
                if !sigma_ln.is_finite() || *sigma_ln <= 0.0 {
                    return Err(bad(
                        "distribution.sigma_ln",
                        sigma_ln,
                        "must be finite and > 0",
                    ));
                }
                Ok(())
            }
            Self::Grading { points, .. } => {
                if points.len() < 2 {
                    return Err(bad(
                        "distribution.points",
                        points.len(),
                        "needs at least 2 points",
                    ));
                }
                for (i, p) in points.iter().enumerate() {
                    if !p.diameter_m.is_finite() || p.diameter_m <= 0.0 {
                        return Err(bad(
                            &format!("distribution.points[{i}].diameter_m"),
                            p.diameter_m,
                            "must be finite and > 0",
                        ));
                    }
                    if !(0.0..=1.0).contains(&p.passing) {
                        return Err(bad(
                            &format!("distribution.points[{i}].passing"),
                            p.passing,
                            "must be in [0, 1]",
                        ));
                    }
                    if i > 0 {
                        let q = points[i - 1];
                        if p.diameter_m <= q.diameter_m {
                            return Err(bad(
                                &format!("distribution.points[{i}].diameter_m"),
                                p.diameter_m,
                                "diameters must increase",
                            ));
                        }
                        if p.passing < q.passing {
                            return Err(bad(
                                &format!("distribution.points[{i}].passing"),
                                p.passing,
                                "passing must not decrease",
                            ));
                        }
                    }
                }
                if points.last().unwrap().passing <= points[0].passing {
                    return Err(bad(
                        "distribution.points",
                        "flat curve",
                        "passing must rise between the first and the last point",
                    ));
                }
                Ok(())
            }
        }
    }

    /// Smallest radius the distribution can produce (m).
    pub fn min_radius_m(&self) -> f64 {
        match self {
            Self::Mono { radius_m } => *radius_m,
            Self::Bi { small_radius_m, .. } => *small_radius_m,
            Self::Uniform { min_radius_m, .. }
            | Self::Normal { min_radius_m, .. }
            | Self::LogNormal { min_radius_m, .. } => *min_radius_m,
            Self::Grading { points, .. } => 0.5 * points[0].diameter_m,
        }
    }

    /// Largest radius the distribution can produce (m).
    pub fn max_radius_m(&self) -> f64 {
        match self {
            Self::Mono { radius_m } => *radius_m,
            Self::Bi { large_radius_m, .. } => *large_radius_m,
            Self::Uniform { max_radius_m, .. }
            | Self::Normal { max_radius_m, .. }
            | Self::LogNormal { max_radius_m, .. } => *max_radius_m,
            Self::Grading { points, .. } => 0.5 * points.last().unwrap().diameter_m,
        }
    }

    /// The basis the distribution is stated on.
    pub fn basis(&self) -> Basis {
        match self {
            Self::Mono { .. } => Basis::Number,
            Self::Bi { basis, .. }
            | Self::Uniform { basis, .. }
            | Self::Normal { basis, .. }
            | Self::LogNormal { basis, .. }
            | Self::Grading { basis, .. } => *basis,
        }
    }

    /// CDF on the distribution's own basis, at radius `r` (m), for continuous kinds.
    /// For `Mono` and `Bi` it is the step function.
    pub fn cdf_on_basis(&self, r: f64) -> f64 {
        let (lo, hi) = (self.min_radius_m(), self.max_radius_m());
        if r < lo {
            return 0.0;
        }
        if r >= hi {
            return 1.0;
        }
        match self {
            Self::Mono { .. } => 1.0,
            Self::Bi { fraction_large, .. } => 1.0 - fraction_large,
            Self::Uniform { .. } => (r - lo) / (hi - lo),
            Self::Normal {
                mean_radius_m,
                std_dev_m,
                ..
            } => {
                let f = |x: f64| std_normal_cdf((x - mean_radius_m) / std_dev_m);
                let (a, b) = (f(lo), f(hi));
                ((f(r) - a) / (b - a)).clamp(0.0, 1.0)
            }
            Self::LogNormal {
                median_radius_m,
                sigma_ln,
                ..
            } => {
                let f = |x: f64| std_normal_cdf((x / median_radius_m).ln() / sigma_ln);
                let (a, b) = (f(lo), f(hi));
                ((f(r) - a) / (b - a)).clamp(0.0, 1.0)
            }
            Self::Grading { points, .. } => {
                let d = 2.0 * r;
                let p0 = points[0].passing;
                let p1 = points.last().unwrap().passing;
                let k = points.partition_point(|p| p.diameter_m <= d);
                let (a, b) = (points[k - 1], points[k]);
                let t = (d - a.diameter_m) / (b.diameter_m - a.diameter_m);
                let p = a.passing + t * (b.passing - a.passing);
                (p - p0) / (p1 - p0)
            }
        }
    }

    /// The number-basis CDF at `r`, whatever the stated basis (what a list of sampled
    /// radii should follow; used by the Kolmogorov–Smirnov tests).
    pub fn number_cdf(&self, r: f64) -> f64 {
        match self.basis() {
            Basis::Number => self.cdf_on_basis(r),
            Basis::Volume => Sampler::new(self).number_cdf(r),
        }
    }

    /// A sampler drawing radii by number.
    pub fn sampler(&self) -> Sampler {
        Sampler::new(self)
    }
}

/// Draws radii (m) by number from a [`SizeDistribution`].
#[derive(Clone, Debug)]
pub enum Sampler {
    /// One radius.
    Mono(f64),
    /// Two radii and the number probability of the large one.
    Bi {
        /// Small radius (m).
        small: f64,
        /// Large radius (m).
        large: f64,
        /// Probability that a particle is large.
        p_large: f64,
    },
    /// Tabulated number CDF: `cdf[k]` at radius `r[k]`, piecewise linear.
    Table {
        /// Nodes (m), increasing.
        r: Vec<f64>,
        /// Number CDF at the nodes, from 0 to 1.
        cdf: Vec<f64>,
    },
}

const TABLE_INTERVALS: usize = 4096;

impl Sampler {
    /// Build the sampler (a table of the number CDF for continuous distributions).
    pub fn new(d: &SizeDistribution) -> Self {
        match d {
            SizeDistribution::Mono { radius_m } => Self::Mono(*radius_m),
            SizeDistribution::Bi {
                small_radius_m,
                large_radius_m,
                fraction_large,
                basis,
            } => {
                let p_large = match basis {
                    Basis::Number => *fraction_large,
                    Basis::Volume => {
                        let nl = fraction_large / large_radius_m.powi(3);
                        let ns = (1.0 - fraction_large) / small_radius_m.powi(3);
                        nl / (nl + ns)
                    }
                };
                Self::Bi {
                    small: *small_radius_m,
                    large: *large_radius_m,
                    p_large,
                }
            }
            _ => {
                let (lo, hi) = (d.min_radius_m(), d.max_radius_m());
                if hi <= lo {
                    return Self::Mono(lo);
                }
                let mut r: Vec<f64> = (0..=TABLE_INTERVALS)
                    .map(|k| lo * (hi / lo).powf(k as f64 / TABLE_INTERVALS as f64))
                    .collect();
                if let SizeDistribution::Grading { points, .. } = d {
                    r.extend(points.iter().map(|p| 0.5 * p.diameter_m));
                    r.sort_by(f64::total_cmp);
                    r.dedup_by(|a, b| (*a - *b).abs() <= 1e-14 * b.abs());
                }
                r[0] = lo;
                *r.last_mut().unwrap() = hi;
                let fb: Vec<f64> = r.iter().map(|&x| d.cdf_on_basis(x)).collect();
                let mut cdf = vec![0.0; r.len()];
                match d.basis() {
                    Basis::Number => cdf.copy_from_slice(&fb),
                    Basis::Volume => {
                        // dF_n ∝ dF_v / r³ (midpoint rule on each interval).
                        for k in 1..r.len() {
                            let rm = 0.5 * (r[k] + r[k - 1]);
                            cdf[k] = cdf[k - 1] + (fb[k] - fb[k - 1]).max(0.0) / (rm * rm * rm);
                        }
                    }
                }
                let total = *cdf.last().unwrap();
                for c in &mut cdf {
                    *c /= total;
                }
                *cdf.last_mut().unwrap() = 1.0;
                cdf[0] = 0.0;
                Self::Table { r, cdf }
            }
        }
    }

    /// Draw one radius (m).
    pub fn sample<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match self {
            Self::Mono(r) => *r,
            Self::Bi {
                small,
                large,
                p_large,
            } => {
                if rng.random::<f64>() < *p_large {
                    *large
                } else {
                    *small
                }
            }
            Self::Table { r, cdf } => {
                let u: f64 = rng.random();
                let k = cdf.partition_point(|&c| c <= u).clamp(1, cdf.len() - 1);
                let (c0, c1) = (cdf[k - 1], cdf[k]);
                let t = if c1 > c0 { (u - c0) / (c1 - c0) } else { 0.5 };
                r[k - 1] + t * (r[k] - r[k - 1])
            }
        }
    }

    /// Number CDF at radius `r` (m).
    pub fn number_cdf(&self, x: f64) -> f64 {
        match self {
            Self::Mono(r) => {
                if x >= *r {
                    1.0
                } else {
                    0.0
                }
            }
            Self::Bi {
                small,
                large,
                p_large,
            } => {
                if x >= *large {
                    1.0
                } else if x >= *small {
                    1.0 - p_large
                } else {
                    0.0
                }
            }
            Self::Table { r, cdf } => {
                if x <= r[0] {
                    return 0.0;
                }
                if x >= *r.last().unwrap() {
                    return 1.0;
                }
                let k = r.partition_point(|&v| v <= x).clamp(1, r.len() - 1);
                let t = (x - r[k - 1]) / (r[k] - r[k - 1]);
                cdf[k - 1] + t * (cdf[k] - cdf[k - 1])
            }
        }
    }

    /// Mean particle volume by number, E[4/3 π r³] (m³).
    pub fn mean_volume_m3(&self) -> f64 {
        let v = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        match self {
            Self::Mono(r) => v(*r),
            Self::Bi {
                small,
                large,
                p_large,
            } => p_large * v(*large) + (1.0 - p_large) * v(*small),
            Self::Table { r, cdf } => {
                // Uniform within each interval: E[r³] = (b⁴ - a⁴) / (4 (b - a)).
                let mut m = 0.0;
                for k in 1..r.len() {
                    let (a, b) = (r[k - 1], r[k]);
                    let e3 = (b.powi(4) - a.powi(4)) / (4.0 * (b - a));
                    m += (cdf[k] - cdf[k - 1]) * e3;
                }
                4.0 / 3.0 * std::f64::consts::PI * m
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn uniform_by_volume_favours_small_by_number() {
        let d = SizeDistribution::Uniform {
            min_radius_m: 1e-3,
            max_radius_m: 2e-3,
            basis: Basis::Volume,
        };
        let s = d.sampler();
        // Number CDF at the midpoint: ∫_1^1.5 r⁻³ / ∫_1^2 r⁻³ = (1 - 1/2.25) / (1 - 1/4).
        let expect = (1.0 - 1.0 / 2.25) / 0.75;
        assert!((s.number_cdf(1.5e-3) - expect).abs() < 1e-5);
        let mut rng = rand::rngs::ChaCha8Rng::seed_from_u64(1);
        let x = s.sample(&mut rng);
        assert!((1e-3..=2e-3).contains(&x));
    }

    #[test]
    fn grading_curve_cdf_is_linear_between_points() {
        let d = SizeDistribution::Grading {
            points: vec![
                GradingPoint {
                    diameter_m: 1e-3,
                    passing: 0.0,
                },
                GradingPoint {
                    diameter_m: 2e-3,
                    passing: 0.5,
                },
                GradingPoint {
                    diameter_m: 4e-3,
                    passing: 1.0,
                },
            ],
            basis: Basis::Number,
        };
        d.validate().unwrap();
        assert!((d.cdf_on_basis(0.75e-3) - 0.25).abs() < 1e-12);
        assert!((d.sampler().number_cdf(1.5e-3) - 0.75).abs() < 1e-9);
    }

    #[test]
    fn bad_radius_names_the_field() {
        let e = SizeDistribution::Mono { radius_m: -1.0 }
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("distribution.radius_m"));
        assert!(e.to_string().contains("-1"));
    }
}

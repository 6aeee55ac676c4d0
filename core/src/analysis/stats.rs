//! formlog's 95 % intervals, in one place: the normal and Student t quantiles, the
//! interval of a mean and of paired differences (Student t), Wilson's interval of a
//! proportion, the interval of a standard deviation, and the profile interval of a fitted
//! parameter. Every 95 % interval formlog prints or writes comes from here.

/// The 97.5 % quantile of the standard normal: the half-width of a two-sided 95 % normal
/// interval, in standard errors.
pub const Z975: f64 = 1.959_963_984_540_054;

/// The 95 % quantile of χ² with one degree of freedom (Z975²): how far a sum of squares
/// over the noise variance may rise above its minimum inside a 95 % profile interval.
pub const CHI2_1_95: f64 = Z975 * Z975;

/// Degrees of freedom from which [`t975`] uses the Cornish–Fisher expansion, whose
/// error there is below 10⁻¹², instead of inverting the distribution function.
const EXPANDED_FROM: u64 = 1000;

/// The 97.5 % quantile of Student's t with `df` degrees of freedom (infinite for 0):
/// the distribution function inverted by bisection to the last bit up to 1000 degrees of
/// freedom, the Cornish–Fisher expansion beyond.
pub fn t975(df: u64) -> f64 {
    match df {
        0 => f64::INFINITY,
        1..EXPANDED_FROM => {
            let (mut below, mut above) = (0.0, 1.0);
            while t_upper_tail(above, df) > 0.025 {
                (below, above) = (above, 2.0 * above);
            }
            loop {
                let mid = 0.5 * (below + above);
                if mid <= below || mid >= above {
                    return above;
                }
                if t_upper_tail(mid, df) > 0.025 {
                    below = mid;
                } else {
                    above = mid;
                }
            }
        }
        _ => cornish_fisher(df),
    }
}

/// The Cornish–Fisher expansion of the 97.5 % quantile of Student's t to the fourth power
/// of 1/df.
fn cornish_fisher(df: u64) -> f64 {
    let (z, n) = (Z975, df as f64);
    let z2 = z * z;
    let (z3, z5, z7, z9) = (z2 * z, z2 * z2 * z, z2 * z2 * z2 * z, z2 * z2 * z2 * z2 * z);
    z + (z3 + z) / (4.0 * n)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * n * n)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * n * n * n)
        + (79.0 * z9 + 776.0 * z7 + 1482.0 * z5 - 1920.0 * z3 - 945.0 * z) / (92_160.0 * n * n * n * n)
}

/// P(T > t) for Student's t with `df` degrees of freedom and t ≥ 0: half the regularized
/// incomplete beta function I_x(df/2, 1/2) at x = df / (df + t²).
fn t_upper_tail(t: f64, df: u64) -> f64 {
    let n = df as f64;
    0.5 * incomplete_beta(0.5 * n, 0.5, n / (n + t * t))
}

/// The regularized incomplete beta function I_x(a, b), by its continued fraction on the
/// side of x where it converges fast.
fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = libm::exp(
        libm::lgamma(a + b) - libm::lgamma(a) - libm::lgamma(b) + a * libm::log(x) + b * libm::log(1.0 - x),
    );
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_fraction(b, a, 1.0 - x) / b
    }
}

/// The continued fraction of I_x(a, b), evaluated by the modified Lentz method.
fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let away = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (mut c, mut d) = (1.0, 1.0 / away(1.0 - (a + b) * x / (a + 1.0)));
    let mut h = d;
    for m in 1..=10_000 {
        let m = f64::from(m);
        let even = m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
        d = 1.0 / away(1.0 + even * d);
        c = away(1.0 + even / c);
        h *= d * c;
        let odd = -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
        d = 1.0 / away(1.0 + odd * d);
        c = away(1.0 + odd / c);
        h *= d * c;
        if (d * c - 1.0).abs() < f64::EPSILON {
            break;
        }
    }
    h
}

/// The half-width of the 95 % Student t interval of a mean of `n` values whose sample
/// standard deviation (n − 1 in the denominator) is `std`; `None` below two values.
pub fn mean_half_width(std: f64, n: usize) -> Option<f64> {
    (n >= 2).then(|| t975(n as u64 - 1) * std / libm::sqrt(n as f64))
}

/// The mean of `values` and the half-width of its 95 % Student t interval; `None` below
/// two values.
pub fn mean_interval(values: &[f64]) -> Option<(f64, f64)> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    Some((mean, mean_half_width(libm::sqrt(var), n)?))
}

/// The mean of the paired differences `a[k] − b[k]` and the half-width of its 95 %
/// interval (Student t, n − 1 degrees of freedom); `None` for fewer than two pairs or
/// lists of different lengths.
pub fn paired_interval(a: &[f64], b: &[f64]) -> Option<(f64, f64)> {
    if a.len() != b.len() {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(a, b)| a - b).collect();
    mean_interval(&d)
}

/// A proportion k/n with its Wilson 95 % interval, (p, lower, upper): sound near 0, where
/// losses are. `None` for n = 0.
pub fn wilson(k: u64, n: u64) -> Option<(f64, f64, f64)> {
    if n == 0 {
        return None;
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z975 * Z975;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z975 * libm::sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / (1.0 + z2 / n);
    // At k = 0 (k = n) the lower (upper) end is 0 (1) exactly; computed, it comes out a
    // rounding error away, which would exclude a true loss of 0.
    let lo = if k == 0.0 { 0.0 } else { (centre - half).max(0.0) };
    let hi = if k == n { 1.0 } else { (centre + half).min(1.0) };
    Some((p, lo, hi))
}

/// The 95 % interval of a standard deviation `sigma` estimated on `dof` ≥ 1 degrees of
/// freedom: σ(1 ± Z975/√(2·dof)), the normal approximation of χ², the lower end at least 0.
pub fn sigma_interval(sigma: f64, dof: usize) -> (f64, f64) {
    let rel = Z975 / libm::sqrt(2.0 * dof as f64);
    (sigma * (1.0 - rel).max(0.0), sigma * (1.0 + rel))
}

/// The 95 % profile interval of a parameter fitted at `at` by minimizing `f` over
/// `range`: where `f` rises through `limit` (the minimum plus [`CHI2_1_95`] noise
/// variances) on each side, by bisection; an end stays at the range's edge when `f` does
/// not reach the limit there (the data do not bound that side).
pub fn profile_interval(f: &dyn Fn(f64) -> f64, at: f64, range: (f64, f64), limit: f64) -> (f64, f64) {
    (crossing(f, at, range.0, limit), crossing(f, at, range.1, limit))
}

/// Where `f` rises through `limit` between `from` (below it) and `edge`, to 2⁻¹⁶ of the
/// distance; `edge` when `f` stays below.
fn crossing(f: &dyn Fn(f64) -> f64, from: f64, edge: f64, limit: f64) -> f64 {
    if f(edge) <= limit {
        return edge;
    }
    let (mut inside, mut outside) = (from, edge);
    for _ in 0..16 {
        let mid = (inside + outside) / 2.0;
        if f(mid) <= limit {
            inside = mid;
        } else {
            outside = mid;
        }
    }
    (inside + outside) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_their_closed_forms_and_the_tables() {
        // One degree of freedom is the Cauchy distribution: tan(π(0.975 − 0.5)).
        let cauchy = libm::tan(std::f64::consts::PI * 0.475);
        assert!((t975(1) - cauchy).abs() < 1e-12 * cauchy, "{} {cauchy}", t975(1));
        // Two: (2p − 1)/√(2p(1 − p)) = 0.95/√0.04875.
        let two = 0.95 / libm::sqrt(0.04875);
        assert!((t975(2) - two).abs() < 1e-12 * two, "{} {two}", t975(2));
        // Standard tables, to six decimals.
        let tables = [(4, 2.776445), (10, 2.228139), (30, 2.042272), (31, 2.039513), (40, 2.021075)];
        for (df, t) in tables.into_iter().chain([(60, 2.000298), (120, 1.979930)]) {
            assert!((t975(df) - t).abs() < 1e-6, "t({df}) = {} not {t}", t975(df));
        }
        // Where the expansion takes over, it agrees with the inverted distribution function;
        // far out, the quantile is the normal's 1.959964.
        assert!((t975(999) - cornish_fisher(999)).abs() < 1e-12, "{} {}", t975(999), cornish_fisher(999));
        assert!((t975(1000) - 1.962339).abs() < 1e-6, "{}", t975(1000));
        assert!((t975(100_000_000) - Z975).abs() < 1e-7);
        assert!(t975(0).is_infinite());
    }

    #[test]
    fn paired_intervals_by_hand() {
        // Differences 1, 3: mean 2, std √2, error 1, t(1) = 12.706205.
        let (m, h) = paired_interval(&[1.0, 4.0], &[0.0, 1.0]).unwrap();
        assert!((m - 2.0).abs() < 1e-12 && (h - 12.706205).abs() < 1e-6, "{m} {h}");
        // Differences 1..5: mean 3, std √2.5, error √(2.5/5), t(4) = 2.776445: 1.963243.
        let (m, h) = paired_interval(&[11.0, 12.0, 13.0, 14.0, 15.0], &[10.0; 5]).unwrap();
        assert!((m - 3.0).abs() < 1e-12 && (h - 1.963243).abs() < 1e-6, "{m} {h}");
        // A constant shift has no spread: the interval is the shift alone.
        let (m, h) = paired_interval(&[0.7, 0.5, 0.9], &[0.6, 0.4, 0.8]).unwrap();
        assert!((m - 0.1).abs() < 1e-12 && h < 1e-12, "{m} {h}");
        assert_eq!(paired_interval(&[1.0], &[0.0]), None);
        assert_eq!(paired_interval(&[1.0, 2.0], &[0.0]), None);
        assert_eq!(mean_half_width(1.0, 1), None);
    }

    #[test]
    fn a_proportion_s_interval_is_wilson_s() {
        // 5 of 100: Wilson's 95 % interval is 0.0215–0.1118 (worked by hand).
        let (p, lo, hi) = wilson(5, 100).unwrap();
        assert_eq!(p, 0.05);
        assert!((lo - 0.02154).abs() < 1e-4 && (hi - 0.11175).abs() < 1e-4, "{lo} {hi}");
        let (_, lo0, hi0) = wilson(0, 1000).unwrap();
        // None of 1000: the upper end is z²/(n + z²) = 3.8415/1003.84 = 0.003827.
        assert!(lo0 == 0.0 && (hi0 - 0.003_827).abs() < 1e-6, "{lo0} {hi0}");
        assert_eq!(wilson(0, 0), None);
    }

    #[test]
    fn a_sigma_s_interval_narrows_with_the_root_of_its_degrees_of_freedom() {
        // 200 degrees of freedom: 1.959964/20 = 0.098 either side.
        let (lo, hi) = sigma_interval(2.0, 200);
        assert!((lo - 2.0 * (1.0 - 0.0979982)).abs() < 1e-6 && (hi - 2.0 * 1.0979982).abs() < 1e-6);
        assert_eq!(sigma_interval(2.0, 1).0, 0.0, "a lower end below 0 is 0");
    }

    #[test]
    fn a_profile_interval_is_where_the_cost_crosses_its_limit() {
        // (x − 1)² crosses 0.25 at 0.5 and 1.5; on [0, 1.2] the right side stays below.
        let f = |x: f64| (x - 1.0) * (x - 1.0);
        let (lo, hi) = profile_interval(&f, 1.0, (0.0, 3.0), 0.25);
        assert!((lo - 0.5).abs() < 1e-4 && (hi - 1.5).abs() < 1e-4, "{lo} {hi}");
        assert_eq!(profile_interval(&f, 1.0, (0.0, 1.2), 0.25).1, 1.2);
        assert!((CHI2_1_95 - 3.841459).abs() < 1e-6);
    }
}

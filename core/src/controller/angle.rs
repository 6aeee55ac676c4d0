//! Angle helpers. Every transcendental call in formlog goes through `libm`, so results are
//! bit-identical on every machine (docs/RULES.md §3).

use std::f64::consts::PI;

/// Wraps an angle to (−π, π].
pub fn wrap(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let mut w = libm::remainder(a, 2.0 * PI);
    if w <= -PI {
        w += 2.0 * PI;
    }
    w
}

/// `sin` and `cos` of an angle.
pub fn sin_cos(a: f64) -> (f64, f64) {
    // One argument reduction for both.
    libm::sincos(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_maps_into_half_open_interval() {
        assert_eq!(wrap(0.5), 0.5);
        assert_eq!(wrap(PI), PI);
        assert!((wrap(-PI) - PI).abs() < 1e-15);
        assert!((wrap(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap(-7.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((wrap(20.0 * PI + 0.1) - 0.1).abs() < 1e-12);
    }
}

//! The grid of a sweep: `--vary KEY=SPEC` axes (a list or a range of values), the points
//! they span, and the `--shard K/N` share of them one process computes.

use crate::config::limits::MAX_SWEEP_POINTS;

/// A `--vary` or `--shard` argument that cannot be used; the message names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// A `--vary KEY=SPEC` that does not parse or breaks a limit.
    #[error("--vary {arg}: {detail}")]
    Vary {
        /// The argument as given.
        arg: String,
        /// What is wrong and what is allowed.
        detail: String,
    },
    /// A `--shard K/N` that does not parse.
    #[error("--shard {arg}: {detail}")]
    Shard {
        /// The argument as given.
        arg: String,
        /// What is wrong and what is allowed.
        detail: String,
    },
}

/// What a SPEC may be, for error messages.
const SPEC_FORMS: &str = "give a list (1e-5,1e-4,1e-3) or a range A:B:lin:N or A:B:log:N";

/// One varied key and its values, in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The scenario key, dotted as for `--set` (`controller.v0`).
    pub key: String,
    /// The values, finite, at least one.
    pub values: Vec<f64>,
}

impl Axis {
    /// Parses `KEY=SPEC`. SPEC is a comma-separated list of numbers (`1e-5,1e-4,1e-3`) or a
    /// range `A:B:lin:N` (N evenly spaced values from A to B) or `A:B:log:N` (N values
    /// evenly spaced in log10, A and B > 0). A range needs N ≥ 2 and A ≠ B; its ends are
    /// exactly A and B, and the values between are rounded to 15 significant digits, so
    /// decades and simple steps are exact (`1e-6:1e-2:log:5` gives 1e-6, 1e-5, …, 1e-2;
    /// `0.2:1.0:lin:5` gives 0.2, 0.4, 0.6, 0.8, 1).
    pub fn parse(arg: &str) -> Result<Axis, SpecError> {
        let bad = |detail: String| SpecError::Vary { arg: arg.to_string(), detail };
        let (key, spec) = arg.split_once('=').ok_or_else(|| {
            bad(format!("expected KEY=SPEC, for example controller.v0=1e-5,1e-4; {SPEC_FORMS}"))
        })?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(bad("the key must be dotted names like controller.v0".into()));
        }
        let values = if spec.contains(':') { range(spec) } else { list(spec) }.map_err(bad)?;
        Ok(Axis { key: key.to_string(), values })
    }
}

/// A finite number, or what is wrong with `text`.
fn number(text: &str) -> Result<f64, String> {
    let t = text.trim();
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("`{t}` is not a finite number")),
        Err(_) if t.is_empty() => Err(format!("an empty value; {SPEC_FORMS}")),
        Err(_) => Err(format!("`{t}` is not a number; {SPEC_FORMS}")),
    }
}

fn list(spec: &str) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = spec.split(',').collect();
    if parts.len() as u64 > MAX_SWEEP_POINTS {
        return Err(format!("{} values; at most {MAX_SWEEP_POINTS} (the sweep points limit)", parts.len()));
    }
    parts.into_iter().map(number).collect()
}

fn range(spec: &str) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = spec.split(':').map(str::trim).collect();
    let [a, b, scale, n] = parts[..] else {
        return Err(format!("a range has four parts A:B:SCALE:N, got {}; {SPEC_FORMS}", parts.len()));
    };
    let (a, b) = (number(a)?, number(b)?);
    let n: u64 = n.parse().map_err(|_| format!("the count `{n}` is not a whole number"))?;
    if !(2..=MAX_SWEEP_POINTS).contains(&n) {
        return Err(format!("the count must be in 2..={MAX_SWEEP_POINTS} (the sweep points limit), got {n}"));
    }
    if a == b {
        return Err(format!("a range needs two different ends, got {a} twice (one value is a list: {a})"));
    }
    let at = |k: u64| k as f64 / (n - 1) as f64;
    let values: Vec<f64> = match scale {
        "lin" => (0..n).map(|k| a + (b - a) * at(k)).collect(),
        "log" => {
            if a <= 0.0 || b <= 0.0 {
                return Err(format!("a log range needs ends > 0, got {a} and {b}"));
            }
            let (la, lb) = (libm::log10(a), libm::log10(b));
            (0..n).map(|k| libm::pow(10.0, la + (lb - la) * at(k))).collect()
        }
        other => return Err(format!("the scale `{other}` is neither lin nor log")),
    };
    let last = values.len() - 1;
    Ok(values
        .into_iter()
        .enumerate()
        .map(|(k, v)| match k {
            0 => a,
            k if k == last => b,
            _ => tidy(v),
        })
        .collect())
}

/// `v` rounded to 15 significant digits: 9.999999999999999e-5 becomes 1e-4.
fn tidy(v: f64) -> f64 {
    format!("{v:.14e}").parse().unwrap_or(v)
}

/// The points of a sweep: every combination of the axes' values, the last axis varying
/// fastest (as nested loops in the order the `--vary` were given).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    axes: Vec<Axis>,
    len: u64,
}

impl Grid {
    /// The grid of `axes`: at least one, each key once, at most [`MAX_SWEEP_POINTS`] points.
    pub fn new(axes: Vec<Axis>) -> Result<Grid, SpecError> {
        let vary = |a: &Axis, detail: String| SpecError::Vary { arg: a.key.clone(), detail };
        let mut len: u64 = 1;
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.key == a.key) {
                return Err(vary(a, "the key is varied twice; give all its values in one --vary".into()));
            }
            len = len.saturating_mul(a.values.len() as u64);
            if len > MAX_SWEEP_POINTS {
                return Err(vary(
                    a,
                    format!(
                        "the grid reaches {len} points; at most {MAX_SWEEP_POINTS} (the sweep points limit)"
                    ),
                ));
            }
        }
        if axes.is_empty() {
            return Err(SpecError::Vary {
                arg: String::new(),
                detail: "give at least one --vary KEY=SPEC".into(),
            });
        }
        Ok(Grid { axes, len })
    }

    /// The axes, in the order given.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// The number of points.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Always false: a grid has at least one point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The values of point `index` (< [`Grid::len`]), one per axis.
    pub fn values(&self, index: u64) -> Vec<f64> {
        let mut rest = index;
        let mut out = vec![0.0; self.axes.len()];
        for (slot, a) in out.iter_mut().zip(&self.axes).rev() {
            let n = a.values.len() as u64;
            *slot = a.values[(rest % n) as usize];
            rest /= n;
        }
        out
    }

    /// The `KEY=VALUE` overrides of point `index`, for the scenario loader.
    pub fn assignments(&self, index: u64) -> Vec<String> {
        self.axes
            .iter()
            .zip(self.values(index))
            .map(|(a, v)| format!("{}={}", a.key, toml_number(v)))
            .collect()
    }
}

/// A finite value as TOML: whole numbers as integers (so an integer key such as
/// `run.seed` takes them; a float key accepts an integer too), others in Rust's
/// shortest round-trip form (`1e-5`, `0.25`).
pub fn toml_number(v: f64) -> String {
    // Below 2^53 every whole f64 is an exact i64.
    if v.fract() == 0.0 && v.abs() < 9.0e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:?}")
    }
}

/// The share of a grid one process computes: points `K − 1`, `K − 1 + N`, … (dealt
/// round-robin, so neighbouring points, which cost alike, spread over the shards).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based shard number K.
    pub k: u64,
    /// Number of shards N.
    pub n: u64,
}

impl Shard {
    /// The whole grid in one process.
    pub const WHOLE: Shard = Shard { k: 1, n: 1 };

    /// Parses `K/N` with 1 ≤ K ≤ N ≤ [`MAX_SWEEP_POINTS`].
    pub fn parse(arg: &str) -> Result<Shard, SpecError> {
        let bad = |detail: String| SpecError::Shard { arg: arg.to_string(), detail };
        let (k, n) = arg.split_once('/').ok_or_else(|| bad("expected K/N, for example 2/8".into()))?;
        let whole = |s: &str| {
            s.trim().parse::<u64>().map_err(|_| bad(format!("`{s}` is not a whole number; expected K/N")))
        };
        let (k, n) = (whole(k)?, whole(n)?);
        if !(1..=MAX_SWEEP_POINTS).contains(&n) || !(1..=n).contains(&k) {
            return Err(bad(format!("K/N needs 1 ≤ K ≤ N ≤ {MAX_SWEEP_POINTS}, got K = {k}, N = {n}")));
        }
        Ok(Shard { k, n })
    }

    /// True if point `index` is this shard's.
    pub fn owns(&self, index: u64) -> bool {
        index % self.n == self.k - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(arg: &str) -> Vec<f64> {
        Axis::parse(arg).unwrap().values
    }

    fn detail(arg: &str) -> String {
        Axis::parse(arg).unwrap_err().to_string()
    }

    #[test]
    fn a_list_keeps_its_values_and_order() {
        let a = Axis::parse("controller.v0=1e-3, 1e-5,1e-4").unwrap();
        assert_eq!(a.key, "controller.v0");
        assert_eq!(a.values, [1e-3, 1e-5, 1e-4]);
        assert_eq!(values("controller.t_max=2"), [2.0]);
    }

    #[test]
    fn ranges_as_documented() {
        assert_eq!(values("k=0.2:1.0:lin:5"), [0.2, 0.4, 0.6, 0.8, 1.0]);
        assert_eq!(values("k=1e-6:1e-2:log:5"), [1e-6, 1e-5, 1e-4, 1e-3, 1e-2]);
        assert_eq!(values("k=1:-1:lin:3"), [1.0, 0.0, -1.0]);
        // Four decades in 13 values: every third is a decade, exactly.
        let v = values("k=1e-6:1e-2:log:13");
        assert_eq!(v.len(), 13);
        assert_eq!([v[0], v[3], v[6], v[9], v[12]], [1e-6, 1e-5, 1e-4, 1e-3, 1e-2]);
        // The steps between are 10^(1/3): 2.15443469003188e-6 to 15 digits.
        assert_eq!(v[1], 2.15443469003188e-6);
        for w in v.windows(2) {
            assert!((w[1] / w[0] - libm::pow(10.0, 1.0 / 3.0)).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_specs_say_what_is_allowed() {
        let cases = [
            ("controller.v0", "expected KEY=SPEC"),
            ("=1,2", "dotted names"),
            ("a..b=1", "dotted names"),
            ("k=", "an empty value"),
            ("k=1,,2", "an empty value"),
            ("k=fast", "`fast` is not a number"),
            ("k=1,inf", "`inf` is not a finite number"),
            ("k=1:2:lin", "four parts"),
            ("k=1:2:cubic:3", "neither lin nor log"),
            ("k=0:1:log:3", "ends > 0"),
            ("k=1:2:lin:1", "count must be in 2..="),
            ("k=1:2:lin:x", "not a whole number"),
            ("k=1:1:lin:3", "two different ends"),
            ("k=1:2:lin:100001", "the sweep points limit"),
        ];
        for (arg, want) in cases {
            let msg = detail(arg);
            assert!(msg.starts_with(&format!("--vary {arg}: ")), "{arg}: {msg}");
            assert!(msg.contains(want), "{arg}: {msg}");
            assert!(!msg.contains('\n'));
        }
    }

    #[test]
    fn grid_points_run_the_last_axis_fastest() {
        let g = Grid::new(vec![Axis::parse("a=1,2").unwrap(), Axis::parse("b=10,20,30").unwrap()]).unwrap();
        assert_eq!(g.len(), 6);
        let all: Vec<Vec<f64>> = (0..6).map(|i| g.values(i)).collect();
        assert_eq!(
            all,
            [[1.0, 10.0], [1.0, 20.0], [1.0, 30.0], [2.0, 10.0], [2.0, 20.0], [2.0, 30.0]]
                .map(|p| p.to_vec())
        );
        assert_eq!(g.assignments(4), ["a=2", "b=20"]);
    }

    #[test]
    fn grid_refuses_a_key_twice_and_too_many_points() {
        let twice = Grid::new(vec![Axis::parse("a=1").unwrap(), Axis::parse("a=2").unwrap()]);
        assert!(twice.unwrap_err().to_string().contains("varied twice"));
        let big = |key: &str, n: u64| Axis::parse(&format!("{key}=1:2:lin:{n}")).unwrap();
        // 1000 × 100 = the limit itself is fine; one more axis value is not.
        assert_eq!(Grid::new(vec![big("a", 1000), big("b", 100)]).unwrap().len(), MAX_SWEEP_POINTS);
        let over = Grid::new(vec![big("a", 1000), big("b", 101)]).unwrap_err().to_string();
        assert!(over.contains("101000 points"), "{over}");
    }

    #[test]
    fn toml_numbers_parse_back_to_the_same_value() {
        assert_eq!(toml_number(3.0), "3");
        assert_eq!(toml_number(1e-5), "1e-5");
        assert_eq!(toml_number(-0.25), "-0.25");
        assert_eq!(toml_number(1e300), "1e300");
        for v in [1e-5, 0.1, 2.15443469003188e-6, -3.0, 1e300] {
            let t: toml::Table = format!("v = {}", toml_number(v)).parse().unwrap();
            assert_eq!(t["v"].as_float().or(t["v"].as_integer().map(|i| i as f64)), Some(v));
        }
    }

    #[test]
    fn shards_deal_every_point_to_exactly_one() {
        for n in [1u64, 2, 3, 7] {
            for i in 0..50u64 {
                let owners = (1..=n).filter(|&k| Shard { k, n }.owns(i)).count();
                assert_eq!(owners, 1, "point {i} of {n} shards");
            }
        }
        assert_eq!(Shard::parse("2/3").unwrap(), Shard { k: 2, n: 3 });
        for bad in ["3", "0/3", "4/3", "a/3", "1/0", "1/-2"] {
            let msg = Shard::parse(bad).unwrap_err().to_string();
            assert!(msg.starts_with(&format!("--shard {bad}: ")), "{msg}");
        }
    }
}

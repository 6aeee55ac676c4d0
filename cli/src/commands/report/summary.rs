//! The report's summary line: which run did better than the first, on which figure, and by
//! how much. A recording is one run: its figures have no interval (a study's do, `compare
//! --runs`), and the line says so.

use formlog_core::analysis::RunMetrics;

/// One run's name, strategy and metrics, as the summary names them.
pub(super) struct Named<'a> {
    /// The file name.
    pub(crate) name: &'a str,
    /// Its strategy.
    pub(crate) strategy: &'a str,
    /// Its metrics.
    pub(crate) metrics: &'a RunMetrics,
}

/// The summary of `runs` (HTML-free text), each run after the first against the first;
/// `None` with fewer than two runs that have metrics.
pub(super) fn summary(runs: &[Named]) -> Option<String> {
    let (first, others) = runs.split_first()?;
    if others.is_empty() {
        return None;
    }
    let lines: Vec<String> = others.iter().map(|b| against(first, b)).collect();
    Some(format!("{} (one run each: no interval; `formlog compare --runs N` gives one)", lines.join(" ")))
}

/// `b` against `a`: the verdict, then each figure of the line's subject (the better run,
/// or `b` when neither is) with both values and the change from the other's.
fn against<'a>(a: &'a Named<'a>, b: &'a Named<'a>) -> String {
    let signs = |x: &Named, y: &Named| {
        let (fx, fy) = (&x.metrics.formation, &y.metrics.formation);
        (change(fx.updates as f64, fy.updates as f64).signum(), change(fx.d_rms_m, fy.d_rms_m).signum())
    };
    let who = |n: &Named| format!("{} ({})", n.name, n.strategy);
    let better = |(u, d): (f64, f64)| u <= 0.0 && d <= 0.0 && (u < 0.0 || d < 0.0);
    let (subject, other) = if better(signs(a, b)) { (a, b) } else { (b, a) };
    let verdict = if better(signs(subject, other)) {
        format!("{} did better than {}:", who(subject), who(other))
    } else if signs(subject, other) == (0.0, 0.0) {
        format!("{} and {} did the same:", who(subject), who(other))
    } else {
        format!("{} against {}, a trade-off:", who(subject), who(other))
    };
    let (fs, fo) = (&subject.metrics.formation, &other.metrics.formation);
    let updates = change(fs.updates as f64, fo.updates as f64);
    let d_rms_phrase = match relative(change(fs.d_rms_m, fo.d_rms_m), "lower", "higher") {
        None => "the same d_RMS".to_string(),
        Some(by) => format!("a d_RMS {by}"),
    };
    format!(
        "{verdict} {} formation updates ({} against {}) and {d_rms_phrase} ({:.3} m against {:.3} m).",
        relative(updates, "fewer", "more").unwrap_or_else(|| "the same number of".into()),
        fs.updates,
        fo.updates,
        fs.d_rms_m,
        fo.d_rms_m
    )
}

/// `(b − a) / a`, 0 when both are 0, ±∞ when only `a` is.
fn change(b: f64, a: f64) -> f64 {
    if a == b {
        0.0
    } else if a == 0.0 {
        f64::INFINITY.copysign(b)
    } else {
        (b - a) / a.abs()
    }
}

/// `37.0 % fewer` (or `more`, from none); `None` for no change.
fn relative(change: f64, less: &str, more: &str) -> Option<String> {
    if change == 0.0 {
        return None;
    }
    let word = if change < 0.0 { less } else { more };
    if change.is_infinite() {
        return Some(word.to_string());
    }
    Some(format!("{:.1} % {word}", change.abs() * 100.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_core::analysis::RunMetrics;

    fn metrics(updates: u64, d_rms_m: f64) -> RunMetrics {
        let mut m = RunMetrics::default();
        m.formation.updates = updates;
        m.formation.d_rms_m = d_rms_m;
        m
    }

    #[test]
    fn the_better_run_is_named_with_each_figure_and_its_change() {
        let (a, b) = (metrics(200, 0.5), metrics(50, 0.4));
        let named = |name, strategy, metrics| Named { name, strategy, metrics };
        let s = summary(&[named("a.mcap", "periodic", &a), named("b.mcap", "centralized", &b)]).unwrap();
        // 50 against 200: 75 % fewer; 0.4 against 0.5: 20 % lower.
        assert!(
            s.starts_with(
                "b.mcap (centralized) did better than a.mcap (periodic): 75.0 % fewer formation updates \
                 (50 against 200) and a d_RMS 20.0 % lower (0.400 m against 0.500 m)."
            ),
            "{s}"
        );
        let s = summary(&[named("b.mcap", "centralized", &b), named("a.mcap", "periodic", &a)]).unwrap();
        // The better run listed first: the same line, its figures still the better run's.
        assert!(
            s.starts_with(
                "b.mcap (centralized) did better than a.mcap (periodic): 75.0 % fewer formation updates \
                 (50 against 200) and a d_RMS 20.0 % lower"
            ),
            "{s}"
        );
        let c = metrics(25, 0.6);
        let s = summary(&[named("a.mcap", "periodic", &a), named("c.mcap", "x", &c)]).unwrap();
        assert!(s.starts_with("c.mcap (x) against a.mcap (periodic), a trade-off: 87.5 % fewer"), "{s}");
        assert!(s.contains("and a d_RMS 20.0 % higher (0.600 m against 0.500 m)"), "{s}");
        assert!(summary(&[named("a.mcap", "periodic", &a)]).is_none());
    }
}

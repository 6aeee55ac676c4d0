//! The report's calibration section for a field recording: the fitted world with its
//! intervals, the fit check, the advice, and the captured run against every strategy
//! resimulated on that world (what `formlog calibrate` and `formlog compare` say, on the page).

use super::esc;
use crate::commands::calibrate::display_unit;
use formlog_core::analysis::RunMetrics;
use formlog_core::calibrate::{calibrate_source, Calibration, Verdict};
use formlog_core::recording::Source;
use formlog_core::Strategy;
use std::fmt::Write as _;

/// The section of the captured run `src` (its metrics `captured`), or a paragraph saying
/// why it has none.
pub(crate) fn section(src: &Source, captured: Option<&RunMetrics>) -> anyhow::Result<String> {
    let cal = match calibrate_source(src) {
        Ok(c) => c,
        Err(e) => {
            return Ok(format!("<h3>Calibration</h3>\n<p>Not calibrated: {}.</p>\n", esc(&e.to_string())))
        }
    };
    let predicted = formlog_core::sim::compare(&cal.config, &Strategy::ALL)?;
    let mut h = String::from("<h3>Calibration: the world it was captured in</h3>\n");
    h += &fit(&cal);
    h += &parameters(&cal);
    if !cal.advice.is_empty() {
        h += "<p>Advice on the Centre's settings:</p><ul>";
        for a in &cal.advice {
            let _ = write!(h, "<li>{}</li>", esc(a));
        }
        h += "</ul>\n";
    }
    if let Some(c) = captured {
        h += &prediction(src.strategy, c, &predicted, &cal.fit_check.verdict());
    }
    Ok(h)
}

fn fit(cal: &Calibration) -> String {
    let f = &cal.fit_check;
    let mut h = format!(
        "<p><b>Fit: {}.</b> {}</p>\n",
        if f.fits { "trusted" } else { "not trusted" },
        esc(&f.verdict)
    );
    h += &reasons(&f.reasons());
    h
}

/// Each failed check as an item of a list; nothing when none failed.
fn reasons(reasons: &[String]) -> String {
    if reasons.is_empty() {
        return String::new();
    }
    let mut h = String::from("<ul>");
    for r in reasons {
        let _ = write!(h, "<li>{}</li>", esc(r));
    }
    h + "</ul>\n"
}

fn parameters(cal: &Calibration) -> String {
    let mut h = String::from(
        "<details open><summary>Fitted parameters (95 % intervals)</summary><table><tr><th \
            class=\"l\">parameter</th>\
         <th>value</th><th>95 % interval</th><th>samples</th><th class=\"l\">method</th></tr>",
    );
    for p in &cal.parameters {
        let (scale, unit) = display_unit(p);
        let interval = match p.interval {
            Some((lo, hi)) => format!("{:.4}–{:.4}{unit}", lo * scale, hi * scale),
            None => "not identified: the scenario's value".into(),
        };
        let _ = write!(
            h,
            "<tr><td \
                class=\"l\"><code>{}</code></td><td>{:.4}{unit}</td><td>{}</td><td>{}</td><td \
                class=\"l\">{}</td></tr>",
            esc(&p.key),
            p.value * scale,
            esc(&interval),
            p.samples,
            esc(&p.method)
        );
    }
    h + "</table></details>\n"
}

/// The captured run against each strategy resimulated once on the calibrated world (the
/// recording's seed), with the sim-to-real ratios for its own strategy; under the
/// calibration's verdict, which marks the whole table untrusted when a check failed.
fn prediction(own: Strategy, c: &RunMetrics, predicted: &[(Strategy, RunMetrics)], v: &Verdict) -> String {
    let mut h = if v.trusted {
        format!("<p class=\"trusted\">Prediction trusted: {}.</p>\n", esc(&v.verdict))
    } else {
        format!(
            "<p class=\"untrusted\"><b>UNTRUSTED PREDICTION:</b> the calibrated world failed its checks, so \
             the table below should not be believed:</p>\n{}",
            reasons(&v.reasons)
        )
    };
    h += "<p>Predicted against captured: each strategy resimulated on the calibrated world (the \
         recording's seed; <code>formlog compare RUN --runs 20</code> gives means with intervals). \
         The captured d<sub>RMS</sub> is of the Centre's estimates: a field run has no true poses.</p>\n\
         <table><tr><th class=\"l\"></th><th>updates</th><th>d<sub>RMS</sub> [m]</th><th>d<sub>L2</sub> \
         [m·√s]</th>\
         <th>wireless messages</th><th>updates / captured</th><th>d<sub>RMS</sub> / captured</th></tr>";
    let row = |label: String, m: &RunMetrics, ratios: Option<(f64, f64)>, wireless: String| {
        let shown = |x: f64| if x.is_finite() { format!("{x:.2}") } else { "—".into() };
        let (u, d) = ratios.map_or((String::new(), String::new()), |(u, d)| (shown(u), shown(d)));
        format!(
            "<tr><th \
                class=\"l\">{}</th><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{wireless}</td><td>{u}</td><td>{d}</td></tr>",
            esc(&label),
            m.formation.updates,
            m.formation.d_rms_m,
            m.formation.d_l2_m,
        )
    };
    // A capture counts datagrams on its link records, not messages as the simulation does.
    h += &row(format!("captured ({})", own.name()), c, None, "—".into());
    for (s, m) in predicted {
        let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
        let ratios = (*s == own).then(|| {
            (
                ratio(m.formation.updates as f64, c.formation.updates as f64),
                ratio(m.formation.d_rms_m, c.formation.d_rms_m),
            )
        });
        let label = format!("{} resimulated{}", s.name(), if v.trusted { "" } else { " (untrusted)" });
        h += &row(label, m, ratios, m.wireless_messages.to_string());
    }
    h + "</table>\n"
}

//! `formlog calibrate`: the world of a field recording, fitted (docs/CALIBRATION.md); with
//! `--out`, the calibrated scenario as TOML, written through a partial file.

use crate::cli::CalibrateArgs;
use crate::exit::Code;
use crate::files::{refuse_input_as_output, PartialOutput};
use crate::outln;
use formlog_core::calibrate::{calibrate, Calibration, Parameter};
use std::io::Write;

/// Runs the verb.
pub(crate) fn run(a: CalibrateArgs) -> anyhow::Result<Code> {
    // The output is claimed before the work: an existing file is refused at once.
    let output = match &a.out {
        Some(out) => {
            refuse_input_as_output("--out", out, &a.file)?;
            Some(PartialOutput::create(out, a.force)?)
        }
        None => None,
    };
    let cal = calibrate(&a.file)?;
    if let Some((output, mut file)) = output {
        file.write_all(world_toml(&cal).as_bytes())?;
        output.commit(file)?;
    }
    if a.json {
        let mut v = serde_json::to_value(&cal)?;
        v["out"] = a.out.as_ref().map(|p| p.display().to_string()).into();
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        outln!("{}", table(&cal))?;
        if let Some(out) = &a.out {
            outln!("wrote {} (formlog compare --scenario {} runs on it)", out.display(), out.display())?;
        }
    }
    Ok(Code::Ok)
}

/// The calibrated scenario: a header of evidence, one comment line per parameter, then
/// the scenario itself.
fn world_toml(cal: &Calibration) -> String {
    let mut s = format!("# formlog scenario calibrated from {} by formlog calibrate.\n", cal.source);
    s += "# Each fitted value, its 95 % interval, the samples and the method:\n";
    for p in &cal.parameters {
        s += &format!("#   {}\n", parameter_line(p));
    }
    s += &format!("# Fit: {}\n", cal.fit_check.verdict);
    for m in &cal.fit_check.misfits {
        s += &format!("# Misfit: {m}\n");
    }
    for a in &cal.advice {
        s += &format!("# Advice: {a}\n");
    }
    for r in &cal.refused {
        s += &format!("# Refused: {r}\n");
    }
    s += "\n";
    s += &cal.config.to_toml();
    s
}

fn parameter_line(p: &Parameter) -> String {
    let (scale, unit) = display_unit(p);
    let value = format!("{:.4}{unit}", p.value * scale);
    match p.interval {
        Some((lo, hi)) => format!(
            "{:<28} {value:>14}  ({:.4}–{:.4}{unit}, {} sample{}: {})",
            p.key,
            lo * scale,
            hi * scale,
            p.samples,
            if p.samples == 1 { "" } else { "s" },
            p.method
        ),
        None => format!("{:<28} {value:>14}  ({})", p.key, p.method),
    }
}

/// Delays in ms, loss in %, the rest as they are.
pub(crate) fn display_unit(p: &Parameter) -> (f64, &'static str) {
    match p.unit {
        "s" => (1e3, " ms"),
        "" => (100.0, " %"),
        "m" => (1.0, " m"),
        "×" => (1.0, "×"),
        _ => (1.0, " rad"),
    }
}

fn table(cal: &Calibration) -> String {
    let mut s = format!("calibration of {}\n", cal.source);
    for p in &cal.parameters {
        s += &parameter_line(p);
        s.push('\n');
    }
    s += &format!("fit: {}\n", cal.fit_check.verdict);
    for m in &cal.fit_check.misfits {
        s += &format!("misfit: {m}\n");
    }
    for a in &cal.advice {
        s += &format!("advice: {a}\n");
    }
    for r in &cal.refused {
        s += &format!("refused: {r}\n");
    }
    let unidentified: Vec<&str> =
        cal.parameters.iter().filter(|p| !p.identified).map(|p| p.key.as_str()).collect();
    if !unidentified.is_empty() {
        s += &format!("not identified (the scenario's values kept): {}", unidentified.join(", "));
    }
    s.trim_end().to_string()
}

//! `formlog replay`: re-execution (verify a recording against a fresh Centre) or
//! resimulation (a counterfactual with another strategy or overrides).

use crate::cli::ReplayArgs;
use crate::exit::{Code, InputError};
use crate::files::{refuse_input_as_output, PartialOutput};
use crate::{out, outln};
use formlog_core::recording::Provenance;
use formlog_core::recording::{self, ReplayReport, RunEnd, Session, SessionOptions, Threading};
use formlog_core::runtime::Metered;
use formlog_core::NullSink;
use formlog_core::Strategy;
use serde_json::json;
use std::path::Path;

/// Runs the verb.
pub(crate) fn run(a: ReplayArgs) -> anyhow::Result<Code> {
    if a.strategy.is_some() || !a.overrides.is_empty() {
        return resimulate(a);
    }
    let src = recording::source(&a.file)?;
    let report = match &a.out {
        None => recording::reexecute(&src, &mut Metered::new(NullSink))?,
        Some(out) => {
            // Replacing the source would destroy what is being verified.
            refuse_input_as_output("--out", out, &a.file)?;
            let (output, file) = PartialOutput::create(out, a.force)?;
            let mut info = src.run.clone();
            info.provenance = Some(Provenance::of(&a.file, &src.run.strategy, &[])?);
            let mut session =
                Session::start(out, file, &src.config, &info, SessionOptions::new(Threading::Direct))?;
            // A disk that refuses a write keeps the partial file for `formlog recover`.
            let report = match recording::reexecute(&src, session.sink()) {
                Ok(report) => report,
                Err(e) => return Err(output.failed(e.into(), "")),
            };
            // The replayed file covers the span the source does (read once, by the replay).
            match session.finish(RunEnd::at(report.covered_until_ns, false)) {
                Ok(recorded) => output.commit(recorded.file)?,
                Err(e) => return Err(output.failed(e.into(), "")),
            }
            report
        }
    };
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["kind"] = "re-execution".into();
        v["identical"] = report.identical().into();
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        out!("{}", text(&a.file, &report))?;
    }
    Ok(if report.identical() { Code::Ok } else { Code::Different })
}

fn text(file: &Path, r: &ReplayReport) -> String {
    let total: u64 = r.compared.values().sum();
    let inputs: u64 = r.inputs.values().sum();
    let kinds: Vec<String> = r.inputs.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let mut out = format!(
        "re-execution of {}: {inputs} recorded inputs ({}) fed to a fresh Centre, {total} outputs compared\n",
        file.display(),
        kinds.join(", ")
    );
    let w = r.compared.keys().map(|k| k.len()).max().unwrap_or(0);
    for (topic, n) in &r.compared {
        let bad = r.diverged.get(topic).copied().unwrap_or(0);
        let state = if bad == 0 { "identical".to_string() } else { format!("{bad} diverged") };
        out.push_str(&format!("  {topic:<w$}  {n:>8}  {state}\n"));
    }
    match &r.first_divergence {
        None => out.push_str("identical: the recording is reproduced exactly\n"),
        Some(d) => out.push_str(&format!(
            "first divergence: {} at {:.3} s ({} ns), field `{}`: logged {} vs replayed {}\n",
            d.topic,
            d.log_time_ns as f64 / 1e9,
            d.log_time_ns,
            if d.field.is_empty() { "<whole message>" } else { &d.field },
            d.logged,
            d.replayed
        )),
    }
    out
}

fn resimulate(a: ReplayArgs) -> anyhow::Result<Code> {
    let Some(out) = &a.out else {
        return Err(InputError("resimulation writes a new recording: give --out NEW.mcap".into()).into());
    };
    let src = recording::source(&a.file)?;
    let strategy = a.strategy.map_or(src.strategy, Strategy::from);
    refuse_input_as_output("--out", out, &a.file)?;
    let (cfg, calibration) =
        formlog_core::resimulate::counterfactual_config(&a.file, &src, &a.overrides, a.noise.into())?;
    let world = if calibration.is_some() { a.noise.calibrated_world() } else { "the recorded world" };
    let (summary, verdict) = calibration.map(|c| (c.summary, c.verdict)).unzip();
    let provenance =
        Provenance { calibration: summary, ..Provenance::of(&a.file, &src.run.strategy, &a.overrides)? };
    let (output, file) = PartialOutput::create(out, a.force)?;
    let (file, outcome) = match recording::record_simulation(out, file, &cfg, strategy, Some(provenance)) {
        Ok(recorded) => recorded,
        Err(e) => return Err(output.failed(formlog_core::resimulate::ResimulationError::from(e).into(), "")),
    };
    output.commit(file)?;
    let m = &outcome.metrics;
    if a.json {
        let mut v = json!({
            "kind": "resimulation", "source": a.file.display().to_string(), "source_strategy": src.run.strategy,
            "strategy": strategy.name(), "overrides": a.overrides, "seed": cfg.run.seed,
            "noise": formlog_core::sim::NoiseModel::from(a.noise).name(), "out": out.display().to_string(),
            "robots": m.robots, "formation": m.formation, "wireless_messages": m.wireless_messages,
        });
        if let Some(verdict) = &verdict {
            v["trusted"] = verdict.trusted.into();
            v["calibration"] = super::verdict::value(verdict);
        }
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        out!("{}", verdict.as_ref().map(super::verdict::text).unwrap_or_default())?;
        outln!(
            "resimulation (counterfactual): {} → {strategy} on {world} (seed {}){}; wrote {}",
            src.run.strategy,
            cfg.run.seed,
            if a.overrides.is_empty() {
                String::new()
            } else {
                format!(", overrides {}", a.overrides.join(" "))
            },
            out.display()
        )?;
        outln!(
            "formation: {} updates, d_RMS {:.3} m, {} wireless messages{}",
            m.formation.updates,
            m.formation.d_rms_m,
            m.wireless_messages,
            super::verdict::mark(verdict.as_ref())
        )?;
    }
    Ok(super::verdict::code(verdict.as_ref(), a.require_fit))
}

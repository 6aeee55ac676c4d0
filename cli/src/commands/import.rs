//! `formlog import`: a lab's ROS 2 bag as a formlog recording of world kind `imported`
//! (docs/ROS2.md, "Import"), written through a partial file.

use super::load_scenario;
use crate::cli::ImportArgs;
use crate::exit::Code;
use crate::files::PartialOutput;
use crate::outln;
use formlog_core::ros2::{import, ImportMap, ImportReport};

/// Runs the verb.
pub(crate) fn run(a: ImportArgs) -> anyhow::Result<Code> {
    let cfg = load_scenario(&a.scenario)?;
    let map = ImportMap::load(&a.map, cfg.robots.len())?;
    let (output, file) = PartialOutput::create(&a.out, a.force)?;
    // A disk that refuses a write keeps the partial file for `formlog recover`.
    let (file, report) = match import(&a.bag, &cfg, &map, &a.out, file) {
        Ok(imported) => imported,
        Err(e) => return Err(output.failed(e.into(), "")),
    };
    output.commit(file)?;
    for w in &report.warnings {
        eprintln!("formlog: warning: {w}");
    }
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["out"] = a.out.display().to_string().into();
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        outln!("{}", text(&a, &report))?;
    }
    Ok(Code::Ok)
}

fn text(a: &ImportArgs, r: &ImportReport) -> String {
    let per_robot: Vec<String> = r
        .poses
        .iter()
        .zip(&r.commands)
        .enumerate()
        .map(|(i, (p, c))| format!("R{}: {p} poses, {c} commands", i + 1))
        .collect();
    let f = &r.metrics.formation;
    format!(
        "imported {} into {} ({:.2} s from {} ns Unix time; {})\nformation: {} updates, \
            d_RMS {:.3} m, d_L2 {:.3} m·√s (against the scenario's formation)",
        a.bag.display(),
        a.out.display(),
        r.end_ns as f64 / 1e9,
        r.start_unix_ns,
        per_robot.join("; "),
        f.updates,
        f.d_rms_m,
        f.d_l2_m
    )
}

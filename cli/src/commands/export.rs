//! `formlog export`: a recording as a ROS 2 bag directory (docs/ROS2.md), written under
//! `DIR.partial` and renamed when complete.

use crate::cli::{ExportArgs, ExportFormat};
use crate::exit::{Code, InputError};
use crate::files::{partial_path, PartialDir};
use crate::outln;
use formlog_core::ros2::{export, ExportOptions, ExportReport};
use std::path::Path;

/// Runs the verb.
pub(crate) fn run(a: ExportArgs) -> anyhow::Result<Code> {
    let ExportFormat::Ros2 = a.format;
    let name = bag_name(&a.out)?;
    refuse_input_inside(&a.out, &a.file)?;
    let dir = PartialDir::create(&a.out, a.force)?;
    let report = export(
        &a.file,
        dir.path(),
        &name,
        ExportOptions { stamped: a.stamped, distro: a.ros_distro.into() },
    )?;
    dir.commit()?;
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["out"] = a.out.display().to_string().into();
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        outln!("{}", text(&a.file, &a.out, &report))?;
    }
    Ok(Code::Ok)
}

/// The bag's name: the directory's own name, which rosbag2 also gives its storage file.
fn bag_name(out: &Path) -> Result<String, InputError> {
    match out.file_name().and_then(|n| n.to_str()) {
        Some(name) if !name.is_empty() => Ok(name.to_string()),
        _ => Err(InputError(format!(
            "--out {}: give the bag directory a name (its MCAP file is named after it)",
            out.display()
        ))),
    }
}

/// Refuses an output directory (or its partial one) that holds the input: replacing it
/// would remove the recording being read.
fn refuse_input_inside(out: &Path, input: &Path) -> Result<(), InputError> {
    let Ok(input_at) = std::fs::canonicalize(input) else { return Ok(()) };
    for dir in [out.to_path_buf(), partial_path(out)] {
        if dir.is_dir() && std::fs::canonicalize(&dir).is_ok_and(|d| input_at.starts_with(d)) {
            return Err(InputError(format!(
                "--out {}: holds the input {}; write the bag elsewhere",
                out.display(),
                input.display()
            )));
        }
    }
    Ok(())
}

fn text(input: &Path, out: &Path, r: &ExportReport) -> String {
    let mut s = format!(
        "exported {} messages of {} on {} topics into {} (rosbag2, mcap storage: {})",
        r.written_messages,
        input.display(),
        r.topics.len(),
        out.display(),
        r.mcap_file
    );
    let w = r.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
    for t in &r.topics {
        s.push_str(&format!("\n  {:<w$}  {:>9}  {}", t.topic, t.count, t.type_name));
    }
    if !r.left_out.is_empty() {
        let left: Vec<String> = r.left_out.iter().map(|(t, n)| format!("{t} ({n})")).collect();
        s.push_str(&format!("\nleft out (no ROS 2 counterpart): {}", left.join(", ")));
    }
    s
}

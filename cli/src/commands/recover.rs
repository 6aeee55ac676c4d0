//! `formlog recover`: salvage the complete messages of a broken recording.

use crate::cli::RecoverArgs;
use crate::exit::Code;
use crate::files::{refuse_input_as_output, PartialOutput};
use crate::outln;
use formlog_core::recording::recover;

/// Runs the verb: exit 0 lossless, 3 lossy (part salvaged), 2 nothing recovered (an error:
/// no output is kept).
pub fn run(a: RecoverArgs) -> anyhow::Result<Code> {
    // Writing NAME.partial for --out NAME would truncate the very file being salvaged.
    refuse_input_as_output("--out", &a.out, &a.broken)?;
    let (output, file) = PartialOutput::create(&a.out, a.force)?;
    let (report, file) = recover(&a.broken, file, &a.out)?;
    if report.recovered_messages == 0 {
        drop(file);
        drop(output); // removes the partial file: nothing worth keeping
        eprintln!("formlog: {}: no complete message could be recovered", a.broken.display());
        return Ok(Code::Error);
    }
    output.commit(file)?;
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["lossless"] = report.lossless().into();
        v["out"] = a.out.display().to_string().into();
        outln!("{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        let last = report.last_log_time_ns.map_or("-".into(), |t| format!("{:.3} s", t as f64 / 1e9));
        outln!(
            "recovered {} messages ({} chunks) into {}; last message at {last}",
            report.recovered_messages,
            report.chunks_ok,
            a.out.display()
        )?;
        if report.chunks_corrupt > 0 {
            outln!(
                "lost: {} corrupt chunks holding {} messages (skipped)",
                report.chunks_corrupt,
                report.lost_messages - report.orphaned_messages
            )?;
        }
        if report.orphaned_messages > 0 {
            outln!(
                "lost: {} intact messages whose channel was announced only in a corrupt chunk",
                report.orphaned_messages
            )?;
        }
        if let Some(at) = report.truncated_at_byte {
            outln!("lost: the file is cut at byte {at}; messages after the last complete chunk are gone")?;
        }
        if let (Some(n), Some(at)) = (report.trailing_bytes, report.trailing_at_byte) {
            outln!(
                "lost: {n} bytes after the end of the recording at byte {at} (a second recording appended?) are not salvaged"
            )?;
        }
        if report.lossless() {
            outln!("nothing lost")?;
        }
    }
    Ok(if report.lossless() { Code::Ok } else { Code::Lossy })
}

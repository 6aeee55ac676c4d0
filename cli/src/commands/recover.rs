//! `formlog recover`: salvage the complete messages of a broken recording.

use crate::cli::RecoverArgs;
use crate::exit::Code;
use crate::files::PartialOutput;
use formlog_core::log::recover::recover;

/// Runs the verb: exit 0 lossless, 3 lossy, 1 nothing recovered.
pub fn run(a: RecoverArgs) -> anyhow::Result<Code> {
    let (output, file) = PartialOutput::create(&a.out, a.force)?;
    let (report, file) = recover(&a.broken, file)?;
    if report.recovered_messages == 0 {
        drop(file);
        drop(output); // removes the partial file: nothing worth keeping
        eprintln!("formlog: {}: no complete message could be recovered", a.broken.display());
        return Ok(Code::Different);
    }
    output.commit(file)?;
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["lossless"] = report.lossless().into();
        v["out"] = a.out.display().to_string().into();
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let last = report.last_log_time_ns.map_or("-".into(), |t| format!("{:.3} s", t as f64 / 1e9));
        println!(
            "recovered {} messages ({} chunks) into {}; last message at {last}",
            report.recovered_messages,
            report.chunks_ok,
            a.out.display()
        );
        if report.chunks_corrupt > 0 {
            println!(
                "lost: {} corrupt chunks holding {} messages (skipped)",
                report.chunks_corrupt, report.lost_messages
            );
        }
        if let Some(at) = report.truncated_at_byte {
            println!("lost: the file is cut at byte {at}; messages after the last complete chunk are gone");
        }
        if report.lossless() {
            println!("nothing lost");
        }
    }
    Ok(if report.lossless() { Code::Ok } else { Code::Lossy })
}

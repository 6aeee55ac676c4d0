//! `formlog recover`: salvage the complete messages of a broken recording.

use crate::cli::RecoverArgs;
use crate::exit::Code;
use crate::files::{refuse_input_as_output, PartialOutput};
use crate::outln;
use formlog_core::recording::recover;

/// Runs the verb: exit 0 lossless, 3 lossy (part salvaged), 2 nothing recovered (an error:
/// no output is kept).
pub(crate) fn run(a: RecoverArgs) -> anyhow::Result<Code> {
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
            let len = std::fs::metadata(&a.broken).map_or(at, |m| m.len());
            outln!("{}", cut_short(at, len, &last))?;
        }
        if let (Some(n), Some(at)) = (report.trailing_bytes, report.trailing_at_byte) {
            outln!(
                "lost: {n} bytes after the end of the recording at byte {at} (a second \
                    recording appended?) are not salvaged"
            )?;
        }
        if report.lossless() {
            outln!("nothing lost")?;
        }
    }
    Ok(if report.lossless() { Code::Ok } else { Code::Lossy })
}

/// The line for a recording whose readable part ends at byte `at` of its `len`: it was cut
/// short (a crash, a kill, a copy that stopped), and what followed its last message,
/// logged at `last`, is gone.
fn cut_short(at: u64, len: u64, last: &str) -> String {
    if at >= len {
        return format!(
            "lost: the file stops after {len} bytes without the summary and end a finished recording has: \
             it was cut short (a crash, a kill), so whatever followed {last} is not in it"
        );
    }
    format!(
        "lost: the last {} of its {len} bytes, from byte {at} on, are an incomplete record: the file was cut \
         short (a crash, a kill), so whatever followed {last} is gone",
        len - at
    )
}

#[cfg(test)]
mod tests {
    use super::cut_short;

    #[test]
    fn a_cut_says_how_many_bytes_are_lost_or_that_the_end_is_missing() {
        let mid = cut_short(297_628, 300_000, "8.990 s");
        assert!(mid.starts_with("lost: the last 2372 of its 300000 bytes, from byte 297628 on,"), "{mid}");
        let at_end = cut_short(4096, 4096, "1.000 s");
        assert!(at_end.starts_with("lost: the file stops after 4096 bytes without the summary"), "{at_end}");
        assert!(at_end.ends_with("whatever followed 1.000 s is not in it"), "{at_end}");
    }
}

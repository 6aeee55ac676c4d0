//! Re-writes a recording's messages with the mcap crate under other zstd settings, for the
//! trade-offs in docs/BENCHMARKS.md ("The file side"): the file's size, the time taken
//! (reading the source included) and an FNV-1a hash of its bytes, to see whether two
//! settings (say zstd's worker counts) write the same file. Chunks close every second of
//! log time, as formlog's recorder closes them.
//!
//! ```sh
//! cargo run --release -p formlog-core --example rewrite_mcap -- FILE.mcap THREADS LEVEL [CHUNK_BYTES]
//! ```
//!
//! CHUNK_BYTES is the mcap crate's `chunk_size` (default formlog's 4 MiB).

use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(path), Some(threads), Some(level)) = (
        args.first(),
        args.get(1).and_then(|t| t.parse::<u32>().ok()),
        args.get(2).and_then(|l| l.parse::<i32>().ok()),
    ) else {
        eprintln!("usage: rewrite_mcap FILE.mcap THREADS LEVEL [CHUNK_BYTES] (LEVEL may be negative)");
        return ExitCode::from(2);
    };
    let chunk = args.get(3).and_then(|c| c.parse::<u64>().ok()).unwrap_or(4 * 1024 * 1024);
    #[allow(clippy::disallowed_methods)] // the example's timing: RULES §3
    let started = Instant::now();
    match rewrite(path, threads, level, chunk) {
        Ok(out) => {
            let hash = out
                .iter()
                .fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3));
            let s = started.elapsed().as_secs_f64();
            println!(
                "threads {threads} level {level} chunk {chunk}: {} bytes in {s:.3} s, fnv1a {hash:016x}",
                out.len()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{path}: {e}");
            ExitCode::from(2)
        }
    }
}

/// The file's messages written again; the new file's bytes.
fn rewrite(path: &str, threads: u32, level: i32, chunk: u64) -> Result<Vec<u8>, Box<dyn std::error::Error>> {
    let buf = std::fs::read(path)?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // The crate takes a u32 and hands zstd `level as i32`: a negative level wraps through.
        .compression_level(level as u32)
        .compression_threads(threads)
        .chunk_size(Some(chunk))
        .create(std::io::Cursor::new(Vec::new()))?;
    let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
    let mut next_close = 1_000_000_000u64;
    for m in mcap::MessageStream::new(&buf)? {
        let m = m?;
        let id = match ids.get(&m.channel.id) {
            Some(id) => *id,
            None => {
                let schema = match &m.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data)?,
                    None => 0,
                };
                let id =
                    w.add_channel(schema, &m.channel.topic, &m.channel.message_encoding, &BTreeMap::new())?;
                ids.insert(m.channel.id, id);
                id
            }
        };
        if m.log_time >= next_close {
            w.flush()?;
            next_close = (m.log_time / 1_000_000_000 + 1) * 1_000_000_000;
        }
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data)?;
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

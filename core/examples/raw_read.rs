//! The floor a reading verb is measured against (bench/all.sh): a recording read with the
//! mcap crate's message stream — the file read, every chunk decompressed, every message
//! iterated — and nothing parsed. Prints the message count and payload bytes, so the work
//! cannot be optimised away and two readers can be checked to see the same stream.
//!
//! ```sh
//! cargo run --release -p formlog-core --example raw_read -- FILE.mcap
//! ```

use std::process::ExitCode;

fn main() -> ExitCode {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: raw_read FILE.mcap");
        return ExitCode::from(2);
    };
    match count(&path) {
        Ok((messages, bytes)) => {
            println!("{messages} messages, {bytes} payload bytes");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{path}: {e}");
            ExitCode::from(2)
        }
    }
}

/// Messages and payload bytes of the file.
fn count(path: &str) -> Result<(u64, u64), Box<dyn std::error::Error>> {
    let buf = std::fs::read(path)?;
    let (mut messages, mut bytes) = (0u64, 0u64);
    for m in mcap::MessageStream::new(&buf)? {
        messages += 1;
        bytes += m?.data.len() as u64;
    }
    Ok((messages, bytes))
}

//! One simulated run through the library, timed (bench/all.sh's "library" row): the
//! built-in scenario run REPS times with one strategy into a [`NullSink`], the median
//! wall time printed in milliseconds. `core/benches/runs.rs` measures the same with a
//! warm-up and the spread of its samples; this is the quick form a script can parse.
//!
//! ```sh
//! cargo run --release -p formlog-core --example single_run -- [SCENARIO] [STRATEGY] [REPS]
//! ```

use formlog_core::NullSink;
use formlog_core::{config, run, Strategy};
use std::hint::black_box;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scenario = args.first().map_or("paper-lab", String::as_str);
    let strategy: Strategy = args.get(1).map_or("periodic", String::as_str).parse()?;
    let reps: usize = args.get(2).map_or(Ok(15), |s| s.parse())?;
    let cfg = config::load(scenario, &[])?;
    // One untimed run warms the caches and the allocator.
    run(&cfg, strategy, &mut NullSink)?;
    let mut ms: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            #[allow(clippy::disallowed_methods)] // the example's timing: RULES §3
            let start = Instant::now();
            let out = run(black_box(&cfg), strategy, &mut NullSink).expect("a null sink never fails");
            black_box(out.metrics);
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    println!("{:.2}", ms[ms.len() / 2]);
    Ok(())
}

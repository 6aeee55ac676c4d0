//! Benchmarks of whole simulated experiments (no recording: every message goes to a
//! [`NullSink`]).
//!
//! What is measured:
//!
//! - `run/paper-lab/{periodic,centralized,decentralized}`: one full run of the built-in
//!   `paper-lab` scenario (65 s simulated, Δ = 10 ms: cameras with noise and delays,
//!   velocity servo, UKF, delay compensation) with one strategy, on one thread.
//! - `run/paper-sim/{periodic,centralized,decentralized}`: the same for `paper-sim`
//!   (§4: ideal sensing, kinematic robots).
//! - `monte_carlo/paper-lab/100x3`: the paper's Table 2 study, 100 runs with random
//!   initial poses (radius 2 m) × the 3 strategies, in parallel over rayon's global pool
//!   (`RAYON_NUM_THREADS` sets its size). This is what `formlog compare --runs 100`
//!   computes, without argument parsing and output. Target: ≤ 5 s on a 2-core machine.
//!
//! Config loading (TOML parsing, validation) happens once, outside the timed loop.
//!
//! How to run:
//!
//! ```sh
//! cargo bench -p formlog-core --bench runs                 # everything (~3 min)
//! cargo bench -p formlog-core --bench runs -- run/         # single runs only
//! cargo bench -p formlog-core --bench runs -- monte_carlo  # the study only
//! RAYON_NUM_THREADS=1 cargo bench -p formlog-core --bench runs -- monte_carlo
//! ```
//!
//! `bench/montecarlo.sh` measures the same study end to end through the CLI, with one
//! thread and with all cores, and prints the parallel speed-up.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode};
use formlog_core::config::{self, Config};
use formlog_core::run;
use formlog_core::sim::monte_carlo;
use formlog_core::NullSink;
use formlog_core::Strategy;
use std::hint::black_box;
use std::time::Duration;

/// Loads a built-in scenario with no overrides.
fn scenario(name: &str) -> Config {
    config::load(name, &[]).unwrap_or_else(|e| panic!("built-in scenario {name}: {e}"))
}

/// One full run per strategy, for each built-in scenario.
fn single_runs(c: &mut Criterion) {
    let mut group = c.benchmark_group("run");
    // A run takes 5–100 ms (periodic is the slow one): linear sampling with 100 samples
    // would take minutes, so take 20 samples of equal iteration counts.
    group.sample_size(20);
    group.sampling_mode(SamplingMode::Flat);
    group.measurement_time(Duration::from_secs(10));
    for name in ["paper-lab", "paper-sim"] {
        let cfg = scenario(name);
        for strategy in Strategy::ALL {
            group.bench_with_input(BenchmarkId::new(name, strategy.name()), &strategy, |b, &s| {
                b.iter(|| {
                    let out = run(black_box(&cfg), s, &mut NullSink).expect("a null sink never fails");
                    black_box(out.metrics)
                })
            });
        }
    }
    group.finish();
}

/// The 100-run × 3-strategy Monte Carlo study of paper-lab (Table 2), in parallel.
fn study(c: &mut Criterion) {
    let cfg = scenario("paper-lab");
    let mut group = c.benchmark_group("monte_carlo");
    // Seconds per iteration: criterion's minimum of 10 samples, one iteration each.
    group.sample_size(10);
    group.sampling_mode(SamplingMode::Flat);
    group.measurement_time(Duration::from_secs(60));
    group.warm_up_time(Duration::from_secs(1));
    group.bench_function("paper-lab/100x3", |b| {
        b.iter(|| black_box(monte_carlo(black_box(&cfg), &Strategy::ALL, 100, 2.0, &|| {})))
    });
    group.finish();
}

criterion_group!(benches, single_runs, study);
criterion_main!(benches);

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
//!
//! The harness is this file's own (no criterion: see docs/ARCHITECTURE.md, "Dependencies"):
//! a warm-up, then a fixed number of samples of equal iteration counts (criterion's "flat"
//! sampling), each timed with [`Instant`]; it prints the fastest, median and slowest
//! sample's time per iteration, and the mean ± standard deviation. An argument that is no
//! flag selects the benchmarks whose name contains it.

use formlog_core::config::{self, Config};
use formlog_core::run;
use formlog_core::sim::monte_carlo;
use formlog_core::NullSink;
use formlog_core::Strategy;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Loads a built-in scenario with no overrides.
fn scenario(name: &str) -> Config {
    config::load(name, &[]).unwrap_or_else(|e| panic!("built-in scenario {name}: {e}"))
}

/// How one benchmark is sampled.
struct Sampling {
    /// Timed samples, each of the same number of iterations.
    samples: usize,
    /// About how long all samples take together (sets the iterations per sample).
    measurement: Duration,
    /// How long the benchmark runs untimed first (at least one iteration).
    warm_up: Duration,
}

/// A duration in the unit that suits it.
fn show(seconds: f64) -> String {
    match seconds {
        s if s >= 1.0 => format!("{s:.3} s"),
        s if s >= 1e-3 => format!("{:.3} ms", s * 1e3),
        s => format!("{:.3} µs", s * 1e6),
    }
}

/// Runs `f` as `sampling` says, when `name` passes the filter, and prints one line.
fn bench(filter: Option<&str>, name: &str, sampling: &Sampling, mut f: impl FnMut()) {
    if filter.is_some_and(|f| !name.contains(f)) {
        return;
    }
    #[allow(clippy::disallowed_methods)] // a benchmark's timing: RULES §3
    let start = Instant::now();
    let mut warm = 0u32;
    while warm == 0 || start.elapsed() < sampling.warm_up {
        f();
        warm += 1;
    }
    let estimate = start.elapsed().as_secs_f64() / f64::from(warm);
    let per_sample = sampling.measurement.as_secs_f64() / sampling.samples as f64;
    let iterations = ((per_sample / estimate).floor() as u32).max(1);
    let mut times: Vec<f64> = (0..sampling.samples)
        .map(|_| {
            #[allow(clippy::disallowed_methods)] // a benchmark's timing: RULES §3
            let t = Instant::now();
            for _ in 0..iterations {
                f();
            }
            t.elapsed().as_secs_f64() / f64::from(iterations)
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let formlog_core::sim::Stats { avg: mean, std: sd } = formlog_core::sim::Stats::of(&times);
    let half = times.len() / 2;
    let median =
        if times.len().is_multiple_of(2) { (times[half - 1] + times[half]) / 2.0 } else { times[half] };
    println!(
        "{name:<30}time:   [{} {} {}]   mean {} ± {} ({} samples × {iterations})",
        show(times[0]),
        show(median),
        show(times[times.len() - 1]),
        show(mean),
        show(sd),
        times.len()
    );
}

fn main() {
    // `cargo bench` passes `--bench`; the first argument that is no flag is the filter.
    let args: Vec<String> = std::env::args().skip(1).collect();
    let filter = args.iter().find(|a| !a.starts_with('-')).map(String::as_str);

    // One full run per strategy, for each built-in scenario. A run takes 5–100 ms
    // (periodic is the slow one): 20 samples of equal iteration counts, about 10 s.
    let single =
        Sampling { samples: 20, measurement: Duration::from_secs(10), warm_up: Duration::from_secs(3) };
    for name in ["paper-lab", "paper-sim"] {
        let cfg = scenario(name);
        for strategy in Strategy::ALL {
            bench(filter, &format!("run/{name}/{}", strategy.name()), &single, || {
                let out = run(black_box(&cfg), strategy, &mut NullSink).expect("a null sink never fails");
                black_box(out.metrics);
            });
        }
    }

    // The 100-run × 3-strategy Monte Carlo study of paper-lab (Table 2), in parallel:
    // seconds per iteration, so 10 samples of one iteration each.
    let cfg = scenario("paper-lab");
    let study =
        Sampling { samples: 10, measurement: Duration::from_secs(60), warm_up: Duration::from_secs(1) };
    bench(filter, "monte_carlo/paper-lab/100x3", &study, || {
        black_box(
            monte_carlo(black_box(&cfg), &Strategy::ALL, 100, 2.0, &|| {})
                .expect("a study of the built-in scenario runs"),
        );
    });
}

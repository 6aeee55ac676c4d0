//! The simulated world and what runs it: counter-based noise, the devices (robots,
//! cameras, wireless channel), the event queue that moves them, and the studies of many
//! runs (compare, Monte Carlo, sweeps).

pub(crate) mod devices;
pub(crate) mod engine;
pub(crate) mod noise;
pub(crate) mod study;
pub(crate) mod sweep;
pub(crate) mod world;

pub use crate::config::empirical::{Empirical, NoiseModel};
pub use study::{compare, compare_with_plot_data, monte_carlo, seed_study, Stats};
pub use sweep::{point_config, run_points, Axis, Grid, PointJobs, PointResult, Row, Shard, Study};
pub use world::SimWorld;

use crate::config::Config;
use crate::controller::centre::Centre;
use crate::controller::trigger::Strategy;
use crate::runtime::{drive, Metered, RunOutcome, RunSink, Runtime};
use crate::sink::{Sink, SinkError};

/// Runs one simulated experiment of `cfg` with `strategy` from t = 0 as fast as it
/// computes, every message to `sink`.
pub fn run(cfg: &Config, strategy: Strategy, sink: &mut dyn Sink) -> Result<RunOutcome, SinkError> {
    run_on(cfg, strategy, &mut Runtime::simulated(), &mut Metered::new(sink))
}

/// [`run`] on a given runtime (a paced clock, a stop token, a progress observer) and sink
/// stack, which keeps the metrics when the run fails.
pub fn run_on(
    cfg: &Config,
    strategy: Strategy,
    rt: &mut Runtime<'_>,
    out: &mut RunSink<'_>,
) -> Result<RunOutcome, SinkError> {
    let mut centre = Centre::new(cfg, strategy);
    let mut world = world::SimWorld::new(cfg);
    drive(&mut centre, &mut world, 0, rt, out)
}

//! The documented limits: every size that drives a run's memory or time, and the range of
//! every number that could overflow the arithmetic of a run. [`Config::validate`] checks
//! them before any work starts, wherever a configuration comes from (built-in, file,
//! `--set`, a recording's `formlog.run`). docs/LIMITS.md lists them for users.
//!
//! [`Config::validate`]: super::Config::validate

/// Longest run, s of simulated time: 55 × the paper's 65 s runs. A periodic run records
/// every robot's true pose each Δ, so the file and the time grow with it.
pub const MAX_DURATION_S: f64 = 3600.0;

/// Finest grid Δ, s: 10 × finer than the paper's Δ = 10 ms. Every STC prediction steps
/// through the grid, so a finer Δ costs time even when the run is short.
pub const MIN_DELTA_S: f64 = 1e-3;

/// Most grid instants in a run (run.duration / run.delta): one hour at the paper's
/// Δ = 10 ms. Each instant is a true pose per robot in memory and on disk.
pub const MAX_TICKS: u64 = 360_000;

/// Most robots: the paper has 3; each adds a UKF, a trigger group and a track.
pub const MAX_ROBOTS: usize = 10;

/// Most robot-instants of one run (robots × ticks): the paper's three robots for an hour
/// at Δ = 10 ms, about 300 MB of recording.
pub const MAX_ROBOT_TICKS: u64 = 3 * MAX_TICKS;

/// Most cameras: the paper has 4; every pose is tested against every view.
pub const MAX_CAMERAS: usize = 64;

/// Most path segments: the leader's path is searched segment by segment.
pub const MAX_SEGMENTS: usize = 1000;

/// Most Monte Carlo runs per strategy (`compare --runs`): 1000 × the paper's Table 2.
pub const MAX_RUNS: u64 = 100_000;

/// Most robot-instants a whole `compare` may simulate (runs × strategies × robots ×
/// ticks): about 34 × the paper's Table 2 (100 runs × 3 strategies × 3 robots × 6500),
/// minutes on two cores.
pub const MAX_STUDY_ROBOT_TICKS: u64 = 200_000_000;

/// Most points of a sweep grid (the product of its `--vary` counts): each point is a
/// file, a row per strategy and a mark in the figure.
pub const MAX_SWEEP_POINTS: u64 = 100_000;

/// Most runs of a whole sweep grid, all shards together (points × strategies × runs per
/// point): 10⁷ runs of the paper's 65 s are about 80 core-hours, a cluster's day.
pub const MAX_SWEEP_RUNS: u64 = 10_000_000;

/// Most robot-instants one sweep process may simulate (its share of the points ×
/// strategies × runs × robots × ticks): 10 × the `compare` limit, about 25 minutes on two
/// cores. A larger grid is split with `--shard K/N`.
pub const MAX_SWEEP_ROBOT_TICKS: u64 = 10 * MAX_STUDY_ROBOT_TICKS;

/// Largest scenario file, bytes (the built-in ones are under 5 kB). Checked while
/// reading, so `/dev/zero` or a FIFO cannot exhaust memory.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// Largest |x|, |y| of any position (initial poses, path start, camera views), m: an
/// arena of 2000 km; squares of distances then stay far from overflow.
pub const MAX_COORD_M: f64 = 1e6;

/// Largest |θ| of a configured heading, rad (it is wrapped to (−π, π] anyway).
pub const MAX_ANGLE_RAD: f64 = 1e3;

/// Largest gain K_v, 1/s, and K_ω (paper: 0.8 and 0.05). Larger gains only saturate
/// the Δ-sampled loop, and 1e160 overflows V̇ to NaN.
pub const MAX_GAIN: f64 = 1e3;
/// The largest actuator gain a world may have (`world.gain`): twice the command is far past
/// any robot.
pub const MAX_ACTUATOR_GAIN: f64 = 2.0;

/// Largest Lyapunov threshold V0 (paper: 1e-4); above it every update is a t_max one.
pub const MAX_V0: f64 = 1e6;

/// Fastest leader, m/s (the paper's robots drive at 0.1 m/s).
pub const MAX_SPEED_M_S: f64 = 100.0;

/// Largest |κ| of a path segment, 1/m: a turn of 1 mm radius.
pub const MAX_CURVATURE: f64 = 1e3;

/// Longest path segment, m (the arena bound).
pub const MAX_SEGMENT_M: f64 = MAX_COORD_M;

/// Largest |lateral| offset from the leader's track, m.
pub const MAX_LATERAL_M: f64 = 1000.0;

/// Longest distance a robot may follow behind the leader, m.
pub const MAX_BEHIND_M: f64 = 1000.0;

/// Largest delay bound τ_s, τ_t, τ_c, τ_r and servo time constant, s.
pub const MAX_DELAY_S: f64 = 60.0;

/// Largest camera position noise σ, m (the paper's cameras: about 1 cm).
pub const MAX_NOISE_XY_M: f64 = 100.0;

/// Largest camera heading noise σ, rad.
pub const MAX_NOISE_THETA_RAD: f64 = 10.0;

/// Largest UKF noise parameter (q_xy, q_theta, r_xy, r_theta): covariances are their
/// squares times time, far from overflow.
pub const MAX_ESTIMATOR_NOISE: f64 = 1e6;

/// Most timeline marks of one recording in `formlog report` (a mark per decision and robot
/// updated, each with its `explain` text, about 1.5 kB of page): a 65 s periodic run of the
/// paper's three robots (19 500 marks, a 29 MB page) fits.
pub const MAX_REPORT_MARKS: u64 = 20_000;

/// Largest golden manifest (`golden.toml`), bytes; read at most this + 1 byte.
pub const MAX_MANIFEST_BYTES: u64 = 1 << 20;

/// Most entries in a golden manifest: each is a run and a recording checked in.
pub const MAX_GOLDEN_ENTRIES: usize = 1000;

/// Most robot-instants one `golden check` or `bless` may simulate (all its entries
/// together): ten runs of the longest size ([`MAX_ROBOT_TICKS`]).
pub const MAX_GOLDEN_ROBOT_TICKS: u64 = 10 * MAX_ROBOT_TICKS;

/// Largest golden recording, bytes: a run of [`MAX_ROBOT_TICKS`] records about 300 MB,
/// and the diff reads the golden file whole, however long it is.
pub const MAX_GOLDEN_FILE_BYTES: u64 = 1 << 30;

/// Slowest `--rate` of `record --realtime` and `play`, × real time: a run then lasts 10 ×
/// its length (an hour's run, 10 h of wall time).
pub const MIN_LIVE_RATE: f64 = 0.1;

/// Fastest `--rate`, × real time: faster, the pacing is past what a viewer can follow and
/// a plain `record` (no pacing) is what is wanted.
pub const MAX_LIVE_RATE: f64 = 1000.0;

/// Most bytes `diff` holds in memory (each message's payload and about 40 bytes of
/// bookkeeping), all topics together, while messages wait for
/// their partner in the other recording; beyond it they wait in unnamed temporary files
/// (see `analysis/align.rs`). A 600 s periodic against a 600 s centralized paper-lab
/// recording holds 2.8 MB at its peak.
pub const MAX_DIFF_HELD_BYTES: usize = 8 << 20;

/// The largest bag `formlog import` reads, bytes (all its MCAP files together): a bag is
/// read into memory whole, and an hour of three robots' 100 Hz poses and commands is
/// tens of MB.
pub const MAX_IMPORT_BYTES: u64 = 1 << 30;

/// The largest mapping file of `formlog import`, bytes.
pub const MAX_MAP_BYTES: u64 = 1 << 20;

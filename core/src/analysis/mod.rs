//! What is computed from message streams and recordings: the run metrics, field-level JSON
//! comparison, channel schemas compared, the two-recording diff, the series of the paper's figures and the
//! Pareto front of a sweep; and the 95 % intervals of everything formlog estimates ([`stats`]).

mod align;
pub(crate) mod diff;
pub(crate) mod explain;
pub(crate) mod jsondiff;
pub(crate) mod metrics;
pub(crate) mod pareto;
pub(crate) mod plotdata;
pub(crate) mod schemadiff;
mod spill;
pub mod stats;

pub use diff::{diff, DiffOptions, DiffReport, FiguresComparison, MetadataDifference};
pub use explain::why::reason_name;
pub use explain::{explain, explain_all, Explanation, FoldedMeasurement, Select};
pub use jsondiff::{first_difference, Tolerance};
pub use metrics::{FormationMetrics, MetricsAccumulator, RobotMetrics, RunMetrics};
pub use pareto::{best_under, pareto_optimal};
pub use plotdata::{PlotData, RobotSeries};
pub use schemadiff::SchemaDifference;

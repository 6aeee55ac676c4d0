//! Why the next update is when it is: the decision's `next_reason` checked against the
//! controller's own prediction (`trigger::predict_next`, `trigger::lyapunov_held`) run again
//! on the logged commands, and put in words.

use super::{secs_str, v_str};
use crate::controller::trajectory::Formation;
use crate::controller::trigger::{lyapunov_held, predict_next, HeldRobot, StcParams};
use crate::time::secs;
use formlog_schemas::{TriggerDecision, TriggerReason};
use serde::Serialize;

/// One sample of the predicted Lyapunov function of the decision's group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CurvePoint {
    /// Grid instant, ns.
    pub t_ns: u64,
    /// V (10) or V_n (9) with every robot of the group holding its new command from t_k.
    pub v: f64,
}

/// Why t_{k+1} is when it is.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WhyNext {
    /// The decision's `next_reason`.
    pub next_reason: TriggerReason,
    /// t_{k+1} − t_k, s.
    pub interval_s: f64,
    /// In words, with the numbers.
    pub summary: String,
    /// The threshold the prediction tested V against (V0 or V0/N).
    pub threshold: f64,
    /// Predicted V at t_{k+1}, as logged.
    pub predicted_v_next: f64,
    /// Predicted V one grid step before t_{k+1} (none when t_{k+1} = t_k + Δ).
    pub v_before: Option<f64>,
    /// The largest predicted V strictly between t_k and t_{k+1}.
    pub peak_before: Option<f64>,
    /// For STC: the instant and reason the prediction (26)/(27) gives when run again on the
    /// logged commands; it equals the logged one unless the update was brought forward.
    pub stc_next_t_ns: Option<u64>,
    /// The reason of that prediction.
    pub stc_reason: Option<TriggerReason>,
    /// For STC: the first grid instant meeting V̇ ≥ 0 ∧ V ≥ threshold, before the t_min clamp.
    pub unclamped_t_ns: Option<u64>,
    /// The predicted V on the grid from t_k to t_{k+1}.
    pub curve: Vec<CurvePoint>,
}

/// The prediction's inputs: the group's robots as the Centre held them and the parameters.
pub struct Inputs<'a> {
    /// The reference generator of the run.
    pub formation: &'a Formation,
    /// Every robot of the decision with the pose and command of its logged command.
    pub held: &'a [HeldRobot],
    /// The run's STC parameters with this decision's threshold.
    pub stc: StcParams,
    /// The robots of the group held still for want of any measurement.
    pub holding: Vec<formlog_schemas::RobotId>,
}

/// Explains the next instant of decision `d`.
pub fn why_next(d: &TriggerDecision, inp: &Inputs<'_>) -> WhyNext {
    let (t_k, next) = (d.t_ns, d.next_t_ns);
    let p = &inp.stc;
    let curve: Vec<CurvePoint> = (t_k..=next)
        .step_by(p.delta_ns as usize)
        .chain((next > t_k && (next - t_k) % p.delta_ns != 0).then_some(next))
        .map(|t| CurvePoint { t_ns: t, v: lyapunov_held(inp.formation, inp.held, t_k, t, p.kv) })
        .collect();
    let inner = &curve[1.min(curve.len())..curve.len().saturating_sub(1)];
    let v_before = inner.last().map(|c| c.v);
    let peak_before = inner.iter().map(|c| c.v).reduce(f64::max);
    let stc =
        (d.next_reason != TriggerReason::Periodic).then(|| predict_next(inp.formation, inp.held, t_k, p));
    let unclamped = stc.map(|_| {
        predict_next(inp.formation, inp.held, t_k, &StcParams { t_min_ns: p.delta_ns, ..*p }).next_t_ns
    });
    let mut why = WhyNext {
        next_reason: d.next_reason,
        interval_s: secs(next - t_k),
        summary: String::new(),
        threshold: d.threshold,
        predicted_v_next: d.predicted_next_lyapunov,
        v_before,
        peak_before,
        stc_next_t_ns: stc.map(|s| s.next_t_ns),
        stc_reason: stc.map(|s| s.reason),
        unclamped_t_ns: unclamped,
        curve,
    };
    why.summary = words(d, &why, inp);
    why
}

/// The explanation in words.
fn words(d: &TriggerDecision, w: &WhyNext, inp: &Inputs<'_>) -> String {
    let p = &inp.stc;
    let gap = secs_str(d.next_t_ns - d.t_ns);
    let thr = v_str(d.threshold);
    match d.next_reason {
        TriggerReason::Periodic => format!("periodic: the next update is one grid step Δ = {gap} later"),
        TriggerReason::TMax => {
            let peak = w.peak_before.map_or("—".into(), v_str);
            format!(
                "t_max reached: no predicted event (V̇ ≥ 0 and V ≥ {thr}) within t_max = {gap}; \
                 the predicted V peaked at {peak} before it and is {} at t_k + t_max",
                v_str(d.predicted_next_lyapunov)
            )
        }
        TriggerReason::Lyapunov => match w.unclamped_t_ns {
            Some(u) if u < d.t_ns + p.t_min_ns => format!(
                "t_min clamp: the predicted V met V̇ ≥ 0 and V ≥ {thr} already at t_k + {}, \
                 sooner than t_min = {}, so the update waits until t_k + t_min (V = {})",
                secs_str(u - d.t_ns),
                secs_str(p.t_min_ns),
                v_str(d.predicted_next_lyapunov)
            ),
            _ => match w.v_before {
                Some(v) if v < d.threshold => format!(
                    "the predicted V rises through the threshold {thr} (V̇ ≥ 0) after {gap}, reaching {}; \
                     one step before it was {} ({} under the threshold)",
                    v_str(d.predicted_next_lyapunov),
                    v_str(v),
                    v_str(d.threshold - v)
                ),
                _ => format!(
                    "the predicted V stops decreasing (V̇ ≥ 0) after {gap} at {}, above the threshold {thr}: \
                     the held command no longer brings V down",
                    v_str(d.predicted_next_lyapunov)
                ),
            },
        },
        TriggerReason::Remeasure => {
            let held: Vec<String> = inp.holding.iter().map(|r| format!("R{r}")).collect();
            let cause = if held.is_empty() {
                "this update ran without a fresh measurement (measured: false)".to_string()
            } else {
                format!("{} never measured and held still", held.join(", "))
            };
            let stc = match (w.stc_next_t_ns, w.stc_reason) {
                (Some(t), Some(r)) => format!(
                    "; the prediction alone would have waited {} ({})",
                    secs_str(t - d.t_ns),
                    reason_name(r)
                ),
                _ => String::new(),
            };
            format!(
                "remeasure: {cause}, so the next update is brought forward to t_k + {gap}, the earliest \
                 instant a newly requested measurement can reach{stc}"
            )
        }
        TriggerReason::Initial => "initial: the first update of the run".into(),
    }
}

/// The name a reason has in the log.
pub fn reason_name(r: TriggerReason) -> &'static str {
    match r {
        TriggerReason::Initial => "initial",
        TriggerReason::Lyapunov => "lyapunov",
        TriggerReason::TMax => "t_max",
        TriggerReason::Periodic => "periodic",
        TriggerReason::Remeasure => "remeasure",
    }
}

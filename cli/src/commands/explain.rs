//! `formlog explain`: the chain behind one trigger decision of a recording, for one robot,
//! as a few aligned lines or as JSON.

use crate::cli::ExplainArgs;
use crate::exit::{Code, InputError};
use formlog_core::analysis::reason_name;
use formlog_core::analysis::{self, Explanation, FoldedMeasurement, Select};
use formlog_schemas::Pose2D;

/// Runs the verb.
pub(crate) fn run(a: ExplainArgs) -> anyhow::Result<Code> {
    let sel = match (a.at, a.decision) {
        (Some(at), None) => Select::At(at),
        (None, Some(k)) => Select::Index(k),
        _ => return Err(InputError("give one of --at SECONDS or --decision K".into()).into()),
    };
    let src = formlog_core::recording::source(&a.file)?;
    let e = analysis::explain(&a.file, &src.config, a.robot, sel)?;
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&e)?)?;
    } else {
        crate::out!("{}", text(&e))?;
    }
    Ok(Code::Ok)
}

/// Seconds of a time in ns, to the millisecond.
fn s(ns: u64) -> String {
    format!("{:.3} s", ns as f64 / 1e9)
}

/// A duration in ns, in ms below a second.
fn dur(ns: i128) -> String {
    if ns.abs() < 1_000_000_000 {
        format!("{} ms", ns as f64 / 1e6)
    } else {
        format!("{:.3} s", ns as f64 / 1e9)
    }
}

fn pose(p: &Pose2D) -> String {
    format!("({:.4} m, {:.4} m, {:.4} rad)", p.x, p.y, p.theta)
}

/// The label column of the text form.
const LABEL: usize = 13;

fn line(label: &str, text: &str) -> String {
    format!("{label:<LABEL$}{text}\n")
}

/// The plain-text form: one aligned block per link of the chain.
pub(crate) fn text(e: &Explanation) -> String {
    let d = &e.decision.logged;
    let robots: Vec<String> = d.robot_ids.iter().map(|r| format!("R{r}")).collect();
    let mut out = line(
        "decision",
        &format!(
            "R{} k = {} of {}: t_k = {} ({}, {}), reason {}, {}",
            e.robot_id,
            e.decision.k,
            e.decision.of,
            s(d.t_ns),
            d.strategy,
            robots.join(" "),
            reason_name(d.reason),
            if d.measured { "measured" } else { "not measured" }
        ),
    );
    out += &line(
        "",
        &format!(
            "V = {:.3e} (threshold {:.3e}); next t_k+1 = {} (+{}, {}), predicted V {:.3e}",
            d.lyapunov,
            d.threshold,
            s(d.next_t_ns),
            dur(d.next_t_ns as i128 - d.t_ns as i128),
            reason_name(d.next_reason),
            d.predicted_next_lyapunov
        ),
    );
    out += &measurements(e);
    out += &match &e.ukf {
        Some(u) => line(
            "ukf",
            &format!(
                "predict to t_k: {}, σ = ({:.1} mm, {:.1} mm, {:.1} mrad){}",
                pose(&u.mean),
                libm::sqrt(u.covariance[0]) * 1e3,
                libm::sqrt(u.covariance[4]) * 1e3,
                libm::sqrt(u.covariance[8]) * 1e3,
                if u.fallback { ", covariance repaired" } else { "" }
            ),
        ),
        None => line("ukf", "no estimate: the robot has never been measured"),
    };
    out += &control(e);
    out += &command(e);
    out += &line("why next", &e.why_next.summary);
    out
}

fn measurements(e: &Explanation) -> String {
    let mut out = String::new();
    let label = |i: usize| if i == 0 { "measurements" } else { "" };
    for (i, m) in e.measurements.iter().enumerate() {
        out += &line(label(i), &measurement(m));
    }
    if !e.decision.logged.measured {
        let fresh = e.measurements.iter().any(|m| m.for_this_update && m.correction.is_some());
        let alone = "the update ran on the UKF prediction alone";
        let text = match &e.request {
            _ if fresh => format!(
                "R{}'s measurement for this update arrived, but not every robot's: the update counts as \
                 not measured",
                e.robot_id
            ),
            Some(r) => format!(
                "request {} (sent {}, acquire at {}) brought no measurement in time (lost or late); {alone}",
                r.request_id,
                s(r.sent_at_ns),
                s(r.acquire_at_ns)
            ),
            None => format!(
                "no measurement was requested for this update: it came too soon for one (Remark 5); {alone}"
            ),
        };
        out += &line(label(e.measurements.len()), &text);
    }
    out
}

fn measurement(m: &FoldedMeasurement) -> String {
    let whose = match m.for_update_at_ns {
        Some(_) if m.for_this_update => "for this update".to_string(),
        Some(t) => format!("for t = {}", s(t)),
        None => "request not recorded".to_string(),
    };
    let fold = if m.correction.is_some() { "corrected the UKF" } else { "stale: dropped" };
    format!(
        "camera {} request {} ({whose}): acquired {}, arrived {}, age {} at t_k; {fold}",
        m.camera_id,
        m.request_id,
        s(m.acquired_at_ns),
        s(m.arrived_at_ns),
        dur((m.age_at_t_k_s * 1e9).round() as i128)
    )
}

fn control(e: &Explanation) -> String {
    let c = &e.control;
    let r = &c.reference;
    let mut out = line(
        "control",
        &format!(
            "reference ({:.4} m, {:.4} m, {:.4} rad), v_r = {:.4} m/s, ω_r = {:.4} rad/s",
            r.x, r.y, r.theta, r.v, r.omega
        ),
    );
    let Some(l) = &c.law else {
        let text = format!("held still at the nominal initial pose {}: never measured", pose(&c.state));
        return out + &line("", &text);
    };
    out += &line("", &format!("state {}", pose(&c.state)));
    out += &line(
        "",
        &format!(
            "d = {:.4} m, α = {:.4} rad, e_Θ = {:.4} rad; v_md = {:.4} m/s, Θ_md = {:.4} \
                rad, Θ̇_md = {:.4} rad/s",
            l.d, l.alpha, l.e_theta, l.v_md, l.theta_md, l.theta_md_dot
        ),
    );
    let same =
        if l.equals_command { "equal to the logged command" } else { "DIFFERENT from the logged command" };
    out + &line("", &format!("law (5)–(6): v = {:.6} m/s, ω = {:.6} rad/s, {same}", l.v, l.omega))
}

fn command(e: &Explanation) -> String {
    let c = &e.command;
    let l = &c.logged;
    let head = format!(
        "v = {:.6} m/s, ω = {:.6} rad/s{}, sent {}",
        l.v,
        l.omega,
        if l.hold { " (hold)" } else { "" },
        s(c.sent_at_ns)
    );
    let fate = match (c.delivery_recorded, c.delivered_at_ns, c.applied_at_ns) {
        (false, _, _) => format!("delivery not recorded; to apply at t_r = {}", s(l.apply_at_ns)),
        (true, None, _) => "lost: the robot kept its previous command".to_string(),
        (true, Some(d), Some(a)) if a > l.apply_at_ns => {
            format!("delivered {}, after t_r = {}: applied late, on arrival", s(d), s(l.apply_at_ns))
        }
        (true, Some(d), _) => {
            format!("delivered {}, applied at t_r = {} (t_k − τ_r)", s(d), s(l.apply_at_ns))
        }
    };
    line("command", &format!("{head}; {fate}"))
}

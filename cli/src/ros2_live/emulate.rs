//! `formlog emulate` on a ROS 2 graph: the emulated lab ([`Ros2Lab`]) on a zenoh session.
//! On loopback it hosts the router when none listens there (as rmw_zenohd would), else it
//! joins the one that does. It ends when the Centre's node has left the graph (and a
//! grace), at the latest `run.duration` plus the margin.

use super::zenoh_bus::{Role, ZenohBus};
use crate::cli::EmulateArgs;
use crate::exit::InputError;
use formlog_core::field::ros2::bus::Bus;
use formlog_core::field::{LabStats, Ros2Lab};
use formlog_core::runtime::CentreClock;
use formlog_core::{Config, Sink};
use std::sync::Arc;
use std::time::Duration;

/// True for an endpoint on this machine's loopback (`tcp/127.0.0.1:P`, `tcp/[::1]:P`,
/// `tcp/localhost:P`): the only ones the emulator listens or connects on.
fn loopback(endpoint: &str) -> bool {
    let Some(addr) = endpoint.strip_prefix("tcp/") else { return false };
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    matches!(host, "127.0.0.1" | "[::1]" | "localhost")
}

/// The emulator's session: the router on the scenario's endpoints when it can listen
/// there, else a client of the router already listening.
fn open(cfg: &Config, clock: &CentreClock) -> anyhow::Result<(ZenohBus, Role)> {
    let ros2 = cfg.field.as_ref().and_then(|f| f.ros2.as_ref()).expect("checked by the caller");
    if let Some(e) = ros2.router.iter().find(|e| !loopback(e)) {
        return Err(InputError(format!(
            "field.ros2.router: {e} is not a loopback endpoint; the emulator listens and connects only on tcp/127.0.0.1, tcp/[::1] or tcp/localhost"
        ))
        .into());
    }
    let clock: Arc<dyn formlog_core::runtime::Clock> = Arc::new(*clock);
    match ZenohBus::open(Role::Router, &ros2.router, None, clock.clone()) {
        Ok(bus) => Ok((bus, Role::Router)),
        Err(listen) => ZenohBus::open(Role::Client, &ros2.router, None, clock).map(|b| (b, Role::Client)).map_err(|connect| {
            InputError(format!(
                "field.ros2.router = {:?}: cannot listen there ({listen}) nor join a router there ({connect})",
                ros2.router
            ))
            .into()
        }),
    }
}

/// Plays the lab until it is finished; `Ok(None)` when no Centre joined within `wait_ns`.
pub(crate) fn run(
    a: &EmulateArgs,
    cfg: &Config,
    wait_ns: u64,
    clock: &CentreClock,
    truth: &mut dyn Sink,
) -> anyhow::Result<Option<(bool, LabStats)>> {
    let (mut bus, role) = open(cfg, clock)?;
    let unix_at_start = clock.origin_unix_ns();
    let mut lab = Ros2Lab::new(cfg, &mut bus, unix_at_start)?;
    let ros2 = cfg.field.as_ref().and_then(|f| f.ros2.as_ref()).expect("checked");
    let hosting = if role == Role::Router { "hosting the router" } else { "joined the router" };
    eprintln!(
        "formlog: emulating {} robots on {} ({hosting}), domain {}",
        cfg.robots.len(),
        ros2.router.join(", "),
        ros2.domain_id
    );
    let stop = crate::interrupt::stop_token();
    loop {
        let now = clock.now_ns();
        if stop.is_requested() {
            return Ok(Some((true, lab.stats())));
        }
        if !lab.centre_seen() && now >= wait_ns {
            return Ok(None);
        }
        lab.poll(now, &mut bus, truth)?;
        if lab.finished(now) {
            let _ = a;
            return Ok(Some((false, lab.stats())));
        }
        let wait =
            Duration::from_nanos(lab.next_deadline_ns().saturating_sub(now)).min(Duration::from_millis(20));
        if let Some(e) = bus.next(wait) {
            lab.on_event(clock.now_ns(), e, truth)?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_loopback_endpoints_are_the_emulators() {
        for e in ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447"] {
            assert!(loopback(e), "{e}");
        }
        for e in ["tcp/192.0.2.1:7447", "udp/127.0.0.1:7447", "tcp/0.0.0.0:7447", "tls/127.0.0.1:7447"] {
            assert!(!loopback(e), "{e}");
        }
    }
}

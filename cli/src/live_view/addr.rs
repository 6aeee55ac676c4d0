//! The `--live-view ADDR` argument: any address the user gives is accepted (the choice is
//! theirs, as with Foxglove's own bridges), but one off loopback is warned about.

use crate::exit::InputError;
use std::net::{SocketAddr, ToSocketAddrs};

/// The address to bind: `HOST:PORT` (port 0 picks a free one), resolved to its first address.
pub(crate) fn parse(addr: &str) -> Result<SocketAddr, InputError> {
    let bad =
        || InputError(format!("--live-view {addr}: not an address; give HOST:PORT, e.g. 127.0.0.1:8765"));
    addr.to_socket_addrs().map_err(|_| bad())?.next().ok_or_else(bad)
}

/// The warning for an address other viewers on the network can reach; `None` on loopback.
pub(crate) fn warning(addr: SocketAddr) -> Option<String> {
    (!addr.ip().is_loopback()).then(|| {
        format!(
            "formlog: warning: the live view on {addr} is unauthenticated and reachable from \
                the network; use 127.0.0.1 to keep it on this machine"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_addresses_bind_without_a_warning() {
        for a in ["127.0.0.1:8765", "127.0.0.1:0", "[::1]:8765"] {
            let addr = parse(a).unwrap();
            assert!(addr.ip().is_loopback(), "{a}");
            assert_eq!(warning(addr), None, "{a}");
        }
        assert_eq!(parse("127.0.0.1:0").unwrap().port(), 0);
    }

    #[test]
    fn an_address_off_loopback_is_accepted_with_one_warning_line() {
        // RFC 5737 documentation address and the wildcard: both reach beyond this machine.
        // A pure function of the address: nothing is bound or sent.
        for a in ["192.0.2.7:8765", "0.0.0.0:8765"] {
            let w = warning(a.parse().unwrap()).expect(a);
            assert!(w.contains("unauthenticated") && !w.contains('\n'), "{w}");
        }
    }

    #[test]
    fn a_malformed_address_is_refused_naming_the_argument() {
        for a in ["8765", "127.0.0.1", "127.0.0.1:99999", ""] {
            let e = parse(a).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--live-view {a}:")), "{e}");
        }
    }
}

//! Datagrams of wire protocol v1 (docs/PROTOCOL.md) in and out: [`encode`] and [`decode`]
//! (size, HMAC tag, JSON, version, values in range), and the [`Gate`] every receiving end
//! puts them through (known sender at its address, session, sequence, kinds it may send).
//! A datagram from the network is untrusted: anything that fails is a [`Rejection`], never a
//! panic, and never reaches the Centre.

use formlog_schemas::wire::{Body, Envelope, CENTRE, MAX_DATAGRAM_BYTES, WIRE_VERSION};
use formlog_schemas::{Pose2D, ZeroRobotId};
use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::collections::BTreeMap;
use std::fmt;
use std::net::SocketAddr;

/// The largest speed a command or measurement may carry, m/s or rad/s (far above any lab
/// robot; anything beyond is a corrupt or hostile datagram).
pub const MAX_SPEED: f64 = 100.0;
/// The largest coordinate a pose may carry, m.
pub const MAX_COORDINATE: f64 = 1e6;
/// The most robots one request may name.
const MAX_REQUEST_ROBOTS: usize = 64;

/// Why a datagram was refused (its name is recorded on `/network/rejected`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Reason {
    /// Larger than [`MAX_DATAGRAM_BYTES`].
    Oversized,
    /// Not a JSON envelope of the protocol.
    Malformed,
    /// Another protocol version.
    Version,
    /// From an address the scenario does not list, or naming another sender than its address's.
    UnknownSender,
    /// Not the sender's current session (or no hello yet).
    Session,
    /// A sequence number at or below one already seen: a replay or a late duplicate.
    Replayed,
    /// A kind this sender may not send.
    ForbiddenKind,
    /// An id, time or value out of range, or not finite.
    OutOfRange,
    /// A key is set and the datagram carries no tag.
    Unsigned,
    /// The tag does not match the key.
    BadSignature,
}

impl Reason {
    /// Every reason, for counting by reason.
    pub const ALL: [Reason; 10] = [
        Reason::Oversized,
        Reason::Malformed,
        Reason::Version,
        Reason::UnknownSender,
        Reason::Session,
        Reason::Replayed,
        Reason::ForbiddenKind,
        Reason::OutOfRange,
        Reason::Unsigned,
        Reason::BadSignature,
    ];

    /// The name recorded and counted.
    pub fn name(self) -> &'static str {
        match self {
            Reason::Oversized => "oversized",
            Reason::Malformed => "malformed",
            Reason::Version => "version",
            Reason::UnknownSender => "unknown_sender",
            Reason::Session => "session",
            Reason::Replayed => "replayed",
            Reason::ForbiddenKind => "forbidden_kind",
            Reason::OutOfRange => "out_of_range",
            Reason::Unsigned => "unsigned",
            Reason::BadSignature => "bad_signature",
        }
    }
}

/// A refused datagram: why, in a word and in a sentence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rejection {
    /// The reason.
    pub reason: Reason,
    /// What exactly was wrong.
    pub detail: String,
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.reason.name(), self.detail)
    }
}

/// A refusal of `reason` that says `detail`.
pub fn reject(reason: Reason, detail: impl Into<String>) -> Rejection {
    Rejection { reason, detail: detail.into() }
}

/// A pre-shared HMAC-SHA256 key (`field.key_file`).
#[derive(Clone)]
pub struct Key(Vec<u8>);

impl Key {
    /// A key from the bytes of a key file (surrounding whitespace ignored). Refuses an
    /// empty key.
    pub fn from_file_bytes(bytes: &[u8]) -> Option<Key> {
        let text = bytes.trim_ascii();
        (!text.is_empty()).then(|| Key(text.to_vec()))
    }

    fn tag(&self, payload: &[u8]) -> Hmac<Sha256> {
        let mut mac = Hmac::<Sha256>::new_from_slice(&self.0).expect("HMAC takes any key length");
        mac.update(payload);
        mac
    }
}

/// The largest key file read, bytes.
pub const MAX_KEY_BYTES: u64 = 4096;

/// `field.key_file` cannot be used as a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("field.key_file = {path}: {problem}")]
pub struct KeyFileError {
    /// The file.
    pub path: String,
    /// What is wrong and what is allowed.
    pub problem: String,
}

/// The pre-shared key of a `[field]` section: `None` when `key_file` is empty. The file is
/// read at most [`MAX_KEY_BYTES`] + 1 bytes, so a wrong path (a device, a FIFO) cannot
/// stall or fill memory. Both ends of a capture read their key here.
pub fn read_key(key_file: &str) -> Result<Option<Key>, KeyFileError> {
    use std::io::Read;
    if key_file.is_empty() {
        return Ok(None);
    }
    let bad = |problem: String| KeyFileError { path: key_file.to_string(), problem };
    let mut bytes = Vec::new();
    std::fs::File::open(key_file)
        .and_then(|f| f.take(MAX_KEY_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| bad(e.to_string()))?;
    if bytes.len() as u64 > MAX_KEY_BYTES {
        return Err(bad(format!("larger than {MAX_KEY_BYTES} bytes; a key is a line of text")));
    }
    Key::from_file_bytes(&bytes).map(Some).ok_or_else(|| bad("empty; a key is a line of text".into()))
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Key(…)") // never print a secret
    }
}

/// An envelope as a datagram: its JSON, and with a key a newline and the HMAC-SHA256 of
/// the JSON in lowercase hex.
pub fn encode(envelope: &Envelope, key: Option<&Key>) -> Vec<u8> {
    let mut out = serde_json::to_vec(envelope).expect("envelopes serialize");
    if let Some(key) = key {
        let tag = key.tag(&out).finalize().into_bytes();
        out.push(b'\n');
        out.extend(tag.iter().flat_map(|b| format!("{b:02x}").into_bytes()));
    }
    out
}

/// Checks a datagram's size, tag, JSON, version and values; the envelope when all hold.
pub fn decode(bytes: &[u8], key: Option<&Key>) -> Result<Envelope, Rejection> {
    if bytes.len() > MAX_DATAGRAM_BYTES {
        return Err(reject(
            Reason::Oversized,
            format!("{} bytes; at most {MAX_DATAGRAM_BYTES}", bytes.len()),
        ));
    }
    let payload = verify(bytes, key)?;
    let envelope: Envelope = serde_json::from_slice(payload).map_err(|e| {
        // A robot id of 0 is well-formed JSON with a value out of range.
        let reason = if e.to_string().contains(&ZeroRobotId.to_string()) {
            Reason::OutOfRange
        } else {
            Reason::Malformed
        };
        reject(reason, e.to_string())
    })?;
    if envelope.v != WIRE_VERSION {
        return Err(reject(
            Reason::Version,
            format!("protocol version {}; this build speaks {WIRE_VERSION}", envelope.v),
        ));
    }
    check_values(&envelope.body)?;
    Ok(envelope)
}

/// The JSON part of a datagram, after checking its tag when a key is set.
fn verify<'a>(bytes: &'a [u8], key: Option<&Key>) -> Result<&'a [u8], Rejection> {
    let Some(key) = key else {
        return Ok(bytes);
    };
    let Some(i) = bytes.iter().rposition(|b| *b == b'\n') else {
        return Err(reject(Reason::Unsigned, "no HMAC tag, and a key is set"));
    };
    let (payload, hex) = (&bytes[..i], &bytes[i + 1..]);
    let tag = decode_hex(hex)
        .ok_or_else(|| reject(Reason::BadSignature, "the tag is not 64 lowercase hex digits"))?;
    key.tag(payload)
        .verify_slice(&tag)
        .map_err(|_| reject(Reason::BadSignature, "the tag does not match the key"))?;
    Ok(payload)
}

/// The tag's 32 bytes from exactly 64 lowercase hex digits (the protocol's form; an
/// upper-case digit is refused, so each tag has one spelling).
fn decode_hex(hex: &[u8]) -> Option<Vec<u8>> {
    if hex.len() != 64 || !hex.iter().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(b)) {
        return None;
    }
    hex.chunks(2).map(|p| u8::from_str_radix(std::str::from_utf8(p).ok()?, 16).ok()).collect()
}

fn check_values(body: &Body) -> Result<(), Rejection> {
    match body {
        Body::Measurement { pose, .. } => check_pose(pose),
        Body::Command { v, omega, .. } => {
            for (name, x) in [("v", v), ("omega", omega)] {
                if !(x.is_finite() && x.abs() <= MAX_SPEED) {
                    return Err(reject(
                        Reason::OutOfRange,
                        format!("{name} = {x}; allowed |{name}| ≤ {MAX_SPEED}"),
                    ));
                }
            }
            Ok(())
        }
        Body::Request { robot_ids, .. } if robot_ids.is_empty() || robot_ids.len() > MAX_REQUEST_ROBOTS => {
            Err(reject(
                Reason::OutOfRange,
                format!("a request for {} robots; 1–{MAX_REQUEST_ROBOTS}", robot_ids.len()),
            ))
        }
        _ => Ok(()),
    }
}

fn check_pose(p: &Pose2D) -> Result<(), Rejection> {
    let ok = |c: f64| c.is_finite() && c.abs() <= MAX_COORDINATE;
    if ok(p.x) && ok(p.y) && p.theta.is_finite() && p.theta.abs() <= 16.0 {
        Ok(())
    } else {
        Err(reject(Reason::OutOfRange, format!("pose ({}, {}, {}) out of range", p.x, p.y, p.theta)))
    }
}

/// What an endpoint is on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// The remote centre.
    Centre,
    /// Camera `c` (1-based).
    Camera(u32),
    /// Robot `n` (1-based).
    Robot(u32),
}

impl Role {
    /// The role of a wire name ("centre", "camera_2", "robot_1").
    pub fn of_name(name: &str) -> Option<Role> {
        if name == CENTRE {
            return Some(Role::Centre);
        }
        let (prefix, id) = name.rsplit_once('_')?;
        let id: u32 = id.parse().ok().filter(|i| *i > 0)?;
        match prefix {
            "camera" => Some(Role::Camera(id)),
            "robot" => Some(Role::Robot(id)),
            _ => None,
        }
    }

    /// Whether this endpoint may send `body`.
    pub fn may_send(self, body: &Body) -> bool {
        matches!(
            (self, body),
            (_, Body::Hello {} | Body::Goodbye {})
                | (Role::Centre, Body::Request { .. } | Body::Command { .. } | Body::Ping {})
                | (Role::Camera(_), Body::Measurement { .. } | Body::Pong { .. })
                | (Role::Robot(_), Body::Ack { .. } | Body::Pong { .. })
        )
    }
}

/// A known peer and what has been seen of it.
#[derive(Debug, Clone)]
struct Peer {
    name: String,
    role: Role,
    session: Option<u64>,
    last_seq: u64,
}

/// An accepted datagram: who sent it and what it says.
#[derive(Debug, Clone, PartialEq)]
pub struct Admitted {
    /// The sender's role.
    pub role: Role,
    /// The envelope.
    pub envelope: Envelope,
}

/// The receiving end's check of every datagram, with what it has seen of each peer.
#[derive(Debug, Clone)]
pub struct Gate {
    peers: BTreeMap<SocketAddr, Peer>,
    key: Option<Key>,
    robots: u32,
}

impl Gate {
    /// A gate for these peers (wire name, address) of a run with `robots` robots.
    pub fn new(peers: &[(String, SocketAddr)], robots: u32, key: Option<Key>) -> Gate {
        let peers = peers
            .iter()
            .map(|(name, addr)| {
                let role = Role::of_name(name).expect("peer names come from the scenario");
                (*addr, Peer { name: name.clone(), role, session: None, last_seq: 0 })
            })
            .collect();
        Gate { peers, key, robots }
    }

    /// The session a peer's hello established, if any.
    pub fn session_of(&self, addr: &SocketAddr) -> Option<u64> {
        self.peers.get(addr).and_then(|p| p.session)
    }

    /// Checks one datagram from `from`. A hello (re)starts the sender's session; any
    /// other kind must come in the current session with a sequence number above the last.
    pub fn admit(&mut self, from: SocketAddr, bytes: &[u8]) -> Result<Admitted, Rejection> {
        self.admit_checked(from, bytes, |_| Ok(()))
    }

    /// [`Gate::admit`] with the receiver's own check of the envelope (its times against
    /// the run, say), run with the others before anything is remembered of the datagram.
    pub fn admit_checked(
        &mut self,
        from: SocketAddr,
        bytes: &[u8],
        check: impl FnOnce(&Envelope) -> Result<(), Rejection>,
    ) -> Result<Admitted, Rejection> {
        // A stranger is refused before its bytes are even parsed.
        if !self.peers.contains_key(&from) {
            return Err(reject(Reason::UnknownSender, format!("{from} is not a device of the scenario")));
        }
        let envelope = decode(bytes, self.key.as_ref())?;
        let robots = self.robots;
        let peer = self.peers.get_mut(&from).expect("checked above");
        if envelope.sender != peer.name {
            let detail = format!("sends as {:?} from {}'s address {from}", envelope.sender, peer.name);
            return Err(reject(Reason::UnknownSender, detail));
        }
        if !peer.role.may_send(&envelope.body) {
            let detail = format!("{} may not send {}", peer.name, envelope.body.kind());
            return Err(reject(Reason::ForbiddenKind, detail));
        }
        // Every check before any change: a refused datagram leaves the peer as it was.
        check_sequence(peer, &envelope)?;
        check_robot_ids(&envelope.body, robots)?;
        check(&envelope)?;
        peer.session = Some(envelope.session);
        peer.last_seq = envelope.seq;
        Ok(Admitted { role: peer.role, envelope })
    }
}

/// Whether `e` may follow what was seen of `peer` (session, rising seq); changes nothing.
fn check_sequence(peer: &Peer, e: &Envelope) -> Result<(), Rejection> {
    let new_session = peer.session != Some(e.session);
    if new_session && !matches!(e.body, Body::Hello {}) {
        let detail = match peer.session {
            None => format!("{} has not said hello", peer.name),
            Some(s) => format!("session {} is not {}'s current one ({s})", e.session, peer.name),
        };
        return Err(reject(Reason::Session, detail));
    }
    if !new_session && e.seq <= peer.last_seq {
        return Err(reject(Reason::Replayed, format!("seq {} after {}", e.seq, peer.last_seq)));
    }
    Ok(())
}

fn check_robot_ids(body: &Body, robots: u32) -> Result<(), Rejection> {
    let ids: Vec<u32> = match body {
        Body::Measurement { robot_id, .. } => vec![robot_id.get()],
        Body::Request { robot_ids, .. } => robot_ids.iter().map(|r| r.get()).collect(),
        _ => return Ok(()),
    };
    match ids.iter().find(|id| **id > robots) {
        Some(id) => Err(reject(Reason::OutOfRange, format!("robot {id}; the run has robots 1–{robots}"))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_schemas::RobotId;
    use proptest::prelude::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    fn envelope(sender: &str, session: u64, seq: u64, body: Body) -> Envelope {
        Envelope { v: WIRE_VERSION, sender: sender.into(), session, seq, sent_at_ns: 5, body }
    }

    fn measurement(robot: u32, x: f64) -> Body {
        Body::Measurement {
            robot_id: RobotId::try_from(robot).unwrap(),
            request_id: 1,
            acquired_at_ns: 3,
            pose: Pose2D { x, y: 0.0, theta: 0.0 },
        }
    }

    fn gate(key: Option<Key>) -> Gate {
        Gate::new(&[("camera_1".into(), addr(1)), ("robot_1".into(), addr(2))], 3, key)
    }

    fn reason(g: &mut Gate, from: u16, bytes: &[u8]) -> Option<Reason> {
        g.admit(addr(from), bytes).err().map(|r| r.reason)
    }

    #[test]
    fn a_session_starts_with_hello_and_sequence_numbers_only_rise() {
        let mut g = gate(None);
        let m = |seq| encode(&envelope("camera_1", 7, seq, measurement(1, 0.5)), None);
        assert_eq!(reason(&mut g, 1, &m(1)), Some(Reason::Session), "no hello yet");
        assert_eq!(reason(&mut g, 1, &encode(&envelope("camera_1", 7, 1, Body::Hello {}), None)), None);
        assert_eq!(reason(&mut g, 1, &m(2)), None);
        assert_eq!(reason(&mut g, 1, &m(2)), Some(Reason::Replayed), "the same datagram again");
        assert_eq!(reason(&mut g, 1, &m(1)), Some(Reason::Replayed), "an older one");
        let other_session = encode(&envelope("camera_1", 8, 9, measurement(1, 0.5)), None);
        assert_eq!(reason(&mut g, 1, &other_session), Some(Reason::Session));
        // A restarted device says hello in a new session, and its numbers start again.
        assert_eq!(reason(&mut g, 1, &encode(&envelope("camera_1", 8, 1, Body::Hello {}), None)), None);
        assert_eq!(reason(&mut g, 1, &encode(&envelope("camera_1", 8, 2, measurement(1, 0.5)), None)), None);
    }

    #[test]
    fn senders_kinds_ids_and_values_are_checked() {
        let mut g = gate(None);
        let hello = |name: &str| encode(&envelope(name, 1, 1, Body::Hello {}), None);
        assert_eq!(reason(&mut g, 9, &hello("camera_1")), Some(Reason::UnknownSender), "unknown address");
        assert_eq!(reason(&mut g, 2, &hello("camera_1")), Some(Reason::UnknownSender), "robot_1's address");
        assert_eq!(reason(&mut g, 1, &hello("camera_1")), None);
        assert_eq!(reason(&mut g, 2, &hello("robot_1")), None);
        let ping = encode(&envelope("camera_1", 1, 2, Body::Ping {}), None);
        assert_eq!(reason(&mut g, 1, &ping), Some(Reason::ForbiddenKind), "only the Centre pings");
        let robot_measures = encode(&envelope("robot_1", 1, 2, measurement(1, 0.0)), None);
        assert_eq!(reason(&mut g, 2, &robot_measures), Some(Reason::ForbiddenKind));
        let robot_4 = encode(&envelope("camera_1", 1, 3, measurement(4, 0.0)), None);
        assert_eq!(reason(&mut g, 1, &robot_4), Some(Reason::OutOfRange), "the run has 3 robots");
        let far = encode(&envelope("camera_1", 1, 4, measurement(1, 2e6)), None);
        assert_eq!(reason(&mut g, 1, &far), Some(Reason::OutOfRange));
        let text = String::from_utf8(encode(&envelope("camera_1", 1, 5, measurement(1, 0.0)), None)).unwrap();
        let robot_0 = text.replacen("\"robot_id\":1", "\"robot_id\":0", 1);
        assert_ne!(robot_0, text);
        assert_eq!(reason(&mut g, 1, robot_0.as_bytes()), Some(Reason::OutOfRange), "ids start at 1");
        assert_eq!(reason(&mut g, 1, b"{\"v\":1"), Some(Reason::Malformed));
        assert_eq!(reason(&mut g, 1, &[b' '; MAX_DATAGRAM_BYTES + 1]), Some(Reason::Oversized));
        let v2 = String::from_utf8(hello("camera_1")).unwrap().replacen("\"v\":1", "\"v\":2", 1);
        assert_eq!(reason(&mut g, 1, v2.as_bytes()), Some(Reason::Version));
    }

    #[test]
    fn with_a_key_only_datagrams_signed_with_it_pass() {
        let key = Key::from_file_bytes(b"lab secret\n").unwrap();
        let other = Key::from_file_bytes(b"another").unwrap();
        let hello = envelope("camera_1", 1, 1, Body::Hello {});
        let mut g = gate(Some(key.clone()));
        assert_eq!(reason(&mut g, 1, &encode(&hello, None)), Some(Reason::Unsigned));
        assert_eq!(reason(&mut g, 1, &encode(&hello, Some(&other))), Some(Reason::BadSignature));
        let mut tampered = encode(&envelope("camera_1", 1, 1, measurement(1, 0.5)), Some(&key));
        tampered[40] ^= 1;
        assert!(matches!(reason(&mut g, 1, &tampered), Some(Reason::BadSignature | Reason::Malformed)));
        assert_eq!(reason(&mut g, 1, &encode(&hello, Some(&key))), None);
        // The tag is HMAC-SHA256 of the JSON, checkable by hand: 64 hex digits after '\n'.
        let signed = encode(&hello, Some(&key));
        let tail = &signed[signed.len() - 65..];
        assert_eq!(tail[0], b'\n');
        assert!(tail[1..].iter().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
    }

    #[test]
    fn a_key_file_is_read_capped_and_refused_when_empty_too_large_or_missing() {
        let dir = std::env::temp_dir().join(format!("formlog-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
        std::fs::write(path("ok"), "secret\n").unwrap();
        std::fs::write(path("empty"), " \n").unwrap();
        std::fs::write(path("big"), vec![b'k'; MAX_KEY_BYTES as usize + 1]).unwrap();
        assert!(read_key("").unwrap().is_none(), "no key file: nothing signed");
        assert!(read_key(&path("ok")).unwrap().is_some());
        let problem = |name: &str| read_key(&path(name)).unwrap_err().problem;
        assert_eq!(problem("empty"), "empty; a key is a line of text");
        assert_eq!(problem("big"), "larger than 4096 bytes; a key is a line of text");
        assert!(problem("missing").contains("No such file"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn roles_come_from_wire_names() {
        assert_eq!(Role::of_name("centre"), Some(Role::Centre));
        assert_eq!(Role::of_name("camera_12"), Some(Role::Camera(12)));
        assert_eq!(Role::of_name("robot_3"), Some(Role::Robot(3)));
        for bad in ["robot_0", "robot_", "drone_1", "camera_x", ""] {
            assert_eq!(Role::of_name(bad), None, "{bad}");
        }
    }

    /// What a stranger or a broken device could put in a valid stream at any point: each
    /// must be refused, and refused without a trace.
    fn hostile(kind: u8, seq: u64) -> (u16, Vec<u8>) {
        match kind % 7 {
            // From an address the scenario does not list.
            0 => (9, encode(&envelope("camera_1", 7, seq, measurement(1, 0.5)), None)),
            // The camera's address, a robot out of range, a seq far ahead.
            1 => (1, encode(&envelope("camera_1", 7, seq + 1_000_000, measurement(99, 0.5)), None)),
            // Another session, not a hello.
            2 => (1, encode(&envelope("camera_1", 8, seq + 1, measurement(1, 0.5)), None)),
            // A kind a camera may not send.
            3 => (1, encode(&envelope("camera_1", 7, seq + 1, Body::Ping {}), None)),
            // Another sender's name from the camera's address.
            4 => (1, encode(&envelope("robot_1", 7, seq + 1, measurement(1, 0.5)), None)),
            // A pose out of range.
            5 => (1, encode(&envelope("camera_1", 7, seq + 1, measurement(1, 1e9)), None)),
            // Not JSON.
            _ => (1, b"{\"v\":1,".to_vec()),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(22), ..ProptestConfig::default() })]
        /// Inserting any refused datagram anywhere in a valid stream leaves what the gate
        /// admits of the stream unchanged: every check runs before any state changes.
        #[test]
        fn a_refused_datagram_changes_nothing(n in 1usize..30, at in 0usize..31, kind in 0u8..7) {
            let stream: Vec<Vec<u8>> = std::iter::once(encode(&envelope("camera_1", 7, 1, Body::Hello {}), None))
                .chain((2..=n as u64 + 1).map(|seq| encode(&envelope("camera_1", 7, seq, measurement(1, seq as f64)), None)))
                .collect();
            let admitted = |g: &mut Gate, items: &[(u16, Vec<u8>)]| -> Vec<Admitted> {
                items.iter().filter_map(|(from, b)| g.admit(addr(*from), b).ok()).collect()
            };
            let clean: Vec<(u16, Vec<u8>)> = stream.iter().map(|b| (1, b.clone())).collect();
            let want = admitted(&mut gate(None), &clean);
            prop_assert_eq!(want.len(), clean.len(), "the valid stream is admitted whole");
            let at = at.min(clean.len());
            let mut dirty = clean.clone();
            dirty.insert(at, hostile(kind, at as u64));
            let mut g = gate(None);
            let mut got = Vec::new();
            for (i, (from, b)) in dirty.iter().enumerate() {
                match g.admit(addr(*from), b) {
                    Ok(a) => got.push(a),
                    Err(_) => prop_assert!(i == at, "only the inserted datagram is refused (at {})", i),
                }
            }
            prop_assert_eq!(got, want);
        }
    }

    #[test]
    fn an_upper_case_tag_is_refused() {
        let key = Key::from_file_bytes(b"secret").unwrap();
        let good = encode(&envelope("camera_1", 7, 1, Body::Hello {}), Some(&key));
        let (json, tag) = good.split_at(good.iter().rposition(|b| *b == b'\n').unwrap() + 1);
        let upper: Vec<u8> = json.iter().copied().chain(tag.to_ascii_uppercase()).collect();
        assert!(tag.iter().any(u8::is_ascii_lowercase), "the tag has letters to change");
        assert_eq!(reason(&mut gate(Some(key.clone())), 1, &good), None);
        assert_eq!(reason(&mut gate(Some(key)), 1, &upper), Some(Reason::BadSignature));
    }
}

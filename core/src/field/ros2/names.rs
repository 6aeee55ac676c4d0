//! rmw_zenoh's wire conventions (Jazzy, rmw_zenoh ≥ 0.2.4; docs/ROS2.md "Live" writes them
//! down): the key a topic's data travels on, the liveliness token that puts an entity in
//! the ROS 2 graph, the compact QoS string inside it, the entity's GID and the 33-byte
//! attachment every sample carries. Pure functions: the zenoh session is elsewhere.

use xxhash_rust::xxh3::xxh3_128;

/// The key space of every liveliness token.
pub const ADMIN_SPACE: &str = "@ros2_lv";
/// What stands for `/` inside one part of a token (and for an empty part).
const SLASH: char = '%';

/// What kind of entity a liveliness token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A node (`NN`).
    Node,
    /// A message publisher (`MP`).
    Publisher,
    /// A message subscription (`MS`).
    Subscription,
    /// A service server (`SS`): parsed, never declared.
    Service,
    /// A service client (`SC`): parsed, never declared.
    Client,
}

impl EntityKind {
    /// The two letters of the token.
    pub fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
            EntityKind::Service => "SS",
            EntityKind::Client => "SC",
        }
    }

    fn of_code(code: &str) -> Option<EntityKind> {
        Some(match code {
            "NN" => EntityKind::Node,
            "MP" => EntityKind::Publisher,
            "MS" => EntityKind::Subscription,
            "SS" => EntityKind::Service,
            "SC" => EntityKind::Client,
            _ => return None,
        })
    }
}

/// A topic's name, type and type hash, as the graph knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// The fully qualified name (`/robot1/cmd_vel`).
    pub name: String,
    /// The DDS-mangled type (`geometry_msgs::msg::dds_::Twist_`).
    pub type_name: String,
    /// `RIHS01_` and 64 hex digits.
    pub type_hash: String,
    /// The compact QoS string ([`qos`]).
    pub qos: String,
}

/// One entity of the graph: what a liveliness token says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entity {
    /// ROS domain id.
    pub domain: u32,
    /// The zenoh session's id, hex.
    pub zid: String,
    /// The node's id within its session.
    pub node_id: u64,
    /// The entity's id within its session (a node's is its node id).
    pub entity_id: u64,
    /// Node, publisher, subscription, service or client.
    pub kind: EntityKind,
    /// The security enclave (rcl's default is `/`).
    pub enclave: String,
    /// The node's namespace (`/`).
    pub namespace: String,
    /// The node's name.
    pub node: String,
    /// For a publisher or subscription: its topic.
    pub topic: Option<TopicInfo>,
}

/// One part of a token: every `/` replaced, and an empty part written as one `%` so the
/// token keeps its number of parts.
fn mangle(part: &str) -> String {
    if part.is_empty() {
        return SLASH.to_string();
    }
    part.replace('/', &SLASH.to_string())
}

/// rmw_zenoh's demangling: every `%` back to `/` (so an empty part reads back as `/`, as
/// rcl's root namespace and default enclave are).
fn demangle(part: &str) -> String {
    part.replace(SLASH, "/")
}

impl Entity {
    /// The liveliness token:
    /// `@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/<ns>/<node>[/<topic>/<type>/<hash>/<qos>]`.
    pub fn token(&self) -> String {
        let mut parts = vec![
            ADMIN_SPACE.to_string(),
            self.domain.to_string(),
            self.zid.clone(),
            self.node_id.to_string(),
            self.entity_id.to_string(),
            self.kind.code().to_string(),
            mangle(&self.enclave),
            mangle(&self.namespace),
            mangle(&self.node),
        ];
        if let Some(t) = &self.topic {
            parts.extend([mangle(&t.name), mangle(&t.type_name), mangle(&t.type_hash), t.qos.clone()]);
        }
        parts.join("/")
    }

    /// The entity a token announces; `None` for anything that is not a well-formed token
    /// (a token is untrusted input: any peer may declare one).
    pub fn parse(token: &str) -> Option<Entity> {
        let parts: Vec<&str> = token.split('/').collect();
        if parts.len() != 9 && parts.len() != 13 || parts[0] != ADMIN_SPACE {
            return None;
        }
        let kind = EntityKind::of_code(parts[5])?;
        let topic = (parts.len() == 13).then(|| TopicInfo {
            name: demangle(parts[9]),
            type_name: demangle(parts[10]),
            type_hash: demangle(parts[11]),
            qos: parts[12].to_string(),
        });
        if topic.is_some() == (kind == EntityKind::Node) {
            return None;
        }
        Some(Entity {
            domain: parts[1].parse().ok()?,
            zid: parts[2].to_string(),
            node_id: parts[3].parse().ok()?,
            entity_id: parts[4].parse().ok()?,
            kind,
            enclave: demangle(parts[6]),
            namespace: demangle(parts[7]),
            node: demangle(parts[8]),
            topic,
        })
    }

    /// The entity's GID: XXH3-128 of its token, the low 64 bits little-endian, then the
    /// high 64 bits.
    pub fn gid(&self) -> [u8; 16] {
        gid_of_token(&self.token())
    }
}

/// The GID of the entity whose liveliness token is `token`.
pub fn gid_of_token(token: &str) -> [u8; 16] {
    let h = xxh3_128(token.as_bytes());
    let mut gid = [0u8; 16];
    gid[..8].copy_from_slice(&(h as u64).to_le_bytes());
    gid[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    gid
}

/// The key expression a topic's samples travel on:
/// `<domain>/<name without its outer slashes>/<type>/<hash>`.
pub fn data_key(domain: u32, topic: &str, type_name: &str, type_hash: &str) -> String {
    format!("{domain}/{}/{type_name}/{type_hash}", topic.trim_matches('/'))
}

/// The key expression that matches every sample of `topic`, whatever its type and hash:
/// what a subscription listens on so a publisher of the wrong type is seen, not silent.
pub fn any_type_key(domain: u32, topic: &str) -> String {
    format!("{domain}/{}/*/*", topic.trim_matches('/'))
}

/// The key expression of every liveliness token of `domain`.
pub fn graph_key(domain: u32) -> String {
    format!("{ADMIN_SPACE}/{domain}/**")
}

/// A ROS 2 type name as DDS mangles it: `geometry_msgs/msg/Twist` →
/// `geometry_msgs::msg::dds_::Twist_`.
pub fn dds_type(ros_type: &str) -> String {
    match ros_type.rsplit_once('/') {
        Some((package_msg, name)) => format!("{}::dds_::{name}_", package_msg.replace('/', "::")),
        None => ros_type.to_string(),
    }
}

/// A QoS profile, as far as the token's string carries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (true) or best effort.
    pub reliable: bool,
    /// History depth (keep last).
    pub depth: u32,
}

/// rmw_zenoh's defaults, left out of the string: reliable, volatile, keep last, depth 42,
/// infinite deadline, lifespan and lease, automatic liveliness.
const DEFAULT_DEPTH: u32 = 42;

/// The compact QoS string `rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:liv,lease_s,lease_ns`,
/// each part empty where it is rmw_zenoh's default (rclcpp's default profile, reliable and
/// depth 10, is `::,10:,:,:,,`).
pub fn qos(q: Qos) -> String {
    let reliability = if q.reliable { String::new() } else { "2".to_string() };
    let depth = if q.depth == DEFAULT_DEPTH { String::new() } else { q.depth.to_string() };
    format!("{reliability}::,{depth}:,:,:,,")
}

/// Bytes in a sample's attachment: sequence number, source time, and the GID with its
/// length.
pub const ATTACHMENT_LEN: usize = 33;

/// What every rmw_zenoh sample carries besides its payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's sequence number of this sample (rmw_zenoh's start at 1; other
    /// implementations may start at 0).
    pub sequence: i64,
    /// When it was published, ns since the Unix epoch on the publisher's clock.
    pub source_unix_ns: i64,
    /// The publisher's GID.
    pub gid: [u8; 16],
}

impl Attachment {
    /// The 33 bytes: sequence (i64 LE), source time (i64 LE), 16 (the GID's length as
    /// zenoh's serializer writes it) and the GID.
    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        out[..8].copy_from_slice(&self.sequence.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_unix_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// The attachment in `bytes`; `None` unless it is exactly the Jazzy layout (older
    /// rmw_zenoh releases wrote key/value pairs, which are not understood).
    pub fn decode(bytes: &[u8]) -> Option<Attachment> {
        if bytes.len() != ATTACHMENT_LEN || bytes[16] != 16 {
            return None;
        }
        let word = |at: usize| i64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
        Some(Attachment {
            sequence: word(0),
            source_unix_ns: word(8),
            gid: bytes[17..].try_into().expect("16 bytes"),
        })
    }
}

/// A GID as 32 hex digits, as the recording writes it.
pub fn gid_hex(gid: &[u8; 16]) -> String {
    gid.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn twist_publisher() -> Entity {
        Entity {
            domain: 0,
            zid: "1f2e3d".into(),
            node_id: 0,
            entity_id: 2,
            kind: EntityKind::Publisher,
            enclave: "/".into(),
            namespace: "/".into(),
            node: "formlog_centre".into(),
            topic: Some(TopicInfo {
                name: "/robot1/cmd_vel".into(),
                type_name: "geometry_msgs::msg::dds_::Twist_".into(),
                type_hash: "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a".into(),
                qos: qos(Qos { reliable: true, depth: 10 }),
            }),
        }
    }

    #[test]
    fn a_publisher_token_is_written_part_by_part_with_slashes_mangled() {
        let want = "@ros2_lv/0/1f2e3d/0/2/MP/%/%/formlog_centre/%robot1%cmd_vel/\
            geometry_msgs::msg::dds_::Twist_/\
            RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a/::,10:,:,:,,";
        assert_eq!(twist_publisher().token(), want);
    }

    #[test]
    fn a_token_parses_back_to_its_entity_and_garbage_does_not_parse() {
        let e = twist_publisher();
        assert_eq!(Entity::parse(&e.token()), Some(e.clone()));
        let node = Entity { kind: EntityKind::Node, entity_id: 0, topic: None, ..e.clone() };
        assert_eq!(Entity::parse(&node.token()), Some(node));
        for bad in [
            "",
            "@ros2_lv/0/z/0/1/MP/%/%/n", // a publisher without its topic
            "@ros2_lv/0/z/0/1/NN/%/%/n/%t/T/H/::,:", // a node with one
            "@ros2_lv/x/z/0/1/NN/%/%/n", // a domain that is not a number
            "@ros2_lv/0/z/0/1/XX/%/%/n", // an unknown kind
            "other/0/z/0/1/NN/%/%/n",
        ] {
            assert_eq!(Entity::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn the_data_key_strips_the_outer_slashes_only() {
        assert_eq!(
            data_key(7, "/robot1/cmd_vel", "geometry_msgs::msg::dds_::Twist_", "RIHS01_ab"),
            "7/robot1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_ab"
        );
        assert_eq!(dds_type("geometry_msgs/msg/PoseStamped"), "geometry_msgs::msg::dds_::PoseStamped_");
        assert_eq!(any_type_key(0, "/tf"), "0/tf/*/*");
    }

    #[test]
    fn the_qos_string_leaves_defaults_empty() {
        assert_eq!(qos(Qos { reliable: true, depth: 10 }), "::,10:,:,:,,");
        assert_eq!(qos(Qos { reliable: false, depth: 42 }), "2::,:,:,:,,");
    }

    #[test]
    fn the_gid_is_xxh3_128_low_half_first() {
        // XXH3-128 of the empty input is 0x99aa06d3014798d86001c324468d497f (the
        // algorithm's published test vector): low half 0x6001c324468d497f first, LE.
        let gid = gid_of_token("");
        assert_eq!(gid_hex(&gid), "7f498d4624c30160d8984701d306aa99");
    }

    #[test]
    fn an_attachment_is_33_bytes_and_reads_back() {
        let a = Attachment { sequence: 5, source_unix_ns: 1_700_000_000_123_456_789, gid: [0xab; 16] };
        let bytes = a.encode();
        assert_eq!(&bytes[..8], &[5, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(bytes[16], 16);
        assert_eq!(Attachment::decode(&bytes), Some(a));
        assert_eq!(Attachment::decode(&bytes[..32]), None);
        let mut wrong = bytes;
        wrong[16] = 15;
        assert_eq!(Attachment::decode(&wrong), None);
    }
}

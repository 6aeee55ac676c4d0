//! The ROS 2 graph as liveliness tokens tell it: which publishers and subscriptions exist
//! on each topic, with which type hash. Tokens are untrusted input: a malformed one is
//! ignored and counted, and the table is bounded.

use super::names::{Entity, EntityKind};
use std::collections::BTreeMap;

/// The most entities the table keeps; tokens beyond it are counted, not kept.
pub const MAX_ENTITIES: usize = 4096;

/// Every remote entity alive now, by token.
#[derive(Debug, Default)]
pub struct Graph {
    entities: BTreeMap<String, Entity>,
    /// The Centre's own session, whose tokens are not the lab's.
    own_zid: String,
    /// Tokens that did not parse, or came beyond [`MAX_ENTITIES`].
    pub ignored: u64,
}

/// A change of the graph worth saying.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Change {
    /// The entity.
    pub entity: Entity,
    /// Appeared (true) or vanished.
    pub alive: bool,
}

impl Graph {
    /// An empty graph, seen from session `own_zid`.
    pub fn new(own_zid: &str) -> Self {
        Graph { own_zid: own_zid.to_string(), ..Graph::default() }
    }

    /// Takes one token event; the change when it is a remote entity's.
    pub fn observe(&mut self, token: &str, alive: bool) -> Option<Change> {
        if !alive {
            return self.entities.remove(token).map(|entity| Change { entity, alive });
        }
        let Some(entity) = Entity::parse(token) else {
            self.ignored += 1;
            return None;
        };
        if entity.zid == self.own_zid || self.entities.contains_key(token) {
            return None;
        }
        if self.entities.len() >= MAX_ENTITIES {
            self.ignored += 1;
            return None;
        }
        self.entities.insert(token.to_string(), entity.clone());
        Some(Change { entity, alive })
    }

    /// The entities of `kind` on `topic` (any type).
    pub fn on_topic<'a>(&'a self, topic: &'a str, kind: EntityKind) -> impl Iterator<Item = &'a Entity> + 'a {
        self.entities
            .values()
            .filter(move |e| e.kind == kind && e.topic.as_ref().is_some_and(|t| t.name == topic))
    }

    /// Whether a `kind` entity on `topic` has type hash `hash`; and the other hashes seen
    /// there (a publisher of another type, or of another distribution's hash).
    pub fn matching(&self, topic: &str, kind: EntityKind, hash: &str) -> (bool, Vec<(String, String)>) {
        let mut matched = false;
        let mut others = Vec::new();
        for e in self.on_topic(topic, kind) {
            let t = e.topic.as_ref().expect("on_topic keeps topics");
            if t.type_hash == hash {
                matched = true;
            } else if !others.iter().any(|(_, h)| h == &t.type_hash) {
                others.push((t.type_name.clone(), t.type_hash.clone()));
            }
        }
        (matched, others)
    }

    /// Whether the entity with this token is alive.
    pub fn alive(&self, token: &str) -> bool {
        self.entities.contains_key(token)
    }

    /// The token of the publisher on `topic` whose GID is `gid`, if it is alive.
    pub fn publisher_with_gid(&self, topic: &str, gid: &[u8; 16]) -> Option<String> {
        self.entities
            .iter()
            .find(|(_, e)| {
                e.kind == EntityKind::Publisher
                    && e.topic.as_ref().is_some_and(|t| t.name == topic)
                    && &e.gid() == gid
            })
            .map(|(k, _)| k.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::super::names::{qos, Qos, TopicInfo};
    use super::*;

    fn publisher(zid: &str, topic: &str, hash: &str) -> Entity {
        Entity {
            domain: 0,
            zid: zid.into(),
            node_id: 0,
            entity_id: 1,
            kind: EntityKind::Publisher,
            enclave: String::new(),
            namespace: "/".into(),
            node: "camera".into(),
            topic: Some(TopicInfo {
                name: topic.into(),
                type_name: "geometry_msgs::msg::dds_::PoseStamped_".into(),
                type_hash: hash.into(),
                qos: qos(Qos { reliable: true, depth: 10 }),
            }),
        }
    }

    #[test]
    fn the_graph_keeps_remote_entities_and_tells_matching_from_other_hashes() {
        let mut g = Graph::new("aa");
        let good = publisher("bb", "/robot1/pose", "RIHS01_good");
        let wrong = publisher("cc", "/robot1/pose", "RIHS01_wrong");
        assert!(g.observe(&good.token(), true).is_some());
        assert!(g.observe(&good.token(), true).is_none(), "a repeated token is no change");
        assert!(g.observe(&publisher("aa", "/robot1/pose", "RIHS01_good").token(), true).is_none(), "own");
        assert!(g.observe("@ros2_lv/garbage", true).is_none());
        assert_eq!(g.ignored, 1);
        assert_eq!(g.matching("/robot1/pose", EntityKind::Publisher, "RIHS01_good"), (true, vec![]));
        g.observe(&wrong.token(), true);
        g.observe(&good.token(), false);
        let (matched, others) = g.matching("/robot1/pose", EntityKind::Publisher, "RIHS01_good");
        assert!(!matched);
        assert_eq!(others, vec![("geometry_msgs::msg::dds_::PoseStamped_".into(), "RIHS01_wrong".into())]);
        assert_eq!(g.publisher_with_gid("/robot1/pose", &wrong.gid()), Some(wrong.token()));
    }
}

//! A type's complete `ros2msg` definition as rosbag2 (Jazzy) writes it into a schema
//! record, and its RIHS01 type hash (REP 2011) as rosbag2 writes it into the metadata.
//!
//! The definition is the type's `.msg` text, then each dependency not yet written, depth
//! first in the order of rosbag2's `std::set` of `package/Name` strings, each after a blank
//! line, a line of 80 `=` and `MSG: package/Name` (rosbag2_cpp's
//! `LocalMessageDefinitionSource::get_full_text`). No crate writes this concatenation.

use super::interfaces::{msg_text, Base, MsgDef, Shape};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};

/// The line between two definitions.
const DELIMITER: &str = "================================================================================\n";

/// The complete definition of `root`: what the schema record of its type holds.
pub(crate) fn full_text(root: &MsgDef) -> String {
    let mut seen = BTreeSet::new();
    let mut out = String::new();
    append(root, &mut seen, &mut out);
    out
}

fn append(def: &MsgDef, seen: &mut BTreeSet<String>, out: &mut String) {
    out.push_str(&msg_text(def));
    let deps: BTreeMap<String, &MsgDef> = def.nested().map(|m| (m.short_name(), m)).collect();
    for (name, dep) in deps {
        if seen.insert(name.clone()) {
            out.push('\n');
            out.push_str(DELIMITER);
            out.push_str(&format!("MSG: {name}\n"));
            append(dep, seen, out);
        }
    }
}

/// The RIHS01 hash of `root`: SHA-256 of the JSON of its type description and those of
/// every type it refers to (sorted by name), fields only (no defaults, constants or
/// comments), as `rosidl_generator_type_description` writes it (`", "` and `": "`).
pub(crate) fn rihs01(root: &MsgDef) -> String {
    let mut referenced = BTreeMap::new();
    collect(root, &mut referenced);
    let root_name = root.full_name();
    let others: Vec<String> =
        referenced.iter().filter(|(name, _)| **name != root_name).map(|(_, def)| description(def)).collect();
    let json = format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        description(root),
        others.join(", ")
    );
    let digest = Sha256::digest(json.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    format!("RIHS01_{hex}")
}

fn collect(def: &MsgDef, into: &mut BTreeMap<String, &'static MsgDef>) {
    for dep in def.nested() {
        if into.insert(dep.full_name(), dep).is_none() {
            collect(dep, into);
        }
    }
}

/// One `TypeDescription` as JSON. Names are identifiers (letters, digits, `_`, `/`), so
/// nothing needs escaping.
fn description(def: &MsgDef) -> String {
    let fields: Vec<String> = def
        .fields
        .iter()
        .map(|f| {
            let (base_id, nested) = match f.base {
                Base::Prim(p) => (p.type_id(), String::new()),
                Base::Msg(m) => (1, m.full_name()),
            };
            let (increment, capacity) = match f.shape {
                Shape::One => (0, 0),
                Shape::Array(n) => (48, n),
                Shape::Bounded(n) => (96, n),
                Shape::Unbounded => (144, 0),
            };
            format!(
                "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {capacity}, \
                    \"string_capacity\": 0, \"nested_type_name\": \"{nested}\"}}}}",
                f.name,
                base_id + increment
            )
        })
        .collect();
    format!("{{\"type_name\": \"{}\", \"fields\": [{}]}}", def.full_name(), fields.join(", "))
}

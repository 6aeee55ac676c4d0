//! The checked-in JSON Schemas (schemas/json/) must match the Rust message types.
//! Regenerate them after a deliberate contract change with
//! `FORMLOG_BLESS=1 cargo test -p formlog-schemas --test schema_files` (and bump FORMAT_VERSION).

use std::path::PathBuf;

/// The recorded messages' schemas, the wire protocol's and those of `formlog.end`'s objects.
fn every_schema() -> Vec<(&'static str, schemars::schema::RootSchema)> {
    let mut all = formlog_schemas::all_schemas();
    all.extend(formlog_schemas::wire::wire_schemas());
    all.extend(formlog_schemas::end::end_schemas());
    all
}

#[test]
fn checked_in_schemas_match_the_types() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("json");
    let bless = std::env::var_os("FORMLOG_BLESS").is_some();
    let mut drifted = Vec::new();
    for (name, schema) in every_schema() {
        let path = dir.join(format!("{name}.json"));
        let want = serde_json::to_string_pretty(&schema).unwrap() + "\n";
        if bless {
            std::fs::write(&path, &want).unwrap();
            continue;
        }
        match std::fs::read_to_string(&path) {
            Ok(have) if have == want => {}
            _ => drifted.push(name),
        }
    }
    assert!(
        drifted.is_empty(),
        "schemas drifted from the types: {drifted:?}; if the change is deliberate, bump \
            FORMAT_VERSION and run FORMLOG_BLESS=1 cargo test -p formlog-schemas"
    );
    let files = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(files, every_schema().len(), "a stale schema file is in {}", dir.display());
}

#[test]
fn every_field_description_states_what_it_is() {
    // Every property of every formlog schema carries a description (units live there).
    for (name, schema) in every_schema() {
        let v = serde_json::to_value(&schema).unwrap();
        let mut missing = Vec::new();
        check(&v, name, &mut missing);
        assert!(missing.is_empty(), "{name}: properties without a description: {missing:?}");
    }
}

fn check(v: &serde_json::Value, at: &str, missing: &mut Vec<String>) {
    if let Some(props) = v.get("properties").and_then(|p| p.as_object()) {
        for (k, p) in props {
            if p.get("description").is_none() {
                missing.push(format!("{at}.{k}"));
            }
        }
    }
    if let Some(defs) = v.get("definitions").and_then(|d| d.as_object()) {
        for (k, d) in defs {
            check(d, k, missing);
        }
    }
}

#[test]
fn every_message_kind_round_trips_through_its_schema_name() {
    use formlog_schemas::MessageKind;
    for kind in MessageKind::ALL {
        assert_eq!(MessageKind::from_schema_name(kind.schema_name()), Some(kind), "{kind:?}");
        // The name is the type's: `formlog.` and the title schemars gives the Rust type.
        let title = kind.json_schema().schema.metadata.and_then(|m| m.title).unwrap();
        assert_eq!(kind.schema_name(), format!("formlog.{title}"), "{kind:?}");
    }
    for other in [
        "",
        "formlog",
        "formlog.Other",
        "foxglove.PosesInFrame",
        "formlog.end.LiveView",
        "formlog.camerameasurement",
    ] {
        assert_eq!(MessageKind::from_schema_name(other), None, "{other:?}");
    }
}

#[test]
fn the_message_kinds_are_the_message_schemas_checked_in() {
    // schemas/json holds `formlog.<Message>.json` per recorded message type, besides the
    // objects of formlog.end (`formlog.end.*`), the wire protocol (`formlog.wire.*`) and
    // Foxglove's own schema.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("json");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter_map(|f| f.strip_suffix(".json").map(str::to_string))
        .filter(|n| n.strip_prefix("formlog.").is_some_and(|rest| !rest.contains('.')))
        .collect();
    files.sort();
    let mut kinds: Vec<String> =
        formlog_schemas::MessageKind::ALL.iter().map(|k| k.schema_name().to_string()).collect();
    kinds.sort();
    assert_eq!(kinds, files);
}

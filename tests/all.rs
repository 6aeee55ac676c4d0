//! The cli crate's integration tests, as one test binary: each file of tests/ is a module
//! of it (the files stay where they are). One binary is linked once instead of twenty
//! times, and its tests share the cores: a long one (the README's commands) runs beside
//! the others instead of after them (docs/ARCHITECTURE.md, "Build and test time").
//!
//! Select tests by module: `cargo test --release --test all field::` runs tests/field.rs.
//! A new test file joins here (`every_test_file_is_a_module_of_this_binary` checks it).

// The helpers every file uses (`use crate::common;`), compiled once: one copy of their state
// (the ports handed out) for the whole binary.
mod common;

// libtest starts tests in the order of their names, and the README's commands are the
// longest test by far (about a third of the whole run): its module sorts first (upper case
// before lower case), so the others run beside it rather than before it.
#[allow(non_snake_case)]
#[path = "readme.rs"]
mod README;
#[path = "calibrate.rs"]
mod calibrate;
#[path = "cli.rs"]
mod cli;
#[path = "diff.rs"]
mod diff;
#[path = "emulate.rs"]
mod emulate;
#[path = "exit_codes.rs"]
mod exit_codes;
#[path = "explain.rs"]
mod explain;
#[path = "field.rs"]
mod field;
#[path = "files.rs"]
mod files;
#[path = "first_hour.rs"]
mod first_hour;
#[path = "full_disk.rs"]
mod full_disk;
#[path = "golden.rs"]
mod golden;
#[path = "golden_cli.rs"]
mod golden_cli;
#[path = "hostile.rs"]
mod hostile;
#[path = "layout.rs"]
mod layout;
#[path = "limits.rs"]
mod limits;
#[path = "live_view.rs"]
mod live_view;
#[path = "mcap_peer.rs"]
mod mcap_peer;
#[path = "readers.rs"]
mod readers;
#[path = "record.rs"]
mod record;
#[path = "replay.rs"]
mod replay;
#[path = "report.rs"]
mod report;
#[path = "ros2.rs"]
mod ros2;
#[path = "ros2_import.rs"]
mod ros2_import;
#[cfg(feature = "ros2-live")]
#[path = "ros2_live.rs"]
mod ros2_live;
#[path = "schema_contract.rs"]
mod schema_contract;
#[path = "sweep.rs"]
mod sweep;
#[path = "table.rs"]
mod table;

#[test]
fn every_test_file_is_a_module_of_this_binary() {
    let here = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests");
    let this = std::fs::read_to_string(format!("{here}/all.rs")).unwrap();
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(here).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".rs") && name != "all.rs" && !this.contains(&format!("#[path = \"{name}\"]")) {
            missing.push(name);
        }
    }
    assert!(missing.is_empty(), "tests/all.rs does not include {missing:?}: add `#[path = …] mod …;`");
    // And no file is a test binary of its own besides (it would be built and run twice).
    let manifest = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml")).unwrap();
    assert_eq!(manifest.matches("[[test]]").count(), 1, "cli/Cargo.toml: one [[test]], tests/all.rs");
}

//! formlog-core's integration tests, as one test binary: each file of core/tests/ is a
//! module of it (the files stay where they are). One binary is linked once instead of
//! nine times (docs/ARCHITECTURE.md, "Build and test time").
//!
//! Select tests by module: `cargo test --release -p formlog-core --test all loss::`.
//! A new test file joins here (`every_test_file_is_a_module_of_this_binary` checks it).

mod calibrate_emulated;
mod centre;
mod field_link;
mod full_disk;
mod fuzz_reader;
mod layers;
mod live_world;
mod loss;
mod one_engine;
mod reexecution;
mod ros2_world;
mod support;
mod system;
mod tap;

#[test]
fn every_test_file_is_a_module_of_this_binary() {
    let here = concat!(env!("CARGO_MANIFEST_DIR"), "/tests");
    let this = std::fs::read_to_string(format!("{here}/all.rs")).unwrap();
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(here).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if let Some(stem) = name.strip_suffix(".rs") {
            if stem != "all" && !this.contains(&format!("\nmod {stem};\n")) {
                missing.push(name);
            }
        }
    }
    assert!(missing.is_empty(), "core/tests/all.rs does not include {missing:?}: add `mod …;`");
    // And no file is a test binary of its own besides (it would be built and run twice).
    let manifest = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml")).unwrap();
    assert_eq!(manifest.matches("[[test]]").count(), 1, "core/Cargo.toml: one [[test]], tests/all.rs");
}

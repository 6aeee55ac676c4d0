//! End-to-end tests of the Table 1 layout of `formlog compare` (issue section 7: the
//! header's `│` separators sat at columns 62 and 104 while the data rows had theirs at 56
//! and 92, and lines were 128 characters wide). Columns are counted in characters: `│`,
//! `Δ` and `·` are several bytes each.

mod common;
use common::*;

/// The widest line the table may print.
const MAX_COLUMNS: usize = 100;

/// Runs `formlog compare` with `args` and returns its stdout, asserting success.
fn table_of(args: &[&str]) -> String {
    let mut all = vec!["compare"];
    all.extend_from_slice(args);
    let o = run(&all);
    assert_eq!(o.status.code(), Some(0), "formlog {all:?}: {}", stderr(&o));
    stdout(&o)
}

/// Character columns of every `│` in a line.
fn bars(line: &str) -> Vec<usize> {
    line.chars().enumerate().filter(|(_, c)| *c == '│').map(|(i, _)| i).collect()
}

/// The table's lines split into header lines (nothing left of the first `│`) and data
/// rows (a label there).
fn header_and_rows(text: &str) -> (Vec<&str>, Vec<&str>) {
    let table = text.lines().filter(|l| l.contains('│'));
    table.partition(|l| l.split('│').next().unwrap().trim().is_empty())
}

fn assert_fits_and_aligns(args: &[&str], strategies: usize) {
    let text = table_of(args);
    for line in text.lines() {
        let n = line.chars().count();
        assert!(n <= MAX_COLUMNS, "compare {args:?}: a line of {n} characters:\n{line}\n\n{text}");
    }
    let (header, rows) = header_and_rows(&text);
    // The title line and the R1..Formation line; Updates, d_RMS and d_L2.
    assert_eq!(header.len(), 2, "compare {args:?}: header lines:\n{text}");
    assert_eq!(rows.len(), 3, "compare {args:?}: data rows:\n{text}");
    let data = bars(rows[0]);
    assert_eq!(data.len(), strategies, "compare {args:?}: one `│` per strategy:\n{text}");
    for line in header.iter().chain(&rows) {
        assert_eq!(bars(line), data, "compare {args:?}: `│` off the data rows' columns:\n{line}\n\n{text}");
    }
}

#[test]
fn issue_table1_header_aligns_with_rows_within_100_columns_paper_lab() {
    assert_fits_and_aligns(&[], 3);
}

#[test]
fn issue_table1_header_aligns_with_rows_within_100_columns_paper_sim() {
    assert_fits_and_aligns(&["--scenario", "paper-sim"], 3);
}

#[test]
fn issue_table1_aligns_with_a_subset_of_strategies() {
    assert_fits_and_aligns(&["--strategies", "decentralized,periodic", "--set", "run.duration=5"], 2);
}

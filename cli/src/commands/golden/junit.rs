//! The JUnit XML report of `golden check --junit`: one test suite, one test case per entry,
//! a failure (first divergence as its message, the details as its text) or an error. The
//! schema is the one GitLab, Jenkins and GitHub test reporters read; no timestamps or
//! durations, so the same check writes the same file.

use super::report::Outcome;

/// The report of `suite` (the golden directory as given) with `(entry name, outcome)` cases.
pub(crate) fn render(suite: &str, cases: &[(&str, &Outcome)]) -> String {
    let count = |f: fn(&Outcome) -> bool| cases.iter().filter(|(_, o)| f(o)).count();
    let failures = count(|o| matches!(o, Outcome::Fail { .. }));
    let errors = count(|o| matches!(o, Outcome::Error(_)));
    let totals = format!(r#"tests="{}" failures="{failures}" errors="{errors}""#, cases.len());
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    out.push_str(&format!("<testsuites name=\"formlog golden\" {totals}>\n"));
    out.push_str(&format!("  <testsuite name=\"{}\" {totals} skipped=\"0\">\n", attr(suite)));
    for (name, outcome) in cases {
        let open = format!("    <testcase name=\"{}\" classname=\"{}\"", attr(name), attr(suite));
        match outcome {
            Outcome::Pass => out.push_str(&format!("{open}/>\n")),
            Outcome::Fail { summary, details } => out.push_str(&format!(
                "{open}>\n      <failure type=\"golden difference\" \
                    message=\"{}\">{}</failure>\n    </testcase>\n",
                attr(summary),
                text(details)
            )),
            Outcome::Error(e) => out.push_str(&format!(
                "{open}>\n      <error type=\"golden error\" message=\"{}\">{}</error>\n    </testcase>\n",
                attr(e),
                text(e)
            )),
        }
    }
    out.push_str("  </testsuite>\n</testsuites>\n");
    out
}

/// Text content: markup escaped, characters XML 1.0 forbids replaced.
fn text(s: &str) -> String {
    escape(s, false)
}

/// An attribute value in double quotes: also quotes and line breaks escaped (a reader
/// would otherwise normalize them to spaces).
fn attr(s: &str) -> String {
    escape(s, true)
}

fn escape(s: &str, in_attribute: bool) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' if in_attribute => out.push_str("&quot;"),
            '\'' if in_attribute => out.push_str("&apos;"),
            '\n' if in_attribute => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' if in_attribute => out.push_str("&#9;"),
            c if allowed(c) => out.push(c),
            _ => out.push('\u{FFFD}'),
        }
    }
    out
}

/// XML 1.0's Char production: tab, line feed, carriage return and U+0020 up, less U+FFFE and U+FFFF.
fn allowed(c: char) -> bool {
    matches!(c, '\t' | '\n' | '\r' | '\u{20}'..='\u{D7FF}' | '\u{E000}'..='\u{FFFD}' | '\u{10000}'..)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn awkward_text_survives_a_parser() {
        let nasty = "a<b> & \"c\" 'd'\n\te\u{1}f\u{FFFE}]]>";
        let cases = [
            ("ok-1", Outcome::Pass),
            ("fail&2", Outcome::Fail { summary: nasty.into(), details: nasty.into() }),
            ("err\"3", Outcome::Error(nasty.into())),
        ];
        let refs: Vec<(&str, &Outcome)> = cases.iter().map(|(n, o)| (*n, o)).collect();
        let xml = render("dir <x>", &refs);
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let suite = doc.descendants().find(|n| n.has_tag_name("testsuite")).unwrap();
        assert_eq!(suite.attribute("name"), Some("dir <x>"));
        assert_eq!(["tests", "failures", "errors"].map(|a| suite.attribute(a).unwrap()), ["3", "1", "1"]);
        let names: Vec<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("testcase"))
            .map(|n| n.attribute("name").unwrap())
            .collect();
        assert_eq!(names, ["ok-1", "fail&2", "err\"3"]);
        // Forbidden characters become U+FFFD; everything else comes back as it was.
        let expected = "a<b> & \"c\" 'd'\n\te\u{FFFD}f\u{FFFD}]]>";
        let failure = doc.descendants().find(|n| n.has_tag_name("failure")).unwrap();
        assert_eq!((failure.attribute("message"), failure.text()), (Some(expected), Some(expected)));
        let error = doc.descendants().find(|n| n.has_tag_name("error")).unwrap();
        assert_eq!(error.attribute("message"), Some(expected));
    }
}

//! A fast check that a payload is JSON, for `cat`'s ndjson lines: one pass, no values
//! built. It is conservative: it answers [`Verdict::Json`] only for documents serde_json
//! accepts (tested below on every one-byte mutation and cut of a set of documents), and
//! [`Verdict::Unsure`] for anything it does not fully handle (non-ASCII or control bytes in
//! strings, `\u` escapes, deep nesting, any error), which the caller hands to serde_json
//! for the verdict and its error message. The verdict it must agree with is serde_json's
//! `IgnoredAny` (cat never builds a value): a check that built values would refuse more
//! (`1e400`, out of range), and this one would have to follow.

/// What [`check`] found.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum Verdict {
    /// JSON; `newline` when its whitespace holds a `\n` or `\r`.
    Json { newline: bool },
    /// Not decided here: ask serde_json.
    Unsure,
}

/// Nesting beyond this is left to serde_json (which has limits of its own).
const MAX_DEPTH: usize = 64;

/// Checks one JSON document (a value with optional whitespace around it).
pub(super) fn check(data: &[u8]) -> Verdict {
    let mut p = Parser { d: data, i: 0, newline: false };
    let whole = p.ws().and_then(|()| p.value(0)).and_then(|()| p.ws());
    match whole {
        Some(()) if p.i == data.len() => Verdict::Json { newline: p.newline },
        _ => Verdict::Unsure,
    }
}

/// The bytes a string holds as they are: printable ASCII but the quote and the backslash.
const PLAIN: [bool; 256] = {
    let mut t = [false; 256];
    let mut b = 0x20;
    while b <= 0x7f {
        t[b] = b != b'"' as usize && b != b'\\' as usize;
        b += 1;
    }
    t
};

struct Parser<'a> {
    d: &'a [u8],
    i: usize,
    newline: bool,
}

impl Parser<'_> {
    fn peek(&self) -> Option<u8> {
        self.d.get(self.i).copied()
    }

    /// Skips whitespace (never fails: `Option` only to chain).
    fn ws(&mut self) -> Option<()> {
        while let Some(b) = self.peek() {
            match b {
                b' ' | b'\t' => {}
                b'\n' | b'\r' => self.newline = true,
                _ => break,
            }
            self.i += 1;
        }
        Some(())
    }

    fn eat(&mut self, b: u8) -> Option<()> {
        (self.peek()? == b).then(|| self.i += 1)
    }

    fn value(&mut self, depth: usize) -> Option<()> {
        match self.peek()? {
            b'{' if depth < MAX_DEPTH => self.object(depth + 1),
            b'[' if depth < MAX_DEPTH => self.array(depth + 1),
            b'"' => self.string(),
            b't' => self.literal(b"true"),
            b'f' => self.literal(b"false"),
            b'n' => self.literal(b"null"),
            b'-' | b'0'..=b'9' => self.number(),
            _ => None,
        }
    }

    fn object(&mut self, depth: usize) -> Option<()> {
        self.list(b'}', |p| {
            p.string()?;
            p.ws()?;
            p.eat(b':')?;
            p.ws()?;
            p.value(depth)
        })
    }

    fn array(&mut self, depth: usize) -> Option<()> {
        self.list(b']', |p| p.value(depth))
    }

    /// After an opening bracket: `item`s separated by commas (or none) up to `close`.
    fn list(&mut self, close: u8, mut item: impl FnMut(&mut Self) -> Option<()>) -> Option<()> {
        self.i += 1;
        self.ws()?;
        if self.eat(close).is_some() {
            return Some(());
        }
        loop {
            item(self)?;
            self.ws()?;
            match self.peek()? {
                b',' => self.i += 1,
                b if b == close => return self.eat(close),
                _ => return None,
            }
            self.ws()?;
        }
    }

    /// A string of printable ASCII and two-character escapes.
    fn string(&mut self) -> Option<()> {
        self.eat(b'"')?;
        loop {
            // The plain run, then the byte that ends it.
            let run = self.d[self.i..].iter().take_while(|&&b| PLAIN[b as usize]).count();
            self.i += run;
            let b = self.peek()?;
            self.i += 1;
            match b {
                b'"' => return Some(()),
                b'\\' => match self.peek()? {
                    b'"' | b'\\' | b'/' | b'b' | b'f' | b'n' | b'r' | b't' => self.i += 1,
                    _ => return None,
                },
                _ => return None,
            }
        }
    }

    fn literal(&mut self, word: &[u8]) -> Option<()> {
        let end = self.i + word.len();
        (self.d.get(self.i..end)? == word).then(|| self.i = end)
    }

    fn digits(&mut self) -> Option<()> {
        let start = self.i;
        while self.peek().is_some_and(|b| b.is_ascii_digit()) {
            self.i += 1;
        }
        (self.i > start).then_some(())
    }

    /// `-?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?`
    fn number(&mut self) -> Option<()> {
        let _ = self.eat(b'-');
        if self.eat(b'0').is_some() {
            if self.peek().is_some_and(|b| b.is_ascii_digit()) {
                return None;
            }
        } else {
            self.digits()?;
        }
        if self.eat(b'.').is_some() {
            self.digits()?;
        }
        if matches!(self.peek(), Some(b'e' | b'E')) {
            self.i += 1;
            if matches!(self.peek(), Some(b'+' | b'-')) {
                self.i += 1;
            }
            self.digits()?;
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn serde_accepts(d: &[u8]) -> bool {
        serde_json::from_slice::<serde::de::IgnoredAny>(d).is_ok()
    }

    /// Documents the mutations start from: valid ones of every shape, and near misses.
    const SEEDS: &[&str] = &[
        r#"{"robot_id":2,"stamp_ns":1500000000,"mean":{"x":-0.125,"y":1.5e-3,"theta":3.0E+2},"ok":true,"n":null,"v":[0,-0,10,[],{}]}"#,
        "[\"a\\\"b\\\\c\\/d\\b\\f\\n\\r\\t\", false, {\"k\" : [1 , 2.50]}]\n",
        " \t\r\n{\n  \"a\": 1\n}\r\n",
        r#""plain""#,
        "0",
        "-12.5e-7",
        r#"{"a":"\u00e9","b":"é"}"#,
        "[01]",
        "[1.]",
        "{\"a\" 1}",
        "[1,]",
        "{}x",
    ];

    /// Bytes a mutation writes: JSON's structure, its edge cases, and bytes it refuses.
    const ALPHABET: &[u8] = b"{}[]\",:.-+eE0159tfnul\\ \n\r\tx/\x01\x7f\xc3\xa9";

    #[test]
    fn it_accepts_only_what_serde_json_accepts_and_sees_every_newline() {
        let mut cases = 0;
        let mut accepted = 0;
        let mut probe = |d: &[u8]| {
            cases += 1;
            if let Verdict::Json { newline } = check(d) {
                accepted += 1;
                assert!(
                    serde_accepts(d),
                    "accepted what serde_json refuses: {:?}",
                    String::from_utf8_lossy(d)
                );
                assert_eq!(newline, d.iter().any(|b| matches!(b, b'\n' | b'\r')), "{d:?}");
            }
        };
        for seed in SEEDS.iter().map(|s| s.as_bytes()) {
            probe(seed);
            for cut in 0..seed.len() {
                probe(&seed[..cut]);
            }
            for at in 0..seed.len() {
                for &b in ALPHABET {
                    let mut m = seed.to_vec();
                    m[at] = b;
                    probe(&m);
                    m.insert(at, b);
                    probe(&m);
                }
            }
            // Short documents: every pair of replaced bytes too (numbers, literals, `[1,]`).
            if seed.len() <= 8 {
                for (a, b) in (0..seed.len()).flat_map(|a| (a + 1..seed.len()).map(move |b| (a, b))) {
                    for (&x, &y) in ALPHABET.iter().flat_map(|x| ALPHABET.iter().map(move |y| (x, y))) {
                        let mut m = seed.to_vec();
                        m[a] = x;
                        m[b] = y;
                        probe(&m);
                    }
                }
            }
        }
        // The mutants exercised both answers, not only refusals.
        assert!(cases > 50_000 && accepted > 2_000, "{cases} cases, {accepted} accepted");
    }

    #[test]
    fn it_decides_the_plain_documents_itself() {
        for d in [SEEDS[0], SEEDS[1], SEEDS[3], SEEDS[4], SEEDS[5], "[[[[1]]]]", "{\"a\":{}}"] {
            assert!(matches!(check(d.as_bytes()), Verdict::Json { .. }), "{d}");
        }
        assert_eq!(check(SEEDS[2].as_bytes()), Verdict::Json { newline: true });
        assert_eq!(check(SEEDS[0].as_bytes()), Verdict::Json { newline: false });
    }

    #[test]
    fn it_leaves_to_serde_json_what_it_does_not_handle() {
        // Valid JSON it does not decide (a \u escape, non-ASCII, nesting past MAX_DEPTH) and
        // invalid documents: all Unsure, whatever serde_json then says.
        let deep = format!("{}{}", "[".repeat(MAX_DEPTH + 1), "]".repeat(MAX_DEPTH + 1));
        for d in
            [SEEDS[6], &deep, "[01]", "[1.]", "{\"a\" 1}", "[1,]", "{}x", "", "tru", "1e", "-", "\"\x01\""]
        {
            assert_eq!(check(d.as_bytes()), Verdict::Unsure, "{d}");
        }
        assert!(serde_accepts(SEEDS[6].as_bytes()) && serde_accepts(deep.as_bytes()));
        let at_limit = format!("{}{}", "[".repeat(MAX_DEPTH), "]".repeat(MAX_DEPTH));
        assert!(matches!(check(at_limit.as_bytes()), Verdict::Json { .. }));
    }
}

//! The text of a plotters SVG as the figure tests read it: each `<text>` element's
//! position, size, weight and content, and the checks every figure must pass.

/// One `<text>` element.
#[derive(Debug, Clone)]
pub struct Text {
    pub x: f64,
    pub y: f64,
    /// font-size, px.
    pub size: f64,
    pub bold: bool,
    /// `start`, `middle` or `end`.
    pub anchor: String,
    /// `0.76em` for text hung from its top.
    pub dy: String,
    pub text: String,
}

impl Text {
    /// The box of text hung from its top (plotters' `dy="0.76em"`): one em high, 0.7 em a
    /// character wide (a bold digit of DejaVu Sans is 0.696 em), placed by its anchor.
    pub fn top_box(&self) -> (f64, f64, f64, f64) {
        assert_eq!(self.dy, "0.76em", "{self:?} is not hung from its top");
        let w = self.text.chars().count() as f64 * 0.7 * self.size;
        let left = match self.anchor.as_str() {
            "middle" => self.x - w / 2.0,
            "end" => self.x - w,
            _ => self.x,
        };
        (left, self.y, left + w, self.y + self.size)
    }
}

fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    Some(tag[at..at + tag[at..].find('"')?].to_string())
}

/// Every `<text>` of `svg`, in document order.
pub fn texts(svg: &str) -> Vec<Text> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text") {
        let tag_end = i + rest[i..].find('>').unwrap();
        let tag = &rest[i..tag_end];
        let close = tag_end + rest[tag_end..].find("</text>").unwrap();
        let num = |n: &str| attr(tag, n).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN);
        out.push(Text {
            x: num("x"),
            y: num("y"),
            size: num("font-size"),
            bold: attr(tag, "font-weight").as_deref() == Some("bold"),
            anchor: attr(tag, "text-anchor").unwrap_or_default(),
            dy: attr(tag, "dy").unwrap_or_default(),
            text: rest[tag_end + 1..close].trim().to_string(),
        });
        rest = &rest[close..];
    }
    out
}

/// Every `<circle>` of `svg` as (cx, cy, r).
pub fn circles(svg: &str) -> Vec<(f64, f64, f64)> {
    svg.match_indices("<circle")
        .map(|(i, _)| {
            let tag = &svg[i..i + svg[i..].find('>').unwrap()];
            let n = |k: &str| attr(tag, k).unwrap().parse::<f64>().unwrap();
            (n("cx"), n("cy"), n("r"))
        })
        .collect()
}

/// The checks every figure passes: it has text, all of it at least 11 px, no number
/// written as negative zero (`-0`, `-0.0`, `−0.00`) and no `1e-4` exponent form.
pub fn assert_legible(svg: &str, name: &str) {
    let texts = texts(svg);
    assert!(!texts.is_empty(), "{name}: no text");
    for t in &texts {
        assert!(t.size >= 11.0, "{name}: {:?} is {} px", t.text, t.size);
        for word in t.text.split(|c: char| c.is_whitespace() || c == '(' || c == ')' || c == ',') {
            let digits = word.trim_start_matches(['-', '−']);
            let negative_zero = digits.len() < word.len()
                && !digits.is_empty()
                && digits.chars().all(|c| c == '0' || c == '.');
            assert!(!negative_zero, "{name}: {:?} prints a negative zero", t.text);
            let b = word.as_bytes();
            let exponent = b.windows(3).any(|w| {
                w[0].is_ascii_digit()
                    && w[1] == b'e'
                    && (w[2] == b'-' || w[2] == b'+' || w[2].is_ascii_digit())
            });
            assert!(!exponent, "{name}: {:?} writes an exponent as e", t.text);
        }
    }
}

/// Boxes `a` and `b` (left, top, right, bottom) share area.
pub fn overlap(a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

#!/usr/bin/env bash
# Renders a `formlog report` in headless Chromium (Debian: apt-get install chromium) in a
# 1280 px wide window and checks that it loads without console errors, that the page needs no
# horizontal scroll (document.documentElement.scrollWidth <= 1280), that every figure is drawn
# with a non-zero size and fits the window, that the timeline has its marks and that a click on
# a mark shows its explanation. Saves a 1280 px screenshot to docs/report-screenshot.png.
# A bench script, run by hand: not part of `cargo test` (CI may have no browser), and it exits
# 2 without Chromium rather than pass; tests/report.rs checks the HTML itself (every SVG keeps
# its viewBox and the style scales it to the column).
#
#   bench/report_browser.sh [RECORDING.mcap ...]   (default: the centralized and decentralized golden logs)
set -euo pipefail
cd "$(dirname "$0")/.."
chromium=$(command -v chromium || command -v chromium-browser || true)
[ -n "$chromium" ] || { echo "report_browser: no chromium on PATH (apt-get install chromium)" >&2; exit 2; }
cargo build --release --locked -p formlog >/dev/null
bin=target/release/formlog
files=("$@")
width=1280
[ ${#files[@]} -gt 0 ] || files=(fixtures/golden/lab-centralized.mcap fixtures/golden/lab-decentralized.mcap)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" report "${files[@]}" --out "$work/report.html" >/dev/null

# A copy with a probe that runs after the page's own script: it records script errors, measures
# each figure, clicks the first mark of each timeline and writes the result into the DOM.
probe='<script>
window.__errors = window.__errors || [];
window.addEventListener("error", function (e) { window.__errors.push(String(e.message)); });
window.addEventListener("load", function () {
  var figs = document.querySelectorAll("figure svg");
  var drawn = 0, widest = 0;
  figs.forEach(function (s) {
    var b = s.getBoundingClientRect();
    if (b.width > 100 && b.height > 100) drawn++;
    widest = Math.max(widest, Math.ceil(b.right));
  });
  document.querySelectorAll("svg.timeline").forEach(function (s) {
    widest = Math.max(widest, Math.ceil(s.getBoundingClientRect().right));
  });
  var lines = document.querySelectorAll("figure svg polyline, figure svg path, figure svg line").length;
  var timelines = document.querySelectorAll("svg.timeline");
  var marks = 0, clicked = 0;
  timelines.forEach(function (t) {
    var m = t.querySelectorAll("rect[data-i]");
    marks += m.length;
    if (m.length) {
      m[0].dispatchEvent(new MouseEvent("click", { bubbles: true }));
      var out = document.getElementById(t.dataset.detail).textContent;
      if (out.indexOf("decision") === 0 && out.indexOf("why next") > 0) clicked++;
    }
  });
  document.body.setAttribute("data-probe",
    "window=" + window.innerWidth + " scroll_width=" + document.documentElement.scrollWidth +
    " widest_svg_right=" + widest + " figures=" + figs.length + " drawn=" + drawn + " lines=" + lines +
    " timelines=" + timelines.length + " marks=" + marks + " clicked=" + clicked +
    " errors=" + window.__errors.length);
});
</script>'
# The error listener must be in place before the page's script runs: put it first in <head>.
PROBE="$probe" python3 -c 'import os, sys; sys.stdout.write(sys.stdin.read().replace("<head>", "<head>" + os.environ["PROBE"], 1))' \
  < "$work/report.html" > "$work/probe.html"

common=(--headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run --disable-extensions
  --enable-logging=stderr --v=0 --user-data-dir="$work/profile")
"$chromium" "${common[@]}" --virtual-time-budget=5000 --window-size=$width,900 --dump-dom "file://$work/probe.html" \
  > "$work/dom.html" 2> "$work/console.log"
probe_result=$(grep -o 'data-probe="[^"]*"' "$work/dom.html" || true)
echo "report_browser: ${probe_result:-no probe result}"
# Console messages of the page (Chromium logs them as CONSOLE lines); any is a failure.
if grep -E 'CONSOLE|Uncaught' "$work/console.log"; then
  echo "report_browser: console messages above" >&2; exit 1
fi
n=${#files[@]}
want="figures=3 drawn=3"
[[ "$probe_result" == *"$want"* ]] || { echo "report_browser: expected $want" >&2; exit 1; }
[[ "$probe_result" == *"timelines=$n "* && "$probe_result" == *"clicked=$n "* ]] \
  || { echo "report_browser: expected $n timelines, each answering a click" >&2; exit 1; }
[[ "$probe_result" == *"errors=0"* ]] || { echo "report_browser: script errors" >&2; exit 1; }
[[ "$probe_result" != *" marks=0 "* ]] || { echo "report_browser: no timeline marks" >&2; exit 1; }
probe_value() { [[ "$probe_result" =~ $1=([0-9]+) ]] && echo "${BASH_REMATCH[1]}"; }
[ "$(probe_value window)" = "$width" ] || { echo "report_browser: the window is not $width px wide" >&2; exit 1; }
scroll=$(probe_value scroll_width)
[ "$scroll" -le "$width" ] || { echo "report_browser: the page is $scroll px wide at $width px: horizontal scroll" >&2; exit 1; }
[ "$(probe_value widest_svg_right)" -le "$width" ] || { echo "report_browser: a figure runs past $width px" >&2; exit 1; }

"$chromium" "${common[@]}" --virtual-time-budget=5000 --window-size=$width,1500 \
  --screenshot="$work/shot.png" "file://$work/report.html" 2>> "$work/console.log"
cp "$work/shot.png" docs/report-screenshot.png
echo "report_browser: ok; screenshot in docs/report-screenshot.png"

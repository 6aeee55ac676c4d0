#!/usr/bin/env python3
"""Writes docs/RESULTS.md from what the formlog binary prints at this commit.

Every figure in the page comes from a `formlog compare` run made here; only the paper's
own table values are typed in (PAPER below). Run through bench/results.sh, which builds
the release binary first. Usage: results.py FORMLOG_BINARY OUTPUT.md COMMIT
"""

import json
import math
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

STRATEGIES = ["periodic", "centralized", "decentralized"]
LOSS_LEVELS = [0.05, 0.10, 0.20]
LOSS_SEEDS = range(1, 21)

# The paper's tables (R1, R2, R3, formation), transcribed from *Self-Triggered Formation
# Control of Nonholonomic Robots*: Table 1 (simulation), Table 3 (laboratory), Table 2
# (100 simulated runs: AVG and STD).
PAPER = {
    "table1": {
        "periodic": {"updates": [6500, 6500, 6500, 6500], "d": [1.31, 1.39, 1.04, 3.74]},
        "centralized": {"updates": [29, 29, 29, 29], "d": [1.12, 1.58, 0.92, 3.62]},
        "decentralized": {"updates": [29, 30, 28, 87], "d": [1.19, 1.39, 1.37, 3.95]},
    },
    "table3": {
        "periodic": {"updates": [6500, 6500, 6500, 6500], "d": [2.89, 4.61, 3.12, 10.62]},
        "centralized": {"updates": [125, 125, 125, 125], "d": [2.94, 4.90, 3.72, 11.56]},
        "decentralized": {"updates": [123, 119, 136, 378], "d": [2.24, 3.34, 3.05, 8.63]},
    },
    "table2": {
        "periodic": {
            "updates_avg": [6200, 6200, 6200, 6200], "updates_std": [0, 0, 0, 0],
            "d_avg": [3.54, 3.56, 3.82, 10.91], "d_std": [1.68, 1.71, 1.84, 4.96],
        },
        "centralized": {
            "updates_avg": [32.70, 32.70, 32.70, 32.70], "updates_std": [4.78, 4.78, 4.78, 14.34],
            "d_avg": [3.35, 3.23, 3.16, 9.74], "d_std": [1.25, 1.23, 1.27, 3.64],
        },
        "decentralized": {
            "updates_avg": [30.37, 30.89, 30.22, 91.48], "updates_std": [3.26, 3.69, 6.99, 10.51],
            "d_avg": [3.17, 3.26, 3.28, 9.71], "d_std": [1.25, 1.23, 1.28, 3.69],
        },
    },
}


class Formlog:
    """Runs the binary and keeps each command line as the page shows it."""

    def __init__(self, binary):
        self.binary = binary

    def text(self, args):
        out = subprocess.run([self.binary, *args], capture_output=True, text=True, check=True)
        return out.stdout

    def json(self, args):
        return json.loads(self.text([*args, "--json"]))


def cells(values, fmt):
    return " / ".join(fmt.format(v) for v in values[:-1]) + " / **" + fmt.format(values[-1]) + "**"


def single(run, key):
    """R1, R2, R3, formation of a strategy's metric `key` (of one run: updates, d_rms_m,
    d_l2_m; of a study: updates_avg, d_rms_std, …)."""
    return [r[key] for r in run["robots"]] + [run["formation"][key]]


def block(command, output):
    return f"```\n$ {command}\n{output.rstrip()}\n```\n"


def section_table1(fl, lab, sim):
    out = ["## Table 1 layout: one run per strategy\n"]
    for title, scen, args in [
        ("paper-lab (§5–6 set-up: cameras with noise and delays, servo, UKF, delay compensation)", lab, []),
        ("paper-sim (§4: kinematic robots, exact poses, no delays)", sim, ["--scenario", "paper-sim"]),
    ]:
        out.append(f"### {title}\n")
        out.append(block(" ".join(["formlog", "compare", *args]), fl.text(["compare", *args])))
    out.append("### Next to the paper\n")
    out.append(
        "Paper Table 1 is its simulation (§4), next to `paper-sim`; paper Table 3 its laboratory\n"
        "experiment (§6), next to `paper-lab`. Cells are R1 / R2 / R3 / **Formation**.\n"
    )
    out.append("| | strategy | paper updates | ours updates | paper d_RMS [m] | ours d_RMS [m] | ours d_L2 [m√s] |")
    out.append("|---|---|---|---|---|---|---|")
    for label, table, ours in [("Table 1 vs paper-sim", "table1", sim), ("Table 3 vs paper-lab", "table3", lab)]:
        for i, s in enumerate(STRATEGIES):
            p = PAPER[table][s]
            o = ours["strategies"][s]
            out.append(
                f"| {label if i == 0 else ''} | {s} | {cells(p['updates'], '{:g}')} | "
                f"{cells(single(o, 'updates'), '{}')} | {cells(p['d'], '{:.2f}')} | "
                f"{cells(single(o, 'd_rms_m'), '{:.3f}')} | {cells(single(o, 'd_l2_m'), '{:.2f}')} |"
            )
    out.append("\nReduction of formation updates against periodic:\n")
    out.append("| | centralized | decentralized | decentralized / centralized |")
    out.append("|---|---|---|---|")

    def reduction(label, upd):
        c, d = upd["periodic"] / upd["centralized"], upd["periodic"] / upd["decentralized"]
        out.append(f"| {label} | {c:.0f}× | {d:.0f}× | {upd['decentralized'] / upd['centralized']:.1f} |")

    for label, table, ours in [
        ("paper Table 1 (sim)", "table1", None), ("ours paper-sim", None, sim),
        ("paper Table 3 (lab)", "table3", None), ("ours paper-lab", None, lab),
    ]:
        if table:
            reduction(label, {s: PAPER[table][s]["updates"][3] for s in STRATEGIES})
        else:
            reduction(label, {s: ours["strategies"][s]["formation"]["updates"] for s in STRATEGIES})
    return "\n".join(out) + "\n"


def section_table2(fl, lab2, sim2):
    out = ["## Table 2 layout: 100 runs, initial positions within 2 m of F1..F3\n"]
    for args in [[], ["--scenario", "paper-sim"]]:
        cmd = ["compare", "--runs", "100", "--radius", "2", *args]
        out.append(block(" ".join(["formlog", *cmd]), fl.text(cmd)))
    out.append(
        "Paper Table 2 is a simulation study, so its closest counterpart is `paper-sim`\n"
        "(R1 / R2 / R3 / **Formation**):\n"
    )
    out.append("| strategy | row | paper Table 2 | ours paper-sim | ours paper-lab |")
    out.append("|---|---|---|---|---|")
    rows = [("AVG updates", "updates_avg", "updates_avg", "{:.2f}"), ("STD updates", "updates_std", "updates_std", "{:.2f}"),
            ("AVG d_RMS [m]", "d_avg", "d_rms_avg", "{:.3f}"), ("STD d_RMS [m]", "d_std", "d_rms_std", "{:.3f}")]
    for s in STRATEGIES:
        for i, (label, pk, ok, fmt) in enumerate(rows):
            p = PAPER["table2"][s][pk]
            out.append(
                f"| {s if i == 0 else ''} | {label} | {cells(p, '{:g}')} | "
                f"{cells(single(sim2['strategies'][s], ok), fmt)} | {cells(single(lab2['strategies'][s], ok), fmt)} |"
            )
    return "\n".join(out) + "\n"


def section_metric(lab, sim):
    """Which of d_RMS and d_L2 the paper's d_RMS columns match better, by the geometric mean
    of paper / ours over every per-robot cell of Tables 1 and 3."""
    ratios = {"d_rms_m": [], "d_l2_m": []}
    for table, ours in [("table1", sim), ("table3", lab)]:
        for s in STRATEGIES:
            for key in ratios:
                mine = single(ours["strategies"][s], key)[:3]
                ratios[key] += [p / o for p, o in zip(PAPER[table][s]["d"][:3], mine)]
    gm = {k: statistics.geometric_mean(v) for k, v in ratios.items()}
    spread = {k: (min(v), max(v)) for k, v in ratios.items()}
    better = min(gm, key=lambda k: abs(math.log(gm[k])))
    name = {"d_rms_m": "d_RMS", "d_l2_m": "d_L2"}
    duration = lab["duration_s"]
    return f"""## d_RMS or d_L2: which the paper's tables report

The paper's d_RMS column (1–5 m per robot) is far above our RMS distance error. Next to it we
report d_L2 = sqrt(∫ d² dt), the L2 norm of the distance error over the run (m·√s), computed
from the same samples (trapezoidal rule). Over the 18 per-robot cells of Tables 1 and 3, the
paper's value divided by ours is:

| our metric | geometric mean of paper / ours | range |
|---|---|---|
| d_RMS | {gm['d_rms_m']:.2f} | {spread['d_rms_m'][0]:.2f} – {spread['d_rms_m'][1]:.2f} |
| d_L2 | {gm['d_l2_m']:.2f} | {spread['d_l2_m'][0]:.2f} – {spread['d_l2_m'][1]:.2f} |

**{name[better]} matches the paper's column better**: the paper's values are {gm['d_l2_m']:.1f}× our
d_L2 against {gm['d_rms_m']:.0f}× our d_RMS. For a run of T = {duration:g} s, d_L2 ≈ d_RMS·√T
(√{duration:g} ≈ {duration ** 0.5:.1f}), so a norm that grows with the run's length, like the L2 norm, is what
makes numbers of the paper's size from errors like ours. The remaining factor is no
evidence either way: the paper's leader path is not given (ours is in the scenario file).
That its values cannot be an RMS in metres is argued below (1).
"""


def loss_runs(fl, scenario_args):
    def one(seed, loss):
        return fl.json(["compare", *scenario_args, "--seed", str(seed), "--set", f"world.loss={loss}"])["strategies"]

    jobs = [(seed, loss) for seed in LOSS_SEEDS for loss in [0.0, *LOSS_LEVELS]]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda j: one(*j), jobs))
    return dict(zip(jobs, results))


def section_loss(fl):
    runs = loss_runs(fl, [])
    out = [f"""## Packet loss

Every message kind (requests, measurements, commands) lost independently with the given
probability (`--set world.loss=P`), paper-lab, seeds {LOSS_SEEDS.start}–{LOSS_SEEDS.stop - 1}, each seed paired with its loss-free
run (the same noise). The Centre's loss rules are in docs/MODEL.md (Delay compensation):
a measurement is always asked for, an unmeasured update brings the next one forward to when
a measurement can arrive, and a never-measured robot is held still (`hold`). Lost commands are
not detected (the robots send no acknowledgement) and cause most of what remains.
Targets at 5 % (the test `core/tests/loss.rs`): no robot above 3× its loss-free updates, the
median formation d_RMS within 1.5× of the loss-free run, none above 2×.

| loss | strategy | formation d_RMS / loss-free: median | max | robot updates / loss-free: max | formation updates (mean) | unmeasured updates (mean) | holds (total) | lost messages (mean) |
|---|---|---|---|---|---|---|---|---|"""]
    for loss in LOSS_LEVELS:
        for i, s in enumerate(STRATEGIES):
            pairs = [(runs[(seed, 0.0)][s], runs[(seed, loss)][s]) for seed in LOSS_SEEDS]
            d = [b["formation"]["d_rms_m"] / a["formation"]["d_rms_m"] for a, b in pairs]
            upd = max(rb["updates"] / ra["updates"] for a, b in pairs for ra, rb in zip(a["robots"], b["robots"]))
            mean = lambda f: statistics.fmean(f(b) for _, b in pairs)  # noqa: E731
            holds = sum(r["hold_updates"] for _, b in pairs for r in b["robots"])
            out.append(
                f"| {f'{loss:.0%}' if i == 0 else ''} | {s} | {statistics.median(d):.2f} | {max(d):.2f} | {upd:.2f} | "
                f"{mean(lambda b: b['formation']['updates']):.1f} | {mean(lambda b: b['unmeasured_updates']):.1f} | "
                f"{holds} | {mean(lambda b: b['lost_messages']):.1f} |"
            )
    return "\n".join(out) + "\n"


def section_differences(lab, sim, sim2, lab2):
    upd = lambda r, s: r["strategies"][s]["formation"]["updates"]  # noqa: E731
    avg = lambda r, s: r["strategies"][s]["formation"]["d_rms_avg"]  # noqa: E731
    c_ratio = upd(lab, "centralized") / upd(sim, "centralized")
    d_ratio = upd(lab, "decentralized") / upd(sim, "decentralized")
    return f"""## Why our numbers differ from the paper's

Observations, not a full explanation:

1. **The paper's d_RMS values cannot be the RMS of the distance error (2) in metres over
   a convergent run.** In §4 the initial distance errors are |F1 − R1| = 0.72 m,
   |F2 − R2| = 0.92 m, |F3 − R3| = 0.65 m, and the paper reports (Figures 4 and 6) that
   every strategy converges to the references. An RMS over the run is then below the
   initial error, yet Table 1 gives 1.04–1.58 m per robot. In Table 2 the initial
   positions are within 2 m of F_n, so no initial error exceeds about 2.9 m, yet the
   average d_RMS is 3.2–3.8 m per robot. The paper's formation column does follow the
   sum-over-robots convention we use (1.31 + 1.39 + 1.04 = 3.74; 2.89 + 4.61 + 3.12 = 10.62).
2. **The leader's path is ours.** The paper does not give its trajectory; ours is a
   figure-eight of 1 m-radius loops at 0.2 m/s (`fixtures/paper-lab.toml`, `[path]`).
   STC update counts depend on how often and how sharply the reference's (v, ω) changes,
   so counts of the same magnitude ({PAPER['table1']['centralized']['updates'][3]} vs {upd(sim, 'centralized')}, {PAPER['table1']['decentralized']['updates'][3]} vs {upd(sim, 'decentralized')} in simulation) are what to
   expect, not equality.
3. **Table 2 is not internally consistent with Table 1.** Its periodic runs have 6200
   updates, not 6500, although §4 describes the same 65 s run at 10 ms. The centralized
   formation STD of updates is 14.34 = 3 × 4.78, though centralized updates all robots at
   once and its formation AVG (32.70) is counted once; the formation STD should then equal
   the robots' 4.78, as ours does.
4. **Periodic control makes 6500 updates in the lab too.** The run's 65 s count from the
   first update (t_0 = 0.24 s in paper-lab, when the first measurements can arrive), as in
   the paper's Table 3.
5. **Laboratory STC counts.** The paper's lab needs about 4× the STC updates of its
   simulation (125 vs 29, 378 vs 87); our lab model needs {c_ratio:.1f}× and {d_ratio:.1f}×. Our world
   (1 cm / 0.02 rad camera noise, a first-order 0.1 s servo, delays within the compensated
   maxima, no losses, no wheel slip) is likely milder than the real arena; the paper gives
   no noise or delay figures to calibrate against.
6. **STC error versus periodic.** In the paper's Table 2 both STC variants track better
   than periodic (9.74 and 9.71 vs 10.91). Ours (formation AVG d_RMS): periodic
   {avg(sim2, 'periodic'):.3f}, centralized {avg(sim2, 'centralized'):.3f}, decentralized {avg(sim2, 'decentralized'):.3f} in
   paper-sim; {avg(lab2, 'periodic'):.3f}, {avg(lab2, 'centralized'):.3f}, {avg(lab2, 'decentralized'):.3f} in paper-lab — differences well inside
   one STD, as in the paper.
"""


def main():
    binary, output, commit = sys.argv[1:4]
    fl = Formlog(binary)
    lab, sim = fl.json(["compare"]), fl.json(["compare", "--scenario", "paper-sim"])
    lab2 = fl.json(["compare", "--runs", "100", "--radius", "2"])
    sim2 = fl.json(["compare", "--runs", "100", "--radius", "2", "--scenario", "paper-sim"])
    page = f"""# Results

The figures this build produces, next to Tables 1–3 of the paper *Self-Triggered Formation
Control of Nonholonomic Robots*. **Generated by `bench/results.sh` at commit `{commit}`**;
do not edit by hand (a test checks that the Table 1 blocks are what the build prints).
Runs are deterministic: the same command prints the same figures on any machine. Speed and
memory figures are in [BENCHMARKS.md](BENCHMARKS.md). (`formlog` is `target/release/formlog`.)

{section_table1(fl, lab, sim)}
{section_table2(fl, lab2, sim2)}
{section_metric(lab, sim)}
{section_loss(fl)}
{section_differences(lab, sim, sim2, lab2)}"""
    with open(output, "w") as f:
        f.write(page)


if __name__ == "__main__":
    main()

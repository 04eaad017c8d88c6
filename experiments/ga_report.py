"""The GA experiment's report: Tables 6-10 ours beside the paper's, the hand-designed controller, the
paper's findings checked one by one on the in-GA figures and again on the re-evaluated ones, CSV
files and plots. Built from every result in the out dir.

Z_t and Z_s means are compared as the paper prints them, rounded to whole per cent (Tables 6 and 9):
"Z_s = 100" is a mean that rounds to 100. The chance that five unrelated random antibodies share a
speed (Table 2's ranges, random types) is stated beside the Z_s findings: a multiple-population run
can miss 100 % by chance alone."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from experiments import paper
from experiments.ga import hand_runs, scenario_values
from experiments.report import MARK, box_plots, cell, fitness_curves, level, markdown_table, write_csv
from experiments.stats import confidence, mean, sd
from ga.population import FINAL_FIVE
from seeds.files import write_atomic
from seeds.metrics import quality

SIG = paper.SIGNIFICANCE
PAIRS = paper.COMPARISONS[:3]  # single against multiple with the same number of robots
MULTI = ("5x5", "5x8", "5x10")
SINGLE = ("single-25", "single-40", "single-50")
REPORT = "ga-report.md"


RE_MEASURES = ("rate", "t", "c", "q", "q_done", "cv_t")  # experiments.ga.reeval_summary
RUN_MEASURES = (*paper.MEASURES, "generations", "criterion", "t_n", "c_n", "sim_s")
Q_FINDINGS = ("f_q_sig", "f_q_better_not_sig", "f_hand_multi", "f_hand_all", "f_hand_beaten", "f_hand_single_not_sig")
TAU_FINDINGS = ("f_tau_same", "f_25_50_tau_only", "f_25_50_zt_only", "f_5_10_same")


def duplicate_speed_chance(group: int = FINAL_FIVE) -> tuple[float, float]:
    """(P(two random antibodies have the same speed), P(a group of five has a repeated speed)) for
    uniformly random types and speeds within Table 2's limits (seeds.behaviours.random_behaviour).
    P(all different) = 5! e_5(p), e_5 the elementary symmetric polynomial of the speeds' probabilities."""
    import math

    import numpy as np

    from seeds.behaviours import LIMITS

    ranges = [LIMITS[kind]["S"] for kind in LIMITS]
    lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
    p = np.zeros(hi - lo + 1)
    for a, b in ranges:
        p[a - lo:b - lo + 1] += 1.0 / len(ranges) / (b - a + 1)
    e = np.zeros(group + 1)
    e[0] = 1.0
    for x in p:
        e[1:] = e[1:] + x * e[:-1]
    return float((p ** 2).sum()), 1.0 - math.factorial(group) * float(e[group])


class Data:
    """The results of one world, by scenario and measure (in-GA) and re-evaluated measure (`re`);
    `reevaluated_view` puts the re-evaluation's q (penalties included) in place of the in-GA q and the
    hand-designed q_all (every run, penalties included) in place of its q over completed runs, so the
    same findings can be checked on it."""

    def __init__(self, results: dict[str, dict], world: str) -> None:
        self.world = world
        self.reevaluated = False
        names = {k.split("/")[2] for k in results if k.startswith(f"ga/{world}/")}
        order = [s for s in paper.SCENARIOS if s in names] + sorted(names - set(paper.SCENARIOS))
        self.scenarios = order
        self.values = {s: {m: scenario_values(results, world, s, m) for m in RUN_MEASURES} for s in order}
        self.re = {s: {m: scenario_values(results, world, s, m, "reeval") for m in RE_MEASURES} for s in order}
        self.runs = {s: [(k.split("/")[3], r) for k, r in sorted(results.items()) if k.startswith(f"ga/{world}/{s}/")]
                     for s in order}
        for s in order:  # t_n of the random first generation: how far each scheme's selection starts from the stop
            self.values[s]["t_n0"] = [r["history"][0]["t_n"] for _, r in self.runs[s]]
        self.reevals = {k.removeprefix("reeval/"): r for k, r in results.items() if k.startswith(f"reeval/{world}/")}
        self.curves = {s: [[(h["generation"], h["f_n"]) for h in r["history"]] for _, r in self.runs[s]] for s in order}
        self.hand = hand_runs(results, world)
        self.hand_q = [r["q"] for r in self.hand if r["completed"]]
        self.hand_failed = sum(1 for r in self.hand if not r["completed"])

    @property
    def reevaluated_view(self) -> Data:
        view = Data.__new__(Data)
        view.__dict__.update(self.__dict__)
        view.values = {s: dict(v) for s, v in self.values.items()}
        view.reevaluated = True
        for s in view.scenarios:
            view.values[s]["q"] = self.re[s]["q"] if len(self.re[s]["q"]) == len(self.values[s]["q"]) else []
        view.hand_q = [quality(r["t_i"], r["collisions"]) for r in self.hand]
        return view

    @property
    def work_view(self) -> Data:
        """tau replaced by each run's simulated seconds: the GA's work, whatever the machine's load
        (wall time on shared cores mixes the two; the paper's tau x its speed is the same quantity)."""
        view = Data.__new__(Data)
        view.__dict__.update(self.__dict__)
        view.values = {s: dict(v, tau=v["sim_s"]) for s, v in self.values.items()}
        return view

    @property
    def has_reeval(self) -> bool:
        return any(self.re[s]["q"] for s in self.scenarios)

    def r(self, scenario: str, measure: str) -> list[float]:
        return [v for v in self.re.get(scenario, {}).get(measure, []) if v is not None]

    def v(self, scenario: str, measure: str) -> list[float]:
        return self.values.get(scenario, {}).get(measure, [])

    def m(self, scenario: str, measure: str) -> float | None:
        return mean(self.v(scenario, measure))

    def test(self, a: str, b: str, measure: str) -> float | None:
        return confidence(self.v(a, measure), self.v(b, measure))

    def hand_test(self, scenario: str) -> float | None:
        return confidence(self.hand_q, self.v(scenario, "q"))

    def has(self, *scenarios: str) -> bool:
        return all(len(self.v(s, "q")) >= 2 for s in scenarios)


# --- findings ------------------------------------------------------------------------------------------

Check = Callable[..., tuple[bool | None, str]]


def _pairs_check(d: Data, measure: str, rule: Callable[[float | None, float, float], bool]) -> tuple[bool | None, str]:
    pairs = [(a, b) for a, b in PAIRS if d.has(a, b)]
    if not pairs:
        return None, "needs a single/multiple pair with two runs each"
    parts, ok = [] if len(pairs) == len(PAIRS) else [f"only {len(pairs)} of {len(PAIRS)} pairs"], True
    for a, b in pairs:
        c = d.test(a, b, measure)
        ok &= rule(c, d.m(a, measure), d.m(b, measure))
        parts.append(f"{a} vs {b}: {cell(d.m(a, measure))} vs {cell(d.m(b, measure))}, {cell(c, 2)}%")
    return ok, "; ".join(parts)


def f_tau_same(d: Data):
    return _pairs_check(d, "tau", lambda c, a, b: c is not None and c < SIG)


def f_zt_higher(d: Data):
    return _pairs_check(d, "Z_t", lambda c, a, b: b > a)


def f_q_sig(d: Data):
    return _pairs_check(d, "q", lambda c, a, b: b < a and c is not None and c >= SIG)


def f_q_better_not_sig(d: Data):
    return _pairs_check(d, "q", lambda c, a, b: b < a and c is not None and c < SIG)


def f_zs_sig(d: Data):
    return _pairs_check(d, "Z_s", lambda c, a, b: b > a and c is not None and c >= SIG)


def printed(value: float) -> int:
    """A Z mean as the paper prints it: whole per cent, halves up."""
    return int(value + 0.5)


def f_zs_100(d: Data):
    means = {s: d.m(s, "Z_s") for s in MULTI if d.v(s, "Z_s")}
    if not means:
        return None, "no multiple-population runs"
    runs = [z for s in MULTI for z in d.v(s, "Z_s")]
    full = sum(1 for z in runs if z >= 100.0 - 1e-9)
    pair, group = duplicate_speed_chance()
    chance = (1 - group) ** 8 * len(runs)
    return all(printed(v) == 100 for v in means.values()), (
        ", ".join(f"{s} {v:.1f}% (printed {printed(v)})" for s, v in means.items())
        + f"; {full} of {len(runs)} runs at exactly 100% (unrelated random antibodies: {chance:.1f} expected, "
          f"a repeated speed in a group of five having chance {100 * group:.2f}%)")


def f_zs_single_below(d: Data):
    means = {s: d.m(s, "Z_s") for s in SINGLE if d.v(s, "Z_s")}
    if not means:
        return None, "no single-population runs"
    return all(printed(v) < 100 for v in means.values()), ", ".join(f"{s} {v:.1f}% (printed {printed(v)})"
                                                                   for s, v in means.items())


def f_zt_below(d: Data):
    means = {s: d.m(s, "Z_t") for s in d.scenarios}
    if not means:
        return None, "no runs"
    return all(printed(v) < 100 for v in means.values()), ", ".join(f"{s} {v:.1f}%" for s, v in means.items())


def _only(d: Data, a: str, b: str, measures: tuple[str, ...]):
    if not d.has(a, b):
        return None, f"needs {a} and {b}"
    levels = {m: d.test(a, b, m) for m in paper.MEASURES}
    sig = {m for m, c in levels.items() if c is not None and c >= SIG}
    return sig == set(measures), ", ".join(f"{m} {cell(c, 2)}%" for m, c in levels.items())


def f_25_50_tau_only(d: Data):
    ok, text = _only(d, "single-25", "single-50", ("tau",))
    if ok and not d.m("single-25", "tau") < d.m("single-50", "tau"):
        ok = False
    return ok, text


def f_25_50_zt_only(d: Data):
    return _only(d, "single-25", "single-50", ("Z_t",))


def f_5_10_same(d: Data):
    return _only(d, "5x5", "5x10", ())


def _hand(d: Data, scenarios: tuple[str, ...], significant: bool):
    if not d.hand_q:
        return None, "no completed hand-designed runs"
    present = [s for s in scenarios if len(d.v(s, "q")) >= 2]
    if not present:
        return None, f"needs one of {', '.join(scenarios)}"
    parts, ok = [] if len(present) == len(scenarios) else [f"only {'/'.join(present)} present"], True
    hq = mean(d.hand_q)
    for s in present:
        c = d.hand_test(s)
        ok &= d.m(s, "q") < hq and (not significant or (c is not None and c >= SIG))
        parts.append(f"{s} {cell(d.m(s, 'q'))} ({cell(c, 2)}%)")
    return ok, f"hand {hq:.1f}; " + ", ".join(parts)


def f_hand_multi(d: Data):
    return _hand(d, MULTI, True)


def f_hand_all(d: Data):
    return _hand(d, SINGLE + MULTI, True)


def f_hand_beaten(d: Data):
    return _hand(d, SINGLE + MULTI, False)


def f_hand_single_not_sig(d: Data):
    present = [s for s in SINGLE if len(d.v(s, "q")) >= 2]
    if not d.hand_q or not present:
        return None, "needs the hand runs and a single population"
    levels = {s: d.hand_test(s) for s in present}
    return all(c is not None and c < SIG for c in levels.values()), ", ".join(f"{s} {cell(c, 2)}%" for s, c in levels.items())


WORLD_FINDINGS: dict[str, list[tuple[str, str, Check]]] = {
    "world1": [
        ("no significant difference in tau between single and multiple populations of the same size", "section 6, Table 7", f_tau_same),
        ("Z_t is higher for the multiple populations in every same-size pair", "section 6, Table 7", f_zt_higher),
        ("q is significantly better for the multiple populations in all three pairs", "section 6, Table 7", f_q_sig),
        ("Z_s is significantly higher for the multiple populations in all three pairs", "section 6, Table 7", f_zs_sig),
        ("multiple populations always reach Z_s = 100%", "section 6, Table 6", f_zs_100),
        ("single populations never reach Z_s = 100% (mean)", "section 6, Table 6", f_zs_single_below),
        ("mean Z_t never reaches 100%", "section 6", f_zt_below),
        ("single-25 vs single-50: the only significant difference is tau, 25 faster", "section 6, Table 7", f_25_50_tau_only),
        ("5x5 vs 5x10: no significant differences", "section 6, Table 7", f_5_10_same),
        ("the hand-designed controller is significantly worse (q) than every multiple population", "section 6", f_hand_multi),
        ("the hand-designed controller is not significantly different from the single populations", "section 6", f_hand_single_not_sig),
        ("every GA scenario has a better mean q than the hand-designed controller", "sections 6 and 7", f_hand_beaten),
    ],
    "world2": [
        ("no significant difference in tau between single and multiple populations of the same size", "section 6, Table 10", f_tau_same),
        ("Z_t is higher for the multiple populations in every same-size pair", "section 6, Table 10", f_zt_higher),
        ("q: no significant difference, but multiple populations better in each pair", "section 6, Table 10", f_q_better_not_sig),
        ("Z_s is significantly higher for the multiple populations in all three pairs", "section 6, Table 10", f_zs_sig),
        ("multiple populations always reach Z_s = 100%", "section 6, Table 9", f_zs_100),
        ("single populations never reach Z_s = 100% (mean)", "section 6, Table 9", f_zs_single_below),
        ("mean Z_t never reaches 100%", "section 6", f_zt_below),
        ("single-25 vs single-50: the only significant difference is Z_t", "section 6, Table 10", f_25_50_zt_only),
        ("5x5 vs 5x10: no significant differences", "section 6, Table 10", f_5_10_same),
        ("the hand-designed controller is significantly worse (q) than every GA scenario", "section 6", f_hand_all),
    ],
}


def cross_findings(w1: Data, w2: Data) -> list[tuple[str, str, bool | None, str]]:
    common = [s for s in w1.scenarios if s in w2.scenarios and w1.has(s) and w2.has(s)]
    out = []
    if common:
        lv = {s: confidence(w1.v(s, "tau"), w2.v(s, "tau")) for s in common}
        ok = all(lv[s] is not None and lv[s] >= SIG and w2.m(s, "tau") > w1.m(s, "tau") for s in common)
        out.append(("tau is significantly longer in World 2 in every scenario", "section 6, Table 8", ok,
                    ", ".join(f"{s} x{w2.m(s, 'tau') / max(w1.m(s, 'tau'), 1e-9):.2f} ({cell(lv[s], 2)}%)" for s in common)))
        worse = all(w2.m(s, "q") > w1.m(s, "q") for s in common)
        out.append(("World 2 gives lower-quality solutions (higher q) in every scenario", "section 6, Table 8", worse,
                    ", ".join(f"{s} {cell(w1.m(s, 'q'))} vs {cell(w2.m(s, 'q'))}" for s in common)))
        z = {(s, m): confidence(w1.v(s, m), w2.v(s, m)) for s in common for m in ("Z_t", "Z_s")}
        same = all(c is None or c < SIG for c in z.values())
        out.append(("no significant difference in Z_t or Z_s between the worlds", "section 6, Table 8", same,
                    ", ".join(f"{s} {m} {cell(c, 2)}%" for (s, m), c in z.items())))
    else:
        out.append(("World 1 against World 2 (Table 8)", "section 6, Table 8", None, "needs both worlds' runs"))
    if w1.hand and w2.hand:
        h1, h2 = mean(w1.hand_q), mean(w2.hand_q)
        f1, f2 = w1.hand_failed / len(w1.hand), w2.hand_failed / len(w2.hand)
        ok = h1 is not None and h2 is not None and h2 > h1 and f2 > f1
        out.append(("World 2 is harder for the hand-designed controller (worse q, more failures)", "section 6", ok,
                    f"q {cell(h1)} vs {cell(h2)}, failed {f1:.0%} vs {f2:.0%}"))
    return out


# --- the report ---------------------------------------------------------------------------------------


def _means_rows(d: Data) -> list[list]:
    ref = paper.MEANS.get(d.world, {})
    rows = []
    for s in d.scenarios:
        row = [s, len(d.v(s, "q"))]
        for m in paper.MEASURES:
            ours, theirs = d.m(s, m), ref.get(s, {}).get(m)
            shown = str(printed(ours)) if m in ("Z_t", "Z_s") and ours is not None else cell(ours)
            row.append(f"{shown} ({cell(theirs, 0) if theirs is not None else '-'})")
        tau, speed = ref.get(s, {}).get("tau"), paper.SIM_SPEED.get(d.world)
        sim_k = f"{cell(d.m(s, 'sim_s') / 1000)} ({cell(tau * speed / 1000, 0) if tau and speed else '-'})"
        row += [sim_k, cell(d.m(s, "c_n")), f"{cell(d.m(s, 'generations'))} ({cell(paper_generations(d, s))})",
                _stops(d.v(s, "criterion"))]
        rows.append(row)
    return rows


def paper_generations(d: Data, scenario: str) -> float | None:
    """The generations a run of the paper's took, if its robots' episodes were as long as ours: the
    paper's tau x its simulation speed (section 3) / (robots x our mean simulated s per evaluation)."""
    from ga.population import parse_scheme

    tau = paper.MEANS.get(d.world, {}).get(scenario, {}).get("tau")
    speed = paper.SIM_SPEED.get(d.world)
    sims, gens = d.v(scenario, "sim_s"), d.v(scenario, "generations")
    if tau is None or speed is None or not sims:
        return None
    scheme = parse_scheme(scenario)
    per_eval = sum(sims) / (sum(gens) * scheme.populations * scheme.size)
    return tau * speed / (scheme.populations * scheme.size * per_eval)


def _stops(criteria: list) -> str:
    """How the runs stopped: criterion number x count, e.g. "3x8 2x2"; "cap" for a --generations cap."""
    counts: dict[str, int] = {}
    for c in criteria:
        label = "cap" if c is None else str(c)
        counts[label] = counts.get(label, 0) + 1
    return " ".join(f"{k}x{v}" for k, v in sorted(counts.items()))


def _reeval_rows(d: Data) -> list[list]:
    rows = []
    for s in d.scenarios:
        if not d.r(s, "q"):
            continue
        rows.append([s, len(d.r(s, "q")), cell(d.m(s, "q")), cell(mean(d.r(s, "q"))), cell(mean(d.r(s, "q_done"))),
                     cell(mean(d.r(s, "rate"))), cell(mean(d.r(s, "t"))), cell(mean(d.r(s, "c"))),
                     cell(mean(d.r(s, "cv_t")), 2), cell(mean(d.r(s, "q")) / max(d.m(s, "q"), 1e-9), 2)])
    return rows


def _reeval_tests(d: Data) -> list[list]:
    rows = []
    for a, b in paper.COMPARISONS:
        if d.r(a, "q") and d.r(b, "q"):
            rows.append([a, b, *(level(confidence(d.r(a, m), d.r(b, m)), SIG) for m in ("q", "q_done", "rate", "t", "c"))])
    return rows


def _run_rows(d: Data) -> list[list]:
    rows = []
    for s in d.scenarios:
        for run, r in d.runs[s]:
            re = d.reevals.get(f"{d.world}/{s}/{run}", {})
            rows.append([s, run, r["generations"], "cap" if r["criterion"] is None else r["criterion"], r["t_n"], r["c_n"],
                         r["q"], re.get("rate"), re.get("t"), re.get("c"), re.get("q"), re.get("q_done"), re.get("cv_t")])
    return rows


RUN_HEADERS = ["scenario", "run", "generations", "stop", "t_n", "c_n", "q", "re_rate", "re_t", "re_c", "re_q",
               "re_q_done", "re_cv_t"]


def _tests_rows(d: Data) -> list[list]:
    ref = paper.CONFIDENCES.get(d.world, {})
    rows = []
    for a, b in paper.COMPARISONS:
        if a not in d.scenarios or b not in d.scenarios:
            continue
        row = [a, b]
        for m in paper.MEASURES:
            theirs = ref.get((a, b), {}).get(m)
            row.append(f"{level(d.test(a, b, m), SIG)} ({level(theirs, SIG)})")
        rows.append(row)
    return rows


def world_section(d: Data) -> str:
    name = d.world
    lines = [f"## {name}\n"]
    cite_m, cite_c = paper.CITE_MEANS.get(name, "-"), paper.CITE_CONFIDENCES.get(name, "-")
    if d.scenarios:
        lines.append(f"Means, ours (paper's {cite_m} in brackets); tau is wall-clock seconds of one GA run on one core; "
                     f"q = (t_n + 8 c_n)/2 of the final generation (the paper's, in-GA); Z means rounded to whole "
                     f"per cent as the paper prints them; simulated ks: thousands of simulated seconds per run (the paper's "
                     f"tau x its simulation speed, section 3); generations: ours (the paper's, from that and our mean "
                     f"episode length); stop: Table 3 criterion x runs.\n")
        lines.append(markdown_table(["scenario", "runs", "tau (s)", "q", "Z_t (%)", "Z_s (%)", "simulated ks",
                                     "c_n", "generations", "stop"], _means_rows(d)))
    else:
        lines.append("No GA runs in this world yet.\n")
    if d.hand:
        ph = paper.HAND.get(name)
        paper_note = f" (paper: q {ph['q']}, {ph['failed']} of {paper.HAND_RUNS} failed)" if ph else ""
        lines.append(f"\nHand-designed controller: {len(d.hand)} runs, {d.hand_failed} failed; mean q over the "
                     f"{len(d.hand_q)} completed runs {cell(mean(d.hand_q))} (sd {cell(sd(d.hand_q))}){paper_note}.\n")
    tests = _tests_rows(d)
    if tests:
        lines.append(f"\nConfidence levels (%) of two-tailed t-tests, ours (paper's {cite_c}); bold: significant "
                     f"at {SIG:.0f}%.\n")
        lines.append(markdown_table(["scenario", "against", "tau", "q", "Z_t", "Z_s"], tests))
    if d.hand_q and d.scenarios:
        rows = [[s, cell(d.m(s, "q")), level(d.hand_test(s), SIG)] for s in d.scenarios]
        lines.append(f"\nHand-designed q ({cell(mean(d.hand_q))}) against each scenario's q: confidence (%).\n")
        lines.append(markdown_table(["scenario", "mean q", "confidence"], rows))
    if d.has_reeval:
        lines.append(reeval_section(d))
    checked = [(text, cite, *check(d)) for text, cite, check in WORLD_FINDINGS.get(name, [])]
    tally = ", ".join(f"{sum(1 for c in checked if c[2] is v)} {MARK[v].split(' (')[0]}" for v in (True, False, None))
    lines.append(f"\nFindings of the paper, checked on our runs, in-GA figures ({tally}):\n")
    for text, cite, holds, detail in checked:
        lines.append(f"- **{MARK[holds]}**: {text} ({cite}). Ours: {detail}.")
    if d.has_reeval:
        re = d.reevaluated_view
        again = [(text, cite, *check(re)) for text, cite, check in WORLD_FINDINGS.get(name, [])
                 if check.__name__ in Q_FINDINGS]
        lines.append("\nThe findings on q again, on the re-evaluated q (penalties included) and, for the "
                     "hand-designed controller, q_all over all its runs (penalties included):\n")
        for text, cite, holds, detail in again:
            lines.append(f"- **{MARK[holds]}**: {text} ({cite}). Re-evaluated: {detail}.")
    if d.scenarios:
        work = d.work_view
        again = [(text, cite, *check(work)) for text, cite, check in WORLD_FINDINGS.get(name, [])
                 if check.__name__ in TAU_FINDINGS]
        lines.append("\nThe findings on tau again, on each run's simulated seconds (the GA's work; wall time on "
                     "shared cores also measures the load; the paper's tau x its simulation speed is the same "
                     "quantity):\n")
        for text, cite, holds, detail in again:
            lines.append(f"- **{MARK[holds]}**: {text} ({cite}). Simulated seconds: {detail}.")
        lines.extend(generation_lines(d))
        lines.append(f"\nPlots: `ga-{name}-boxplots.png`, `ga-{name}-fitness.png`.\n")
    return "\n".join(lines) + "\n"


def generation_lines(d: Data) -> list[str]:
    """Where the generation counts of a same-size pair part: simulated work per generation against t_n
    of the random first generation (the five fastest of one population, or each population's fastest)."""
    pairs = [(a, b) for a, b in paper.COMPARISONS[:3] if d.v(a, "generations") and d.v(b, "generations")]
    if not pairs:
        return []
    lines = ["\nGenerations, single against multiple populations of the same size: simulated ks per generation "
             "(the cost of one) and t_n of generation 0 (random robots in both; the mean of the five fastest of "
             "one population against the mean of each population's fastest), then the generations run:\n"]
    for a, b in pairs:
        per = {s: sum(d.v(s, "sim_s")) / 1000 / sum(d.v(s, "generations")) for s in (a, b)}
        lines.append(f"- {a} vs {b}: {cell(per[a])} vs {cell(per[b])} simulated ks per generation; generation 0 "
                     f"t_n {cell(d.m(a, 't_n0'))} vs {cell(d.m(b, 't_n0'))} s; {cell(d.m(a, 'generations'))} vs "
                     f"{cell(d.m(b, 'generations'))} generations.")
    return lines


def reeval_section(d: Data) -> str:
    seeds = {len(r["episodes"]) // max(1, len({e["robot"] for e in r["episodes"]})) for r in d.reevals.values()}
    lines = [f"\nRe-evaluation: each run's final five re-run on {'/'.join(map(str, sorted(seeds)))} fresh seeds, the "
             f"same for every run and scheme. q (re) = (t + 8c)/2 with the penalised t_i over all episodes; "
             f"q (re, completed) over completed episodes only; CV: each robot's coefficient of variation of t_i "
             f"over the seeds, mean over robots and runs; ratio: re-evaluated q / in-GA q.\n",
             markdown_table(["scenario", "runs", "q in-GA", "q (re)", "q (re, completed)", "completed (%)", "t (s)", "c",
                             "CV of t", "ratio"], _reeval_rows(d))]
    tests = _reeval_tests(d)
    if tests:
        lines.append(f"\nConfidence levels (%) of the t-tests on the re-evaluated figures (per run); bold: "
                     f"significant at {SIG:.0f}%.\n")
        lines.append(markdown_table(["scenario", "against", "q (re)", "q (re, completed)", "completed", "t", "c"], tests))
    if d.hand:
        q_all = [quality(r["t_i"], r["collisions"]) for r in d.hand]
        rows = [[s, cell(mean(d.r(s, "q"))), level(confidence(q_all, d.r(s, "q")), SIG),
                 cell(mean(d.r(s, "q_done"))), level(confidence(d.hand_q, d.r(s, "q_done")), SIG)]
                for s in d.scenarios if d.r(s, "q")]
        lines.append(f"\nHand-designed controller against the re-evaluated runs: its q_all {cell(mean(q_all))} (all "
                     f"runs, penalties included) against q (re), its q {cell(mean(d.hand_q))} (completed runs) "
                     f"against q (re, completed); confidence (%).\n")
        lines.append(markdown_table(["scenario", "q (re)", "vs hand q_all", "q (re, completed)", "vs hand q"], rows))
    lines.append("\nEvery run (stop: the Table 3 criterion that ended it; re_: re-evaluated):\n")
    lines.append(markdown_table(RUN_HEADERS, _run_rows(d)))
    return "\n".join(lines)


def table_8(w1: Data, w2: Data) -> tuple[str, list[list]]:
    rows, csv_rows = [], []
    for s in w1.scenarios:
        if s not in w2.scenarios:
            continue
        levels = [confidence(w1.v(s, m), w2.v(s, m)) for m in paper.MEASURES]
        theirs = [paper.TABLE_8.get(s, {}).get(m) for m in paper.MEASURES]
        rows.append([s, *(f"{level(o, SIG)} ({level(t, SIG)})" for o, t in zip(levels, theirs))])
        csv_rows.append([s, *levels, *theirs])
    md = "## World 1 against World 2\n\n"
    if rows:
        md += "Confidence levels (%), ours (paper's Table 8).\n\n"
        md += markdown_table(["scenario", "tau", "q", "Z_t", "Z_s"], rows) + "\n"
    for text, cite, holds, detail in cross_findings(w1, w2):
        md += f"- **{MARK[holds]}**: {text} ({cite}). Ours: {detail}.\n"
    if w1.has_reeval and w2.has_reeval:
        md += "\nOn the re-evaluated q (hand-designed: q_all, penalties included):\n\n"
        for text, cite, holds, detail in cross_findings(w1.reevaluated_view, w2.reevaluated_view):
            if "quality" in text or "hand-designed" in text:
                md += f"- **{MARK[holds]}**: {text} ({cite}). Re-evaluated: {detail}.\n"
    return md + "\n", csv_rows


def write(out: Path, results: dict[str, dict], header: str) -> Path:
    """Write ga-report.md, the CSV files and the plots for every world with results; the report's path."""
    out = Path(out)
    worlds = sorted({k.split("/")[1] for k in results if k.startswith(("ga/", "hand/", "reeval/"))})
    data = {w: Data(results, w) for w in worlds}
    md = ["# GA experiment (section 5.1, Tables 6-10)\n", header]
    for w, d in data.items():
        md.append(world_section(d))
        write_csv(out / f"ga-{w}-runs.csv", ["world", *RUN_HEADERS[:2], *paper.MEASURES, *RUN_HEADERS[2:]],
                  [[w, *row[:2], *(r[m] for m in paper.MEASURES), *row[2:]]
                   for row, (_, r) in zip(_run_rows(d), [x for s in d.scenarios for x in d.runs[s]])])
        if d.has_reeval:
            write_csv(out / f"ga-{w}-reeval.csv", ["scenario", "runs", "q_in_ga", "q_re", "q_re_completed",
                                                   "completed_pct", "t_re", "c_re", "cv_t", "ratio"],
                      [[s, len(d.r(s, "q")), d.m(s, "q"), mean(d.r(s, "q")), mean(d.r(s, "q_done")),
                        mean(d.r(s, "rate")), mean(d.r(s, "t")), mean(d.r(s, "c")), mean(d.r(s, "cv_t")),
                        mean(d.r(s, "q")) / max(d.m(s, "q"), 1e-9)] for s in d.scenarios if d.r(s, "q")])
        ref = paper.MEANS.get(w, {})
        write_csv(out / f"ga-{w}-means.csv",
                  ["scenario", "runs", *paper.MEASURES, *(f"paper_{m}" for m in paper.MEASURES)],
                  [[s, len(d.v(s, "q")), *(d.m(s, m) for m in paper.MEASURES),
                    *(ref.get(s, {}).get(m) for m in paper.MEASURES)] for s in d.scenarios])
        ref_c = paper.CONFIDENCES.get(w, {})
        write_csv(out / f"ga-{w}-tests.csv",
                  ["scenario", "against", *paper.MEASURES, *(f"paper_{m}" for m in paper.MEASURES)],
                  [[a, b, *(d.test(a, b, m) for m in paper.MEASURES), *(ref_c.get((a, b), {}).get(m) for m in paper.MEASURES)]
                   for a, b in paper.COMPARISONS if a in d.scenarios and b in d.scenarios]
                  + [["hand", s, None, d.hand_test(s), None, None, None, None, None, None] for s in d.scenarios if d.hand_q])
        if d.hand:
            write_csv(out / f"hand-{w}-runs.csv", ["world", "run", "completed", "time_s", "collisions", "doors", "q"],
                      [[w, i, r["completed"], r["time_s"], r["collisions"], r["doors"], r["q"]] for i, r in enumerate(d.hand)])
        if d.scenarios:
            shown = {"q": "q", "Z_t": "Z_t (%)", "Z_s": "Z_s (%)", "tau": "tau (s)"}
            box_plots(out / f"ga-{w}-boxplots.png", f"{w}: per scenario (red: the paper's means)", d.scenarios,
                      {label: {s: d.v(s, m) for s in d.scenarios} for m, label in shown.items()},
                      {label: {s: row[m] for s, row in ref.items()} for m, label in shown.items()})
            fitness_curves(out / f"ga-{w}-fitness.png", f"{w}: f_n per generation of every run", d.curves)
    if "world1" in data and "world2" in data:
        text, rows = table_8(data["world1"], data["world2"])
        md.append(text)
        write_csv(out / "ga-world1-vs-world2.csv",
                  ["scenario", *paper.MEASURES, *(f"paper_{m}" for m in paper.MEASURES)], rows)
    path = out / REPORT
    write_atomic(path, "\n".join(md))
    return path

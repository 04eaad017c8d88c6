"""The GA report from known results: our means and t-tests beside the paper's, the findings, CSV, plots."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from experiments import ga_report, paper
from experiments.stats import confidence


def _ga(q, z_t, z_s, tau):
    return {"tau": tau, "q": q, "Z_t": z_t, "Z_s": z_s, "generations": 5, "workers": 1, "criterion": 3, "sim_s": 5 * 25 * 500.0,
            "t_n": 2 * q - 80.0, "c_n": 10.0,
            "history": [{"generation": 0, "t_n": 900.0, "c_n": 2.0, "f_n": 902.0, "wall_s": 1.0},
                        {"generation": 1, "t_n": 2 * q, "c_n": 0.0, "f_n": 2 * q, "wall_s": 1.0}]}


def results(world: str, shift: float = 0.0) -> dict:
    g = np.random.default_rng(1)
    out = {}
    for s in paper.SCENARIOS:
        multi = not s.startswith("single")
        for k in range(4):
            out[f"ga/{world}/{s}/r{k:02d}"] = _ga(
                q=float((150 if multi else 220) + shift + g.normal(0, 5)),
                z_t=float((60 if multi else 40) + g.normal(0, 3)),
                z_s=100.0 if multi else float(85 + g.normal(0, 3)),
                tau=float(500 + shift + g.normal(0, 20)))
    for k in range(6):
        done = k != 0
        out[f"hand/{world}/h{k:03d}"] = {"completed": done, "time_s": 600.0 + k, "collisions": 1, "doors": 2,
                                         "t_i": 600.0 + k, "q": 330.0 + k + shift if done else None}
    return out


def reevaluated(res: dict, factor: float) -> dict:
    """A re-evaluation of every GA run of res: q `factor` times the in-GA q, all episodes completed."""
    out = {}
    for key, r in res.items():
        if key.startswith("ga/"):
            q = factor * r["q"]
            out["reeval/" + key.removeprefix("ga/")] = {"rate": 100.0, "t": 2 * q - 80.0, "c": 10.0, "q": q,
                                                       "q_done": q, "cv_t": 0.5, "episodes": [
                                                           {"robot": i, "seed": 0} for i in range(5)]}
    return out


def test_report_tables_findings_csv_and_plots(tmp_path):
    res = results("world1")
    path = ga_report.write(tmp_path, res, "header\n")
    md = path.read_text()
    assert "| 5x5 | 4 |" in md and "(508)" in md  # Table 6's tau for 5x5 beside ours
    assert "| 5.0 (8.1) | 3x4 |" in md  # 508 s x 200 / (25 robots x 500 s) generations; 4 runs stopped by criterion 3
    assert "| 62.5 (102) |" in md  # simulated ks per run beside the paper's tau x 200
    work = md[md.index("The findings on tau again"):]  # every run did the same work here
    assert "**holds**: no significant difference in tau between single and multiple" in work
    assert "(**99.94**)" in md  # Table 7: single-25 vs 5x5 q, bold as significant
    assert "5 failed" not in md and "6 runs, 1 failed" in md
    assert "**holds**: multiple populations always reach Z_s = 100%" in md and "expected, a repeated speed" in md
    assert "**holds**: q is significantly better for the multiple populations in all three pairs" in md
    assert "**does not hold**: no significant difference in tau" not in md
    assert "World 1 against World 2" not in md  # only one world
    rows = list(csv.DictReader((tmp_path / "ga-world1-tests.csv").open()))
    row = next(r for r in rows if r["scenario"] == "single-25" and r["against"] == "5x5")
    qa = [r["q"] for k, r in sorted(res.items()) if k.startswith("ga/world1/single-25/")]
    qb = [r["q"] for k, r in sorted(res.items()) if k.startswith("ga/world1/5x5/")]
    assert float(row["q"]) == pytest.approx(confidence(qa, qb), rel=1e-5)
    assert float(row["paper_q"]) == 99.94
    means = list(csv.DictReader((tmp_path / "ga-world1-means.csv").open()))
    assert [m["scenario"] for m in means] == list(paper.SCENARIOS)
    assert float(next(m for m in means if m["scenario"] == "5x5")["Z_s"]) == 100.0
    for png in ("ga-world1-boxplots.png", "ga-world1-fitness.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_z_means_are_compared_as_the_paper_prints_them(tmp_path):
    res = results("world1")
    for k, r in res.items():
        if k.startswith("ga/world1/5x") and k.endswith("r00"):
            r["Z_s"] = 98.4  # one run of four below 100: the means 99.6 print as 100
    md = ga_report.write(tmp_path, res, "").read_text()
    assert "**holds**: multiple populations always reach Z_s = 100%" in md and "(printed 100)" in md
    assert "| 5x5 | 4 | " in md and " | 100 (100) | " in md


def test_reevaluated_figures_beside_the_in_ga_ones_and_the_findings_on_them(tmp_path):
    res = results("world1")
    res |= reevaluated(res, 3.0)  # every run's q three times worse on fresh seeds
    md = ga_report.write(tmp_path, res, "").read_text()
    assert "Re-evaluation: each run's final five re-run on 1 fresh seeds" in md
    assert "| 3.00 |" in md  # the ratio column
    assert "**holds**: q is significantly better for the multiple populations in all three pairs" in md
    re_part = md[md.index("The findings on q again"):]
    # hand q_all is (600 + 8) / 2 = 304; three times the GA's q (450-660) is worse than it
    assert "**does not hold**: every GA scenario has a better mean q than the hand-designed controller" in re_part
    rows = list(csv.DictReader((tmp_path / "ga-world1-reeval.csv").open()))
    assert len(rows) == 6 and all(float(r["ratio"]) == pytest.approx(3.0) for r in rows)
    runs = list(csv.DictReader((tmp_path / "ga-world1-runs.csv").open()))
    assert len(runs) == 24 and runs[0]["stop"] == "3" and float(runs[0]["re_q"]) == pytest.approx(3 * float(runs[0]["q"]))


@pytest.mark.slow
def test_table_8_when_both_worlds_are_in_the_out_dir(tmp_path):
    res = results("world1") | results("world2", shift=200.0)
    md = ga_report.write(tmp_path, res, "").read_text()
    assert "## World 1 against World 2" in md and "(**100.00**)" in md  # Table 8, 5x8 tau
    assert "**holds**: World 2 gives lower-quality solutions (higher q) in every scenario" in md
    assert "**holds**: World 2 is harder for the hand-designed controller" not in md  # same failure rate here
    rows = list(csv.DictReader((tmp_path / "ga-world1-vs-world2.csv").open()))
    assert len(rows) == 6 and all(float(r["tau"]) > 99 for r in rows)
    w1, w2 = results("world1"), results("world2", shift=200.0)
    res = w1 | w2 | reevaluated(w1, 3.0) | reevaluated(w2, 1.0)  # re-evaluated, World 1 is the worse
    md = ga_report.write(tmp_path, res, "").read_text()
    re_part = md[md.index("On the re-evaluated q"):]
    assert "**does not hold**: World 2 gives lower-quality solutions" in re_part


def test_partial_results_give_partial_findings(tmp_path):
    res = {k: v for k, v in results("world1").items() if "/5x8/" not in k and "/single-40/" not in k}
    md = ga_report.write(tmp_path, res, "").read_text()
    assert "only 2 of 3 pairs" in md
    assert "| 5x8 |" not in md


def _episode(done: bool, t: float, c: int) -> dict:
    return {"completed": done, "time_s": t if done else 1250.0, "collisions": c, "doors": 2 if done else 1,
            "t_i": t if done else 2000.0, "q": (t + 8 * c) / 2 if done else None,
            "switches": None, "failures": None, "group_resets": None}


def test_ais_and_gap_reports_from_known_episodes(tmp_path):
    from experiments import ais, gap

    res = {}
    for k in range(12):
        e = f"e{k:03d}"
        res[f"ais/world1/seeded-world1/{e}"] = _episode(True, 400.0 + k, 0) | {"digest": k}
        res[f"ais/world1/idiotypic-off-world1/{e}"] = _episode(True, 400.0 + k, 0) | {"digest": k}  # chose alike
        res[f"ais/world1/hand/{e}"] = _episode(k == 0, 700.0 + 10 * k, 2)
    md = ais.write_report(tmp_path, res, "", ["a note"]).read_text()
    assert "| seeded-world1 | 12 | 12 | 100.0 | 405.5 | 0.0 | 202.8 | 202.8 | - |" in md
    assert "- note: a note" in md
    rows = {(r["condition"], r["against"], r["measure"]): r for r in csv.DictReader((tmp_path / "ais-tests.csv").open())}
    done = rows["seeded-world1", "hand", "completed"]
    # paired: 11 episodes only the network completed, none only hand: exact McNemar p = 2 / 2^11; the family's
    # smallest p are time and q_all (every pair faster: 2 / 2^12), so Holm makes each of the four 5 x 2 / 2^12
    assert done["test"] == "McNemar exact" and done["note"] == "11 vs 0 discordant"
    assert float(done["p"]) == pytest.approx(2 / 2**11, rel=1e-5)  # the CSV keeps 6 digits
    assert float(done["p_holm"]) == pytest.approx(5 * 2 / 2**12, rel=1e-5)
    assert float(done["estimate"]) == pytest.approx(11 / 12) and done["verdict"] == "better"
    assert rows["seeded-world1", "hand", "q_all"]["verdict"] == "better"  # lower q_all in every episode
    assert rows["seeded-world1", "hand", "q"]["n"] == "1" and rows["seeded-world1", "hand", "q"]["verdict"] == "no difference shown"
    twin = rows["seeded-world1", "idiotypic-off-world1", "q_all"]
    assert twin["test"] == twin["verdict"] == "identical by construction" and twin["p"] == ""
    assert twin["note"] == "the same choices and outcome in all 12 paired episodes"
    assert ("seeded-world1", "unseeded", "q_all") not in rows
    assert "- seeded-world1 against hand: completed +91.7 [" in md and "better; q_all" in md
    assert "| seeded-world1 vs idiotypic-off-world1 | identical | identical |" in md
    assert "- seeded-world1 against idiotypic-off-world1: identical by construction (the same choices" in md
    # the network constants decide too: with b_idio = 0 the seeded network is RL only, whatever it chose
    res = {k: v | {"digest": 0} if "/seeded-" in k else v for k, v in res.items()}
    ais.write_report(tmp_path, res, "", [], config={"b_idio": 0.0})
    rows = {(r["condition"], r["against"], r["measure"]): r for r in csv.DictReader((tmp_path / "ais-tests.csv").open())}
    assert rows["seeded-world1", "idiotypic-off-world1", "time_s"]["note"].startswith("b_idio = 0")

    gres = {f"gap/world1/{lv}/hand/e{k:03d}": _episode(lv == "none" or k % 2 == 0, 500.0, 1)
            for lv in ("none", "lighting-0.6") for k in range(4)}
    gres |= {f"gap/world1/{lv}/seeded-world1/e{k:03d}": _episode(True, 300.0, 0) | {"digest": 7}
             for lv in ("none", "lighting-0.6") for k in range(4)}
    gmd = gap.write_report(tmp_path, gres, "", []).read_text()
    # none: q_all (500 + 8) / 2 = 254; lighting: half fail with t_i 2000 -> (254 * 2 + 1004 * 2) / 4 = 629
    assert "| lighting-0.6 | 4 | 50.0 | 875.0 | 1.0 | 254.0 | 629.0 | 375.0 |" in gmd
    tests = {(r["condition"], r["level"], r["measure"]): r for r in csv.DictReader((tmp_path / "gap-tests.csv").open())}
    lit = tests["hand", "lighting-0.6", "completed"]
    assert float(lit["estimate"]) == -0.5 and lit["note"] == "0 vs 2 discordant" and lit["verdict"] == "no difference shown"
    assert tests["seeded-world1", "lighting-0.6", "q_all"]["verdict"] == "identical by construction"
    assert ("hand", "none", "completed") not in tests


def test_seed_sources_from_the_command_line(tmp_path):
    from experiments.ais import seed_sources
    from seeds.errors import UserError
    from seeds.seedfile import EXAMPLE

    sources, notes = seed_sources([f"mine={EXAMPLE}"])
    assert sources == {"mine": EXAMPLE} and notes == []
    with pytest.raises(UserError, match="NAME=FILE"):
        seed_sources(["nofile"])
    bad = tmp_path / "bad.seed.json"
    bad.write_text("{}")
    with pytest.raises(UserError):
        seed_sources([f"bad={bad}"])


def test_generation_counts_are_traced_to_the_first_generation(tmp_path):
    res = results("world1")
    for k in range(4):  # the same random start in every run of a scheme; the multiple populations start farther
        res[f"ga/world1/single-25/r{k:02d}"]["history"][0]["t_n"] = 300.0
        res[f"ga/world1/5x5/r{k:02d}"]["history"][0]["t_n"] = 500.0 + k
        res[f"ga/world1/5x5/r{k:02d}"]["generations"] = 8
    md = ga_report.write(tmp_path, res, "header\n").read_text()
    line = next(x for x in md.splitlines() if x.startswith("- single-25 vs 5x5:"))
    # 5 x 25 x 500 simulated s in 5 generations against the same in 8; t_n of generation 0 as given
    assert line == ("- single-25 vs 5x5: 12.5 vs 7.8 simulated ks per generation; generation 0 t_n 300.0 vs "
                    "501.5 s; 5.0 vs 8.0 generations.")

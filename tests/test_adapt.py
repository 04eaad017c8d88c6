"""`seedtool experiment adapt` (experiments/adapt.py): sabotage, the report and its claim lines from
known results, and one small real run through the CLI with its picture and resume."""

from __future__ import annotations

import csv

import pytest

from ais_runtime.controllers import reference_seeds
from experiments import adapt
from seeds import seedfile
from seeds.antigens import Antigen
from seeds.behaviours import BehaviourType
from seedtool import experiment

needs_reference = pytest.mark.skipif(not reference_seeds("world1").is_file(), reason="no reference seeds")


@needs_reference
def test_sabotage_replaces_the_top_ranked_obstacle_antibody_and_keeps_the_rest():
    text = reference_seeds("world1").read_text()
    before = seedfile.loads(text.encode(), "json")
    after = seedfile.loads(adapt.sabotage(text).encode(), "json")  # still a valid seed file
    for a in Antigen:
        old, new = before.antibodies[a], after.antibodies[a]
        if a in adapt.SABOTAGED:
            top = 0  # the network's first choice by the default ranking (rank = "robot": the in-GA fittest robot)
            assert new[top].behaviour == adapt.saboteur(a) and new[top].L == old[top].L
            assert [x for k, x in enumerate(new) if k != top] == [x for k, x in enumerate(old) if k != top]
        else:
            assert new == old
    assert "sabotaged" in after.provenance.command
    right = adapt.saboteur(Antigen.NEAR_RIGHT)
    assert right.T is BehaviourType.FORWARD_TURN and right.D.value == "RIGHT"  # turns into the obstacle


@needs_reference
def test_the_looper_is_implanted_where_the_network_looks_first_under_its_config():
    text = reference_seeds("world1").read_text()
    before = seedfile.loads(text.encode(), "json").antibodies[Antigen.MARKER_UNSEEN]
    by_l = max(range(5), key=lambda k: (before[k].L, -k))
    for config, top in ((None, 0), ({"rank": "L"}, by_l)):  # the default ranks by robot (the first listed); by L
        after = seedfile.loads(adapt.implant(text, {Antigen.MARKER_UNSEEN: adapt.LOOPER}, config).encode(), "json")
        group = after.antibodies[Antigen.MARKER_UNSEEN]
        assert group[top].behaviour == adapt.LOOPER and group[top].L == before[top].L
        assert [x for k, x in enumerate(group) if k != top] == [x for k, x in enumerate(before) if k != top]
    assert by_l != 0  # the two rankings differ in this group, so the config decided
    loop = adapt.BY_NAME["loop-world2"]
    assert loop not in adapt.SITUATIONS and {"home-world1", "home-world2"} <= set(adapt.BY_NAME)  # probe only
    sources = {"world2": reference_seeds("world2")}
    found = adapt.units([loop], sources, 2, 0, variants=("none",))
    assert [u.key for u in found] == ["adapt/loop-world2/none/e000", "adapt/loop-world2/none/e001"]
    implanted = seedfile.loads(found[0].spec["seeds"].encode(), "json").antibodies[Antigen.MARKER_UNSEEN]
    assert adapt.LOOPER in [ab.behaviour for ab in implanted]
    direct = adapt.units([loop, adapt.BY_NAME["home-world1"]], {**sources, "world1": reference_seeds("world1")}, 3, 0,
                         variants=("none", "hand"), first_seed=6000)
    assert {u.spec["seed"] for u in direct} == {6000, 6001, 6002}  # episode k on seed 6000 + k in every environment
    assert len(direct) == 2 * 3 + 2 * 3  # two situations of the full network, the hand baseline in two worlds


def _run(completed=True, t=300.0, c=1, stalls=(), digest=1, switches=3, recruitments=0):
    return {"completed": completed, "time_s": t, "collisions": c, "doors": 2, "t_i": t if completed else 2000.0,
            "q": (t + 8 * c) / 2 if completed else None, "stalls": len(stalls), "stall_durations": list(stalls),
            "switches": switches, "recruitments": recruitments, "digest": digest}


def known_results() -> dict[str, dict]:
    """Two situations, 20 episodes each. In sabotage-world1 the full network always finishes and escapes
    fast, RL only never finishes and escapes slowly, the mimic lies between, frozen concentrations run
    exactly as the full network, and the hand-designed controller beats them all; in trap-world1-seeds
    RL only chooses and ends exactly as the full network."""
    out = {}
    for k in range(20):
        e = f"e{k:03d}"
        full = _run(t=300 + k, stalls=(2.0 + k / 10, 3.0), digest=100 + k)
        out[f"adapt/sabotage-world1/none/{e}"] = full
        out[f"adapt/sabotage-world1/frozen/{e}"] = full
        out[f"adapt/sabotage-world1/idiotypic-off/{e}"] = _run(completed=False, t=600 + k, stalls=(10.0 + k, 12.0),
                                                               digest=100 if k == 0 else k)
        out[f"adapt/sabotage-world1/mimic/{e}"] = _run(completed=k != 1, t=400 + k, stalls=(6.0,), digest=k)
        out[f"adapt/trap-world1-seeds/none/{e}"] = out[f"adapt/trap-world1-seeds/idiotypic-off/{e}"] = full
    env = adapt.BY_NAME["sabotage-world1"].env
    for k in range(20):
        out[f"adapt/env/{env}/hand/e{k:03d}"] = _run(t=250, c=0)  # better than the network here
        out[f"adapt/env/{env}/unseeded/e{k:03d}"] = _run(completed=False, t=1250, c=40)
    return out


def test_report_tables_paired_tests_and_claims_per_situation_from_known_results(tmp_path):
    sits = [adapt.BY_NAME["sabotage-world1"], adapt.BY_NAME["trap-world1-seeds"]]
    path = adapt.write_report(tmp_path, known_results(), sits, "header\n", [])
    md = path.read_text()
    assert "**Exploratory.**" in md
    rows = {(r["situation"], r["controller"]): r for r in csv.DictReader((tmp_path / "adapt-summary.csv").open())}
    full = rows["sabotage-world1", "none"]
    assert float(full["completed %"]) == 100 and float(full["escape mean"]) == pytest.approx(2.975)
    assert float(full["escape median"]) == pytest.approx(3.0) and float(full["stalls"]) == 2
    assert full["differ from RL"] == "19"  # digests equal in episode 0 only
    assert float(rows["sabotage-world1", "idiotypic-off"]["completed %"]) == 0
    assert ("trap-world1-seeds", "hand") not in rows  # baselines only where their environment ran
    assert float(rows["sabotage-world1", "hand"]["q_all"]) == 125
    tests = {(r["situation"], r["controller"], r["against"], r["measure"]): r
             for r in csv.DictReader((tmp_path / "adapt-tests.csv").open())}
    done = tests["sabotage-world1", "none", "idiotypic-off", "completed"]
    assert done["note"] == "20 vs 0 discordant" and float(done["p"]) == pytest.approx(2 / 2**20, rel=1e-5)
    assert done["verdict"] == "better" and float(done["low"]) > 0
    assert tests["sabotage-world1", "none", "idiotypic-off", "escape"]["verdict"] == "better"
    assert tests["sabotage-world1", "none", "hand", "q_all"]["verdict"] == "worse"
    # one Holm family per situation: the identical pair is not in it, so m = 6 pairs x 6 measures - 6 identical
    # - 2 escapes without stalls (hand, unseeded) = 28, and the smallest p (2 / 2^20, several) is multiplied by 28
    held = [float(r["p_holm"]) / float(r["p"]) for key, r in tests.items() if key[0] == "sabotage-world1" and r["p"]
            and float(r["p"]) == pytest.approx(2 / 2**20, rel=1e-5)]
    assert held and max(held) == pytest.approx(28, rel=1e-4)
    same = tests["sabotage-world1", "none", "frozen", "q_all"]
    assert same["verdict"] == "identical by construction" and same["note"].endswith("all 20 paired episodes")
    assert tests["trap-world1-seeds", "none", "idiotypic-off", "completed"]["verdict"] == "identical by construction"
    # the claims, situation by situation; no line pools situations
    assert "| sabotage-world1 | holds | holds | holds | holds | opposite |" in md
    assert "| trap-world1-seeds | identical | identical | - | - | - |" in md
    assert "- **Claim 1.** Failures" in md and "holds in 1 of 2 situations, the opposite shown in 0, no difference " \
        "shown in 0, identical by construction in 1." in md
    assert "holds in 0 of 1 situations, the opposite shown in 1" in md  # claim 5: hand is better
    # RL only fails every episode of sabotage-world1; the network's choices differ in 19
    assert "| sabotage-world1 | 19/20 | 3.0 | 0/0 | - |" in md and "| all |" not in md


@needs_reference
def test_adapt_runs_through_the_cli_draws_its_picture_and_resumes(tmp_path):
    out = tmp_path / "adapt"
    args = dict(repeats=1, situations="sabotage-world1", variants=None, seeds=None, config=None,
                picture="sabotage-world1", out=out, workers=1, seed=3, first_seed=None, backend="local",
                scheduler=None, quiet=True, engine="compiled")
    experiment.adapt(**args)
    results = sorted((out / "results").rglob("*.json"))
    assert len(results) == len(adapt.SEEDED) + len(adapt.BASELINES)
    md = (out / adapt.REPORT).read_text()
    assert "## sabotage-world1 (sabotaged seeds)" in md and "The literature's claims" in md
    assert "simulated s" in md and "real time" in md
    assert (out / adapt.PICTURE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = {f: f.stat().st_mtime_ns for f in results}
    experiment.adapt(**args)  # everything is stored: nothing runs again
    assert {f: f.stat().st_mtime_ns for f in results} == before
    with pytest.raises(Exception, match="unknown situation"):
        experiment.adapt(**(args | {"situations": "atlantis"}))

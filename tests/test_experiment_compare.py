"""experiments/compare.py: episodes paired by seed, pairs identical by construction (checked on real
episodes), one Holm family per table, the pre-registered comparisons' call."""

from __future__ import annotations

import pytest

from ais_runtime.controllers import AIS, reference_seeds
from experiments import compare, stats
from experiments.adapt import sabotage
from experiments.episodes import episode_spec, run_unit

needs_reference = pytest.mark.skipif(not reference_seeds("world1").is_file(), reason="no reference seeds")


def _run(seed, done=True, t=300.0, c=1, digest=None):
    return {"seed": seed, "completed": done, "time_s": t, "collisions": c, "t_i": t if done else 2000.0,
            "q": (t + 8 * c) / 2 if done else None, "stalls": 0, "stall_durations": [], "digest": digest}


def test_runs_pair_by_episode_and_a_pair_of_different_seeds_is_refused():
    results = {"x/a/e002": _run(12), "x/a/e000": _run(10), "x/a/e001": _run(11), "x/b/e000": _run(10, t=400.0),
               "x/b/e002": _run(12, t=500.0), "x/ab/e000": _run(99)}
    a, b = compare.episodes(results, "x/a/"), compare.episodes(results, "x/b/")
    assert [r["episode"] for r in a] == ["e000", "e001", "e002"] and len(b) == 2  # "x/ab/" is not under "x/a/"
    assert [(x["seed"], y["time_s"]) for x, y in compare.paired(a, b)] == [(10, 400.0), (12, 500.0)]  # e001 unpaired
    b[0]["seed"] = 13
    with pytest.raises(ValueError, match="seeds 10 and 13 differ"):
        compare.paired(a, b)


def test_the_configuration_decides_which_variants_coincide():
    assert all(compare.coincide(a, b) is None for a, b in
               (("none", "frozen"), ("none", "idiotypic-off"), ("mimic", "idiotypic-off"), ("frozen", "idiotypic-off")))
    assert compare.coincide("none", "frozen", {"rate": 0.0}).startswith("rate = 0")
    assert compare.coincide("none", "idiotypic-off", {"rate": 0.0}) is None
    assert compare.coincide("frozen", "idiotypic-off", {"b_idio": 0.0}).startswith("b_idio = 0")
    assert compare.coincide("mimic", "idiotypic-off", {"b_idio": 0.0}) is None
    both = compare.coincide("none", "mimic", {"b_idio": 0.0, "mimic_p": 0.0})
    assert "b_idio = 0" in both and "mimic_p = 0" in both
    assert compare.coincide("none", "unseeded", {"b_idio": 0.0}) is None and compare.coincide("hand", "hand") is None


@pytest.mark.slow
@needs_reference
def test_variants_said_to_coincide_run_identically_and_differ_under_the_defaults():
    """Real episodes: the sabotaged World 1 seeds in World 1. Each pair below chooses differently
    under the default constants on some episode seed of 1-8; on that seed the configuration that makes
    it coincide runs the two identically."""
    from sim.world import world_spec

    spec, _, _ = world_spec("world1")
    text = sabotage(reference_seeds("world1").read_text())
    runs = {}

    def run(ablation, seed, config=None):
        key = (ablation, seed, tuple(sorted((config or {}).items())))
        if key not in runs:
            runs[key] = run_unit(episode_spec(spec, AIS, seed, ablation=ablation, seeds=text, config=config,
                                              engine="compiled"))  # the network's choices: any engine will do
        return runs[key]

    for a, b, config in (("none", "frozen", {"rate": 0.0}), ("none", "idiotypic-off", {"b_idio": 0.0}),
                         ("frozen", "idiotypic-off", {"b_idio": 0.0}), ("mimic", "idiotypic-off", {"mimic_p": 0.0})):
        assert compare.coincide(a, b) is None
        seed = next((s for s in range(1, 9) if run(a, s)["digest"] != run(b, s)["digest"]), None)
        assert seed is not None, f"{a} and {b} chose alike on every seed"
        assert compare.coincide(a, b, config) and compare.same_runs([(run(a, seed, config), run(b, seed, config))])


def test_equal_choices_in_every_pair_make_a_pair_identical_and_untested():
    a = [_run(k, t=300.0 + k, digest=k) | {"episode": f"e{k:03d}"} for k in range(10)]
    twin = [dict(r) for r in a]
    out = compare.compare(a, twin, ("completed", "q_all"))
    assert {r.test for r in out.values()} == {stats.IDENTICAL} and out["q_all"].note.endswith("all 10 paired episodes")
    twin[3]["digest"] = -1  # one episode chose otherwise: tested
    assert compare.compare(a, twin, ("q_all",))["q_all"].test == stats.WILCOXON
    blind = [r | {"digest": None} for r in a]  # no digests recorded (hand): never identical from the data
    assert compare.compare(blind, [dict(r) for r in blind], ("q_all",))["q_all"].test == stats.WILCOXON


def test_primary_comparisons_are_one_holm_family():
    def runs(n_done, t, n=40):
        return [_run(k, done=k < n_done, t=t + k) | {"episode": f"e{k:03d}"} for k in range(n)]

    network = runs(38, 300.0)
    comparisons = {"network vs RL only, home": (network, runs(20, 350.0)),
                   "network vs best robot, home": (network, runs(36, 310.0))}
    family = compare.primary(comparisons)
    flat = [r for _, res in family for r in res.values()]
    assert [label for label, _ in family] == list(comparisons) and len(flat) == 4
    alone = [compare.compare(a, b, ("completed", "q_all"))[m] for a, b in comparisons.values() for m in ("completed", "q_all")]
    assert [r.p for r in flat] == [r.p for r in alone]
    assert [r.p_holm for r in flat] == pytest.approx(stats.holm_adjust([r.p for r in alone]))
    rl = dict(family)["network vs RL only, home"]
    assert rl["completed"].verdict(True) == "better" and rl["completed"].estimate == pytest.approx(18 / 40)
    best = dict(family)["network vs best robot, home"]["completed"]
    assert best.verdict(True) == "no difference shown" and best.note == "2 vs 0 discordant"
    assert compare.table(family).splitlines()[0] == "| pair | completed | q_all |"

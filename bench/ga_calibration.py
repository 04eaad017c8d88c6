"""Calibration figures of a world from a (small) GA experiment: the hand-designed controller's
completion and q beside section 6's, and the GA's generations, c_n and re-evaluated figures per scheme.
Prints one JSON object per experiment directory.

    seedtool experiment ga --world W.toml --scenarios 5x5 --repeats 3 --hand-runs 40 --reeval 10 --out runs/cal/W
    python bench/ga_calibration.py runs/cal/W [...]

docs/worlds.md's calibration table was made this way (its world files are in docs/results/calibration/).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def summary(out: Path) -> dict:
    import numpy as np

    from experiments.runner import Store
    from seeds.metrics import quality

    store = Store(out)
    ga, hand, re = store.scan("ga"), store.scan("hand"), store.scan("reeval")
    row: dict = {"out": str(out)}
    if hand:
        runs = list(hand.values())
        done = [r for r in runs if r["completed"]]
        row["hand"] = {"runs": len(runs), "completed_pct": round(100 * len(done) / len(runs), 1),
                       "q": round(float(np.mean([r["q"] for r in done])), 1) if done else None,
                       "c": round(float(np.mean([r["collisions"] for r in runs])), 1),
                       "q_all": round(float(np.mean([quality(r["t_i"], r["collisions"]) for r in runs])), 1)}
    schemes: dict = {}
    for key, r in sorted(ga.items()):
        world, scheme = key.split("/")[1:3]
        s = schemes.setdefault(scheme, {"generations": [], "stops": [], "q": [], "c_n": [], "re_q": [], "re_rate": [],
                                        "re_c": []})
        s["generations"].append(r["generations"])
        s["stops"].append(r["criterion"])
        s["q"].append(round(r["q"], 1))
        s["c_n"].append(round(r["c_n"], 1))
        e = re.get("reeval/" + key.removeprefix("ga/"))
        if e:
            s["re_q"].append(round(e["q"], 1))
            s["re_rate"].append(round(e["rate"], 1))
            s["re_c"].append(round(e["c"], 1))
    row["ga"] = schemes
    return row


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(json.dumps(summary(Path(arg))), flush=True)

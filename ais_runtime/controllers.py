"""The controllers that run on a robot, by name: the idiotypic network, its baselines on the same loop,
and the hand-designed controller (docs/runtime.md, *Controllers*). `seedtool run --ablation NAME` and
every experiment build their controllers here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ais_runtime.config import NetworkConfig

REFERENCE_SCHEME = "5x5"  # the shipped reference seeds: five populations of five (section 5.2, Table 6)
AIS = "ais"  # --controller: the idiotypic network or one of its variants
HAND = "hand"  # --controller: the hand-designed baseline (section 5.1)
CONTROLLERS = (AIS, HAND)


@dataclass(frozen=True)
class Variant:
    """One switch setting of ais_runtime.network.Network."""

    name: str
    what: str
    idiotypic: bool = True
    frozen: bool = False
    mimic: bool = False
    seeded: bool = True  # False: random antibodies drawn from the run's generator instead of a seed file


VARIANTS = {v.name: v for v in (
    Variant("none", "the full network: idiotypic round and concentrations (Whitbrook's S3)"),
    Variant("idiotypic-off", "RL only: select argmax P, concentrations fixed (S1; the paper's 'idiotypic "
            "mechanism turned off')", idiotypic=False, frozen=True),
    Variant("frozen", "idiotypic round with the concentrations fixed at c0 (S2)", frozen=True),
    Variant("mimic", "RL only, plus the next-ranked antibody with probability mimic_p while stalled "
            "(Whitbrook et al. 2010, the probabilistic mimic)", idiotypic=False, frozen=True, mimic=True),
    Variant("unseeded", "the full network on random antibodies with L = 0 (STL only)", seeded=False),
)}


def variant(name: str) -> Variant:
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown ablation {name!r}; known: {', '.join(VARIANTS)}") from None


def make_network(name: str, antibodies: Sequence | None, rng: np.random.Generator,
                 config: NetworkConfig | None = None):
    """The network of variant `name` over the seed file's antibodies (None for an unseeded variant)."""
    from ais_runtime.network import Network, random_antibodies

    v = variant(name)
    if not v.seeded:
        if antibodies is not None:
            raise ValueError(f"--ablation {name} draws random antibodies; it takes no seeds")
        antibodies = random_antibodies(rng)
    elif antibodies is None:
        raise ValueError(f"--ablation {name} needs seeds")
    return Network(antibodies, rng, config, idiotypic=v.idiotypic, frozen=v.frozen, mimic=v.mimic)


def make_controller(kind: str, ablation: str, antibodies: Sequence | None, rng: np.random.Generator,
                    config: NetworkConfig | None = None):
    """A seeds.loop.Controller: the hand-designed one, or the network of the given variant."""
    if kind == HAND:
        from ais_runtime.hand import HandController

        return HandController(rng)
    if kind != AIS:
        raise ValueError(f"unknown controller {kind!r}; known: {', '.join(CONTROLLERS)}")
    return make_network(ablation, antibodies, rng, config)


def reference_seeds(world: str) -> Path:
    """The shipped reference seed file of a world, seeds/reference/<world>-5x5.seed.json (may be absent)."""
    from seeds.seedfile import EXAMPLE

    return EXAMPLE.parent / "reference" / f"{world}-{REFERENCE_SCHEME}.seed.json"

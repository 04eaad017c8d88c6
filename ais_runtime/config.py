"""The idiotypic network's constants: one frozen dataclass, every field documented, loadable from TOML.

Where a value comes from: [C] the seed paper, [R] recalled from the Whitbrook/Farmer/Ishiguro
literature (research/idiotypic.md; its method sections could not be re-read), [I] our choice, with
the reason. docs/runtime.md gives the equations these constants enter.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from seeds.errors import UserError
from seeds.files import FileRefused, load_toml
from seeds.reinforcement import REPLACE_BELOW, STALL_S


MAX_BYTES = 64 * 1024  # our choice: a network config above this is refused unread (every constant fits in 1 KiB)


@dataclass(frozen=True, slots=True)
class NetworkConfig:
    # Paratope matrix P (antibody x antigen strength of match).
    p_min: float = 0.0  # [R] P is kept in [p_min, p_max]; a failed antibody is set to p_min
    p_max: float = 1.0  # [R]
    p_init_lo: float = 0.5  # [I] P of the group's lowest-L seed (P follows L's rank); the L -> P map was not retrieved
    p_init_hi: float = 1.0  # [I] P of the group's highest-L seed (all L equal -> the midpoint)
    eta: float = 0.1  # [I] RL step: P += eta * r / MAX_SCORE, so a full Table 4 score moves P by eta
    # Concentration dynamics (Farmer et al. 1986, one forward-Euler step per control period).
    c0: float = 1.0  # [I] initial concentration of every antibody
    c_min: float = 0.01  # [I] floor: Farmer's growth is multiplicative in c, so c = 0 could never recover
    c_max: float = 10.0  # [I] carrying capacity of the logistic growth term, and a hard cap
    rate: float = 0.2  # [I] Farmer's c: production per unit of net stimulation per step
    k1: float = 1.0  # [I] Farmer's k1, suppression weight; 1 makes D_i the concentration-weighted P difference
    k2: float = 0.1  # [I] Farmer's k2, death per step; k2 / rate = 0.5 is the strength below which c dies out
    k2_absent: float = 0.0  # [I] death per step of antibodies whose antigen is absent; 0 keeps what a group learned
    b_idio: float = 1.0  # [I] weight of the idiotypic difference D in the strength S = P + b_idio * D
    # Replacement (section 4.2 rules, reused in the short-term phase).
    replace_below: float = float(REPLACE_BELOW)  # [C for the GA phase] an antibody whose L falls below fails
    stall_s: float = STALL_S  # [C for the GA phase] the acting antibody fails when the antigen is unchanged this long
    inherit_l: bool = True  # [I] the runtime L starts at the seed's L (False: at 0, like a new GA behaviour)

    def check(self, where: str = "config") -> NetworkConfig:
        """self, or UserError naming the first constant that is out of range."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "float" and not math.isfinite(value):
                raise UserError(f"{where}: {f.name} = {value} is not a finite number")
        rules = (
            (self.p_min < self.p_max, "p_min must be below p_max"),
            (self.p_min <= self.p_init_lo <= self.p_init_hi <= self.p_max,
             "need p_min <= p_init_lo <= p_init_hi <= p_max"),
            (self.eta >= 0, "eta must be >= 0"),
            (0 < self.c_min <= self.c0 <= self.c_max, "need 0 < c_min <= c0 <= c_max"),
            (self.rate >= 0, "rate must be >= 0"),
            (self.k1 >= 0, "k1 must be >= 0"),
            (0 <= self.k2 < 1, "k2 must be in [0, 1)"),
            (0 <= self.k2_absent < 1, "k2_absent must be in [0, 1)"),
            (self.b_idio >= 0, "b_idio must be >= 0"),
            (self.stall_s > 0, "stall_s must be > 0"),
        )
        for ok, message in rules:
            if not ok:
                raise UserError(f"{where}: {message}")
        return self

    def to_dict(self) -> dict:
        return asdict(self)


def load_config(path: str | Path | None) -> NetworkConfig:
    """The defaults overridden by the top-level keys of a TOML file; UserError names any bad key or value."""
    if path is None:
        return NetworkConfig()
    path = Path(path)
    try:
        data = load_toml(path, MAX_BYTES)  # the shared safe reader: no FIFO, directory, huge file, deep nesting
    except FileRefused as err:
        raise UserError(f"--config {err}") from None
    return config_from_dict(data, where=str(path))


def config_from_dict(data: dict, where: str = "config") -> NetworkConfig:
    known = {f.name: f.type for f in fields(NetworkConfig)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise UserError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(known)}")
    values = {}
    for key, value in data.items():
        if known[key] == "bool":
            if not isinstance(value, bool):
                raise UserError(f"{where}: {key} = {value!r} is not true or false")
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"{where}: {key} = {value!r} is not a number")
        else:
            value = float(value)
        values[key] = value
    return replace(NetworkConfig(), **values).check(where)

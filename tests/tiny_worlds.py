"""Tiny test worlds shared by the GA and experiment tests: one 0.6 m x 0.3 m room."""

SEALED = """
name = "sealed"
description = "test world: one small room; the finish line is outside it, so every run lasts 1250 s"
start = [0.1, 0.15, 0.0]
[[rooms]]
area = [0.0, 0.0, 0.6, 0.3]
[[walls]]
from = [0.0, 0.0]
to = [0.6, 0.0]
[[walls]]
from = [0.6, 0.0]
to = [0.6, 0.3]
[[walls]]
from = [0.6, 0.3]
to = [0.0, 0.3]
[[walls]]
from = [0.0, 0.3]
to = [0.0, 0.0]
[[markers]]
from = [0.588, 0.1]
to = [0.588, 0.2]
[finish]
from = [0.9, 0.0]
to = [0.9, 0.3]
"""


def reachable(name: str = "sealed", finish_x: float = 0.4) -> str:
    """The same room with the finish line inside it at x = finish_x (short runs), named `name`."""
    return (SEALED.replace("[0.9, 0.0]", f"[{finish_x}, 0.0]").replace("[0.9, 0.3]", f"[{finish_x}, 0.3]")
            .replace('name = "sealed"', f'name = "{name}"'))

"""Hostile variants of a valid document for the hardening and fuzz tests, all drawn from a seeded
numpy Generator: absurd values in place of a leaf, wrong shapes, deep nesting, huge integers, missing
and unknown keys, and byte-level damage (flips, cuts, splices). `dump_toml` writes a parsed TOML
document back (inline tables throughout), so a structural mutation of a world or config is a file."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

# Values no field of ours accepts or that sit at an extreme: each fuzz case draws among them.
ABSURD: tuple[Any, ...] = (
    1e300, -1e300, 1e308, -1e-300, 5e-324, 0, 0.0, -1, 1e6, -1e6, 2**63 - 1, -2**63, 2**63, 2**64 + 1,
    10**400, float("nan"), float("inf"), float("-inf"), True, "", "x" * 5000, "\u0000\u202e", [], [[]],
    {}, {"a": 1}, [1e300] * 3, [0] * 4000,
)


def leaves(doc: Any, path: tuple = ()) -> Iterator[tuple]:
    """The path of every scalar and every container in doc (containers included, so whole tables
    and arrays get replaced too)."""
    yield path
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from leaves(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from leaves(v, (*path, i))


def replaced(doc: Any, path: tuple, value: Any) -> Any:
    """A copy of doc with the value at path replaced (path () replaces the whole document)."""
    if not path:
        return value
    out = copy.deepcopy(doc)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


def removed(doc: Any, path: tuple) -> Any:
    out = copy.deepcopy(doc)
    node = out
    for k in path[:-1]:
        node = node[k]
    del node[path[-1]]
    return out


def nested(depth: int, kind: str = "array", inner: Any = 1) -> Any:
    value = inner
    for _ in range(depth):
        value = [value] if kind == "array" else {"a": value}
    return value


def structural(rng: np.random.Generator, doc: Any) -> Any:
    """One structural mutation of doc: a leaf (or a whole table or array) replaced by an absurd value,
    deep nesting or a huge count of copies, a key removed, or an unknown key added."""
    paths = list(leaves(doc))
    path = paths[int(rng.integers(len(paths)))]
    roll = rng.random()
    if roll < 0.6:
        return replaced(doc, path, copy.deepcopy(ABSURD[int(rng.integers(len(ABSURD)))]))
    if roll < 0.7:
        # deeper than any document of ours nests; far deeper nesting comes as bytes (`damaged`)
        return replaced(doc, path, nested(int(rng.integers(20, 300)), "array" if rng.random() < 0.5 else "table"))
    if roll < 0.8 and path:
        return removed(doc, path)
    if roll < 0.9:
        node = doc
        for k in path:
            node = node[k]
        if isinstance(node, list) and node:
            return replaced(doc, path, node * int(rng.integers(50, 2000)))
    target = replaced(doc, (), copy.deepcopy(doc))
    if isinstance(target, dict):
        target["x" * int(rng.integers(1, 200))] = 1
    return target


def damaged(rng: np.random.Generator, data: bytes) -> bytes:
    """Byte-level damage: flipped bytes, a cut, a repeated or deleted slice, or bytes spliced in."""
    b = bytearray(data)
    roll = rng.random()
    if roll < 0.3:
        for i in rng.integers(0, len(b), size=int(rng.integers(1, 8))):
            b[i] = int(rng.integers(0, 256))
        return bytes(b)
    if roll < 0.5:
        return bytes(b[: int(rng.integers(0, len(b)))])
    i, j = sorted(int(x) for x in rng.integers(0, len(b), size=2))
    if roll < 0.7:
        return bytes(b[:j] + b[i:j] * int(rng.integers(2, 50)) + b[j:])
    if roll < 0.8:
        return bytes(b[:i] + b[j:])
    splice = [b"[" * 5000, b"{a=" * 3000, b"9" * 5000, b"\xff\xfe", b"\x00", b'"', b"nan", b"1e999", b"]]]"]
    return bytes(b[:i] + splice[int(rng.integers(len(splice)))] + b[i:])


# --- TOML out ----------------------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON's escapes are TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(e)}" for k, e in v.items()) + "}"
    raise TypeError(type(v))


def dump_toml(doc: Any) -> str:
    """A TOML document for doc, one `key = value` line per top-level key (tables inline); a doc that is
    not a table (a TOML file always is) becomes the table {"value": doc}."""
    if not isinstance(doc, dict):
        doc = {"value": doc}
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in doc.items())

"""What the docs promise of the repository itself: every research note they and the code cite is shipped,
and the README's tour writes nothing into the repository's own files."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("seeds", "sim", "ga", "ais_runtime", "bridge", "experiments", "gymenv", "seedtool", "bench", "docs",
           "research", "tests")
OUTPUT_OPTIONS = ("-o", "--output", "--out", "--video", "--png")


def _texts() -> dict[Path, str]:
    files = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    files += [p for package in SHIPPED[:9] for p in (ROOT / package).rglob("*.py")]
    return {p: p.read_text() for p in files}


def test_every_research_note_cited_is_shipped():
    """The docs cited research/epuck.md and research/idiotypic.md, which were not in the repository."""
    cited = {(name, path.relative_to(ROOT)) for path, text in _texts().items()
             for name in re.findall(r"research/([a-z]+)\.md", text)}
    assert {name for name, _ in cited} >= {"epuck", "idiotypic"}
    missing = sorted((str(where), name) for name, where in cited if not (ROOT / "research" / f"{name}.md").is_file())
    assert missing == []


def tour() -> list[list[str]]:
    """The README tour's commands, each split as a shell would (comments dropped)."""
    block = (ROOT / "README.md").read_text().split("## A tour", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    return [shlex.split(line, comments=True) for line in block.splitlines() if line.strip()]


def test_the_tour_writes_into_no_file_of_the_repository():
    """The tour's `--video docs/results/...` lines wrote over the shipped films."""
    outputs = [(args[k + 1], " ".join(args)) for args in tour() for k, a in enumerate(args[:-1]) if a in OUTPUT_OPTIONS]
    assert len(outputs) >= 6
    inside = [(path, line) for path, line in outputs if Path(path).parts[0] in SHIPPED or (ROOT / path).is_file()
              and not Path(path).parts[0] == "runs"]
    assert inside == []

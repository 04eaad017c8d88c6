"""What a GA run shows while it runs: one line per generation and one for the final re-evaluation; with a
terminal, rich styling and a progress bar (elapsed, remaining) over the evaluations.

The ETA of a generation line is a bound: the generations left up to the cap (the criterion usually stops
the run sooner) at the recent generations' pace (the first generation, which starts the workers,
counts only until others are timed), plus the re-evaluation of the final five at the last generation's
pace a robot."""

from __future__ import annotations

import numpy as np


class Display:
    """One line per generation; with a terminal, rich styling and a progress bar over the evaluations."""

    def __init__(self, total: int, enabled: bool = True, reeval_episodes: int = 0) -> None:
        from rich.console import Console

        self.console = Console(stderr=False)
        self.rich = enabled and self.console.is_terminal
        self.enabled = enabled
        self.total = total
        self.reeval_episodes = reeval_episodes
        self.walls: list[float] = []
        self.episode_walls: list[float] = []  # wall seconds per episode, each generation
        self._progress = None

    def start(self, n: int | str, tasks: int) -> None:
        """A progress bar over `tasks` evaluations of generation n (or of what n names)."""
        if self.rich:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)

            what = f"generation {n}" if isinstance(n, int) else n
            self._progress = Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                                      TimeRemainingColumn(), console=self.console, transient=True)
            self._progress.start()
            self._task = self._progress.add_task("evaluating", total=tasks)

    def advance(self, _i: int) -> None:
        if self._progress is not None:
            self._progress.advance(self._task)

    def stop(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def _pace(self, values: list[float]) -> float:
        """The recent pace: the mean of the last five, past the first once there are others."""
        return float(np.mean((values[1:] if len(values) > 1 else values)[-5:]))

    def reeval_s(self) -> float:
        """The re-evaluation's expected wall time at the last generation's pace a robot (the five come from
        it, and their episodes end sooner than a young generation's)."""
        return self.reeval_episodes * self.episode_walls[-1] if self.episode_walls else 0.0

    def generation(self, record: dict, wall: float, sim_s: float, episodes: int = 1) -> None:
        self.stop()
        self.walls.append(wall)
        self.episode_walls.append(wall / max(episodes, 1))
        if not self.enabled:
            return
        left = self.total - record["generation"] - 1
        reeval = f" + re-evaluation ~{_duration(self.reeval_s())}" if self.reeval_episodes else ""
        eta = (f"~{_duration(self.reeval_s())} (re-evaluation)" if self.reeval_episodes else "-") \
            if record["criterion"] is not None else \
            f"<={_duration(left * self._pace(self.walls) + self.reeval_s())} ({left} generation{'' if left == 1 else 's'} " \
            f"to the cap{reeval})"
        met = f"criterion {record['criterion']} met" if record["criterion"] is not None else \
            f"closest {record['closest']} ({record['closest_note']})"
        line = (f"gen {record['generation']:>2}  t_n {record['t_n']:7.1f}  c_n {record['c_n']:5.1f}  "
                f"f_n {record['f_n']:7.1f}  {met}  speed {sim_s / max(wall, 1e-9):,.0f}x  "
                f"{_duration(wall)}/gen  ETA {eta}")
        if self.rich:
            self.console.print(line, highlight=False, soft_wrap=True,
                               style="bold green" if record["criterion"] else None)
        else:
            print(line, flush=True)

    def reevaluating(self, episodes: int, tasks: int) -> None:
        self.note(f"re-evaluating the final five on {episodes} fresh episodes each ({tasks} episodes, about "
                  f"{_duration(self.reeval_s())})")
        self.start("re-evaluation", tasks)

    def reevaluated(self, wall: float, sim_s: float) -> None:
        self.note(f"re-evaluated in {_duration(wall)}  speed {sim_s / max(wall, 1e-9):,.0f}x")

    def note(self, text: str) -> None:
        if self.enabled:
            self.stop()
            if self.rich:
                self.console.print(text, highlight=False, soft_wrap=True)
            else:
                print(text, flush=True)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"

"""Progress of a command that trains networks one after another (`bench run`, `bench train seeds=[...]`).

The command announces its plan (`CommandProgress`), enters each run (`CommandProgress.run`), and every
training reports its step through `step_hook` (`methods.networks.train_network`'s ``on_step``). Each report is
one line with the step, the training's pace, what is left of this training and at most what is left of the
command: the runs after this one are counted as trainings of the same length, though a finished run with the
same key is reused in seconds.

    [bench run] mvt seed 1: step 300/1500, 1.84 s/step; this training ~37 min more, the command at most
    ~1 h 52 min (3 runs after this one)

(one line when printed).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

__all__ = ["CommandProgress", "step_hook", "format_duration"]

_CURRENT: list[CommandProgress] = []  # the command in progress (innermost last); empty outside one


def format_duration(seconds: float) -> str:
    """``45 s``, ``12 min``, ``2 h 05 min``."""
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes = round(seconds / 60)
    return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60:02d} min"


class CommandProgress:
    """The plan of one command: how many runs, which one is training, how long finished trainings took.

    Args:
        prefix: the command's tag in its lines, e.g. ``[bench run]``.
        n_runs: runs the command plans (trained or reused).
        write: where lines go (``print`` with flush by default; tests pass a list's append).
    """

    def __init__(self, prefix: str, n_runs: int, write: Callable[[str], None] | None = None):
        self.prefix, self.n_runs = prefix, int(n_runs)
        self.write = write or (lambda line: print(line, flush=True))
        self.index, self.label = 0, ""
        self.trained: list[float] = []  # seconds of each finished training

    @contextlib.contextmanager
    def run(self, index: int, label: str) -> Iterator[None]:
        """Run ``index`` (1-based) of the plan is under way; its trainings report through `step_hook`."""
        self.index, self.label = int(index), label
        _CURRENT.append(self)
        try:
            yield
        finally:
            _CURRENT.remove(self)

    def step(self, step: int, total: int, seconds: float) -> None:
        """One training's report: ``step`` of ``total`` after ``seconds``."""
        if step <= 0:
            return
        pace = seconds / step
        left = pace * (total - step)
        after = max(0, self.n_runs - self.index)
        each = sum(self.trained) / len(self.trained) if self.trained else pace * total
        line = f"{self.prefix} {self.label}: step {step}/{total}, {pace:.2f} s/step"
        line += f"; this training ~{format_duration(left)} more"
        if after:
            runs = f"{after} run{'s' if after > 1 else ''} after this one"
            line += f", the command at most ~{format_duration(left + after * each)} ({runs})"
        self.write(line)
        if step >= total:
            self.trained.append(seconds)


def step_hook() -> Callable[[int, int, float], None]:
    """The ``on_step`` of the training under way: the current command's `CommandProgress.step`, else one
    that prints the step and this training's own ETA (a training outside a planned command)."""
    if _CURRENT:
        return _CURRENT[-1].step
    return _alone.step


_alone = CommandProgress("[bench]", 0)
_alone.label = "training"

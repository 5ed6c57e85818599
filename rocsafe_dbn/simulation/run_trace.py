"""Run 0 of block 0, step by step: what a replay of one search needs (the app's belief map).

Both loops record it when asked (``run_block(..., first_run_trace=True)``): the vectorised
loop with :class:`RunTraceRecorder`, the compiled kernel with the same rule restated in numba
(:mod:`~rocsafe_dbn.simulation.kernels.trace`); the tests prove the two equal. So a replay is
the experiment's own run 0, not a second simulation of it.

Agent 0's belief is kept at a bounded number of steps (``frames``): every ``stride``-th step
from step 1, the stride doubling (and every other kept frame dropped) whenever ``frames``
are held, and the last step always; so a long run never holds more than ``frames`` beliefs.
Cells and readings are kept for every step (``A`` numbers a step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Beliefs of run 0 kept at most (the app's replay frames).
TRACE_FRAMES = 300


@dataclass(frozen=True, eq=False)
class RunTrace:
    """Run 0 of a block until its agent 0 stopped (or ``max_steps``).

    Attributes
    ----------
    steps:
        ``(F,)`` the steps whose belief is kept, increasing, the last one the run's last.
    beliefs:
        ``(F, n+1)`` agent 0's belief after each kept step (after its readings, tests and the
        exchange of that step), last entry ``absent``.
    cells:
        ``(T, A)`` every agent's cell at steps ``1 .. T`` (``T = steps[-1]``).
    readings:
        ``(T, A)`` int8: each agent's reading at that step, 1 or 0; -1 where it took none
        (it had stopped) or where it was not recorded (a trace made by an observer).
    belief_max:
        The largest cell belief of agent 0 over every step, kept or not.
    """

    steps: np.ndarray
    beliefs: np.ndarray
    cells: np.ndarray
    readings: np.ndarray
    belief_max: float

    def kept_cells(self) -> np.ndarray:
        """``(F, A)`` every agent's cell at each kept step."""
        return self.cells[self.steps - 1]


class RunTraceRecorder:
    """Builds a :class:`RunTrace` one step at a time (the thinning rule of the module).

    Call :meth:`record` after every step until :attr:`stopped`; then :meth:`result`.
    """

    def __init__(self, frames: int = TRACE_FRAMES) -> None:
        if frames < 2:
            raise ValueError(f"a run trace keeps at least 2 frames, got {frames}")
        self.frames = frames
        self.steps: list[int] = []
        self.beliefs: list[np.ndarray] = []
        self.cells: list[np.ndarray] = []
        self.readings: list[np.ndarray] = []
        self.stride = 1
        self.last: tuple[int, np.ndarray] | None = None
        self.belief_max = 0.0
        self.stopped = False

    def record(self, step: int, belief: np.ndarray, cells: np.ndarray,
               readings: np.ndarray | None, searching: bool) -> None:
        """Step ``step``'s belief ``(n+1,)`` of agent 0, every agent's cell ``(A,)`` and
        reading (``(A,)``, -1 for none; None: not known); ``searching``: agent 0 goes on."""
        if self.stopped:
            return
        belief = np.array(belief, dtype=float)
        self.last = (step, belief)
        self.belief_max = max(self.belief_max, float(belief[:-1].max()))  # kept frame or not
        self.cells.append(np.array(cells, dtype=np.int64))
        self.readings.append(np.full(len(cells), -1, dtype=np.int8) if readings is None
                             else np.array(readings, dtype=np.int8))
        if (step - 1) % self.stride == 0:
            self.steps.append(step)
            self.beliefs.append(belief)
            if len(self.beliefs) >= self.frames:
                self.steps, self.beliefs = self.steps[::2], self.beliefs[::2]
                self.stride *= 2
        if not searching:
            self.stopped = True

    def result(self) -> RunTrace:
        """The trace so far (the last step included whether or not it was kept)."""
        steps, beliefs = list(self.steps), list(self.beliefs)
        if self.last is not None and (not steps or steps[-1] != self.last[0]):
            steps.append(self.last[0])
            beliefs.append(self.last[1])
        width = len(self.cells[0]) if self.cells else 0
        return RunTrace(
            steps=np.array(steps, dtype=np.int64),
            beliefs=np.array(beliefs, dtype=float).reshape(len(beliefs), -1),
            cells=np.array(self.cells, dtype=np.int64).reshape(len(self.cells), width),
            readings=np.array(self.readings, dtype=np.int8).reshape(len(self.readings), width),
            belief_max=self.belief_max)

"""Run 0's trace on the compiled kernel: :class:`~rocsafe_dbn.simulation.run_trace.RunTrace`
recorded as the vectorised loop's :class:`~rocsafe_dbn.simulation.run_trace.RunTraceRecorder`
records it, in the kernel's State (fields ``run0_*``, empty when not recording).

:func:`record_run_zero` is called by :func:`~rocsafe_dbn.simulation.kernels.loop.advance` at
the end of each step (after the exchange), while agent 0 of run 0 searches: O(n) a step for
one run, nothing for the others.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rocsafe_dbn.simulation.run_trace import TRACE_FRAMES, RunTrace

# run0_status entries: frames kept, stride, last step recorded, agent 0 stopped (0/1).
KEPT, STRIDE, LAST, STOPPED = range(4)


def with_run_zero_trace(state, frames: int = TRACE_FRAMES):
    """``state`` with room to record run 0's trace (at most ``frames`` beliefs)."""
    if frames < 2:
        raise ValueError(f"a run trace keeps at least 2 frames, got {frames}")
    A = state.positions.shape[1]
    width = state.w.shape[1]
    return state._replace(
        run0_cells=np.full((64, A), -1, dtype=np.int64),
        run0_readings=np.full((64, A), -1, dtype=np.int8),
        run0_frames=np.zeros((frames, width)), run0_frame_steps=np.zeros(frames, dtype=np.int64),
        run0_last=np.zeros(width), run0_status=np.array([0, 1, 0, 0], dtype=np.int64),
        run0_max=np.zeros(1))


def run_zero_trace(state) -> RunTrace | None:
    """The trace the kernel recorded (None if it was not asked to)."""
    if state.run0_frames.shape[0] == 0:
        return None
    kept, last = int(state.run0_status[KEPT]), int(state.run0_status[LAST])
    steps = state.run0_frame_steps[:kept].copy()
    beliefs = state.run0_frames[:kept].copy()
    if last > 0 and (kept == 0 or steps[-1] != last):
        steps = np.append(steps, last)
        beliefs = np.vstack([beliefs, state.run0_last[None, :]])
    return RunTrace(steps=steps, beliefs=beliefs, cells=state.run0_cells[:last].copy(),
                    readings=state.run0_readings[:last].copy(),
                    belief_max=float(state.run0_max[0]))


@njit(cache=True, error_model="numpy")
def record_run_zero(S, step):
    """Run 0's step ``step``: cells, readings, agent 0's belief (thinned), its largest cell."""
    status, frames, frame_steps, last = S.run0_status, S.run0_frames, S.run0_frame_steps, S.run0_last
    if status[STOPPED] == 1 or S.clock[1] == 0 or S.active[0] != 0:
        return
    w, total = S.w, S.total
    n = w.shape[1] - 1
    A = S.positions.shape[1]
    for a in range(A):
        S.run0_cells[step - 1, a] = S.positions[0, a]
        # Run 0 is the first run still searching (the list stays in run order): values[0].
        took = S.agent_active[0, a] or S.agent_ttd[0, a] >= step
        S.run0_readings[step - 1, a] = (1 if S.values[0, a] else 0) if took else -1
    norm = total[0] + w[0, n]  # the kernel's rows are linear (loop.py)
    top = 0.0
    for c in range(n + 1):
        last[c] = w[0, c] / norm
        if c < n:
            top = max(top, last[c])
    S.run0_max[0] = max(S.run0_max[0], top)
    status[LAST] = step
    if (step - 1) % status[STRIDE] == 0:
        kept = status[KEPT]
        for c in range(n + 1):
            frames[kept, c] = last[c]
        frame_steps[kept] = step
        kept += 1
        if kept >= frames.shape[0]:  # every other frame dropped, the stride doubled
            half = (kept + 1) // 2
            for k in range(half):
                frame_steps[k] = frame_steps[2 * k]
                for c in range(n + 1):
                    frames[k, c] = frames[2 * k, c]
            kept = half
            status[STRIDE] *= 2
        status[KEPT] = kept
    if not S.agent_active[0, 0]:
        status[STOPPED] = 1

"""Per-run records of an experiment, their summary (SPEC section 9) and the on-disk store."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rocsafe_dbn.simulation.engine import BlockResult

PER_RUN_FIELDS = ("ttd", "found", "n_found", "correct", "targets", "distance", "agent_ttd", "agent_found",
                  "agent_n_found", "truncated", "readings")


@dataclass(frozen=True)
class Records:
    """All runs of one team: the per-run arrays of :class:`BlockResult`, concatenated in block
    order, plus block 0's traces and snapshots (for the plots)."""

    label: str
    arrays: dict[str, np.ndarray]
    trace: np.ndarray
    snapshots: np.ndarray

    @classmethod
    def from_blocks(cls, label: str, blocks: Iterable[BlockResult]) -> Records:
        blocks = sorted(blocks, key=lambda b: b.block)
        arrays = {f: np.concatenate([getattr(b, f) for b in blocks]) for f in PER_RUN_FIELDS}
        first = blocks[0]
        return cls(label, arrays, first.trace, first.snapshots)

    @property
    def runs(self) -> int:
        return len(self.arrays["ttd"])


@dataclass(frozen=True)
class Summary:
    """What SPEC section 9 reports per configuration and strategy.

    ``false_negative_rate``: of the runs with a target, those that returned no cell (concluded
    ``absent``) (NaN when no run has a target). ``wrong_location_rate``:
    runs that returned at least one cell holding no target (with no target present, the
    false-alarm rate). ``decision_matrix[i, j]``: proportion of runs that returned
    ``i`` cells of which ``j`` hold a target (rows 0..K, columns 0..K; it sums to 1).
    ``disagreement_rate``: runs whose agents did not all return the same cells.
    """

    strategy: str
    runs: int
    mean_ttd: float
    sd_ttd: float
    false_negative_rate: float
    wrong_location_rate: float
    mean_distance: float
    undecided_rate: float
    disagreement_rate: float
    decision_matrix: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy, "runs": self.runs, "mean_ttd": self.mean_ttd,
            "sd_ttd": self.sd_ttd, "false_negative_rate": self.false_negative_rate,
            "wrong_location_rate": self.wrong_location_rate, "mean_distance": self.mean_distance,
            "undecided_rate": self.undecided_rate, "disagreement_rate": self.disagreement_rate,
            "decision_matrix": self.decision_matrix.tolist(),
        }


def summarise(records: Records, max_targets: int) -> Summary:
    """The SPEC section 9 summary of one team's runs (``max_targets``: the decision matrix's K)."""
    a = records.arrays
    ttd = a["ttd"].astype(float)
    n_found = a["n_found"]
    correct = a["correct"].sum(axis=1)
    size = max_targets + 1
    matrix = np.zeros((size, size))
    np.add.at(matrix, (np.minimum(n_found, max_targets), np.minimum(correct, max_targets)), 1.0)
    agent_sets = np.sort(a["agent_found"], axis=2)
    disagree = (agent_sets != agent_sets[:, :1]).any(axis=(1, 2))
    runs = records.runs
    present = (a["targets"] >= 0).any(axis=1)  # runs with a target
    return Summary(
        strategy=records.label,
        runs=runs,
        mean_ttd=float(ttd.mean()),
        sd_ttd=float(ttd.std(ddof=1)) if runs > 1 else float("nan"),
        false_negative_rate=(float(((n_found == 0) & ~a["truncated"])[present].mean())
                             if present.any() else float("nan")),
        wrong_location_rate=float((n_found > correct).mean()),
        mean_distance=float(a["distance"].mean()),
        undecided_rate=float(a["truncated"].mean()),
        disagreement_rate=float(disagree.mean()),
        decision_matrix=matrix / runs,
    )


class ResultStore:
    """Blocks on disk: ``root/<config fingerprint>/<team>/block_<index>_<runs>.npz``.

    Every block is written to a temporary file and renamed, so an interrupted experiment
    leaves only whole blocks, and a rerun loads them instead of simulating them again.
    """

    def __init__(self, root: str | Path, fingerprint: str, config: dict[str, Any]) -> None:
        self.directory = Path(root) / fingerprint
        self.directory.mkdir(parents=True, exist_ok=True)
        config_file = self.directory / "config.json"
        if not config_file.exists():
            _atomic_write(config_file, json.dumps(config, indent=2, default=str).encode())

    def path(self, label: str, block: int, runs: int) -> Path:
        safe = "".join(ch if ch.isalnum() or ch in "-_+()" else "_" for ch in label)
        return self.directory / safe / f"block_{block:05d}_{runs}.npz"

    def load(self, label: str, block: int, runs: int) -> BlockResult | None:
        path = self.path(label, block, runs)
        if not path.exists():
            return None
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        return BlockResult(block=block, **arrays)

    def save(self, label: str, result: BlockResult) -> None:
        path = self.path(label, result.block, len(result.ttd))
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(path.name + f".{os.getpid()}.tmp")
        with open(temporary, "wb") as handle:
            np.savez(handle, **result.arrays())  # type: ignore[arg-type]  # numpy's stub types **kwds too narrowly
        temporary.replace(path)


def _atomic_write(path: Path, data: bytes) -> None:
    temporary = path.with_name(path.name + f".{os.getpid()}.tmp")
    temporary.write_bytes(data)
    temporary.replace(path)

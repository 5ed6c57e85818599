"""Per-run records of an experiment, their summary (docs/concepts/simulation.md) and the on-disk store."""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn._atomic import atomic_path, atomic_write_bytes, remove_stale_temporaries
from rocsafe_dbn.simulation.engine import BlockResult

PER_RUN_FIELDS = ("ttd", "found", "n_found", "correct", "targets", "distance", "agent_ttd", "agent_found",
                  "agent_n_found", "truncated", "readings")
# A search in seconds (simulation/timed) records these too.
TIMED_FIELDS = ("time_s", "air_time_s", "recharges", "max_sortie_air_s")
# The summary's keys of a search in seconds, in the order the table and JSON show them.
TIMED_SUMMARY = ("mean_time_s", "sd_time_s", "mean_air_time_s", "mean_recharges",
                 "max_sortie_air_time_s")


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
        first = blocks[0]
        fields = PER_RUN_FIELDS + tuple(f for f in TIMED_FIELDS if getattr(first, f) is not None)
        arrays = {f: np.concatenate([getattr(b, f) for b in blocks]) for f in fields}
        if all(b.survey_readings is not None for b in blocks):  # a search after a survey
            arrays["survey_readings"] = np.concatenate([b.survey_readings for b in blocks])
        return cls(label, arrays, first.trace, first.snapshots)

    @property
    def runs(self) -> int:
        return len(self.arrays["ttd"])

    @property
    def timed(self) -> bool:
        """Whether the runs were searches in seconds (they record ``time_s``, ...)."""
        return "time_s" in self.arrays


@dataclass(frozen=True)
class Summary:
    """What the default experiment (docs/concepts/simulation.md) reports per configuration and strategy.

    ``false_negative_rate``: of the runs with a target, those that returned no cell (concluded
    ``absent``) (NaN when no run has a target). ``wrong_location_rate``:
    runs that returned at least one cell holding no target (with no target present, the
    false-alarm rate). ``decision_matrix[i, j]``: proportion of runs that returned
    ``i`` cells of which ``j`` hold a target (rows 0..K, columns 0..K; it sums to 1).
    ``disagreement_rate``: runs whose agents did not all return the same cells.
    ``survey_readings``: with a survey before the search (``[survey]``), its mean readings per
    run (not counted in ``mean_ttd``), and ``survey_decided_rate`` the runs the survey alone
    decided (no search reading); else None. ``survey_time_s``: a search in seconds after the
    survey flown first, the survey plan's duration in seconds (its longest route, recharges
    included; not counted in ``mean_time_s``, which starts with the search); else None.

    A search in seconds (``[grid] spacing_m`` and ``[[drone]]``) also reports (else None):
    ``mean_time_s`` and ``sd_time_s``, seconds from take-off to the reading whose update stopped
    the SPRT; ``mean_air_time_s``, the team's air time (flight and hover of every drone) until
    then; ``mean_recharges``, the team's recharges a run; ``max_sortie_air_time_s``, the longest
    air time between two recharges over all runs. Its TTD counts the team's readings.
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
    survey_readings: float | None = None
    survey_decided_rate: float | None = None
    survey_time_s: float | None = None
    mean_time_s: float | None = None
    sd_time_s: float | None = None
    mean_air_time_s: float | None = None
    mean_recharges: float | None = None
    max_sortie_air_time_s: float | None = None

    @property
    def timed(self) -> bool:
        """Whether this is a search in seconds."""
        return self.mean_time_s is not None

    def to_json(self) -> dict[str, Any]:
        timed = {key: getattr(self, key) for key in TIMED_SUMMARY if self.timed}
        return {**self._json(), **timed}

    def _json(self) -> dict[str, Any]:
        survey = ({} if self.survey_readings is None else
                  {"survey_readings": self.survey_readings,
                   "survey_decided_rate": self.survey_decided_rate})
        if self.survey_time_s is not None:
            survey["survey_time_s"] = self.survey_time_s
        return {
            "strategy": self.strategy, "runs": self.runs, "mean_ttd": self.mean_ttd,
            "sd_ttd": self.sd_ttd, "false_negative_rate": self.false_negative_rate,
            "wrong_location_rate": self.wrong_location_rate, "mean_distance": self.mean_distance,
            "undecided_rate": self.undecided_rate, "disagreement_rate": self.disagreement_rate,
            "decision_matrix": self.decision_matrix.tolist(), **survey,
        }


def summarise(records: Records, max_targets: int, survey_time_s: float | None = None) -> Summary:
    """The summary of one team's runs that the default experiment reports
    (docs/concepts/simulation.md; ``max_targets``: the decision matrix's K;
    ``survey_time_s``: the survey plan's duration, reported as it is, when the runs searched
    after it in seconds)."""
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
    timed: dict[str, float] = {}
    if records.timed:
        time_s = a["time_s"]
        timed = {"mean_time_s": float(time_s.mean()),
                 "sd_time_s": float(time_s.std(ddof=1)) if runs > 1 else float("nan"),
                 "mean_air_time_s": float(a["air_time_s"].mean()),
                 "mean_recharges": float(a["recharges"].mean()),
                 "max_sortie_air_time_s": float(a["max_sortie_air_s"].max())}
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
        survey_readings=(float(a["survey_readings"].mean()) if "survey_readings" in a else None),
        survey_decided_rate=(float(((a["ttd"] == 0) & ~a["truncated"]).mean())
                             if "survey_readings" in a else None),
        survey_time_s=(None if survey_time_s is None else float(survey_time_s)),
        **timed,
    )


class ResultStore:
    """Blocks on disk: ``root/<config fingerprint>/<team>/block_<index>_<runs>.npz``.

    Every block is written to a unique temporary file and renamed, so an interrupted
    experiment leaves only whole blocks, and a rerun loads them instead of simulating them
    again. Each block also holds a SHA-256 checksum of its arrays and of what it belongs to
    (the configuration's fingerprint, the team, the block index and its number of runs): a
    block that cannot be read, fails its checksum or belongs elsewhere (copied over another)
    is reported by name through ``report`` and :meth:`load` returns ``None``, so it is
    simulated again and replaced. Temporary files left by writers that are gone are removed
    when the store is opened.

    Parameters
    ----------
    root
        The store's folder (created if missing).
    fingerprint
        :meth:`ExperimentConfig.fingerprint` of the configuration the blocks belong to.
    config
        The configuration as plain values, written once to ``config.json`` for the reader.
    report
        Called with one line per damaged or foreign block found (default: printed on stderr).
    """

    def __init__(self, root: str | Path, fingerprint: str, config: dict[str, Any],
                 report: Callable[[str], None] | None = None) -> None:
        self.fingerprint = fingerprint
        self.directory = Path(root) / fingerprint
        self.directory.mkdir(parents=True, exist_ok=True)
        self.report = report if report is not None else _print_to_stderr
        remove_stale_temporaries(self.directory)
        config_file = self.directory / "config.json"
        if not config_file.exists():
            atomic_write_bytes(config_file, strict_json.dumps(config, indent=2, default=str).encode())

    def path(self, label: str, block: int, runs: int) -> Path:
        safe = "".join(ch if ch.isalnum() or ch in "-_+()" else "_" for ch in label)
        return self.directory / safe / f"block_{block:05d}_{runs}.npz"

    def load(self, label: str, block: int, runs: int) -> BlockResult | None:
        """The stored block, or ``None`` when it is missing, damaged or foreign (reported)."""
        path = self.path(label, block, runs)
        if not path.exists():
            return None
        identity = self._identity(label, block, runs)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
            meta = json.loads(bytes(arrays.pop(_META)).decode())
        except KeyError:
            self.report(f"{path}: result block without a checksum (an older version wrote it); "
                        f"simulating it again")
            return None
        except Exception as error:  # any unreadable file is recomputed
            self.report(f"{path}: damaged result block ({type(error).__name__}: {error}); "
                        f"simulating it again")
            return None
        if not isinstance(meta, dict) or meta.get("identity") != identity:
            self.report(f"{path}: result block of another run ({_describe(meta)}, expected "
                        f"{_describe({'identity': identity})}); simulating it again")
            return None
        if meta.get("sha256") != _checksum(identity, arrays):
            self.report(f"{path}: damaged result block (checksum mismatch); simulating it again")
            return None
        try:
            result = BlockResult(block=block, **arrays)
        except TypeError as error:  # fields of another version of the engine
            self.report(f"{path}: result block with other fields ({error}); simulating it again")
            return None
        if any(len(getattr(result, f)) != runs for f in PER_RUN_FIELDS):
            self.report(f"{path}: result block of the wrong length; simulating it again")
            return None
        return result

    def save(self, label: str, result: BlockResult) -> None:
        """Write one block whole, with its checksum and identity."""
        runs = len(result.ttd)
        path = self.path(label, result.block, runs)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = result.arrays()
        identity = self._identity(label, result.block, runs)
        meta = {"identity": identity, "sha256": _checksum(identity, arrays)}
        arrays[_META] = np.frombuffer(strict_json.dumps(meta).encode(), dtype=np.uint8)
        with atomic_path(path) as temporary, open(temporary, "wb") as handle:
            np.savez(handle, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds too narrowly

    def _identity(self, label: str, block: int, runs: int) -> dict[str, Any]:
        return {"fingerprint": self.fingerprint, "team": label, "block": block, "runs": runs}


_META = "__block__"  # the entry holding a block's identity and checksum (JSON bytes)


def _checksum(identity: dict[str, Any], arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of the identity and of every array's name, dtype, shape and bytes."""
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode())
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _describe(meta: Any) -> str:
    identity = meta.get("identity") if isinstance(meta, dict) else None
    if not isinstance(identity, dict):
        return "no identity"
    return (f"block {identity.get('block')} of {identity.get('team')!r}, "
            f"{identity.get('runs')} runs, configuration {identity.get('fingerprint')}")


def _print_to_stderr(line: str) -> None:
    print(line, file=sys.stderr)

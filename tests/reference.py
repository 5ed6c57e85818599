"""Reference implementations for tests: random small 2-TBNs, brute force, and pgmpy.

Nothing here uses :mod:`rocsafe_dbn.inference`. The references read only the declared model
(variables and the CPDs' dense ``table()``\\ s):

* :func:`brute_force_filter` enumerates the full joint of the unrolled network over every hidden
  variable of every slice ``0..T`` (controls and evidence fixed) and reads every filtered,
  smoothed and predicted quantity off that one array by summation. No recursion, no messages:
  the joint ``P(h_0:t, e_1:t | u_1:t)`` is the product of the CPDs, full stop.
* :func:`pgmpy_filter` unrolls the model to a pgmpy ``DiscreteBayesianNetwork`` and asks
  ``VariableElimination``.

Conventions shared by both: slice 0 holds the hidden variables only (B0); slices ``1..T`` take
``controls_seq[t-1]`` and ``evidence_seq[t-1]`` (an evidence variable missing from the dict is
unobserved). ``initial_values`` sets roots of B0 to a state (their prior becomes a point
mass; for a root this is what conditioning gives whenever the state has prior mass). Joints are over
``model.names(Role.HIDDEN)`` in that order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from rocsafe_dbn.models import (
    DeterministicCPD,
    Role,
    StaticCPD,
    SwitchCPD,
    TabularCPD,
    TransitionCPD,
    TwoTBN,
    Variable,
    previous,
)
from rocsafe_dbn.models.variables import split_reference

MAX_JOINT_ENTRIES = 4_000_000

States = Mapping[str, int | str]


# ---- random models ---------------------------------------------------------------------------


def _dirichlet_table(rng: np.random.Generator, card: int, parent_cards: Sequence[int],
                     alpha: float = 1.5) -> np.ndarray:
    """A random CPD table ``(card, *parent_cards)`` with Dirichlet(alpha) columns."""
    columns = rng.dirichlet(np.full(card, alpha), size=tuple(parent_cards))
    return np.moveaxis(columns, -1, 0) if parent_cards else columns


def _subset(rng: np.random.Generator, items: Sequence[str], low: int, high: int) -> list[str]:
    high = min(high, len(items))
    low = min(low, high)
    k = int(rng.integers(low, high + 1))
    return [items[i] for i in sorted(rng.choice(len(items), size=k, replace=False))] if k else []


def random_model(
    rng: np.random.Generator,
    *,
    n_hidden: int | None = None,
    n_evidence: int | None = None,
    deterministic: bool = False,
    structured: bool = False,
    max_card: int = 4,
    max_states: int = 48,
) -> TwoTBN:
    """A random small 2-TBN built through the model API.

    Variables: hidden ``H0..`` (1-3, cardinalities 2..``max_card``) with intra-slice parents
    (earlier ``H``) and inter-slice parents (``H[t-1]``, at least one) and optionally the control;
    a control ``U`` (2-3 states); evidence ``E0..`` (1-2, 2..``max_card`` states) with hidden
    same-slice parents and optionally ``U``. Every table has Dirichlet(1.5) columns.

    ``n_hidden`` is drawn (and lowered to fit ``max_states`` when extras are added) unless given.
    ``deterministic`` adds ``Mode`` (a :class:`SwitchCPD` of ``U`` and ``Mode[t-1]`` with a
    point-mass B0: known given the controls) and ``D`` (a :class:`DeterministicCPD` of hidden
    variables: deterministic but not known). ``structured`` adds ``S`` (:class:`StaticCPD`) and
    ``W`` (:class:`TransitionCPD` with a sparse random matrix). New variables can be parents of
    the others. Cardinalities are redrawn until the hidden state space per slice is at most
    ``max_states``.
    """
    extra = (["Mode", "D"] if deterministic else []) + (["S", "W"] if structured else [])
    if n_hidden is None:
        # Fewest states are 2 per variable: keep at least that within max_states.
        n_hidden = int(rng.integers(1, 4))
        while n_hidden > 1 and 2 ** (n_hidden + len(extra)) > max_states:
            n_hidden -= 1
    n_evidence = int(rng.integers(1, 3)) if n_evidence is None else n_evidence
    for _ in range(1000):
        cards = {f"H{i}": int(rng.integers(2, max_card + 1)) for i in range(n_hidden)}
        for name in extra:
            cards[name] = int(rng.integers(2, 4))
        if int(np.prod(list(cards.values()))) <= max_states:
            break
    else:
        raise ValueError(f"no cardinalities within max_states={max_states}")
    cards["U"] = int(rng.integers(2, 4))
    for i in range(n_evidence):
        cards[f"E{i}"] = int(rng.integers(2, max_card + 1))

    def states(name: str) -> tuple[str, ...]:
        return tuple(f"{name.lower()}{k}" for k in range(cards[name]))

    hidden = [f"H{i}" for i in range(n_hidden)]
    variables = [Variable(h, states(h)) for h in hidden]
    variables += [Variable(x, states(x)) for x in extra]
    variables.append(Variable("U", states("U"), Role.CONTROL))
    evidence = [f"E{i}" for i in range(n_evidence)]
    variables += [Variable(e, states(e), Role.EVIDENCE) for e in evidence]

    initial = []
    transition = []
    # The structured pieces come first, so the H's may depend on them in the same slice.
    if structured:
        initial.append(TabularCPD("S", (), _dirichlet_table(rng, cards["S"], ())))
        transition.append(StaticCPD("S", (previous("S"),)))
        initial.append(TabularCPD("W", (), _dirichlet_table(rng, cards["W"], ())))
        k = cards["W"]
        # Column j: mass on j and one random other state (some zeros, still stochastic).
        matrix = np.zeros((k, k))
        for j in range(k):
            other = int(rng.integers(k))
            stay = rng.uniform(0.2, 1.0)
            matrix[j, j] += stay
            matrix[other, j] += 1.0 - stay
        transition.append(TransitionCPD("W", (previous("W"),), matrix=scipy.sparse.csr_array(matrix)))
    if deterministic:
        m = cards["Mode"]
        start = int(rng.integers(m))
        initial.append(TabularCPD("Mode", (), np.eye(m)[start]))
        # Each control state either forces a constant mode or keeps (a permutation of) the last one.
        u = cards["U"]
        sources = [int(s) for s in rng.choice([-1, 1], size=u)]
        constants = [int(c) for c in rng.integers(m, size=u)]
        mapping = tuple(int(v) for v in rng.permutation(m))
        transition.append(SwitchCPD("Mode", ("U", previous("Mode")), sources=sources,
                                    constants=constants, maps=((), mapping)))

    slice_parents_pool: list[str] = (["S", "W"] if structured else []) + (["Mode"] if deterministic else [])
    for i, h in enumerate(hidden):
        pool0 = hidden[:i]
        parents0 = _subset(rng, pool0, 0, 2)
        initial.append(TabularCPD(h, tuple(parents0),
                                  _dirichlet_table(rng, cards[h], [cards[p] for p in parents0])))
        same = _subset(rng, hidden[:i] + slice_parents_pool, 0, 2)
        lagged = [previous(p) for p in _subset(rng, hidden, 1, 2)]
        control = ["U"] if rng.random() < 0.5 else []
        parents = same + lagged + control
        parent_cards = [cards[split_reference(p)[0]] for p in parents]
        transition.append(TabularCPD(h, tuple(parents), _dirichlet_table(rng, cards[h], parent_cards)))
    if deterministic:
        k = cards["D"]
        parents0 = [hidden[0]]
        initial.append(DeterministicCPD("D", tuple(parents0),
                                        rng.integers(k, size=[cards[p] for p in parents0])))
        parents = [hidden[-1], previous(hidden[0])]
        transition.append(DeterministicCPD("D", tuple(parents),
                                           rng.integers(k, size=[cards[split_reference(p)[0]] for p in parents])))
    hidden_all = hidden + extra
    for e in evidence:
        parents = _subset(rng, hidden_all, 1, 2) + (["U"] if rng.random() < 0.5 else [])
        transition.append(TabularCPD(e, tuple(parents),
                                     _dirichlet_table(rng, cards[e], [cards[p] for p in parents], alpha=2.0)))
    return TwoTBN(tuple(variables), tuple(initial), tuple(transition), name="random")


def random_sequence(
    rng: np.random.Generator,
    model: TwoTBN,
    steps: int,
    p_unobserved: float = 0.0,
) -> tuple[list[dict[str, int]], list[dict[str, int]]]:
    """Uniformly random controls and evidence (state indices) for ``steps`` slices.

    Each evidence variable is left out (unobserved) with probability ``p_unobserved``. Only for
    models whose evidence CPDs are positive: a uniformly drawn reading may otherwise be impossible.
    """
    cards = model.cardinalities
    controls = [{u: int(rng.integers(cards[u])) for u in model.names(Role.CONTROL)}
                for _ in range(steps)]
    evidence = [{e: int(rng.integers(cards[e])) for e in model.names(Role.EVIDENCE)
                 if rng.random() >= p_unobserved} for _ in range(steps)]
    return controls, evidence


# ---- brute force -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Reference:
    """Filtered quantities at every step.

    ``joints[t]`` is ``P(H_t | e_1:t, u_1:t)`` over ``hidden`` (one axis per variable, in order)
    for ``t = 0..T``; ``log_evidence[t] = log P(e_1:t | u_1:t)`` (``0`` at ``t = 0``).
    """

    hidden: tuple[str, ...]
    joints: list[np.ndarray]
    log_evidence: list[float]

    def marginal(self, t: int, name: str) -> np.ndarray:
        return marginalise(self.joints[t], self.hidden, (name,))


def marginalise(joint: np.ndarray, names: Sequence[str], keep: Sequence[str]) -> np.ndarray:
    """Sum ``joint`` (axes ``names``) onto ``keep``, axes in the order of ``keep``."""
    drop = tuple(i for i, n in enumerate(names) if n not in keep)
    reduced = joint.sum(axis=drop) if drop else joint
    remaining = [n for n in names if n in keep]
    return np.transpose(reduced, [remaining.index(k) for k in keep])


class BruteForce:
    """The full joint ``P(h_0:t, e_1:t | u_1:t)`` as one array, one axis per (variable, slice).

    Tiny models only: the array has ``prod(hidden cards) ** (t + 1)`` entries.
    """

    def __init__(self, model: TwoTBN, initial_values: States | None = None,
                 max_entries: int = MAX_JOINT_ENTRIES) -> None:
        self.model = model
        self.cards = model.cardinalities
        self.hidden = model.names(Role.HIDDEN)
        self.max_entries = max_entries
        self.axes: list[tuple[str, int]] = [(h, 0) for h in self.hidden]
        self.slices = 0
        joint = np.ones([self.cards[h] for h in self.hidden])
        fixed = {name: model.variable(name).state_index(state)
                 for name, state in dict(initial_values or {}).items()}
        for name in fixed:
            if model.initial_cpd(name).parents:
                raise ValueError(f"initial value of {name!r}: only roots of B0 can be set")
        for cpd in model.initial:
            if cpd.variable in fixed:
                # Setting a root: its B0 prior becomes a point mass.
                mask = np.eye(self.cards[cpd.variable])[fixed[cpd.variable]]
                joint = joint * self._align(mask, [(cpd.variable, 0)])
            else:
                joint = joint * self._factor(cpd, 0, {}, {})
        self.joint = joint

    def _align(self, table: np.ndarray, labels: Sequence[tuple[str, int]]) -> np.ndarray:
        """``table`` (axes ``labels``) broadcast against the joint's axes ``self.axes``."""
        order = sorted(range(len(labels)), key=lambda i: self.axes.index(labels[i]))
        moved = np.transpose(table, order)
        shape = [1] * len(self.axes)
        for i in order:
            shape[self.axes.index(labels[i])] = table.shape[i]
        return moved.reshape(shape)

    def _factor(self, cpd, t: int, controls: Mapping[str, int], evidence: Mapping[str, int]) -> np.ndarray:
        """The CPD's table at slice ``t``, controls and evidence indexed, aligned to the joint."""
        table_cards = {cpd.variable: self.cards[cpd.variable]}
        for reference in cpd.parents:
            table_cards[reference] = self.cards[split_reference(reference)[0]]
        table = np.asarray(cpd.table(table_cards))
        labels: list[tuple[str, int]] = []
        index: list[int | slice] = []
        for name, lag in [(cpd.variable, 0)] + [split_reference(r) for r in cpd.parents]:
            if name in controls:
                index.append(controls[name])
            elif name in evidence:
                index.append(evidence[name])
            else:
                index.append(slice(None))
                labels.append((name, t - lag))
        return self._align(table[tuple(index)], labels)

    def step(self, controls: States, evidence: States) -> None:
        """Multiply in slice ``t+1``: every transition CPD, controls and evidence fixed."""
        model = self.model
        controls = {u: model.variable(u).state_index(s) for u, s in controls.items()}
        evidence = {e: model.variable(e).state_index(s) for e, s in evidence.items()}
        missing = set(model.names(Role.CONTROL)) - set(controls)
        if missing:
            raise ValueError(f"controls missing: {sorted(missing)}")
        t = self.slices + 1
        size = self.joint.size * int(np.prod([self.cards[h] for h in self.hidden]))
        if size > self.max_entries:
            raise ValueError(f"brute force over {t + 1} slices needs {size} entries")
        self.axes = self.axes + [(h, t) for h in self.hidden]
        joint = self.joint.reshape(self.joint.shape + (1,) * len(self.hidden))
        for cpd in model.transition:
            if model.variable(cpd.variable).role is Role.EVIDENCE and cpd.variable not in evidence:
                continue  # an unobserved leaf sums to one
            joint = joint * self._factor(cpd, t, controls, evidence)
        self.joint = joint
        self.slices = t

    def slice_joint(self, t: int) -> np.ndarray:
        """``P(H_t | all evidence multiplied in so far)``, axes in ``hidden`` order."""
        keep = [self.axes.index((h, t)) for h in self.hidden]
        drop = tuple(i for i in range(len(self.axes)) if i not in keep)
        marginal = self.joint.sum(axis=drop)
        return marginal / marginal.sum()

    @property
    def log_evidence(self) -> float:
        return float(np.log(self.joint.sum()))


def brute_force_filter(model: TwoTBN, controls_seq: Sequence[States], evidence_seq: Sequence[States],
                       initial_values: States | None = None) -> Reference:
    """Filtered joints and log-evidence at ``t = 0..T`` by enumerating the full joint."""
    brute = BruteForce(model, initial_values)
    joints, logs = [brute.slice_joint(0)], [brute.log_evidence]
    for controls, evidence in zip(controls_seq, evidence_seq, strict=True):
        brute.step(controls, evidence)
        joints.append(brute.slice_joint(brute.slices))
        logs.append(brute.log_evidence)
    return Reference(model.names(Role.HIDDEN), joints, logs)


def brute_force_smooth(model: TwoTBN, controls_seq: Sequence[States], evidence_seq: Sequence[States],
                       initial_values: States | None = None) -> list[np.ndarray]:
    """``P(H_k | e_1:T, u_1:T)`` for ``k = 0..T`` (axes in hidden order)."""
    brute = BruteForce(model, initial_values)
    for controls, evidence in zip(controls_seq, evidence_seq, strict=True):
        brute.step(controls, evidence)
    return [brute.slice_joint(k) for k in range(brute.slices + 1)]


def brute_force_predict(model: TwoTBN, controls_seq: Sequence[States], evidence_seq: Sequence[States],
                        future_controls: Sequence[States],
                        initial_values: States | None = None) -> np.ndarray:
    """``P(H_{T+k} | e_1:T, u_1:T+k)`` with ``k = len(future_controls)`` and no new evidence."""
    brute = BruteForce(model, initial_values)
    for controls, evidence in zip(controls_seq, evidence_seq, strict=True):
        brute.step(controls, evidence)
    for controls in future_controls:
        brute.step(controls, {})
    return brute.slice_joint(brute.slices)


# ---- pgmpy -----------------------------------------------------------------------------------


def pgmpy_filter(model: TwoTBN, controls_seq: Sequence[States], evidence_seq: Sequence[States],
                 initial_values: States | None = None) -> Reference:
    """The same as :func:`brute_force_filter`, by pgmpy's ``VariableElimination`` on the unrolled
    ``DiscreteBayesianNetwork`` (``initial_values`` set there as point masses).

    ``P(H_t | ...)`` is a joint query of slice ``t``'s hidden variables given the controls and evidence of slices ``1..t``. The log-evidence follows the chain rule,
    ``log P(e_1:t | u_1:t) = sum_s log P(e_s | e_1:s-1, u_1:s)``, each factor a joint query of
    slice ``s``'s observed evidence variables given the earlier evidence and controls ``1..s``.
    """
    from pgmpy.inference import VariableElimination

    from rocsafe_dbn.models.pgmpy_export import unroll_to_bayesian_network, unrolled_name

    steps = len(controls_seq)
    if len(evidence_seq) != steps:
        raise ValueError("controls_seq and evidence_seq differ in length")
    network = unroll_to_bayesian_network(model, steps, initial_values)
    engine = VariableElimination(network)
    hidden = model.names(Role.HIDDEN)

    def name_of(variable: str, state: int | str) -> str:
        var = model.variable(variable)
        return var.states[var.state_index(state)]

    observed: dict[str, str] = {}

    def slice_joint(t: int) -> np.ndarray:
        nodes = [unrolled_name(h, t) for h in hidden]
        factor = engine.query(nodes, evidence=dict(observed), joint=True, show_progress=False)
        # The factor's states follow the network's state names, which are ours, in order.
        return np.transpose(factor.values, [factor.variables.index(n) for n in nodes])

    joints, logs = [slice_joint(0)], [0.0]
    for t, (controls, evidence) in enumerate(zip(controls_seq, evidence_seq), start=1):
        for u, s in controls.items():
            observed[unrolled_name(u, t)] = name_of(u, s)
        log = logs[-1]
        if evidence:
            nodes = [unrolled_name(e, t) for e in evidence]
            factor = engine.query(nodes, evidence=dict(observed), joint=True, show_progress=False)
            log += float(np.log(factor.get_value(**{unrolled_name(e, t): name_of(e, s)
                                                   for e, s in evidence.items()})))
        for e, s in evidence.items():
            observed[unrolled_name(e, t)] = name_of(e, s)
        logs.append(log)
        joints.append(slice_joint(t))
    return Reference(hidden, joints, logs)

"""Gradient inverse reinforcement learning (Pirotta & Restelli, AAAI 2016) from Python.

``girl`` recovers the reward weights an expert optimizes from its demonstrations alone: it
estimates, for each reward feature, the policy gradient of the expert's policy (the Jacobian
``D``, one column per feature), then finds the weights on the simplex under which that gradient
vanishes (PGIRL, GIRL) or is most plausibly zero given its covariance (Σ-GIRL, ``"sigma-girl"``).
:func:`cluster` groups several agents by the reward they pursue (multiple intentions).

Demonstrations are NumPy arrays, one row per step of all episodes concatenated:

- ``obs``: states, shape ``(T, n)`` (or ``(T,)`` for ``n = 1``);
- ``acts``: actions, ``(T, m)`` (or ``(T,)``);
- ``phi``: reward features of each step, ``(T, q)`` (or ``(T,)``);
- ``episode_starts``: the row of each episode's first step, ``(N,)``, starting at 0;
- ``terminal`` (optional): whether each episode ended in a terminal state, ``(N,)``.

Any real dtype and memory order is accepted (converted once); C-contiguous float64 arrays are
read in place. The expert's policy is a dict in the policy-file schema of ``docs/formats.md``
(``json.load(open("policy.json"))`` works; without ``"theta"`` the parameters are fitted by
maximum likelihood) or a :class:`Policy`.

Every function releases the GIL while it computes, so threads run fits in parallel. Bad input
raises :class:`ValueError` with the message the ``girl`` command prints for the same input
(``"demonstrations"`` and ``"policy"`` stand where the command names its files), wrong types
:class:`TypeError`.

Functions: :func:`fit`, :func:`jacobian`, :func:`cluster`, :func:`read_demos`,
:func:`simulate_lqr`, :func:`lqr_exact`, :func:`lqr_expert`. Results: :class:`FitResult`,
:class:`JacobianResult`, :class:`ClusterResult`.

Types: the annotations in this module are the package's type information (PEP 561,
``py.typed``); the native half ``girl._girl`` has its stubs in ``_girl.pyi``.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _girl

__version__: str = _girl.__version__

__all__ = [
    "Policy",
    "FitResult",
    "JacobianResult",
    "ClusterResult",
    "fit",
    "cluster",
    "jacobian",
    "read_demos",
    "simulate_lqr",
    "lqr_exact",
    "lqr_expert",
    "__version__",
]


def _to_builtin(value: Any) -> Any:
    """``json.dumps`` fallback: NumPy arrays and scalars as lists and Python numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(
        f"policy: a value of type {type(value).__name__} is not part of the policy-file schema"
    )


class Policy:
    """The expert's policy model, in the policy-file schema of ``docs/formats.md``.

    A ``Policy`` is validated when it is made (a :class:`ValueError` names what is wrong) and
    can be passed wherever a policy dict is accepted. Kinds: ``"gaussian"`` (mean linear in
    ``theta`` over a state basis, fixed covariance) and ``"gibbs"`` (softmax over discrete
    actions). Bases: ``{"kind": "diagonal"}`` (``a_j = theta_j s_j``), ``{"kind": "linear"}``
    (``a = K s``, ``theta`` = ``K`` row-major), ``{"kind": "polynomial", "degree": D}``,
    ``{"kind": "rbf", "centers": [[...], ...], "width": b}``. Without ``theta``, the
    parameters are fitted by maximum likelihood from the demonstrations.

    >>> Policy({"kind": "gaussian", "basis": {"kind": "diagonal"}, "covariance": [[1.0]]}).needs_fit
    True
    """

    __slots__ = ("_json",)

    def __init__(self, spec: Union[Mapping[str, Any], "Policy"]) -> None:
        if isinstance(spec, Policy):
            self._json: str = spec._json
            return
        if not isinstance(spec, Mapping):
            raise TypeError(
                f"policy must be a dict in the policy-file schema or a girl.Policy, "
                f"got {type(spec).__name__}"
            )
        try:
            text = json.dumps(dict(spec), default=_to_builtin, allow_nan=False)
        except ValueError as e:
            raise ValueError(f"policy: {e}") from None
        self._json = _girl.check_policy(text)

    @classmethod
    def from_json(cls, text: str) -> "Policy":
        """The policy of a policy file's contents (JSON text)."""
        if not isinstance(text, str):
            raise TypeError(f"text must be a str, got {type(text).__name__}")
        policy = cls.__new__(cls)
        policy._json = _girl.check_policy(text)
        return policy

    @classmethod
    def load(cls, path: Union[str, "os.PathLike[str]"]) -> "Policy":
        """The policy of a policy file (JSON)."""
        with open(path, encoding="utf-8") as f:
            return cls.from_json(f.read())

    @classmethod
    def gaussian(
        cls,
        basis: Union[str, Mapping[str, Any]],
        covariance: Any,
        theta: Optional[Any] = None,
    ) -> "Policy":
        """A Gaussian policy ``a ~ N(theta^T psi(s), covariance)``.

        ``basis`` is a basis dict or the name of a parameter-free basis (``"diagonal"``,
        ``"linear"``); ``theta`` ``None`` means "fit by maximum likelihood".
        """
        spec: Dict[str, Any] = {
            "kind": "gaussian",
            "basis": {"kind": basis} if isinstance(basis, str) else dict(basis),
            "covariance": covariance,
        }
        if theta is not None:
            spec["theta"] = theta
        return cls(spec)

    @classmethod
    def gibbs(
        cls,
        basis: Union[str, Mapping[str, Any]],
        n_actions: int,
        temperature: float = 1.0,
        reference: Optional[int] = None,
        theta: Optional[Any] = None,
    ) -> "Policy":
        """A Gibbs (softmax) policy over ``n_actions`` discrete actions (stored as ``a0``)."""
        spec: Dict[str, Any] = {
            "kind": "gibbs",
            "basis": {"kind": basis} if isinstance(basis, str) else dict(basis),
            "n_actions": n_actions,
            "temperature": temperature,
        }
        if reference is not None:
            spec["reference"] = reference
        if theta is not None:
            spec["theta"] = theta
        return cls(spec)

    @property
    def kind(self) -> str:
        """``"gaussian"`` or ``"gibbs"``."""
        return str(self.to_dict()["kind"])

    @property
    def theta(self) -> Optional[np.ndarray]:
        """The parameters, or ``None`` when they are to be fitted."""
        theta = self.to_dict().get("theta")
        return None if theta is None else np.asarray(theta, dtype=np.float64)

    @property
    def needs_fit(self) -> bool:
        """Whether ``theta`` is absent (fitted by maximum likelihood when used)."""
        return "theta" not in self.to_dict()

    def to_dict(self) -> Dict[str, Any]:
        """The policy file's contents as a dict (a new one on every call)."""
        return json.loads(self._json)

    def to_json(self) -> str:
        """The policy file's contents (JSON text)."""
        return self._json

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Policy):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self._json)

    def __repr__(self) -> str:
        return f"girl.Policy({self.to_dict()!r})"


def _policy_json(policy: Any) -> str:
    if isinstance(policy, Policy):
        return policy._json
    return Policy(policy)._json


def _gamma(gamma: Any) -> float:
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.integer, np.floating)):
        raise TypeError(f"gamma must be a number, got {type(gamma).__name__}")
    return float(gamma)


def _name(value: Any, what: str) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{what} must be a str, got {type(value).__name__}")
    return value


class JacobianResult:
    """The Jacobian ``D = dJ/dtheta`` estimated from demonstrations (:func:`jacobian`).

    Attributes:
        jacobian: ``D``, shape ``(d, q)``: rows the policy parameters, column ``r`` the policy
            gradient of reward feature ``r``.
        stderr: standard errors of the entries of ``D``, ``(d, q)``, or ``None`` when
            undefined (one episode; eNAC with too few episodes).
        covariances: per-column per-episode covariances ``C_r``, ``(q, d, d)`` (``C_r / N`` is
            the covariance of column ``r`` of the estimate), or ``None`` when undefined.
        n_episodes: ``N``.
        estimator: the estimator's short name (``r``, ``rb``, ``g``, ``gb``, ``enac``).
        warnings: notes of the estimator (e.g. why standard errors are undefined).
        policy: the policy used, as a policy-file dict, with the fitted ``theta`` (and its
            ``log_likelihood``) when it was fitted.
    """

    __slots__ = (
        "jacobian",
        "stderr",
        "covariances",
        "n_episodes",
        "estimator",
        "warnings",
        "_policy_json",
        "_record_json",
    )

    def __init__(self, native: Dict[str, Any]) -> None:
        self.jacobian: np.ndarray = native["jacobian"]
        self.stderr: Optional[np.ndarray] = native["stderr"]
        self.covariances: Optional[np.ndarray] = native["covariances"]
        self.n_episodes: int = native["n_episodes"]
        self.estimator: str = native["estimator"]
        self.warnings: List[str] = native["warnings"]
        self._policy_json: str = native["policy_json"]
        self._record_json: str = native["record_json"]

    @property
    def policy(self) -> Dict[str, Any]:
        """The policy used, as a policy-file dict (with ``theta``)."""
        return json.loads(self._policy_json)

    def to_dict(self) -> Dict[str, Any]:
        """The JSON record of ``girl jacobian --json`` for the same input."""
        return json.loads(self._record_json)

    def __repr__(self) -> str:
        d, q = self.jacobian.shape
        return (
            f"<girl.JacobianResult estimator={self.estimator} n_episodes={self.n_episodes} "
            f"jacobian {d}x{q}>"
        )


def jacobian(
    obs: Any,
    acts: Any,
    phi: Any,
    episode_starts: Any,
    policy: Union[Mapping[str, Any], Policy],
    *,
    gamma: float,
    estimator: str = "gb",
    terminal: Optional[Any] = None,
) -> JacobianResult:
    """Estimate the per-feature policy-gradient Jacobian ``D`` with its standard errors.

    Args:
        obs, acts, phi, episode_starts, terminal: the demonstrations (see the module docs).
        policy: the expert's policy model (dict in the policy-file schema, or a
            :class:`Policy`); without ``theta`` it is fitted by maximum likelihood first.
        gamma: the discount factor, in ``(0, 1]``.
        estimator: ``"r"`` (REINFORCE), ``"rb"`` (with baseline), ``"g"`` (GPOMDP), ``"gb"``
            (GPOMDP with baseline) or ``"enac"``; long names are accepted too.

    Returns:
        A :class:`JacobianResult`; its ``to_dict()`` is the record of ``girl jacobian --json``.

    Raises:
        ValueError: bad input (shapes, episode boundaries, non-finite values, a policy that
            does not fit the data, an unknown estimator, ``gamma`` out of range), with the
            ``girl`` command's message.
        TypeError: an argument of the wrong type.
    """
    native = _girl.jacobian(
        obs,
        acts,
        phi,
        episode_starts,
        terminal,
        _policy_json(policy),
        _gamma(gamma),
        _name(estimator, "estimator"),
    )
    return JacobianResult(native)


class FitResult:
    """Reward weights recovered from demonstrations (:func:`fit`), with everything they came from.

    Attributes:
        weights: ``w`` on the simplex, shape ``(q,)``, in the order of the ``phi`` columns;
            dropped features have weight 0.
        jacobian: the estimated Jacobian ``D``, ``(d, q)``.
        stderr: standard errors of ``D``, ``(d, q)``, or ``None`` when undefined.

    The other fields are those of the record of ``girl fit --json`` (``docs/formats.md``):
    :attr:`policy`, :attr:`bound`, :attr:`diagnostics`, :attr:`timing`, :attr:`kept`,
    :attr:`dropped`, :attr:`warnings`, ...; :meth:`to_dict` gives the whole record.
    """

    __slots__ = ("weights", "jacobian", "stderr", "_record_json", "_record")

    def __init__(self, native: Dict[str, Any]) -> None:
        self.weights: np.ndarray = native["weights"]
        self.jacobian: np.ndarray = native["jacobian"]
        self.stderr: Optional[np.ndarray] = native["stderr"]
        self._record_json: str = native["record_json"]
        self._record: Optional[Dict[str, Any]] = None

    def _get(self, key: str) -> Any:
        if self._record is None:
            self._record = json.loads(self._record_json)
        return self._record[key]

    @property
    def policy(self) -> Dict[str, Any]:
        """The policy used, as a policy-file dict, with ``theta`` (and its ``log_likelihood``
        when it was fitted by maximum likelihood)."""
        return self.to_dict()["policy"]

    @property
    def policy_fit(self) -> Optional[Dict[str, Any]]:
        """The maximum-likelihood fit's report (log-likelihood, iterations, convergence), or
        ``None`` when ``theta`` was given."""
        return self.to_dict()["policy_fit"]

    @property
    def bound(self) -> Dict[str, Any]:
        """The Theorem 2 bound on ``||w_E - w||_2`` at confidence ``1 - delta``
        (``bound_l2``, ``informative``, ...), or why it is unavailable (``reason``)."""
        return self.to_dict()["error_bound"]

    @property
    def diagnostics(self) -> Dict[str, Any]:
        """The solver's report (its ``mode``: ``pgirl``, ``fast``, ``reestimate`` or ``sigma``;
        Σ-GIRL's holds the statistic, the covariance of ``vec(D)`` and its χ² test)."""
        return self.to_dict()["diagnostics"]

    @property
    def test(self) -> Optional[Dict[str, Any]]:
        """Σ-GIRL's χ² test (``statistic``, ``dof``, ``p_value``, ``p_value_reason``), or
        ``None`` for the other solvers."""
        record = self.to_dict()
        if "statistic" not in record:
            return None
        return {k: record[k] for k in ("statistic", "dof", "p_value", "p_value_reason")}

    @property
    def timing(self) -> Dict[str, float]:
        """Seconds per stage: ``load`` (the arrays into a dataset), ``policy_fit``,
        ``gradient``, ``solve`` (with its parts ``preprocess`` and ``bound``)."""
        return self.to_dict()["timing_s"]

    @property
    def kept(self) -> List[int]:
        """The features the solver used."""
        return list(self._get("kept"))

    @property
    def dropped(self) -> List[Dict[str, Any]]:
        """The features removed by pre-processing, each with its rule."""
        return self.to_dict()["dropped"]

    @property
    def warnings(self) -> List[str]:
        """The estimator's notes."""
        return list(self._get("warnings"))

    @property
    def n_episodes(self) -> int:
        """``N``."""
        return int(self._get("n_episodes"))

    @property
    def algorithm(self) -> str:
        """``"pgirl"``, ``"girl"`` or ``"sigma-girl"``."""
        return str(self._get("algorithm"))

    @property
    def estimator(self) -> str:
        """The estimator's short name."""
        return str(self._get("estimator"))

    @property
    def gamma(self) -> float:
        """The discount."""
        return float(self._get("gamma"))

    def to_dict(self) -> Dict[str, Any]:
        """The record of ``girl fit --json`` for the same input (a new dict on every call)."""
        return json.loads(self._record_json)

    def __repr__(self) -> str:
        w = np.array2string(self.weights, precision=4, separator=", ")
        return (
            f"<girl.FitResult {self.algorithm}/{self.estimator} on {self.n_episodes} episodes: "
            f"weights {w}>"
        )


def _int_option(value: Any, name: str, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < low:
        raise ValueError(f"{name} must be at least {low}")
    return int(value)


def _float_option(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    return float(value)


def fit(
    obs: Any,
    acts: Any,
    phi: Any,
    episode_starts: Any,
    policy: Union[Mapping[str, Any], Policy],
    *,
    gamma: float,
    estimator: str = "gb",
    solver: str = "pgirl",
    terminal: Optional[Any] = None,
    selection: str = "sparsest",
    girl_mode: str = "fast",
    max_evals: int = 500,
    delta: float = 0.05,
    covariance: Optional[str] = None,
) -> FitResult:
    """Recover the reward weights the expert optimizes (PGIRL, GIRL or Σ-GIRL), as ``girl fit``.

    One call of the library path ``girl_solve::IrlProblem::solve``: the Jacobian ``D`` by
    ``estimator``, the feature pre-processing, the weights by ``solver``, the Theorem 2 error
    bound, each stage timed.

    Args:
        obs, acts, phi, episode_starts, terminal: the demonstrations (see the module docs).
        policy: the expert's policy model (dict in the policy-file schema, or a
            :class:`Policy`); without ``theta`` it is fitted by maximum likelihood first.
        gamma: the discount factor, in ``(0, 1]``.
        estimator: ``"r"``, ``"rb"``, ``"g"``, ``"gb"`` or ``"enac"``.
        solver: ``"pgirl"`` (the plane of the per-feature gradients), ``"girl"`` (the weights
            minimizing ``||D w||``) or ``"sigma-girl"`` (Σ-GIRL: ``D w`` weighted by the
            inverse covariance of ``vec(D)``, with a χ² test of the expert's optimality,
            docs/method.md §11).
        selection: PGIRL's choice in a null space of dimension > 1: ``"sparsest"`` or
            ``"max-expert-value"``.
        girl_mode: ``"fast"`` (GIRL on the cached ``D``) or ``"reestimate"`` (the
            paper-faithful search that re-estimates ``D`` at every evaluation).
        max_evals: the paper-faithful search's evaluation cap.
        delta: the Theorem 2 bound holds with probability ``1 - delta``.
        covariance: Σ-GIRL's covariance of ``vec(D)``: ``"sample"`` (the default),
            ``"diagonal"`` or ``"ledoit-wolf"``; only with ``solver="sigma-girl"``.

    Returns:
        A :class:`FitResult`; its ``to_dict()`` is the record of ``girl fit --json``.

    Raises:
        ValueError: bad input, with the ``girl`` command's message (options named as here).
        TypeError: an argument of the wrong type, or an unknown keyword.
    """
    native = _girl.fit(
        obs,
        acts,
        phi,
        episode_starts,
        terminal,
        _policy_json(policy),
        _gamma(gamma),
        _name(estimator, "estimator"),
        _name(solver, "solver"),
        _name(selection, "selection"),
        _name(girl_mode, "girl_mode"),
        _int_option(max_evals, "max_evals", low=1),
        _float_option(delta, "delta"),
        None if covariance is None else _name(covariance, "covariance"),
    )
    return FitResult(native)


class ClusterResult:
    """Agents grouped by the reward they pursue (:func:`cluster`), as ``girl cluster``.

    Attributes:
        agents: the agents' names, in the order given.
        labels: each agent's cluster, ``(M,)`` int64 (``argmax_k`` of its assignment); clusters
            are numbered by their first agent (agent 0 is in cluster 0, the next agent not in
            it opens cluster 1, ...).
        assignments: the soft assignments ``z_jk``, ``(M, K)``, rows summing to 1.
        weights: each cluster's reward weights ``omega_k`` on the simplex, ``(K, q)``.
        loss: ``sum_j min_k L_j(omega_k)``, the agents' Σ-GIRL losses at their best cluster.
        iterations: EM iterations of the best restart.
        converged: whether it stopped because no assignment moved by more than ``tolerance``
            (else at the iteration cap).
        restarts: every restart's ``first_agent``, ``loss``, ``iterations``, ``termination``.
        warnings: agents whose covariance needed a ridge, empty clusters.
    """

    __slots__ = (
        "agents",
        "labels",
        "assignments",
        "weights",
        "loss",
        "iterations",
        "converged",
        "restarts",
        "warnings",
        "_record_json",
    )

    def __init__(self, record_json: str) -> None:
        record = json.loads(record_json)
        self._record_json: str = record_json
        self.agents: List[str] = list(record["agents"])
        self.labels: np.ndarray = np.array(record["labels"], dtype=np.int64)
        # JSON holds every f64 exactly (shortest round-trip text), so these are the
        # library's numbers bit for bit.
        self.assignments: np.ndarray = np.array(record["assignments"], dtype=np.float64)
        self.weights: np.ndarray = np.array(record["weights"], dtype=np.float64)
        self.loss: float = float(record["loss"])
        self.iterations: int = int(record["iterations"])
        self.converged: bool = record["termination"] == "converged"
        self.restarts: List[Dict[str, Any]] = list(record["restarts"])
        self.warnings: List[str] = list(record["warnings"])

    def to_dict(self) -> Dict[str, Any]:
        """The record of ``girl cluster --json`` for the same agents (a new dict on every
        call)."""
        return json.loads(self._record_json)

    def __repr__(self) -> str:
        k = self.weights.shape[0]
        return (
            f"<girl.ClusterResult {len(self.agents)} agents in {k} cluster"
            f"{'' if k == 1 else 's'}: labels {self.labels.tolist()}, loss {self.loss:.6g}>"
        )


_DEMO_KEYS = ("obs", "acts", "phi", "episode_starts")


def _agent(j: int, agent: Any, gamma: Optional[float]) -> tuple:
    """The native form of agent ``j``: ``(gradients,)`` or the demonstration 7-tuple."""
    if isinstance(agent, Mapping):
        demos, policy = agent, agent.get("policy")
        if policy is None:
            raise TypeError(
                f"agents[{j}]: a demonstrations dict needs a 'policy' entry "
                "(or pass (demos, policy))"
            )
    elif isinstance(agent, tuple) and len(agent) == 2 and isinstance(agent[0], Mapping):
        demos, policy = agent
    else:
        return (agent,)
    missing = [k for k in _DEMO_KEYS if k not in demos]
    if missing:
        raise TypeError(f"agents[{j}]: the demonstrations lack {', '.join(missing)}")
    if gamma is None:
        stored = demos.get("gamma")
        if stored is None:
            raise ValueError(
                f"agents[{j}]: no discount: pass gamma=... or a 'gamma' entry with the "
                "demonstrations"
            )
        gamma = _gamma(stored)
    return (
        *(demos[k] for k in _DEMO_KEYS),
        demos.get("terminal"),
        _policy_json(policy),
        gamma,
    )


def cluster(
    agents: Sequence[Any],
    clusters: int,
    *,
    names: Optional[Sequence[str]] = None,
    gamma: Optional[float] = None,
    estimator: str = "gb",
    covariance: str = "ledoit-wolf",
    seed: int = 0,
    restarts: int = 5,
    temperature: float = 1.0,
    max_iterations: int = 100,
    tolerance: float = 1e-7,
) -> ClusterResult:
    """Group agents by the reward they pursue (IRL about multiple intentions), as
    ``girl cluster``.

    ``girl_solve::IntentionClustering`` (docs/method.md §11.4): EM over ``clusters`` reward
    weight vectors, each agent's Σ-GIRL loss ``L_j(omega)`` serving as its negative
    log-likelihood under a cluster's weights; soft assignments ``exp(-L/temperature)``,
    deterministic restarts.

    Args:
        agents: one entry per agent, each either its per-episode policy-gradient samples (an
            array ``N x d x q``: episodes x policy parameters x reward features, as
            ``girl cluster --gradients``), or its demonstrations with their policy (as
            ``--agent DEMOS:POLICY``): a ``(demos, policy)`` pair, or a demonstrations dict with
            a ``"policy"`` entry (what :func:`simulate_lqr` returns). ``demos`` is a dict of
            the arrays of :func:`fit` (``obs``, ``acts``, ``phi``, ``episode_starts``,
            optionally ``terminal`` and ``gamma``). Every agent needs the same ``q``.
        clusters: the number of intentions ``K``, between 1 and the number of agents.
        names: the agents' names in the record and in messages (default ``"agent 0"``, ...).
        gamma: the discount of every demonstration agent (else each one's ``"gamma"`` entry).
        estimator: the gradient estimator of demonstration agents (see :func:`jacobian`).
        covariance: the covariance of each agent's ``vec(D)``: ``"ledoit-wolf"`` (the
            default: with ``N <= d q`` episodes the sample covariance is singular),
            ``"sample"`` or ``"diagonal"``.
        seed: rotates which agents seed the deterministic EM restarts.
        restarts: the number of EM restarts.
        temperature: ``lambda`` of the soft assignments ``exp(-L / lambda)``.
        max_iterations: the EM iteration cap.
        tolerance: EM stops when no soft assignment moves by more than this.

    Returns:
        A :class:`ClusterResult`; its ``to_dict()`` is the record of ``girl cluster --json``
        (with ``names`` as the agents).

    Raises:
        ValueError: bad input, with the ``girl`` command's message (options named as here).
        TypeError: an argument of the wrong type.
    """
    if isinstance(agents, (str, bytes, Mapping)) or not isinstance(agents, Sequence):
        raise TypeError(f"agents must be a list of agents, got {type(agents).__name__}")
    if gamma is not None:
        gamma = _gamma(gamma)
    native_agents = [_agent(j, a, gamma) for j, a in enumerate(agents)]
    if gamma is not None and all(len(a) == 1 for a in native_agents):
        raise ValueError("gamma applies to demonstration agents, not to gradient arrays")
    if names is None:
        names = [f"agent {j}" for j in range(len(agents))]
    if not isinstance(clusters, bool) and isinstance(clusters, (int, np.integer)) and clusters < 0:
        raise ValueError(
            f"clusters must be between 1 and the number of agents ({len(agents)}), got {clusters}"
        )
    elif isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise TypeError("names must be a list of str")
    record_json = _girl.cluster(
        native_agents,
        list(names),
        _int_option(clusters, "clusters"),
        _name(estimator, "estimator"),
        _name(covariance, "covariance"),
        _int_option(seed, "seed"),
        _int_option(restarts, "restarts"),
        _float_option(temperature, "temperature"),
        _int_option(max_iterations, "max_iterations"),
        _float_option(tolerance, "tolerance"),
    )
    return ClusterResult(record_json)


def read_demos(path: Union[str, "os.PathLike[str]"]) -> Dict[str, np.ndarray]:
    """Read a demonstrations file: NumPy ``.npz`` (by extension) or CSV (``docs/formats.md``).

    Returns:
        ``{"obs": (T, n), "acts": (T, m), "phi": (T, q), "episode_starts": (N,) int64,
        "terminal": (N,) bool}``, ready for ``fit(**demos, policy=..., gamma=...)``.

    Raises:
        FileNotFoundError, PermissionError, OSError: the file cannot be opened.
        ValueError: the file is malformed (the message names the line and column, or the
            array).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__}")
    return dict(_girl.read_demos(os.fspath(path)))


def simulate_lqr(
    dim: int,
    weights: Sequence[float],
    episodes: int,
    seed: int,
    *,
    gamma: float = 0.9,
    horizon: int = 50,
    s0: float = -10.0,
    s0_uniform: Optional[float] = None,
    std: float = 1.0,
) -> Dict[str, Any]:
    """Demonstrations of the LQR expert optimal for ``weights`` (as ``girl simulate lqr``).

    The paper's multi-objective LQR (``docs/method.md`` §2): ``A = B = I``, ``dim`` objectives
    with ``epsilon = 0.1``, discount ``gamma``, episodes of ``horizon`` steps from
    ``s0 * ones(dim)`` (or each component ``U[-s0_uniform, s0_uniform]``); the expert acts with
    the discounted-Riccati gain and Gaussian noise ``std^2 I``. The same ``seed`` gives the same
    numbers as ``girl simulate lqr --seed``.

    Returns:
        The demonstration arrays of :func:`read_demos` plus ``"policy"`` (the expert as a
        policy-file dict) and ``"gamma"``.
    """
    native = _girl.simulate_lqr(
        dim, list(weights), episodes, seed, _gamma(gamma), horizon, s0, s0_uniform, std
    )
    out: Dict[str, Any] = {k: native[k] for k in ("obs", "acts", "phi", "episode_starts", "terminal")}
    out["policy"] = json.loads(native["policy_json"])
    out["gamma"] = float(gamma)
    return out


def _horizon(horizon: Any) -> Optional[int]:
    if isinstance(horizon, str) and horizon in ("inf", "infinite"):
        return None
    if isinstance(horizon, float) and math.isinf(horizon) and horizon > 0:
        return None
    if isinstance(horizon, (int, np.integer)) and not isinstance(horizon, bool):
        if horizon <= 0:
            raise ValueError(
                f"horizon must be a positive number of steps or 'inf', got {horizon}"
            )
        return int(horizon)
    raise TypeError(f"horizon must be an int or 'inf', got {horizon!r}")


def lqr_exact(
    dim: int,
    gains: Sequence[float],
    *,
    gamma: float = 0.9,
    horizon: Union[int, str, float] = 50,
    s0: float = -10.0,
    std: float = 1.0,
) -> Dict[str, np.ndarray]:
    """Exact values ``J_1..J_q`` and Jacobian ``dJ/dtheta`` of the LQR (as ``girl lqr exact``).

    For the diagonal Gaussian policy ``a_j ~ N(gains_j s_j, std^2)`` on the paper's LQR
    (``docs/method.md`` §2) from ``s0 * ones(dim)``, over ``horizon`` steps (an int) or the
    infinite horizon (``"inf"``).

    Returns:
        ``{"values": (q,), "jacobian": (d, q)}``.
    """
    values, jac = _girl.lqr_exact(dim, list(gains), _gamma(gamma), _horizon(horizon), s0, std)
    return {"values": values, "jacobian": jac}


def lqr_expert(dim: int, weights: Sequence[float], *, gamma: float = 0.9) -> np.ndarray:
    """The expert's gains ``k_1..k_n``: the discounted-Riccati optimal diagonal gain for
    ``weights`` on the paper's LQR (as ``girl lqr expert``)."""
    return _girl.lqr_expert(dim, list(weights), _gamma(gamma))

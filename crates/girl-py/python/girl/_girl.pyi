"""Stubs of the native half of the girl package (built from crates/girl-py/src): private,
positional, called only by girl/__init__.py, whose own annotations are the public API's types."""

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

def check_policy(policy_json: str) -> str: ...
def read_demos(path: str) -> Dict[str, npt.NDArray[Any]]: ...
def jacobian(
    obs: Any,
    acts: Any,
    phi: Any,
    episode_starts: Any,
    terminal: Optional[Any],
    policy_json: str,
    gamma: float,
    estimator: str,
) -> Dict[str, Any]: ...
def fit(
    obs: Any,
    acts: Any,
    phi: Any,
    episode_starts: Any,
    terminal: Optional[Any],
    policy_json: str,
    gamma: float,
    estimator: str,
    solver: str,
    selection: str,
    girl_mode: str,
    max_evals: int,
    delta: float,
    covariance: Optional[str],
) -> Dict[str, Any]: ...
def cluster(
    agents: List[Tuple[Any, ...]],
    names: List[str],
    clusters: int,
    estimator: str,
    covariance: str,
    seed: int,
    restarts: int,
    temperature: float,
    max_iterations: int,
    tolerance: float,
) -> str: ...
def simulate_lqr(
    dim: int,
    weights: Sequence[float],
    episodes: int,
    seed: int,
    gamma: float,
    horizon: int,
    s0: float,
    s0_uniform: Optional[float],
    std: float,
) -> Dict[str, Any]: ...
def lqr_exact(
    dim: int,
    gains: Sequence[float],
    gamma: float,
    horizon: Optional[int],
    s0: float,
    std: float,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
def lqr_expert(dim: int, weights: Sequence[float], gamma: float) -> npt.NDArray[np.float64]: ...

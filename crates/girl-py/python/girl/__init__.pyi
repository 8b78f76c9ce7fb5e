"""Type stubs of the girl package (gradient inverse reinforcement learning)."""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
__all__: List[str]

ArrayLike = npt.ArrayLike
PolicyLike = Union[Mapping[str, Any], "Policy"]
PathLike = Union[str, "os.PathLike[str]"]

class Policy:
    def __init__(self, spec: PolicyLike) -> None: ...
    @classmethod
    def from_json(cls, text: str) -> Policy: ...
    @classmethod
    def load(cls, path: PathLike) -> Policy: ...
    @classmethod
    def gaussian(
        cls,
        basis: Union[str, Mapping[str, Any]],
        covariance: ArrayLike,
        theta: Optional[ArrayLike] = None,
    ) -> Policy: ...
    @classmethod
    def gibbs(
        cls,
        basis: Union[str, Mapping[str, Any]],
        n_actions: int,
        temperature: float = 1.0,
        reference: Optional[int] = None,
        theta: Optional[ArrayLike] = None,
    ) -> Policy: ...
    @property
    def kind(self) -> str: ...
    @property
    def theta(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def needs_fit(self) -> bool: ...
    def to_dict(self) -> Dict[str, Any]: ...
    def to_json(self) -> str: ...
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

class JacobianResult:
    jacobian: npt.NDArray[np.float64]
    stderr: Optional[npt.NDArray[np.float64]]
    covariances: Optional[npt.NDArray[np.float64]]
    n_episodes: int
    estimator: str
    warnings: List[str]
    @property
    def policy(self) -> Dict[str, Any]: ...
    def to_dict(self) -> Dict[str, Any]: ...

class FitResult:
    weights: npt.NDArray[np.float64]
    jacobian: npt.NDArray[np.float64]
    stderr: Optional[npt.NDArray[np.float64]]
    @property
    def policy(self) -> Dict[str, Any]: ...
    @property
    def policy_fit(self) -> Optional[Dict[str, Any]]: ...
    @property
    def bound(self) -> Dict[str, Any]: ...
    @property
    def diagnostics(self) -> Dict[str, Any]: ...
    @property
    def timing(self) -> Dict[str, float]: ...
    @property
    def kept(self) -> List[int]: ...
    @property
    def dropped(self) -> List[Dict[str, Any]]: ...
    @property
    def warnings(self) -> List[str]: ...
    @property
    def n_episodes(self) -> int: ...
    @property
    def algorithm(self) -> str: ...
    @property
    def estimator(self) -> str: ...
    @property
    def gamma(self) -> float: ...
    def to_dict(self) -> Dict[str, Any]: ...

def fit(
    obs: ArrayLike,
    acts: ArrayLike,
    phi: ArrayLike,
    episode_starts: ArrayLike,
    policy: PolicyLike,
    *,
    gamma: float,
    estimator: str = "gb",
    solver: str = "pgirl",
    terminal: Optional[ArrayLike] = None,
    selection: str = "sparsest",
    girl_mode: str = "fast",
    max_evals: int = 500,
    delta: float = 0.05,
) -> FitResult: ...
def jacobian(
    obs: ArrayLike,
    acts: ArrayLike,
    phi: ArrayLike,
    episode_starts: ArrayLike,
    policy: PolicyLike,
    *,
    gamma: float,
    estimator: str = "gb",
    terminal: Optional[ArrayLike] = None,
) -> JacobianResult: ...
def read_demos(path: PathLike) -> Dict[str, npt.NDArray[Any]]: ...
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
) -> Dict[str, Any]: ...
def lqr_exact(
    dim: int,
    gains: Sequence[float],
    *,
    gamma: float = 0.9,
    horizon: Union[int, str, float] = 50,
    s0: float = -10.0,
    std: float = 1.0,
) -> Dict[str, npt.NDArray[np.float64]]: ...
def lqr_expert(
    dim: int, weights: Sequence[float], *, gamma: float = 0.9
) -> npt.NDArray[np.float64]: ...

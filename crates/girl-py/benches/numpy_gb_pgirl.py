"""GB + PGIRL + the Theorem 2 bound on the paper's LQR, 1000 episodes x 50 steps, in 5-D and
20-D: `girl.fit` against the vectorized NumPy reference of tests/numpy_reference.py (the same
numbers to ~1e-15, checked here and in tests/test_numpy_reference.py).

Threads come from the environment: RAYON_NUM_THREADS for girl, OPENBLAS_NUM_THREADS for
NumPy's BLAS (both default to every core). docs/performance.md quotes
    python crates/girl-py/benches/numpy_gb_pgirl.py
    RAYON_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python crates/girl-py/benches/numpy_gb_pgirl.py
Run after `pip install ./crates/girl-py`."""

import os
import sys
import time
from pathlib import Path

import numpy as np

import girl

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import numpy_reference as ref  # noqa: E402

WEIGHTS = {
    5: [0.0188, 0.2683, 0.0816, 0.5197, 0.1116],  # Table 1's 5-D weights, as the Rust benches
    20: list(np.full(20, 1 / 20)),
}
ROUNDS = {5: 300, 20: 100}


def stats(ms):
    return f"min {np.min(ms):7.3f} ms, median {np.median(ms):7.3f} ms"


print(
    f"threads: RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'all')}, "
    f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'all')}; "
    f"numpy {np.__version__}"
)
for dim, w in WEIGHTS.items():
    sim = girl.simulate_lqr(dim, w, 1000, 1, gamma=0.9, horizon=50)
    args = (sim["obs"], sim["acts"], sim["phi"], sim["episode_starts"])
    policy = girl.Policy(sim["policy"])
    theta = np.array(sim["policy"]["theta"])
    covariance = np.array(sim["policy"]["covariance"])
    ours = girl.fit(*args, policy, gamma=0.9, estimator="gb", solver="pgirl")
    theirs = ref.fit(sim["obs"], sim["acts"], sim["phi"], sim["episode_starts"], theta, covariance, 0.9)
    err = np.abs(ours.jacobian - theirs["jacobian"]).max() / np.abs(theirs["jacobian"]).max()
    assert err < 1e-12 and np.abs(ours.weights - theirs["weights"]).max() < 1e-12, err
    wall, stages, numpy_ms = [], [], []
    for _ in range(ROUNDS[dim]):
        t = time.perf_counter()
        r = girl.fit(*args, policy, gamma=0.9, estimator="gb", solver="pgirl")
        wall.append(time.perf_counter() - t)
        stages.append(r.timing["gradient"] + r.timing["solve"])
        t = time.perf_counter()
        ref.fit(sim["obs"], sim["acts"], sim["phi"], sim["episode_starts"], theta, covariance, 0.9)
        numpy_ms.append(time.perf_counter() - t)
    wall, stages, numpy_ms = (np.array(v) * 1e3 for v in (wall, stages, numpy_ms))
    print(f"{dim:2d}-D x 1000 (max relative difference of D {err:.1e}):")
    print(f"  {'girl.fit wall':>26}: {stats(wall)}")
    print(f"  {'girl gradient + solve':>26}: {stats(stages)}")
    print(f"  {'NumPy reference':>26}: {stats(numpy_ms)}")
    print(f"  {'NumPy / girl.fit wall':>26}: {np.median(numpy_ms / wall):.1f}x (median per pair)")

"""Time girl.fit on the 5-D x 1000-episode LQR of the girl-solve `problem` bench (GB, PGIRL,
theta given): the call's wall time against the library's own stages inside it
(timing_s.gradient + timing_s.solve, what `IrlProblem::solve` does), and the stages before it
(load: the arrays into a Dataset, borrowed when C-contiguous float64; policy_fit: the policy built
from its dict, `PolicySpec::build_for_estimation`), which a Rust user pays too (criterion
`user_path_gb_1000ep/pgirl/5`).
Run after `pip install ./crates/girl-py`: python crates/girl-py/benches/fit_lqr5.py"""

import time

import numpy as np

import girl

w = [0.0188, 0.2683, 0.0816, 0.5197, 0.1116]  # Table 1's 5-D weights, as the Rust bench
sim = girl.simulate_lqr(5, w, 1000, 1, gamma=0.9, horizon=50)
args = (sim["obs"], sim["acts"], sim["phi"], sim["episode_starts"])
assert all(a.flags.c_contiguous and a.dtype == np.float64 for a in args[:3])
policy = girl.Policy(sim["policy"])
rows = []
for _ in range(300):
    t = time.perf_counter()
    r = girl.fit(*args, policy, gamma=0.9, estimator="gb", solver="pgirl")
    wall = time.perf_counter() - t
    tm = r.timing
    rows.append((wall, tm["gradient"] + tm["solve"], tm["load"], tm["policy_fit"]))
rows = np.array(rows) * 1e3
for name, col in zip(["girl.fit wall", "gradient + solve", "load", "policy_fit"], rows.T):
    print(f"{name:>18}: min {col.min():7.3f} ms, median {np.median(col):7.3f} ms")
rest = rows[:, 0] - rows[:, 1:].sum(axis=1)
print(f"{'rest (conversion, record)':>18}: min {rest.min():7.3f} ms")
# Per call, so that the machine's load (which varies between calls far more than within one)
# cancels: what girl.fit adds over the Rust user's path (load + policy_fit + gradient + solve,
# the stages `user_path_gb_1000ep/pgirl/5` runs) and over `IrlProblem::solve` alone.
user_path = rows[:, 1:].sum(axis=1)
for name, base in [("Rust user's path", user_path), ("IrlProblem::solve", rows[:, 1])]:
    extra = (rows[:, 0] - base) / base * 100
    q25, q50, q75 = np.percentile(extra, [25, 50, 75])
    print(f"{'over ' + name:>26}: +{q50:5.1f} % median (quartiles +{q25:.1f} %, +{q75:.1f} %)")

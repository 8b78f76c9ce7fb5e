"""Writes the .npz fixtures read by girl-mdp's tests (run with numpy installed; outputs committed)."""
import numpy as np

# Three episodes of lengths 2, 3, 1; n = 2, m = 1, q = 2; the last episode is terminal.
obs = np.array([[0.5, -1.0], [1.5, 2.0], [0.0, 0.25], [1e-3, 3.0], [7.0, -7.0], [2.0, 2.0]])
acts = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
phi = np.array([[-1.0, -2.0], [-3.0, -4.0], [-5.0, -6.0], [-7.0, -8.0], [-9.0, -10.0], [-11.0, -12.0]])
terminal = np.array([False, False, True])
np.savez("demos_starts.npz", obs=obs, acts=acts, phi=phi, episode_starts=np.array([0, 2, 5]), terminal=terminal)
np.savez_compressed("demos_indices_compressed.npz", obs=np.asfortranarray(obs), acts=acts.astype(np.float32).reshape(-1, 1),
                    phi=phi, indices=np.array([2, 5], dtype=np.int32), terminal=terminal.astype(np.int64))
bad = obs.copy(); bad[3, 1] = np.nan
np.savez("demos_nan.npz", obs=bad, acts=acts, phi=phi, episode_starts=np.array([0, 2, 5]))
np.savez("demos_missing_phi.npz", obs=obs, acts=acts, episode_starts=np.array([0, 2, 5]))
np.savez("demos_bad_starts.npz", obs=obs, acts=acts, phi=phi, episode_starts=np.array([0, 5, 2]))

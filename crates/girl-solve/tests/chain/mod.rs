//! A deterministic chain MDP with known optimal policies, shared by the LSPI and baseline
//! tests: states `0..N` (stored as `[x]`), actions 0 = left, 1 = stay, 2 = right (clipped at
//! the ends); with `terminal_goal` the last state is an absorbing, terminal goal, otherwise
//! nothing is terminal.

#![allow(dead_code)]

use girl_mdp::{Dataset, DatasetBuilder};
use girl_policy::StateBasis;
use girl_solve::Transitions;

/// Tabular features: `ψ(s) = e_s` (optionally followed by a constant).
#[derive(Debug, Clone, PartialEq)]
pub struct OneHot {
    pub n: usize,
    pub constant: bool,
}

impl StateBasis for OneHot {
    fn state_dim(&self) -> usize {
        1
    }
    fn dim(&self) -> usize {
        self.n + usize::from(self.constant)
    }
    fn evaluate(&self, state: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        out[state[0] as usize] = 1.0;
        if self.constant {
            out[self.n] = 1.0;
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Chain {
    pub n: usize,
    pub gamma: f64,
    pub terminal_goal: bool,
}

impl Chain {
    pub const N_ACTIONS: usize = 3;

    pub fn goal(&self) -> usize {
        self.n - 1
    }

    /// States that are not absorbing.
    pub fn live_states(&self) -> usize {
        if self.terminal_goal {
            self.n - 1
        } else {
            self.n
        }
    }

    fn is_terminal(&self, s: usize) -> bool {
        self.terminal_goal && s == self.goal()
    }

    pub fn step(&self, s: usize, a: usize) -> usize {
        match a {
            0 => s.saturating_sub(1),
            1 => s,
            _ => (s + 1).min(self.n - 1),
        }
    }

    pub fn basis(&self) -> OneHot {
        OneHot {
            n: self.n,
            constant: false,
        }
    }

    /// Every (non-goal state, action) pair once.
    pub fn all_pairs(&self) -> Transitions {
        let (mut s, mut a, mut s2, mut t) = (vec![], vec![], vec![], vec![]);
        for x in 0..self.live_states() {
            for act in 0..Self::N_ACTIONS {
                let y = self.step(x, act);
                s.push(x as f64);
                a.push(act);
                s2.push(y as f64);
                t.push(self.is_terminal(y));
            }
        }
        Transitions::new(1, s, a, s2, t).unwrap()
    }

    /// Optimal Q by value iteration for the state reward `r` (one value per state) with the
    /// goal absorbing: `V(goal) = r(goal)/(1 − γ)`.
    pub fn q_star(&self, r: &[f64]) -> Vec<[f64; 3]> {
        let g = self.live_states();
        let mut v = vec![0.0; self.n];
        if self.terminal_goal {
            v[g] = r[g] / (1.0 - self.gamma);
        }
        let mut q = vec![[0.0; 3]; self.n];
        for _ in 0..5000 {
            for x in 0..g {
                for a in 0..3 {
                    q[x][a] = r[x] + self.gamma * v[self.step(x, a)];
                }
            }
            for x in 0..g {
                v[x] = q[x].iter().copied().fold(f64::NEG_INFINITY, f64::max);
            }
        }
        q
    }

    /// Q of the uniform random policy (iterative evaluation).
    pub fn q_uniform(&self, r: &[f64]) -> Vec<[f64; 3]> {
        let g = self.live_states();
        let mut v = vec![0.0; self.n];
        if self.terminal_goal {
            v[g] = r[g] / (1.0 - self.gamma);
        }
        let mut q = vec![[0.0; 3]; self.n];
        for _ in 0..5000 {
            for x in 0..g {
                for a in 0..3 {
                    q[x][a] = r[x] + self.gamma * v[self.step(x, a)];
                }
            }
            for x in 0..g {
                v[x] = q[x].iter().sum::<f64>() / 3.0;
            }
        }
        q
    }

    /// Greedy actions of a Q table where they are unique (None on ties within `tol`).
    pub fn greedy(q: &[[f64; 3]], tol: f64) -> Vec<Option<usize>> {
        q.iter()
            .map(|row| {
                let best = (0..3).fold(0, |b, a| if row[a] > row[b] { a } else { b });
                let ties = (0..3).filter(|&a| row[best] - row[a] <= tol).count();
                (ties == 1).then_some(best)
            })
            .collect()
    }

    /// Episodes of the deterministic policy `pi` from each start, at most `max_len` steps,
    /// with the state's one-hot vector as reward features; returns the dataset and the final
    /// states.
    pub fn demonstrations(
        &self,
        pi: &[usize],
        starts: &[usize],
        max_len: usize,
    ) -> (Dataset<'static>, Vec<f64>) {
        let mut b = DatasetBuilder::new(1, 1, self.n);
        let mut finals = vec![];
        for &s0 in starts {
            let mut x = s0;
            let mut terminal = false;
            for _ in 0..max_len {
                let a = pi[x];
                let mut phi = vec![0.0; self.n];
                phi[x] = 1.0;
                b.push_step(&[x as f64], &[a as f64], &phi).unwrap();
                x = self.step(x, a);
                if self.is_terminal(x) {
                    terminal = true;
                    break;
                }
            }
            b.end_episode(terminal).unwrap();
            finals.push(x as f64);
        }
        (b.build().unwrap(), finals)
    }
}

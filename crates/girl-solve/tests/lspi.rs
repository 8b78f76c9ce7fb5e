//! LSPI / LSTDQ on a chain MDP whose optimal policies are known (docs/method.md §8 "Solving a
//! recovered reward").

mod chain;

use chain::Chain;
use girl_solve::{Lspi, LspiTermination, Transitions};

const CHAIN: Chain = Chain {
    n: 8,
    gamma: 0.9,
    terminal_goal: true,
};

fn q_of(weights: &[f64], x: usize, a: usize) -> f64 {
    weights[a * CHAIN.n + x]
}

fn check_against(reward: &[f64], expected: &[[f64; 3]], weights: &[f64], tol: f64) {
    for x in 0..CHAIN.goal() {
        for a in 0..3 {
            let (got, want) = (q_of(weights, x, a), expected[x][a]);
            assert!(
                (got - want).abs() <= tol * want.abs().max(1.0),
                "Q({x}, {a}) = {got}, expected {want} (reward {reward:?})"
            );
        }
    }
}

#[test]
fn goal_reward_gives_the_always_right_policy_and_the_optimal_q() {
    let mut r = vec![0.0; CHAIN.n];
    r[CHAIN.goal()] = 1.0;
    let problem = Lspi::new(0.9)
        .prepare(&CHAIN.all_pairs(), &CHAIN.basis(), 3)
        .unwrap();
    let out = problem
        .solve(&|s: &[f64], _a: usize| r[s[0] as usize])
        .unwrap();
    assert_eq!(out.termination, LspiTermination::PolicyStable);
    assert!(out.iterations <= 10, "{out:?}");
    // The absorbing goal: Q(goal − 1, right) = γ·r(goal)/(1 − γ) = 9.
    assert!((q_of(&out.weights, CHAIN.goal() - 1, 2) - 9.0).abs() < 1e-4);
    check_against(&r, &CHAIN.q_star(&r), &out.weights, 1e-4);
    let pi = problem.greedy_policy(out.weights.clone()).unwrap();
    for x in 0..CHAIN.goal() {
        assert_eq!(pi.action(&[x as f64]), 2, "state {x}");
    }
}

#[test]
fn interior_reward_peak_is_reached_and_kept() {
    // Reward at state 2: go there and stay; the goal pays nothing.
    let mut r = vec![0.0; CHAIN.n];
    r[2] = 1.0;
    r[5] = 0.2;
    let problem = Lspi::new(0.9)
        .prepare(&CHAIN.all_pairs(), &CHAIN.basis(), 3)
        .unwrap();
    let out = problem
        .solve(&|s: &[f64], _a: usize| r[s[0] as usize])
        .unwrap();
    assert!(!out.hit_cap());
    let q = CHAIN.q_star(&r);
    check_against(&r, &q, &out.weights, 1e-4);
    let pi = problem.greedy_policy(out.weights).unwrap();
    for (x, best) in Chain::greedy(&q, 1e-9)
        .into_iter()
        .enumerate()
        .take(CHAIN.goal())
    {
        if let Some(best) = best {
            assert_eq!(pi.action(&[x as f64]), best, "state {x}");
        }
    }
    assert_eq!(pi.action(&[2.0]), 1);
    assert_eq!(pi.action(&[0.0]), 2);
    assert_eq!(pi.action(&[4.0]), 0);
}

#[test]
fn iteration_zero_evaluates_the_uniform_random_policy() {
    let r: Vec<f64> = (0..CHAIN.n).map(|x| (x as f64 * 0.7).sin()).collect();
    let problem = Lspi::new(0.9)
        .with_max_iterations(0)
        .prepare(&CHAIN.all_pairs(), &CHAIN.basis(), 3)
        .unwrap();
    let out = problem
        .solve(&|s: &[f64], _a: usize| r[s[0] as usize])
        .unwrap();
    assert_eq!(out.iterations, 0);
    check_against(&r, &CHAIN.q_uniform(&r), &out.weights, 1e-4);
}

#[test]
fn state_action_rewards_and_ties() {
    // A zero reward: every Q is 0, ties go to the lowest action, the policy is stable at once.
    let problem = Lspi::new(0.9)
        .prepare(&CHAIN.all_pairs(), &CHAIN.basis(), 3)
        .unwrap();
    let out = problem.solve(&|_: &[f64], _: usize| 0.0).unwrap();
    assert!(out.weights.iter().all(|w| *w == 0.0));
    assert!(!out.hit_cap());
    let pi = problem.greedy_policy(out.weights).unwrap();
    assert_eq!(pi.action(&[3.0]), 0);
    // A state-action reward paying for "stay" everywhere: staying is optimal.
    let out = problem
        .solve(&|_: &[f64], a: usize| if a == 1 { 1.0 } else { 0.0 })
        .unwrap();
    let pi = problem.greedy_policy(out.weights).unwrap();
    for x in 0..CHAIN.goal() {
        assert_eq!(pi.action(&[x as f64]), 1);
    }
}

#[test]
fn duplicated_samples_and_the_iteration_cap() {
    // Duplicating every sample leaves the fixed point unchanged (up to the ridge).
    let base = CHAIN.all_pairs();
    let n = base.len();
    let idx: Vec<usize> = (0..2 * n).map(|i| i % n).collect();
    let dup = Transitions::new(
        1,
        idx.iter().map(|&i| base.state(i)[0]).collect(),
        idx.iter().map(|&i| base.action(i)).collect(),
        idx.iter().map(|&i| base.next_state(i)[0]).collect(),
        idx.iter().map(|&i| base.is_terminal(i)).collect(),
    )
    .unwrap();
    let mut r = [0.0; CHAIN.n];
    r[CHAIN.goal()] = 1.0;
    let reward = |s: &[f64], _a: usize| r[s[0] as usize];
    let a = Lspi::new(0.9)
        .prepare(&base, &CHAIN.basis(), 3)
        .unwrap()
        .solve(&reward)
        .unwrap();
    let b = Lspi::new(0.9)
        .prepare(&dup, &CHAIN.basis(), 3)
        .unwrap()
        .solve(&reward)
        .unwrap();
    for (x, y) in a.weights.iter().zip(&b.weights) {
        assert!((x - y).abs() < 1e-4, "{x} {y}");
    }
    let capped = Lspi::new(0.9)
        .with_max_iterations(1)
        .prepare(&base, &CHAIN.basis(), 3)
        .unwrap()
        .solve(&reward)
        .unwrap();
    assert_eq!(capped.termination, LspiTermination::IterationCap);
    assert!(capped.hit_cap());
    // Bad inputs are typed errors.
    assert!(Lspi::new(1.0).prepare(&base, &CHAIN.basis(), 3).is_err());
    assert!(Lspi::new(0.9).prepare(&base, &CHAIN.basis(), 2).is_err());
    let p = Lspi::new(0.9).prepare(&base, &CHAIN.basis(), 3).unwrap();
    assert!(p.solve(&|_: &[f64], _: usize| f64::NAN).is_err());
    assert!(p.solve_rewards(&[0.0], &[0.0]).is_err());
}

#[test]
fn transitions_from_episodes_link_next_states_and_actions() {
    let pi = vec![2; CHAIN.n];
    let (data, finals) = CHAIN.demonstrations(&pi, &[0, 4, 1], 3);
    let tr = Transitions::from_episodes(&data, &finals).unwrap();
    assert_eq!(tr.len(), data.total_steps());
    // Episode from 0: 0 → 1 → 2 → 3 (truncated after 3 steps, not terminal).
    assert_eq!(tr.next_state(0), &[1.0]);
    assert_eq!(tr.next_action(0), Some(2));
    assert_eq!(tr.next_state(2), &[3.0]);
    assert_eq!(tr.next_action(2), None);
    assert!(!tr.is_terminal(2));
    // Episode from 4: 4 → 5 → 6 → 7 = goal, terminal.
    assert_eq!(tr.next_state(5), &[7.0]);
    assert!(tr.is_terminal(5));
    assert!(Transitions::from_episodes(&data, &finals[..2]).is_err());
}

//! The mountain-car baselines (docs/method.md §8) on a chain MDP where the expert ("always right") is
//! optimal for a known reward: each recovered reward must make the expert's actions greedy,
//! under LSPI and under exact value iteration.

mod chain;

use chain::{Chain, OneHot};
use girl_mdp::{ActionSampler, DatasetBuilder};
use girl_solve::{
    Csi, GreedyPolicy, LargeMarginClassifier, LinearStateActionReward, LinearStateReward, Lspi,
    RelativeEntropyIrl, Reward, Scirl, Transitions, discounted_feature_counts,
    expert_feature_expectations,
};
use rand::RngExt;

const OPEN: Chain = Chain {
    n: 8,
    gamma: 0.9,
    terminal_goal: false,
};
const GOAL: Chain = Chain {
    n: 8,
    gamma: 0.9,
    terminal_goal: true,
};
const RIGHT: usize = 2;

fn expert(chain: &Chain) -> (girl_mdp::Dataset<'static>, Transitions) {
    let pi = vec![RIGHT; chain.n];
    let starts: Vec<usize> = (0..chain.live_states()).collect();
    let (data, finals) = chain.demonstrations(&pi, &starts, 12);
    let tr = Transitions::from_episodes(&data, &finals).unwrap();
    (data, tr)
}

/// The greedy policy of LSPI on all (state, action) pairs for `reward` goes right in every
/// state left of the end.
fn assert_lspi_goes_right<R: Reward>(chain: &Chain, reward: &R, what: &str) {
    let problem = Lspi::new(chain.gamma)
        .prepare(&chain.all_pairs(), &chain.basis(), 3)
        .unwrap();
    let out = problem.solve(reward).unwrap();
    assert!(!out.hit_cap(), "{what}: {out:?}");
    let pi = problem.greedy_policy(out.weights).unwrap();
    for x in 0..chain.n - 1 {
        assert_eq!(pi.action(&[x as f64]), RIGHT, "{what}: state {x}");
    }
}

/// Value iteration on a recovered state reward: right is optimal left of the end.
fn assert_vi_goes_right(chain: &Chain, r: &[f64], what: &str) {
    let q = chain.q_star(r);
    for x in 0..chain.n - 1 {
        let best = q[x].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(
            q[x][RIGHT] >= best - 1e-9,
            "{what}: state {x}, Q = {:?}, r = {r:?}",
            q[x]
        );
    }
}

#[test]
fn classifier_clones_the_expert() {
    let (_, tr) = expert(&OPEN);
    let fit = LargeMarginClassifier::new()
        .fit_transitions(&tr, &OPEN.basis(), 3)
        .unwrap();
    assert_eq!(fit.training_accuracy, 1.0);
    let pi = GreedyPolicy::new(OPEN.basis(), 3, fit.theta.clone()).unwrap();
    for x in 0..OPEN.n {
        assert_eq!(pi.action(&[x as f64]), RIGHT, "state {x}");
    }
    // Block and dense representations of the same features give the same fit.
    let k = OPEN.n;
    let n = tr.len();
    let mut dense = vec![0.0; n * 3 * 3 * k];
    for i in 0..n {
        let x = tr.state(i)[0] as usize;
        for a in 0..3 {
            dense[(i * 3 + a) * 3 * k + a * k + x] = 1.0;
        }
    }
    let fit_dense = LargeMarginClassifier::new()
        .fit_dense(&dense, 3 * k, 3, tr.actions())
        .unwrap();
    for (x, y) in fit.theta.iter().zip(&fit_dense.theta) {
        assert!((x - y).abs() < 1e-12);
    }
    // The objective decreases with iterations (sub-gradient with averaging).
    let short = LargeMarginClassifier::new()
        .iterations(10)
        .fit_transitions(&tr, &OPEN.basis(), 3)
        .unwrap();
    assert!(fit.objective <= short.objective + 1e-12);
    assert!(
        LargeMarginClassifier::new()
            .lambda(0.0)
            .fit_transitions(&tr, &OPEN.basis(), 3)
            .is_err()
    );
    assert!(
        LargeMarginClassifier::new()
            .fit_transitions(&tr, &OPEN.basis(), 2)
            .is_err()
    );
}

#[test]
fn scirl_reward_makes_the_expert_greedy() {
    for chain in [OPEN, GOAL] {
        let (_, tr) = expert(&chain);
        let fit = Scirl::new(chain.gamma)
            .fit(&tr, &chain.basis(), &chain.basis(), 3)
            .unwrap();
        assert_eq!(fit.reward_weights.len(), chain.n);
        assert_eq!(fit.classifier.training_accuracy, 1.0);
        let reward = LinearStateReward::new(chain.basis(), fit.reward_weights.clone()).unwrap();
        let what = format!("SCIRL, terminal goal {}", chain.terminal_goal);
        assert_lspi_goes_right(&chain, &reward, &what);
        assert_vi_goes_right(&chain, &fit.reward_weights, &what);
        // LSTD-μ on the open chain: μ(s, right) = Σ_t γᵗ e_{min(s+t, 7)}, exact with tabular
        // features and on-policy next actions (up to the ridge), for states whose successor's
        // next action is known.
        if !chain.terminal_goal {
            let q = chain.n;
            let i = 0; // start 0, step 0: state 0
            let mu = &fit.feature_expectations[i * q..(i + 1) * q];
            for (c, &m) in mu.iter().enumerate() {
                let exact = if c < 7 {
                    0.9f64.powi(c as i32)
                } else {
                    0.9f64.powi(7) / 0.1
                };
                assert!((m - exact).abs() < 1e-3, "mu[{c}] = {m}, exact {exact}");
            }
        }
    }
}

#[test]
fn csi_reward_makes_the_expert_greedy() {
    for chain in [OPEN, GOAL] {
        let (_, tr) = expert(&chain);
        let fit = Csi::new(chain.gamma).fit(&tr, &chain.basis(), 3).unwrap();
        assert!(fit.targets.iter().all(|t| *t > fit.heuristic_target));
        let reward =
            LinearStateActionReward::new(chain.basis(), 3, fit.reward_weights.clone()).unwrap();
        // The regression reproduces the targets (tabular features, ridge 1e-5).
        for i in 0..tr.len() {
            let r = reward.reward(tr.state(i), tr.action(i));
            let x = tr.state(i)[0] as usize;
            let same: Vec<f64> = (0..tr.len())
                .filter(|&j| tr.state(j)[0] as usize == x)
                .map(|j| fit.targets[j])
                .collect();
            let mean = same.iter().sum::<f64>() / same.len() as f64;
            assert!((r - mean).abs() < 1e-3, "sample {i}: {r} vs {mean}");
            for b in 0..3 {
                if b != tr.action(i) {
                    let rb = reward.reward(tr.state(i), b);
                    assert!((rb - fit.heuristic_target).abs() < 1e-3);
                }
            }
        }
        assert_lspi_goes_right(
            &chain,
            &reward,
            &format!("CSI, terminal goal {}", chain.terminal_goal),
        );
        // Reusing a fitted classifier gives the same reward.
        let clf = LargeMarginClassifier::new()
            .fit_transitions(&tr, &chain.basis(), 3)
            .unwrap();
        let again = Csi::new(chain.gamma)
            .fit_with_classifier(&tr, &chain.basis(), 3, clf)
            .unwrap();
        assert_eq!(again.reward_weights, fit.reward_weights);
    }
}

#[test]
fn relative_entropy_irl_reward_makes_the_expert_greedy() {
    let (data, _) = expert(&OPEN);
    let mu_e = expert_feature_expectations(&data, OPEN.gamma).unwrap();
    // Sampling policy: uniformly random actions from uniform starts, 12 steps.
    let mut rng = girl_mdp::rng::stream(4, 0);
    let mut b = DatasetBuilder::new(1, 1, OPEN.n);
    for _ in 0..300 {
        let mut x = rng.random_range(0..OPEN.n);
        for _ in 0..12 {
            let a = rng.random_range(0..3);
            let mut phi = vec![0.0; OPEN.n];
            phi[x] = 1.0;
            b.push_step(&[x as f64], &[a as f64], &phi).unwrap();
            x = OPEN.step(x, a);
        }
        b.end_episode(false).unwrap();
    }
    let sampled = discounted_feature_counts(&b.build().unwrap(), OPEN.gamma).unwrap();
    let fit = RelativeEntropyIrl::new().fit(&mu_e, &sampled).unwrap();
    assert!(fit.effective_sample_size >= 1.0);
    // The reward grows towards the end of the chain, where the expert spends its time.
    assert!(fit.reward_weights[7] > fit.reward_weights[0]);
    let reward = LinearStateReward::new(OPEN.basis(), fit.reward_weights.clone()).unwrap();
    assert_lspi_goes_right(&OPEN, &reward, "REIRL");
    assert_vi_goes_right(&OPEN, &fit.reward_weights, "REIRL");
    // The ascent increases the dual objective θᵀμ_E − log mean exp(θᵀf).
    let dual = |theta: &[f64]| {
        let q = theta.len();
        let scores: Vec<f64> = sampled
            .chunks(q)
            .map(|f| f.iter().zip(theta).map(|(a, b)| a * b).sum::<f64>())
            .collect();
        let m = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lse =
            m + (scores.iter().map(|s| (s - m).exp()).sum::<f64>() / scores.len() as f64).ln();
        theta.iter().zip(&mu_e).map(|(a, b)| a * b).sum::<f64>() - lse
    };
    assert!(dual(&fit.reward_weights) > dual(&[0.0; OPEN.n]));
    assert!(RelativeEntropyIrl::new().fit(&mu_e, &sampled[..5]).is_err());
    assert!(
        RelativeEntropyIrl::new()
            .step(0.0)
            .fit(&mu_e, &sampled)
            .is_err()
    );
}

#[test]
fn greedy_policy_is_an_action_sampler() {
    let pi = GreedyPolicy::new(
        OneHot {
            n: 2,
            constant: true,
        },
        2,
        vec![0.0, 1.0, 0.0, 1.0, 0.0, 0.0],
    )
    .unwrap();
    let mut a = [0.0];
    let mut rng = girl_mdp::rng::stream(1, 1);
    pi.sample_action(&[1.0], &mut rng, &mut a);
    assert_eq!(a, [0.0]);
    pi.sample_action(&[0.0], &mut rng, &mut a);
    assert_eq!(a, [1.0]);
    let tie = GreedyPolicy::new(pi.basis().clone(), 2, vec![0.5, 1.0, 0.0, 0.5, 1.0, 0.0]).unwrap();
    tie.sample_action(&[1.0], &mut rng, &mut a);
    assert_eq!(a, [0.0], "ties go to the lowest action");
}

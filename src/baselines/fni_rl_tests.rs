//! FNI-RL's learner tests: the single backward pass against two, the frozen members renewed
//! by a fit, and (ignored, by hand) the solver update's timing.

use super::*;
use crate::baselines::replay::Step;

fn grads_of(store: &candle_core::backprop::GradStore, p: &Params) -> Vec<f32> {
    p.vars().iter().flat_map(|v| values(store.get(v.as_tensor()).expect("a gradient")).unwrap()).collect()
}

fn close(x: &[f32], y: &[f32]) -> bool {
    let scale = y.iter().fold(0f32, |m, v| m.max(v.abs()));
    x.len() == y.len() && x.iter().zip(y).all(|(a, b)| (a - b).abs() <= 1e-5 * scale.max(1e-12))
}

#[test]
fn one_backward_pass_gives_both_actors_their_own_gradients() {
    // The protagonist's loss beta mean(fear) - mean(Q) + alpha mean(log pi) and the
    // adversary's -mean(fear), each by its own backward pass through one rollout, against
    // `actor_and_adversary_grads`' single pass (the adversary's part divided by -beta), at
    // beta 0.37 (divided), 1e-13 and 0 (its own pass; at 0 dividing would give NaN).
    let cfg = FniRlConfig { ensemble_size: 2, model_hidden: 16, hidden: 16, horizon: 3, ..FniRlConfig::default() };
    for beta in [0.37, 1e-13, 0.0] {
        let mut l = FniRl::new(cfg.clone(), 5).unwrap();
        // Random weights in both actors (`start_centred` zeroes their output layers, which
        // would leave every hidden layer's gradient 0 on both sides).
        let mut rng = Rng::new(11);
        for v in l.actor_params.vars().into_iter().chain(l.adversary_params.vars()) {
            let t = v.as_tensor();
            v.set(&Tensor::from_vec(rng.normals(t.elem_count()), t.shape(), &l.dev).unwrap().affine(0.3, 0.0).unwrap())
                .unwrap();
        }
        let s = Tensor::from_vec(Rng::new(9).normals(8 * OBS_DIM), (8, OBS_DIM), &l.dev).unwrap();
        let ro = l.rollout(&s, false).unwrap();
        let (actor_loss, _) = l.protagonist_loss(&s, &ro.fear, beta).unwrap();
        let (two_actor, two_adversary) =
            (actor_loss.backward().unwrap(), ro.fear.mean_all().unwrap().neg().unwrap().backward().unwrap());
        let one = l.actor_and_adversary_grads(&actor_loss, &ro.fear, beta).unwrap();
        assert_eq!(grads_of(&one, &l.actor_params), grads_of(&two_actor, &l.actor_params), "beta {beta}");
        let (got, want) = (grads_of(&one, &l.adversary_params), grads_of(&two_adversary, &l.adversary_params));
        assert!(want.iter().filter(|g| **g != 0.0).count() > want.len() / 2, "the adversary's loss has a gradient");
        assert!(close(&got, &want), "beta {beta}: {:?} against {:?}", &got[..4], &want[..4]);
    }
}

#[test]
fn a_fit_renews_the_frozen_members() {
    // After a fit the rollouts' frozen members are the fitted model's, not the start's.
    let cfg =
        FniRlConfig { ensemble_size: 2, model_hidden: 16, hidden: 16, model_fit_steps: 5, ..FniRlConfig::default() };
    let mut l = FniRl::new(cfg, 3).unwrap();
    fill(&mut l, 300);
    let z = Tensor::from_vec(Rng::new(4).normals(6 * OBS_DIM), (6, OBS_DIM), &l.dev).unwrap();
    let a = Tensor::from_vec(Rng::new(5).normals(6 * 2), (6, 2), &l.dev).unwrap();
    let delta = |l: &FniRl, frozen: bool| {
        let out = if frozen { l.frozen[1].forward(&z, &a) } else { l.model.forward_member(1, &z, &a) };
        values(&out.unwrap().delta.flatten_all().unwrap()).unwrap()
    };
    let start = delta(&l, true);
    l.fit_model().unwrap();
    assert_ne!(delta(&l, false), start, "the fit moved the model");
    assert_eq!(delta(&l, true), delta(&l, false));
}

/// `n` random transitions into the replay (an episode end every 300, a crash every 600).
fn fill(l: &mut FniRl, n: usize) {
    let mut rng = Rng::new(1);
    for i in 0..n {
        let (mut s, mut s2) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
        s.iter_mut().zip(rng.normals(OBS_DIM)).for_each(|(x, v)| *x = v);
        s2.iter_mut().zip(rng.normals(OBS_DIM)).for_each(|(x, v)| *x = v);
        let (r, a) = (rng.symmetric(), [rng.symmetric(), rng.symmetric()]);
        l.replay.push(Step { s, a, r, c: 0.0, s_next: s2, done: i % 300 == 299, violation: i % 600 == 599 });
    }
}

/// `cargo test --release --lib fni_rl::tests::time_one_solver_update -- --ignored --nocapture`: milliseconds per
/// solver update at baselines-small's sizes on a replay of random transitions.
#[test]
#[ignore]
fn time_one_solver_update() {
    let cfg = FniRlConfig { hidden: 64, model_hidden: 64, model_fit_steps: 20, ..FniRlConfig::default() };
    let mut l = FniRl::new(cfg, 3).unwrap();
    fill(&mut l, 3000);
    l.fit_model().unwrap();
    l.imagine_virtual().unwrap();
    for _ in 0..5 {
        l.update_once().unwrap();
    }
    let n = 200;
    let t = std::time::Instant::now();
    for _ in 0..n {
        l.update_once().unwrap();
    }
    eprintln!("FNI-RL solver update: {:.2} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
}

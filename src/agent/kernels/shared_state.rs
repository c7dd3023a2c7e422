//! The critics' first layer when many candidate actions share one state (the E-step's layout,
//! eq 5-6: each of M states with N_c candidates, state-major). On the concatenated input
//! [s, a] the layer is sum_j s_j W_j + sum_j a_j W_{S+j} + b: the states' part is the same
//! for a state's N_c candidates, so it is computed once per state and each candidate continues
//! that sum with its action's terms. At the default sizes that takes the E-step's first layers
//! from 4 x 544 x 31 x 256 multiply-adds to 4 x (17 x 29 + 544 x 2) x 256 (about 17.3 million
//! to 1.6).
//!
//! The values are the plain layer's bit for bit, not merely close: gemm's kernels (the `fma`
//! ones candle runs on x86-64 with FMA, gemm-common 0.19's microkernel) keep one accumulator
//! per output, start it at zero, add the products one input at a time in input order with a
//! fused multiply-add, and write it out times 1; this module adds the same products in the
//! same order with the same instruction, and then the bias and ReLU as `EnsembleMlp::infer`
//! does. Test: `the_shared_state_layer_is_the_plain_layer_bit_for_bit`. Where the plain layer
//! would add in another order, [`layer`] returns `None` and the caller runs the plain layer on
//! repeated rows: without FMA or off x86-64 (gemm's other kernels), under the `mkl` feature
//! (MKL's sgemm), for a width-1 layer or a single row (gemm's horizontal and gemv kernels,
//! which split a sum across SIMD lanes or start and end it another way), and past 512 inputs
//! (gemm sums each block of 512 inputs from zero and adds the blocks).

/// The shapes: `members` maps, `states` states of width `s_dim`, `per` candidates each of width
/// `a_dim`, `hidden` outputs.
#[derive(Debug, Clone, Copy)]
pub struct Dims {
    pub members: usize,
    pub states: usize,
    pub per: usize,
    pub s_dim: usize,
    pub a_dim: usize,
    pub hidden: usize,
}

/// Whether candle's CPU matmuls here are gemm's FMA kernels, whose order [`layer`] reproduces.
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !cfg!(feature = "mkl")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The first layer of `d.members` maps at `states` [states, s_dim] and `actions`
/// [states * per, a_dim] (state-major): weights `w` [members, s_dim + a_dim, hidden] (the
/// states' rows first, as `Tensor::cat(&[s, a])` orders the input), biases `b` [members,
/// hidden]; the output [members, states * per, hidden], with ReLU when `relu`. `None` where
/// the plain layer adds in another order ([`applies`]).
pub fn layer(states: &[f32], actions: &[f32], w: &[f32], b: &[f32], d: Dims, relu: bool) -> Option<Vec<f32>> {
    assert_eq!(states.len(), d.states * d.s_dim, "states");
    assert_eq!(actions.len(), d.states * d.per * d.a_dim, "actions");
    assert_eq!(w.len(), d.members * (d.s_dim + d.a_dim) * d.hidden, "weights");
    assert_eq!(b.len(), d.members * d.hidden, "biases");
    if !applies(d) {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let mut out = vec![0f32; d.members * d.states * d.per * d.hidden];
        // SAFETY: `applies` checked (`available`) that the CPU has the features the function
        // is compiled for.
        unsafe { layer_fma(states, actions, w, b, d, relu, &mut out) };
        Some(out)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = relu;
        None
    }
}

/// Whether [`layer`] reproduces the plain layer at these shapes: gemm's FMA kernels
/// ([`available`]), and shapes that take its main kernel, one accumulator per output over
/// all the inputs (at least 2 outputs and 2 rows: width-1 outputs go to its horizontal kernel,
/// single rows to gemv, whose first product is a plain multiply; 3 to 512 inputs: up to 2 go
/// to gevv, and past 512 gemm starts a new sum from zero for each block of 512 inputs).
pub fn applies(d: Dims) -> bool {
    let inputs = d.s_dim + d.a_dim;
    available() && d.hidden >= 2 && d.states * d.per >= 2 && (3..=MAX_INPUTS).contains(&inputs) && d.s_dim > 0
}

/// gemm's depth block: at most this many inputs are summed in one accumulator chain
/// (gemm-common 0.19: its small-matrix path takes `k.min(512)`, its blocked path at least 512).
const MAX_INPUTS: usize = 512;

/// [`layer`]'s loops. `mul_add` is a correctly rounded fused multiply-add whatever the target
/// features (libm's `fmaf` without them); compiled with FMA it is the one instruction, and the
/// loops over `hidden` vectorise.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn layer_fma(states: &[f32], actions: &[f32], w: &[f32], b: &[f32], d: Dims, relu: bool, out: &mut [f32]) {
    let (h, rows) = (d.hidden, d.states * d.per);
    let mut shared = vec![0f32; h];
    for m in 0..d.members {
        let wm = &w[m * (d.s_dim + d.a_dim) * h..][..(d.s_dim + d.a_dim) * h];
        let bm = &b[m * h..][..h];
        let out_m = &mut out[m * rows * h..][..rows * h];
        for (i, s) in states.chunks_exact(d.s_dim).enumerate() {
            // The state's part, from zero, one input at a time.
            shared.fill(0.0);
            for (x, wrow) in s.iter().zip(wm.chunks_exact(h)) {
                for (acc, wv) in shared.iter_mut().zip(wrow) {
                    *acc = x.mul_add(*wv, *acc);
                }
            }
            for c in 0..d.per {
                let r = i * d.per + c;
                let dst = &mut out_m[r * h..][..h];
                dst.copy_from_slice(&shared);
                // Each candidate's action continues the sum.
                let a = &actions[r * d.a_dim..][..d.a_dim];
                for (j, x) in a.iter().enumerate() {
                    let wrow = &wm[(d.s_dim + j) * h..][..h];
                    for (acc, wv) in dst.iter_mut().zip(wrow) {
                        *acc = x.mul_add(*wv, *acc);
                    }
                }
                // The bias and ReLU as every layer ends.
                for (x, bias) in dst.iter_mut().zip(bm) {
                    *x = super::bias_relu::layer_end(*x, *bias, relu);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};

    use super::*;
    use crate::rng::Rng;

    /// The plain layer as `EnsembleMlp::infer` runs it: the states repeated `per` times,
    /// joined with the actions, broadcast to the members, one batched matmul, bias, ReLU.
    fn plain(states: &[f32], actions: &[f32], w: &[f32], b: &[f32], d: Dims) -> Vec<f32> {
        let dev = Device::Cpu;
        let s = Tensor::from_vec(states.to_vec(), (d.states, d.s_dim), &dev).unwrap();
        let s = crate::agent::nets::repeat_rows(&s, d.per).unwrap();
        let a = Tensor::from_vec(actions.to_vec(), (d.states * d.per, d.a_dim), &dev).unwrap();
        let x = Tensor::cat(&[&s, &a], 1).unwrap();
        let x = x.unsqueeze(0).unwrap().broadcast_as((d.members, d.states * d.per, d.s_dim + d.a_dim)).unwrap();
        let x = x.contiguous().unwrap();
        let w = Tensor::from_vec(w.to_vec(), (d.members, d.s_dim + d.a_dim, d.hidden), &dev).unwrap();
        let b = Tensor::from_vec(b.to_vec(), (d.members, 1, d.hidden), &dev).unwrap();
        x.matmul(&w).unwrap().broadcast_add(&b).unwrap().relu().unwrap().flatten_all().unwrap().to_vec1().unwrap()
    }

    #[test]
    fn the_shared_state_layer_is_the_plain_layer_bit_for_bit() {
        if !available() {
            eprintln!("no FMA here: the plain layer runs instead, nothing to compare");
            return;
        }
        // The E-step's default shapes (one ensemble of 2 critics, 17 states x 32 candidates,
        // S 29, A 2, 256 outputs), odd ones (a single state, widths off the kernels' 8 and 16
        // lanes) and the widest input that is one sum in gemm (512).
        let shapes = [
            Dims { members: 2, states: 17, per: 32, s_dim: 29, a_dim: 2, hidden: 256 },
            Dims { members: 1, states: 1, per: 32, s_dim: 29, a_dim: 2, hidden: 256 },
            Dims { members: 3, states: 5, per: 7, s_dim: 13, a_dim: 3, hidden: 37 },
            Dims { members: 1, states: 3, per: 4, s_dim: 510, a_dim: 2, hidden: 24 },
        ];
        let mut rng = Rng::new(7);
        for d in shapes {
            // Inputs over several orders of magnitude, so a different summation order would
            // round differently somewhere.
            let mut draw =
                |n: usize, scale: f32| -> Vec<f32> { rng.normals(n).into_iter().map(|x| x * scale).collect() };
            let states = draw(d.states * d.s_dim, 3.0);
            let actions = draw(d.states * d.per * d.a_dim, 1.0);
            let w = draw(d.members * (d.s_dim + d.a_dim) * d.hidden, 0.2);
            let b = draw(d.members * d.hidden, 0.1);
            let ours = layer(&states, &actions, &w, &b, d, true).unwrap();
            let theirs = plain(&states, &actions, &w, &b, d);
            assert_eq!(ours.len(), theirs.len());
            let differ = ours.iter().zip(&theirs).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
            assert_eq!(differ, 0, "{d:?}: {differ} of {} values differ", ours.len());
            // And the layer is not trivially zero: about half the outputs pass the ReLU.
            let positive = ours.iter().filter(|x| **x > 0.0).count();
            assert!(positive > ours.len() / 4 && positive < 3 * ours.len() / 4, "{d:?}: {positive}");
        }
    }

    #[test]
    fn the_critics_at_shared_states_give_q_infer_s_values_bit_for_bit() {
        use crate::agent::nets::{repeat_rows, Critics, Params};
        use crate::agent::params::{InitialWeights, NetSpec};
        // Two critics at the default widths, seeded weights (the first layer's bias is drawn
        // too, so the bias path is exercised), 17 states x 32 candidates.
        let dev = Device::Cpu;
        let mut rng = Rng::new(3);
        let specs: Vec<NetSpec> = vec![Critics::spec("q", 2, 29, 2, 256)];
        let init = InitialWeights::draw(&specs, &mut rng, &dev).unwrap();
        let critics = Critics::new(&init.vb().pp("q"), &mut Params::default()).unwrap();
        let states = Tensor::from_vec(rng.normals(17 * 29), (17, 29), &dev).unwrap();
        let actions = Tensor::from_vec(rng.normals(17 * 32 * 2), (17 * 32, 2), &dev).unwrap().tanh().unwrap();
        let ours = critics.q_infer_at_states(&states, &actions, 32).unwrap();
        let theirs = critics.q_infer(&repeat_rows(&states, 32).unwrap(), &actions).unwrap();
        assert_eq!(ours.dims(), &[2, 17 * 32]);
        let (o, t) = (
            ours.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            theirs.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        );
        let differ = o.iter().zip(&t).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
        assert_eq!(differ, 0, "{differ} of {} values differ", o.len());
    }

    #[test]
    fn a_state_s_candidates_differ_only_by_their_actions() {
        // One member, one state s = (1, 2), three candidates a = 0.5, -1, -2, two outputs:
        // w = (0.1, 0.2 | 0.4) for the first, its negation for the second, b = (0.05, 0.05).
        // First output: shared part 1*0.1 + 2*0.2 = 0.5, then 0.5 + 0.4a + 0.05 = 0.75, 0.15,
        // -0.25; second: -0.5 - 0.4a + 0.05 = -0.65, -0.05, 0.35. ReLU keeps the positives.
        if !available() {
            return;
        }
        let d = Dims { members: 1, states: 1, per: 3, s_dim: 2, a_dim: 1, hidden: 2 };
        let (s, a) = ([1f32, 2.0], [0.5f32, -1.0, -2.0]);
        let (w, b) = ([0.1f32, -0.1, 0.2, -0.2, 0.4, -0.4], [0.05f32, 0.05]);
        let close =
            |got: &[f32], want: [f32; 6]| got.len() == 6 && got.iter().zip(want).all(|(x, y)| (x - y).abs() < 1e-6);
        let lin = layer(&s, &a, &w, &b, d, false).unwrap();
        assert!(close(&lin, [0.75, -0.65, 0.15, -0.05, -0.25, 0.35]), "{lin:?}");
        let relu = layer(&s, &a, &w, &b, d, true).unwrap();
        assert!(close(&relu, [0.75, 0.0, 0.15, 0.0, 0.0, 0.35]), "{relu:?}");
    }

    #[test]
    fn shapes_gemm_sums_another_way_are_left_to_the_plain_layer() {
        // A width-1 layer (gemm's horizontal kernel), a single row (gemv), 2 inputs (gevv),
        // no state inputs and 513 inputs (two depth blocks) sum another way: no shared-state
        // layer for them.
        let d = Dims { members: 1, states: 4, per: 8, s_dim: 29, a_dim: 2, hidden: 256 };
        let others = [
            Dims { hidden: 1, ..d },
            Dims { states: 1, per: 1, ..d },
            Dims { s_dim: 1, a_dim: 1, ..d },
            Dims { s_dim: 0, a_dim: 3, ..d },
            Dims { s_dim: 511, a_dim: 2, ..d },
        ];
        for o in others {
            assert!(!applies(o), "{o:?}");
        }
        // Two rows, 3 and 512 inputs: the main kernel, where FMA is.
        for o in [Dims { states: 1, per: 2, ..d }, Dims { s_dim: 1, a_dim: 2, ..d }, Dims { s_dim: 510, a_dim: 2, ..d }]
        {
            assert_eq!(applies(o), available(), "{o:?}");
        }
    }
}

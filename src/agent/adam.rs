//! Adam / AdamW for every optimiser of the agent and the baselines: candle-nn's `AdamW`
//! update, the same f32 operations in the same order, fused into one pass over each
//! parameter that writes the weights and the moments in place. candle-nn's version builds
//! eleven full-size temporary tensors per parameter and step (about 22% of a training step at
//! the default sizes, `brainsad bench train`); this one allocates nothing, and its results are
//! bit for bit candle's (pinned by a test against `candle_nn::AdamW`).

use std::cell::RefCell;

use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, DType, InplaceOp1, Layout, Result, Storage, Tensor, Var};
use candle_nn::{Optimizer, ParamsAdamW};

use super::kernels::operand::operand_mut;

/// One parameter and its first and second moment estimates.
struct Slot {
    var: Var,
    m: Vec<f32>,
    v: Vec<f32>,
}

/// Adam with decoupled weight decay over f32 parameters (`ParamsAdamW`'s meaning).
pub struct Adam {
    slots: Vec<Slot>,
    params: ParamsAdamW,
    step_t: usize,
}

/// The constants of one step, as f32 exactly as candle's tensor ops see them
/// (`tensor * x` is `affine(x, 0)`, `tensor + x` is `affine(1, x)`, both cast x to f32).
#[derive(Clone, Copy)]
struct StepConstants {
    beta1: f32,
    one_minus_beta1: f32,
    beta2: f32,
    one_minus_beta2: f32,
    scale_m: f32,
    scale_v: f32,
    decay: f32,
    eps: f32,
    lr: f32,
}

/// The in-place update of one parameter's values, given its gradient and moments.
struct Update<'a> {
    c: StepConstants,
    grad: &'a [f32],
    m: RefCell<&'a mut [f32]>,
    v: RefCell<&'a mut [f32]>,
}

impl InplaceOp1 for Update<'_> {
    fn name(&self) -> &'static str {
        "adam-update"
    }

    fn cpu_fwd(&self, storage: &mut CpuStorage, layout: &Layout) -> Result<()> {
        let theta = operand_mut(self.name(), storage, layout)?;
        let (mut m, mut v) = (self.m.borrow_mut(), self.v.borrow_mut());
        if theta.len() != self.grad.len() || m.len() != theta.len() || v.len() != theta.len() {
            candle_core::bail!("adam: {} values against a gradient of {}", theta.len(), self.grad.len());
        }
        let c = self.c;
        let moments = m.iter_mut().zip(v.iter_mut());
        for ((t, g), (m, v)) in theta.iter_mut().zip(self.grad).zip(moments) {
            // candle-nn: next_m = m * beta1 + g * (1 - beta1); next_v = v * beta2 + g^2 (1 - beta2);
            // theta' = theta (1 - lr wd) - lr (next_m scale_m) / (sqrt(next_v scale_v) + eps);
            // every `* x` and `+ x` of a tensor is `v * x + 0` / `v * 1 + x` in f32.
            let next_m = (*m * c.beta1 + 0.0) + (g * c.one_minus_beta1 + 0.0);
            let next_v = (*v * c.beta2 + 0.0) + ((g * g) * c.one_minus_beta2 + 0.0);
            let m_hat = next_m * c.scale_m + 0.0;
            let v_hat = next_v * c.scale_v + 0.0;
            let decayed = *t * c.decay + 0.0;
            let adjusted = m_hat / (v_hat.sqrt() + c.eps);
            *t = decayed - (adjusted * c.lr + 0.0);
            *m = next_m;
            *v = next_v;
        }
        Ok(())
    }
}

/// Runs `f` on the values of `g` as one contiguous f32 slice.
fn with_values<T>(g: &Tensor, f: impl FnOnce(&[f32]) -> Result<T>) -> Result<T> {
    let g = g.contiguous()?;
    let (storage, layout) = g.storage_and_layout();
    match (&*storage, layout.contiguous_offsets()) {
        (Storage::Cpu(CpuStorage::F32(data)), Some((start, end))) => f(&data[start..end]),
        _ => candle_core::bail!("adam: a gradient that is not a contiguous f32 CPU tensor"),
    }
}

impl Optimizer for Adam {
    type Config = ParamsAdamW;

    fn new(vars: Vec<Var>, params: ParamsAdamW) -> Result<Self> {
        let mut slots = Vec::new();
        for var in vars.into_iter().filter(|v| v.dtype().is_float()) {
            if var.dtype() != DType::F32 {
                candle_core::bail!("adam: parameters must be f32, not {:?}", var.dtype());
            }
            let n = var.elem_count();
            slots.push(Slot { var, m: vec![0.0; n], v: vec![0.0; n] });
        }
        Ok(Adam { slots, params, step_t: 0 })
    }

    fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step_t += 1;
        let p = &self.params;
        let c = StepConstants {
            beta1: p.beta1 as f32,
            one_minus_beta1: (1.0 - p.beta1) as f32,
            beta2: p.beta2 as f32,
            one_minus_beta2: (1.0 - p.beta2) as f32,
            scale_m: (1.0 / (1.0 - p.beta1.powi(self.step_t as i32))) as f32,
            scale_v: (1.0 / (1.0 - p.beta2.powi(self.step_t as i32))) as f32,
            decay: (1.0 - p.lr * p.weight_decay) as f32,
            eps: p.eps as f32,
            lr: p.lr as f32,
        };
        for slot in self.slots.iter_mut() {
            let Some(g) = grads.get(&slot.var) else { continue };
            let Slot { var, m, v } = slot;
            with_values(g, |grad| {
                var.as_tensor().inplace_op1(&Update {
                    c,
                    grad,
                    m: RefCell::new(m.as_mut_slice()),
                    v: RefCell::new(v.as_mut_slice()),
                })
            })?;
        }
        Ok(())
    }

    fn learning_rate(&self) -> f64 {
        self.params.lr
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.params.lr = lr
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::AdamW;

    #[test]
    fn steps_match_candles_adamw_bit_for_bit() {
        // Two copies of the same parameters, one stepped by candle-nn's AdamW and one by Adam,
        // on the same losses for 30 steps (weight decay on, so every term of the update acts):
        // the values must stay identical to the last bit.
        let dev = Device::Cpu;
        let init: Vec<f32> = (0..64).map(|i| ((i * 37 % 17) as f32 - 8.0) / 7.0).collect();
        let x = Tensor::from_vec((0..64).map(|i| (i % 5) as f32 - 2.0).collect::<Vec<_>>(), (8, 8), &dev).unwrap();
        let params = ParamsAdamW { lr: 3e-3, weight_decay: 0.01, ..ParamsAdamW::default() };
        let (a, b) = (
            Var::from_tensor(&Tensor::from_vec(init.clone(), (8, 8), &dev).unwrap()).unwrap(),
            Var::from_tensor(&Tensor::from_vec(init.clone(), (8, 8), &dev).unwrap()).unwrap(),
        );
        let mut reference = AdamW::new(vec![a.clone()], params.clone()).unwrap();
        let mut fused = Adam::new(vec![b.clone()], params).unwrap();
        let loss = |w: &Var| w.as_tensor().matmul(&x).unwrap().tanh().unwrap().sqr().unwrap().sum_all().unwrap();
        for _ in 0..30 {
            reference.backward_step(&loss(&a)).unwrap();
            fused.backward_step(&loss(&b)).unwrap();
        }
        let bits = |v: &Var| {
            v.as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
                .iter()
                .map(|f| f.to_bits())
                .collect::<Vec<_>>()
        };
        if cfg!(feature = "mkl") {
            // With the `mkl` feature candle's element-wise ops inside AdamW run through MKL's
            // vector maths, which differ from plain f32 arithmetic in the last bits (seen: up
            // to 8 ulp after 30 steps), so there the two agree to 1e-6 instead.
            let close = |v: &Var| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            for (x, y) in close(&a).iter().zip(close(&b)) {
                assert!((x - y).abs() <= 1e-6 * (1.0 + x.abs()), "{x} vs {y}");
            }
        } else {
            assert_eq!(bits(&a), bits(&b));
        }
        // And the parameters did move (the test cannot pass by doing nothing).
        assert_ne!(bits(&a), init.iter().map(|f| f.to_bits()).collect::<Vec<_>>());
    }
}

//! The bias and ReLU that end each layer of an [`crate::agent::nets::EnsembleMlp`], h [M, B, out] +
//! b [M, 1, out] then max(., 0) on hidden layers, in two forms with candle's values bit for bit:
//! - [`BiasReluInPlace`], for the values alone (`EnsembleMlp::infer`): added into the matmul's
//!   output in one pass, no graph.
//! - [`bias_relu`], for the offline update's, the M-step's and the baselines' forwards: one
//!   graph node with its own backward in place of candle's three (`broadcast_add`, its
//!   broadcast, `relu`). Their backward made about ten batch-sized tensors a hidden layer (the
//!   ReLU's mask twice, products, zero tensors to add into) and summed the bias's gradient over
//!   the batch through candle's strided reduction (two integer divides per element): 19% of
//!   `perf`'s samples in an offline update. This one makes the input's gradient and the bias's
//!   in one pass.
//!
//! Bit for bit means the same f32 operations in the same order: candle's ReLU gradient is
//! `0 + g * [z >= 0]` (a zero tensor plus the product, the mask 1.0 or 0.0 multiplied, so the
//! gradient at z = 0 is g and an infinite g gives NaN where the unit is cut), the add's backward
//! adds that into zeros again (no change: `0 + (0 + x)` is `0 + x`), and the bias's gradient is
//! a sum over the batch rows in order from 0 (`ReduceSum`'s loop). Tests
//! `bias_relu::tests::the_fused_layer_end_is_candles_ops_bit_for_bit` (a pre-activation exactly
//! 0, a width-1 head, a narrowed bias) and `a_single_row_and_shapes_it_does_not_take` hold the
//! two to it, gradients included.
//!
//! Like candle's matmul backward, which reads the weights as they are when `backward` runs,
//! the backward recomputes z = h + b from the bias's storage then: no optimiser may step
//! between a forward and its backward (`Agent::update_on` takes every gradient first).

use candle_core::{CpuStorage, CustomOp2, DType, Device, InplaceOp2, Layout, Result, Shape, Storage, Tensor};

use super::operand::{operand, operand_mut};

/// act(h + b) as one differentiable op: max(h + b, 0) when `relu`, h + b otherwise. Runs the
/// fused op on contiguous f32 CPU tensors shaped [M, B, out] and [M, 1, out], and candle's own
/// ops on anything else.
pub fn bias_relu(h: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    let fused = matches!(h.device(), Device::Cpu)
        && h.dtype() == DType::F32
        && b.dtype() == DType::F32
        && h.is_contiguous()
        && b.is_contiguous()
        && dims(h.dims(), b.dims()).is_some();
    if fused {
        return h.apply_op2(b, BiasRelu { relu });
    }
    let z = h.broadcast_add(b)?;
    if relu {
        z.relu()
    } else {
        Ok(z)
    }
}

/// (M, B, out) when h is [M, B, out] and b [M, 1, out].
fn dims(h: &[usize], b: &[usize]) -> Option<(usize, usize, usize)> {
    match (h, b) {
        ([m, rows, out], [bm, 1, bout]) if m == bm && out == bout => Some((*m, *rows, *out)),
        _ => None,
    }
}

/// The contiguous f32 values of a CPU tensor's storage.
fn values<'a>(storage: &'a Storage, layout: &Layout) -> Result<&'a [f32]> {
    let Storage::Cpu(s) = storage else { candle_core::bail!("bias-relu: CPU tensors only") };
    operand("bias-relu", s, layout)
}

/// One output's layer end: x + bias, then max(., 0) when `relu` (candle's `broadcast_add` and
/// `relu` on one value; also the shared-state layer's, `super::shared_state`).
#[inline(always)]
pub(crate) fn layer_end(x: f32, bias: f32, relu: bool) -> f32 {
    let z = x + bias;
    if relu {
        z.max(0f32)
    } else {
        z
    }
}

struct BiasRelu {
    relu: bool,
}

impl CustomOp2 for BiasRelu {
    fn name(&self) -> &'static str {
        "bias-relu"
    }

    fn cpu_fwd(&self, h: &CpuStorage, hl: &Layout, b: &CpuStorage, bl: &Layout) -> Result<(CpuStorage, Shape)> {
        let (h, b) = (operand(self.name(), h, hl)?, operand(self.name(), b, bl)?);
        let Some((_, rows, out)) = dims(hl.dims(), bl.dims()) else {
            candle_core::bail!("bias-relu: {:?} + {:?}", hl.dims(), bl.dims())
        };
        let mut y = Vec::with_capacity(h.len());
        if rows > 0 && out > 0 {
            for (hm, bm) in h.chunks_exact(rows * out).zip(b.chunks_exact(out)) {
                for row in hm.chunks_exact(out) {
                    y.extend(row.iter().zip(bm).map(|(x, bias)| layer_end(*x, *bias, self.relu)));
                }
            }
        }
        Ok((CpuStorage::F32(y), hl.shape().clone()))
    }

    fn bwd(&self, h: &Tensor, b: &Tensor, _y: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let Some((m, rows, out)) = dims(h.dims(), b.dims()) else {
            candle_core::bail!("bias-relu backward: {:?} + {:?}", h.dims(), b.dims())
        };
        let grad = grad.contiguous()?;
        // The gradients candle's graph would have given: none for a side it does not track
        // (a frozen copy's detached bias: its broadcast node was never walked).
        let bias_tracked = b.track_op();
        let mut gh = Vec::with_capacity(m * rows * out);
        let mut gb = vec![0f32; m * out];
        let ((hs, hl), (bs, bl), (gs, gl)) =
            (h.storage_and_layout(), b.storage_and_layout(), grad.storage_and_layout());
        let (hv, bv, gv) = (values(&hs, hl)?, values(&bs, bl)?, values(&gs, gl)?);
        // Rows in storage order: member k's rows, each `out` wide (none to walk when empty).
        let member = (rows * out).max(1);
        for ((hk, gk), (bias, sum)) in hv
            .chunks_exact(member)
            .zip(gv.chunks_exact(member))
            .zip(bv.chunks_exact(out.max(1)).zip(gb.chunks_exact_mut(out.max(1))))
        {
            for (hr, gr) in hk.chunks_exact(out).zip(gk.chunks_exact(out)) {
                for j in 0..out {
                    // 0 + g * mask (candle's ReLU backward; its add's `0 +` again changes
                    // nothing), or 0 + g without the ReLU.
                    let g = if self.relu {
                        let mask = if hr[j] + bias[j] >= 0f32 { 1f32 } else { 0f32 };
                        0f32 + gr[j] * mask
                    } else {
                        0f32 + gr[j]
                    };
                    gh.push(g);
                    sum[j] += g;
                }
            }
        }
        // With one row candle adds no broadcast, so its bias gradient is the row's, not a sum:
        // the same values (0 + g is g once g is 0 + something).
        let gh = h.track_op().then(|| Tensor::from_vec(gh, h.shape(), h.device())).transpose()?;
        let gb = bias_tracked.then(|| Tensor::from_vec(gb, b.shape(), b.device())).transpose()?;
        Ok((gh, gb))
    }
}

/// h [M, B, out] += b [M, 1, out] (h + b, as `broadcast_add`), then max(h, 0) when `relu`
/// (as `relu`), in place.
pub struct BiasReluInPlace {
    pub relu: bool,
}

impl InplaceOp2 for BiasReluInPlace {
    fn name(&self) -> &'static str {
        "bias-relu-in-place"
    }

    fn cpu_fwd(&self, h: &mut CpuStorage, hl: &Layout, b: &CpuStorage, bl: &Layout) -> Result<()> {
        let (h, b) = (operand_mut(self.name(), h, hl)?, operand(self.name(), b, bl)?);
        let Some((_, rows, out)) = dims(hl.dims(), bl.dims()) else {
            candle_core::bail!("bias-relu: {:?} + {:?}", hl.dims(), bl.dims())
        };
        if rows == 0 || out == 0 {
            return Ok(());
        }
        for (hm, bm) in h.chunks_exact_mut(rows * out).zip(b.chunks_exact(out)) {
            for row in hm.chunks_exact_mut(out) {
                for (x, bias) in row.iter_mut().zip(bm) {
                    *x = layer_end(*x, *bias, self.relu);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::test_tensors::{bits, var};
    use crate::rng::Rng;
    use candle_core::Var;

    /// A layer end: the tensors it gets and whether it applies the ReLU.
    type End<'a> = &'a dyn Fn(&Tensor, &Tensor, bool) -> Tensor;

    /// candle's own ops, what the fused op must equal.
    fn candle_ops(h: &Tensor, b: &Tensor, relu: bool) -> Tensor {
        let z = h.broadcast_add(b).unwrap();
        if relu {
            z.relu().unwrap()
        } else {
            z
        }
    }

    /// The fused op itself (not `bias_relu`, which could fall back to candle's ops unseen).
    fn fused(h: &Tensor, b: &Tensor, relu: bool) -> Tensor {
        h.apply_op2(b, BiasRelu { relu }).unwrap()
    }

    /// Two layers x -> hidden -> head (ReLU between) ending with `end`, the loss sum(y * c)
    /// (a random c, so a wrong mask shows in every gradient); the output and the gradients of
    /// every variable given.
    fn two_layers(end: End, x: &Tensor, w: [&Tensor; 2], b: [&Tensor; 2], c: &Tensor, vars: &[&Var]) -> Vec<Vec<u32>> {
        let h = end(&x.matmul(w[0]).unwrap(), b[0], true);
        let y = end(&h.matmul(w[1]).unwrap(), b[1], false);
        let g = (&y * c).unwrap().sum_all().unwrap().backward().unwrap();
        let mut out = vec![bits(&y)];
        for v in vars {
            out.push(bits(g.get(v.as_tensor()).unwrap()));
        }
        out
    }

    #[test]
    fn the_fused_layer_end_is_candles_ops_bit_for_bit() {
        let dev = Device::Cpu;
        let mut rng = Rng::new(11);
        let (m, rows) = (2, 5);
        // A hidden layer of 4 and a width-1 head (the critics' shape).
        let x = var(&[m, rows, 3], &mut rng);
        let w = [var(&[m, 3, 4], &mut rng), var(&[m, 4, 1], &mut rng)];
        let b = [var(&[m, 1, 4], &mut rng), var(&[m, 1, 1], &mut rng)];
        // Row 0 of member 0 is e1, so its first layer's pre-activations are W[0, 0, :] + b:
        // b[0, 0, 0] = -W[0, 0, 0] makes one exactly 0 (ReLU's gradient 1 there, candle's `ge`).
        // (No pre-activation is -0: gemm's sums start at +0, and +0 + -0 is +0.)
        let mut xv = x.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        xv[..3].copy_from_slice(&[1.0, 0.0, 0.0]);
        x.set(&Tensor::from_vec(xv, (m, rows, 3), &dev).unwrap()).unwrap();
        let w00 = w[0].as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap()[0];
        let mut bv = b[0].as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        bv[0] = -w00;
        b[0].set(&Tensor::from_vec(bv, (m, 1, 4), &dev).unwrap()).unwrap();
        let c = Tensor::from_vec(rng.normals(m * rows), (m, rows, 1), &dev).unwrap();

        let first = candle_ops(&x.as_tensor().matmul(w[0].as_tensor()).unwrap(), b[0].as_tensor(), false);
        let first = first.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(first[0].to_bits(), 0f32.to_bits());
        assert!(first.iter().any(|v| *v < 0.0), "some units are cut: {first:?}");
        let t = |v: &Var| v.as_tensor().clone();
        let vars = [&x, &w[0], &w[1], &b[0], &b[1]];
        let run = |end: End| two_layers(end, &t(&x), [&t(&w[0]), &t(&w[1])], [&t(&b[0]), &t(&b[1])], &c, &vars);
        assert_eq!(run(&fused), run(&candle_ops));

        // Member 1 alone, its weights and biases narrowed out of the 2-member variables (the
        // baselines' `member_forward`: a bias at an offset in its storage).
        let one = |v: &Var| v.as_tensor().narrow(0, 1, 1).unwrap();
        let x1 = var(&[1, rows, 3], &mut rng);
        let c1 = c.narrow(0, 1, 1).unwrap();
        let vars = [&x1, &w[0], &w[1], &b[0], &b[1]];
        let run =
            |end: End| two_layers(end, &t(&x1), [&one(&w[0]), &one(&w[1])], [&one(&b[0]), &one(&b[1])], &c1, &vars);
        assert_eq!(run(&fused), run(&candle_ops));
    }

    #[test]
    fn a_single_row_and_shapes_it_does_not_take() {
        // One row per member (candle adds the bias without a broadcast there): the fused op's
        // values and gradients are candle's, the loss's random weights reaching the mask.
        let dev = Device::Cpu;
        let mut rng = Rng::new(3);
        let (h, b) = (var(&[2, 1, 3], &mut rng), var(&[2, 1, 3], &mut rng));
        let c = Tensor::from_vec(rng.normals(6), (2, 1, 3), &dev).unwrap();
        let grads = |end: End| {
            let y = end(h.as_tensor(), b.as_tensor(), true);
            let g = (&y * &c).unwrap().sum_all().unwrap().backward().unwrap();
            (bits(&y), bits(g.get(h.as_tensor()).unwrap()), bits(g.get(b.as_tensor()).unwrap()))
        };
        let zs = candle_ops(h.as_tensor(), b.as_tensor(), false).flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(zs.iter().any(|z| *z < 0.0) && zs.iter().any(|z| *z > 0.0), "both sides of the ReLU: {zs:?}");
        assert_eq!(grads(&fused), grads(&candle_ops));
        // A detached bias (a frozen copy's) gets no gradient, as through candle's ops.
        let frozen = b.as_tensor().detach();
        let y = fused(h.as_tensor(), &frozen, true);
        let g = y.sum_all().unwrap().backward().unwrap();
        assert!(g.get(&frozen).is_none() && g.get(h.as_tensor()).is_some());
        // A 2-d input is not the fused op's: `bias_relu` runs candle's ops, the same values.
        let h2 = Tensor::from_vec(rng.normals(6), (2, 3), &dev).unwrap();
        let b2 = Tensor::from_vec(rng.normals(3), (1, 3), &dev).unwrap();
        assert_eq!(bits(&bias_relu(&h2, &b2, false).unwrap()), bits(&candle_ops(&h2, &b2, false)));
    }
}

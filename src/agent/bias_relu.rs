//! The bias and ReLU that end each layer of an [`super::nets::EnsembleMlp`], h [M, B, out] +
//! b [M, 1, out] then max(., 0) on hidden layers, in two forms with candle's values bit for bit:
//! - [`BiasReluInPlace`], for the values alone (`EnsembleMlp::infer`): added into the matmul's
//!   output in one pass, no graph.
//! - [`bias_relu`], for the offline update's and the M-step's forwards: one graph node with its
//!   own backward in place of candle's three (`broadcast_add`, its broadcast, `relu`). Their
//!   backward made five new tensors a layer for the ReLU's mask and the sums, and summed the
//!   bias's gradient over the batch through candle's strided reduction (a divide per element:
//!   about a fifth of an offline update's time, `perf` on `bench agent`). This one makes the
//!   input's gradient and the bias's in one pass.
//!
//! Bit for bit means the same f32 operations in the same order: candle's ReLU gradient is
//! `0 + g * [z >= 0]` (a zero tensor plus the product, the mask 1.0 or 0.0, so the gradient at
//! z = 0 is g), both sides of the add get `0 + that`, and the bias's is a sum over the batch
//! rows in order from 0 (`ReduceSum`'s loop). Test
//! `bias_relu::tests::the_fused_layer_end_is_candles_ops_bit_for_bit` holds the two to it,
//! gradients included, with a pre-activation exactly 0.

use candle_core::{CpuStorage, CustomOp2, DType, Device, InplaceOp2, Layout, Result, Shape, Storage, Tensor};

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

/// The contiguous f32 values of a CPU tensor, to read inside `f`.
fn with_values<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> Result<R>) -> Result<R> {
    let (storage, layout) = t.storage_and_layout();
    let Storage::Cpu(CpuStorage::F32(v)) = &*storage else { candle_core::bail!("bias-relu: f32 on the CPU only") };
    let Some((o1, o2)) = layout.contiguous_offsets() else { candle_core::bail!("bias-relu: contiguous tensors only") };
    f(&v[o1..o2])
}

struct BiasRelu {
    relu: bool,
}

impl CustomOp2 for BiasRelu {
    fn name(&self) -> &'static str {
        "bias-relu"
    }

    fn cpu_fwd(&self, h: &CpuStorage, hl: &Layout, b: &CpuStorage, bl: &Layout) -> Result<(CpuStorage, Shape)> {
        let (CpuStorage::F32(h), CpuStorage::F32(b)) = (h, b) else { candle_core::bail!("bias-relu: f32 only") };
        let (Some((h0, h1)), Some((b0, b1))) = (hl.contiguous_offsets(), bl.contiguous_offsets()) else {
            candle_core::bail!("bias-relu: contiguous tensors only")
        };
        let Some((_, rows, out)) = dims(hl.dims(), bl.dims()) else {
            candle_core::bail!("bias-relu: {:?} + {:?}", hl.dims(), bl.dims())
        };
        let (h, b) = (&h[h0..h1], &b[b0..b1]);
        let mut y = Vec::with_capacity(h.len());
        if rows > 0 && out > 0 {
            for (hm, bm) in h.chunks_exact(rows * out).zip(b.chunks_exact(out)) {
                for row in hm.chunks_exact(out) {
                    y.extend(row.iter().zip(bm).map(|(x, bias)| {
                        let z = *x + *bias;
                        if self.relu {
                            z.max(0f32)
                        } else {
                            z
                        }
                    }));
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
        let mut gh = vec![0f32; m * rows * out];
        let mut gb = vec![0f32; m * out];
        with_values(h, |hv| {
            with_values(b, |bv| {
                with_values(&grad, |gv| {
                    if rows == 0 || out == 0 {
                        return Ok(());
                    }
                    let member = rows * out;
                    for k in 0..m {
                        let (bias, sum) = (&bv[k * out..(k + 1) * out], &mut gb[k * out..(k + 1) * out]);
                        for r in 0..rows {
                            let at = k * member + r * out;
                            let (hr, gr) = (&hv[at..at + out], &gv[at..at + out]);
                            for j in 0..out {
                                // candle: zeros + grad * mask (relu), then zeros + that (add).
                                let g = if self.relu {
                                    let mask = if hr[j] + bias[j] >= 0f32 { 1f32 } else { 0f32 };
                                    0f32 + gr[j] * mask
                                } else {
                                    0f32 + gr[j]
                                };
                                gh[at + j] = g;
                                sum[j] += g;
                            }
                        }
                    }
                    Ok(())
                })
            })
        })?;
        // Without a broadcast (one row) candle's bias gradient is the row's, not a sum: the
        // same values, as 0 + g = g once g is 0 + something.
        let gh = Tensor::from_vec(gh, h.shape(), h.device())?;
        let gb = Tensor::from_vec(gb, b.shape(), b.device())?;
        Ok((Some(gh), Some(gb)))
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
        let (CpuStorage::F32(h), CpuStorage::F32(b)) = (h, b) else { candle_core::bail!("bias-relu: f32 only") };
        let (Some((h0, h1)), Some((b0, b1))) = (hl.contiguous_offsets(), bl.contiguous_offsets()) else {
            candle_core::bail!("bias-relu: contiguous tensors only")
        };
        let (h, b) = (&mut h[h0..h1], &b[b0..b1]);
        let Some((m, _, out)) = dims(hl.dims(), bl.dims()) else {
            candle_core::bail!("bias-relu: {:?} + {:?}", hl.dims(), bl.dims())
        };
        for (hm, bm) in h.chunks_exact_mut(h.len() / m.max(1)).zip(b.chunks_exact(out)) {
            for row in hm.chunks_exact_mut(out) {
                for (x, bias) in row.iter_mut().zip(bm) {
                    let y = *x + *bias;
                    *x = if self.relu { y.max(0f32) } else { y };
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;

    fn bits(t: &Tensor) -> Vec<u32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|f| f.to_bits()).collect()
    }

    /// Two layers x [M, B, 3] -> 4 -> 2 (ReLU between) ending with `end`, the loss
    /// sum(y * c); the output and the gradients of x, both weights and both biases.
    fn two_layers(
        end: &dyn Fn(&Tensor, &Tensor, bool) -> Tensor,
        x: &Var,
        w: &[Var; 2],
        b: &[Var; 2],
        c: &Tensor,
    ) -> Vec<Vec<u32>> {
        let h = end(&x.as_tensor().matmul(w[0].as_tensor()).unwrap(), b[0].as_tensor(), true);
        let y = end(&h.matmul(w[1].as_tensor()).unwrap(), b[1].as_tensor(), false);
        let g = (&y * c).unwrap().sum_all().unwrap().backward().unwrap();
        let mut out = vec![bits(&y)];
        for v in [x, &w[0], &w[1], &b[0], &b[1]] {
            out.push(bits(g.get(v.as_tensor()).unwrap()));
        }
        out
    }

    #[test]
    fn the_fused_layer_end_is_candles_ops_bit_for_bit() {
        let dev = Device::Cpu;
        let mut rng = crate::rng::Rng::new(11);
        let (m, rows) = (2, 5);
        let var = |shape: &[usize], rng: &mut crate::rng::Rng| {
            let n = shape.iter().product();
            Var::from_tensor(&Tensor::from_vec(rng.normals(n), shape, &dev).unwrap()).unwrap()
        };
        let x = var(&[m, rows, 3], &mut rng);
        let w = [var(&[m, 3, 4], &mut rng), var(&[m, 4, 2], &mut rng)];
        let b = [var(&[m, 1, 4], &mut rng), var(&[m, 1, 2], &mut rng)];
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
        let c = Tensor::from_vec(rng.normals(m * rows * 2), (m, rows, 2), &dev).unwrap();

        let candle_ops = |h: &Tensor, b: &Tensor, relu: bool| {
            let z = h.broadcast_add(b).unwrap();
            if relu {
                z.relu().unwrap()
            } else {
                z
            }
        };
        let fused = |h: &Tensor, b: &Tensor, relu: bool| bias_relu(h, b, relu).unwrap();
        let first = x.as_tensor().matmul(w[0].as_tensor()).unwrap().broadcast_add(b[0].as_tensor()).unwrap();
        let first = first.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(first[0].to_bits(), 0f32.to_bits());
        assert!(first.iter().any(|v| *v < 0.0), "some units are cut: {first:?}");
        assert_eq!(two_layers(&fused, &x, &w, &b, &c), two_layers(&candle_ops, &x, &w, &b, &c));
    }

    #[test]
    fn one_row_and_other_shapes_run_too() {
        // One row per member (candle adds the bias without a broadcast there), and a 2-d
        // input the fused op does not take (candle's ops run): the same values either way.
        let dev = Device::Cpu;
        let mut rng = crate::rng::Rng::new(3);
        let h = Var::from_tensor(&Tensor::from_vec(rng.normals(6), (2, 1, 3), &dev).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::from_vec(rng.normals(6), (2, 1, 3), &dev).unwrap()).unwrap();
        let grads = |y: Tensor| {
            let g = (y.sqr().unwrap()).sum_all().unwrap().backward().unwrap();
            (bits(&y), bits(g.get(h.as_tensor()).unwrap()), bits(g.get(b.as_tensor()).unwrap()))
        };
        let plain = grads(h.as_tensor().broadcast_add(b.as_tensor()).unwrap().relu().unwrap());
        assert_eq!(grads(bias_relu(h.as_tensor(), b.as_tensor(), true).unwrap()), plain);
        let h2 = Tensor::from_vec(rng.normals(6), (2, 3), &dev).unwrap();
        let b2 = Tensor::from_vec(rng.normals(3), (1, 3), &dev).unwrap();
        let want = bits(&h2.broadcast_add(&b2).unwrap());
        assert_eq!(bits(&bias_relu(&h2, &b2, false).unwrap()), want);
    }
}

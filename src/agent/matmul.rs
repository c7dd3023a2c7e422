//! x W as one graph node whose backward computes only the gradients the graph asks for: candle's
//! matmul forward and candle's matmul backward, bit for bit, less the side nothing is tracked
//! through. candle's own backward (0.11, `Op::Matmul`) computes both products unconditionally,
//! `g W^T` for the input and `x^T g` for the weights, and adds each into a fresh zero tensor even
//! when that side is input data or a detached weight. Two such sides occur in every offline
//! update:
//! - every network's first layer reads data (the states and actions): `g W^T` for it is thrown
//!   away;
//! - the short-term actor's term of eq (19), -Q(s, pi_phi(s)), differentiates the critic's value
//!   in the action only (`super::nets::Critics::mean_q_fixed`, its weights detached): the critic's
//!   weight gradients, `x^T g` per layer, are thrown away.
//!
//! [`matmul`] runs this op on CPU tensors of candle's matmul shapes and candle's `matmul` on
//! anything else. Its forward is candle's CPU storage matmul called with the same arguments
//! (`BackendStorage::matmul`, gemm or MKL as candle is built), and its backward the very
//! tensor ops of candle's `Op::Matmul` arm, so every gradient it does give is candle's
//! (test `matmul::tests::gradients_it_gives_are_candles_and_untracked_sides_get_none`).
//! Like candle's backward it reads x and W as they are when `backward` runs, so no optimiser may
//! step between a forward and its backward (`Agent::update_on` takes every gradient first).

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, Device, Layout, Result, Shape, Tensor};

/// x [.., m, k] W [.., k, n] -> [.., m, n] (equal batch dimensions, as candle's `matmul` takes),
/// differentiable, with no gradient computed for an untracked side.
pub fn matmul(x: &Tensor, w: &Tensor) -> Result<Tensor> {
    let on_cpu = matches!(x.device(), Device::Cpu) && matches!(w.device(), Device::Cpu);
    if on_cpu && x.dtype() == w.dtype() && bmnk(x.dims(), w.dims()).is_some() {
        // (candle records the op in the graph only when either side is tracked)
        return x.apply_op2(w, Matmul);
    }
    x.matmul(w)
}

/// candle's (batch, m, n, k) for x [.., m, k] and W [.., k, n]: the same rank of at least 2, the
/// same batch dimensions, the inner sizes equal and nothing empty (candle's `matmul` returns
/// zeros for an empty product and refuses the rest; both are left to it).
fn bmnk(x: &[usize], w: &[usize]) -> Option<(usize, usize, usize, usize)> {
    let r = x.len();
    if r < 2 || w.len() != r || x[..r - 2] != w[..r - 2] {
        return None;
    }
    let (m, k, k2, n) = (x[r - 2], x[r - 1], w[r - 2], w[r - 1]);
    let batch: usize = x[..r - 2].iter().product();
    (k == k2 && k > 0 && m * n * batch > 0).then_some((batch, m, n, k))
}

struct Matmul;

impl CustomOp2 for Matmul {
    fn name(&self) -> &'static str {
        "matmul-tracked-sides"
    }

    fn cpu_fwd(&self, x: &CpuStorage, xl: &Layout, w: &CpuStorage, wl: &Layout) -> Result<(CpuStorage, Shape)> {
        let Some(dims) = bmnk(xl.dims(), wl.dims()) else {
            candle_core::bail!("matmul: {:?} x {:?}", xl.dims(), wl.dims())
        };
        let r = xl.dims().len();
        let shape = Shape::from(&xl.dims()[..r - 2]).extend(&[dims.1, dims.2]);
        Ok((x.matmul(w, dims, xl, wl)?, shape))
    }

    fn bwd(&self, x: &Tensor, w: &Tensor, _y: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        // candle's `Op::Matmul` backward, each product only for a side the graph tracks.
        let gx = x.track_op().then(|| grad.matmul(&w.t()?)).transpose()?;
        let gw = w.track_op().then(|| x.t()?.matmul(grad)).transpose()?;
        Ok((gx, gw))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use candle_core::Var;

    fn bits(t: &Tensor) -> Vec<u32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|f| f.to_bits()).collect()
    }

    fn var(shape: &[usize], rng: &mut Rng) -> Var {
        let n = shape.iter().product();
        Var::from_tensor(&Tensor::from_vec(rng.normals(n), shape, &Device::Cpu).unwrap()).unwrap()
    }

    /// A product.
    type Product<'a> = &'a dyn Fn(&Tensor, &Tensor) -> Tensor;

    /// The op itself (not `matmul`, which could fall back to candle's unseen).
    fn op(x: &Tensor, w: &Tensor) -> Tensor {
        x.apply_op2(w, Matmul).unwrap()
    }

    fn candle(x: &Tensor, w: &Tensor) -> Tensor {
        x.matmul(w).unwrap()
    }

    /// Two layers x W0 -> relu -> W1 under `product`, the loss sum(y * c) (c random): the output's
    /// bits and, for each of `asked`, its gradient's bits or None when the store has none.
    fn run(product: Product, x: &Tensor, w: [&Tensor; 2], c: &Tensor, asked: &[&Tensor]) -> Vec<Option<Vec<u32>>> {
        let y = product(&product(x, w[0]).relu().unwrap(), w[1]);
        let g = (&y * c).unwrap().sum_all().unwrap().backward().unwrap();
        let mut out = vec![Some(bits(&y))];
        out.extend(asked.iter().map(|t| g.get(t).map(bits)));
        out
    }

    #[test]
    fn gradients_it_gives_are_candles_and_untracked_sides_get_none() {
        let dev = Device::Cpu;
        let mut rng = Rng::new(5);
        let (m, rows, d, h, o) = (2, 7, 5, 6, 3);
        let (x, w0, w1) = (var(&[m, rows, d], &mut rng), var(&[m, d, h], &mut rng), var(&[m, h, o], &mut rng));
        let c = Tensor::from_vec(rng.normals(m * rows * o), (m, rows, o), &dev).unwrap();
        let (xt, w0t, w1t) = (x.as_tensor(), w0.as_tensor(), w1.as_tensor());

        // Everything tracked: the op's output and every gradient are candle's, bit for bit.
        let both = run(&op, xt, [w0t, w1t], &c, &[xt, w0t, w1t]);
        assert!(both.iter().all(|g| g.is_some()));
        assert_eq!(both, run(&candle, xt, [w0t, w1t], &c, &[xt, w0t, w1t]));

        // Input data (untracked): candle stores a gradient for it, the op none; the weights' are
        // the same bits.
        let data = xt.detach();
        let ours = run(&op, &data, [w0t, w1t], &c, &[&data, w0t, w1t]);
        let theirs = run(&candle, &data, [w0t, w1t], &c, &[&data, w0t, w1t]);
        assert!(theirs[1].is_some() && ours[1].is_none(), "no gradient for data");
        assert_eq!((&ours[0], &ours[2..]), (&theirs[0], &theirs[2..]));

        // Detached weights (a critic held fixed): no weight gradients, the input's the same bits.
        let (f0, f1) = (w0t.detach(), w1t.detach());
        let ours = run(&op, xt, [&f0, &f1], &c, &[xt, &f0, &f1]);
        let theirs = run(&candle, xt, [&f0, &f1], &c, &[xt, &f0, &f1]);
        assert!(theirs[2].is_some() && ours[2].is_none() && ours[3].is_none(), "no gradient for fixed weights");
        assert_eq!(&ours[..2], &theirs[..2]);
        assert_eq!(ours[1], both[1], "the input's gradient does not depend on the weights' being tracked");

        // Operands at an offset and strided: member 1 narrowed out (the baselines'
        // `member_forward`), and a transposed weight.
        let x1 = xt.narrow(0, 1, 1).unwrap();
        let w0s = var(&[1, h, d], &mut rng);
        let w0st = w0s.as_tensor().transpose(1, 2).unwrap();
        assert!(!w0st.is_contiguous());
        let w11 = w1t.narrow(0, 1, 1).unwrap();
        let c1 = c.narrow(0, 1, 1).unwrap();
        let asked = [xt, w0s.as_tensor(), w1t];
        assert_eq!(run(&op, &x1, [&w0st, &w11], &c1, &asked), run(&candle, &x1, [&w0st, &w11], &c1, &asked));
    }

    #[test]
    fn shapes_it_does_not_take_are_candles() {
        let dev = Device::Cpu;
        let mut rng = Rng::new(9);
        let t = |shape: &[usize], rng: &mut Rng| {
            Tensor::from_vec(rng.normals(shape.iter().product()), shape, &dev).unwrap()
        };
        // A 2-d product is the op's (one batch), with candle's values.
        let (a, b) = (t(&[4, 3], &mut rng), t(&[3, 2], &mut rng));
        assert_eq!(bmnk(a.dims(), b.dims()), Some((1, 4, 2, 3)));
        assert_eq!(bits(&matmul(&a, &b).unwrap()), bits(&candle(&a, &b)));
        // Empty products and mismatched shapes go to candle: zeros, and candle's own error.
        let (e, f) = (t(&[2, 0, 3], &mut rng), t(&[2, 3, 4], &mut rng));
        assert_eq!(bmnk(e.dims(), f.dims()), None);
        assert_eq!(matmul(&e, &f).unwrap().dims(), &[2, 0, 4]);
        let g = t(&[3, 3, 4], &mut rng);
        assert_eq!(bmnk(f.dims(), g.dims()), None);
        assert!(matmul(&f, &g).is_err());
    }
}

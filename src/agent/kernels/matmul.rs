//! x W for the networks' layers: candle's matmul, values and gradients bit for bit, with two
//! costs of candle's left out.
//! - **Gradients nobody asked for.** candle's backward (0.11, `Op::Matmul`) computes both
//!   products unconditionally, `g W^T` for the input and `x^T g` for the weights, and adds each
//!   into a fresh zero tensor even when that side is input data or a detached weight. Two such
//!   sides occur in every offline update: every network's first layer reads data (the states
//!   and actions), and the short-term actor's term of eq (19), -Q(s, pi_phi(s)), differentiates
//!   the critic in the action only (`crate::agent::nets::Critics::mean_q_fixed`, its weights detached),
//!   so the critic's `x^T g` per layer was thrown away. This op's backward computes a side's
//!   product only when the graph tracks that side, with the very tensor ops of candle's arm.
//! - **Zeroing the output.** candle's CPU matmul fills each output with zeros, then has gemm
//!   overwrite it (`read_dst` false). [`gemm_f32`] makes candle's gemm call, the same arguments,
//!   into a destination it does not fill first. Every product of the layers goes through it:
//!   the graph-recording forwards, their backward's products and the values-only `infer`.
//!
//! [`matmul`] runs this op on CPU tensors of candle's matmul shapes and candle's `matmul` on
//! anything else; inside the op, layouts `gemm_f32` does not take, other dtypes and the `mkl`
//! feature run candle's storage matmul (`BackendStorage::matmul`). Tests
//! `matmul::tests::gradients_it_gives_are_candles_and_untracked_sides_get_none` and
//! `shapes_it_does_not_take_are_candles` hold it to candle's values and gradients.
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
    let batch = x[..r - 2].iter().try_fold(1usize, |p, d| p.checked_mul(*d))?;
    // (An output too large to count is left to candle, as an empty one is.)
    let outputs = batch.checked_mul(m)?.checked_mul(n)?;
    (k == k2 && k > 0 && outputs > 0).then_some((batch, m, n, k))
}

/// candle's gemm call for an f32 product (its CPU `MatMul` without the `mkl` feature: the same
/// strides, batch offsets, scale factors and threads, so the same values), into a destination
/// gemm writes whole instead of one candle first fills with zeros (memset was 2.4% of `perf`'s
/// samples in `bench agent`, 1.2% after, docs/performance.md). A single row or column (m = 1
/// or n = 1) still gets a zeroed destination: gemm's gemv kernels take the destination as a
/// `&mut` slice, which must hold initialised values. None, for the caller to run candle's own, for
/// ranks other than 2 and 3 and for a batch stride of 0 on either side (candle folds a
/// batch-invariant W into the rows; both are left to it for simplicity), and under `mkl`.
#[cfg(not(feature = "mkl"))]
fn gemm_f32(
    x: &[f32],
    xl: &Layout,
    w: &[f32],
    wl: &Layout,
    (batch, m, n, k): (usize, usize, usize, usize),
) -> Option<Vec<f32>> {
    let (xs, ws) = (xl.stride(), wl.stride());
    let r = xs.len();
    // The offset from one batch's operand to the next: candle's for rank 2 and 3.
    let skip = |st: &[usize], whole: usize| match st.len() {
        2 => Some(whole),
        3 => Some(st[0]),
        _ => None,
    };
    let (x_skip, w_skip) = (skip(xs, m * k)?, skip(ws, k * n)?);
    if w_skip == 0 || (batch > 1 && x_skip == 0) {
        return None;
    }
    let (x, w) = (&x[xl.start_offset()..], &w[wl.start_offset()..]);
    let last = |i: usize| (batch - 1) * i;
    // Every element gemm reads lies inside the storage (candle's layouts guarantee it; checked,
    // as the pointers below are raw).
    if last(x_skip) + (m - 1) * xs[r - 2] + (k - 1) * xs[r - 1] >= x.len()
        || last(w_skip) + (k - 1) * ws[r - 2] + (n - 1) * ws[r - 1] >= w.len()
    {
        return None;
    }
    let threads = candle_core::utils::get_num_threads();
    let parallelism = if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
    let len = batch * m * n; // no overflow: `bmnk` counted it
    let vector = m == 1 || n == 1;
    let mut y: Vec<f32> = if vector { vec![0f32; len] } else { Vec::with_capacity(len) };
    for step in 0..batch {
        // SAFETY: the destination has room for batch * m * n values, row-major m x n per batch;
        // with read_dst false gemm writes each of them and reads none (k > 0, checked by
        // `bmnk`; gemm-common 0.19 sets alpha to 0 then, in its blocked, horizontal, gevv and
        // gemv paths), and the operands' reads were bounded above.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                y.as_mut_ptr().add(step * m * n),
                1,
                n as isize,
                false,
                x.as_ptr().add(step * x_skip),
                xs[r - 1] as isize,
                xs[r - 2] as isize,
                w.as_ptr().add(step * w_skip),
                ws[r - 1] as isize,
                ws[r - 2] as isize,
                0f32,
                1f32,
                false,
                false,
                false,
                parallelism,
            );
        }
    }
    if !vector {
        // SAFETY: every one of the batch * m * n values was written by gemm above.
        unsafe { y.set_len(len) };
    }
    Some(y)
}

/// Under `mkl` candle's matmul runs MKL's sgemm: the caller runs it.
#[cfg(feature = "mkl")]
fn gemm_f32(_: &[f32], _: &Layout, _: &[f32], _: &Layout, _: (usize, usize, usize, usize)) -> Option<Vec<f32>> {
    None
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
        let product = match (x, w) {
            (CpuStorage::F32(xv), CpuStorage::F32(wv)) => gemm_f32(xv, xl, wv, wl, dims).map(CpuStorage::F32),
            _ => None,
        };
        match product {
            Some(y) => Ok((y, shape)),
            None => Ok((x.matmul(w, dims, xl, wl)?, shape)),
        }
    }

    fn bwd(&self, x: &Tensor, w: &Tensor, _y: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        // candle's `Op::Matmul` backward, each product only for a side the graph tracks.
        // (The products themselves through this op's forward, candle's gemm call.)
        let gx = x.track_op().then(|| matmul(grad, &w.t()?)).transpose()?;
        let gw = w.track_op().then(|| matmul(&x.t()?, grad)).transpose()?;
        Ok((gx, gw))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::test_tensors::{bits, tensor, var};
    use crate::rng::Rng;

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
        // the same bits. Through `matmul` itself, which routes these rank-3 shapes to the op.
        let data = xt.detach();
        assert_eq!(bmnk(data.dims(), w0t.dims()), Some((m, rows, h, d)));
        let routed = |x: &Tensor, w: &Tensor| matmul(x, w).unwrap();
        let ours = run(&routed, &data, [w0t, w1t], &c, &[&data, w0t, w1t]);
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
        let mut rng = Rng::new(9);
        let t = tensor;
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

    /// `gemm_f32` on two tensors' storages, against candle's `matmul`: Some(equal bits) when it
    /// takes the layouts, None when it leaves them to candle.
    fn direct_is_candles(x: &Tensor, w: &Tensor) -> Option<bool> {
        let dims = bmnk(x.dims(), w.dims()).unwrap();
        let ((xs, xl), (ws, wl)) = (x.storage_and_layout(), w.storage_and_layout());
        let (candle_core::Storage::Cpu(CpuStorage::F32(xv)), candle_core::Storage::Cpu(CpuStorage::F32(wv))) =
            (&*xs, &*ws)
        else {
            panic!("f32 CPU tensors")
        };
        let y = gemm_f32(xv, xl, wv, wl, dims)?;
        let want = candle(x, w).flatten_all().unwrap().to_vec1::<f32>().unwrap();
        Some(y.iter().map(|v| v.to_bits()).eq(want.iter().map(|v| v.to_bits())))
    }

    #[test]
    fn products_into_an_unfilled_destination_are_candles_bit_for_bit() {
        // The layouts the layers and their backward multiply: contiguous batches, 2-d, a
        // transposed W (g W^T) and x (x^T g), a member narrowed out at an offset; then a
        // batch-invariant W (stride 0), which candle folds into rows and `gemm_f32` leaves to it.
        let mut rng = Rng::new(13);
        let t = tensor;
        let takes = !cfg!(feature = "mkl");
        let taken = |x: &Tensor, w: &Tensor| {
            let r = direct_is_candles(x, w);
            assert_eq!(r.is_some(), takes, "{:?} x {:?}", x.dims(), w.dims());
            assert_ne!(r, Some(false), "{:?} x {:?}", x.dims(), w.dims());
        };
        // The layers' own depths, and one past gemm's depth block (512 or more: 1500), whose
        // later blocks add to what the first wrote.
        let (x, w) = (t(&[3, 70, 300], &mut rng), t(&[3, 300, 40], &mut rng));
        taken(&x, &w);
        taken(&t(&[2, 20, 1500], &mut rng), &t(&[2, 1500, 30], &mut rng));
        // gemm's vector kernels: one row, one column (a critic's head; its x^T g with x
        // transposed), and depths of 1 and 2 (gevv).
        taken(&t(&[3, 1, 300], &mut rng), &t(&[3, 300, 40], &mut rng));
        taken(&t(&[3, 70, 300], &mut rng), &t(&[3, 300, 1], &mut rng));
        taken(&t(&[3, 70, 256], &mut rng).t().unwrap(), &t(&[3, 70, 1], &mut rng));
        taken(&t(&[4, 2], &mut rng), &t(&[2, 5], &mut rng));
        taken(&t(&[4, 1], &mut rng), &t(&[1, 5], &mut rng));
        taken(&t(&[9, 29], &mut rng), &t(&[29, 256], &mut rng));
        let wt = t(&[3, 40, 300], &mut rng).t().unwrap();
        assert!(!wt.is_contiguous());
        taken(&x, &wt);
        let g = t(&[3, 70, 40], &mut rng);
        taken(&x.t().unwrap(), &g);
        taken(&x.narrow(0, 1, 1).unwrap(), &w.narrow(0, 2, 1).unwrap());
        let shared = t(&[1, 300, 40], &mut rng).broadcast_as((3, 300, 40)).unwrap();
        assert_eq!(direct_is_candles(&x, &shared), None);
        assert_eq!(bits(&matmul(&x, &shared).unwrap()), bits(&candle(&x, &shared)));
    }
}

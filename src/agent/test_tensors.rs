//! Tensors for the agent's unit tests (compiled for tests only): a tensor's values as bits, for
//! bit-for-bit comparisons, and seeded variables.

use candle_core::{Device, Tensor, Var};

use crate::rng::Rng;

/// A tensor's values, flattened, as their f32 bit patterns (so -0 and NaN payloads count).
pub fn bits(t: &Tensor) -> Vec<u32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|f| f.to_bits()).collect()
}

/// A CPU tensor of `shape` with standard normal values from `rng` (data: no gradient).
pub fn tensor(shape: &[usize], rng: &mut Rng) -> Tensor {
    Tensor::from_vec(rng.normals(shape.iter().product()), shape, &Device::Cpu).unwrap()
}

/// [`tensor`] as a variable.
pub fn var(shape: &[usize], rng: &mut Rng) -> Var {
    Var::from_tensor(&tensor(shape, rng)).unwrap()
}

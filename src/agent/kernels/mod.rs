//! The agent's own CPU kernels for its networks' layers: candle ops that give candle's values
//! (and gradients) bit for bit and leave out work candle's general ops do (docs/performance.md
//! has what each saves):
//! - [`matmul`]: each layer's product through candle's gemm call, into an output it does not
//!   zero first, its backward computing only the gradients the graph tracks;
//! - [`bias_relu`]: each layer's bias and ReLU as one graph node (and in place, for values
//!   alone);
//! - [`shared_state`]: the critics' first layer computed once per state for the E-step's
//!   candidates at that state;
//! - [`operand`]: reading an op's f32 operands out of candle's storage.
//!
//! The ops' tests hold each to candle's own ops, bit for bit.

pub(crate) mod bias_relu;
pub(crate) mod matmul;
pub(crate) mod operand;
pub(crate) mod shared_state;

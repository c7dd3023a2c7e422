//! What the agent's custom candle ops share (the kernels here, the Polyak average in
//! `nets`, Adam's in-place update): an operand's f32 values, read (or written, for an in-place
//! op) straight out of candle's CPU storage, refusing a dtype or a layout their loops do not
//! handle.

use candle_core::{CpuStorage, Layout, Result};

/// The f32 values of a custom op's contiguous CPU operand (`op` names the op in the error).
pub fn operand<'a>(op: &str, s: &'a CpuStorage, l: &Layout) -> Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else { candle_core::bail!("{op}: f32 only") };
    let Some((o1, o2)) = l.contiguous_offsets() else { candle_core::bail!("{op}: contiguous tensors only") };
    Ok(&v[o1..o2])
}

/// [`operand`] for the operand an in-place op writes.
pub fn operand_mut<'a>(op: &str, s: &'a mut CpuStorage, l: &Layout) -> Result<&'a mut [f32]> {
    let CpuStorage::F32(v) = s else { candle_core::bail!("{op}: f32 only") };
    let Some((o1, o2)) = l.contiguous_offsets() else { candle_core::bail!("{op}: contiguous tensors only") };
    Ok(&mut v[o1..o2])
}

//! Fused kernels for training small recurrent networks on a CPU.
//!
//! On a CPU, PyTorch runs a GRU one time step at a time as a dozen tiny tensor operations per step
//! and layer, each with its dispatch and autograd bookkeeping; at the widths the TimeGAN family uses
//! (24 units, batches of 64-128) that overhead, not arithmetic, is the cost of training. [`gru`] runs
//! a layer's loop over time in one call: one small matrix product and one vectorised pass over the
//! gates per step, forward and backward.
pub mod gru;

pub use gru::{GruError, GruGrads, GruShape, GruTrace, Recurrence};

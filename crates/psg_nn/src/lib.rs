//! Fused kernels for training small recurrent networks on a CPU.
//!
//! On a CPU, PyTorch runs a GRU or an LSTM one time step at a time as a dozen tiny tensor operations
//! per step and layer, each with its dispatch and autograd bookkeeping; at the widths psg trains
//! (the GANs' 24 units, the quick inference model's 32, batches of 32-128) that overhead, not
//! arithmetic, is the cost of training. [`gru`] and [`lstm`] run a layer's loop over time in one call:
//! one small matrix product and one vectorised pass over the gates per step, forward and backward.
//! [`attention`] does the same for the self-attention of TTGAN's small Transformers.
pub mod attention;
pub mod gru;
mod kernel;
pub mod lstm;

pub use attention::{
    attention_backward, attention_forward, AttentionError, AttentionShape, AttentionTrace,
};
pub use gru::{Gru, GruGrads, GruTrace};
pub use kernel::{Shape, ShapeError};
pub use lstm::{Lstm, LstmTrace};

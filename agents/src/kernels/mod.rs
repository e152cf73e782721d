//! The kernels room: the vectorised number crunching under the networks, and nothing above
//! it. Each kernel works on plain slices and dimensions (the nets, learners and policies of the
//! crate call down into it, never the other way), so that it can be read, tested and measured
//! on its own.
//!
//! - [`mlp32`]: the paper network's f32 minibatch loss and gradient (one tanh layer, one
//!   output), chosen per instruction set at run time.
//! - `setnet`: the set network's fused minibatch passes, bit for bit `matrixmultiply::sgemm`'s
//!   results where the CPU has AVX-512 (crate-internal).
//! - [`peak`]: the core's measured f32 FMA peak, the yardstick of `swarm bench model`.

pub mod mlp32;
pub mod peak;
pub(crate) mod setnet;

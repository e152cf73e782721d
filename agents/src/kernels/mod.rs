//! The kernels room: the vectorised number crunching under the networks, and nothing above
//! it. Each kernel works on plain slices and dimensions (the nets, learners and policies of the
//! crate call down into it, never the other way), so that it can be read, tested and measured
//! on its own.
//!
//! Each kernel is written once, generic over a SIMD token of the `pulp` crate, and compiled
//! per instruction set; which one runs is chosen at run time:
//!
//! - [`mlp32`]: the paper network's f32 minibatch loss and gradient (one tanh layer, one
//!   output), for AVX-512, AVX2 with FMA or plain Rust (`isa.rs`: the choice and what the
//!   kernel needs beyond pulp).
//! - `setnet`: the set network's fused minibatch passes, bit for bit `matrixmultiply::sgemm`'s
//!   results where the CPU has AVX-512 (crate-internal).
//! - [`peak`]: the core's measured f32 FMA peak, the yardstick of `swarm bench model`.
//!
//! `unsafe` is left where a token cannot express the access: loads and stores through
//! pointers at offsets the entry points have checked (each checked again in debug builds).
#![deny(unsafe_op_in_unsafe_fn)]

mod isa;
pub mod mlp32;
pub mod peak;
pub(crate) mod setnet;

//! Vector access for the set kernels: which lanes of a vector lie inside a row, and loads and
//! stores of those lanes at offsets that the entry points of [`super`] have bounded (checked
//! again here in debug builds).

use pulp::{MemMask, Simd};

/// The lanes of one vector that lie inside a row: all of them, or the first `count`.
pub(super) struct Part<S: Simd> {
    mask: MemMask<S::m32s>,
    /// Lanes inside the row.
    pub count: usize,
}

impl<S: Simd> Clone for Part<S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S: Simd> Copy for Part<S> {}

impl<S: Simd> Part<S> {
    /// The lanes of the vector starting at column `j` of a row of `n` columns.
    #[inline(always)]
    pub fn of(s: S, j: usize, n: usize) -> Self {
        let count = n.saturating_sub(j).min(S::F32_LANES);
        // the bare mask: pulp's own carries a jump into hand-written partial loads, slower in
        // a loop than the masked load instruction
        Self { mask: MemMask::new(s.mask_between_m32s(0, count as u32).mask()), count }
    }
}

/// The parts of the NV vectors from column `j0` of a row of `n` columns.
#[inline(always)]
pub(super) fn parts<S: Simd, const NV: usize>(s: S, j0: usize, n: usize) -> [Part<S>; NV] {
    std::array::from_fn(|v| Part::of(s, j0 + v * S::F32_LANES, n))
}

/// The lanes `part` of the vector at `data[at..]` (all of them when FULL, by a plain load: the
/// masked one is slower where it crosses a cache line), the others 0.
///
/// # Safety
/// `data[at..at + part.count]` is inside `data` (and `part.count` is every lane when FULL).
#[inline(always)]
pub(super) unsafe fn load<S: Simd, const FULL: bool>(s: S, part: Part<S>, data: &[f32], at: usize) -> S::f32s {
    debug_assert!(at + part.count <= data.len() && (!FULL || part.count == S::F32_LANES), "load at {at} of {}", data.len());
    let p = data.as_ptr().wrapping_add(at);
    if FULL {
        // SAFETY: the lanes are inside `data` (the caller's promise); a vector type of pulp
        // has the alignment of its lanes
        unsafe { p.cast::<S::f32s>().read_unaligned() }
    } else {
        // SAFETY: the masked lanes are inside `data` (the caller's promise), the others are
        // not touched
        unsafe { s.mask_load_ptr_f32s(part.mask, p) }
    }
}

/// Stores the lanes `part` of `x` at `data[at..]` (all of them when FULL).
///
/// # Safety
/// As for [`load`].
#[inline(always)]
pub(super) unsafe fn store<S: Simd, const FULL: bool>(s: S, part: Part<S>, data: &mut [f32], at: usize, x: S::f32s) {
    debug_assert!(at + part.count <= data.len() && (!FULL || part.count == S::F32_LANES), "store at {at} of {}", data.len());
    let p = data.as_mut_ptr().wrapping_add(at);
    if FULL {
        // SAFETY: as in `load`; `data` is borrowed mutably
        unsafe { p.cast::<S::f32s>().write_unaligned(x) }
    } else {
        // SAFETY: as in `load`; `data` is borrowed mutably
        unsafe { s.mask_store_ptr_f32s(part.mask, p, x) }
    }
}

/// `data[at]`.
///
/// # Safety
/// `at < data.len()`.
#[inline(always)]
pub(super) unsafe fn get(data: &[f32], at: usize) -> f32 {
    debug_assert!(at < data.len(), "element {at} of {}", data.len());
    // SAFETY: in bounds (the caller's promise)
    unsafe { *data.get_unchecked(at) }
}

/// Runs `$f::<NV, FULL>(s, j0, parts, args..)` over the panels of up to four vectors of
/// columns of rows of `$n` (FULL: every lane of the NV vectors is in the row).
macro_rules! by_panels {
    ($s:expr, $n:expr, $f:ident($($arg:expr),*)) => {{
        let (s, n) = ($s, $n);
        let lanes = S::F32_LANES;
        let mut j0 = 0;
        while j0 < n {
            let cols = (n - j0).min(4 * lanes);
            match (cols.div_ceil(lanes), cols % lanes == 0) {
                (1, false) => $f::<S, 1, false>(s, j0, parts::<S, 1>(s, j0, n), $($arg),*),
                (1, true) => $f::<S, 1, true>(s, j0, parts::<S, 1>(s, j0, n), $($arg),*),
                (2, false) => $f::<S, 2, false>(s, j0, parts::<S, 2>(s, j0, n), $($arg),*),
                (2, true) => $f::<S, 2, true>(s, j0, parts::<S, 2>(s, j0, n), $($arg),*),
                (3, false) => $f::<S, 3, false>(s, j0, parts::<S, 3>(s, j0, n), $($arg),*),
                (3, true) => $f::<S, 3, true>(s, j0, parts::<S, 3>(s, j0, n), $($arg),*),
                (_, false) => $f::<S, 4, false>(s, j0, parts::<S, 4>(s, j0, n), $($arg),*),
                (_, true) => $f::<S, 4, true>(s, j0, parts::<S, 4>(s, j0, n), $($arg),*),
            }
            j0 += 4 * lanes;
        }
    }};
}
pub(super) use by_panels;

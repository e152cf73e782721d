//! The mirroring that brings the anchor into the arena's lower-left quarter ([`Frame`]): the
//! networks see every world in that frame, so a network trained for one corner herds to all
//! four; their headings are mirrored back.
//!
//! ```
//! use agents::model::{Frame, HerdingParams};
//! let f = Frame::of(&HerdingParams { anchor: [3.0, 0.0], ..Default::default() });
//! assert_eq!(f.point([2.5, 1.0]), [0.5, 1.0]);
//! assert_eq!(f.heading(0), 4); // +x in the world is -x in the frame
//! ```

use super::herding::{Vec2, HEADINGS};
use super::params::HerdingParams;

/// The mirroring that brings the anchor into the arena's lower-left quarter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    flip_x: bool,
    flip_y: bool,
    width: f64,
    height: f64,
}

impl Frame {
    /// The frame of the world `p`.
    pub fn of(p: &HerdingParams) -> Self {
        Self { flip_x: p.anchor[0] > 0.5 * p.width, flip_y: p.anchor[1] > 0.5 * p.height, width: p.width, height: p.height }
    }

    /// A point in the mirrored frame (the map is its own inverse).
    pub fn point(&self, q: Vec2) -> Vec2 {
        [if self.flip_x { self.width - q[0] } else { q[0] }, if self.flip_y { self.height - q[1] } else { q[1] }]
    }

    /// Heading `k` in the other frame (its own inverse): a flip of x maps phi to pi - phi, a
    /// flip of y maps phi to -phi.
    pub fn heading(&self, k: usize) -> usize {
        let mut k = k % HEADINGS;
        if self.flip_x {
            k = (HEADINGS + 4 - k) % HEADINGS;
        }
        if self.flip_y {
            k = (HEADINGS - k) % HEADINGS;
        }
        k
    }
}

//! The rerun API the recorder uses, under one name: rerun's SDK (`re_sdk`: the recording stream,
//! its sinks, the viewer layout, spawning a viewer) with the archetypes and components of
//! `re_sdk_types`, as the `rerun` crate re-exports them. The recorder depends on these two
//! crates rather than on `rerun`, which adds the data-platform client, the chunk store and
//! their TLS stack (about a third of a cold build) that a recorder writing `.rrd` files and
//! streaming to a viewer does not use.
pub use re_chunk::TimeColumn;
pub use re_sdk::*;
pub use re_sdk_types::archetypes::{Arrows2D, Boxes2D, LineStrips2D, Points2D, Scalars, TextDocument, TextLog, Transform3D};
pub use re_sdk_types::components;
pub use re_sdk_types::components::{Color, TextLogLevel};

//! Neighbour search: the cell list, the fixed order in which pairs are visited
//! ([`cells`](self)), and the distance test four candidates at a time (`scan`).

mod cells;
pub(crate) mod scan;

pub use cells::*;

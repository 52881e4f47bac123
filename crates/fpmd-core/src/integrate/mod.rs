//! Time integration (docs/model.md §5).

pub(crate) mod sweep;

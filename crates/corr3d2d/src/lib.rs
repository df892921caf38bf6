//! geloc-corr3d2d (being built; see ARCHITECTURE.md).

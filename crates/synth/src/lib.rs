//! geloc-synth (being built; see ARCHITECTURE.md).

//! geloc-shard (being built; see ARCHITECTURE.md).

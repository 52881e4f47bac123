//! Criterion micro-benchmarks of fpmd-core: see `benches/` and bench/README.md.

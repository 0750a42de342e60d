//! Helpers for the multi-process tests live in `tests/tests/`; this crate has no library code.

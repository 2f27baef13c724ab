//! Shared helpers for the infeat test suite (the tests live in `tests/`).

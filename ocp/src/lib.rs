//! Domain-agnostic optimal control by multiple shooting.

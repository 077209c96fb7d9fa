//! Integration tests, one module per area.
mod contact;
mod cwc;

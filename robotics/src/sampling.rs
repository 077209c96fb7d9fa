//! Configuration sampling (placeholder filled below).

//! The guide to plugging in your own environment and policy (`docs/extending.md`). Its
//! example is compiled and run as this module's documentation test.
#![doc = include_str!("../../../docs/extending.md")]

//! Helpers shared by the integration-test modules.

pub mod cli;
pub mod counting_alloc;
pub mod data;
pub mod svg;

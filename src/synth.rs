//! Synthetic labelled motions for fixtures and the demo (placeholder; being written).

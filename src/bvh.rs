//! *I/O*: reading and writing BVH motion files (placeholder; being written).

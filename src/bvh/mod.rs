//! Bounding volume hierarchy: build and traversal kernels. (Being written.)

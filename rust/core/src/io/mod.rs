//! Reading and writing point clouds.

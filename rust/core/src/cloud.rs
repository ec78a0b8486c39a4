//! The point cloud type shared by every stage.

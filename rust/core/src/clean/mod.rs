//! Cleaning: filters that say which points go and why ([`Selection`]), voxel downsampling and
//! mean-shift denoising (seed 001 §3.2.1, seed 000 eq. 1–2).
//!
//! Filters never shrink a cloud silently: each returns a [`Selection`] over its input, and
//! [`Selection::apply`] makes the reduced cloud with all attributes. [`clean`] runs a stack of
//! filters in order; its default (floating clusters, small clusters, then the surface
//! residual) is the one the accuracy tests measure against far, near-surface, clustered and
//! floating outliers.
mod components;
mod crop;
mod duplicates;
mod floating;
mod mean_shift;
mod residual;
mod selection;
mod stack;
mod statistical;
mod voxel;

pub use components::{connected_clusters, remove_small_clusters, ClusterParams};
pub use crop::{crop, remove_non_finite, CropParams, Region};
pub use duplicates::{remove_duplicates, DuplicateParams};
pub use floating::{remove_floating_clusters, FloatingParams};
pub use mean_shift::{mean_shift, MeanShift, MeanShiftParams, ShiftMode};
pub use residual::{remove_surface_outliers, ResidualParams};
pub use selection::{Reason, Selection};
pub use stack::{clean, clean_with_spacing, radius_spacing, CleanParams, Filter};
pub use statistical::{remove_radius_outliers, remove_statistical_outliers, RadiusParams, StatisticalParams};
pub use voxel::{downsample_voxel, VoxelMode, VoxelParams, Voxels};

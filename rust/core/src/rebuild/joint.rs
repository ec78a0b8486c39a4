//! The faces joined by tangent edges fitted together, so that their shared boundary comes from
//! the data of both sides before both are constrained to it.
//!
//! Fitted alone, each face's offset field reaches its tangent edges only by extrapolating past
//! the rim of its data (the segmentation leaves a band at every edge unassigned), and on a narrow
//! fillet both long edges are such extrapolations. Here one least-squares problem holds every
//! field of a tangent-connected group: each face's grid values and fairing at its first spans,
//! plus rows asking neighbouring fields to agree in offset and in G1 slope along their edges,
//! weighted well above the data. The data of one face then inform its neighbours' boundaries
//! across the band. Pass 2 ([`super::edges::tangent_constraints`]) still enforces the shared
//! boundary exactly; after this pass the two sides it averages already agree.
use std::collections::BTreeMap;

use super::edges::TangentEdge;
use super::field::{FieldFit, SplineField};

/// Agreement rows weigh this many times the groups' data in all.
const AGREEMENT: f64 = 10.0;

/// Largest group solved jointly (control values): the system is dense. Larger groups keep
/// their separate fits.
const MOST_UNKNOWNS: usize = 2500;

/// New fields for the faces of every tangent-connected group (None for a face left as it was).
/// `fits` holds each face's data rows at its current spans (None for a face without data),
/// `edges` the tangent edges with their samples, `mesh` the grid mesh (mm) that scales the
/// slope rows.
pub(crate) fn fit_jointly(
    fits: &[Option<FieldFit>],
    edges: &[TangentEdge],
    fairing: f64,
    mesh: f64,
) -> Vec<Option<SplineField>> {
    let mut out = vec![None; fits.len()];
    for group in groups(fits, edges) {
        // A group holds only faces with data rows.
        let members: Vec<(usize, &FieldFit)> = group.iter().filter_map(|&f| Some((f, fits[f].as_ref()?))).collect();
        let local = |f: usize| members.iter().position(|&(g, _)| g == f);
        let mut start = vec![0usize; members.len() + 1];
        for (k, (_, fit)) in members.iter().enumerate() {
            start[k + 1] = start[k] + fit.count();
        }
        let n = start[members.len()];
        if n > MOST_UNKNOWNS {
            continue;
        }
        // Block diagonal: each face's own normal equations with its fairing.
        let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut rhs = nalgebra::DVector::<f64>::zeros(n);
        let mut data = 0.0;
        for (k, (_, fit)) in members.iter().enumerate() {
            data += fit.data_weight();
            let c = fit.count();
            let (a, b) = (*fit).clone().normal_equations(fairing);
            for i in 0..c {
                rhs[start[k] + i] = b[i];
                for j in 0..c {
                    m[(start[k] + i, start[k] + j)] = a[i * c + j];
                }
            }
        }
        // Agreement along the group's edges: f_A = f_B, and the slopes across the edge, each
        // over the stretch 1 + d κ of its offset surface, opposite (G1).
        let inside: Vec<_> =
            edges.iter().filter_map(|e| Some((local(e.faces[0])?, local(e.faces[1])?, &e.samples))).collect();
        let rows: usize = inside.iter().map(|e| e.2.len()).sum();
        let w_value = AGREEMENT * data / rows.max(1) as f64;
        let w_slope = w_value * mesh * mesh;
        for (ka, kb, rs) in inside {
            for r in rs {
                let d = 0.5 * (r.offset[0] + r.offset[1]);
                for slope in [false, true] {
                    let mut row: Vec<(usize, f64)> = Vec::with_capacity(32);
                    for (side, k) in [(0, ka), (1, kb)] {
                        let (idx, a) = members[k].1.row_at(r.uv[side][0], r.uv[side][1], slope.then_some(r.inward[side]));
                        let factor = match (slope, side) {
                            (false, 0) => 1.0,
                            (false, _) => -1.0,
                            (true, _) => 1.0 / (1.0 + d * r.kappa[side]),
                        };
                        row.extend(idx.iter().zip(&a).map(|(&i, &x)| (start[k] + i, factor * x)));
                    }
                    let w = if slope { w_slope } else { w_value };
                    for &(i, x) in &row {
                        for &(j, y) in &row {
                            m[(i, j)] += w * x * y;
                        }
                    }
                }
            }
        }
        let Some(cholesky) = m.cholesky() else { continue };
        let x = cholesky.solve(&rhs);
        for (k, (f, fit)) in members.iter().enumerate() {
            out[*f] = Some(fit.field(&x.as_slice()[start[k]..start[k + 1]]));
        }
    }
    out
}

/// The groups of two or more faces with data joined by tangent edges, faces in order.
fn groups(fits: &[Option<FieldFit>], edges: &[TangentEdge]) -> Vec<Vec<usize>> {
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut parent: Vec<usize> = (0..fits.len()).collect();
    let mut joined = vec![false; fits.len()];
    for &TangentEdge { faces: [a, b], .. } in edges {
        if fits[a].is_some() && fits[b].is_some() {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            parent[ra] = rb;
            (joined[a], joined[b]) = (true, true);
        }
    }
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for f in (0..fits.len()).filter(|&f| joined[f]) {
        groups.entry(root(&mut parent, f)).or_default().push(f);
    }
    groups.into_values().collect()
}

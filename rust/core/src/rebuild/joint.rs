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
//!
//! The system is dense. In a group too large for it, the largest faces are freed only near
//! their tangent edges, the rest of their control values held at their separate fits: far from
//! an edge the neighbours' data change nothing a B-spline can carry there.
use std::collections::BTreeMap;

use super::edges::{TangentEdge, TangentSample};
use super::field::{FieldFit, SplineField};

/// Agreement rows weigh this many times the groups' data in all.
const AGREEMENT: f64 = 10.0;

/// Largest system solved jointly (control values): it is dense. A larger group frees its largest
/// faces only near their tangent edges; one still larger keeps its separate fits.
const MOST_UNKNOWNS: usize = 2500;

/// A face freed only near its tangent edges keeps free the control values within this many
/// steps of those the edges' rows reach (B-splines reach 3 steps; 3 more let the field ease
/// into its separate fit).
const STRIP: usize = 3;

/// One agreement row of a group: its entries (member, control value, coefficient), target 0.
struct Agreement {
    /// A slope row (else a value row).
    slope: bool,
    entries: Vec<(usize, usize, f64)>,
}

/// New fields for the faces of every tangent-connected group (None for a face left as it was),
/// and which faces are in a group too large to fit jointly (they keep their separate fits).
/// `fits` holds each face's data rows at its current spans (None for a face without data) and
/// `fields` its current field on those spans, `edges` the tangent edges with their samples,
/// `mesh` the grid mesh (mm) that scales the slope rows.
pub(crate) fn fit_jointly(
    fits: &[Option<FieldFit>],
    fields: &[&SplineField],
    edges: &[TangentEdge],
    fairing: f64,
    mesh: f64,
) -> (Vec<Option<SplineField>>, Vec<bool>) {
    fit_jointly_within(fits, fields, edges, fairing, mesh, MOST_UNKNOWNS)
}

/// [`fit_jointly`] with at most `most` unknowns in one system.
fn fit_jointly_within(
    fits: &[Option<FieldFit>],
    fields: &[&SplineField],
    edges: &[TangentEdge],
    fairing: f64,
    mesh: f64,
    most: usize,
) -> (Vec<Option<SplineField>>, Vec<bool>) {
    let mut out = vec![None; fits.len()];
    let mut apart = vec![false; fits.len()];
    for group in groups(fits, edges) {
        // A group holds only faces with data rows.
        let members: Vec<(usize, &FieldFit)> = group.iter().filter_map(|&f| Some((f, fits[f].as_ref()?))).collect();
        let local = |f: usize| members.iter().position(|&(g, _)| g == f);
        let inside: Vec<_> =
            edges.iter().filter_map(|e| Some((local(e.faces[0])?, local(e.faces[1])?, e.samples.as_slice()))).collect();
        let rows = agreement_rows(&members, &inside);
        // A face's values can be held only where its current field is on its fit's spans.
        let held: Vec<Option<Vec<f64>>> = members.iter().map(|&(f, fit)| fit.values(fields[f])).collect();
        let free = free_values(&members, &rows, &held, most);
        let n = free.iter().flatten().filter(|&&x| x).count();
        if n > most {
            members.iter().for_each(|&(f, _)| apart[f] = true);
            continue;
        }
        // Numbering of the free values; the held ones keep their current values.
        let mut next = 0;
        let number: Vec<Vec<Option<usize>>> = free
            .iter()
            .map(|f| {
                f.iter()
                    .map(|&is_free| {
                        if !is_free {
                            return None;
                        }
                        next += 1;
                        Some(next - 1)
                    })
                    .collect()
            })
            .collect();
        let held: Vec<Vec<f64>> =
            held.into_iter().zip(&members).map(|(h, (_, fit))| h.unwrap_or_else(|| vec![0.0; fit.count()])).collect();
        let mut m = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut rhs = nalgebra::DVector::<f64>::zeros(n);
        // Block diagonal: each face's own normal equations with its fairing, the held values'
        // columns moved to the right-hand side.
        let mut data = 0.0;
        for (k, (_, fit)) in members.iter().enumerate() {
            data += fit.data_weight();
            let normal = (*fit).clone().normal_equations(fairing);
            for (i, &b) in normal.rhs.iter().enumerate() {
                if let Some(gi) = number[k][i] {
                    rhs[gi] += b;
                }
            }
            for (i, j, a) in normal.entries() {
                let Some(gi) = number[k][i] else { continue };
                match number[k][j] {
                    Some(gj) => m[(gi, gj)] += a,
                    None => rhs[gi] -= a * held[k][j],
                }
            }
        }
        let w_value = AGREEMENT * data / (rows.len() / 2).max(1) as f64;
        let w_slope = w_value * mesh * mesh;
        for Agreement { slope, entries } in &rows {
            let w = if *slope { w_slope } else { w_value };
            let fixed: f64 = entries.iter().filter(|e| number[e.0][e.1].is_none()).map(|e| e.2 * held[e.0][e.1]).sum();
            let open: Vec<(usize, f64)> = entries.iter().filter_map(|e| Some((number[e.0][e.1]?, e.2))).collect();
            for &(i, x) in &open {
                rhs[i] -= w * x * fixed;
                for &(j, y) in &open {
                    m[(i, j)] += w * x * y;
                }
            }
        }
        let Some(cholesky) = m.cholesky() else {
            members.iter().for_each(|&(f, _)| apart[f] = true);
            continue;
        };
        let x = cholesky.solve(&rhs);
        for (k, (f, fit)) in members.iter().enumerate() {
            let values: Vec<f64> = (0..fit.count()).map(|i| number[k][i].map_or(held[k][i], |g| x[g])).collect();
            out[*f] = Some(fit.field(&values));
        }
    }
    (out, apart)
}

/// The agreement rows of a group along its `inside` edges (the members of each side and the
/// samples): f_A = f_B, and the slopes across the edge, each over the stretch 1 + d κ of its
/// offset surface, opposite (G1).
fn agreement_rows(members: &[(usize, &FieldFit)], inside: &[(usize, usize, &[TangentSample])]) -> Vec<Agreement> {
    let mut rows = Vec::new();
    for &(ka, kb, samples) in inside {
        for r in samples {
            let d = 0.5 * (r.offset[0] + r.offset[1]);
            for slope in [false, true] {
                let mut entries = Vec::with_capacity(32);
                for (side, k) in [(0, ka), (1, kb)] {
                    let (idx, a) = members[k].1.row_at(r.uv[side][0], r.uv[side][1], slope.then_some(r.inward[side]));
                    let factor = match (slope, side) {
                        (false, 0) => 1.0,
                        (false, _) => -1.0,
                        (true, _) => 1.0 / (1.0 + d * r.kappa[side]),
                    };
                    entries.extend(idx.iter().zip(&a).map(|(&i, &x)| (k, i, factor * x)));
                }
                rows.push(Agreement { slope, entries });
            }
        }
    }
    rows
}

/// Which control values of each member are free: all, or, in a group of more than `most`, the
/// largest faces' (of those that can be `held`) near their edges only, largest first until the
/// group fits or no face is left to restrict.
fn free_values(members: &[(usize, &FieldFit)], rows: &[Agreement], held: &[Option<Vec<f64>>], most: usize) -> Vec<Vec<bool>> {
    let mut free: Vec<Vec<bool>> = members.iter().map(|(_, fit)| vec![true; fit.count()]).collect();
    let mut n: usize = members.iter().map(|(_, fit)| fit.count()).sum();
    let mut largest: Vec<usize> = (0..members.len()).filter(|&k| held[k].is_some()).collect();
    largest.sort_by_key(|&k| std::cmp::Reverse(members[k].1.count()));
    for k in largest {
        if n <= most {
            break;
        }
        let mut reached = vec![false; members[k].1.count()];
        for row in rows {
            row.entries.iter().filter(|e| e.0 == k).for_each(|e| reached[e.1] = true);
        }
        free[k] = members[k].1.near(&reached, STRIP);
        n -= free[k].iter().filter(|&&x| !x).count();
    }
    free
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rebuild::field::Axis;
    use rand::{Rng, SeedableRng};

    /// A wide face A (u in [0, 10]) and a narrow one B (u in [10, 12]) meeting along u = 10,
    /// with data on both sides of a band around it; the truth is smooth across.
    fn truth(u: f64, v: f64) -> f64 {
        0.02 * (0.35 * u).sin() + 0.004 * v - 0.0005 * u * v
    }

    fn two_faces() -> (Vec<Option<FieldFit>>, Vec<SplineField>, Vec<TangentEdge>) {
        let sigma = 0.02;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let axes = [
            (Axis::new(-1.0, 11.0, 24, false), Axis::new(0.0, 10.0, 20, false), [0.0, 9.5]),
            (Axis::new(9.0, 13.0, 4, false), Axis::new(0.0, 10.0, 20, false), [10.5, 12.0]),
        ];
        let mut fits = Vec::new();
        let mut fields = Vec::new();
        for (u, v, [a, b]) in axes {
            let mut fit = FieldFit::new(u, v);
            for i in 0..=((b - a) * 8.0) as usize {
                for j in 0..=80 {
                    let (x, y) = (a + i as f64 / 8.0, j as f64 / 8.0);
                    let noise = sigma * 3f64.sqrt() * rng.random_range(-1.0..1.0);
                    fit.add_value(x, y, truth(x, y) + noise, 1.0);
                }
            }
            fields.push(fit.clone().solve(1e-3).unwrap());
            fits.push(Some(fit));
        }
        let samples = (0..=40)
            .map(|k| {
                let v = k as f64 / 4.0;
                TangentSample {
                    t: v,
                    uv: [[10.0, v], [10.0, v]],
                    inward: [[-1.0, 0.0], [1.0, 0.0]],
                    offset: [fields[0].value(10.0, v), fields[1].value(10.0, v)],
                    slope: [0.0, 0.0],
                    kappa: [0.0, 0.0],
                }
            })
            .collect();
        (fits, fields, vec![TangentEdge { edge: 0, faces: [0, 1], samples }])
    }

    #[test]
    fn a_large_face_freed_near_its_edge_only_fits_as_the_whole_group() {
        let (fits, fields, edges) = two_faces();
        let refs: Vec<&SplineField> = fields.iter().collect();
        let n: usize = fits.iter().flatten().map(|f| f.count()).sum();
        let (whole, apart) = fit_jointly_within(&fits, &refs, &edges, 1e-3, 0.5, n);
        assert_eq!(apart, [false, false]);
        // A (27 x 23 control values) is freed near u = 10 only.
        let (strip, apart) = fit_jointly_within(&fits, &refs, &edges, 1e-3, 0.5, 400);
        assert_eq!(apart, [false, false]);
        let [wa, wb] = [whole[0].as_ref().unwrap(), whole[1].as_ref().unwrap()];
        let [sa, sb] = [strip[0].as_ref().unwrap(), strip[1].as_ref().unwrap()];
        let held = fits[0].as_ref().unwrap().values(&fields[0]).unwrap();
        let freed = fits[0].as_ref().unwrap().values(sa).unwrap();
        let moved = held.iter().zip(&freed).filter(|(a, b)| a != b).count();
        assert!(moved > 0 && moved < held.len() / 2, "{moved} of {}", held.len());
        // [strip A - B, strip - whole at the edge, separate A - B] (max), [strip, whole] to the
        // truth (sum of squares).
        let mut worst = [0.0f64; 3];
        let mut error = [0.0f64; 2];
        for k in 0..=100 {
            let v = k as f64 / 10.0;
            // Both meet along the edge, and the strip's fields follow the whole group's there.
            worst[0] = worst[0].max((sa.value(10.0, v) - sb.value(10.0, v)).abs());
            worst[1] = worst[1].max((sa.value(10.0, v) - wa.value(10.0, v)).abs());
            worst[2] = worst[2].max((fields[0].value(10.0, v) - fields[1].value(10.0, v)).abs());
            // Across both faces, the strip's error to the truth is the whole group's.
            for i in 0..=24 {
                let u = 0.5 * i as f64;
                let (s, w) = if u <= 10.0 { (sa, wa) } else { (sb, wb) };
                error[0] += (s.value(u, v) - truth(u, v)).powi(2);
                error[1] += (w.value(u, v) - truth(u, v)).powi(2);
            }
            // Far from the edge A keeps its separate fit.
            assert_eq!(sa.value(2.0, v), fields[0].value(2.0, v));
        }
        eprintln!("{worst:?} {error:?}");
        assert!(worst[0] < 1e-4 && worst[1] < 1e-4 && worst[2] > 20.0 * worst[0], "{worst:?}");
        assert!(error[0] < 1.02 * error[1], "{error:?}");
        // A group larger than the strips allow keeps its separate fits.
        let (none, apart) = fit_jointly_within(&fits, &refs, &edges, 1e-3, 0.5, 100);
        assert!(none.iter().all(Option::is_none) && apart == [true, true]);
    }
}

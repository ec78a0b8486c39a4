//! Normal orientation: the mean-neighbour rule (seed 001 eq. 1–2), towards a viewpoint, and
//! globally consistent propagation over the kNN graph.
use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::neighbours::Neighbourhoods;
use super::par::map_points;
use crate::{Error, Progress, Result};

/// Flips each normal so that `(p_i − p_m)·n_i > 0`, `p_m` the mean of its first `k` neighbours
/// (seed 001 eq. 1–2). A normal with `(p_i − p_m)·n_i = 0` keeps its sign.
///
/// # Errors
/// [`Error::Cancelled`].
pub fn orient_mean_neighbour(
    points: &[Point3<f64>],
    normals: &mut [Vector3<f64>],
    nb: &Neighbourhoods,
    k: usize,
    progress: &Progress,
) -> Result<()> {
    let k = k.min(nb.k());
    let flip = map_points(points.len(), progress, |i| {
        let nbrs = nb.knn_first(i, k);
        if nbrs.is_empty() {
            return false;
        }
        let mut m = Vector3::zeros();
        for &j in nbrs {
            m += points[j as usize].coords;
        }
        m /= nbrs.len() as f64;
        (points[i].coords - m).dot(&normals[i]) < 0.0
    })?;
    for (n, f) in normals.iter_mut().zip(flip) {
        if f {
            *n = -*n;
        }
    }
    Ok(())
}

/// Flips each normal to face `origin` (`(origin − p)·n >= 0`).
pub fn orient_towards(points: &[Point3<f64>], normals: &mut [Vector3<f64>], origin: &Point3<f64>) {
    for (p, n) in points.iter().zip(normals.iter_mut()) {
        if (origin - p).dot(n) < 0.0 {
            *n = -*n;
        }
    }
}

/// Parameters of the globally consistent orientation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConsistentParams {
    /// Graph degree: each point links to its first `k` neighbours (and is linked back). Default 10.
    pub k: usize,
    /// Where the seed normal of each connected part faces: towards this point (mm, e.g. a
    /// scanner origin), or, when `None` (default), away from the part's centroid — outward on a
    /// closed part.
    pub toward: Option<[f64; 3]>,
}

impl Default for ConsistentParams {
    fn default() -> Self {
        ConsistentParams { k: 10, toward: None }
    }
}

impl ConsistentParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` = 0 or a non-finite `toward`.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::param("orientation.k", self.k, ">= 1"));
        }
        if let Some(t) = self.toward {
            if !t.iter().all(|c| c.is_finite()) {
                return Err(Error::param("orientation.toward", format!("{t:?}"), "a finite point"));
            }
        }
        Ok(())
    }
}

/// Symmetric adjacency (CSR) of the first `k` kNN links, each row sorted and deduplicated.
pub(crate) fn symmetric_graph(nb: &Neighbourhoods, k: usize) -> (Vec<usize>, Vec<u32>) {
    let n = nb.len();
    let mut deg = vec![0usize; n];
    for i in 0..n {
        for &j in nb.knn_first(i, k) {
            deg[i] += 1;
            deg[j as usize] += 1;
        }
    }
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    for d in &deg {
        offsets.push(offsets.last().copied().unwrap_or(0) + d);
    }
    let mut fill = offsets[..n].to_vec();
    let mut adj = vec![0u32; offsets[n]];
    for i in 0..n {
        for &j in nb.knn_first(i, k) {
            adj[fill[i]] = j;
            fill[i] += 1;
            adj[fill[j as usize]] = i as u32;
            fill[j as usize] += 1;
        }
    }
    // Dedup rows in place into a compact CSR.
    let mut out_off = Vec::with_capacity(n + 1);
    out_off.push(0);
    let mut w = 0;
    for i in 0..n {
        let (s, e) = (offsets[i], offsets[i + 1]);
        adj[s..e].sort_unstable();
        let mut last = u32::MAX;
        for r in s..e {
            let v = adj[r];
            if v != last {
                adj[w] = v;
                w += 1;
                last = v;
            }
        }
        out_off.push(w);
    }
    adj.truncate(w);
    (out_off, adj)
}

#[derive(PartialEq)]
struct Edge {
    w: f64,
    to: u32,
    from: u32,
}
impl Eq for Edge {}
impl Ord for Edge {
    // Min-heap on weight, ties by target then source index: a fixed visiting order.
    fn cmp(&self, o: &Self) -> Ordering {
        o.w.total_cmp(&self.w).then(o.to.cmp(&self.to)).then(o.from.cmp(&self.from))
    }
}
impl PartialOrd for Edge {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Globally consistent orientation: a minimum spanning tree (Prim) of the symmetric kNN graph
/// with weight `1 − |n_i·n_j|` is walked from one seed per connected part, each normal taking
/// the sign that agrees with its tree parent (Hoppe et al. 1992).
///
/// The seed of a part is its point farthest from the part's centroid (ties: lowest index),
/// oriented by [`ConsistentParams::toward`]. Sequential and deterministic; O(n k log(n k)).
///
/// # Errors
/// [`Error::InvalidParam`] from [`ConsistentParams::validate`] or when `nb` holds fewer than
/// `k` neighbours; [`Error::InvalidInput`] if `normals`, `points` and `nb` differ in length;
/// [`Error::Cancelled`].
pub fn orient_consistent(
    points: &[Point3<f64>],
    normals: &mut [Vector3<f64>],
    nb: &Neighbourhoods,
    params: &ConsistentParams,
    progress: &Progress,
) -> Result<()> {
    params.validate()?;
    let n = points.len();
    if normals.len() != n {
        return Err(Error::input("normals", format!("{} normals for {n} points", normals.len())));
    }
    nb.require(n, params.k)?;
    let (off, adj) = symmetric_graph(nb, params.k.min(nb.k()));
    progress.start(2 * n as u64);
    // Connected parts in index order (BFS), so that each gets its own seed.
    let mut part = vec![u32::MAX; n];
    let mut parts: Vec<Vec<u32>> = Vec::new();
    let mut queue = Vec::new();
    for s in 0..n {
        if part[s] != u32::MAX {
            continue;
        }
        let id = parts.len() as u32;
        part[s] = id;
        queue.clear();
        queue.push(s as u32);
        let mut h = 0;
        while h < queue.len() {
            let v = queue[h] as usize;
            h += 1;
            for &u in &adj[off[v]..off[v + 1]] {
                if part[u as usize] == u32::MAX {
                    part[u as usize] = id;
                    queue.push(u);
                }
            }
        }
        parts.push(queue.clone());
    }
    progress.advance(n as u64);
    let mut visited = vec![false; n];
    let mut heap = BinaryHeap::new();
    let mut pops = 0usize;
    for members in &parts {
        let mut c = Vector3::zeros();
        for &m in members {
            c += points[m as usize].coords;
        }
        c /= members.len() as f64;
        let mut seed = members[0] as usize;
        let mut best = -1.0;
        for &m in members {
            let d = (points[m as usize].coords - c).norm_squared();
            if d > best || (d == best && (m as usize) < seed) {
                best = d;
                seed = m as usize;
            }
        }
        let want = match params.toward {
            Some(t) => Vector3::from(t) - points[seed].coords,
            None => points[seed].coords - c,
        };
        if normals[seed].dot(&want) < 0.0 {
            normals[seed] = -normals[seed];
        }
        visited[seed] = true;
        let push = |heap: &mut BinaryHeap<Edge>, normals: &[Vector3<f64>], visited: &[bool], v: usize| {
            for &u in &adj[off[v]..off[v + 1]] {
                if !visited[u as usize] {
                    let w = 1.0 - normals[v].dot(&normals[u as usize]).abs();
                    heap.push(Edge { w, to: u, from: v as u32 });
                }
            }
        };
        push(&mut heap, normals, &visited, seed);
        while let Some(e) = heap.pop() {
            let v = e.to as usize;
            if visited[v] {
                continue;
            }
            visited[v] = true;
            if normals[v].dot(&normals[e.from as usize]) < 0.0 {
                normals[v] = -normals[v];
            }
            push(&mut heap, normals, &visited, v);
            pops += 1;
            if pops % 4096 == 0 {
                progress.check()?;
                progress.advance(4096);
            }
        }
    }
    Ok(())
}

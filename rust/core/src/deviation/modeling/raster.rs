//! A raster over a face's trim region that answers most point-in-face tests by a table
//! lookup: cells no polygon chord comes near (within the region's exact band) are wholly inside
//! or wholly outside, by the same crossing parity [`TrimRegion::contains`] counts; the other
//! cells, and parameters off the raster, ask the region itself. Same answers, at a fraction of
//! the cost on faces with many chords (holes, countersinks).
use crate::design::DesignFace;
use crate::deviation::trim::TrimRegion;

/// Cells per direction.
const N: usize = 128;

const OUT: u8 = 0;
const IN: u8 = 1;
const NEAR: u8 = 2;

/// The raster of one face's trim region.
pub(crate) struct TrimRaster<'a> {
    face: &'a DesignFace,
    trim: &'a TrimRegion,
    /// [u0, v0] and the cell size in u and v; empty `cells`: every (u, v) is inside (no loops).
    origin: [f64; 2],
    cell: [f64; 2],
    cells: Vec<u8>,
}

impl<'a> TrimRaster<'a> {
    /// Rasterises `trim` (of `face`).
    pub(crate) fn new(face: &'a DesignFace, trim: &'a TrimRegion) -> Self {
        let chords = trim.chords();
        let mut r = TrimRaster { face, trim, origin: [0.0; 2], cell: [1.0; 2], cells: Vec::new() };
        if chords.is_empty() {
            return r;
        }
        let mut b = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for c in chords.iter().flatten() {
            b = [b[0].min(c[0]), b[1].max(c[0]), b[2].min(c[1]), b[3].max(c[1])];
        }
        // A cell is near a chord when the chord, widened by the region's band (and rounding),
        // meets it.
        let e = trim.band() + 1e-12 * ((b[1] - b[0]) + (b[3] - b[2]));
        let (w, h) = ((b[1] - b[0] + 2.0 * e) / N as f64, (b[3] - b[2] + 2.0 * e) / N as f64);
        if !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite()) {
            // A degenerate region: every test goes to the region.
            r.cells = vec![NEAR; 1];
            r.cell = [f64::INFINITY; 2];
            r.origin = [b[0], b[2]];
            return r;
        }
        r.origin = [b[0] - e, b[2] - e];
        r.cell = [w, h];
        let mut cells = vec![OUT; N * N];
        let clamp = |x: f64| (x.floor().max(0.0) as usize).min(N - 1);
        // Crossings of each row's centre line, for the parity.
        let mut rows: Vec<Vec<f64>> = vec![Vec::new(); N];
        for [a, c] in &chords {
            // Pieces no longer than a cell, each marking the cells of its widened box.
            let pieces = (((c[0] - a[0]).abs() / w).max((c[1] - a[1]).abs() / h).ceil() as usize).clamp(1, 4 * N);
            for k in 0..pieces {
                let (t0, t1) = (k as f64 / pieces as f64, (k + 1) as f64 / pieces as f64);
                let p0 = [a[0] + (c[0] - a[0]) * t0, a[1] + (c[1] - a[1]) * t0];
                let p1 = [a[0] + (c[0] - a[0]) * t1, a[1] + (c[1] - a[1]) * t1];
                let (i0, i1) =
                    (clamp((p0[0].min(p1[0]) - e - r.origin[0]) / w), clamp((p0[0].max(p1[0]) + e - r.origin[0]) / w));
                let (j0, j1) =
                    (clamp((p0[1].min(p1[1]) - e - r.origin[1]) / h), clamp((p0[1].max(p1[1]) + e - r.origin[1]) / h));
                for j in j0..=j1 {
                    cells[j * N + i0..=j * N + i1].iter_mut().for_each(|x| *x = NEAR);
                }
            }
            // The crossing rule of `TrimRegion::contains`, at the row centres the chord spans.
            let (lo, hi) = (a[1].min(c[1]), a[1].max(c[1]));
            let (j0, j1) = (clamp((lo - r.origin[1]) / h - 0.5), clamp((hi - r.origin[1]) / h - 0.5 + 1.0));
            for (j, row) in rows.iter_mut().enumerate().take(j1 + 1).skip(j0) {
                let y = r.origin[1] + (j as f64 + 0.5) * h;
                if (a[1] > y) != (c[1] > y) {
                    row.push(a[0] + (y - a[1]) / (c[1] - a[1]) * (c[0] - a[0]));
                }
            }
        }
        for (j, row) in rows.iter_mut().enumerate() {
            row.sort_unstable_by(f64::total_cmp);
            // Crossings right of the cell centre: odd means inside.
            let mut k = 0;
            for i in 0..N {
                let x = r.origin[0] + (i as f64 + 0.5) * w;
                while k < row.len() && row[k] <= x {
                    k += 1;
                }
                let cell = &mut cells[j * N + i];
                if *cell != NEAR && (row.len() - k) % 2 == 1 {
                    *cell = IN;
                }
            }
        }
        r.cells = cells;
        r
    }

    /// True when `(u, v)` lies inside the trimmed face, as [`TrimRegion::contains`] says.
    pub(crate) fn contains(&self, uv: [f64; 2]) -> bool {
        if self.cells.is_empty() {
            return true;
        }
        let (x, y) = ((uv[0] - self.origin[0]) / self.cell[0], (uv[1] - self.origin[1]) / self.cell[1]);
        if !(x >= 0.0 && y >= 0.0 && x < N as f64 && y < N as f64) {
            return self.trim.contains(self.face, uv);
        }
        match self.cells[y as usize * N + x as usize] {
            IN => true,
            OUT => false,
            _ => self.trim.contains(self.face, uv),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{EdgeUse, SurfaceKind, Wire};
    use crate::nurbs::{BSplineCurve2, BSplineSurface};
    use nalgebra::{Point2, Point3};

    fn edge_use(edge: usize, degree: usize, poles: Vec<Point2<f64>>) -> EdgeUse {
        let spans = poles.len() - degree;
        let knots: Vec<f64> = (0..=spans).map(|k| k as f64).collect();
        let mut mults = vec![1u32; spans + 1];
        mults[0] = degree as u32 + 1;
        mults[spans] = degree as u32 + 1;
        EdgeUse {
            edge,
            reversed: false,
            seam: false,
            pcurve: BSplineCurve2::new(degree, knots, mults, poles, vec![]).unwrap(),
            pcurve_error: 0.0,
            recomputed: false,
            source_gap: 0.0,
            pcurve_deviation: 0.0,
        }
    }

    /// The square [0, 10]² with a wavy cubic hole and a square hole of 40 linear pieces: the
    /// raster answers as the region does at 200k parameters, many near the loops.
    #[test]
    fn raster_agrees_with_the_region() {
        let s = BSplineSurface::new(
            1,
            1,
            vec![0.0, 10.0],
            vec![2, 2],
            vec![0.0, 10.0],
            vec![2, 2],
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.0, 10.0, 0.0),
                Point3::new(10.0, 0.0, 0.0),
                Point3::new(10.0, 10.0, 0.0),
            ],
            vec![],
        )
        .unwrap();
        let outer = edge_use(
            0,
            1,
            [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]].map(|p| Point2::new(p[0], p[1])).to_vec(),
        );
        let wavy: Vec<Point2<f64>> = (0..=12)
            .map(|k| {
                let a = std::f64::consts::TAU * (k % 12) as f64 / 12.0;
                let r = 1.5 + 0.4 * (3.0 * a).sin();
                Point2::new(3.0 + r * a.cos(), 3.0 + r * a.sin())
            })
            .collect();
        let hole = edge_use(1, 3, wavy);
        let sq: Vec<Point2<f64>> = (0..=40)
            .map(|k| {
                let t = (k % 40) as f64 / 10.0;
                let (x, y) = match t as usize {
                    0 => (t, 0.0),
                    1 => (1.0, t - 1.0),
                    2 => (3.0 - t, 1.0),
                    _ => (0.0, 4.0 - t),
                };
                Point2::new(6.0 + 2.0 * x, 6.0 + 2.0 * y)
            })
            .collect();
        let square = edge_use(2, 1, sq);
        let ranges: Vec<[f64; 2]> = [&outer, &hole, &square].iter().map(|u| u.pcurve.domain()).collect();
        let face = DesignFace {
            id: 0,
            kind: SurfaceKind::BSpline,
            reversed: false,
            surface: s,
            nurbs_tolerance: 0.0,
            uv_bounds: [0.0, 10.0, 0.0, 10.0],
            wires: vec![Wire { edges: vec![outer] }, Wire { edges: vec![hole] }, Wire { edges: vec![square] }],
            solid: None,
            tolerance: 1e-7,
            mesh: None,
        };
        let trim = TrimRegion::new(&face, &ranges);
        let raster = TrimRaster::new(&face, &trim);
        let mut seed = 3u64;
        let mut next = || {
            seed = super::super::samples::splitmix(seed);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut inside, mut near) = (0, 0);
        for k in 0..200_000 {
            let uv = if k % 2 == 0 {
                [12.0 * next() - 1.0, 12.0 * next() - 1.0]
            } else {
                // Near the loops: a pcurve point moved by up to 1e-3.
                let w = &face.wires[k % 3].edges[0].pcurve;
                let [a, b] = w.domain();
                let p = w.point(a + (b - a) * next());
                [p.x + 2e-3 * (next() - 0.5), p.y + 2e-3 * (next() - 0.5)]
            };
            let want = trim.contains(&face, uv);
            assert_eq!(raster.contains(uv), want, "at {uv:?}");
            inside += want as usize;
            near += k % 2;
        }
        assert!(inside > 50_000 && near == 100_000);
        // Most cells are decided by the table.
        let decided = raster.cells.iter().filter(|&&c| c != NEAR).count();
        assert!(decided > N * N * 3 / 4, "{decided} cells decided");
    }
}

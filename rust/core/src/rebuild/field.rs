//! A scalar field over a face's parameter rectangle: a bicubic B-spline on knots that may be
//! finer where the data ask (locally refined), periodic in a direction where the face is
//! closed, and its weighted least-squares fit with a fairing term.
//!
//! Unclamped knots (the end spans' widths repeated past the rectangle) keep the field C2
//! everywhere and let it extend past the rectangle (the end spans' polynomials continue), which
//! the intersection of neighbouring faces needs. The normal equations of a tensor-product
//! spline are banded when the control values are numbered with the periodic direction (if any)
//! innermost, so a banded Cholesky solves them in O(n b²).
use rayon::prelude::*;

use crate::nurbs::{basis_on_span, MAX_DEGREE};

/// One parameter direction of a [`SplineField`]: its knots over the rectangle.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Breakpoints over the rectangle, increasing: the first is its start, the last its end.
    pub knots: Vec<f64>,
    /// Closed direction: the field repeats with the rectangle's width as its period.
    pub periodic: bool,
}

impl Axis {
    /// `spans` uniform spans over `[a, b]` (at least 3 around a closed direction).
    pub fn new(a: f64, b: f64, spans: usize, periodic: bool) -> Axis {
        let spans = if periodic { spans.max(3) } else { spans.max(1) };
        let knots = (0..=spans).map(|i| if i == spans { b } else { a + (b - a) * i as f64 / spans as f64 }).collect();
        Axis { knots, periodic }
    }

    /// Number of spans over the rectangle.
    pub fn spans(&self) -> usize {
        self.knots.len() - 1
    }

    /// Number of control values along this direction.
    pub fn count(&self) -> usize {
        if self.periodic {
            self.spans()
        } else {
            self.spans() + 3
        }
    }

    /// Width of the rectangle along this direction (the period when closed).
    pub fn width(&self) -> f64 {
        self.knots[self.spans()] - self.knots[0]
    }

    /// The knot `k` of the whole sequence, `k` any integer: past the ends the end spans'
    /// widths repeat (open) or the knots repeat shifted by the period (closed).
    fn knot(&self, k: i64) -> f64 {
        let n = self.spans() as i64;
        let t = &self.knots;
        if self.periodic {
            let (q, r) = (k.div_euclid(n), k.rem_euclid(n) as usize);
            t[r] + q as f64 * self.width()
        } else if k < 0 {
            t[0] + k as f64 * (t[1] - t[0])
        } else if k > n {
            t[n as usize] + (k - n) as f64 * (t[n as usize] - t[n as usize - 1])
        } else {
            t[k as usize]
        }
    }

    /// The span holding `t` (the end span past an open end) and `t` brought into the period.
    fn span_of(&self, t: f64) -> (usize, f64) {
        let n = self.spans();
        let t = if self.periodic { self.knots[0] + (t - self.knots[0]).rem_euclid(self.width()) } else { t };
        let s = self.knots[1..n].partition_point(|&k| k <= t);
        (s, t)
    }

    /// Control indices and the cubic basis (value, first derivative) at `t`.
    fn basis(&self, t: f64) -> ([usize; 4], [f64; 4], [f64; 4]) {
        let (s, x) = self.span_of(t);
        let mut kn = [0.0; 2 * MAX_DEGREE];
        for (j, k) in kn[..6].iter_mut().enumerate() {
            *k = self.knot(s as i64 + j as i64 - 2);
        }
        let basis = basis_on_span(x, 3, &kn, 0, 1);
        let n = self.count();
        let idx = [0, 1, 2, 3].map(|r| if self.periodic { (s + r) % n } else { s + r });
        let (b, d) = (basis.ders[0], basis.ders[1]);
        (idx, [b[0], b[1], b[2], b[3]], [d[0], d[1], d[2], d[3]])
    }

    /// Greville abscissa of control `c` (any integer around a closed direction: unwrapped).
    fn greville(&self, c: i64) -> f64 {
        (self.knot(c - 2) + self.knot(c - 1) + self.knot(c)) / 3.0
    }

    /// The width a control value stands for: half the distance between its neighbours'
    /// Greville abscissae (one-sided at an open end).
    fn cell(&self, c: i64) -> f64 {
        let n = self.count() as i64;
        if self.periodic || (c > 0 && c < n - 1) {
            0.5 * (self.greville(c + 1) - self.greville(c - 1))
        } else if c == 0 {
            self.greville(1) - self.greville(0)
        } else {
            self.greville(c) - self.greville(c - 1)
        }
    }

    /// The spans marked in `which` cut in two.
    pub fn split(&self, which: &[bool]) -> Axis {
        let mut knots = Vec::with_capacity(2 * self.knots.len());
        for (s, w) in self.knots.windows(2).enumerate() {
            knots.push(w[0]);
            if which.get(s).copied().unwrap_or(false) {
                knots.push(0.5 * (w[0] + w[1]));
            }
        }
        knots.push(self.knots[self.spans()]);
        Axis { knots, periodic: self.periodic }
    }

    /// Widest span (parameter units).
    pub fn widest(&self) -> f64 {
        self.knots.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max)
    }

    /// The knots of spans narrower than three quarters of the widest: where the axis was
    /// refined locally (empty on uniform knots).
    pub fn refined_knots(&self) -> Vec<f64> {
        let wide = 0.75 * self.widest();
        let mut out: Vec<f64> = Vec::new();
        for w in self.knots.windows(2).filter(|w| w[1] - w[0] < wide) {
            for &t in w {
                if out.last() != Some(&t) {
                    out.push(t);
                }
            }
        }
        out
    }
}

/// f(u, v) = Σ c_ij B_i(u) B_j(v).
#[derive(Clone, Debug, PartialEq)]
pub struct SplineField {
    /// The u direction.
    pub u: Axis,
    /// The v direction.
    pub v: Axis,
    /// Control values, `c[i * v.count() + j]`.
    pub coef: Vec<f64>,
}

impl SplineField {
    /// The zero field.
    pub fn zero(u: Axis, v: Axis) -> SplineField {
        let coef = vec![0.0; u.count() * v.count()];
        SplineField { u, v, coef }
    }

    /// f(u, v).
    pub fn value(&self, u: f64, v: f64) -> f64 {
        self.value_grad(u, v).0
    }

    /// f and its gradient (∂f/∂u, ∂f/∂v).
    pub fn value_grad(&self, u: f64, v: f64) -> (f64, [f64; 2]) {
        let (iu, bu, du) = self.u.basis(u);
        let (iv, bv, dv) = self.v.basis(v);
        let nv = self.v.count();
        let (mut f, mut fu, mut fv) = (0.0, 0.0, 0.0);
        for a in 0..4 {
            for b in 0..4 {
                let c = self.coef[iu[a] * nv + iv[b]];
                f += c * bu[a] * bv[b];
                fu += c * du[a] * bv[b];
                fv += c * bu[a] * dv[b];
            }
        }
        (f, [fu, fv])
    }
}

/// Weighted least squares for a [`SplineField`]: value and directional-derivative rows, a
/// fairing term, then one banded solve.
#[derive(Clone)]
pub struct FieldFit {
    u: Axis,
    v: Axis,
    /// Control values are numbered `outer * inner_count + inner`.
    u_inner: bool,
    n: usize,
    band: usize,
    /// Lower band of the normal matrix: `ata[i * (band + 1) + k]` = A[i][i - k].
    ata: Vec<f64>,
    atb: Vec<f64>,
    /// Sum of row weights, for scaling the fairing term.
    weight: f64,
}

impl FieldFit {
    /// An empty problem for a field on `u` × `v`.
    pub fn new(u: Axis, v: Axis) -> FieldFit {
        // The periodic direction innermost keeps the wrap-around couplings inside the band.
        let u_inner = u.periodic && !v.periodic;
        let (inner, outer) = if u_inner { (&u, &v) } else { (&v, &u) };
        let n = u.count() * v.count();
        // Data rows reach 3 control values away in each direction; a periodic inner direction wraps.
        let reach = 3 * inner.count() + if inner.periodic { inner.count() } else { 3 };
        let band = if outer.periodic { n - 1 } else { reach.min(n - 1) };
        FieldFit { u, v, u_inner, n, band, ata: vec![0.0; n * (band + 1)], atb: vec![0.0; n], weight: 0.0 }
    }

    fn index(&self, i: usize, j: usize) -> usize {
        if self.u_inner {
            j * self.u.count() + i
        } else {
            i * self.v.count() + j
        }
    }

    fn add_row(&mut self, idx: &[usize; 16], a: &[f64; 16], target: f64, w: f64) {
        let width = self.band + 1;
        for r in 0..16 {
            let wa = w * a[r];
            if wa == 0.0 {
                continue;
            }
            self.atb[idx[r]] += wa * target;
            // The lower triangle of row idx[r]: columns idx[c] <= idx[r] (a wrapped-around
            // difference is out of the band).
            let row = &mut self.ata[idx[r] * width..(idx[r] + 1) * width];
            for c in 0..16 {
                if let Some(x) = row.get_mut(idx[r].wrapping_sub(idx[c])) {
                    *x += wa * a[c];
                }
            }
        }
        self.weight += w;
    }

    fn row(&self, u: f64, v: f64, du_dir: f64, dv_dir: f64) -> ([usize; 16], [f64; 16]) {
        let (iu, bu, du) = self.u.basis(u);
        let (iv, bv, dv) = self.v.basis(v);
        let mut idx = [0; 16];
        let mut a = [0.0; 16];
        for p in 0..4 {
            for q in 0..4 {
                idx[p * 4 + q] = self.index(iu[p], iv[q]);
                a[p * 4 + q] = if du_dir == 0.0 && dv_dir == 0.0 {
                    bu[p] * bv[q]
                } else {
                    du_dir * du[p] * bv[q] + dv_dir * bu[p] * dv[q]
                };
            }
        }
        (idx, a)
    }

    /// Asks f(u, v) = `target` with weight `w`.
    pub fn add_value(&mut self, u: f64, v: f64, target: f64, w: f64) {
        let (idx, a) = self.row(u, v, 0.0, 0.0);
        self.add_row(&idx, &a, target, w);
    }

    /// Adds `count` value rows, row `i` being `value(i)` = (u, v, target, weight), in parallel:
    /// chunks set by `count` alone, summed in order, so the sums are the same on any thread
    /// count. At most 8 chunks: each holds a normal matrix of its own.
    pub fn add_values(&mut self, count: usize, value: impl Fn(usize) -> (f64, f64, f64, f64) + Sync) {
        let chunk = count.div_ceil(8).max(4096);
        let (u, v) = (&self.u, &self.v);
        let parts: Vec<FieldFit> = (0..count.div_ceil(chunk))
            .into_par_iter()
            .map(|c| {
                let mut part = FieldFit::new(u.clone(), v.clone());
                for i in c * chunk..((c + 1) * chunk).min(count) {
                    let (x, y, target, w) = value(i);
                    part.add_value(x, y, target, w);
                }
                part
            })
            .collect();
        for part in parts {
            self.ata.iter_mut().zip(&part.ata).for_each(|(a, b)| *a += b);
            self.atb.iter_mut().zip(&part.atb).for_each(|(a, b)| *a += b);
            self.weight += part.weight;
        }
    }

    /// Asks the derivative of f along the parameter direction `dir` to be `target`.
    pub fn add_slope(&mut self, u: f64, v: f64, dir: [f64; 2], target: f64, w: f64) {
        let (idx, a) = self.row(u, v, dir[0], dir[1]);
        self.add_row(&idx, &a, target, w);
    }

    /// Number of control values.
    pub fn count(&self) -> usize {
        self.n
    }

    /// The normal equations with the fairing (as [`Self::solve`] makes them), in the fit's own
    /// numbering of the control values.
    pub fn normal_equations(mut self, fairing: f64) -> NormalEquations {
        self.add_fairing(fairing);
        NormalEquations { band: self.band, lower: self.ata, rhs: self.atb }
    }

    /// The row of f(u, v) (`dir` None) or of its derivative along the parameter direction
    /// `dir`, in the fit's own numbering.
    pub fn row_at(&self, u: f64, v: f64, dir: Option<[f64; 2]>) -> ([usize; 16], [f64; 16]) {
        let [du, dv] = dir.unwrap_or([0.0, 0.0]);
        self.row(u, v, du, dv)
    }

    /// The control values of `field` in the fit's own numbering (the inverse of
    /// [`Self::field`]); None when the field is on other axes.
    pub fn values(&self, field: &SplineField) -> Option<Vec<f64>> {
        if (&field.u, &field.v) != (&self.u, &self.v) {
            return None;
        }
        let nv = self.v.count();
        let mut x = vec![0.0; self.n];
        for i in 0..self.u.count() {
            for j in 0..nv {
                x[self.index(i, j)] = field.coef[i * nv + j];
            }
        }
        Some(x)
    }

    /// The control values within `layers` steps (in u and in v, around a closed direction) of a
    /// marked one, in the fit's own numbering.
    pub fn near(&self, marked: &[bool], layers: usize) -> Vec<bool> {
        let (nu, nv) = (self.u.count(), self.v.count());
        let mut out = vec![false; self.n];
        let reach = |c: usize, n: usize, periodic: bool| -> Vec<usize> {
            let l = layers as i64;
            (-l..=l)
                .filter_map(|d| {
                    let k = c as i64 + d;
                    if periodic {
                        Some(k.rem_euclid(n as i64) as usize)
                    } else {
                        (0..n as i64).contains(&k).then_some(k as usize)
                    }
                })
                .collect()
        };
        for i in 0..nu {
            for j in 0..nv {
                if !marked[self.index(i, j)] {
                    continue;
                }
                for a in reach(i, nu, self.u.periodic) {
                    for b in reach(j, nv, self.v.periodic) {
                        out[self.index(a, b)] = true;
                    }
                }
            }
        }
        out
    }

    /// The field of control values `x` in the fit's own numbering.
    pub fn field(&self, x: &[f64]) -> SplineField {
        let (nu, nv) = (self.u.count(), self.v.count());
        let mut coef = vec![0.0; nu * nv];
        for i in 0..nu {
            for j in 0..nv {
                coef[i * nv + j] = x[self.index(i, j)];
            }
        }
        SplineField { u: self.u.clone(), v: self.v.clone(), coef }
    }

    /// Sum of the data rows' weights.
    pub fn data_weight(&self) -> f64 {
        self.weight
    }

    /// Solves with fairing weight `fairing` (relative to the mean data weight per control
    /// value): the squared second differences of the control values in u, v and across, which
    /// is the thin-plate energy of the field on its net. On refined knots the differences are
    /// divided ones (on the controls' Greville abscissae, so that a linear field costs
    /// nothing) and each weighs by the share of the rectangle its controls stand for: a
    /// refined region is faired as a uniform field of its own spans would be. A tiny ridge
    /// keeps a field with no data at all at zero.
    ///
    /// Returns `None` when the system is not positive definite (which the ridge prevents for
    /// finite input).
    pub fn solve(mut self, fairing: f64) -> Option<SplineField> {
        self.factor_and_solve(fairing)
    }

    /// [`Self::solve`], keeping the factored normal matrix for [`FieldPrecision::variance`].
    pub fn solve_with_precision(mut self, fairing: f64) -> Option<(SplineField, FieldPrecision)> {
        let f = self.factor_and_solve(fairing)?;
        Some((f, FieldPrecision { fit: self }))
    }

    /// Factors the normal matrix with the fairing in place and solves.
    fn factor_and_solve(&mut self, fairing: f64) -> Option<SplineField> {
        self.add_fairing(fairing);
        let x = banded_cholesky_solve(self.n, self.band, &mut self.ata, &self.atb)?;
        Some(self.field(&x))
    }

    /// Adds the fairing rows and the ridge to the normal matrix.
    fn add_fairing(&mut self, fairing: f64) {
        let scale = fairing * (self.weight / self.n as f64).max(1e-12);
        let mut terms: Vec<([usize; 16], [f64; 16], f64)> = Vec::new();
        for i in 0..self.u.count() as i64 {
            for j in 0..self.v.count() as i64 {
                self.fairing_terms(i, j, &mut terms);
            }
        }
        for (idx, a, w) in &terms {
            self.add_row(idx, a, 0.0, scale * w);
        }
        let ridge = 1e-9 * scale.max(1e-12);
        for i in 0..self.n {
            self.ata[i * (self.band + 1)] += ridge;
        }
    }

    /// The fairing rows of control (i, j): second differences along u and along v centred
    /// there, and the mixed one of the cell it starts (weighted √2: thin plate); each with its
    /// weight, 1 on uniform knots.
    fn fairing_terms(&self, i: i64, j: i64, terms: &mut Vec<([usize; 16], [f64; 16], f64)>) {
        let (u, v) = (&self.u, &self.v);
        let mean = [u.width() / u.spans() as f64, v.width() / v.spans() as f64];
        let area = |a: f64, b: f64| a * b / (mean[0] * mean[1]);
        // Divided second difference along an axis at control c, scaled to (1, −2, 1) on
        // uniform knots.
        let second = |ax: &Axis, c: i64| -> [f64; 3] {
            let (g0, g1, g2) = (ax.greville(c - 1), ax.greville(c), ax.greville(c + 1));
            let h = 0.5 * (g2 - g0);
            let (a, b) = (h / (g1 - g0), h / (g2 - g1));
            [a, -(a + b), b]
        };
        let s = std::f64::consts::SQRT_2;
        let (su, sv) = (second(u, i), second(v, j));
        let stencils: [([(i64, i64, f64); 4], f64); 3] = [
            ([(i - 1, j, su[0]), (i, j, su[1]), (i + 1, j, su[2]), (i, j, 0.0)], area(u.cell(i), v.cell(j))),
            ([(i, j - 1, sv[0]), (i, j, sv[1]), (i, j + 1, sv[2]), (i, j, 0.0)], area(u.cell(i), v.cell(j))),
            (
                [(i, j, s), (i + 1, j, -s), (i, j + 1, -s), (i + 1, j + 1, s)],
                area(u.greville(i + 1) - u.greville(i), v.greville(j + 1) - v.greville(j)),
            ),
        ];
        let wrap = |k: i64, ax: &Axis| -> Option<usize> {
            let n = ax.count() as i64;
            if ax.periodic {
                Some(k.rem_euclid(n) as usize)
            } else {
                (0..n).contains(&k).then_some(k as usize)
            }
        };
        'stencil: for (st, w) in stencils {
            let mut idx = [0; 16];
            let mut a = [0.0; 16];
            for (k, &(a_i, a_j, c)) in st.iter().enumerate() {
                let (Some(x), Some(y)) = (wrap(a_i, u), wrap(a_j, v)) else { continue 'stencil };
                idx[k] = self.index(x, y);
                a[k] = c;
            }
            terms.push((idx, a, w));
        }
    }
}

/// The normal equations M x = b of a [`FieldFit`], M kept as its lower band.
pub struct NormalEquations {
    band: usize,
    /// `lower[i * (band + 1) + k]` = M[i][i - k].
    lower: Vec<f64>,
    /// b.
    pub rhs: Vec<f64>,
}

impl NormalEquations {
    /// The nonzero band of M as (row, column, value), both triangles.
    pub fn entries(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        let w = self.band + 1;
        (0..self.rhs.len()).flat_map(move |i| {
            (0..w.min(i + 1)).flat_map(move |k| {
                let x = self.lower[i * w + k];
                let mirror = (k > 0).then_some((i - k, i, x));
                std::iter::once((i, i - k, x)).chain(mirror)
            })
        })
    }
}

/// The factored normal matrix M (data, fairing and ridge) of a solved [`FieldFit`]: how well its
/// data pin the field down anywhere.
pub struct FieldPrecision {
    fit: FieldFit,
}

impl FieldPrecision {
    /// φᵀ M⁻¹ φ for the row φ of f(u, v) (`dir` None) or of its derivative along the parameter
    /// direction `dir`: the variance of that value of the fitted field per unit variance of a
    /// datum of weight 1.
    pub fn variance(&self, u: f64, v: f64, dir: Option<[f64; 2]>) -> f64 {
        let f = &self.fit;
        let (idx, a) = f.row_at(u, v, dir);
        let Some(&first) = idx.iter().min() else { return 0.0 };
        // Forward substitution L y = φ from the row's first index; ‖y‖² = φᵀ M⁻¹ φ.
        let w = f.band + 1;
        let mut y = vec![0.0; f.n - first];
        for (k, &i) in idx.iter().enumerate() {
            y[i - first] += a[k];
        }
        let mut sum = 0.0;
        for i in first..f.n {
            let mut s = y[i - first];
            for k in i.saturating_sub(f.band).max(first)..i {
                s -= f.ata[i * w + (i - k)] * y[k - first];
            }
            let yi = s / f.ata[i * w];
            y[i - first] = yi;
            sum += yi * yi;
        }
        sum
    }
}

/// Solves A x = b for a symmetric positive definite A given by its lower band
/// (`a[i * (band + 1) + k]` = A[i][i - k]); `a` is overwritten by the Cholesky factor.
fn banded_cholesky_solve(n: usize, band: usize, a: &mut [f64], b: &[f64]) -> Option<Vec<f64>> {
    let w = band + 1;
    for i in 0..n {
        let j0 = i.saturating_sub(band);
        for j in j0..=i {
            // L[i][j] = (A[i][j] - Σ_k L[i][k] L[j][k]) / L[j][j]
            let mut s = a[i * w + (i - j)];
            let k0 = j0.max(j.saturating_sub(band));
            for k in k0..j {
                s -= a[i * w + (i - k)] * a[j * w + (j - k)];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                a[i * w] = s.sqrt();
            } else {
                a[i * w + (i - j)] = s / a[j * w];
            }
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        let mut s = y[i];
        for k in i.saturating_sub(band)..i {
            s -= a[i * w + (i - k)] * y[k];
        }
        y[i] = s / a[i * w];
    }
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..(i + band + 1).min(n) {
            s -= a[k * w + (k - i)] * y[k];
        }
        y[i] = s / a[i * w];
    }
    Some(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_smooth_function_and_extends_past_the_rectangle() {
        let f = |u: f64, v: f64| 0.3 * (0.2 * u).sin() + 0.1 * v - 0.02 * u * v;
        let (u, v) = (Axis::new(0.0, 20.0, 10, false), Axis::new(-5.0, 5.0, 6, false));
        let mut fit = FieldFit::new(u, v);
        for i in 0..=60 {
            for j in 0..=30 {
                let (x, y) = (20.0 * i as f64 / 60.0, -5.0 + 10.0 * j as f64 / 30.0);
                fit.add_value(x, y, f(x, y), 1.0);
            }
        }
        let s = fit.solve(1e-6).expect("solves");
        let worst = (0..200).map(|k| {
            let (x, y) = (0.1 * k as f64, -5.0 + 0.05 * k as f64);
            (s.value(x, y) - f(x, y)).abs()
        });
        assert!(worst.fold(0.0, f64::max) < 2e-4);
        // Gradient against finite differences; and a smooth continuation past the end.
        let (_, g) = s.value_grad(7.3, 1.1);
        let h = 1e-5;
        assert!((g[0] - (s.value(7.3 + h, 1.1) - s.value(7.3 - h, 1.1)) / (2.0 * h)).abs() < 1e-6);
        assert!((g[1] - (s.value(7.3, 1.1 + h) - s.value(7.3, 1.1 - h)) / (2.0 * h)).abs() < 1e-6);
        assert!((s.value(20.5, 0.0) - f(20.5, 0.0)).abs() < 2e-3);
    }

    #[test]
    fn periodic_field_closes_and_slope_rows_are_honoured() {
        let tau = std::f64::consts::TAU;
        let (u, v) = (Axis::new(0.0, tau, 16, true), Axis::new(0.0, 10.0, 4, false));
        let fit_with = |slope: bool| {
            let mut fit = FieldFit::new(u.clone(), v.clone());
            for i in 0..64 {
                for j in 0..=10 {
                    let (x, y) = (tau * i as f64 / 64.0, j as f64);
                    fit.add_value(x, y, x.cos() + 0.01 * y, 1.0);
                }
            }
            if slope {
                fit.add_slope(1.0, 5.0, [0.0, 1.0], 0.5, 1e8);
            }
            fit.solve(1e-6).expect("solves")
        };
        let s = fit_with(false);
        assert!((s.value(0.0, 3.0) - s.value(tau, 3.0)).abs() < 1e-12);
        let e = (s.value(2.0, 3.0) - (2.0f64.cos() + 0.03)).abs();
        assert!(e < 1e-3, "{e}");
        let s = fit_with(true);
        assert!((s.value_grad(1.0, 5.0).1[1] - 0.5).abs() < 1e-3);
    }

    #[test]
    fn precision_is_the_inverse_normal_matrix() {
        // Variances of a value and of slopes against φᵀ M⁻¹ φ from a dense inverse of the same
        // normal matrix, on a periodic field (the full band) and on an open one.
        for periodic in [true, false] {
            let (u, v) = (Axis::new(0.0, 6.0, 6, periodic), Axis::new(0.0, 2.0, 2, false));
            let mut fit = FieldFit::new(u, v);
            for i in 0..40 {
                for j in 0..9 {
                    let (x, y) = (6.0 * i as f64 / 40.0, 2.0 * j as f64 / 8.0);
                    fit.add_value(x, y, (x + y).sin(), 0.5 + (i % 3) as f64 * 0.25);
                }
            }
            let fairing = 1e-2;
            let n = fit.count();
            let mut dense = nalgebra::DMatrix::<f64>::zeros(n, n);
            for (i, j, x) in fit.clone().normal_equations(fairing).entries() {
                dense[(i, j)] = x;
            }
            let inverse = dense.try_inverse().expect("invertible");
            let row_of = fit.clone();
            let (_, precision) = fit.solve_with_precision(fairing).expect("solves");
            for (x, y, dir) in [(1.3, 0.7, None), (5.9, 1.9, Some([0.3, -0.8])), (0.1, 0.2, Some([1.0, 0.0]))] {
                let (idx, a) = row_of.row_at(x, y, dir);
                let mut phi = nalgebra::DVector::<f64>::zeros(n);
                for k in 0..16 {
                    phi[idx[k]] += a[k];
                }
                let want = (phi.transpose() * &inverse * &phi)[(0, 0)];
                let got = precision.variance(x, y, dir);
                assert!(want > 0.0 && (got - want).abs() <= 1e-9 * want, "{periodic} {got} {want}");
            }
        }
    }

    /// Knots refined in the middle of [0, 10]: uniform spans of 1 with [4, 6] cut into quarters.
    fn refined(periodic: bool) -> Axis {
        let a = Axis::new(0.0, 10.0, 10, periodic);
        let a = a.split(&(0..10).map(|s| s == 4 || s == 5).collect::<Vec<_>>());
        a.split(&(0..a.spans()).map(|s| (4..8).contains(&s)).collect::<Vec<_>>())
    }

    #[test]
    fn refined_basis_is_a_partition_of_unity_with_its_derivative() {
        for periodic in [false, true] {
            let a = refined(periodic);
            assert_eq!(a.spans(), 16);
            assert!(!a.refined_knots().is_empty() && Axis::new(0.0, 1.0, 5, periodic).refined_knots().is_empty());
            for k in 0..=400 {
                let t = -0.5 + 11.0 * k as f64 / 400.0;
                let (idx, b, d) = a.basis(t);
                assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{periodic} {t}");
                assert!(d.iter().sum::<f64>().abs() < 1e-10, "{periodic} {t}");
                assert!(idx.iter().all(|&i| i < a.count()));
                // The derivative of one basis function against a central difference.
                let h = 1e-6;
                let at = |x: f64, c: usize| {
                    let (i, b, _) = a.basis(x);
                    (0..4).filter(|&r| i[r] == c).map(|r| b[r]).sum::<f64>()
                };
                for r in 0..4 {
                    let fd = (at(t + h, idx[r]) - at(t - h, idx[r])) / (2.0 * h);
                    // Away from knots, where the central difference straddles none.
                    if a.knots.iter().all(|&k| (k - t).abs() > 2.0 * h) && (!periodic || (0.0..10.0).contains(&t)) {
                        let d_c: f64 = (0..4).filter(|&q| idx[q] == idx[r]).map(|q| d[q]).sum();
                        assert!((fd - d_c).abs() < 1e-5, "{periodic} t {t} r {r}: {fd} vs {d_c}");
                    }
                }
            }
        }
    }

    #[test]
    fn refined_knots_reproduce_a_cubic_and_fair_a_linear_field_at_no_cost() {
        // A cubic in u times a linear function in v lies in the space: the fit reproduces it
        // exactly, inside and past the rectangle; a linear field is free of fairing, so even a
        // heavy fairing leaves it alone.
        let (u, v) = (refined(false), Axis::new(0.0, 4.0, 3, false).split(&[false, true, false]));
        for (f, fairing) in [
            (
                Box::new(|x: f64, y: f64| 0.01 * (x - 3.0).powi(3) - 0.2 * x * x + (1.0 + 0.1 * x) * y)
                    as Box<dyn Fn(f64, f64) -> f64>,
                1e-9,
            ),
            (Box::new(|x: f64, y: f64| 0.3 * x - 0.7 * y + 2.0), 10.0),
        ] {
            let mut fit = FieldFit::new(u.clone(), v.clone());
            for i in 0..=200 {
                for j in 0..=40 {
                    let (x, y) = (10.0 * i as f64 / 200.0, 4.0 * j as f64 / 40.0);
                    fit.add_value(x, y, f(x, y), 1.0);
                }
            }
            let s = fit.solve(fairing).expect("solves");
            for (x, y) in [(0.3, 0.2), (4.4, 1.7), (5.01, 3.9), (9.9, 2.2), (10.4, 1.0), (-0.3, 2.0)] {
                assert!((s.value(x, y) - f(x, y)).abs() < 2e-5, "({x}, {y}): {} vs {}", s.value(x, y), f(x, y));
            }
        }
    }

    #[test]
    fn no_data_gives_the_zero_field() {
        let fit = FieldFit::new(Axis::new(0.0, 1.0, 4, false), Axis::new(0.0, 1.0, 4, false));
        let s = fit.solve(1.0).expect("solves");
        assert!(s.coef.iter().all(|c| c.abs() < 1e-12));
    }
}

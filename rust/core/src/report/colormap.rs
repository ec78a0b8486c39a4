//! Colour scales for deviation maps: continuous or banded, with grey for no data.
//!
//! Both scales are diverging: blue below (into the material), green at zero, red above. The
//! banded scale paints the whole tolerance band one green, as Geomagic and PolyWorks do, and
//! splits each side beyond it into equal bands; values beyond the range take the end colours.
use serde::{Deserialize, Serialize};

use crate::deviation::Tolerance;
use crate::{Error, Result};

/// Colour of points without data.
pub const NO_DATA: [u8; 3] = [160, 160, 160];

/// Continuous or banded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScaleKind {
    /// Green inside the tolerance, `bands` bands on each side beyond it (default).
    #[default]
    Banded,
    /// A smooth ramp from `min` to `max`.
    Continuous,
}

/// A colour scale over signed deviations (mm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColorScale {
    /// Continuous or banded.
    pub kind: ScaleKind,
    /// Lowest value of the scale (mm, < 0 normally); lower values take its colour.
    pub min: f64,
    /// Highest value (mm); higher values take its colour.
    pub max: f64,
    /// The tolerance band painted green by the banded scale.
    pub tolerance: Tolerance,
    /// Bands on each side of the tolerance band (banded scale). Default 5.
    pub bands: usize,
}

/// One entry of a legend: values in `[lo, hi]` have `color`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegendEntry {
    /// Lower bound (mm).
    pub lo: f64,
    /// Upper bound (mm).
    pub hi: f64,
    /// sRGB colour.
    pub color: [u8; 3],
}

/// Diverging ramp: `t` in [-1, 1] → blue … cyan … green … yellow … red.
fn ramp(t: f64) -> [u8; 3] {
    let t = t.clamp(-1.0, 1.0);
    let lerp = |a: [f64; 3], b: [f64; 3], s: f64| [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * s).round() as u8);
    const BLUE: [f64; 3] = [20.0, 40.0, 230.0];
    const CYAN: [f64; 3] = [0.0, 200.0, 230.0];
    const GREEN: [f64; 3] = [40.0, 200.0, 60.0];
    const YELLOW: [f64; 3] = [240.0, 220.0, 0.0];
    const RED: [f64; 3] = [225.0, 25.0, 25.0];
    match t {
        t if t < -0.5 => lerp(CYAN, BLUE, (-t - 0.5) * 2.0),
        t if t < 0.0 => lerp(GREEN, CYAN, -t * 2.0),
        t if t < 0.5 => lerp(GREEN, YELLOW, t * 2.0),
        t => lerp(YELLOW, RED, (t - 0.5) * 2.0),
    }
}

impl ColorScale {
    /// A banded scale for `tolerance` whose range covers the data: ±max(2 × the tolerance,
    /// the 99.5th percentile of |d|), so a few wild points do not wash the map out.
    pub fn auto(distances: &[f64], tolerance: Tolerance) -> ColorScale {
        let mut a: Vec<f64> = distances.iter().filter(|d| d.is_finite()).map(|d| d.abs()).collect();
        let tol = tolerance.upper.max(tolerance.lower);
        let p = if a.is_empty() {
            0.0
        } else {
            let k = ((a.len() - 1) as f64 * 0.995).round() as usize;
            *a.select_nth_unstable_by(k, f64::total_cmp).1
        };
        let r = (2.0 * tol).max(p).max(1e-6);
        ColorScale { kind: ScaleKind::Banded, min: -r, max: r, tolerance, bands: 5 }
    }

    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `scale.min`/`scale.max` (finite, min < max, the
    /// tolerance band inside for a banded scale) or `scale.bands` (1..=64).
    pub fn validate(&self) -> Result<()> {
        if !(self.min.is_finite() && self.max.is_finite() && self.min < self.max) {
            return Err(Error::param("scale.min/max", format!("[{}, {}]", self.min, self.max), "finite, min < max"));
        }
        if self.kind == ScaleKind::Banded {
            if !(1..=64).contains(&self.bands) {
                return Err(Error::param("scale.bands", self.bands, "1 to 64"));
            }
            if !(self.min < -self.tolerance.lower && self.max > self.tolerance.upper) {
                return Err(Error::param(
                    "scale.min/max",
                    format!("[{}, {}]", self.min, self.max),
                    format!("a range beyond the tolerance -{}/+{}", self.tolerance.lower, self.tolerance.upper),
                ));
            }
        }
        Ok(())
    }

    /// Colour of deviation `d`; [`NO_DATA`] for NaN.
    pub fn color(&self, d: f64) -> [u8; 3] {
        if d.is_nan() {
            return NO_DATA;
        }
        match self.kind {
            ScaleKind::Continuous => {
                // Zero stays green when the range straddles it.
                let t = if d >= 0.0 {
                    if self.max > 0.0 { d / self.max } else { 1.0 }
                } else if self.min < 0.0 {
                    -d / self.min
                } else {
                    -1.0
                };
                ramp(t)
            }
            ScaleKind::Banded => {
                let (up, lo) = (self.tolerance.upper, -self.tolerance.lower);
                if d >= lo && d <= up {
                    return ramp(0.0);
                }
                let n = self.bands as f64;
                let band = |x: f64, edge: f64, end: f64| ((x - edge) / (end - edge) * n).ceil().clamp(1.0, n);
                // The first band beyond the tolerance starts a quarter along the ramp, so it
                // reads clearly apart from the tolerance green.
                let t = |k: f64| if n > 1.0 { 0.25 + 0.75 * (k - 1.0) / (n - 1.0) } else { 1.0 };
                if d > up {
                    ramp(t(band(d, up, self.max)))
                } else {
                    ramp(-t(band(d, lo, self.min)))
                }
            }
        }
    }

    /// Colours of `distances`, three bytes per value (for numpy / FreeCAD colour lists).
    pub fn colors(&self, distances: &[f64]) -> Vec<[u8; 3]> {
        distances.iter().map(|&d| self.color(d)).collect()
    }

    /// Legend from `min` to `max`: each band (banded) or 10 steps (continuous).
    pub fn legend(&self) -> Vec<LegendEntry> {
        match self.kind {
            ScaleKind::Continuous => (0..10)
                .map(|i| {
                    let lo = self.min + (self.max - self.min) * i as f64 / 10.0;
                    let hi = self.min + (self.max - self.min) * (i + 1) as f64 / 10.0;
                    LegendEntry { lo, hi, color: self.color(0.5 * (lo + hi)) }
                })
                .collect(),
            ScaleKind::Banded => {
                let n = self.bands;
                let (up, lo) = (self.tolerance.upper, -self.tolerance.lower);
                let mut out = Vec::with_capacity(2 * n + 1);
                for i in (0..n).rev() {
                    let a = lo + (self.min - lo) * (i + 1) as f64 / n as f64;
                    let b = lo + (self.min - lo) * i as f64 / n as f64;
                    out.push(LegendEntry { lo: a, hi: b, color: self.color(0.5 * (a + b)) });
                }
                out.push(LegendEntry { lo, hi: up, color: self.color(0.0) });
                for i in 0..n {
                    let a = up + (self.max - up) * i as f64 / n as f64;
                    let b = up + (self.max - up) * (i + 1) as f64 / n as f64;
                    out.push(LegendEntry { lo: a, hi: b, color: self.color(0.5 * (a + b)) });
                }
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn banded() -> ColorScale {
        ColorScale { kind: ScaleKind::Banded, min: -0.6, max: 0.6, tolerance: Tolerance::symmetric(0.1), bands: 5 }
    }

    #[test]
    fn banded_scale_paints_the_tolerance_green_and_bands_beyond() {
        let s = banded();
        let green = s.color(0.0);
        assert_eq!(s.color(0.1), green);
        assert_eq!(s.color(-0.1), green);
        assert_ne!(s.color(0.1001), green);
        // 0.1..0.2 is band 1 above, 0.5..0.6 band 5 (red), beyond saturates.
        assert_eq!(s.color(0.15), s.color(0.2));
        assert_ne!(s.color(0.21), s.color(0.2));
        assert_eq!(s.color(0.6), [225, 25, 25]);
        assert_eq!(s.color(5.0), [225, 25, 25]);
        assert_eq!(s.color(-5.0), [20, 40, 230]);
        assert_eq!(s.color(f64::NAN), NO_DATA);
        let legend = s.legend();
        assert_eq!(legend.len(), 11);
        assert_eq!(legend[5].color, green);
        for w in legend.windows(2) {
            assert!((w[0].hi - w[1].lo).abs() < 1e-12, "legend is contiguous");
        }
        for e in &legend {
            assert_eq!(s.color(0.5 * (e.lo + e.hi)), e.color);
        }
        assert!((legend[0].lo + 0.6).abs() < 1e-12 && (legend[10].hi - 0.6).abs() < 1e-12);
    }

    #[test]
    fn continuous_scale_and_auto_range() {
        let s = ColorScale { kind: ScaleKind::Continuous, ..banded() };
        assert_eq!(s.color(0.0), ramp(0.0));
        assert_eq!(s.color(0.3), ramp(0.5));
        assert_eq!(s.color(-0.6), ramp(-1.0));
        let mut d: Vec<f64> = (0..1000).map(|i| (i as f64 - 500.0) * 1e-3).collect();
        d.push(100.0); // one wild point does not set the range
        d.push(f64::NAN);
        let a = ColorScale::auto(&d, Tolerance::symmetric(0.05));
        assert!(a.max > 0.49 && a.max < 0.51, "{}", a.max);
        a.validate().unwrap();
        let bad = ColorScale { min: -0.05, ..banded() };
        assert!(bad.validate().unwrap_err().to_string().contains("scale.min/max"));
    }
}

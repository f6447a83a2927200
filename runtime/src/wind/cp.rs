//! The probe's angle sensitivity `Cp(alpha)` (paper eq. 1, Fig. 2) and the correction
//! `v = V_p / sqrt(Cp(alpha))`.
//!
//! The table comes from the model file (`pitot.cp_alpha_deg`, `pitot.cp_value`), is linearly
//! interpolated in `|alpha|`, and is never extrapolated: outside its range the correction returns
//! `None` and the sample is flagged unusable rather than amplified by a guessed coefficient.

/// A validated `Cp(alpha)` table (angles in degrees, strictly increasing; values > 0).
#[derive(Debug, Clone, PartialEq)]
pub struct CpTable {
    alpha_deg: Vec<f64>,
    cp: Vec<f64>,
}

/// Why a table was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpTableError(pub &'static str);

impl std::fmt::Display for CpTableError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Cp table: {}", self.0)
    }
}

impl std::error::Error for CpTableError {}

impl CpTable {
    /// A table from its angles (deg) and coefficients.
    ///
    /// # Errors
    ///
    /// [`CpTableError`] with fewer than two entries or lengths that differ, an angle that is negative, not finite or not increasing, or a value that is not finite and positive.
    pub fn new(alpha_deg: &[f64], cp: &[f64]) -> Result<CpTable, CpTableError> {
        if alpha_deg.len() < 2 || alpha_deg.len() != cp.len() {
            return Err(CpTableError("needs at least 2 points and as many angles as values"));
        }
        if !alpha_deg.iter().all(|a| a.is_finite() && *a >= 0.0) {
            return Err(CpTableError("angles must be finite and >= 0 (the table is in |alpha|)"));
        }
        if !alpha_deg.windows(2).all(|w| w[1] > w[0]) {
            return Err(CpTableError("angles must be strictly increasing"));
        }
        if !cp.iter().all(|c| c.is_finite() && *c > 0.0) {
            return Err(CpTableError("values must be finite and > 0"));
        }
        Ok(CpTable { alpha_deg: alpha_deg.to_vec(), cp: cp.to_vec() })
    }

    /// Smallest angle covered (rad).
    pub fn min_alpha(&self) -> f64 {
        self.alpha_deg[0].to_radians()
    }

    /// Largest angle covered (rad).
    pub fn max_alpha(&self) -> f64 {
        self.alpha_deg[self.alpha_deg.len() - 1].to_radians()
    }

    /// `Cp(|alpha|)` by linear interpolation, `None` outside the table (or for NaN).
    pub fn cp(&self, alpha_rad: f64) -> Option<f64> {
        let a = alpha_rad.abs().to_degrees();
        let (first, last) = (self.alpha_deg[0], self.alpha_deg[self.alpha_deg.len() - 1]);
        if !(a >= first && a <= last) {
            return None;
        }
        let i = self.alpha_deg.partition_point(|&x| x <= a).clamp(1, self.alpha_deg.len() - 1);
        let (a0, a1) = (self.alpha_deg[i - 1], self.alpha_deg[i]);
        let (c0, c1) = (self.cp[i - 1], self.cp[i]);
        Some(c0 + (c1 - c0) * (a - a0) / (a1 - a0))
    }

    /// The corrected airspeed `V_p / sqrt(Cp(alpha))`, `None` outside the table.
    pub fn correct(&self, v_p: f64, alpha_rad: f64) -> Option<f64> {
        self.cp(alpha_rad).map(|c| v_p / c.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> CpTable {
        CpTable::new(&[0.0, 10.0, 20.0, 25.0, 30.0, 35.0, 40.0], &[1.0, 1.0, 0.98, 0.93, 0.85, 0.75, 0.62]).unwrap()
    }

    #[test]
    fn interpolates_and_is_symmetric() {
        let t = paper();
        assert_eq!(t.cp(0.0), Some(1.0));
        assert!((t.cp(15f64.to_radians()).unwrap() - 0.99).abs() < 1e-12);
        assert!((t.cp(-22.5f64.to_radians()).unwrap() - 0.955).abs() < 1e-12);
        assert!((t.cp(40f64.to_radians()).unwrap() - 0.62).abs() < 1e-12);
        assert!((t.correct(4.0 * 0.85f64.sqrt(), 30f64.to_radians()).unwrap() - 4.0).abs() < 1e-12);
        // Negative airspeed stays negative.
        assert!(t.correct(-2.0, 0.0).unwrap() < 0.0);
    }

    #[test]
    fn outside_the_table_is_none_not_extrapolated() {
        let t = paper();
        assert_eq!(t.cp(40.01f64.to_radians()), None);
        assert_eq!(t.cp(f64::NAN), None);
        assert_eq!(t.correct(3.0, std::f64::consts::PI), None);
        let offset = CpTable::new(&[5.0, 10.0], &[1.0, 0.9]).unwrap();
        assert_eq!(offset.cp(0.0), None);
    }

    #[test]
    fn bad_tables_are_refused() {
        assert!(CpTable::new(&[0.0], &[1.0]).is_err());
        assert!(CpTable::new(&[0.0, 10.0], &[1.0]).is_err());
        assert!(CpTable::new(&[0.0, 0.0], &[1.0, 1.0]).is_err());
        assert!(CpTable::new(&[0.0, 10.0], &[1.0, 0.0]).is_err());
        assert!(CpTable::new(&[-5.0, 10.0], &[1.0, 1.0]).is_err());
    }
}

//! The viridis colour map (perceptually uniform, readable in grey scale and by colour-blind
//! readers), as 17 samples of matplotlib's table with linear interpolation in between.

const VIRIDIS: [[u8; 3]; 17] = [
    [68, 1, 84],
    [72, 21, 104],
    [72, 38, 119],
    [69, 55, 129],
    [63, 71, 136],
    [57, 85, 140],
    [50, 100, 142],
    [45, 113, 142],
    [39, 127, 142],
    [34, 140, 141],
    [31, 154, 138],
    [37, 167, 131],
    [56, 180, 120],
    [86, 191, 105],
    [122, 201, 84],
    [167, 209, 61],
    [253, 231, 37],
];

/// The viridis colour of `s` in [0, 1] (clamped) as RGB.
pub fn viridis(s: f64) -> [u8; 3] {
    let s = if s.is_finite() {
        s.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = s * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    std::array::from_fn(|c| (a[c] as f64 + f * (b[c] as f64 - a[c] as f64)).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::viridis;

    #[test]
    fn ends_and_monotone_brightness() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        // Viridis brightens monotonically: check the luma along the map.
        let luma = |c: [u8; 3]| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64;
        let mut last = -1.0;
        for k in 0..=100 {
            let l = luma(viridis(k as f64 / 100.0));
            assert!(l >= last, "luma decreases at {k}");
            last = l;
        }
    }
}

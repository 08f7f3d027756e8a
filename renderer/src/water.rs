//! Water optics after Akkaynak & Treibitz, "A Revised Underwater Image Formation Model" (CVPR
//! 2018): per colour channel `c`, along a ray of range `z`,
//!
//! `I_c = J_c · exp(−β_c^D · z) + B_c^∞ · (1 − exp(−β_c^B · z))`,
//!
//! with separate wideband coefficients for the direct signal (`β^D`) and the backscatter
//! (`β^B`), and the veiling light `B^∞` (the colour of water at infinite range).
//!
//! **Jerlov presets.** The wideband `β^D` of each type is the diffuse attenuation `K_d(λ)` of
//! Jerlov's water types (N. G. Jerlov, *Marine Optics*, 1976, tables 27 and 28 as reproduced in
//! C. D. Mobley, *Light and Water*, 1994, and re-derived by Solonenko & Mobley, *Applied Optics*
//! 54(17), 2015), averaged over camera-like bands — red 575–650 nm, green 500–575 nm, blue
//! 425–500 nm — and rounded to two significant digits. Using `K_d` for `β^D` is the usual
//! approximation; Akkaynak et al. (CVPR 2017, "What is the space of attenuation coefficients in
//! underwater computer vision?") show that wideband coefficients also depend on the sensor,
//! range and illuminant, which these constants ignore. `β^B` is taken as `0.8 β^D` and `B^∞` is
//! chosen to give each type its familiar colour (blue open ocean, green to brown coastal water):
//! both are plausible, not measured. Pass explicit coefficients ([`WaterOptics::explicit`]) for
//! measured water.

/// A Jerlov water type: open ocean I–III, coastal 1C–9C.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Jerlov {
    /// Open ocean, clearest.
    I,
    /// Open ocean IA.
    IA,
    /// Open ocean IB.
    IB,
    /// Open ocean II.
    II,
    /// Open ocean III.
    III,
    /// Coastal 1C (clearest coastal).
    C1,
    /// Coastal 3C.
    C3,
    /// Coastal 5C.
    C5,
    /// Coastal 7C.
    C7,
    /// Coastal 9C (most turbid).
    C9,
}

impl Jerlov {
    /// Every type, clearest open ocean first.
    pub const ALL: [Jerlov; 10] = [
        Self::I,
        Self::IA,
        Self::IB,
        Self::II,
        Self::III,
        Self::C1,
        Self::C3,
        Self::C5,
        Self::C7,
        Self::C9,
    ];

    /// `(β^D [r, g, b], B^∞ [r, g, b])` of the preset (module doc).
    fn table(self) -> ([f64; 3], [f64; 3]) {
        match self {
            Self::I => ([0.26, 0.047, 0.021], [0.01, 0.10, 0.30]),
            Self::IA => ([0.27, 0.050, 0.026], [0.01, 0.11, 0.30]),
            Self::IB => ([0.27, 0.054, 0.031], [0.01, 0.12, 0.29]),
            Self::II => ([0.29, 0.064, 0.047], [0.02, 0.14, 0.27]),
            Self::III => ([0.31, 0.082, 0.076], [0.02, 0.16, 0.24]),
            Self::C1 => ([0.32, 0.11, 0.22], [0.03, 0.19, 0.20]),
            Self::C3 => ([0.36, 0.17, 0.36], [0.04, 0.20, 0.17]),
            Self::C5 => ([0.43, 0.26, 0.58], [0.05, 0.19, 0.12]),
            Self::C7 => ([0.55, 0.40, 0.90], [0.07, 0.17, 0.08]),
            Self::C9 => ([0.70, 0.60, 1.30], [0.08, 0.14, 0.05]),
        }
    }
}

/// Ratio `β^B / β^D` of the presets (module doc).
const PRESET_BACKSCATTER_RATIO: f64 = 0.8;

/// The three wideband coefficient triples of the image formation model, `[r, g, b]` each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaterOptics {
    /// `β^D`: attenuation of the direct signal, 1/m. Also used as the diffuse attenuation of
    /// sunlight with depth and of the lamp's light on its way down.
    pub attenuation_per_m: [f64; 3],
    /// `β^B`: backscatter coefficient, 1/m.
    pub backscatter_per_m: [f64; 3],
    /// `B^∞`: veiling light in the renderer's linear units (1 = full scale at exposure 1) when
    /// the water is lit by the surface sunlight of [`crate::Ambient`] at full strength.
    pub veiling_light: [f64; 3],
}

impl WaterOptics {
    /// The preset of a Jerlov water type (module doc for the source of the numbers).
    pub fn jerlov(kind: Jerlov) -> Self {
        let (attenuation_per_m, veiling_light) = kind.table();
        Self {
            attenuation_per_m,
            backscatter_per_m: attenuation_per_m.map(|b| PRESET_BACKSCATTER_RATIO * b),
            veiling_light,
        }
    }

    /// Explicit coefficients (scenario keys `attenuation_per_m`, `backscatter_per_m`,
    /// `veiling_light`).
    pub fn explicit(
        attenuation_per_m: [f64; 3],
        backscatter_per_m: [f64; 3],
        veiling_light: [f64; 3],
    ) -> Self {
        Self {
            attenuation_per_m,
            backscatter_per_m,
            veiling_light,
        }
    }

    /// Perfectly clear water: no attenuation, no backscatter.
    pub fn clear() -> Self {
        Self::explicit([0.0; 3], [0.0; 3], [0.0; 3])
    }

    /// `I_c` of the model for one channel: direct signal `j` seen through `range_m` of water.
    pub fn observe(&self, channel: usize, j: f64, range_m: f64) -> f64 {
        j * (-self.attenuation_per_m[channel] * range_m).exp()
            + self.veiling_light[channel]
                * (1.0 - (-self.backscatter_per_m[channel] * range_m).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_ocean_loses_red_first_and_coastal_water_blue() {
        for kind in [Jerlov::I, Jerlov::IA, Jerlov::IB, Jerlov::II, Jerlov::III] {
            let [r, g, b] = WaterOptics::jerlov(kind).attenuation_per_m;
            assert!(r > g && g > b, "{kind:?}: red attenuates most, blue least");
        }
        for kind in [Jerlov::C3, Jerlov::C5, Jerlov::C7, Jerlov::C9] {
            let [r, g, b] = WaterOptics::jerlov(kind).attenuation_per_m;
            assert!(
                b > g && r > g,
                "{kind:?}: green travels furthest in coastal water"
            );
        }
    }

    #[test]
    fn types_get_more_turbid_in_order() {
        let green: Vec<f64> = Jerlov::ALL
            .iter()
            .map(|&k| WaterOptics::jerlov(k).attenuation_per_m[1])
            .collect();
        assert!(green.windows(2).all(|w| w[0] < w[1]), "{green:?}");
    }

    #[test]
    fn model_tends_to_the_signal_at_zero_range_and_to_the_veil_at_infinity() {
        let w = WaterOptics::jerlov(Jerlov::C5);
        for c in 0..3 {
            assert!((w.observe(c, 0.7, 0.0) - 0.7).abs() < 1e-15);
            assert!((w.observe(c, 0.7, 1e4) - w.veiling_light[c]).abs() < 1e-12);
        }
    }
}

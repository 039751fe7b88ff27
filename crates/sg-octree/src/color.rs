//! Per-node colour, with the rules of liboctomap's `ColorOcTree`.

/// An RGB colour. White (255, 255, 255) means "not set", as in liboctomap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Color {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
}

impl Color {
    /// White, the "unset" colour.
    pub const WHITE: Color = Color {
        r: 255,
        g: 255,
        b: 255,
    };

    /// A colour from its components.
    pub const fn new(r: u8, g: u8, b: u8) -> Self {
        Self { r, g, b }
    }

    /// Whether the colour is set (anything but white).
    pub fn is_set(&self) -> bool {
        *self != Self::WHITE
    }

    /// Integer average of the set colours (white if none is set), as `getAverageChildColor`.
    pub fn average(colors: &[Color]) -> Color {
        Self::average_existing(colors, &[true; 8][..colors.len().min(8)])
    }

    /// Like [`Color::average`] over the entries whose `exists` flag is true.
    pub(crate) fn average_existing(colors: &[Color], exists: &[bool]) -> Color {
        let (mut r, mut g, mut b, mut n) = (0u32, 0u32, 0u32, 0u32);
        for (c, e) in colors.iter().zip(exists) {
            if *e && c.is_set() {
                r += u32::from(c.r);
                g += u32::from(c.g);
                b += u32::from(c.b);
                n += 1;
            }
        }
        match (r.checked_div(n), g.checked_div(n), b.checked_div(n)) {
            (Some(r), Some(g), Some(b)) => Color::new(r as u8, g as u8, b as u8),
            _ => Self::WHITE,
        }
    }

    /// `ColorOcTree::integrateNodeColor`: blends a new observation into a set colour, weighted
    /// by the node's occupancy probability `p`: `new = old * p + obs * (0.99 - p)` (truncated);
    /// an unset colour takes the observation.
    pub fn integrate(self, observed: Color, occupancy_probability: f64) -> Color {
        if !self.is_set() {
            return observed;
        }
        let p = occupancy_probability;
        let mix = |old: u8, new: u8| (f64::from(old) * p + f64::from(new) * (0.99 - p)) as u8;
        Color::new(
            mix(self.r, observed.r),
            mix(self.g, observed.g),
            mix(self.b, observed.b),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn averages_ignore_white() {
        let cs = [Color::new(10, 20, 30), Color::WHITE, Color::new(20, 41, 31)];
        assert_eq!(Color::average(&cs), Color::new(15, 30, 30));
        assert_eq!(Color::average(&[Color::WHITE; 3]), Color::WHITE);
    }

    #[test]
    fn integration_weights_by_probability() {
        let c = Color::new(100, 100, 100).integrate(Color::new(200, 0, 50), 0.7);
        // Real-valued: 100 * 0.7 + 200 * 0.29 = 128, 70 + 0 = 70, 70 + 14.5 = 84.5; truncation
        // after rounding errors of the binary fractions may land one below.
        for (got, exact) in [(c.r, 128.0), (c.g, 70.0), (c.b, 84.5)] {
            assert!((f64::from(got) - exact).abs() <= 1.0, "{got} vs {exact}");
        }
        assert_eq!(
            Color::WHITE.integrate(Color::new(1, 2, 3), 0.9),
            Color::new(1, 2, 3)
        );
    }
}

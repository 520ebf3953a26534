//! The orthorhombic periodic box. Its lengths change with the prescribed strain; positions
//! live in [0, L) on each axis and are remapped affinely when the box deforms.

use super::kernels::lanes;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeriodicBox {
    /// Edge lengths along x, y, z [m].
    pub l: [f64; 3],
}

impl PeriodicBox {
    pub fn cube(edge: f64) -> PeriodicBox {
        PeriodicBox { l: [edge; 3] }
    }

    pub fn volume(&self) -> f64 {
        self.l[0] * self.l[1] * self.l[2]
    }

    /// Minimum image of a separation whose components lie in (−L, L), which holds for any
    /// two wrapped positions.
    #[inline(always)]
    pub fn min_image(&self, mut d: [f64; 3]) -> [f64; 3] {
        for a in 0..3 {
            let l = self.l[a];
            d[a] = lanes::min_image(d[a], l, 0.5 * l, -0.5 * l);
        }
        d
    }

    /// Wraps a coordinate that is less than one box length outside [0, L).
    #[inline(always)]
    pub fn wrap(&self, x: &mut [f64; 4]) {
        for a in 0..3 {
            x[a] = lanes::wrap(x[a], self.l[a]);
        }
    }
}

#[inline(always)]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn norm2(a: [f64; 3]) -> f64 {
    dot(a, a)
}

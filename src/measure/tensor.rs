//! 3×3 tensors as arrays, and the paper's scalar invariants of them.

pub type Tensor = [[f64; 3]; 3];

pub fn trace(q: &Tensor) -> f64 {
    q[0][0] + q[1][1] + q[2][2]
}

/// Q_d = sgn(q_yy − q_xx)·sqrt(3/2 · q_ij q_ij) of the deviator q = Q − tr(Q)/3·I: positive
/// when y is the more compressed axis (compression positive), as in the paper.
pub fn deviatoric(q: &Tensor) -> f64 {
    let m = trace(q) / 3.0;
    let mut s = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            let d = q[a][b] - if a == b { m } else { 0.0 };
            s += d * d;
        }
    }
    let mag = (1.5 * s).sqrt();
    if q[1][1] - q[0][0] < 0.0 {
        -mag
    } else {
        mag
    }
}

pub fn scale(q: &mut Tensor, s: f64) {
    for row in q.iter_mut() {
        for x in row.iter_mut() {
            *x *= s;
        }
    }
}

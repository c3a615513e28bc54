//! The "paper" scenario: references for α, β and p over 50 s. The paper does
//! not print its references; these are trapezoidal pulses (ramps of 1 s for α
//! and β, 0.5 s for p) of the sizes its Figs. 2–3 show, the same for the
//! fault-free run and both fault cases, and active across both fault onsets.

/// One trapezoidal pulse: height `h` from `t0` to `t1`, ramps of `ramp` inside.
fn pulse(t: f64, t0: f64, t1: f64, h: f64, ramp: f64) -> f64 {
    let up = (t - t0) / ramp;
    let down = (t1 - t) / ramp;
    h * up.min(down).clamp(0.0, 1.0)
}

/// References [α_ref (deg), β_ref (deg), p_ref (deg/s)] at time t.
pub fn paper_reference(t: f64) -> [f64; 3] {
    let alpha = pulse(t, 1.0, 21.0, 4.0, 1.0) + pulse(t, 30.0, 40.0, -2.0, 1.0);
    let beta = pulse(t, 12.0, 25.0, -1.0, 1.0) + pulse(t, 35.0, 45.0, 0.5, 1.0);
    let p = pulse(t, 4.0, 10.0, 3.0, 0.5) + pulse(t, 26.0, 31.0, -3.0, 0.5) + pulse(t, 42.0, 46.0, 2.0, 0.5);
    [alpha, beta, p]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_have_their_documented_shape() {
        assert_eq!(paper_reference(0.0), [0.0, 0.0, 0.0]);
        assert_eq!(paper_reference(10.0)[0], 4.0);
        assert_eq!(paper_reference(1.5)[0], 2.0);
        assert_eq!(paper_reference(7.0)[2], 3.0);
        assert_eq!(paper_reference(20.0)[1], -1.0);
        assert_eq!(paper_reference(50.0), [0.0, 0.0, 0.0]);
    }
}

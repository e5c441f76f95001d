//! Central-difference checks of the hand-written gradients: for the learners' unit tests
//! (which can reach their private buffers) and, with the `gradient-check` feature, for
//! `tests/gradients.rs` (the networks, distributions and losses).
//!
//! The networks compute in f32, so the step is 1e-2 and a wrong term shows as an O(1)
//! relative error, far above the tolerance 1e-3·(1 + |g|) + 1e-3.

/// The finite-difference step.
pub const STEP: f32 = 1e-2;

/// Asserts that `analytic` is within 1e-3·(1 + |g|) + 1e-3 of `numeric`.
fn assert_close(analytic: f64, numeric: f64, what: &str, i: usize) {
    assert!(
        (analytic - numeric).abs() <= 1e-3 * (1.0 + analytic.abs()) + 1e-3,
        "{what}[{i}]: analytic {analytic}, numeric {numeric}"
    );
}

/// Compares every `analytic[i]` with the central difference of `shifted_loss(i, δ)` —
/// the loss with parameter i moved by δ (and put back): for a function smooth around
/// the point, where every difference tests the gradient. Returns how many were checked.
pub fn check_smooth_gradient(
    analytic: &[f32],
    what: &str,
    mut shifted_loss: impl FnMut(usize, f32) -> f64,
) -> usize {
    for (i, &g) in analytic.iter().enumerate() {
        let numeric = (shifted_loss(i, STEP) - shifted_loss(i, -STEP)) / (2.0 * STEP as f64);
        assert_close(g as f64, numeric, what, i);
    }
    analytic.len()
}

/// Compares `analytic[i]`, for every `stride`-th i, with the central difference of
/// `shifted_loss(i, δ)` — the loss with parameter i moved by δ (and put back). A
/// difference whose left and right slopes disagree straddles a kink (ReLU, min, clip)
/// and tests nothing: it is skipped. Returns (checked, skipped).
pub fn check_gradient(
    analytic: &[f32],
    stride: usize,
    what: &str,
    mut shifted_loss: impl FnMut(usize, f32) -> f64,
) -> (usize, usize) {
    let (mut checked, mut skipped) = (0, 0);
    for i in (0..analytic.len()).step_by(stride) {
        let centre = shifted_loss(i, 0.0);
        let right = (shifted_loss(i, STEP) - centre) / STEP as f64;
        let left = (centre - shifted_loss(i, -STEP)) / STEP as f64;
        if (right - left).abs() > 0.02 * (right.abs() + left.abs()) + 1e-4 {
            skipped += 1;
            continue;
        }
        assert_close(analytic[i] as f64, 0.5 * (left + right), what, i);
        checked += 1;
    }
    (checked, skipped)
}

/// Asserts that at least `parts`/`whole` of the differences (rounded down) were away
/// from a kink.
pub fn assert_mostly_checked(
    (checked, skipped): (usize, usize),
    [parts, whole]: [usize; 2],
    what: &str,
) {
    assert!(
        checked >= parts * (checked + skipped) / whole,
        "{what}: {checked} checked, {skipped} skipped at kinks"
    );
}

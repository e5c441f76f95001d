//! Central-difference checks of the learners' hand-written gradients, for their unit
//! tests (which can reach the learners' private buffers).
//!
//! The networks compute in f32, so the step is 1e-2 and a wrong term shows as an O(1)
//! relative error, far above the tolerance 1e-3·(1 + |g|) + 1e-3.

/// The finite-difference step.
pub(crate) const STEP: f32 = 1e-2;

/// Compares `analytic[i]`, for every `stride`-th i, with the central difference of
/// `shifted_loss(i, δ)` — the loss with parameter i moved by δ (and put back). A
/// difference whose left and right slopes disagree straddles a kink (ReLU, min, clip)
/// and tests nothing: it is skipped. Returns (checked, skipped).
pub(crate) fn check_gradient(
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
        let (g, numeric) = (analytic[i] as f64, 0.5 * (left + right));
        assert!(
            (g - numeric).abs() <= 1e-3 * (1.0 + g.abs()) + 1e-3,
            "{what}[{i}]: analytic {g}, numeric {numeric}"
        );
        checked += 1;
    }
    (checked, skipped)
}

/// Asserts that at least `parts`/`whole` of the differences (rounded down) were away
/// from a kink.
pub(crate) fn assert_mostly_checked(
    (checked, skipped): (usize, usize),
    [parts, whole]: [usize; 2],
    what: &str,
) {
    assert!(
        checked >= parts * (checked + skipped) / whole,
        "{what}: {checked} checked, {skipped} skipped at kinks"
    );
}

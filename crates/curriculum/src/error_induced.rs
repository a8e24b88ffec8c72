//! Error-induced reconstructions (paper §3.5, Eq. "optim"; docs/reference.md §1.5; docs/decisions.md D3): when they are
//! used and for which sources. The warp itself is `losses`' job; the pose is planned in
//! [`crate::incremental_pose`] (`P̄ = (R | t/α)`, detached, from the full incremental chain).
//!
//! - Boosting stage only by default (paper); `in_warmup` turns them on in warm-up too (the released
//!   code applies them whenever `--decomp` is set).
//! - Monocular sources only: never the stereo pair.
//! - α = 5.5 (the paper's tuned value; the code's default is 1).

use crate::stages::Stage;
use crate::tri_min::Source;

/// The paper's α.
pub const PAPER_ALPHA: f64 = 5.5;

/// When error-induced reconstructions are added to the per-pixel minimum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorInducedRule {
    /// Whether the method uses them at all (`--decomp`).
    pub enabled: bool,
    /// Translation divisor α (> 0).
    pub alpha: f64,
    /// Also during warm-up (code behaviour; off by default).
    pub in_warmup: bool,
}

impl Default for ErrorInducedRule {
    fn default() -> Self {
        Self {
            enabled: true,
            alpha: PAPER_ALPHA,
            in_warmup: false,
        }
    }
}

impl ErrorInducedRule {
    /// Whether error-induced reconstructions are active in `stage`.
    pub fn active(&self, stage: Stage) -> bool {
        self.enabled && (stage == Stage::Boosting || self.in_warmup)
    }

    /// Whether `source` gets an error-induced reconstruction in `stage`.
    pub fn applies_to(&self, stage: Stage, source: Source) -> bool {
        self.active(stage) && matches!(source, Source::Mono(_))
    }

    /// α when active in `stage` (what [`crate::incremental_pose::plan_pose`] takes).
    pub fn alpha_in(&self, stage: Stage) -> Option<f64> {
        self.active(stage).then_some(self.alpha)
    }
}

/// The error-induced translation `t / α`.
pub fn error_induced_translation(t: [f64; 3], alpha: f64) -> [f64; 3] {
    t.map(|x| x / alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boosting_only_by_default() {
        let rule = ErrorInducedRule::default();
        assert_eq!(rule.alpha, 5.5);
        assert!(!rule.active(Stage::WarmUp));
        assert!(rule.active(Stage::Boosting));
        assert_eq!(rule.alpha_in(Stage::Boosting), Some(5.5));
        assert_eq!(rule.alpha_in(Stage::WarmUp), None);
        let code = ErrorInducedRule {
            in_warmup: true,
            ..rule
        };
        assert!(code.active(Stage::WarmUp));
        let off = ErrorInducedRule {
            enabled: false,
            in_warmup: true,
            ..rule
        };
        assert!(!off.active(Stage::WarmUp) && !off.active(Stage::Boosting));
    }

    #[test]
    fn monocular_sources_only() {
        let rule = ErrorInducedRule::default();
        assert!(rule.applies_to(Stage::Boosting, Source::Mono(-3)));
        assert!(!rule.applies_to(Stage::Boosting, Source::Stereo));
        assert!(!rule.applies_to(Stage::WarmUp, Source::Mono(1)));
    }

    #[test]
    fn translation_divided_by_alpha() {
        let t = error_induced_translation([0.11, -0.022, 1.1], 5.5);
        let expected = [0.02, -0.004, 0.2];
        for (a, b) in t.iter().zip(expected) {
            assert!((a - b).abs() < 1e-15, "{t:?}");
        }
    }
}

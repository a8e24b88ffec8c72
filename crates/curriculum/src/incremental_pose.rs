//! Incremental and partial incremental pose (paper §3.4, Eq. "coirrect"; docs/reference.md §1.5; docs/decisions.md D1),
//! as a *plan*: which pose-net pairs to evaluate for a target and how to compose them.
//!
//! Conventions (Monodepth2): `T(a→b)` is a 4×4 matrix taking points from camera `a` to camera `b`
//! (`cam_b = T(a→b)·cam_a`); target is frame 0. The pose net is always fed its two images in temporal
//! order `(I_earlier, I_later)` and predicts `T(earlier→later)`; a factor that goes back in time uses
//! the same prediction with `invert = true` (MD2's `transformation_from_parameters(.., invert)`,
//! which is the exact inverse).
//!
//! - **Direct**: `T(0→j)` from the pair `(0, j)` (or `(j, 0)` inverted for `j < 0`).
//! - **Incremental** (both directions, D1): `T(0→j) = P(j−1→j)·…·P(0→1)` and
//!   `T(0→−j) = P(−(j−1)→−j)·…·P(0→−1)`; `±1` is direct.
//! - **Partial incremental**: rotation of the incremental chain with the translation column of the
//!   direct pose (`[R_inc | t_direct]`; for `j < 0` the direct pose is the inverted one, so its column
//!   is `−Rᵀt`, as in the code). The smallest separation of the triplet, `|j| = k − 2`, keeps the full
//!   chain; `|j| = 1` is direct.
//! - Incremental and partial are used only in the boosting stage (the code's `tau > 0.5`); warm-up is
//!   direct.
//! - **Error-induced** pose (§3.5): the full chain (the direct pose in direct mode) *before* the
//!   partial replacement, detached, translation divided by α.
//!
//! Plans are per target, so every choice is indexed per sample (D1 fixes the code's
//! sub-batch mask misalignment, docs/reference.md §1.5 b). A plan is a [`PoseProgram`]: a list of [`PoseStep`]s on
//! one accumulator that the trainer runs with `[B, 4, 4]` tensors through [`PoseAlgebra`];
//! [`ReferencePoses`] runs it on f64 `nalgebra` matrices.

use std::collections::BTreeSet;

use nalgebra::Matrix4;

/// A pose-net input: images `(I_earlier, I_later)` in temporal order (`earlier < later`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PosePair {
    /// Offset of the first image.
    pub earlier: i32,
    /// Offset of the second image.
    pub later: i32,
}

/// One pose-net prediction used as `T(from→to)`: the pair's output, inverted when going back in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PoseFactor {
    /// The pose-net input.
    pub pair: PosePair,
    /// Whether to invert the prediction (`from` is the later frame).
    pub invert: bool,
}

impl PoseFactor {
    /// `T(from→to)` from one pose-net evaluation (`from ≠ to`).
    pub fn between(from: i32, to: i32) -> Self {
        debug_assert_ne!(from, to, "a pose factor needs two different frames");
        if from < to {
            Self {
                pair: PosePair {
                    earlier: from,
                    later: to,
                },
                invert: false,
            }
        } else {
            Self {
                pair: PosePair {
                    earlier: to,
                    later: from,
                },
                invert: true,
            }
        }
    }

    /// The frame the factor maps from.
    pub fn from(&self) -> i32 {
        if self.invert {
            self.pair.later
        } else {
            self.pair.earlier
        }
    }

    /// The frame the factor maps to.
    pub fn to(&self) -> i32 {
        if self.invert {
            self.pair.earlier
        } else {
            self.pair.later
        }
    }
}

/// How poses of a target are computed in a stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PoseMode {
    /// Direct pose for every source (warm-up; Monodepth2).
    Direct,
    /// Full incremental chains for `|j| > 1`.
    Incremental,
    /// Partial incremental: incremental rotation + direct translation; full chain for `|j| = k − 2`.
    Partial,
}

/// One instruction of a [`PoseProgram`] on the accumulator `acc`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseStep {
    /// `acc = T(f)`.
    Load(PoseFactor),
    /// `acc = T(f) · acc` (left-multiplication: the next step of the chain).
    ThenApply(PoseFactor),
    /// `acc[:3, 3] = T(f)[:3, 3]` (rotation kept).
    TranslationFrom(PoseFactor),
    /// `acc = stop_gradient(acc)`.
    Detach,
    /// `acc[:3, 3] = acc[:3, 3] / α`.
    DivideTranslation(f64),
}

/// A composition of pose-net predictions, starting with [`PoseStep::Load`].
#[derive(Debug, Clone, PartialEq)]
pub struct PoseProgram {
    steps: Vec<PoseStep>,
}

impl PoseProgram {
    /// `T(0→j)` direct.
    pub fn direct(j: i32) -> Self {
        Self {
            steps: vec![PoseStep::Load(PoseFactor::between(0, j))],
        }
    }

    /// `T(0→j)` as the incremental chain `P(j∓1→j)·…·P(0→±1)`.
    pub fn chain(j: i32) -> Self {
        let dir = j.signum();
        let mut steps = vec![PoseStep::Load(PoseFactor::between(0, dir))];
        for i in 2..=j.abs() {
            steps.push(PoseStep::ThenApply(PoseFactor::between(
                dir * (i - 1),
                dir * i,
            )));
        }
        Self { steps }
    }

    /// Incremental rotation with the direct translation column.
    pub fn partial(j: i32) -> Self {
        let mut p = Self::chain(j);
        p.steps
            .push(PoseStep::TranslationFrom(PoseFactor::between(0, j)));
        p
    }

    /// The error-induced version of this pose: detached, translation divided by `alpha`.
    pub fn error_induced(mut self, alpha: f64) -> Self {
        self.steps.push(PoseStep::Detach);
        self.steps.push(PoseStep::DivideTranslation(alpha));
        self
    }

    /// The instructions, in execution order.
    pub fn steps(&self) -> &[PoseStep] {
        &self.steps
    }

    /// The pose-net predictions this program reads.
    pub fn factors(&self) -> impl Iterator<Item = PoseFactor> + '_ {
        self.steps.iter().filter_map(|s| match s {
            PoseStep::Load(f) | PoseStep::ThenApply(f) | PoseStep::TranslationFrom(f) => Some(*f),
            PoseStep::Detach | PoseStep::DivideTranslation(_) => None,
        })
    }
}

/// How one source's pose is composed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PoseKind {
    /// One pose-net prediction.
    Direct,
    /// The full incremental chain.
    Incremental,
    /// Incremental rotation + direct translation.
    Partial,
}

/// The pose plan of one monocular source.
#[derive(Debug, Clone, PartialEq)]
pub struct SourcePose {
    /// Source offset `j`.
    pub offset: i32,
    /// How the pose is composed.
    pub kind: PoseKind,
    /// `T(0→j)` for the reprojection.
    pub pose: PoseProgram,
    /// The error-induced pose, when error-induced reconstructions are active.
    pub error_induced: Option<PoseProgram>,
}

/// The pose plan of one target.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SamplePosePlan {
    /// One entry per monocular source, in the order given.
    pub sources: Vec<SourcePose>,
}

impl SamplePosePlan {
    /// The distinct pose-net pairs to evaluate, sorted.
    pub fn pairs(&self) -> Vec<PosePair> {
        let set: BTreeSet<PosePair> = self
            .sources
            .iter()
            .flat_map(|s| {
                s.pose
                    .factors()
                    .chain(s.error_induced.iter().flat_map(|e| e.factors()))
            })
            .map(|f| f.pair)
            .collect();
        set.into_iter().collect()
    }

    /// The plan of source offset `j`.
    pub fn source(&self, j: i32) -> Option<&SourcePose> {
        self.sources.iter().find(|s| s.offset == j)
    }
}

/// Plans the poses of one target's monocular sources `offsets` (non-zero), selected offset `k`, in
/// `mode`; `error_induced_alpha` adds error-induced poses.
pub fn plan_pose(
    offsets: &[i32],
    k: usize,
    mode: PoseMode,
    error_induced_alpha: Option<f64>,
) -> SamplePosePlan {
    let sources = offsets
        .iter()
        .map(|&j| {
            let sep = j.unsigned_abs() as usize;
            let kind = match mode {
                _ if sep <= 1 => PoseKind::Direct,
                PoseMode::Direct => PoseKind::Direct,
                PoseMode::Incremental => PoseKind::Incremental,
                PoseMode::Partial if k >= 2 && sep == k - 2 => PoseKind::Incremental,
                PoseMode::Partial => PoseKind::Partial,
            };
            let (pose, base) = match kind {
                PoseKind::Direct => (PoseProgram::direct(j), PoseProgram::direct(j)),
                PoseKind::Incremental => (PoseProgram::chain(j), PoseProgram::chain(j)),
                PoseKind::Partial => (PoseProgram::partial(j), PoseProgram::chain(j)),
            };
            SourcePose {
                offset: j,
                kind,
                pose,
                error_induced: error_induced_alpha.map(|a| base.error_induced(a)),
            }
        })
        .collect();
    SamplePosePlan { sources }
}

/// The 4×4 operations a [`PoseProgram`] needs; the trainer implements it for `[B, 4, 4]` tensors.
pub trait PoseAlgebra {
    /// A (batch of) 4×4 pose(s).
    type Pose;
    /// `factor · acc`.
    fn then_apply(&mut self, acc: Self::Pose, factor: &Self::Pose) -> Self::Pose;
    /// `acc` with its translation column `[:3, 3]` replaced by `other`'s.
    fn with_translation_of(&mut self, acc: Self::Pose, other: &Self::Pose) -> Self::Pose;
    /// `acc` cut from the gradient graph.
    fn detach(&mut self, acc: Self::Pose) -> Self::Pose;
    /// `acc` with its translation column divided by `alpha`.
    fn divide_translation(&mut self, acc: Self::Pose, alpha: f64) -> Self::Pose;
}

/// Runs a program; `factor` returns `T(from→to)` of a pose-net prediction (inverted if asked).
pub fn execute<A: PoseAlgebra>(
    program: &PoseProgram,
    algebra: &mut A,
    mut factor: impl FnMut(&PoseFactor) -> A::Pose,
) -> A::Pose {
    let mut steps = program.steps.iter();
    let mut acc = match steps.next() {
        Some(PoseStep::Load(f)) => factor(f),
        // Programs are only built by this module and always start with a load.
        other => unreachable!("pose program must start with Load, found {other:?}"),
    };
    for step in steps {
        acc = match step {
            PoseStep::Load(f) => factor(f),
            PoseStep::ThenApply(f) => algebra.then_apply(acc, &factor(f)),
            PoseStep::TranslationFrom(f) => algebra.with_translation_of(acc, &factor(f)),
            PoseStep::Detach => algebra.detach(acc),
            PoseStep::DivideTranslation(a) => algebra.divide_translation(acc, *a),
        };
    }
    acc
}

/// The f64 reference executor on `nalgebra` 4×4 matrices (detach is a no-op).
#[derive(Debug, Clone, Copy, Default)]
pub struct ReferencePoses;

impl PoseAlgebra for ReferencePoses {
    type Pose = Matrix4<f64>;

    fn then_apply(&mut self, acc: Matrix4<f64>, factor: &Matrix4<f64>) -> Matrix4<f64> {
        factor * acc
    }

    fn with_translation_of(&mut self, mut acc: Matrix4<f64>, other: &Matrix4<f64>) -> Matrix4<f64> {
        for r in 0..3 {
            acc[(r, 3)] = other[(r, 3)];
        }
        acc
    }

    fn detach(&mut self, acc: Matrix4<f64>) -> Matrix4<f64> {
        acc
    }

    fn divide_translation(&mut self, mut acc: Matrix4<f64>, alpha: f64) -> Matrix4<f64> {
        for r in 0..3 {
            acc[(r, 3)] /= alpha;
        }
        acc
    }
}

/// `T(a→b) = G_b⁻¹ · G_a` from camera-to-world poses `G` (rigid, so the inverse is closed-form).
pub fn relative_pose(g_a: &Matrix4<f64>, g_b: &Matrix4<f64>) -> Matrix4<f64> {
    rigid_inverse(g_b) * g_a
}

/// Inverse of a rigid 4×4 transform `[R | t] → [Rᵀ | −Rᵀt]`.
pub fn rigid_inverse(m: &Matrix4<f64>) -> Matrix4<f64> {
    let r = m.fixed_view::<3, 3>(0, 0).transpose();
    let t = -(r * m.fixed_view::<3, 1>(0, 3));
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tri_min::{Source, tri_min_sources};
    use nalgebra::{Rotation3, Vector3};

    /// A curving, accelerating camera-to-world trajectory for frames −8..=8.
    fn trajectory(i: i32) -> Matrix4<f64> {
        let t = i as f64;
        let rot = Rotation3::from_scaled_axis(Vector3::new(
            0.01 * t,
            0.03 * t + 0.002 * t * t,
            -0.005 * t,
        ));
        let mut g = Matrix4::identity();
        g.fixed_view_mut::<3, 3>(0, 0).copy_from(rot.matrix());
        g.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(
            0.05 * t,
            0.002 * t * t,
            0.9 * t + 0.01 * t * t,
        ));
        g
    }

    /// An exact pose net: prediction for (earlier, later) is T(earlier→later).
    fn exact(f: &PoseFactor) -> Matrix4<f64> {
        let p = relative_pose(&trajectory(f.pair.earlier), &trajectory(f.pair.later));
        if f.invert { rigid_inverse(&p) } else { p }
    }

    /// A drifting pose net: each pair's prediction is perturbed, more for wider pairs.
    fn noisy(f: &PoseFactor) -> Matrix4<f64> {
        let sep = (f.pair.later - f.pair.earlier) as f64;
        let e = f.pair.earlier as f64;
        let mut noise = Matrix4::identity();
        let rot =
            Rotation3::from_scaled_axis(Vector3::new(0.001 * sep * sep, -0.002 * e, 0.0005 * sep));
        noise.fixed_view_mut::<3, 3>(0, 0).copy_from(rot.matrix());
        noise.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(
            0.01 * sep,
            0.0,
            0.03 * sep * sep,
        ));
        let p = noise * relative_pose(&trajectory(f.pair.earlier), &trajectory(f.pair.later));
        if f.invert { rigid_inverse(&p) } else { p }
    }

    fn max_abs_diff(a: &Matrix4<f64>, b: &Matrix4<f64>) -> f64 {
        (a - b).abs().max()
    }

    #[test]
    fn factors_are_fed_in_temporal_order() {
        let f = PoseFactor::between(0, 3);
        assert_eq!((f.pair.earlier, f.pair.later, f.invert), (0, 3, false));
        let f = PoseFactor::between(0, -2);
        assert_eq!((f.pair.earlier, f.pair.later, f.invert), (-2, 0, true));
        let f = PoseFactor::between(-1, -2);
        assert_eq!((f.pair.earlier, f.pair.later, f.invert), (-2, -1, true));
        assert_eq!((f.from(), f.to()), (-1, -2));
    }

    #[test]
    fn negative_chain_of_decision_1() {
        // T(0→−3) = P(−2→−3)·P(−1→−2)·P(0→−1).
        let p = PoseProgram::chain(-3);
        assert_eq!(
            p.steps(),
            &[
                PoseStep::Load(PoseFactor::between(0, -1)),
                PoseStep::ThenApply(PoseFactor::between(-1, -2)),
                PoseStep::ThenApply(PoseFactor::between(-2, -3)),
            ]
        );
        assert_eq!(PoseProgram::chain(1), PoseProgram::direct(1));
    }

    #[test]
    fn every_mode_composes_ground_truth_exactly() {
        // With an exact pose net, direct, incremental and partial all give T(0→j) = G_j⁻¹·G_0.
        for k in 0..=7usize {
            let offsets: Vec<i32> = tri_min_sources(k)
                .into_iter()
                .filter_map(Source::offset)
                .collect();
            for mode in [PoseMode::Direct, PoseMode::Incremental, PoseMode::Partial] {
                let plan = plan_pose(&offsets, k, mode, Some(5.5));
                for s in &plan.sources {
                    let gt = relative_pose(&trajectory(0), &trajectory(s.offset));
                    let got = execute(&s.pose, &mut ReferencePoses, exact);
                    assert!(
                        max_abs_diff(&got, &gt) < 1e-12,
                        "k={k} {mode:?} j={}",
                        s.offset
                    );
                }
            }
        }
    }

    #[test]
    fn partial_is_incremental_rotation_with_direct_translation() {
        let j = -6;
        let chain = execute(&PoseProgram::chain(j), &mut ReferencePoses, noisy);
        let direct = execute(&PoseProgram::direct(j), &mut ReferencePoses, noisy);
        let partial = execute(&PoseProgram::partial(j), &mut ReferencePoses, noisy);
        assert!(
            max_abs_diff(&chain, &direct) > 1e-3,
            "the test needs a drifting net"
        );
        for r in 0..4 {
            for c in 0..3 {
                assert_eq!(partial[(r, c)], chain[(r, c)]);
            }
            assert_eq!(partial[(r, 3)], direct[(r, 3)]);
        }
        // For j < 0 the direct translation column is that of the inverted prediction, −Rᵀt.
        let pred = noisy(&PoseFactor::between(j, 0));
        let inv = rigid_inverse(&pred);
        assert!((0..3).all(|r| (direct[(r, 3)] - inv[(r, 3)]).abs() < 1e-15));
    }

    #[test]
    fn incremental_chain_reduces_drift_of_wide_pairs() {
        // The drifting net's error grows quadratically with separation; the chain uses only
        // adjacent pairs, so for j = ±7 it is much closer to ground truth.
        for j in [7, -7] {
            let gt = relative_pose(&trajectory(0), &trajectory(j));
            let direct = max_abs_diff(
                &execute(&PoseProgram::direct(j), &mut ReferencePoses, noisy),
                &gt,
            );
            let chain = max_abs_diff(
                &execute(&PoseProgram::chain(j), &mut ReferencePoses, noisy),
                &gt,
            );
            assert!(chain < 0.5 * direct, "j={j}: chain {chain} direct {direct}");
        }
    }

    #[test]
    fn partial_plan_kinds_and_pairs_for_k7() {
        let offsets = [7, -7, 6, -6, 5, -5];
        let plan = plan_pose(&offsets, 7, PoseMode::Partial, None);
        let kinds: Vec<_> = plan.sources.iter().map(|s| s.kind).collect();
        use PoseKind::*;
        assert_eq!(
            kinds,
            vec![Partial, Partial, Partial, Partial, Incremental, Incremental]
        );
        // 14 adjacent steps (±1..±7) + direct (0, ±7), (0, ±6) for the partial translations.
        let pairs = plan.pairs();
        assert_eq!(pairs.len(), 18);
        assert!(pairs.iter().all(|p| p.earlier < p.later));
        assert!(pairs.contains(&PosePair {
            earlier: -7,
            later: 0
        }));
        assert!(!pairs.contains(&PosePair {
            earlier: -5,
            later: 0
        }));
        // Warm-up (direct): one pair per source.
        let direct = plan_pose(&[2, -2, 1, -1], 2, PoseMode::Direct, None);
        assert_eq!(direct.pairs().len(), 4);
        assert!(direct.sources.iter().all(|s| s.kind == Direct));
        // k = 2 in boosting: ±2 partial (no triplet member at k − 2 = 0), ±1 direct.
        let k2 = plan_pose(&[2, -2, 1, -1], 2, PoseMode::Partial, None);
        assert_eq!(
            k2.sources.iter().map(|s| s.kind).collect::<Vec<_>>(),
            vec![Partial, Partial, Direct, Direct]
        );
        // k = 3: ±1 is both the k − 2 member and direct.
        let k3 = plan_pose(&[3, -3, 2, -2, 1, -1], 3, PoseMode::Partial, None);
        assert_eq!(k3.source(1).unwrap().kind, Direct);
        assert_eq!(k3.source(-2).unwrap().kind, Partial);
    }

    #[test]
    fn full_chain_choice_is_per_sample_reference_defect_b() {
        // docs/reference.md §1.5 b: ks = [3, 7, 4, 5, 2, 7], j = 5 — the code gave the full chain to the k=5
        // sample; per-sample plans give it to the two k=7 samples, and j=5 is partial for k=5.
        let ks = [3usize, 7, 4, 5, 2, 7];
        let kinds: Vec<Option<PoseKind>> = ks
            .iter()
            .map(|&k| {
                let offsets: Vec<i32> = tri_min_sources(k)
                    .into_iter()
                    .filter_map(Source::offset)
                    .collect();
                plan_pose(&offsets, k, PoseMode::Partial, None)
                    .source(5)
                    .map(|s| s.kind)
            })
            .collect();
        use PoseKind::*;
        assert_eq!(
            kinds,
            vec![
                None,
                Some(Incremental),
                None,
                Some(Partial),
                None,
                Some(Incremental)
            ]
        );
    }

    #[test]
    fn error_induced_pose_is_the_full_chain_with_translation_over_alpha() {
        let alpha = 5.5;
        let plan = plan_pose(&[6, -6], 7, PoseMode::Partial, Some(alpha));
        for s in &plan.sources {
            let chain = execute(&PoseProgram::chain(s.offset), &mut ReferencePoses, noisy);
            let err = execute(
                s.error_induced.as_ref().unwrap(),
                &mut ReferencePoses,
                noisy,
            );
            for r in 0..3 {
                for c in 0..3 {
                    assert_eq!(err[(r, c)], chain[(r, c)], "rotation unchanged");
                }
                assert!((err[(r, 3)] - chain[(r, 3)] / alpha).abs() < 1e-15);
            }
            assert!(
                s.error_induced
                    .as_ref()
                    .unwrap()
                    .steps()
                    .contains(&PoseStep::Detach)
            );
        }
        // Direct mode (error-induced enabled in warm-up): from the direct pose.
        let plan = plan_pose(&[2], 2, PoseMode::Direct, Some(alpha));
        let err = execute(
            plan.sources[0].error_induced.as_ref().unwrap(),
            &mut ReferencePoses,
            noisy,
        );
        let direct = execute(&PoseProgram::direct(2), &mut ReferencePoses, noisy);
        assert!((err[(2, 3)] - direct[(2, 3)] / alpha).abs() < 1e-15);
    }

    #[test]
    fn rigid_inverse_is_an_inverse() {
        let g = trajectory(5);
        assert!(max_abs_diff(&(rigid_inverse(&g) * g), &Matrix4::identity()) < 1e-14);
    }
}

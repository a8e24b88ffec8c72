//! Tri-minimization (paper §3.3, Eq. "optim_1"; docs/reference.md §1.4): the source set of each target and the
//! candidates of its per-pixel minimum. The Monodepth2 baselines of the ablation table are other
//! configurations of the same code ([`SourceMode::Fixed`]).
//!
//! Source sets for a selected `k` with tri-minimization:
//! `k = 0: {s}`, `k = 1: {+1, −1, s}`, `k = 2: {+2, −2, +1, −1, s}`,
//! `k ≥ 3: {±k, ±(k−1), ±(k−2)}` (no stereo). Without tri-minimization: `{±k}` or `{s}`
//! (the code loads `s` for `k ≤ 2` but does not use it, docs/reference.md §1.4).
//!
//! Candidates of the per-pixel minimum of one target, in this order (identity terms first, as MD2
//! concatenates them before the reprojections, so ties go to the identity / auto-mask):
//! an identity term `I_j` (unwarped source, + noise) per source, a reprojection `R_j` per source, and
//! an error-induced reprojection `R^D_j` per *monocular* source when error-induced reconstructions
//! are active. Counts (docs/reference.md §1.4): k=0: 2; k=1: 8; k=2: 14; k≥3: 18; without `R^D`: 2/6/10/12.

use std::fmt;

use crate::source_selection::{Selection, SequenceRoom};

/// A source image of a target `t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Source {
    /// Frame `t + offset` of the same camera (`offset ≠ 0`).
    Mono(i32),
    /// The other camera at the same time (`s`).
    Stereo,
}

impl Source {
    /// The monocular offset, if any.
    pub fn offset(self) -> Option<i32> {
        match self {
            Source::Mono(j) => Some(j),
            Source::Stereo => None,
        }
    }
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Source::Mono(j) => write!(f, "{j:+}"),
            Source::Stereo => write!(f, "s"),
        }
    }
}

/// How a target's sources are chosen.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceMode {
    /// BaseBoostDepth: from the selected `k` (with or without tri-minimization).
    Curriculum {
        /// Tri-minimization on.
        trimin: bool,
    },
    /// A fixed set (the Monodepth2 rows): these offsets, clipped to the frames that exist, plus stereo.
    Fixed {
        /// Monocular offsets.
        offsets: Vec<i32>,
        /// Whether the stereo pair is a source.
        stereo: bool,
    },
}

impl SourceMode {
    /// Monodepth2 "skip 1" (ablation row 1, mono+stereo): `{−1, +1, s}`.
    pub fn md2_skip1() -> Self {
        SourceMode::Fixed {
            offsets: vec![-1, 1],
            stereo: true,
        }
    }

    /// Monodepth2 "skip 4" (row 2): minimum over up to four frames each side, `{±1, ±2, ±3, ±4, s}`
    /// (stereo kept as in row 1: the Monodepth2 rows are mono+stereo).
    pub fn md2_skip4() -> Self {
        SourceMode::Fixed {
            offsets: vec![-4, -3, -2, -1, 1, 2, 3, 4],
            stereo: true,
        }
    }

    /// Monodepth2 `"[4]"` (row 3): `{t−4, t+4}` only, as the paper states it.
    pub fn md2_wide4() -> Self {
        SourceMode::Fixed {
            offsets: vec![-4, 4],
            stereo: false,
        }
    }

    /// The largest monocular offset this mode can use (`stage_max` for the curriculum).
    pub fn max_offset(&self, stage_max: usize) -> usize {
        match self {
            SourceMode::Curriculum { .. } => stage_max,
            SourceMode::Fixed { offsets, .. } => offsets
                .iter()
                .map(|j| j.unsigned_abs() as usize)
                .max()
                .unwrap_or(0),
        }
    }
}

/// The tri-minimization source set of a selected `k` (Eq. optim_1).
pub fn tri_min_sources(k: usize) -> Vec<Source> {
    let k = k as i32;
    match k {
        0 => vec![Source::Stereo],
        1 => vec![Source::Mono(1), Source::Mono(-1), Source::Stereo],
        2 => vec![
            Source::Mono(2),
            Source::Mono(-2),
            Source::Mono(1),
            Source::Mono(-1),
            Source::Stereo,
        ],
        _ => (0..3)
            .flat_map(|d| [Source::Mono(k - d), Source::Mono(-(k - d))])
            .collect(),
    }
}

/// The source set without tri-minimization: `{+k, −k}`, or `{s}` for `k = 0`.
pub fn plain_sources(k: usize) -> Vec<Source> {
    match k as i32 {
        0 => vec![Source::Stereo],
        k => vec![Source::Mono(k), Source::Mono(-k)],
    }
}

/// The sources of one target: for the curriculum from the selection, for a fixed mode its offsets
/// that exist in the sequence; stereo in either only when `stereo_available` (the run uses stereo
/// and the sample has its partner).
pub fn sources_for(
    mode: &SourceMode,
    selection: &Selection,
    room: SequenceRoom,
    stereo_available: bool,
) -> Vec<Source> {
    // The stereo partner is a source only where the run asks for it and the sample has one
    // (`stereo_available` is both): a mono ablation must stay mono, and mono-only data must not
    // ask for a frame it lacks.
    let mono_unless_stereo = |sources: Vec<Source>| -> Vec<Source> {
        sources
            .into_iter()
            .filter(|s| stereo_available || *s != Source::Stereo)
            .collect()
    };
    match mode {
        SourceMode::Curriculum { trimin: true } => mono_unless_stereo(tri_min_sources(selection.k)),
        SourceMode::Curriculum { trimin: false } => mono_unless_stereo(plain_sources(selection.k)),
        SourceMode::Fixed { offsets, stereo } => {
            let mut out: Vec<Source> = offsets
                .iter()
                .filter(|&&j| room.contains(j))
                .map(|&j| Source::Mono(j))
                .collect();
            if *stereo && stereo_available {
                out.push(Source::Stereo);
            }
            out
        }
    }
}

/// How each target's source frames are chosen: the configuration's name of a [`SourceMode`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum SourcesName {
    /// BaseBoostDepth's curriculum (per-sample `k` from the baselines; `--rand`).
    #[default]
    Curriculum,
    /// Monodepth2 `{−1, +1, s}` (ablation row 1).
    Md2Skip1,
    /// Monodepth2 minimum over `{±1, ±2, ±3, ±4, s}` (row 2).
    Md2Skip4,
    /// Monodepth2 `{−4, +4}` (row 3, `"[4]"`).
    Md2Wide4,
}

impl SourcesName {
    /// The source mode: `trimin` applies to the curriculum, `stereo` (whether the run uses the
    /// stereo partner) to the Monodepth2 sets that include one.
    pub fn mode(self, trimin: bool, stereo: bool) -> SourceMode {
        let fixed = |mode: SourceMode| match mode {
            SourceMode::Fixed {
                offsets,
                stereo: with,
            } => SourceMode::Fixed {
                offsets,
                stereo: with && stereo,
            },
            other => other,
        };
        match self {
            Self::Curriculum => SourceMode::Curriculum { trimin },
            Self::Md2Skip1 => fixed(SourceMode::md2_skip1()),
            Self::Md2Skip4 => fixed(SourceMode::md2_skip4()),
            Self::Md2Wide4 => fixed(SourceMode::md2_wide4()),
        }
    }
}

/// What a candidate of the per-pixel minimum is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CandidateKind {
    /// `pe(I_t, I_j)` + small noise: the auto-mask term.
    Identity,
    /// `pe(I_t, I_{j→t})` with the (direct / incremental / partial) pose.
    Reprojection,
    /// `pe(I_t, Ī_{j→t})` with the error-induced pose (monocular sources only).
    ErrorInduced,
}

/// How identity-term noise (1e-5·N(0, 1)) is drawn (docs/reference.md §1.4; docs/decisions.md D4).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum IdentityNoise {
    /// An independent noise map per identity term (Monodepth2; the default).
    #[default]
    PerTerm,
    /// One noise map per target shared by all its identity terms (BaseBoostDepth's per-group noise).
    PerGroup,
}

impl IdentityNoise {
    /// The noise map (0-based, per target) of the identity term of source slot `slot`: terms
    /// with the same map share their noise.
    pub fn map_of(self, slot: usize) -> usize {
        match self {
            Self::PerTerm => slot,
            Self::PerGroup => 0,
        }
    }
}

/// One candidate of a target's per-pixel minimum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Candidate {
    /// Identity, reprojection or error-induced reprojection.
    pub kind: CandidateKind,
    /// Index into [`SourceSet::sources`].
    pub slot: usize,
    /// For identity terms: which noise map of the target to add (0-based); `None` otherwise.
    pub noise: Option<usize>,
}

/// A target's sources and the candidates of its per-pixel minimum.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceSet {
    /// The source images, in a fixed order (slots).
    pub sources: Vec<Source>,
    /// The candidates, identity terms first.
    pub candidates: Vec<Candidate>,
}

impl SourceSet {
    /// Builds the candidates: an identity term per source when `identity_noise` is given (auto-masking
    /// on), a reprojection per source, and an error-induced reprojection per monocular source when
    /// `error_induced`.
    pub fn new(
        sources: Vec<Source>,
        error_induced: bool,
        identity_noise: Option<IdentityNoise>,
    ) -> Self {
        let mut candidates = Vec::with_capacity(3 * sources.len());
        if let Some(noise) = identity_noise {
            for slot in 0..sources.len() {
                let noise = Some(noise.map_of(slot));
                candidates.push(Candidate {
                    kind: CandidateKind::Identity,
                    slot,
                    noise,
                });
            }
        }
        for slot in 0..sources.len() {
            candidates.push(Candidate {
                kind: CandidateKind::Reprojection,
                slot,
                noise: None,
            });
        }
        if error_induced {
            for (slot, s) in sources.iter().enumerate() {
                if s.offset().is_some() {
                    candidates.push(Candidate {
                        kind: CandidateKind::ErrorInduced,
                        slot,
                        noise: None,
                    });
                }
            }
        }
        Self {
            sources,
            candidates,
        }
    }

    /// Number of noise maps the identity terms need.
    pub fn noise_maps(&self) -> usize {
        self.candidates
            .iter()
            .filter_map(|c| c.noise)
            .max()
            .map_or(0, |m| m + 1)
    }

    /// Monocular offsets among the sources, in slot order.
    pub fn mono_offsets(&self) -> Vec<i32> {
        self.sources.iter().filter_map(|s| s.offset()).collect()
    }

    /// Whether the stereo pair is a source.
    pub fn has_stereo(&self) -> bool {
        self.sources.contains(&Source::Stereo)
    }

    /// The frames to load for this target: offsets `−m..=m` where `m` is the largest |offset| (the
    /// whole range, since incremental pose chains through every frame in between; 0 = the target),
    /// and whether to load the stereo image.
    pub fn frames_to_load(&self) -> (Vec<i32>, bool) {
        // Each side only as far as its own sources reach: the fixed Monodepth2 modes keep the
        // sources that exist near a sequence end, so the two sides can differ.
        let offsets = self.mono_offsets();
        let back = offsets
            .iter()
            .filter(|&&j| j < 0)
            .map(|j| -j)
            .max()
            .unwrap_or(0);
        let fwd = offsets
            .iter()
            .filter(|&&j| j > 0)
            .copied()
            .max()
            .unwrap_or(0);
        ((-back..=fwd).collect(), self.has_stereo())
    }
}

/// Candidate count of the per-pixel minimum for a selected `k` (docs/reference.md §1.4), with or without
/// error-induced and identity (auto-mask) terms.
pub fn candidate_count(k: usize, trimin: bool, error_induced: bool, automask: bool) -> usize {
    let sources = if trimin {
        tri_min_sources(k)
    } else {
        plain_sources(k)
    };
    let noise = automask.then_some(IdentityNoise::PerTerm);
    SourceSet::new(sources, error_induced, noise)
        .candidates
        .len()
}

/// Padding for a batch whose targets have different candidate counts: the largest count; slot `c`
/// of target `i` is valid iff `c < sets[i].candidates.len()` (pad the loss stack with a large value
/// and mask it out of the minimum).
pub fn max_candidates(sets: &[SourceSet]) -> usize {
    sets.iter().map(|s| s.candidates.len()).max().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    use Source::{Mono, Stereo};

    #[test]
    fn tri_min_sets_of_eq_optim_1() {
        assert_eq!(tri_min_sources(0), vec![Stereo]);
        assert_eq!(tri_min_sources(1), vec![Mono(1), Mono(-1), Stereo]);
        assert_eq!(
            tri_min_sources(2),
            vec![Mono(2), Mono(-2), Mono(1), Mono(-1), Stereo]
        );
        assert_eq!(
            tri_min_sources(3),
            vec![Mono(3), Mono(-3), Mono(2), Mono(-2), Mono(1), Mono(-1)]
        );
        assert_eq!(
            tri_min_sources(7),
            vec![Mono(7), Mono(-7), Mono(6), Mono(-6), Mono(5), Mono(-5)]
        );
        assert_eq!(plain_sources(0), vec![Stereo]);
        assert_eq!(plain_sources(4), vec![Mono(4), Mono(-4)]);
    }

    #[test]
    fn candidate_counts_of_reference_1_4() {
        for (k, with, without) in [
            (0, 2, 2),
            (1, 8, 6),
            (2, 14, 10),
            (3, 18, 12),
            (5, 18, 12),
            (7, 18, 12),
        ] {
            assert_eq!(
                candidate_count(k, true, true, true),
                with,
                "k={k} with error-induced"
            );
            assert_eq!(
                candidate_count(k, true, false, true),
                without,
                "k={k} without"
            );
        }
        // Non-tri-min fallback: {R±k, I±k} or {R_s, I_s} (+ R^D±k when error-induced).
        assert_eq!(candidate_count(0, false, false, true), 2);
        assert_eq!(candidate_count(4, false, false, true), 4);
        assert_eq!(candidate_count(4, false, true, true), 6);
        // Auto-masking off: no identity terms (k=1: 3R + 2D; k≥3: 6R + 6D).
        let no_mask: Vec<usize> = (0..=3)
            .map(|k| candidate_count(k, true, true, false))
            .collect();
        assert_eq!(no_mask, vec![1, 5, 9, 12]);
        assert_eq!(candidate_count(3, true, false, false), 6);
    }

    #[test]
    fn candidate_breakdown_k1() {
        // k=1: 3R + 2D + 3I.
        let set = SourceSet::new(tri_min_sources(1), true, Some(IdentityNoise::PerTerm));
        let count = |kind| set.candidates.iter().filter(|c| c.kind == kind).count();
        assert_eq!(count(CandidateKind::Identity), 3);
        assert_eq!(count(CandidateKind::Reprojection), 3);
        assert_eq!(count(CandidateKind::ErrorInduced), 2);
        // Identity terms come first; no error-induced warp of the stereo slot (2).
        assert!(
            set.candidates[..3]
                .iter()
                .all(|c| c.kind == CandidateKind::Identity)
        );
        assert!(
            set.candidates
                .iter()
                .all(|c| !(c.kind == CandidateKind::ErrorInduced && c.slot == 2))
        );
    }

    #[test]
    fn identity_noise_per_term_or_group() {
        let term = SourceSet::new(tri_min_sources(3), false, Some(IdentityNoise::PerTerm));
        let group = SourceSet::new(tri_min_sources(3), false, Some(IdentityNoise::PerGroup));
        assert_eq!(term.noise_maps(), 6);
        assert_eq!(group.noise_maps(), 1);
        let noises: Vec<_> = term.candidates.iter().filter_map(|c| c.noise).collect();
        assert_eq!(noises, vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn md2_modes_are_fixed_sets() {
        let sel = Selection {
            k: 0,
            stereo: false,
        };
        let room = SequenceRoom::UNLIMITED;
        assert_eq!(
            sources_for(&SourceMode::md2_skip1(), &sel, room, true),
            vec![Mono(-1), Mono(1), Stereo]
        );
        let skip4 = sources_for(&SourceMode::md2_skip4(), &sel, room, true);
        assert_eq!(skip4.len(), 9);
        assert_eq!(
            SourceSet::new(skip4, false, Some(IdentityNoise::PerTerm))
                .candidates
                .len(),
            18
        );
        assert_eq!(
            sources_for(&SourceMode::md2_wide4(), &sel, room, true),
            vec![Mono(-4), Mono(4)]
        );
        // "up to 4": near a sequence end only the frames that exist.
        let near_end = SequenceRoom {
            backward: 2,
            forward: 9,
        };
        assert_eq!(
            sources_for(&SourceMode::md2_skip4(), &sel, near_end, false),
            vec![Mono(-2), Mono(-1), Mono(1), Mono(2), Mono(3), Mono(4)]
        );
        assert_eq!(SourceMode::md2_skip4().max_offset(7), 4);
        assert_eq!(SourceMode::Curriculum { trimin: true }.max_offset(7), 7);
    }

    #[test]
    fn frames_to_load_cover_the_chain() {
        let set = SourceSet::new(tri_min_sources(4), true, Some(IdentityNoise::PerTerm));
        assert_eq!(set.frames_to_load(), ((-4..=4).collect(), false));
        let set = SourceSet::new(tri_min_sources(0), true, Some(IdentityNoise::PerTerm));
        assert_eq!(set.frames_to_load(), (vec![0], true));
        // Near a sequence end the fixed modes keep one side only.
        let near_end = SourceSet::new(
            vec![
                Source::Mono(-4),
                Source::Mono(-1),
                Source::Mono(1),
                Source::Mono(2),
            ],
            false,
            None,
        );
        assert_eq!(near_end.frames_to_load(), ((-4..=2).collect(), false));
        let sets = [
            set,
            SourceSet::new(tri_min_sources(5), true, Some(IdentityNoise::PerTerm)),
        ];
        assert_eq!(max_candidates(&sets), 18);
    }
}

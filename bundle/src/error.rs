//! Errors of the bundle reader, each with a stable reason code for the `rejects` table.

use std::fmt;
use std::path::{Path, PathBuf};

/// Why an input (episode, frame, file) could not be used. The `as_str` form is the stable code
/// written into the `rejects` table; never rename a variant's code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ReasonCode {
    BundleInvalid,
    EpisodesFileUnreadable,
    GtFileUnreadable,
    GtEntryMissing,
    SubinstructionsFileUnreadable,
    SubinstructionsMissing,
    InstructionNotAnnotated,
    ChunksInvalid,
    SceneUnknown,
    NavmeshUnreadable,
    NavmeshEmpty,
    SemanticUnreadable,
    ReplayMissing,
    ReplayUnreadable,
    FrameCountMismatch,
    ActionsInvalid,
    GtInconsistent,
    PoseNonFinite,
    QuaternionNotUnit,
    PoseGtMismatch,
    ImageUndecodable,
    ImageSize,
    InsufficientLocalBevSupport,
    CandidateNoNavigableGoal,
    CandidateGoalUnreachable,
}

impl ReasonCode {
    pub const ALL: [ReasonCode; 25] = [
        Self::BundleInvalid,
        Self::EpisodesFileUnreadable,
        Self::GtFileUnreadable,
        Self::GtEntryMissing,
        Self::SubinstructionsFileUnreadable,
        Self::SubinstructionsMissing,
        Self::InstructionNotAnnotated,
        Self::ChunksInvalid,
        Self::SceneUnknown,
        Self::NavmeshUnreadable,
        Self::NavmeshEmpty,
        Self::SemanticUnreadable,
        Self::ReplayMissing,
        Self::ReplayUnreadable,
        Self::FrameCountMismatch,
        Self::ActionsInvalid,
        Self::GtInconsistent,
        Self::PoseNonFinite,
        Self::QuaternionNotUnit,
        Self::PoseGtMismatch,
        Self::ImageUndecodable,
        Self::ImageSize,
        Self::InsufficientLocalBevSupport,
        Self::CandidateNoNavigableGoal,
        Self::CandidateGoalUnreachable,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::BundleInvalid => "bundle_invalid",
            Self::EpisodesFileUnreadable => "episodes_file_unreadable",
            Self::GtFileUnreadable => "gt_file_unreadable",
            Self::GtEntryMissing => "gt_entry_missing",
            Self::SubinstructionsFileUnreadable => "subinstructions_file_unreadable",
            Self::SubinstructionsMissing => "subinstructions_missing",
            Self::InstructionNotAnnotated => "instruction_not_annotated",
            Self::ChunksInvalid => "chunks_invalid",
            Self::SceneUnknown => "scene_unknown",
            Self::NavmeshUnreadable => "navmesh_unreadable",
            Self::NavmeshEmpty => "navmesh_empty",
            Self::SemanticUnreadable => "semantic_unreadable",
            Self::ReplayMissing => "replay_missing",
            Self::ReplayUnreadable => "replay_unreadable",
            Self::FrameCountMismatch => "frame_count_mismatch",
            Self::ActionsInvalid => "actions_invalid",
            Self::GtInconsistent => "gt_inconsistent",
            Self::PoseNonFinite => "pose_non_finite",
            Self::QuaternionNotUnit => "quaternion_not_unit",
            Self::PoseGtMismatch => "pose_gt_mismatch",
            Self::ImageUndecodable => "image_undecodable",
            Self::ImageSize => "image_size",
            Self::InsufficientLocalBevSupport => "insufficient_local_bev_support",
            Self::CandidateNoNavigableGoal => "candidate_no_navigable_goal",
            Self::CandidateGoalUnreachable => "candidate_goal_unreachable",
        }
    }

    pub fn parse(code: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.as_str() == code)
    }
}

impl fmt::Display for ReasonCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An input problem: what is wrong, why in code form, and the file (last, as in every message).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{reason}: {message}: {}", path.display())]
pub struct BundleError {
    pub reason: ReasonCode,
    pub message: String,
    pub path: PathBuf,
}

impl BundleError {
    pub fn new(reason: ReasonCode, message: impl Into<String>, path: impl AsRef<Path>) -> Self {
        Self { reason, message: message.into(), path: path.as_ref().to_path_buf() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reason_codes_round_trip_and_are_unique() {
        let mut seen = std::collections::BTreeSet::new();
        for r in ReasonCode::ALL {
            assert_eq!(ReasonCode::parse(r.as_str()), Some(r));
            assert!(seen.insert(r.as_str()));
        }
    }

    #[test]
    fn message_names_the_file_last() {
        let e = BundleError::new(ReasonCode::ReplayMissing, "no replay for episode 7", "replay/s/7.parquet");
        assert_eq!(e.to_string(), "replay_missing: no replay for episode 7: replay/s/7.parquet");
    }
}

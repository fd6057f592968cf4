//! Instruction slot families (paper Fig. "Hierarchy of template families") and turn sides.

use std::fmt;

/// The mpcat40 categories an object-grounded instruction may name (SPEC 5.2): the default
/// allow list of expansion, and what synthetic scenes furnish with.
pub const OBJECT_ALLOW_LIST: [&str; 25] = [
    "chair",
    "table",
    "bed",
    "sofa",
    "cabinet",
    "sink",
    "toilet",
    "bathtub",
    "shower",
    "cushion",
    "plant",
    "mirror",
    "shelving",
    "chest_of_drawers",
    "counter",
    "stool",
    "fireplace",
    "tv_monitor",
    "picture",
    "towel",
    "appliances",
    "lighting",
    "seating",
    "railing",
    "curtain",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Family {
    /// Slot 0: the human sub-instruction.
    Anchor,
    TowardObject,
    PassObject,
    EnterRegion,
    TurnIntoRegion,
    ExitEnterRegion,
    TurnExitEnterRegion,
    ImplicitTurn,
    Forward,
    Terminal,
}

impl Family {
    pub const ALL: [Family; 10] = [
        Self::Anchor,
        Self::TowardObject,
        Self::PassObject,
        Self::EnterRegion,
        Self::TurnIntoRegion,
        Self::ExitEnterRegion,
        Self::TurnExitEnterRegion,
        Self::ImplicitTurn,
        Self::Forward,
        Self::Terminal,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Anchor => "anchor",
            Self::TowardObject => "toward_object",
            Self::PassObject => "pass_object",
            Self::EnterRegion => "enter_region",
            Self::TurnIntoRegion => "turn_into_region",
            Self::ExitEnterRegion => "exit_enter_region",
            Self::TurnExitEnterRegion => "turn_exit_enter_region",
            Self::ImplicitTurn => "implicit_turn",
            Self::Forward => "forward",
            Self::Terminal => "terminal",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.as_str() == s)
    }

    pub fn is_region(self) -> bool {
        matches!(self, Self::EnterRegion | Self::TurnIntoRegion | Self::ExitEnterRegion | Self::TurnExitEnterRegion | Self::ImplicitTurn)
    }

    pub fn is_object(self) -> bool {
        matches!(self, Self::TowardObject | Self::PassObject)
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Left => "left",
            Self::Right => "right",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "left" => Some(Self::Left),
            "right" => Some(Self::Right),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for f in Family::ALL {
            assert_eq!(Family::parse(f.as_str()), Some(f));
        }
        assert_eq!(Side::parse("left"), Some(Side::Left));
    }
}

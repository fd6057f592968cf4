//! Phrase lists of the instruction template families (our own wording; the verbs follow the
//! paper's figure "Hierarchy of template families") and the display names they use.

use cofls_schemas::{Family, Side};

/// `{o}` object, `{r}` target region, `{cur}` current region, `{side}` left/right.
pub fn phrases(family: Family) -> &'static [&'static str] {
    match family {
        // The anchor speaks with its human sub-instruction, never a template.
        Family::Anchor => &[],
        Family::TowardObject => &[
            "walk toward the {o}",
            "go to the {o}",
            "head toward the {o}",
            "approach the {o}",
            "walk up to the {o}",
            "stop at the {o}",
            "stop near the {o}",
            "go over to the {o}",
        ],
        Family::PassObject => {
            &["walk past the {o}", "go past the {o}", "continue past the {o}", "pass the {o}", "walk by the {o}", "keep going past the {o}"]
        }
        Family::EnterRegion => {
            &["enter the {r}", "go into the {r}", "walk into the {r}", "step into the {r}", "head into the {r}", "head out into the {r}"]
        }
        Family::TurnIntoRegion => {
            &["turn {side} into the {r}", "bear {side} into the {r}", "veer {side} into the {r}", "turn {side} and enter the {r}"]
        }
        Family::ExitEnterRegion => &[
            "leave the {cur} and enter the {r}",
            "exit the {cur} and go into the {r}",
            "walk out of the {cur} into the {r}",
            "step out of the {cur} into the {r}",
            "head out of the {cur} and into the {r}",
        ],
        Family::TurnExitEnterRegion => &[
            "turn {side} out of the {cur} into the {r}",
            "bear {side} out of the {cur} and enter the {r}",
            "head {side} out of the {cur} into the {r}",
        ],
        Family::ImplicitTurn => &["turn {side}", "make a {side} turn", "take a {side}", "turn to the {side}"],
        Family::Forward => &["walk forward", "go straight ahead", "move forward", "keep going straight"],
        Family::Terminal => &["stop here", "wait here", "stop where you are", "stay here"],
    }
}

/// Fills a phrase's placeholders.
pub fn fill(phrase: &str, object: Option<&str>, region: Option<&str>, current: Option<&str>, side: Option<Side>) -> String {
    phrase
        .replace("{o}", object.unwrap_or("object"))
        .replace("{r}", region.unwrap_or("room"))
        .replace("{cur}", current.unwrap_or("room"))
        .replace("{side}", side.map(Side::as_str).unwrap_or("around"))
}

/// Display form of an mpcat40 category: tv_monitor is "tv", chest_of_drawers is "dresser",
/// underscores become spaces.
pub fn object_display_name(category: &str) -> String {
    match category {
        "tv_monitor" => "tv".to_string(),
        "chest_of_drawers" => "dresser".to_string(),
        other => other.replace('_', " "),
    }
}

/// Display form of a Matterport3D region name: the first alternative before "/", underscores as
/// spaces.
pub fn region_display_name(category: &str) -> String {
    category.split('/').next().unwrap_or(category).trim().replace('_', " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names() {
        assert_eq!(object_display_name("tv_monitor"), "tv");
        assert_eq!(object_display_name("chest_of_drawers"), "dresser");
        assert_eq!(object_display_name("shower"), "shower");
        assert_eq!(object_display_name("kitchen_cabinet"), "kitchen cabinet");
        assert_eq!(region_display_name("family room/lounge"), "family room");
        assert_eq!(region_display_name("porch/terrace/deck"), "porch");
        assert_eq!(region_display_name("living room"), "living room");
    }

    #[test]
    fn grounded_phrases_name_their_targets() {
        for f in Family::ALL {
            for p in phrases(f) {
                let text = fill(p, Some("sofa"), Some("kitchen"), Some("hallway"), Some(Side::Left));
                assert!(!text.contains('{'), "{p}");
                if f.is_object() {
                    assert!(text.contains("sofa"), "{p}");
                }
                if f.is_region() && f != Family::ImplicitTurn {
                    assert!(text.contains("kitchen"), "{p}");
                }
                if matches!(f, Family::ExitEnterRegion | Family::TurnExitEnterRegion) {
                    assert!(text.contains("hallway"), "{p}");
                }
                if matches!(f, Family::TurnIntoRegion | Family::TurnExitEnterRegion | Family::ImplicitTurn) {
                    assert!(text.contains("left"), "{p}");
                }
            }
        }
    }
}

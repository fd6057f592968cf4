//! Names and colours: the mpcat40 categories synthetic scenes use, their colours, the
//! Matterport3D region names and the words instructions use for both.
//!
//! Colours are the mpcat40 palette from niessner/Matterport `metadata/mpcat40.tsv` (MIT; the copy
//! used is `/work/shared/fixtures/real/mp3d/mpcat40.tsv`), hex column, copied as constants.

/// (mpcat40 name, colour) for every category a synthetic scene can contain.
const MPCAT40_COLOURS: [(&str, u32); 29] = [
    ("wall", 0xaec7e8),
    ("floor", 0x708090),
    ("chair", 0x98df8a),
    ("table", 0xff7f0e),
    ("picture", 0xd62728),
    ("cabinet", 0x1f77b4),
    ("cushion", 0xbcbd22),
    ("sofa", 0x2ca02c),
    ("bed", 0xe377c2),
    ("curtain", 0xde9ed6),
    ("chest_of_drawers", 0x9467bd),
    ("plant", 0x8ca252),
    ("sink", 0x843c39),
    ("ceiling", 0x9c9ede),
    ("toilet", 0xe7969c),
    ("stool", 0x637939),
    ("towel", 0x8c564b),
    ("mirror", 0xdbdb8d),
    ("tv_monitor", 0xd6616b),
    ("shower", 0xcedb9c),
    ("bathtub", 0x393b79),
    ("counter", 0xa55194),
    ("fireplace", 0xad494a),
    ("lighting", 0xb5cf6b),
    ("railing", 0xbd9e39),
    ("shelving", 0xc49c94),
    ("seating", 0xffbb78),
    ("appliances", 0xe7cb94),
    ("stairs", 0x9edae5),
];

/// The object categories downstream instruction expansion may name (SPEC section 5, stage 2).
pub use cofls_schemas::OBJECT_ALLOW_LIST as ALLOWED_OBJECT_CATEGORIES;

/// Matterport3D region names synthetic rooms get (some with "/" alternatives on purpose).
pub const ROOM_NAMES: [&str; 8] =
    ["bedroom", "bathroom", "kitchen", "living room", "dining room", "office", "family room/lounge", "utility room/toolroom"];

/// The Matterport3D region name of a staircase's room.
pub const STAIRS_REGION: &str = "stairs";

/// Region names for the connecting space of a procedural floor plan.
pub const CONNECTOR_NAMES: [&str; 2] = ["hallway", "entryway/foyer/lobby"];

/// The colour of an mpcat40 category as linear-ish RGB in 0..=1 (grey for unknown names).
pub fn category_rgb(category: &str) -> [f32; 3] {
    let hex = MPCAT40_COLOURS.iter().find(|(name, _)| *name == category).map_or(0x7f7f7f, |&(_, c)| c);
    [(hex >> 16) & 0xff, (hex >> 8) & 0xff, hex & 0xff].map(|c| c as f32 / 255.0)
}

/// How an instruction names a region: the first alternative before "/".
pub fn region_words(category: &str) -> &str {
    category.split('/').next().unwrap_or(category)
}

/// How an instruction names an object category (plain words, never underscores).
pub fn object_words(category: &str) -> &'static str {
    match category {
        "chair" => "chair",
        "table" => "table",
        "bed" => "bed",
        "sofa" => "sofa",
        "cabinet" => "cabinet",
        "sink" => "sink",
        "toilet" => "toilet",
        "bathtub" => "bathtub",
        "shower" => "shower",
        "cushion" => "cushion",
        "plant" => "plant",
        "mirror" => "mirror",
        "shelving" => "shelves",
        "chest_of_drawers" => "dresser",
        "counter" => "counter",
        "stool" => "stool",
        "fireplace" => "fireplace",
        "tv_monitor" => "tv",
        "picture" => "picture",
        "towel" => "towel",
        "appliances" => "fridge",
        "lighting" => "lamp",
        "seating" => "bench",
        "railing" => "railing",
        "curtain" => "curtain",
        _ => "object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_allowed_category_has_a_colour_and_words() {
        for c in ALLOWED_OBJECT_CATEGORIES {
            assert!(MPCAT40_COLOURS.iter().any(|(n, _)| *n == c), "{c}");
            assert!(!object_words(c).contains('_') && object_words(c) != "object", "{c}");
        }
        assert_eq!(category_rgb("floor"), [0x70 as f32 / 255.0, 0x80 as f32 / 255.0, 0x90 as f32 / 255.0]);
        assert_eq!(region_words("family room/lounge"), "family room");
    }
}

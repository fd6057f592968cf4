//! Instructions for synthetic episodes: 2 to 4 sub-instructions read off the path and the scene
//! (the rooms it leaves, turns into and passes through, furniture beside it and near the goal),
//! each tied to the range of reference-path points where its words apply; three phrasings per
//! path (the episode's own and two paraphrases with the same chunks); the word vocabulary; and
//! Python `str()` formatting for FG-R2R's `new_instructions`.

use crate::palette;
use crate::path;
use crate::pose;
use crate::rng::KeyedRng;

/// A sub-instruction: lowercase tokens and its 0-based inclusive range of path points.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sub {
    pub tokens: Vec<String>,
    pub start: usize,
    pub end: usize,
}

impl Sub {
    /// The sub-instruction as a sentence: capitalised, with a full stop.
    pub(crate) fn sentence(&self) -> String {
        let text = self.tokens.join(" ");
        let mut chars = text.chars();
        match chars.next() {
            Some(c) => format!("{}{}.", c.to_uppercase(), chars.as_str()),
            None => String::new(),
        }
    }
}

/// One full instruction: its sub-instructions in path order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Instruction {
    pub subs: Vec<Sub>,
}

impl Instruction {
    /// Sentences joined by spaces with a trailing space, as in the R2R data.
    pub(crate) fn text(&self) -> String {
        let mut s: String = self.subs.iter().map(|x| x.sentence()).collect::<Vec<_>>().join(" ");
        s.push(' ');
        s
    }
}

/// What a path's annotation is made from.
pub(crate) struct PathFacts<'a> {
    /// The smoothed shortest path (world XZ).
    pub path: &'a [[f64; 2]],
    /// Arc length along `path` of every reference point.
    pub ref_s: &'a [f64],
    /// Region name of every reference point.
    pub ref_regions: &'a [String],
    /// Allow-list furniture: (category, region name, centre XZ).
    pub furniture: &'a [(String, String, [f64; 2])],
}

#[derive(Debug, Clone, PartialEq)]
enum Step {
    Exit { region: String },
    Enter { region: String, turn: Option<&'static str> },
    Pass { object: String },
    Through { regions: Vec<String> },
    Stop { entering: Option<String>, object: Option<String>, region: String },
}

const EXIT: [&str; 3] = ["walk out of the {r}", "exit the {r}", "leave the {r}"];
const ENTER_TURN: [&str; 3] = ["turn {d} into the {r}", "turn {d} and enter the {r}", "go {d} into the {r}"];
const ENTER: [&str; 3] = ["walk into the {r}", "enter the {r}", "continue into the {r}"];
const PASS: [&str; 3] = ["go past the {o}", "walk past the {o}", "pass the {o}"];
const THROUGH: [&str; 3] = ["go through the {r}", "walk through the {r}", "cross the {r}"];
const STOP_OBJECT: [&str; 3] = ["stop near the {o}", "wait by the {o}", "stop next to the {o}"];
const STOP_REGION: [&str; 3] = ["stop in the {r}", "wait in the {r}", "stop inside the {r}"];
const ENTER_STOP_OBJECT: [&str; 3] =
    ["enter the {r} and stop near the {o}", "walk into the {r} and wait by the {o}", "go into the {r} and stop next to the {o}"];
const ENTER_STOP: [&str; 3] = ["enter the {r} and stop", "walk into the {r} and wait there", "go into the {r} and stop there"];

/// Every template, for the vocabulary.
const ALL_TEMPLATES: [&[&str; 3]; 9] =
    [&EXIT, &ENTER_TURN, &ENTER, &PASS, &THROUGH, &STOP_OBJECT, &STOP_REGION, &ENTER_STOP_OBJECT, &ENTER_STOP];

/// Heading change (radians, + = left) of the path around arc length `s`.
fn turn_at(path: &[[f64; 2]], s: f64) -> f64 {
    const ARM_M: f64 = 1.2;
    let (a, b, c) = (path::point_at(path, s - ARM_M), path::point_at(path, s), path::point_at(path, s + ARM_M));
    if path::dist2(a, b) < 0.3 || path::dist2(b, c) < 0.3 {
        return 0.0;
    }
    let before = pose::yaw_of_direction([b[0] - a[0], b[1] - a[1]]);
    let after = pose::yaw_of_direction([c[0] - b[0], c[1] - b[1]]);
    pose::wrap_angle(after - before)
}

fn turn_word(delta_rad: f64) -> Option<&'static str> {
    if delta_rad > 35f64.to_radians() {
        Some("left")
    } else if delta_rad < -35f64.to_radians() {
        Some("right")
    } else {
        None
    }
}

/// Furniture nearest to the path between arc lengths [s0, s1], within `reach_m`.
/// Items of category `unlike` are skipped, so a path never "passes" the kind of object it
/// stops at.
fn object_beside(facts: &PathFacts, s0: f64, s1: f64, reach_m: f64, unlike: Option<&str>) -> Option<String> {
    let samples: Vec<[f64; 2]> = (0..=20).map(|k| path::point_at(facts.path, s0 + (s1 - s0) * f64::from(k) / 20.0)).collect();
    facts
        .furniture
        .iter()
        .filter(|(cat, _, _)| Some(cat.as_str()) != unlike)
        .map(|(cat, _, c)| (samples.iter().map(|p| path::dist2(*p, *c)).fold(f64::INFINITY, f64::min), cat))
        .filter(|(d, _)| *d <= reach_m)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, cat)| cat.clone())
}

/// Furniture nearest to `p` within `reach_m`, preferring items of `region`.
fn object_near(facts: &PathFacts, p: [f64; 2], region: &str, reach_m: f64) -> Option<String> {
    let near = |same: bool| {
        facts
            .furniture
            .iter()
            .filter(|(_, r, _)| !same || r == region)
            .map(|(cat, _, c)| (path::dist2(p, *c), cat))
            .filter(|(d, _)| *d <= reach_m)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, cat)| cat.clone())
    };
    near(true).or_else(|| near(false))
}

/// Runs of equal region along the reference points: (region, first index).
fn region_runs(regions: &[String]) -> Vec<(String, usize)> {
    let mut runs: Vec<(String, usize)> = Vec::new();
    for (k, r) in regions.iter().enumerate() {
        if runs.last().is_none_or(|(last, _)| last != r) {
            runs.push((r.clone(), k));
        }
    }
    runs
}

/// The steps of a path with their point ranges (0-based, inclusive, consecutive ranges
/// sharing their boundary point, the last ending at the last point).
fn plan_steps(facts: &PathFacts) -> Vec<(Step, usize, usize)> {
    let n = facts.ref_regions.len();
    let last = n.saturating_sub(1);
    let runs = region_runs(facts.ref_regions);
    let goal = facts.path.last().copied().unwrap_or([0.0, 0.0]);
    let goal_region = facts.ref_regions.last().cloned().unwrap_or_default();
    let stop_object = object_near(facts, goal, &goal_region, 2.5);
    if runs.len() < 2 {
        // One region only (never for synthetic episodes, whose ends lie in different rooms).
        let mid = last / 2;
        let s = facts.ref_s;
        let pass = object_beside(facts, s[0], s[mid], 1.5, stop_object.as_deref())
            .map_or(Step::Through { regions: vec![goal_region.clone()] }, |object| Step::Pass { object });
        return vec![(pass, 0, mid), (Step::Stop { entering: None, object: stop_object, region: goal_region }, mid, last)];
    }
    let mut steps = vec![(Step::Exit { region: runs[0].0.clone() }, 0, runs[1].1)];
    let middle = &runs[1..runs.len() - 1];
    if middle.len() <= 2 {
        for (k, (region, start)) in middle.iter().enumerate() {
            let end = runs[k + 2].1;
            let turn = turn_word(turn_at(facts.path, facts.ref_s[*start]));
            let step = match (turn, object_beside(facts, facts.ref_s[*start], facts.ref_s[end], 1.2, stop_object.as_deref())) {
                (None, Some(object)) => Step::Pass { object },
                _ => Step::Enter { region: region.clone(), turn },
            };
            steps.push((step, *start, end));
        }
    } else {
        let regions = middle.iter().map(|(r, _)| r.clone()).collect();
        steps.push((Step::Through { regions }, middle[0].1, runs[runs.len() - 1].1));
    }
    let (goal_run, b) = runs[runs.len() - 1].clone();
    if steps.len() < 3 && last >= b + 2 {
        let mid = (b + last).div_ceil(2);
        let turn = turn_word(turn_at(facts.path, facts.ref_s[b]));
        steps.push((Step::Enter { region: goal_run.clone(), turn }, b, mid));
        steps.push((Step::Stop { entering: None, object: stop_object, region: goal_run }, mid, last));
    } else {
        steps.push((Step::Stop { entering: Some(goal_run.clone()), object: stop_object, region: goal_run }, b, last));
    }
    steps
}

fn fill(template: &str, region: &str, object: &str, turn: &str) -> Vec<String> {
    template
        .replace("{r}", palette::region_words(region))
        .replace("{o}", palette::object_words(object))
        .replace("{d}", turn)
        .split_whitespace()
        .map(str::to_lowercase)
        .collect()
}

/// The words of one step in phrasing `variant` (0..3; different variants differ).
fn words(step: &Step, variant: usize) -> Vec<String> {
    let pick = |t: &[&'static str; 3]| t[variant % 3];
    match step {
        Step::Exit { region } => fill(pick(&EXIT), region, "", ""),
        Step::Enter { region, turn: Some(d) } => fill(pick(&ENTER_TURN), region, "", d),
        Step::Enter { region, turn: None } => fill(pick(&ENTER), region, "", ""),
        Step::Pass { object } => fill(pick(&PASS), "", object, ""),
        Step::Through { regions } => {
            let mut w = fill(pick(&THROUGH), &regions[0], "", "");
            for r in &regions[1..] {
                w.extend(["and", "the"].map(String::from));
                w.extend(palette::region_words(r).split_whitespace().map(str::to_lowercase));
            }
            w
        }
        Step::Stop { entering: Some(r), object: Some(o), .. } => fill(pick(&ENTER_STOP_OBJECT), r, o, ""),
        Step::Stop { entering: Some(r), object: None, .. } => fill(pick(&ENTER_STOP), r, "", ""),
        Step::Stop { entering: None, object: Some(o), .. } => fill(pick(&STOP_OBJECT), "", o, ""),
        Step::Stop { entering: None, object: None, region } => fill(pick(&STOP_REGION), region, "", ""),
    }
}

/// The three phrasings of a path (same chunks, pairwise different texts) and which one is the
/// episode's own (random, so that consumers must match instruction texts, not positions).
pub(crate) fn annotate(facts: &PathFacts, rng: &mut KeyedRng) -> ([Instruction; 3], usize) {
    let steps = plan_steps(facts);
    let base = rng.below(3);
    let make =
        |k: usize| Instruction { subs: steps.iter().map(|(s, a, b)| Sub { tokens: words(s, base + k), start: *a, end: *b }).collect() };
    ([make(0), make(1), make(2)], rng.below(3))
}

/// The vocabulary: "<pad>" (0), "<unk>" (1), then every word instructions can use, sorted.
pub(crate) fn vocabulary() -> Vec<String> {
    let mut words: Vec<String> = Vec::new();
    let mut add = |s: &str| words.extend(s.split_whitespace().map(str::to_lowercase));
    for t in ALL_TEMPLATES.iter().flat_map(|t| t.iter()) {
        add(&t.replace("{r}", "").replace("{o}", "").replace("{d}", ""));
    }
    for r in palette::ROOM_NAMES.iter().chain(&palette::CONNECTOR_NAMES).chain(&[palette::STAIRS_REGION]) {
        add(palette::region_words(r));
    }
    for c in palette::ALLOWED_OBJECT_CATEGORIES {
        add(palette::object_words(c));
    }
    add("left right and the .");
    words.sort();
    words.dedup();
    let mut out = vec!["<pad>".to_string(), "<unk>".to_string()];
    out.extend(words);
    out
}

/// Token ids of an instruction text (words and full stops), padded with 0 to `len`.
pub(crate) fn token_ids(text: &str, vocab: &[String], len: usize) -> Vec<u32> {
    let mut ids: Vec<u32> = Vec::new();
    for word in text.split_whitespace() {
        let lower = word.to_lowercase();
        let (w, stop) = match lower.strip_suffix('.') {
            Some(w) => (w.to_string(), true),
            None => (lower, false),
        };
        for t in std::iter::once(w.as_str()).filter(|w| !w.is_empty()).chain(stop.then_some(".")) {
            ids.push(vocab.iter().position(|v| v == t).map_or(1, |p| p as u32));
        }
    }
    ids.resize(len.max(ids.len()), 0);
    ids
}

/// Python's `repr` of a str: single quotes unless the text has a single quote and no double
/// quote; backslash escapes for the quote, backslash and control characters.
pub(crate) fn py_repr_str(s: &str) -> String {
    let quote = if s.contains('\'') && !s.contains('"') { '"' } else { '\'' };
    let mut out = String::with_capacity(s.len() + 2);
    out.push(quote);
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c == quote => {
                out.push('\\');
                out.push(c);
            }
            c if (c as u32) < 0x20 || c as u32 == 0x7f => out.push_str(&format!("\\x{:02x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push(quote);
    out
}

/// Python's `str()` of a list (per instruction) of lists (per sub-instruction) of token lists.
pub(crate) fn py_repr_nested(instructions: &[Vec<Vec<String>>]) -> String {
    let list = |items: Vec<String>| format!("[{}]", items.join(", "));
    list(
        instructions
            .iter()
            .map(|subs| list(subs.iter().map(|toks| list(toks.iter().map(|t| py_repr_str(t)).collect())).collect()))
            .collect(),
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::rng::Purpose;

    #[test]
    fn python_repr_matches_pythons_rules_and_parses_back() {
        assert_eq!(py_repr_str("walk"), "'walk'");
        assert_eq!(py_repr_str("o'clock"), "\"o'clock\"");
        assert_eq!(py_repr_str("a'b\"c"), "'a\\'b\"c'");
        assert_eq!(py_repr_str("back\\slash\n"), "'back\\\\slash\\n'");
        let nested = vec![vec![vec!["exit".to_string(), "the".into()], vec!["o'clock".into()]], vec![vec!["a\\b".into()]]];
        let s = py_repr_nested(&nested);
        assert_eq!(s, "[[['exit', 'the'], [\"o'clock\"]], [['a\\\\b']]]");
        assert_eq!(cofls_bundle::pylit::parse_nested_strings(&s).unwrap(), nested);
    }

    #[test]
    fn chunks_follow_the_regions_along_the_path() {
        // A straight 10 m path: bedroom for 3 points, hallway for 2, kitchen for the last 2.
        let path = [[0.0, 0.0], [0.0, -10.0]];
        let ref_s: Vec<f64> = (0..7).map(|k| k as f64 * 10.0 / 6.0).collect();
        let regions: Vec<String> =
            ["bedroom", "bedroom", "bedroom", "hallway", "hallway", "kitchen", "kitchen"].iter().map(|s| s.to_string()).collect();
        let furniture = vec![("table".to_string(), "kitchen".to_string(), [0.5, -9.5])];
        let facts = PathFacts { path: &path, ref_s: &ref_s, ref_regions: &regions, furniture: &furniture };
        let mut rng = KeyedRng::new(1, 0, 0, Purpose::Language);
        let (instr, own) = annotate(&facts, &mut rng);
        assert!(own < 3);
        let subs = &instr[0].subs;
        assert_eq!((subs[0].start, subs[0].end), (0, 3));
        assert_eq!(subs[1].start, 3);
        assert_eq!(subs.last().unwrap().end, 6);
        for w in subs.windows(2) {
            assert_eq!(w[0].end, w[1].start);
        }
        assert!(subs[0].tokens.contains(&"bedroom".to_string()));
        assert!(subs.last().unwrap().tokens.contains(&"table".to_string()));
        assert_ne!(instr[0].text(), instr[1].text());
        assert_ne!(instr[1].text(), instr[2].text());
        assert!(instr[0].text().ends_with(". ") && instr[0].text().starts_with(char::is_uppercase));
        let vocab = vocabulary();
        let ids = token_ids(&instr[0].text(), &vocab, 200);
        assert_eq!(ids.len(), 200);
        assert!(ids.iter().take_while(|&&i| i != 0).all(|&i| i > 1), "every word is in the vocabulary");
    }
}

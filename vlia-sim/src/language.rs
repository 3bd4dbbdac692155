//! Instructions from templates. Robot data and evaluation use one phrasing; human
//! pre-training data uses several verbs and a second task (lifting).

use rand::{Rng, RngExt};

use crate::catalogue::ObjectKind;

/// What a demonstration does with the named object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Task {
    /// Grasp it and put it on the plate (the evaluated task).
    PlaceOnPlate,
    /// Grasp it and lift it (pre-training only).
    PickUp,
}

const PLACE_TEMPLATES: [&str; 3] = [
    "put the {} on the plate",
    "place the {} on the plate",
    "move the {} onto the plate",
];
const PICK_TEMPLATES: [&str; 3] = ["pick up the {}", "grab the {}", "lift the {}"];

/// The evaluated phrasing: "put the red cube on the plate".
pub fn canonical(task: Task, object: ObjectKind) -> String {
    let template = match task {
        Task::PlaceOnPlate => PLACE_TEMPLATES[0],
        Task::PickUp => PICK_TEMPLATES[0],
    };
    template.replace("{}", &object.name())
}

/// A randomly phrased instruction for human pre-training data.
pub fn varied<R: Rng + ?Sized>(task: Task, object: ObjectKind, rng: &mut R) -> String {
    let templates = match task {
        Task::PlaceOnPlate => &PLACE_TEMPLATES,
        Task::PickUp => &PICK_TEMPLATES,
    };
    templates[rng.random_range(0..templates.len())].replace("{}", &object.name())
}

/// Every word an instruction can contain, for word-level tokenizers.
pub fn vocabulary() -> Vec<String> {
    let mut words: Vec<String> = PLACE_TEMPLATES
        .iter()
        .chain(PICK_TEMPLATES.iter())
        .flat_map(|t| t.split_whitespace())
        .filter(|w| *w != "{}")
        .map(str::to_string)
        .collect();
    for kind in ObjectKind::all() {
        words.extend(kind.name().split_whitespace().map(str::to_string));
    }
    words.sort();
    words.dedup();
    words
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalogue::{Colour, Shape};

    #[test]
    fn canonical_phrasing_and_vocabulary_cover_every_instruction() {
        let kind = ObjectKind {
            shape: Shape::Cube,
            colour: Colour::Red,
        };
        assert_eq!(
            canonical(Task::PlaceOnPlate, kind),
            "put the red cube on the plate"
        );
        let vocab = vocabulary();
        for t in PLACE_TEMPLATES.iter().chain(PICK_TEMPLATES.iter()) {
            for w in t.replace("{}", &kind.name()).split_whitespace() {
                assert!(vocab.iter().any(|v| v == w), "{w}");
            }
        }
    }
}

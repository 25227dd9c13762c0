//! Which training clips belong together: the same performer, style or session.
//!
//! The learned layers are learned from models trained with one group held out and judged
//! on that group ([`super::held_out`], [`crate::rescore::choose`]). That only measures
//! what a new performer gets when a group is a performer (or a style): clips dealt into
//! groups at random put takes of the held-out performer on both sides, and the layers learn
//! to trust what holds for the performers they have seen. So a grouping is looked for
//! where none is given, and without one the layers are not learned at all.

/// Column names of a labels table read as the grouping when none is named, in this order
/// of preference (compared without case).
pub const GROUP_COLUMNS: &[&str] = &[
    "performer",
    "subject",
    "actor",
    "person",
    "participant",
    "player",
    "style",
    "session",
];

/// The first of `columns` that [`GROUP_COLUMNS`] names, other than `label_column`.
pub fn group_column<'a>(columns: &'a [String], label_column: &str) -> Option<&'a str> {
    GROUP_COLUMNS.iter().find_map(|want| {
        columns
            .iter()
            .map(|c| c.trim())
            .find(|c| c.eq_ignore_ascii_case(want) && *c != label_column)
    })
}

/// A grouping read from the clips' file names, and which field of them it is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NameGroups {
    /// The separator the names were split at.
    pub separator: char,
    /// The 0-based field of the split names.
    pub field: usize,
    /// Each clip's group: that field of its name.
    pub groups: Vec<String>,
}

/// Looks for a grouping in file names (`stems`, without folder or extension) such as
/// `anna_wave_01` or `dataset-2_walk_elderly_003`: a field, at the same place in every
/// name once split at `_` (else `-`, else a space), that is not the label, not a number
/// and not the same everywhere, whose every value names at least two clips of at least
/// two labels, with at least two values and at most half as many values as clips. Where
/// several fields qualify, the one with fewest values wins (a performer holds more takes
/// than a take number does). `None` where no field qualifies.
pub fn from_file_names(stems: &[String], labels: &[String]) -> Option<NameGroups> {
    let n = stems.len();
    if n < 4 || labels.len() != n {
        return None;
    }
    for separator in ['_', '-', ' '] {
        let split: Vec<Vec<&str>> = stems.iter().map(|s| s.split(separator).collect()).collect();
        let fields = split[0].len();
        if fields < 2 || split.iter().any(|f| f.len() != fields) {
            continue;
        }
        let mut best: Option<(usize, usize)> = None;
        for field in 0..fields {
            let values: Vec<&str> = split.iter().map(|f| f[field]).collect();
            if values.iter().zip(labels).any(|(v, l)| v == l)
                || values
                    .iter()
                    .all(|v| !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()))
            {
                continue;
            }
            let mut distinct: Vec<&str> = values.clone();
            distinct.sort_unstable();
            distinct.dedup();
            if distinct.len() < 2 || distinct.len() * 2 > n {
                continue;
            }
            let spans_labels = distinct.iter().all(|d| {
                let mut ls: Vec<&String> = values
                    .iter()
                    .zip(labels)
                    .filter(|(v, _)| *v == d)
                    .map(|(_, l)| l)
                    .collect();
                let clips = ls.len();
                ls.sort_unstable();
                ls.dedup();
                clips >= 2 && ls.len() >= 2
            });
            if spans_labels && best.is_none_or(|(_, k)| distinct.len() < k) {
                best = Some((field, distinct.len()));
            }
        }
        if let Some((field, _)) = best {
            return Some(NameGroups {
                separator,
                field,
                groups: split.iter().map(|f| f[field].to_string()).collect(),
            });
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn a_named_column_is_found_without_case_and_never_the_label() {
        let cols = s(&["file", "content", "Style", "take"]);
        assert_eq!(group_column(&cols, "content"), Some("Style"));
        let cols = s(&["file", "label", "style", "performer"]);
        assert_eq!(group_column(&cols, "label"), Some("performer"));
        assert_eq!(group_column(&s(&["file", "style"]), "style"), None);
        assert_eq!(group_column(&s(&["file", "label", "take"]), "label"), None);
    }

    #[test]
    fn the_performer_field_of_file_names_is_found_and_take_numbers_are_not() {
        let mut stems = Vec::new();
        let mut labels = Vec::new();
        for style in ["normal", "elderly", "active"] {
            for class in ["walk", "raise-up-left-hand"] {
                for take in ["001", "002"] {
                    stems.push(format!("dataset-2_{class}_{style}_{take}"));
                    labels.push(class.to_string());
                }
            }
        }
        let g = from_file_names(&stems, &labels).expect("a grouping");
        assert_eq!((g.separator, g.field), ('_', 2));
        assert_eq!(g.groups[0], "normal");
        assert_eq!(g.groups.last().unwrap(), "active");
        // Names that hold only the label and a take number give nothing.
        let bare: Vec<String> = labels
            .iter()
            .enumerate()
            .map(|(i, l)| format!("{l}_{i:03}"))
            .collect();
        assert_eq!(from_file_names(&bare, &labels), None);
        // Nor does a field that stays inside one label (a group must span classes).
        let one: Vec<String> = labels
            .iter()
            .enumerate()
            .map(|(i, l)| format!("{}_{l}", if l == "walk" { "x" } else { "y" }) + &i.to_string())
            .collect();
        assert_eq!(from_file_names(&one, &labels), None);
    }
}

//! What a scene uses that is not modelled, aggregated: one line per
//! feature with a count and the first few names ("specular-glossiness is not modelled:
//! 3 materials (Cloth, Seat, …)"), never one line per element.

use std::collections::BTreeMap;

/// How many names a line lists before "…".
const NAMES_SHOWN: usize = 3;

#[derive(Clone, Debug, Default)]
pub struct Warnings {
    /// feature → (unit, names in the order first seen, without repeats).
    features: BTreeMap<String, (&'static str, Vec<String>)>,
    /// One-off lines, in order.
    notes: Vec<String>,
}

impl Warnings {
    /// `name` (a `unit`: "material", "mesh", …) uses `feature`.
    pub fn add(&mut self, feature: impl Into<String>, unit: &'static str, name: &str) {
        let entry = self.features.entry(feature.into()).or_insert((unit, Vec::new()));
        if !entry.1.iter().any(|n| n == name) {
            entry.1.push(name.to_string());
        }
    }

    /// A line about the scene as a whole (said once).
    pub fn note(&mut self, line: impl Into<String>) {
        let line = line.into();
        if !self.notes.contains(&line) {
            self.notes.push(line);
        }
    }

    pub fn lines(&self) -> Vec<String> {
        let mut out = self.notes.clone();
        for (feature, (unit, names)) in &self.features {
            let n = names.len();
            let plural = if n == 1 { "" } else { "s" };
            let mut shown = names.iter().take(NAMES_SHOWN).cloned().collect::<Vec<_>>().join(", ");
            if n > NAMES_SHOWN {
                shown.push_str(", …");
            }
            out.push(format!("{feature}: {n} {unit}{plural} ({shown})"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_per_feature() {
        let mut w = Warnings::default();
        for name in ["Cloth", "Seat", "Cloth", "Rug", "Sofa"] {
            w.add("specular-glossiness is not modelled", "material", name);
        }
        w.add("vertex colour set 1 is not modelled", "mesh", "Tree");
        w.note("animations are not modelled: the scene is rendered at rest");
        w.note("animations are not modelled: the scene is rendered at rest");
        assert_eq!(
            w.lines(),
            vec![
                "animations are not modelled: the scene is rendered at rest".to_string(),
                "specular-glossiness is not modelled: 4 materials (Cloth, Seat, Rug, …)".to_string(),
                "vertex colour set 1 is not modelled: 1 mesh (Tree)".to_string(),
            ]
        );
    }
}

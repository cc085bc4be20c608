//! Which labeller, by the name the config and the command line use.

/// Which labeller follows the joints (`[processing.tracking] labeller` in
/// the beholder's config, `beholder replay --labeller`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabellerKind {
    /// Kalman prediction per joint and one assignment of all joints per
    /// frame.
    Predictive,
    /// The thesis's nearest neighbour with fixed limits (the reference).
    Nearest,
}

impl LabellerKind {
    /// Every labeller, by the name the config and the command line use.
    pub const ALL: [(LabellerKind, &'static str); 2] = [
        (LabellerKind::Predictive, "predictive"),
        (LabellerKind::Nearest, "nearest"),
    ];

    /// The name the config and the command line use.
    pub fn name(self) -> &'static str {
        LabellerKind::ALL
            .iter()
            .find(|(k, _)| *k == self)
            .map_or("predictive", |(_, n)| n)
    }
}

impl std::str::FromStr for LabellerKind {
    type Err = String;

    fn from_str(s: &str) -> Result<LabellerKind, String> {
        LabellerKind::ALL
            .iter()
            .find(|(_, n)| *n == s)
            .map(|(k, _)| *k)
            .ok_or_else(|| {
                let names: Vec<&str> = LabellerKind::ALL.iter().map(|(_, n)| *n).collect();
                format!("no labeller is called {s:?} (one of: {})", names.join(", "))
            })
    }
}

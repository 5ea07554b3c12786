//! The methods an evaluation report can be of, by the names the reports, the plan and the
//! claims use (`ours`, `oracle`, `single_demo_1`, `hand_designed_2`, ...). A method is named by
//! its variant in code, so that a misspelt method does not compile; reports keep the name.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// How the evaluated policy came about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// Trained with the paper's demonstration selection by mixture-KL correspondence.
    Ours,
    /// Ours with local controllers at the task's extra training placements too
    /// (`Split::ExtraTrain`): `ours_dense`, beyond the paper ([`Method::beyond_paper`]).
    OursDense,
    /// Ours with mirror-descent GPS in place of BADMM (`[algorithm] kind = "mdgps"`):
    /// `ours_mdgps`, beyond the paper ([`Method::beyond_paper`]); no claim of the paper is
    /// checked on it.
    OursMdgps,
    /// Trained with the hand-made controller-to-demonstration assignment.
    Oracle,
    /// Trained with one controller following demonstration N (1-based, as the paper numbers
    /// them): `single_demo_N`.
    SingleDemo(usize),
    /// The task's one hand-designed open-loop baseline (valve, bottle): `hand_designed`.
    HandDesigned,
    /// One of the task's several hand-designed baselines (abacus: 1 the index finger, 2 the
    /// middle finger): `hand_designed_N`.
    HandDesignedN(usize),
    /// Another of hand-sim's open-loop sequences, played by `eval --sequence`:
    /// `hand_designed_<sequence>`, holding the sequence's name (a
    /// [`hand_sim::scripted::Sequence::name`]). A method is named without its task, while a
    /// sequence is a task's (the valve's and the abacus's `middle` differ), so the method
    /// keeps the name, and the evaluation the [`hand_sim::scripted::Sequence`].
    Sequence(&'static str),
}

impl Method {
    /// The method's name in reports, plans and claims.
    pub fn name(self) -> String {
        match self {
            Method::Ours => "ours".into(),
            Method::OursDense => "ours_dense".into(),
            Method::OursMdgps => "ours_mdgps".into(),
            Method::Oracle => "oracle".into(),
            Method::SingleDemo(n) => format!("single_demo_{n}"),
            Method::HandDesigned => "hand_designed".into(),
            Method::HandDesignedN(n) => format!("hand_designed_{n}"),
            Method::Sequence(sequence) => format!("hand_designed_{sequence}"),
        }
    }

    /// Whether the method goes beyond the paper's experiments (its reports mark it so, and
    /// no claim is attached to it).
    pub fn beyond_paper(self) -> bool {
        self.extension().is_some()
    }

    /// What a method beyond the paper changes in the paper's method, for the reports
    /// ([`Method::beyond_paper`]); `None` for the paper's own methods and baselines.
    pub fn extension(self) -> Option<&'static str> {
        match self {
            Method::OursMdgps => Some("ours trained by mirror-descent GPS instead of BADMM"),
            Method::OursDense => Some("ours with controllers at the extra training placements too"),
            _ => None,
        }
    }

    /// The method of a name; an unknown name is an error listing the forms.
    pub fn from_name(name: &str) -> Result<Method, String> {
        let number = |rest: &str| rest.parse::<usize>().ok().filter(|&n| n >= 1);
        let method = match name {
            "ours" => Some(Method::Ours),
            "ours_dense" => Some(Method::OursDense),
            "ours_mdgps" => Some(Method::OursMdgps),
            "oracle" => Some(Method::Oracle),
            "hand_designed" => Some(Method::HandDesigned),
            _ => {
                if let Some(rest) = name.strip_prefix("single_demo_") {
                    number(rest).map(Method::SingleDemo)
                } else if let Some(rest) = name.strip_prefix("hand_designed_") {
                    number(rest).map(Method::HandDesignedN).or_else(|| {
                        hand_sim::scripted::Sequence::ALL
                            .iter()
                            .map(|s| s.name())
                            .find(|&s| s == rest)
                            .map(Method::Sequence)
                    })
                } else {
                    None
                }
            }
        };
        method.ok_or_else(|| {
            format!(
                "unknown method `{name}`, expected ours, ours_mdgps, ours_dense, oracle, \
                 single_demo_N, hand_designed, hand_designed_N or hand_designed_<sequence>"
            )
        })
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(name: &str) -> Result<Method, String> {
        Method::from_name(name)
    }
}

impl Serialize for Method {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.name())
    }
}

impl<'de> Deserialize<'de> for Method {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Method, D::Error> {
        let name = String::deserialize(deserializer)?;
        Method::from_name(&name).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused() {
        for method in [
            Method::Ours,
            Method::OursDense,
            Method::OursMdgps,
            Method::Oracle,
            Method::SingleDemo(2),
            Method::HandDesigned,
            Method::HandDesignedN(1),
            Method::Sequence("middle"),
        ] {
            assert_eq!(Method::from_name(&method.name()), Ok(method));
            let json = serde_json::to_string(&method).unwrap();
            assert_eq!(json, format!("\"{method}\""));
            assert_eq!(serde_json::from_str::<Method>(&json).unwrap(), method);
        }
        assert_eq!(Method::SingleDemo(1).name(), "single_demo_1");
        for bad in [
            "our",
            "single_demo_0",
            "single_demo_x",
            "hand_designed_twist",
            "",
        ] {
            let err = Method::from_name(bad).unwrap_err();
            assert!(err.contains(&format!("`{bad}`")), "{err}");
        }
    }
}

//! Choices that the command line, run folders and results.json name by a fixed word (methods,
//! scenarios): one trait, and one macro that gives such a type its parsing, printing and serde
//! conversions by that word.

use crate::EvalError;

pub trait Named: Copy + 'static {
    /// Every choice, in the order suites run and report them.
    const ALL: &'static [Self];
    /// The command-line option that takes these names (for the error on an unknown one).
    const OPTION: &'static str;
    /// What one choice is called, in that error.
    const WHAT: &'static str;
    fn name(self) -> &'static str;
}

/// The choice called `s`, or an error that lists the known names.
pub fn parse<T: Named>(s: &str) -> Result<T, EvalError> {
    T::ALL
        .iter()
        .copied()
        .find(|x| x.name() == s)
        .ok_or_else(|| EvalError::Unknown {
            option: T::OPTION,
            what: T::WHAT,
            given: s.to_string(),
            known: T::ALL
                .iter()
                .map(|x| x.name())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// [`Named`] for a type with an inherent `ALL` array and `name()`, taken by the command-line
/// option `$option`, and its `Display`, `FromStr` and by-name serde conversions
/// (`into = "&'static str"`, `try_from = "String"`).
macro_rules! by_name {
    ($t:ty, option = $option:literal, what = $what:literal) => {
        impl $crate::named::Named for $t {
            const ALL: &'static [$t] = &<$t>::ALL;
            const OPTION: &'static str = $option;
            const WHAT: &'static str = $what;

            fn name(self) -> &'static str {
                <$t>::name(self)
            }
        }

        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::named::Named::name(*self))
            }
        }

        impl From<$t> for &'static str {
            fn from(x: $t) -> &'static str {
                $crate::named::Named::name(x)
            }
        }

        impl TryFrom<String> for $t {
            type Error = $crate::EvalError;

            fn try_from(s: String) -> Result<$t, $crate::EvalError> {
                $crate::named::parse(&s)
            }
        }

        impl std::str::FromStr for $t {
            type Err = $crate::EvalError;

            fn from_str(s: &str) -> Result<$t, $crate::EvalError> {
                $crate::named::parse(s)
            }
        }
    };
}
pub(crate) use by_name;

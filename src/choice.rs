//! Enums of named choices (`--form auto|kernel|primal`, `--basis …`): one
//! list of variant ⇔ name gives their `FromStr`, whose error names the field
//! and every accepted name, and their `Display`.

/// "a, b or c".
pub(crate) fn one_of(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => one.to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// `FromStr` and `Display` for `$ty` from its variants' names; a name not
/// in the list is an error naming `$field`.
macro_rules! named_choices {
    ($ty:ident, $field:literal, { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl std::str::FromStr for $ty {
            type Err = crate::error::Error;
            fn from_str(s: &str) -> crate::error::Result<Self> {
                match s {
                    $($name => Ok($ty::$variant),)+
                    other => Err(crate::error::Error::param($field, format!("'{other}': expected {}", crate::choice::one_of(&[$($name),+])))),
                }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(match self {
                    $($ty::$variant => $name,)+
                })
            }
        }
    };
}
pub(crate) use named_choices;

#[cfg(test)]
mod tests {
    #[test]
    fn one_of_lists_with_or() {
        assert_eq!(super::one_of(&["auto", "kernel", "primal"]), "auto, kernel or primal");
        assert_eq!(super::one_of(&["kernel", "explicit"]), "kernel or explicit");
    }
}

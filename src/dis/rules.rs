//! Which DIS entity types become which of our agent classes: the
//! `--dis-map` rules. A simulation names what an entity is with a
//! seven-field entity type (kind, domain, country, category,
//! subcategory, specific, extra: `3:1:225:1:…` is a US land
//! lifeform); we need a class (and a variant) with a motion graph.
//!
//! A rule is `KIND:DOMAIN:COUNTRY:CATEGORY[:SUB[:SPECIFIC[:EXTRA]]]=CLASS[:VARIANT]`.
//! `*` matches any value, and fields left off the end match anything, so
//! `3:1:225:*` and `3:1:225` are both every US land lifeform. Rules are
//! tried in the order given; the first that matches wins.

use std::fmt;
use std::str::FromStr;

/// A DIS entity type's seven fields, as numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct EntityType {
    pub kind: u8,
    pub domain: u8,
    pub country: u16,
    pub category: u8,
    pub subcategory: u8,
    pub specific: u8,
    pub extra: u8,
}

impl EntityType {
    fn fields(self) -> [u16; 7] {
        [
            self.kind.into(),
            self.domain.into(),
            self.country,
            self.category.into(),
            self.subcategory.into(),
            self.specific.into(),
            self.extra.into(),
        ]
    }
}

impl fmt::Display for EntityType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [a, b, c, d, e, g, h] = self.fields();
        write!(f, "{a}:{b}:{c}:{d}:{e}:{g}:{h}")
    }
}

impl FromStr for EntityType {
    type Err = RuleError;

    /// All seven fields, or fewer (the rest 0), as numbers.
    fn from_str(s: &str) -> Result<Self, RuleError> {
        let pattern: TypePattern = s.parse()?;
        if s.split(':').any(|f| f.trim() == "*") {
            let why = "a wildcard, not a number";
            return Err(RuleError::Field { text: s.into(), field: "a field", why });
        }
        let v = |i: usize| pattern.fields[i].unwrap_or(0);
        let byte = |i: usize| v(i) as u8; // fits: checked when parsed
        Ok(Self {
            kind: byte(0),
            domain: byte(1),
            country: v(2),
            category: byte(3),
            subcategory: byte(4),
            specific: byte(5),
            extra: byte(6),
        })
    }
}

/// A rule or an entity type that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RuleError {
    #[error("{text:?}: give KIND:DOMAIN:COUNTRY:CATEGORY[:…]=CLASS[:VARIANT]")]
    Shape { text: String },
    #[error("{text:?}: {field} is {why}")]
    Field { text: String, field: &'static str, why: &'static str },
}

const FIELDS: [(&str, u16); 7] = [
    ("kind", 255),
    ("domain", 255),
    ("country", u16::MAX),
    ("category", 255),
    ("subcategory", 255),
    ("specific", 255),
    ("extra", 255),
];

/// The type part of a rule: each field a value or `None` for any, and
/// how many fields it was written with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TypePattern {
    fields: [Option<u16>; 7],
    written: usize,
}

impl TypePattern {
    #[must_use]
    pub fn matches(&self, t: EntityType) -> bool {
        self.fields.iter().zip(t.fields()).all(|(p, v)| p.is_none_or(|p| p == v))
    }
}

impl FromStr for TypePattern {
    type Err = RuleError;

    fn from_str(s: &str) -> Result<Self, RuleError> {
        let parts: Vec<&str> = s.split(':').map(str::trim).collect();
        if parts.is_empty() || parts.len() > 7 || parts.iter().any(|p| p.is_empty()) {
            return Err(RuleError::Shape { text: s.into() });
        }
        let mut fields = [None; 7];
        for (i, part) in parts.iter().enumerate() {
            let (field, max) = FIELDS[i];
            if *part == "*" {
                continue;
            }
            let value: u32 = part.parse().map_err(|_| RuleError::Field {
                text: s.into(),
                field,
                why: "not a number or *",
            })?;
            let Some(value) = u16::try_from(value).ok().filter(|v| *v <= max) else {
                return Err(RuleError::Field { text: s.into(), field, why: "out of range" });
            };
            fields[i] = Some(value);
        }
        Ok(Self { fields, written: parts.len() })
    }
}

impl fmt::Display for TypePattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.fields[..self.written].iter().enumerate() {
            if i > 0 {
                f.write_str(":")?;
            }
            match v {
                Some(v) => write!(f, "{v}")?,
                None => f.write_str("*")?,
            }
        }
        Ok(())
    }
}

/// The class (and variant, empty for the class's own graph) an entity
/// acts as.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Actor {
    pub class: String,
    pub variant: String,
}

/// One `--dis-map` rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rule {
    pub pattern: TypePattern,
    pub actor: Actor,
}

impl FromStr for Rule {
    type Err = RuleError;

    fn from_str(s: &str) -> Result<Self, RuleError> {
        let Some((pattern, target)) = s.split_once('=') else {
            return Err(RuleError::Shape { text: s.into() });
        };
        let pattern = pattern.parse().map_err(|e| match e {
            RuleError::Shape { .. } => RuleError::Shape { text: s.into() },
            RuleError::Field { field, why, .. } => RuleError::Field { text: s.into(), field, why },
        })?;
        let (class, variant) = target.trim().split_once(':').unwrap_or((target.trim(), ""));
        let name_ok = |n: &str| n.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
        if class.is_empty() || !name_ok(class) {
            return Err(RuleError::Field {
                text: s.into(),
                field: "CLASS",
                why: "not a class name",
            });
        }
        if !name_ok(variant) {
            let why = "not a variant name";
            return Err(RuleError::Field { text: s.into(), field: "VARIANT", why });
        }
        Ok(Self { pattern, actor: Actor { class: class.into(), variant: variant.into() } })
    }
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.pattern, self.actor.class)?;
        if !self.actor.variant.is_empty() {
            write!(f, ":{}", self.actor.variant)?;
        }
        Ok(())
    }
}

/// The rules in order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Rules(pub Vec<Rule>);

impl Rules {
    /// The first rule's actor that `t` matches.
    ///
    /// # Complexity
    /// O(rules): a handful, tried per PDU.
    #[must_use]
    pub fn classify(&self, t: EntityType) -> Option<&Actor> {
        self.0.iter().find(|r| r.pattern.matches(t)).map(|r| &r.actor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> EntityType {
        s.parse().unwrap()
    }

    #[test]
    fn wildcards_and_missing_fields_match_anything() {
        let rules = Rules(vec![
            "3:1:225:1:2=soldier:wounded".parse().unwrap(),
            "3:1:225:*=soldier".parse().unwrap(),
            "3:*:*:*:*:*:7=forward".parse().unwrap(),
            "3=sneaker".parse().unwrap(),
        ]);
        let class = |s: &str| rules.classify(t(s)).map(|a| (a.class.as_str(), a.variant.as_str()));
        assert_eq!(class("3:1:225:1:2:0:0"), Some(("soldier", "wounded")), "first match wins");
        assert_eq!(class("3:1:225:1:1:0:0"), Some(("soldier", "")));
        assert_eq!(class("3:1:225:9:9:9:9"), Some(("soldier", "")));
        assert_eq!(class("3:2:222:0:0:0:7"), Some(("forward", "")));
        assert_eq!(class("3:2:222:0:0:0:0"), Some(("sneaker", "")));
        assert_eq!(class("1:1:225:1:0:0:0"), None, "a tank is no one");
    }

    #[test]
    fn rules_print_as_written() {
        for text in ["3:1:225:*=soldier", "3:1:225:1:*:4=soldier:wounded", "*:*=x"] {
            assert_eq!(text.parse::<Rule>().unwrap().to_string(), text);
        }
        assert_eq!(t("3:1:225").to_string(), "3:1:225:0:0:0:0");
    }

    #[test]
    fn bad_rules_say_what_is_wrong() {
        let err = |s: &str| s.parse::<Rule>().unwrap_err().to_string();
        assert!(err("3:1:225").contains("KIND:DOMAIN"), "no class");
        assert!(err("3:1:225:256=x").contains("category is out of range"));
        assert!(err("3:1:70000=x").contains("country is out of range"));
        assert!(err("3:x=x").contains("domain is not a number"));
        assert!(err("1:2:3:4:5:6:7:8=x").contains("KIND:DOMAIN"), "eight fields");
        assert!(err("3::1=x").contains("KIND:DOMAIN"), "an empty field");
        assert!(err("3=").contains("CLASS"));
        assert!(err("3=a b").contains("CLASS"));
        assert!("3:*".parse::<EntityType>().is_err(), "a type is numbers");
    }
}

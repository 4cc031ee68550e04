//! Strict JSON: a document in which an object repeats a key is refused, not
//! read as its last value. `{"kp":-0.5,"kp":0.9}` is ambiguous — two readers
//! of the same bytes may disagree on what was asked — so every JSON payload
//! that reaches a server is parsed here first.
//!
//! The parser is serde_json's; only the object visitor differs: it builds the
//! same [`Value`] but stops at the first repeated key and names it.

use std::cell::RefCell;
use std::fmt;

use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Number, Value};

/// Why a document was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StrictError {
    /// Not JSON (serde_json's message without its position, and the position).
    Syntax {
        /// What serde_json said, without " at line L column C".
        message: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
    },
    /// An object names this key twice; the position is where the parser stood
    /// when it saw the second one.
    DuplicateKey {
        /// The repeated key.
        key: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
    },
}

impl fmt::Display for StrictError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Syntax { message, line, column } => write!(f, "not valid JSON at line {line}, column {column}: {message}"),
            Self::DuplicateKey { key, line, column } => {
                write!(f, "the key '{key}' appears twice in one object (line {line}, column {column}); give each field once")
            }
        }
    }
}

/// serde_json appends " at line L column C"; the position is reported apart.
pub fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

/// Parses `text` as JSON, refusing any object with a repeated key.
pub fn parse(text: &str) -> Result<Value, StrictError> {
    let duplicate = RefCell::new(None);
    let mut de = serde_json::Deserializer::from_str(text);
    let result = StrictValue { duplicate: &duplicate }.deserialize(&mut de).and_then(|v| de.end().map(|()| v));
    match result {
        Ok(v) => Ok(v),
        Err(e) => match duplicate.into_inner() {
            Some(key) => Err(StrictError::DuplicateKey { key, line: e.line(), column: e.column() }),
            None => Err(StrictError::Syntax { message: strip_position(&e.to_string()), line: e.line(), column: e.column() }),
        },
    }
}

/// A [`Value`] seed that records the first repeated key it meets.
#[derive(Clone, Copy)]
struct StrictValue<'a> {
    duplicate: &'a RefCell<Option<String>>,
}

impl<'de> DeserializeSeed<'de> for StrictValue<'_> {
    type Value = Value;
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for StrictValue<'_> {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::Number(v.into()))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::Number(v.into()))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Number::from_f64(v).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_string()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        while let Some(v) = seq.next_element_seed(self)? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                *self.duplicate.borrow_mut() = Some(key.clone());
                return Err(serde::de::Error::custom(format_args!("duplicate key '{key}'")));
            }
            let value = map.next_value_seed(self)?;
            out.insert(key, value);
        }
        Ok(Value::Object(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_keys_are_refused_at_any_depth() {
        assert!(matches!(parse(r#"{"schema":1,"kp":-0.5,"kp":0.9}"#), Err(StrictError::DuplicateKey { key, .. }) if key == "kp"));
        assert!(matches!(parse(r#"{"points":[{"t_s":0,"t_s":1}]}"#), Err(StrictError::DuplicateKey { key, .. }) if key == "t_s"));
        // the same key in two objects is fine
        assert!(parse(r#"[{"a":1},{"a":2}]"#).is_ok());
    }

    #[test]
    fn values_equal_serde_json_s() {
        for text in [r#"{"a":[1,2.5,-3,"x",null,true,{"b":{}}],"c":1e300}"#, "[]", "\"s\"", "18446744073709551615", "-1"] {
            assert_eq!(parse(text).unwrap(), serde_json::from_str::<Value>(text).unwrap(), "{text}");
        }
    }

    #[test]
    fn syntax_errors_keep_their_position() {
        let e = parse("{\n  \"a\": nope}").unwrap_err();
        assert!(matches!(e, StrictError::Syntax { line: 2, .. }), "{e:?}");
        assert!(matches!(parse("{} x"), Err(StrictError::Syntax { .. })));
        assert!(matches!(parse(""), Err(StrictError::Syntax { .. })));
    }
}

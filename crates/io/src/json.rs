//! JSON that refuses non-finite numbers. serde_json writes NaN and ±inf as `null`, which a reader
//! cannot tell from "absent" (`surface_area_mm2: null` for an overflowed area, `mspd_px: null`
//! for a truth behind the camera). [`json!`](crate::json) marks such a number where it
//! converts it ([`leaf`]), and [`to_string_pretty`] / [`to_string`] / [`ensure_finite`] refuse a
//! document holding one, naming the field.

use serde::Serialize;
use serde::ser;
use serde_json::Value;

/// What [`leaf`] puts where a value held a non-finite number: a string no number or text of this
/// tool's reports is, which [`ensure_finite`] finds.
const NON_FINITE_MARK: &str = "\u{0}incusreg-io: not a finite number\u{0}";

/// A document held a NaN or an infinity at `field` (a JSON path such as `frames[0].cam_t_m2c[2]`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the output's {field} is not a finite number")]
pub struct NonFinite {
    pub field: String,
}

/// `value` as a JSON value, or the mark of a non-finite number when any number in it is one (the
/// conversion of [`json!`](crate::json)).
pub fn leaf<T: Serialize + ?Sized>(value: &T) -> Value {
    if value.serialize(FiniteCheck).is_err() {
        return Value::String(NON_FINITE_MARK.into());
    }
    serde_json::to_value(value).unwrap_or(Value::Null)
}

/// Errors, naming the first field, when `doc` holds a value [`leaf`] marked non-finite.
pub fn ensure_finite(doc: &Value) -> Result<(), NonFinite> {
    fn walk(v: &Value, path: &mut String) -> Result<(), NonFinite> {
        match v {
            Value::String(s) if s == NON_FINITE_MARK => Err(NonFinite {
                field: if path.is_empty() {
                    "value".into()
                } else {
                    path.clone()
                },
            }),
            Value::Array(items) => items.iter().enumerate().try_for_each(|(i, x)| {
                let len = path.len();
                path.push_str(&format!("[{i}]"));
                walk(x, path)?;
                path.truncate(len);
                Ok(())
            }),
            Value::Object(fields) => fields.iter().try_for_each(|(k, x)| {
                let len = path.len();
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
                walk(x, path)?;
                path.truncate(len);
                Ok(())
            }),
            _ => Ok(()),
        }
    }
    walk(doc, &mut String::new())
}

/// The document as indented text, or the field that holds a non-finite number.
pub fn to_string_pretty(doc: &Value) -> Result<String, NonFinite> {
    ensure_finite(doc)?;
    Ok(serde_json::to_string_pretty(doc).expect("a JSON value serialises"))
}

/// The document as compact text, or the field that holds a non-finite number.
pub fn to_string(doc: &Value) -> Result<String, NonFinite> {
    ensure_finite(doc)?;
    Ok(serde_json::to_string(doc).expect("a JSON value serialises"))
}

/// A serializer that writes nothing and fails at the first non-finite float.
#[derive(Clone, Copy)]
struct FiniteCheck;

#[derive(Debug)]
struct Found;

impl std::fmt::Display for Found {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a non-finite number")
    }
}

impl std::error::Error for Found {}

impl ser::Error for Found {
    fn custom<T: std::fmt::Display>(_: T) -> Self {
        Found
    }
}

type R = Result<(), Found>;

impl ser::Serializer for FiniteCheck {
    type Ok = ();
    type Error = Found;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = Self;
    type SerializeMap = Self;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    fn serialize_f64(self, v: f64) -> R {
        if v.is_finite() { Ok(()) } else { Err(Found) }
    }
    fn serialize_f32(self, v: f32) -> R {
        self.serialize_f64(v.into())
    }
    fn serialize_bool(self, _: bool) -> R {
        Ok(())
    }
    fn serialize_i8(self, _: i8) -> R {
        Ok(())
    }
    fn serialize_i16(self, _: i16) -> R {
        Ok(())
    }
    fn serialize_i32(self, _: i32) -> R {
        Ok(())
    }
    fn serialize_i64(self, _: i64) -> R {
        Ok(())
    }
    fn serialize_i128(self, _: i128) -> R {
        Ok(())
    }
    fn serialize_u8(self, _: u8) -> R {
        Ok(())
    }
    fn serialize_u16(self, _: u16) -> R {
        Ok(())
    }
    fn serialize_u32(self, _: u32) -> R {
        Ok(())
    }
    fn serialize_u64(self, _: u64) -> R {
        Ok(())
    }
    fn serialize_u128(self, _: u128) -> R {
        Ok(())
    }
    fn serialize_char(self, _: char) -> R {
        Ok(())
    }
    fn serialize_str(self, _: &str) -> R {
        Ok(())
    }
    fn serialize_bytes(self, _: &[u8]) -> R {
        Ok(())
    }
    fn serialize_none(self) -> R {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> R {
        v.serialize(self)
    }
    fn serialize_unit(self) -> R {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> R {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> R {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _: &'static str, v: &T) -> R {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        v: &T,
    ) -> R {
        v.serialize(self)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_tuple(self, _: usize) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Found> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Found> {
        Ok(self)
    }
}

macro_rules! compound {
    ($($trait:ident :: $method:ident),*) => {$(
        impl ser::$trait for FiniteCheck {
            type Ok = ();
            type Error = Found;
            fn $method<T: Serialize + ?Sized>(&mut self, v: &T) -> R {
                v.serialize(*self)
            }
            fn end(self) -> R {
                Ok(())
            }
        }
    )*};
}
compound!(
    SerializeSeq::serialize_element,
    SerializeTuple::serialize_element,
    SerializeTupleStruct::serialize_field,
    SerializeTupleVariant::serialize_field
);

impl ser::SerializeMap for FiniteCheck {
    type Ok = ();
    type Error = Found;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, _: &T) -> R {
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> R {
        v.serialize(*self)
    }
    fn end(self) -> R {
        Ok(())
    }
}

impl ser::SerializeStruct for FiniteCheck {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, _: &'static str, v: &T) -> R {
        v.serialize(*self)
    }
    fn end(self) -> R {
        Ok(())
    }
}

impl ser::SerializeStructVariant for FiniteCheck {
    type Ok = ();
    type Error = Found;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, _: &'static str, v: &T) -> R {
        v.serialize(*self)
    }
    fn end(self) -> R {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::json;

    #[test]
    fn finite_documents_are_written_as_serde_json_writes_them() {
        let area: f64 = 12.5;
        let none: Option<f64> = None;
        let doc = json!({"area": area, "t": [1.0, 2.0, 3.0], "missing": none, "n": 3, "s": "x"});
        assert_eq!(
            to_string(&doc).unwrap(),
            serde_json::to_string(
                &serde_json::json!({"area": 12.5, "t": [1.0, 2.0, 3.0], "missing": null, "n": 3, "s": "x"})
            )
            .unwrap()
        );
    }

    #[test]
    fn a_non_finite_number_is_refused_by_its_field() {
        let t = [0.0, 0.0, f64::NAN];
        let doc = json!({"frames": [{"found": true, "cam_t_m2c": t}]});
        assert_eq!(
            to_string_pretty(&doc).unwrap_err().to_string(),
            "the output's frames[0].cam_t_m2c is not a finite number"
        );
        let area = f64::INFINITY;
        let doc = json!({"surface_area_mm2": area});
        assert_eq!(ensure_finite(&doc).unwrap_err().field, "surface_area_mm2");
        // Through Option and f32 as well.
        assert!(ensure_finite(&json!({"x": Some(f32::NEG_INFINITY)})).is_err());
        assert!(ensure_finite(&json!([1.0, f64::NAN])).is_err());
    }
}

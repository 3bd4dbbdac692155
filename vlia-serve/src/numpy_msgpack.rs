//! numpy arrays inside msgpack, as openpi-client's `msgpack_numpy` writes them: a map
//! {`__ndarray__`: true, `data`: raw bytes, `dtype`: numpy dtype string (`<f4`, `|u1`),
//! `shape`: [..]} with byte-string keys; scalars as {`__npgeneric__`: true, `data`,
//! `dtype`}. `rmpv` reads and writes the msgpack itself; only this extension's layout is
//! written here, because no crate implements it.

use rmpv::Value;

/// A numpy array as it travels: dtype string, shape, raw little-endian bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    pub dtype: String,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

/// The value under `name` in a msgpack map whose keys are strings or byte strings.
pub fn get<'a>(map: &'a [(Value, Value)], name: &str) -> Option<&'a Value> {
    map.iter()
        .find(|(k, _)| key_name(k) == Some(name))
        .map(|(_, v)| v)
}

/// A map key as text (string or byte-string keys).
pub fn key_name(key: &Value) -> Option<&str> {
    match key {
        Value::String(s) => s.as_str(),
        Value::Binary(b) => std::str::from_utf8(b).ok(),
        _ => None,
    }
}

/// A text value (string or bytes, as Python may send either).
pub fn as_text(value: &Value) -> Option<&str> {
    match value {
        Value::String(s) => s.as_str(),
        Value::Binary(b) => std::str::from_utf8(b).ok(),
        _ => None,
    }
}

fn bytes_key(name: &str) -> Value {
    Value::Binary(name.as_bytes().to_vec())
}

impl NdArray {
    /// The array in `value`, `Ok(None)` when `value` is not an ndarray map, an error when
    /// it claims to be one and is malformed.
    pub fn from_value(value: &Value) -> Result<Option<NdArray>, String> {
        let Value::Map(map) = value else {
            return Ok(None);
        };
        if get(map, "__ndarray__").is_none() {
            return Ok(None);
        }
        let dtype = get(map, "dtype")
            .and_then(as_text)
            .ok_or("an ndarray without a `dtype` string")?
            .to_string();
        let shape = match get(map, "shape") {
            Some(Value::Array(dims)) => dims
                .iter()
                .map(|d| d.as_u64().map(|d| d as usize))
                .collect::<Option<Vec<_>>>()
                .ok_or("an ndarray whose `shape` is not a list of non-negative integers")?,
            _ => return Err("an ndarray without a `shape` list".into()),
        };
        let data = match get(map, "data") {
            Some(Value::Binary(b)) => b.clone(),
            _ => return Err("an ndarray without `data` bytes".into()),
        };
        let array = NdArray { dtype, shape, data };
        // In checked arithmetic: a shape whose byte count wraps around could otherwise
        // match a few bytes of data.
        let expected = array
            .shape
            .iter()
            .try_fold(array.item_size()?, |bytes, &d| bytes.checked_mul(d));
        if expected != Some(array.data.len()) {
            return Err(format!(
                "an ndarray of dtype {} and shape {:?} needs {} bytes, got {}",
                array.dtype,
                array.shape,
                expected.map_or("more than 2^64".to_string(), |b| b.to_string()),
                array.data.len()
            ));
        }
        Ok(Some(array))
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn item_size(&self) -> Result<usize, String> {
        Ok(match self.dtype.as_str() {
            "|u1" | "|i1" | "|b1" => 1,
            "<u2" | "<i2" | "<f2" => 2,
            "<u4" | "<i4" | "<f4" => 4,
            "<u8" | "<i8" | "<f8" => 8,
            other => {
                return Err(format!(
                    "unsupported dtype `{other}` (little-endian numeric dtypes only)"
                ));
            }
        })
    }

    /// The bytes of a `uint8` array.
    pub fn as_u8(&self) -> Result<&[u8], String> {
        if self.dtype == "|u1" {
            Ok(&self.data)
        } else {
            Err(format!("dtype `{}`, expected uint8 (`|u1`)", self.dtype))
        }
    }

    /// The values of a float or integer array as f32 (f64 and integers are converted).
    pub fn to_f32(&self) -> Result<Vec<f32>, String> {
        fn each<const N: usize>(data: &[u8], f: impl Fn([u8; N]) -> f32) -> Vec<f32> {
            data.chunks_exact(N)
                .map(|c| f(c.try_into().expect("chunks of N")))
                .collect()
        }
        Ok(match self.dtype.as_str() {
            "<f4" => each(&self.data, f32::from_le_bytes),
            "<f8" => each(&self.data, |b| f64::from_le_bytes(b) as f32),
            "<i4" => each(&self.data, |b| i32::from_le_bytes(b) as f32),
            "<i8" => each(&self.data, |b| i64::from_le_bytes(b) as f32),
            "|u1" => self.data.iter().map(|&b| f32::from(b)).collect(),
            other => {
                return Err(format!(
                    "dtype `{other}`, expected a float or integer array (`<f4`, `<f8`, `<i4`, `<i8`)"
                ));
            }
        })
    }

    /// A float32 array.
    pub fn from_f32(shape: Vec<usize>, values: &[f32]) -> NdArray {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        NdArray {
            dtype: "<f4".into(),
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// An int32 array.
    pub fn from_i32(shape: Vec<usize>, values: &[i32]) -> NdArray {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        NdArray {
            dtype: "<i4".into(),
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// A uint8 array.
    pub fn from_u8(shape: Vec<usize>, values: Vec<u8>) -> NdArray {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        NdArray {
            dtype: "|u1".into(),
            shape,
            data: values,
        }
    }

    /// The msgpack map `msgpack_numpy.unpackb` turns back into this array.
    pub fn to_value(&self) -> Value {
        Value::Map(vec![
            (bytes_key("__ndarray__"), Value::Boolean(true)),
            (bytes_key("data"), Value::Binary(self.data.clone())),
            (bytes_key("dtype"), Value::from(self.dtype.as_str())),
            (
                bytes_key("shape"),
                Value::Array(self.shape.iter().map(|&d| Value::from(d as u64)).collect()),
            ),
        ])
    }
}

/// A number: a msgpack float or integer, or a numpy scalar (`__npgeneric__`).
pub fn as_number(value: &Value) -> Option<f64> {
    match value {
        Value::F32(v) => Some(f64::from(*v)),
        Value::F64(v) => Some(*v),
        Value::Integer(i) => i.as_f64(),
        Value::Map(map) if get(map, "__npgeneric__").is_some() => {
            get(map, "data").and_then(as_number)
        }
        _ => None,
    }
}

/// Encodes a value as one msgpack frame.
pub fn encode(value: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    rmpv::encode::write_value(&mut out, value).expect("writing to a Vec cannot fail");
    out
}

/// Decodes one msgpack frame; trailing bytes are an error.
pub fn decode(frame: &[u8]) -> Result<Value, String> {
    let mut reader = frame;
    let value = rmpv::decode::read_value(&mut reader)
        .map_err(|e| format!("the frame is not valid msgpack: {e}"))?;
    if !reader.is_empty() {
        return Err(format!(
            "the frame has {} bytes after its msgpack value",
            reader.len()
        ));
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_and_wrong_sizes_are_refused() {
        let a = NdArray::from_f32(vec![2, 2], &[1.0, -2.5, 3.0, 4.25]);
        let frame = encode(&a.to_value());
        let back = NdArray::from_value(&decode(&frame).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!(back, a);
        assert_eq!(back.to_f32().unwrap(), vec![1.0, -2.5, 3.0, 4.25]);

        let mut short = a.to_value();
        if let Value::Map(m) = &mut short {
            m[1].1 = Value::Binary(vec![0; 12]);
        }
        let err = NdArray::from_value(&short).unwrap_err();
        assert!(err.contains("needs 16 bytes, got 12"), "{err}");
        assert_eq!(NdArray::from_value(&Value::from(3)).unwrap(), None);
    }

    /// `[2^62 + 14]` float32 values need 2^64 + 56 bytes, which wraps to 56 = 14 floats in
    /// unchecked arithmetic: refused, not read as a 14-value state.
    #[test]
    fn a_shape_whose_byte_count_wraps_is_refused() {
        let mut array = NdArray::from_f32(vec![14], &[0.5; 14]).to_value();
        if let Value::Map(m) = &mut array {
            m[3].1 = Value::Array(vec![Value::from((1u64 << 62) + 14)]);
        }
        let err = NdArray::from_value(&array).unwrap_err();
        assert!(err.contains("more than 2^64"), "{err}");
    }

    #[test]
    fn truncated_or_padded_frames_are_refused() {
        let frame = encode(&Value::from("prompt"));
        assert!(decode(&frame[..frame.len() - 2]).is_err());
        let mut padded = frame.clone();
        padded.push(0);
        assert!(decode(&padded).unwrap_err().contains("1 bytes after"));
    }
}

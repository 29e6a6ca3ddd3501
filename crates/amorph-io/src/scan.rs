//! A syntax pass over encoded CBOR that keeps only the top-level map's keys and where
//! each value lies, so that a file is checked (syntax, UTF-8, nesting, trailing bytes)
//! and its header read without building the whole file as a `ciborium::Value` tree,
//! which takes about seven times the memory of the numbers it holds (a million disks'
//! checkpoint: hundreds of MB).

use std::ops::Range;

use ciborium_ll::{Decoder, Header};

/// Nesting deeper than this is refused, as ciborium's own decoder refuses it.
const NESTING_LIMIT: usize = 256;

/// One entry of the top-level map: its key when that is a text string, and the byte
/// ranges of the key and of the value.
#[derive(Debug)]
pub(crate) struct Entry {
    pub(crate) key: Option<String>,
    pub(crate) key_bytes: Range<usize>,
    pub(crate) value: Range<usize>,
}

type Dec<'a> = Decoder<&'a [u8]>;
type LlError = ciborium_ll::Error<std::io::Error>;

/// What is wrong with bytes that are not one well-formed CBOR item, in the words of
/// [`crate::IoError::Corrupt`]'s detail.
fn detail(e: LlError) -> String {
    match e {
        ciborium_ll::Error::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            "the data ends in the middle of a value: truncated".to_string()
        }
        ciborium_ll::Error::Io(io) => io.to_string(),
        ciborium_ll::Error::Syntax(off) => format!("invalid CBOR syntax at byte {off}"),
    }
}

/// Check that `bytes` hold exactly one well-formed CBOR item (text strings valid UTF-8,
/// nesting within ciborium's limit, nothing after it). When the item is a map, return
/// its entries in order; otherwise `None`. The error is a detail for
/// [`crate::IoError::Corrupt`].
pub(crate) fn top_level(bytes: &[u8]) -> Result<Option<Vec<Entry>>, String> {
    let mut dec: Dec<'_> = Decoder::from(bytes);
    let head = dec.pull().map_err(detail)?;
    let entries = match head {
        Header::Map(len) => {
            let mut entries = Vec::new();
            let mut left = len;
            while left != Some(0) {
                let start = dec.offset();
                let h = dec.pull().map_err(detail)?;
                if len.is_none() && matches!(h, Header::Break) {
                    break;
                }
                let key = match h {
                    Header::Text(Some(n)) if n <= 1 << 16 => {
                        let mut buf = vec![0u8; n];
                        Some(text(&mut dec, n, &mut buf).map_err(detail)?)
                    }
                    h => {
                        dec.push(h);
                        skip(&mut dec, 1).map_err(|e| e.unwrap_or_else(nesting))?;
                        None
                    }
                };
                let key_bytes = start..dec.offset();
                let v0 = dec.offset();
                skip(&mut dec, 1).map_err(|e| e.unwrap_or_else(nesting))?;
                entries.push(Entry {
                    key,
                    key_bytes,
                    value: v0..dec.offset(),
                });
                left = left.map(|l| l - 1);
            }
            Some(entries)
        }
        h => {
            dec.push(h);
            skip(&mut dec, 0).map_err(|e| e.unwrap_or_else(nesting))?;
            None
        }
    };
    let end = dec.offset();
    if end != bytes.len() {
        return Err(format!(
            "{} unexpected bytes after the end of the data",
            bytes.len() - end
        ));
    }
    Ok(entries)
}

fn nesting() -> String {
    "nesting too deep".to_string()
}

/// A definite text string of `n` bytes (its head just pulled), read through `buf` (of
/// length `n`).
fn text(dec: &mut Dec<'_>, n: usize, buf: &mut [u8]) -> Result<String, LlError> {
    let mut out = String::new();
    let mut segments = dec.text(Some(n));
    while let Some(mut segment) = segments.pull()? {
        while let Some(chunk) = segment.pull(buf)? {
            out.push_str(chunk);
        }
    }
    Ok(out)
}

/// Skip one item at nesting `depth`. `Err(None)` is nesting beyond the limit.
fn skip(dec: &mut Dec<'_>, depth: usize) -> Result<(), Option<String>> {
    if depth > NESTING_LIMIT {
        return Err(None);
    }
    let ll = |e: LlError| Some(detail(e));
    let off = dec.offset();
    match dec.pull().map_err(ll)? {
        Header::Positive(_) | Header::Negative(_) | Header::Float(_) => {}
        // false, true, null, undefined: the simple values ciborium knows
        Header::Simple(20..=23) => {}
        Header::Simple(_) => {
            return Err(Some(format!("an unknown simple value at byte {off}")));
        }
        Header::Break => return Err(Some(format!("invalid CBOR syntax at byte {off}"))),
        Header::Tag(_) => skip(dec, depth + 1)?,
        Header::Bytes(len) => {
            let mut buf = [0u8; 4096];
            let mut segments = dec.bytes(len);
            while let Some(mut segment) = segments.pull().map_err(ll)? {
                while segment.pull(&mut buf).map_err(ll)?.is_some() {}
            }
        }
        Header::Text(len) => {
            // the text parser checks UTF-8 across chunk boundaries
            let mut buf = [0u8; 4096];
            let mut segments = dec.text(len);
            while let Some(mut segment) = segments.pull().map_err(ll)? {
                while segment.pull(&mut buf).map_err(ll)?.is_some() {}
            }
        }
        Header::Array(len) => items(dec, len, 1, depth)?,
        Header::Map(len) => items(dec, len, 2, depth)?,
    }
    Ok(())
}

/// The `len` entries (of `per` items each) of an array or map, or up to its break.
fn items(
    dec: &mut Dec<'_>,
    len: Option<usize>,
    per: usize,
    depth: usize,
) -> Result<(), Option<String>> {
    match len {
        Some(n) => {
            for _ in 0..n {
                for _ in 0..per {
                    skip(dec, depth + 1)?;
                }
            }
        }
        None => loop {
            let h = dec.pull().map_err(|e| Some(detail(e)))?;
            if matches!(h, Header::Break) {
                break;
            }
            dec.push(h);
            for _ in 0..per {
                skip(dec, depth + 1)?;
            }
        },
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ciborium::Value;
    use proptest::prelude::*;

    /// What ciborium's `Value` decoder, the pass this one replaces, says of `bytes`:
    /// one item and nothing after it, or not.
    fn value_decoder_accepts(bytes: &[u8]) -> bool {
        let mut rest = bytes;
        ciborium::from_reader::<Value, _>(&mut rest).is_ok() && rest.is_empty()
    }

    fn sample() -> Vec<u8> {
        let v = Value::Map(vec![
            (Value::Text("magic".into()), Value::Text("amorph-é".into())),
            (
                Value::Text("format_version".into()),
                Value::Integer(3.into()),
            ),
            (
                Value::Text("pos".into()),
                Value::Array(vec![
                    Value::Array(vec![Value::Float(1.5), Value::Float(-1e-300)]),
                    Value::Array(vec![Value::Float(f64::NAN), Value::Float(2.0)]),
                ]),
            ),
            (Value::Integer(7.into()), Value::Bytes(vec![1, 2, 3])),
            (Value::Text("none".into()), Value::Null),
            (
                Value::Text("tag".into()),
                Value::Tag(1, Box::new(Value::Bool(true))),
            ),
            (
                Value::Text("big".into()),
                Value::Tag(2, Box::new(Value::Bytes(vec![1, 0, 0, 0, 0, 0, 0, 0, 0]))),
            ),
            (
                Value::Text("u".into()),
                Value::Array(vec![Value::Bool(false)]),
            ),
        ]);
        let mut b = Vec::new();
        ciborium::into_writer(&v, &mut b).unwrap();
        b
    }

    #[test]
    fn entries_and_their_byte_ranges() {
        let b = sample();
        let e = top_level(&b).unwrap().unwrap();
        let keys: Vec<_> = e.iter().map(|e| e.key.clone()).collect();
        assert_eq!(
            keys,
            [
                Some("magic".into()),
                Some("format_version".into()),
                Some("pos".into()),
                None,
                Some("none".into()),
                Some("tag".into()),
                Some("big".into()),
                Some("u".into())
            ]
        );
        // each range decodes alone to the entry's key and value
        let v: Value = ciborium::from_reader(&b[e[1].value.clone()]).unwrap();
        assert_eq!(v, Value::Integer(3.into()));
        let k: Value = ciborium::from_reader(&b[e[3].key_bytes.clone()]).unwrap();
        assert_eq!(k, Value::Integer(7.into()));
        assert_eq!(e.last().unwrap().value.end, b.len());
        for w in e.windows(2) {
            assert_eq!(w[0].value.end, w[1].key_bytes.start);
        }
        // not a map: checked, no entries
        let mut a = Vec::new();
        ciborium::into_writer(&vec![1.0, 2.0], &mut a).unwrap();
        assert!(top_level(&a).unwrap().is_none());
    }

    #[test]
    fn refuses_what_the_value_decoder_refuses() {
        let b = sample();
        assert!(top_level(&b).is_ok());
        for n in 0..b.len() {
            assert!(top_level(&b[..n]).is_err(), "truncated to {n}");
        }
        let mut long = b.clone();
        long.push(0);
        assert_eq!(
            top_level(&long).unwrap_err(),
            "1 unexpected bytes after the end of the data"
        );
        // invalid UTF-8 inside a nested text string
        let mut bad = Vec::new();
        ciborium::into_writer(
            &Value::Map(vec![(
                Value::Text("k".into()),
                Value::Array(vec![Value::Text("ab".into())]),
            )]),
            &mut bad,
        )
        .unwrap();
        let at = bad.len() - 1;
        bad[at] = 0xff;
        assert!(!value_decoder_accepts(&bad));
        assert!(top_level(&bad).is_err());
        // nesting beyond the limit
        let mut deep = vec![0x81u8; 300];
        deep.push(0x00);
        assert!(!value_decoder_accepts(&deep));
        assert_eq!(top_level(&deep).unwrap_err(), "nesting too deep");
        // a break outside an indefinite item
        assert!(top_level(&[0xa1, 0x61, b'k', 0xff]).is_err());
        // indefinite items are accepted
        let indef = [0xbf, 0x61, b'k', 0x9f, 0x01, 0xff, 0xff];
        assert!(value_decoder_accepts(&indef));
        assert_eq!(top_level(&indef).unwrap().unwrap().len(), 1);
    }

    proptest! {
        /// One byte of a well-formed file changed: the pass and ciborium's decoder agree on
        /// whether what is left is one well-formed item (a file the tree decoder took
        /// is taken, and the other way round).
        #[test]
        fn agrees_with_the_value_decoder_on_damaged_bytes(
            at in 0usize..1000, byte in any::<u8>(), cut in 0usize..1000
        ) {
            let mut b = sample();
            let at = at % b.len();
            b[at] = byte;
            let b = &b[..b.len() - cut % 3];
            prop_assert_eq!(top_level(b).is_ok(), value_decoder_accepts(b), "{:02x?}", b);
        }
    }
}

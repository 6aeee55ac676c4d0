//! formlog_msgs in CDR, written and read by the message catalogue's walks
//! ([`formlog_schemas::catalogue`]): a `std_msgs/Header`, then every field of the formlog
//! message in declaration order, as `interfaces.rs` declares them (a test holds the two to
//! the same fields). Plain CDR: each primitive aligned to its size from the start of the
//! body (after the 4-byte encapsulation header), a string as a `uint32` byte count with its
//! NUL then the bytes and the NUL, a `T[]` or `T[<=1]` as a `uint32` count then the
//! elements, a `T[N]` as the elements alone; an enumeration is a `uint8` (its variant's
//! position), a robot id a `uint32`. The bytes are those `cdr-encoding` writes for the same
//! layout (the standard types still go through it: msgs.rs).

use super::msgs::{Header, Time};
use formlog_schemas::catalogue::{Catalogued, Reader as CatalogueReader, Value, Visitor};
use formlog_schemas::Message;

/// The encapsulation header of a little-endian plain CDR payload (`CDR_LE`), which ROS 2
/// puts before every message.
pub(crate) const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Appends a formlog_msgs message to `out` (after its encapsulation header): `header`, then
/// `m`'s fields.
pub(crate) fn write_formlog(
    out: &mut Vec<u8>,
    header: &Header,
    m: &Message,
) -> Result<(), cdr_encoding::Error> {
    let mut w = Writer { out, base: 0, overlong: None };
    w.base = w.out.len();
    w.i32(header.stamp.sec);
    w.u32(header.stamp.nanosec);
    w.str(header.frame_id);
    m.accept(&mut w);
    match w.overlong {
        None => Ok(()),
        Some(n) => Err(cdr_encoding::Error::Message(format!(
            "a sequence of {n} elements, more than CDR's uint32 count holds"
        ))),
    }
}

/// Reads a formlog_msgs message of type `M` from a whole CDR payload (its encapsulation
/// header first, little- or big-endian): its header's stamp and the message.
pub(crate) fn read_formlog<M: Catalogued>(payload: &[u8]) -> Result<(Time, M), DecodeError> {
    let big_endian = match payload.get(..4) {
        Some([0x00, 0x01, _, _]) => false,
        Some([0x00, 0x00, _, _]) => true,
        _ => return Err(DecodeError::Encapsulation),
    };
    let mut r = Reader { bytes: &payload[4..], pos: 0, big_endian };
    let stamp = Time { sec: r.get::<4>().map(i32_from(big_endian))?, nanosec: r.u32()? };
    let _frame_id = r.string()?;
    Ok((stamp, M::read_fields(&mut r)?))
}

fn i32_from(big_endian: bool) -> impl Fn([u8; 4]) -> i32 {
    move |b| if big_endian { i32::from_be_bytes(b) } else { i32::from_le_bytes(b) }
}

/// A CDR payload that does not hold the message it is read as.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The first four bytes are not plain CDR's encapsulation header.
    #[error("not plain CDR: the payload does not start with 00 00 or 00 01")]
    Encapsulation,
    /// The payload ends before the message does.
    #[error("the payload ends at byte {at}, inside the message")]
    Short {
        /// Where the message's body ends, bytes after the encapsulation header.
        at: usize,
    },
    /// A value is out of range for its field (a bool of 2, a robot id of 0, a string that is
    /// not UTF-8, an enumeration's unknown value).
    #[error("{0}")]
    Invalid(String),
    /// The kind is published as a standard ROS 2 type that holds only part of it.
    #[error("{0} is published as a standard ROS 2 type that does not hold all of its fields")]
    Partial(formlog_schemas::MessageKind),
}

/// Appends CDR to a buffer; alignment counts from `base`, the start of the body.
struct Writer<'a> {
    out: &'a mut Vec<u8>,
    base: usize,
    /// The length of a sequence too long for its count, if one was met.
    overlong: Option<usize>,
}

impl Writer<'_> {
    fn put<const N: usize>(&mut self, bytes: [u8; N]) {
        let misaligned = (self.out.len() - self.base) % N;
        if misaligned != 0 {
            self.out.resize(self.out.len() + N - misaligned, 0);
        }
        self.out.extend_from_slice(&bytes);
    }
    fn count(&mut self, len: usize) {
        let n = u32::try_from(len).unwrap_or_else(|_| {
            self.overlong.get_or_insert(len);
            u32::MAX
        });
        self.put(n.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }
}

impl Visitor for Writer<'_> {
    fn option<T: Value>(&mut self, value: Option<&T>) {
        self.count(usize::from(value.is_some()));
        if let Some(v) = value {
            v.accept(self);
        }
    }
    fn seq<T: Value>(&mut self, items: &[T]) {
        self.count(items.len());
        items.iter().for_each(|v| v.accept(self));
    }
    fn array<T: Value>(&mut self, items: &[T]) {
        items.iter().for_each(|v| v.accept(self));
    }
    fn bool(&mut self, v: bool) {
        self.out.push(u8::from(v));
    }
    fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }
    fn i64(&mut self, v: i64) {
        self.put(v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        self.count(s.len() + 1);
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }
    fn variant(&mut self, index: u8) {
        self.out.push(index);
    }
}

/// Reads CDR from a message's body; alignment counts from its start.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    big_endian: bool,
}

impl Reader<'_> {
    /// The next `N` bytes, aligned to `N`.
    fn get<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let start = self.pos.next_multiple_of(N);
        let bytes = self.bytes.get(start..start + N).ok_or(DecodeError::Short { at: self.bytes.len() })?;
        self.pos = start + N;
        Ok(bytes.try_into().expect("N bytes"))
    }
    fn byte(&mut self) -> Result<u8, DecodeError> {
        Ok(self.get::<1>()?[0])
    }
    fn count(&mut self) -> Result<usize, DecodeError> {
        Ok(self.u32()? as usize)
    }
}

/// A number of `N` bytes in the payload's byte order.
macro_rules! number {
    ($($name:ident: $t:ty),*) => {$(
        fn $name(&mut self) -> Result<$t, DecodeError> {
            let b = self.get()?;
            Ok(if self.big_endian { <$t>::from_be_bytes(b) } else { <$t>::from_le_bytes(b) })
        }
    )*};
}

impl CatalogueReader for Reader<'_> {
    type Error = DecodeError;
    fn invalid(&mut self, what: String) -> DecodeError {
        DecodeError::Invalid(what)
    }
    fn option<T: Value>(&mut self) -> Result<Option<T>, DecodeError> {
        match self.count()? {
            0 => Ok(None),
            1 => T::read(self).map(Some),
            n => Err(DecodeError::Invalid(format!("an optional value of {n} elements (at most 1)"))),
        }
    }
    fn seq<T: Value>(&mut self) -> Result<Vec<T>, DecodeError> {
        let n = self.count()?;
        // Not preallocated: a corrupt count runs out of bytes, not of memory.
        (0..n).map(|_| T::read(self)).collect()
    }
    fn bool(&mut self) -> Result<bool, DecodeError> {
        match self.byte()? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(DecodeError::Invalid(format!("a bool of {b} (0 or 1)"))),
        }
    }
    number!(u32: u32, u64: u64, i64: i64, f64: f64);
    fn string(&mut self) -> Result<String, DecodeError> {
        let n = self.count()?;
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len() && n > 0);
        let end = end.ok_or(DecodeError::Short { at: self.bytes.len() })?;
        let text = &self.bytes[self.pos..end - 1];
        self.pos = end;
        String::from_utf8(text.to_vec())
            .map_err(|_| DecodeError::Invalid("a string that is not UTF-8".into()))
    }
    fn variant(&mut self) -> Result<u8, DecodeError> {
        self.byte()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_schemas::{InputKind, Message, RejectedInput};

    fn rejected(reason: &str) -> RejectedInput {
        RejectedInput { at_ns: 5, kind: InputKind::Tick, reason: reason.into(), implausible: true }
    }

    /// `RejectedInput { at_ns: 5, kind: tick, reason: "x", implausible }` stamped 1 s 2 ns,
    /// laid out by hand.
    const RX_BODY: [u8; 35] = [
        1, 0, 0, 0, // header.stamp.sec
        2, 0, 0, 0, // header.stamp.nanosec
        1, 0, 0, 0, 0, // header.frame_id: "" (its count holds the NUL)
        0, 0, 0, // to 16, the alignment of a uint64
        5, 0, 0, 0, 0, 0, 0, 0, // at_ns
        1, // kind: tick is the second variant
        0, 0, 0, // to 28
        2, 0, 0, 0, b'x', 0, // reason
        1, // implausible
    ];

    #[test]
    fn a_formlog_message_is_laid_out_as_cdr_aligns_it() {
        let header = Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "" };
        let mut out = CDR_LE.to_vec();
        write_formlog(&mut out, &header, &Message::RejectedInput(rejected("x"))).unwrap();
        assert_eq!(out[..4], CDR_LE);
        assert_eq!(out[4..], RX_BODY);
        let (stamp, back) = read_formlog::<RejectedInput>(&out).unwrap();
        assert_eq!((stamp, back), (header.stamp, rejected("x")));
    }

    #[test]
    fn a_big_endian_payload_reads_too() {
        let mut be = vec![0x00, 0x00, 0x00, 0x00];
        be.extend([0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 1, 0, 0, 0, 0]);
        be.extend([0, 0, 0, 0, 0, 0, 0, 5, 1, 0, 0, 0, 0, 0, 0, 2, b'x', 0, 1]);
        let (stamp, back) = read_formlog::<RejectedInput>(&be).unwrap();
        assert_eq!((stamp, back), (Time { sec: 1, nanosec: 2 }, rejected("x")));
    }

    #[test]
    fn a_payload_that_does_not_hold_the_message_is_refused_saying_why() {
        let whole: Vec<u8> = CDR_LE.iter().chain(&RX_BODY).copied().collect();
        let cut = &whole[..whole.len() - 1];
        assert_eq!(read_formlog::<RejectedInput>(cut), Err(DecodeError::Short { at: 34 }));
        let mut bad_bool = whole.clone();
        *bad_bool.last_mut().unwrap() = 2;
        let err = read_formlog::<RejectedInput>(&bad_bool).unwrap_err();
        assert_eq!(err.to_string(), "a bool of 2 (0 or 1)");
        let mut bad_kind = whole.clone();
        bad_kind[4 + 24] = 3;
        let err = read_formlog::<RejectedInput>(&bad_kind).unwrap_err();
        assert_eq!(err.to_string(), "InputKind has no variant 3");
        let mut xcdr2 = whole;
        xcdr2[1] = 0x07;
        assert_eq!(read_formlog::<RejectedInput>(&xcdr2), Err(DecodeError::Encapsulation));
    }
}

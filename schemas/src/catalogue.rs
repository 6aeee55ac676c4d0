//! The message catalogue: every message type of the log contract declares its fields once,
//! inside `catalogue!` (structs) or `catalogue_enums!` (enumerations), and each consumer
//! that goes field by field is generated from that declaration: the run guard's walk over
//! the floats, the ROS 2 CDR encoding and decoding, and the shapes a test compares with
//! the ROS 2 definitions. serde and schemars derive the JSON and the JSON Schemas from the
//! same declaration.
//!
//! A consumer is a [`Visitor`] (it is handed every field's value, in declaration order) or a
//! [`Reader`] (it is asked for every field's value, in the same order, to build one). The
//! walks are generic, so each compiles to the few instructions a walk written by hand takes.

use crate::RobotId;

/// A type whose values are visited and read as [`Visitor`] and [`Reader`] see them: every
/// field type of a message.
pub trait Value: Sized {
    /// Hands the value to `v`: a primitive to its method, a message field by field.
    fn accept<V: Visitor + ?Sized>(&self, v: &mut V);
    /// Reads a value of this type from `r`.
    fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error>;
    /// What the type holds, for comparing consumers that are written by hand (the ROS 2
    /// `.msg` definitions) with the catalogue.
    fn shape() -> Shape;
}

/// A message type declared in [`catalogue!`]: a struct of named [`Value`] fields.
pub trait Catalogued: Value {
    /// The type's name (`TriggerDecision`).
    const NAME: &'static str;
    /// Hands every field to `v` with its name, in declaration order.
    fn visit_fields<V: Visitor + ?Sized>(&self, v: &mut V);
    /// Reads every field from `r`, in declaration order.
    fn read_fields<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error>;
    /// The fields' names and shapes, in declaration order.
    fn fields() -> Vec<FieldShape>;
}

/// What a field type holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Shape {
    /// `bool`.
    Bool,
    /// `u32` (a [`RobotId`] too).
    U32,
    /// `u64`.
    U64,
    /// `i64`.
    I64,
    /// `f64`.
    F64,
    /// `String`.
    Str,
    /// An enumeration without data, by its variants' Rust names in declaration order; a
    /// value travels as its variant's position.
    Enum(&'static [&'static str]),
    /// `Option<T>`.
    Option(Box<Shape>),
    /// `Vec<T>`.
    Seq(Box<Shape>),
    /// `[T; N]`.
    Array(Box<Shape>, usize),
    /// A [`Catalogued`] message, by name, with its fields.
    Message(&'static str, Vec<FieldShape>),
}

/// One field of a message: its name and shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldShape {
    /// The field's name.
    pub name: &'static str,
    /// What it holds.
    pub shape: Shape,
}

/// Is handed the values of a message. Every method has a default: a primitive is ignored,
/// a compound value is walked into, so a visitor overrides only what it looks at.
pub trait Visitor {
    /// A field of a message, before its value.
    fn field<T: Value>(&mut self, _name: &'static str, value: &T) {
        value.accept(self)
    }
    /// A nested message (and the message itself, when walked through [`Value::accept`]).
    fn message<M: Catalogued>(&mut self, m: &M) {
        m.visit_fields(self)
    }
    /// An optional value.
    fn option<T: Value>(&mut self, value: Option<&T>) {
        if let Some(v) = value {
            v.accept(self)
        }
    }
    /// A sequence of any length.
    fn seq<T: Value>(&mut self, items: &[T]) {
        items.iter().for_each(|v| v.accept(self))
    }
    /// A fixed-size array; by default, as a sequence.
    fn array<T: Value>(&mut self, items: &[T]) {
        self.seq(items)
    }
    /// A `bool`.
    fn bool(&mut self, _: bool) {}
    /// A `u32`.
    fn u32(&mut self, _: u32) {}
    /// A `u64`.
    fn u64(&mut self, _: u64) {}
    /// An `i64`.
    fn i64(&mut self, _: i64) {}
    /// An `f64`.
    fn f64(&mut self, _: f64) {}
    /// A string.
    fn str(&mut self, _: &str) {}
    /// An enumeration's value, as its variant's position.
    fn variant(&mut self, _: u8) {}
}

/// Is asked for the values of a message, to build one.
pub trait Reader {
    /// Why a value cannot be read.
    type Error;
    /// A value read whole but out of range for its type (what `what` says).
    fn invalid(&mut self, what: String) -> Self::Error;
    /// A field of a message, by name.
    fn field<T: Value>(&mut self, _name: &'static str) -> Result<T, Self::Error> {
        T::read(self)
    }
    /// An optional value.
    fn option<T: Value>(&mut self) -> Result<Option<T>, Self::Error>;
    /// A sequence of any length.
    fn seq<T: Value>(&mut self) -> Result<Vec<T>, Self::Error>;
    /// A fixed-size array of `n` values.
    fn array<T: Value>(&mut self, n: usize) -> Result<Vec<T>, Self::Error> {
        (0..n).map(|_| T::read(self)).collect()
    }
    /// A `bool`.
    fn bool(&mut self) -> Result<bool, Self::Error>;
    /// A `u32`.
    fn u32(&mut self) -> Result<u32, Self::Error>;
    /// A `u64`.
    fn u64(&mut self) -> Result<u64, Self::Error>;
    /// An `i64`.
    fn i64(&mut self) -> Result<i64, Self::Error>;
    /// An `f64`.
    fn f64(&mut self) -> Result<f64, Self::Error>;
    /// A string.
    fn string(&mut self) -> Result<String, Self::Error>;
    /// An enumeration's variant position.
    fn variant(&mut self) -> Result<u8, Self::Error>;
}

macro_rules! primitive {
    ($($t:ty => $visit:ident, $read:ident, $shape:ident;)*) => {$(
        impl Value for $t {
            fn accept<V: Visitor + ?Sized>(&self, v: &mut V) {
                v.$visit(*self)
            }
            fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
                r.$read()
            }
            fn shape() -> Shape {
                Shape::$shape
            }
        }
    )*};
}
primitive! {
    bool => bool, bool, Bool;
    u32 => u32, u32, U32;
    u64 => u64, u64, U64;
    i64 => i64, i64, I64;
    f64 => f64, f64, F64;
}

impl Value for String {
    fn accept<V: Visitor + ?Sized>(&self, v: &mut V) {
        v.str(self)
    }
    fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
        r.string()
    }
    fn shape() -> Shape {
        Shape::Str
    }
}

impl Value for RobotId {
    fn accept<V: Visitor + ?Sized>(&self, v: &mut V) {
        v.u32(self.get())
    }
    fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
        let id = r.u32()?;
        RobotId::try_from(id).map_err(|e| r.invalid(format!("robot id {id}: {e}")))
    }
    fn shape() -> Shape {
        Shape::U32
    }
}

impl<T: Value> Value for Option<T> {
    fn accept<V: Visitor + ?Sized>(&self, v: &mut V) {
        v.option(self.as_ref())
    }
    fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
        r.option()
    }
    fn shape() -> Shape {
        Shape::Option(Box::new(T::shape()))
    }
}

impl<T: Value> Value for Vec<T> {
    fn accept<V: Visitor + ?Sized>(&self, v: &mut V) {
        v.seq(self)
    }
    fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
        r.seq()
    }
    fn shape() -> Shape {
        Shape::Seq(Box::new(T::shape()))
    }
}

impl<T: Value, const N: usize> Value for [T; N] {
    fn accept<V: Visitor + ?Sized>(&self, v: &mut V) {
        v.array(self)
    }
    fn read<R: Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
        let items = r.array::<T>(N)?;
        let n = items.len();
        items.try_into().map_err(|_| r.invalid(format!("an array of {n} values, not {N}")))
    }
    fn shape() -> Shape {
        Shape::Array(Box::new(T::shape()), N)
    }
}

/// Declares message structs of the catalogue: each is written out as declared (attributes,
/// documentation and derives included) and implements [`Catalogued`] and [`Value`] from its
/// list of fields. Every field is `pub`.
macro_rules! catalogue {
    ($(
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty ),* $(,)?
        }
    )*) => {$(
        $(#[$meta])*
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl $crate::catalogue::Catalogued for $name {
            const NAME: &'static str = stringify!($name);
            fn visit_fields<V: $crate::catalogue::Visitor + ?Sized>(&self, v: &mut V) {
                $( v.field(stringify!($field), &self.$field); )*
            }
            fn read_fields<R: $crate::catalogue::Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
                Ok($name { $( $field: r.field(stringify!($field))?, )* })
            }
            fn fields() -> Vec<$crate::catalogue::FieldShape> {
                vec![$( $crate::catalogue::FieldShape {
                    name: stringify!($field),
                    shape: <$ty as $crate::catalogue::Value>::shape(),
                } ),*]
            }
        }

        impl $crate::catalogue::Value for $name {
            fn accept<V: $crate::catalogue::Visitor + ?Sized>(&self, v: &mut V) {
                v.message(self)
            }
            fn read<R: $crate::catalogue::Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
                <$name as $crate::catalogue::Catalogued>::read_fields(r)
            }
            fn shape() -> $crate::catalogue::Shape {
                $crate::catalogue::Shape::Message(
                    stringify!($name),
                    <$name as $crate::catalogue::Catalogued>::fields(),
                )
            }
        }
    )*};
}

/// Declares enumerations without data of the catalogue: each is written out as declared
/// and implements [`Value`], a value travelling as its variant's position (from 0, in
/// declaration order). Each must derive `Clone` and `Copy`.
macro_rules! catalogue_enums {
    ($(
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident ),* $(,)?
        }
    )*) => {$(
        $(#[$meta])*
        pub enum $name {
            $( $(#[$vmeta])* $variant, )*
        }

        impl $crate::catalogue::Value for $name {
            fn accept<V: $crate::catalogue::Visitor + ?Sized>(&self, v: &mut V) {
                v.variant(*self as u8)
            }
            fn read<R: $crate::catalogue::Reader + ?Sized>(r: &mut R) -> Result<Self, R::Error> {
                const ALL: &[$name] = &[$( $name::$variant ),*];
                let i = r.variant()?;
                ALL.get(usize::from(i))
                    .copied()
                    .ok_or_else(|| r.invalid(format!("{} has no variant {i}", stringify!($name))))
            }
            fn shape() -> $crate::catalogue::Shape {
                $crate::catalogue::Shape::Enum(&[$( stringify!($variant) ),*])
            }
        }
    )*};
}

//! Field types that are safe to read from shared memory written by another process.
//!
//! A Rust `enum` or `bool` read from bytes another (possibly faulty) process wrote is undefined
//! behaviour when the byte pattern is invalid. Every such field is therefore stored as an integer
//! and read through a checked accessor that returns an error instead.

use core::fmt;
use core::marker::PhantomData;

use iceoryx2::prelude::ZeroCopySend;
use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A stored integer did not name a variant of the enumeration it encodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("invalid value {value} for {type_name}")]
pub struct InvalidEnumValue {
    /// The enumeration's name.
    pub type_name: &'static str,
    /// The raw value found.
    pub value: u32,
}

/// An enumeration that is stored in messages as a `u32`.
///
/// Implemented by [`int_enum!`](crate::int_enum); do not implement by hand.
pub trait IntEnum: Copy + Sized + 'static {
    /// The enumeration's name, for error messages.
    const TYPE_NAME: &'static str;
    /// Every variant, in declaration order.
    const VARIANTS: &'static [Self];
    /// The stored integer.
    fn to_raw(self) -> u32;
    /// The variant's name (snake_case), as used in JSON and TOML.
    fn name(self) -> &'static str;
    /// The variant stored as `raw`, or an error naming the bad value.
    fn from_raw(raw: u32) -> Result<Self, InvalidEnumValue> {
        Self::VARIANTS
            .iter()
            .copied()
            .find(|v| v.to_raw() == raw)
            .ok_or(InvalidEnumValue {
                type_name: Self::TYPE_NAME,
                value: raw,
            })
    }
    /// The variant with this name.
    fn from_name(name: &str) -> Option<Self> {
        Self::VARIANTS.iter().copied().find(|v| v.name() == name)
    }
}

/// Declares a `#[repr(u32)]` enumeration implementing [`IntEnum`].
#[macro_export]
macro_rules! int_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $value:literal => $text:literal, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $value, )+
        }

        impl $crate::fields::IntEnum for $name {
            const TYPE_NAME: &'static str = stringify!($name);
            const VARIANTS: &'static [Self] = &[$(Self::$variant),+];
            fn to_raw(self) -> u32 {
                self as u32
            }
            fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $text,)+
                }
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str($crate::fields::IntEnum::name(*self))
            }
        }
    };
}

/// An [`IntEnum`] as stored in a message: a raw `u32` with a checked accessor.
///
/// Serialized as the variant's name when valid, as the raw number otherwise, so that a message
/// with a corrupt field can still be printed. Deserialization accepts either and validates.
#[repr(C)]
pub struct EnumField<E: IntEnum> {
    raw: u32,
    kind: PhantomData<E>,
}

// SAFETY: the only data is a `u32`; `E` is a marker and never stored.
unsafe impl<E: IntEnum> ZeroCopySend for EnumField<E> {}

impl<E: IntEnum> EnumField<E> {
    /// A field holding `value`.
    pub fn new(value: E) -> Self {
        Self {
            raw: value.to_raw(),
            kind: PhantomData,
        }
    }
    /// A field holding any integer, valid or not (for tests and raw decoding).
    pub const fn from_raw(raw: u32) -> Self {
        Self {
            raw,
            kind: PhantomData,
        }
    }
    /// The stored integer.
    pub const fn raw(&self) -> u32 {
        self.raw
    }
    /// The variant, or an error when the stored integer names none.
    pub fn get(&self) -> Result<E, InvalidEnumValue> {
        E::from_raw(self.raw)
    }
    /// Stores `value`.
    pub fn set(&mut self, value: E) {
        self.raw = value.to_raw();
    }
}

impl<E: IntEnum> Clone for EnumField<E> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<E: IntEnum> Copy for EnumField<E> {}
impl<E: IntEnum> PartialEq for EnumField<E> {
    fn eq(&self, other: &Self) -> bool {
        self.raw == other.raw
    }
}
impl<E: IntEnum + Default> Default for EnumField<E> {
    fn default() -> Self {
        Self::new(E::default())
    }
}
impl<E: IntEnum> fmt::Debug for EnumField<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.get() {
            Ok(v) => f.write_str(v.name()),
            Err(_) => write!(f, "<invalid {}>", self.raw),
        }
    }
}

impl<E: IntEnum> Serialize for EnumField<E> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self.get() {
            Ok(v) => serializer.serialize_str(v.name()),
            Err(_) => serializer.serialize_u32(self.raw),
        }
    }
}

impl<'de, E: IntEnum> Deserialize<'de> for EnumField<E> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V<E>(PhantomData<E>);
        impl<E: IntEnum> Visitor<'_> for V<E> {
            type Value = EnumField<E>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "a {} name or number", E::TYPE_NAME)
            }
            fn visit_str<Er: de::Error>(self, v: &str) -> Result<Self::Value, Er> {
                E::from_name(v).map(EnumField::new).ok_or_else(|| {
                    let names: Vec<_> = E::VARIANTS.iter().map(|v| v.name()).collect();
                    Er::custom(format!(
                        "unknown {} `{v}`, expected one of: {}",
                        E::TYPE_NAME,
                        names.join(", ")
                    ))
                })
            }
            fn visit_u64<Er: de::Error>(self, v: u64) -> Result<Self::Value, Er> {
                let raw = u32::try_from(v).map_err(|_| Er::custom("enum value out of range"))?;
                E::from_raw(raw).map(EnumField::new).map_err(Er::custom)
            }
            fn visit_i64<Er: de::Error>(self, v: i64) -> Result<Self::Value, Er> {
                let raw = u32::try_from(v).map_err(|_| Er::custom("enum value out of range"))?;
                E::from_raw(raw).map(EnumField::new).map_err(Er::custom)
            }
        }
        deserializer.deserialize_any(V(PhantomData))
    }
}

/// A boolean as stored in a message: `0` or `1`, anything else is an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[repr(C)]
pub struct Flag {
    raw: u8,
}

/// A stored flag was neither 0 nor 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("invalid flag byte {0} (expected 0 or 1)")]
pub struct InvalidFlag(pub u8);

impl Flag {
    /// `false`.
    pub const FALSE: Flag = Flag { raw: 0 };
    /// `true`.
    pub const TRUE: Flag = Flag { raw: 1 };
    /// A flag holding `value`.
    pub const fn new(value: bool) -> Self {
        Self { raw: value as u8 }
    }
    /// Any byte, valid or not (for tests and raw decoding).
    pub const fn from_raw(raw: u8) -> Self {
        Self { raw }
    }
    /// The value, or an error when the byte is neither 0 nor 1.
    pub fn get(&self) -> Result<bool, InvalidFlag> {
        match self.raw {
            0 => Ok(false),
            1 => Ok(true),
            other => Err(InvalidFlag(other)),
        }
    }
}

impl Serialize for Flag {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self.get() {
            Ok(v) => serializer.serialize_bool(v),
            Err(_) => serializer.serialize_u8(self.raw),
        }
    }
}

impl<'de> Deserialize<'de> for Flag {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        Ok(Flag::new(bool::deserialize(deserializer)?))
    }
}

/// A bounded UTF-8 string of at most `N` bytes (`N` ≤ 255) stored inline.
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Text<const N: usize> {
    len: u8,
    bytes: [u8; N],
}

/// Process names, sources of an emergency stop: 47 bytes (48 with the length).
pub type Name = Text<47>;

/// A text was too long, or its stored bytes are not valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum InvalidName {
    /// Longer than the capacity.
    #[error("text is {0} bytes long, at most {1} allowed")]
    TooLong(usize, usize),
    /// The stored length exceeds the capacity.
    #[error("stored text length {0} exceeds the capacity")]
    BadLength(u8),
    /// The stored bytes are not UTF-8.
    #[error("stored text is not valid UTF-8")]
    NotUtf8,
}

impl<const N: usize> Text<N> {
    /// The most bytes it holds.
    pub const CAPACITY: usize = N;
    /// The empty text.
    pub const EMPTY: Self = {
        assert!(N <= 255, "a Text's length is one byte");
        Self {
            len: 0,
            bytes: [0; N],
        }
    };

    /// A text holding `text`, or an error when it is longer than the capacity.
    pub fn new(text: &str) -> Result<Self, InvalidName> {
        if text.len() > N {
            return Err(InvalidName::TooLong(text.len(), N));
        }
        let mut out = Self::EMPTY;
        out.bytes[..text.len()].copy_from_slice(text.as_bytes());
        out.len = text.len() as u8;
        Ok(out)
    }

    /// As much of `text` as fits, cut at a character boundary.
    pub fn truncated(text: &str) -> Self {
        let mut end = text.len().min(N);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        Self::new(&text[..end]).unwrap_or(Self::EMPTY)
    }

    /// The text, or an error when the stored bytes are invalid.
    pub fn as_str(&self) -> Result<&str, InvalidName> {
        let len = usize::from(self.len);
        if len > N {
            return Err(InvalidName::BadLength(self.len));
        }
        core::str::from_utf8(&self.bytes[..len]).map_err(|_| InvalidName::NotUtf8)
    }
}

impl<const N: usize> Default for Text<N> {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl<const N: usize> fmt::Debug for Text<N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.as_str() {
            Ok(s) => write!(f, "{s:?}"),
            Err(e) => write!(f, "<{e}>"),
        }
    }
}

impl<const N: usize> Serialize for Text<N> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.as_str().map_err(serde::ser::Error::custom)?)
    }
}

impl<'de, const N: usize> Deserialize<'de> for Text<N> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        Text::new(&text).map_err(de::Error::custom)
    }
}

/// A fixed-capacity sequence stored inline: `len` valid items out of `N`.
///
/// Serialized as a sequence of the valid items only; deserializing more than `N` items fails.
#[derive(Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct Bounded<T: Copy + ZeroCopySend, const N: usize> {
    len: u32,
    items: [T; N],
}

/// A stored length exceeds a [`Bounded`]'s capacity, or a push found it full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("length {len} exceeds capacity {capacity}")]
pub struct CapacityExceeded {
    /// The length asked for or found.
    pub len: usize,
    /// The capacity.
    pub capacity: usize,
}

impl<T: Copy + Default + ZeroCopySend, const N: usize> Default for Bounded<T, N> {
    fn default() -> Self {
        Self {
            len: 0,
            items: [T::default(); N],
        }
    }
}

impl<T: Copy + Default + ZeroCopySend, const N: usize> Bounded<T, N> {
    /// The capacity.
    pub const CAPACITY: usize = N;

    /// A sequence holding a copy of `items`, or an error if there are more than `N`.
    pub fn from_slice(items: &[T]) -> Result<Self, CapacityExceeded> {
        let mut out = Self::default();
        out.set(items)?;
        Ok(out)
    }

    /// Replaces the contents with a copy of `items`.
    pub fn set(&mut self, items: &[T]) -> Result<(), CapacityExceeded> {
        if items.len() > N {
            return Err(CapacityExceeded {
                len: items.len(),
                capacity: N,
            });
        }
        self.items[..items.len()].copy_from_slice(items);
        self.len = items.len() as u32;
        Ok(())
    }
}

impl<T: Copy + ZeroCopySend, const N: usize> Bounded<T, N> {
    /// Appends `item`, or fails when full.
    pub fn push(&mut self, item: T) -> Result<(), CapacityExceeded> {
        let len = self.len as usize;
        if len >= N {
            return Err(CapacityExceeded {
                len: len + 1,
                capacity: N,
            });
        }
        self.items[len] = item;
        self.len += 1;
        Ok(())
    }

    /// Removes every item.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// The valid items, or an error when the stored length exceeds the capacity.
    pub fn as_slice(&self) -> Result<&[T], CapacityExceeded> {
        let len = self.len as usize;
        self.items
            .get(..len)
            .ok_or(CapacityExceeded { len, capacity: N })
    }

    /// The valid items, mutably, or an error when the stored length exceeds the capacity.
    pub fn as_mut_slice(&mut self) -> Result<&mut [T], CapacityExceeded> {
        let len = self.len as usize;
        self.items
            .get_mut(..len)
            .ok_or(CapacityExceeded { len, capacity: N })
    }

    /// The stored length (unchecked; see [`Bounded::as_slice`]).
    pub fn raw_len(&self) -> u32 {
        self.len
    }

    /// Sets the stored length without checking (for tests of corrupt data).
    pub fn set_raw_len(&mut self, len: u32) {
        self.len = len;
    }
}

impl<T: Copy + ZeroCopySend + PartialEq, const N: usize> PartialEq for Bounded<T, N> {
    fn eq(&self, other: &Self) -> bool {
        match (self.as_slice(), other.as_slice()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        }
    }
}

impl<T: Copy + ZeroCopySend + fmt::Debug, const N: usize> fmt::Debug for Bounded<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.as_slice() {
            Ok(items) => f.debug_list().entries(items).finish(),
            Err(e) => write!(f, "<{e}>"),
        }
    }
}

impl<T: Copy + ZeroCopySend + Serialize, const N: usize> Serialize for Bounded<T, N> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let items = self.as_slice().map_err(serde::ser::Error::custom)?;
        serializer.collect_seq(items)
    }
}

impl<'de, T, const N: usize> Deserialize<'de> for Bounded<T, N>
where
    T: Copy + Default + ZeroCopySend + Deserialize<'de>,
{
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V<T, const N: usize>(PhantomData<T>);
        impl<'de, T, const N: usize> Visitor<'de> for V<T, N>
        where
            T: Copy + Default + ZeroCopySend + Deserialize<'de>,
        {
            type Value = Bounded<T, N>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "a sequence of at most {N} items")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = Bounded::<T, N>::default();
                while let Some(item) = seq.next_element()? {
                    out.push(item).map_err(|_| {
                        de::Error::custom(format!("more than {N} items (the capacity)"))
                    })?;
                }
                Ok(out)
            }
        }
        deserializer.deserialize_seq(V::<T, N>(PhantomData))
    }
}

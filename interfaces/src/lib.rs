//! The contract between Strata processes: message types and the topic catalogue.
//!
//! Every type here is `#[repr(C)]`, `Copy`, holds no pointers, and is shared between processes
//! through iceoryx2 without copying. Fields that another process could corrupt (enumerations,
//! flags, lengths, strings) are stored as integers and read through checked accessors, so a
//! faulty writer causes an error, never undefined behaviour or a panic.
//!
//! This crate knows no transport: it depends on iceoryx2 only for the `ZeroCopySend` marker.

#![warn(missing_docs)]

pub mod catalogue;
pub mod check;
pub mod fields;
pub mod msg;

pub use catalogue::{Message, Qos, QosClass, RpcTopic, SliceTopic, Topic};
pub use fields::{Bounded, EnumField, Flag, IntEnum, InvalidEnumValue, Name, Text};

#[cfg(test)]
mod tests;

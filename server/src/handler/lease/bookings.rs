//! The rig's bookings (`cmd/book`, admins): windows in which only their
//! person (and admins) may hold the lease. They are kept with the line.

use std::time::SystemTime;

use fingerlab_proto::{ErrorCode, ProtoError};
use serde::{Deserialize, Serialize};

use super::{Queue, ms, refuse, rfc3339};

/// A booking as it is kept (`<data_dir>/lease-queue.json`, beside the line);
/// the `state` stream shows it as a [`fingerlab_proto::Booking`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(in crate::handler) struct Booking {
    pub(super) id: u64,
    pub(super) name: String,
    pub(super) from_unix_ms: u64,
    pub(super) to_unix_ms: u64,
    pub(super) by: String,
    /// Whether its beginning was announced.
    #[serde(default)]
    pub(super) began: bool,
}

impl Queue {
    /// The booking on at `wall`.
    pub(super) fn booking_at(&self, wall: SystemTime) -> Option<&Booking> {
        let t = ms(wall);
        self.booked.iter().find(|b| b.from_unix_ms <= t && t < b.to_unix_ms)
    }

    /// Books the rig for `name` from `from` to `to` (checked by
    /// `validate::book`): refused if it is over already or overlaps another.
    pub(in crate::handler) fn book(&mut self, name: &str, from: SystemTime, to: SystemTime, by: &str, wall: SystemTime) -> Result<u64, ProtoError> {
        let (from, to) = (ms(from), ms(to));
        if to <= ms(wall) {
            return Err(refuse(ErrorCode::Invalid("book.in_the_past"), format!("the window ends at {}, which is past", rfc3339(to))).field("to"));
        }
        if let Some(b) = self.booked.iter().find(|b| b.from_unix_ms < to && from < b.to_unix_ms) {
            return Err(refuse(
                ErrorCode::BookOverlap,
                format!(
                    "the rig is booked for {} from {} to {} (booking {}): cancel it or choose another window",
                    b.name,
                    rfc3339(b.from_unix_ms),
                    rfc3339(b.to_unix_ms),
                    b.id
                ),
            ));
        }
        let id = self.last_booking.max(self.booked.iter().map(|b| b.id).max().unwrap_or(0)) + 1;
        self.last_booking = id;
        self.booked.push(Booking { id, name: name.into(), from_unix_ms: from, to_unix_ms: to, by: by.into(), began: false });
        self.booked.sort_by_key(|b| b.from_unix_ms);
        Ok(id)
    }

    /// Cancels booking `id`; its name.
    pub(in crate::handler) fn cancel(&mut self, id: u64) -> Result<String, ProtoError> {
        let k = self.booked.iter().position(|b| b.id == id).ok_or_else(|| refuse(ErrorCode::BookNotFound, format!("there is no booking {id}")))?;
        Ok(self.booked.remove(k).name)
    }

    /// The bookings as the `state` stream shows them.
    pub(in crate::handler) fn bookings(&self, wall: SystemTime) -> Vec<fingerlab_proto::Booking> {
        let now = ms(wall);
        self.booked
            .iter()
            .map(|b| fingerlab_proto::Booking {
                id: b.id,
                for_name: b.name.clone(),
                from: rfc3339(b.from_unix_ms),
                to: rfc3339(b.to_unix_ms),
                active: b.from_unix_ms <= now && now < b.to_unix_ms,
                by: b.by.clone(),
            })
            .collect()
    }

    /// The bookings as they are kept on disk.
    pub(in crate::handler) fn saved_bookings(&self) -> Vec<Booking> {
        self.booked.clone()
    }

    /// The last booking number given (kept on disk beside the bookings).
    pub(in crate::handler) fn last_booking(&self) -> u64 {
        self.last_booking
    }
}

//! Wall-clock instants as RFC 3339 UTC text, for the `created` metadata key.

/// `ns` since the Unix epoch as `YYYY-MM-DDTHH:MM:SS.mmmZ`.
pub(crate) fn rfc3339_utc(ns: u64) -> String {
    crate::utc::Civil::from_ns(ns).rfc3339_millis()
}

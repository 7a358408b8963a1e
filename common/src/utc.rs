//! Wall-clock instants as UTC calendar text, written the few ways the rig
//! names things: RFC 3339 with milliseconds (dataset metadata), ISO 8601 to
//! the second (calibration dates), and compact (recording names).

/// A UTC calendar instant to the millisecond.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Civil {
    pub year: i64,
    pub month: u32,
    pub day: u32,
    pub hour: u64,
    pub minute: u64,
    pub second: u64,
    pub millis: u64,
}

impl Civil {
    /// `ns` since the Unix epoch.
    pub fn from_ns(ns: u64) -> Civil {
        let secs = ns / 1_000_000_000;
        let (days, rem) = (secs / 86_400, secs % 86_400);
        let (year, month, day) = civil_from_days(days as i64);
        Civil {
            year,
            month,
            day,
            hour: rem / 3600,
            minute: rem % 3600 / 60,
            second: rem % 60,
            millis: (ns % 1_000_000_000) / 1_000_000,
        }
    }

    /// `YYYY-MM-DDTHH:MM:SS.mmmZ`.
    pub fn rfc3339_millis(&self) -> String {
        format!("{}.{:03}Z", self.date_time("-", ":"), self.millis)
    }

    /// `YYYY-MM-DDTHH:MM:SSZ`.
    pub fn iso_seconds(&self) -> String {
        format!("{}Z", self.date_time("-", ":"))
    }

    /// `YYYYMMDDTHHMMSSZ`, for file names.
    pub fn compact(&self) -> String {
        format!("{}Z", self.date_time("", ""))
    }

    fn date_time(&self, date_sep: &str, time_sep: &str) -> String {
        format!(
            "{:04}{date_sep}{:02}{date_sep}{:02}T{:02}{time_sep}{:02}{time_sep}{:02}",
            self.year, self.month, self.day, self.hour, self.minute, self.second
        )
    }
}

/// Seconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn iso_seconds(secs: u64) -> String {
    Civil::from_ns(secs * 1_000_000_000).iso_seconds()
}

/// Days since 1970-01-01 to a proleptic Gregorian (year, month, day)
/// (Howard Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants() {
        assert_eq!(
            Civil::from_ns(0).rfc3339_millis(),
            "1970-01-01T00:00:00.000Z"
        );
        // `date -u -d @1700000000` → Tue Nov 14 22:13:20 UTC 2023
        let t = Civil::from_ns(1_700_000_000_123_456_789);
        assert_eq!(t.rfc3339_millis(), "2023-11-14T22:13:20.123Z");
        assert_eq!(t.iso_seconds(), "2023-11-14T22:13:20Z");
        assert_eq!(t.compact(), "20231114T221320Z");
        // A leap day, and the calibration dates' form.
        assert_eq!(iso_seconds(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(iso_seconds(1_738_317_600), "2025-01-31T10:00:00Z");
    }
}

//! Numbers in messages.

/// A number for a message: plain where it is short, else in scientific notation (a value
/// of 1e300 is not echoed with 300 digits).
pub fn readable(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 12 {
        plain
    } else {
        format!("{v:e}")
    }
}

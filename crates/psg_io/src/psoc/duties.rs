//! The safety check every duty command passes before anything is sent.
use super::error::PsocError;

/// Refuse NaN, negative, > 1 and wrong-length duty vectors.
pub fn validate_duties(duties: &[f64], n_channels: usize) -> Result<(), PsocError> {
    if duties.len() != n_channels {
        return Err(PsocError::Safety(format!(
            "expected {n_channels} duties (one per channel), got {}",
            duties.len()
        )));
    }
    for (c, &d) in duties.iter().enumerate() {
        if d.is_nan() {
            return Err(PsocError::Safety(format!("duty[{c}] is NaN")));
        }
        if !(0.0..=1.0).contains(&d) {
            return Err(PsocError::Safety(format!(
                "duty[{c}] = {d} is outside 0..1"
            )));
        }
    }
    Ok(())
}

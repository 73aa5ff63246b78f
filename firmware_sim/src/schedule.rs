//! A precomputed duty schedule, run on the sampler thread as its
//! [`Controller`]: how virtual-time runs actuate the rig in lockstep with the
//! ticks. One convention for every caller: row `i` is in effect from tick
//! `i * hold_ticks`, so it is commanded at the tick before (after that tick's
//! row is fused); row 0 is commanded at tick 0, whose row is read vented.
use psg_io::psoc::{validate_duties, PsocError};
use psg_io::sampler::Controller;

/// Why a schedule was refused (nothing runs).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScheduleError {
    /// Not one row of `n_channels` duties or more.
    #[error("duties has shape ({rows}, {width}), expected (m >= 1, {n_channels}) for {n_channels} channels")]
    Shape {
        rows: usize,
        width: usize,
        n_channels: usize,
    },
    #[error("hold_ticks must be >= 1")]
    HoldTicks,
    /// A row that `set_duty` would refuse (NaN, negative, above 1).
    #[error("duties[{row}]: {source}")]
    Unsafe { row: usize, source: PsocError },
}

/// Rows of duties, each held for `hold_ticks` ticks.
#[derive(Clone, Debug)]
pub struct DutySchedule {
    rows: Vec<Vec<f64>>,
    hold_ticks: u64,
}

impl DutySchedule {
    /// Check every row as `set_duty` checks a command.
    pub fn new(
        rows: Vec<Vec<f64>>,
        n_channels: usize,
        hold_ticks: u64,
    ) -> Result<DutySchedule, ScheduleError> {
        let width = rows.first().map_or(0, Vec::len);
        if rows.is_empty() || rows.iter().any(|r| r.len() != n_channels) {
            return Err(ScheduleError::Shape {
                rows: rows.len(),
                width,
                n_channels,
            });
        }
        if hold_ticks == 0 {
            return Err(ScheduleError::HoldTicks);
        }
        for (row, duties) in rows.iter().enumerate() {
            validate_duties(duties, n_channels)
                .map_err(|source| ScheduleError::Unsafe { row, source })?;
        }
        Ok(DutySchedule { rows, hold_ticks })
    }

    /// Ticks the whole schedule spans (`rows * hold_ticks`).
    pub fn ticks(&self) -> u64 {
        self.rows.len() as u64 * self.hold_ticks
    }

    /// The duties to command at `tick` (see the module doc), if any.
    pub fn command_at(&self, tick: u64) -> Option<&[f64]> {
        let next = tick + 1;
        if tick != 0 && next % self.hold_ticks != 0 {
            return None;
        }
        self.rows
            .get((next / self.hold_ticks) as usize)
            .map(Vec::as_slice)
    }

    /// The schedule as the sampler's controller.
    pub fn into_controller(self) -> Controller {
        Box::new(move |tick, _now, _row| self.command_at(tick).map(<[f64]>::to_vec))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_i_is_in_effect_from_tick_i_times_hold() {
        let s = DutySchedule::new(vec![vec![0.1], vec![0.2], vec![0.3]], 1, 3).unwrap();
        assert_eq!(s.ticks(), 9);
        let commanded: Vec<(u64, f64)> = (0..12)
            .filter_map(|t| s.command_at(t).map(|d| (t, d[0])))
            .collect();
        // Commanded after tick t's row, so in effect from tick t + 1.
        assert_eq!(commanded, vec![(0, 0.1), (2, 0.2), (5, 0.3)]);
        let every = DutySchedule::new(vec![vec![0.1], vec![0.2]], 1, 1).unwrap();
        assert_eq!(every.command_at(0), Some(&[0.2][..]));
    }

    #[test]
    fn bad_schedules_are_refused_with_the_reason() {
        let shape = DutySchedule::new(vec![vec![0.1, 0.1]], 3, 1).unwrap_err();
        assert!(
            shape.to_string().contains("expected (m >= 1, 3)"),
            "{shape}"
        );
        assert!(matches!(
            DutySchedule::new(vec![], 1, 1),
            Err(ScheduleError::Shape { .. })
        ));
        assert!(matches!(
            DutySchedule::new(vec![vec![0.1]], 1, 0),
            Err(ScheduleError::HoldTicks)
        ));
        let unsafe_row = DutySchedule::new(vec![vec![0.1], vec![1.5]], 1, 1).unwrap_err();
        assert!(
            unsafe_row.to_string().starts_with("duties[1]"),
            "{unsafe_row}"
        );
    }
}

//! Gait segmentation (thesis §3.2.6, §3.3.3): the contact events of the force plates against the
//! instants the cycloid predicts.
//!
//! A plate's **contact onset** (its vertical force rising through the threshold: a heel strike) starts
//! a double support, its **offset** (falling through it: a toe-off) ends one. Crossing times are
//! interpolated linearly between analog samples; contacts shorter than 50 ms are ignored.
//!
//! The cycloid's candidates are the times `z` crosses `z0` downwards and upwards and the times of its
//! lowest point; §3.3.3 pairs the double-support start with one crossing and its end with the other.
//! [`segment`] reports, for every plate event inside the fitted span, the signed error to the nearest
//! candidate of each kind, so the table shows which pairing the data support.

use super::cycloid::CycloidParams;
use super::plates::PlateSeries;
use super::{Vec3, dot};

/// Kind of a plate event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// Force rising through the threshold: a double support starts.
    Onset,
    /// Force falling through the threshold: a double support ends.
    Offset,
}

/// A plate contact event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEvent {
    /// Plate index in the recording.
    pub plate: usize,
    /// Onset or offset.
    pub kind: EventKind,
    /// Time (s from the first frame).
    pub time: f64,
}

/// The contact events of plates, sorted by time.
pub fn contact_events(series: &[PlateSeries], up: Vec3, threshold: f64) -> Vec<ContactEvent> {
    let mut out = Vec::new();
    for (p, s) in series.iter().enumerate() {
        let v: Vec<f64> = s.force.iter().map(|f| dot(*f, up)).collect();
        let mut on: Option<f64> = None;
        for k in 1..v.len() {
            let (a, b) = (v[k - 1] - threshold, v[k] - threshold);
            if (a <= 0.0) == (b <= 0.0) {
                continue;
            }
            let t = (k as f64 - 1.0 + a / (a - b)) / s.rate;
            if b > 0.0 {
                on = Some(t);
            } else if let Some(t0) = on.take()
                && t - t0 >= 0.05
            {
                out.push(ContactEvent {
                    plate: p,
                    kind: EventKind::Onset,
                    time: t0,
                });
                out.push(ContactEvent {
                    plate: p,
                    kind: EventKind::Offset,
                    time: t,
                });
            }
        }
    }
    out.sort_by(|a, b| a.time.total_cmp(&b.time));
    out
}

/// One row of the segmentation table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentationRow {
    /// The plate event.
    pub event: ContactEvent,
    /// Predicted minus measured time (s) to the nearest downward `z0` crossing.
    pub to_down: Option<f64>,
    /// The same for the nearest upward crossing.
    pub to_up: Option<f64>,
    /// The same for the nearest lowest point.
    pub to_lowest: Option<f64>,
}

/// The errors of the cycloid's candidates for each event within `span` (the fitted times).
pub fn segment(
    events: &[ContactEvent],
    cycloid: &CycloidParams,
    span: (f64, f64),
) -> Vec<SegmentationRow> {
    // Candidates a quarter turn beyond the span still count as "nearest".
    let margin = std::f64::consts::PI / cycloid.omega.abs().max(1e-9);
    let (down, up, low) = cycloid.crossings(span.0 - margin, span.1 + margin);
    let nearest = |c: &[f64], t: f64| {
        c.iter()
            .map(|x| x - t)
            .min_by(|a, b| a.abs().total_cmp(&b.abs()))
    };
    events
        .iter()
        .filter(|e| e.time >= span.0 && e.time <= span.1)
        .map(|e| SegmentationRow {
            event: *e,
            to_down: nearest(&down, e.time),
            to_up: nearest(&up, e.time),
            to_lowest: nearest(&low, e.time),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::plates::OffsetSource;

    #[test]
    fn events_are_interpolated_threshold_crossings() {
        // 100 Hz: the force ramps 0 -> 100 N over samples 10..20 and back over 60..70.
        let f: Vec<Vec3> = (0..100)
            .map(|k| {
                let v = if k < 10 {
                    0.0
                } else if k < 20 {
                    10.0 * (k - 10) as f64
                } else if k < 60 {
                    100.0
                } else if k < 70 {
                    100.0 - 10.0 * (k - 60) as f64
                } else {
                    0.0
                };
                [0.0, 0.0, v]
            })
            .collect();
        let s = PlateSeries {
            rate: 100.0,
            force: f.clone(),
            moment: f,
            cop: vec![None; 100],
            offset_source: OffsetSource::None,
            offset: [0.0; 6],
            flipped: false,
            max_vertical: 100.0,
        };
        let e = contact_events(&[s], [0.0, 0.0, 1.0], 25.0);
        assert_eq!(e.len(), 2);
        assert!((e[0].time - 0.125).abs() < 1e-12 && e[0].kind == EventKind::Onset);
        assert!((e[1].time - 0.675).abs() < 1e-12 && e[1].kind == EventKind::Offset);
        let c = CycloidParams {
            x0: 0.0,
            big_r: 0.1,
            r_x: 0.02,
            r_z: 0.02,
            z0: 0.9,
            theta0: 0.0,
            omega: 2.0 * std::f64::consts::PI,
            t_start: 0.0,
        };
        let rows = segment(&e, &c, (0.0, 1.0));
        // Up crossing at 0.25, down at 0.75, lowest at 0 and 1.
        assert!((rows[0].to_up.unwrap() - 0.125).abs() < 1e-12);
        assert!((rows[1].to_down.unwrap() - 0.075).abs() < 1e-12);
        assert!((rows[1].to_lowest.unwrap() - 0.325).abs() < 1e-12);
    }
}

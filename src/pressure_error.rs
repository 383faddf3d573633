//! How far a pressure gauge's series is from its reference: the figures an impact-pressure
//! study and the validation tests judge a run by.
//!
//! Both series are (t, value) pairs sorted by t (repeated t allowed, as digitised curves
//! have them), read as their piecewise linear interpolants f (simulation) and r
//! (reference). The figures are taken over the window W = [t0, t1] ∩ span(f) ∩ span(r):
//!
//! - RMS difference √(∫_W (f − r)² dt / |W|): an integral in time, not a mean over one
//!   series' samples, so neither series' sampling density weighs in. A dense, noisy
//!   simulation against a sparse digitised reference (or the reverse) is compared on every
//!   breakpoint of both: between two neighbouring breakpoints of the merged set both are
//!   linear, (f − r)² is quadratic, and the two-point Gauss–Legendre rule at the interval's
//!   midpoint ± Δt/(2√3), weight Δt/2 each, integrates it exactly. Its points lie inside
//!   the interval, so a jump at a repeated t is never evaluated on the wrong side.
//! - Pearson correlation ρ = cov(f, r)/(σ_f σ_r) with the same time weights; NaN when
//!   either series is constant over W (to rounding: a spread below 1e-12 of its RMS). It
//!   is blind to scale (1.3 r correlates 1 with r): the RMS and the peak see amplitude.
//! - First peak of each series ([`PeakRule`]): the largest value of the series' centred
//!   moving average (box of `smoothing` in time, the integral of the interpolant over
//!   [t − w/2, t + w/2] clipped to the series' span, over that box's length), evaluated at
//!   the series' own sample times and the window's ends, within the first impact window
//!   [t_on, t_on + `impact_duration`]. The onset t_on is the first of those times at which
//!   the moving average reaches `onset_fraction` of its largest value over W. The moving
//!   average keeps a single-sample spike from being the peak (a spike of height S one
//!   sample δt wide moves it by S δt/w); the impact window keeps a later, larger impact
//!   (the plunging wave's return at t√(g/H) ≈ 6.4 in the De Courcy data) from being the
//!   first. A sensor with no impact peak of its own in W has none to find: De Courcy's P4
//!   rises slowly to 0.5 and its first peak, so defined, is the return at 6.4; there a
//!   burst of noise on the slow rise that lifts the moving average over half that peak
//!   becomes the onset, and the first peak with it.
//!
//! The defaults of [`PeakRule`] are in the time units of the nondimensional references,
//! t √(g/H): a 0.05 box (5 samples at the gauge interval of cases/dam_break_2d_marrone),
//! onset at half the largest value, a 0.5 impact window (De Courcy's P1–P3 peak 0.02–0.25
//! after their onset). [`Tolerance::IMPACT`] holds the issue's bounds on these figures.

/// How the first peak of a series is found (see the module docs); times in the series'
/// units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeakRule {
    /// Width of the centred moving average the peak is taken of; 0 takes the raw samples.
    pub smoothing: f64,
    /// The impact starts where the moving average first reaches this fraction of its
    /// largest value over the window.
    pub onset_fraction: f64,
    /// Length of the first impact window from the onset.
    pub impact_duration: f64,
}

impl Default for PeakRule {
    fn default() -> Self {
        Self { smoothing: 0.05, onset_fraction: 0.5, impact_duration: 0.5 }
    }
}

/// A peak of a series: its (moving-average) value and when.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peak {
    pub time: f64,
    pub value: f64,
}

/// A simulated pressure series against its reference over a window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PressureError {
    /// The part of the asked window both series cover.
    pub window: (f64, f64),
    /// √(∫ (f − r)² dt / |W|).
    pub rms: f64,
    /// First peak of the simulation.
    pub peak: Peak,
    /// First peak of the reference.
    pub reference_peak: Peak,
    /// Time-weighted Pearson correlation of f and r over the window (NaN if either is
    /// constant there).
    pub correlation: f64,
}

impl PressureError {
    /// (peak − reference peak) / reference peak.
    pub fn peak_relative_error(&self) -> f64 {
        (self.peak.value - self.reference_peak.value) / self.reference_peak.value
    }

    /// Time of the simulation's first peak minus the reference's (positive: late).
    pub fn peak_delay(&self) -> f64 {
        self.peak.time - self.reference_peak.time
    }

    /// The figures that exceed `tol`, each as a sentence; empty when all are within.
    pub fn failures(&self, tol: &Tolerance) -> Vec<String> {
        let mut out = Vec::new();
        if !within(self.rms, tol.rms) {
            out.push(format!("RMS {:.4} > {}", self.rms, tol.rms));
        }
        if !within(self.peak_relative_error().abs(), tol.peak_relative) {
            out.push(format!(
                "first peak {:.4} at {:.4} against {:.4}: {:+.1} %, beyond ±{} %",
                self.peak.value,
                self.peak.time,
                self.reference_peak.value,
                100.0 * self.peak_relative_error(),
                100.0 * tol.peak_relative
            ));
        }
        if !within(self.peak_delay().abs(), tol.peak_time) {
            out.push(format!(
                "first peak at {:.4} against {:.4}: {:+.4}, beyond ±{}",
                self.peak.time,
                self.reference_peak.time,
                self.peak_delay(),
                tol.peak_time
            ));
        }
        out
    }
}

/// `x ≤ bound`, false for NaN.
fn within(x: f64, bound: f64) -> bool {
    x.partial_cmp(&bound).is_some_and(|o| o != std::cmp::Ordering::Greater)
}

/// Bounds on a [`PressureError`], in the units of the series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    pub rms: f64,
    /// On |peak − reference peak| / reference peak.
    pub peak_relative: f64,
    /// On |peak time − reference peak time|.
    pub peak_time: f64,
}

impl Tolerance {
    /// The issue "Accurate where tsunamis do damage: clean impact pressure", for p/(ρ g H)
    /// against t √(g/H): RMS ≤ 0.10, first peak within 15 %, its time within 0.1.
    pub const IMPACT: Tolerance = Tolerance { rms: 0.10, peak_relative: 0.15, peak_time: 0.1 };
}

/// Compares `sim` with `reference` over `window` (see the module docs); `None` when the
/// window and the finite samples of both series share no interval of positive length.
pub fn pressure_error(
    sim: &[(f64, f64)],
    reference: &[(f64, f64)],
    window: (f64, f64),
    rule: &PeakRule,
) -> Option<PressureError> {
    let sim = finite(sim);
    let reference = finite(reference);
    let (s0, s1) = span(&sim)?;
    let (r0, r1) = span(&reference)?;
    let lo = window.0.max(s0).max(r0);
    let hi = window.1.min(s1).min(r1);
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let quadrature = gauss_points(&sim, &reference, lo, hi);
    let pairs: Vec<(f64, f64, f64)> =
        quadrature.iter().map(|&(t, w)| (w, value_at(&sim, t), value_at(&reference, t))).collect();
    let total: f64 = pairs.iter().map(|p| p.0).sum();
    let rms = (pairs.iter().map(|(w, f, r)| w * (f - r).powi(2)).sum::<f64>() / total).sqrt();
    Some(PressureError {
        window: (lo, hi),
        rms,
        peak: first_peak(&sim, lo, hi, rule),
        reference_peak: first_peak(&reference, lo, hi, rule),
        correlation: correlation(&pairs),
    })
}

fn finite(s: &[(f64, f64)]) -> Vec<(f64, f64)> {
    s.iter().copied().filter(|(t, v)| t.is_finite() && v.is_finite()).collect()
}

fn span(s: &[(f64, f64)]) -> Option<(f64, f64)> {
    Some((s.first()?.0, s.last()?.0))
}

/// The piecewise linear interpolant of `s` at `t` inside its span.
fn value_at(s: &[(f64, f64)], t: f64) -> f64 {
    crate::reference::interpolate(s, t).unwrap_or(f64::NAN)
}

/// Two-point Gauss–Legendre nodes and weights on every interval of positive length
/// between the merged breakpoints of `a` and `b` inside [lo, hi].
fn gauss_points(a: &[(f64, f64)], b: &[(f64, f64)], lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let mut cuts: Vec<f64> = a.iter().chain(b).map(|p| p.0).filter(|t| *t > lo && *t < hi).collect();
    cuts.extend([lo, hi]);
    cuts.sort_by(f64::total_cmp);
    cuts.dedup();
    let offset = 0.5 / 3f64.sqrt();
    cuts.windows(2)
        .flat_map(|w| {
            let (m, h) = (0.5 * (w[0] + w[1]), w[1] - w[0]);
            [(m - offset * h, 0.5 * h), (m + offset * h, 0.5 * h)]
        })
        .collect()
}

/// Weighted Pearson correlation of the (weight, f, r) triples; NaN when f or r is constant.
fn correlation(pairs: &[(f64, f64, f64)]) -> f64 {
    let total: f64 = pairs.iter().map(|p| p.0).sum();
    let mean_f = pairs.iter().map(|(w, f, _)| w * f).sum::<f64>() / total;
    let mean_r = pairs.iter().map(|(w, _, r)| w * r).sum::<f64>() / total;
    let (mut cov, mut var_f, mut var_r, mut square_f, mut square_r) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (w, f, r) in pairs {
        let (df, dr) = (f - mean_f, r - mean_r);
        cov += w * df * dr;
        var_f += w * df * df;
        var_r += w * dr * dr;
        square_f += w * f * f;
        square_r += w * r * r;
    }
    // constant to rounding: a spread below 1e-12 of the series' RMS value
    let varies = |var: f64, square: f64| var > 1e-24 * square && var > 0.0;
    if varies(var_f, square_f) && varies(var_r, square_r) { cov / (var_f * var_r).sqrt() } else { f64::NAN }
}

/// ∫ of the piecewise linear interpolant of `s` from its start, at every breakpoint.
fn running_integral(s: &[(f64, f64)]) -> Vec<f64> {
    let mut out = Vec::with_capacity(s.len());
    let mut sum = 0.0;
    for (k, &(t, v)) in s.iter().enumerate() {
        if k > 0 {
            let (t0, v0) = s[k - 1];
            sum += 0.5 * (t - t0) * (v0 + v);
        }
        out.push(sum);
    }
    out
}

/// ∫ from the start of `s` to `t` (inside its span), from its running integral `c`.
fn integral_to(s: &[(f64, f64)], c: &[f64], t: f64) -> f64 {
    let after = s.partition_point(|p| p.0 <= t).max(1);
    let (t0, v0) = s[after - 1];
    if t == t0 {
        return c[after - 1];
    }
    c[after - 1] + 0.5 * (t - t0) * (v0 + value_at(s, t))
}

/// The first peak of `s` in [lo, hi] by `rule` (see the module docs).
fn first_peak(s: &[(f64, f64)], lo: f64, hi: f64, rule: &PeakRule) -> Peak {
    let c = running_integral(s);
    let (start, end) = (s[0].0, s[s.len() - 1].0);
    let smoothed = |t: f64, raw: f64| {
        let (a, b) = ((t - 0.5 * rule.smoothing).max(start), (t + 0.5 * rule.smoothing).min(end));
        if rule.smoothing > 0.0 && b > a { (integral_to(s, &c, b) - integral_to(s, &c, a)) / (b - a) } else { raw }
    };
    let mut candidates: Vec<Peak> = vec![Peak { time: lo, value: smoothed(lo, value_at(s, lo)) }];
    candidates.extend(s.iter().filter(|p| p.0 > lo && p.0 < hi).map(|&(t, v)| Peak { time: t, value: smoothed(t, v) }));
    candidates.push(Peak { time: hi, value: smoothed(hi, value_at(s, hi)) });
    let largest = candidates.iter().map(|p| p.value).fold(f64::NEG_INFINITY, f64::max);
    let threshold = if largest > 0.0 { rule.onset_fraction * largest } else { largest };
    let onset = candidates.iter().find(|p| p.value >= threshold).map_or(lo, |p| p.time);
    candidates
        .into_iter()
        .filter(|p| p.time >= onset && p.time <= onset + rule.impact_duration)
        .fold(None, |best: Option<Peak>, p| match best {
            Some(b) if b.value >= p.value => Some(b),
            _ => Some(p),
        })
        .unwrap_or(Peak { time: lo, value: f64::NAN })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::read_csv_columns;
    use std::path::Path;

    type Series = Vec<(f64, f64)>;

    /// De Courcy et al. 2024, sensor `name`: p/(ρ g H) against t √(g/H).
    fn de_courcy(name: &str) -> Vec<(f64, f64)> {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("cases/reference/decourcy_pressure_sensor_{name}.csv"));
        read_csv_columns(&path, "time", name).expect("shipped reference")
    }

    /// `f` at every 0.01 of [t0, t1], the gauge interval of cases/dam_break_2d_marrone.
    fn sampled(t0: f64, t1: f64, f: impl Fn(usize, f64) -> f64) -> Vec<(f64, f64)> {
        let n = ((t1 - t0) / 0.01).floor() as usize;
        (0..=n)
            .map(|k| {
                let t = t0 + 0.01 * k as f64;
                (t, f(k, t))
            })
            .collect()
    }

    fn assert_close(actual: f64, expected: f64, tolerance: f64) {
        assert!((actual - expected).abs() <= tolerance, "{actual} differs from {expected} by more than {tolerance}");
    }

    /// The reference at the gauge interval with ±0.03 of noise and a single-sample spike
    /// of 1.5 at sample `spike`.
    fn noisy(r: &[(f64, f64)], spike: usize) -> Vec<(f64, f64)> {
        let (t0, t1) = (r[0].0, r[r.len() - 1].0);
        sampled(t0, t1, |k, t| {
            value_at(r, t) + 0.03 * (2.399_963 * k as f64).sin() + if k == spike { 1.5 } else { 0.0 }
        })
    }

    /// The four series of the issue against sensor `name` over its whole span: a good
    /// one ([`noisy`], the spike just before the impact, where a sensor first gets wet), a
    /// constant at the reference's mean, the reference 0.3 late (these three at the gauge
    /// interval), and the reference × 1.3 at the reference's own times.
    fn cases(name: &str) -> (Series, [(&'static str, Series); 4]) {
        let r = de_courcy(name);
        let (t0, t1) = (r[0].0, r[r.len() - 1].0);
        let at = |t: f64| value_at(&r, t.clamp(t0, t1));
        let mean = {
            let c = running_integral(&r);
            c[c.len() - 1] / (t1 - t0)
        };
        let good = noisy(&r, 2);
        let constant = sampled(t0, t1, |_, _| mean);
        let late = sampled(t0, t1, |_, t| at(t - 0.3));
        let scaled = r.iter().map(|&(t, v)| (t, 1.3 * v)).collect();
        (r, [("good", good), ("constant mean", constant), ("0.3 late", late), ("× 1.3", scaled)])
    }

    #[test]
    fn the_metric_separates_a_good_series_from_the_issues_bad_ones() {
        for name in ["P1", "P2", "P3", "P4"] {
            let (r, [good, constant, late, scaled]) = cases(name);
            let window = (f64::NEG_INFINITY, f64::INFINITY);
            let e = |s: &[(f64, f64)]| pressure_error(s, &r, window, &PeakRule::default()).expect("overlap");
            let tol = Tolerance::IMPACT;

            let g = e(&good.1);
            assert!(g.failures(&tol).is_empty(), "{name} {}: {:?} {g:?}", good.0, g.failures(&tol));
            assert!(g.correlation > 0.9, "{name}: {g:?}");

            let c = e(&constant.1);
            assert!(!c.failures(&tol).is_empty(), "{name} {}: passes {c:?}", constant.0);
            assert!(c.rms > tol.rms && c.correlation.is_nan(), "{name} {}: {c:?}", constant.0);

            let l = e(&late.1);
            assert!(!l.failures(&tol).is_empty(), "{name} {}: passes {l:?}", late.0);
            assert_close(l.peak_delay(), 0.3, 0.02);

            let s = e(&scaled.1);
            assert!(!s.failures(&tol).is_empty(), "{name} {}: passes {s:?}", scaled.0);
            assert_close(s.peak_relative_error(), 0.3, 1e-12);
            assert_close(s.correlation, 1.0, 1e-12);
            assert_eq!(s.peak_delay(), 0.0);
            for (what, x) in [good, constant, late, scaled].iter().map(|(w, s)| (w, e(s))) {
                println!(
                    "{name} {what:14} RMS {:.3}  peak {:+6.1} %  at {:+.3}  ρ {:.3}",
                    x.rms,
                    100.0 * x.peak_relative_error(),
                    x.peak_delay(),
                    x.correlation
                );
            }
        }
    }

    #[test]
    fn first_peaks_of_de_courcy_sensors() {
        // P1–P3 peak on the first impact; P4 has no peak there (it rises slowly to 0.5),
        // so its first peak is the plunging wave's return
        for (name, time, value) in [("P1", 2.416, 2.5), ("P2", 2.55, 1.8), ("P3", 2.73, 1.25), ("P4", 6.43, 1.1)] {
            let r = de_courcy(name);
            let p = pressure_error(&r, &r, (0.0, 10.0), &PeakRule::default()).expect("overlap");
            assert_close(p.reference_peak.time, time, 0.05);
            assert_close(p.reference_peak.value, value, 0.1);
            assert_eq!((p.peak, p.rms, p.correlation), (p.reference_peak, 0.0, 1.0));
        }
    }

    #[test]
    fn the_moving_average_keeps_a_spike_from_being_the_peak() {
        // P1 with the spike at t = 2.8 inside the impact window, 1.5 over the 1.64 there
        let r = de_courcy("P1");
        let good = noisy(&r, 44);
        let window = (f64::NEG_INFINITY, f64::INFINITY);
        let raw = PeakRule { smoothing: 0.0, ..PeakRule::default() };
        let smoothed = pressure_error(&good, &r, window, &PeakRule::default()).expect("overlap");
        let unsmoothed = pressure_error(&good, &r, window, &raw).expect("overlap");
        assert!(smoothed.failures(&Tolerance::IMPACT).is_empty(), "{smoothed:?}");
        assert_close(unsmoothed.peak.time, 2.8, 1e-9);
        assert!(unsmoothed.peak.value > 3.0, "the raw spike: {unsmoothed:?}");
    }

    #[test]
    fn a_later_larger_impact_is_not_the_first_peak() {
        let s: Vec<(f64, f64)> = (0..=1000)
            .map(|k| 0.01 * k as f64)
            .map(|t: f64| (t, (-((t - 2.0) / 0.1).powi(2)).exp() + 2.0 * (-((t - 7.0) / 0.1).powi(2)).exp()))
            .collect();
        let p = pressure_error(&s, &s, (0.0, 10.0), &PeakRule::default()).expect("overlap");
        assert_close(p.peak.time, 2.0, 1e-9);
        let whole = PeakRule { impact_duration: 10.0, ..PeakRule::default() };
        assert_close(pressure_error(&s, &s, (0.0, 10.0), &whole).expect("overlap").peak.time, 7.0, 1e-9);
    }

    #[test]
    fn rms_is_the_time_integral_whatever_either_series_samples() {
        // f = 0 densely; r = t on [0, 0.5), then a jump to 2 at a repeated t:
        // ∫ (f − r)² = 1/24 + 2 over a window of 1
        let f: Vec<(f64, f64)> = (0..=1000).map(|k| (0.001 * k as f64, 0.0)).collect();
        let r = [(0.0, 0.0), (0.5, 0.5), (0.5, 2.0), (1.0, 2.0)];
        let exact = (1.0 / 24.0 + 2.0f64).sqrt();
        let rule = PeakRule::default();
        assert_close(pressure_error(&f, &r, (0.0, 1.0), &rule).expect("overlap").rms, exact, 1e-12);
        assert_close(pressure_error(&r, &f, (0.0, 1.0), &rule).expect("overlap").rms, exact, 1e-12);
        // three samples of a line against a thousand of the same line moved up by 0.1
        let line = [(0.0, 0.0), (0.3, 0.3), (1.0, 1.0)];
        let above: Vec<(f64, f64)> = (0..=1000).map(|k| (0.001 * k as f64, 0.001 * k as f64 + 0.1)).collect();
        assert_close(pressure_error(&line, &above, (0.0, 1.0), &rule).expect("overlap").rms, 0.1, 1e-12);
    }

    #[test]
    fn correlation_and_window_bounds() {
        let t: Vec<f64> = (0..=100).map(|k| 0.01 * k as f64).collect();
        let f: Vec<(f64, f64)> = t.iter().map(|&t| (t, t * t)).collect();
        let up: Vec<(f64, f64)> = f.iter().map(|&(t, v)| (t, 2.0 * v + 1.0)).collect();
        let down: Vec<(f64, f64)> = f.iter().map(|&(t, v)| (t, -v)).collect();
        let rule = PeakRule::default();
        assert_close(pressure_error(&f, &up, (0.0, 1.0), &rule).expect("overlap").correlation, 1.0, 1e-12);
        assert_close(pressure_error(&f, &down, (0.0, 1.0), &rule).expect("overlap").correlation, -1.0, 1e-12);
        let part = pressure_error(&f[..50], &up, (0.2, 2.0), &rule).expect("overlap");
        assert_eq!(part.window, (0.2, 0.49), "the window is clipped to both series");
        assert_eq!(pressure_error(&f, &up, (1.5, 2.0), &rule), None);
        let gap = [(0.0, f64::NAN), (0.5, 1.0), (1.0, 1.0)];
        assert_eq!(pressure_error(&gap, &up, (0.0, 1.0), &rule).expect("overlap").window, (0.5, 1.0));
    }
}

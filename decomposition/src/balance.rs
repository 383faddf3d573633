//! The face arithmetic of the measured-time load balancer (DESIGN §6, [FN17]): column
//! x-faces move to equalise column times, then the y-faces inside each column to equalise
//! its pieces' times. Nothing here measures anything; it maps (cuts, times) to new cuts.
//!
//! One axis segment has pieces k = 0..n over cells c_k..c_{k+1}, with c_0 and c_n fixed.
//! ```text
//! model      ΔT_k ≈ r_k Δc_{k+1} − l_k Δc_k, l_k, r_k > 0 the cost per cell at the
//!            piece's left and right face; start l_k = r_k = T_k / w_k          [FN17 §3]
//! secant     δ = (T_k − T'_k) − (r_k dr − l_k dl), dl = c_k − c'_k, dr = c_{k+1} − c'_{k+1}
//!            r_k += ω δ dr / (dl² + dr²), l_k −= ω δ dl / (dl² + dr²), ω = 1/2   [Sch70]
//!            skipped if ω = 1 would leave [1/4, 4] × T_k / w_k; then clamped into it
//! residual   f_j = T_{j−1} − T_j for the interior faces j = 1..n−1
//! Jacobian   ∂f_j/∂c_{j−1} = −l_{j−1}, ∂f_j/∂c_j = r_{j−1} + l_j, ∂f_j/∂c_{j+1} = −r_j
//! step       J Δ = −f (Thomas); c_j += clamp(damping Δ_j, ±max_move), rounded to a
//!            face, then ordered with every piece at least min_width cells wide; taken
//!            (or a half, a quarter of it) only if the model predicts max_k T_k falls
//!            by 1 % of the mean, and not back to the cuts last left while those
//!            measured no better; no step at all while max/mean − 1 < tolerance
//! ```
//! [Sch70] Schubert, *Modification of a quasi-Newton method for nonlinear equations with a
//! sparse Jacobian*, Math. Comp. 24 (1970): Broyden's update restricted to the nonzeros of
//! a row, here the two faces a piece's time depends on.

use crate::SliceGrid;

/// Limits of one rebalance, in cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Narrowest piece; a piece must hold its neighbours' halo, one cell (0 counts as 1).
    pub min_width: usize,
    /// Largest move of one face in one rebalance: particles migrate at most this far.
    pub max_move: usize,
    /// Fraction of the quasi-Newton step taken, in (0, 1]: measured times are noisy.
    pub damping: f64,
    /// Imbalance (max/mean − 1 of the pieces' times) below which the faces of a segment
    /// stay: measured times scatter by a few per cent from window to window, and faces
    /// that chase the scatter make the balance worse, not better.
    pub tolerance: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { min_width: 1, max_move: 4, damping: 0.7, tolerance: 0.0 }
    }
}

/// The secant estimates stay within this factor of the piece's mean cost per cell. A
/// measured change also holds the load moving by itself and noise, which no face model
/// explains: a secant update that would leave this range is skipped, not clamped, since
/// after a one-cell move it says more about the drift than about the faces.
const SENSITIVITY_RANGE: f64 = 4.0;

/// Fraction of the secant correction taken: the model moves half way towards reproducing
/// the last change, so one measurement spoiled by drift or noise cannot flip a face far.
const SECANT_RELAXATION: f64 = 0.5;

/// A piece that measured (almost) nothing still costs this fraction of the segment's mean
/// per cell, so that the Jacobian stays nonsingular and its faces take bounded steps.
const MIN_COST_FRACTION: f64 = 1e-2;

/// The least predicted gain in the slowest piece's time, as a fraction of the mean time,
/// for which faces move (the balancer's dead band).
const MIN_GAIN: f64 = 0.01;

/// Quasi-Newton state of the faces of one axis segment (n pieces, n − 1 movable faces).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Faces {
    /// (l_k, r_k) of every piece: cost per cell at its left and right face.
    sensitivities: Vec<(f64, f64)>,
    /// Cuts and times given at the last update, which the next secant compares against.
    last: Option<(Vec<usize>, Vec<f64>)>,
    /// The cuts the faces last moved away from, and their slowest piece's time: the faces
    /// do not go back to them while they measured no better than the present (a layer no
    /// cut can split is not swapped back and forth). Kept while the faces stay.
    left: Option<(Vec<usize>, f64)>,
}

impl Faces {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the history (next update starts again from T/width).
    pub fn reset(&mut self) {
        self.last = None;
        self.left = None;
    }

    /// New cuts (same length; first 0 and last = cells unchanged) from `cuts` and the
    /// measured `times` (one per piece).
    ///
    /// The cuts come back unchanged, with nothing recorded, when the input is no split
    /// (cuts not strictly increasing, or not one time per piece), when the times are all
    /// zero, negative or non-finite, and when n pieces of `min_width` do not fit.
    pub fn update(&mut self, cuts: &[usize], times: &[f64], limits: &Limits) -> Vec<usize> {
        let n = times.len();
        let min_width = limits.min_width.max(1);
        let is_split = n >= 1 && cuts.len() == n + 1 && cuts.windows(2).all(|w| w[0] < w[1]);
        let measured = times.iter().all(|t| t.is_finite() && *t >= 0.0) && times.iter().any(|&t| t > 0.0);
        if !is_split || !measured || n.saturating_mul(min_width) > cuts[n] - cuts[0] {
            return cuts.to_vec();
        }
        if imbalance(times) < limits.tolerance {
            self.last = Some((cuts.to_vec(), times.to_vec()));
            return cuts.to_vec();
        }
        self.estimate(cuts, times);
        let step = self.newton_step(times);
        let mut new = self.safeguarded(cuts, times, &step, limits, min_width);
        let slowest = |t: &[f64]| t.iter().fold(0.0_f64, |m, &x| m.max(x));
        if let Some((c, t)) = &self.left
            && *c == new
            && *t >= slowest(times)
        {
            new = cuts.to_vec();
        }
        if new != cuts {
            self.left = Some((cuts.to_vec(), slowest(times)));
        }
        self.last = Some((cuts.to_vec(), times.to_vec()));
        new
    }

    /// The placed step, or a shorter one, that the model predicts lowers the slowest
    /// piece's time by at least [`MIN_GAIN`] of the mean; else the cuts as they are. On a
    /// coarse grid one cell layer can weigh more than the imbalance it would fix, and noisy
    /// times would otherwise swap a layer back and forth between two pieces.
    fn safeguarded(
        &self,
        cuts: &[usize],
        times: &[f64],
        step: &[f64],
        limits: &Limits,
        min_width: usize,
    ) -> Vec<usize> {
        let n = times.len();
        let slowest = |t: &[f64]| t.iter().fold(0.0_f64, |m, &x| m.max(x));
        let now = slowest(times);
        let margin = MIN_GAIN * times.iter().sum::<f64>() / n as f64;
        for scale in [1.0, 0.5, 0.25] {
            let scaled: Vec<f64> = step.iter().map(|d| d * scale).collect();
            let new = place(cuts, &scaled, limits, min_width);
            if new == cuts {
                break;
            }
            let predicted: Vec<f64> = (0..n)
                .map(|k| {
                    let (l, r) = self.sensitivities[k];
                    let dl = new[k] as f64 - cuts[k] as f64;
                    let dr = new[k + 1] as f64 - cuts[k + 1] as f64;
                    times[k] + r * dr - l * dl
                })
                .collect();
            if slowest(&predicted) < now - margin {
                return new;
            }
        }
        cuts.to_vec()
    }

    /// (l_k, r_k) of every piece: from T/width without usable history, else secant-updated.
    fn estimate(&mut self, cuts: &[usize], times: &[f64]) {
        let n = times.len();
        let floor = MIN_COST_FRACTION * times.iter().sum::<f64>() / (cuts[n] - cuts[0]) as f64;
        let per_cell = |k: usize| (times[k] / (cuts[k + 1] - cuts[k]) as f64).max(floor);
        let Self { sensitivities, last, .. } = self;
        let history = last
            .as_ref()
            .filter(|(c, _)| c.len() == cuts.len() && c[0] == cuts[0] && c[n] == cuts[n] && sensitivities.len() == n);
        let Some((old_cuts, old_times)) = history else {
            *sensitivities = (0..n).map(|k| (per_cell(k), per_cell(k))).collect();
            return;
        };
        for (k, (l, r)) in sensitivities.iter_mut().enumerate() {
            let dl = cuts[k] as f64 - old_cuts[k] as f64;
            let dr = cuts[k + 1] as f64 - old_cuts[k + 1] as f64;
            let norm = dl * dl + dr * dr;
            let (lo, hi) = (per_cell(k) / SENSITIVITY_RANGE, per_cell(k) * SENSITIVITY_RANGE);
            if norm > 0.0 {
                let resid = (times[k] - old_times[k]) - (*r * dr - *l * dl); // [Sch70]
                let (new_l, new_r) = (*l - resid * dl / norm, *r + resid * dr / norm);
                if (lo..=hi).contains(&new_l) && (lo..=hi).contains(&new_r) {
                    *l += SECANT_RELAXATION * (new_l - *l);
                    *r += SECANT_RELAXATION * (new_r - *r);
                }
            }
            *l = l.clamp(lo, hi);
            *r = r.clamp(lo, hi);
        }
    }

    /// Δ of the interior faces from J Δ = −f; the diagonal step where a pivot fails.
    fn newton_step(&self, times: &[f64]) -> Vec<f64> {
        let s = &self.sensitivities;
        let m = times.len() - 1;
        // row i is face j = i + 1: sub −l_{j−1}, diagonal r_{j−1} + l_j, super −r_j
        let sub = |i: usize| -s[i].0;
        let diag = |i: usize| s[i].1 + s[i + 1].0;
        let sup = |i: usize| -s[i + 1].1;
        let rhs = |i: usize| -(times[i] - times[i + 1]);
        let mut c = vec![0.0; m];
        let mut d = vec![0.0; m];
        for i in 0..m {
            let (a, prev_c, prev_d) = if i == 0 { (0.0, 0.0, 0.0) } else { (sub(i), c[i - 1], d[i - 1]) };
            let pivot = diag(i) - a * prev_c;
            if !(pivot.is_finite() && pivot > 0.0) {
                return (0..m).map(|i| rhs(i) / diag(i)).collect();
            }
            c[i] = if i + 1 < m { sup(i) / pivot } else { 0.0 };
            d[i] = (rhs(i) - a * prev_d) / pivot;
        }
        for i in (0..m.saturating_sub(1)).rev() {
            d[i] -= c[i] * d[i + 1];
        }
        d
    }
}

/// Damped, limited, rounded steps, then order and width: a forward pass pushes faces up to
/// `min_width` past the one before, a backward pass down below the one after. When `cuts`
/// already have that width every face stays within `max_move` of where it was.
fn place(cuts: &[usize], step: &[f64], limits: &Limits, min_width: usize) -> Vec<usize> {
    let n = cuts.len() - 1;
    let (first, last) = (cuts[0], cuts[n]);
    let max_move = limits.max_move as f64;
    let mut new = cuts.to_vec();
    for j in 1..n {
        let s = (limits.damping * step[j - 1]).clamp(-max_move, max_move);
        let s = if s.is_finite() { s } else { 0.0 };
        new[j] = (cuts[j] as f64 + s).round().clamp(first as f64, last as f64) as usize;
    }
    for j in 1..n {
        new[j] = new[j].max(new[j - 1] + min_width);
    }
    for j in (1..n).rev() {
        new[j] = new[j].min(new[j + 1] - min_width);
    }
    new
}

/// Faces of a whole slice grid: one `Faces` for the x-faces, one per column for its y-faces
/// (serialisable: a checkpoint keeps the secant history).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct GridBalancer {
    x: Faces,
    y: Vec<Faces>,
    /// x cuts of the grid given at the last rebalance: a column whose x range changed since
    /// measured its pieces' times on other cells, so its y secant history is void.
    last_x_cuts: Vec<usize>,
}

impl GridBalancer {
    pub fn new(columns: usize) -> Self {
        Self { x: Faces::new(), y: vec![Faces::new(); columns], last_x_cuts: Vec::new() }
    }

    /// The slice grid after one rebalance of `grid` under `times` (one per subdomain, in
    /// the grid's order). In 2-D only x moves. A wrong number of times leaves it unchanged.
    pub fn rebalance<const D: usize>(&mut self, grid: &SliceGrid<D>, times: &[f64], limits: &Limits) -> SliceGrid<D> {
        if times.len() != grid.len() {
            return grid.clone();
        }
        let columns = grid.columns();
        self.y.resize_with(columns, Faces::new);
        let mut pieces = Vec::with_capacity(columns);
        let mut first = 0;
        for col in 0..columns {
            let n = grid.y_cuts(col).len() - 1;
            pieces.push(&times[first..first + n]);
            first += n;
        }
        let col_times: Vec<f64> = pieces.iter().map(|t| t.iter().sum()).collect();
        let x_cuts = self.x.update(grid.x_cuts(), &col_times, limits);
        let same_columns = self.last_x_cuts.len() == grid.x_cuts().len();
        // a 2-D column is the single piece [0, 1], which no update moves
        let y_cuts = (0..columns)
            .map(|col| {
                if !same_columns || self.last_x_cuts[col..col + 2] != grid.x_cuts()[col..col + 2] {
                    self.y[col].reset();
                }
                self.y[col].update(grid.y_cuts(col), pieces[col], limits)
            })
            .collect();
        self.last_x_cuts = grid.x_cuts().to_vec();
        SliceGrid::from_cuts(grid.dims(), x_cuts, y_cuts).unwrap_or_else(|_| grid.clone())
    }
}

/// max/mean − 1 of `times` (0 for an empty or all-zero slice).
pub fn imbalance(times: &[f64]) -> f64 {
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    if mean > 0.0 { times.iter().fold(0.0, |m: f64, &t| m.max(t)) / mean - 1.0 } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CellBox, for_each_cell};

    const LIMITS: Limits = Limits { min_width: 1, max_move: 12, damping: 0.7, tolerance: 0.0 };

    /// Σ f over the cells of a box.
    fn box_sum<const D: usize>(b: CellBox<D>, f: &impl Fn([usize; D]) -> f64) -> f64 {
        let mut size = [0; D];
        for k in 0..D {
            size[k] = b.hi[k] - b.lo[k];
        }
        let mut sum = 0.0;
        for_each_cell(size, &mut [0; D], &mut |c| {
            let mut cell = c;
            for k in 0..D {
                cell[k] += b.lo[k];
            }
            sum += f(cell);
        });
        sum
    }

    /// T_s: the cost summed over the cells subdomain s owns.
    fn times<const D: usize>(grid: &SliceGrid<D>, cost: &impl Fn([usize; D]) -> f64) -> Vec<f64> {
        (0..grid.len()).map(|s| box_sum(grid.owned(s), cost)).collect()
    }

    /// Synthetic particles: an integer count per cell.
    fn particles<const D: usize>(c: [usize; D]) -> f64 {
        ((c[0] * 7 + c[1] * 3) % 5) as f64
    }

    /// Every axis segment: cuts strictly increasing from 0 to cells, pieces ≥ min_width,
    /// faces moved ≤ max_move; and the subdomains' particles add up to the grid's.
    fn check_invariants<const D: usize>(before: &SliceGrid<D>, after: &SliceGrid<D>, limits: &Limits) {
        let dims = after.dims();
        let mut segments = vec![(before.x_cuts(), after.x_cuts(), dims[0])];
        if D == 3 {
            segments.extend((0..after.columns()).map(|c| (before.y_cuts(c), after.y_cuts(c), dims[1])));
        }
        for (old, new, cells) in segments {
            assert_eq!((new.len(), new[0], new[new.len() - 1]), (old.len(), 0, cells), "{new:?}");
            assert!(new.windows(2).all(|w| w[1] >= w[0] + limits.min_width.max(1)), "{new:?}");
            assert!(old.iter().zip(new).all(|(a, b)| a.abs_diff(*b) <= limits.max_move), "{old:?} → {new:?}");
        }
        let total = box_sum(CellBox { lo: [0; D], hi: dims }, &particles);
        assert_eq!(times(after, &particles).iter().sum::<f64>(), total);
    }

    /// `rounds` rebalances under `cost(round, cell)`, checking the invariants at each; the
    /// imbalance of the times the next rebalance would be given, after every one.
    fn run<const D: usize>(
        mut grid: SliceGrid<D>,
        rounds: usize,
        limits: &Limits,
        cost: impl Fn(usize, [usize; D]) -> f64,
    ) -> (SliceGrid<D>, Vec<f64>) {
        let mut balancer = GridBalancer::new(grid.columns());
        let mut history = Vec::new();
        for round in 0..rounds {
            let next = balancer.rebalance(&grid, &times(&grid, &|c| cost(round, c)), limits);
            check_invariants(&grid, &next, limits);
            grid = next;
            history.push(imbalance(&times(&grid, &|c| cost(round + 1, c))));
        }
        (grid, history)
    }

    fn gaussian(x: f64, y: f64, (cx, cy): (f64, f64), sigma: f64) -> f64 {
        0.1 + (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * sigma * sigma)).exp()
    }

    fn grid_2d(cells: usize, columns: usize) -> SliceGrid<2> {
        SliceGrid::balanced([cells, 1], columns, 1, |_| 1.0).expect("equal-width columns")
    }

    fn grid_3d(columns: usize, pieces: usize) -> SliceGrid<3> {
        SliceGrid::balanced([120, 120, 2], columns, pieces, |_| 1.0).expect("equal-width pieces")
    }

    fn show(name: &str, history: &[f64]) {
        let percent: Vec<String> = history.iter().map(|i| format!("{:.1}", 100.0 * i)).collect();
        eprintln!("{name}: imbalance % per rebalance: {}", percent.join(" "));
    }

    /// A Gaussian load on a 0.1 floor, off centre: ≤ 3 % after 10 rebalances, with
    /// max_move 12 on 200 cells (2-D, 4 columns) and 120 × 120 cells (3-D, 2 × 2 and 3 × 2).
    #[test]
    fn gaussian_load_balances_within_ten_rebalances() {
        let (_, h) = run(grid_2d(200, 4), 10, &LIMITS, |_, c| gaussian(c[0] as f64, 0.0, (75.0, 0.0), 25.0));
        show("gaussian 2-D 4", &h);
        assert!(h[9] <= 0.03, "{h:?}");
        for (columns, pieces) in [(2, 2), (3, 2)] {
            let cost = |_, c: [usize; 3]| gaussian(c[0] as f64, c[1] as f64, (50.0, 70.0), 25.0);
            let (_, h) = run(grid_3d(columns, pieces), 10, &LIMITS, cost);
            show(&format!("gaussian 3-D {columns}×{pieces}"), &h);
            assert!(h[9] <= 0.03, "{h:?}");
        }
    }

    /// Cost 1 on one half and 10 on the other: ≤ 3 % after 10 rebalances (max_move 12).
    #[test]
    fn step_load_balances_within_ten_rebalances() {
        let (_, h) = run(grid_2d(200, 4), 10, &LIMITS, |_, c| if c[0] < 100 { 1.0 } else { 10.0 });
        show("step 2-D 4", &h);
        assert!(h[9] <= 0.03, "{h:?}");
        let cost = |_, c: [usize; 3]| if c[0] + c[1] < 120 { 1.0 } else { 10.0 };
        let (_, h) = run(grid_3d(2, 2), 10, &LIMITS, cost);
        show("step 3-D 2×2", &h);
        assert!(h[9] <= 0.03, "{h:?}");
    }

    /// A Gaussian whose centre moves 1.5 cells per rebalance in 2-D (400 cells, σ = 50) and
    /// (1, 1) cell in 3-D (120 × 120, 2 × 2), from the grid balanced for its first position,
    /// max_move 12: after 10 rebalances of warm-up every later one stays ≤ 6 % (2-D) and
    /// ≤ 9 % (3-D); the worst measured are 5.0 % and 7.6 %. Each rebalance is given times
    /// one move behind the load, and in 3-D one cell of move is about 2.7 % of a piece along
    /// each of x and y, so the x and y lags add (an exact re-cut of the current load, which
    /// no measured balancer has, still leaves up to 2.5 % at this resolution).
    #[test]
    fn moving_gaussian_is_tracked() {
        let cost = |round: usize, c: [usize; 2]| gaussian(c[0] as f64, 0.0, (100.0 + 1.5 * round as f64, 0.0), 50.0);
        let start = SliceGrid::balanced([400, 1], 4, 1, |c| cost(0, c)).expect("balanced columns");
        let (_, h) = run(start, 60, &LIMITS, cost);
        show("moving gaussian 2-D 4", &h);
        let late = h[10..].iter().fold(0.0, |m: f64, &i| m.max(i));
        let cost = |round: usize, c: [usize; 3]| {
            gaussian(c[0] as f64, c[1] as f64, (30.0 + round as f64, 40.0 + round as f64), 25.0)
        };
        let start = SliceGrid::balanced([120, 120, 2], 2, 2, |c| cost(0, c)).expect("balanced pieces");
        let (_, h3) = run(start, 50, &LIMITS, cost);
        show("moving gaussian 3-D 2×2", &h3);
        let late3 = h3[10..].iter().fold(0.0, |m: f64, &i| m.max(i));
        eprintln!("moving gaussian: worst after warm-up {:.1} % (2-D), {:.1} % (3-D)", 100.0 * late, 100.0 * late3);
        assert!(late <= 0.06 && late3 <= 0.09);
    }

    /// Three particles per cell, each twenty-one times as costly in the band 160..240:
    /// balancing the counts reaches equal counts and leaves the cost far out of balance
    /// (> 30 %); balancing the cost reaches ≤ 3 % (max_move 12, 20 rebalances).
    /// On a coarse grid (a cell layer is 5 % of the work) noise of ±4 % in the measured
    /// times is no reason to move: from a balanced start the faces never move, and from an
    /// unbalanced one they reach the balanced cut and then stay (damping and rounding to
    /// whole cells make a dead band of 0.7 cell).
    #[test]
    fn noise_on_a_coarse_grid_does_not_swap_layers() {
        let noisy = |t: [f64; 2], round: usize| {
            let e = if round.is_multiple_of(2) { 0.04 } else { -0.04 };
            vec![t[0] * (1.0 + e), t[1] * (1.0 - e)]
        };
        for start in [10, 6] {
            let mut faces = Faces::new();
            let mut cuts = vec![0, start, 20];
            let mut moves_after_arrival = 0;
            for round in 0..30 {
                let times = noisy([cuts[1] as f64, (20 - cuts[1]) as f64], round);
                let next = faces.update(&cuts, &times, &LIMITS);
                if cuts[1] == 10 && next != cuts {
                    moves_after_arrival += 1;
                }
                cuts = next;
            }
            eprintln!("start {start}: face at {} after 30 noisy rebalances", cuts[1]);
            assert_eq!(cuts[1], 10, "start {start}");
            assert_eq!(moves_after_arrival, 0, "start {start}: the balanced face moved on noise");
        }
    }

    /// One heavy cell layer (10× the others) that no cut can split: the best cut leaves
    /// 14 against 5. Without the safeguard the rounded Newton step jumps the layer back
    /// and forth; with it the face settles at a cut and stays, the slowest piece no worse
    /// than with the layer on the lighter side.
    #[test]
    fn an_unsplittable_layer_is_not_swapped_back_and_forth() {
        let cost = |c: usize| if c == 4 { 10.0 } else { 1.0 };
        let times = |cut: usize| vec![(0..cut).map(cost).sum::<f64>(), (cut..10).map(cost).sum::<f64>()];
        let mut faces = Faces::new();
        let mut cuts = vec![0, 2, 10];
        let mut visited = Vec::new();
        for _ in 0..30 {
            cuts = faces.update(&cuts, &times(cuts[1]), &LIMITS);
            visited.push(cuts[1]);
        }
        eprintln!("face positions: {visited:?}");
        let late = &visited[10..];
        assert!(late.iter().all(|&c| c == late[0]), "the face keeps moving: {late:?}");
        let slowest = times(late[0]).iter().fold(0.0_f64, |m, &t| m.max(t));
        assert!(slowest <= 15.0, "slowest piece {slowest} at cut {}", late[0]);
    }

    /// Within the tolerance nothing moves; past it the faces move and stop once inside.
    #[test]
    fn faces_stay_within_the_tolerance() {
        let limits = Limits { tolerance: 0.05, ..LIMITS };
        let mut faces = Faces::new();
        assert_eq!(faces.update(&[0, 10, 20], &[10.4, 9.6], &limits), vec![0, 10, 20], "4 % stays");
        let mut cuts = vec![0, 4, 20];
        for _ in 0..10 {
            cuts = faces.update(&cuts, &[cuts[1] as f64, (20 - cuts[1]) as f64], &limits);
        }
        let t = [cuts[1] as f64, (20 - cuts[1]) as f64];
        assert!(imbalance(&t) < 0.05 && cuts[1] != 4, "cut at {} leaves {:.3}", cuts[1], imbalance(&t));
    }

    #[test]
    fn balancing_counts_is_not_balancing_cost() {
        let count = |_: [usize; 2]| 3.0;
        let cost = |c: [usize; 2]| count(c) * if (160..240).contains(&c[0]) { 21.0 } else { 1.0 };
        let start = SliceGrid::from_cuts([400, 1], vec![0, 80, 200, 320, 400], vec![]).expect("cuts");
        let (by_count, h) = run(start.clone(), 20, &LIMITS, |_, c| count(c));
        assert!(h[19] <= 0.03, "counts {h:?}");
        let cost_imbalance = imbalance(&times(&by_count, &cost));
        eprintln!("balanced counts {:?}: cost imbalance {:.0} %", by_count.x_cuts(), 100.0 * cost_imbalance);
        assert!(cost_imbalance > 0.30);
        let (by_cost, h) = run(start, 20, &LIMITS, |_, c| cost(c));
        show("band cost 2-D 4", &h);
        eprintln!("balanced cost {:?}", by_cost.x_cuts());
        assert!(h[19] <= 0.03, "cost {h:?}");
    }

    #[test]
    fn edge_cases_leave_the_cuts_alone() {
        let mut faces = Faces::new();
        assert_eq!(faces.update(&[0, 10], &[5.0], &LIMITS), vec![0, 10], "one piece");
        assert_eq!(faces.update(&[0, 3, 10], &[0.0, 0.0], &LIMITS), vec![0, 3, 10], "all zero");
        assert_eq!(faces.update(&[0, 3, 10], &[1.0, f64::NAN], &LIMITS), vec![0, 3, 10], "not finite");
        assert_eq!(faces.update(&[0, 3, 10], &[1.0], &LIMITS), vec![0, 3, 10], "one time short");
        let wide = Limits { min_width: 4, ..LIMITS };
        assert_eq!(faces.update(&[0, 3, 6, 9], &[1.0, 2.0, 3.0], &wide), vec![0, 3, 6, 9], "3 × 4 > 9 cells");
        // uniform cost on equal widths: balanced already, nothing moves in either dimension
        let grid = grid_3d(3, 2);
        let (after, h) = run(grid.clone(), 5, &LIMITS, |_, _| 1.0);
        assert_eq!((after, h), (grid, vec![0.0; 5]));
        let grid = grid_2d(200, 4);
        let (after, _) = run(grid.clone(), 5, &LIMITS, |_, _| 1.0);
        assert_eq!(after, grid);
        assert_eq!(GridBalancer::new(4).rebalance(&grid, &[1.0, 2.0], &LIMITS), grid, "times of 2 of 4");
    }

    #[test]
    fn imbalance_is_max_over_mean_minus_one() {
        assert_eq!(imbalance(&[]), 0.0);
        assert_eq!(imbalance(&[0.0, 0.0]), 0.0);
        assert_eq!(imbalance(&[2.0, 2.0, 2.0]), 0.0);
        assert_eq!(imbalance(&[1.0, 2.0, 3.0]), 0.5);
        assert_eq!(imbalance(&[4.0]), 0.0);
    }
}

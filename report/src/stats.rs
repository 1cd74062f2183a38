//! Statistics for learning claims made from few runs, as rliable does (Agarwal et al.,
//! 2021, "Deep Reinforcement Learning at the Edge of the Statistical Precipice"): the
//! interquartile mean and its stratified bootstrap confidence interval.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Bootstrap resamples drawn for a confidence interval.
pub const BOOTSTRAP_REPS: usize = 2_000;

/// The interquartile mean: the mean of the middle half of `values`, after dropping the
/// lowest and the highest quarter (`floor(n / 4)` each, scipy's `trim_mean(x, 0.25)`,
/// which rliable uses). NaN for no values.
pub fn iqm(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = sorted.len() / 4;
    let middle = &sorted[cut..sorted.len() - cut];
    middle.iter().sum::<f64>() / middle.len() as f64
}

/// A `level` (e.g. 0.95) percentile confidence interval of `statistic` over the pooled
/// `strata` (rliable: one stratum per task, each holding its runs' scores), from
/// [`BOOTSTRAP_REPS`] resamples that draw each stratum's values with replacement within
/// the stratum. Deterministic for a `seed`. (NaN, NaN) when there is nothing to resample.
pub fn stratified_bootstrap_ci(
    strata: &[Vec<f64>],
    statistic: impl Fn(&[f64]) -> f64,
    level: f64,
    seed: u64,
) -> (f64, f64) {
    if strata.iter().all(Vec::is_empty) {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pooled = Vec::new();
    let mut estimates: Vec<f64> = (0..BOOTSTRAP_REPS)
        .map(|_| {
            pooled.clear();
            for stratum in strata.iter().filter(|s| !s.is_empty()) {
                pooled.extend(
                    (0..stratum.len()).map(|_| stratum[rng.random_range(0..stratum.len())]),
                );
            }
            statistic(&pooled)
        })
        .collect();
    estimates.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        let i = (q * (estimates.len() - 1) as f64).round() as usize;
        estimates[i.min(estimates.len() - 1)]
    };
    let tail = (1.0 - level) / 2.0;
    (quantile(tail), quantile(1.0 - tail))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_iqm_drops_the_outer_quarters() {
        assert_eq!(iqm(&[0.0, 1.0, 2.0, 3.0]), 1.5);
        // n = 8: the lowest two and the highest two go.
        assert_eq!(iqm(&[100.0, 0.0, 2.0, 3.0, 4.0, 5.0, -100.0, 50.0]), 3.5);
        assert_eq!(iqm(&[7.0]), 7.0);
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn the_interval_holds_the_estimate_narrows_with_more_runs_and_repeats_by_seed() {
        let few: Vec<f64> = (0..5).map(|i| f64::from(i) / 4.0).collect();
        let many: Vec<f64> = (0..80).map(|i| f64::from(i % 5) / 4.0).collect();
        let (lo, hi) = stratified_bootstrap_ci(std::slice::from_ref(&few), iqm, 0.95, 1);
        assert!(lo <= iqm(&few) && iqm(&few) <= hi, "{lo} {hi}");
        assert!(lo < hi, "{lo} {hi}");
        let (lo_many, hi_many) = stratified_bootstrap_ci(&[many], iqm, 0.95, 1);
        assert!(
            hi_many - lo_many < hi - lo,
            "{lo_many}..{hi_many} vs {lo}..{hi}"
        );
        assert_eq!(
            stratified_bootstrap_ci(std::slice::from_ref(&few), iqm, 0.95, 1),
            (lo, hi)
        );
        // Strata are resampled apart: a constant stratum stays constant.
        let (lo, hi) =
            stratified_bootstrap_ci(&[vec![1.0; 6], vec![0.0; 6]], |v| v.iter().sum(), 0.95, 3);
        assert_eq!((lo, hi), (6.0, 6.0));
        let (lo, _) = stratified_bootstrap_ci(&[Vec::new()], iqm, 0.95, 1);
        assert!(lo.is_nan());
    }
}

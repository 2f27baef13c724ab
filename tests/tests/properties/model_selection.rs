//! Online model selection (`infeat::model_selection`, paper eq. 17): picks the
//! model that generated the data within one evaluation period, holds still
//! between equally good models, honours the dead band, survives NaN; the
//! shipped selection's summed evidence names the better predictor with a
//! posterior of 0.8 within 3 s, and a noisy burst does not switch it.

use infeat::model_selection::{ModelSelector, SelectorConfig, SelectorError, Switch};
use infeat_tests::Rng;
use proptest::prelude::*;

fn gaussian_log_pdf(y: f64, mean: f64, sd: f64) -> f64 {
    let z = (y - mean) / sd;
    -0.5 * z * z - sd.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
}

/// Log-likelihoods of one sample `y ~ N(means[truth], 1)` under candidates
/// `N(means[j], sds[j])`.
fn sample<const M: usize>(
    rng: &mut Rng,
    truth: usize,
    means: &[f64; M],
    sds: &[f64; M],
) -> [f64; M] {
    let y = means[truth] + rng.normal();
    std::array::from_fn(|j| gaussian_log_pdf(y, means[j], sds[j]))
}

fn config<const M: usize>(period: u16, threshold: f64, initial: usize) -> SelectorConfig<f64, M> {
    SelectorConfig {
        period,
        threshold,
        initial,
        ..SelectorConfig::default()
    }
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(64))]

    /// Whatever model is active, the one that generated the data takes over
    /// at the first evaluation (one period = one window here).
    #[test]
    fn selects_the_generating_model_within_one_period(
        truth in 0usize..3,
        initial in 0usize..3,
        seed in any::<u64>(),
    ) {
        let means = [0.0, 3.0, -3.0];
        let sds = [1.0, 1.0, 1.0];
        let mut selector = ModelSelector::<f64, 3, 20>::new(config(20, 0.1, initial)).expect("valid config");
        let mut rng = Rng::new(seed);
        let mut switches = Vec::new();
        for _ in 0..20 {
            if let Some(s) = selector.observe(&sample(&mut rng, truth, &means, &sds)) {
                switches.push(s);
            }
        }
        prop_assert_eq!(selector.active(), truth);
        prop_assert_eq!(switches.len(), usize::from(truth != initial));
        let posterior = selector.posterior();
        prop_assert!(posterior[truth] > 0.5, "{:?}", posterior);
        if let Some(switch) = switches.first() {
            prop_assert_eq!((switch.from, switch.to), (initial, truth));
            prop_assert!((switch.probability - posterior[truth]).abs() < 1e-12);
        }
        // And it stays there.
        for _ in 0..400 {
            selector.observe(&sample(&mut rng, truth, &means, &sds));
            prop_assert_eq!(selector.active(), truth);
        }
    }

    /// The posterior is a probability vector whatever the inputs, including
    /// values near the bound and non-finite ones.
    #[test]
    fn posterior_is_always_normalised(
        rows in prop::collection::vec(
            prop::array::uniform4(prop::num::f64::ANY), 1..60),
        period in 1u16..8,
    ) {
        let mut selector = ModelSelector::<f64, 4, 7>::new(config(period, 0.1, 0)).expect("valid config");
        for row in &rows {
            let switch = selector.observe(row);
            if let Some(Switch { to, probability, .. }) = switch {
                prop_assert!(probability.is_finite() && probability > 0.0);
                prop_assert_eq!(selector.active(), to);
            }
            let posterior = selector.posterior();
            let total: f64 = posterior.iter().sum();
            prop_assert!((total - 1.0).abs() < 1e-12, "{:?}", posterior);
            prop_assert!(posterior.iter().all(|p| (0.0..=1.0).contains(p)));
            prop_assert!(selector.log_posterior().iter().all(|l| l.is_finite() && *l <= 0.0));
            prop_assert!(selector.active() < 4);
        }
        prop_assert_eq!(selector.samples_seen(), rows.len() as u64);
    }
}

/// Two models that explain every sample almost equally well: the selector
/// must not chatter between them.
#[test]
fn equally_good_models_do_not_chatter() {
    let mut rng = Rng::new(3);
    let mut selector = ModelSelector::<f64, 2, 20>::new(config(20, 0.1, 0)).expect("valid config");
    let mut switches = 0;
    for _ in 0..20_000 {
        let y = rng.normal();
        let ll = [
            gaussian_log_pdf(y, 0.0, 1.0),
            gaussian_log_pdf(y, 0.02, 1.01),
        ];
        if selector.observe(&ll).is_some() {
            switches += 1;
        }
    }
    assert!(switches <= 1, "{switches} switches");
    let posterior = selector.posterior();
    assert!((posterior[0] - 0.5).abs() < 0.05, "{posterior:?}");
}

/// Constant likelihood ratios on either side of the 10 % dead band.
#[test]
fn switches_only_outside_the_dead_band() {
    for (ratio, switches) in [(1.05, false), (1.09, false), (1.11, true), (2.0, true)] {
        let mut selector =
            ModelSelector::<f64, 2, 10>::new(config(5, 0.1, 0)).expect("valid config");
        let ll = [0.0, f64::ln(ratio)];
        let mut first_switch = None;
        for n in 1..=100 {
            if selector.observe(&ll).is_some() && first_switch.is_none() {
                first_switch = Some(n);
            }
        }
        assert_eq!(first_switch.is_some(), switches, "ratio {ratio}");
        if switches {
            assert_eq!(first_switch, Some(5), "switches at the first evaluation");
            assert_eq!(selector.active(), 1);
        } else {
            assert_eq!(selector.active(), 0);
            // The posterior still reports that model 1 is (slightly) more likely.
            let p = selector.posterior();
            assert!((p[1] / p[0] - ratio).abs() < 1e-12, "{p:?}");
        }
    }
    // Threshold 0: any strict improvement switches, a tie never does.
    let mut selector = ModelSelector::<f64, 2, 4>::new(config(1, 0.0, 0)).expect("valid config");
    assert!(selector.observe(&[-1.0, -1.0]).is_none());
    assert!(selector.observe(&[-1.0, -1.0]).is_none());
    // Windows now [-1, -1, -1] vs [-1, -1, -1 + 1e-9]: medians tie, no switch.
    assert!(selector.observe(&[-1.0, -1.0 + 1e-9]).is_none());
    // [-1; 4] vs [-1, -1, -1 + 1e-9, -1 + 1e-9]: the even-window median favours model 1.
    let switch = selector
        .observe(&[-1.0, -1.0 + 1e-9])
        .expect("strictly better");
    assert_eq!((switch.from, switch.to), (0, 1));
}

/// Once the other model is better by more than the band, the switch back
/// happens; in between, the active model holds.
#[test]
fn hysteresis_holds_the_active_model_inside_the_band() {
    let mut selector = ModelSelector::<f64, 2, 4>::new(config(4, 0.1, 0)).expect("valid config");
    let observe_period = |s: &mut ModelSelector<f64, 2, 4>, ll: [f64; 2]| {
        (0..4).filter_map(|_| s.observe(&ll)).last()
    };
    assert!(observe_period(&mut selector, [0.0, 1.0]).is_some());
    assert_eq!(selector.active(), 1);
    // Model 0 now 5 % more likely: inside the band, no switch back.
    assert!(observe_period(&mut selector, [f64::ln(1.05), 0.0]).is_none());
    assert_eq!(selector.active(), 1);
    // 50 % more likely: switch back.
    let back = observe_period(&mut selector, [f64::ln(1.5), 0.0]).expect("switch back");
    assert_eq!((back.from, back.to), (1, 0));
}

#[test]
fn log_prior_shifts_the_posterior() {
    let cfg = SelectorConfig {
        period: 3,
        log_prior: [0.0, f64::ln(4.0)],
        ..SelectorConfig::default()
    };
    let mut selector = ModelSelector::<f64, 2, 3>::new(cfg).expect("valid config");
    assert!(
        (selector.posterior()[1] - 0.8).abs() < 1e-12,
        "prior before any evaluation"
    );
    // Likelihood 2:1 for model 0 against a 1:4 prior: posterior 2:4.
    for _ in 0..3 {
        selector.observe(&[f64::ln(2.0), 0.0]);
    }
    let p = selector.posterior();
    assert!(
        (p[0] - 1.0 / 3.0).abs() < 1e-12 && (p[1] - 2.0 / 3.0).abs() < 1e-12,
        "{p:?}"
    );
    // Model 1 leads on the prior alone, its samples explain the data worse:
    // no switch to it.
    assert_eq!(selector.active(), 0);
}

/// Posterior from the median, odd and even windows, checked by hand.
#[test]
fn posterior_uses_the_median_over_the_window() {
    // Odd window: one wild sample does not move the median.
    let mut selector = ModelSelector::<f64, 2, 5>::new(config(5, 0.1, 0)).expect("valid config");
    for ll in [
        [-1.0, -2.0],
        [-1.0, -2.0],
        [-1.0, 50.0],
        [-1.0, -2.0],
        [-1.0, -2.0],
    ] {
        selector.observe(&ll);
    }
    let expected = -1.0 - (f64::exp(-1.0) + f64::exp(-2.0)).ln();
    assert!((selector.log_posterior()[0] - expected).abs() < 1e-12);
    assert_eq!(selector.active(), 0);

    // Even window: mean of the two middle log-likelihoods.
    let mut selector = ModelSelector::<f64, 2, 4>::new(config(4, 0.1, 0)).expect("valid config");
    for ll in [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 0.0]] {
        selector.observe(&ll);
    }
    let lp = selector.log_posterior();
    assert!((lp[0] - lp[1] - 1.5).abs() < 1e-12, "{lp:?}");

    // The window slides: after 4 more samples only they count.
    for _ in 0..4 {
        selector.observe(&[-3.0, 0.0]);
    }
    let lp = selector.log_posterior();
    assert!((lp[1] - lp[0] - 3.0).abs() < 1e-12, "{lp:?}");
}

/// Before the window fills, evaluations use the samples seen so far.
#[test]
fn evaluates_on_a_partial_window() {
    let mut selector = ModelSelector::<f64, 2, 50>::new(config(3, 0.1, 0)).expect("valid config");
    let results: Vec<_> = (0..3).map(|_| selector.observe(&[-5.0, -1.0])).collect();
    assert!(results[0].is_none() && results[1].is_none());
    let switch = results[2].expect("evaluated after `period` samples");
    assert_eq!(switch.to, 1);
    let expected = 1.0 / (1.0 + f64::exp(-4.0));
    assert!((switch.probability - expected).abs() < 1e-12);
}

/// NaN, −∞ and +∞ count as a sample the candidate cannot explain.
#[test]
fn non_finite_log_likelihoods_count_as_very_unlikely() {
    // A model that always fails is never selected, and nothing is poisoned.
    let mut selector = ModelSelector::<f64, 2, 10>::new(config(5, 0.1, 1)).expect("valid config");
    for n in 0..100 {
        let bad = [f64::NAN, f64::NEG_INFINITY, f64::INFINITY][n % 3];
        selector.observe(&[-50.0, bad]);
    }
    assert_eq!(selector.active(), 0);
    let p = selector.posterior();
    assert!(
        p.iter().all(|x| x.is_finite()) && (p[0] - 1.0).abs() < 1e-12,
        "{p:?}"
    );

    // The better model still wins with NaN in under half of its window.
    let mut selector = ModelSelector::<f64, 2, 9>::new(config(9, 0.1, 0)).expect("valid config");
    let mut rng = Rng::new(11);
    let mut last = None;
    for n in 0..9 {
        let good = if n % 3 == 0 {
            f64::NAN
        } else {
            -1.0 + 0.1 * rng.normal()
        };
        last = selector.observe(&[-3.0, good]).or(last);
    }
    assert_eq!(last.map(|s| s.to), Some(1));

    // f32, with a very negative but finite value clamped to the bound.
    let mut selector = ModelSelector::<f32, 2, 3>::new(SelectorConfig {
        period: 3,
        ..SelectorConfig::default()
    })
    .expect("valid config");
    for _ in 0..3 {
        selector.observe(&[-f32::MAX, f32::NAN]);
    }
    let p = selector.posterior();
    assert!(
        (p[0] - 0.5).abs() < 1e-6 && (p[1] - 0.5).abs() < 1e-6,
        "{p:?}"
    );
}

#[test]
fn reset_restores_the_initial_state() {
    let cfg = config::<3>(2, 0.1, 2);
    let fresh = ModelSelector::<f64, 3, 4>::new(cfg).expect("valid config");
    let mut selector = fresh.clone();
    for _ in 0..6 {
        selector.observe(&[0.0, -9.0, -9.0]);
    }
    assert_eq!(selector.active(), 0);
    assert_eq!(selector.samples_seen(), 6);
    selector.reset();
    assert_eq!(selector.active(), 2);
    assert_eq!(selector.samples_seen(), 0);
    assert_eq!(selector.posterior(), fresh.posterior());
    // Old samples are gone: one new period decides alone.
    for _ in 0..2 {
        selector.observe(&[-9.0, 0.0, -9.0]);
    }
    assert_eq!(selector.active(), 1);
    let p = selector.posterior();
    assert!(p[1] > 0.99, "{p:?}");
}

#[test]
fn invalid_configurations_are_rejected() {
    let base = SelectorConfig::<f64, 2>::default();
    assert_eq!(base.period, 20);
    assert_eq!(base.threshold, 0.1);
    assert_eq!(base.log_prior, [-f64::ln(2.0); 2]);
    let cases = [
        (
            SelectorConfig { period: 0, ..base },
            SelectorError::ZeroPeriod,
        ),
        (
            SelectorConfig {
                threshold: -0.1,
                ..base
            },
            SelectorError::InvalidThreshold,
        ),
        (
            SelectorConfig {
                threshold: f64::NAN,
                ..base
            },
            SelectorError::InvalidThreshold,
        ),
        (
            SelectorConfig {
                log_prior: [0.0, f64::NEG_INFINITY],
                ..base
            },
            SelectorError::InvalidLogPrior,
        ),
        (
            SelectorConfig { initial: 2, ..base },
            SelectorError::InvalidInitial,
        ),
        (
            SelectorConfig {
                log_likelihood_bound: 0.0,
                ..base
            },
            SelectorError::InvalidBound,
        ),
        (
            SelectorConfig {
                log_likelihood_bound: f64::INFINITY,
                ..base
            },
            SelectorError::InvalidBound,
        ),
        (
            SelectorConfig {
                influence_cap: -1.0,
                ..base
            },
            SelectorError::InvalidInfluenceCap,
        ),
        (
            SelectorConfig {
                evidence_discount: 1.0,
                ..base
            },
            SelectorError::InvalidDiscount,
        ),
    ];
    for (cfg, error) in cases {
        assert_eq!(
            ModelSelector::<f64, 2, 5>::new(cfg).err(),
            Some(error),
            "{cfg:?}"
        );
    }
    assert_eq!(
        ModelSelector::<f64, 2, 0>::new(base).err(),
        Some(SelectorError::EmptyWindow)
    );
    assert_eq!(
        ModelSelector::<f64, 0, 5>::new(SelectorConfig::default()).err(),
        Some(SelectorError::NoCandidates)
    );
}

/// The reference robot's selection ([`infeat::node::preset::selection`]):
/// summed evidence, each sample's say capped, a dead band of nats.
fn shipped() -> SelectorConfig<f64, 2> {
    infeat::node::preset::selection()
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(64))]

    /// One sample's density is dominated by measurement noise that enters
    /// every candidate alike (`common`, σ = 2 nats) and hides a small
    /// per-sample advantage `delta`: once one candidate has predicted
    /// best for 3 s (30 samples), the shipped selection has it active with
    /// a posterior of at least 0.8 (the paper's median weighs one sample's
    /// worth of it).
    #[test]
    fn the_pair_that_predicts_best_for_three_seconds_has_posterior_0_8(
        better in 0usize..2,
        delta in 0.5f64..1.0,
        seed in any::<u64>(),
    ) {
        let mut selector = ModelSelector::<f64, 2, 20>::new(SelectorConfig {
            initial: 1 - better,
            ..shipped()
        })
        .expect("valid config");
        let mut rng = Rng::new(seed);
        for _ in 0..30 {
            let common = 2.0 * rng.normal();
            let ll: [f64; 2] = std::array::from_fn(|j| {
                common + 0.2 * rng.normal() + if j == better { delta } else { 0.0 }
            });
            selector.observe(&ll);
        }
        prop_assert_eq!(selector.active(), better);
        let p = selector.posterior();
        prop_assert!(p[better] >= 0.8, "{:?}", p);
    }

    /// A burst of up to three samples that the active, better predictor
    /// explains far worse (a localisation outlier against its narrower
    /// density), anywhere in a long run: the selection never switches to
    /// the candidate that predicts worse over the window.
    #[test]
    fn a_noisy_burst_does_not_switch_to_the_worse_predictor(
        burst_at in 20usize..180,
        burst_len in 1usize..4,
        seed in any::<u64>(),
    ) {
        let mut selector = ModelSelector::<f64, 2, 20>::new(shipped()).expect("valid config");
        let mut rng = Rng::new(seed);
        for k in 0..200 {
            let common = 2.0 * rng.normal();
            let burst = (burst_at..burst_at + burst_len).contains(&k);
            let ll = if burst {
                [common - 20.0, common]
            } else {
                [common + 0.3 + 0.1 * rng.normal(), common + 0.1 * rng.normal()]
            };
            prop_assert_eq!(selector.observe(&ll), None, "switched at sample {}", k);
        }
        prop_assert_eq!(selector.active(), 0);
    }
}

/// A prior that ranks a candidate first does not switch to it while its
/// recent samples explain the data worse than the active one's.
#[test]
fn a_prior_alone_does_not_switch_to_a_worse_predictor() {
    let mut selector = ModelSelector::<f64, 2, 20>::new(SelectorConfig {
        log_prior: [0.0, 50.0],
        ..shipped()
    })
    .expect("valid config");
    for _ in 0..100 {
        assert_eq!(selector.observe(&[-1.0, -1.1]), None);
    }
    assert_eq!(selector.active(), 0);
    assert!(
        selector.posterior()[1] > 0.99,
        "the prior still ranks it first"
    );
}

/// The summed evidence ranks by the mean log density over the window, and
/// the influence cap bounds what one failed sample (NaN) tells.
#[test]
fn summed_evidence_and_the_influence_cap() {
    let mut selector = ModelSelector::<f64, 2, 4>::new(SelectorConfig {
        period: 4,
        evidence_discount: 0.0,
        ..shipped()
    })
    .expect("valid config");
    selector.observe(&[f64::NAN, 0.0]);
    assert_eq!(
        selector.latest(),
        Some([-2.0, 0.0]),
        "capped at 2 nats below the best"
    );
    for _ in 0..3 {
        selector.observe(&[0.0, 0.0]);
    }
    let p = selector.posterior();
    assert!((p[1] / p[0] - f64::exp(2.0)).abs() < 1e-9, "{p:?}");
    assert_eq!(selector.active(), 0, "2 nats are inside the dead band");
}

/// A small but lasting advantage (0.1 nats per sample) never crosses the
/// dead band within one window (2 nats of 4), but the discounted evidence
/// adds it up beyond the window and switches within 10 s.
#[test]
fn the_discounted_evidence_adds_up_a_lasting_advantage() {
    let run = |discount: f64| {
        let mut selector = ModelSelector::<f64, 2, 20>::new(SelectorConfig {
            evidence_discount: discount,
            ..shipped()
        })
        .expect("valid config");
        (1..=100).find(|_| selector.observe(&[-1.0, -0.9]).is_some())
    };
    assert_eq!(run(0.0), None);
    let at = run(infeat::node::preset::SELECTION_EVIDENCE_DISCOUNT).expect("a switch");
    assert!(at <= 100, "{at}");
}

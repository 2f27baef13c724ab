//! Property tests of `infeat::mlp` against an independent reference written
//! with plain loops over the documented parameter order.

use infeat::mlp::{FeatureMlp, Mlp, MlpError, Standardisation};
use infeat_tests::Rng;
use proptest::prelude::*;

/// Layer sizes `(out, in)` in order, as the module docs list them.
fn layer_shapes(inputs: usize, width: usize, inner: usize) -> Vec<(usize, usize)> {
    let mut shapes = vec![(width, inputs)];
    shapes.extend(std::iter::repeat_n((width, width), inner));
    shapes.push((1, width));
    shapes
}

/// Random parameters with moderate weights: uniform `±gain / sqrt(fan_in)`.
fn random_params(seed: u64, inputs: usize, width: usize, inner: usize, gain: f64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    let mut p = Vec::new();
    for (out, fan_in) in layer_shapes(inputs, width, inner) {
        let scale = gain / (fan_in as f64).sqrt();
        p.extend((0..out * fan_in).map(|_| scale * rng.symmetric()));
        p.extend((0..out).map(|_| 0.5 * rng.symmetric()));
    }
    p
}

struct Scaling {
    in_mean: Vec<f64>,
    in_std: Vec<f64>,
    out_mean: f64,
    out_std: f64,
}

fn random_scaling(seed: u64, inputs: usize) -> Scaling {
    let mut rng = Rng::new(seed ^ 0x5555);
    Scaling {
        in_mean: (0..inputs).map(|_| rng.symmetric()).collect(),
        in_std: (0..inputs)
            .map(|_| 0.2 + 1.8 * rng.symmetric().abs())
            .collect(),
        out_mean: 2.0 * rng.symmetric(),
        out_std: 0.2 + 2.0 * rng.symmetric().abs(),
    }
}

fn to_standardisation<const IN: usize>(s: &Scaling) -> Standardisation<f64, IN> {
    Standardisation::new(
        s.in_mean.clone().try_into().expect("IN means"),
        s.in_std.clone().try_into().expect("IN stds"),
        s.out_mean,
        s.out_std,
    )
    .expect("valid scaling")
}

/// The reference network: plain loops over `[out][in]` weights then biases.
/// Returns the output and every hidden unit's "active" flag.
fn reference(p: &[f64], s: &Scaling, x: &[f64], width: usize, inner: usize) -> (f64, Vec<bool>) {
    let inputs = x.len();
    let mut act: Vec<f64> = (0..inputs)
        .map(|i| (x[i] - s.in_mean[i]) / s.in_std[i])
        .collect();
    let mut offset = 0;
    let mut mask = Vec::new();
    let shapes = layer_shapes(inputs, width, inner);
    let last = shapes.len() - 1;
    for (k, (out, fan_in)) in shapes.into_iter().enumerate() {
        let w = &p[offset..offset + out * fan_in];
        let b = &p[offset + out * fan_in..offset + out * fan_in + out];
        offset += out * fan_in + out;
        let mut next = vec![0.0; out];
        for o in 0..out {
            let mut sum = b[o];
            for i in 0..fan_in {
                sum += w[o * fan_in + i] * act[i];
            }
            if k < last {
                mask.push(sum > 0.0);
                sum = sum.max(0.0);
            }
            next[o] = sum;
        }
        act = next;
    }
    assert_eq!(offset, p.len());
    (s.out_mean + s.out_std * act[0], mask)
}

fn feature_net(seed: u64, gain: f64) -> (Vec<f64>, Scaling, FeatureMlp<f64>) {
    let p = random_params(seed, 3, 20, 2, gain);
    let s = random_scaling(seed, 3);
    let net = FeatureMlp::from_params(&p, to_standardisation(&s)).expect("finite params");
    (p, s, net)
}

fn rel_close(a: f64, b: f64, rel: f64, floor: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(floor)
}

#[test]
fn parameter_count_is_the_papers() {
    assert_eq!(FeatureMlp::<f64>::PARAMS, 941);
    assert_eq!(FeatureMlp::<f32>::PARAMS, 941);
    assert_eq!(4 * FeatureMlp::<f64>::PARAMS, 3764);
    for (inputs, width, inner, n) in [
        (2usize, 5usize, 0usize, Mlp::<f64, 2, 5, 0>::PARAMS),
        (4, 7, 3, Mlp::<f64, 4, 7, 3>::PARAMS),
    ] {
        let counted: usize = layer_shapes(inputs, width, inner)
            .iter()
            .map(|(o, i)| o * i + o)
            .sum();
        assert_eq!(n, counted);
    }
}

#[test]
fn wrong_length_is_rejected_with_both_lengths() {
    let s = Standardisation::identity();
    for got in [0usize, 1, 940, 942, 2000] {
        let p = vec![0.1f64; got];
        assert_eq!(
            FeatureMlp::from_params(&p, s).err(),
            Some(MlpError::WrongLength { expected: 941, got })
        );
    }
    let net = FeatureMlp::from_params(&[0.1f64; 941], s).expect("941 finite params");
    let mut out = vec![7.0f64; 940];
    assert_eq!(
        net.write_params(&mut out),
        Err(MlpError::WrongLength {
            expected: 941,
            got: 940
        })
    );
    assert!(
        out.iter().all(|&v| v == 7.0),
        "write_params failed but wrote"
    );
}

#[test]
fn invalid_standardisation_is_rejected() {
    let ok = Standardisation::<f64, 3>::new([0.0; 3], [1.0; 3], 0.0, 1.0);
    assert!(ok.is_ok());
    let bad = [
        Standardisation::<f64, 3>::new([0.0; 3], [1.0, 0.0, 1.0], 0.0, 1.0),
        Standardisation::new([0.0; 3], [1.0, -1.0, 1.0], 0.0, 1.0),
        Standardisation::new([0.0; 3], [1.0; 3], 0.0, 0.0),
        Standardisation::new([0.0, f64::NAN, 0.0], [1.0; 3], 0.0, 1.0),
        Standardisation::new([0.0; 3], [1.0, f64::INFINITY, 1.0], 0.0, 1.0),
        Standardisation::new([0.0; 3], [1.0; 3], f64::NEG_INFINITY, 1.0),
        Standardisation::new([0.0; 3], [1.0; 3], 0.0, f64::NAN),
    ];
    for b in bad {
        assert_eq!(b, Err(MlpError::InvalidStandardisation));
    }
}

#[test]
fn load_params_error_leaves_the_model_unchanged() {
    let (_, _, mut net) = feature_net(3, 1.0);
    let before = net.clone();
    let mut p = vec![0.5f64; 941];
    p[500] = f64::NAN;
    assert_eq!(net.load_params(&p), Err(MlpError::NonFinite { index: 500 }));
    assert_eq!(
        net.load_params(&p[..10]),
        Err(MlpError::WrongLength {
            expected: 941,
            got: 10
        })
    );
    assert_eq!(net, before);
    p[500] = 0.5;
    assert_eq!(net.load_params(&p), Ok(()));
    assert_ne!(net, before);
}

#[test]
fn relu_derivative_at_exactly_zero_is_zero() {
    // y = 3 relu(2x - 1) + 0.5: kink at x = 0.5.
    let net = Mlp::<f64, 1, 1, 0>::from_params(&[2.0, -1.0, 3.0, 0.5], Standardisation::identity())
        .expect("valid");
    assert_eq!(net.forward_with_gradient(&[0.5]), (0.5, [0.0]));
    assert_eq!(net.forward_with_gradient(&[0.75]), (2.0, [6.0]));
    assert_eq!(net.forward_with_gradient(&[0.25]), (0.5, [0.0]));
}

#[test]
fn cast_reports_values_that_do_not_fit() {
    let mut p = vec![0.1f64; 941];
    p[77] = 1e300;
    let net = FeatureMlp::from_params(&p, Standardisation::identity()).expect("finite in f64");
    assert_eq!(
        net.cast::<f32>().err(),
        Some(MlpError::NonFinite { index: 77 })
    );
    let tiny = Standardisation::new([0.0; 3], [1.0, 1e-60, 1.0], 0.0, 1.0).expect("valid in f64");
    let net = FeatureMlp::from_params(&[0.1f64; 941], tiny).expect("valid");
    assert_eq!(
        net.cast::<f32>().err(),
        Some(MlpError::InvalidStandardisation)
    );
    // Round trip f64 -> f32 -> f64 keeps f32-representable values exactly.
    let net = FeatureMlp::from_params(&[0.25f64; 941], Standardisation::identity()).expect("valid");
    let back = net
        .cast::<f32>()
        .and_then(|n| n.cast::<f64>())
        .expect("representable");
    assert_eq!(back, net);
}

#[test]
fn errors_display_and_are_std_errors() {
    let errors = [
        MlpError::WrongLength {
            expected: 941,
            got: 3,
        },
        MlpError::NonFinite { index: 4 },
        MlpError::InvalidStandardisation,
    ];
    for e in errors {
        let boxed: Box<dyn std::error::Error> = Box::new(e);
        assert!(!boxed.to_string().is_empty());
    }
    assert!(errors[0].to_string().contains("941"));
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(256))]

    #[test]
    fn non_finite_parameters_are_rejected(index in 0usize..941, kind in 0u8..3, seed in any::<u64>()) {
        let mut p = random_params(seed, 3, 20, 2, 1.0);
        p[index] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][kind as usize];
        prop_assert_eq!(
            FeatureMlp::from_params(&p, Standardisation::identity()).err(),
            Some(MlpError::NonFinite { index })
        );
    }

    #[test]
    fn write_params_round_trips_bit_for_bit(seed in any::<u64>()) {
        let (p, _, net) = feature_net(seed, 1.0);
        let mut out = vec![0.0f64; 941];
        net.write_params(&mut out).expect("right length");
        prop_assert!(p.iter().zip(&out).all(|(a, b)| a.to_bits() == b.to_bits()));
        let again = FeatureMlp::from_params(&out, *net.scaling()).expect("valid");
        prop_assert_eq!(again, net);
    }

    #[test]
    fn forward_matches_the_reference(seed in any::<u64>(), x in prop::array::uniform3(-3.0f64..3.0)) {
        let (p, s, net) = feature_net(seed, 1.5);
        let (expected, _) = reference(&p, &s, &x, 20, 2);
        let y = net.forward(&x);
        prop_assert!(rel_close(y, expected, 1e-12, 1.0), "{} vs {}", y, expected);
        prop_assert_eq!(net.forward_with_gradient(&x).0.to_bits(), y.to_bits());
    }

    #[test]
    fn other_shapes_match_the_reference(seed in any::<u64>(), x in prop::array::uniform4(-3.0f64..3.0)) {
        let p = random_params(seed, 4, 7, 3, 1.5);
        let s = random_scaling(seed, 4);
        let net = Mlp::<f64, 4, 7, 3>::from_params(&p, to_standardisation(&s)).expect("valid");
        prop_assert!(rel_close(net.forward(&x), reference(&p, &s, &x, 7, 3).0, 1e-12, 1.0));
        let p = random_params(seed, 4, 5, 0, 1.5);
        let net = Mlp::<f64, 4, 5, 0>::from_params(&p, to_standardisation(&s)).expect("valid");
        prop_assert!(rel_close(net.forward(&x), reference(&p, &s, &x, 5, 0).0, 1e-12, 1.0));
    }

    #[test]
    fn gradient_matches_central_differences(seed in any::<u64>(), x in prop::array::uniform3(-3.0f64..3.0)) {
        let (p, s, net) = feature_net(seed, 1.5);
        let (y, grad) = net.forward_with_gradient(&x);
        let (_, mask) = reference(&p, &s, &x, 20, 2);
        for i in 0..3 {
            // Inside one ReLU region the network is affine, so a central
            // difference is exact up to rounding (~1e-16 |y| / h); the masks
            // at x ± h e_i show whether the step crosses a kink.
            let h = 1e-5 * s.in_std[i];
            let mut plus = x;
            plus[i] += h;
            let mut minus = x;
            minus[i] -= h;
            let (y_plus, m_plus) = reference(&p, &s, &plus, 20, 2);
            let (y_minus, m_minus) = reference(&p, &s, &minus, 20, 2);
            if m_plus != mask || m_minus != mask {
                continue;
            }
            let fd = (net.forward(&plus) - net.forward(&minus)) / (plus[i] - minus[i]);
            let tol = 1e-6 * grad[i].abs() + 1e-9 * (1.0 + y.abs());
            prop_assert!((fd - grad[i]).abs() <= tol, "input {}: fd {} vs {} (ref fd {})",
                i, fd, grad[i], (y_plus - y_minus) / (plus[i] - minus[i]));
        }
    }

    #[test]
    fn f32_agrees_with_f64(seed in any::<u64>(), x in prop::array::uniform3(-3.0f64..3.0)) {
        let (_, s, net) = feature_net(seed, 1.5);
        let device = net.cast::<f32>().expect("moderate weights fit f32");
        let y64 = net.forward(&x);
        let x32 = x.map(|v| v as f32);
        let y32 = device.forward(&x32) as f64;
        // The floor: the output's own scale, out_std times an O(1) network output.
        prop_assert!(rel_close(y32, y64, 1e-5, s.out_std), "{} vs {}", y32, y64);
        let (v32, _) = device.forward_with_gradient(&x32);
        prop_assert_eq!(v32.to_bits(), (y32 as f32).to_bits());
    }
}

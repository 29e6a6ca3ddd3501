//! Contract tests of amorph-dissipation.
//!
//! * I vanishes exactly for an elastic cycle (d2 = −d1), flips sign exactly with the
//!   chirality and under d1 ↔ d2;
//! * I matches closed forms for synthetic fields (derivations beside each case);
//! * the sampled (trapezoid) I converges to the continuous I at second order;
//! * the cycle's energy identity holds for any energies and its check catches a
//!   corrupted record; relaxations that raise the energy are caught;
//! * bad input is an error, never a silent number.

use std::f64::consts::PI;

use amorph_dissipation::{
    Annulus, Chirality, CycleEnergies, DissipationError, DissipationIntegral, QuadratureOptions,
    SampledProfiles, WallValues, cross_moment_continuous, predicted_delta_e_per_area,
    predicted_delta_e_total,
};
use proptest::prelude::*;

fn setup(r_in: f64, r_out: f64, mu: f64, s: Chirality) -> DissipationIntegral {
    DissipationIntegral::new(Annulus::new(r_in, r_out).unwrap(), mu, s).unwrap()
}

/// Owned columns for building `SampledProfiles`.
#[derive(Clone, Debug)]
struct Cols {
    r: Vec<f64>,
    d1_r: Vec<f64>,
    d1_t: Vec<f64>,
    d2_r: Vec<f64>,
    d2_t: Vec<f64>,
}

impl Cols {
    fn view(&self) -> SampledProfiles<'_> {
        SampledProfiles {
            r: &self.r,
            d1_r: &self.d1_r,
            d1_theta: &self.d1_t,
            d2_r: &self.d2_r,
            d2_theta: &self.d2_t,
        }
    }
    fn sample(r: Vec<f64>, d1: impl Fn(f64) -> (f64, f64), d2: impl Fn(f64) -> (f64, f64)) -> Self {
        let (d1_r, d1_t) = r.iter().map(|&x| d1(x)).unzip();
        let (d2_r, d2_t) = r.iter().map(|&x| d2(x)).unzip();
        Cols {
            r,
            d1_r,
            d1_t,
            d2_r,
            d2_t,
        }
    }
    fn swapped(&self) -> Self {
        Cols {
            r: self.r.clone(),
            d1_r: self.d2_r.clone(),
            d1_t: self.d2_t.clone(),
            d2_r: self.d1_r.clone(),
            d2_t: self.d1_t.clone(),
        }
    }
}

fn bin_centres(r_in: f64, r_out: f64, n: usize) -> Vec<f64> {
    let h = (r_out - r_in) / n as f64;
    (0..n).map(|k| r_in + (k as f64 + 0.5) * h).collect()
}

/// A smooth, paper-like pair of fields: d1 is the elastic inflation profile (paper
/// Eq. 2) plus screening-like wiggles and a tangential part; d2 is nearly −d1.
#[derive(Clone, Copy)]
struct PaperLike {
    r_in: f64,
    r_out: f64,
}

impl PaperLike {
    fn d1(&self, r: f64) -> (f64, f64) {
        let (r_in, r_out, d0) = (self.r_in, self.r_out, 0.1);
        let el = d0 * r_in * (r * r - r_out * r_out) / (r * (r_in * r_in - r_out * r_out));
        (
            el + 0.01 * (0.2 * r).sin(),
            0.03 * (PI * (r - r_in) / (r_out - r_in)).sin(),
        )
    }
    fn d2(&self, r: f64) -> (f64, f64) {
        let (a, b) = self.d1(r);
        (
            -0.9 * a + 0.005 * (0.1 * r).cos(),
            -0.8 * b + 0.002 * r / self.r_out,
        )
    }
}

// ---------------------------------------------------------------- symmetries (exact)

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// d2 = −d1 (the elastic cycle returns every disk): I is exactly 0, sampled or not.
    #[test]
    fn elastic_cycle_gives_exactly_zero(
        vals in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 2..40),
        mu in 0.1f64..100.0,
    ) {
        let n = vals.len();
        let r = bin_centres(1.0, 30.0, n);
        let d1_r: Vec<f64> = vals.iter().map(|v| v.0).collect();
        let d1_t: Vec<f64> = vals.iter().map(|v| v.1).collect();
        let c = Cols {
            r,
            d2_r: d1_r.iter().map(|v| -v).collect(),
            d2_t: d1_t.iter().map(|v| -v).collect(),
            d1_r,
            d1_t,
        };
        let di = setup(1.0, 30.0, mu, Chirality::Positive);
        prop_assert_eq!(di.sampled(&c.view()).unwrap(), 0.0);
        let w = WallValues { d1_r: 0.3, d1_theta: -0.2, d2_r: -0.3, d2_theta: 0.2 };
        prop_assert_eq!(di.sampled_with_walls(&c.view(), &w, &WallValues::default()).unwrap(), 0.0);
    }

    /// I is odd under s → −s and under d1 ↔ d2, bit for bit.
    #[test]
    fn odd_under_chirality_and_swap(
        vals in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 2..40),
    ) {
        let n = vals.len();
        let c = Cols {
            r: bin_centres(0.65, 172.0, n),
            d1_r: vals.iter().map(|v| v.0).collect(),
            d1_t: vals.iter().map(|v| v.1).collect(),
            d2_r: vals.iter().map(|v| v.2).collect(),
            d2_t: vals.iter().map(|v| v.3).collect(),
        };
        let plus = setup(0.65, 172.0, 3.0, Chirality::Positive);
        let minus = setup(0.65, 172.0, 3.0, Chirality::Negative);
        let i = plus.sampled(&c.view()).unwrap();
        prop_assert_eq!(minus.sampled(&c.view()).unwrap(), -i);
        prop_assert_eq!(plus.sampled(&c.swapped().view()).unwrap(), -i);
    }
}

#[test]
fn continuous_symmetries_are_exact() {
    let (r_in, r_out) = (0.65, 172.0);
    let p = PaperLike { r_in, r_out };
    let d1 = |r: f64| p.d1(r);
    let d2 = |r: f64| p.d2(r);
    let plus = setup(r_in, r_out, 1.7, Chirality::Positive);
    let minus = setup(r_in, r_out, 1.7, Chirality::Negative);
    let i = plus.continuous(d1, d2).unwrap();
    assert!(i.abs() > 1e-6, "test fields must give a non-trivial I: {i}");
    assert_eq!(minus.continuous(d1, d2).unwrap(), -i);
    assert_eq!(plus.continuous(d2, d1).unwrap(), -i);
    let neg = |r: f64| {
        let (a, b) = d1(r);
        (-a, -b)
    };
    assert_eq!(plus.continuous(d1, neg).unwrap(), 0.0);
}

// ---------------------------------------------------------------- closed forms

/// d1 = (a/r, 0), d2 = (0, b r): (d1 × d2)·ẑ = (a/r)(b r) = ab, so
/// ∫ ab r dr = ab (r_out² − r_in²)/2 and I = (2π s μ / π(r_out² − r_in²)) · ab (r_out² − r_in²)/2
/// = s μ a b, independent of the annulus. The integrand r·ab is linear in r, so the
/// trapezoid rule is exact too.
#[test]
fn closed_form_source_times_rotation() {
    let (a, b, mu) = (0.1, 2e-3, 2.5);
    for s in [Chirality::Positive, Chirality::Negative] {
        let di = setup(0.65, 172.0, mu, s);
        let exact = s.sign() * mu * a * b;
        let i = di.continuous(|r| (a / r, 0.0), |r| (0.0, b * r)).unwrap();
        assert!((i - exact).abs() < 1e-12 * exact.abs(), "{i} vs {exact}");
        let c = Cols::sample(
            bin_centres(0.65, 172.0, 7),
            |r| (a / r, 0.0),
            |r| (0.0, b * r),
        );
        let wall_in = WallValues {
            d1_r: a / 0.65,
            d2_theta: b * 0.65,
            ..Default::default()
        };
        let wall_out = WallValues {
            d1_r: a / 172.0,
            d2_theta: b * 172.0,
            ..Default::default()
        };
        let is = di
            .sampled_with_walls(&c.view(), &wall_in, &wall_out)
            .unwrap();
        assert!((is - exact).abs() < 1e-12 * exact.abs(), "{is} vs {exact}");
    }
}

/// d1 = (0, c r) (rigid rotation), d2 = (e r, 0) (uniform dilation):
/// (d1 × d2)·ẑ = 0·0 − (c r)(e r) = −c e r², ∫ −c e r³ dr = −c e (r_out⁴ − r_in⁴)/4, so
/// I = (2 s μ/(r_out² − r_in²)) · (−c e (r_out⁴ − r_in⁴)/4) = −s μ c e (r_out² + r_in²)/2.
#[test]
fn closed_form_rotation_times_dilation() {
    let (c, e, mu) = (1e-3, 4e-4, 0.8);
    let (r_in, r_out) = (0.7, 187.3);
    let di = setup(r_in, r_out, mu, Chirality::Positive);
    let exact = -mu * c * e * (r_out * r_out + r_in * r_in) / 2.0;
    let i = di.continuous(|r| (0.0, c * r), |r| (e * r, 0.0)).unwrap();
    assert!((i - exact).abs() < 1e-12 * exact.abs(), "{i} vs {exact}");
}

/// d1 = (sin kr, 0), d2 = (0, cos(kr)/r): r (d1 × d2)·ẑ = sin kr cos kr = ½ sin 2kr,
/// ∫ = (cos 2k r_in − cos 2k r_out)/(4k), I = 2 s μ/(r_out² − r_in²) · that.
/// Oscillatory over the whole annulus (tens of periods): a quadrature test.
#[test]
fn closed_form_oscillatory() {
    let (k, mu) = (0.37, 1.3);
    let (r_in, r_out) = (0.65, 172.0);
    let di = setup(r_in, r_out, mu, Chirality::Negative);
    let raw = ((2.0 * k * r_in).cos() - (2.0 * k * r_out).cos()) / (4.0 * k);
    let exact = -2.0 * mu / (r_out * r_out - r_in * r_in) * raw;
    let est = di
        .continuous_with(
            |r| ((k * r).sin(), 0.0),
            |r| (0.0, (k * r).cos() / r),
            &QuadratureOptions::default(),
        )
        .unwrap();
    assert!(
        (est.value - exact).abs() < 1e-10 * exact.abs(),
        "{est:?} vs {exact}"
    );
    assert!(est.abs_error < 1e-10 * exact.abs());
}

/// d1 = (d0 r_in / r, 0) (the elastic far field), d2 = (0, e^{−κ r}) (a screened
/// tangential field): r (d1 × d2)·ẑ = d0 r_in e^{−κr}, ∫ = d0 r_in (e^{−κ r_in} − e^{−κ r_out})/κ.
#[test]
fn closed_form_screened_decay() {
    let (d0, kappa, mu) = (0.0975, 0.071, 1.0);
    let (r_in, r_out) = (0.65, 172.0);
    let di = setup(r_in, r_out, mu, Chirality::Positive);
    let raw = d0 * r_in * ((-kappa * r_in).exp() - (-kappa * r_out).exp()) / kappa;
    let exact = di.prefactor() * raw;
    let i = di
        .continuous(|r| (d0 * r_in / r, 0.0), |r| (0.0, (-kappa * r).exp()))
        .unwrap();
    assert!((i - exact).abs() < 1e-12 * exact.abs(), "{i} vs {exact}");
    assert!((di.prefactor() - 2.0 * mu / (r_out * r_out - r_in * r_in)).abs() < 1e-16);
}

// ---------------------------------------------------------------- sampled → continuous

fn rate(errors: &[f64]) -> Vec<f64> {
    errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

/// Halving the bin width divides the error by ≈ 4 (second order), for the wall-extended
/// trapezoid against the full integral, and for the sampled-range trapezoid against the
/// integral over the sampled range.
#[test]
fn sampled_converges_to_continuous_at_second_order() {
    let (r_in, r_out) = (0.65, 60.0);
    let p = PaperLike { r_in, r_out };
    let d1 = |r: f64| p.d1(r);
    let d2 = |r: f64| p.d2(r);
    let di = setup(r_in, r_out, 1.0, Chirality::Positive);
    let exact = di.continuous(d1, d2).unwrap();
    let wall = |r: f64| {
        let ((a, b), (c, d)) = (d1(r), d2(r));
        WallValues {
            d1_r: a,
            d1_theta: b,
            d2_r: c,
            d2_theta: d,
        }
    };
    let mut err_walls = Vec::new();
    let mut err_range = Vec::new();
    let mut gap = Vec::new();
    for n in [100, 200, 400, 800, 1600] {
        let c = Cols::sample(bin_centres(r_in, r_out, n), d1, d2);
        let iw = di
            .sampled_with_walls(&c.view(), &wall(r_in), &wall(r_out))
            .unwrap();
        err_walls.push((iw - exact).abs());
        let ir = di.sampled(&c.view()).unwrap();
        let (a, b) = (c.r[0], c.r[n - 1]);
        let range = di.prefactor()
            * cross_moment_continuous(a, b, d1, d2, &QuadratureOptions::default())
                .unwrap()
                .value;
        err_range.push((ir - range).abs());
        gap.push((ir - exact).abs());
    }
    for (name, errs) in [("with walls", &err_walls), ("sampled range", &err_range)] {
        for p in rate(errs) {
            assert!(
                (1.8..2.2).contains(&p),
                "{name}: order {p}, errors {errs:?}"
            );
        }
    }
    // The sampled-range variant omits the two half-bin end strips: first order in h.
    for p in rate(&gap) {
        assert!(
            (0.8..1.2).contains(&p),
            "end-strip deficit should be O(h): {gap:?}"
        );
    }
}

// ---------------------------------------------------------------- predictions

#[test]
fn predicted_delta_e_uses_kappa_o_squared_and_the_area() {
    let ann = Annulus::new(0.65, 172.0).unwrap();
    assert_eq!(predicted_delta_e_per_area(0.1, 2.0), 0.1 * 0.1 * 2.0);
    let total = predicted_delta_e_total(0.14, 3.0, &ann);
    let expected = 0.14 * 0.14 * 3.0 * PI * (172.0f64.powi(2) - 0.65f64.powi(2));
    assert!((total - expected).abs() < 1e-12 * expected);
    assert!((ann.area() - PI * (172.0f64.powi(2) - 0.65f64.powi(2))).abs() < 1e-9);
}

// ---------------------------------------------------------------- bad input

#[test]
fn bad_input_is_rejected() {
    assert!(Annulus::new(2.0, 1.0).is_err());
    assert!(Annulus::new(-1.0, 1.0).is_err());
    let ann = Annulus::new(1.0, 10.0).unwrap();
    for mu in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            DissipationIntegral::new(ann, mu, Chirality::Positive),
            Err(DissipationError::InvalidParameter { name: "mu", .. })
        ));
    }
    let di = DissipationIntegral::new(ann, 1.0, Chirality::Positive).unwrap();
    let good = Cols::sample(vec![2.0, 3.0, 4.0], |r| (r, 0.0), |r| (0.0, r));
    di.sampled(&good.view()).unwrap();
    let mut c = good.clone();
    c.d2_t.pop();
    assert!(matches!(
        di.sampled(&c.view()),
        Err(DissipationError::InvalidProfiles { .. })
    ));
    let mut c = good.clone();
    c.r[2] = 3.0;
    assert!(matches!(
        di.sampled(&c.view()),
        Err(DissipationError::InvalidProfiles { .. })
    ));
    let mut c = good.clone();
    c.r[2] = 11.0;
    assert!(matches!(
        di.sampled(&c.view()),
        Err(DissipationError::InvalidProfiles { .. })
    ));
    let mut c = good.clone();
    c.d1_r[1] = f64::NAN;
    assert!(matches!(
        di.sampled(&c.view()),
        Err(DissipationError::InvalidProfiles { .. })
    ));
    let one = Cols::sample(vec![2.0], |r| (r, 0.0), |r| (0.0, r));
    assert!(matches!(
        di.sampled(&one.view()),
        Err(DissipationError::InvalidProfiles { .. })
    ));
    // one sample is fine once the walls are supplied
    di.sampled_with_walls(&one.view(), &WallValues::default(), &WallValues::default())
        .unwrap();
    let nan_wall = WallValues {
        d1_r: f64::NAN,
        ..Default::default()
    };
    assert!(
        di.sampled_with_walls(&good.view(), &nan_wall, &WallValues::default())
            .is_err()
    );
    let err = di.continuous(|r| (1.0 / (r - 5.0), 0.0), |_| (0.0, 1.0));
    assert!(
        matches!(
            err,
            Err(DissipationError::NonFiniteField { .. } | DissipationError::QuadratureFailed { .. })
        ),
        "{err:?}"
    );
    let err = di.continuous(
        |r| if r > 7.0 { (f64::NAN, 0.0) } else { (1.0, 0.0) },
        |_| (0.0, 1.0),
    );
    assert!(
        matches!(err, Err(DissipationError::NonFiniteField { r }) if r > 7.0),
        "{err:?}"
    );
}

#[test]
fn chirality_serialises_as_plus_minus_one() {
    assert_eq!(serde_json::to_string(&Chirality::Negative).unwrap(), "-1");
    assert_eq!(
        serde_json::from_str::<Chirality>("1").unwrap(),
        Chirality::Positive
    );
    assert!(serde_json::from_str::<Chirality>("0").is_err());
    assert_eq!(Chirality::Positive.flipped().sign(), -1.0);
}

// ---------------------------------------------------------------- energy bookkeeping

fn energies() -> impl Strategy<Value = (f64, f64, f64, f64, f64)> {
    (
        0.0f64..100.0,
        0.0f64..100.0,
        0.0f64..100.0,
        0.0f64..100.0,
        0.0f64..100.0,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// ΔE = R_1 + R_2 − W_in − W_out for any five energies, and every stored term
    /// matches its definition, also after a JSON round trip.
    #[test]
    fn identity_holds_for_any_energies((e_b, e_bp, e_1, e_1p, e_f) in energies()) {
        let c = CycleEnergies::new(e_b, e_bp, e_1, e_1p, e_f).unwrap();
        let tol = 1e-12 * 100.0;
        c.check_identity(tol).unwrap();
        prop_assert!((c.delta_e() - (c.r_1() + c.r_2() - c.w_in() - c.w_out())).abs() <= tol);
        prop_assert_eq!(c.delta_e(), e_b - e_f);
        prop_assert_eq!(c.w_in(), e_bp - e_b);
        prop_assert_eq!(c.r_1(), e_bp - e_1);
        prop_assert_eq!(c.w_out(), e_1p - e_1);
        prop_assert_eq!(c.r_2(), e_1p - e_f);
        let back: CycleEnergies = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        back.check_identity(tol).unwrap();
    }

    /// A record with any one derived term corrupted by more than tol fails the check.
    #[test]
    fn corrupted_record_fails_the_check(
        (e_b, e_bp, e_1, e_1p, e_f) in energies(),
        field in 0usize..10,
        delta in prop_oneof![-1.0f64..-1e-6, 1e-6f64..1.0],
    ) {
        let c = CycleEnergies::new(e_b, e_bp, e_1, e_1p, e_f).unwrap();
        let mut v: serde_json::Value = serde_json::to_value(c).unwrap();
        let names = ["e_b", "e_b_plus", "e_1", "e_1_plus", "e_f", "w_in", "r_1", "w_out", "r_2", "delta_e"];
        let old = v[names[field]].as_f64().unwrap();
        v[names[field]] = serde_json::json!(old + delta);
        let bad: CycleEnergies = serde_json::from_value(v).unwrap();
        let err = bad.check_identity(1e-9).unwrap_err();
        let is_identity_violation = matches!(err, DissipationError::IdentityViolated { .. });
        prop_assert!(is_identity_violation, "{:?}", err);
    }
}

#[test]
fn paper_table_row_bookkeeping() {
    // ε = 0.15 row of the paper: E_f = 25.24, ΔE % = 16.48 ⇒ E_b = 25.24 / (1 − 0.1648).
    let e_f = 25.24;
    let e_b = e_f / (1.0 - 0.1648);
    let c = CycleEnergies::new(e_b, e_b + 9.0, e_b + 2.0, e_b + 1.5, e_f).unwrap();
    assert!((c.delta_e_percent() - 16.48).abs() < 1e-9);
    c.check_relaxations(0.0).unwrap();
}

#[test]
fn relaxation_that_raises_the_energy_is_caught() {
    // E_1 above E_b⁺: the first "relaxation" went uphill by 1e-3.
    let c = CycleEnergies::new(10.0, 12.0, 12.001, 11.0, 9.0).unwrap();
    match c.check_relaxations(1e-6) {
        Err(DissipationError::EnergyIncreased { leg, released, .. }) => {
            assert!(leg.starts_with("R_1"));
            assert!((released + 1e-3).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    c.check_relaxations(1e-2).unwrap(); // within tolerance
    let c = CycleEnergies::new(10.0, 12.0, 11.0, 10.5, 10.6).unwrap();
    assert!(matches!(
        c.check_relaxations(1e-6),
        Err(DissipationError::EnergyIncreased { leg, .. }) if leg.starts_with("R_2")
    ));
    assert!(matches!(
        CycleEnergies::new(1.0, f64::NAN, 1.0, 1.0, 1.0),
        Err(DissipationError::NonFiniteEnergy { name: "E_b+", .. })
    ));
    assert!(c.check_identity(-1.0).is_err());
}

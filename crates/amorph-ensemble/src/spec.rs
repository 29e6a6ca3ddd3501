//! The study spec (TOML): the Cartesian product that defines an ensemble's members.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::marker::PhantomData;

use amorph_cycle::CycleParams;
use amorph_packing::{DemRelax, Dynamics, Target};
use serde::de::{self, IntoDeserializer, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer};

use crate::EnsembleError;
use crate::plan::Member;

/// A list that may be written as a single value (`n = 300` or `n = [300, 600]`).
#[derive(Clone, Debug, PartialEq)]
pub struct OneOrMany<T>(pub Vec<T>);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for OneOrMany<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = OneOrMany<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a value or a list of values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element()? {
                    v.push(x);
                }
                Ok(OneOrMany(v))
            }
            fn visit_i64<E: de::Error>(self, x: i64) -> Result<Self::Value, E> {
                Ok(OneOrMany(vec![T::deserialize(x.into_deserializer())?]))
            }
            fn visit_u64<E: de::Error>(self, x: u64) -> Result<Self::Value, E> {
                Ok(OneOrMany(vec![T::deserialize(x.into_deserializer())?]))
            }
            fn visit_f64<E: de::Error>(self, x: f64) -> Result<Self::Value, E> {
                Ok(OneOrMany(vec![T::deserialize(x.into_deserializer())?]))
            }
            fn visit_str<E: de::Error>(self, x: &str) -> Result<Self::Value, E> {
                let s: de::value::StrDeserializer<E> = x.into_deserializer();
                Ok(OneOrMany(vec![T::deserialize(s)?]))
            }
        }
        d.deserialize_any(V(PhantomData))
    }
}

/// The seeds of the random placement: a list (`seeds = [1, 2, 5]`) or a range
/// (`seeds = { start = 1, count = 4 }`: 1, 2, 3, 4).
#[derive(Clone, Debug, PartialEq)]
pub enum Seeds {
    /// These seeds.
    List(Vec<u64>),
    /// `count` seeds from `start`.
    Range {
        /// The first seed.
        start: u64,
        /// How many.
        count: u64,
    },
}

impl Seeds {
    /// The seeds in order, checked: at least one, no repeats, no overflow.
    pub fn values(&self) -> Result<Vec<u64>, EnsembleError> {
        let v = match *self {
            Seeds::List(ref v) => v.clone(),
            Seeds::Range { start, count } => {
                if count == 0 {
                    return Err(spec_err("seeds: count must be at least 1"));
                }
                if start.checked_add(count - 1).is_none() {
                    return Err(spec_err(format!(
                        "seeds: start = {start} with count = {count} runs past the largest seed ({})",
                        u64::MAX
                    )));
                }
                (start..start + count).collect()
            }
        };
        if v.is_empty() {
            return Err(spec_err(
                "seeds is empty: give at least one seed, e.g. seeds = [1] or seeds = { start = 1, count = 4 }",
            ));
        }
        check_distinct("seeds", &v, |s| s.to_string())?;
        Ok(v)
    }
}

impl<'de> Deserialize<'de> for Seeds {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Seeds;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a list of seeds ([1, 2, 3]) or a range ({ start = 1, count = 4 })")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Seeds, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element()? {
                    v.push(x);
                }
                Ok(Seeds::List(v))
            }
            fn visit_u64<E: de::Error>(self, x: u64) -> Result<Seeds, E> {
                Ok(Seeds::List(vec![x]))
            }
            fn visit_i64<E: de::Error>(self, x: i64) -> Result<Seeds, E> {
                u64::try_from(x)
                    .map(|x| Seeds::List(vec![x]))
                    .map_err(|_| E::custom(format!("seed {x} is negative: seeds are 0 or more")))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Seeds, A::Error> {
                let (mut start, mut count) = (None, None);
                while let Some(key) = map.next_key::<String>()? {
                    match key.as_str() {
                        "start" => start = Some(map.next_value()?),
                        "count" => count = Some(map.next_value()?),
                        other => {
                            return Err(de::Error::custom(format!(
                                "unknown key `{other}` in seeds: a range has `start` and `count`"
                            )));
                        }
                    }
                }
                match (start, count) {
                    (Some(start), Some(count)) => Ok(Seeds::Range { start, count }),
                    _ => Err(de::Error::custom(
                        "a seed range needs both `start` and `count`, e.g. { start = 1, count = 4 }",
                    )),
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// One geometry of `geometries = [...]`: N mobile disks around a central disk of radius
/// `r_in` (default: the base run's, 0.65); the wall radius follows from the pressure.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    /// Number of mobile disks.
    pub n: usize,
    /// Central disk radius.
    pub r_in: Option<f64>,
}

/// A study spec, as read from TOML. Every table denies unknown keys.
///
/// ```toml
/// name = "pc-sweep"                      # optional: the Slurm job name
/// n = [2000]                             # or geometries = [{ n = 1500, r_in = 0.65 }, …]
/// pressures = [0.41, 3.0, 30.0]
/// pressure_tol = 0.01                    # optional: relative tolerance of the pressure search
/// inflations = [0.15]
/// seeds = { start = 1, count = 4 }       # or seeds = [1, 2, 7]
/// dynamics = ["fire", "paper"]           # optional, default ["fire"]: "fire", "dem", or a [dem.NAME]
/// cycles = 1                             # optional: cycles per member (`amorph cycle --cycles`)
///
/// [dem.paper]                            # a named damped dynamics (amorph_packing::DemRelax)
/// params = { dt = 1e-4, gamma_n = 50000.0 }
/// handoff = { f_max = 1e-3, kinetic_per_disk = 1e-8 }
///
/// [base]                                 # optional: every other run parameter, as in
/// bin_width = 2.2                        # `amorph cycle --config` (CycleParams)
/// ```
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// The study's name (the Slurm job name); default: the ensemble directory's name.
    pub name: Option<String>,
    /// Numbers of disks (with the base run's r_in). Exclusive with `geometries`.
    pub n: Option<OneOrMany<usize>>,
    /// Geometries (N and r_in). Exclusive with `n`.
    pub geometries: Option<Vec<GeometrySpec>>,
    /// Target pressures of the prepared packings.
    pub pressures: OneOrMany<f64>,
    /// Relative tolerance of the pressure search (default 0.01).
    pub pressure_tol: Option<f64>,
    /// Inflations ε (fractions: 0.15 = 15 %); one member per inflation.
    pub inflations: OneOrMany<f64>,
    /// Seeds of the random placement (pooled in the summary).
    pub seeds: Seeds,
    /// Names of the cycle's relaxation dynamics: "fire", "dem" (the default damped
    /// dynamics, or `[dem.dem]`), or the name of a `[dem.NAME]` table. Default `["fire"]`.
    pub dynamics: Option<OneOrMany<String>>,
    /// Inflation–deflation cycles per member (default 1, or `[base]`'s `cycles`). The
    /// summary pools each member's first cycle; every cycle is in the member's
    /// `results.json` (`per_cycle`) and `per-cycle.csv`.
    pub cycles: Option<u64>,
    /// Named damped dynamics, referred to in `dynamics`.
    #[serde(default)]
    pub dem: BTreeMap<String, DemRelax>,
    /// Every run parameter the product does not set, as in `amorph cycle --config`.
    pub base: Option<CycleParams>,
}

/// Keys of `[base]` that the product sets: giving them there would be silently overridden.
const SET_BY_PRODUCT: [(&str, &str); 5] = [
    ("inflations", "inflations"),
    ("dynamics", "dynamics"),
    ("pack.n", "n or geometries"),
    ("pack.seed", "seeds"),
    ("pack.target", "pressures (and pressure_tol)"),
];

fn spec_err(m: impl Into<String>) -> EnsembleError {
    EnsembleError::Spec(m.into())
}

fn check_distinct<T>(
    what: &str,
    v: &[T],
    show: impl Fn(&T) -> String,
) -> Result<(), EnsembleError> {
    let mut seen = BTreeSet::new();
    for x in v {
        if !seen.insert(show(x)) {
            return Err(spec_err(format!(
                "{what}: {} is given twice (two members would be the same run)",
                show(x)
            )));
        }
    }
    Ok(())
}

/// Whether a name may be part of a file name and a Slurm job name.
pub(crate) fn is_plain_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.')
        && !s.starts_with('.')
}

impl Spec {
    /// Parse a spec from TOML text. Unknown keys anywhere, keys of `[base]` that the product
    /// sets, and `cycles` other than 1 are errors that name the key.
    pub fn parse(text: &str) -> Result<Spec, EnsembleError> {
        let spec: Spec = toml::from_str(text).map_err(|e| spec_err(e.to_string()))?;
        // which [base] keys were written (the parsed CycleParams cannot tell a default apart)
        let raw: toml::Table = toml::from_str(text).map_err(|e| spec_err(e.to_string()))?;
        if let Some(base) = raw.get("base").and_then(|b| b.as_table()) {
            for (path, by) in SET_BY_PRODUCT {
                let given = match path.split_once('.') {
                    Some((t, k)) => base
                        .get(t)
                        .and_then(|t| t.as_table())
                        .is_some_and(|t| t.contains_key(k)),
                    None => base.contains_key(path),
                };
                if given {
                    return Err(spec_err(format!(
                        "[base] sets {path}, which the study sets through `{by}`: remove it from [base]"
                    )));
                }
            }
            if spec.geometries.is_some()
                && base
                    .get("pack")
                    .and_then(|t| t.as_table())
                    .is_some_and(|t| t.contains_key("r_in"))
            {
                return Err(spec_err(
                    "[base] sets pack.r_in, but `geometries` gives each geometry's r_in: remove it from [base] (a geometry without r_in takes 0.65)",
                ));
            }
        }
        if let Some(c) = spec.cycles {
            if c == 0 || c > amorph_cycle::MAX_CYCLES as u64 {
                return Err(spec_err(format!(
                    "cycles = {c}: give the number of inflation–deflation cycles per member, from 1 (the default) to {}",
                    amorph_cycle::MAX_CYCLES
                )));
            }
        }
        if let Some(name) = &spec.name {
            if !is_plain_name(name) {
                return Err(spec_err(format!(
                    "name = {name:?}: use letters, digits, '-', '_' and '.' (it names the Slurm job), at most 64"
                )));
            }
        }
        Ok(spec)
    }

    /// The members: the product geometry × pressure × inflation × dynamics × seed, in that
    /// order (seeds innermost, so a group's members are consecutive), each checked as a
    /// whole run (`amorph_cycle::validate`).
    pub fn members(&self) -> Result<Vec<Member>, EnsembleError> {
        let base = self.base.clone().unwrap_or_default();
        let geometries: Vec<(usize, f64)> = match (&self.n, &self.geometries) {
            (Some(_), Some(_)) => {
                return Err(spec_err(
                    "give either `n` or `geometries`, not both (a geometry has its own n)",
                ));
            }
            (None, None) => {
                return Err(spec_err(
                    "give the system size: n = [2000] (or geometries = [{ n = 2000, r_in = 0.65 }])",
                ));
            }
            (Some(n), None) => n.0.iter().map(|&n| (n, base.pack.r_in)).collect(),
            (None, Some(g)) => g
                .iter()
                .map(|g| (g.n, g.r_in.unwrap_or(base.pack.r_in)))
                .collect(),
        };
        if geometries.is_empty() {
            return Err(spec_err(if self.n.is_some() {
                "n is empty: give at least one system size"
            } else {
                "geometries is empty: give at least one"
            }));
        }
        check_distinct("n / geometries", &geometries, |(n, r)| {
            format!("(n = {n}, r_in = {r})")
        })?;
        let pressures = &self.pressures.0;
        if pressures.is_empty() {
            return Err(spec_err("pressures is empty: give at least one pressure"));
        }
        for &p in pressures {
            if !(p > 0.0 && p.is_finite()) {
                return Err(spec_err(format!(
                    "pressure {p} must be positive and finite"
                )));
            }
        }
        check_distinct("pressures", pressures, |p| p.to_string())?;
        let tol = self.pressure_tol.unwrap_or(0.01);
        if !(tol > 0.0 && tol < 1.0) {
            return Err(spec_err(format!(
                "pressure_tol = {tol} must be a fraction in (0, 1), e.g. 0.01"
            )));
        }
        let inflations = &self.inflations.0;
        if inflations.is_empty() {
            return Err(spec_err(
                "inflations is empty: give at least one, e.g. [0.15]",
            ));
        }
        check_distinct("inflations", inflations, |e| amorph_cycle::stage_tag(*e))?;
        let seeds = self.seeds.values()?;
        let names = self
            .dynamics
            .as_ref()
            .map_or_else(|| vec!["fire".to_string()], |d| d.0.clone());
        if names.is_empty() {
            return Err(spec_err(
                "dynamics is empty: leave it out for [\"fire\"], or name at least one",
            ));
        }
        check_distinct("dynamics", &names, |s| s.clone())?;
        let mut dynamics = Vec::new();
        for name in &names {
            let d = match (name.as_str(), self.dem.get(name)) {
                (n @ ("fire" | "lbfgs"), Some(_)) => {
                    return Err(spec_err(format!(
                        "[dem.{n}]: \"{n}\" is a minimiser's name; give the damped dynamics another name"
                    )));
                }
                ("fire", None) => Dynamics::Fire,
                ("lbfgs", None) => Dynamics::Lbfgs(amorph_packing::LbfgsRelax::default()),
                (_, Some(d)) => Dynamics::Dem(*d),
                ("dem", None) => Dynamics::Dem(DemRelax::default()),
                (other, None) => {
                    return Err(spec_err(format!(
                        "dynamics {other:?} is not \"fire\", \"lbfgs\", \"dem\" or a [dem.{other}] table: define [dem.{other}] (fields of amorph_packing::DemRelax: params, stop_on, handoff, max_steps) or fix the name"
                    )));
                }
            };
            if !is_plain_name(name) {
                return Err(spec_err(format!(
                    "dynamics name {name:?}: use letters, digits, '-', '_' and '.' (it is part of the member directories' names)"
                )));
            }
            dynamics.push((name.clone(), d));
        }
        for name in self.dem.keys() {
            if !names.contains(name) {
                return Err(spec_err(format!(
                    "[dem.{name}] is defined but not listed in dynamics = {names:?}: add it there or remove the table"
                )));
            }
        }
        let cycles = self.cycles.unwrap_or(base.cycles as u64);

        let mut members = Vec::new();
        let with_r_in = self.geometries.is_some();
        for &(n, r_in) in &geometries {
            for &p in pressures {
                for &eps in inflations {
                    for (dname, d) in &dynamics {
                        for &seed in &seeds {
                            let mut params = base.clone();
                            params.pack.n = n;
                            params.pack.r_in = r_in;
                            params.pack.seed = seed;
                            params.pack.target = Target::Pressure { p, rel_tol: tol };
                            params.inflations = vec![eps];
                            params.dynamics = *d;
                            params.cycles = cycles as usize;
                            let index = members.len();
                            let mut name = format!("m{index:04}-n{n}");
                            if with_r_in {
                                name.push_str(&format!("-rin{r_in}"));
                            }
                            name.push_str(&format!("-p{p}-eps{eps}-{dname}-seed{seed}"));
                            let m = Member {
                                index,
                                name,
                                n,
                                r_in,
                                pressure: p,
                                inflation: eps,
                                dynamics: dname.clone(),
                                seed,
                                cycles,
                                params,
                            };
                            amorph_cycle::validate(&m.params).map_err(|e| {
                                spec_err(format!("member {} ({}): {e}", m.index, m.label()))
                            })?;
                            members.push(m);
                        }
                    }
                }
            }
        }
        Ok(members)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
n = [300, 600]
pressures = [0.41, 30.0]
inflations = [0.1, 0.25]
seeds = { start = 5, count = 3 }
"#;

    fn err(text: &str) -> String {
        match Spec::parse(text).and_then(|s| s.members()) {
            Err(e) => e.to_string(),
            Ok(m) => panic!("accepted, {} members:\n{text}", m.len()),
        }
    }

    #[test]
    fn the_product_has_every_combination_once_seeds_innermost() {
        let m = Spec::parse(SMALL).unwrap().members().unwrap();
        assert_eq!(m.len(), 2 * 2 * 2 * 3);
        let seeds: Vec<u64> = m.iter().take(4).map(|m| m.seed).collect();
        assert_eq!(seeds, [5, 6, 7, 5]);
        assert_eq!((m[0].n, m[0].pressure, m[0].inflation), (300, 0.41, 0.1));
        assert_eq!(
            (m[23].n, m[23].pressure, m[23].inflation),
            (600, 30.0, 0.25)
        );
        assert!(m.iter().all(|m| m.dynamics == "fire" && m.cycles == 1));
        assert!(m.iter().all(|m| m.params.cycles == 1));
        // cycles reaches every member's run parameters, from the spec or from [base]
        let three = Spec::parse(&format!("{SMALL}cycles = 3\n"))
            .unwrap()
            .members()
            .unwrap();
        assert!(three.iter().all(|m| m.cycles == 3 && m.params.cycles == 3));
        let base = Spec::parse(&format!("{SMALL}[base]\ncycles = 2\n"))
            .unwrap()
            .members()
            .unwrap();
        assert!(base.iter().all(|m| m.cycles == 2 && m.params.cycles == 2));
        for (k, m) in m.iter().enumerate() {
            assert_eq!(m.index, k);
            assert_eq!(m.params.pack.seed, m.seed);
            assert_eq!(m.params.inflations, [m.inflation]);
            assert_eq!(
                m.params.pack.target,
                Target::Pressure {
                    p: m.pressure,
                    rel_tol: 0.01
                }
            );
        }
        let names: BTreeSet<_> = m.iter().map(|m| m.name.clone()).collect();
        assert_eq!(names.len(), m.len());
        assert_eq!(m[0].name, "m0000-n300-p0.41-eps0.1-fire-seed5");
    }

    #[test]
    fn seeds_are_a_list_a_range_or_one_seed() {
        let with = |s: &str| {
            Spec::parse(&format!(
                "n = 300\npressures = 1.0\ninflations = 0.1\nseeds = {s}"
            ))
            .unwrap()
            .members()
            .unwrap()
            .iter()
            .map(|m| m.seed)
            .collect::<Vec<_>>()
        };
        assert_eq!(with("[3, 1, 9]"), [3, 1, 9]);
        assert_eq!(with("{ start = 10, count = 2 }"), [10, 11]);
        assert_eq!(with("{ count = 2, start = 0 }"), [0, 1]);
        assert_eq!(with("7"), [7]);
        let base = "n = 300\npressures = 1.0\ninflations = 0.1\n";
        for (s, what) in [
            ("seeds = []", "seeds is empty"),
            ("seeds = [1, 2, 1]", "1 is given twice"),
            ("seeds = { start = 1 }", "needs both `start` and `count`"),
            (
                "seeds = { start = 1, count = 0 }",
                "count must be at least 1",
            ),
            (
                "seeds = { start = 1, count = 2, step = 3 }",
                "unknown key `step`",
            ),
            ("seeds = -1", "negative"),
            ("seeds = \"1-4\"", "a list of seeds"),
        ] {
            let m = err(&format!("{base}{s}"));
            assert!(m.contains(what), "{s}: {m}");
        }
    }

    #[test]
    fn unknown_keys_are_refused_everywhere() {
        for (extra, what) in [
            ("pressure = [1.0]\n", "unknown field `pressure`"),
            ("[base]\nbin_widht = 2.0\n", "unknown field `bin_widht`"),
            ("[base.pack]\nseeed = 2\n", "unknown field `seeed`"),
            (
                "dynamics = [\"x\"]\n[dem.x]\nparams = { dtt = 1.0 }\n",
                "unknown field `dtt`",
            ),
        ] {
            let m = err(&format!("{SMALL}{extra}"));
            assert!(m.contains(what), "{extra}: {m}");
        }
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        let one = "pressures = [1.0]\ninflations = [0.1]\nseeds = [1]\n";
        for (text, what) in [
            (
                format!("{one}n = 300\ncycles = 0\n"),
                "cycles = 0: give the number",
            ),
            (one.to_string(), "give the system size"),
            (
                format!("{one}n = [300]\ngeometries = [{{ n = 300 }}]\n"),
                "either `n` or `geometries`",
            ),
            (
                format!("{one}n = 300\n[base]\ninflations = [0.2]\n"),
                "[base] sets inflations",
            ),
            (
                format!("{one}n = 300\n[base.pack]\nseed = 2\n"),
                "[base] sets pack.seed",
            ),
            (
                format!("{one}n = 300\n[base.pack]\ntarget = {{ ROut = 30.0 }}\n"),
                "[base] sets pack.target",
            ),
            (
                format!("{one}n = 300\ndynamics = [\"paper\"]\n"),
                "[dem.paper]",
            ),
            (
                format!("{one}n = 300\n[dem.unused]\n"),
                "not listed in dynamics",
            ),
            (format!("{one}n = 3\n"), "member 0"),
            (
                "pressures = [1.0, 1.0]\ninflations = [0.1]\nseeds = [1]\nn = 300\n".into(),
                "given twice",
            ),
            (
                "pressures = [1.0]\ninflations = [1.5]\nseeds = [1]\nn = 300\n".into(),
                "(0, 1)",
            ),
            (
                "pressures = [-1.0]\ninflations = [0.1]\nseeds = [1]\nn = 300\n".into(),
                "positive",
            ),
            (
                "inflations = [0.1]\nseeds = [1]\nn = 300\n".into(),
                "missing field `pressures`",
            ),
        ] {
            let m = err(&text);
            assert!(m.contains(what), "{text}\n→ {m}");
        }
    }

    #[test]
    fn geometries_and_named_dynamics_enter_the_members() {
        let text = r#"
geometries = [{ n = 300, r_in = 0.7 }, { n = 400 }]
pressures = 2.0
pressure_tol = 0.02
inflations = 0.15
seeds = [1]
dynamics = ["fire", "dem", "soft"]
cycles = 1
[dem.soft]
params = { dt = 1e-4, gamma_n = 10.0 }
[base]
bin_width = 2.0
"#;
        let m = Spec::parse(text).unwrap().members().unwrap();
        assert_eq!(m.len(), 6);
        assert_eq!(m[0].r_in, 0.7);
        assert_eq!(m[0].params.pack.r_in, 0.7);
        assert_eq!(m[3].r_in, 0.65);
        assert_eq!(m[0].params.dynamics, Dynamics::Fire);
        assert_eq!(m[1].params.dynamics, Dynamics::Dem(DemRelax::default()));
        match m[2].params.dynamics {
            Dynamics::Dem(d) => assert_eq!(d.params.gamma_n, 10.0),
            _ => panic!("soft is damped dynamics"),
        }
        assert!(m.iter().all(|m| m.params.bin_width == 2.0));
        assert!(m[2].name.contains("-rin0.7-") && m[2].name.contains("-soft-"));
        assert_eq!(
            m[0].params.pack.target,
            Target::Pressure {
                p: 2.0,
                rel_tol: 0.02
            }
        );
    }

    #[test]
    fn the_example_spec_is_valid() {
        let text = include_str!("../../../examples/ensemble-small.toml");
        let m = Spec::parse(text).unwrap().members().unwrap();
        assert_eq!(m.len(), 3 * 2 * 4);
        assert!(m.iter().any(|m| m.dynamics == "paper"));
    }
}

//! Tests of suite parsing, validation and sampling.

use super::file::SuiteFile;
use super::*;
use crate::error::Error;

#[test]
fn builtins_parse() {
    for (name, _) in BUILTIN_SUITES {
        let s = Suite::builtin(name).unwrap();
        assert_eq!(&s.name, name);
        let again = Suite::from_toml(&s.to_toml(), "<rt>", None).unwrap();
        assert_eq!(again.to_toml(), s.to_toml());
    }
    let p = Suite::builtin("paper").unwrap();
    assert_eq!(p.samples(), 1000);
    assert!(p.paper_mode);
}

#[test]
fn overrides_validate() {
    let s = Suite::builtin("train").unwrap();
    let o = s.with_overrides(&[("speed.u_cmd".into(), toml::Value::Float(1.5))]).unwrap();
    assert_eq!(o.u_cmd, Range { lo: 1.5, hi: 1.5 });
    let err = s.with_overrides(&[("speed.ucmd".into(), toml::Value::Float(1.5))]).unwrap_err();
    assert!(err.to_string().contains("speed.ucmd"), "{err}");
    let bad = toml::Value::Array(vec![toml::Value::Float(2.0), toml::Value::Float(1.0)]);
    let err = s.with_overrides(&[("speed.u_cmd".into(), bad)]).unwrap_err();
    assert!(err.to_string().contains("low 2 > high 1"), "{err}");
    let err = s.with_overrides(&[("paper_mode".into(), toml::Value::Float(1.0))]).unwrap_err();
    assert!(err.to_string().contains("paper_mode"), "{err}");
    let err = s.with_overrides(&[("vehicle".into(), toml::Value::String("submarine".into()))]).unwrap_err();
    assert!(err.to_string().contains("vehicle"), "{err}");
}

#[test]
fn bad_files_name_the_field() {
    let text = BUILTIN_SUITES[1].1;
    for (from, to, field) in [
        ("episodes = 2000", "episodes = 0", "episodes"),
        ("duration = 100.0", "duration = -1.0", "duration"),
        ("u_cmd = [1.0, 2.0]", "u_cmd = [2.0, 1.0]", "speed.u_cmd"),
        ("u_cmd = [1.0, 2.0]", "u_cmd = [1.0, 2.0, 3.0]", "speed.u_cmd"),
        ("corridor = 30.0", "corridor = nan", "corridor"),
        ("direction = \"random\"", "direction = \"up\"", "path.direction"),
    ] {
        let err = Suite::from_toml(&text.replacen(from, to, 1), "s.toml", None).unwrap_err();
        match err {
            Error::Config { field: f, source_name, .. } => {
                assert_eq!(f, field);
                assert_eq!(source_name, "s.toml");
            }
            other => panic!("{from}: {other:?}"),
        }
    }
    let err = Suite::from_toml(&text.replacen("kinds = [", "kinds = [\"zigzag\", ", 1), "s.toml", None).unwrap_err();
    assert!(err.to_string().contains("zigzag"));
    // an inline vehicle is validated with its dotted field named
    let s = Suite::builtin("train").unwrap();
    let bad = s.resolved_toml().replacen("m = 30.48", "m = -1.0", 1);
    let err = Suite::from_toml(&bad, "s.toml", None).unwrap_err();
    assert!(err.to_string().contains("vehicle.rigid_body.m"), "{err}");
}

#[test]
fn unstable_integration_steps_are_refused() {
    let s = Suite::builtin("train").unwrap();
    let o = |cp: f64, sub: i64| s.with_overrides(&[("control_period".into(), toml::Value::Float(cp)), ("substeps".into(), toml::Value::Integer(sub)), ("duration".into(), toml::Value::Float(100.0))]);
    let err = o(1.0, 1).unwrap_err();
    let text = err.to_string();
    assert!(text.contains("control_period") && text.contains("substeps") && text.contains("largest stable step"), "{text}");
    assert!(text.contains("substeps >= 2"), "{text}");
    o(1.0, 2).unwrap();
    o(0.1, 1).unwrap();
    for (name, _) in BUILTIN_SUITES {
        let b = Suite::builtin(name).unwrap();
        assert!(b.control_period / b.substeps as Real <= b.vehicle.rk4_max_step(b.u_cmd.hi.max(b.u_cmd_after.hi)));
        for veh in crate::vehicle::BUILTIN_VEHICLES {
            b.with_overrides(&[("vehicle".into(), toml::Value::String(veh.0.into()))]).unwrap();
        }
    }
}

#[test]
fn to_toml_embeds_the_resolved_vehicle() {
    let dir = std::env::temp_dir().join(format!("rovtune-suite-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let veh = crate::vehicle::BUILTIN_VEHICLES[0].1.replacen("Izz = 3.45", "Izz = 4.25", 1);
    std::fs::write(dir.join("my_vehicle.toml"), veh).unwrap();
    let text = BUILTIN_SUITES[1].1.replacen("vehicle = \"remus100\"", "vehicle = \"my_vehicle.toml\"", 1);
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let s = Suite::load(&dir.join("s.toml").to_string_lossy()).unwrap();
    assert_eq!(s.vehicle.Izz, 4.25);
    let again = Suite::from_toml(&s.to_toml(), "<elsewhere>", None).unwrap();
    assert_eq!(again.vehicle, s.vehicle);
    assert_eq!(again.to_toml(), s.to_toml());
    assert!(!s.to_toml().contains("my_vehicle.toml"));
    assert_eq!(s.resolved_toml(), s.to_toml());
    // a built-in vehicle stays a name in to_toml, and is embedded in resolved_toml
    let b = Suite::builtin("train").unwrap();
    assert!(b.to_toml().contains("vehicle = \"remus100\""));
    let r = Suite::from_toml(&b.resolved_toml(), "<r>", None).unwrap();
    assert_eq!(r.vehicle, b.vehicle);
    assert_eq!(r.resolved_toml(), b.resolved_toml());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sampling_is_deterministic_and_in_range() {
    let s = Suite::builtin("train").unwrap();
    for seed in 0..200u64 {
        let (a, _) = s.sample(seed, 0);
        let (b, _) = s.sample(seed, 0);
        assert_eq!(a.values().map(f64::to_bits), b.values().map(f64::to_bits));
        assert!(a.u_cmd >= 1.0 && a.u_cmd <= 2.0);
        assert!(a.current_speed <= 0.5);
        assert!(a.lateral_offset.abs() <= 10.0);
        assert!(a.path.length > 0.0);
    }
    let (a, _) = s.sample(1, 0);
    let (b, _) = s.sample(1, 1);
    assert_ne!(a.u_cmd, b.u_cmd);
}

/// Dotted leaf keys of a table (the `vehicle` value is one leaf).
fn leaf_keys(t: &toml::Table) -> Vec<String> {
    let mut out = Vec::new();
    for (k, v) in t {
        match v.as_table() {
            Some(sec) if k != "vehicle" => out.extend(sec.keys().map(|kk| format!("{k}.{kk}"))),
            _ => out.push(k.clone()),
        }
    }
    out.sort();
    out
}

#[test]
fn every_parsed_field_has_a_schema_row() {
    // the fields the typed parser reads, from serialising what it parsed (a field added to
    // SuiteFile without a SUITE_FIELDS row shows up here)
    let t = schema::default_table();
    let f: SuiteFile = toml::Value::Table(t.clone()).try_into().unwrap();
    let parsed = leaf_keys(&toml::Table::try_from(&f).unwrap());
    let mut documented: Vec<String> = schema::SUITE_FIELDS.iter().map(|f| f.path.to_string()).collect();
    documented.sort();
    assert_eq!(parsed, documented);
    let mut keys: Vec<String> = SUITE_KEYS.iter().map(|k| k.to_string()).collect();
    keys.sort();
    assert_eq!(keys, documented);
    assert_eq!(leaf_keys(&t), documented);
}

#[test]
fn builtin_suites_are_complete_and_unchanged_by_defaults() {
    for (name, text) in BUILTIN_SUITES {
        let raw: toml::Table = text.parse().unwrap();
        let s = Suite::builtin(name).unwrap();
        assert_eq!(s.table, raw, "{name}: a default was filled into a built-in suite");
        assert!(schema::unknown_fields(&raw).is_empty());
    }
}

#[test]
fn a_two_line_suite_loads_with_the_defaults() {
    let s = Suite::from_toml("[path]\nkinds = [\"circle\", \"line\"]\n", "s.toml", None).unwrap();
    assert_eq!(s.path_kinds, vec![PathKind::Circle, PathKind::Line]);
    assert_eq!(s.name, "custom");
    assert_eq!(s.episodes, 100);
    assert_eq!(s.vehicle_name, "remus100");
    let train = Suite::builtin("train").unwrap();
    assert_eq!((s.u_cmd, s.current_speed, s.heading_error, s.duration), (train.u_cmd, train.current_speed, train.heading_error, train.duration));
    // the completed table round-trips
    let again = Suite::from_toml(&s.resolved_toml(), "<rt>", None).unwrap();
    assert_eq!(again.resolved_toml(), s.resolved_toml());
    let empty = Suite::from_toml("", "e.toml", None).unwrap();
    assert_eq!(empty.table, schema::default_table());
    assert_eq!(empty.path_kinds.len(), 4);
}

#[test]
fn unknown_fields_are_reported_at_once() {
    let text = "nme = \"x\"\n[paths]\nkinds = [\"line\"]\n[speed]\nucmd = 1.0\nk_u = 2.0\n[current]\nspeeed = 0.1\n";
    match Suite::from_toml(text, "s.toml", None).unwrap_err() {
        Error::Config { field, msg, source_name } => {
            assert_eq!(field, "current.speeed, nme, paths, speed.ucmd");
            assert_eq!(source_name, "s.toml");
            assert!(msg.contains("unknown suite fields") && msg.contains("speed.u_cmd"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
    // invalid values still name their field
    let err = Suite::from_toml("[speed]\nu_cmd = [2.0, 1.0]\n", "s.toml", None).unwrap_err();
    assert!(matches!(&err, Error::Config { field, .. } if field == "speed.u_cmd"), "{err:?}");
}

#[test]
fn the_template_loads_as_the_defaults() {
    let t: toml::Table = schema::template().parse().unwrap();
    assert_eq!(t, schema::default_table());
    let s = Suite::from_toml(&schema::template(), "t.toml", None).unwrap();
    assert_eq!(s.resolved_toml(), Suite::from_toml("", "e.toml", None).unwrap().resolved_toml());
    let md = schema::markdown_table();
    assert_eq!(md.lines().count(), schema::SUITE_FIELDS.len() + 2);
}

//! Bad input never panics: a deterministic generator derives well over 500 malformed or
//! adversarial decks from the decks in `cases/` and from minimal valid 2D and 3D decks, feeds
//! each through `case::parse` + `case::build_with` inside `catch_unwind`, and asserts an `Err`
//! whose message names the file and the key (or the line); a sample also goes through the real
//! binary (`resinflow check`), which must exit with code 2 and print `error:`, never `panicked`.
//!
//! The generator is table-driven: [`domain`] says what values a key accepts and [`REQUIRED`]
//! which keys must be present. A new deck key (porosity, permeability, inlets...) is covered by
//! adding it to these two tables and, for a new kind of conflict, one entry to
//! [`geometry_and_conflicts`].

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::Command;
use toml::Value;

/// Memory limit of the in-process builds (bytes): far below this machine, so that no
/// generated deck can allocate much.
const TEST_MEMORY_LIMIT: u64 = 64 << 20;

const MINIMAL_2D: &str = r#"
[case]
name = "minimal_2d"
dimension = 2
end_time = 0.1
gravity = [0.0, -9.81]

[solver]
dp = 0.01

[fluid]
density = 1000.0
viscosity = 0.001

[fluid.eos]
sound_speed = 20.0

[[region]]
name = "water"
kind = "fluid"
shape = { type = "box", min = [0.0, 0.0], max = [0.1, 0.1] }
velocity = [0.0, 0.0]
hydrostatic_surface = 0.1

[[region]]
name = "floor"
kind = "wall"
shape = { type = "polygon", points = [[-0.05, -0.04], [0.15, -0.04], [0.15, 0.02], [-0.05, 0.02]] }
priority = 2

[[region]]
name = "post"
kind = "wall"
shape = { type = "circle", center = [0.3, 0.05], radius = 0.03 }

[boundaries]
mirror = [{ axis = "x", position = -0.06, fluid_side = "above" }]
domain = { min = [-1.0, -1.0], max = [1.0, 1.0] }

[output]
frame_interval = 0.01
history_interval = 0.001
"#;

const MINIMAL_3D: &str = r#"
[case]
name = "minimal_3d"
dimension = 3
end_time = 0.1
gravity = [0.0, 0.0, -9.81]

[solver]
dp = 0.02
h_factor = 1.5
kernel = "wendland_c2"
lattice_origin = [0.0, 0.0, 0.0]

[fluid]
density = 1000.0

[fluid.eos]
p0 = 0.0
gamma = 7.0
max_velocity = 2.0
sound_speed_factor = 10.0

[fluid.artificial_viscosity]
alpha = 0.1
beta = 0.0

[[region]]
name = "drop"
kind = "fluid"
shape = { type = "sphere", center = [0.1, 0.1, 0.1], radius = 0.06 }

[[region]]
name = "pipe"
kind = "wall"
shape = { type = "difference", base = { type = "cylinder", start = [0.3, 0.1, 0.0], end = [0.3, 0.1, 0.2], radius = 0.06 }, minus = [{ type = "cylinder", start = [0.3, 0.1, -0.1], end = [0.3, 0.1, 0.3], radius = 0.03 }] }

[[region]]
name = "slab"
kind = "wall"
shape = { type = "intersection", shapes = [{ type = "box", min = [0.0, 0.0, -0.06], max = [0.4, 0.2, 0.0] }, { type = "union", shapes = [{ type = "box", min = [0.0, 0.0, -0.1], max = [0.2, 0.2, 0.1] }, { type = "box", min = [0.2, 0.0, -0.1], max = [0.4, 0.2, 0.1] }] }] }

[boundaries]
periodic = [{ axis = "y", min = 0.0, max = 0.2 }]

[output]
dir = "out/minimal_3d"
"#;

/// What values a key accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Domain {
    /// > 0 and finite (lengths, times, densities, moduli).
    Positive,
    /// (0, 1] (time-step factors).
    Factor,
    /// [0, 1].
    UnitInterval,
    /// >= 0 and finite.
    NonNegative,
    /// Any finite number (coordinates, levels, pressures).
    Finite,
    /// Integer 2 or 3.
    Dimension,
    /// Non-negative integer.
    Count,
    /// Any i32.
    Integer,
    /// Free text.
    Text,
    /// A name that must be non-empty.
    Name,
    /// One of these strings.
    Choice(&'static [&'static str]),
    /// A number > 0 or "auto".
    SpeedOrAuto,
    Bool,
}

/// The domain of a key, by its path without array indices (`region.shape.base.min`).
/// Keys inside shapes are classified by their own name.
fn domain(path: &str) -> Option<Domain> {
    use Domain::*;
    let exact = match path {
        "case.name" => Some(Name),
        "case.dimension" => Some(Dimension),
        "case.description" => Some(Text),
        "case.end_time" => Some(Positive),
        "case.stop_when_filled" => Some(Bool),
        "case.gravity" => Some(Finite),
        "solver.dp" | "solver.h_factor" | "solver.max_dt" | "solver.max_speed" => Some(Positive),
        "solver.kernel" => Some(Choice(&["cubic_spline", "wendland_c2"])),
        "solver.cfl" | "solver.viscous_factor" | "solver.force_factor" => Some(Factor),
        "solver.xsph" => Some(UnitInterval),
        "solver.variable_h" => Some(Bool),
        "solver.kernel_gradient_correction" => Some(Bool),
        "solver.continuity_correction" => Some(Bool),
        "solver.pressure_gradient_correction" => Some(Bool),
        "solver.reorder_interval" => Some(Count),
        "solver.lattice_origin" => Some(Finite),
        "fluid.density" => Some(Positive),
        "fluid.viscosity" => Some(NonNegative),
        "fluid.eos.p0" => Some(Finite),
        "fluid.eos.gamma" | "fluid.eos.bulk_modulus" | "fluid.eos.sound_speed" => Some(Positive),
        "fluid.eos.sound_speed_factor" => Some(Positive),
        "fluid.eos.max_velocity" => Some(SpeedOrAuto),
        "fluid.artificial_viscosity.alpha" | "fluid.artificial_viscosity.beta" => Some(NonNegative),
        "region.name" => Some(Name),
        "region.kind" => Some(Choice(&["fluid", "wall"])),
        "region.velocity" | "region.hydrostatic_surface" => Some(Finite),
        "region.priority" => Some(Integer),
        "boundaries.periodic.axis" | "boundaries.mirror.axis" => Some(Choice(&["x", "y", "z"])),
        "boundaries.periodic.min" | "boundaries.periodic.max" => Some(Finite),
        "boundaries.mirror.position" => Some(Finite),
        "boundaries.mirror.fluid_side" => Some(Choice(&["above", "below"])),
        "boundaries.domain.min" | "boundaries.domain.max" => Some(Finite),
        "output.dir" => Some(Name),
        "output.frame_interval" | "output.history_interval" => Some(Positive),
        _ => None,
    };
    if exact.is_some() || !path.starts_with("region.shape") {
        return exact;
    }
    match path.rsplit('.').next()? {
        "type" => Some(Choice(&[
            "box",
            "polygon",
            "circle",
            "sphere",
            "cylinder",
            "union",
            "intersection",
            "difference",
        ])),
        "radius" => Some(Positive),
        "min" | "max" | "center" | "start" | "end" | "points" => Some(Finite),
        _ => None,
    }
}

/// Keys that must be present (paths without indices); every field of a shape is required.
const REQUIRED: &[&str] = &[
    "case",
    "case.name",
    "case.dimension",
    "case.end_time",
    "solver",
    "solver.dp",
    "fluid",
    "fluid.density",
    "fluid.eos",
    // The one key that fixes B: removing it leaves none.
    "fluid.eos.sound_speed",
    "fluid.eos.max_velocity",
    "fluid.eos.bulk_modulus",
    "region",
    "region.name",
    "region.kind",
    "region.shape",
    "boundaries.periodic.axis",
    "boundaries.periodic.min",
    "boundaries.periodic.max",
    "boundaries.mirror.axis",
    "boundaries.mirror.position",
    "boundaries.mirror.fluid_side",
    "boundaries.domain.min",
    "boundaries.domain.max",
];

fn required(path: &str) -> bool {
    REQUIRED.contains(&path) || path.starts_with("region.shape")
}

/// One step of a key path.
#[derive(Debug, Clone)]
enum Seg {
    Key(String),
    Index(usize),
}

fn stripped(path: &[Seg]) -> String {
    path.iter()
        .filter_map(|s| match s {
            Seg::Key(k) => Some(k.as_str()),
            Seg::Index(_) => None,
        })
        .collect::<Vec<_>>()
        .join(".")
}

/// Every node of the deck with its path (tables, arrays and leaves).
fn nodes(v: &Value, path: &mut Vec<Seg>, out: &mut Vec<(Vec<Seg>, Value)>) {
    if !path.is_empty() {
        out.push((path.clone(), v.clone()));
    }
    match v {
        Value::Table(t) => {
            for (k, c) in t {
                path.push(Seg::Key(k.clone()));
                nodes(c, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                path.push(Seg::Index(i));
                nodes(c, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn node_mut<'a>(root: &'a mut Value, path: &[Seg]) -> Option<&'a mut Value> {
    let mut node = root;
    for s in path {
        node = match (s, node) {
            (Seg::Key(k), Value::Table(t)) => t.get_mut(k)?,
            (Seg::Index(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(node)
}

/// Replaces (or with `None` removes) the node at `path`.
fn with(root: &Value, path: &[Seg], new: Option<Value>) -> Value {
    let mut root = root.clone();
    let (last, parent) = path.split_last().expect("non-empty path");
    let parent = node_mut(&mut root, parent).expect("path exists");
    match (last, parent, new) {
        (Seg::Key(k), Value::Table(t), Some(v)) => {
            t.insert(k.clone(), v);
        }
        (Seg::Key(k), Value::Table(t), None) => {
            t.remove(k);
        }
        (Seg::Index(i), Value::Array(a), Some(v)) => a[*i] = v,
        (Seg::Index(i), Value::Array(a), None) => {
            a.remove(*i);
        }
        _ => unreachable!("path exists"),
    }
    root
}

/// What a generated deck must do.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// An `Err` naming the file and one of the tokens (or a line).
    Fail,
    /// No panic; an `Err`, if any, still names the file.
    NoPanic,
}

struct BadDeck {
    category: &'static str,
    /// File name the deck is reported under.
    file: String,
    bytes: Vec<u8>,
    overrides: Vec<String>,
    /// The message must contain one of these (empty: `line ` is required).
    tokens: Vec<String>,
    expect: Expect,
    /// Only in-process: the result depends on `TEST_MEMORY_LIMIT`.
    in_process_only: bool,
}

struct Generator {
    decks: Vec<BadDeck>,
    rng: u64,
}

impl Generator {
    /// splitmix64.
    fn next(&mut self) -> u64 {
        self.rng = self.rng.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    fn push(
        &mut self,
        category: &'static str,
        base: &str,
        text: String,
        tokens: Vec<String>,
        expect: Expect,
    ) {
        self.push_bytes(category, base, text.into_bytes(), vec![], tokens, expect);
    }

    fn push_bytes(
        &mut self,
        category: &'static str,
        base: &str,
        bytes: Vec<u8>,
        overrides: Vec<String>,
        tokens: Vec<String>,
        expect: Expect,
    ) {
        let file = format!("{base}-{category}-{:04}.toml", self.decks.len());
        self.decks.push(BadDeck {
            category,
            file,
            bytes,
            overrides,
            tokens,
            expect,
            in_process_only: false,
        });
    }

    fn push_value(
        &mut self,
        category: &'static str,
        base: &str,
        v: &Value,
        tokens: Vec<String>,
        expect: Expect,
    ) {
        let text = toml::to_string(v).expect("a table serialises");
        self.push(category, base, text, tokens, expect);
    }
}

/// Invalid numbers for a domain (the ones that must be refused).
fn invalid_numbers(d: Domain) -> Vec<f64> {
    let nonfinite = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let mut v = nonfinite.clone();
    match d {
        Domain::Positive => v.extend([-1.0, 0.0, -0.0, -1e308]),
        Domain::Factor => v.extend([-1.0, 0.0, -0.0, 1.5, 1e308, -1e308]),
        Domain::UnitInterval => v.extend([-1.0, 1.5, 1e308]),
        Domain::NonNegative => v.extend([-1.0, -1e308]),
        Domain::SpeedOrAuto => v.extend([-1.0, 0.0, -0.0]),
        Domain::Finite => {}
        _ => return vec![],
    }
    v
}

/// Extreme but possibly valid numbers: must not panic.
const STRESS_NUMBERS: [f64; 4] = [1e308, 5e-324, 1e-300, 1e300];

fn leaf_token(path: &[Seg]) -> String {
    path.iter()
        .rev()
        .find_map(|s| match s {
            Seg::Key(k) => Some(k.clone()),
            Seg::Index(_) => None,
        })
        .unwrap_or_default()
}

/// Tokens naming a mutated key: its own name, or (inside a shape, whose fields the TOML
/// deserialiser reports as the shape) `shape`, with the line number checked separately.
fn tokens_for(path: &[Seg]) -> Vec<String> {
    let mut t = vec![leaf_token(path)];
    if stripped(path).starts_with("region.shape") {
        t.push("shape".into());
    }
    t
}

/// Structured mutations of one valid deck.
///
/// `stress`: also try extreme values that may be valid (only for decks whose lattice is small,
/// since a valid deck is built in full).
fn mutate(g: &mut Generator, base: &str, text: &str, stress: bool) {
    let root = Value::Table(text.parse::<toml::Table>().expect("base deck parses"));
    for bogus in ["bogus_key", "Case", "regions"] {
        g.push_value(
            "unknown-key",
            base,
            &with(&root, &[Seg::Key(bogus.into())], Some(Value::Integer(1))),
            vec![bogus.into()],
            Expect::Fail,
        );
    }
    let mut all = vec![];
    nodes(&root, &mut vec![], &mut all);
    let dim = root["case"]["dimension"].as_integer().unwrap_or(2);
    for (path, value) in &all {
        let sp = stripped(path);
        let is_index = matches!(path.last(), Some(Seg::Index(_)));
        let parent_sp = stripped(&path[..path.len() - 1]);
        let dom = domain(&sp);
        let tokens = tokens_for(path);

        // Delete a required key (array elements are not keys).
        if !is_index && required(&sp) {
            let mut t = tokens.clone();
            if sp.starts_with("fluid.eos.") {
                t.push("fluid.eos".into());
            }
            if sp == "solver" {
                t.push("solver.dp".into());
            }
            g.push_value(
                "delete-required",
                base,
                &with(&root, path, None),
                t,
                Expect::Fail,
            );
        }

        // Unknown keys at every table level.
        if let Value::Table(_) = value {
            for bogus in ["bogus_key", "dpp", "Name"] {
                let mut p = path.clone();
                p.push(Seg::Key(bogus.into()));
                // An untagged table (one of several forms) can only name itself.
                g.push_value(
                    "unknown-key",
                    base,
                    &with(&root, &p, Some(Value::Integer(1))),
                    vec![bogus.into(), format!("{}: ", leaf_token(path))],
                    Expect::Fail,
                );
            }
        }

        // Wrong types (an integer where a float goes is fine: treat it as a float).
        let integer_key = matches!(
            dom,
            Some(Domain::Dimension | Domain::Count | Domain::Integer)
        );
        let as_float = Value::Float(0.0);
        let value_kind = match value {
            Value::Integer(_) if !integer_key => &as_float,
            v => v,
        };
        let wrong: Vec<Value> = match value_kind {
            Value::Table(_) => vec![
                Value::Integer(5),
                Value::String("x".into()),
                Value::Array(vec![]),
            ],
            Value::Array(_) => vec![
                Value::Float(1.0),
                Value::String("x".into()),
                toml::toml! { a = 1 }.into(),
                Value::Array(vec![Value::String("x".into()); 3]),
            ],
            Value::String(_) => vec![
                Value::Integer(7),
                Value::Array(vec![Value::Integer(1)]),
                toml::toml! { a = 1 }.into(),
            ],
            Value::Boolean(_) => vec![Value::String("yes".into()), Value::Integer(1)],
            Value::Integer(_) => vec![
                Value::String("2".into()),
                Value::Float(2.5),
                Value::Boolean(true),
            ],
            Value::Float(_) => vec![
                Value::String("0.1".into()),
                Value::Boolean(true),
                Value::Array(vec![Value::Float(1.0)]),
                toml::toml! { value = 1.0 }.into(),
                "1979-05-27T07:32:00Z"
                    .parse::<toml::value::Datetime>()
                    .map(Value::Datetime)
                    .expect("datetime"),
            ],
            Value::Datetime(_) => vec![],
        };
        for w in wrong {
            // A string where a number goes is fine for max_velocity only if it is "auto".
            if sp == "fluid.eos.max_velocity" && matches!(w, Value::Integer(_) | Value::Float(_)) {
                continue;
            }
            let mut t = tokens.clone();
            if is_index {
                t.push(leaf_token(path));
            }
            g.push_value(
                "wrong-type",
                base,
                &with(&root, path, Some(w)),
                t,
                Expect::Fail,
            );
        }

        // Bad numbers for each numeric key (scalars and vector components).
        let numeric = matches!(value, Value::Float(_) | Value::Integer(_));
        let dom_here = dom.or_else(|| if is_index { domain(&parent_sp) } else { None });
        if numeric {
            if let Some(d) = dom_here {
                for x in invalid_numbers(d) {
                    g.push_value(
                        "bad-number",
                        base,
                        &with(&root, path, Some(Value::Float(x))),
                        tokens.clone(),
                        Expect::Fail,
                    );
                }
                for x in STRESS_NUMBERS.iter().copied().filter(|_| stress) {
                    g.push_value(
                        "stress-number",
                        base,
                        &with(&root, path, Some(Value::Float(x))),
                        tokens.clone(),
                        Expect::NoPanic,
                    );
                }
                let ints: &[i64] = match d {
                    Domain::Dimension => &[0, 1, 4, -1, i64::MAX],
                    Domain::Count => &[-1, i64::MIN],
                    Domain::Integer => &[i64::MAX, i64::MIN],
                    _ => &[],
                };
                for &i in ints {
                    g.push_value(
                        "bad-number",
                        base,
                        &with(&root, path, Some(Value::Integer(i))),
                        tokens.clone(),
                        Expect::Fail,
                    );
                }
                if d == Domain::Dimension {
                    // The other dimension: every vector and shape is then the wrong size.
                    let other = if dim == 2 { 3 } else { 2 };
                    g.push_value(
                        "bad-number",
                        base,
                        &with(&root, path, Some(Value::Integer(other))),
                        vec!["dimension".into()],
                        Expect::Fail,
                    );
                }
            }
        }

        // Strings outside their choices, empty names.
        if let Value::String(s) = value {
            match dom {
                Some(Domain::Choice(choices)) => {
                    for bad in ["", "torus", "X", "FLUID", "fluid ", "\u{0}"] {
                        if !choices.contains(&bad) {
                            g.push_value(
                                "bad-enum",
                                base,
                                &with(&root, path, Some(Value::String(bad.into()))),
                                tokens.clone(),
                                Expect::Fail,
                            );
                        }
                    }
                }
                Some(Domain::SpeedOrAuto) => {
                    for bad in ["", "fast", "AUTO"] {
                        g.push_value(
                            "bad-enum",
                            base,
                            &with(&root, path, Some(Value::String(bad.into()))),
                            tokens.clone(),
                            Expect::Fail,
                        );
                    }
                }
                Some(Domain::Name) => {
                    g.push_value(
                        "bad-name",
                        base,
                        &with(&root, path, Some(Value::String(String::new()))),
                        tokens.clone(),
                        Expect::Fail,
                    );
                    if sp == "case.name" {
                        for bad in ["../escape", "a/b", "tab\there"] {
                            g.push_value(
                                "bad-name",
                                base,
                                &with(&root, path, Some(Value::String(bad.into()))),
                                tokens.clone(),
                                Expect::Fail,
                            );
                        }
                    }
                }
                _ => {
                    let _ = s;
                }
            }
        }

        // Vectors of the wrong length.
        if let (Value::Array(a), Some(Domain::Finite)) = (value, dom) {
            let numbers = a
                .iter()
                .all(|x| matches!(x, Value::Float(_) | Value::Integer(_)));
            if numbers {
                let mut shorter = a.clone();
                shorter.pop();
                let mut longer = a.clone();
                longer.push(Value::Float(0.0));
                for v in [shorter, longer, vec![]] {
                    g.push_value(
                        "wrong-length",
                        base,
                        &with(&root, path, Some(Value::Array(v))),
                        tokens.clone(),
                        Expect::Fail,
                    );
                }
            } else if a.len() >= 3 {
                // Polygon points: too few.
                for keep in 0..3 {
                    g.push_value(
                        "wrong-length",
                        base,
                        &with(&root, path, Some(Value::Array(a[..keep].to_vec()))),
                        tokens.clone(),
                        Expect::Fail,
                    );
                }
            }
        }
    }

    // Broken syntax: truncation at random byte offsets and random byte flips. Some of these
    // are still valid decks (a cut in a trailing comment, a changed digit): no panic is all
    // that is asserted. Inserted garbage lines are always errors.
    let bytes = text.as_bytes();
    for _ in 0..12 {
        let at = g.below(bytes.len());
        g.push_bytes(
            "truncated",
            base,
            bytes[..at].to_vec(),
            vec![],
            vec![],
            Expect::NoPanic,
        );
    }
    for _ in 0..12 {
        let mut b = bytes.to_vec();
        for _ in 0..1 + g.below(4) {
            let at = g.below(b.len());
            b[at] = (g.next() & 0xff) as u8;
        }
        g.push_bytes("byte-flip", base, b, vec![], vec![], Expect::NoPanic);
    }
    let lines: Vec<&str> = text.lines().collect();
    for junk in [
        "[[[",
        "\"unterminated",
        "= 3",
        "[case]",
        "key = ",
        "x = [1, 2",
        "a.b = { c = ",
        "\u{7}\u{0}",
        "dp = 0.1 0.2",
    ] {
        let at = g.below(lines.len() + 1);
        let mut l = lines.clone();
        l.insert(at, junk);
        g.push("syntax", base, l.join("\n"), vec![], Expect::Fail);
    }
}

/// Decks whose every key is well-typed but whose geometry or combination is wrong.
fn geometry_and_conflicts(g: &mut Generator) {
    let d2 = |shape: &str| {
        MINIMAL_2D.replace(
            "{ type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }",
            shape,
        )
    };
    let t = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let shapes_2d = [
        ("{ type = \"box\", min = [0.0, 0.0], max = [0.0, 0.1] }", t(&["min"])),
        ("{ type = \"box\", min = [0.1, 0.1], max = [0.0, 0.0] }", t(&["max > min"])),
        ("{ type = \"box\", min = [0.0, 0.0], max = [0.1, 0.001] }", t(&["no lattice point"])),
        ("{ type = \"box\", min = [0.0, 0.0, 0.0], max = [0.1, 0.1, 0.1] }", t(&["min"])),
        ("{ type = \"polygon\", points = [[0.0, 0.0], [1.0, 1.0]] }", t(&["points"])),
        ("{ type = \"polygon\", points = [[0.0, 0.0], [0.05, 0.05], [0.1, 0.1]] }", t(&["points", "degenerate"])),
        ("{ type = \"polygon\", points = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]] }", t(&["points"])),
        ("{ type = \"polygon\", points = [[0.0, 0.0], [0.1, 0.1], [0.1, 0.0], [0.0, 0.1]] }", t(&["points"])),
        ("{ type = \"polygon\", points = [[0.0, 0.0], [0.1, 0.0], [nan, 0.1]] }", t(&["points[2]"])),
        ("{ type = \"polygon\", points = [[0.0, 0.0], [0.1, 0.0, 0.3], [0.0, 0.1]] }", t(&["shape"])),
        ("{ type = \"polygon\", points = [] }", t(&["points"])),
        ("{ type = \"circle\", center = [0.05, 0.05], radius = 0.0 }", t(&["radius"])),
        ("{ type = \"circle\", center = [0.05, 0.05], radius = -0.1 }", t(&["radius"])),
        ("{ type = \"circle\", center = [0.05, 0.05], radius = 0.001 }", t(&["no lattice point"])),
        ("{ type = \"circle\", center = [1e308, 0.05], radius = 1e308 }", t(&["solver.dp"])),
        ("{ type = \"sphere\", center = [0.0, 0.0, 0.0], radius = 0.1 }", t(&["type"])),
        ("{ type = \"cylinder\", start = [0.0, 0.0, 0.0], end = [0.0, 0.0, 1.0], radius = 0.1 }", t(&["type"])),
        ("{ type = \"union\", shapes = [] }", t(&["shapes"])),
        ("{ type = \"intersection\", shapes = [] }", t(&["shapes"])),
        (
            "{ type = \"intersection\", shapes = [{ type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }, { type = \"box\", min = [0.5, 0.5], max = [0.6, 0.6] }] }",
            t(&["no lattice point"]),
        ),
        (
            "{ type = \"difference\", base = { type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }, minus = [{ type = \"box\", min = [-1.0, -1.0], max = [1.0, 1.0] }] }",
            t(&["no lattice point"]),
        ),
        (
            "{ type = \"difference\", base = { type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }, minus = [{ type = \"union\", shapes = [{ type = \"circle\", center = [0.0, 0.0], radius = nan }] }] }",
            t(&["minus[0].shapes[0].radius"]),
        ),
        ("{ type = \"box\", min = [-1e300, 0.0], max = [1e300, 0.1] }", t(&["solver.dp"])),
        ("{ type = \"box\", min = [-1.7e308, 0.0], max = [1.7e308, 0.1] }", t(&["solver.dp"])),
        ("{ type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1], min2 = [0.0] }", t(&["min2"])),
        ("{ type = \"box\" }", t(&["min"])),
        ("{ min = [0.0, 0.0], max = [0.1, 0.1] }", t(&["type"])),
        ("{ type = \"difference\", minus = [] }", t(&["base"])),
    ];
    for (shape, tokens) in shapes_2d {
        g.push(
            "degenerate-geometry",
            "minimal_2d",
            d2(shape),
            tokens,
            Expect::Fail,
        );
    }
    // Shapes nested to the TOML depth limit: an error, not a stack overflow.
    let mut deep = "{ type = \"box\", min = [0.0, 0.0], max = [0.1, 0.1] }".to_string();
    for _ in 0..200 {
        deep = format!("{{ type = \"union\", shapes = [{deep}] }}");
    }
    g.push(
        "degenerate-geometry",
        "minimal_2d",
        d2(&deep),
        vec![],
        Expect::Fail,
    );

    let d3 = |from: &str, to: &str| {
        assert!(MINIMAL_3D.contains(from), "{from}");
        MINIMAL_3D.replace(from, to)
    };
    let cases_3d = [
        ("radius = 0.06 }\n", "radius = 0.0 }\n", t(&["radius"])),
        ("end = [0.3, 0.1, 0.2]", "end = [0.3, 0.1, 0.0]", t(&["start and end"])),
        ("end = [0.3, 0.1, 0.2]", "end = [0.3, 0.1]", t(&["shape"])),
        ("{ type = \"sphere\", center = [0.1, 0.1, 0.1], radius = 0.06 }", "{ type = \"circle\", center = [0.1, 0.1], radius = 0.06 }", t(&["type"])),
        ("{ type = \"sphere\", center = [0.1, 0.1, 0.1], radius = 0.06 }", "{ type = \"polygon\", points = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]] }", t(&["type"])),
        ("max = [0.4, 0.2, 0.0]", "max = [0.4, 0.2, -0.2]", t(&["max > min"])),
        ("periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }]", "periodic = [{ axis = \"y\", min = 0.0, max = 0.05 }]", t(&["periodic[0]"])),
        ("periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }]", "periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }, { axis = \"y\", min = 0.0, max = 0.2 }]", t(&["periodic[1]"])),
        ("periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }]", "periodic = [{ axis = \"y\", min = 0.2, max = 0.0 }]", t(&["periodic[0]"])),
        ("periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }]", "periodic = [{ axis = \"y\", min = -1.7e308, max = 1.7e308 }]", t(&["periodic[0]"])),
        ("periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }]", "periodic = [{ axis = \"y\", min = 0.0, max = 0.2 }]\nmirror = [{ axis = \"y\", position = 0.0, fluid_side = \"above\" }]", t(&["mirror[0]"])),
        ("max_velocity = 2.0", "max_velocity = 2.0\nsound_speed = 20.0", t(&["fluid.eos"])),
        ("max_velocity = 2.0", "max_velocity = 2.0\nbulk_modulus = 1e5\nsound_speed = 1.0", t(&["fluid.eos"])),
        ("max_velocity = 2.0", "max_velocity = \"auto\"\nbulk_modulus = 1e5", t(&["fluid.eos"])),
        ("gravity = [0.0, 0.0, -9.81]", "gravity = [1e200, 1e200, 1e200]", t(&["gravity"])),
        ("lattice_origin = [0.0, 0.0, 0.0]", "lattice_origin = [1e300, 0.0, 0.0]", t(&["lattice_origin"])),
        ("lattice_origin = [0.0, 0.0, 0.0]", "lattice_origin = [0.0, 0.0]", t(&["lattice_origin"])),
        ("dp = 0.02", "dp = 1e-7", t(&["solver.dp"])),
        ("dp = 0.02", "dp = 1e-5", t(&["solver.dp"])),
        ("dp = 0.02", "dp = 1e-300", t(&["solver.dp"])),
        ("dp = 0.02", "dp = 1e300", t(&["solver.dp"])),
        ("dp = 0.02", "dp = 0.02\nh_factor = 1e308", t(&["h_factor"])),
        ("dir = \"out/minimal_3d\"", "dir = \"\"", t(&["output.dir"])),
    ];
    for (from, to, tokens) in cases_3d {
        g.push(
            "degenerate-geometry",
            "minimal_3d",
            d3(from, to),
            tokens,
            Expect::Fail,
        );
    }

    // Conflicts between regions and keys.
    let conflicts: Vec<(String, Vec<String>)> = vec![
        // A wall of equal priority overlapping the fluid.
        (MINIMAL_2D.replace("priority = 2", "priority = 0"), t(&["priority"])),
        (
            MINIMAL_2D.replace("center = [0.3, 0.05], radius = 0.03 }", "center = [0.05, 0.05], radius = 0.03 }\npriority = 0"),
            t(&["priority"]),
        ),
        (MINIMAL_2D.replace("name = \"floor\"", "name = \"water\""), t(&["unique"])),
        (MINIMAL_2D.replace("kind = \"fluid\"", "kind = \"wall\""), t(&["hydrostatic_surface", "fluid"])),
        (MINIMAL_2D.replace("hydrostatic_surface = 0.1\n", "").replace("kind = \"fluid\"", "kind = \"wall\""), t(&["fluid"])),
        (MINIMAL_2D.replace("gravity = [0.0, -9.81]", "gravity = [0.0, 0.0]"), t(&["hydrostatic_surface"])),
        (MINIMAL_2D.replace("hydrostatic_surface = 0.1", "hydrostatic_surface = 1e306"), t(&["hydrostatic_surface"])),
        (MINIMAL_2D.replace("axis = \"x\", position", "axis = \"z\", position"), t(&["mirror[0].axis"])),
        (MINIMAL_2D.replace("max = [1.0, 1.0] }", "max = [-2.0, 1.0] }"), t(&["boundaries.domain"])),
        (MINIMAL_2D.replace("sound_speed = 20.0", "max_velocity = \"auto\"").replace("gravity = [0.0, -9.81]", "gravity = [0.0, 0.0]"), t(&["max_velocity", "hydrostatic_surface"])),
        (
            MINIMAL_2D
                .replace("sound_speed = 20.0", "max_velocity = \"auto\"")
                .replace("gravity = [0.0, -9.81]", "gravity = [0.0, -1e300]"),
            t(&["gravity"]),
        ),
        (MINIMAL_2D.replace("end_time = 0.1", "end_time = 0.1\nend_time = 0.2"), vec![]),
        (MINIMAL_2D.replace("[output]", "[output]\n[output]"), vec![]),
        (format!("{MINIMAL_2D}\n[[case]]\nname = \"x\"\n"), vec![]),
        (MINIMAL_2D.replace("[[region]]", "[region]"), vec![]),
        (
            MINIMAL_2D.split("[[region]]").next().unwrap_or_default().to_string(),
            t(&["region"]),
        ),
        (format!("{MINIMAL_2D}\n[[region]]\nname = \"far\"\nkind = \"wall\"\nshape = {{ type = \"box\", min = [1e6, 1e6], max = [1.0000001e6, 1.0000001e6] }}\n"), t(&["solver.dp", "no lattice point"])),
    ];
    for (text, tokens) in conflicts {
        g.push("conflict", "minimal_2d", text, tokens, Expect::Fail);
    }

    // Memory: fits the lattice limit, not the (test) memory limit.
    for (base, from, to) in [
        ("minimal_2d", "dp = 0.01", "dp = 0.0002"),
        ("minimal_3d", "dp = 0.02", "dp = 0.002"),
    ] {
        let text = if base == "minimal_2d" {
            MINIMAL_2D
        } else {
            MINIMAL_3D
        };
        g.push(
            "memory",
            base,
            text.replace(from, to),
            vec!["solver.dp".into(), "--force".into()],
            Expect::Fail,
        );
        if let Some(d) = g.decks.last_mut() {
            d.in_process_only = true;
        }
    }

    // Empty, blank and binary decks.
    g.push_bytes(
        "garbage",
        "empty",
        vec![],
        vec![],
        vec!["case".into()],
        Expect::Fail,
    );
    g.push_bytes(
        "garbage",
        "blank",
        b"  \n\n\t\n# only a comment\n".to_vec(),
        vec![],
        vec!["case".into()],
        Expect::Fail,
    );
    g.push_bytes(
        "garbage",
        "bom",
        format!("\u{feff}{MINIMAL_2D}").into_bytes(),
        vec![],
        vec![],
        Expect::NoPanic,
    );
    g.push_bytes(
        "garbage",
        "nul",
        b"\0\0\0\0".to_vec(),
        vec![],
        vec![],
        Expect::Fail,
    );
    g.push_bytes(
        "garbage",
        "crlf",
        MINIMAL_2D.replace('\n', "\r\n").into_bytes(),
        vec![],
        vec![],
        Expect::NoPanic,
    );
    g.push_bytes(
        "garbage",
        "cr",
        MINIMAL_2D.replace('\n', "\r").into_bytes(),
        vec![],
        vec![],
        Expect::NoPanic,
    );
    for i in 0..24 {
        let n = 1 + g.below(2000);
        let mut b: Vec<u8> = (0..n).map(|_| (g.next() & 0xff) as u8).collect();
        if i % 2 == 1 {
            // Printable ASCII noise: valid UTF-8, invalid TOML.
            for x in &mut b {
                *x = b' ' + *x % 95;
            }
            b.insert(0, b'=');
        }
        g.push_bytes("garbage", "random", b, vec![], vec![], Expect::Fail);
    }
    let huge_name = format!("[case]\nname = \"{}\"\n", "n".repeat(1 << 20));
    g.push(
        "garbage",
        "long",
        huge_name,
        vec!["dimension".into()],
        Expect::Fail,
    );
    let many_points: String = (0..100_000)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 100_000.0;
            format!("[{}, {}]", 0.05 + 0.05 * a.cos(), 0.05 + 0.05 * a.sin())
        })
        .collect::<Vec<_>>()
        .join(", ");
    // A 1e5-point polygon is a fine shape: the deck fails on the NaN added to the end.
    g.push(
        "degenerate-geometry",
        "minimal_2d",
        d2(&format!(
            "{{ type = \"polygon\", points = [{many_points}, [nan, 0.0]] }}"
        )),
        vec!["points[100000]".into()],
        Expect::Fail,
    );
}

/// Malformed `--set` overrides on valid decks.
fn overrides(g: &mut Generator) {
    let bad: &[(&str, &str)] = &[
        ("noequals", "KEY=VALUE"),
        ("=1", "key"),
        (".=1", "empty segment"),
        ("solver..dp=1", "empty segment"),
        ("solver.dp.=1", "empty segment"),
        ("solver.dp=", "solver.dp"),
        ("solver.dp=[", "solver.dp"),
        ("solver.dp=\"str\"", "solver.dp"),
        ("solver.dp=small", "solver.dp"),
        ("solver.dp=nan", "solver.dp"),
        ("solver.dp=-inf", "solver.dp"),
        ("solver.dp=-1", "solver.dp"),
        ("solver.dp=0", "solver.dp"),
        ("solver.dp=1e-9", "solver.dp"),
        ("solver.dp=1\nx = 2", "one TOML value"),
        ("solver.dp={ a = 1 }", "solver.dp"),
        ("solver.dp.x=1", "not a table"),
        ("region.99.name=x", "out of range"),
        ("region.-1.name=x", "array index"),
        ("region.x.name=x", "array index"),
        ("region.0=5", "region[0]"),
        ("region=[]", "region"),
        ("region=5", "region"),
        ("region.0.shape.min=[1]", "min"),
        ("region.0.shape.type=torus", "type"),
        ("region.0.kind=liquid", "kind"),
        ("region.0.velocity=[0, 0, 0, 0]", "velocity"),
        ("case.name.sub=1", "not a table"),
        ("case.dimension=4", "case.dimension"),
        ("case.dimension=two", "case.dimension"),
        ("case=1", "case"),
        ("case.gravity=[nan, 0]", "gravity"),
        ("fluid.eos.sound_speed=inf", "sound_speed"),
        ("fluid.eos.bulk_modulus=1e5", "fluid.eos"),
        ("fluid.density=-0.0", "fluid.density"),
        ("bogus=1", "bogus"),
        ("solver.bogus=1", "bogus"),
        (
            "boundaries.periodic=[{ axis = \"w\", min = 0, max = 1 }]",
            "axis",
        ),
        ("output.frame_interval=0", "frame_interval"),
    ];
    for (o, token) in bad {
        g.push_bytes(
            "override",
            "minimal_2d",
            MINIMAL_2D.as_bytes().to_vec(),
            vec![o.to_string()],
            vec![token.to_string()],
            Expect::Fail,
        );
    }
    let deep = format!("{}=1", vec!["a"; 5000].join("."));
    g.push_bytes(
        "override",
        "minimal_2d",
        MINIMAL_2D.as_bytes().to_vec(),
        vec![deep],
        vec!["segments".into()],
        Expect::Fail,
    );
    let many: Vec<String> = (0..200)
        .map(|i| format!("solver.dp={}", 0.01 + i as f64 * 1e-4))
        .chain(["solver.dp=-1".to_string()])
        .collect();
    g.push_bytes(
        "override",
        "minimal_2d",
        MINIMAL_2D.as_bytes().to_vec(),
        many,
        vec!["solver.dp".into()],
        Expect::Fail,
    );
}

// ---- Runaway-guard and checkpoint keys (restart helper's block) -------------------------------

/// Bad values of the runaway-guard keys (`solver.min_dt`, `min_dt_fraction`, `mass_tolerance`,
/// `on_mass_drift`) and the checkpoint cadences (`output.checkpoint_interval`,
/// `checkpoint_wall_interval`), in the deck text and as `--set` overrides: each refused with
/// its key named.
fn robustness_keys(g: &mut Generator) {
    let bad: &[(&str, &str, &str)] = &[
        ("solver", "min_dt = 0.0", "solver.min_dt"),
        ("solver", "min_dt = -1e-6", "solver.min_dt"),
        ("solver", "min_dt = nan", "solver.min_dt"),
        ("solver", "min_dt = inf", "solver.min_dt"),
        ("solver", "min_dt = \"small\"", "min_dt"),
        ("solver", "min_dt_fraction = 1.0", "solver.min_dt_fraction"),
        ("solver", "min_dt_fraction = -0.1", "solver.min_dt_fraction"),
        ("solver", "min_dt_fraction = nan", "solver.min_dt_fraction"),
        (
            "solver",
            "min_dt_fraction = 1e300",
            "solver.min_dt_fraction",
        ),
        ("solver", "mass_tolerance = 0.0", "solver.mass_tolerance"),
        ("solver", "mass_tolerance = -1e-9", "solver.mass_tolerance"),
        ("solver", "mass_tolerance = inf", "solver.mass_tolerance"),
        ("solver", "mass_tolerance = nan", "solver.mass_tolerance"),
        ("solver", "on_mass_drift = \"maybe\"", "on_mass_drift"),
        ("solver", "on_mass_drift = 1", "on_mass_drift"),
        (
            "output",
            "checkpoint_interval = 0.0",
            "output.checkpoint_interval",
        ),
        (
            "output",
            "checkpoint_interval = -0.5",
            "output.checkpoint_interval",
        ),
        (
            "output",
            "checkpoint_interval = nan",
            "output.checkpoint_interval",
        ),
        (
            "output",
            "checkpoint_wall_interval = 0.0",
            "output.checkpoint_wall_interval",
        ),
        (
            "output",
            "checkpoint_wall_interval = -inf",
            "output.checkpoint_wall_interval",
        ),
    ];
    for (section, line, token) in bad {
        let header = format!("[{section}]\n");
        assert!(MINIMAL_2D.contains(&header), "{header}");
        let text = MINIMAL_2D.replacen(&header, &format!("{header}{line}\n"), 1);
        g.push(
            "robustness",
            "minimal_2d",
            text,
            vec![token.to_string()],
            Expect::Fail,
        );
        let (key, value) = line.split_once(" = ").expect("key = value");
        g.push_bytes(
            "robustness",
            "minimal_2d",
            MINIMAL_2D.as_bytes().to_vec(),
            vec![format!("{section}.{key}={value}")],
            vec![token.to_string()],
            Expect::Fail,
        );
    }
}

// ---- end of the restart helper's block ---------------------------------------------------------

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Whether a deck parses and builds (no memory limit): `Err(message)` if not.
fn builds(name: &str, text: &str) -> Result<(), String> {
    let loaded = case::parse(Path::new(name), text, &[]).map_err(|e| e.to_string())?;
    case::build_with(&loaded, &case::BuildOptions::default())
        .map(drop)
        .map_err(|e| e.to_string())
}

/// The valid decks the generator starts from: the two minimal ones (which must build) and
/// every deck in cases/ that builds with this version of the `case` crate; the others are
/// returned apart (a deck for a solver path that is not wired yet) and listed by the test.
fn base_decks() -> (Vec<(String, String)>, Vec<String>) {
    let mut bases = vec![
        ("minimal_2d".to_string(), MINIMAL_2D.to_string()),
        ("minimal_3d".to_string(), MINIMAL_3D.to_string()),
    ];
    for (name, text) in &bases {
        if let Err(e) = builds(name, text) {
            panic!("base deck {name} must be valid: {e}");
        }
    }
    let mut skipped = vec![];
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo().join("cases"))
        .expect("cases/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    for f in files {
        let name = f
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        let text = std::fs::read_to_string(&f).expect("case deck reads");
        match builds(&name, &text) {
            Ok(()) => bases.push((name, text)),
            Err(e) => skipped.push(format!("{name}: {}", e.lines().next().unwrap_or_default())),
        }
    }
    (bases, skipped)
}

fn generate() -> Vec<BadDeck> {
    let mut g = Generator {
        decks: vec![],
        rng: 0x005e_ed0f_dec5,
    };
    let (bases, _) = base_decks();
    assert!(bases.len() >= 3, "at least one deck of cases/ must build");
    for (name, text) in bases {
        let stress = name.starts_with("minimal");
        mutate(&mut g, &name, &text, stress);
    }
    geometry_and_conflicts(&mut g);
    overrides(&mut g);
    robustness_keys(&mut g);
    rheology_variants(&mut g);
    g.decks
}

/// Parses and builds in-process; `Err(panic message)` if anything panicked.
fn run_in_process(d: &BadDeck) -> Result<Result<(), String>, String> {
    let opts = case::BuildOptions {
        force: false,
        memory_limit_bytes: Some(TEST_MEMORY_LIMIT),
    };
    catch_unwind(AssertUnwindSafe(|| {
        let loaded = case::parse_bytes(Path::new(&d.file), &d.bytes, &d.overrides)
            .map_err(|e| e.to_string())?;
        case::build_with(&loaded, &opts)
            .map(drop)
            .map_err(|e| e.to_string())
    }))
    .map_err(|p| {
        p.downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "non-string panic".into())
    })
}

/// Whether `message` names the deck's file and a key (or a line).
fn names_key_or_line(d: &BadDeck, message: &str) -> bool {
    // The file name itself must not count as naming a key (`minimal_2d` contains `min`).
    let Some(rest) = message.strip_prefix(&format!("{}: ", d.file)) else {
        return false;
    };
    let line = rest.contains("line ");
    // Inside a shape (an internally tagged enum: region/preform `shape`, `mould.inserts`) serde
    // loses the inner key: the message names the shape's key path and the line instead.
    // The same for the tagged laws of a gap-bound preform (`preform.gap.porosity_law`, ...).
    let names_shape =
        rest.contains(".shape") || rest.contains("mould.inserts") || rest.contains("_law");
    d.tokens.iter().any(|t| rest.contains(t.as_str()))
        || (line && (d.tokens.is_empty() || d.tokens.iter().any(|t| t == "shape") || names_shape))
}

#[test]
fn malformed_decks_give_clean_errors_and_never_panic() {
    let start = std::time::Instant::now();
    for s in base_decks().1 {
        println!("not a base deck (does not build yet): {s}");
    }
    let decks = generate();
    let mut counts: BTreeMap<&str, (usize, usize, usize)> = BTreeMap::new();
    let mut examples: BTreeMap<&str, String> = BTreeMap::new();
    let mut failures = vec![];
    let mut must_fail = 0;
    // Silence the default hook so a panic is reported once, by the assertion below.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for d in &decks {
        let entry = counts.entry(d.category).or_default();
        entry.0 += 1;
        match run_in_process(d) {
            Err(panic) => failures.push(format!("{} [{}]: PANIC {panic}", d.file, d.category)),
            Ok(Ok(())) => {
                if d.expect == Expect::Fail {
                    failures.push(format!(
                        "{} [{}]: accepted a deck that must fail: {:?}",
                        d.file,
                        d.category,
                        String::from_utf8_lossy(&d.bytes[..d.bytes.len().min(300)])
                    ));
                }
            }
            Ok(Err(message)) => {
                entry.1 += 1;
                examples
                    .entry(d.category)
                    .or_insert_with(|| message.clone());
                if d.expect == Expect::Fail {
                    must_fail += 1;
                    if names_key_or_line(d, &message) {
                        entry.2 += 1;
                    } else {
                        failures.push(format!(
                            "{} [{}]: message names neither {:?} nor a line: {message}",
                            d.file, d.category, d.tokens
                        ));
                    }
                } else if !message.contains(&d.file) {
                    failures.push(format!(
                        "{} [{}]: message does not name the file: {message}",
                        d.file, d.category
                    ));
                } else {
                    entry.2 += 1;
                }
            }
        }
    }
    std::panic::set_hook(hook);
    println!(
        "{:<22} {:>6} {:>6} {:>8}",
        "category", "decks", "errors", "clean"
    );
    for (c, (n, e, ok)) in &counts {
        println!("{c:<22} {n:>6} {e:>6} {ok:>8}");
    }
    for (c, m) in &examples {
        println!("e.g. {c}: {}", m.lines().next().unwrap_or_default());
    }
    println!(
        "{} decks ({must_fail} that must fail) in {:.2} s",
        decks.len(),
        start.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} problems:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(must_fail >= 500, "only {must_fail} decks that must fail");
}

#[test]
fn the_binary_exits_2_on_malformed_decks() {
    let decks = generate();
    let dir = std::env::temp_dir().join(format!("resinflow-bad-input-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    // A deterministic sample over every category: ~30 decks.
    let candidates: Vec<&BadDeck> = decks
        .iter()
        .filter(|d| d.expect == Expect::Fail && !d.in_process_only)
        .collect();
    let step = (candidates.len() / 30).max(1);
    let mut sample: Vec<&BadDeck> = candidates.iter().step_by(step).copied().collect();
    for c in [
        "override",
        "garbage",
        "conflict",
        "degenerate-geometry",
        "syntax",
    ] {
        if let Some(d) = candidates.iter().find(|d| d.category == c) {
            sample.push(d);
        }
    }
    for d in &sample {
        let path = dir.join(&d.file);
        std::fs::write(&path, &d.bytes).expect("write deck");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_resinflow"));
        cmd.arg("check").arg(&path);
        for o in &d.overrides {
            cmd.arg("--set").arg(o);
        }
        let out = cmd.output().expect("run resinflow");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{} [{}]: exit {:?}, stderr: {stderr}",
            d.file,
            d.category,
            out.status.code()
        );
        assert!(stderr.contains("error:"), "{}: {stderr}", d.file);
        assert!(!stderr.contains("panicked"), "{}: {stderr}", d.file);
        assert!(stderr.contains(&d.file), "{}: {stderr}", d.file);
    }
    println!(
        "{} decks through `resinflow check`: all exit 2",
        sample.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------------
// Rheology block (fluid.rheology, solver.start_up): malformed variants of the minimal 2D deck.
// ---------------------------------------------------------------------------------------------

/// Malformed `fluid.rheology` and `solver.start_up` keys: each must fail naming the key.
fn rheology_variants(g: &mut Generator) {
    let fluid = |r: &str| MINIMAL_2D.replace("viscosity = 0.001", r);
    let solver = |r: &str| MINIMAL_2D.replace("dp = 0.01", &format!("dp = 0.01\n{r}"));
    let carreau = "model = \"carreau\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, alpha = 2.0";
    let t = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let variants: Vec<(String, Vec<String>)> = vec![
        // both laws given
        (
            MINIMAL_2D.replace(
                "viscosity = 0.001",
                "viscosity = 0.001\nrheology = { model = \"newtonian\", mu = 0.001 }",
            ),
            t(&["fluid.viscosity"]),
        ),
        (fluid("rheology = { model = \"bingham\", mu = 1.0 }"), t(&["fluid.rheology.model", "line "])),
        (fluid("rheology = { mu = 1.0 }"), t(&["fluid.rheology.model"])),
        (fluid("rheology = { model = 3, mu = 1.0 }"), t(&["fluid.rheology.model", "line "])),
        (fluid("rheology = \"carreau\""), t(&["fluid.rheology"])),
        (fluid("rheology = [1.0]"), t(&["fluid.rheology"])),
        (fluid("rheology = { model = \"newtonian\" }"), t(&["fluid.rheology.mu"])),
        (fluid("rheology = { model = \"newtonian\", mu = -1.0 }"), t(&["fluid.rheology.mu"])),
        (fluid("rheology = { model = \"newtonian\", mu = nan }"), t(&["fluid.rheology.mu"])),
        (fluid("rheology = { model = \"newtonian\", mu = 1.0, yield = 2.0 }"), t(&["yield"])),
        (fluid(&format!("rheology = {{ {carreau} }}")), t(&["fluid.rheology.beta"])),
        (fluid(&format!("rheology = {{ {carreau}, beta = 1.5 }}")), t(&["fluid.rheology"])),
        (fluid(&format!("rheology = {{ {carreau}, beta = -0.5 }}")), t(&["fluid.rheology"])),
        (fluid(&format!("rheology = {{ {carreau}, beta = inf }}")), t(&["fluid.rheology.beta"])),
        (fluid(&format!("rheology = {{ {carreau}, beta = \"x\" }}")), t(&["fluid.rheology.beta", "line "])),
        (fluid(&format!("rheology = {{ {carreau}, beta = 0.3, n = 0.5 }}")), t(&["fluid.rheology.n"])),
        (
            fluid("rheology = { model = \"carreau\", mu_0 = 0.1, mu_inf = 2.0, xi = 0.5, alpha = 2.0, beta = 0.3 }"),
            t(&["fluid.rheology"]),
        ),
        (
            fluid("rheology = { model = \"carreau\", mu_0 = 2.0, mu_inf = 0.1, xi = -0.5, alpha = 2.0, beta = 0.3 }"),
            t(&["fluid.rheology"]),
        ),
        (
            fluid("rheology = { model = \"carreau\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, alpha = 0.0, beta = 0.3 }"),
            t(&["fluid.rheology"]),
        ),
        (fluid("rheology = { model = \"power_law\", consistency = 1.0, n = 0.5 }"), t(&["fluid.rheology.mu_max"])),
        (
            fluid("rheology = { model = \"power_law\", consistency = 0.0, n = 0.5, mu_max = 1.0 }"),
            t(&["fluid.rheology"]),
        ),
        (
            fluid("rheology = { model = \"power_law\", consistency = 1.0, n = -1.0, mu_max = 1.0 }"),
            t(&["fluid.rheology"]),
        ),
        (
            fluid("rheology = { model = \"power_law\", consistency = 1.0, n = 0.5, mu_max = 0.0 }"),
            t(&["fluid.rheology"]),
        ),
        (
            fluid("rheology = { model = \"power_law\", consistency = 1.0, n = 0.5, mu_max = 1e999 }"),
            t(&["fluid.rheology.mu_max", "line "]),
        ),
        (
            fluid("rheology = { model = \"cross\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5 }"),
            t(&["fluid.rheology.m"]),
        ),
        (
            fluid("rheology = { model = \"cross\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, m = 0.0 }"),
            t(&["fluid.rheology"]),
        ),
        (
            fluid("rheology = { model = \"cross\", mu_0 = 2.0, mu_inf = 0.1, xi = 0.5, m = 1.0, alpha = 2.0 }"),
            t(&["fluid.rheology.alpha"]),
        ),
        (solver("start_up = { duration = 0.0 }"), t(&["solver.start_up.duration"])),
        (solver("start_up = { duration = -1.0 }"), t(&["solver.start_up.duration"])),
        (solver("start_up = { duration = nan }"), t(&["solver.start_up.duration"])),
        (solver("start_up = { }"), t(&["solver.start_up.duration"])),
        (solver("start_up = 0.1"), t(&["solver.start_up"])),
        (solver("start_up = { duration = 0.1, ramp = 2 }"), t(&["ramp"])),
        (
            solver("start_up = { duration = 0.1, artificial_viscosity = { alpha = -1.0, beta = 0.0 } }"),
            t(&["solver.start_up.artificial_viscosity.alpha"]),
        ),
        (
            solver("start_up = { duration = 0.1, artificial_viscosity = { alpha = 1.0, beta = nan } }"),
            t(&["solver.start_up.artificial_viscosity.beta"]),
        ),
        (
            solver("start_up = { duration = 0.1, artificial_viscosity = { alpha = 1.0 } }"),
            t(&["solver.start_up.artificial_viscosity.beta"]),
        ),
        (
            solver("start_up = { duration = 0.1, artificial_viscosity = 1.0 }"),
            t(&["solver.start_up.artificial_viscosity"]),
        ),
    ];
    for (text, tokens) in variants {
        g.push("rheology", "minimal_2d", text, tokens, Expect::Fail);
    }
}

//! Property tests: the case loader never panics, whatever the text, and every refusal names
//! the file and where the problem is (a dotted key, a line, or a field name). Inputs are
//! arbitrary strings and byte strings (decoded lossily, as a file read would fail on
//! invalid UTF-8 otherwise), and mutations of the shipped `cases/*.toml`: deleted lines,
//! values replaced by values of other types, truncation, inserted unicode, duplicated lines.
//! A few hundred cases in all (each shipped case builds its cell meshes), a few seconds.

use std::path::{Path, PathBuf};

use cellflow_io::config::parse_case_in;
use proptest::prelude::*;

const FILE: &str = "case.toml";

fn cases_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../cases")
}

fn shipped() -> Vec<String> {
    let mut v: Vec<(PathBuf, String)> = std::fs::read_dir(cases_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("toml"))
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect();
    v.sort();
    assert!(v.len() >= 5, "shipped cases not found");
    v.into_iter().map(|(_, t)| t).collect()
}

/// Loads `text`; on refusal, asserts the message names the file and a location.
fn check(text: &str) {
    let dir = cases_dir();
    if let Err(e) = parse_case_in(text, FILE, &[], Some(&dir)) {
        let msg = e.to_string();
        assert_eq!(e.file, FILE);
        assert!(msg.starts_with("case.toml: "), "{msg}");
        // A dotted key of ours, a TOML syntax error's line, serde's path of the value
        // (`in \`domain.cells\``), or the missing / unknown top-level field.
        let located = !e.key.is_empty()
            || msg.contains("TOML parse error at line ")
            || msg.contains("\nin `")
            || msg.contains("missing field `")
            || msg.contains("unknown field `");
        assert!(located, "no key, line or field named: {msg}");
    }
}

#[derive(Debug, Clone)]
enum Mutation {
    DeleteLine(usize),
    ReplaceValue(usize, usize),
    Truncate(usize),
    Insert(usize, char),
    DuplicateLine(usize),
}

const VALUES: &[&str] = &[
    "true",
    "-1",
    "0",
    "1e400",
    "nan",
    "inf",
    "99999999999",
    "3.5",
    "\"\"",
    "\"x\"",
    "\"20 um\"",
    "\"-3 Pa*s\"",
    "\"1 kg\"",
    "[]",
    "[1, 2]",
    "[\"a\", \"b\", \"c\"]",
    "{}",
    "{ a = 1 }",
    "1979-05-27",
    "\"\u{1F600}\"",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::DeleteLine),
        (any::<usize>(), 0..VALUES.len()).prop_map(|(l, v)| Mutation::ReplaceValue(l, v)),
        any::<usize>().prop_map(Mutation::Truncate),
        // No ASCII digits: a digit inserted into a vertex count could ask for a mesh of
        // millions of vertices, which is valid but slow.
        (
            any::<usize>(),
            any::<char>().prop_filter("no digit", |c| !c.is_ascii_digit())
        )
            .prop_map(|(p, c)| Mutation::Insert(p, c)),
        any::<usize>().prop_map(Mutation::DuplicateLine),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        return String::new();
    }
    let n = lines.len();
    match *m {
        Mutation::DeleteLine(i) => {
            lines.remove(i % n);
        }
        Mutation::ReplaceValue(i, v) => {
            // The i-th `key = value` line (modulo their count).
            let kv: Vec<usize> = (0..n).filter(|&j| lines[j].contains(" = ")).collect();
            if let Some(&j) = kv.get(i % kv.len().max(1)) {
                let key = lines[j].split(" = ").next().unwrap_or("").to_string();
                lines[j] = format!("{key} = {}", VALUES[v]);
            }
        }
        Mutation::Truncate(p) => {
            let t = lines.join("\n");
            let mut cut = p % (t.len() + 1);
            while !t.is_char_boundary(cut) {
                cut -= 1;
            }
            return t[..cut].to_string();
        }
        Mutation::Insert(p, c) => {
            let t = lines.join("\n");
            let mut at = p % (t.len() + 1);
            while !t.is_char_boundary(at) {
                at -= 1;
            }
            let mut s = t[..at].to_string();
            s.push(c);
            s.push_str(&t[at..]);
            return s;
        }
        Mutation::DuplicateLine(i) => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_strings_never_panic(s in any::<String>()) {
        check(&s);
    }

    #[test]
    fn arbitrary_bytes_never_panic(b in prop::collection::vec(any::<u8>(), 0..400)) {
        check(&String::from_utf8_lossy(&b));
    }

    #[test]
    fn toml_like_text_never_panics(
        lines in prop::collection::vec(
            (
                prop::sample::select(vec![
                    "[case]", "[domain]", "[fluid]", "[time]", "[[cells]]", "[health]",
                    "[cells.membrane]", "name", "units", "cells", "length", "topology",
                    "reynolds", "dt", "steps", "shape", "vertices", "center",
                    "on_failure", "max_retries",
                ]),
                0..VALUES.len(),
            ),
            0..16,
        )
    ) {
        let text: String = lines
            .iter()
            .map(|(k, v)| if k.starts_with('[') { format!("{k}\n") } else { format!("{k} = {}\n", VALUES[*v]) })
            .collect();
        check(&text);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn mutated_shipped_cases_never_panic(
        which in any::<usize>(),
        muts in prop::collection::vec(mutation(), 1..4),
    ) {
        let cases = shipped();
        let mut text = cases[which % cases.len()].clone();
        for m in &muts {
            text = apply(&text, m);
        }
        check(&text);
    }
}

//! The workspace's layering, as `cargo metadata` and the sources state it:
//! what two processes share is a library under `common/` (or `firmware/`),
//! so no crate's normal dependencies include a crate under `services/`; the
//! libraries that run no process (`paul-twin`, `paul-vision`,
//! `paul-kinematics`) do not depend on zenoh or tokio; `paulctl` and the lab link no
//! OpenCV and the contract alone (`paul-common` without its default
//! features) no zenoh, tokio, mcap or OpenCV, in their whole trees; and
//! inside every crate no top-level modules import each other, directly or
//! through others.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use paul_integration::root;

/// Every workspace package: its name, manifest folder, and its normal
/// (not dev, not build) dependencies as `(name, path if local)`.
struct Package {
    name: String,
    dir: PathBuf,
    normal: Vec<(String, Option<PathBuf>)>,
}

/// `cargo <args>` in the workspace, offline; its standard output.
fn cargo(args: &[&str]) -> Vec<u8> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(args)
        .arg("--offline")
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn packages() -> Vec<Package> {
    let out = cargo(&["metadata", "--format-version", "1", "--no-deps"]);
    let meta: serde_json::Value = serde_json::from_slice(&out).unwrap();
    meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Package {
            name: p["name"].as_str().unwrap().to_string(),
            dir: Path::new(p["manifest_path"].as_str().unwrap())
                .parent()
                .unwrap()
                .to_path_buf(),
            normal: p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null())
                .map(|d| {
                    (
                        d["name"].as_str().unwrap().to_string(),
                        d["path"].as_str().map(PathBuf::from),
                    )
                })
                .collect(),
        })
        .collect()
}

#[test]
fn no_crate_links_a_service_and_the_pure_libraries_join_no_network() {
    let services = root().join("services");
    let mut wrong = Vec::new();
    for p in packages() {
        for (dep, path) in &p.normal {
            if path.as_ref().is_some_and(|d| d.starts_with(&services)) {
                wrong.push(format!("{} depends on the service crate {dep}", p.name));
            }
        }
        if ["paul-twin", "paul-vision", "paul-kinematics"].contains(&p.name.as_str()) {
            for (dep, _) in &p.normal {
                if ["zenoh", "tokio"].contains(&dep.as_str()) {
                    wrong.push(format!("{} (no process) depends on {dep}", p.name));
                }
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// The crates in `package`'s tree of normal dependencies (`cargo tree`).
fn normal_tree(package: &str, features: &[&str]) -> BTreeSet<String> {
    let mut args = vec!["tree", "-p", package, "-e", "normal", "--prefix", "none"];
    args.extend_from_slice(features);
    String::from_utf8_lossy(&cargo(&args))
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

#[test]
fn paulctl_and_the_lab_link_no_opencv_and_the_contract_alone_no_runtime() {
    // paulctl, and the lab a lab's own program links to run the experiments.
    for client in ["paul-ctl", "paul-lab"] {
        let tree = normal_tree(client, &[]);
        assert!(tree.contains("zenoh"), "the tree was read: {tree:?}");
        assert!(!tree.contains("opencv"), "{client}'s tree holds opencv");
    }
    let contract = normal_tree("paul-common", &["--no-default-features"]);
    assert!(
        contract.contains("serde"),
        "the tree was read: {contract:?}"
    );
    for heavy in ["zenoh", "tokio", "mcap", "opencv"] {
        assert!(
            !contract.contains(heavy),
            "the contract's tree holds {heavy}"
        );
    }
}

/// The top-level modules of a crate each file under `src` belongs to, and
/// the other top-level modules its non-test code names: `crate::<module>`,
/// a group `crate::{a, b}`, or the same through `super::` from the file's
/// own depth (`super::b` in `src/a.rs`, `super::super::b` in `src/a/x.rs`).
fn module_imports(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap();
        let top = rel.iter().next().unwrap().to_string_lossy();
        let top = top.trim_end_matches(".rs").to_string();
        let depth = rel.iter().count() - usize::from(rel.ends_with("mod.rs"));
        if ["lib", "main", "tests"].contains(&top.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        // Unit tests (the module at the end of a file) may reach anywhere.
        let code: String = text
            .split("#[cfg(test)]")
            .next()
            .unwrap_or_default()
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        let mut names = crate_paths(&code, "crate::");
        names.extend(crate_paths(&code, &"super::".repeat(depth)));
        for name in names {
            if name != top {
                edges.entry(top.clone()).or_default().insert(name);
            }
        }
    }
    edges
}

/// The first module of every path in `code` that starts at the crate's root
/// as `root` (`crate::`), the ones of a group (`crate::{a, b::c}`, over
/// several lines) too.
fn crate_paths(code: &str, root: &str) -> Vec<String> {
    let ident = |s: &str| -> String {
        s.trim_start()
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut names = Vec::new();
    for (i, _) in code.match_indices(root) {
        let after = &code[i + root.len()..];
        if let Some(group) = after.strip_prefix('{') {
            let mut depth = 0;
            let mut item_start = true;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if c.is_whitespace() => {}
                    _ if item_start => {
                        names.push(ident(&group[j..]));
                        item_start = false;
                    }
                    _ => {}
                }
            }
        } else {
            names.push(ident(after));
        }
    }
    names.retain(|n| !n.is_empty() && !["self", "super", "crate"].contains(&n.as_str()));
    names
}

/// The circles of `edges` (strongly connected sets of two or more modules).
fn circles(edges: &BTreeMap<String, BTreeSet<String>>) -> Vec<BTreeSet<String>> {
    let reach = |from: &String| -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![from.clone()];
        while let Some(m) = todo.pop() {
            for n in edges.get(&m).into_iter().flatten() {
                if seen.insert(n.clone()) {
                    todo.push(n.clone());
                }
            }
        }
        seen
    };
    let reached: BTreeMap<&String, BTreeSet<String>> =
        edges.keys().map(|m| (m, reach(m))).collect();
    let mut found: Vec<BTreeSet<String>> = Vec::new();
    for (m, from_m) in &reached {
        let circle: BTreeSet<String> = from_m
            .iter()
            .filter(|n| reached.get(n).is_some_and(|r| r.contains(*m)))
            .cloned()
            .collect();
        if !circle.is_empty() && !found.iter().any(|c| c.contains(*m)) {
            found.push(circle);
        }
    }
    found
}

#[test]
fn the_import_parser_sees_groups_and_the_circles_of_three() {
    let code = "use crate::a::X;\nuse crate::{b, c::{D, E},\n    d::F};\nlet y = crate::e::g();";
    assert_eq!(crate_paths(code, "crate::"), ["a", "b", "c", "d", "e"]);
    assert_eq!(
        crate_paths("use super::super::h::I;", "super::super::"),
        ["h"]
    );
    let edges: BTreeMap<String, BTreeSet<String>> = [
        ("ik", "suggest"),
        ("suggest", "solver"),
        ("solver", "ik"),
        ("gp", "table"),
    ]
    .iter()
    .map(|(a, b)| (a.to_string(), BTreeSet::from([b.to_string()])))
    .collect();
    let found = circles(&edges);
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(
        found[0],
        BTreeSet::from(["ik".into(), "solver".into(), "suggest".into()])
    );
}

#[test]
fn no_modules_of_a_crate_import_each_other_even_through_others() {
    let mut found = Vec::new();
    for p in packages() {
        let src = p.dir.join("src");
        if !src.is_dir() {
            continue;
        }
        for circle in circles(&module_imports(&src)) {
            let names: Vec<&str> = circle.iter().map(String::as_str).collect();
            found.push(format!("{}: {}", p.name, names.join(" <-> ")));
        }
    }
    assert!(found.is_empty(), "modules importing each other: {found:#?}");
}

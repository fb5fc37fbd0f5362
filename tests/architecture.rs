//! Which way dependencies point inside each crate: from the modules that use down to the leaves
//! they use, never round a circle, as between the crates (docs/design.md, *Rooms*).
//!
//! Each crate's sources are read as Rust (`syn`), following its `mod` declarations from the crate
//! root. A top-level module's dependencies are the `crate::x` paths anywhere in its items: a `use`,
//! a path in an expression, a macro's arguments, `$crate::x` in a macro's definition. Items under
//! `#[cfg(test)]` are left out, since a test may reach anywhere, and so are doc comments: a doc
//! link is not a dependency.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use proc_macro2::{Delimiter, TokenStream, TokenTree};
use quote::ToTokens;
use syn::{Attribute, Item};

/// Each module and the sibling modules it uses.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// The module graph of the children of module `parent` (`&[]`: the crate's top level) in the
/// crate whose root file is `root` (`src/lib.rs` or `src/main.rs`).
fn module_graph(root: &Path, parent: &[&str]) -> Graph {
    let (mut file, mut dir) = (root.to_path_buf(), root.parent().unwrap().to_path_buf());
    for name in parent {
        file = module_file(&dir, name);
        dir = children_dir(&file);
    }
    let parsed = parse(&file);
    let mut modules = BTreeMap::new();
    for item in live(&parsed.items) {
        let Item::Mod(m) = item else { continue };
        let name = m.ident.to_string();
        let mut paths = Vec::new();
        match &m.content {
            Some((_, items)) => collect(items, &dir.join(&name), 0, &mut paths),
            None => read_module(&module_file(&dir, &name), 0, &mut paths),
        }
        let uses: BTreeSet<String> = paths
            .into_iter()
            .filter_map(|(depth, path)| sibling(parent, depth, &path))
            .collect();
        modules.insert(name, uses);
    }
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    modules
        .into_iter()
        .map(|(name, uses)| {
            let used = uses
                .into_iter()
                .filter(|u| *u != name && names.contains(u))
                .collect();
            (name, used)
        })
        .collect()
}

/// The child of `parent` that `path` names, if any: `crate::parent::x...`, or `super::x` written
/// in the child's own file (`depth` 0).
fn sibling(parent: &[&str], depth: usize, path: &[String]) -> Option<String> {
    match path.split_first()? {
        (first, rest) if first == "crate" => {
            let inside = rest.len() > parent.len() && parent.iter().zip(rest).all(|(p, r)| p == r);
            inside.then(|| rest[parent.len()].clone())
        }
        (first, rest) if first == "super" && depth == 0 => rest.first().cloned(),
        _ => None,
    }
}

fn parse(path: &Path) -> syn::File {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `dir/name.rs`, or `dir/name/mod.rs`.
fn module_file(dir: &Path, name: &str) -> PathBuf {
    let flat = dir.join(format!("{name}.rs"));
    if flat.exists() {
        flat
    } else {
        dir.join(name).join("mod.rs")
    }
}

/// Where the submodules of the module in `file` are: `x.rs` keeps them in `x/`, `x/mod.rs` (and
/// a crate root) beside itself.
fn children_dir(file: &Path) -> PathBuf {
    let name = file.file_name().unwrap();
    if name == "mod.rs" || name == "lib.rs" || name == "main.rs" {
        file.parent().unwrap().to_path_buf()
    } else {
        file.with_extension("")
    }
}

/// The paths of a module's file and of every file of its submodules, each with its depth below
/// the module.
fn read_module(path: &Path, depth: usize, paths: &mut Vec<(usize, Vec<String>)>) {
    let file = parse(path);
    collect(&file.items, &children_dir(path), depth, paths);
}

fn collect(items: &[Item], dir: &Path, depth: usize, paths: &mut Vec<(usize, Vec<String>)>) {
    for item in live(items) {
        match item {
            Item::Mod(m) => {
                let name = m.ident.to_string();
                match &m.content {
                    Some((_, inner)) => collect(inner, &dir.join(&name), depth + 1, paths),
                    None => read_module(&module_file(dir, &name), depth + 1, paths),
                }
            }
            other => {
                let mut found = Vec::new();
                crate_paths(other.to_token_stream(), &mut found);
                paths.extend(found.into_iter().map(|p| (depth, p)));
            }
        }
    }
}

/// The items that are not for tests only.
fn live(items: &[Item]) -> impl Iterator<Item = &Item> {
    items.iter().filter(|i| !attrs(i).iter().any(is_test_only))
}

fn attrs(item: &Item) -> &[Attribute] {
    match item {
        Item::Const(i) => &i.attrs,
        Item::Enum(i) => &i.attrs,
        Item::ExternCrate(i) => &i.attrs,
        Item::Fn(i) => &i.attrs,
        Item::ForeignMod(i) => &i.attrs,
        Item::Impl(i) => &i.attrs,
        Item::Macro(i) => &i.attrs,
        Item::Mod(i) => &i.attrs,
        Item::Static(i) => &i.attrs,
        Item::Struct(i) => &i.attrs,
        Item::Trait(i) => &i.attrs,
        Item::TraitAlias(i) => &i.attrs,
        Item::Type(i) => &i.attrs,
        Item::Union(i) => &i.attrs,
        Item::Use(i) => &i.attrs,
        _ => &[],
    }
}

/// `#[cfg(test)]`, or a `cfg` that needs `test` (`all(test, ...)`).
fn is_test_only(a: &Attribute) -> bool {
    a.path().is_ident("cfg")
        && a.meta
            .require_list()
            .is_ok_and(|l| l.tokens.clone().into_iter().any(|t| is_ident(&t, "test")))
}

fn is_ident(t: &TokenTree, name: &str) -> bool {
    matches!(t, TokenTree::Ident(i) if i == name)
}

fn is_path_sep(tokens: &[TokenTree], at: usize) -> bool {
    let colon =
        |t: Option<&TokenTree>| matches!(t, Some(TokenTree::Punct(p)) if p.as_char() == ':');
    colon(tokens.get(at)) && colon(tokens.get(at + 1))
}

/// Every path that starts with `crate` or `super` in `tokens`, at any depth, as its names:
/// `crate::a::b` is `[crate, a, b]`, and `crate::{a::b, c}` gives `[crate, a, b]` and
/// `[crate, c]`. Doc comments are string literals in attributes, so their links are not seen.
fn crate_paths(tokens: TokenStream, out: &mut Vec<Vec<String>>) {
    let tokens: Vec<TokenTree> = tokens.into_iter().collect();
    for (i, t) in tokens.iter().enumerate() {
        if let TokenTree::Group(g) = t {
            crate_paths(g.stream(), out);
        }
        let head = ["crate", "super"].into_iter().find(|h| is_ident(t, h));
        // `super::super::x` is read from its first `super`; `a::crate` is not a path start.
        let continues = i >= 2 && is_path_sep(&tokens, i - 2);
        if let (Some(head), false) = (head, continues) {
            path_from(&tokens, i + 1, vec![head.to_string()], out);
        }
    }
}

/// The path that continues at `tokens[at]` (a `::` or the end) after the names in `path`.
fn path_from(tokens: &[TokenTree], at: usize, mut path: Vec<String>, out: &mut Vec<Vec<String>>) {
    let mut at = at;
    while is_path_sep(tokens, at) {
        match tokens.get(at + 2) {
            Some(TokenTree::Ident(name)) => {
                path.push(name.to_string());
                at += 3;
            }
            Some(TokenTree::Group(g)) if g.delimiter() == Delimiter::Brace => {
                // Each entry of a `use` group continues the path.
                let inner: Vec<TokenTree> = g.stream().into_iter().collect();
                for entry in inner.split(|t| matches!(t, TokenTree::Punct(p) if p.as_char() == ','))
                {
                    if let Some(TokenTree::Ident(first)) = entry.first() {
                        let mut p = path.clone();
                        p.push(first.to_string());
                        path_from(entry, 1, p, out);
                    }
                }
                return;
            }
            _ => break,
        }
    }
    out.push(path);
}

/// A circle of the graph, as the modules along it with the first repeated at the end.
fn circle(graph: &Graph) -> Option<Vec<String>> {
    fn visit(
        graph: &Graph,
        node: &str,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == node) {
            let mut c = path[at..].to_vec();
            c.push(node.to_string());
            return Some(c);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in &graph[node] {
            if let Some(c) = visit(graph, next, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|n| visit(graph, n, &mut Vec::new(), &mut done))
}

fn root(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

const DAEMON: &str = "crates/daemon/src/lib.rs";

/// Fails naming the circle, if `graph` (of `what`) has one.
fn assert_no_circle(what: &str, graph: &Graph) {
    assert!(graph.len() > 1, "{what}: {graph:?}");
    if let Some(c) = circle(graph) {
        panic!("{what}: the modules {} use each other", c.join(" -> "));
    }
}

#[test]
fn no_crate_has_a_module_circle() {
    for crate_root in [
        "crates/shaper/src/lib.rs",
        "crates/dynamixel/src/lib.rs",
        "crates/log/src/lib.rs",
        "crates/ident/src/lib.rs",
        "crates/report/src/lib.rs",
        "crates/study/src/lib.rs",
        DAEMON,
        "src/main.rs",
    ] {
        assert_no_circle(crate_root, &module_graph(&root(crate_root), &[]));
    }
    // Inside the daemon's rooms too.
    for room in ["control", "osc", "config", "logger"] {
        assert_no_circle(room, &module_graph(&root(DAEMON), &[room]));
    }
}

/// The control side is a leaf of the daemon's I/O: it hands records, reports and telemetry out
/// through types it owns, and knows nothing of who takes them.
#[test]
fn control_knows_nothing_of_the_logger_or_the_osc_side() {
    let graph = module_graph(&root(DAEMON), &[]);
    for outside in ["logger", "osc", "daemon", "simarm"] {
        assert!(
            !graph["control"].contains(outside),
            "control uses {outside}: {:?}",
            graph["control"]
        );
    }
}

/// The reading itself: the dependencies the codec is known to have, and a circle found where one
/// is made.
#[test]
fn the_graph_sees_every_way_of_naming_a_module() {
    let graph = module_graph(&root("crates/dynamixel/src/lib.rs"), &[]);
    // `use crate::{crc, stuffing, Error}` in a group, `use crate::table::...` on its own.
    assert!(graph["packet"].contains("crc") && graph["packet"].contains("stuffing"));
    assert!(graph["timing"].contains("table"));
    // The transport uses the codec and the time base.
    for m in ["instruction", "status", "timing"] {
        assert!(graph["transport"].contains(m), "{:?}", graph["transport"]);
    }
    // The codec's leaves use nothing, and nothing of a test module is counted.
    assert!(
        graph["crc"].is_empty() && graph["table"].is_empty(),
        "{graph:?}"
    );

    let mut paths = Vec::new();
    crate_paths(
        quote::quote! {
            use crate::{a::b, c};
            fn f() { write!(f, "{}", crate::design::NAMES); $crate::table::X; super::core::Y; }
        },
        &mut paths,
    );
    let names: Vec<String> = paths.iter().map(|p| p.join("::")).collect();
    assert_eq!(
        names,
        [
            "crate::a::b",
            "crate::c",
            "crate::design::NAMES",
            "crate::table::X",
            "super::core::Y"
        ]
    );
    // Siblings inside a room: `crate::control::x` anywhere, `super::x` in the child's own file.
    let control = ["control"];
    let path = |p: &str| p.split("::").map(String::from).collect::<Vec<_>>();
    assert_eq!(
        sibling(&control, 2, &path("crate::control::core::X")),
        Some("core".into())
    );
    assert_eq!(
        sibling(&control, 0, &path("super::core::X")),
        Some("core".into())
    );
    assert_eq!(sibling(&control, 1, &path("super::core::X")), None);
    assert_eq!(sibling(&control, 0, &path("crate::logger::X")), None);
    // The daemon's control room, read through `super::` paths.
    let rooms = module_graph(&root(DAEMON), &control);
    assert!(rooms["supervisor"].contains("core"), "{rooms:?}");
    assert!(rooms["drive"].contains("supervisor") && rooms["drive"].contains("link"));

    let mut made = graph.clone();
    made.get_mut("table").unwrap().insert("timing".into());
    let c = circle(&made).expect("a circle");
    assert_eq!(c.first(), c.last());
    assert!(
        c.contains(&"table".to_string()) && c.contains(&"timing".to_string()),
        "{c:?}"
    );
    assert_eq!(circle(&graph), None);
}

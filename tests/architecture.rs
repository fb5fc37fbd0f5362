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

/// Each top-level module and the top-level modules it uses.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// The module graph of the crate whose root file is `root` (`src/lib.rs` or `src/main.rs`).
fn module_graph(root: &Path) -> Graph {
    let file = parse(root);
    let dir = root.parent().unwrap();
    let mut modules = BTreeMap::new();
    for item in live(&file.items) {
        if let Item::Mod(m) = item {
            let name = m.ident.to_string();
            let mut uses = BTreeSet::new();
            match &m.content {
                Some((_, items)) => collect(items, dir, &mut uses),
                None => read_module(&module_file(dir, &name), &mut uses),
            }
            modules.insert(name, uses);
        }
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

/// The uses of a module's file and of every file of its submodules.
fn read_module(path: &Path, uses: &mut BTreeSet<String>) {
    let file = parse(path);
    // A module `x.rs` keeps its submodules in `x/`; `x/mod.rs` keeps them beside itself.
    let dir = if path.file_name().unwrap() == "mod.rs" {
        path.parent().unwrap().to_path_buf()
    } else {
        path.with_extension("")
    };
    collect(&file.items, &dir, uses);
}

fn collect(items: &[Item], dir: &Path, uses: &mut BTreeSet<String>) {
    for item in live(items) {
        match item {
            Item::Mod(m) => match &m.content {
                Some((_, inner)) => collect(inner, &dir.join(m.ident.to_string()), uses),
                None => read_module(&module_file(dir, &m.ident.to_string()), uses),
            },
            other => crate_paths(other.to_token_stream(), uses),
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

fn is_colon(t: Option<&TokenTree>) -> bool {
    matches!(t, Some(TokenTree::Punct(p)) if p.as_char() == ':')
}

/// Every `x` of a `crate::x` (or `crate::{x, y::z}`) in `tokens`, at any depth. Doc comments are
/// string literals in attributes, so their links are not seen.
fn crate_paths(tokens: TokenStream, out: &mut BTreeSet<String>) {
    let tokens: Vec<TokenTree> = tokens.into_iter().collect();
    for (i, t) in tokens.iter().enumerate() {
        if let TokenTree::Group(g) = t {
            crate_paths(g.stream(), out);
        }
        if !(is_ident(t, "crate") && is_colon(tokens.get(i + 1)) && is_colon(tokens.get(i + 2))) {
            continue;
        }
        match tokens.get(i + 3) {
            Some(TokenTree::Ident(name)) => {
                out.insert(name.to_string());
            }
            Some(TokenTree::Group(g)) if g.delimiter() == Delimiter::Brace => {
                // The first name of each entry of the group.
                let mut head = true;
                for t in g.stream() {
                    match &t {
                        TokenTree::Ident(name) if head => {
                            out.insert(name.to_string());
                            head = false;
                        }
                        TokenTree::Punct(p) if p.as_char() == ',' => head = true,
                        _ => head = false,
                    }
                }
            }
            _ => {}
        }
    }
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

#[test]
fn no_crate_has_a_module_circle() {
    for crate_root in [
        "crates/shaper/src/lib.rs",
        "crates/dynamixel/src/lib.rs",
        "crates/log/src/lib.rs",
        "crates/ident/src/lib.rs",
        "crates/report/src/lib.rs",
        "crates/study/src/lib.rs",
        "src/main.rs",
    ] {
        let graph = module_graph(&root(crate_root));
        assert!(graph.len() > 1, "{crate_root}: {graph:?}");
        if let Some(c) = circle(&graph) {
            panic!(
                "{crate_root}: the modules {} use each other",
                c.join(" -> ")
            );
        }
    }
}

/// The reading itself: the dependencies the codec is known to have, and a circle found where one
/// is made.
#[test]
fn the_graph_sees_every_way_of_naming_a_module() {
    let graph = module_graph(&root("crates/dynamixel/src/lib.rs"));
    // `use crate::{crc, stuffing, Error}` in a group, `use crate::table::...` on its own.
    assert!(graph["packet"].contains("crc") && graph["packet"].contains("stuffing"));
    assert!(graph["timing"].contains("table"));
    // The simulator and the transport use the codec and the time base.
    for m in ["instruction", "status", "timing"] {
        assert!(graph["transport"].contains(m), "{:?}", graph["transport"]);
    }
    // The codec's leaves use nothing, and nothing of a test module is counted.
    assert!(
        graph["crc"].is_empty() && graph["table"].is_empty(),
        "{graph:?}"
    );

    let mut tokens = BTreeSet::new();
    crate_paths(
        quote::quote! { fn f() { write!(f, "{}", crate::design::NAMES); $crate::table::X; } },
        &mut tokens,
    );
    assert_eq!(tokens, BTreeSet::from(["design".into(), "table".into()]));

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

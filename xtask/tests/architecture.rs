//! The invariants of `docs/architecture.md` that a machine can check:
//!
//! 1. **Layers.** The normal `girl-*` dependencies of every crate follow the layer order
//!    `mdp ← policy ← gradient ← solve`; `envs` uses `mdp` and `policy`; `experiments` uses the
//!    libraries; `cli` and `py` sit on top; `xtask` drives `experiments`. Dev-dependencies may
//!    add `girl-envs` (the exact LQR truths) to the tests of `girl-gradient` and `girl-solve`,
//!    never a crate above the libraries.
//! 2. **No I/O in the libraries.** The library crates (`girl-mdp`, `girl-policy`,
//!    `girl-gradient`, `girl-solve`, `girl-envs`) never print and never touch the file system in
//!    `src/` outside `#[cfg(test)]` code: no `println!`/`eprintln!`/`print!`/`eprint!`/`dbg!`, no
//!    `std::fs`, `File::`, `OpenOptions`, `stdout()`, `stderr()`.
//! 3. **The docs name every crate.** Each crate under `crates/` has a section in
//!    `docs/architecture.md` and a row in the README's layout table.
//!
//! Plain `std` parsing (Cargo.toml line by line, a small Rust lexer that blanks comments and
//! literals), so the check needs no dependency. Every failure names the file and the line.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

/// The library crates: no printing, no files.
const LIBRARIES: [&str; 5] = [
    "girl-mdp",
    "girl-policy",
    "girl-gradient",
    "girl-solve",
    "girl-envs",
];

/// The `girl-*` crates each crate may depend on (normal dependencies), as in
/// `docs/architecture.md`. A crate missing here fails the test: add it to both.
fn allowed_normal(name: &str) -> Option<&'static [&'static str]> {
    const LIBS_AND_EXPERIMENTS: &[&str] = &[
        "girl-mdp",
        "girl-policy",
        "girl-gradient",
        "girl-solve",
        "girl-envs",
        "girl-experiments",
    ];
    Some(match name {
        "girl-mdp" => &[],
        "girl-policy" => &["girl-mdp"],
        "girl-gradient" => &["girl-mdp", "girl-policy"],
        "girl-solve" => &["girl-mdp", "girl-policy", "girl-gradient"],
        "girl-envs" => &["girl-mdp", "girl-policy"],
        "girl-experiments" => &LIBS_AND_EXPERIMENTS[..5],
        "girl-cli" | "girl-py" => LIBS_AND_EXPERIMENTS,
        "xtask" => &["girl-experiments"],
        _ => return None,
    })
}

/// Dev-dependencies a crate may add on top of its normal ones: the exact truths of `girl-envs`
/// for the libraries below it (never a crate above the libraries).
fn allowed_dev_extra(name: &str) -> &'static [&'static str] {
    match name {
        "girl-gradient" | "girl-solve" => &["girl-envs"],
        _ => &[],
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace root")
        .to_path_buf()
}

/// `crates/*` and `xtask`, each with a Cargo.toml.
fn crate_dirs() -> Vec<PathBuf> {
    let root = root();
    let mut dirs: Vec<PathBuf> = fs::read_dir(root.join("crates"))
        .expect("crates/ exists")
        .map(|e| e.expect("readable crates/ entry").path())
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    dirs.sort();
    dirs.push(root.join("xtask"));
    dirs
}

fn relative(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

/// Which table of a Cargo.toml a dependency line belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DepKind {
    Normal,
    Dev,
    Build,
}

/// One `girl-*` (or `xtask`) dependency found in a manifest.
#[derive(Debug)]
struct Dep {
    name: String,
    kind: DepKind,
    line: usize,
}

/// The package name and the workspace-crate dependencies of a Cargo.toml, by plain line
/// parsing: `[dependencies]`, `[dev-dependencies]`, `[build-dependencies]` and their
/// `[target.'…'.…]` forms, entries written `name.workspace = true`, `name = {…}`,
/// `name = "…"`, or as a `[dependencies.name]` table; a `package = "…"` rename is followed.
fn parse_manifest(path: &Path) -> (String, Vec<Dep>) {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", relative(path)));
    let mut name = None;
    let mut section = String::new();
    let mut deps = Vec::new();
    let kind_of = |table: &str| -> Option<DepKind> {
        let last = table.rsplit('.').next().unwrap_or(table);
        match last {
            "dependencies" => Some(DepKind::Normal),
            "dev-dependencies" => Some(DepKind::Dev),
            "build-dependencies" => Some(DepKind::Build),
            _ => None,
        }
    };
    let workspace_crate = |n: &str| n.starts_with("girl-") || n == "xtask";
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        if let Some(header) = line.strip_prefix('[') {
            section = header.trim_end_matches(']').trim().to_string();
            // `[dependencies.girl-mdp]`, `[target.'cfg(unix)'.dev-dependencies.girl-envs]`.
            for (table, kind) in [
                ("dependencies.", DepKind::Normal),
                ("dev-dependencies.", DepKind::Dev),
                ("build-dependencies.", DepKind::Build),
            ] {
                if let Some(pos) = section.rfind(table) {
                    let dep = &section[pos + table.len()..];
                    let at_start = pos == 0 || section[..pos].ends_with('.');
                    if at_start && workspace_crate(dep) {
                        deps.push(Dep {
                            name: dep.to_string(),
                            kind,
                            line: i + 1,
                        });
                    }
                }
            }
            continue;
        }
        if section == "package" {
            if let Some(v) = line.strip_prefix("name") {
                let v = v.trim_start();
                if let Some(v) = v.strip_prefix('=') {
                    name = Some(v.trim().trim_matches('"').to_string());
                }
            }
            continue;
        }
        let Some(kind) = kind_of(&section) else {
            continue;
        };
        let key_end = line.find(['=', '.']).unwrap_or(line.len());
        let key = line[..key_end].trim().trim_matches('"');
        // `alias = { package = "girl-x", ... }`: the real crate is the package.
        let dep = match line.find("package") {
            Some(p) => line[p + "package".len()..]
                .trim_start()
                .trim_start_matches('=')
                .trim_start()
                .split('"')
                .nth(1)
                .unwrap_or(key)
                .to_string(),
            None => key.to_string(),
        };
        if workspace_crate(&dep) {
            deps.push(Dep {
                name: dep,
                kind,
                line: i + 1,
            });
        }
    }
    let name = name.unwrap_or_else(|| panic!("{}: no [package] name", relative(path)));
    (name, deps)
}

#[test]
fn dependencies_follow_the_layer_order() {
    let mut failures = Vec::new();
    let mut seen = BTreeSet::new();
    for dir in crate_dirs() {
        let manifest = dir.join("Cargo.toml");
        let (name, deps) = parse_manifest(&manifest);
        seen.insert(name.clone());
        let Some(allowed) = allowed_normal(&name) else {
            failures.push(format!(
                "{}: crate `{name}` has no place in the layer table; add it to \
                 docs/architecture.md and to `allowed_normal` in xtask/tests/architecture.rs",
                relative(&manifest)
            ));
            continue;
        };
        for dep in deps {
            let ok = match dep.kind {
                DepKind::Normal | DepKind::Build => allowed.contains(&dep.name.as_str()),
                DepKind::Dev => {
                    allowed.contains(&dep.name.as_str())
                        || allowed_dev_extra(&name).contains(&dep.name.as_str())
                }
            };
            if !ok {
                failures.push(format!(
                    "{}:{}: `{name}` has a {} on `{}`, which the layer order of \
                     docs/architecture.md does not allow (allowed: {allowed:?})",
                    relative(&manifest),
                    dep.line,
                    match dep.kind {
                        DepKind::Normal => "dependency",
                        DepKind::Dev => "dev-dependency",
                        DepKind::Build => "build-dependency",
                    },
                    dep.name
                ));
            }
        }
    }
    for lib in LIBRARIES {
        if !seen.contains(lib) {
            failures.push(format!("library crate `{lib}` not found under crates/"));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

/// The source with comments, string and character literals replaced by spaces (newlines kept,
/// so line numbers survive).
fn blank_comments_and_literals(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = b.to_vec();
    let blank = |out: &mut Vec<u8>, from: usize, to: usize| {
        for c in &mut out[from..to] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
    };
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                let end = src[i..].find('\n').map_or(b.len(), |e| i + e);
                blank(&mut out, i, end);
                i = end;
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let (mut depth, mut j) = (1, i + 2);
                while j < b.len() && depth > 0 {
                    if b[j] == b'/' && b.get(j + 1) == Some(&b'*') {
                        depth += 1;
                        j += 2;
                    } else if b[j] == b'*' && b.get(j + 1) == Some(&b'/') {
                        depth -= 1;
                        j += 2;
                    } else {
                        j += 1;
                    }
                }
                blank(&mut out, i, j);
                i = j;
            }
            b'r' if (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#'))
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) =>
            {
                // Raw string r"…", r#"…"#.
                let mut j = i + 1;
                let mut hashes = 0;
                while b.get(j) == Some(&b'#') {
                    hashes += 1;
                    j += 1;
                }
                if b.get(j) != Some(&b'"') {
                    i += 1;
                    continue;
                }
                let close: String = std::iter::once('"')
                    .chain(std::iter::repeat_n('#', hashes))
                    .collect();
                let end = src[j + 1..]
                    .find(&close)
                    .map_or(b.len(), |e| j + 1 + e + close.len());
                blank(&mut out, i, end);
                i = end;
            }
            b'"' => {
                let mut j = i + 1;
                while j < b.len() && b[j] != b'"' {
                    j += if b[j] == b'\\' { 2 } else { 1 };
                }
                let end = (j + 1).min(b.len());
                blank(&mut out, i, end);
                i = end;
            }
            b'\'' => {
                // A character literal ('x', '\n', '\u{..}', 'é') or a lifetime ('a).
                let rest = &src[i + 1..];
                let mut chars = rest.char_indices();
                let end = match chars.next() {
                    Some((_, '\\')) => rest.find('\'').map(|e| i + 1 + e + 1),
                    Some((_, _)) => match chars.next() {
                        Some((k, '\'')) => Some(i + 1 + k + 1),
                        _ => None,
                    },
                    None => None,
                };
                match end {
                    Some(end) => {
                        blank(&mut out, i, end);
                        i = end;
                    }
                    None => i += 1,
                }
            }
            _ => i += 1,
        }
    }
    String::from_utf8(out).expect("blanking keeps UTF-8: only ASCII bytes are replaced")
}

/// Byte ranges of the items marked `#[cfg(test)]` (the attribute through the end of the item:
/// its `;` or its matching closing brace), and the names of out-of-line `mod name;` items so
/// marked. Works on blanked source.
fn test_only_items(code: &str) -> (Vec<(usize, usize)>, Vec<String>) {
    let b = code.as_bytes();
    let (mut ranges, mut modules) = (Vec::new(), Vec::new());
    let mut from = 0;
    while let Some(p) = code[from..].find("#[cfg(test)]") {
        let start = from + p;
        let mut j = start + "#[cfg(test)]".len();
        let item_start = j;
        let mut depth = 0usize;
        let mut end = b.len();
        while j < b.len() {
            match b[j] {
                b'{' => depth += 1,
                b'}' => {
                    depth = depth.saturating_sub(1);
                    if depth == 0 {
                        end = j + 1;
                        break;
                    }
                }
                b';' if depth == 0 => {
                    end = j + 1;
                    let item = code[item_start..j].split_whitespace().collect::<Vec<_>>();
                    if let Some(k) = item.iter().position(|w| *w == "mod")
                        && let Some(name) = item.get(k + 1)
                    {
                        modules.push(name.to_string());
                    }
                    break;
                }
                _ => {}
            }
            j += 1;
        }
        ranges.push((start, end));
        from = end.max(start + 1);
    }
    (ranges, modules)
}

/// `.rs` files under `dir`, recursively, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", relative(&d))) {
            let p = e.expect("readable directory entry").path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Where `mod name;` declared in `file` lives: next to `lib.rs`/`main.rs`/`mod.rs`, or in the
/// directory named after any other file.
fn module_files(file: &Path, name: &str) -> [PathBuf; 2] {
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let parent = file.parent().expect("a file has a parent");
    let dir = if matches!(stem, "lib" | "main" | "mod") {
        parent.to_path_buf()
    } else {
        parent.join(stem)
    };
    [
        dir.join(format!("{name}.rs")),
        dir.join(name).join("mod.rs"),
    ]
}

/// The forbidden constructs found in one line of blanked, test-free code.
fn violations_in(line: &str) -> Vec<&'static str> {
    const MACROS: [&str; 5] = ["println", "eprintln", "print", "eprint", "dbg"];
    const PATHS: [(&str, &str); 5] = [
        ("std::fs", "std::fs (file system)"),
        ("File::", "File:: (opening a file)"),
        ("OpenOptions", "OpenOptions (opening a file)"),
        ("stdout()", "stdout() (printing)"),
        ("stderr()", "stderr() (printing)"),
    ];
    let b = line.as_bytes();
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut found = Vec::new();
    for m in MACROS {
        let mut from = 0;
        while let Some(p) = line[from..].find(m) {
            let s = from + p;
            let e = s + m.len();
            let bounded = (s == 0 || !ident(b[s - 1])) && (e == b.len() || !ident(b[e]));
            if bounded && line[e..].trim_start().starts_with('!') {
                found.push(match m {
                    "println" => "println! (printing)",
                    "eprintln" => "eprintln! (printing)",
                    "print" => "print! (printing)",
                    "eprint" => "eprint! (printing)",
                    _ => "dbg! (printing)",
                });
            }
            from = e;
        }
    }
    for (pat, what) in PATHS {
        let mut from = 0;
        while let Some(p) = line[from..].find(pat) {
            let s = from + p;
            if s == 0 || !ident(b[s - 1]) {
                found.push(what);
            }
            from = s + pat.len();
        }
    }
    found
}

#[test]
fn library_crates_never_print_or_open_files() {
    let root = root();
    let mut failures = Vec::new();
    for lib in LIBRARIES {
        let src = root.join("crates").join(lib).join("src");
        let files = rust_files(&src);
        let mut test_files = BTreeSet::new();
        let mut blanked = Vec::new();
        for file in &files {
            let text =
                fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", relative(file)));
            let code = blank_comments_and_literals(&text);
            let (ranges, modules) = test_only_items(&code);
            for m in modules {
                test_files.extend(module_files(file, &m));
            }
            let mut code = code.into_bytes();
            for (s, e) in ranges {
                for c in &mut code[s..e] {
                    if *c != b'\n' {
                        *c = b' ';
                    }
                }
            }
            blanked.push((
                file.clone(),
                String::from_utf8(code).expect("ASCII blanking"),
            ));
        }
        for (file, code) in blanked {
            if test_files.contains(&file) {
                continue;
            }
            for (n, line) in code.lines().enumerate() {
                for what in violations_in(line) {
                    failures.push(format!(
                        "{}:{}: {what} in library crate `{lib}` (docs/architecture.md: library \
                         crates never print and never open files; return data or take a \
                         Read/Write and let the caller do the I/O)",
                        relative(&file),
                        n + 1
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn the_checker_sees_what_it_must_and_nothing_else() {
    // The lexer hides comments, strings and characters; #[cfg(test)] items are skipped.
    let src = r##"
fn f() { let s = "println!(x) std::fs"; let c = '{'; let r = r#"File::open"#; }
// println!("in a comment")
/* eprintln!("in a block /* nested */ comment") */
fn g<'a>(x: &'a str) { eprintln!("{x}"); }
#[cfg(test)]
mod tests { fn h() { println!("test only"); let _ = std::fs::read("x"); } }
#[cfg(test)]
mod more;
fn k() { let _ = std::fs::File::open("y"); my_print!(); print !("z"); }
"##;
    let code = blank_comments_and_literals(src);
    let (ranges, modules) = test_only_items(&code);
    assert_eq!(modules, vec!["more".to_string()]);
    let mut bytes = code.into_bytes();
    for (s, e) in ranges {
        for c in &mut bytes[s..e] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
    }
    let code = String::from_utf8(bytes).unwrap();
    let hits: Vec<(usize, Vec<&str>)> = code
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, violations_in(l)))
        .filter(|(_, v)| !v.is_empty())
        .collect();
    assert_eq!(
        hits,
        vec![
            (5, vec!["eprintln! (printing)"]),
            (
                10,
                vec![
                    "print! (printing)",
                    "std::fs (file system)",
                    "File:: (opening a file)"
                ]
            ),
        ]
    );
    assert_eq!(
        module_files(Path::new("/c/src/lqr/mod.rs"), "tests")[0],
        Path::new("/c/src/lqr/tests.rs")
    );
    assert_eq!(
        module_files(Path::new("/c/src/fig.rs"), "tests")[0],
        Path::new("/c/src/fig/tests.rs")
    );
    // The manifest parser reads every way of writing a dependency.
    let dir = std::env::temp_dir().join(format!("girl-architecture-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let manifest = dir.join("Cargo.toml");
    fs::write(
        &manifest,
        "[package]\nname = \"girl-demo\"\n\n[dependencies]\ngirl-mdp.workspace = true\n\
         faer.workspace = true\nalias = { package = \"girl-solve\", path = \"x\" }\n\
         # girl-envs.workspace = true\n\n[dev-dependencies]\ngirl-envs = { path = \"y\" }\n\n\
         [target.'cfg(unix)'.dependencies.girl-cli]\npath = \"z\"\n",
    )
    .unwrap();
    let (name, deps) = parse_manifest(&manifest);
    fs::remove_dir_all(&dir).unwrap();
    assert_eq!(name, "girl-demo");
    let got: Vec<(&str, DepKind, usize)> = deps
        .iter()
        .map(|d| (d.name.as_str(), d.kind, d.line))
        .collect();
    assert_eq!(
        got,
        vec![
            ("girl-mdp", DepKind::Normal, 5),
            ("girl-solve", DepKind::Normal, 7),
            ("girl-envs", DepKind::Dev, 11),
            ("girl-cli", DepKind::Normal, 13),
        ]
    );
}

#[test]
fn the_docs_name_every_crate() {
    let root = root();
    let architecture =
        fs::read_to_string(root.join("docs/architecture.md")).expect("docs/architecture.md");
    let readme = fs::read_to_string(root.join("README.md")).expect("README.md");
    let mut failures = Vec::new();
    for dir in crate_dirs() {
        let rel = relative(&dir);
        let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if !architecture.contains(&format!("### `{rel}`")) {
            failures.push(format!(
                "docs/architecture.md: no section \"### `{rel}`\" for the crate in {rel}"
            ));
        }
        if !readme
            .lines()
            .any(|l| l.starts_with(&format!("| `{name}` |")))
        {
            failures.push(format!(
                "README.md: the layout table has no row \"| `{name}` | …\" for {rel}"
            ));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

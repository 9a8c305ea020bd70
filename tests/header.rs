//! `include/morphface.h` must be what cbindgen generates from the code now.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn header_is_up_to_date() {
    if std::env::var_os("MORPHFACE_SKIP_HEADER_CHECK").is_some() {
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("morphface-header-{}.h", std::process::id()));
    let status = Command::new("cbindgen")
        .current_dir(&root)
        .args(["--quiet", "--config", "cbindgen.toml", "--output"])
        .arg(&out)
        .status()
        .expect("cbindgen is not installed: `cargo install --locked cbindgen@0.29.4` (the README's test command does), or set MORPHFACE_SKIP_HEADER_CHECK=1");
    assert!(status.success(), "cbindgen failed");
    let generated = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let committed = std::fs::read_to_string(root.join("include/morphface.h")).unwrap();
    assert!(
        generated == committed,
        "include/morphface.h is out of date: run `cbindgen --config cbindgen.toml --output include/morphface.h`"
    );
}

/// Every name the header declares is `mf_`/`MF_` (or the include guard):
/// a C program shares one namespace with everything it includes.
#[test]
fn header_exports_only_prefixed_names() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let header = std::fs::read_to_string(root.join("include/morphface.h")).unwrap();
    let mut names = Vec::new();
    let mut in_comment = false;
    for line in header.lines() {
        let t = line.trim();
        if t.starts_with("/*") {
            in_comment = !t.contains("*/");
            continue;
        }
        if in_comment {
            in_comment = !t.contains("*/");
            continue;
        }
        let word = |s: &str| {
            s.split(|c: char| !(c.is_alphanumeric() || c == '_'))
                .next()
                .unwrap_or("")
                .to_string()
        };
        if let Some(rest) = t.strip_prefix("#define ") {
            names.push(word(rest));
        } else if t.starts_with("typedef ") && t.ends_with(';') {
            // `typedef ... name;` and `typedef ret (*name)(...);`
            let decl = t.trim_end_matches(';');
            let name = match decl.find("(*") {
                Some(i) => word(&decl[i + 2..]),
                None => decl.rsplit(' ').next().map(word).unwrap_or_default(),
            };
            names.push(name);
        } else if let Some(rest) = t
            .strip_prefix("typedef struct ")
            .or_else(|| t.strip_prefix("typedef enum "))
        {
            names.push(word(rest));
        } else if let Some(open) = t.find('(') {
            // A function declaration: `ret name(` at the start of a line.
            if !t.starts_with('#') && !t.starts_with('}') && !line.starts_with(' ') {
                let head = &t[..open];
                if let Some(name) = head.rsplit([' ', '*']).next() {
                    if !name.is_empty() && !head.starts_with("MF_DEPRECATED") {
                        names.push(name.to_string());
                    }
                }
            }
        }
    }
    assert!(names.len() > 100, "parsed only {} names", names.len());
    let foreign: Vec<&String> = names
        .iter()
        .filter(|n| !(n.starts_with("mf_") || n.starts_with("MF_") || n.as_str() == "MORPHFACE_H"))
        .collect();
    assert!(
        foreign.is_empty(),
        "names without the mf_/MF_ prefix in the header: {foreign:?}"
    );
}

/// Every deprecated alias (kept until 1.0) names its replacement, which the
/// header declares and which is not deprecated itself.
#[test]
fn deprecated_aliases_name_a_live_replacement() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let header = std::fs::read_to_string(root.join("include/morphface.h")).unwrap();
    let lines: Vec<&str> = header.lines().collect();
    let declared = |name: &str| {
        lines
            .iter()
            .enumerate()
            .any(|(i, l)| l.contains(&format!(" {name}(")) && !(i > 0 && lines[i - 1].starts_with("MF_DEPRECATED")))
    };
    let mut aliases = 0;
    for (i, l) in lines.iter().enumerate() {
        let Some(note) = l.strip_prefix("MF_DEPRECATED(\"use ") else {
            continue;
        };
        aliases += 1;
        let replacement: String = note.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let alias = lines[i + 1];
        assert!(
            declared(&replacement),
            "`{alias}` points to `{replacement}`, which the header does not declare as a live function"
        );
    }
    assert!(aliases >= 14, "found only {aliases} deprecated aliases");
}

/// The README's C++ quick start is `cpp_tests/readme_quick_start.cpp`
/// (which ctest builds and runs), line for line.
#[test]
fn readme_quick_start_is_the_tested_program() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme.find("## C++ quick start").expect("README has a C++ quick start");
    let block = &readme[start..];
    let code = block.find("```cpp\n").map(|i| &block[i + 7..]).expect("a cpp block");
    let code = &code[..code.find("```").unwrap()];
    let program = std::fs::read_to_string(root.join("cpp_tests/readme_quick_start.cpp")).unwrap();
    let body: String = program
        .lines()
        .skip_while(|l| l.starts_with("//"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        code, body,
        "README's quick start differs from cpp_tests/readme_quick_start.cpp"
    );
}

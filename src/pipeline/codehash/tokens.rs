//! Rust source as a token tree, normalised so that a code hash follows what the code does and
//! not how it is laid out: comments (doc comments too) and whitespace are gone, and so is
//! every difference `rustfmt` makes at any width (trailing commas, a match arm's body wrapped
//! in a block or not, the `;` after a final `return`, the order of `use` and `mod` items).
//! Unit tests (`#[cfg(test)] mod …`) are dropped too: they never run in a stage.
//!
//! Only std: build.rs compiles this file on its own.

use std::fmt::Write;

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Tree {
    /// An identifier, keyword, lifetime (`'a`) or number.
    Word(String),
    /// A string, byte or char literal, verbatim.
    Lit(String),
    /// One punctuation character; `&&` and `||` stay whole (`a && b` is not `a & &b`).
    Punct(String),
    /// `(`, `[` or `{` and what it encloses.
    Group(char, Vec<Tree>),
}

impl Tree {
    pub fn is_punct(&self, p: &str) -> bool {
        matches!(self, Tree::Punct(q) if q == p)
    }

    pub fn is_word(&self, w: &str) -> bool {
        matches!(self, Tree::Word(q) if q == w)
    }

    pub fn word(&self) -> Option<&str> {
        match self {
            Tree::Word(w) => Some(w),
            _ => None,
        }
    }
}

/// The token trees of a source file, comments and whitespace dropped.
pub fn parse(src: &str) -> Result<Vec<Tree>, String> {
    let c: Vec<char> = src.chars().collect();
    let mut stack: Vec<(char, Vec<Tree>)> = vec![(' ', Vec::new())];
    let mut i = 0;
    let at = |i: usize| c.get(i).copied().unwrap_or('\0');
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    while i < c.len() {
        let ch = c[i];
        let tok = if ch.is_whitespace() {
            i += 1;
            continue;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
            continue;
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            loop {
                if i >= c.len() {
                    return Err("unterminated block comment".into());
                }
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            continue;
        } else if ch == '"' {
            let start = i;
            i = quoted(&c, i + 1, '"')?;
            Tree::Lit(c[start..i].iter().collect())
        } else if ch == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime / label ('a).
            if at(i + 1) == '\\' || (at(i + 2) == '\'' && at(i + 1) != '\'') {
                let start = i;
                i = quoted(&c, i + 1, '\'')?;
                Tree::Lit(c[start..i].iter().collect())
            } else {
                let start = i;
                i += 1;
                while i < c.len() && ident(c[i]) {
                    i += 1;
                }
                Tree::Word(c[start..i].iter().collect())
            }
        } else if ch.is_ascii_digit() {
            let start = i;
            let hex = ch == '0' && matches!(at(i + 1), 'x' | 'b' | 'o');
            while i < c.len() {
                let d = c[i];
                let exp_sign = (d == '+' || d == '-')
                    && !hex
                    && matches!(c[i - 1], 'e' | 'E')
                    && at(i + 1).is_ascii_digit();
                if ident(d) || (d == '.' && at(i + 1).is_ascii_digit() && !hex) || exp_sign {
                    i += 1;
                } else {
                    break;
                }
            }
            Tree::Word(c[start..i].iter().collect())
        } else if ident(ch) {
            let start = i;
            while i < c.len() && ident(c[i]) {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            let hashes = c[i..].iter().take_while(|&&h| h == '#').count();
            if matches!(word.as_str(), "r" | "br" | "cr") && at(i + hashes) == '"' {
                // A raw string: r#"…"#, closed by a quote and as many hashes.
                let close: String = std::iter::once('"')
                    .chain(std::iter::repeat_n('#', hashes))
                    .collect();
                let body = i + hashes + 1;
                let rest: String = c[body..].iter().collect();
                let end = rest.find(&close).ok_or("unterminated raw string")?;
                i = body + rest[..end].chars().count() + close.chars().count();
                Tree::Lit(c[start..i].iter().collect())
            } else if matches!(word.as_str(), "b" | "c") && at(i) == '"' {
                i = quoted(&c, i + 1, '"')?;
                Tree::Lit(c[start..i].iter().collect())
            } else if word == "b" && at(i) == '\'' {
                i = quoted(&c, i + 1, '\'')?;
                Tree::Lit(c[start..i].iter().collect())
            } else if word == "r" && hashes == 1 && ident(at(i + 1)) {
                i += 1;
                let s = i;
                while i < c.len() && ident(c[i]) {
                    i += 1;
                }
                Tree::Word(format!("r#{}", c[s..i].iter().collect::<String>()))
            } else {
                Tree::Word(word)
            }
        } else if matches!(ch, '(' | '[' | '{') {
            stack.push((ch, Vec::new()));
            i += 1;
            continue;
        } else if matches!(ch, ')' | ']' | '}') {
            let (open, body) = stack.pop().ok_or("unbalanced delimiter")?;
            let want = match ch {
                ')' => '(',
                ']' => '[',
                _ => '{',
            };
            if open != want || stack.is_empty() {
                return Err(format!("'{ch}' closes '{open}'"));
            }
            i += 1;
            Tree::Group(open, body)
        } else if (ch == '&' || ch == '|') && at(i + 1) == ch {
            i += 2;
            Tree::Punct(format!("{ch}{ch}"))
        } else {
            i += 1;
            Tree::Punct(ch.to_string())
        };
        stack.last_mut().expect("the file level").1.push(tok);
    }
    match stack.pop() {
        Some((' ', top)) if stack.is_empty() => Ok(top),
        _ => Err("unclosed delimiter".into()),
    }
}

/// The index after the closing `close` of a literal whose body starts at `i` (escapes skipped).
fn quoted(c: &[char], mut i: usize, close: char) -> Result<usize, String> {
    while i < c.len() {
        match c[i] {
            '\\' => i += 2,
            ch if ch == close => return Ok(i + 1),
            _ => i += 1,
        }
    }
    Err(format!("unterminated literal (expected {close})"))
}

/// The normal form of a token list (see the module's comment).
pub fn normalise(trees: Vec<Tree>) -> Vec<Tree> {
    normalise_in(' ', false, trees)
}

/// `tuple`: a `(…)` group in a place where a one-element tuple can stand (`(x,)` is not
/// `(x)` there), as opposed to a call's or a signature's arguments.
fn normalise_in(delim: char, tuple: bool, trees: Vec<Tree>) -> Vec<Tree> {
    let trees = drop_test_modules(trees);
    let mut out: Vec<Tree> = Vec::with_capacity(trees.len());
    let mut it = trees.into_iter().peekable();
    while let Some(t) = it.next() {
        let t = match t {
            Tree::Group(d, body) => {
                let tuple = d == '(' && !out.last().is_some_and(opens_arguments);
                Tree::Group(d, normalise_in(d, tuple, body))
            }
            other => other,
        };
        // `=> { e }` is `=> e,`, and `|x| { e }` is `|x| e`, when the block holds one
        // expression and no statement.
        let n = out.len();
        let arm = delim == '{' && n >= 2 && out[n - 2].is_punct("=") && out[n - 1].is_punct(">");
        let closure = out
            .last()
            .is_some_and(|l| l.is_punct("|") || l.is_punct("||"));
        if arm || closure {
            if let Tree::Group('{', body) = &t {
                if !body.is_empty() && !body.iter().any(|b| b.is_punct(";")) && !starts_item(body) {
                    out.extend(body.iter().cloned());
                    // The arm's comma, unless the rule below would drop it again.
                    let ends_in_block = matches!(out.last(), Some(Tree::Group('{', _)));
                    if arm && !ends_in_block && !it.peek().is_some_and(|n| n.is_punct(",")) {
                        out.push(Tree::Punct(",".into()));
                    }
                    continue;
                }
            }
        }
        // A comma after a block inside braces (a match arm's) is optional.
        if delim == '{' && t.is_punct(",") && matches!(out.last(), Some(Tree::Group('{', _))) {
            continue;
        }
        // So is a trailing comma in angle brackets (`<A, B,>`).
        if t.is_punct(">") && out.last().is_some_and(|l| l.is_punct(",")) {
            out.pop();
        }
        out.push(t);
    }
    drop_trailing_comma(delim, tuple, &mut out);
    drop_final_jump_semicolon(delim, &mut out);
    sort_item_runs(&mut out);
    out
}

/// Whether a `(` after this token opens arguments or parameters (`f(…)`, `fn f(…)`,
/// `f::<T>(…)`, `m!(…)`, `a[0](…)`) rather than a tuple or a parenthesised expression.
fn opens_arguments(prev: &Tree) -> bool {
    match prev {
        Tree::Word(w) => !matches!(
            w.as_str(),
            "return"
                | "in"
                | "let"
                | "mut"
                | "ref"
                | "break"
                | "move"
                | "else"
                | "as"
                | "if"
                | "match"
                | "while"
                | "for"
        ),
        Tree::Punct(p) => p == ">" || p == "!",
        Tree::Group(d, _) => *d == '(' || *d == '[',
        Tree::Lit(_) => false,
    }
}

/// Whether a block body opens with an item or a `let` (never an arm's bare expression).
fn starts_item(body: &[Tree]) -> bool {
    body.first().is_some_and(|t| {
        [
            "let", "fn", "use", "struct", "enum", "impl", "const", "static", "mod", "#",
        ]
        .iter()
        .any(|w| t.is_word(w) || t.is_punct(w))
    })
}

fn drop_trailing_comma(delim: char, tuple: bool, out: &mut Vec<Tree>) {
    if !out.last().is_some_and(|t| t.is_punct(",")) {
        return;
    }
    // `(x,)` is a one-element tuple, not `(x)`.
    let commas = out.iter().filter(|t| t.is_punct(",")).count();
    if tuple && commas == 1 {
        return;
    }
    if delim != ' ' {
        out.pop();
    }
}

/// rustfmt writes `return x;` where `return x` ends a block; both are the same code.
fn drop_final_jump_semicolon(delim: char, out: &mut Vec<Tree>) {
    if delim != '{' || !out.last().is_some_and(|t| t.is_punct(";")) {
        return;
    }
    let body = &out[..out.len() - 1];
    let Some(k) = body
        .iter()
        .rposition(|t| t.is_word("return") || t.is_word("break") || t.is_word("continue"))
    else {
        return;
    };
    let at_statement_start =
        k == 0 || body[k - 1].is_punct(";") || matches!(body[k - 1], Tree::Group('{', _));
    if at_statement_start && !body[k..].iter().any(|t| t.is_punct(";")) {
        out.pop();
    }
}

/// Drops `#[cfg(test)] mod name { … }` and `#[cfg(test)] mod name;`.
fn drop_test_modules(trees: Vec<Tree>) -> Vec<Tree> {
    let is_cfg_test = |t: &Tree| {
        matches!(t, Tree::Group('[', a) if a.len() == 2 && a[0].is_word("cfg")
            && matches!(&a[1], Tree::Group('(', b) if b.len() == 1 && b[0].is_word("test")))
    };
    let mut out = Vec::with_capacity(trees.len());
    let mut k = 0;
    while k < trees.len() {
        if trees[k].is_punct("#")
            && trees.get(k + 1).is_some_and(is_cfg_test)
            && trees.get(k + 2).is_some_and(|t| t.is_word("mod"))
        {
            let end = trees[k + 3..]
                .iter()
                .position(|t| t.is_punct(";") || matches!(t, Tree::Group('{', _)))
                .map_or(trees.len(), |p| k + 3 + p + 1);
            k = end;
            continue;
        }
        out.push(trees[k].clone());
        k += 1;
    }
    out
}

/// An item `[pub[(…)]] use …;` or `[pub[(…)]] mod name;` starting at `k`: its end.
fn sortable_item(trees: &[Tree], k: usize) -> Option<(usize, &'static str)> {
    let mut j = k;
    if trees.get(j).is_some_and(|t| t.is_word("pub")) {
        j += 1;
        if matches!(trees.get(j), Some(Tree::Group('(', _))) {
            j += 1;
        }
    }
    let kind = match trees.get(j)?.word()? {
        "use" => "use",
        "mod" => "mod",
        _ => return None,
    };
    let semi = trees[j..].iter().position(|t| t.is_punct(";"))?;
    // An inline `mod x { … }` is not a declaration rustfmt reorders.
    if trees[j..j + semi]
        .iter()
        .any(|t| matches!(t, Tree::Group('{', _)))
        && kind == "mod"
    {
        return None;
    }
    Some((j + semi + 1, kind))
}

/// rustfmt sorts runs of `use` items (and of `mod` declarations), and the names inside a
/// `use` tree's braces: their order means nothing, so the normal form sorts them too.
fn sort_item_runs(out: &mut Vec<Tree>) {
    let mut k = 0;
    while k < out.len() {
        let Some((_, kind)) = sortable_item(out, k) else {
            k += 1;
            continue;
        };
        let mut items: Vec<Vec<Tree>> = Vec::new();
        let mut j = k;
        while let Some((end, kd)) = sortable_item(out, j) {
            if kd != kind {
                break;
            }
            let mut item = out[j..end].to_vec();
            if kind == "use" {
                sort_use_tree(&mut item);
            }
            items.push(item);
            j = end;
        }
        items.sort_by_cached_key(|i| render(i));
        let flat: Vec<Tree> = items.into_iter().flatten().collect();
        let len = flat.len();
        out.splice(k..j, flat);
        k += len;
    }
}

fn sort_use_tree(item: &mut [Tree]) {
    for t in item.iter_mut() {
        if let Tree::Group('{', body) = t {
            let mut parts: Vec<Vec<Tree>> = body
                .split(|t| t.is_punct(","))
                .filter(|p| !p.is_empty())
                .map(|p| {
                    let mut p = p.to_vec();
                    sort_use_tree(&mut p);
                    p
                })
                .collect();
            parts.sort_by_cached_key(|p| render(p));
            let mut joined = Vec::new();
            for (n, p) in parts.into_iter().enumerate() {
                if n > 0 {
                    joined.push(Tree::Punct(",".into()));
                }
                joined.extend(p);
            }
            *body = joined;
        }
    }
}

/// The token list as text: tokens separated by one space, groups bracketed.
pub fn render(trees: &[Tree]) -> String {
    let mut s = String::new();
    render_into(trees, &mut s);
    s
}

fn render_into(trees: &[Tree], s: &mut String) {
    for t in trees {
        match t {
            Tree::Word(w) | Tree::Lit(w) | Tree::Punct(w) => {
                let _ = write!(s, "{w} ");
            }
            Tree::Group(d, body) => {
                let close = match d {
                    '(' => ')',
                    '[' => ']',
                    _ => '}',
                };
                s.push(*d);
                s.push(' ');
                render_into(body, s);
                s.push(close);
                s.push(' ');
            }
        }
    }
}

/// The normal form of a Rust source file, as text.
pub fn normal_form(src: &str) -> Result<String, String> {
    Ok(render(&normalise(parse(src)?)))
}

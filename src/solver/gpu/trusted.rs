//! The runtime checks swp's shader modules are compiled with: bounds checks on, loop bounding
//! off.
//!
//! By default naga gives every loop a hidden counter (a `vec2<u32>` decremented each
//! iteration, with a branch out at zero), because a shader compiler may treat a loop that never
//! ends as unreachable and draw conclusions about the code around it. The neighbour loops run
//! that counter tens of times per particle and pass; swp's loops end by construction, so it
//! turns the counter off:
//!
//! - every loop is a `for` whose integer counter starts at a value, is compared with a bound
//!   (`<=` only with a constant one), and moves toward it by a positive step each iteration
//!   (`k = k + 1u`, `d = d * 2u` from a positive start, `s = s >> 1u` down to a literal
//!   `s > 0u`), and the body never assigns the counter;
//! - the one `while` (the insertion sort of a cell's slots, `cell_order.wgsl`) is
//!   `while (j > first && …)` whose body ends in `j = j - 1u`: `j` falls by one each time and
//!   stops at `first`;
//! - no body assigns a name its bound reads, and no bound reads a buffer the shader writes or
//!   workgroup memory (a cell's range in `start` is read-only where it is looped over);
//! - the bounds are counts of particles, cells, layers, images or objects, far below 2³¹, so
//!   no counter wraps before it reaches its bound. This one is not checked: it is what the
//!   limits on a scene's particles and grid (`solver.max_particles`, the grid's 2²⁴ cells)
//!   give.
//!
//! The test below holds every shader in `shaders/` to the checked forms, and counts each
//! shader's loops in naga's IR (compiled with the files it is compiled with) against the loops
//! it checked, so a loop that has no such form, or is written so the check does not see it,
//! fails the tests before it can reach a driver. Bounds checks stay on: the
//! indices come from data (the sort's ranges, object ids), and an index out of range must read
//! zero, not another buffer.

/// The checks every swp shader module is created with: [`wgpu::ShaderRuntimeChecks::checked`]
/// without the loop counter (see the module's documentation for why that is safe).
pub(super) const CHECKS: wgpu::ShaderRuntimeChecks =
    wgpu::ShaderRuntimeChecks { force_loop_bounding: false, ..wgpu::ShaderRuntimeChecks::checked() };

/// Compiles `source` with [`CHECKS`].
pub(super) fn module(device: &wgpu::Device, label: &str, source: &'static str) -> wgpu::ShaderModule {
    let desc = wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(std::borrow::Cow::Borrowed(source)),
    };
    // SAFETY: the only check turned off is loop bounding, and every loop of swp's shaders
    // ends by construction (this module's documentation; `every_loop_ends` checks the forms).
    unsafe { device.create_shader_module_trusted(desc, CHECKS) }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// The files other shaders are compiled with (`shader!`, `adaptive_shader!` and the height
    /// passes' `step_close.wgsl` in `context.rs`).
    const PRELUDE: [&str; 3] = ["common.wgsl", "control.wgsl", "pair.wgsl"];

    /// `text` without its `//` comments.
    fn code(text: &str) -> String {
        text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
    }

    fn word_char(c: char) -> bool {
        c.is_alphanumeric() || c == '_'
    }

    /// Byte offsets where the word `w` stands on its own.
    fn words<'a>(src: &'a str, w: &'a str) -> impl Iterator<Item = usize> + 'a {
        src.match_indices(w)
            .map(|(i, _)| i)
            .filter(move |&i| !src[..i].ends_with(word_char) && !src[i + w.len()..].starts_with(word_char))
    }

    /// The text from the `open` bracket at or after `from` to its match, brackets included.
    fn bracketed(src: &str, from: usize, open: char, close: char) -> &str {
        let at = from + src[from..].find(open).expect("an opening bracket");
        let mut depth = 0;
        for (i, c) in src[at..].char_indices() {
            depth += (c == open) as i32 - (c == close) as i32;
            if depth == 0 {
                return &src[at..at + i + 1];
            }
        }
        panic!("unbalanced {open}{close} after byte {from}")
    }

    /// Whether `body` assigns `var` anywhere (`var = …`, `var += …`, `var++`, `&var`).
    fn assigns(body: &str, var: &str) -> bool {
        words(body, var).any(|i| {
            let before = body[..i].trim_end();
            if before.ends_with('.') {
                return false; // a field of that name
            }
            // `(k) = …` and `(k)++` assign `k` too.
            let rest = body[i + var.len()..].trim_start().trim_start_matches([')', ' ']);
            let assignment = (rest.starts_with('=') && !rest.starts_with("=="))
                || ["+=", "-=", "*=", "/=", "%=", ">>=", "<<=", "|=", "&=", "^=", "++", "--"]
                    .iter()
                    .any(|op| rest.starts_with(op));
            assignment || (before.ends_with('&') && !before.ends_with("&&"))
        })
    }

    /// The value of an integer literal (`8u`, `-1`, `4i`).
    fn integer(v: &str) -> Option<i64> {
        v.trim().trim_end_matches(';').trim_end_matches(['u', 'i']).parse::<i64>().ok()
    }

    /// Whether `name` is a positive integer literal, or a positive module-scope `const` of
    /// `src` that nothing declares again (a local `let` or `var` of the name would shadow it).
    fn positive(src: &str, name: &str) -> bool {
        if let Some(v) = integer(name) {
            return v > 0;
        }
        let declared = |kind: &str| {
            src.lines().any(|l| l.trim().strip_prefix(kind).is_some_and(|r| r.trim_start().starts_with(name)))
        };
        let module_const = src.lines().filter_map(|l| l.strip_prefix("const ")).any(|l| {
            let (lhs, rhs) = l.split_once('=').unwrap_or(("", ""));
            lhs.split(':').next().unwrap_or("").trim() == name && integer(rhs).is_some_and(|v| v > 0)
        });
        module_const && !declared("let ") && !declared("var ")
    }

    /// Why the loop whose bound is `bound` and body `body` may see its bound move, if it may:
    /// the body assigns a name the bound reads, or the bound reads a buffer the shader writes or
    /// workgroup memory, which other invocations write (`decls`: the code the shader is compiled
    /// with).
    fn bound_fault(decls: &str, bound: &str, body: &str) -> Option<String> {
        let names: Vec<&str> = bound
            .split(|c: char| !word_char(c))
            .filter(|w| w.starts_with(|c: char| c.is_alphabetic() || c == '_'))
            .collect();
        if let Some(n) = names.iter().find(|n| assigns(body, n)) {
            return Some(format!("the body assigns `{n}`, which the bound `{bound}` reads"));
        }
        let written = |n: &&str| {
            decls.lines().any(|l| {
                (l.contains("var<storage, read_write>") || l.contains("var<workgroup>"))
                    && l.split('>').nth(1).and_then(|r| r.split(':').next()).is_some_and(|v| v.trim() == *n)
            })
        };
        names.iter().find(|n| written(n)).map(|n| format!("the bound `{bound}` reads `{n}`, which the shader writes"))
    }

    /// `cond` as `(comparison, bound)` when it is exactly one comparison of `var`.
    fn comparison<'a>(cond: &'a str, var: &str) -> Option<(&'a str, &'a str)> {
        let rest = cond.trim().strip_prefix(var)?.trim_start();
        let op = ["<=", ">=", "<", ">"].into_iter().find(|op| rest.starts_with(op) && !rest.starts_with("<<"))?;
        let bound = rest[op.len()..].trim();
        (!bound.contains("||") && !bound.contains("&&") && !bound.is_empty() && !rest.starts_with(">>"))
            .then_some((op, bound))
    }

    /// Whether `v` holds a floating-point literal (`1.0`, `2e3`, `1f`).
    fn float(v: &str) -> bool {
        v.split(|c: char| !(c.is_alphanumeric() || c == '.')).any(|t| {
            t.starts_with(|c: char| c.is_ascii_digit())
                && (t.contains('.') || t.contains('e') || t.ends_with(['f', 'h']))
        })
    }

    /// Why the `for` header `h` (between its parentheses) may not end, if it may not.
    fn for_fault(src: &str, h: &str) -> Option<String> {
        let parts: Vec<&str> = h.split(';').map(str::trim).collect();
        let [init, cond, update] = parts[..] else { return Some("not three clauses".into()) };
        let Some((var, start)) = init.strip_prefix("var ").and_then(|i| i.split_once('=')) else {
            return Some(format!("`{init}` declares no counter"));
        };
        let (var, start) = (var.split(':').next().unwrap_or("").trim(), start.trim());
        let Some((cmp, bound)) = comparison(cond, var) else {
            return Some(format!("`{cond}` is not one comparison of `{var}`"));
        };
        if float(start) || float(update) {
            return Some(format!("`{var}` is not an integer counter"));
        }
        // `k <= n` never fails where `n` is the type's largest value: only a known bound.
        if cmp == "<=" && !positive(src, bound) {
            return Some(format!("`{cond}` compares with `<=` against a bound that is not a positive constant"));
        }
        let step = update.strip_prefix(var).map(str::trim_start).and_then(|u| u.strip_prefix('='));
        let Some(step) = step.and_then(|s| s.trim().strip_prefix(var)).map(str::trim) else {
            return Some(format!("`{update}` does not move `{var}` from itself"));
        };
        let (op, by) = step.split_at(step.find(word_char).unwrap_or(0));
        let (op, by) = (op.trim(), by.trim());
        let upward = cmp == "<" || cmp == "<=";
        let ends = match op {
            "+" => upward && positive(src, by),
            "*" => {
                upward && positive(src, start) && by.trim_end_matches(['u', 'i']).parse::<i64>().is_ok_and(|v| v >= 2)
            }
            // `s >> 1` stops at 0 and no lower: only toward a non-negative literal.
            ">>" => cmp == ">" && positive(src, by) && integer(bound).is_some_and(|b| b >= 0),
            "-" => cmp == ">" && positive(src, by),
            _ => false,
        };
        (!ends).then(|| format!("`{cond}` with `{update}` need not end"))
    }

    /// Why the `while` at `at` may not end, if it may not: it must be `while (j > bound)` or
    /// `while (j > bound && …)` whose body ends in `j = j - 1u;`, assigns `j` nowhere else and
    /// has no `continue`.
    fn while_fault(src: &str, at: usize) -> Option<String> {
        if !src[at + "while".len()..].trim_start().starts_with('(') {
            return Some("a `while` whose condition is not in parentheses".into());
        }
        let cond = bracketed(src, at, '(', ')');
        let cond = cond[1..cond.len() - 1].trim();
        let var = cond.split(|c: char| !word_char(c)).next().unwrap_or("");
        let first = cond.split("&&").next().unwrap_or("");
        let body = bracketed(src, at + src[at..].find(')').unwrap_or(0), '{', '}');
        let inner = body[1..body.len() - 1].trim();
        let decrement = format!("{var} = {var} - 1u;");
        let form = matches!(comparison(first, var), Some((">", _))) && !cond.contains("||");
        let last = inner.strip_suffix(&decrement);
        match last {
            Some(rest) if form && !assigns(rest, var) && words(inner, "continue").next().is_none() => None,
            _ => Some(format!("`while ({cond})` is not a countdown ending in `{decrement}`")),
        }
    }

    /// Faults and the number of loops of one file's code (`decls`: the code it is compiled
    /// with, itself included, for the buffers it writes).
    fn check(name: &str, src: &str, decls: &str) -> (Vec<String>, usize) {
        let mut faults = Vec::new();
        let mut loops = 0;
        for _ in words(src, "loop") {
            loops += 1;
            faults.push(format!("{name}: a `loop` statement"));
        }
        for at in words(src, "for") {
            loops += 1;
            if !src[at + "for".len()..].trim_start().starts_with('(') {
                faults.push(format!("{name}: a `for` without a header"));
                continue;
            }
            let header = bracketed(src, at, '(', ')');
            let header = &header[1..header.len() - 1];
            match for_fault(src, header) {
                Some(f) => faults.push(format!("{name}: for ({header}): {f}")),
                None => {
                    let var = header.trim_start_matches("var ").split(['=', ':']).next().unwrap().trim();
                    let after = at + src[at..].find(header).unwrap() + header.len();
                    let body = bracketed(src, after, '{', '}');
                    let bound = header.split(';').nth(1).and_then(|c| comparison(c, var)).map_or("", |c| c.1);
                    if assigns(body, var) {
                        faults.push(format!("{name}: for ({header}): the body assigns `{var}`"));
                    } else if let Some(f) = bound_fault(decls, bound, body) {
                        faults.push(format!("{name}: for ({header}): {f}"));
                    }
                }
            }
        }
        for at in words(src, "while") {
            loops += 1;
            match while_fault(src, at) {
                Some(f) => faults.push(format!("{name}: {f}")),
                None => {
                    let cond = bracketed(src, at, '(', ')');
                    let first = cond[1..cond.len() - 1].split("&&").next().unwrap_or("");
                    let var = first.split(|c: char| !word_char(c)).next().unwrap_or("");
                    let bound = comparison(first, var).map_or("", |c| c.1);
                    let body = bracketed(src, at + src[at..].find(')').unwrap_or(0), '{', '}');
                    if let Some(f) = bound_fault(decls, bound, body) {
                        faults.push(format!("{name}: while ({first} …): {f}"));
                    }
                }
            }
        }
        (faults, loops)
    }

    /// Loops in a naga module's functions and entry points, nested ones included.
    fn ir_loops(module: &naga::Module) -> usize {
        fn count(block: &naga::Block) -> usize {
            block
                .iter()
                .map(|s| match s {
                    naga::Statement::Loop { body, continuing, .. } => 1 + count(body) + count(continuing),
                    naga::Statement::Block(b) => count(b),
                    naga::Statement::If { accept, reject, .. } => count(accept) + count(reject),
                    naga::Statement::Switch { cases, .. } => cases.iter().map(|c| count(&c.body)).sum(),
                    _ => 0,
                })
                .sum()
        }
        module.functions.iter().map(|(_, f)| count(&f.body)).sum::<usize>()
            + module.entry_points.iter().map(|e| count(&e.function.body)).sum::<usize>()
    }

    /// Every loop of every shader has one of the forms the module's documentation says end,
    /// so turning off naga's loop counter is safe; and the loops the text check saw are every
    /// loop naga compiles (its IR counted for each shader with the files it is compiled with),
    /// so none is written in a form the check does not look for.
    #[test]
    fn every_loop_ends() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
        let read = |name: &str| code(&std::fs::read_to_string(dir.join(name)).unwrap());
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".wgsl"))
            .collect();
        files.sort();
        let mut faults = Vec::new();
        let mut total = 0;
        let counted: std::collections::HashMap<&str, usize> = files
            .iter()
            .map(|name| {
                let decls = PRELUDE.iter().map(|p| read(p)).collect::<String>() + &read(name);
                let (f, n) = check(name, &read(name), &decls);
                faults.extend(f);
                total += n;
                (name.as_str(), n)
            })
            .collect();
        let preludes: [&[&str]; 3] = [&[], &PRELUDE, &[&PRELUDE[..], &["adaptive.wgsl"]].concat()];
        for name in
            files.iter().filter(|n| !PRELUDE.contains(&n.as_str()) && *n != "adaptive.wgsl" && *n != "step_close.wgsl")
        {
            let compiled = preludes.iter().flat_map(|p| [(*p, false), (*p, true)]).find_map(|(prelude, close)| {
                let mut parts: Vec<&str> = prelude.to_vec();
                parts.push(name);
                if close {
                    parts.push("step_close.wgsl");
                }
                let src: String = parts.iter().map(|p| read(p) + "\n").collect();
                naga::front::wgsl::parse_str(&src).ok().map(|m| (ir_loops(&m), parts))
            });
            let Some((ir, parts)) = compiled else {
                faults.push(format!("{name}: naga parses it with none of the preludes"));
                continue;
            };
            let text: usize = parts.iter().map(|p| counted[p]).sum();
            if ir != text {
                faults.push(format!("{name}: naga compiles {ir} loops, the check saw {text} in {parts:?}"));
            }
        }
        assert!(total > 40, "only {total} loops found in {}", dir.display());
        assert!(faults.is_empty(), "loops that need naga's loop bounding:\n{}", faults.join("\n"));
    }

    /// The check catches what it is for: loops that need not end, in every form.
    #[test]
    fn the_loop_check_refuses_loops_that_need_not_end() {
        let consts = "const STEP: u32 = 0u;\nconst FOUR: u32 = 4u;\n";
        for (header, ends) in [
            ("var k = 0u; k < n; k = k + 1u", true),
            ("var k = 0u; k <= 3u; k = k + 1u", true),
            ("var k = 0u; k < n; k = k + FOUR", true),
            ("var k = 0u; k < n; k = k + STEP", false),
            ("var k = 0u; k < n; k = k - 1u", false),
            ("var d = 1u; d < n; d = d * 2u", true),
            ("var d = 0u; d < n; d = d * 2u", false),
            ("var s = 32u; s > 0u; s = s >> 1u", true),
            ("var s = 32u; s >= 0u; s = s >> 1u", false),
            ("var s = 8u; s >= 0u; s = s - 1u", false),
            ("var s = 32u; s < n; s = s >> 1u", false),
            ("var m = 1u; m <= 3u; m = m + 1u", true),
            ("var m = 1u; m <= FOUR; m = m + 1u", true),
            ("var m = 1u; m <= n; m = m + 1u", false),
            ("var k = 0; k < 4; k = k + 1", true),
            ("var x = 0.0; x < 4.0; x = x + 1.0", false),
            ("var k = 0u; k < n; k = j + 1u", false),
            ("var k = 0u; k < n || go; k = k + 1u", false),
            ("k = 0u; k < n; k = k + 1u", false),
            (";;", false),
        ] {
            assert_eq!(for_fault(consts, header).is_none(), ends, "{header}");
        }
        let faults = |body: &str| {
            let buffers = "@group(0) @binding(1) var<storage, read_write> out: array<u32>;\n\
                           @group(0) @binding(2) var<storage, read> st: array<u32>;\n\
                           var<workgroup> shared_count: u32;\n";
            let src = format!("{consts}{buffers}fn f() {{\n{body}\n}}");
            check("probe", &src, &src).0
        };
        assert!(faults("for (var k = 0u; k < 4u; k = k + 1u) { x = k; }").is_empty());
        assert!(faults("for (var j = st[0]; j < st[1]; j = j + 1u) { out[j] = j; }").is_empty(), "a read-only bound");
        assert!(!faults("let FOUR = 0u; for (var k = 0u; k < 9u; k = k + FOUR) { }").is_empty(), "a shadowed step");
        for body in [
            "loop { break; }",
            "for (var k = 0u; k < 4u; k = k + 1u) { k = 0u; }",
            "for (var k = 0u; k < 4u; k = k + 1u) { let p = &k; }",
            "for(var k = 0u; k < 4u; k = k - 1u) { }",
            "while (j < 9u) { j = j + 1u; }",
            "while j > 0u { j = j + 1u; }",
            "while (j > 0u) { if (a) { j = j - 1u; } x = 1u; }",
            "while (j > 0u) { continue; j = j - 1u; }",
            "while (j > 0u || a) { j = j - 1u; }",
            "for (var k = 0u; k < n; k = k + 1u) { n = k + 2u; }",
            "for (var k = 0u; k < out[0]; k = k + 1u) { out[0] = k + 2u; }",
            "for (var k = 0u; k < 4u; k = k + 1u) { (k) = 0u; }",
            "for (var k = 0u; k <= n; k = k + 1u) { }",
            "for (var x = 0.0; x < 1e9; x = x + 1.0) { }",
            "for (var s = 8; s > -1; s = s >> 1) { }",
            "while (j > first) { first = first - 1u; j = j - 1u; }",
            "for (var k = 0u; k < shared_count; k = k + 1u) { }",
        ] {
            assert!(!faults(body).is_empty(), "accepted: {body}");
        }
        assert!(faults("while (j > first && perm[j - 1u] > v) { perm[j] = perm[j - 1u]; j = j - 1u; }").is_empty());
        assert!(faults("let loop_count = 3u; let before = 1u;").is_empty(), "words, not parts of words");
        assert!(assigns("{ k += 1u; }", "k") && assigns("{ let p = &k; }", "k"));
        assert!(!assigns("{ let x = k + 1u; kk = 3u; a.k = 1u; if (k == 2u && b) {} }", "k"));
    }
}

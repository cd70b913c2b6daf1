//! The runtime checks swp's shader modules are compiled with: bounds checks on, loop bounding
//! off.
//!
//! By default naga gives every loop a hidden counter (a `vec2<u32>` decremented each
//! iteration, with a branch out at zero), because a shader compiler may treat a loop that never
//! ends as unreachable and draw conclusions about the code around it. The neighbour loops run
//! that counter tens of times per particle and pass; swp's loops end by construction, so it
//! turns the counter off:
//!
//! - every loop is a `for` whose counter starts at a value, is compared with a bound, and moves
//!   toward it by a positive step each iteration (`k = k + 1u`, `d = d * 2u` from a positive
//!   start, `s = s >> 1u` down to `s > 0u`), and the body never assigns the counter;
//! - the one `while` (the insertion sort of a cell's slots, `cell_order.wgsl`) is
//!   `while (j > first && …)` with `j = j - 1u` in its body: `j` falls by one each time and
//!   stops at `first`;
//! - the bounds are counts of particles, cells, layers, images or objects, far below 2³¹, so
//!   no counter wraps before it reaches its bound; a bound read from a buffer (a cell's range
//!   in `start`) is not written by the pass that loops over it.
//!
//! The test below holds every shader in `shaders/` to those forms, so a loop that does not
//! have one fails the build's tests before it can reach a driver. Bounds checks stay on: the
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

    /// `text` without its `//` comments.
    fn code(text: &str) -> String {
        text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
    }

    /// The text from the `{` at or after `from` to its matching `}`.
    fn body(src: &str, from: usize) -> &str {
        let open = from + src[from..].find('{').expect("a loop has a body");
        let mut depth = 0;
        for (i, c) in src[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        return &src[open..open + i + 1];
                    }
                }
                _ => {}
            }
        }
        panic!("unbalanced braces after byte {from}")
    }

    /// The `)` that closes the `(` at `open` (a loop's header may hold calls).
    fn closing(src: &str, open: usize) -> usize {
        let mut depth = 0;
        for (i, c) in src[open..].char_indices() {
            match c {
                '(' => depth += 1,
                ')' => {
                    depth -= 1;
                    if depth == 0 {
                        return open + i;
                    }
                }
                _ => {}
            }
        }
        panic!("unbalanced parentheses after byte {open}")
    }

    /// Whether `body` assigns `var` anywhere (`var = …`, `var += …`, …), other than `allowed`.
    fn assigns(body: &str, var: &str, allowed: Option<&str>) -> bool {
        let body = match allowed {
            Some(a) => body.replacen(a, "", 1),
            None => body.to_string(),
        };
        let bytes = body.as_bytes();
        body.match_indices(var).any(|(i, _)| {
            let before = i.checked_sub(1).map(|k| bytes[k] as char);
            let word_start = !before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '.');
            let rest = body[i + var.len()..].trim_start();
            let word_end = !body[i + var.len()..].starts_with(|c: char| c.is_alphanumeric() || c == '_');
            let assignment = (rest.starts_with('=') && !rest.starts_with("=="))
                || ["+=", "-=", "*=", "/=", ">>=", "<<=", "++", "--"].iter().any(|op| rest.starts_with(op));
            word_start && word_end && assignment
        })
    }

    /// The value of `name` where it is a `const` of `src`, or a literal.
    fn positive(src: &str, name: &str) -> bool {
        let literal = name.trim_end_matches(['u', 'i']);
        if let Ok(v) = literal.parse::<i64>() {
            return v > 0;
        }
        src.lines().filter_map(|l| l.trim().strip_prefix("const ")).any(|l| {
            let (lhs, rhs) = l.split_once('=').unwrap_or(("", ""));
            lhs.split(':').next().unwrap_or("").trim() == name
                && rhs.trim().trim_end_matches(';').trim_end_matches(['u', 'i']).parse::<i64>().is_ok_and(|v| v > 0)
        })
    }

    /// Why the `for` header `h` (between its parentheses) may not end, if it may not.
    fn for_fault(src: &str, h: &str) -> Option<String> {
        let parts: Vec<&str> = h.split(';').map(str::trim).collect();
        let [init, cond, update] = parts[..] else { return Some("not three clauses".into()) };
        let var = init.strip_prefix("var ")?.split('=').next()?.trim();
        let start = init.split_once('=').map(|(_, v)| v.trim()).unwrap_or("");
        let cmp = cond.strip_prefix(var).map(str::trim_start).unwrap_or("");
        let step = update.strip_prefix(var).map(str::trim_start).and_then(|u| u.strip_prefix('='));
        let Some(step) = step.and_then(|s| s.trim().strip_prefix(var)).map(str::trim) else {
            return Some(format!("`{update}` does not move `{var}` from itself"));
        };
        let (op, by) = step.split_at(step.find(|c: char| c.is_alphanumeric() || c == '_').unwrap_or(0));
        let (op, by) = (op.trim(), by.trim());
        let upward = cmp.starts_with('<') && !cmp.starts_with("<<");
        let downward = cmp.starts_with('>') && !cmp.starts_with(">>");
        let ends = match op {
            "+" => upward && positive(src, by),
            "*" => {
                upward && positive(src, start) && by.trim_end_matches(['u', 'i']).parse::<i64>().is_ok_and(|v| v >= 2)
            }
            ">>" | "-" => downward && positive(src, by),
            _ => false,
        };
        (!ends).then(|| format!("`{cond}` with `{update}` need not end"))
    }

    /// Every loop of every shader has one of the forms the module's documentation says end,
    /// so turning off naga's loop counter is safe. Fails on a `loop`, on a `while` of another
    /// form, on a `for` whose counter moves away from its bound or by a step that may be 0, and
    /// on a body that assigns its counter.
    #[test]
    fn every_loop_ends() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
        let mut loops = 0;
        let mut faults = Vec::new();
        let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
        files.sort();
        for path in files.iter().filter(|p| p.extension().is_some_and(|e| e == "wgsl")) {
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            let src = code(&std::fs::read_to_string(path).unwrap());
            for (at, _) in src.match_indices("loop") {
                let word =
                    |k: Option<usize>| k.and_then(|k| src[k..].chars().next()).is_some_and(char::is_alphanumeric);
                if !word(at.checked_sub(1)) && !word(Some(at + 4)) {
                    faults.push(format!("{name}: a `loop` statement"));
                }
            }
            for (at, _) in src.match_indices("for (") {
                loops += 1;
                let (open, close) = (at + 4, closing(&src, at + 4));
                let header = &src[open + 1..close];
                if let Some(f) = for_fault(&src, header) {
                    faults.push(format!("{name}: for ({header}): {f}"));
                    continue;
                }
                let var = header.trim_start_matches("var ").split('=').next().unwrap().trim();
                if assigns(body(&src, close), var, None) {
                    faults.push(format!("{name}: for ({header}): the body assigns `{var}`"));
                }
            }
            for (at, _) in src.match_indices("while (") {
                loops += 1;
                let cond = &src[at + 7..];
                let var = cond.split_whitespace().next().unwrap_or("");
                let decrement = format!("{var} = {var} - 1u;");
                let b = body(&src, at);
                let form = cond.trim_start_matches(var).trim_start().starts_with("> ") && b.contains(&decrement);
                if !form || assigns(b, var, Some(&decrement)) {
                    faults.push(format!("{name}: a `while` that is not `while ({var} > … && …)` with `{decrement}`"));
                }
            }
        }
        assert!(loops > 40, "only {loops} loops found in {}", dir.display());
        assert!(faults.is_empty(), "loops that need naga's loop bounding:\n{}", faults.join("\n"));
    }

    /// The check catches what it is for: loops that need not end.
    #[test]
    fn the_loop_check_refuses_loops_that_need_not_end() {
        let src = "const STEP: u32 = 0u;\nconst FOUR: u32 = 4u;";
        for (header, ends) in [
            ("var k = 0u; k < n; k = k + 1u", true),
            ("var k = 0u; k < n; k = k + FOUR", true),
            ("var k = 0u; k < n; k = k + STEP", false),
            ("var k = 0u; k < n; k = k - 1u", false),
            ("var d = 1u; d < n; d = d * 2u", true),
            ("var d = 0u; d < n; d = d * 2u", false),
            ("var s = 32u; s > 0u; s = s >> 1u", true),
            ("var s = 32u; s < n; s = s >> 1u", false),
            ("var k = 0u; k < n; k = j + 1u", false),
        ] {
            assert_eq!(for_fault(src, header).is_none(), ends, "{header}");
        }
        assert!(assigns("{ k = k + 2u; }", "k", None));
        assert!(assigns("{ k += 1u; }", "k", None));
        assert!(!assigns("{ let x = k + 1u; kk = 3u; a.k = 1u; if (k == 2u) {} }", "k", None));
    }
}

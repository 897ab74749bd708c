#!/usr/bin/env python3
"""Find import cycles between the .rs files of a Rust library crate (python3 stdlib only).

Usage: scripts/module_cycles.py [SRC_DIR] [--tests] [--edges=PREFIX]

Each file under SRC_DIR (default: src/ next to this script's parent) is mapped to its module
path from the file system: lib.rs is the crate root, a/mod.rs and a.rs are `a`, a/b.rs is `a::b`.
main.rs (and src/bin/) are separate crates that reach the library only through its name, so they
are skipped. Inline `mod name { ... }` blocks are tracked so that `super::` inside them resolves
relative to the inline module.

Edges (file A -> file B, "A uses something from B") come from
  * `use` declarations (any visibility, grouped trees `a::{b, c::d}`, `self`, globs, renames),
    whose first segment is `crate`, `super`, `self` or a child module of the current module
    (2018-edition relative paths, e.g. a mod.rs's `pub use child::Item`);
  * paths in code: `crate::a::b`, `super::x`, `self::x`, and `child::x` for a child module;
after removing comments (doc comments included), string and char literals. A path resolves to
the file of its longest prefix that is a module; edges to the file itself are dropped.
`mod x;` declarations are not edges (declaring a child is not using it); re-exports are
(`pub use child::X` in a mod.rs is an edge mod.rs -> child.rs), so a child that imports an item
defined in its parent mod.rs while the parent re-exports from it shows up as a cycle.

Test code: items under `#[cfg(test)]` (inline test modules, `#[cfg(test)] use ...`) and files
declared by `#[cfg(test)] mod x;` (e.g. minimal/tests.rs, testutil.rs) and their descendants are
test-only. Cycles of the production graph are printed and make the exit status 1. Cycles that
exist only once test-only edges are added are printed separately, for information; they make the
exit status 1 only with --tests.

Every elementary cycle is printed (Johnson-style enumeration per strongly connected component,
capped at 500 per component), each edge with the line and path that causes it.
--edges=PREFIX also lists the production edges out of files whose path starts with PREFIX
(e.g. --edges=src/geometry), to review a layout.
"""

import os
import re
import sys
from collections import defaultdict

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
MAX_CYCLES_PER_SCC = 500


def strip_code(src):
    """Blank out comments, string literals and char literals (newlines kept for line numbers)."""
    out = []
    i, n = 0, len(src)

    def blank(s):
        return "".join("\n" if c == "\n" else " " for c in s)

    while i < n:
        c = src[i]
        if src.startswith("//", i):
            j = src.find("\n", i)
            j = n if j < 0 else j
            out.append(blank(src[i:j]))
            i = j
        elif src.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if src.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif src.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append(blank(src[i:j]))
            i = j
        elif c in "rb" and re.match(r'(?:br|rb|r)(#*)"', src[i:i + 260]) and not (
            i > 0 and (src[i - 1].isalnum() or src[i - 1] == "_")
        ):
            m = re.match(r'(?:br|rb|r)(#*)"', src[i:])
            end = '"' + m.group(1)
            j = src.find(end, i + m.end())
            j = n if j < 0 else j + len(end)
            out.append(blank(src[i:j]))
            i = j
        elif c == '"' or (c == "b" and src.startswith('b"', i)):
            j = i + (2 if c == "b" else 1)
            while j < n and src[j] != '"':
                j += 2 if src[j] == "\\" else 1
            j += 1
            out.append(blank(src[i:j]))
            i = j
        elif c == "'":
            # char literal ('x', '\n', '\u{1F600}') or a lifetime ('a)
            m = re.match(r"'(?:\\(?:u\{[0-9a-fA-F]+\}|x[0-9a-fA-F]{2}|.)|[^\\'\n])'", src[i:])
            if m:
                out.append(blank(m.group(0)))
                i += m.end()
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def matching(code, i, open_c, close_c):
    """Index just past the bracket matching code[i] == open_c."""
    depth = 0
    for j in range(i, len(code)):
        if code[j] == open_c:
            depth += 1
        elif code[j] == close_c:
            depth -= 1
            if depth == 0:
                return j + 1
    return len(code)


def item_end(code, i):
    """End of the item starting at i: the first `;` outside brackets, or the matching `}`."""
    paren = 0
    j = i
    starts_with_use = re.match(r"\s*(?:pub(?:\([^)]*\))?\s+)?use\b", code[i:]) is not None
    while j < len(code):
        c = code[j]
        if c in "([":
            paren += 1
        elif c in ")]":
            paren -= 1
        elif c == ";" and paren <= 0:
            return j + 1
        elif c == "{" and paren <= 0 and not starts_with_use:
            return matching(code, j, "{", "}")
        j += 1
    return len(code)


def skip_attrs(code, i):
    """Skip whitespace and attributes `#[...]` from i."""
    while True:
        m = re.compile(r"\s*").match(code, i)
        i = m.end()
        if code.startswith("#[", i):
            i = matching(code, i + 1, "[", "]")
        else:
            return i


def test_spans(code):
    """(start, end) spans of items under #[cfg(test)]."""
    spans = []
    for m in re.finditer(r"#\[\s*cfg\s*\(\s*test\s*\)\s*\]", code):
        start = skip_attrs(code, m.end())
        spans.append((m.start(), item_end(code, start)))
    return spans


def parse_use_tree(s):
    """Expand a use tree (text between `use` and `;`) into lists of segments."""
    toks = re.findall(r"::|\{|\}|,|\*|" + IDENT, s)
    pos = 0

    def tree(prefix):
        nonlocal pos
        out = []
        path = list(prefix)
        while pos < len(toks):
            t = toks[pos]
            if t == "::":
                pos += 1
            elif t == "{":
                pos += 1
                while pos < len(toks) and toks[pos] != "}":
                    out.extend(tree(path))
                    if pos < len(toks) and toks[pos] == ",":
                        pos += 1
                pos += 1  # '}'
                return out
            elif t in (",", "}"):
                break
            elif t == "*":
                pos += 1
                out.append(path)
                return out
            elif t == "as":
                pos += 2  # `as name`
            elif t == "self" and path:
                pos += 1  # `a::{self}` is `a`
            else:
                path = path + [t]
                pos += 1
        out.append(path)
        return out

    return [p for p in tree([]) if p]


class Crate:
    def __init__(self, src_dir):
        self.src = src_dir
        self.files = {}  # module path tuple -> file
        for root, _dirs, names in os.walk(src_dir):
            for name in names:
                if not name.endswith(".rs"):
                    continue
                full = os.path.join(root, name)
                rel = os.path.relpath(full, src_dir).replace(os.sep, "/")
                parts = rel[:-3].split("/")
                if parts[0] == "bin" or rel == "main.rs":
                    continue
                if parts == ["lib"]:
                    mod = ()
                elif parts[-1] == "mod":
                    mod = tuple(parts[:-1])
                else:
                    mod = tuple(parts)
                self.files[mod] = full
        self.modules = dict(self.files)  # + inline modules: module path -> file
        self.code = {}
        self.inline = {}  # file -> [(start, end, module path)]
        self.tests = {}  # file -> test spans
        for mod, f in self.files.items():
            with open(f, encoding="utf-8") as fh:
                code = strip_code(fh.read())
            self.code[f] = code
            self.tests[f] = test_spans(code)
            spans = []
            self._inline(code, 0, len(code), mod, f, spans)
            self.inline[f] = spans
        # files declared under #[cfg(test)] (and everything below them) are test-only
        self.test_mods = set()
        for mod, f in self.files.items():
            code = self.code[f]
            for s, e in self.tests[f]:
                for m in re.finditer(r"\bmod\s+(" + IDENT + r")\s*;", code[s:e]):
                    self.test_mods.add(self.module_at(f, s + m.start()) + (m.group(1),))

    def _inline(self, code, lo, hi, mod, f, spans):
        pat = re.compile(r"\bmod\s+(" + IDENT + r")\s*\{")
        i = lo
        while True:
            m = pat.search(code, i, hi)
            if not m:
                return
            b = m.end() - 1
            e = matching(code, b, "{", "}")
            sub = mod + (m.group(1),)
            self.modules[sub] = f
            spans.append((b, e, sub))
            self._inline(code, b + 1, e - 1, sub, f, spans)
            i = e

    def module_at(self, f, pos):
        best = None
        for s, e, m in self.inline[f]:
            if s <= pos < e and (best is None or len(m) > len(best)):
                best = m
        if best is not None:
            return best
        return next(m for m, ff in self.files.items() if ff == f)

    def is_test(self, f, pos):
        mod = next(m for m, ff in self.files.items() if ff == f)
        if any(mod[: k + 1] in self.test_mods for k in range(len(mod))):
            return True
        return any(s <= pos < e for s, e in self.tests[f])

    def resolve(self, cur, segs):
        """File of the longest module prefix of path `segs` used from module `cur`, or None."""
        segs = list(segs)
        if not segs:
            return None
        if segs[0] == "crate":
            base, segs = (), segs[1:]
        elif segs[0] in ("super", "self"):
            base = tuple(cur)
            while segs and segs[0] in ("super", "self"):
                if segs[0] == "super":
                    base = base[:-1]
                segs = segs[1:]
        elif tuple(cur) + (segs[0],) in self.modules:
            base = tuple(cur)
        else:
            return None  # an extern crate, a std path or a local item
        target = base
        for s in segs:
            if target + (s,) in self.modules:
                target = target + (s,)
            else:
                break
        return self.modules.get(target)

    def edges(self):
        """[(from file, to file, line, path text, test-only)]"""
        out = []
        for f, code in self.code.items():
            def add(pos, segs, text):
                cur = self.module_at(f, pos)
                t = self.resolve(cur, segs)
                if t and t != f:
                    line = code.count("\n", 0, pos) + 1
                    out.append((f, t, line, text, self.is_test(f, pos)))

            use_spans = []
            for m in re.finditer(r"\buse\b", code):
                if m.start() > 0 and code[m.start() - 1] in ":_":
                    continue
                e = code.find(";", m.end())
                e = len(code) if e < 0 else e
                use_spans.append((m.start(), e))
                body = code[m.end():e]
                for segs in parse_use_tree(body):
                    add(m.start(), segs, "use " + "::".join(segs))
            path_re = re.compile(r"(?<![\w:])(" + IDENT + r")((?:\s*::\s*" + IDENT + r")+)")
            for m in path_re.finditer(code):
                if any(s <= m.start() < e for s, e in use_spans):
                    continue
                segs = [m.group(1)] + re.findall(IDENT, m.group(2))
                if segs[0] not in ("crate", "super", "self"):
                    cur = self.module_at(f, m.start())
                    if tuple(cur) + (segs[0],) not in self.modules:
                        continue
                add(m.start(), segs, "::".join(segs))
        return out


def sccs(nodes, adj):
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(adj[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(nodes):
        if v not in index:
            strong(v)
    return out


def cycles(adj):
    """Every elementary cycle, each starting at its smallest node (capped per SCC)."""
    nodes = set(adj) | {w for vs in adj.values() for w in vs}
    found = []
    for comp in sccs(nodes, adj):
        if len(comp) < 2:
            continue
        cs = set(comp)
        count = 0
        for start in comp:
            # cycles through `start` using only nodes >= start
            stack = [(start, [start])]
            while stack and count < MAX_CYCLES_PER_SCC:
                v, path = stack.pop()
                for w in sorted(adj[v], reverse=True):
                    if w not in cs or w < start:
                        continue
                    if w == start:
                        found.append(path + [start])
                        count += 1
                    elif w not in path:
                        stack.append((w, path + [w]))
        if count >= MAX_CYCLES_PER_SCC:
            found.append(None)  # marker: truncated
    return found


def report(title, cyc, evidence, rel):
    print(f"{title}: {sum(c is not None for c in cyc)}")
    for k, c in enumerate(x for x in cyc if x is not None):
        print(f"  cycle {k + 1}: " + " -> ".join(rel(f) for f in c))
        for a, b in zip(c, c[1:]):
            for line, text in evidence[(a, b)][:3]:
                print(f"      {rel(a)}:{line}: {text}  [-> {rel(b)}]")
    if any(c is None for c in cyc):
        print(f"  (truncated at {MAX_CYCLES_PER_SCC} cycles in a component)")


def main(argv):
    strict_tests = "--tests" in argv
    edges_prefix = next((a.split("=", 1)[1] for a in argv if a.startswith("--edges=")), None)
    args = [a for a in argv if not a.startswith("--")]
    here = os.path.dirname(os.path.abspath(__file__))
    src = args[0] if args else os.path.join(os.path.dirname(here), "src")
    crate = Crate(src)
    base = os.path.dirname(os.path.abspath(src))

    def rel(f):
        return os.path.relpath(f, base)

    prod, full = defaultdict(set), defaultdict(set)
    evidence = defaultdict(list)
    for a, b, line, text, test in crate.edges():
        full[a].add(b)
        if not test:
            prod[a].add(b)
        evidence[(a, b)].append((line, text + (" (test)" if test else "")))
    for k in evidence:
        evidence[k].sort(key=lambda e: e[1].endswith("(test)"))
    pc = cycles(prod)
    prod_set = {tuple(c) for c in pc if c is not None}
    tc = [c for c in cycles(full) if c is None or tuple(c) not in prod_set]
    nfiles = len(crate.files)
    nedges = sum(len(v) for v in prod.values())
    print(f"{nfiles} files, {nedges} production file edges, "
          f"{sum(len(v) for v in full.values())} with test code")
    if edges_prefix is not None:
        print(f"production edges out of {edges_prefix}*:")
        for a in sorted(prod, key=rel):
            if rel(a).startswith(edges_prefix):
                print(f"  {rel(a)} -> " + ", ".join(sorted(rel(b) for b in prod[a])))
    report("cycles (production code)", pc, evidence, rel)
    report("cycles only through test code (#[cfg(test)])", tc, evidence, rel)
    bad = bool(prod_set) or (strict_tests and any(c is not None for c in tc))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

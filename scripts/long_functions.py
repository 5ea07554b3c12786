#!/usr/bin/env python3
"""Count the non-test Rust functions longer than a limit (issue 31: at most 5 over 80 lines).

A function's length is the number of lines from its `fn` keyword to its closing brace,
inclusive. Only library and binary sources are read (`crates/*/src/**/*.rs`); a function is a
test, and is skipped, when it carries `#[test]` or lies inside an item marked `#[cfg(test)]`.
Comments, strings and character literals are blanked before the braces are matched, so a
brace inside them does not count.

    python3 scripts/long_functions.py            # the summary per crate, then each function
    python3 scripts/long_functions.py --limit 60 # another threshold
    python3 scripts/long_functions.py --total    # only the workspace total

Exits 0; the count is a measurement, not a gate.
"""

import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def blank(text):
    """The source with comments, strings and char literals replaced by spaces (newlines kept)."""
    out = []
    i, n = 0, len(text)

    def keep_newlines(s):
        return "".join(c if c == "\n" else " " for c in s)

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(keep_newlines(text[i:j]))
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append(keep_newlines(text[i:j]))
            i = j
        elif c == "r" and re.match(r'r#*"', text[i:]) and not (i and (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'r(#*)"', text[i:])
            close = '"' + m.group(1)
            j = text.find(close, i + len(m.group(0)))
            j = n if j < 0 else j + len(close)
            out.append(keep_newlines(text[i:j]))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            j += 1
            out.append(keep_newlines(text[i:j]))
            i = j
        elif c == "'":
            # A char literal ('x', '\n', '\u{..}') or a lifetime ('a): only the former is blanked.
            m = re.match(r"'(\\(u\{[0-9a-fA-F]+\}|x[0-9a-fA-F]{2}|.)|[^\\'])'", text[i:], re.S)
            if m:
                out.append(keep_newlines(m.group(0)))
                i += len(m.group(0))
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def matching_brace(src, open_at):
    """The index of the `}` that closes the `{` at `open_at`."""
    depth = 0
    for j in range(open_at, len(src)):
        if src[j] == "{":
            depth += 1
        elif src[j] == "}":
            depth -= 1
            if depth == 0:
                return j
    return len(src) - 1


def body_open(src, start):
    """The index of the `{` opening the body of the item whose header starts at `start`, or None
    when the header ends with `;` first (a declaration without a body)."""
    parens = 0
    for j in range(start, len(src)):
        c = src[j]
        if c in "([":
            parens += 1
        elif c in ")]":
            parens -= 1
        elif parens == 0 and c == "{":
            return j
        elif parens == 0 and c == ";":
            return None
    return None


def test_spans(src):
    """Character spans of the items under `#[cfg(test)]` (usually `mod tests { .. }`)."""
    spans = []
    for m in re.finditer(r"#\[cfg\(test\)\]", src):
        k = body_open(src, m.end())
        if k is not None:
            spans.append((m.start(), matching_brace(src, k)))
    return spans


FN = re.compile(r"\bfn\s+([A-Za-z_][A-Za-z0-9_]*)")
TEST_ATTR = re.compile(r"#\[test\]\s*(#\[[^\]]*\]\s*)*$")


def functions(path):
    """(name, first line, length in lines) of each non-test function in one file."""
    src = blank(path.read_text())
    skip = test_spans(src)
    found = []
    for m in FN.finditer(src):
        if any(a <= m.start() <= b for a, b in skip):
            continue
        if TEST_ATTR.search(src[max(0, m.start() - 300) : m.start()]):
            continue
        k = body_open(src, m.end())
        if k is None:
            continue
        end = matching_brace(src, k)
        first = src.count("\n", 0, m.start()) + 1
        last = src.count("\n", 0, end) + 1
        found.append((m.group(1), first, last - first + 1))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=80, help="lines a function may have (default 80)")
    ap.add_argument("--total", action="store_true", help="print only the workspace total")
    args = ap.parse_args()

    per_crate = {}
    long = []
    for path in sorted(ROOT.glob("crates/*/src/**/*.rs")):
        krate = path.relative_to(ROOT).parts[1]
        per_crate.setdefault(krate, 0)
        for name, line, length in functions(path):
            if length > args.limit:
                per_crate[krate] += 1
                long.append((length, f"{path.relative_to(ROOT)}:{line}", name))
    total = sum(per_crate.values())
    if args.total:
        print(total)
        return 0
    print(f"non-test functions over {args.limit} lines, per crate:")
    for krate, count in sorted(per_crate.items()):
        print(f"  {krate:<10} {count}")
    print(f"  {'total':<10} {total}")
    print()
    for length, where, name in sorted(long, reverse=True):
        print(f"  {length:>4}  {where}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

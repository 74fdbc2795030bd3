#!/usr/bin/env python3
"""Reports C++ functions by length, and fails on any over the limit.

  deploy/function_lengths.py [--warn 60] [--limit 150] [DIR ...]

Lists every function longer than --warn lines (signature to closing brace), longest first, and
exits 1 if one is longer than --limit and not table-like code named in TABLE_LIKE below (a
migration list, an interpreter's switch). A brace-matching scan of clang-formatted sources, not
a parser: strings, characters and comments are skipped; namespaces, classes, structs, enums and
extern blocks are containers; a block opened after a ')' (or a constructor's initialiser list)
outside any function is a function body, with lambdas and nested blocks counted in it.
"""
import argparse
import os
import re
import sys

# Functions allowed over the limit: (file suffix, function name), with why.
TABLE_LIKE = {
    ("db/migrations.cc", "Migrations"): "the schema's SQL, one entry per migration",
    ("renderer/shade/backends/vm.cc", "Eval"): "the bytecode interpreter's switch",
}

CONTAINER = re.compile(r"\b(namespace|class|struct|enum|union|extern)\b")
CONTROL = re.compile(r"^\s*(if|for|while|switch|catch|do|else|try)\b")


def strip(text):
    """Blanks out comments, string and character literals, keeping line breaks."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif text.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', text[i:])
            if m:
                end = text.find(")" + m.group(1) + '"', i)
                end = n if end < 0 else end + len(m.group(1)) + 2
                out.append('""' + "\n" * text.count("\n", i, end))
                i = end
            else:
                out.append(c)
                i += 1
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(c + c)
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    """Yields (name, first line, last line) of every function body in the file."""
    text = strip(open(path, encoding="utf-8", errors="replace").read())
    stack = []  # (kind, first line, name); kind is "container", "function" or "block"
    statement, statement_line = "", 0
    line = 1
    for c in text:
        if c == "\n":
            line += 1
            statement += " "
            continue
        if not statement.strip() and not c.isspace():
            statement_line = line  # a statement (or signature) starts here
        if c == "{":
            head = statement.strip()
            if any(kind == "function" for kind, _, _ in stack):
                stack.append(("block", line, ""))
            elif CONTAINER.search(head) and "(" not in head:
                stack.append(("container", line, ""))
            elif ")" in head and not CONTROL.match(head) and not head.endswith("="):
                names = re.findall(r"([~\w:]+)\s*\(", head)
                name = names[0].split("::")[-1] if names else "?"
                stack.append(("function", statement_line, name))
            else:
                stack.append(("block", line, ""))
            statement = ""
        elif c == "}":
            if stack:
                kind, start, name = stack.pop()
                if kind == "function":
                    yield name, start, line
            statement = ""
        elif c == ";":
            statement = ""
        else:
            statement += c


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--warn", type=int, default=60)
    parser.add_argument("--limit", type=int, default=150)
    parser.add_argument("dirs", nargs="*", default=["renderer", "server", "db", "client", "common"])
    args = parser.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = []
    for d in args.dirs:
        for base, _, files in os.walk(os.path.join(root, d)):
            for f in files:
                if f.endswith((".cc", ".h")):
                    path = os.path.join(base, f)
                    for name, start, end in functions(path):
                        found.append((end - start + 1, os.path.relpath(path, root), name, start))
    found.sort(reverse=True)
    failed = False
    print(f"{'lines':>5}  function")
    for length, path, name, start in found:
        if length <= args.warn:
            break
        allowed = next((why for (suffix, fn), why in TABLE_LIKE.items()
                        if path.endswith(suffix) and fn == name), None)
        over = length > args.limit and allowed is None
        failed = failed or over
        note = " OVER THE LIMIT" if over else (f" (table-like: {allowed})" if allowed else "")
        print(f"{length:5}  {path}:{start} {name}{note}")
    total = len(found)
    print(f"{sum(1 for f in found if f[0] > args.warn)} of {total} functions over {args.warn} "
          f"lines; {'some' if failed else 'none'} over {args.limit} outside table-like code")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

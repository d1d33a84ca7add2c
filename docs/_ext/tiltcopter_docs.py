"""Sphinx extension: the reference pages generated from the code, at every build.

A page asks for generated text with an empty fenced directive on lines of its own::

    ```{tiltcopter-schema} vehicle
    ```

``tiltcopter-schema vehicle|scenario`` becomes the reference of that file kind, table by table,
from the JSON Schema ``tiltcopter schema`` exports (descriptions from the schema, else from the
models' field docstrings); ``tiltcopter-cli`` becomes the command-line reference, command by
command, from the argparse parser the ``tiltcopter`` command runs.  The text replaces the fence
when Sphinx reads the page (``source-read``), before MyST parses it, so headings, labels and
links are checked like hand-written ones.  A fence that is not replaced (a misspelt name) is an
unknown directive: a warning, which a strict build turns into a failure.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import json
import re
import textwrap

_FENCE = re.compile(r"^```\{tiltcopter-(schema|cli)\}[ \t]*([\w-]*)[ \t]*\n```[ \t]*$", re.M)
_CODE = re.compile(r"(``.+?``|`[^`]+`)")
_ROLE = re.compile(r":[\w:]+:`~?([^`]+)`")

# where the models of each file kind live, to read field docstrings the schema does not carry
_MODEL_MODULES = ("tiltcopter.vehicle", "tiltcopter.scenariofile", "tiltcopter.plant.wind")


# -- text ------------------------------------------------------------------------------------

def _markdown(text: str, *, cell: bool = False) -> str:
    """Docstring text (reST inline markup) as MyST Markdown: roles become code, characters that
    Markdown or MyST would read as markup are escaped outside code; in a table cell, one line."""
    text = _ROLE.sub(lambda m: f"``{m[1]}``", text or "")
    if cell:
        text = " ".join(text.split())
    parts = _CODE.split(text)
    for i in range(0, len(parts), 2):                      # even parts lie outside code spans
        parts[i] = re.sub(r"([\\*_\[\]<>$])", r"\\\1", parts[i])
    return "".join(parts)


def _literal(text: str) -> str:
    return f"``{text}``" if "`" not in text else f"``` {text} ```"


def _code(value) -> str:
    """A file's value as TOML writes it (strings quoted, ``true``, lists in brackets)."""
    return _literal(json.dumps(value))


def _table(header: list[str], rows: list[list[str]], widths: str) -> list[str]:
    """A MyST list-table (cells of one line of Markdown each; widths in per cent)."""
    out = ["```{list-table}", ":header-rows: 1", f":widths: {widths}", ""]
    for row in [header, *rows]:
        out += [f"* - {row[0]}".rstrip()] + [f"  - {c}".rstrip() for c in row[1:]]
    return out + ["```"]


# -- schema pages ----------------------------------------------------------------------------

def _field_docs() -> dict[str, dict[str, str]]:
    """``{model name: {field: docstring}}``: the string literal after each annotated field."""
    docs: dict[str, dict[str, str]] = {}
    for mod in map(importlib.import_module, _MODEL_MODULES):
        for name, cls in vars(mod).items():
            if not (inspect.isclass(cls) and cls.__module__ == mod.__name__ and hasattr(cls, "model_fields")):
                continue
            body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
            fields = docs.setdefault(name, {})
            for a, b in zip(body, body[1:]):
                if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                        and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
                    fields[a.target.id] = inspect.cleandoc(b.value.value)
    return docs


class _SchemaPage:
    def __init__(self, kind: str):
        from tiltcopter import schema

        if kind not in ("vehicle", "scenario"):
            raise ValueError(f"tiltcopter-schema takes vehicle or scenario, not {kind!r}")
        self.kind = kind
        self.schema = schema.vehicle_schema() if kind == "vehicle" else schema.scenario_schema()
        self.defs = self.schema["$defs"]
        # the scenario schema embeds the vehicle file's: those tables are documented on its page
        self.elsewhere = set(schema.vehicle_schema()["$defs"]) | {"VehicleFile"} if kind == "scenario" else set()
        self.docs = _field_docs()

    def label(self, name: str) -> str:
        if name == "VehicleFile":
            return "vehicle-file-top"
        page = "vehicle" if name in self.elsewhere else self.kind
        return f"{page}-file-{name.lower()}"

    def link(self, name: str) -> str:
        text = "vehicle file" if name == "VehicleFile" else name
        return f"{{ref}}`{text} <{self.label(name)}>`"

    def type_of(self, node: dict) -> str:
        if "$ref" in node:
            return self.link(node["$ref"].rsplit("/", 1)[1])
        for key in ("oneOf", "anyOf"):
            if key in node:
                alts = [self.type_of(n) for n in node[key] if n.get("type") != "null"]
                by = f" (by ``{node['discriminator']['propertyName']}``)" if "discriminator" in node else ""
                return " or ".join(alts) + by
        if "const" in node:
            return _code(node["const"])
        if "enum" in node:
            return "one of " + ", ".join(_code(v) for v in node["enum"])
        t = node.get("type")
        if isinstance(t, list):
            return " or ".join(x for x in t if x != "null")
        if t == "array":
            if "prefixItems" in node:
                return "[" + ", ".join(self.type_of(n) for n in node["prefixItems"]) + "]"
            item = self.type_of(node.get("items", {})) if node.get("items") else "values"
            lo, hi = node.get("minItems"), node.get("maxItems")
            size = f" ({lo} to {hi})" if lo is not None and hi is not None else \
                f" (at least {lo})" if lo else f" (at most {hi})" if hi is not None else ""
            return f"array of {item}{size}"
        if t == "object":
            extra = node.get("additionalProperties")
            return f"table of {self.type_of(extra)}" if isinstance(extra, dict) and extra else "table"
        words = {"number": "number", "integer": "integer", "string": "string", "boolean": "boolean"}
        return words.get(t, "any value") + self.bounds(node)

    @staticmethod
    def bounds(node: dict) -> str:
        out = []
        for key, sym in (("exclusiveMinimum", ">"), ("minimum", "≥"), ("exclusiveMaximum", "<"), ("maximum", "≤")):
            if key in node and not (key == "maximum" and node[key] >= 2**63 - 1):
                out.append(f"{sym} {node[key]:g}")
        if "minLength" in node or "maxLength" in node:
            out.append(f"{node.get('minLength', 0)} to {node.get('maxLength', '∞')} characters")
        return f", {', '.join(out)}" if out else ""

    def describe(self, owner: str, key: str, node: dict) -> str:
        own = self.docs.get(owner, {})
        given = node.get("description", "")
        doc = own.get(key, "")
        if not doc and key.endswith("_deg") and own.get(key[:-4]):
            # the model's field is in radians; the file's key is that field in degrees
            doc = re.sub(r"\brad\b", "deg", own[key[:-4]])
            given = given.replace("(degrees in a file)", "").strip()
        if doc and doc not in given:
            given = f"{doc} {given}".strip()
        if not given:                        # a table of its own: what that table is
            refs = [n["$ref"] for n in [node, *node.get("anyOf", ()), node.get("items") or {}] if "$ref" in n]
            if len(refs) == 1:
                name = refs[0].rsplit("/", 1)[1]
                first = inspect.cleandoc(self.defs.get(name, {}).get("description", "")).split("\n\n")[0]
                given = "" if name == "VehicleFile" else first
        return _markdown(given, cell=True)

    @staticmethod
    def default_of(node: dict) -> str:
        if "default" not in node:
            return ""
        d = node["default"]
        if d is None:
            return "none"
        if d in ({}, []):
            return "empty"
        if isinstance(d, dict):
            return "(below)"                 # a whole table's defaults: its own section gives them
        return _code(d)

    def table(self, owner: str, node: dict) -> list[str]:
        props = node.get("properties", {})
        if not props:
            return ["Any keys (a table of its own)."]
        req = set(node.get("required", ()))
        rows = [[f"``{key}``" + (" (required)" if key in req else ""), self.type_of(p), self.default_of(p),
                 self.describe(owner, key, p)] for key, p in props.items()]
        return _table(["key", "type", "default", "meaning"], rows, "18 24 14 44")

    def order(self) -> list[str]:
        """Definitions in the order a reader meets them, from the top level down."""
        seen: list[str] = []

        def walk(node):
            if isinstance(node, dict):
                ref = node.get("$ref")
                if ref:
                    name = ref.rsplit("/", 1)[1]
                    if name not in seen and name not in self.elsewhere:
                        seen.append(name)
                        walk(self.defs[name])
                for k, v in node.items():
                    if k != "$defs":
                        walk(v)
            elif isinstance(node, list):
                for v in node:
                    walk(v)

        walk({k: v for k, v in self.schema.items() if k != "$defs"})
        missing = [n for n in self.defs if n not in seen and n not in self.elsewhere]
        if missing:                          # a table no path reaches would vanish from the page
            raise RuntimeError(f"schema definitions not reached from the top level: {missing}")
        return seen

    def markdown(self) -> str:
        s = self.schema
        out = [f"({self.kind}-file-top)=", "### The top level", "", _markdown(s.get("description", "")), ""]
        out += self.table("Vehicle" if self.kind == "vehicle" else "Scenario", s) + [""]
        for name in self.order():
            d = self.defs[name]
            out += [f"({self.label(name)})=", f"### {name}", ""]
            if d.get("description"):
                out += [_markdown(inspect.cleandoc(d["description"])), ""]
            out += self.table(name, d) + [""]
        return "\n".join(out)


# -- command-line page -----------------------------------------------------------------------

def _help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    if not action.help or action.help is argparse.SUPPRESS:
        return ""
    return parser._get_formatter()._expand_help(action)       # argparse's own %(default)s etc.


def _flags(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(f"``{o}``" for o in action.option_strings)
        if action.nargs == 0:
            return names
        meta = action.metavar or (("{" + ", ".join(map(str, action.choices)) + "}") if action.choices
                                  else action.dest.upper())
        if isinstance(meta, tuple):          # one name per value: nargs=3, metavar=("X", "Y", "Z")
            return f"{names} ``{' '.join(meta)}``"
        if action.nargs in ("+", "*"):
            meta += " ..."
        elif isinstance(action.nargs, int) and action.nargs > 1:
            meta = " ".join([meta] * action.nargs)
        return f"{names} ``{meta}``"
    name = action.metavar or action.dest
    if action.choices:
        name = "{" + ", ".join(map(str, action.choices)) + "}"
    return f"``{name}``" + (" (optional)" if action.nargs == "?" else "")


def _default(action: argparse.Action) -> str:
    d = action.default
    if d is None or d is argparse.SUPPRESS or action.nargs == 0 and d is False:
        return ""
    if isinstance(action, argparse.BooleanOptionalAction):
        return "on" if d else "off"
    if isinstance(d, (list, tuple)):
        return _literal(" ".join(map(str, d)))
    return _literal(str(d))


def _arguments(parser: argparse.ArgumentParser) -> list[str]:
    rows = [[_flags(a), _default(a), _markdown(_help(parser, a), cell=True)] for a in parser._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]
    return _table(["argument", "default", "meaning"], rows, "34 16 50") if rows else ["No arguments."]


def cli_markdown() -> str:
    from tiltcopter import cli

    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    out = ["```text", parser.format_usage().strip(), "```", ""]
    out += _table(["command", "what it does"], [[f"{{ref}}`tiltcopter {n} <cli-{n}>`", _markdown(helps.get(n, ""), cell=True)]
                                                for n in sub.choices], "25 75") + [""]
    general = _arguments(parser)
    if general != ["No arguments."]:
        out += ["Options of ``tiltcopter`` itself:", ""] + general + [""]
    for name, p in sub.choices.items():
        out += [f"(cli-{name})=", f"## tiltcopter {name}", "", _markdown(helps.get(name, "")), "",
                "```text", p.format_usage().strip(), "```", ""] + _arguments(p) + [""]
    return "\n".join(out)


# -- Sphinx ----------------------------------------------------------------------------------

def generate(what: str, arg: str) -> str:
    if what == "schema":
        return _SchemaPage(arg).markdown()
    if arg:
        raise ValueError(f"tiltcopter-cli takes no argument, got {arg!r}")
    return cli_markdown()


def _source_read(app, docname, source):
    source[0] = _FENCE.sub(lambda m: generate(m[1], m[2]), source[0])


def _always_outdated(app, env, added, changed, removed):
    """Generated pages follow the code, which Sphinx does not watch: reread them every build."""
    return [d for d in env.found_docs if d not in added | changed | removed
            and _FENCE.search((app.srcdir / env.doc2path(d, False)).read_text(encoding="utf-8"))]


def _numpy_sections(app, what, name, obj, options, lines):
    """A docstring with NumPy-style sections (a title over a rule of dashes) through napoleon;
    the others stay plain reST, whose ``unit, shape: meaning`` first lines napoleon would take
    for a type."""
    if any(re.fullmatch(r"\s*-{3,}\s*", line) for line in lines):
        from sphinx.ext.napoleon import Config
        from sphinx.ext.napoleon.docstring import NumpyDocstring

        config = Config(napoleon_use_param=False, napoleon_use_rtype=False)  # types are prose (units, shapes)
        lines[:] = NumpyDocstring(lines, config, app, what, name, obj, options).lines()


def setup(app):
    app.connect("source-read", _source_read)
    app.connect("autodoc-process-docstring", _numpy_sections)
    app.connect("env-get-outdated", _always_outdated)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}

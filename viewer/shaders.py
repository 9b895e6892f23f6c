"""GLSL sources from the `shaders` package: #include resolution, #defines, #line, clear errors.

`resolve(name, defines)` returns one GLSL string with `#version` kept on line 1, the defines
injected after it (first the table of mode and tone-map numbers, viewer.numpy_shading's
GLSL_CONSTANTS, so that the GLSL names them and Python alone numbers them; then the caller's),
every `#include "file.glsl"` replaced by that file's text framed by `#line` directives (so
driver messages point at the line of the file that holds it), and include cycles refused.
`program(ctx, vertex, fragment, defines)` compiles a moderngl program, once per context and
resolved source (later requests return the same Program object: callers never release it;
it goes with its context); on a compile or link error it raises `ShaderError`; where the
error has a place (a compile error, a bad #include or #version) it is a `ShaderSourceError`,
also a UserError, whose first line is "shaders/FILE:LINE: ..." followed by the driver log and
the numbered source around that line, which the command line prints as it is (no traceback).

GLSL 3.30's `#line N S` takes an integer source-string number S (0 for the top file, then 1,
2, ... in order of first inclusion).  Mesa prints 0 for S whatever it was, so the file cannot
be read back from the log; on failure the stage is compiled once more with the `#line`
directives blanked out, and the driver's line in that text is mapped back through the table
of origins kept while resolving.  That works the same on every driver.

The ES target (`resolve(..., target="es")`, for the web page: viewer.web, docs/web.md) gives the
same text for WebGL2's GLSL ES 3.00 with only the header swapped and one built-in stood in for:
line 1 is `#version 300 es`; after the same defines come `ES_PREAMBLE` (precision qualifiers,
which ES requires for floats and these samplers in a fragment shader) and, where the source
uses `gl_PrimitiveID` (not in ES 3.00), a flat varying `ES_PRIMITIVE_ID` in its place, which
every ES vertex shader writes as gl_VertexID / 3 (the page draws unindexed triangles, so that
is the face number in draw order) around its own `main`, renamed `ES_VERTEX_MAIN`.  The `#line`
directives are blank lines (the `plain` text): a `#line` inside a skipped `#if` group is not
obeyed, so after one the compilers' line counts no longer name a file's line, while a log's line
of the plain text maps back through `origins` exactly.  Every other line is the desktop's own,
character for character: a formula keeps one home.
"""

from __future__ import annotations

import functools
import importlib.resources
import re
import weakref
from dataclasses import dataclass

from baker.common.errors import UserError

from .numpy_shading import GLSL_CONSTANTS

TARGETS = ("desktop", "es")
ES_VERSION = "#version 300 es"
ES_PREAMBLE = ("precision highp float;", "precision highp int;", "precision highp sampler2D;",
               "precision highp sampler3D;", "precision highp usampler2D;",
               "precision highp sampler2DShadow;")
ES_PRIMITIVE_ID = "es_primitive_id"
ES_VERTEX_MAIN = "es_vertex_main"
_PRIMITIVE_ID = re.compile(r"\bgl_PrimitiveID\b")
_MAIN = re.compile(r"\bvoid\s+main\s*\(")
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_VERSION = re.compile(r"^\s*#\s*version\b")
# Mesa: "0:12(3): error: ..."; NVIDIA: "0(12) : error ...": (source string, line).
_ERROR_LOCATION = re.compile(r"\b(\d+)[:(](\d+)\)?")
# the same at the start of a log line, with Mesa's "(column)" and the separator after it
_LEADING_LOCATION = re.compile(r"^\s*\d+[:(]\d+\)?(?:\(\d+\))?\s*:?\s*")


class ShaderError(RuntimeError):
    """A shader failed to resolve, compile or link.  Where the place is known (see
    `ShaderSourceError`) the message's first line is "shaders/FILE:LINE: what"."""


class ShaderSourceError(ShaderError, UserError):
    """A ShaderError located at a file and line: its first line is "shaders/FILE:LINE: what",
    then the driver log and the numbered source.  Being a UserError, it reaches the command
    line as that message, without a traceback (a shader edited by hand is the user's input);
    errors without a place (a link error, a missing top-level file) stay plain ShaderErrors."""


_LOCATED = re.compile(r"^shaders/[^\s:]+:\d+: ")


def shader_error(message: str) -> ShaderError:
    """ShaderSourceError when the first line of `message` names shaders/FILE:LINE, else ShaderError."""
    return (ShaderSourceError if _LOCATED.match(message) else ShaderError)(message)


@functools.lru_cache(maxsize=None)
def read_shader_file(name: str) -> str:
    """The text of shaders/<name>, read through importlib.resources (package data)."""
    try:
        return importlib.resources.files("shaders").joinpath(name).read_text(encoding="utf-8")
    except OSError:  # missing, a folder, unreadable
        raise ShaderError(f"shader file not found: shaders/{name}") from None


@dataclass
class ResolvedSource:
    """A resolved GLSL string.

    text: what is compiled; plain: the same lines with the `#line` directives blanked (same
    line count); origins[k]: (file, line) that output line k + 1 came from, None for lines we
    inserted; files: file names by source-string number.
    """

    name: str
    text: str
    plain: str
    origins: list
    files: list

    def origin(self, resolved_line: int):
        """(file, line) of line `resolved_line` (1-based) of `plain`, or None."""
        if 0 < resolved_line <= len(self.origins):
            return self.origins[resolved_line - 1]
        return None


def resolve(name: str, defines: dict | None = None, reader=None, target: str = "desktop") -> ResolvedSource:
    """Resolve shaders/`name` into one GLSL string; see the module docstring.

    defines: {NAME: value}, injected as `#define NAME value` after `#version` and after
    GLSL_CONSTANTS (value None or True gives a bare `#define NAME`).  reader: function
    name -> text (default: the package).  target: "desktop" (GLSL 3.30, as written) or "es"
    (GLSL ES 3.00 for WebGL2: the module docstring's header swap).
    """
    if target not in TARGETS:
        raise ValueError(f"unknown shader target {target!r}")
    source = _resolve(name, defines, reader or read_shader_file)
    return source if target == "desktop" else _to_es(source)


def _to_es(src: ResolvedSource) -> ResolvedSource:
    """The ES text of a resolved desktop source: line 1 and the preamble swapped in (lines with
    no origin, so error locations still map), gl_PrimitiveID and a vertex `main` stood in for."""
    vertex = src.name.endswith(".vert.glsl")
    lines, plain = src.text.splitlines(), src.plain.splitlines()
    # the injected defines end where the first `#line` (or, with none, the top file's text) begins
    at = next((k for k, ln in enumerate(lines) if k > 0 and not ln.startswith("#define ")), len(lines))
    used = any(_PRIMITIVE_ID.search(ln) for ln in plain)
    head = list(ES_PREAMBLE)
    if vertex:
        head.append(f"flat out highp int {ES_PRIMITIVE_ID};")
    elif used:
        head.append(f"flat in highp int {ES_PRIMITIVE_ID};")

    def swap(text_lines):
        out = [ES_VERSION, *text_lines[1:at], *head]
        for ln in text_lines[at:]:
            ln = _PRIMITIVE_ID.sub(ES_PRIMITIVE_ID, ln)
            out.append(_MAIN.sub(f"void {ES_VERTEX_MAIN}(", ln) if vertex else ln)
        if vertex:   # the face number of an unindexed triangle, then the shader's own main
            out += [f"void main() {{ {ES_VERTEX_MAIN}(); {ES_PRIMITIVE_ID} = gl_VertexID / 3; }}"]
        return out

    tail = 1 if vertex else 0
    origins = [src.origins[0], *src.origins[1:at], *[None] * len(head), *src.origins[at:], *[None] * tail]
    plain_text = "\n".join(swap(plain)) + "\n"   # the text itself: see the module docstring
    return ResolvedSource(src.name, plain_text, plain_text, origins, src.files)


def _resolve(name: str, defines: dict | None, reader) -> ResolvedSource:
    """The desktop text of `resolve`."""
    files: list[str] = []
    out: list[str] = []
    origins: list = []
    directive: list[bool] = []

    def emit(line: str, origin=None, is_line_directive=False):
        out.append(line)
        origins.append(origin)
        directive.append(is_line_directive)

    def number(fname: str) -> int:
        if fname not in files:
            files.append(fname)
        return files.index(fname)

    def expand(fname: str, stack: tuple[str, ...], at: tuple[str, int] | None = None) -> None:
        # at: (file, line) of the #include that brought fname in (None for the top file)
        where = f"shaders/{at[0]}:{at[1]}: " if at else ""
        if fname in stack:
            raise shader_error(where + "#include cycle: " + " -> ".join(stack + (fname,)))
        idx = number(fname)
        try:
            lines = reader(fname).splitlines()
        except ShaderError as exc:
            raise shader_error(where + str(exc)) from None
        top = not stack
        start = 0
        if top:
            if not lines or not _VERSION.match(lines[0]):
                raise shader_error(f"shaders/{fname}:1: the first line must be #version")
            emit(lines[0], (fname, 1))
            for key, value in (GLSL_CONSTANTS | (defines or {})).items():
                emit(f"#define {key}" + ("" if value is None or value is True else f" {value}"))
            emit(f"#line 2 {idx}", is_line_directive=True)
            start = 1
        for lineno in range(start + 1, len(lines) + 1):
            line = lines[lineno - 1]
            match = _INCLUDE.match(line)
            if match:
                child = match.group(1)
                emit(f"#line 1 {number(child)}", is_line_directive=True)
                expand(child, stack + (fname,), (fname, lineno))
                emit(f"#line {lineno + 1} {idx}", is_line_directive=True)
            elif _VERSION.match(line):
                if top:
                    raise shader_error(f"shaders/{fname}:{lineno}: #version must be on line 1 only")
                emit("", (fname, lineno))  # a chunk may carry #version for standalone editing
            else:
                emit(line, (fname, lineno))

    expand(name, ())
    plain = [("" if d else line) for line, d in zip(out, directive)]
    return ResolvedSource(name, "\n".join(out) + "\n", "\n".join(plain) + "\n", origins, files)


def numbered(text: str, around: int | None = None, context: int = 4) -> str:
    """`text` with line numbers: all of it, or `context` lines either side of line `around`."""
    lines = text.splitlines()
    lo, hi = (0, len(lines)) if around is None else (max(0, around - 1 - context),
                                                      min(len(lines), around + context))
    mark = lambda i: ">" if around is not None and i + 1 == around else " "
    return "\n".join(f"{mark(i)}{i + 1:4d}| {lines[i]}" for i in range(lo, hi))


# context -> {(vertex text, fragment text, varyings): Program}; an entry goes with its context
_PROGRAMS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def program(ctx, vertex: str, fragment: str | None, defines: dict | None = None,
            varyings=(), reader=None):
    """The moderngl Program of shader files of the package, compiled on the first request for
    these resolved sources in this context and shared after that (never release it); raises
    ShaderError on failure."""
    import moderngl

    reader = reader or read_shader_file
    vs = resolve(vertex, defines, reader)
    fs = resolve(fragment, defines, reader) if fragment else None
    key = (vs.text, fs.text if fs else None, tuple(varyings))
    cache = _PROGRAMS.setdefault(ctx, {})
    if key not in cache:
        try:
            cache[key] = ctx.program(vertex_shader=vs.text, fragment_shader=fs.text if fs else None,
                                     varyings=tuple(varyings))
        except moderngl.Error as exc:  # carries the driver log
            raise _explain(ctx, vs, fs, str(exc), reader, varyings) from None
    return cache[key]


def _explain(ctx, vs, fs, message: str, reader, varyings) -> ShaderError:
    """Turn a driver log into a ShaderError naming file and line, with numbered source."""
    import moderngl

    stage = fs if (fs is not None and "fragment_shader" in message) else vs
    log = message
    try:  # recompile the failing stage without #line to learn the resolved line
        if stage is vs:
            ctx.program(vertex_shader=vs.plain, fragment_shader=fs.text if fs else None,
                        varyings=tuple(varyings))
        else:
            ctx.program(vertex_shader=vs.text, fragment_shader=fs.plain, varyings=tuple(varyings))
    except moderngl.Error as again:
        log = str(again)
    body = log.split("===============", 1)[-1]
    match = _ERROR_LOCATION.search(body)
    origin = stage.origin(int(match.group(2))) if match else None
    if origin is None:
        return ShaderError(f"shaders/{stage.name}: GLSL error (link or unknown location)\n"
                           f"{message.strip()}\n{numbered(stage.text)}")
    fname, line = origin
    first = next((ln.strip() for ln in body.splitlines() if ln.strip()), "error")
    first = _LEADING_LOCATION.sub("", first, count=1)
    return shader_error(f"shaders/{fname}:{line}: {first}\n{message.strip()}\n"
                       f"--- shaders/{fname} ---\n{numbered(reader(fname), line)}")

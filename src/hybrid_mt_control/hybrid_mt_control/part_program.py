"""Part programs in RS274/NGC (G-code as LinuxCNC reads it, a strict subset), ROS-free.

A program becomes a tuple of ``Move`` (rapid, line, arc, dwell) in the machine frame, each with
its source line. Everything outside the subset is refused before any motion with the line, the
word and the reason (``ProgramError``): the registry's parsers skip what they do not understand,
and a typo that silently vanishes from a part program is a wrong part or a crash.

Supported: G0 G1 G2 G3 G4 G17 G18 G19 G20 G21 G90 G91, M2 M30, words N X Y Z A B I J K R F P,
comments ``( ... )`` and ``;``, ``%`` delimiter lines. A and B are degrees (never scaled by G20),
F is units per minute (deg/min for a move of A, B only), P is dwell seconds, I J K are always
incremental from the arc's start.

Accepted as statements of this planner's fixed state, with no effect: G94 (feed per minute),
G40 (no cutter compensation), G49 (no tool length offset), G54 (the datum is the one work
offset), G61 (exact path: every block ends at rest, which is what the planner does). G80 (no
canned cycle) is in the motion group, as in LinuxCNC: it ends the motion mode, so axis words
after it need a new G0/G1/G2/G3.

Other choices: F is fixed when given (a later G20/G21 keeps its speed); a G0/G1 block whose end
equals its start gives no move; an arc whose end angle equals its start angle is a full turn.
The workspace is not checked here (the planner does that).
"""

from __future__ import annotations

import math
import re
import string
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn, Sequence

import numpy as np

from hybrid_mt_control.trajectories import TrajectoryError

__all__ = [
    "PROGRAM_SUFFIXES",
    "Move",
    "Program",
    "ProgramError",
    "is_program_path",
    "load_program",
    "parse_program",
]

PROGRAM_SUFFIXES = (".ngc", ".nc", ".gcode", ".tap")
MM_PER_INCH = 25.4
#: Arc end point off the start radius by more than max(this, _ARC_REL_TOL * radius) is refused.
ARC_RADIUS_TOL_MM = 0.002
_ARC_REL_TOL = 1e-3
#: Geometric tolerance: an arc end point this close to its start (in the plane) is a full
#: circle; an R arc's chord may exceed 2|R| by this much (rounding in the program's digits).
_GEOM_TOL_MM = 1e-9

_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)")
_NUMBER_RUN = re.compile(r"[0-9.+\-]*")
_AXIS_LETTERS = "XYZAB"
_ARC_LETTERS = "IJKR"
_LETTERS = "GMNXYZABIJKRFP"

#: plane normal index -> (first in-plane axis, second in-plane axis), right-handed about it.
_PLANE_AXES = {2: (0, 1), 1: (2, 0), 0: (1, 2)}
#: plane normal index -> the centre-offset letters of that plane
_PLANE_OFFSETS = {2: "IJ", 1: "IK", 0: "JK"}
_PLANE_NAMES = {2: "G17 (X-Y)", 1: "G18 (Z-X)", 0: "G19 (Y-Z)"}
_OFFSET_AXIS = {"I": 0, "J": 1, "K": 2}
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2, "A": 3, "B": 4}

# G codes in tenths (G38.2 -> 382) -> modal group, as LinuxCNC groups them.
_MOTION, _PLANE, _UNITS, _DISTANCE = "motion", "plane", "units", "distance"
_G_GROUPS = {
    0: _MOTION,
    10: _MOTION,
    20: _MOTION,
    30: _MOTION,
    800: _MOTION,
    40: "non-modal",
    170: _PLANE,
    180: _PLANE,
    190: _PLANE,
    200: _UNITS,
    210: _UNITS,
    900: _DISTANCE,
    910: _DISTANCE,
    940: "feed mode",
    400: "cutter compensation",
    490: "tool length offset",
    540: "work offset",
    610: "path control",
}
_OFFSETS_WHY = "coordinate offsets: the datum is the one work offset"
_WHY_NOT_G = {
    tenths: why
    for why, codes in (
        ("splines", (50, 51, 52)),
        ("lathe modes", (70, 80, 700, 710)),
        ("offset and table setting", (100,)),
        ("reference positions", (280, 281, 300, 301)),
        ("spindle-synchronized motion", (330, 331)),
        ("probing", (382, 383, 384, 385)),
        ("cutter compensation", (410, 411, 420, 421)),
        ("tool length offsets", (430, 431, 432)),
        (_OFFSETS_WHY, (520, 920, 921, 922, 923)),
        ("other work offsets: the datum is the one work offset", (550, 560, 570, 580, 590)),
        ("other work offsets: the datum is the one work offset", (591, 592, 593)),
        ("machine coordinates: the datum is the one work offset", (530,)),
        ("path blending: every block ends at rest", (611, 640)),
        ("canned cycles", (730, 760, 980, 990, *range(810, 900, 10))),
        ("arc distance modes: I, J, K are always incremental", (901, 911)),
        ("feed modes: F is always per minute", (930, 950)),
        ("spindle modes", (960, 970)),
        ("U-V-W planes", (171, 181, 191)),
    )
    for tenths in codes
}

_NOT_THIS_MACHINE = "spindle/coolant/tool change are not part of this machine"
_WHY_NOT_M = {
    0: "program stop is not supported",
    1: "program stop is not supported",
    60: "program stop is not supported",
}
_WHY_NOT_M.update({m: _NOT_THIS_MACHINE for m in (3, 4, 5, 6, 7, 8, 9, 19, 61)})
_WHY_NOT_LETTER = {
    "C": "the machine's gamma is not programmable",
    "U": "there are no U, V, W axes on this machine",
    "V": "there are no U, V, W axes on this machine",
    "W": "there are no U, V, W axes on this machine",
    "S": f"spindle speed: {_NOT_THIS_MACHINE}",
    "T": f"tool select: {_NOT_THIS_MACHINE}",
    "D": "tool offsets (D, H) are not supported",
    "H": "tool offsets (D, H) are not supported",
    "L": "L is used by G10 and canned cycles, which are not supported",
    "Q": "Q is used by canned cycles and splines, which are not supported",
    "E": "E is a 3D-printer word, not RS274/NGC",
}


class ProgramError(TrajectoryError):
    """A program refused before motion: source, 1-based line number, the word, the reason."""

    def __init__(self, source: str, line: int, word: str, reason: str):
        self.source = source
        self.line = line
        self.word = word
        self.reason = reason
        where = f"{source}:{line}: "
        super().__init__(f"{where}{word}: {reason}" if word else f"{where}{reason}")

    def __reduce__(self) -> tuple[type[ProgramError], tuple[str, int, str, str]]:
        # picklable (a worker process can report it): rebuild from the four fields
        return (type(self), (self.source, self.line, self.word, self.reason))


@dataclass(frozen=True, eq=False)
class Move:
    """One block's motion in the machine frame: x, y, z mm; alpha, beta rad.

    kind "rapid" (G0), "line" (G1), "arc" (G2/G3), "dwell" (G4). feed_mm_s is the programmed
    feed in mm/s, or in rad/s for a move with no x-y-z motion; 0.0 for rapid and dwell. Arcs:
    centre [3] mm, plane = index of the axis normal to the arc plane (G17 -> 2, G18 -> 1,
    G19 -> 0), sweep_rad signed about that normal (counter-clockwise positive).
    (eq=False: the arrays make field-wise equality ambiguous; moves compare by identity.)
    """

    kind: str
    line: int
    start: np.ndarray
    end: np.ndarray
    feed_mm_s: float
    dwell_s: float = 0.0
    center: np.ndarray | None = None
    plane: int = 2
    sweep_rad: float = 0.0

    def __post_init__(self) -> None:
        # Private read-only copies: a frozen move must not change through an array it shares.
        for name in ("start", "end", "center"):
            value = getattr(self, name)
            if value is not None:
                arr = np.array(value, dtype=float)
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)

    def point(self, u: np.ndarray) -> np.ndarray:
        """The programmed geometry at fraction u: lines (and rapids) linear in all 5 axes; arcs:
        the in-plane angle is linear in u (start angle + u*sweep, radius interpolated linearly
        from start radius to end radius -- they agree within the tolerance), the axis normal to
        the plane (helix) and alpha, beta linear in u. dwell: start for every u.

        u of shape [k] gives [k, 5] (a scalar u gives [5]).
        """
        u = np.asarray(u, dtype=float)[..., None]
        out = self.start + u * (self.end - self.start)
        if self.kind == "arc" and self.center is not None:
            a, b = _PLANE_AXES[self.plane]
            r0, theta0 = _polar(self.start, self.center, a, b)
            r1, _ = _polar(self.end, self.center, a, b)
            theta = theta0 + u[..., 0] * self.sweep_rad
            r = r0 + u[..., 0] * (r1 - r0)
            out[..., a] = self.center[a] + r * np.cos(theta)
            out[..., b] = self.center[b] + r * np.sin(theta)
        elif self.kind == "dwell":
            out = np.broadcast_to(self.start, out.shape).copy()
        return out

    @property
    def length_mm(self) -> float:
        """x-y-z path length (arc: helical length sqrt((r*sweep)^2 + dh^2), r the mean radius)."""
        if self.kind == "arc" and self.center is not None:
            a, b = _PLANE_AXES[self.plane]
            r0, _ = _polar(self.start, self.center, a, b)
            r1, _ = _polar(self.end, self.center, a, b)
            dh = float(self.end[self.plane] - self.start[self.plane])
            return math.hypot(0.5 * (r0 + r1) * self.sweep_rad, dh)
        if self.kind == "dwell":
            return 0.0
        return float(np.linalg.norm(self.end[:3] - self.start[:3]))

    @property
    def angle_rad(self) -> float:
        """|end - start| of (alpha, beta), Euclidean."""
        return float(np.linalg.norm(self.end[3:5] - self.start[3:5]))


@dataclass(frozen=True)
class Program:
    """A parsed part program: its moves in order; units = the units in force at the end."""

    source: str
    moves: tuple[Move, ...]
    units: str


def is_program_path(spec: object) -> bool:
    """Whether ``spec`` names a part program by its suffix (case-insensitive)."""
    return str(spec).lower().endswith(PROGRAM_SUFFIXES)


def load_program(path: str | Path, datum_mm: Sequence[float] = (0.0, 0.0, 0.0)) -> Program:
    """Read and parse the part program at ``path`` (see ``parse_program``)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ProgramError(str(path), 0, "", f"cannot be read ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise ProgramError(str(path), 0, "", f"cannot be read (not UTF-8 text: {exc})") from exc
    return parse_program(text, source=str(path), datum_mm=datum_mm)


def parse_program(
    text: str, source: str = "<program>", datum_mm: Sequence[float] = (0.0, 0.0, 0.0)
) -> Program:
    """Parse and interpret ``text``; the first move starts at the datum with alpha = beta = 0.

    ``datum_mm`` (x, y, z) is added to the program's x, y, z to give machine coordinates.
    Raises ``ProgramError`` for anything outside the subset (see the module docstring).
    """
    datum = np.array(datum_mm, dtype=float)
    if datum.shape != (3,) or not np.isfinite(datum).all():
        raise ValueError(f"datum_mm must be 3 finite numbers (x, y, z mm), got {datum_mm!r}")
    return _Interpreter(source, datum).run(text)


def _polar(p: np.ndarray, c: np.ndarray, a: int, b: int) -> tuple[float, float]:
    da, db = float(p[a] - c[a]), float(p[b] - c[b])
    return math.hypot(da, db), math.atan2(db, da)


@dataclass(frozen=True)
class _Word:
    letter: str
    text: str  # the word as written, upper case, no whitespace: "G01", "X-1.5"
    value: float


def _strip_comments(raw: str, fail: _Fail) -> str:
    """The line without its comments; ``(`` must close on the same line and never nests."""
    out = []
    depth_open = False
    for ch in raw:
        if depth_open:
            if ch == "(":
                fail("(", "nested comment: a comment cannot hold '('")
            if ch == ")":
                depth_open = False
        elif ch == "(":
            depth_open = True
        elif ch == ")":
            fail(")", "')' without '('")
        elif ch == ";":
            break
        else:
            out.append(ch)
    if depth_open:
        fail("(", "unclosed comment: '(' needs ')' on the same line")
    return "".join(out)


class _Fail:
    """Raises ProgramError for the current line."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.line = 0

    def __call__(self, word: str, reason: str) -> NoReturn:
        raise ProgramError(self.source, self.line, word, reason)


def _tokenize(compact: str, fail: _Fail) -> list[_Word]:
    """Words of a block with comments and whitespace removed, upper case."""
    words = []
    pos = 0
    while pos < len(compact):
        ch = compact[pos]
        if ch in string.ascii_uppercase:
            nxt = compact[pos + 1 : pos + 2]
            if ch == "O":
                run = _NUMBER_RUN.match(compact, pos + 1)
                fail(
                    "O" + (run.group() if run else ""),
                    "O-words (subroutines, loops, conditionals) are not supported",
                )
            if nxt in ("#", "["):
                _refuse_symbol(nxt, fail)
            run = _NUMBER_RUN.match(compact, pos + 1)
            digits = run.group() if run else ""
            if not digits:
                fail(ch, f"{ch} without a number")
            if not _NUMBER.fullmatch(digits):
                fail(ch + digits, f"malformed number {digits!r}")
            value = float(digits)
            if not math.isfinite(value):
                fail(ch + digits, "number out of range")
            words.append(_Word(ch, ch + digits, value))
            pos += 1 + len(digits)
        elif ch in "0123456789.+-":
            run = _NUMBER_RUN.match(compact, pos)
            fail(run.group() if run else ch, "a number without a letter")
        else:
            _refuse_symbol(ch, fail)
    return words


def _refuse_symbol(ch: str, fail: _Fail) -> NoReturn:
    reasons = {
        "#": "parameters (#) are not supported",
        "[": "expressions ([...]) are not supported",
        "/": "block delete (/) is not supported",
        "%": "'%' only on a line of its own, at the start or the end of the program",
    }
    fail(ch, reasons.get(ch, f"unexpected character {ch!r}"))


def _g_tenths(word: _Word) -> int | None:
    tenths = word.value * 10.0
    return int(round(tenths)) if abs(tenths - round(tenths)) < 1e-6 else None


def _g_name(tenths: int) -> str:
    return f"G{tenths // 10}" if tenths % 10 == 0 else f"G{tenths // 10}.{tenths % 10}"


class _Interpreter:
    def __init__(self, source: str, datum: np.ndarray) -> None:
        self.source = source
        self.fail = _Fail(source)
        self.position = np.concatenate([datum, [0.0, 0.0]])  # machine frame, mm and rad
        self.datum = datum
        self.motion: int | None = None  # G code in tenths: 0, 10, 20, 30
        self.plane = 2
        self.inch = False
        self.incremental = False
        self.feed_mm_min: float | None = None
        self.feed_deg_min: float | None = None
        self.moves: list[Move] = []

    def run(self, text: str) -> Program:
        lines = text.split("\n")
        if len(lines) > 1 and lines[-1] == "":
            lines.pop()  # the newline ending the last line opens no line of its own
        opened = False
        seen_block = False
        end_line = len(lines)
        ended = False
        for number, raw in enumerate(lines, start=1):
            self.fail.line = number
            compact = "".join(_strip_comments(raw, self.fail).split())
            if not compact.isascii():
                # before upper(): it maps some non-ASCII letters to ASCII ones ("ı" -> "I")
                _refuse_symbol(next(ch for ch in compact if not ch.isascii()), self.fail)
            compact = compact.upper()
            if not compact:
                continue
            if compact == "%":
                if not seen_block and not opened:
                    opened = True
                    continue
                end_line = number  # a closing '%': reading ends here, as in LinuxCNC
                break
            seen_block = True
            if self._block(_tokenize(compact, self.fail)):
                end_line, ended = number, True
                break
        self.fail.line = end_line
        if not ended:
            self.fail("", "the program does not end with M2 or M30")
        if not any(m.kind != "dwell" for m in self.moves):
            self.fail("", "no motion: the program has no G0, G1, G2 or G3 move")
        return Program(self.source, tuple(self.moves), "inch" if self.inch else "mm")

    # -- one block ----------------------------------------------------------------------------

    def _block(self, words: list[_Word]) -> bool:
        """Execute one block; True if it ends the program (M2, M30)."""
        fail = self.fail
        for k, w in enumerate(words):
            if w.letter == "N" and k > 0:
                fail(w.text, "N (line number) only as the first word of a block")
            if w.letter not in _LETTERS:
                fail(
                    w.text,
                    f"{w.letter} is not supported "
                    f"({_WHY_NOT_LETTER.get(w.letter, 'not a word of this RS274/NGC subset')})",
                )
        by_letter: dict[str, _Word] = {}
        for w in words:
            if w.letter in "GM":
                continue
            if w.letter in by_letter:
                fail(w.text, f"{w.letter} appears twice in one block")
            by_letter[w.letter] = w

        g_codes = self._g_codes(words)
        ends = self._m_codes(words)

        axis_words = [w for w in words if w.letter in _AXIS_LETTERS]
        arc_words = [w for w in words if w.letter in _ARC_LETTERS]
        motion_here = [g for g in g_codes if _G_GROUPS[g] == _MOTION]
        dwell = 40 in g_codes
        if dwell and motion_here:
            fail("G4", f"G4 and {_g_name(motion_here[0])} in one block")
        if "P" in by_letter and not dwell:
            fail(by_letter["P"].text, "P (dwell seconds) only with G4")

        # LinuxCNC's order: units, plane, distance mode, feed, dwell, motion.
        if 200 in g_codes or 210 in g_codes:
            self.inch = 200 in g_codes
        for g, normal in ((170, 2), (180, 1), (190, 0)):
            if g in g_codes:
                self.plane = normal
        if 900 in g_codes or 910 in g_codes:
            self.incremental = 910 in g_codes
        if "F" in by_letter:
            f = by_letter["F"]
            if f.value <= 0.0:
                fail(f.text, f"feed rate must be positive, got F{f.value:g}")
            self.feed_mm_min = f.value * (MM_PER_INCH if self.inch else 1.0)
            self.feed_deg_min = f.value
        if dwell:
            self._dwell(by_letter, axis_words, arc_words)
        if motion_here:
            self.motion = None if motion_here[0] == 800 else motion_here[0]
        if not dwell and (axis_words or arc_words):
            self._motion(by_letter, axis_words, arc_words)
        return ends

    def _g_codes(self, words: list[_Word]) -> list[int]:
        codes: list[int] = []
        groups: dict[str, int] = {}
        for w in words:
            if w.letter != "G":
                continue
            tenths = _g_tenths(w)
            if tenths is None:
                self.fail(w.text, f"{w.text} is not a G code")
            if tenths not in _G_GROUPS:
                why = _WHY_NOT_G.get(tenths, "not a G code of this RS274/NGC subset")
                self.fail(w.text, f"{_g_name(tenths)} is not supported ({why})")
            group = _G_GROUPS[tenths]
            if group in groups:
                first = _g_name(groups[group])
                self.fail(w.text, f"{first} and {_g_name(tenths)} are both in the {group} group")
            groups[group] = tenths
            codes.append(tenths)
        return codes

    def _m_codes(self, words: list[_Word]) -> bool:
        ends = False
        for w in words:
            if w.letter != "M":
                continue
            if w.value not in (2.0, 30.0):
                code = int(w.value) if w.value == int(w.value) else None
                why = _WHY_NOT_M.get(code, "") if code is not None else ""
                self.fail(
                    w.text,
                    f"{w.text} is not supported"
                    + (f" ({why})" if why else " (only M2 and M30 end a program)"),
                )
            if ends:
                self.fail(w.text, "two M words of one modal group (program end)")
            ends = True
        return ends

    def _dwell(
        self, by_letter: dict[str, _Word], axis_words: list[_Word], arc_words: list[_Word]
    ) -> None:
        if axis_words:
            self.fail("G4", f"G4 takes no axis words, got {axis_words[0].text}")
        if arc_words:
            self.fail(arc_words[0].text, f"{arc_words[0].letter} only with G2/G3")
        if "P" not in by_letter:
            self.fail("G4", "G4 needs P (dwell seconds)")
        p = by_letter["P"]
        if p.value < 0.0:
            self.fail(p.text, "dwell time must not be negative")
        here = self.position.copy()
        self.moves.append(Move("dwell", self.fail.line, here, here, 0.0, dwell_s=p.value))

    def _motion(
        self, by_letter: dict[str, _Word], axis_words: list[_Word], arc_words: list[_Word]
    ) -> None:
        fail = self.fail
        if self.motion is None:
            first = (axis_words or arc_words)[0]
            if first.letter in _ARC_LETTERS:
                fail(first.text, f"{first.letter} only with G2/G3")
            fail(first.text, "axis words with no motion mode active (G0, G1, G2 or G3)")
        name = _g_name(self.motion or 0)
        arc = self.motion in (20, 30)
        if arc_words and not arc:
            fail(arc_words[0].text, f"{arc_words[0].letter} only with G2/G3, not {name}")
        if self.motion != 0 and self.feed_mm_min is None:
            fail(name, f"{name} needs a feed rate: no F set yet")

        scale = MM_PER_INCH if self.inch else 1.0
        start = self.position.copy()
        end = start.copy()
        for w in axis_words:
            i = _AXIS_INDEX[w.letter]
            value = w.value * scale if i < 3 else math.radians(w.value)
            if self.incremental:
                end[i] += value
            else:
                end[i] = value + (self.datum[i] if i < 3 else 0.0)

        if arc:
            move = self._arc(name, by_letter, axis_words, start, end, scale)
        else:
            if np.array_equal(start, end):
                return  # a block that goes nowhere gives no move
            kind = "rapid" if self.motion == 0 else "line"
            move = Move(
                kind, fail.line, start, end, self._feed(start, end) if kind == "line" else 0.0
            )
        self.moves.append(move)
        self.position = move.end.copy()

    def _feed(self, start: np.ndarray, end: np.ndarray) -> float:
        assert self.feed_mm_min is not None and self.feed_deg_min is not None
        if np.array_equal(start[:3], end[:3]):  # A, B only: F is deg/min
            return math.radians(self.feed_deg_min) / 60.0
        return self.feed_mm_min / 60.0

    def _arc(
        self,
        name: str,
        by_letter: dict[str, _Word],
        axis_words: list[_Word],
        start: np.ndarray,
        end: np.ndarray,
        scale: float,
    ) -> Move:
        fail = self.fail
        a, b = _PLANE_AXES[self.plane]
        plane_name = _PLANE_NAMES[self.plane]
        in_plane = "XYZ"[a] + "XYZ"[b]
        if not any(w.letter in in_plane for w in axis_words):
            fail(
                name,
                f"{in_plane[0]} and {in_plane[1]} words missing for an arc in the "
                f"{plane_name} plane",
            )
        offsets = [w for w in (by_letter.get(k) for k in "IJK") if w is not None]
        radius_word = by_letter.get("R")
        if radius_word is not None and offsets:
            fail(radius_word.text, "an arc takes R or I/J/K, not both")
        for w in offsets:
            if w.letter not in _PLANE_OFFSETS[self.plane]:
                allowed = ", ".join(_PLANE_OFFSETS[self.plane])
                fail(
                    w.text,
                    f"{w.letter} is not a centre offset in the {plane_name} plane: use {allowed}",
                )
        ccw = self.motion == 30
        chord = math.hypot(end[a] - start[a], end[b] - start[b])
        full_circle = False
        if radius_word is not None:
            radius = radius_word.value * scale
            if chord <= _GEOM_TOL_MM:
                fail(
                    radius_word.text,
                    "R arc with end point equal to start: a full circle needs I/J/K",
                )
            if chord > 2.0 * abs(radius) + _GEOM_TOL_MM:
                fail(
                    radius_word.text,
                    f"R arc cannot reach its end point: chord "
                    f"{chord:.9g} mm is longer than 2R = {2.0 * abs(radius):.9g} mm",
                )
            # Centre on the chord's perpendicular bisector: left of the chord for a CCW minor
            # arc (or a CW major one), right otherwise.
            half = math.sqrt(max(radius * radius - 0.25 * chord * chord, 0.0))
            side = (1.0 if ccw else -1.0) * (1.0 if radius > 0.0 else -1.0)
            ua, ub = (end[a] - start[a]) / chord, (end[b] - start[b]) / chord
            center = np.zeros(3)
            center[a] = 0.5 * (start[a] + end[a]) - side * half * ub
            center[b] = 0.5 * (start[b] + end[b]) + side * half * ua
        else:
            if not offsets:
                fail(
                    name,
                    f"{name} needs a centre: "
                    f"{' or '.join(_PLANE_OFFSETS[self.plane])} offsets, or R",
                )
            center = start[:3].copy()
            for w in offsets:
                center[_OFFSET_AXIS[w.letter]] += w.value * scale
            if chord <= _GEOM_TOL_MM:
                full_circle = True
                end[a], end[b] = start[a], start[b]  # snap: a closed circle ends where it began
        center[self.plane] = start[self.plane]
        r0, theta0 = _polar(start, center, a, b)
        r1, theta1 = _polar(end, center, a, b)
        if r0 <= _GEOM_TOL_MM:
            fail(name, "arc of zero radius: the centre is on the start point")
        if r1 <= _GEOM_TOL_MM:
            fail(name, "arc end point on the centre")
        tolerance = max(ARC_RADIUS_TOL_MM, _ARC_REL_TOL * r0)
        if abs(r1 - r0) > tolerance:
            fail(
                name,
                f"end point not on the arc: radius {r0:.4f} mm at the start, "
                f"{r1:.4f} mm at the end (tolerance {tolerance:.4f} mm)",
            )
        if full_circle:
            sweep = 2.0 * math.pi
        elif ccw:
            sweep = (theta1 - theta0) % (2.0 * math.pi)
        else:
            sweep = (theta0 - theta1) % (2.0 * math.pi)
        if sweep <= 0.0:
            sweep = 2.0 * math.pi  # end angle equal to the start angle: a full turn
        assert self.feed_mm_min is not None
        return Move(
            "arc",
            fail.line,
            start,
            end,
            self.feed_mm_min / 60.0,
            center=center,
            plane=self.plane,
            sweep_rad=sweep if ccw else -sweep,
        )

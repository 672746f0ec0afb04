"""The native glue's probe declaration (tests/test_native_glue.py): a direct-feedthrough output,
Integer, Boolean, String and Enumeration variables. Only the generators read it (no Python FMU)."""
from ..common.fmi import Var, bool_par, int_par, real_in, real_out, real_par, str_par


class GlueProbe:
    """A declaration like a shell's, without pythonfmu: the generator reads only these."""

    description = "native glue probe"
    DEFAULT_STOP_TIME = 2.5
    VARIABLES = (
        real_in("u", "m", "input fed through to y"),
        Var("increment", "input", "1", "added to steps per step", 1, kind="Integer"),
        Var("flag_in", "input", "1", "a Boolean input", False, kind="Boolean"),
        real_out("y", "m", "gain * u, direct feedthrough", depends=("u",)),
        real_out("integral", "m", "integral of u over time, divided by 1 s"),
        Var("steps", "output", "1", "sum of increments", None, kind="Integer"),
        Var("label_length", "output", "1", "bytes of label", None, kind="Integer"),
        Var("mode_out", "output", "1", "mode, as its value", None, kind="Integer"),
        Var("flag_out", "output", "1", "flag_in xor invert", None, kind="Boolean", depends=("flag_in",)),
        real_par("gain", "1", "gain of y", 2.0, min=0.0, max=100.0),
        int_par("n", "an Integer parameter", 3, min=1, max=5),
        bool_par("invert", "invert flag_out", True),
        str_par("label", "a free String parameter", "probe"),
        str_par("mode", "a choice parameter", "b", ("a", "b", "c")),
    )

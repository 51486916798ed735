"""The modelDescription.xml of each test FMU, generated from the variable tables below.

The value references here and the ``VR_*`` constants of the C sources must agree; the tests
in tests/test_cfmus.py read every variable back by name, so a mismatch fails there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr


@dataclass(frozen=True)
class Var:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None = None
    start: str | None = None
    unit: str | None = None
    declared_type: str | None = None
    description: str = ""
    #: Outputs: the inputs (names) it depends on directly
    deps: tuple[str, ...] = ()
    #: InitialUnknowns: the knowns (names) it depends on in Initialization Mode
    init_deps: tuple[str, ...] = ()
    #: FMI 3: array dimensions (int = fixed size, str = name of a structural parameter)
    dims: tuple[int | str, ...] = ()
    #: FMI 3: names of <Alias> children
    aliases: tuple[str, ...] = ()
    extra: dict[str, str] = field(default_factory=dict)


def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


# --------------------------------------------------------------------------------------
# FMI 2: Types2 / Once2
# --------------------------------------------------------------------------------------

PAR, IN, OUT = "parameter", "input", "output"
FIX, CONT, DISC = "fixed", "continuous", "discrete"
CALC, EXACT = "calculated", "exact"

TYPES2_VARS: list[Var] = [
    Var("k", 0, "Real", PAR, FIX, EXACT, "2", description="slope of y"),
    Var("y0", 1, "Real", PAR, FIX, EXACT, "1", description="y at the start time"),
    Var("y", 2, "Real", OUT, CONT, CALC, init_deps=("y0",),
        description="y0 + k*(t - tStart), integrated per step"),
    Var("y_alias", 2, "Real", OUT, CONT, CALC, init_deps=("y0",),
        description="alias of y (same valueReference)"),
    Var("u", 3, "Real", IN, CONT, start="0", description="input of the initial equation and of u_copy"),
    Var("u_copy", 4, "Real", OUT, CONT, CALC, deps=("u",), init_deps=("u",), description="= u"),
    Var("init_out", 5, "Real", OUT, DISC, CALC, init_deps=("u",),
        description="2*u + 1 in Initialization Mode, then constant"),
    Var("x_cm", 6, "Real", IN, CONT, start="0", unit="cm", description="a length in cm"),
    Var("x_mm", 7, "Real", OUT, CONT, CALC, unit="mm", deps=("x_cm",), init_deps=("x_cm",),
        description="the same length as x_cm, in mm (= 10*x_cm)"),
    Var("time_s", 8, "Real", OUT, CONT, CALC, unit="s", description="the FMU's time, in s"),
    Var("terminate_at", 9, "Real", PAR, FIX, EXACT, "-1", unit="s",
        description="doStep reaching this time returns Discard with fmi2Terminated (-1: never)"),
    Var("discard_at", 10, "Real", PAR, FIX, EXACT, "-1", unit="s",
        description="the first doStep reaching this time returns Discard (-1: never)"),
    Var("error_at", 11, "Real", PAR, FIX, EXACT, "-1", unit="s",
        description="doStep reaching this time returns Error (-1: never)"),
    Var("fatal_at", 12, "Real", PAR, FIX, EXACT, "-1", unit="s",
        description="doStep reaching this time returns Fatal (-1: never)"),
    Var("i_step", 20, "Integer", PAR, FIX, EXACT, "1", description="increment of counter per step"),
    Var("counter", 21, "Integer", OUT, DISC, EXACT, "0", description="+= i_step per doStep"),
    Var("i_in", 22, "Integer", IN, DISC, start="0"),
    Var("i_copy", 23, "Integer", OUT, DISC, CALC, deps=("i_in",), init_deps=("i_in",), description="= i_in"),
    Var("i_copy_alias", 23, "Integer", OUT, DISC, CALC, deps=("i_in",), init_deps=("i_in",),
        description="alias of i_copy (same valueReference)"),
    Var("toggle_enabled", 30, "Boolean", PAR, FIX, EXACT, "true", description="toggle flips only if true"),
    Var("toggle", 31, "Boolean", OUT, DISC, EXACT, "false", description="flips every doStep"),
    Var("b_in", 32, "Boolean", IN, DISC, start="false"),
    Var("b_copy", 33, "Boolean", OUT, DISC, CALC, deps=("b_in",), init_deps=("b_in",), description="= b_in"),
    Var("s_par", 40, "String", PAR, FIX, EXACT, "hello"),
    Var("s_echo", 41, "String", OUT, DISC, CALC, init_deps=("s_par",), description="= s_par"),
    Var("s_in", 42, "String", IN, DISC, start=""),
    Var("s_copy", 43, "String", OUT, DISC, CALC, deps=("s_in",), init_deps=("s_in",), description="= s_in"),
    Var("logfile", 44, "String", PAR, FIX, EXACT, "",
        description="if not empty: every FMI call is appended to this file"),
    Var("e_par", 50, "Enumeration", PAR, FIX, EXACT, "2", declared_type="Mode",
        description="value of mode at the start time"),
    Var("mode", 51, "Enumeration", OUT, DISC, CALC, declared_type="Mode", init_deps=("e_par",),
        description="cycles Low, Mid, High (1, 2, 3) per doStep"),
    Var("e_in", 52, "Enumeration", IN, DISC, start="1", declared_type="Mode"),
    Var("e_copy", 53, "Enumeration", OUT, DISC, CALC, declared_type="Mode", deps=("e_in",),
        init_deps=("e_in",), description="= e_in"),
]

UNITS = """  <UnitDefinitions>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="cm"><BaseUnit m="1" factor="0.01"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
"""


def _index_of(variables: list[Var]) -> dict[str, int]:
    return {v.name: i + 1 for i, v in enumerate(variables)}


def _dep_attr(names: tuple[str, ...], index: dict[str, int]) -> str:
    return " ".join(str(index[n]) for n in names)


def types2_md(model_name: str, model_identifier: str, guid: str, once: bool) -> str:
    v = TYPES2_VARS
    index = _index_of(v)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<fmiModelDescription{_attrs(fmiVersion='2.0', modelName=model_name, guid=guid)}"
        f"{_attrs(description='FMI 2 test FMU: every variable type, aliases, units, behaviour switches')}"
        ' generationTool="tests/cfmus/build.py" variableNamingConvention="flat"'
        ' numberOfEventIndicators="0">',
        f"  <CoSimulation{_attrs(modelIdentifier=model_identifier)}"
        ' canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"'
        ' canSerializeFMUstate="false" canNotUseMemoryManagementFunctions="true"'
        ' providesDirectionalDerivative="false"'
        f' canBeInstantiatedOnlyOncePerProcess="{"true" if once else "false"}"/>',
        UNITS.rstrip("\n"),
        "  <TypeDefinitions>",
        '    <SimpleType name="Mode">',
        "      <Enumeration>",
        '        <Item name="Low" value="1"/>',
        '        <Item name="Mid" value="2"/>',
        '        <Item name="High" value="3"/>',
        "      </Enumeration>",
        "    </SimpleType>",
        "  </TypeDefinitions>",
        "  <LogCategories>",
        '    <Category name="logStatusError"/>',
        '    <Category name="logAll"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.125"/>',
        "  <ModelVariables>",
    ]
    for i, var in enumerate(v, 1):
        lines.append(f"    <!-- {i} -->")
        lines.append(
            f"    <ScalarVariable{_attrs(name=var.name, valueReference=var.vr)}"
            f"{_attrs(description=var.description or None)}"
            f"{_attrs(causality=var.causality, variability=var.variability, initial=var.initial)}>"
        )
        attrs = _attrs(declaredType=var.declared_type, unit=var.unit, start=var.start)
        lines.append(f"      <{var.type}{attrs}/>")
        lines.append("    </ScalarVariable>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    lines.append("    <Outputs>")
    for var in v:
        if var.causality == OUT:
            deps = _dep_attr(var.deps, index)
            lines.append(f'      <Unknown index="{index[var.name]}" dependencies="{deps}"/>')
    lines.append("    </Outputs>")
    lines.append("    <InitialUnknowns>")
    for var in v:
        if var.causality == OUT and var.initial == CALC:
            lines.append(
                f'      <Unknown index="{index[var.name]}" dependencies="{_dep_attr(var.init_deps, index)}"/>'
            )
    lines.append("    </InitialUnknowns>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# FMI 3: Types3
# --------------------------------------------------------------------------------------

#: type name, base value reference of its block, parameter start, input start
TYPES3_BLOCKS: list[tuple[str, int, str, str]] = [
    ("Float32", 10, "0.5", "0"),
    ("Float64", 20, "0.5", "0"),
    ("Int8", 30, "1", "0"),
    ("UInt8", 40, "1", "0"),
    ("Int16", 50, "1", "0"),
    ("UInt16", 60, "1", "0"),
    ("Int32", 70, "1", "0"),
    ("UInt32", 80, "1", "0"),
    ("Int64", 90, "9007199254740993", "0"),
    ("UInt64", 100, "9007199254740993", "0"),
    ("Boolean", 110, "true", "false"),
    ("String", 120, "abc", ""),
    ("Binary", 130, "0102", ""),
]

_BLOCK_OUT = {
    "Boolean": "exclusive or of parameter and input",
    "String": "parameter followed by input",
    "Binary": "parameter bytes followed by input bytes",
}


def _types3_vars() -> list[Var]:
    out: list[Var] = [Var("time", 0, "Float64", "independent", CONT, unit="s")]
    for t, base, p, i in TYPES3_BLOCKS:
        var_in = CONT if t.startswith("Float") else DISC
        pre = t.lower()
        out += [
            Var(f"{pre}_par", base, t, PAR, FIX, EXACT, p),
            Var(f"{pre}_in", base + 1, t, IN, var_in, start=i),
            Var(f"{pre}_out", base + 2, t, OUT, var_in, CALC, deps=(f"{pre}_in",),
                init_deps=(f"{pre}_par", f"{pre}_in"),
                description=_BLOCK_OUT.get(t, "parameter + input (integers wrap)")),
        ]
    out += [
        Var("k", 200, "Float64", PAR, FIX, EXACT, "2", aliases=("slope",), description="slope of y"),
        Var("y0", 201, "Float64", PAR, FIX, EXACT, "1", description="y at the start time"),
        Var("y", 202, "Float64", OUT, CONT, CALC, init_deps=("y0",),
            description="y0 + k*(t - tStart), integrated per step"),
        Var("u", 203, "Float64", IN, CONT, start="0", description="input of the initial equation"),
        Var("init_out", 204, "Float64", OUT, DISC, CALC, init_deps=("u",),
            description="2*u + 1 in Initialization Mode, then constant"),
        Var("x_cm", 205, "Float64", IN, CONT, start="0", unit="cm"),
        Var("x_mm", 206, "Float64", OUT, CONT, CALC, unit="mm", deps=("x_cm",), init_deps=("x_cm",),
            description="= 10*x_cm"),
        Var("t_out", 207, "Float64", OUT, CONT, CALC, unit="s", description="the FMU's time"),
        Var("terminate_at", 210, "Float64", PAR, FIX, EXACT, "-1", unit="s",
            description="doStep reaching this time sets terminateSimulation (-1: never)"),
        Var("discard_at", 211, "Float64", PAR, FIX, EXACT, "-1", unit="s",
            description="the first doStep reaching this time returns Discard (-1: never)"),
        Var("error_at", 212, "Float64", PAR, FIX, EXACT, "-1", unit="s",
            description="doStep reaching this time returns Error (-1: never)"),
        Var("fatal_at", 213, "Float64", PAR, FIX, EXACT, "-1", unit="s",
            description="doStep reaching this time returns Fatal (-1: never)"),
        Var("vec_in", 220, "Float64", IN, CONT, start="1 2 3", dims=(3,)),
        Var("vec_out", 221, "Float64", OUT, CONT, CALC, dims=(3,), deps=("vec_in",), init_deps=("vec_in",),
            description="vec_in[i] + (i+1)*counter"),
        Var("counter", 230, "Int32", OUT, DISC, EXACT, "0", aliases=("counter_alias",),
            description="+1 per doStep"),
        Var("big_i64", 231, "Int64", OUT, DISC, CALC, description="2^62 + counter"),
        Var("big_u64", 232, "UInt64", OUT, DISC, CALC, description="2^63 + 2^62 + counter"),
        Var("toggle", 233, "Boolean", OUT, DISC, EXACT, "false", description="flips every doStep"),
        Var("bin_out", 234, "Binary", OUT, DISC, CALC, description="bytes 0xDE 0xAD (counter mod 256)"),
        Var("logfile", 235, "String", PAR, FIX, EXACT, "",
            description="if not empty: every FMI call is appended to this file"),
        Var("n", 240, "UInt64", "structuralParameter", FIX, EXACT, "2",
            description="size of dyn_out (1..8), settable in Configuration Mode"),
        Var("dyn_out", 241, "Float64", OUT, DISC, CALC, dims=("n",), description="i + counter"),
    ]
    # scalars *named* like array elements (the master must not take them for an array)
    out += [Var(f"el_in[{i}]", 249 + i, "Float64", IN, CONT, start="0") for i in (1, 2, 3)]
    out += [Var(f"el_out[{i}]", 252 + i, "Float64", OUT, CONT, CALC, deps=(f"el_in[{i}]",),
                init_deps=(f"el_in[{i}]",), description=f"10*el_in[{i}]") for i in (1, 2, 3)]
    return out


TYPES3_VARS: list[Var] = _types3_vars()


def types3_md(model_name: str, model_identifier: str, token: str) -> str:
    v = TYPES3_VARS
    vr = {var.name: var.vr for var in v}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<fmiModelDescription{_attrs(fmiVersion='3.0', modelName=model_name, instantiationToken=token)}"
        f"{_attrs(description='FMI 3 test FMU: all types, arrays, aliases, units, behaviour switches')}"
        ' generationTool="tests/cfmus/build.py" variableNamingConvention="flat">',
        f"  <CoSimulation{_attrs(modelIdentifier=model_identifier)}"
        ' canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true"'
        ' canSerializeFMUState="false" hasEventMode="false" mightReturnEarlyFromDoStep="true"'
        ' canReturnEarlyAfterIntermediateUpdate="false" providesIntermediateUpdate="false"'
        ' providesDirectionalDerivatives="false"/>',
        UNITS.rstrip("\n"),
        "  <LogCategories>",
        '    <Category name="logStatusError"/>',
        '    <Category name="logEvents"/>',
        "  </LogCategories>",
        '  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.125"/>',
        "  <ModelVariables>",
    ]
    for var in v:
        inline_start = var.start if var.type not in ("String", "Binary") else None
        head = (f"    <{var.type}{_attrs(name=var.name, valueReference=var.vr)}"
                f"{_attrs(description=var.description or None)}"
                f"{_attrs(causality=var.causality, variability=var.variability, initial=var.initial)}"
                f"{_attrs(unit=var.unit, start=inline_start)}")
        children = []
        for d in var.dims:
            if isinstance(d, int):
                children.append(f'<Dimension start="{d}"/>')
            else:
                children.append(f'<Dimension valueReference="{vr[d]}"/>')
        if var.type in ("String", "Binary") and var.start is not None:
            children.append(f"<Start{_attrs(value=var.start)}/>")
        children += [f"<Alias{_attrs(name=a)}/>" for a in var.aliases]
        if children:
            lines.append(head + ">")
            lines += [f"      {ch}" for ch in children]
            lines.append(f"    </{var.type}>")
        else:
            lines.append(head + "/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    for var in v:
        if var.causality == OUT:
            deps = " ".join(str(vr[d]) for d in var.deps)
            lines.append(f'    <Output valueReference="{var.vr}" dependencies="{deps}"/>')
    for var in v:
        if var.causality == OUT and var.initial == CALC:
            deps = " ".join(str(vr[d]) for d in var.init_deps)
            lines.append(f'    <InitialUnknown valueReference="{var.vr}" dependencies="{deps}"/>')
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# Model Exchange: LinearOde, Ball, Stair, Feedthrough (FMI 2 and FMI 3, me_models.h)
# --------------------------------------------------------------------------------------

DER, LOCAL = "derivative", "local"


@dataclass(frozen=True)
class MeModel:
    """One Model Exchange test model: its variables (the Real ones by the value references of
    me_models.h; ``causality`` "derivative" marks der(x), a local variable), the pairs (state,
    derivative), its event indicator variables and whether it needs
    fmi2CompletedIntegratorStep."""

    description: str
    variables: tuple[Var, ...]
    states: tuple[tuple[str, str], ...]
    indicators: tuple[str, ...] = ()
    completed_step_needed: bool = False
    stop: float = 1.0


def _logfile() -> Var:
    return Var("logfile", 100, "String", PAR, FIX, EXACT, "",
               description="if not empty: every FMI call is appended to this file")


def _count(name: str, what: str) -> Var:
    return Var(name, 50, "Integer", OUT, DISC, CALC, description=what)


ME_MODELS: dict[str, MeModel] = {
    "LinearOde": MeModel(
        "ME test FMU: x'' + 2 zeta omega x' + omega^2 x = 0 (x = x0, x' = v0 at the start)",
        (Var("omega", 1, "Real", PAR, FIX, EXACT, "6.283185307179586", unit="rad/s"),
         Var("zeta", 2, "Real", PAR, FIX, EXACT, "0.05", description="damping ratio"),
         Var("x0", 3, "Real", PAR, FIX, EXACT, "1"),
         Var("v0", 4, "Real", PAR, FIX, EXACT, "0"),
         Var("nan_at", 5, "Real", PAR, FIX, EXACT, "-1", unit="s",
             description="from this time on der(v) is NaN (-1: never)"),
         Var("x", 6, "Real", OUT, CONT, CALC, init_deps=("x0",), extra={"nominal": "1"}),
         Var("v", 7, "Real", OUT, CONT, CALC, init_deps=("v0",), extra={"nominal": "1"}),
         Var("der(x)", 8, "Real", DER, CONT, CALC, init_deps=("v0",)),
         Var("der(v)", 9, "Real", DER, CONT, CALC,
             init_deps=("omega", "zeta", "x0", "v0", "nan_at"))),
        (("x", "der(x)"), ("v", "der(v)")), stop=2.0),
    "Ball": MeModel(
        "ME test FMU: a bouncing ball; at h = 0 with v < 0, v := -e v; terminates when the "
        "rebound speed is below v_min",
        (Var("g", 1, "Real", PAR, FIX, EXACT, "9.81", unit="m/s2"),
         Var("e", 2, "Real", PAR, FIX, EXACT, "0.7", description="coefficient of restitution"),
         Var("h0", 3, "Real", PAR, FIX, EXACT, "1", unit="m"),
         Var("v0", 4, "Real", PAR, FIX, EXACT, "0", unit="m/s"),
         Var("v_min", 5, "Real", PAR, FIX, EXACT, "0.5", unit="m/s",
             description="a rebound slower than this ends the simulation (at rest)"),
         Var("h", 6, "Real", OUT, CONT, CALC, unit="m", init_deps=("h0",), extra={"nominal": "1"}),
         Var("v", 7, "Real", OUT, CONT, CALC, unit="m/s", init_deps=("v0",),
             extra={"nominal": "1"}),
         Var("der(h)", 8, "Real", DER, CONT, CALC, unit="m/s", init_deps=("v0",)),
         Var("der(v)", 9, "Real", DER, CONT, CALC, unit="m/s2", init_deps=("g",)),
         Var("t_impact", 10, "Real", OUT, DISC, CALC, unit="s", init_deps=(),
             description="time of the last impact (-1 before the first)"),
         Var("z", 11, "Real", LOCAL, CONT, CALC, unit="m", description="event indicator: h"),
         _count("bounces", "number of impacts so far")),
        (("h", "der(h)"), ("v", "der(v)")), indicators=("z",), completed_step_needed=True,
        stop=3.0),
    "Stair": MeModel(
        "ME test FMU: y rises by height at t_first + i period (time events), in substeps "
        "event iterations each; area' = y",
        (Var("period", 1, "Real", PAR, FIX, EXACT, "0.3", unit="s"),
         Var("height", 2, "Real", PAR, FIX, EXACT, "1"),
         Var("t_first", 3, "Real", PAR, FIX, EXACT, "0.1", unit="s"),
         Var("substeps", 4, "Real", PAR, FIX, EXACT, "2",
             description="event iterations each rise takes (newDiscreteStatesNeeded)"),
         Var("y", 5, "Real", OUT, DISC, CALC, init_deps=()),
         Var("t_step", 6, "Real", OUT, DISC, CALC, unit="s", init_deps=(),
             description="time of the last rise (-1 before the first)"),
         Var("area", 7, "Real", OUT, CONT, CALC, init_deps=(), extra={"nominal": "1"}),
         Var("der(area)", 8, "Real", DER, CONT, CALC, init_deps=()),
         Var("step_event_at", 9, "Real", PAR, FIX, EXACT, "-1", unit="s",
             description="the first completed integrator step at or after it asks for an "
                         "event (-1: never)"),
         Var("t_step_event", 10, "Real", OUT, DISC, CALC, unit="s", init_deps=(),
             description="time of that step event (-1 before)"),
         Var("stop_at", 11, "Real", PAR, FIX, EXACT, "-1", unit="s",
             description="a completed integrator step at or after it asks to terminate "
                         "(-1: never)"),
         _count("steps", "number of rises so far")),
        (("area", "der(area)"),), completed_step_needed=True, stop=1.0),
    "Feedthrough": MeModel(
        "ME test FMU: x' = -a x + b u, y = k u + x + offset (u continuous, offset discrete)",
        (Var("a", 1, "Real", PAR, FIX, EXACT, "2"),
         Var("b", 2, "Real", PAR, FIX, EXACT, "1"),
         Var("k", 3, "Real", PAR, FIX, EXACT, "0.5"),
         Var("x0", 4, "Real", PAR, FIX, EXACT, "0"),
         Var("u", 5, "Real", IN, CONT, start="0"),
         Var("offset", 6, "Real", IN, DISC, start="0",
             description="a discrete input: set in Event Mode only"),
         Var("x", 7, "Real", OUT, CONT, CALC, init_deps=("x0",), extra={"nominal": "0.001"}),
         Var("der(x)", 8, "Real", DER, CONT, CALC, init_deps=("a", "b", "x0", "u")),
         Var("y", 9, "Real", OUT, CONT, CALC, deps=("u", "offset", "x"),
             init_deps=("k", "x0", "u", "offset"))),
        (("x", "der(x)"),), stop=1.0),
}


def _me_vars(model: MeModel) -> list[Var]:
    return [*model.variables, _logfile()]


def _me_causality(v: Var) -> str:
    return LOCAL if v.causality in (DER, LOCAL) else v.causality


def me2_md(name: str, model_identifier: str, guid: str) -> str:
    """FMI 2.0 Model Exchange modelDescription of ``ME_MODELS[name]``."""
    model = ME_MODELS[name]
    v = _me_vars(model)
    index = _index_of(v)
    der_of = {d: s for s, d in model.states}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<fmiModelDescription{_attrs(fmiVersion='2.0', modelName=model_identifier, guid=guid)}"
        f"{_attrs(description=model.description)}"
        ' generationTool="tests/cfmus/build.py" variableNamingConvention="structured"'
        f' numberOfEventIndicators="{len(model.indicators)}">',
        f"  <ModelExchange{_attrs(modelIdentifier=model_identifier)}"
        ' canGetAndSetFMUstate="false" canSerializeFMUstate="false"'
        ' canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"'
        f' completedIntegratorStepNotNeeded="{"false" if model.completed_step_needed else "true"}"/>',
        UNITS_ME.rstrip("\n"),
        "  <LogCategories>",
        '    <Category name="logStatusError"/>',
        '    <Category name="logAll"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0" stopTime="{model.stop}" tolerance="1e-10"/>',
        "  <ModelVariables>",
    ]
    for i, var in enumerate(v, 1):
        lines.append(f"    <!-- {i} -->")
        lines.append(
            f"    <ScalarVariable{_attrs(name=var.name, valueReference=var.vr)}"
            f"{_attrs(description=var.description or None)}"
            f"{_attrs(causality=_me_causality(var), variability=var.variability, initial=var.initial)}>")
        attrs = _attrs(unit=var.unit, start=var.start, nominal=var.extra.get("nominal"),
                       derivative=index[der_of[var.name]] if var.name in der_of else None)
        lines.append(f"      <{var.type}{attrs}/>")
        lines.append("    </ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>", "    <Outputs>"]
    for var in v:
        if var.causality == OUT:
            lines.append(f'      <Unknown index="{index[var.name]}" '
                         f'dependencies="{_dep_attr(var.deps, index)}"/>')
    lines += ["    </Outputs>", "    <Derivatives>"]
    for _, d in model.states:
        lines.append(f'      <Unknown index="{index[d]}"/>')
    lines += ["    </Derivatives>", "    <InitialUnknowns>"]
    for var in v:
        if var.initial == CALC and var.causality in (OUT, DER):
            lines.append(f'      <Unknown index="{index[var.name]}" '
                         f'dependencies="{_dep_attr(var.init_deps, index)}"/>')
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(lines) + "\n"


def me3_md(name: str, model_identifier: str, token: str) -> str:
    """FMI 3.0 Model Exchange modelDescription of ``ME_MODELS[name]``."""
    model = ME_MODELS[name]
    v = _me_vars(model)
    vr = {var.name: var.vr for var in v}
    der_of = {d: s for s, d in model.states}
    typ = {"Real": "Float64", "Integer": "Int32", "String": "String"}
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<fmiModelDescription{_attrs(fmiVersion='3.0', modelName=model_identifier)}"
        f"{_attrs(instantiationToken=token)}"
        f"{_attrs(description=model.description)}"
        ' generationTool="tests/cfmus/build.py" variableNamingConvention="structured">',
        f"  <ModelExchange{_attrs(modelIdentifier=model_identifier)}"
        ' canGetAndSetFMUState="false" canSerializeFMUState="false"'
        ' providesDirectionalDerivatives="false"'
        f' needsCompletedIntegratorStep="{"true" if model.completed_step_needed else "false"}"/>',
        UNITS_ME.rstrip("\n"),
        "  <LogCategories>",
        '    <Category name="logStatusError"/>',
        '    <Category name="logEvents"/>',
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0" stopTime="{model.stop}" tolerance="1e-10"/>',
        "  <ModelVariables>",
        '    <Float64 name="time" valueReference="0" causality="independent" '
        'variability="continuous" unit="s"/>',
    ]
    for var in v:
        inline = var.start if var.type != "String" else None
        attrs = (f"{_attrs(name=var.name, valueReference=var.vr)}"
                 f"{_attrs(description=var.description or None)}"
                 f"{_attrs(causality=_me_causality(var), variability=var.variability)}"
                 f"{_attrs(initial=var.initial, unit=var.unit, start=inline)}"
                 f"{_attrs(nominal=var.extra.get('nominal'))}"
                 f"{_attrs(derivative=vr[der_of[var.name]] if var.name in der_of else None)}")
        if var.type == "String":
            lines.append(f"    <String{attrs}><Start{_attrs(value=var.start)}/></String>")
        else:
            lines.append(f"    <{typ[var.type]}{attrs}/>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    for var in v:
        if var.causality == OUT:
            deps = " ".join(str(vr[d]) for d in var.deps)
            lines.append(f'    <Output valueReference="{var.vr}" dependencies="{deps}"/>')
    for _, d in model.states:
        lines.append(f'    <ContinuousStateDerivative valueReference="{vr[d]}"/>')
    for var in v:
        if var.initial == CALC and var.causality in (OUT, DER):
            deps = " ".join(str(vr[d]) for d in var.init_deps)
            lines.append(f'    <InitialUnknown valueReference="{var.vr}" dependencies="{deps}"/>')
    for z in model.indicators:
        lines.append(f'    <EventIndicator valueReference="{vr[z]}"/>')
    lines += ["  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(lines) + "\n"


UNITS_ME = """  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
  </UnitDefinitions>
"""

"""The behaviour layer's declarations: what the robot does beyond the paper, and in what order.

Everything :meth:`AccompanyController.step <accompany_ros.core.controller.AccompanyController.step>`,
:meth:`Pipeline.tick <accompany_ros.runtime.pipeline.Pipeline.tick>` and the person
estimator do beyond the paper's law is a :class:`Rule` of :data:`RULES`, with a name,
the stage it acts in, a switch in ``config/controller.yaml`` and the module that holds
it. The tuple's order is the order of execution; within the ``override`` stage it is
precedence (the first that acts owns the command). ``accompany rules [--json]`` prints it.

Stages, in the order one control step runs them:

    estimator   how the person's walking direction and turn rate are read from positions
    pipeline    when the controller starts over
    side        which side to walk on
    target      the place the robot tracks (X_d, or where the place forces it)
    follow      the following method's own rules (admittance's reference, the inner loop)
    shape       caps on the following command, every method alike
    override    a manoeuvre that replaces the command, in precedence order
    limiter     the safety limiter's own rules (after the avoidance term and the command
                limiter: the last word)

A switch is ``rules.<name>`` (a bool, read-only at run time like ``limits.*``) unless the
rule had one before (``formation.enabled``, ``give_way_*.enabled``, ``target_margin``, the
estimator's windows, the safety limiter's look-ahead): then that parameter, with its off
value. :func:`paper_literal`
switches every rule off: what is left is the paper's law with its limits.

:data:`MODES` names what the robot is doing at a step, in precedence order; the
controller reports the first that holds (:func:`mode_of`), with the rules that acted.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from accompany_ros.core.params import ControllerConfig

STAGES = ("estimator", "pipeline", "side", "target", "follow", "shape", "override", "limiter")


@dataclasses.dataclass(frozen=True)
class Rule:
    """One rule beyond the paper."""

    name: str
    stage: str
    module: str
    doc: str
    switch: str = ""  # the parameter that turns it off (default: rules.<name>)
    off: Any = False  # the switch's off value

    @property
    def parameter(self) -> str:
        return self.switch or f"rules.{self.name}"


#: every rule, in the order of execution (``override``: precedence)
RULES: tuple[Rule, ...] = (
    Rule("path_chord", "estimator", "runtime/estimator.py",
         "the walking direction is the chord of the last direction_window of path, not the velocity's",
         "estimator.direction_window", 0.0),
    Rule("stop_direction", "estimator", "runtime/estimator.py",
         "on stopping, hold the direction of the last stretch walked",
         "estimator.stop_window", 0.0),
    Rule("turn_model", "estimator", "runtime/estimator.py",
         "a coordinated-turn EKF supplies the turn rate while the person walks",
         "estimator.turn_model_speed", 20.0),
    Rule("sway_notch", "estimator", "runtime/estimator.py",
         "the gait's sway notched out of the reported turn rate",
         "estimator.sway_stride", 0.0),
    Rule("resume_hysteresis", "estimator", "runtime/estimator.py",
         "a standing track walks again only above 1.5 x the hold speed"),
    Rule("steady_turn", "estimator", "runtime/estimator.py",
         "where the turn is steady, the path chord is turned on by its least rate (no lag on a curve)"),
    Rule("adaptive_noise", "estimator", "runtime/estimator.py",
         "the filters assume twice the measured position noise where it is below meas_sigma"),
    Rule("restart_until_velocity", "pipeline", "runtime/pipeline.py",
         "restart the controller each step until a new track's velocity is measured"),
    Rule("track_restart", "pipeline", "runtime/pipeline.py",
         "restart the controller when the person track restarts elsewhere"),
    Rule("side_turn_about", "side", "core/controller.py",
         "after the person turned about, take the side the robot is now on"),
    Rule("side_crossing", "side", "core/controller.py",
         "never cross in front of a walking person to get back to the side: take the other one"),
    Rule("side_change_behind", "side", "core/formation.py",
         "a side asked for at run time is reached round the person's back, through tandem"),
    Rule("formation", "target", "core/formation.py",
         "drop behind the person where the side-by-side slot is blocked; change side when blocked long",
         "formation.enabled", False),
    Rule("relevant_obstacles", "target", "core/formation.py",
         "in tandem, steer round only what the person's trail from the robot touches"),
    Rule("condense_points", "target", "core/avoidance/obstacles.py",
         "of a wall's points, only the nearest and the nearest ahead push the avoidance term"),
    Rule("target_shaping", "target", "core/avoidance/obstacles.py",
         "move the desired pose out of obstacle discs, by target_margin",
         "target_margin", 0.0),
    Rule("confine", "follow", "core/admittance.py",
         "admittance: the reference never leads beyond the band's outer half or the robot's distance"),
    Rule("hold_standing", "follow", "core/inner_loop.py",
         "inner loop: beside a standing person, hold or go straight to the place (no PD arcs)"),
    Rule("wait_for_reference", "follow", "core/inner_loop.py",
         "inner loop: ahead of a walking reference that comes up, wait facing the person's way"),
    Rule("closing_cap", "shape", "core/controller.py",
         "close on the tracked point no faster than the base can brake to its speed"),
    Rule("arc_cap", "shape", "core/controller.py",
         "a turn beyond w_max keeps its arc in the band's outer half (slower)"),
    Rule("anticipate", "shape", "core/anticipation.py",
         "replace the command where another keeps the band better over the person's plausible futures"),
    Rule("give_way_bystander", "override", "core/give_way_bystander.py",
         "step out of the lane of a bystander on a collision course (may reverse)",
         "give_way_bystander.enabled", False),
    Rule("give_way_companion", "override", "core/give_way_companion.py",
         "make way for the accompanied person's own walk into the robot",
         "give_way_companion.enabled", False),
    Rule("step_back", "override", "core/controller.py",
         "beside a person who steps back, step back with them"),
    Rule("way_out", "limiter", "runtime/safety.py",
         "the person does not cap a command the limiter finds keeps more distance than the capped one",
         "safety.way_out_horizon", 0.0),
)
#: switches that are not ControllerConfig's: the estimator's and the safety limiter's parameters
OWN_PARAMETERS = ("estimator.", "safety.")

RULE_INDEX = {r.name: i for i, r in enumerate(RULES)}
#: bit of each rule in an ``acted`` mask
BIT = {r.name: 1 << i for i, r in enumerate(RULES)}

#: what the robot is doing, in precedence order, and when: the first whose condition holds
#: is the step's mode. A condition is a rule that acted (its name) or a fact of the step
#: (:data:`FACTS`); "" always holds.
MODE_TABLE: tuple[tuple[str, str], ...] = (
    ("giving_way_bystander", "give_way_bystander"),
    ("giving_way_companion", "give_way_companion"),
    ("stepping_back", "step_back"),
    ("tandem", "forced"),  # a forced formation: tandem, or the way back beside
    ("side_change", "side_changed"),  # at the step the side changed
    ("holding", "standing"),  # the person stands (core/motion.py)
    ("beside", "engaged"),  # the robot has been beside the person once
    ("approaching", ""),
)
#: the facts of a step a mode may depend on, as bits of :func:`mode_of`'s ``facts``
FACTS = {"forced": 1, "side_changed": 2, "standing": 4, "engaged": 8}
MODES = tuple(m for m, _ in MODE_TABLE)
MODE_INDEX = {m: i for i, m in enumerate(MODES)}
#: (mode, rule bits, fact bits) per row of MODE_TABLE
_MODE_BITS = tuple((m, BIT.get(c, 0), FACTS.get(c, 0)) for m, c in MODE_TABLE)


def mode_of(acted: int, facts: int) -> str:
    """The step's mode: the first row of MODE_TABLE whose rule acted or whose fact holds."""
    for mode, rule, fact in _MODE_BITS:
        if acted & rule or facts & fact or not (rule or fact):
            return mode
    return MODES[-1]


def acted_names(acted: int) -> list[str]:
    """The rules of an ``acted`` mask, in RULES order."""
    return [r.name for r in RULES if acted & BIT[r.name]]


def without(cfg: ControllerConfig, *names: str) -> ControllerConfig:
    """``cfg`` with the named rules off (those ControllerConfig holds; the estimator's
    and the safety limiter's are their parameters': :func:`estimator_overrides`)."""
    for name in names:
        rule = RULES[RULE_INDEX[name]]
        if rule.switch.startswith(OWN_PARAMETERS):
            continue
        if not rule.switch:
            cfg = dataclasses.replace(cfg, rules=dataclasses.replace(cfg.rules, **{name: False}))
        elif "." in rule.switch:
            group, field = rule.switch.split(".")
            cfg = dataclasses.replace(cfg, **{group: dataclasses.replace(getattr(cfg, group), **{field: rule.off})})
        else:
            cfg = dataclasses.replace(cfg, **{rule.switch: rule.off})
    return cfg


def estimator_overrides(*names: str) -> dict[str, Any]:
    """The estimator parameters (``estimator.`` stripped) that switch the named rules off."""
    return {RULES[RULE_INDEX[n]].switch.split(".", 1)[1]: RULES[RULE_INDEX[n]].off for n in names
            if RULES[RULE_INDEX[n]].switch.startswith("estimator.")}


def paper_literal(cfg: ControllerConfig) -> ControllerConfig:
    """``cfg`` with every rule off: the paper's law, its limits and the safety limiter
    (the estimator's rules are its parameters, :func:`estimator_overrides` of every rule;
    the limiter's ``way_out`` is ``safety.way_out_horizon``, and the paper's tables run
    no limiter)."""
    return without(cfg, *RULE_INDEX)


def describe(defaults: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``accompany rules --json`` rows; ``defaults`` maps each switch to its default."""
    return [{"name": r.name, "order": i, "stage": r.stage, "switch": r.parameter, "default": defaults[r.parameter],
             "off": r.off, "module": r.module, "doc": r.doc} for i, r in enumerate(RULES)]


def markdown_rules(rows: list[dict[str, Any]]) -> str:
    """The rules as the Markdown table docs/behaviour.md carries (``accompany rules --markdown``)."""
    lines = ["| # | rule | stage | switch (default) | module | what it does |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['order']} | `{r['name']}` | {r['stage']} | `{r['switch']}` ({str(r['default']).lower()}) "
                     f"| {r['module']} | {r['doc']} |")
    return "\n".join(lines)


def format_rules(rows: list[dict[str, Any]]) -> str:
    w = max(len(r["name"]) for r in rows)
    lines = [f"{'#':>2} {'rule':{w}} {'stage':9} {'switch (default)':36} what"]
    for r in rows:
        sw = f"{r['switch']} ({str(r['default']).lower()})"
        lines.append(f"{r['order']:>2} {r['name']:{w}} {r['stage']:9} {sw:36} {r['doc']}")
    return "\n".join(lines)
